#include "server/service.h"

#include <deque>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "server/status.h"
#include "spdlog/spdlog.h"

namespace vton::server {

using Clock = std::chrono::steady_clock;

// One Session stream. Reactions never block: frames go to the StreamSession (which
// posts its work to the engine); writes are queued here, one in flight at a time.
// Lifetime: gRPC holds one reference until OnDone, and each frame in flight holds one
// (ResultSink::Hold), so a result finishing after the client vanished still has a sink.
class SessionReactor final : public grpc::ServerBidiReactor<v1::ClientMessage, v1::ServerMessage>, public ResultSink {
 public:
  SessionReactor(TryOnService* service, grpc::CallbackServerContext* ctx, std::string id)
      : service_(service), ctx_(ctx), id_(std::move(id)), last_activity_(Clock::now()) {}

  void Begin(const grpc::Status& admission) {
    if (!admission.ok()) {
      admitted_ = false;
      EndWith(admission);
      return;
    }
    StartRead(&in_);
  }

  void OnReadDone(bool ok) override {
    if (!ok) {  // the client half-closed (or the stream broke): answer what is in flight, then finish
      {
        std::lock_guard<std::mutex> lock(mu_);
        read_closed_ = true;
      }
      WhenIdleTryFinish();
      return;
    }
    last_activity_ = Clock::now();
    if (in_.has_config()) {
      if (session_) return EndWith(grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                                                "a second SessionConfig: the config goes once, first"));
      auto setup = ValidateSessionConfig(in_.config(), service_->options_.limits, service_->engine_->catalog(),
                                         service_->engine_->render_available(), service_->options_.policy);
      if (!setup.ok()) {
        spdlog::info("session {}: config refused: {}", id_, std::string(setup.status().message()));
        return EndWith(ToGrpcStatus(setup.status()));
      }
      v1::ServerMessage accepted;
      auto* a = accepted.mutable_accepted();
      a->set_session_id(id_);
      a->set_server_id(service_->options_.server_id);
      *a->mutable_intrinsics() = setup->effective.intrinsics();
      *a->mutable_effective_config() = setup->effective;
      spdlog::info("session {}: {} {}x{} from '{}' (outputs: pose {} keypoints {} mask {} rendered {})", id_,
                   ctx_->peer(), setup->intrinsics.width, setup->intrinsics.height, in_.config().client_name(),
                   setup->effective.outputs().pose(), setup->effective.outputs().keypoints(),
                   setup->effective.outputs().leg_mask(), setup->effective.outputs().rendered_frame());
      {
        std::lock_guard<std::mutex> lock(mu_);
        session_ = std::make_shared<StreamSession>(service_->engine_, service_->metrics_, std::move(*setup),
                                                   service_->options_.limits, this);
      }
      Send(std::move(accepted), false);
    } else if (in_.has_frame()) {
      if (!session_) {
        return EndWith(grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                                    "a Frame before the SessionConfig: the first message must be the config"));
      }
      session_->OnFrame(std::move(*in_.mutable_frame()));
    } else {
      return EndWith(grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, "an empty ClientMessage (neither config nor frame)"));
    }
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (ending_ || finished_) return;
    }
    StartRead(&in_);
  }

  void OnWriteDone(bool ok) override {
    bool was_result = false;
    int dropped_results = 0;  // queued behind a failed write: never sent
    v1::ServerMessage* next = nullptr;
    {
      std::lock_guard<std::mutex> lock(mu_);
      was_result = writes_.front().second;
      writes_.pop_front();
      if (!ok) {
        broken_ = true;
        for (const auto& w : writes_) dropped_results += w.second;
        writes_.clear();
      }
      if (!writes_.empty()) {
        next = &writes_.front().first;  // deque elements stay put while others come and go
      } else {
        writing_ = false;
      }
    }
    if (was_result) {
      if (ok) service_->metrics_->results_sent->Add();
      session()->OnResultWritten();
    }
    for (int i = 0; i < dropped_results; ++i) session()->OnResultWritten();
    if (next) {
      StartWrite(next);
      return;
    }
    TryFinish();
  }

  void OnCancel() override { EndWith(grpc::Status(grpc::StatusCode::CANCELLED, "the client cancelled the stream")); }

  void OnDone() override {
    service_->Unregister(this);
    const auto session = this->session();
    if (session) session->Detach();
    if (admitted_) service_->metrics_->sessions_active->Add(-1);
    service_->metrics_->StreamEnd(GrpcCodeName(final_code_))->Add();
    spdlog::info("session {}: ended ({}), {} frames received, {} dropped", id_, GrpcCodeName(final_code_),
                 session ? session->frames_received() : 0, session ? session->frames_dropped() : 0);
    Release();
  }

  // ResultSink.
  void Hold() override { refs_.fetch_add(1); }
  void Release() override {
    if (refs_.fetch_sub(1) == 1) delete this;
  }
  void SendResult(v1::Result result) override {
    v1::ServerMessage m;
    *m.mutable_result() = std::move(result);
    Send(std::move(m), true);
  }

  // Ends the stream with `status` once the frame in flight is answered (any thread).
  void EndWith(const grpc::Status& status) {
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (ending_) return;
      ending_ = true;
      final_status_ = status;
    }
    if (const auto session = this->session()) session->Detach();
    WhenIdleTryFinish();
  }

  Clock::time_point last_activity() const { return last_activity_.load(); }
  const std::string& id() const { return id_; }

 private:
  ~SessionReactor() override = default;

  // Queues a message; the front of writes_ is the one in flight (its buffer must live
  // until OnWriteDone).
  void Send(v1::ServerMessage m, bool is_result) {
    v1::ServerMessage* start = nullptr;
    bool drop = false;
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (finished_ || broken_) {
        drop = true;
      } else {
        writes_.emplace_back(std::move(m), is_result);
        if (!writing_) {
          writing_ = true;
          start = &writes_.front().first;
        }
      }
    }
    if (drop) {
      if (is_result) session()->OnResultWritten();
      return;
    }
    if (start) StartWrite(start);
  }

  // `session()` under the lock: BeginDrain and the idle reaper call in from other threads.
  std::shared_ptr<StreamSession> session() {
    std::lock_guard<std::mutex> lock(mu_);
    return session_;
  }

  void WhenIdleTryFinish() {
    const auto session = this->session();
    if (!session) return TryFinish();
    Hold();
    session->NotifyWhenIdle([this] {
      TryFinish();
      Release();
    });
  }

  void TryFinish() {
    grpc::Status status;
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (finished_ || writing_ || !(ending_ || read_closed_)) return;
      if (session_ && !session_->Idle()) return;  // lock order: reactor, then session
      finished_ = true;
      status = ending_ ? final_status_ : grpc::Status::OK;
      final_code_ = status.error_code();
    }
    Finish(status);
  }

  TryOnService* const service_;
  grpc::CallbackServerContext* const ctx_;
  const std::string id_;
  std::atomic<Clock::time_point> last_activity_;
  std::atomic<int> refs_{1};
  v1::ClientMessage in_;
  std::shared_ptr<StreamSession> session_;  // set once, by the config's read (under mu_)
  bool admitted_ = true;
  std::mutex mu_;
  std::deque<std::pair<v1::ServerMessage, bool>> writes_;  // front: in flight; bool: a Result
  bool writing_ = false, broken_ = false, read_closed_ = false, ending_ = false, finished_ = false;
  grpc::Status final_status_;
  grpc::StatusCode final_code_ = grpc::StatusCode::OK;
};

TryOnService::TryOnService(Engine* engine, ServerMetrics* metrics, ServiceOptions options)
    : engine_(engine), metrics_(metrics), options_(std::move(options)) {
  if (options_.idle_timeout_s > 0) reaper_ = std::thread([this] { ReapIdle(); });
}

TryOnService::~TryOnService() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    stop_reaper_ = true;
  }
  cv_.notify_all();
  if (reaper_.joinable()) reaper_.join();
}

grpc::Status TryOnService::Authenticate(const grpc::CallbackServerContext& ctx) const {
  if (options_.bearer_tokens.empty()) return grpc::Status::OK;
  const auto& md = ctx.client_metadata();
  auto it = md.find("authorization");
  if (it == md.end()) {
    return grpc::Status(grpc::StatusCode::UNAUTHENTICATED, "no 'authorization: Bearer <token>' metadata");
  }
  const std::string value(it->second.data(), it->second.size());
  if (!absl::StartsWith(value, "Bearer ") || !options_.bearer_tokens.count(value.substr(7))) {
    return grpc::Status(grpc::StatusCode::UNAUTHENTICATED, "the bearer token is not valid");
  }
  return grpc::Status::OK;
}

grpc::ServerBidiReactor<v1::ClientMessage, v1::ServerMessage>* TryOnService::Session(grpc::CallbackServerContext* ctx) {
  const std::string id = absl::StrCat(options_.server_id, "-", next_session_.fetch_add(1));
  auto* r = new SessionReactor(this, ctx, id);
  grpc::Status admission = Authenticate(*ctx);
  if (admission.ok()) {
    std::lock_guard<std::mutex> lock(mu_);
    if (draining_) {
      admission = grpc::Status(grpc::StatusCode::UNAVAILABLE, "the server is shutting down; reconnect to another replica");
    } else if (static_cast<int>(sessions_.size()) >= options_.max_sessions) {
      admission = grpc::Status(grpc::StatusCode::RESOURCE_EXHAUSTED,
                               absl::StrCat("the server holds its maximum of ", options_.max_sessions, " sessions"));
    } else {
      sessions_.insert(r);
    }
  }
  if (admission.ok()) {
    metrics_->sessions_active->Add(1);
    metrics_->sessions_total->Add(1);
  } else {
    spdlog::info("session {} from {} refused: {}", id, ctx->peer(), admission.error_message());
  }
  r->Begin(admission);
  return r;
}

grpc::ServerUnaryReactor* TryOnService::ListAssets(grpc::CallbackServerContext* ctx, const v1::ListAssetsRequest*,
                                                   v1::ListAssetsResponse* response) {
  auto* reactor = ctx->DefaultReactor();
  if (grpc::Status s = Authenticate(*ctx); !s.ok()) {
    reactor->Finish(s);
    return reactor;
  }
  for (const auto& e : engine_->catalog()) {
    auto* a = response->add_assets();
    a->set_id(e.id);
    a->set_name(e.name);
    a->set_default_variant(e.default_variant);
    a->set_credit(e.credit);
    for (const auto& v : e.variants) {
      auto* pv = a->add_variants();
      pv->set_id(v.id);
      pv->set_name(v.name);
    }
  }
  reactor->Finish(grpc::Status::OK);
  return reactor;
}

void TryOnService::Unregister(SessionReactor* r) {
  std::lock_guard<std::mutex> lock(mu_);
  sessions_.erase(r);
  cv_.notify_all();
}

int TryOnService::sessions() const {
  std::lock_guard<std::mutex> lock(mu_);
  return static_cast<int>(sessions_.size());
}

void TryOnService::BeginDrain() {
  std::vector<SessionReactor*> open;
  {
    std::lock_guard<std::mutex> lock(mu_);
    draining_ = true;
    for (auto* r : sessions_) {
      r->Hold();
      open.push_back(r);
    }
  }
  for (auto* r : open) {
    r->EndWith(grpc::Status(grpc::StatusCode::UNAVAILABLE, "the server is shutting down; reconnect"));
    r->Release();
  }
}

bool TryOnService::WaitForSessions(std::chrono::milliseconds timeout) {
  std::unique_lock<std::mutex> lock(mu_);
  return cv_.wait_for(lock, timeout, [&] { return sessions_.empty(); });
}

void TryOnService::ReapIdle() {
  const auto timeout = std::chrono::duration<double>(options_.idle_timeout_s);
  std::unique_lock<std::mutex> lock(mu_);
  while (!stop_reaper_) {
    cv_.wait_for(lock, std::chrono::milliseconds(500));
    if (stop_reaper_) break;
    std::vector<SessionReactor*> idle;
    const auto now = Clock::now();
    for (auto* r : sessions_) {
      if (now - r->last_activity() > timeout) {
        r->Hold();
        idle.push_back(r);
      }
    }
    lock.unlock();
    for (auto* r : idle) {
      spdlog::info("session {}: idle for {} s, ending it", r->id(), options_.idle_timeout_s);
      r->EndWith(grpc::Status(grpc::StatusCode::DEADLINE_EXCEEDED,
                              absl::StrCat("no message for ", options_.idle_timeout_s, " s (the server's idle timeout)")));
      r->Release();
    }
    lock.lock();
  }
}

}  // namespace vton::server
