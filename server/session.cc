#include "server/session.h"

#include "absl/strings/escaping.h"
#include "absl/strings/str_cat.h"
#include "server/session_manager.h"
#include "spdlog/spdlog.h"

namespace vton::server {

Session::Session(SessionManager* manager, Transport transport_kind, std::string id, std::string peer,
                 SessionTransport* transport, bool authenticated)
    : manager_(manager),
      kind_(transport_kind),
      id_(std::move(id)),
      peer_(std::move(peer)),
      transport_(transport),
      last_activity_(Clock::now()),
      authenticated_(authenticated) {}

Session::~Session() = default;

void Session::Admit(const absl::Status& admission) {
  if (admission.ok()) {
    admitted_ = true;
    return;
  }
  EndWith(admission);
}

bool Session::reading() const { return admitted_; }

std::shared_ptr<FrameFlow> Session::flow() {
  std::lock_guard<std::mutex> lock(mu_);
  return flow_;
}

bool Session::OnMessage(v1::ClientMessage in) {
  last_activity_ = Clock::now();
  if (in.has_config()) {
    if (flow()) {
      EndWith(absl::InvalidArgumentError("a second SessionConfig: the config goes once, first"));
      return false;
    }
    if (!authenticated_) {
      const std::string& token = in.config().auth_token();
      if (absl::Status s = manager_->CheckToken(token.empty() ? std::nullopt : std::optional<std::string>(token), kind_);
          !s.ok()) {
        spdlog::info("session {}: {}", id_, std::string(s.message()));
        EndWith(s);
        return false;
      }
      authenticated_ = true;
      if (!manager_->options().bearer_tokens.empty()) token_ = token;
    }
    Engine* engine = manager_->engine();
    const ServiceOptions& options = manager_->options();
    auto setup = ValidateSessionConfig(in.config(), options.limits, engine->catalog(), engine->render_available(),
                                       options.policy);
    if (!setup.ok()) {
      spdlog::info("session {}: config refused: {}", id_, std::string(setup.status().message()));
      EndWith(setup.status());
      return false;
    }
    if (absl::Status slot = manager_->Configure(this); !slot.ok()) {
      spdlog::info("session {}: refused: {}", id_, std::string(slot.message()));
      EndWith(slot);
      return false;
    }
    v1::ServerMessage accepted;
    auto* a = accepted.mutable_accepted();
    a->set_session_id(id_);
    a->set_server_id(options.server_id);
    *a->mutable_intrinsics() = setup->effective.intrinsics();
    *a->mutable_effective_config() = setup->effective;
    const auto& out = setup->effective.outputs();
    spdlog::info("session {}: {} {} {}x{} from '{}' (outputs: pose {} keypoints {} mask {} rendered {})", id_,
                 TransportName(kind_), peer_, setup->intrinsics.width, setup->intrinsics.height,
                 absl::CHexEscape(in.config().client_name()), out.pose(), out.keypoints(), out.leg_mask(),
                 out.rendered_frame());  // escaped: a client cannot forge log lines
    ServerMetrics* m = manager_->metrics();
    FrameFlow::Counters counters{{m->frames_received, m->transport(kind_).frames_received},
                                 {m->frames_dropped, m->transport(kind_).frames_dropped},
                                 {m->frames_rate_limited}};
    auto flow = std::make_shared<FrameFlow>(
        manager_->MakeProcessor(*setup),
        [weak = weak_from_this()](v1::Result r) {
          const auto self = weak.lock();
          return self && self->SendResult(std::move(r));
        },
        std::move(counters), options.max_fps, manager_->TokenRate(this));
    {
      std::lock_guard<std::mutex> lock(mu_);
      flow_ = std::move(flow);
    }
    Send(std::move(accepted), false);
  } else if (in.has_frame()) {
    const auto flow = this->flow();
    if (!flow) {
      EndWith(absl::InvalidArgumentError("a Frame before the SessionConfig: the first message must be the config"));
      return false;
    }
    flow->OnFrame(std::move(*in.mutable_frame()));
  } else {
    EndWith(absl::InvalidArgumentError("an empty ClientMessage (neither config nor frame)"));
    return false;
  }
  std::lock_guard<std::mutex> lock(mu_);
  return !(ending_ || finished_);
}

void Session::OnBadMessage(const std::string& what) {
  EndWith(absl::InvalidArgumentError(absl::StrCat("a message that is not a vton.v1.ClientMessage: ", what)));
}

void Session::OnReadsDone() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    read_closed_ = true;
  }
  WhenIdleTryFinish();
}

void Session::OnCancel() { EndWith(absl::CancelledError("the client cancelled the stream")); }

bool Session::SendResult(v1::Result result) {
  v1::ServerMessage m;
  *m.mutable_result() = std::move(result);
  return Send(std::move(m), true);
}

bool Session::Send(v1::ServerMessage m, bool is_result) {
  const v1::ServerMessage* start = nullptr;
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (finished_ || broken_) return false;
    writes_.emplace_back(std::move(m), is_result);
    if (!writing_) {
      writing_ = true;
      start = &writes_.front().first;  // deque elements stay put while others come and go
    }
  }
  if (start) transport_->WriteMessage(start);
  return true;
}

void Session::OnWriteDone(bool ok) {
  bool was_result = false;
  int unsent_results = 0;  // queued behind a failed write: never sent
  const v1::ServerMessage* next = nullptr;
  {
    std::lock_guard<std::mutex> lock(mu_);
    was_result = writes_.front().second;
    writes_.pop_front();
    if (!ok) {
      broken_ = true;
      for (const auto& w : writes_) unsent_results += w.second;
      writes_.clear();
    }
    writing_ = !writes_.empty();
    if (writing_) next = &writes_.front().first;
  }
  // The stream broke under a write: no later result can reach the client, so the session
  // ends (the frame in flight still finishes).
  if (!ok) EndWith(absl::UnavailableError("the connection broke while a message was being written"));
  const auto flow = this->flow();
  if (was_result) {
    if (ok) {
      manager_->metrics()->results_sent->Add();
      manager_->metrics()->transport(kind_).results_sent->Add();
    }
    flow->OnResultWritten();
  }
  for (int i = 0; i < unsent_results; ++i) flow->OnResultWritten();
  if (next) {
    transport_->WriteMessage(next);
    return;
  }
  TryFinish();
}

void Session::EndWith(const absl::Status& status) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (ending_ || finished_) return;  // the first reason stands; an ended stream keeps its status
    ending_ = true;
    final_status_ = status;
  }
  if (const auto flow = this->flow()) flow->Detach();
  WhenIdleTryFinish();
}

void Session::WhenIdleTryFinish() {
  const auto flow = this->flow();
  if (!flow) return TryFinish();
  // A weak reference: the transport owns the session until the stream is gone, and a flow
  // that never becomes idle again (its write abandoned at shutdown) must not keep it.
  flow->NotifyWhenIdle([weak = weak_from_this()] {
    if (const auto self = weak.lock()) self->TryFinish();
  });
}

void Session::TryFinish() {
  absl::Status status;
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (finished_ || writing_ || !(ending_ || read_closed_)) return;
    if (flow_ && !flow_->Idle()) return;  // lock order: session, then flow
    finished_ = true;
    status = ending_ ? final_status_ : absl::OkStatus();
    final_status_ = status;  // what the stream ended with, for OnTransportDone
  }
  manager_->ReleaseSlots(this);  // before the client can see the end (SessionManager::ReleaseSlots)
  transport_->EndStream(status);
}

void Session::OnTransportDone() {
  manager_->Unregister(this);
  const auto flow = this->flow();
  if (flow) flow->Detach();
  absl::Status status;
  {
    std::lock_guard<std::mutex> lock(mu_);
    status = final_status_;  // set by TryFinish, which EndStream follows
  }
  ServerMetrics* m = manager_->metrics();
  if (admitted_) {
    m->sessions_active->Add(-1);
    m->transport(kind_).sessions->Add(-1);
  }
  const std::string code = absl::StatusCodeToString(status.code());
  m->StreamEnd(kind_, code)->Add();
  spdlog::info("session {}: ended ({}), {} frames received, {} dropped", id_, code, flow ? flow->frames_received() : 0,
               flow ? flow->frames_dropped() : 0);
}

}  // namespace vton::server
