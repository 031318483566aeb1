#pragma once

#include <memory>
#include <opencv2/core/mat.hpp>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"
#include "core/geometry/box.h"
#include "core/inference/onnx_model.h"
#include "core/inference/preprocess.h"
#include "core/shoe/shoe_model.h"

namespace vton::core::inference {

// The left/right classifier (paper sec. 3.3; training/train_classifier.py): 96 x 96
// crops around the boxes, one batched call, softmax over (left, right).
struct SideClassifierOptions {
  int input_size = 96;
  double crop_scale = 1.35;
};

struct SidePrediction {
  shoe::Side side = shoe::Side::kLeft;
  float confidence = 0;  // softmax probability of `side`
};

// The classifier's `const` halves, shared freely (see DetectorCodec): the preparation
// of one row (its 96 x 96 crop) and the decoding of one output row (2 logits: softmax
// over left, right). Immutable: options only.
class SideClassifierCodec {
 public:
  static absl::StatusOr<SideClassifierCodec> Create(const SideClassifierOptions& options);
  absl::StatusOr<PreparedRow> Prepare(const CropRow& row) const;
  static SidePrediction Decode(const cv::Mat& output_row);
  cv::Matx23d CropTransform(const CropRow& row) const;
  // The frame pixels Prepare(row) reads (CropSourceRect).
  cv::Rect SourceRect(const CropRow& row, cv::Size frame_size) const;
  const SideClassifierOptions& options() const { return options_; }

 private:
  explicit SideClassifierCodec(const SideClassifierOptions& options) : options_(options) {}
  SideClassifierOptions options_;
};

// The classifier network: its codec and the forward pass, which only the network's
// owner runs.
class SideClassifier {
 public:
  static absl::StatusOr<std::unique_ptr<SideClassifier>> Create(const OnnxModelOptions& model,
                                                                const SideClassifierOptions& options = {});
  // One network call for all rows (their `side` is not used).
  absl::StatusOr<std::vector<SidePrediction>> Run(const std::vector<CropRow>& rows);
  // All boxes of one frame.
  absl::StatusOr<std::vector<SidePrediction>> Run(const cv::Mat& frame_bgr, const std::vector<geometry::Box2f>& boxes_px);
  // The forward pass over prepared rows (codec().Prepare), one raw output row each.
  absl::StatusOr<std::vector<cv::Mat>> Forward(const std::vector<cv::Mat>& inputs);
  const SideClassifierCodec& codec() const { return codec_; }

 private:
  SideClassifier(SideClassifierCodec codec, std::unique_ptr<OnnxModel> model)
      : codec_(std::move(codec)), model_(std::move(model)) {}
  const SideClassifierCodec codec_;
  std::unique_ptr<OnnxModel> model_;
};

}  // namespace vton::core::inference
