#pragma once

#include <opencv2/core/mat.hpp>
#include <string>

#include "absl/status/statusor.h"

namespace vton::server {

// A JPEG frame to 8-bit BGR with libjpeg-turbo, which writes BGR rows itself
// (JCS_EXT_BGR): the same pixels as cv::imdecode(IMREAD_COLOR), in less than half its time
// here (0.62 against 1.42 ms for a 640x480 frame; OpenCV 4.6 decodes to RGB and swaps).
// Like cv::imdecode, corrupt entropy data is a warning, not an error: the frame decodes
// (to noise where the data is bad). A fatal libjpeg error is an INVALID_ARGUMENT naming
// `frame.jpeg` and libjpeg's message.
absl::StatusOr<cv::Mat> DecodeJpegBgr(const std::string& bytes);

}  // namespace vton::server
