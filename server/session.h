#pragma once

#include <atomic>
#include <chrono>
#include <deque>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <utility>

#include "absl/status/status.h"
#include "server/frame_flow.h"
#include "server/server_metrics.h"
#include "vton/v1/tryon.pb.h"

namespace vton::server {

class SessionManager;

// What a Session needs of the stream under it: the gRPC reactor (service.cc) or a
// WebSocket connection (web_endpoint.cc). Both are thin: they read messages and hand
// them to the Session, and write what it gives them.
class SessionTransport {
 public:
  virtual ~SessionTransport() = default;
  // Writes one message (its buffer lives until the answer). At most one is outstanding;
  // the transport answers Session::OnWriteDone(ok). Any thread.
  virtual void WriteMessage(const v1::ServerMessage* message) = 0;
  // Ends the stream with `status` (OK: the client closed and everything is answered).
  // The Session's last call on the transport, made with no write outstanding; the
  // transport answers Session::OnTransportDone() once the stream is gone. Any thread.
  virtual void EndStream(const absl::Status& status) = 0;
};

// One try-on session, the same whatever the transport (tryon.proto's Session
// semantics): the config first (checked by ValidateSessionConfig; SessionAccepted),
// then frames through the session's FrameFlow and processor, results in frame order,
// one write in flight, and an end status that names the field (INVALID_ARGUMENT for a
// second config, a frame before the config, an empty or unreadable message;
// UNAUTHENTICATED; UNAVAILABLE when the server drains; DEADLINE_EXCEEDED when idle).
// A bad frame does not end it. Made by SessionManager::Open, owned by its transport
// (shared) and, while a frame is in flight, by the flow's callback.
class Session : public std::enable_shared_from_this<Session> {
 public:
  using Clock = std::chrono::steady_clock;
  Session(SessionManager* manager, Transport transport_kind, std::string id, std::string peer, SessionTransport* transport,
          bool authenticated);
  ~Session();

  // A message from the client. Returns whether the transport should read another.
  bool OnMessage(v1::ClientMessage message);
  // A message the transport could not read as a ClientMessage (`what` says how).
  void OnBadMessage(const std::string& what);
  // The client closed its side (or the stream broke): answer what is in flight, then end.
  void OnReadsDone();
  void OnWriteDone(bool ok);
  // The client cancelled the stream (gRPC).
  void OnCancel();
  // Ends the stream with `status` once the frame in flight is answered. Any thread.
  void EndWith(const absl::Status& status);
  // The stream is gone (after EndStream): unregister, count, log. Called once.
  void OnTransportDone();

  // Whether the transport should start reading (false: the session was refused).
  bool reading() const;
  Clock::time_point last_activity() const { return last_activity_.load(); }
  const std::string& id() const { return id_; }

 private:
  friend class SessionManager;
  void Admit(const absl::Status& admission);  // SessionManager::Open, once
  bool SendResult(v1::Result result);
  // Queues a message; the front of writes_ is the one in flight. False when the stream
  // can take no more (ended or broken).
  bool Send(v1::ServerMessage m, bool is_result);
  std::shared_ptr<FrameFlow> flow();
  void WhenIdleTryFinish();
  void TryFinish();

  SessionManager* const manager_;
  const Transport kind_;
  const std::string id_, peer_;
  SessionTransport* const transport_;  // valid until EndStream
  std::atomic<Clock::time_point> last_activity_;
  bool admitted_ = false;
  bool authenticated_;
  std::optional<std::string> token_;  // the accepted bearer token (per-token limits); set before Configure
  std::mutex mu_;
  std::shared_ptr<FrameFlow> flow_;  // set once, by the config (under mu_)
  std::deque<std::pair<v1::ServerMessage, bool>> writes_;  // front: in flight; bool: a Result
  bool writing_ = false, broken_ = false, read_closed_ = false, ending_ = false, finished_ = false;
  absl::Status final_status_;  // EndWith's reason; from TryFinish on, what the stream ended with
};

}  // namespace vton::server
