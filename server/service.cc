#include "server/service.h"

#include <optional>
#include <string>

#include "server/status.h"

namespace vton::server {
namespace {

// The bearer token of `authorization` metadata (BearerToken); none: nullopt.
std::optional<std::string> MetadataToken(const grpc::CallbackServerContext& ctx) {
  const auto& md = ctx.client_metadata();
  auto it = md.find("authorization");
  if (it == md.end()) return std::nullopt;
  return BearerToken(std::string(it->second.data(), it->second.size()));
}

// One Session stream: reads go to the Session one at a time, writes come from it one at
// a time. Lives until OnDone (gRPC calls it after Finish and every other reaction).
class GrpcSessionStream final : public grpc::ServerBidiReactor<v1::ClientMessage, v1::ServerMessage>,
                                public SessionTransport {
 public:
  GrpcSessionStream(SessionManager* sessions, grpc::CallbackServerContext* ctx)
      : session_(sessions->Open(Transport::kGrpc, ctx->peer(), this, MetadataToken(*ctx))) {
    if (session_->reading()) StartRead(&in_);
  }

  void OnReadDone(bool ok) override {
    if (!ok) return session_->OnReadsDone();
    if (session_->OnMessage(std::move(in_))) StartRead(&in_);
  }
  void OnWriteDone(bool ok) override { session_->OnWriteDone(ok); }
  void OnCancel() override { session_->OnCancel(); }
  void OnDone() override {
    session_->OnTransportDone();
    delete this;
  }

  void WriteMessage(const v1::ServerMessage* message) override { StartWrite(message); }
  void EndStream(const absl::Status& status) override { Finish(ToGrpcStatus(status)); }

 private:
  const std::shared_ptr<vton::server::Session> session_;
  v1::ClientMessage in_;
};

}  // namespace

grpc::ServerBidiReactor<v1::ClientMessage, v1::ServerMessage>* TryOnService::Session(grpc::CallbackServerContext* ctx) {
  return new GrpcSessionStream(sessions_, ctx);
}

grpc::ServerUnaryReactor* TryOnService::ListAssets(grpc::CallbackServerContext* ctx, const v1::ListAssetsRequest*,
                                                   v1::ListAssetsResponse* response) {
  auto* reactor = ctx->DefaultReactor();
  if (absl::Status s = sessions_->CheckToken(MetadataToken(*ctx), Transport::kGrpc); !s.ok()) {
    reactor->Finish(ToGrpcStatus(s));
    return reactor;
  }
  *response = sessions_->Assets();
  reactor->Finish(grpc::Status::OK);
  return reactor;
}

}  // namespace vton::server
