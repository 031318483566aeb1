#pragma once

#include <memory>
#include <opencv2/core/mat.hpp>

#include "absl/status/statusor.h"
#include "core/geometry/camera.h"
#include "core/inference/detector.h"
#include "core/inference/keypointloc.h"
#include "core/inference/networks.h"
#include "core/inference/side_classifier.h"
#include "core/pipeline/shoe_session.h"
#include "core/shoe/canonical_keypoints.h"

namespace vton::core::pipeline {

// The synchronous driver of the pipeline for tools and tests (vton-infer, vton-eval):
// it owns one set of the three networks and runs one frame of one session at a time
// through ShoeSession's two rounds (shoe_session.h). A server batches the same rounds
// across sessions instead. The networks are not thread-safe: one FramePipeline per
// thread.
// The networks (inference::NetworksOptions: files, backend, options) and the sessions' policy.
struct FramePipelineOptions : inference::NetworksOptions {
  SessionPolicy session;  // what each NewSession() gets
  absl::Status Validate() const;
};

class FramePipeline {
 public:
  static absl::StatusOr<std::unique_ptr<FramePipeline>> Create(const FramePipelineOptions& options,
                                                               shoe::CanonicalKeypoints keypoints);
  ShoeSession NewSession() const { return ShoeSession(options_.session, models_); }
  // frame: CV_8UC3 BGR of the intrinsics' size; time in seconds (for the filters). The
  // session takes the intrinsics (a session's camera may change between frames).
  absl::StatusOr<FrameResult> Process(const cv::Mat& frame_bgr, const geometry::Intrinsics& intrinsics,
                                      double time_s, ShoeSession* session);
  // The model points that stand for the drawn shoe of a side (its 40 keypoints).
  const std::vector<Eigen::Vector3d>& ModelPoints(shoe::Side side) const { return models_->For(side); }

 private:
  FramePipeline() = default;
  FramePipelineOptions options_;
  std::shared_ptr<const ShoeModelPoints> models_;
  inference::Networks networks_;
};

}  // namespace vton::core::pipeline
