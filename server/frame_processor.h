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
// trip through the engine's batched rounds, every stage on the engine's workers. The
// stage order reads top to bottom in Run (frame_processor.cc):
//   kCheck -> kDecode -> [kDetect -> kDetections, when the tracker asks] -> kPlan -> [kNetworks]
//   -> kFit -> [kRender -> kEncodeRendered, for kiosks] -> kEmit.
// A bad frame gets a Result with its FrameStatus (the field and the value). FrameFlow
// hands it one frame at a time, so shoe_ needs no lock.
class PipelineProcessor final : public FrameProcessor, public std::enable_shared_from_this<PipelineProcessor> {
 public:
  PipelineProcessor(FrameEngine* engine, ServerMetrics* metrics, SessionSetup setup, FrameLimits limits);
  void Process(FrameInput input, Done done) override;

 private:
  using Clock = std::chrono::steady_clock;
  struct Job;
  enum class Stage {
    kCheck, kDecode, kDetect, kDetections, kPlan, kNetworks, kFit, kRender, kEncodeRendered, kEmit,
    kAwait,  // handed to a batcher or the render thread; its answer resumes the frame
  };
  // Runs the frame's stages from `stage` on until one waits for an answer or the frame is answered.
  void Run(const std::shared_ptr<Job>& job, Stage stage);
  // Run on a worker (a batcher's or the render thread's answer comes back through here).
  void Resume(std::shared_ptr<Job> job, Stage stage);
  Stage Check(Job& job);
  Stage Decode(Job& job);
  Stage Detect(const std::shared_ptr<Job>& job);
  Stage Detections(Job& job);
  Stage Plan(Job& job);
  Stage Networks(const std::shared_ptr<Job>& job);
  Stage Fit(Job& job);
  Stage Render(const std::shared_ptr<Job>& job);
  Stage EncodeRendered(Job& job);
  void Emit(Job& job);
  // The frame's status set (kEmit follows).
  Stage Fail(Job& job, v1::FrameStatusCode code, const std::string& message);
  // FRAME_DECODE_ERROR with the decoder's message and the frame's size in bytes.
  Stage FailDecode(Job& job, const absl::Status& status);
  // The frame's decode time into its Result.timings and the decode histogram.
  void RecordDecode(Job& job, int64_t us);

  FrameEngine* const engine_;
  ServerMetrics* const metrics_;
  const SessionSetup setup_;
  const FrameLimits limits_;
  core::pipeline::ShoeSession shoe_;  // one frame at a time (FrameFlow)
  double last_time_s_ = -1;
  const Clock::time_point started_ = Clock::now();
};

}  // namespace vton::server
