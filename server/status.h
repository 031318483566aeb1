#pragma once

#include <string>

#include "absl/status/status.h"
#include "grpcpp/support/status.h"

namespace vton::server {

// The one place where the project's statuses become gRPC's (STYLE.md): absl's codes are
// gRPC's codes, number for number, and the message goes unchanged.
inline grpc::Status ToGrpcStatus(const absl::Status& s) {
  if (s.ok()) return grpc::Status::OK;
  return grpc::Status(static_cast<grpc::StatusCode>(s.code()), std::string(s.message()));
}

// The canonical name of a gRPC code ("UNAVAILABLE"), for metrics and logs.
inline std::string GrpcCodeName(grpc::StatusCode code) {
  return absl::StatusCodeToString(static_cast<absl::StatusCode>(code));
}

}  // namespace vton::server
