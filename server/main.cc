// vton-server: the VTONShoes try-on service. `vton-server --help` lists the flags;
// deploy/vton-server.yaml documents the same keys for --config.
#include <signal.h>
#include <unistd.h>

#include <cerrno>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <opencv2/core/utility.hpp>
#include <sstream>

#include "absl/strings/str_cat.h"
#include "grpcpp/ext/proto_server_reflection_plugin.h"
#include "grpcpp/grpcpp.h"
#include "grpcpp/health_check_service_interface.h"
#include "server/config.h"
#include "server/engine.h"
#include "server/http_endpoint.h"
#include "server/logging.h"
#include "server/metrics.h"
#include "server/service.h"
#include "server/session_manager.h"
#include "server/web_endpoint.h"
#include "spdlog/spdlog.h"

namespace {

// SIGTERM / SIGINT reach whichever thread the kernel picks (some libraries start threads
// before main could block signals), so the handler only writes the signal number to a
// pipe that main waits on (async-signal-safe).
int g_signal_pipe[2] = {-1, -1};
void OnSignal(int sig) {
  const char c = static_cast<char>(sig);
  [[maybe_unused]] ssize_t n = write(g_signal_pipe[1], &c, 1);
}

std::string ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

}  // namespace

int main(int argc, char** argv) {
  using namespace vton::server;
  if (pipe(g_signal_pipe) != 0) {
    std::perror("vton-server: pipe");
    return 1;
  }
  struct sigaction sa = {};
  sa.sa_handler = OnSignal;
  sigemptyset(&sa.sa_mask);
  sa.sa_flags = SA_RESTART;
  sigaction(SIGTERM, &sa, nullptr);
  sigaction(SIGINT, &sa, nullptr);

  int exit_code = 0;
  auto config = ParseServerConfig(argc, argv, &exit_code);
  if (!config.ok()) {
    if (!config.status().message().empty() && exit_code != 0) {
      std::fprintf(stderr, "vton-server: %s\n", std::string(config.status().message()).c_str());
    }
    return exit_code;
  }
  if (absl::Status s = ConfigureLogging(config->log_level, config->log_format); !s.ok()) {
    std::fprintf(stderr, "vton-server: %s\n", std::string(s.message()).c_str());
    return 2;
  }
  cv::setNumThreads(config->cv_threads);

  Metrics metrics;
  ServerMetrics server_metrics(&metrics);
  const auto t_load = std::chrono::steady_clock::now();
  auto engine = Engine::Create(config->engine, &metrics);
  if (!engine.ok()) {
    std::fprintf(stderr, "vton-server: %s\n", engine.status().ToString().c_str());
    return 1;
  }
  spdlog::info("models loaded in {:.2f} s; {} workers; batches: detector {} / {} us, classifier {} / {} us, "
               "KeyPointLoc {} / {} us; rendering: {}",
               std::chrono::duration<double>(std::chrono::steady_clock::now() - t_load).count(),
               (*engine)->workers(), config->engine.detector_batch.max_batch_size,
               config->engine.detector_batch.max_queue_delay_us, config->engine.classifier_batch.max_batch_size,
               config->engine.classifier_batch.max_queue_delay_us, config->engine.keypointloc_batch.max_batch_size,
               config->engine.keypointloc_batch.max_queue_delay_us,
               (*engine)->render_available() ? "on" : (*engine)->render_error());
  SessionManager sessions(engine->get(), &server_metrics, config->service);
  TryOnService service(&sessions);

  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  grpc::ServerBuilder builder;
  std::shared_ptr<grpc::ServerCredentials> creds = grpc::InsecureServerCredentials();
  if (!config->tls_cert.empty()) {
    grpc::SslServerCredentialsOptions ssl;
    ssl.pem_key_cert_pairs.push_back({ReadFile(config->tls_key), ReadFile(config->tls_cert)});
    creds = grpc::SslServerCredentials(ssl);
  }
  int port = 0;
  builder.AddListeningPort(config->listen, creds, &port);
  builder.RegisterService(&service);
  // gRPC's own limit well above the frame limit: an oversized frame then gets its
  // FRAME_TOO_LARGE result and the session goes on, instead of gRPC ending the stream.
  builder.SetMaxReceiveMessageSize(
      static_cast<int>(MaxMessageBytes(config->service.limits)));
  builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_TIME_MS, static_cast<int>(config->keepalive_time_s * 1000));
  builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_TIMEOUT_MS, static_cast<int>(config->keepalive_timeout_s * 1000));
  builder.AddChannelArgument(GRPC_ARG_HTTP2_MIN_RECV_PING_INTERVAL_WITHOUT_DATA_MS, 5000);
  builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_PERMIT_WITHOUT_CALLS, 1);
  std::unique_ptr<grpc::Server> server = builder.BuildAndStart();
  if (!server || port == 0) {
    std::fprintf(stderr, "vton-server: --listen = '%s': cannot listen there\n", config->listen.c_str());
    return 1;
  }
  server->GetHealthCheckService()->SetServingStatus("vton.v1.TryOn", true);
  const std::string host = config->listen.substr(0, config->listen.rfind(':'));

  std::unique_ptr<HttpEndpoint> http;
  if (!config->metrics_listen.empty()) {
    auto h = HttpEndpoint::Start(config->metrics_listen,
                                 {[&metrics] { return metrics.RenderText(); }, [&sessions] { return !sessions.draining(); }});
    if (!h.ok()) {
      std::fprintf(stderr, "vton-server: %s\n", std::string(h.status().message()).c_str());
      return 1;
    }
    http = std::move(*h);
  }
  std::unique_ptr<WebEndpoint> web;
  if (!config->web.listen.empty()) {
    auto w = WebEndpoint::Start(config->web, &sessions);
    if (!w.ok()) {
      std::fprintf(stderr, "vton-server: %s\n", std::string(w.status().message()).c_str());
      return 1;
    }
    web = std::move(*w);
    if (!std::filesystem::is_regular_file(std::filesystem::path(config->web.root) / "index.html")) {
      spdlog::warn("--web-root = '{}' has no index.html: the page is not built (cmake --build ... --target vton_web); "
                   "the WebSocket sessions work without it", config->web.root);
    }
  }
  std::printf("vton-server: listening on %s:%d (%s%s); server id '%s'\n", host.c_str(), port,
              config->tls_cert.empty() ? "plaintext" : "TLS",
              config->service.bearer_tokens.empty() ? "" : ", bearer tokens required", config->server_id.c_str());
  if (web) {
    const std::string web_host = web->host() == "0.0.0.0" ? "127.0.0.1" : web->host();
    std::printf("vton-server: try-on page on %s://%s:%d/ (WebSocket sessions at /v1/session)\n",
                web->tls() ? "https" : "http", web_host.c_str(), web->port());
  }
  if (http) std::printf("vton-server: metrics on http://%s:%d/metrics (also /healthz, /readyz)\n", http->host().c_str(), http->port());
  std::printf("vton-server: stop with Ctrl-C or SIGTERM (drains open sessions)\n");
  std::fflush(stdout);

  char c = 0;
  while (read(g_signal_pipe[0], &c, 1) < 0 && errno == EINTR) {
  }
  const int sig = c;
  // A second signal while draining changes nothing (the drain has its own deadline): the
  // handler stays, and nobody reads the pipe any more.
  const auto t_drain = std::chrono::steady_clock::now();
  spdlog::info("{}: draining {} sessions (at most {} s)", sig == SIGTERM ? "SIGTERM" : "SIGINT", sessions.sessions(),
               config->drain_timeout_s);
  server->GetHealthCheckService()->SetServingStatus("vton.v1.TryOn", false);
  sessions.BeginDrain();
  const bool drained = sessions.WaitForSessions(std::chrono::milliseconds(static_cast<int64_t>(config->drain_timeout_s * 1000)));
  server->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(1));
  (*engine)->Stop();
  web.reset();  // after the engine: no result can reach a WebSocket the endpoint let go of
  http.reset();
  std::printf("vton-server: stopped after %.2f s of draining (%s); %.0f sessions served, %.0f frames received, "
              "%.0f results sent, %.0f dropped\n",
              std::chrono::duration<double>(std::chrono::steady_clock::now() - t_drain).count(),
              drained ? "every stream ended cleanly" : "some streams were cut at the deadline",
              server_metrics.sessions_total->value(), server_metrics.frames_received->value(),
              server_metrics.results_sent->value(), server_metrics.frames_dropped->value());
  return 0;
}
