#pragma once

// A SessionTransport for tests and the fuzzer, without a network: writes complete on its
// own thread, a little later, as gRPC's completion queue completes them; it records what
// was written and how the stream ended (server/session.h's transport contract).
#include <chrono>
#include <condition_variable>
#include <deque>
#include <memory>
#include <mutex>
#include <thread>
#include <vector>

#include "server/session.h"

namespace vton::server::testing {

// A transport whose writes complete on its own thread, later, as gRPC's do; it records
// what was written and how the stream ended.
class FakeTransport : public SessionTransport {
 public:
  FakeTransport() : thread_([this] { Loop(); }) {}
  ~FakeTransport() override {
    {
      std::lock_guard<std::mutex> l(mu_);
      stop_ = true;
    }
    cv_.notify_all();
    thread_.join();
  }
  void Attach(std::shared_ptr<Session> s) {
    std::lock_guard<std::mutex> l(mu_);
    session_ = std::move(s);
    cv_.notify_all();
  }
  void WriteMessage(const v1::ServerMessage* m) override {
    std::lock_guard<std::mutex> l(mu_);
    if (m->has_result()) results_.push_back(m->result());
    if (m->has_accepted()) accepted_ = true;
    pending_.push_back(Event::kWrite);
    cv_.notify_all();
  }
  void EndStream(const absl::Status& status) override {
    std::lock_guard<std::mutex> l(mu_);
    status_ = status;
    pending_.push_back(Event::kEnd);
    cv_.notify_all();
  }
  // Until the stream is gone; its status (UNKNOWN "did not end" after `timeout`).
  absl::Status WaitEnd(std::chrono::milliseconds timeout = std::chrono::seconds(20)) {
    std::unique_lock<std::mutex> l(mu_);
    if (!cv_.wait_for(l, timeout, [&] { return done_; })) return absl::UnknownError("the stream did not end");
    return status_;
  }
  std::vector<v1::Result> results() {
    std::lock_guard<std::mutex> l(mu_);
    return results_;
  }
  bool accepted() {
    std::lock_guard<std::mutex> l(mu_);
    return accepted_;
  }

 private:
  enum class Event { kWrite, kEnd };
  void Loop() {
    std::unique_lock<std::mutex> l(mu_);
    for (;;) {
      cv_.wait(l, [&] { return stop_ || !pending_.empty(); });
      if (stop_ && pending_.empty()) return;
      // A refused session ends its stream inside SessionManager::Open, before the test has
      // attached it: answer once it is attached, as a real transport holds its session first.
      cv_.wait(l, [&] { return session_ != nullptr || stop_; });
      if (!session_) return;
      const Event e = pending_.front();
      pending_.pop_front();
      auto s = session_;
      l.unlock();
      std::this_thread::sleep_for(std::chrono::microseconds(50));
      if (e == Event::kWrite) {
        s->OnWriteDone(true);
      } else {
        s->OnTransportDone();
        l.lock();
        done_ = true;
        session_.reset();
        cv_.notify_all();
        continue;
      }
      l.lock();
    }
  }
  std::mutex mu_;
  std::condition_variable cv_;
  std::deque<Event> pending_;
  std::shared_ptr<Session> session_;
  std::vector<v1::Result> results_;
  bool accepted_ = false, done_ = false, stop_ = false;
  absl::Status status_;
  std::thread thread_;
};

}  // namespace vton::server::testing
