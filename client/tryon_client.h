#pragma once

#include <chrono>
#include <functional>
#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "grpcpp/grpcpp.h"
#include "vton/v1/tryon.grpc.pb.h"

namespace vton::client {

// How to reach a vton-server.
struct ClientOptions {
  std::string target = "127.0.0.1:50051";  // host:port
  std::string bearer_token;                // sent as `authorization: Bearer <token>` when set
  bool tls = false;
  std::string tls_root_certs_pem;          // trusted roots (PEM text); empty = the system's
  std::string tls_server_name;             // override of the name the certificate must carry
  int max_queued_frames = 2;               // Send() keeps at most this many unsent; the oldest goes
  absl::Status Validate() const;
};

// What a stream reports, each on a gRPC thread: keep the callbacks short (hand the
// result on). on_done is the last call, exactly once; it must not destroy the stream
// (reopen from another thread, e.g. the one waiting in Wait()).
struct StreamCallbacks {
  std::function<void(const v1::SessionAccepted&)> on_accepted;
  std::function<void(v1::Result)> on_result;
  std::function<void(const grpc::Status&)> on_done;
};

// One Session stream, opened by TryOnClient::Open: the config goes first, then the
// frames of Send(), one write in flight at a time. A client that produces frames faster
// than the link takes them keeps only the newest max_queued_frames (counted in
// frames_skipped()), so a phone never sends stale frames. Thread-safe.
class TryOnStream {
 public:
  ~TryOnStream();  // cancels the stream if it is still open and waits for its end
  // Queues a frame; false once the stream has ended or CloseSend() was called.
  bool Send(v1::Frame frame);
  // No more frames: the server answers what it has and ends the stream with OK.
  void CloseSend();
  void Cancel();
  // Blocks until the stream has ended; its final status.
  grpc::Status Wait();
  // The same for at most `timeout`; false (nothing changed) if the stream is still open.
  bool WaitFor(std::chrono::milliseconds timeout);
  // Until SessionAccepted arrives (its callback has run) or the stream ends; false if it
  // ended first or on timeout.
  bool WaitAccepted(std::chrono::milliseconds timeout);
  bool done() const;
  uint64_t frames_sent() const;
  uint64_t frames_skipped() const;

 private:
  friend class TryOnClient;
  class Reactor;
  explicit TryOnStream(std::unique_ptr<Reactor> reactor);
  std::unique_ptr<Reactor> reactor_;
};

// The C++ client library of the TryOn service, for the command-line client, the load
// tester and tests. One channel (HTTP/2 connection) per TryOnClient; any number of
// streams share it.
class TryOnClient {
 public:
  static absl::StatusOr<std::unique_ptr<TryOnClient>> Connect(const ClientOptions& options);
  // Waits up to `timeout` for the connection; false if it is not up by then.
  bool WaitConnected(std::chrono::milliseconds timeout);
  absl::StatusOr<v1::ListAssetsResponse> ListAssets(std::chrono::milliseconds timeout = std::chrono::seconds(5));
  std::unique_ptr<TryOnStream> Open(const v1::SessionConfig& config, StreamCallbacks callbacks);
  // Whether a stream that ended with `status` should be reopened (on this or another
  // replica): the server draining or restarting, a broken connection, a load balancer's
  // failover. Refusals (bad config, authentication, limits) are not retried.
  static bool ShouldReconnect(const grpc::Status& status);
  const ClientOptions& options() const { return options_; }

 private:
  TryOnClient() = default;
  ClientOptions options_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::TryOn::Stub> stub_;
};

}  // namespace vton::client
