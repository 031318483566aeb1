#pragma once

#include <pthread.h>

#include <algorithm>
#include <cstdio>
#include <exception>
#include <condition_variable>
#include <deque>
#include <functional>
#include <mutex>
#include <thread>
#include <vector>

namespace vton::server {

// A fixed pool of threads running posted tasks in arrival order: the sessions' CPU
// work (JPEG decode, crops, PnP, filters, encoding) runs here, never on gRPC's threads
// or a batcher's. Post never blocks. Stop() runs what is queued and joins.
class WorkerPool {
 public:
  explicit WorkerPool(int threads) {
    for (int i = 0; i < std::max(1, threads); ++i) threads_.emplace_back([this] { Loop(); });
  }
  WorkerPool(const WorkerPool&) = delete;
  WorkerPool& operator=(const WorkerPool&) = delete;
  ~WorkerPool() { Stop(); }

  // After Stop() the task runs at once on the caller's thread (nothing is lost).
  void Post(std::function<void()> task) {
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (!stopping_) {
        tasks_.push_back(std::move(task));
        cv_.notify_one();
        return;
      }
    }
    Run(task);
  }
  size_t queued() const {
    std::lock_guard<std::mutex> lock(mu_);
    return tasks_.size();
  }
  int size() const { return static_cast<int>(threads_.size()); }
  void Stop() {
    {
      std::lock_guard<std::mutex> lock(mu_);
      stopping_ = true;
    }
    cv_.notify_all();
    for (auto& t : threads_) {
      if (t.joinable()) t.join();
    }
  }

 private:
  void Loop() {
    pthread_setname_np(pthread_self(), "vton-worker");  // for top -H
    for (;;) {
      std::function<void()> task;
      {
        std::unique_lock<std::mutex> lock(mu_);
        cv_.wait(lock, [&] { return stopping_ || !tasks_.empty(); });
        if (tasks_.empty()) return;
        task = std::move(tasks_.front());
        tasks_.pop_front();
      }
      Run(task);
    }
  }
  // A task's exception must not end the process: tasks catch their own errors (a session
  // turns them into FRAME_INTERNAL_ERROR); this is the last line.
  static void Run(const std::function<void()>& task) {
    try {
      task();
    } catch (const std::exception& e) {
      std::fprintf(stderr, "vton-server: a worker task threw: %s\n", e.what());
    }
  }
  mutable std::mutex mu_;
  std::condition_variable cv_;
  std::deque<std::function<void()>> tasks_;
  bool stopping_ = false;
  std::vector<std::thread> threads_;
};

}  // namespace vton::server
