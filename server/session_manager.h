#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <functional>
#include <array>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "absl/status/status.h"
#include "server/engine.h"
#include "server/frame_flow.h"
#include "server/server_metrics.h"
#include "server/session.h"
#include "server/session_config.h"
#include "vton/v1/tryon.pb.h"

namespace vton::server {

// The token of an `authorization: Bearer <token>` header or metadata value; a value in
// another form is returned whole, so that it fails the token check.
std::string BearerToken(const std::string& authorization);

// The host part of a transport's peer string, without the port: "ipv4:10.0.0.7:5123" and
// "10.0.0.7:5123" give "10.0.0.7", "ipv6:[::1]:5123" gives "[::1]". What the per-peer
// limit counts (behind a load balancer every stream has the balancer's address: its own
// per-client limit applies there, deploy/README.md).
std::string PeerHost(const std::string& peer);

struct ServiceOptions {
  std::string server_id = "vton-server";
  int max_sessions = 64;             // configured sessions, over all transports; one more gets RESOURCE_EXHAUSTED
  // Streams that have not sent their SessionConfig yet are a pool of their own: they hold
  // no session slot, at most this many wait at once (one more is refused with
  // RESOURCE_EXHAUSTED), and each gets config_timeout_s to send its config before it ends
  // with DEADLINE_EXCEEDED. So silent connections cannot keep real users out for longer
  // than the config timeout, and never out of the sessions already running.
  int max_pending_sessions = 256;
  double config_timeout_s = 5;       // 0 = no deadline (the idle timeout still applies)
  double idle_timeout_s = 30;        // a stream with no message for this long is ended (0 = never)
  // Fairness between clients: configured sessions per peer address (PeerHost) and per
  // bearer token (0 = no limit; one more gets RESOURCE_EXHAUSTED naming the limit), and
  // frames per second per session and per token (FrameFlow's RateLimiter and
  // SharedRateLimiter; 0 = no limit).
  int max_sessions_per_peer = 0;
  int max_sessions_per_token = 0;
  double max_fps = 60;
  double max_fps_per_token = 0;  // frames a second all the sessions of one token may send together (0 = no limit)
  FrameLimits limits;
  std::set<std::string> bearer_tokens;  // empty: no authentication (compared in constant time)
  core::pipeline::SessionPolicy policy;  // the server's defaults; SessionConfig adjusts them
};

// What every session of the server shares, whatever its transport: admission (the
// session limit, draining, bearer tokens), the registry that the idle reaper and the
// drain walk, the catalog answer (ListAssets, also served as JSON by the web endpoint),
// and the processor each accepted config gets. Drain: after BeginDrain() new sessions
// are refused with UNAVAILABLE and every open one ends, once its frame in flight is
// answered, with UNAVAILABLE ("reconnect"), which clients take as a cue to reconnect
// elsewhere.
class SessionManager {
 public:
  // Makes a session's frame processor from its checked config (default: the engine's
  // PipelineProcessor).
  using ProcessorFactory = std::function<std::shared_ptr<FrameProcessor>(const SessionSetup&)>;
  SessionManager(Engine* engine, ServerMetrics* metrics, ServiceOptions options, ProcessorFactory factory = nullptr);
  ~SessionManager();

  // A new stream. `token`: the bearer token the transport carried (gRPC metadata, the
  // WebSocket's Sec-WebSocket-Protocol or Authorization header), if any. Without one,
  // a WebSocket session may still send it in SessionConfig.auth_token; a gRPC one is
  // refused. A refused session is returned too: it ends at once with its status.
  std::shared_ptr<Session> Open(Transport transport, std::string peer, SessionTransport* stream,
                                std::optional<std::string> token);

  // OK, or UNAUTHENTICATED naming what is missing or wrong (ListAssets, /v1/assets).
  absl::Status CheckToken(const std::optional<std::string>& token, Transport transport) const;
  v1::ListAssetsResponse Assets() const;

  void BeginDrain();
  // Waits until no session is open, at most `timeout`; true if none is.
  bool WaitForSessions(std::chrono::milliseconds timeout);
  int sessions() const;  // open streams, configured or not
  bool draining() const { return draining_; }

  const ServiceOptions& options() const { return options_; }
  Engine* engine() const { return engine_; }
  ServerMetrics* metrics() const { return metrics_; }

 private:
  friend class Session;
  std::shared_ptr<FrameProcessor> MakeProcessor(const SessionSetup& setup) const;
  void Unregister(Session* s);
  // Frees a configured session's places under the limits (sessions, per peer, per token).
  // A session calls it as it ends, before its end status leaves, so that a client that
  // opens its next session as soon as it sees the end finds the place free; Unregister
  // does it too (idempotent).
  void ReleaseSlots(Session* s);
  void ReleaseSlotsLocked(Session* s);  // under mu_
  // A session whose config was accepted takes a session slot: OK, or RESOURCE_EXHAUSTED
  // when max_sessions are configured, or UNAVAILABLE while draining (Session::OnMessage).
  absl::Status Configure(Session* s);
  // The frame rate limit the sessions of `s`'s token share (created with the first), or null.
  std::shared_ptr<SharedRateLimiter> TokenRate(Session* s);
  absl::Status ConfigTimeoutError() const;
  void ReapIdle();

  Engine* const engine_;
  ServerMetrics* const metrics_;
  const ServiceOptions options_;
  const ProcessorFactory factory_;
  std::atomic<bool> draining_{false};
  std::atomic<uint64_t> next_session_{1};
  mutable std::mutex mu_;
  std::condition_variable cv_;
  std::map<Session*, std::weak_ptr<Session>> sessions_;  // every open stream
  std::set<Session*> configured_;                         // those with an accepted config
  std::set<Session*> expiring_;  // ended by the config timeout: a config arriving now is too late
  std::map<std::string, int> per_peer_, per_token_;  // configured sessions by PeerHost and token
  std::map<std::string, std::weak_ptr<SharedRateLimiter>> token_rates_;  // live while a session of the token is
  std::vector<std::array<unsigned char, 32>> token_digests_;  // SHA-256 of each bearer token
  bool stop_reaper_ = false;
  std::thread reaper_;
};

}  // namespace vton::server
