// The transport-independent Session and SessionManager under concurrency, without gRPC
// (so that ThreadSanitizer sees every synchronisation: the tsan preset runs this): frames
// from one thread per session, results from a worker pool, writes completed on another
// thread as a transport's completion queue does, the idle reaper, the config timeout and
// the drain racing with all of it. The real Engine (the shipped models) only provides the
// catalog; frames go to a fake processor.
#include "server/session.h"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <deque>
#include <mutex>
#include <thread>

#include "server/engine.h"
#include "server/session_manager.h"
#include "server/worker_pool.h"
#include "tests/server/fake_transport.h"
#include "tests/server/shipped_engine.h"

namespace vton::server {
namespace {

using testing::FakeTransport;

using namespace std::chrono_literals;

// Answers each frame from a worker pool after a short sleep (the work), in order.
class PoolProcessor : public FrameProcessor {
 public:
  explicit PoolProcessor(WorkerPool* pool) : pool_(pool) {}
  void Process(FrameInput input, Done done) override {
    const bool posted = pool_->Post([input = std::move(input), done = std::move(done)] {
      std::this_thread::sleep_for(200us);
      v1::Result r;
      r.set_sequence(input.frame.sequence());
      r.mutable_status()->set_code(input.previous_sequence ? v1::FRAME_OUT_OF_ORDER : v1::FRAME_OK);
      done(std::move(r));
    });
    EXPECT_TRUE(posted) << "the pool stopped while a session still sent frames";
  }

 private:
  WorkerPool* const pool_;
};

Engine* TestEngine() {
  static std::unique_ptr<Engine> engine = [] {
    static Metrics metrics;
    auto e = Engine::Create(testing::ShippedEngineOptions(), &metrics);
    EXPECT_TRUE(e.ok()) << e.status();
    return e.ok() ? std::move(*e) : nullptr;
  }();
  return engine.get();
}

v1::ClientMessage Config() {
  v1::ClientMessage m;
  m.mutable_config()->set_frame_width(640);
  m.mutable_config()->set_frame_height(480);
  m.mutable_config()->set_horizontal_fov_deg(60);
  return m;
}

v1::ClientMessage FrameMessage(uint64_t seq) {
  v1::ClientMessage m;
  m.mutable_frame()->set_sequence(seq);
  m.mutable_frame()->set_jpeg("not decoded: the fake processor answers");
  return m;
}

struct Harness {
  explicit Harness(ServiceOptions o = {})
      : registry(),
        metrics(&registry),
        manager(TestEngine(), &metrics, std::move(o),
                [this](const SessionSetup&) { return std::make_shared<PoolProcessor>(&pool); }) {}
  // Opens a stream on its transport.
  std::shared_ptr<Session> Open(FakeTransport* t) {
    auto s = manager.Open(Transport::kGrpc, "ipv4:127.0.0.1:5000", t, std::nullopt);
    t->Attach(s);
    return s;
  }
  // `n` streams, each on a transport of its own.
  struct Streams {
    std::vector<std::unique_ptr<FakeTransport>> transports;
    std::vector<std::shared_ptr<Session>> open;
  };
  Streams& OpenStreams(int n) {
    for (int i = 0; i < n; ++i) {
      streams.transports.push_back(std::make_unique<FakeTransport>());
      streams.open.push_back(Open(streams.transports.back().get()));
    }
    return streams;
  }
  Metrics registry;
  ServerMetrics metrics;
  WorkerPool pool{2};
  SessionManager manager;
  Streams streams;  // destroyed first: the sessions end before the manager goes
};

// Eight sessions at once, each fed by its own thread as fast as it can: every frame is
// answered or counted dropped, results in order, every session ends OK and unregisters.
TEST(Session, ConcurrentSessionsAnswerEveryFrameOrCountItAndEndCleanly) {
  ServiceOptions o;
  o.max_fps = 0;  // the flow policy alone: no frame is over a rate
  Harness h(o);
  const int sessions = 8, frames = 300;
  auto& [transports, open] = h.OpenStreams(sessions);
  std::vector<std::thread> feeders;
  for (int i = 0; i < sessions; ++i) {
    feeders.emplace_back([&, i] {
      ASSERT_TRUE(open[i]->OnMessage(Config()));
      for (int f = 1; f <= frames; ++f) ASSERT_TRUE(open[i]->OnMessage(FrameMessage(f)));
      open[i]->OnReadsDone();
    });
  }
  for (auto& t : feeders) t.join();
  for (int i = 0; i < sessions; ++i) {
    EXPECT_TRUE(transports[i]->WaitEnd().ok()) << "session " << i;
    EXPECT_TRUE(transports[i]->accepted());
    const auto results = transports[i]->results();
    ASSERT_FALSE(results.empty());
    for (size_t r = 1; r < results.size(); ++r) EXPECT_GT(results[r].sequence(), results[r - 1].sequence());
    EXPECT_EQ(results.back().sequence(), static_cast<uint64_t>(frames));  // the newest is always served
    EXPECT_EQ(results.back().frames_dropped() + results.size(), static_cast<uint64_t>(frames));
  }
  open.clear();
  EXPECT_TRUE(h.manager.WaitForSessions(5s));
  EXPECT_EQ(h.manager.sessions(), 0);
}

// The drain ends every open session (UNAVAILABLE) while their frames are in flight and
// their feeders still send; nothing is left registered.
TEST(Session, DrainWhileFramesAreInFlightEndsEverySession) {
  Harness h;
  const int sessions = 6;
  auto& [transports, open] = h.OpenStreams(sessions);
  for (auto& session : open) ASSERT_TRUE(session->OnMessage(Config()));
  std::atomic<bool> stop{false};
  std::vector<std::thread> feeders;
  for (int i = 0; i < sessions; ++i) {
    feeders.emplace_back([&, i] {
      for (uint64_t f = 1; !stop && open[i]->OnMessage(FrameMessage(f)); ++f) {
      }
    });
  }
  std::this_thread::sleep_for(50ms);
  h.manager.BeginDrain();
  for (int i = 0; i < sessions; ++i) {
    const absl::Status st = transports[i]->WaitEnd();
    EXPECT_EQ(st.code(), absl::StatusCode::kUnavailable) << st;
  }
  stop = true;
  for (auto& t : feeders) t.join();
  open.clear();
  EXPECT_TRUE(h.manager.WaitForSessions(5s));
  // After the drain a new stream is refused at once.
  FakeTransport late;
  auto s = h.Open(&late);
  EXPECT_EQ(late.WaitEnd().code(), absl::StatusCode::kUnavailable);
}

// Configs arriving just as the reaper ends their streams for the config timeout: each
// stream either is accepted and served, or ends with DEADLINE_EXCEEDED; none is both, and
// none is left registered.
TEST(Session, ALateConfigRacingTheConfigTimeoutIsEitherAcceptedOrRefused) {
  ServiceOptions o;
  o.config_timeout_s = 0.1;  // the reaper's 100 ms tick
  o.max_sessions = 64;
  Harness h(o);
  const int streams = 24;
  auto& [transports, open] = h.OpenStreams(streams);
  std::vector<std::thread> late;
  for (int i = 0; i < streams; ++i) {
    late.emplace_back([&, i] {
      std::this_thread::sleep_for(std::chrono::milliseconds(60 + 8 * i));  // around the deadline
      if (open[i]->OnMessage(Config())) {
        open[i]->OnMessage(FrameMessage(1));
        open[i]->OnReadsDone();
      }
    });
  }
  for (auto& t : late) t.join();
  int accepted = 0, expired = 0;
  for (int i = 0; i < streams; ++i) {
    const absl::Status st = transports[i]->WaitEnd();
    if (st.ok()) {
      ++accepted;
      EXPECT_TRUE(transports[i]->accepted());
      EXPECT_EQ(transports[i]->results().size(), 1u);
    } else {
      ++expired;
      EXPECT_EQ(st.code(), absl::StatusCode::kDeadlineExceeded) << st;
      EXPECT_TRUE(transports[i]->results().empty());
    }
  }
  EXPECT_EQ(accepted + expired, streams);
  open.clear();
  EXPECT_TRUE(h.manager.WaitForSessions(5s));
}

}  // namespace
}  // namespace vton::server
