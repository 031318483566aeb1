#pragma once

#include <pthread.h>
#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <condition_variable>
#include <cstddef>
#include <deque>
#include <functional>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <utility>
#include <vector>

namespace vton::server {

// The server's one thread-and-queue primitive, under the worker pool (worker_pool.h),
// each network's dynamic batcher (batcher.h) and the render thread (render_thread.h):
// items pushed from any thread, taken in arrival order by a fixed set of threads that
// the queue starts and owns. Each thread runs body(queue, i) (i = 0 .. threads - 1),
// which takes items with queue.Take() until Take() says the queue is stopped and empty.
//
// Stop, the same for every user: Push() refuses from then on (the item comes back to
// the caller, who answers it, UNAVAILABLE for a request with a callback, on its own
// thread); the threads take everything queued before it; then they are joined. So an
// item pushed concurrently with Stop is either taken by a thread or given back, never
// both and never neither. Thread-safe.
struct WorkQueueOptions {
  std::string thread_name = "vton-queue";  // for top -H (15 characters are kept)
  int threads = 1;                         // at least one
  // The threads' nice value, added to the process's (0..19; higher yields the CPU sooner).
  int nice = 0;
};

template <typename Item>
class WorkQueue {
 public:
  using Clock = std::chrono::steady_clock;
  struct Queued {
    Item item;
    Clock::time_point queued_at;
  };

  using Body = std::function<void(WorkQueue& queue, int thread)>;
  // Starts the threads; body(*this, i) runs on thread i until it returns.
  WorkQueue(const WorkQueueOptions& options, Body body) : options_(options) {
    const int n = std::max(1, options.threads);
    for (int i = 0; i < n; ++i) {
      threads_.emplace_back([this, i, body] {
        SetUpThread();
        body(*this, i);
      });
    }
  }
  WorkQueue(const WorkQueue&) = delete;
  WorkQueue& operator=(const WorkQueue&) = delete;
  ~WorkQueue() { Stop(); }

  // Queues `item`. Returns nothing when queued, or the item itself when the queue is
  // stopped (the caller answers it).
  std::optional<Item> Push(Item item) {
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (!stopping_) {
        queue_.push_back({std::move(item), Clock::now()});
        cv_.notify_all();  // every thread re-checks (one may be waiting out a batch's deadline)
        return std::nullopt;
      }
    }
    return std::optional<Item>(std::move(item));
  }

  // For the queue's threads: waits for an item, then, while fewer than max_items wait and
  // the queue is not stopping, until the oldest has waited max_delay; takes up to
  // max_items in arrival order. Empty: the queue is stopped and drained (the thread
  // should return).
  std::vector<Queued> Take(size_t max_items = 1, std::chrono::microseconds max_delay = {}) {
    max_items = std::max<size_t>(1, max_items);
    std::unique_lock<std::mutex> lock(mu_);
    for (;;) {
      cv_.wait(lock, [&] { return stopping_ || !queue_.empty(); });
      if (queue_.empty()) return {};  // stopping, nothing left
      if (max_items > 1 && max_delay.count() > 0) {
        const auto deadline = queue_.front().queued_at + max_delay;
        cv_.wait_until(lock, deadline, [&] { return stopping_ || queue_.size() >= max_items; });
        if (queue_.empty()) continue;  // another thread took them
      }
      std::vector<Queued> taken;
      const size_t n = std::min(queue_.size(), max_items);
      taken.reserve(n);
      for (size_t i = 0; i < n; ++i) {
        taken.push_back(std::move(queue_.front()));
        queue_.pop_front();
      }
      return taken;
    }
  }

  // Refuses new items, lets the threads take what is queued, and joins them. Idempotent;
  // not from one of the queue's own threads.
  void Stop() {
    {
      std::lock_guard<std::mutex> lock(mu_);
      stopping_ = true;
      cv_.notify_all();
    }
    for (auto& t : threads_) {
      if (t.joinable()) t.join();
    }
  }

  size_t queued() const {
    std::lock_guard<std::mutex> lock(mu_);
    return queue_.size();
  }
  int threads() const { return static_cast<int>(threads_.size()); }

 private:
  void SetUpThread() const {
    pthread_setname_np(pthread_self(), options_.thread_name.substr(0, 15).c_str());
    // Per thread on Linux (a thread is a task), relative to the process's own nice (a
    // server started under `nice -n 10` stays below its workers too); raising nice needs
    // no privilege, so this cannot fail for want of one.
    if (options_.nice > 0) {
      const id_t tid = static_cast<id_t>(gettid());
      errno = 0;
      const int current = getpriority(PRIO_PROCESS, tid);
      if (errno == 0) setpriority(PRIO_PROCESS, tid, std::min(19, current + options_.nice));
    }
  }

  const WorkQueueOptions options_;
  mutable std::mutex mu_;
  std::condition_variable cv_;
  std::deque<Queued> queue_;
  bool stopping_ = false;
  std::vector<std::thread> threads_;  // last: they start in the constructor and use the members above
};

}  // namespace vton::server
