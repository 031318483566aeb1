#include "server/http_endpoint.h"

#include <httplib.h>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"

namespace vton::server {

absl::StatusOr<std::unique_ptr<HttpEndpoint>> HttpEndpoint::Start(const std::string& address, Handlers handlers) {
  const size_t colon = address.rfind(':');
  int port = -1;
  if (colon == std::string::npos || !absl::SimpleAtoi(address.substr(colon + 1), &port) || port < 0 || port > 65535) {
    return absl::InvalidArgumentError(absl::StrCat("--metrics-listen = '", address, "': give host:port"));
  }
  std::unique_ptr<HttpEndpoint> e(new HttpEndpoint());
  e->host_ = address.substr(0, colon);
  e->server_ = std::make_unique<httplib::Server>();
  auto metrics = handlers.metrics;
  auto ready = handlers.ready;
  e->server_->Get("/metrics", [metrics](const httplib::Request&, httplib::Response& res) {
    res.set_content(metrics(), "text/plain; version=0.0.4; charset=utf-8");
  });
  e->server_->Get("/healthz", [](const httplib::Request&, httplib::Response& res) { res.set_content("ok\n", "text/plain"); });
  e->server_->Get("/readyz", [ready](const httplib::Request&, httplib::Response& res) {
    const bool ok = ready();
    res.status = ok ? 200 : 503;
    res.set_content(ok ? "ready\n" : "draining\n", "text/plain");
  });
  e->port_ = port == 0 ? e->server_->bind_to_any_port(e->host_) : (e->server_->bind_to_port(e->host_, port) ? port : -1);
  if (e->port_ < 0) return absl::UnavailableError(absl::StrCat("--metrics-listen = '", address, "': cannot listen there"));
  e->thread_ = std::thread([s = e->server_.get()] { s->listen_after_bind(); });
  return e;
}

HttpEndpoint::~HttpEndpoint() {
  if (server_) server_->stop();
  if (thread_.joinable()) thread_.join();
}

}  // namespace vton::server
