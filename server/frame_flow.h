#pragma once

#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <vector>

#include "server/metrics.h"
#include "vton/v1/tryon.pb.h"

namespace vton::server {

// A token bucket: at most `rate` frames a second on average, with bursts of up to
// `burst` frames (a camera's jitter, a network hiccup's backlog). Not thread-safe; the
// flow calls it under its lock. rate <= 0: no limit.
class RateLimiter {
 public:
  using Clock = std::chrono::steady_clock;
  RateLimiter(double rate, double burst);
  // Whether a frame arriving at `now` is within the rate (and takes its token).
  bool Take(Clock::time_point now);

 private:
  const double rate_, burst_;
  double tokens_;
  std::optional<Clock::time_point> last_;
};

// A RateLimiter several flows share (all the sessions of one bearer token), with its own
// lock.
class SharedRateLimiter {
 public:
  SharedRateLimiter(double rate, double burst) : limit_(rate, burst) {}
  bool Take(RateLimiter::Clock::time_point now) {
    std::lock_guard<std::mutex> lock(mu_);
    return limit_.Take(now);
  }

 private:
  std::mutex mu_;
  RateLimiter limit_;
};

// One frame as the flow hands it to a processor.
struct FrameInput {
  v1::Frame frame;
  std::chrono::steady_clock::time_point received;
  // Set when this frame's sequence is not greater than the previous frame's (that
  // previous sequence): the processor answers FRAME_OUT_OF_ORDER.
  std::optional<uint64_t> previous_sequence;
};

// What turns one frame into its Result: PipelineProcessor (frame_processor.h) runs the
// engine's network rounds; tests use a fake. FrameFlow never runs two frames of one
// session at once, so a processor may keep per-session state without a lock.
class FrameProcessor {
 public:
  using Done = std::function<void(v1::Result)>;
  virtual ~FrameProcessor() = default;
  // Processes the frame and calls `done` exactly once, from any thread. Never blocks.
  virtual void Process(FrameInput input, Done done) = 0;
};

// The real-time flow policy of one session, the same for every transport (MediaPipe's
// flow limiter): at most one frame in flight (processing, or its result being written)
// and one queued; a newer frame replaces the queued one and the drop is counted, so
// results leave in frame order and a client that sends or reads slowly gets drops, not a
// growing queue. Each Result carries the session's frames_received / frames_dropped.
//
// Results go to `out` (the transport-independent Session queues them for writing). `out`
// returns true when the result will be written: the caller then answers
// OnResultWritten() once the write finished (or failed); false (the stream is gone)
// moves on at once. Thread-safe: frames arrive on the transport's thread, results on
// the processor's.
class FrameFlow : public std::enable_shared_from_this<FrameFlow> {
 public:
  using Out = std::function<bool(v1::Result)>;
  // Optional process-wide counters, updated beside the session's own.
  struct Counters {
    std::vector<Metrics::Counter*> received, dropped, rate_limited;
  };
  // max_fps <= 0: no rate limit; otherwise bursts of up to max_fps frames (one second's).
  // `shared`: a further limit this flow shares with others (a token's sessions), or null.
  FrameFlow(std::shared_ptr<FrameProcessor> processor, Out out, Counters counters = {}, double max_fps = 0,
            std::shared_ptr<SharedRateLimiter> shared = nullptr);

  // A frame from the client: processed now, queued, or replacing the queued one.
  void OnFrame(v1::Frame frame);
  // The result handed to `out` was written (or its write failed).
  void OnResultWritten();
  // The stream is gone: the queued frame is dropped, later frames are dropped on
  // arrival; the frame in flight still finishes. Idempotent.
  void Detach();
  // No frame in flight or queued.
  bool Idle() const;
  // Called once, the next time the flow is idle (now, if it is).
  void NotifyWhenIdle(std::function<void()> done);
  uint64_t frames_received() const;
  uint64_t frames_dropped() const;
  uint64_t frames_rate_limited() const;  // of frames_dropped, those over the rate

 private:
  void Start(FrameInput input);
  void Finished(v1::Result result);
  void CountDrop();  // under mu_

  const std::shared_ptr<FrameProcessor> processor_;
  const Out out_;
  const Counters counters_;
  mutable std::mutex mu_;
  bool in_flight_ = false;
  bool detached_ = false;
  std::optional<FrameInput> queued_;
  std::optional<uint64_t> last_sequence_;
  RateLimiter rate_;
  const std::shared_ptr<SharedRateLimiter> shared_rate_;
  uint64_t received_ = 0, dropped_ = 0, rate_limited_ = 0;
  std::vector<std::function<void()>> on_idle_;
};

}  // namespace vton::server
