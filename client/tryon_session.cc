#include "client/tryon_session.h"

#include <algorithm>
#include <thread>

#include "absl/strings/str_cat.h"

namespace vton::client {

absl::Status ReconnectPolicy::Validate() const {
  if (max_attempts < 1 || !(initial_backoff_ms >= 0) || !(max_backoff_ms >= initial_backoff_ms) ||
      accept_timeout.count() <= 0) {
    return absl::InvalidArgumentError(absl::StrCat(
        "reconnect policy: max_attempts = ", max_attempts, ", initial_backoff_ms = ", initial_backoff_ms,
        ", max_backoff_ms = ", max_backoff_ms, ", accept_timeout = ", accept_timeout.count(),
        " ms (need at least one attempt, 0 <= initial <= max backoff, a positive timeout)"));
  }
  return absl::OkStatus();
}

TryOnSession::TryOnSession(TryOnClient* client, v1::SessionConfig config, ReconnectPolicy policy, Events events)
    : client_(client), config_(std::move(config)), policy_(policy), events_(std::move(events)) {}

TryOnSession::~TryOnSession() { stream_.reset(); }  // cancels an open stream and waits for its end

absl::StatusOr<std::unique_ptr<TryOnSession>> TryOnSession::Create(TryOnClient* client, v1::SessionConfig config,
                                                                   ReconnectPolicy policy, Events events) {
  if (absl::Status s = policy.Validate(); !s.ok()) return s;
  return std::unique_ptr<TryOnSession>(new TryOnSession(client, std::move(config), policy, std::move(events)));
}

absl::StatusOr<std::unique_ptr<TryOnSession>> TryOnSession::Open(TryOnClient* client, v1::SessionConfig config,
                                                                 ReconnectPolicy policy, Events events) {
  auto session = Create(client, std::move(config), policy, std::move(events));
  if (!session.ok()) return session.status();
  if (const grpc::Status st = (*session)->Start(); !st.ok()) {
    return absl::Status(static_cast<absl::StatusCode>(st.error_code()), st.error_message());
  }
  return session;
}

grpc::Status TryOnSession::Start() { return OpenStream(); }

grpc::Status TryOnSession::OpenStream() {
  if (stream_) {
    skipped_before_ += stream_->frames_skipped();
    stream_.reset();
  }
  {
    std::lock_guard<std::mutex> lock(mu_);
    dropped_before_ += dropped_;  // a new session counts its own drops from 0
    dropped_ = 0;
    ended_.reset();
    accepted_in_.reset();
  }
  StreamCallbacks callbacks;
  callbacks.on_accepted = [this](const v1::SessionAccepted& a) {
    std::lock_guard<std::mutex> lock(mu_);
    accepted_in_ = a;
  };
  callbacks.on_result = [this](v1::Result r) {
    {
      std::lock_guard<std::mutex> lock(mu_);
      dropped_ = r.frames_dropped();
      if (!events_.result) {
        inbox_.push_back(std::move(r));
        cv_.notify_all();
        return;
      }
    }
    events_.result(std::move(r));
  };
  callbacks.on_done = [this](const grpc::Status& st) {
    std::lock_guard<std::mutex> lock(mu_);
    ended_ = st;
    ended_at_ = std::chrono::steady_clock::now();
    cv_.notify_all();
  };
  stream_ = client_->Open(config_, std::move(callbacks));
  if (stream_->WaitAccepted(policy_.accept_timeout)) {
    std::lock_guard<std::mutex> lock(mu_);
    accepted_ = *accepted_in_;
    return grpc::Status::OK;
  }
  stream_->Cancel();  // a server that never answers does not hold the session (no-op once ended)
  const grpc::Status st = stream_->Wait();
  last_status_ = st.ok() ? grpc::Status(grpc::StatusCode::UNKNOWN, "the stream ended before SessionAccepted") : st;
  return last_status_;
}

bool TryOnSession::Send(v1::Frame frame) { return stream_->Send(std::move(frame)); }

std::vector<v1::Result> TryOnSession::TakeResults(bool until_end) {
  std::unique_lock<std::mutex> lock(mu_);
  if (until_end) cv_.wait(lock, [&] { return ended_.has_value(); });
  std::vector<v1::Result> out(std::make_move_iterator(inbox_.begin()), std::make_move_iterator(inbox_.end()));
  inbox_.clear();
  return out;
}

std::optional<grpc::Status> TryOnSession::Ended() const {
  std::lock_guard<std::mutex> lock(mu_);
  return ended_;
}

bool TryOnSession::WaitEnded(std::chrono::milliseconds timeout) {
  std::unique_lock<std::mutex> lock(mu_);
  return cv_.wait_for(lock, timeout, [&] { return ended_.has_value(); });
}

std::optional<std::chrono::steady_clock::time_point> TryOnSession::ended_at() const {
  std::lock_guard<std::mutex> lock(mu_);
  if (!ended_) return std::nullopt;
  return ended_at_;
}

bool TryOnSession::Reconnect(std::chrono::steady_clock::time_point give_up_at) {
  const auto broke = ended_at().value_or(std::chrono::steady_clock::now());
  grpc::Status why = Ended().value_or(grpc::Status(grpc::StatusCode::UNKNOWN, "the stream has not ended"));
  last_status_ = why;
  double backoff_ms = policy_.initial_backoff_ms;
  for (int attempt = 1; policy_.enabled && attempt <= policy_.max_attempts && TryOnClient::ShouldReconnect(why) &&
                        std::chrono::steady_clock::now() < give_up_at;
       ++attempt) {
    double wait_ms = 0;
    if (attempt > 1 || !policy_.first_at_once) {
      wait_ms = backoff_ms * std::uniform_real_distribution<double>(0.8, 1.2)(jitter_);
      backoff_ms = std::min(policy_.max_backoff_ms, backoff_ms * 2);
    }
    const auto wake = std::chrono::steady_clock::now() + std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                                                            std::chrono::duration<double, std::milli>(wait_ms));
    if (wake >= give_up_at) break;  // no try after the give-up time
    if (events_.reconnecting) events_.reconnecting(attempt, policy_.max_attempts, wait_ms, why);
    std::this_thread::sleep_until(wake);
    why = OpenStream();
    if (why.ok()) {
      ++reconnects_;
      if (events_.reconnected) {
        events_.reconnected(std::chrono::duration<double>(std::chrono::steady_clock::now() - broke).count(), accepted_);
      }
      return true;
    }
  }
  last_status_ = why;
  return false;
}

void TryOnSession::CloseSend() { stream_->CloseSend(); }

void TryOnSession::Cancel() { stream_->Cancel(); }

uint64_t TryOnSession::frames_dropped() const {
  std::lock_guard<std::mutex> lock(mu_);
  return dropped_before_ + dropped_;
}

uint64_t TryOnSession::frames_skipped() const { return skipped_before_ + stream_->frames_skipped(); }

}  // namespace vton::client
