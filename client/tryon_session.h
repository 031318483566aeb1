#pragma once

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <random>
#include <vector>

#include "absl/status/statusor.h"
#include "client/tryon_client.h"

namespace vton::client {

// How a session gets a stream back when its stream breaks (a server restart, a failover
// behind a balancer): waits of initial_backoff_ms doubling to max_backoff_ms, each
// jittered by +-20 %, while the status says the server may come back
// (TryOnClient::ShouldReconnect), for at most max_attempts tries. first_at_once: the
// first try goes without a wait (behind a balancer another replica is there at once).
struct ReconnectPolicy {
  bool enabled = true;
  int max_attempts = 10;
  double initial_backoff_ms = 200, max_backoff_ms = 5000;
  bool first_at_once = false;
  std::chrono::milliseconds accept_timeout{10000};  // for each stream's SessionAccepted
  absl::Status Validate() const;
};

// One try-on session over as many streams as it takes, for a program that sends frames
// at its own pace (vton-client, vton-loadtest): Open() (or Create() and Start()) opens the
// first stream and waits for its SessionAccepted; Send() hands frames to the stream; results queue here until
// TakeResults() (or go to Events::result as they arrive); when the stream ends under the
// session, Reconnect() reopens it with the same config. It counts across streams what a
// summary needs: reconnects, frames the server dropped, frames the library skipped. Not
// thread-safe apart from the results: one thread drives it.
class TryOnSession {
 public:
  // Progress of a reconnection, for a person watching (each on the driving thread).
  struct Events {
    std::function<void(int attempt, int max_attempts, double wait_ms, const grpc::Status& why)> reconnecting;
    // seconds: from the broken stream's end to the new stream's SessionAccepted.
    std::function<void(double seconds, const v1::SessionAccepted& accepted)> reconnected;
    // When set, each result goes here as it arrives, on a gRPC thread (keep it short),
    // instead of the queue that TakeResults() reads.
    std::function<void(v1::Result)> result;
  };
  // Create() then Start(): the error is the server's refusal (its code and message).
  static absl::StatusOr<std::unique_ptr<TryOnSession>> Open(TryOnClient* client, v1::SessionConfig config,
                                                            ReconnectPolicy policy = {}, Events events = {});
  // A session with no stream yet (the error: a bad policy).
  static absl::StatusOr<std::unique_ptr<TryOnSession>> Create(TryOnClient* client, v1::SessionConfig config,
                                                              ReconnectPolicy policy = {}, Events events = {});
  // Opens the first stream and waits for its SessionAccepted. On an error the stream has
  // ended (Ended() says how, Send() refuses), and Reconnect() may retry it like a broken one.
  grpc::Status Start();
  ~TryOnSession();

  // The current stream's SessionAccepted.
  const v1::SessionAccepted& accepted() const { return accepted_; }
  // Hands a frame to the current stream; false once it has ended (see Ended()).
  bool Send(v1::Frame frame);
  // The results that arrived since the last call, in order. until_end: first waits for
  // the stream to end (after CloseSend, every result is in).
  std::vector<v1::Result> TakeResults(bool until_end = false);
  // The current stream's end status, once it has ended.
  std::optional<grpc::Status> Ended() const;
  // Waits up to `timeout` for the current stream to end; false if it is still open.
  bool WaitEnded(std::chrono::milliseconds timeout);
  // When the current stream ended (its last callback), once it has.
  std::optional<std::chrono::steady_clock::time_point> ended_at() const;
  // After Ended(): reopens with backoff as the policy says, trying no more once
  // `give_up_at` has passed; false when it gave up (or the status says not to retry),
  // and last_status() says why.
  bool Reconnect(std::chrono::steady_clock::time_point give_up_at = std::chrono::steady_clock::time_point::max());
  // No more frames: the stream ends once the server has answered what it has.
  void CloseSend();
  // Ends the current stream now (CANCELLED), unanswered frames and all.
  void Cancel();

  int reconnects() const { return reconnects_; }
  // Frames the server dropped (a newer frame replaced them in its queue), over all streams.
  uint64_t frames_dropped() const;
  // Frames the library skipped (the link was busy), over all streams.
  uint64_t frames_skipped() const;
  // The status the last stream ended with, or that the last reconnection failed with.
  const grpc::Status& last_status() const { return last_status_; }

 private:
  TryOnSession(TryOnClient* client, v1::SessionConfig config, ReconnectPolicy policy, Events events);
  // Opens a stream with the config and waits for its SessionAccepted.
  grpc::Status OpenStream();

  TryOnClient* const client_;
  const v1::SessionConfig config_;
  const ReconnectPolicy policy_;
  const Events events_;
  std::mt19937 jitter_{std::random_device{}()};  // sessions broken together retry apart
  v1::SessionAccepted accepted_;
  std::unique_ptr<TryOnStream> stream_;
  int reconnects_ = 0;
  uint64_t skipped_before_ = 0, dropped_before_ = 0;  // earlier streams'
  grpc::Status last_status_;
  // What the stream's callbacks (gRPC threads) hand over.
  mutable std::mutex mu_;
  std::condition_variable cv_;
  std::deque<v1::Result> inbox_;
  std::optional<grpc::Status> ended_;
  std::chrono::steady_clock::time_point ended_at_;
  std::optional<v1::SessionAccepted> accepted_in_;
  uint64_t dropped_ = 0;  // the current stream's, from its latest result
};

}  // namespace vton::client
