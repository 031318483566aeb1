// The real-time flow policy (server/frame_flow.h) on its own, with a fake processor
// that finishes frames when the test says so: one frame in flight and one queued, the
// newest wins, drops counted, results in frame order, whatever the transport.
#include "server/frame_flow.h"

#include <gtest/gtest.h>

#include <deque>
#include <mutex>
#include <thread>

namespace vton::server {
namespace {

// Holds every frame it is given until Finish() answers the oldest.
class FakeProcessor : public FrameProcessor {
 public:
  void Process(FrameInput input, Done done) override {
    std::lock_guard<std::mutex> lock(mu_);
    ++concurrent_;
    max_concurrent_ = std::max(max_concurrent_, concurrent_);
    pending_.push_back({std::move(input), std::move(done)});
  }
  // Answers the oldest frame given: its sequence, and FRAME_OUT_OF_ORDER when the flow
  // flagged it. Returns the sequence answered.
  uint64_t Finish() {
    std::pair<FrameInput, Done> p;
    {
      std::lock_guard<std::mutex> lock(mu_);
      EXPECT_FALSE(pending_.empty());
      p = std::move(pending_.front());
      pending_.pop_front();
      --concurrent_;
    }
    v1::Result r;
    r.set_sequence(p.first.frame.sequence());
    r.mutable_status()->set_code(p.first.previous_sequence ? v1::FRAME_OUT_OF_ORDER : v1::FRAME_OK);
    const uint64_t seq = r.sequence();
    p.second(std::move(r));
    return seq;
  }
  size_t pending() {
    std::lock_guard<std::mutex> lock(mu_);
    return pending_.size();
  }
  int max_concurrent() {
    std::lock_guard<std::mutex> lock(mu_);
    return max_concurrent_;
  }

 private:
  std::mutex mu_;
  std::deque<std::pair<FrameInput, Done>> pending_;
  int concurrent_ = 0, max_concurrent_ = 0;
};

v1::Frame Frame(uint64_t seq) {
  v1::Frame f;
  f.set_sequence(seq);
  return f;
}

// A flow whose results are collected; `accept_writes` false plays a stream that is gone.
struct Harness {
  explicit Harness(bool accept_writes = true, double max_fps = 0, std::shared_ptr<SharedRateLimiter> shared = nullptr)
      : accept(accept_writes) {
    Metrics::Counter *r = metrics.GetCounter("received", "r"), *d = metrics.GetCounter("dropped", "d"),
                     *l = metrics.GetCounter("limited", "l");
    flow = std::make_shared<FrameFlow>(
        processor,
        [this](v1::Result res) {
          std::lock_guard<std::mutex> lock(mu);
          results.push_back(std::move(res));
          return accept;
        },
        FrameFlow::Counters{{r}, {d}, {l}}, max_fps, std::move(shared));
  }
  std::vector<v1::Result> Results() {
    std::lock_guard<std::mutex> lock(mu);
    return results;
  }
  Metrics metrics;
  std::shared_ptr<FakeProcessor> processor = std::make_shared<FakeProcessor>();
  std::shared_ptr<FrameFlow> flow;
  std::mutex mu;
  std::vector<v1::Result> results;
  bool accept;
};

TEST(FrameFlow, OneFrameInFlightOneQueuedAndTheNewestWins) {
  Harness h;
  h.flow->OnFrame(Frame(1));  // in flight
  h.flow->OnFrame(Frame(2));  // queued
  h.flow->OnFrame(Frame(3));  // replaces 2: a drop
  h.flow->OnFrame(Frame(4));  // replaces 3: a drop
  EXPECT_EQ(h.processor->pending(), 1u);
  EXPECT_FALSE(h.flow->Idle());
  EXPECT_EQ(h.processor->Finish(), 1u);
  // Frame 1's result is being written: 4 waits until the write is done.
  EXPECT_EQ(h.processor->pending(), 0u);
  h.flow->OnResultWritten();
  EXPECT_EQ(h.processor->pending(), 1u);
  EXPECT_EQ(h.processor->Finish(), 4u);
  h.flow->OnResultWritten();
  EXPECT_TRUE(h.flow->Idle());

  const auto results = h.Results();
  ASSERT_EQ(results.size(), 2u);
  EXPECT_EQ(results[0].sequence(), 1u);
  EXPECT_EQ(results[1].sequence(), 4u);
  EXPECT_EQ(results[0].frames_received(), 4u);
  EXPECT_EQ(results[1].frames_dropped(), 2u);
  EXPECT_EQ(h.flow->frames_received(), 4u);
  EXPECT_EQ(h.flow->frames_dropped(), 2u);
  EXPECT_EQ(h.metrics.GetCounter("received", "r")->value(), 4);
  EXPECT_EQ(h.metrics.GetCounter("dropped", "d")->value(), 2);
  EXPECT_EQ(h.processor->max_concurrent(), 1);
}

TEST(FrameFlow, AFrameThatGoesBackwardsIsFlaggedAndTheSessionGoesOn) {
  Harness h;
  h.flow->OnFrame(Frame(5));
  h.processor->Finish();
  h.flow->OnResultWritten();
  h.flow->OnFrame(Frame(5));  // not greater than 5
  h.processor->Finish();
  h.flow->OnResultWritten();
  h.flow->OnFrame(Frame(6));  // greater than the last good one
  h.processor->Finish();
  h.flow->OnResultWritten();
  const auto results = h.Results();
  ASSERT_EQ(results.size(), 3u);
  EXPECT_EQ(results[0].status().code(), v1::FRAME_OK);
  EXPECT_EQ(results[1].status().code(), v1::FRAME_OUT_OF_ORDER);
  EXPECT_EQ(results[2].status().code(), v1::FRAME_OK);
}

TEST(FrameFlow, DetachDropsTheQueuedFrameAndLaterOnesButFinishesTheOneInFlight) {
  Harness h;
  h.flow->OnFrame(Frame(1));
  h.flow->OnFrame(Frame(2));
  bool idle = false;
  h.flow->NotifyWhenIdle([&] { idle = true; });
  h.flow->Detach();
  EXPECT_EQ(h.flow->frames_dropped(), 1u);  // frame 2, never processed
  h.flow->OnFrame(Frame(3));                // after the stream ended
  EXPECT_EQ(h.flow->frames_dropped(), 2u);
  EXPECT_FALSE(idle);
  EXPECT_EQ(h.processor->Finish(), 1u);
  h.flow->OnResultWritten();
  EXPECT_TRUE(idle);
  EXPECT_EQ(h.processor->pending(), 0u);
  EXPECT_EQ(h.Results().size(), 1u);
}

TEST(FrameFlow, AResultThatCannotBeWrittenMovesTheFlowOnAtOnce) {
  Harness h(/*accept_writes=*/false);  // the stream is gone: no OnResultWritten will come
  h.flow->OnFrame(Frame(1));
  h.flow->OnFrame(Frame(2));
  h.processor->Finish();                 // 1's result refused: 2 starts at once
  EXPECT_EQ(h.processor->pending(), 1u);
  h.processor->Finish();
  EXPECT_TRUE(h.flow->Idle());
}

TEST(FrameFlow, NotifyWhenIdleRunsAtOnceWhenIdle) {
  Harness h;
  int calls = 0;
  h.flow->NotifyWhenIdle([&] { ++calls; });
  EXPECT_EQ(calls, 1);
}

// Frames from one thread, results from another, as the transports and the workers do:
// every frame is either answered or counted as dropped, answers in order, never two at
// once.
TEST(FrameFlow, ConcurrentFramesAndResultsKeepTheirInvariants) {
  Harness h;
  std::atomic<bool> stop{false};
  std::thread finisher([&] {
    while (!stop || h.processor->pending() > 0) {
      if (h.processor->pending() > 0) {
        h.processor->Finish();
        h.flow->OnResultWritten();
      } else {
        std::this_thread::yield();
      }
    }
  });
  const int n = 5000;
  for (int i = 1; i <= n; ++i) h.flow->OnFrame(Frame(i));
  while (!h.flow->Idle()) std::this_thread::yield();
  stop = true;
  finisher.join();
  const auto results = h.Results();
  ASSERT_FALSE(results.empty());
  EXPECT_EQ(results.back().sequence(), static_cast<uint64_t>(n));  // the newest is always served
  for (size_t i = 1; i < results.size(); ++i) EXPECT_GT(results[i].sequence(), results[i - 1].sequence());
  EXPECT_EQ(h.flow->frames_dropped() + results.size(), static_cast<uint64_t>(n));
  EXPECT_EQ(h.processor->max_concurrent(), 1);
}

TEST(RateLimiter, AllowsItsBurstThenItsRateAndNeverSavesMoreThanTheBurst) {
  using namespace std::chrono_literals;
  RateLimiter limit(/*rate=*/10, /*burst=*/10);
  const auto t0 = RateLimiter::Clock::now();
  int taken = 0;
  for (int i = 0; i < 15; ++i) taken += limit.Take(t0);
  EXPECT_EQ(taken, 10);                // the burst
  EXPECT_FALSE(limit.Take(t0 + 50ms));  // half a token
  EXPECT_TRUE(limit.Take(t0 + 100ms));  // one token a tenth of a second
  EXPECT_FALSE(limit.Take(t0 + 100ms));
  // Ten seconds idle refill the bucket to its burst, not to a hundred.
  taken = 0;
  for (int i = 0; i < 50; ++i) taken += limit.Take(t0 + 10s);
  EXPECT_EQ(taken, 10);
  // A steady 30 fps camera under a 60 fps limit loses nothing.
  RateLimiter camera(60, 60);
  for (int i = 0; i < 300; ++i) EXPECT_TRUE(camera.Take(t0 + i * 33ms)) << i;
}

TEST(RateLimiter, NoRateMeansNoLimit) {
  RateLimiter none(0, 0);
  const auto t0 = RateLimiter::Clock::now();
  for (int i = 0; i < 1000; ++i) ASSERT_TRUE(none.Take(t0));
}

// Frames over the session's rate are dropped on arrival: counted as drops and as
// rate-limited, never processed, and the session goes on.
TEST(FrameFlow, FramesOverTheRateAreDroppedOnArrivalAndCounted) {
  Harness h(/*accept_writes=*/true, /*max_fps=*/1);  // a burst of one frame, one more a second
  for (int i = 1; i <= 10; ++i) h.flow->OnFrame(Frame(i));
  EXPECT_EQ(h.flow->frames_received(), 10u);
  EXPECT_EQ(h.flow->frames_rate_limited(), 9u);
  EXPECT_EQ(h.flow->frames_dropped(), 9u);
  EXPECT_EQ(h.metrics.GetCounter("limited", "l")->value(), 9);
  EXPECT_EQ(h.metrics.GetCounter("dropped", "d")->value(), 9);
  EXPECT_EQ(h.processor->Finish(), 1u);  // only the first was processed
  h.flow->OnResultWritten();
  EXPECT_TRUE(h.flow->Idle());
  ASSERT_EQ(h.Results().size(), 1u);
  EXPECT_EQ(h.Results()[0].frames_dropped(), 9u);
}

// Sessions of one token share its rate: three flows under a shared limit of 4 frames a
// second (a burst of 4) get 4 frames processed between them, whichever sends; a session
// over its own limit takes nothing of the token's.
TEST(FrameFlow, SessionsOfOneTokenShareItsRate) {
  auto token = std::make_shared<SharedRateLimiter>(4, 4);
  Harness a(true, 0, token), b(true, 0, token), c(true, /*max_fps=*/1, token);
  int processed = 0;
  for (int i = 1; i <= 3; ++i) {
    c.flow->OnFrame(Frame(i));  // c: its own burst of one, then over its own rate
  }
  EXPECT_EQ(c.flow->frames_rate_limited(), 2u);
  for (int i = 1; i <= 10; ++i) {
    a.flow->OnFrame(Frame(i));
    b.flow->OnFrame(Frame(i));
  }
  // c took one token of the four; a and b share the other three.
  EXPECT_EQ(a.flow->frames_rate_limited() + b.flow->frames_rate_limited(), 20u - 3u);
  for (Harness* h : {&a, &b, &c}) {
    while (h->processor->pending() > 0) {
      h->processor->Finish();
      h->flow->OnResultWritten();
      ++processed;
    }
  }
  EXPECT_EQ(processed, 4);
}

}  // namespace
}  // namespace vton::server
