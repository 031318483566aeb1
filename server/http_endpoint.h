#pragma once

#include <functional>
#include <memory>
#include <string>
#include <thread>

#include "absl/status/statusor.h"

namespace httplib {
class Server;
}

namespace vton::server {

// The operations endpoint over plain HTTP (cpp-httplib, its own thread):
//   GET /metrics  Prometheus text format (Metrics::RenderText)
//   GET /healthz  200 while the process serves at all
//   GET /readyz   200 while it admits sessions; 503 while draining
class HttpEndpoint {
 public:
  struct Handlers {
    std::function<std::string()> metrics;
    std::function<bool()> ready;
  };
  // address: host:port (port 0 = any free port).
  static absl::StatusOr<std::unique_ptr<HttpEndpoint>> Start(const std::string& address, Handlers handlers);
  ~HttpEndpoint();
  int port() const { return port_; }
  const std::string& host() const { return host_; }

 private:
  HttpEndpoint() = default;
  std::unique_ptr<httplib::Server> server_;
  std::thread thread_;
  std::string host_;
  int port_ = 0;
};

}  // namespace vton::server
