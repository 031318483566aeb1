#pragma once

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "server/engine.h"
#include "server/session_manager.h"
#include "server/web_endpoint.h"

namespace vton::server {

// Everything vton-server runs with. Defaults are the embedded configuration: with no
// flags it serves the shipped models and catalog on 127.0.0.1:50051 (gRPC) and the
// try-on page on http://127.0.0.1:8080. Flags and the YAML
// file (--config) use the same names; a flag given on the command line wins over the
// file. deploy/vton-server.yaml documents every key.
struct ServerConfig {
  std::string listen = "127.0.0.1:50051";  // host:port (port 0 = any free port)
  std::string metrics_listen = "127.0.0.1:9464";  // /metrics, /healthz, /readyz; "" = off
  std::string server_id;                   // default: the host name
  int cv_threads = 1;                      // cv::setNumThreads, once, at start
  double keepalive_time_s = 20, keepalive_timeout_s = 10;
  double drain_timeout_s = 10;             // SIGTERM: how long open streams may take to end
  std::string tls_cert, tls_key;           // PEM files; both or neither (neither: plaintext)
  std::string auth_tokens_file;            // one bearer token per line; "" = no authentication
  std::string log_level = "info";
  std::string log_format = "text";  // text or json (logging.h)
  EngineOptions engine;
  ServiceOptions service;
  // The page and the WebSocket transport (web_endpoint.h); TLS from tls_cert / tls_key.
  // Default root: the build's web/ output; assets: the catalog's folder.
  WebOptions web;
  absl::Status Validate() const;
};

// Parses vton-server's command line (CLI11) and the YAML file it names. Returns the
// config, or an error naming the flag or key and its value; `--help` prints usage to
// stdout and sets *exit_code = 0 (a parse error prints it and sets 2).
absl::StatusOr<ServerConfig> ParseServerConfig(int argc, char** argv, int* exit_code);

}  // namespace vton::server
