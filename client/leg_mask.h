#pragma once

#include <cstdint>
#include <opencv2/core/mat.hpp>
#include <vector>

#include "absl/status/statusor.h"
#include "vton/v1/tryon.pb.h"

namespace vton::client {

// A Result's leg silhouette as a CV_8U mask of the frame's size (255 = leg, in front of
// the shoe), from its RLE runs or its PNG. Errors name the field and what is wrong.
absl::StatusOr<cv::Mat> DecodeLegMask(const v1::LegMask& mask);

// The largest mask decoded: 8192 x 8192, above any frame a server accepts (its
// --max-frame-pixels is 1920 x 1080 by default).
inline constexpr uint64_t kMaxLegMaskPixels = uint64_t{1} << 26;

// LegMask.rle decoding: row-major runs starting with zeros; they must sum to
// width * height, at most kMaxLegMaskPixels.
absl::StatusOr<cv::Mat> DecodeRle(const std::vector<uint32_t>& rle, int width, int height);

}  // namespace vton::client
