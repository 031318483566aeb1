// The WebSocket transport end to end: the real vton-server process on loopback, a real
// WebSocket client (Boost.Beast) speaking the page's protocol (one binary protobuf
// message per ClientMessage / ServerMessage), and the real gRPC client library beside it.
// The same session over both transports gives the same results; every kind of bad input
// gets its status and disturbs no other session; the page's files are served.
#include <sys/socket.h>
#include <sys/time.h>

#include <boost/asio/connect.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>
#include <fstream>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <regex>
#include <thread>

#include "tests/server/e2e_support.h"
#include "tests/server/server_process.h"

namespace vton {
namespace {

namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
namespace net = boost::asio;
using tcp = net::ip::tcp;
using testing::ServerProcess;

// A blocking WebSocket client with a receive timeout, so a missing answer fails the test
// instead of hanging it.
class WsClient {
 public:
  struct Options {
    std::string origin;                     // "" = no Origin header (not a browser)
    std::vector<std::string> protocols = {"vton.v1"};
    std::string authorization;              // an Authorization header
    std::string target = "/v1/session";
  };

  static Options Origin(std::string origin) {
    Options o;
    o.origin = std::move(origin);
    return o;
  }
  static Options Protocols(std::vector<std::string> protocols) {
    Options o;
    o.protocols = std::move(protocols);
    return o;
  }
  static Options Target(std::string target) {
    Options o;
    o.target = std::move(target);
    return o;
  }

  bool Open(int port) { return Open(port, Options()); }
  // Connects and upgrades; false with the HTTP status and body when refused.
  bool Open(int port, const Options& o) {
    tcp::resolver resolver(ioc_);
    net::connect(ws_.next_layer(), resolver.resolve("127.0.0.1", std::to_string(port)));
    timeval tv{20, 0};
    setsockopt(ws_.next_layer().native_handle(), SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof(tv));
    ws_.set_option(websocket::stream_base::decorator([o](websocket::request_type& req) {
      if (!o.origin.empty()) req.set(http::field::origin, o.origin);
      std::string protocols;
      for (const auto& p : o.protocols) protocols += (protocols.empty() ? "" : ", ") + p;
      if (!protocols.empty()) req.set(http::field::sec_websocket_protocol, protocols);
      if (!o.authorization.empty()) req.set(http::field::authorization, o.authorization);
    }));
    ws_.read_message_max(64 << 20);
    beast::error_code ec;
    ws_.handshake(response_, "127.0.0.1:" + std::to_string(port), o.target, ec);
    if (ec) return false;
    ws_.binary(true);
    return true;
  }
  const websocket::response_type& response() const { return response_; }  // after a successful Open

  bool Send(const v1::ClientMessage& m) {
    beast::error_code ec;
    ws_.write(net::buffer(m.SerializeAsString()), ec);
    return !ec;
  }
  bool SendRaw(const std::string& bytes, bool binary = true) {
    beast::error_code ec;
    ws_.binary(binary);
    ws_.write(net::buffer(bytes), ec);
    ws_.binary(true);
    return !ec;
  }
  bool SendConfig(const v1::SessionConfig& c) {
    v1::ClientMessage m;
    *m.mutable_config() = c;
    return Send(m);
  }
  bool SendFrame(const v1::Frame& f) {
    v1::ClientMessage m;
    *m.mutable_frame() = f;
    return Send(m);
  }
  // The next server message; nullopt once the server closed (close_code() says how).
  std::optional<v1::ServerMessage> Read() {
    beast::flat_buffer buffer;
    beast::error_code ec;
    ws_.read(buffer, ec);
    if (ec) return std::nullopt;
    v1::ServerMessage m;
    EXPECT_TRUE(m.ParseFromString(beast::buffers_to_string(buffer.data())));
    return m;
  }
  // Reads until the close; the SessionEnded message before it, if any.
  std::optional<v1::SessionEnded> ReadToEnd(std::vector<v1::Result>* results = nullptr) {
    std::optional<v1::SessionEnded> ended;
    while (auto m = Read()) {
      if (m->has_ended()) ended = m->ended();
      if (m->has_result() && results) results->push_back(m->result());
    }
    return ended;
  }
  int close_code() const { return ws_.reason().code; }
  std::string close_reason() const { return std::string(ws_.reason().reason.data(), ws_.reason().reason.size()); }
  void Close() {
    beast::error_code ec;
    ws_.close(websocket::close_code::normal, ec);
  }

 private:
  net::io_context ioc_;
  websocket::stream<tcp::socket> ws_{ioc_};
  websocket::response_type response_;
};

// A plain HTTP GET; status and body (and the Content-Encoding, if any).
struct HttpAnswer {
  int status = 0;
  std::string body, encoding, type;
};
HttpAnswer Get(int port, const std::string& target, const std::string& accept_encoding = "",
               const std::string& authorization = "") {
  net::io_context ioc;
  tcp::socket socket(ioc);
  tcp::resolver resolver(ioc);
  net::connect(socket, resolver.resolve("127.0.0.1", std::to_string(port)));
  http::request<http::empty_body> req{http::verb::get, target, 11};
  req.set(http::field::host, "127.0.0.1:" + std::to_string(port));
  if (!accept_encoding.empty()) req.set(http::field::accept_encoding, accept_encoding);
  if (!authorization.empty()) req.set(http::field::authorization, authorization);
  http::write(socket, req);
  beast::flat_buffer buffer;
  http::response<http::string_body> res;
  http::read(socket, buffer, res);
  return {static_cast<int>(res.result_int()), res.body(), std::string(res[http::field::content_encoding]),
          std::string(res[http::field::content_type])};
}

// An upgrade request the server refuses, read as plain HTTP: its status and body.
HttpAnswer RefusedUpgrade(int port, const WsClient::Options& o) {
  net::io_context ioc;
  tcp::socket socket(ioc);
  tcp::resolver resolver(ioc);
  net::connect(socket, resolver.resolve("127.0.0.1", std::to_string(port)));
  http::request<http::empty_body> req{http::verb::get, o.target, 11};
  req.set(http::field::host, "127.0.0.1:" + std::to_string(port));
  req.set(http::field::connection, "Upgrade");
  req.set(http::field::upgrade, "websocket");
  req.set(http::field::sec_websocket_version, "13");
  req.set(http::field::sec_websocket_key, "dGhlIHNhbXBsZSBub25jZQ==");
  if (!o.origin.empty()) req.set(http::field::origin, o.origin);
  std::string protocols;
  for (const auto& p : o.protocols) protocols += (protocols.empty() ? "" : ", ") + p;
  if (!protocols.empty()) req.set(http::field::sec_websocket_protocol, protocols);
  http::write(socket, req);
  beast::flat_buffer buffer;
  http::response<http::string_body> res;
  http::read(socket, buffer, res);
  return {static_cast<int>(res.result_int()), res.body(), "", std::string(res[http::field::content_type])};
}

std::string Metrics(const ServerProcess& server) { return Get(server.http_port(), "/metrics").body; }

double Metric(const std::string& text, const std::string& series) {
  const std::regex re("(^|\\n)" + std::regex_replace(series, std::regex(R"([{}\\.\[\]()+*?^$|])"), R"(\$&)") +
                      " ([0-9.e+-]+)");
  std::smatch m;
  return std::regex_search(text, m, re) ? std::stod(m[2]) : -1;
}

class WebSocketE2E : public ::testing::Test {
 protected:
  void SetUp() override {
    if (Env("VTON_EVAL_DATASET").empty()) GTEST_SKIP() << "run through ctest (needs tools.synth_eval)";
    ASSERT_FALSE(TestClip().jpegs.empty()) << "no clip in " << Env("VTON_EVAL_DATASET");
  }
  std::string OwnOrigin(const ServerProcess& s) const { return "http://127.0.0.1:" + std::to_string(s.web_port()); }
};

// Lockstep over both transports, each frame sent after the previous result: the same
// frames give the same results (the same session code behind both), to the last bit of
// every pose, keypoint and display decision.
TEST_F(WebSocketE2E, TheSameSessionOverGrpcAndWebSocketGivesTheSameResults) {
  ServerProcess server({});
  ASSERT_TRUE(server.ok() && server.web_port() > 0) << server.log();
  const Clip& clip = TestClip();
  v1::SessionConfig config = ClipConfig(clip);
  config.mutable_outputs()->set_leg_mask(true);
  const size_t n = std::min<size_t>(clip.jpegs.size(), 20);

  std::vector<v1::Result> over_grpc;
  {
    auto client = Connect(server);
    Collector got;
    auto stream = client->Open(config, got.Callbacks());
    ASSERT_TRUE(stream->WaitAccepted(10s));
    for (size_t i = 0; i < n; ++i) {
      stream->Send(MakeFrame(i + 1, clip.jpegs[i]));
      ASSERT_TRUE(got.WaitFor(i + 1)) << "gRPC frame " << i + 1;
    }
    stream->CloseSend();
    ASSERT_TRUE(stream->Wait().ok());
    over_grpc = got.results();
  }
  std::vector<v1::Result> over_ws;
  {
    WsClient ws;
    ASSERT_TRUE(ws.Open(server.web_port(), WsClient::Origin(OwnOrigin(server))));
    EXPECT_EQ(ws.response()[http::field::sec_websocket_protocol], "vton.v1");
    ASSERT_TRUE(ws.SendConfig(config));
    auto accepted = ws.Read();
    ASSERT_TRUE(accepted && accepted->has_accepted());
    EXPECT_FALSE(accepted->accepted().session_id().empty());
    EXPECT_EQ(accepted->accepted().effective_config().frame_width(), config.frame_width());
    for (size_t i = 0; i < n; ++i) {
      ASSERT_TRUE(ws.SendFrame(MakeFrame(i + 1, clip.jpegs[i])));
      auto m = ws.Read();
      ASSERT_TRUE(m && m->has_result()) << "WebSocket frame " << i + 1;
      over_ws.push_back(m->result());
    }
    ws.Close();
  }
  ASSERT_EQ(over_grpc.size(), n);
  ASSERT_EQ(over_ws.size(), n);
  int shoes = 0;
  for (size_t i = 0; i < n; ++i) {
    v1::Result a = over_grpc[i], b = over_ws[i];
    EXPECT_EQ(a.status().code(), v1::FRAME_OK);
    a.clear_timings();  // wall times differ; everything else must not
    b.clear_timings();
    EXPECT_EQ(a.SerializeAsString(), b.SerializeAsString()) << "frame " << i + 1 << "\ngRPC: " << a.ShortDebugString()
                                                            << "\nWebSocket: " << b.ShortDebugString();
    shoes += a.shoes_size();
  }
  EXPECT_GT(shoes, static_cast<int>(n));  // two shoes on most frames: a real comparison
  // Both sessions ended cleanly, each counted under its transport.
  const std::string m = Metrics(server);
  EXPECT_EQ(Metric(m, R"(vton_transport_sessions_total{transport="grpc"})"), 1) << m.substr(0, 3000);
  EXPECT_EQ(Metric(m, R"(vton_transport_sessions_total{transport="websocket"})"), 1);
  EXPECT_EQ(Metric(m, R"(vton_transport_results_sent_total{transport="websocket"})"), static_cast<double>(n));
  EXPECT_EQ(server.Stop(), 0);
}

// Each bad input gets its status, naming what was wrong, while a gRPC session beside
// them goes on getting every result.
TEST_F(WebSocketE2E, BadInputGetsItsStatusAndDisturbsNoOtherSession) {
  ServerProcess server({"--max-frame-bytes", "200000"});
  ASSERT_TRUE(server.ok() && server.web_port() > 0) << server.log();
  const Clip& clip = TestClip();
  const v1::SessionConfig config = ClipConfig(clip);

  // The session beside: a frame every 30 ms for the whole test.
  auto client = Connect(server);
  Collector beside;
  auto stream = client->Open(config, beside.Callbacks());
  ASSERT_TRUE(stream->WaitAccepted(10s));
  std::atomic<bool> stop{false};
  std::atomic<int> sent{0};
  std::thread sender([&] {
    while (!stop) {
      const int i = ++sent;
      stream->Send(MakeFrame(i, clip.jpegs[i % clip.jpegs.size()]));
      std::this_thread::sleep_for(30ms);
    }
  });
  auto expect_end = [&](WsClient& ws, absl::StatusCode code, const std::string& words, const std::string& what) {
    auto ended = ws.ReadToEnd();
    ASSERT_TRUE(ended) << what << ": no SessionEnded";
    EXPECT_EQ(ended->code(), static_cast<int>(code)) << what << ": " << ended->message();
    EXPECT_EQ(ended->code_name(), absl::StatusCodeToString(code)) << what;
    EXPECT_NE(ended->message().find(words), std::string::npos) << what << ": " << ended->message();
    EXPECT_EQ(ws.close_code(), 4000 + static_cast<int>(code)) << what;
  };

  {  // Not a protobuf message.
    WsClient ws;
    ASSERT_TRUE(ws.Open(server.web_port()));
    ws.SendRaw(std::string("\xff\xff\xff\xff not a ClientMessage", 25));
    expect_end(ws, absl::StatusCode::kInvalidArgument, "WebSocket message 1 (25 bytes) does not parse", "garbage");
  }
  {  // A text message.
    WsClient ws;
    ASSERT_TRUE(ws.Open(server.web_port()));
    ws.SendRaw("{\"config\": {}}", /*binary=*/false);
    expect_end(ws, absl::StatusCode::kInvalidArgument, "is text", "text message");
  }
  {  // A frame first.
    WsClient ws;
    ASSERT_TRUE(ws.Open(server.web_port()));
    ws.SendFrame(MakeFrame(1, clip.jpegs[0]));
    expect_end(ws, absl::StatusCode::kInvalidArgument, "a Frame before the SessionConfig", "frame first");
  }
  {  // A config with a bad field: named with its value.
    WsClient ws;
    ASSERT_TRUE(ws.Open(server.web_port()));
    v1::SessionConfig bad = config;
    bad.set_frame_width(0);
    ws.SendConfig(bad);
    expect_end(ws, absl::StatusCode::kInvalidArgument, "config.frame_width = 0", "bad config");
  }
  {  // A second config.
    WsClient ws;
    ASSERT_TRUE(ws.Open(server.web_port()));
    ws.SendConfig(config);
    ASSERT_TRUE(ws.Read()->has_accepted());
    ws.SendConfig(config);
    expect_end(ws, absl::StatusCode::kInvalidArgument, "a second SessionConfig", "second config");
  }
  {  // A corrupt frame, an oversize frame and a wrong-size frame: each a FrameStatus, and
     // the session goes on to answer a good frame.
    WsClient ws;
    ASSERT_TRUE(ws.Open(server.web_port()));
    ws.SendConfig(config);
    ASSERT_TRUE(ws.Read()->has_accepted());
    std::string corrupt = clip.jpegs[0];
    corrupt.resize(corrupt.size() / 3);
    ws.SendFrame(MakeFrame(1, corrupt));
    auto r1 = ws.Read();
    ASSERT_TRUE(r1 && r1->has_result());
    EXPECT_EQ(r1->result().status().code(), v1::FRAME_DECODE_ERROR) << r1->result().status().message();
    ws.SendFrame(MakeFrame(2, std::string(300000, 'x')));
    auto r2 = ws.Read();
    ASSERT_TRUE(r2 && r2->has_result());
    EXPECT_EQ(r2->result().status().code(), v1::FRAME_TOO_LARGE);
    EXPECT_NE(r2->result().status().message().find("300000 bytes"), std::string::npos) << r2->result().status().message();
    cv::Mat small;
    cv::resize(clip.decoded[0], small, cv::Size(320, 240));
    std::vector<uchar> jpeg;
    cv::imencode(".jpg", small, jpeg);
    ws.SendFrame(MakeFrame(3, std::string(jpeg.begin(), jpeg.end())));
    auto r3 = ws.Read();
    ASSERT_TRUE(r3 && r3->has_result());
    EXPECT_EQ(r3->result().status().code(), v1::FRAME_SIZE_MISMATCH);
    ws.SendFrame(MakeFrame(4, clip.jpegs[0]));
    auto r4 = ws.Read();
    ASSERT_TRUE(r4 && r4->has_result());
    EXPECT_EQ(r4->result().status().code(), v1::FRAME_OK);
    EXPECT_GT(r4->result().shoes_size(), 0);
    ws.Close();
  }
  {  // A message over the WebSocket limit (4 x max-frame-bytes, at least 32 MB): the
     // server stops reading and closes with 1009 "message too big" (the client, still
     // sending, may see the connection reset instead); the session ends RESOURCE_EXHAUSTED.
    WsClient ws;
    ASSERT_TRUE(ws.Open(server.web_port()));
    ws.SendConfig(config);
    ASSERT_TRUE(ws.Read()->has_accepted());
    ws.SendFrame(MakeFrame(1, std::string(40 << 20, 'x')));
    std::vector<v1::Result> results;
    ws.ReadToEnd(&results);
    EXPECT_TRUE(results.empty());
    EXPECT_TRUE(ws.close_code() == static_cast<int>(websocket::close_code::too_big) || ws.close_code() == 0)
        << ws.close_code();
  }
  {  // A wrong Origin: refused before the upgrade, with the origin named.
    WsClient ws;
    EXPECT_FALSE(ws.Open(server.web_port(), WsClient::Origin("http://evil.example")));
    const auto refused = RefusedUpgrade(server.web_port(), WsClient::Origin("http://evil.example"));
    EXPECT_EQ(refused.status, 403);
    EXPECT_NE(refused.body.find("'http://evil.example' is not allowed"), std::string::npos) << refused.body;
  }
  {  // No 'vton.v1' among the offered subprotocols; a token in the URL.
    WsClient a, b;
    EXPECT_FALSE(a.Open(server.web_port(), WsClient::Protocols({"chat"})));
    EXPECT_EQ(RefusedUpgrade(server.web_port(), WsClient::Protocols({"chat"})).status, 400);
    EXPECT_FALSE(b.Open(server.web_port(), WsClient::Target("/v1/session?token=s3cret")));
    const auto refused = RefusedUpgrade(server.web_port(), WsClient::Target("/v1/session?token=s3cret"));
    EXPECT_EQ(refused.status, 400);
    EXPECT_NE(refused.body.find("takes no query"), std::string::npos) << refused.body;
  }
  stop = true;
  sender.join();
  stream->CloseSend();
  ASSERT_TRUE(stream->Wait().ok());
  // The session beside got every frame answered or counted as dropped, all OK.
  const auto results = beside.results();
  ASSERT_FALSE(results.empty());
  EXPECT_EQ(results.back().frames_received(), static_cast<uint64_t>(sent));
  EXPECT_EQ(results.back().frames_dropped() + results.size(), static_cast<uint64_t>(sent));
  for (const auto& r : results) EXPECT_EQ(r.status().code(), v1::FRAME_OK) << r.status().message();
  // Every WebSocket session has ended and is counted by its code.
  const std::string m = Metrics(server);
  EXPECT_EQ(Metric(m, R"(vton_transport_sessions{transport="websocket"})"), 0) << m.substr(0, 3000);
  EXPECT_EQ(Metric(m, R"(vton_streams_ended_total{code="INVALID_ARGUMENT",transport="websocket"})"), 5);
  EXPECT_EQ(Metric(m, R"(vton_streams_ended_total{code="RESOURCE_EXHAUSTED",transport="websocket"})"), 1);
  EXPECT_EQ(server.Stop(), 0);
}

TEST_F(WebSocketE2E, TokensTravelInTheConfigOrTheSubprotocolNeverTheUrl) {
  const std::string tokens = (std::filesystem::temp_directory_path() / "vton_ws_tokens.txt").string();
  std::ofstream(tokens) << "kiosk-token-1\n";
  ServerProcess server({"--auth-tokens", tokens});
  ASSERT_TRUE(server.ok() && server.web_port() > 0) << server.log();
  const v1::SessionConfig config = ClipConfig(TestClip());
  auto expect_unauthenticated = [&](WsClient& ws, const std::string& words, const std::string& what) {
    auto ended = ws.ReadToEnd();
    ASSERT_TRUE(ended) << what;
    EXPECT_EQ(ended->code(), static_cast<int>(absl::StatusCode::kUnauthenticated)) << what << ": " << ended->message();
    EXPECT_NE(ended->message().find(words), std::string::npos) << what << ": " << ended->message();
    EXPECT_EQ(ws.close_code(), 4016) << what;
  };
  {  // No token at all.
    WsClient ws;
    ASSERT_TRUE(ws.Open(server.web_port()));
    ws.SendConfig(config);
    expect_unauthenticated(ws, "no bearer token", "no token");
  }
  {  // A wrong token in the config.
    WsClient ws;
    ASSERT_TRUE(ws.Open(server.web_port()));
    v1::SessionConfig c = config;
    c.set_auth_token("wrong");
    ws.SendConfig(c);
    expect_unauthenticated(ws, "not valid", "wrong token in the config");
  }
  {  // A wrong token as the subprotocol: refused before any message.
    WsClient ws;
    ASSERT_TRUE(ws.Open(server.web_port(), WsClient::Protocols({"vton.v1", "bearer.wrong"})));
    expect_unauthenticated(ws, "not valid", "wrong subprotocol token");
  }
  for (int way = 0; way < 3; ++way) {  // The right token, each way.
    WsClient ws;
    WsClient::Options o;
    v1::SessionConfig c = config;
    if (way == 0) c.set_auth_token("kiosk-token-1");
    if (way == 1) o.protocols = {"vton.v1", "bearer.kiosk-token-1"};
    if (way == 2) o.authorization = "Bearer kiosk-token-1";
    ASSERT_TRUE(ws.Open(server.web_port(), o));
    ws.SendConfig(c);
    auto accepted = ws.Read();
    ASSERT_TRUE(accepted && accepted->has_accepted()) << "way " << way;
    EXPECT_TRUE(accepted->accepted().effective_config().auth_token().empty()) << "the token is never echoed";
    ws.SendFrame(MakeFrame(1, TestClip().jpegs[0]));
    auto r = ws.Read();
    ASSERT_TRUE(r && r->has_result()) << "way " << way;
    EXPECT_EQ(r->result().status().code(), v1::FRAME_OK);
    ws.Close();
  }
  // The catalog over HTTP wants the token too.
  EXPECT_EQ(Get(server.web_port(), "/v1/assets").status, 401);
  EXPECT_EQ(Get(server.web_port(), "/v1/assets", "", "Bearer wrong").status, 401);
  EXPECT_EQ(Get(server.web_port(), "/v1/assets", "", "Bearer kiosk-token-1").status, 200);
  EXPECT_EQ(server.Stop(), 0);
  // The token never reaches the log.
  EXPECT_EQ(server.log().find("kiosk-token-1"), std::string::npos);
}

TEST_F(WebSocketE2E, AnAllowListOfOriginsIsConfigurable) {
  ServerProcess server({"--web-allowed-origins", "https://shop.example"});
  ASSERT_TRUE(server.ok() && server.web_port() > 0) << server.log();
  WsClient allowed, own;
  EXPECT_TRUE(allowed.Open(server.web_port(), WsClient::Origin("https://shop.example")));
  EXPECT_FALSE(own.Open(server.web_port(), WsClient::Origin(OwnOrigin(server))));  // not on the list
  EXPECT_EQ(RefusedUpgrade(server.web_port(), WsClient::Origin(OwnOrigin(server))).status, 403);
  allowed.Close();
  EXPECT_EQ(server.Stop(), 0);
}

// SIGTERM ends WebSocket sessions as it ends gRPC ones: UNAVAILABLE ("reconnect"), after
// the frame in flight; the idle timeout ends a silent one with DEADLINE_EXCEEDED.
TEST_F(WebSocketE2E, DrainAndIdleTimeoutEndWebSocketSessions) {
  {
    ServerProcess server({"--idle-timeout-s", "1"});
    ASSERT_TRUE(server.ok() && server.web_port() > 0) << server.log();
    WsClient ws;
    ASSERT_TRUE(ws.Open(server.web_port()));
    ws.SendConfig(ClipConfig(TestClip()));
    ASSERT_TRUE(ws.Read()->has_accepted());
    auto ended = ws.ReadToEnd();
    ASSERT_TRUE(ended);
    EXPECT_EQ(ended->code_name(), "DEADLINE_EXCEEDED") << ended->message();
    EXPECT_EQ(server.Stop(), 0);
  }
  {
    ServerProcess server({});
    ASSERT_TRUE(server.ok() && server.web_port() > 0) << server.log();
    WsClient ws;
    ASSERT_TRUE(ws.Open(server.web_port()));
    ws.SendConfig(ClipConfig(TestClip()));
    ASSERT_TRUE(ws.Read()->has_accepted());
    ws.SendFrame(MakeFrame(1, TestClip().jpegs[0]));
    kill(server.pid(), SIGTERM);
    std::vector<v1::Result> results;
    auto ended = ws.ReadToEnd(&results);
    ASSERT_TRUE(ended);
    EXPECT_EQ(ended->code_name(), "UNAVAILABLE") << ended->message();
    EXPECT_EQ(ws.close_code(), 4014);
    EXPECT_LE(results.size(), 1u);  // the frame in flight is answered, or was not taken
    EXPECT_EQ(server.Stop(), 0);
    EXPECT_NE(server.log().find("every stream ended cleanly"), std::string::npos) << server.log();
  }
}

TEST_F(WebSocketE2E, ThePageTheShoesAndTheCatalogAreServed) {
  ServerProcess server({});
  ASSERT_TRUE(server.ok() && server.web_port() > 0) << server.log();
  const int port = server.web_port();
  // The page (built by the vton_web target), gzipped for a browser that takes it.
  const auto page = Get(port, "/");
  EXPECT_EQ(page.status, 200) << page.body;
  EXPECT_NE(page.body.find("<html"), std::string::npos);
  EXPECT_EQ(page.type, "text/html; charset=utf-8");
  const auto gz = Get(port, "/", "gzip, deflate");
  EXPECT_EQ(gz.status, 200);
  EXPECT_EQ(gz.encoding, "gzip");
  EXPECT_LT(gz.body.size(), page.body.size());
  // The catalog as JSON, with where each glTF is served; that file is served.
  const auto assets = Get(port, "/v1/assets");
  ASSERT_EQ(assets.status, 200);
  EXPECT_EQ(assets.type, "application/json");
  const std::regex url(R"re("modelUrl":"(/assets/shoes/[^"]+)")re");
  std::smatch m;
  ASSERT_TRUE(std::regex_search(assets.body, m, url)) << assets.body.substr(0, 500);
  const auto glb = Get(port, m[1]);
  EXPECT_EQ(glb.status, 200) << m[1];
  EXPECT_GT(glb.body.size(), 10000u);
  EXPECT_NE(assets.body.find("Materials Variants Shoe \u00a9 2020 Shopify, Inc., CC BY 4.0"), std::string::npos);
  // Nothing outside the served folders; nothing that is not there.
  EXPECT_EQ(Get(port, "/assets/shoes/../catalog.json").status, 404);
  EXPECT_EQ(Get(port, "/assets/shoes/%2e%2e/catalog.json").status, 404);
  EXPECT_EQ(Get(port, "/../CMakeLists.txt").status, 404);
  EXPECT_EQ(Get(port, "/no-such-file.js").status, 404);
  // A request target without its leading '/' (Beast's parser lets it through) is refused,
  // and the server goes on.
  EXPECT_EQ(Get(port, "?x").status, 400);
  EXPECT_EQ(Get(port, "/").status, 200);
  // Before its config, a session's message is at most 64 KiB: a larger first message
  // closes it (1009) before the server buffers it.
  {
    WsClient ws;
    ASSERT_TRUE(ws.Open(port));
    ws.SendRaw(std::string(200 << 10, 'x'));
    EXPECT_FALSE(ws.Read().has_value());
    EXPECT_TRUE(ws.close_code() == static_cast<int>(websocket::close_code::too_big) || ws.close_code() == 0)
        << ws.close_code();
  }
  EXPECT_EQ(server.Stop(), 0);
}

}  // namespace
}  // namespace vton
