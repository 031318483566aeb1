// The dynamic batcher on its own (server/batcher.h): full batches go at once, a lone
// request goes after the queue delay, every request gets its own answer exactly once,
// a failed batch fails each of its requests, and Stop() runs what is queued.
#include "server/batcher.h"

#include <gtest/gtest.h>

#include <atomic>
#include <future>
#include <map>
#include <mutex>
#include <thread>
#include <vector>

namespace vton::server {
namespace {

using IntBatcher = DynamicBatcher<int, int>;

// Records the batch sizes the batcher ran.
struct Recorder {
  std::mutex mu;
  std::vector<int> sizes;
  IntBatcher::StatsFn Fn() {
    return [this](const BatchStats& s) {
      std::lock_guard<std::mutex> lock(mu);
      sizes.push_back(s.size);
    };
  }
};

IntBatcher::RunFn Doubler() {
  return [](std::vector<int>& rows) -> absl::StatusOr<std::vector<int>> {
    std::vector<int> out;
    for (int r : rows) out.push_back(2 * r);
    return out;
  };
}

// Blocks until `n` callbacks have run (or a generous bound passes: a hang fails).
class Latch {
 public:
  explicit Latch(int n) : left_(n) {}
  void CountDown() {
    std::lock_guard<std::mutex> lock(mu_);
    if (--left_ == 0) cv_.notify_all();
  }
  bool Wait() {
    std::unique_lock<std::mutex> lock(mu_);
    return cv_.wait_for(lock, std::chrono::seconds(30), [&] { return left_ <= 0; });
  }

 private:
  std::mutex mu_;
  std::condition_variable cv_;
  int left_;
};

TEST(DynamicBatcher, AFullBatchRunsWithoutWaitingForTheDelay) {
  Recorder rec;
  // A queue delay of a minute: only a full batch can make this finish in time.
  auto b = IntBatcher::Create({"test", 4, 60'000'000}, Doubler(), rec.Fn());
  ASSERT_TRUE(b.ok()) << b.status();
  Latch latch(4);
  std::map<int, int> answers;
  std::mutex mu;
  std::vector<std::thread> threads;
  for (int i = 0; i < 4; ++i) {
    threads.emplace_back([&, i] {
      (*b)->Submit(i, [&, i](absl::StatusOr<int> a) {
        ASSERT_TRUE(a.ok()) << a.status();
        std::lock_guard<std::mutex> lock(mu);
        answers[i] = *a;
        latch.CountDown();
      });
    });
  }
  for (auto& t : threads) t.join();
  ASSERT_TRUE(latch.Wait()) << "a full batch did not run";
  for (int i = 0; i < 4; ++i) EXPECT_EQ(answers[i], 2 * i) << "request " << i << " got another row's answer";
  std::lock_guard<std::mutex> lock(rec.mu);
  EXPECT_EQ(rec.sizes, std::vector<int>{4});
}

TEST(DynamicBatcher, ALoneRequestRunsAfterTheQueueDelay) {
  Recorder rec;
  auto b = IntBatcher::Create({"test", 8, 1000}, Doubler(), rec.Fn());
  ASSERT_TRUE(b.ok());
  std::promise<int> got;
  (*b)->Submit(21, [&](absl::StatusOr<int> a) { got.set_value(a.ok() ? *a : -1); });
  auto f = got.get_future();
  ASSERT_EQ(f.wait_for(std::chrono::seconds(30)), std::future_status::ready) << "a lone request never ran";
  EXPECT_EQ(f.get(), 42);
  std::lock_guard<std::mutex> lock(rec.mu);
  EXPECT_EQ(rec.sizes, std::vector<int>{1});
}

TEST(DynamicBatcher, AFailedBatchFailsEachOfItsRequestsAndTheNextBatchRuns) {
  std::atomic<int> calls{0};
  auto b = IntBatcher::Create({"detector", 2, 60'000'000}, [&](std::vector<int>& rows) -> absl::StatusOr<std::vector<int>> {
    if (calls++ == 0) return absl::InternalError("forward pass failed");
    return std::vector<int>(rows.size(), 7);
  });
  ASSERT_TRUE(b.ok());
  Latch latch(4);
  std::vector<absl::Status> statuses(4);
  for (int i = 0; i < 4; ++i) {
    (*b)->Submit(i, [&, i](absl::StatusOr<int> a) {
      statuses[i] = a.status();
      latch.CountDown();
    });
  }
  ASSERT_TRUE(latch.Wait());
  EXPECT_EQ(statuses[0].code(), absl::StatusCode::kInternal);
  EXPECT_EQ(statuses[1].code(), absl::StatusCode::kInternal);
  EXPECT_TRUE(statuses[2].ok());
  EXPECT_TRUE(statuses[3].ok());
}

TEST(DynamicBatcher, AWrongNumberOfAnswersIsAnErrorForTheBatch) {
  auto b = IntBatcher::Create({"classifier", 1, 0},
                              [](std::vector<int>&) -> absl::StatusOr<std::vector<int>> { return std::vector<int>{}; });
  ASSERT_TRUE(b.ok());
  std::promise<absl::Status> got;
  (*b)->Submit(1, [&](absl::StatusOr<int> a) { got.set_value(a.status()); });
  const absl::Status s = got.get_future().get();
  EXPECT_EQ(s.code(), absl::StatusCode::kInternal);
  EXPECT_NE(s.message().find("0 answers for a batch of 1"), std::string::npos) << s;
}

TEST(DynamicBatcher, StopRunsWhatIsQueuedAndRefusesWhatComesAfter) {
  Recorder rec;
  auto b = IntBatcher::Create({"test", 100, 60'000'000}, Doubler(), rec.Fn());
  ASSERT_TRUE(b.ok());
  std::atomic<int> answered{0};
  for (int i = 0; i < 5; ++i) {
    (*b)->Submit(i, [&](absl::StatusOr<int> a) { answered += a.ok(); });
  }
  (*b)->Stop();  // the minute-long delay must not hold it up
  EXPECT_EQ(answered.load(), 5);
  absl::Status late;
  (*b)->Submit(9, [&](absl::StatusOr<int> a) { late = a.status(); });
  EXPECT_EQ(late.code(), absl::StatusCode::kUnavailable);
  EXPECT_NE(late.message().find("'test' is stopped"), std::string::npos);
}

TEST(DynamicBatcher, ManySubmittersEachGetTheirOwnAnswerOnceInBatchesOfAtMostTheMaximum) {
  Recorder rec;
  auto b = IntBatcher::Create({"test", 8, 200}, Doubler(), rec.Fn());
  ASSERT_TRUE(b.ok());
  constexpr int kThreads = 8, kEach = 200;
  std::vector<std::atomic<int>> seen(kThreads * kEach);
  std::atomic<int> wrong{0};
  Latch latch(kThreads * kEach);
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([&, t] {
      for (int i = 0; i < kEach; ++i) {
        const int id = t * kEach + i;
        (*b)->Submit(id, [&, id](absl::StatusOr<int> a) {
          if (!a.ok() || *a != 2 * id) ++wrong;
          ++seen[id];
          latch.CountDown();
        });
      }
    });
  }
  for (auto& th : threads) th.join();
  ASSERT_TRUE(latch.Wait());
  EXPECT_EQ(wrong.load(), 0);
  for (int id = 0; id < kThreads * kEach; ++id) ASSERT_EQ(seen[id].load(), 1) << "request " << id;
  std::lock_guard<std::mutex> lock(rec.mu);
  int total = 0;
  for (int s : rec.sizes) {
    EXPECT_GE(s, 1);
    EXPECT_LE(s, 8);
    total += s;
  }
  EXPECT_EQ(total, kThreads * kEach);
}

TEST(DynamicBatcher, BadOptionsNameTheFieldAndValue) {
  auto b = IntBatcher::Create({"keypointloc", 0, 100}, Doubler());
  ASSERT_FALSE(b.ok());
  EXPECT_NE(b.status().message().find("max_batch_size = 0"), std::string::npos) << b.status();
  auto c = IntBatcher::Create({"keypointloc", 4, -5}, Doubler());
  EXPECT_NE(c.status().message().find("max_queue_delay_us = -5"), std::string::npos) << c.status();
}

}  // namespace
}  // namespace vton::server

namespace vton::server {
namespace {

// Two instances (each its own forward pass and thread) share one queue: while one runs a
// slow batch the other takes the next, so both run, at the same time, and every request
// still gets its own answer once.
TEST(DynamicBatcher, InstancesShareTheQueueAndRunAtOnce) {
  std::mutex mu;
  std::map<int, int> batches_by_instance;
  std::atomic<int> running{0}, most_at_once{0};
  std::vector<IntBatcher::RunFn> runs;
  for (int instance = 0; instance < 2; ++instance) {
    runs.push_back([&, instance](std::vector<int>& rows) -> absl::StatusOr<std::vector<int>> {
      const int now = ++running;
      int seen = most_at_once.load();
      while (now > seen && !most_at_once.compare_exchange_weak(seen, now)) {
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
      --running;
      {
        std::lock_guard<std::mutex> lock(mu);
        ++batches_by_instance[instance];
      }
      std::vector<int> out;
      for (int r : rows) out.push_back(2 * r);
      return out;
    });
  }
  auto b = IntBatcher::Create({"kpl", 2, 0}, std::move(runs));
  ASSERT_TRUE(b.ok()) << b.status();
  Latch latch(20);
  std::vector<int> answers(20, -1);
  for (int i = 0; i < 20; ++i) {
    (*b)->Submit(i, [&, i](absl::StatusOr<int> a) {
      answers[i] = a.ok() ? *a : -2;
      latch.CountDown();
    });
  }
  ASSERT_TRUE(latch.Wait());
  for (int i = 0; i < 20; ++i) EXPECT_EQ(answers[i], 2 * i);
  EXPECT_EQ(most_at_once.load(), 2);
  EXPECT_GT(batches_by_instance[0], 0);
  EXPECT_GT(batches_by_instance[1], 0);
  EXPECT_FALSE(IntBatcher::Create({"none", 2, 0}, std::vector<IntBatcher::RunFn>{}).ok());
}

}  // namespace
}  // namespace vton::server
