#include "core/inference/preprocess.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <opencv2/imgproc.hpp>

#include "absl/strings/str_cat.h"

namespace vton::core::inference {

absl::Status ValidateRows(const std::vector<CropRow>& rows, const char* who) {
  for (size_t i = 0; i < rows.size(); ++i) {
    const CropRow& r = rows[i];
    if (r.frame.empty() || r.frame.type() != CV_8UC3) {
      return absl::InvalidArgumentError(absl::StrCat(who, ": rows[", i, "].frame must be 8-bit BGR, got ",
                                                     r.frame.empty() ? "none" : absl::StrCat("type ", r.frame.type())));
    }
    const geometry::Box2f& b = r.box_px;
    if (!std::isfinite(b.x) || !std::isfinite(b.y) || !std::isfinite(b.width) || !std::isfinite(b.height) ||
        !(b.width > 0) || !(b.height > 0)) {
      return absl::InvalidArgumentError(absl::StrCat(who, ": rows[", i, "].box_px = (", b.x, ", ", b.y, ", ", b.width,
                                                     ", ", b.height, ") is invalid (no area or not finite)"));
    }
  }
  return absl::OkStatus();
}


namespace {

// The normalized value of each 8-bit level, computed once by the same convertTo the
// networks were checked against: a lookup writes the very same floats, and one pass from
// the 8-bit crop to the three planes costs less than convertTo and then split
// (vton-bench-core BM_PrepareCrop, one thread: 85 against 108 us at 128 px, with the warp).
const float* NormalizedLevels() {
  static const std::array<float, 256> levels = [] {
    cv::Mat u8(1, 256, CV_8U), f;
    for (int v = 0; v < 256; ++v) u8.at<uchar>(v) = static_cast<uchar>(v);
    u8.convertTo(f, CV_32F, 1.0 / (255.0 * 0.25), -0.5 / 0.25);
    std::array<float, 256> a{};
    for (int v = 0; v < 256; ++v) a[v] = f.at<float>(v);
    return a;
  }();
  return levels.data();
}

}  // namespace

cv::Mat WarpToBlob(const cv::Mat& frame, const std::vector<cv::Matx23d>& transforms, int size, int interpolation) {
  CV_Assert(frame.type() == CV_8UC3);  // the callers check it (ValidateRows, the detector)
  const int shape[] = {static_cast<int>(transforms.size()), 3, size, size};
  cv::Mat blob(4, shape, CV_32F);
  const float* level = NormalizedLevels();
  cv::Mat crop;
  for (size_t i = 0; i < transforms.size(); ++i) {
    cv::warpAffine(frame, crop, cv::Mat(transforms[i]), {size, size}, interpolation, cv::BORDER_CONSTANT,
                   cv::Scalar(114, 114, 114));
    const uchar* px = crop.ptr<uchar>();  // continuous: warpAffine made it
    float* b = blob.ptr<float>(static_cast<int>(i), 0);
    float* g = blob.ptr<float>(static_cast<int>(i), 1);
    float* r = blob.ptr<float>(static_cast<int>(i), 2);
    for (int k = 0, n = size * size; k < n; ++k, px += 3) {
      b[k] = level[px[0]];
      g[k] = level[px[1]];
      r[k] = level[px[2]];
    }
  }
  return blob;
}

cv::Rect CropSourceRect(const cv::Matx23d& input_from_frame, int size, cv::Size frame_size) {
  cv::Matx23d inv;
  cv::invertAffineTransform(input_from_frame, inv);
  double x0 = INFINITY, y0 = INFINITY, x1 = -INFINITY, y1 = -INFINITY;
  for (double u : {0.0, size - 1.0}) {
    for (double v : {0.0, size - 1.0}) {
      const double x = inv(0, 0) * u + inv(0, 1) * v + inv(0, 2), y = inv(1, 0) * u + inv(1, 1) * v + inv(1, 2);
      x0 = std::min(x0, x), x1 = std::max(x1, x), y0 = std::min(y0, y), y1 = std::max(y1, y);
    }
  }
  if (!std::isfinite(x0) || !std::isfinite(y0) || !std::isfinite(x1) || !std::isfinite(y1)) return {};
  // Bilinear reads floor(x) and floor(x) + 1; one pixel more each side for rounding.
  const double lo_x = std::max(std::floor(x0) - 1, -1.0), lo_y = std::max(std::floor(y0) - 1, -1.0);
  const double hi_x = std::min(std::floor(x1) + 3, frame_size.width + 1.0);
  const double hi_y = std::min(std::floor(y1) + 3, frame_size.height + 1.0);
  if (hi_x <= lo_x || hi_y <= lo_y) return {};
  return cv::Rect(static_cast<int>(lo_x), static_cast<int>(lo_y), static_cast<int>(hi_x - lo_x),
                  static_cast<int>(hi_y - lo_y)) &
         cv::Rect(0, 0, frame_size.width, frame_size.height);
}

absl::StatusOr<PreparedRow> PrepareCrop(const CropRow& row, const cv::Matx23d& input_from_frame, int size,
                                        const char* who) {
  if (absl::Status s = ValidateRows({row}, who); !s.ok()) return s;
  PreparedRow p;
  p.input_from_frame = input_from_frame;
  p.frame_size = row.frame.size();
  p.input = WarpToBlob(row.frame, {input_from_frame}, size, cv::INTER_LINEAR);
  return p;
}

}  // namespace vton::core::inference
