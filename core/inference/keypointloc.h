#pragma once

#include <Eigen/Core>
#include <memory>
#include <opencv2/core/mat.hpp>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"
#include "core/geometry/box.h"
#include "core/geometry/keypoint.h"
#include "core/inference/onnx_model.h"
#include "core/inference/preprocess.h"
#include "core/shoe/shoe_model.h"

namespace vton::core::inference {

// KeyPointLoc (paper sec. 3.4) in C++: the crops, the batched network, and the decoding
// of its 40 heatmaps and leg-mask logits back to frame pixels. The crop and the
// normalization match training/vton_train/dataset.py exactly. The network sees every
// shoe as a right shoe: the crop of a box said to hold a left shoe is mirrored, and its
// keypoints and mask are mirrored back (dataset.py's KeyPointLocData.mirror).
struct KeyPointLocOptions {
  int input_size = 0;        // crop side; 0: the model's declared size (160 where it declares none)
  int stride = 4;            // heatmaps are input_size / stride
  double crop_scale = 1.35;  // square crop of side crop_scale * max(box w, h)
  int num_keypoints = 40;
  absl::Status Validate() const;
};

// KeyPointLoc's leg silhouette of one crop, kept in crop space (its heatmap grid) until
// someone needs it in frame pixels: a server encodes masks only for clients that ask.
struct LegMaskCrop {
  cv::Mat logits;                  // heatmap-sized CV_32F leg logits (> 0 = leg)
  cv::Matx23d heatmap_from_frame;  // frame pixel -> heatmap pixel
  cv::Rect footprint_px;           // the crop's square in the frame, clipped to it
  bool empty() const { return logits.empty(); }
  // The mask over the footprint only: CV_8U of footprint_px's size, 255 = leg (bilinear
  // logits > 0, outside the heatmap a logit of -kOutsideLogit); empty when there is none.
  cv::Mat InFootprint() const;
  static constexpr float kOutsideLogit = 100;
  // Sets 255 where the crop sees leg, inside the footprint, in a CV_8U frame-sized mask.
  void PasteInto(cv::Mat* frame_mask) const;
  // A fresh CV_8U mask of the frame's size (255 = leg, 0 elsewhere).
  cv::Mat InFrame(cv::Size frame_size) const;
};

// What KeyPointLoc finds in one crop: the 40 keypoints in frame pixels, each with its
// heatmap peak in [0, 1] as its confidence, and the leg silhouette.
struct ShoeKeypoints {
  std::vector<geometry::Keypoint2d> keypoints;  // frame pixels
  LegMaskCrop leg_mask;
};

// 2x3 affine crop_from_frame for a box (the same as dataset.py's crop_transform),
// mirrored left-right in the crop when `mirror`.
cv::Matx23d CropFromFrame(const geometry::Box2f& box_px, int size, double scale, bool mirror = false);

// Argmax + quadratic sub-pixel refinement of each heatmap (K x H x W CV_32F): K keypoints
// in heatmap pixels, each with its peak clipped to [0, 1] as its confidence.
std::vector<geometry::Keypoint2d> DecodeHeatmaps(const cv::Mat& heatmaps);

// KeyPointLoc's `const` halves, shared freely (see DetectorCodec): the preparation of
// one row (its crop, mirrored for a left shoe, normalized) and the decoding of one output
// row (heatmaps to frame pixels, the leg logits kept in the crop). Immutable: options only.
class KeyPointLocCodec {
 public:
  // options.input_size must be resolved (> 0); KeyPointLoc::Create resolves it from the model.
  static absl::StatusOr<KeyPointLocCodec> Create(const KeyPointLocOptions& options);
  absl::StatusOr<PreparedRow> Prepare(const CropRow& row) const;
  ShoeKeypoints Decode(const cv::Mat& output_row, const PreparedRow& prepared) const;
  cv::Matx23d CropTransform(const CropRow& row) const;
  // The frame pixels Prepare(row) reads (CropSourceRect).
  cv::Rect SourceRect(const CropRow& row, cv::Size frame_size) const;
  const KeyPointLocOptions& options() const { return options_; }

 private:
  explicit KeyPointLocCodec(const KeyPointLocOptions& options) : options_(options) {}
  KeyPointLocOptions options_;
};

// The KeyPointLoc network: its codec and the forward pass, which only the network's
// owner runs.
class KeyPointLoc {
 public:
  static absl::StatusOr<std::unique_ptr<KeyPointLoc>> Create(const OnnxModelOptions& model,
                                                             const KeyPointLocOptions& options = {});
  // One batched network call for all rows, from any number of frames; rows[i].side is
  // the side its box is taken for: keypoint k is that side's keypoint k.
  absl::StatusOr<std::vector<ShoeKeypoints>> Run(const std::vector<CropRow>& rows);
  // All boxes of one frame (CV_8UC3 BGR), box i taken for sides[i].
  absl::StatusOr<std::vector<ShoeKeypoints>> Run(const cv::Mat& frame_bgr, const std::vector<geometry::Box2f>& boxes_px,
                                                 const std::vector<shoe::Side>& sides);
  // The forward pass over prepared rows (codec().Prepare), one raw output row each.
  absl::StatusOr<std::vector<cv::Mat>> Forward(const std::vector<cv::Mat>& inputs);
  const KeyPointLocCodec& codec() const { return codec_; }
  // The options in use, input_size resolved.
  const KeyPointLocOptions& options() const { return codec_.options(); }

 private:
  KeyPointLoc(KeyPointLocCodec codec, std::unique_ptr<OnnxModel> model)
      : codec_(std::move(codec)), model_(std::move(model)) {}
  const KeyPointLocCodec codec_;
  std::unique_ptr<OnnxModel> model_;
};

}  // namespace vton::core::inference
