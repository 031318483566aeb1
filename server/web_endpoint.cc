#include "server/web_endpoint.h"

#include <pthread.h>

#include <boost/asio/dispatch.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/ssl.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/strand.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/ssl.hpp>
#include <boost/beast/websocket.hpp>
#include <boost/beast/websocket/ssl.hpp>
#include <filesystem>
#include <map>
#include <mutex>
#include <optional>
#include <thread>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "google/protobuf/util/json_util.h"
#include "spdlog/spdlog.h"

namespace vton::server {

bool DeliverWebSocketMessage(Session& session, bool binary, std::string_view bytes, uint64_t number) {
  if (!binary) {
    session.OnBadMessage(absl::StrCat("WebSocket message ", number, " is text; send each ClientMessage as one binary message"));
    return false;
  }
  v1::ClientMessage message;
  if (bytes.size() > static_cast<size_t>(INT32_MAX) || !message.ParseFromArray(bytes.data(), static_cast<int>(bytes.size()))) {
    session.OnBadMessage(absl::StrCat("WebSocket message ", number, " (", bytes.size(), " bytes) does not parse"));
    return false;
  }
  return session.OnMessage(std::move(message));
}
namespace {

namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
namespace net = boost::asio;
namespace ssl = net::ssl;
using tcp = net::ip::tcp;

constexpr char kSubprotocol[] = "vton.v1";
constexpr char kSessionPath[] = "/v1/session";
constexpr char kAssetsPrefix[] = "/assets/shoes/";
constexpr size_t kFirstMessageMax = 64 << 10;

std::string MimeType(const std::string& path) {
  static const std::map<std::string, std::string> types = {
      {".html", "text/html; charset=utf-8"}, {".js", "text/javascript; charset=utf-8"},
      {".mjs", "text/javascript; charset=utf-8"}, {".css", "text/css; charset=utf-8"},
      {".json", "application/json"}, {".map", "application/json"}, {".glb", "model/gltf-binary"},
      {".gltf", "model/gltf+json"}, {".bin", "application/octet-stream"}, {".jpg", "image/jpeg"},
      {".jpeg", "image/jpeg"}, {".png", "image/png"}, {".svg", "image/svg+xml"}, {".ico", "image/x-icon"},
      {".txt", "text/plain; charset=utf-8"}, {".md", "text/plain; charset=utf-8"}, {".wasm", "application/wasm"}};
  const auto it = types.find(std::filesystem::path(path).extension().string());
  return it == types.end() ? "application/octet-stream" : it->second;
}

// A URL path safe to map onto a folder: plain characters, no empty, hidden or ".."
// segments. Percent-encoding is not needed by anything served, so it is refused.
bool SafeRelativePath(absl::string_view path) {
  if (path.empty()) return false;
  for (char c : path) {
    if (!(absl::ascii_isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '_' || c == '-' || c == '/')) return false;
  }
  for (absl::string_view seg : absl::StrSplit(path, '/')) {
    if (seg.empty() || seg[0] == '.') return false;
  }
  return true;
}

// The close reason of a WebSocket close frame: at most 123 bytes, cut at a UTF-8
// character boundary.
std::string CloseReason(absl::string_view message) {
  size_t n = std::min<size_t>(message.size(), 123);
  while (n > 0 && n < message.size() && (static_cast<unsigned char>(message[n]) & 0xC0) == 0x80) --n;
  return std::string(message.substr(0, n));
}

// A status as the page reads it: the last WebSocket message, or an HTTP error's body.
v1::SessionEnded Ended(const absl::Status& s) {
  v1::SessionEnded e;
  e.set_code(static_cast<int>(s.code()));
  e.set_code_name(absl::StatusCodeToString(s.code()));
  e.set_message(std::string(s.message()));
  return e;
}

std::string ErrorJson(const absl::Status& s) {
  std::string json;
  (void)google::protobuf::util::MessageToJsonString(Ended(s), &json);
  return json;
}

}  // namespace

// Every live WebSocket connection, so that a stop can let go of the ones a drain left.
class WebConnection {
 public:
  virtual ~WebConnection() = default;
  virtual void Abandon() = 0;  // with the I/O threads stopped: drop the self-reference
};

class WebEndpoint::Impl {
 public:
  Impl(const WebOptions& options, SessionManager* sessions)
      : options_(options), sessions_(sessions), ioc_(std::max(1, options.threads)), acceptor_(ioc_) {}

  absl::Status Listen();
  void Run() {
    Accept();
    for (int i = 0; i < std::max(1, options_.threads); ++i) {
      threads_.emplace_back([this] {
        pthread_setname_np(pthread_self(), "vton-web");
        // A handler's exception ends that connection's work, never the process.
        for (;;) {
          try {
            ioc_.run();
            return;
          } catch (const std::exception& e) {
            spdlog::error("web endpoint: {}", e.what());
          }
        }
      });
    }
  }
  void Stop() {
    ioc_.stop();
    for (auto& t : threads_) {
      if (t.joinable()) t.join();
    }
    std::vector<std::shared_ptr<WebConnection>> left;
    {
      std::lock_guard<std::mutex> lock(mu_);
      for (auto& [raw, weak] : connections_) {
        if (auto c = weak.lock()) left.push_back(std::move(c));
      }
      connections_.clear();
    }
    for (auto& c : left) c->Abandon();
  }

  void Register(WebConnection* raw, std::weak_ptr<WebConnection> c) {
    std::lock_guard<std::mutex> lock(mu_);
    connections_.emplace(raw, std::move(c));
  }
  void Unregister(WebConnection* raw) {
    std::lock_guard<std::mutex> lock(mu_);
    connections_.erase(raw);
  }

  const WebOptions& options() const { return options_; }
  SessionManager* sessions() const { return sessions_; }
  ssl::context* tls() { return tls_ ? &*tls_ : nullptr; }
  int port() const { return port_; }
  const std::string& host() const { return host_; }

 private:
  void Accept();

  const WebOptions options_;
  SessionManager* const sessions_;
  // Before ioc_: handlers still queued when it is destroyed unregister their connections.
  std::mutex mu_;
  std::map<WebConnection*, std::weak_ptr<WebConnection>> connections_;
  net::io_context ioc_;
  tcp::acceptor acceptor_;
  net::steady_timer retry_{ioc_};
  std::optional<ssl::context> tls_;
  std::vector<std::thread> threads_;
  std::string host_;
  int port_ = 0;
};

namespace {

template <class Stream>
constexpr bool kIsTls = !std::is_same_v<Stream, beast::tcp_stream>;

// One WebSocket connection: the transport of one Session. Reads one message at a time
// and hands it to the Session; writes what the Session gives it, one at a time, on the
// connection's strand. Keeps itself alive (self_) until the Session ends the stream.
template <class Stream>
class WsConnection final : public WebConnection,
                           public SessionTransport,
                           public std::enable_shared_from_this<WsConnection<Stream>> {
 public:
  WsConnection(WebEndpoint::Impl* endpoint, Stream&& stream, std::string peer, std::optional<std::string> token,
               bool answer_subprotocol)
      : endpoint_(endpoint),
        ws_(std::move(stream)),
        peer_(std::move(peer)),
        token_(std::move(token)),
        answer_subprotocol_(answer_subprotocol) {}

  void Run(http::request<http::string_body> req) {
    beast::get_lowest_layer(ws_).expires_never();  // the websocket's own timeouts from here
    // A peer that vanishes is noticed within 20 s: pings after 10 s of silence (browsers
    // answer them), the connection closed after 20 s without a byte from the peer.
    websocket::stream_base::timeout timeout = websocket::stream_base::timeout::suggested(beast::role_type::server);
    timeout.idle_timeout = std::chrono::seconds(20);
    timeout.keep_alive_pings = true;
    ws_.set_option(timeout);
    const bool answer = answer_subprotocol_;
    ws_.set_option(websocket::stream_base::decorator([answer](websocket::response_type& res) {
      res.set(http::field::server, "vton-server");
      if (answer) res.set(http::field::sec_websocket_protocol, kSubprotocol);
    }));
    // Until the config is accepted, a message is at most a SessionConfig (small): nobody
    // gets the server to buffer 32 MB before saying who they are.
    ws_.read_message_max(kFirstMessageMax);
    ws_.binary(true);
    endpoint_->Register(this, this->weak_from_this());
    ws_.async_accept(req, [self = this->shared_from_this()](beast::error_code ec) { self->OnAccept(ec); });
  }

  ~WsConnection() override { endpoint_->Unregister(this); }

  // SessionTransport (any thread).
  void WriteMessage(const v1::ServerMessage* message) override {
    net::post(ws_.get_executor(), [self = this->shared_from_this(), message] {
      message->SerializeToString(&self->out_);
      self->ws_.async_write(net::buffer(self->out_), [self](beast::error_code ec, size_t) {
        self->session_->OnWriteDone(!ec);
      });
    });
  }
  void EndStream(const absl::Status& status) override {
    net::post(ws_.get_executor(), [self = this->shared_from_this(), status] { self->Close(status); });
  }

  void Abandon() override { self_.reset(); }

 private:
  void OnAccept(beast::error_code ec) {
    if (ec) {
      spdlog::debug("websocket from {}: handshake failed: {}", peer_, ec.message());
      return;
    }
    self_ = this->shared_from_this();
    session_ = endpoint_->sessions()->Open(Transport::kWebSocket, peer_, this, token_);
    if (session_->reading()) Read();
  }

  void Read() {
    ws_.async_read(in_, [self = this->shared_from_this()](beast::error_code ec, size_t bytes) { self->OnRead(ec, bytes); });
  }

  void OnRead(beast::error_code ec, size_t /*bytes*/) {
    if (ec) {
      if (ec == websocket::error::message_too_big) {
        session_->EndWith(absl::ResourceExhaustedError(absl::StrCat(
            "a WebSocket message over the server's limit of ",
            messages_ == 0 ? static_cast<int64_t>(kFirstMessageMax) : endpoint_->options().max_message_bytes, " bytes")));
      } else if (ec != websocket::error::closed) {
        session_->EndWith(absl::CancelledError(absl::StrCat("the connection broke: ", ec.message())));
      }
      return session_->OnReadsDone();  // the client closed, or the connection broke
    }
    if (messages_++ == 0) ws_.read_message_max(static_cast<size_t>(endpoint_->options().max_message_bytes));
    const auto data = in_.data();
    const bool more = DeliverWebSocketMessage(
        *session_, ws_.got_binary(), std::string_view(static_cast<const char*>(data.data()), data.size()), messages_);
    in_.consume(in_.size());
    if (in_.capacity() > (1 << 20)) in_.shrink_to_fit();  // one large frame does not pin its buffer
    if (more) Read();
  }

  void Close(const absl::Status& status) {
    if (!ws_.is_open()) return Done();
    if (status.ok()) {
      return ws_.async_close(websocket::close_code::normal,
                             [self = this->shared_from_this()](beast::error_code) { self->Done(); });
    }
    v1::ServerMessage m;
    *m.mutable_ended() = Ended(status);
    m.SerializeToString(&out_);
    ws_.async_write(net::buffer(out_), [self = this->shared_from_this(), status](beast::error_code ec, size_t) {
      if (ec || !self->ws_.is_open()) return self->Done();
      websocket::close_reason reason;
      reason.code = static_cast<std::uint16_t>(4000 + static_cast<int>(status.code()));
      reason.reason = CloseReason(status.message());
      self->ws_.async_close(reason, [self](beast::error_code) { self->Done(); });
    });
  }

  void Done() {
    if (done_) return;
    done_ = true;
    session_->OnTransportDone();
    self_.reset();
  }

  WebEndpoint::Impl* const endpoint_;
  websocket::stream<Stream> ws_;
  const std::string peer_;
  const std::optional<std::string> token_;
  const bool answer_subprotocol_;
  std::shared_ptr<WsConnection> self_;
  std::shared_ptr<Session> session_;
  beast::flat_buffer in_;
  std::string out_;
  uint64_t messages_ = 0;
  bool done_ = false;
};

// One HTTP/1.1 connection (keep-alive): files, /v1/assets, and the upgrade of
// /v1/session to a WsConnection.
template <class Stream>
class HttpConnection final : public std::enable_shared_from_this<HttpConnection<Stream>> {
 public:
  HttpConnection(WebEndpoint::Impl* endpoint, Stream&& stream, beast::flat_buffer buffer, bool redirect_to_https)
      : endpoint_(endpoint), stream_(std::move(stream)), buffer_(std::move(buffer)), redirect_(redirect_to_https) {
    beast::error_code ec;
    const auto remote = beast::get_lowest_layer(stream_).socket().remote_endpoint(ec);
    peer_ = ec ? "unknown" : absl::StrCat(remote.address().to_string(), ":", remote.port());
  }

  void Run() { Read(); }

 private:
  void Read() {
    parser_.emplace();
    parser_->header_limit(16 << 10);
    parser_->body_limit(64 << 10);
    beast::get_lowest_layer(stream_).expires_after(std::chrono::seconds(30));
    http::async_read(stream_, buffer_, *parser_,
                     [self = this->shared_from_this()](beast::error_code ec, size_t) { self->OnRead(ec); });
  }

  void OnRead(beast::error_code ec) {
    if (ec == http::error::end_of_stream) return Shutdown();
    if (ec) return;  // timeouts and broken connections: nothing to answer
    http::request<http::string_body> req = parser_->release();
    if (redirect_) return Redirect(req);
    if (websocket::is_upgrade(req)) return Upgrade(std::move(req));
    Handle(req);
  }

  // Whether `origin` is the page's own: the request's Host, whatever the scheme (behind a
  // proxy that ends TLS the browser's origin is https:// while this port speaks http).
  static bool IsOwnOrigin(const std::string& origin, const http::request<http::string_body>& req) {
    const std::string host(req[http::field::host]);
    return !host.empty() && (origin == "http://" + host || origin == "https://" + host);
  }

  void Upgrade(http::request<http::string_body> req) {
    const std::string target(req.target());
    if (target.substr(0, target.find('?')) != kSessionPath) {
      return Text(req, http::status::not_found, absl::StrCat("no WebSocket at ", target, "; sessions are at ", kSessionPath));
    }
    if (target.find('?') != std::string::npos) {
      // Tokens never travel in a URL (URLs get logged): refuse a query outright.
      return Text(req, http::status::bad_request,
                  absl::StrCat(kSessionPath, " takes no query; send a token in SessionConfig.auth_token or as "
                               "Sec-WebSocket-Protocol 'bearer.<token>'"));
    }
    const std::string origin(req[http::field::origin]);
    if (!origin.empty()) {
      const auto& allowed = endpoint_->options().allowed_origins;
      const bool ok = allowed.empty() ? IsOwnOrigin(origin, req)
                                      : std::find(allowed.begin(), allowed.end(), "*") != allowed.end() ||
                                            std::find(allowed.begin(), allowed.end(), origin) != allowed.end();
      if (!ok) {
        spdlog::info("websocket from {} refused: Origin '{}' is not allowed", peer_, origin);
        return Text(req, http::status::forbidden,
                    absl::StrCat("Origin '", origin, "' is not allowed to open sessions here (--web-allowed-origins; ",
                                 allowed.empty() ? "by default only the page's own origin" : "the configured list",
                                 ")"));
      }
    }
    std::optional<std::string> token;
    bool offered = false, has_protocols = false;
    const std::string protocols(req[http::field::sec_websocket_protocol]);
    for (absl::string_view p : absl::StrSplit(protocols, ',')) {
      p = absl::StripAsciiWhitespace(p);
      if (p.empty()) continue;
      has_protocols = true;
      if (p == kSubprotocol) offered = true;
      if (absl::StartsWith(p, "bearer.")) token = std::string(p.substr(7));
    }
    if (has_protocols && !offered) {
      return Text(req, http::status::bad_request,
                  absl::StrCat("Sec-WebSocket-Protocol must include '", kSubprotocol, "'"));
    }
    const std::string authorization(req[http::field::authorization]);
    if (!token && !authorization.empty()) token = BearerToken(authorization);
    beast::get_lowest_layer(stream_).expires_never();
    std::make_shared<WsConnection<Stream>>(endpoint_, std::move(stream_), peer_, std::move(token), offered)
        ->Run(std::move(req));
  }

  void Handle(const http::request<http::string_body>& req) {
    if (req.method() != http::verb::get && req.method() != http::verb::head) {
      return Text(req, http::status::method_not_allowed, "only GET and HEAD are served here");
    }
    const std::string target(req.target());
    const std::string path = target.substr(0, target.find('?'));
    if (path.empty() || path[0] != '/') return Text(req, http::status::bad_request, "the request target must start with '/'");
    if (path == "/v1/assets") return Assets(req);
    if (path == kSessionPath) {
      return Text(req, http::status::upgrade_required, "this is the WebSocket endpoint of the Session stream");
    }
    std::filesystem::path file;
    bool cacheable = false;
    if (path.rfind(kAssetsPrefix, 0) == 0) {
      const std::string rel = path.substr(sizeof(kAssetsPrefix) - 1);
      if (!SafeRelativePath(rel)) return Text(req, http::status::not_found, absl::StrCat("no file at ", path));
      file = std::filesystem::path(endpoint_->options().assets_dir) / rel;
      cacheable = true;
    } else {
      const std::string rel = path == "/" ? "index.html" : path.substr(1);
      if (!SafeRelativePath(rel)) return Text(req, http::status::not_found, absl::StrCat("no file at ", path));
      file = std::filesystem::path(endpoint_->options().root) / rel;
    }
    std::error_code fec;
    if (!std::filesystem::is_regular_file(file, fec)) {
      if (path == "/") {
        return Text(req, http::status::not_found,
                    absl::StrCat("the page is not built: no ", file.string(), " (build the 'vton_web' target)"));
      }
      return Text(req, http::status::not_found, absl::StrCat("no file at ", path));
    }
    const std::string accept_encoding(req[http::field::accept_encoding]);
    std::filesystem::path send = file;
    bool gzip = false;
    if (absl::StrContains(accept_encoding, "gzip") && std::filesystem::is_regular_file(file.string() + ".gz", fec)) {
      send = file.string() + ".gz";
      gzip = true;
    }
    http::file_body::value_type body;
    beast::error_code ec;
    body.open(send.c_str(), beast::file_mode::scan, ec);
    if (ec) return Text(req, http::status::internal_server_error, absl::StrCat("cannot read ", path));
    const auto size = body.size();
    auto headers = [&](auto& res) {
      res.set(http::field::server, "vton-server");
      res.set(http::field::content_type, MimeType(file.string()));
      res.set(http::field::cache_control, cacheable ? "public, max-age=3600" : "no-cache");
      res.set("X-Content-Type-Options", "nosniff");
      if (gzip) res.set(http::field::content_encoding, "gzip");
      res.set(http::field::vary, "Accept-Encoding");
      res.content_length(size);
      res.keep_alive(req.keep_alive());
    };
    if (req.method() == http::verb::head) {
      http::response<http::empty_body> res{http::status::ok, req.version()};
      headers(res);
      return Send(std::move(res));
    }
    http::response<http::file_body> res{std::piecewise_construct, std::make_tuple(std::move(body)),
                                        std::make_tuple(http::status::ok, req.version())};
    headers(res);
    Send(std::move(res));
  }

  void Assets(const http::request<http::string_body>& req) {
    SessionManager* sessions = endpoint_->sessions();
    const std::string authorization(req[http::field::authorization]);
    if (authorization.empty() && !sessions->options().bearer_tokens.empty()) {
      return Json(req, http::status::unauthorized,
                  ErrorJson(absl::UnauthenticatedError("no 'Authorization: Bearer <token>' header")));
    }
    const auto token = authorization.empty() ? std::nullopt : std::optional<std::string>(BearerToken(authorization));
    if (absl::Status s = sessions->CheckToken(token, Transport::kWebSocket); !s.ok()) {
      return Json(req, http::status::unauthorized, ErrorJson(s));
    }
    std::string json;
    google::protobuf::util::JsonPrintOptions options;
    options.always_print_primitive_fields = true;
    (void)google::protobuf::util::MessageToJsonString(sessions->Assets(), &json, options);
    Json(req, http::status::ok, json);
  }

  void Json(const http::request<http::string_body>& req, http::status status, std::string body) {
    StringResponse(req, status, std::move(body), "application/json");
  }
  void Text(const http::request<http::string_body>& req, http::status status, std::string body) {
    StringResponse(req, status, body + "\n", "text/plain; charset=utf-8");
  }
  void StringResponse(const http::request<http::string_body>& req, http::status status, std::string body,
                      const char* type) {
    http::response<http::string_body> res{status, req.version()};
    res.set(http::field::server, "vton-server");
    res.set(http::field::content_type, type);
    res.set(http::field::cache_control, "no-store");
    res.keep_alive(req.keep_alive());
    res.body() = req.method() == http::verb::head ? std::string() : std::move(body);
    res.prepare_payload();
    Send(std::move(res));
  }

  void Redirect(const http::request<http::string_body>& req) {
    http::response<http::string_body> res{http::status::moved_permanently, req.version()};
    res.set(http::field::location, absl::StrCat("https://", std::string(req[http::field::host]), std::string(req.target())));
    res.set(http::field::content_type, "text/plain; charset=utf-8");
    res.body() = "this port speaks HTTPS\n";
    res.keep_alive(false);
    res.prepare_payload();
    Send(std::move(res));
  }

  template <class Body>
  void Send(http::response<Body>&& response) {
    auto res = std::make_shared<http::response<Body>>(std::move(response));
    http::async_write(stream_, *res, [self = this->shared_from_this(), res](beast::error_code ec, size_t) {
      if (ec) return;
      if (res->need_eof()) return self->Shutdown();
      self->Read();
    });
  }

  void Shutdown() {
    if constexpr (kIsTls<Stream>) {
      beast::get_lowest_layer(stream_).expires_after(std::chrono::seconds(5));
      stream_.async_shutdown([self = this->shared_from_this()](beast::error_code) {});
    } else {
      beast::error_code ec;
      stream_.socket().shutdown(tcp::socket::shutdown_send, ec);
    }
  }

  WebEndpoint::Impl* const endpoint_;
  Stream stream_;
  beast::flat_buffer buffer_;
  const bool redirect_;
  std::string peer_;
  std::optional<http::request_parser<http::string_body>> parser_;
};

// A new connection: with TLS configured, tells a TLS handshake from plain HTTP (which is
// redirected to https) on the same port.
class Detector : public std::enable_shared_from_this<Detector> {
 public:
  Detector(WebEndpoint::Impl* endpoint, tcp::socket socket) : endpoint_(endpoint), stream_(std::move(socket)) {}

  void Run() {
    if (!endpoint_->tls()) {
      return std::make_shared<HttpConnection<beast::tcp_stream>>(endpoint_, std::move(stream_), std::move(buffer_), false)
          ->Run();
    }
    stream_.expires_after(std::chrono::seconds(30));
    beast::async_detect_ssl(stream_, buffer_,
                            [self = shared_from_this()](beast::error_code ec, bool tls) { self->OnDetect(ec, tls); });
  }

 private:
  void OnDetect(beast::error_code ec, bool tls) {
    if (ec) return;
    if (!tls) {
      return std::make_shared<HttpConnection<beast::tcp_stream>>(endpoint_, std::move(stream_), std::move(buffer_), true)
          ->Run();
    }
    auto tls_stream = std::make_shared<beast::ssl_stream<beast::tcp_stream>>(std::move(stream_), *endpoint_->tls());
    tls_stream->async_handshake(ssl::stream_base::server, buffer_.data(),
                                [self = shared_from_this(), tls_stream](beast::error_code ec, size_t used) {
                                  if (ec) return;
                                  self->buffer_.consume(used);
                                  std::make_shared<HttpConnection<beast::ssl_stream<beast::tcp_stream>>>(
                                      self->endpoint_, std::move(*tls_stream), std::move(self->buffer_), false)
                                      ->Run();
                                });
  }

  WebEndpoint::Impl* const endpoint_;
  beast::tcp_stream stream_;
  beast::flat_buffer buffer_;
};

}  // namespace

absl::Status WebEndpoint::Impl::Listen() {
  const std::string& address = options_.listen;
  const size_t colon = address.rfind(':');
  int port = -1;
  if (colon == std::string::npos || !absl::SimpleAtoi(address.substr(colon + 1), &port) || port < 0 || port > 65535) {
    return absl::InvalidArgumentError(absl::StrCat("--web-listen = '", address, "': give host:port"));
  }
  host_ = address.substr(0, colon);
  if (!options_.tls_cert.empty()) {
    tls_.emplace(ssl::context::tls_server);
    tls_->set_options(ssl::context::default_workarounds | ssl::context::no_sslv2 | ssl::context::no_sslv3 |
                      ssl::context::no_tlsv1 | ssl::context::no_tlsv1_1);
    boost::system::error_code ec;
    tls_->use_certificate_chain_file(options_.tls_cert, ec);
    if (ec) return absl::InvalidArgumentError(absl::StrCat("--tls-cert = '", options_.tls_cert, "': ", ec.message()));
    tls_->use_private_key_file(options_.tls_key, ssl::context::pem, ec);
    if (ec) return absl::InvalidArgumentError(absl::StrCat("--tls-key = '", options_.tls_key, "': ", ec.message()));
  }
  boost::system::error_code ec;
  const auto ip = net::ip::make_address(host_ == "localhost" ? "127.0.0.1" : host_, ec);
  if (ec) return absl::InvalidArgumentError(absl::StrCat("--web-listen = '", address, "': not an IP address"));
  const tcp::endpoint endpoint(ip, static_cast<unsigned short>(port));
  acceptor_.open(endpoint.protocol(), ec);
  if (!ec) acceptor_.set_option(net::socket_base::reuse_address(true), ec);
  if (!ec) acceptor_.bind(endpoint, ec);
  if (!ec) acceptor_.listen(net::socket_base::max_listen_connections, ec);
  if (ec) return absl::UnavailableError(absl::StrCat("--web-listen = '", address, "': cannot listen there (", ec.message(), ")"));
  port_ = acceptor_.local_endpoint().port();
  return absl::OkStatus();
}

void WebEndpoint::Impl::Accept() {
  acceptor_.async_accept(net::make_strand(ioc_), [this](beast::error_code ec, tcp::socket socket) {
    if (ec == net::error::operation_aborted) return;
    if (ec) {  // out of file descriptors, say: try again shortly rather than spin
      spdlog::warn("web endpoint: accept failed: {}", ec.message());
      retry_.expires_after(std::chrono::milliseconds(200));
      retry_.async_wait([this](beast::error_code wait) {
        if (!wait) Accept();
      });
      return;
    }
    if (!ec) {
      // Results are small messages that must leave at once: no Nagle delay (with the
      // browser's delayed ACKs it held them up to 40 ms).
      boost::system::error_code ignored;
      socket.set_option(tcp::no_delay(true), ignored);
      std::make_shared<Detector>(this, std::move(socket))->Run();
    }
    Accept();
  });
}

absl::Status WebOptions::Validate() const {
  if (tls_cert.empty() != tls_key.empty()) {
    return absl::InvalidArgumentError("--tls-cert and --tls-key go together (both or neither)");
  }
  if (threads < 1 || threads > 64) return absl::InvalidArgumentError(absl::StrCat("--web-threads = ", threads, ": must be 1..64"));
  if (max_message_bytes < 1024) {
    return absl::InvalidArgumentError(absl::StrCat("web max_message_bytes = ", max_message_bytes, ": must be >= 1024"));
  }
  for (const auto& o : allowed_origins) {
    if (o != "*" && !absl::StartsWith(o, "http://") && !absl::StartsWith(o, "https://")) {
      return absl::InvalidArgumentError(
          absl::StrCat("--web-allowed-origins: '", o, "' is not an origin (scheme://host[:port]) or '*'"));
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<std::unique_ptr<WebEndpoint>> WebEndpoint::Start(const WebOptions& options, SessionManager* sessions) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  auto impl = std::make_unique<Impl>(options, sessions);
  if (absl::Status s = impl->Listen(); !s.ok()) return s;
  impl->Run();
  return std::unique_ptr<WebEndpoint>(new WebEndpoint(std::move(impl)));
}

WebEndpoint::WebEndpoint(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
WebEndpoint::~WebEndpoint() { impl_->Stop(); }
int WebEndpoint::port() const { return impl_->port(); }
const std::string& WebEndpoint::host() const { return impl_->host(); }
bool WebEndpoint::tls() const { return impl_->tls() != nullptr; }

}  // namespace vton::server
