// The server's one thread-and-queue primitive (server/work_queue.h), under the worker
// pool, the batchers and the render thread: order, batches, and the one stop behaviour
// (what was queued is taken, what comes after is given back, each item exactly once).
#include "server/work_queue.h"

#include <gtest/gtest.h>
#include <pthread.h>
#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <future>
#include <mutex>
#include <optional>
#include <set>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "server/worker_pool.h"

namespace vton::server {
namespace {

using namespace std::chrono_literals;

// Collects what the queue's threads take, one item or one batch at a time.
struct Taken {
  std::mutex mu;
  std::vector<int> items;
  std::vector<size_t> batch_sizes;
  void Add(const std::vector<WorkQueue<int>::Queued>& batch) {
    std::lock_guard<std::mutex> lock(mu);
    batch_sizes.push_back(batch.size());
    for (const auto& q : batch) items.push_back(q.item);
  }
};

TEST(WorkQueue, OneThreadTakesItemsInArrivalOrder) {
  Taken taken;
  {
    WorkQueue<int> q({"test-q", 1, 0}, [&](WorkQueue<int>& queue, int) {
      for (auto batch = queue.Take(); !batch.empty(); batch = queue.Take()) taken.Add(batch);
    });
    for (int i = 0; i < 1000; ++i) ASSERT_FALSE(q.Push(i).has_value());
  }  // the destructor stops: what was queued is taken first
  ASSERT_EQ(taken.items.size(), 1000u);
  for (int i = 0; i < 1000; ++i) EXPECT_EQ(taken.items[i], i);
  for (size_t n : taken.batch_sizes) EXPECT_EQ(n, 1u);  // Take() takes one by default
}

TEST(WorkQueue, ABatchIsTakenWhenFullOrWhenTheOldestHasWaitedTheDelay) {
  std::promise<std::vector<WorkQueue<int>::Queued>> first, second;
  std::atomic<int> round{0};
  WorkQueue<int> q({"test-q", 1, 0}, [&](WorkQueue<int>& queue, int) {
    for (;;) {
      auto batch = queue.Take(4, 50ms);
      if (batch.empty()) return;
      const int r = round++;
      if (r == 0) first.set_value(std::move(batch));
      if (r == 1) second.set_value(std::move(batch));
    }
  });
  // Four at once: one full batch (it does not wait out the delay; the test cannot tell
  // how long that took, only that the four came together).
  std::vector<int> four = {1, 2, 3, 4};
  for (int i : four) ASSERT_FALSE(q.Push(i));
  auto a = first.get_future().get();
  ASSERT_EQ(a.size(), 4u);
  for (size_t i = 0; i < 4; ++i) EXPECT_EQ(a[i].item, four[i]);
  // One alone: taken alone, and not before it has waited the delay.
  ASSERT_FALSE(q.Push(5));
  auto b = second.get_future().get();
  const auto taken_at = WorkQueue<int>::Clock::now();
  ASSERT_EQ(b.size(), 1u);
  EXPECT_EQ(b[0].item, 5);
  EXPECT_GE(taken_at - b[0].queued_at, 50ms);
}

TEST(WorkQueue, StopLetsTheThreadsTakeWhatIsQueuedAndGivesLaterItemsBack) {
  std::promise<void> gate_open;
  std::shared_future<void> gate = gate_open.get_future().share();
  std::atomic<bool> busy{false};
  Taken taken;
  WorkQueue<int> q({"test-q", 1, 0}, [&](WorkQueue<int>& queue, int) {
    for (auto batch = queue.Take(); !batch.empty(); batch = queue.Take()) {
      busy = true;
      gate.wait();  // the first item holds the thread until the test has stopped the queue
      taken.Add(batch);
    }
  });
  for (int i = 0; i < 10; ++i) ASSERT_FALSE(q.Push(i));
  while (!busy) std::this_thread::yield();
  std::thread stopper([&] { q.Stop(); });
  // Stop has begun once pushing is refused; what it refuses comes back whole.
  std::optional<int> back;
  size_t accepted_99 = 0;  // pushed before Stop began: queued, so taken
  while (!(back = q.Push(99))) {
    ++accepted_99;
    std::this_thread::yield();
  }
  EXPECT_EQ(*back, 99);
  gate_open.set_value();
  stopper.join();
  // Everything pushed before the stop was taken, in order; the refused ones (99) never.
  std::vector<int> expected;
  for (int i = 0; i < 10; ++i) expected.push_back(i);
  std::vector<int> got;
  for (int v : taken.items) {
    if (v != 99) got.push_back(v);
  }
  EXPECT_EQ(got, expected);
  EXPECT_EQ(static_cast<size_t>(std::count(taken.items.begin(), taken.items.end(), 99)), accepted_99);
  EXPECT_EQ(q.queued(), 0u);
  EXPECT_TRUE(q.Push(7).has_value());  // stopped for good
  q.Stop();                            // idempotent
}

TEST(WorkQueue, ItemsPushedWhileItStopsAreEachTakenOrGivenBackExactlyOnce) {
  // Each pusher pushes ids p * kStride + 0, 1, 2, ... until it has been refused 100 times.
  constexpr int kPushers = 4, kStride = 1 << 24;
  std::mutex mu;
  std::multiset<int> taken;
  WorkQueue<int> q({"test-q", 3, 0}, [&](WorkQueue<int>& queue, int) {
    for (auto batch = queue.Take(8, 100us); !batch.empty(); batch = queue.Take(8, 100us)) {
      std::lock_guard<std::mutex> lock(mu);
      for (const auto& x : batch) taken.insert(x.item);
    }
  });
  std::vector<std::vector<int>> refused(kPushers);
  std::vector<int> pushed(kPushers, 0);
  std::atomic<int> total{0};
  std::vector<std::thread> pushers;
  for (int p = 0; p < kPushers; ++p) {
    pushers.emplace_back([&, p] {
      for (int i = 0; refused[p].size() < 100 && i < kStride; ++i) {
        if (auto back = q.Push(p * kStride + i)) refused[p].push_back(*back);
        pushed[p] = i + 1;
        ++total;
      }
    });
  }
  while (total < 20000) std::this_thread::yield();
  q.Stop();
  for (auto& t : pushers) t.join();
  std::multiset<int> all = taken;
  for (const auto& r : refused) all.insert(r.begin(), r.end());
  size_t expected = 0;
  for (int p = 0; p < kPushers; ++p) {
    expected += pushed[p];
    for (int i = 0; i < pushed[p]; ++i) ASSERT_EQ(all.count(p * kStride + i), 1u) << "pusher " << p << ", item " << i;
  }
  EXPECT_EQ(all.size(), expected);
  EXPECT_GE(taken.size(), 20000u);  // pushed (and counted) before the stop began: queued, so taken
}

TEST(WorkQueue, ItsThreadsAreNamedAndNiced) {
  errno = 0;
  const int process_nice = getpriority(PRIO_PROCESS, 0);
  ASSERT_EQ(errno, 0);
  std::mutex mu;
  std::vector<std::string> names;
  std::vector<int> nices;
  std::set<int> indices;
  {
    WorkQueue<int> q({"a-very-long-thread-name", 2, 3}, [&](WorkQueue<int>&, int i) {
      char name[32] = {};
      pthread_getname_np(pthread_self(), name, sizeof(name));
      const int nice = getpriority(PRIO_PROCESS, static_cast<id_t>(gettid()));
      std::lock_guard<std::mutex> lock(mu);
      names.push_back(name);
      nices.push_back(nice);
      indices.insert(i);
    });
  }
  EXPECT_EQ(indices, (std::set<int>{0, 1}));
  for (const auto& n : names) EXPECT_EQ(n, "a-very-long-thr");  // 15 characters kept
  for (int n : nices) EXPECT_EQ(n, std::min(19, process_nice + 3));
}

// The worker pool follows the queue's stop: what was posted runs, a later task does not.
TEST(WorkerPool, RunsWhatWasPostedAndRefusesTasksAfterStop) {
  std::atomic<int> ran{0};
  WorkerPool pool(2);
  EXPECT_EQ(pool.size(), 2);
  for (int i = 0; i < 100; ++i) ASSERT_TRUE(pool.Post([&] { ++ran; }));
  ASSERT_TRUE(pool.Post([] { throw std::runtime_error("a task that throws"); }));
  pool.Stop();
  EXPECT_EQ(ran, 100);  // the throwing task did not take the pool down
  EXPECT_FALSE(pool.Post([&] { ++ran; }));
  EXPECT_EQ(ran, 100);
}

}  // namespace
}  // namespace vton::server
