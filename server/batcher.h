#pragma once

#include <pthread.h>
#include <sys/resource.h>
#include <unistd.h>
#include <time.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <exception>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/str_cat.h"

namespace vton::server {

// The dynamic batcher of one network (DESIGN.md "Serving shape"), as inference servers
// (Triton, TF Serving) do it: requests from any session queue up; a thread per model
// instance (Triton's instance count; one by default), which owns that instance, takes them in arrival order as soon as max_batch_size are waiting
// or the oldest has waited max_queue_delay_us, and runs them as one batch. Submit never
// blocks on the network, so neither a gRPC thread nor a session's worker waits for
// another session's batch. Each request's callback runs exactly once, on the batcher's
// thread, with its own row of the batch's answer or the batch's error: callbacks should
// only hand the answer on (to a session's worker), not compute.
struct BatcherOptions {
  std::string name = "network";  // for errors and metrics
  int max_batch_size = 8;
  int64_t max_queue_delay_us = 2000;
  // The batcher threads' nice value (0..19; higher yields the CPU sooner). On a CPU the
  // forward passes share the cores with the sessions' workers, whose tasks are short and
  // on every frame's path: a batcher that yields to them lets a frame's PnP or encoding
  // finish in its own time instead of a third of a core's.
  int nice = 0;
  absl::Status Validate() const {
    if (max_batch_size < 1 || max_queue_delay_us < 0) {
      return absl::InvalidArgumentError(absl::StrCat("batcher '", name, "': max_batch_size = ", max_batch_size,
                                                     " (must be >= 1), max_queue_delay_us = ", max_queue_delay_us,
                                                     " (must be >= 0)"));
    }
    if (nice < 0 || nice > 19) {
      return absl::InvalidArgumentError(absl::StrCat("batcher '", name, "': nice = ", nice, " (must be 0..19)"));
    }
    return absl::OkStatus();
  }
};

// What one batch was, for metrics: its size and how long its oldest request waited.
struct BatchStats {
  int size = 0;
  int64_t oldest_wait_us = 0;
  int64_t run_us = 0;  // wall time of the forward pass
  int64_t cpu_us = 0;  // the batcher thread's CPU time for it (wall minus preemption)
};

template <typename Request, typename Answer>
class DynamicBatcher {
 public:
  // run: the forward pass of one batch; it must return one answer per request, in order.
  using RunFn = std::function<absl::StatusOr<std::vector<Answer>>(std::vector<Request>&)>;
  using Callback = std::function<void(absl::StatusOr<Answer>)>;
  using StatsFn = std::function<void(const BatchStats&)>;

  // Checks the options (the error names the field and value) and starts the thread.
  static absl::StatusOr<std::unique_ptr<DynamicBatcher>> Create(const BatcherOptions& options, RunFn run,
                                                                StatsFn on_batch = nullptr) {
    std::vector<RunFn> one;
    one.push_back(std::move(run));
    return Create(options, std::move(one), std::move(on_batch));
  }
  // One thread per instance: runs[i] is the forward pass of instance i (each owns its
  // network); batches go to whichever instance is free.
  static absl::StatusOr<std::unique_ptr<DynamicBatcher>> Create(const BatcherOptions& options, std::vector<RunFn> runs,
                                                                StatsFn on_batch = nullptr) {
    if (absl::Status s = options.Validate(); !s.ok()) return s;
    if (runs.empty()) return absl::InvalidArgumentError(absl::StrCat("batcher '", options.name, "': no instance"));
    return std::unique_ptr<DynamicBatcher>(new DynamicBatcher(options, std::move(runs), std::move(on_batch)));
  }
  DynamicBatcher(const DynamicBatcher&) = delete;
  DynamicBatcher& operator=(const DynamicBatcher&) = delete;
  // Runs what is queued, then stops the thread.
  ~DynamicBatcher() { Stop(); }

  // Queues one request; `done` is called once with its answer. After Stop(), `done` is
  // called at once with UNAVAILABLE.
  void Submit(Request request, Callback done) {
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (!stopping_) {
        queue_.push_back({std::move(request), std::move(done), Clock::now()});
        cv_.notify_all();  // every instance re-checks (one may be waiting out a deadline)
        return;
      }
    }
    done(absl::UnavailableError(absl::StrCat("batcher '", options_.name, "' is stopped")));
  }

  // Runs every queued request (in batches), then ends the thread. Idempotent.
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
  const BatcherOptions& options() const { return options_; }

 private:
  DynamicBatcher(const BatcherOptions& options, std::vector<RunFn> runs, StatsFn on_batch)
      : options_(options), runs_(std::move(runs)), on_batch_(std::move(on_batch)) {
    for (size_t i = 0; i < runs_.size(); ++i) threads_.emplace_back([this, i] { Loop(i); });
  }
  using Clock = std::chrono::steady_clock;
  struct Pending {
    Request request;
    Callback done;
    Clock::time_point queued_at;
  };

  void Loop(size_t instance) {
    pthread_setname_np(pthread_self(), ("b-" + options_.name).substr(0, 15).c_str());  // for top -H
    // Per thread on Linux (a thread is a task), relative to the process's own nice (a
    // server started under `nice -n 10` stays below its workers too); raising nice needs
    // no privilege, so this cannot fail for want of one.
    if (options_.nice > 0) {
      const id_t tid = static_cast<id_t>(gettid());
      errno = 0;
      const int current = getpriority(PRIO_PROCESS, tid);
      if (errno == 0) setpriority(PRIO_PROCESS, tid, std::min(19, current + options_.nice));
    }
    for (;;) {
      std::vector<Pending> batch;
      {
        std::unique_lock<std::mutex> lock(mu_);
        cv_.wait(lock, [&] { return stopping_ || !queue_.empty(); });
        if (queue_.empty()) return;  // stopping, nothing left
        // Wait for a full batch until the oldest request's deadline (not when stopping).
        const auto deadline = queue_.front().queued_at + std::chrono::microseconds(options_.max_queue_delay_us);
        cv_.wait_until(lock, deadline, [&] {
          return stopping_ || static_cast<int>(queue_.size()) >= options_.max_batch_size;
        });
        if (queue_.empty()) continue;  // another instance took them
        const size_t n = std::min<size_t>(queue_.size(), static_cast<size_t>(options_.max_batch_size));
        for (size_t i = 0; i < n; ++i) {
          batch.push_back(std::move(queue_.front()));
          queue_.pop_front();
        }
      }
      RunBatch(batch, runs_[instance]);
    }
  }

  static int64_t ThreadCpuUs() {
    timespec t{};
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
    return static_cast<int64_t>(t.tv_sec) * 1000000 + t.tv_nsec / 1000;
  }

  void RunBatch(std::vector<Pending>& batch, const RunFn& run) {
    const auto start = Clock::now();
    const int64_t cpu_start = ThreadCpuUs();
    std::vector<Request> requests;
    requests.reserve(batch.size());
    for (Pending& p : batch) requests.push_back(std::move(p.request));
    absl::StatusOr<std::vector<Answer>> answers = absl::InternalError("not run");
    try {
      answers = run(requests);
    } catch (const std::exception& e) {  // a network's exception fails its batch, not the server
      answers = absl::InternalError(absl::StrCat("batcher '", options_.name, "': ", e.what()));
    }
    if (answers.ok() && answers->size() != batch.size()) {
      answers = absl::InternalError(absl::StrCat("batcher '", options_.name, "': ", answers->size(),
                                                 " answers for a batch of ", batch.size()));
    }
    if (on_batch_) {
      on_batch_({static_cast<int>(batch.size()),
                 std::chrono::duration_cast<std::chrono::microseconds>(start - batch.front().queued_at).count(),
                 std::chrono::duration_cast<std::chrono::microseconds>(Clock::now() - start).count(),
                 ThreadCpuUs() - cpu_start});
    }
    for (size_t i = 0; i < batch.size(); ++i) {
      if (answers.ok()) {
        batch[i].done(std::move((*answers)[i]));
      } else {
        batch[i].done(answers.status());
      }
    }
  }

  const BatcherOptions options_;
  const std::vector<RunFn> runs_;
  const StatsFn on_batch_;
  mutable std::mutex mu_;
  std::condition_variable cv_;
  std::deque<Pending> queue_;
  bool stopping_ = false;
  std::vector<std::thread> threads_;  // last: they start in the constructor and use the members above
};

}  // namespace vton::server
