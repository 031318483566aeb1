#pragma once

#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>

#include "core/pipeline/shoe_session.h"
#include "server/engine.h"
#include "server/metrics.h"
#include "server/session_config.h"
#include "vton/v1/tryon.pb.h"

namespace vton::server {

// The counters and histograms every session updates (registered once per server).
struct ServerMetrics {
  explicit ServerMetrics(Metrics* m);
  Metrics* registry;
  Metrics::Counter *frames_received, *frames_dropped, *results_sent;
  Metrics::Gauge *sessions_active;
  Metrics::Counter* sessions_total;
  Metrics::Histogram *queue, *decode, *detect, *classify, *keypoints, *pose, *render, *encode, *total;
  Metrics::Counter* FrameStatus(v1::FrameStatusCode code);     // vton_frames_processed_total{status}
  std::vector<Metrics::Counter*> frame_status;                 // by code
  Metrics::Counter* StreamEnd(const std::string& grpc_code);   // vton_streams_ended_total{code}
};

// Where a session's results go: the gRPC stream (SessionReactor). SendResult is called
// once per frame taken into processing, in frame order; the sink answers with
// StreamSession::OnResultWritten() once that write finished (or the stream is gone).
// Hold() / Release() bracket each frame in flight, so the sink outlives the work.
class ResultSink {
 public:
  virtual ~ResultSink() = default;
  virtual void Hold() = 0;
  virtual void Release() = 0;
  virtual void SendResult(v1::Result result) = 0;
};

// One stream's session on the server: the per-session pipeline half
// (core::pipeline::ShoeSession), its real-time flow control, and the frame's trip
// through the engine's batched rounds. Flow control (MediaPipe's flow limiter): at
// most one frame in flight (decoding, in a network round, rendering, or its result
// being written) and one queued; a newer frame replaces the queued one and the drop is
// counted. Results therefore leave in frame order, and a client that reads slowly gets
// drops, not a growing queue. A bad frame gets a Result with its FrameStatus (the field
// and the value) and the session goes on.
class StreamSession : public std::enable_shared_from_this<StreamSession> {
 public:
  using Clock = std::chrono::steady_clock;
  StreamSession(Engine* engine, ServerMetrics* metrics, SessionSetup setup, FrameLimits limits, ResultSink* sink);

  // A frame from the client (gRPC thread): processed now, queued, or replacing the
  // queued one. Never blocks.
  void OnFrame(v1::Frame frame);
  // The sink finished writing the last result (any thread).
  void OnResultWritten();
  // The stream is gone: queued frames are dropped; the frame in flight still finishes
  // (its result goes nowhere). Idempotent.
  void Detach();
  // No frame in flight or queued.
  bool Idle() const;
  // Called once, the next time the session becomes idle (or now if it is); any number
  // of callers may wait.
  void NotifyWhenIdle(std::function<void()> done);
  uint64_t frames_received() const;
  uint64_t frames_dropped() const;
  const SessionSetup& setup() const { return setup_; }

 private:
  struct Job;
  void Start(std::shared_ptr<Job> job);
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

  Engine* const engine_;
  ServerMetrics* const metrics_;
  const SessionSetup setup_;
  const FrameLimits limits_;
  ResultSink* const sink_;
  core::pipeline::ShoeSession shoe_;  // one worker at a time (one frame in flight)
  double last_time_s_ = -1;
  const Clock::time_point started_ = Clock::now();

  mutable std::mutex mu_;
  bool in_flight_ = false;
  bool detached_ = false;
  std::shared_ptr<Job> queued_;
  std::optional<uint64_t> last_sequence_;
  uint64_t received_ = 0, dropped_ = 0;
  std::vector<std::function<void()>> on_idle_;
};

}  // namespace vton::server
