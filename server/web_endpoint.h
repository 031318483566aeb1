#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "server/session_manager.h"

namespace vton::server {

// What the web endpoint serves and how (ServerConfig fills it; deploy/vton-server.yaml
// documents the keys).
struct WebOptions {
  std::string listen = "127.0.0.1:8080";  // host:port (port 0 = any free port); "" = off
  std::string root;        // the page's build output (index.html, app.js, ...), served at /
  std::string assets_dir;  // the shoe catalog's folder, served at /assets/shoes/
  // PEM files; both or neither. With them the port speaks HTTPS and WSS, and a plain
  // HTTP request on it is redirected to https.
  std::string tls_cert, tls_key;
  // Origins (scheme://host[:port]) whose pages may open a session. Empty: only the
  // page's own origin (the request's Host). "*": any. A request without an Origin
  // header (not a browser) is let through; tokens still apply.
  std::vector<std::string> allowed_origins;
  int threads = 1;                       // I/O threads (the work runs on the engine's)
  int64_t max_message_bytes = 32 << 20;  // a larger WebSocket message closes the stream (1009)
  absl::Status Validate() const;
};

// One WebSocket message of a session, as /v1/session reads it: a binary message is one
// ClientMessage for the session; a text message, or one that does not parse, ends the
// session naming message `number` (1-based). Returns whether to read another message.
// Apart from the endpoint so that tests and the fuzzer (tests/fuzz/websocket_fuzz.cc)
// feed the same path the sockets do.
bool DeliverWebSocketMessage(Session& session, bool binary, std::string_view bytes, uint64_t number);

// The server's endpoint for browsers, on Boost.Beast (HTTP/1.1, WebSocket and TLS on
// one port; server/README.md says why):
//   GET /                the try-on page (web/, built), and its files; a `.gz` sibling
//                        is sent when the browser accepts gzip
//   GET /assets/shoes/   the catalog's glTF shoes (ShoeAsset.model_url points here)
//   GET /v1/assets       ListAssets as JSON (proto3 JSON); `Authorization: Bearer` when
//                        the server requires tokens
//   /v1/session          the WebSocket transport of the Session stream: one binary
//                        message per ClientMessage / ServerMessage, subprotocol
//                        "vton.v1"; the token in SessionConfig.auth_token, as the
//                        subprotocol "bearer.<token>" or in an Authorization header,
//                        never in the URL. The session ends with a SessionEnded message,
//                        then a close with code 4000 + its gRPC code (1000 when OK).
// A wrong Origin gets 403 before the upgrade. Sessions are the SessionManager's, the same
// as gRPC's: one limit, one drain, one idle timeout, metrics labelled by transport.
class WebEndpoint {
 public:
  static absl::StatusOr<std::unique_ptr<WebEndpoint>> Start(const WebOptions& options, SessionManager* sessions);
  ~WebEndpoint();  // stops accepting, closes what is left, joins the I/O threads
  int port() const;
  const std::string& host() const;
  bool tls() const;

  class Impl;

 private:
  explicit WebEndpoint(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace vton::server
