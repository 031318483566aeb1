#include "server/frame_flow.h"

#include <algorithm>

namespace vton::server {

RateLimiter::RateLimiter(double rate, double burst) : rate_(rate), burst_(std::max(1.0, burst)), tokens_(burst_) {}

bool RateLimiter::Take(Clock::time_point now) {
  if (rate_ <= 0) return true;
  if (last_) tokens_ = std::min(burst_, tokens_ + rate_ * std::chrono::duration<double>(now - *last_).count());
  last_ = now;
  if (tokens_ < 1) return false;
  tokens_ -= 1;
  return true;
}

FrameFlow::FrameFlow(std::shared_ptr<FrameProcessor> processor, Out out, Counters counters, double max_fps,
                     std::shared_ptr<SharedRateLimiter> shared)
    : processor_(std::move(processor)),
      out_(std::move(out)),
      counters_(std::move(counters)),
      rate_(max_fps, max_fps),
      shared_rate_(std::move(shared)) {}

void FrameFlow::CountDrop() {
  ++dropped_;
  for (auto* c : counters_.dropped) c->Add();
}

void FrameFlow::OnFrame(v1::Frame frame) {
  FrameInput input{std::move(frame), std::chrono::steady_clock::now(), std::nullopt};
  for (auto* c : counters_.received) c->Add();
  std::optional<FrameInput> start;
  {
    std::lock_guard<std::mutex> lock(mu_);
    ++received_;
    if (detached_) {  // the stream is ending: never processed
      CountDrop();
      return;
    }
    // Over the session's rate, or its token's: never processed. (The session's bucket goes
    // first, so that a session over its own rate takes nothing of its token's.)
    if (!rate_.Take(input.received) || (shared_rate_ && !shared_rate_->Take(input.received))) {
      CountDrop();
      ++rate_limited_;
      for (auto* c : counters_.rate_limited) c->Add();
      return;
    }
    if (last_sequence_ && input.frame.sequence() <= *last_sequence_) {
      input.previous_sequence = *last_sequence_;
    } else {
      last_sequence_ = input.frame.sequence();
    }
    if (!in_flight_) {
      in_flight_ = true;
      start = std::move(input);
    } else {
      if (queued_) CountDrop();
      queued_ = std::move(input);
    }
  }
  if (start) Start(std::move(*start));
}

void FrameFlow::Start(FrameInput input) {
  processor_->Process(std::move(input), [self = shared_from_this()](v1::Result r) { self->Finished(std::move(r)); });
}

void FrameFlow::Finished(v1::Result result) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    result.set_frames_dropped(dropped_);
    result.set_frames_received(received_);
  }
  if (!out_(std::move(result))) OnResultWritten();
}

void FrameFlow::OnResultWritten() {
  auto self = shared_from_this();  // the idle callbacks may release the last other owner
  std::optional<FrameInput> next;
  std::vector<std::function<void()>> idle;
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (queued_ && !detached_) {
      next = std::move(queued_);
      queued_.reset();
    } else {
      in_flight_ = false;
      idle.swap(on_idle_);
    }
  }
  if (next) Start(std::move(*next));
  for (auto& f : idle) f();
}

void FrameFlow::Detach() {
  std::vector<std::function<void()>> idle;
  {
    std::lock_guard<std::mutex> lock(mu_);
    detached_ = true;
    if (queued_) {  // never processed: a drop
      CountDrop();
      queued_.reset();
    }
    if (!in_flight_) idle.swap(on_idle_);
  }
  for (auto& f : idle) f();
}

bool FrameFlow::Idle() const {
  std::lock_guard<std::mutex> lock(mu_);
  return !in_flight_ && !queued_;
}

void FrameFlow::NotifyWhenIdle(std::function<void()> done) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (in_flight_ || queued_) {
      on_idle_.push_back(std::move(done));
      return;
    }
  }
  done();
}

uint64_t FrameFlow::frames_received() const {
  std::lock_guard<std::mutex> lock(mu_);
  return received_;
}

uint64_t FrameFlow::frames_dropped() const {
  std::lock_guard<std::mutex> lock(mu_);
  return dropped_;
}

uint64_t FrameFlow::frames_rate_limited() const {
  std::lock_guard<std::mutex> lock(mu_);
  return rate_limited_;
}

}  // namespace vton::server
