#pragma once

#include <memory>
#include <opencv2/core/mat.hpp>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"
#include "core/geometry/box.h"
#include "core/inference/onnx_model.h"
#include "core/inference/preprocess.h"

namespace vton::core::inference {

// The shoe detector (paper sec. 3.2; training/train_detector.py): frames letterboxed to
// the model's square input (top-left aligned), one network call for a batch of frames (several
// sessions), decoded from its centre heatmap, offsets and log sizes. The output grid G
// (36 x 36 for the shipped model at 144) sets the stride, input_size / G, so a model with
// another head stride loads without a flag.
struct DetectorOptions {
  // The letterboxed input's side; 0: the one the model file declares (144 for the
  // shipped model), or 128 when it declares none.
  int input_size = 0;
  float score_threshold = 0.3f;
  float nms_iou = 0.5f;
  // Of two boxes where the smaller lies this much inside the other (CoveredShare), the
  // lower-scored one is dropped too, whatever their IoU (a box nested in a bigger one:
  // IoU NMS keeps both); > 1: off. Off by default:
  // at 0.9 / 0.8 / 0.7, AP50 fell on test (0.881 -> 0.880 / 0.876 / 0.875), unseen
  // (0.880 -> 0.873 / 0.870 / 0.865) and the real photos (0.614 -> 0.596 / 0.590 / 0.587):
  // it removes a true shoe inside a false bigger box more often than a second look at one
  // shoe (vton-eval --nms-covered).
  float nms_covered = 2.0f;
  int max_shoes = 4;
  absl::Status Validate() const;
};

struct Detection {
  geometry::Box2f box_px;  // frame pixels
  float score = 0;
};

// Decodes one image's N x 5 x G x G output slice (5 x G x G CV_32F) into input pixels
// (stride input_size / G): 3 x 3 local maxima above the threshold, best first, box NMS.
// options.input_size must be resolved (> 0; ShoeDetector::options() has it); with 0 it
// returns no detections.
std::vector<Detection> DecodeDetections(const cv::Mat& maps, const DetectorOptions& options);

// The detector's `const` halves, shared freely (a server's workers run them for every
// session; DESIGN.md "Serving shape"): the preparation of one frame (area-averaged down,
// letterboxed top-left into input_size, normalized) and the decoding of one output row
// (5 x G x G) into frame pixels. Immutable: options only.
class DetectorCodec {
 public:
  // options.input_size must be resolved (> 0); ShoeDetector::Create resolves it from the model.
  static absl::StatusOr<DetectorCodec> Create(const DetectorOptions& options);
  absl::StatusOr<PreparedRow> Prepare(const cv::Mat& frame_bgr) const;
  std::vector<Detection> Decode(const cv::Mat& output_row, const PreparedRow& prepared) const;
  const DetectorOptions& options() const { return options_; }

 private:
  explicit DetectorCodec(const DetectorOptions& options) : options_(options) {}
  DetectorOptions options_;
};

// The detector network: its codec and the forward pass, which only the network's owner
// runs (a server's batcher thread; FramePipeline's caller).
class ShoeDetector {
 public:
  static absl::StatusOr<std::unique_ptr<ShoeDetector>> Create(const OnnxModelOptions& model,
                                                              const DetectorOptions& options = {});
  // frames: CV_8UC3 BGR, any sizes. Returns detections per frame, in frame pixels.
  absl::StatusOr<std::vector<std::vector<Detection>>> Run(const std::vector<cv::Mat>& frames_bgr);
  // The forward pass over prepared frames (codec().Prepare), one raw output row each.
  absl::StatusOr<std::vector<cv::Mat>> Forward(const std::vector<cv::Mat>& inputs);
  const DetectorCodec& codec() const { return codec_; }
  // The options in use, input_size resolved.
  const DetectorOptions& options() const { return codec_.options(); }

 private:
  ShoeDetector(DetectorCodec codec, std::unique_ptr<OnnxModel> model)
      : codec_(std::move(codec)), model_(std::move(model)) {}
  const DetectorCodec codec_;
  std::unique_ptr<OnnxModel> model_;
};

}  // namespace vton::core::inference
