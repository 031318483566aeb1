#pragma once

#include <cstdio>
#include <exception>
#include <functional>
#include <utility>

#include "server/work_queue.h"

namespace vton::server {

// A fixed pool of threads running posted tasks in arrival order: the sessions' CPU
// work (JPEG decode, crops, PnP, filters, encoding) runs here, never on gRPC's threads
// or a batcher's. Post never blocks. Stop() runs what is queued and joins; a task posted
// after it is refused (WorkQueue's stop): Post returns false and the caller answers
// whatever the task was for.
class WorkerPool {
  using Queue = WorkQueue<std::function<void()>>;

 public:
  explicit WorkerPool(int threads) : queue_({"vton-worker", threads, 0}, [](Queue& q, int) { Loop(q); }) {}
  WorkerPool(const WorkerPool&) = delete;
  WorkerPool& operator=(const WorkerPool&) = delete;
  ~WorkerPool() { Stop(); }

  // Queues the task; false when the pool is stopped (the task is not run).
  [[nodiscard]] bool Post(std::function<void()> task) { return !queue_.Push(std::move(task)); }
  size_t queued() const { return queue_.queued(); }
  int size() const { return queue_.threads(); }
  void Stop() { queue_.Stop(); }

 private:
  static void Loop(Queue& queue) {
    for (;;) {
      auto tasks = queue.Take();
      if (tasks.empty()) return;
      Run(tasks.front().item);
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
  Queue queue_;
};

}  // namespace vton::server
