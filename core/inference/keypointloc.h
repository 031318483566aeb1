#pragma once

#include <Eigen/Core>
#include <memory>
#include <opencv2/core/mat.hpp>
#include <vector>

#include "absl/status/statusor.h"
#include "core/geometry/box.h"
#include "core/inference/onnx_model.h"
#include "core/shoe/shoe_model.h"

namespace vton::core::inference {

// KeyPointLoc (paper sec. 3.4) in C++: the crops, the batched network, and the decoding
// of its 40 heatmaps and leg-mask logits back to frame pixels. The crop and the
// normalization match training/vton_train/dataset.py exactly. The network sees every
// shoe as a right shoe: the crop of a box said to hold a left shoe is mirrored, and its
// keypoints and mask are mirrored back (dataset.py's KeyPointLocData.mirror).
struct KeyPointLocOptions {
  int input_size = 160;
  int stride = 4;            // heatmaps are input_size / stride
  double crop_scale = 1.35;  // square crop of side crop_scale * max(box w, h)
  int num_keypoints = 40;
  absl::Status Validate() const;
};

struct ShoeKeypoints {
  std::vector<Eigen::Vector2d> keypoints_px;  // frame pixels
  std::vector<double> confidences;            // heatmap peaks in [0, 1]
  cv::Mat leg_mask;                           // CV_8U frame-sized, 255 = leg (in the crop area)
};

// 2x3 affine crop_from_frame for a box (the same as dataset.py's crop_transform),
// mirrored left-right in the crop when `mirror`.
cv::Matx23d CropFromFrame(const geometry::Box2f& box_px, int size, double scale, bool mirror = false);

// Argmax + quadratic sub-pixel refinement of each heatmap (K x H x W CV_32F), in
// heatmap pixels; confidences are the peaks clipped to [0, 1].
void DecodeHeatmaps(const cv::Mat& heatmaps, std::vector<Eigen::Vector2d>* points,
                    std::vector<double>* confidences);

class KeyPointLoc {
 public:
  static absl::StatusOr<std::unique_ptr<KeyPointLoc>> Create(const OnnxModelOptions& model,
                                                             const KeyPointLocOptions& options = {});
  // One batched network call for all boxes of a frame (CV_8UC3 BGR); sides[i] is the
  // side box i is taken for (the classifier's): keypoint k is that side's keypoint k.
  absl::StatusOr<std::vector<ShoeKeypoints>> Run(const cv::Mat& frame_bgr, const std::vector<geometry::Box2f>& boxes_px,
                                                 const std::vector<shoe::Side>& sides);

 private:
  KeyPointLoc() = default;
  KeyPointLocOptions options_;
  std::unique_ptr<OnnxModel> model_;
};

}  // namespace vton::core::inference
