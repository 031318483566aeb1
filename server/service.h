#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <memory>
#include <mutex>
#include <set>
#include <string>
#include <thread>

#include "grpcpp/grpcpp.h"
#include "server/engine.h"
#include "server/session_config.h"
#include "server/stream_session.h"
#include "vton/v1/tryon.grpc.pb.h"

namespace vton::server {

struct ServiceOptions {
  std::string server_id = "vton-server";
  int max_sessions = 64;             // one more gets RESOURCE_EXHAUSTED
  double idle_timeout_s = 30;        // a stream with no message for this long is ended (0 = never)
  FrameLimits limits;
  std::set<std::string> bearer_tokens;  // empty: no authentication
  core::pipeline::SessionPolicy policy;  // the server's defaults; SessionConfig adjusts them
};

class SessionReactor;

// The TryOn service (proto/vton/v1/tryon.proto) on gRPC's callback API: one
// SessionReactor per Session stream, ListAssets from the catalog. It admits sessions up
// to max_sessions, checks bearer tokens, ends idle streams, and drains: after
// BeginDrain() new sessions are refused with UNAVAILABLE and every open stream ends,
// once its frame in flight is answered, with UNAVAILABLE ("reconnect"), which the client
// library treats as a cue to reconnect elsewhere.
class TryOnService final : public v1::TryOn::CallbackService {
 public:
  TryOnService(Engine* engine, ServerMetrics* metrics, ServiceOptions options);
  ~TryOnService() override;

  grpc::ServerBidiReactor<v1::ClientMessage, v1::ServerMessage>* Session(grpc::CallbackServerContext* ctx) override;
  grpc::ServerUnaryReactor* ListAssets(grpc::CallbackServerContext* ctx, const v1::ListAssetsRequest* request,
                                       v1::ListAssetsResponse* response) override;

  // Stops admitting sessions and asks every open one to end after its frame in flight.
  void BeginDrain();
  // Waits until no session is open, at most `timeout`; true if none is.
  bool WaitForSessions(std::chrono::milliseconds timeout);
  int sessions() const;
  bool draining() const { return draining_; }

 private:
  friend class SessionReactor;
  // OK, or UNAUTHENTICATED when tokens are configured and the call has none valid.
  grpc::Status Authenticate(const grpc::CallbackServerContext& ctx) const;
  void Unregister(SessionReactor* r);
  void ReapIdle();

  Engine* const engine_;
  ServerMetrics* const metrics_;
  const ServiceOptions options_;
  std::atomic<bool> draining_{false};
  std::atomic<uint64_t> next_session_{1};
  mutable std::mutex mu_;
  std::condition_variable cv_;
  std::set<SessionReactor*> sessions_;
  bool stop_reaper_ = false;
  std::thread reaper_;
};

}  // namespace vton::server
