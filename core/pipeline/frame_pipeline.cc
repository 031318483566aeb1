#include "core/pipeline/frame_pipeline.h"

#include <chrono>

#include "absl/strings/str_cat.h"

namespace vton::core::pipeline {
namespace {

int64_t MicrosSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration_cast<std::chrono::microseconds>(std::chrono::steady_clock::now() - t0).count();
}

}  // namespace

absl::Status FramePipelineOptions::Validate() const {
  if (absl::Status s = NetworksOptions::Validate(); !s.ok()) return s;
  return session.Validate();
}

absl::StatusOr<std::unique_ptr<FramePipeline>> FramePipeline::Create(const FramePipelineOptions& options,
                                                                     shoe::CanonicalKeypoints keypoints) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  if (keypoints.size() != options.keypointloc.num_keypoints) {
    return absl::InvalidArgumentError(absl::StrCat("pipeline: ", keypoints.size(), " canonical keypoints but KeyPointLoc has ",
                                                   options.keypointloc.num_keypoints));
  }
  std::unique_ptr<FramePipeline> p(new FramePipeline());
  p->options_ = options;
  p->models_ = std::make_shared<const ShoeModelPoints>(keypoints);
  auto networks = inference::LoadNetworks(options);
  if (!networks.ok()) return networks.status();
  p->networks_ = std::move(*networks);
  return p;
}

absl::StatusOr<FrameResult> FramePipeline::Process(const cv::Mat& frame, const geometry::Intrinsics& k, double time_s,
                                                   ShoeSession* session) {
  if (absl::Status s = session->SetIntrinsics(k); !s.ok()) return s;
  if (absl::Status s = session->CheckFrame(frame); !s.ok()) return s;
  // Round 1: the detector, when the session asks for it.
  std::vector<inference::Detection> detections;
  int64_t detect_us = 0;
  const bool detect = session->NeedsDetection();
  if (detect) {
    const auto t0 = std::chrono::steady_clock::now();
    auto dets = networks_.detector->Run({frame});
    if (!dets.ok()) return dets.status();
    detect_us = MicrosSince(t0);
    detections = std::move((*dets)[0]);
  }
  auto plan = session->Plan(frame, detect ? &detections : nullptr);
  if (!plan.ok()) return plan.status();
  // Round 2: the classifier and KeyPointLoc (neither needs the other's output).
  auto t0 = std::chrono::steady_clock::now();
  auto sides = networks_.classifier->Run(plan->classifier_rows);
  if (!sides.ok()) return sides.status();
  const int64_t classify_us = MicrosSince(t0);
  t0 = std::chrono::steady_clock::now();
  auto kps = networks_.keypointloc->Run(plan->keypoint_rows);
  if (!kps.ok()) return kps.status();
  const int64_t keypoints_us = MicrosSince(t0);
  auto result = session->Finish(*plan, *sides, std::move(*kps), time_s);
  if (!result.ok()) return result.status();
  result->times.detect_us = detect_us;
  result->times.classify_us = plan->rois.empty() ? 0 : classify_us;
  result->times.keypoints_us = plan->rois.empty() ? 0 : keypoints_us;
  return result;
}

}  // namespace vton::core::pipeline
