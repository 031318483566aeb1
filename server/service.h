#pragma once

#include "grpcpp/grpcpp.h"
#include "server/session_manager.h"
#include "vton/v1/tryon.grpc.pb.h"

namespace vton::server {

// The TryOn service (proto/vton/v1/tryon.proto) on gRPC's callback API: a thin adapter
// that gives each Session stream to a transport-independent Session (session.h) and
// answers ListAssets from the SessionManager. Admission, tokens, idle streams and the
// drain are the manager's, shared with the WebSocket endpoint.
class TryOnService final : public v1::TryOn::CallbackService {
 public:
  explicit TryOnService(SessionManager* sessions) : sessions_(sessions) {}

  grpc::ServerBidiReactor<v1::ClientMessage, v1::ServerMessage>* Session(grpc::CallbackServerContext* ctx) override;
  grpc::ServerUnaryReactor* ListAssets(grpc::CallbackServerContext* ctx, const v1::ListAssetsRequest* request,
                                       v1::ListAssetsResponse* response) override;

 private:
  SessionManager* const sessions_;
};

}  // namespace vton::server
