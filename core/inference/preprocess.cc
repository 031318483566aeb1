#include "core/inference/preprocess.h"

#include <opencv2/imgproc.hpp>

namespace vton::core::inference {

cv::Mat WarpToBlob(const cv::Mat& frame, const std::vector<cv::Matx23d>& transforms, int size, int interpolation) {
  const int shape[] = {static_cast<int>(transforms.size()), 3, size, size};
  cv::Mat blob(4, shape, CV_32F);
  for (size_t i = 0; i < transforms.size(); ++i) {
    cv::Mat crop, f;
    cv::warpAffine(frame, crop, cv::Mat(transforms[i]), {size, size}, interpolation, cv::BORDER_CONSTANT,
                   cv::Scalar(114, 114, 114));
    crop.convertTo(f, CV_32F, 1.0 / (255.0 * 0.25), -0.5 / 0.25);
    std::vector<cv::Mat> planes(3);
    for (int c = 0; c < 3; ++c) planes[c] = cv::Mat(size, size, CV_32F, blob.ptr<float>(static_cast<int>(i), c));
    cv::split(f, planes);
  }
  return blob;
}

}  // namespace vton::core::inference
