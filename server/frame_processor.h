#pragma once

#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>

#include "core/pipeline/shoe_session.h"
#include "server/engine.h"
#include "server/frame_flow.h"
#include "server/server_metrics.h"
#include "server/session_config.h"
#include "vton/v1/tryon.pb.h"

namespace vton::server {

// One session's frames through the engine (DESIGN.md "Serving shape"), whatever the
// transport: the per-session pipeline half (core::pipeline::ShoeSession) and a frame's
// trip through the engine's batched rounds, every step on the engine's workers:
//   Decode (checks, JPEG; the detector round when the tracker asks for it)
//   -> PlanAndRun (the session plans its crops; a tracked frame is decoded only there;
//      the classifier and KeyPointLoc rows go to their batchers together)
//   -> FinishFrame (decode the answers, PnP and filters, encode; the render round for
//      kiosks) -> Emit.
// A bad frame gets a Result with its FrameStatus (the field and the value). FrameFlow
// hands it one frame at a time, so shoe_ needs no lock.
class PipelineProcessor final : public FrameProcessor, public std::enable_shared_from_this<PipelineProcessor> {
 public:
  PipelineProcessor(FrameEngine* engine, ServerMetrics* metrics, SessionSetup setup, FrameLimits limits);
  void Process(FrameInput input, Done done) override;

 private:
  using Clock = std::chrono::steady_clock;
  struct Job;
  void Step(std::shared_ptr<Job> job, std::function<void()> step);
  void Decode(std::shared_ptr<Job> job);
  void PlanAndRun(std::shared_ptr<Job> job, const std::vector<core::inference::Detection>* detections);
  void FinishFrame(std::shared_ptr<Job> job);
  void Emit(std::shared_ptr<Job> job);
  void Fail(std::shared_ptr<Job> job, v1::FrameStatusCode code, const std::string& message);
  // FRAME_DECODE_ERROR with the decoder's message and the frame's size in bytes.
  void FailDecode(std::shared_ptr<Job> job, const absl::Status& status);
  // The frame's decode time into its Result.timings and the decode histogram.
  void RecordDecode(Job* job, int64_t us);

  FrameEngine* const engine_;
  ServerMetrics* const metrics_;
  const SessionSetup setup_;
  const FrameLimits limits_;
  core::pipeline::ShoeSession shoe_;  // one frame at a time (FrameFlow)
  double last_time_s_ = -1;
  const Clock::time_point started_ = Clock::now();
};

}  // namespace vton::server
