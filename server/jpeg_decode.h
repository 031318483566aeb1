#pragma once

#include <opencv2/core/mat.hpp>
#include <string>

#include "absl/status/statusor.h"

namespace vton::server {

// A JPEG's size from its headers (libjpeg's jpeg_read_header: the markers up to the first
// scan, no pixel decoded), and whether it ends with the end-of-image marker. Errors name
// `frame.jpeg` and give libjpeg's reason (empty, not a JPEG, no frame header).
struct JpegInfo {
  int width = 0, height = 0;
  bool complete = false;  // ends with FF D9 (a truncated upload does not)
};
absl::StatusOr<JpegInfo> ReadJpegHeader(const std::string& bytes);

// A JPEG frame to 8-bit BGR with libjpeg-turbo, which writes BGR rows itself
// (JCS_EXT_BGR): the same pixels as cv::imdecode(IMREAD_COLOR), in less than half its time
// here (0.62 against 1.42 ms for a 640x480 frame; OpenCV 4.6 decodes to RGB and swaps).
// Like cv::imdecode, corrupt entropy data is a warning, not an error: the frame decodes
// (to noise where the data is bad). A fatal libjpeg error is an INVALID_ARGUMENT naming
// `frame.jpeg` and libjpeg's message.
absl::StatusOr<cv::Mat> DecodeJpegBgr(const std::string& bytes);

// Decodes only the part of a JPEG frame that `region` covers into *image, a CV_8UC3 the
// caller made at the JPEG's size: the pixels of `region` are those DecodeJpegBgr gives;
// pixels far enough outside it are left as they were. Rows above the region are
// entropy-decoded only (libjpeg-turbo's jpeg_skip_scanlines), columns beside it and rows
// below it not at all (jpeg_crop_scanline; the rest of the data is not read). For a
// tracked frame whose crops cover a third of it, about half the time of a whole decode.
// Returns the rectangle decoded (region, a margin and libjpeg's iMCU alignment, clipped;
// empty when region misses the frame). Errors as DecodeJpegBgr's, and one naming both
// sizes when *image is not the JPEG's size.
absl::StatusOr<cv::Rect> DecodeJpegBgrRegion(const std::string& bytes, const cv::Rect& region, cv::Mat* image);

}  // namespace vton::server
