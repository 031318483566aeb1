#include "client/leg_mask.h"

#include <algorithm>
#include <opencv2/imgcodecs.hpp>

#include "absl/strings/str_cat.h"

namespace vton::client {

absl::StatusOr<cv::Mat> DecodeRle(const std::vector<uint32_t>& rle, int width, int height) {
  // A mask is of the frame's size; a few runs must not make the client allocate gigabytes.
  if (width > 0 && height > 0 && static_cast<uint64_t>(width) * height > kMaxLegMaskPixels) {
    return absl::InvalidArgumentError(absl::StrCat("leg_mask is ", width, " x ", height, ": over ", kMaxLegMaskPixels,
                                                   " pixels, larger than any frame"));
  }
  uint64_t total = 0;
  for (uint32_t r : rle) total += r;
  if (width <= 0 || height <= 0 || total != static_cast<uint64_t>(width) * height) {
    return absl::InvalidArgumentError(
        absl::StrCat("leg_mask.rle sums to ", total, ", not width x height = ", width, " x ", height));
  }
  cv::Mat mask(height, width, CV_8U);
  uchar* p = mask.data;  // continuous
  bool value = false;
  for (uint32_t r : rle) {
    std::fill(p, p + r, value ? 255 : 0);
    p += r;
    value = !value;
  }
  return mask;
}

absl::StatusOr<cv::Mat> DecodeLegMask(const v1::LegMask& m) {
  if (!m.png().empty()) {
    cv::Mat png = cv::imdecode(cv::Mat(1, static_cast<int>(m.png().size()), CV_8U, const_cast<char*>(m.png().data())),
                               cv::IMREAD_GRAYSCALE);
    if (png.empty()) return absl::InvalidArgumentError("leg_mask.png could not be decoded");
    if (png.cols != static_cast<int>(m.width()) || png.rows != static_cast<int>(m.height())) {
      return absl::InvalidArgumentError(absl::StrCat("leg_mask.png is ", png.cols, "x", png.rows, ", leg_mask says ",
                                                     m.width(), "x", m.height()));
    }
    return png;
  }
  return DecodeRle({m.rle().begin(), m.rle().end()}, static_cast<int>(m.width()), static_cast<int>(m.height()));
}

}  // namespace vton::client
