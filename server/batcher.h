#pragma once

#include <time.h>

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <exception>
#include <functional>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/str_cat.h"
#include "server/work_queue.h"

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
  // called at once, on the caller's thread, with UNAVAILABLE (WorkQueue's stop).
  void Submit(Request request, Callback done) {
    if (auto refused = queue_.Push({std::move(request), std::move(done)})) {
      refused->done(absl::UnavailableError(absl::StrCat("batcher '", options_.name, "' is stopped")));
    }
  }

  // Runs every queued request (in batches), then ends the threads. Idempotent.
  void Stop() { queue_.Stop(); }

  size_t queued() const { return queue_.queued(); }
  const BatcherOptions& options() const { return options_; }

 private:
  DynamicBatcher(const BatcherOptions& options, std::vector<RunFn> runs, StatsFn on_batch)
      : options_(options),
        runs_(std::move(runs)),
        on_batch_(std::move(on_batch)),
        queue_({"b-" + options.name, static_cast<int>(runs_.size()), options.nice}, [this](WorkQueue<Pending>& q, int i) { Loop(q, i); }) {}
  using Clock = std::chrono::steady_clock;
  struct Pending {
    Request request;
    Callback done;
  };
  using Batch = std::vector<typename WorkQueue<Pending>::Queued>;

  // Thread `instance`: batches as soon as max_batch_size wait or the oldest has waited
  // max_queue_delay_us (WorkQueue::Take), until the queue is stopped and drained.
  void Loop(WorkQueue<Pending>& queue, int instance) {
    for (;;) {
      Batch batch = queue.Take(static_cast<size_t>(options_.max_batch_size),
                               std::chrono::microseconds(options_.max_queue_delay_us));
      if (batch.empty()) return;
      RunBatch(batch, runs_[static_cast<size_t>(instance)]);
    }
  }

  static int64_t ThreadCpuUs() {
    timespec t{};
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
    return static_cast<int64_t>(t.tv_sec) * 1000000 + t.tv_nsec / 1000;
  }

  void RunBatch(Batch& batch, const RunFn& run) {
    const auto start = Clock::now();
    const int64_t cpu_start = ThreadCpuUs();
    std::vector<Request> requests;
    requests.reserve(batch.size());
    for (auto& p : batch) requests.push_back(std::move(p.item.request));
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
        batch[i].item.done(std::move((*answers)[i]));
      } else {
        batch[i].item.done(answers.status());
      }
    }
  }

  const BatcherOptions options_;
  const std::vector<RunFn> runs_;
  const StatsFn on_batch_;
  WorkQueue<Pending> queue_;  // last: its threads start in the constructor and use the members above
};

}  // namespace vton::server
