#pragma once

#include <string>

#include "absl/status/status.h"

namespace vton::server {

// The server's log lines (spdlog's default logger, on stdout), set once at start.
//   text: 2026-12-16T12:00:00.123 info [vton-server] session vm-1: ...
//   json: one object per line, for log collectors (Loki, Elasticsearch, Cloud Logging):
//         {"time":"2026-12-16T12:00:00.123Z","level":"info","logger":"vton-server","msg":"..."}
//         with the time in UTC and the message JSON-escaped (quotes, backslashes, control
//         characters), so that every line parses whatever a peer or an error text holds.
// The error names the flag and the value.
absl::Status ConfigureLogging(const std::string& level, const std::string& format);

}  // namespace vton::server
