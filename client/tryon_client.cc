#include "client/tryon_client.h"

#include <condition_variable>
#include <deque>
#include <mutex>
#include <optional>

#include "absl/strings/str_cat.h"

namespace vton::client {

absl::Status ClientOptions::Validate() const {
  if (target.empty()) return absl::InvalidArgumentError("target is empty: give host:port");
  if (max_queued_frames < 1) {
    return absl::InvalidArgumentError(absl::StrCat("max_queued_frames = ", max_queued_frames, ": must be >= 1"));
  }
  return absl::OkStatus();
}

class TryOnStream::Reactor final : public grpc::ClientBidiReactor<v1::ClientMessage, v1::ServerMessage> {
 public:
  Reactor(v1::TryOn::Stub* stub, const ClientOptions& options, const v1::SessionConfig& config, StreamCallbacks callbacks)
      : callbacks_(std::move(callbacks)), max_queued_(options.max_queued_frames) {
    if (!options.bearer_token.empty()) ctx_.AddMetadata("authorization", "Bearer " + options.bearer_token);
    auto first = std::make_unique<v1::ClientMessage>();
    *first->mutable_config() = config;
    writes_.push_back(std::move(first));
    writing_ = true;
    stub->async()->Session(&ctx_, this);
    // Writes start from the application's threads, outside any reaction: the hold keeps
    // the call alive until no more can start (ReleaseHoldIfDone).
    AddHold();
    StartWrite(writes_.front().get());
    StartRead(&in_);
    StartCall();
  }

  bool Send(v1::Frame frame) {
    v1::ClientMessage* start = nullptr;
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (done_ || closing_ || broken_ || read_done_ || hold_released_) return false;
      // writes_.front() is in flight while writing_; the rest wait. Keep the newest.
      const size_t waiting = writes_.size() - (writing_ ? 1 : 0);
      if (static_cast<int>(waiting) >= max_queued_) {
        writes_.erase(writes_.begin() + (writing_ ? 1 : 0));
        ++skipped_;
      }
      auto m = std::make_unique<v1::ClientMessage>();
      *m->mutable_frame() = std::move(frame);
      writes_.push_back(std::move(m));
      if (!writing_) {
        writing_ = true;
        start = writes_.front().get();
      }
    }
    if (start) StartWrite(start);
    return true;
  }

  void CloseSend() {
    bool now = false;
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (closing_ || done_ || hold_released_) return;
      closing_ = true;
      now = !writing_ && !broken_;
      writes_done_started_ = now;
    }
    if (now) StartWritesDone();
    ReleaseHoldIfDone();
  }

  void OnWriteDone(bool ok) override {
    v1::ClientMessage* next = nullptr;
    bool writes_done = false;
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (writes_.front()->has_frame() && ok) ++sent_;
      writes_.pop_front();
      if (!ok) {
        broken_ = true;  // the stream is ending; OnDone will tell why
        writes_.clear();
      }
      if (!writes_.empty()) {
        next = writes_.front().get();
      } else {
        writing_ = false;
        writes_done = closing_ && ok && !writes_done_started_;
        writes_done_started_ = writes_done_started_ || writes_done;
      }
    }
    if (next) StartWrite(next);
    if (writes_done) StartWritesDone();
    ReleaseHoldIfDone();
  }

  void OnReadDone(bool ok) override {
    if (!ok) {  // the server ended the stream; OnDone follows once no write is in flight
      {
        std::lock_guard<std::mutex> lock(mu_);
        read_done_ = true;
      }
      ReleaseHoldIfDone();
      return;
    }
    if (in_.has_accepted()) {
      // The callback first: WaitAccepted() returning means the application has it.
      if (callbacks_.on_accepted) callbacks_.on_accepted(in_.accepted());
      std::lock_guard<std::mutex> lock(mu_);
      accepted_ = true;
      cv_.notify_all();
    } else if (in_.has_result()) {
      if (callbacks_.on_result) callbacks_.on_result(std::move(*in_.mutable_result()));
    }
    StartRead(&in_);
  }

  void OnDone(const grpc::Status& status) override {
    if (callbacks_.on_done) callbacks_.on_done(status);
    std::lock_guard<std::mutex> lock(mu_);  // notified under the lock: a waiter may free us next
    done_ = true;
    status_ = status;
    cv_.notify_all();
  }

  grpc::Status Wait() {
    std::unique_lock<std::mutex> lock(mu_);
    cv_.wait(lock, [&] { return done_; });
    return status_;
  }
  bool WaitFor(std::chrono::milliseconds timeout) {
    std::unique_lock<std::mutex> lock(mu_);
    return cv_.wait_for(lock, timeout, [&] { return done_; });
  }
  bool WaitAccepted(std::chrono::milliseconds timeout) {
    std::unique_lock<std::mutex> lock(mu_);
    cv_.wait_for(lock, timeout, [&] { return accepted_ || done_; });
    return accepted_;
  }
  void Cancel() { ctx_.TryCancel(); }
  bool done() const {
    std::lock_guard<std::mutex> lock(mu_);
    return done_;
  }
  uint64_t sent() const {
    std::lock_guard<std::mutex> lock(mu_);
    return sent_;
  }
  uint64_t skipped() const {
    std::lock_guard<std::mutex> lock(mu_);
    return skipped_;
  }

 private:
  // Gives the call back to gRPC once no write can start any more: WritesDone issued, a
  // write failed, or the server ended the stream -- and no write is in flight.
  void ReleaseHoldIfDone() {
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (hold_released_ || writing_ || !(writes_done_started_ || broken_ || read_done_)) return;
      hold_released_ = true;
    }
    RemoveHold();
  }

  grpc::ClientContext ctx_;
  StreamCallbacks callbacks_;
  const int max_queued_;
  v1::ServerMessage in_;
  mutable std::mutex mu_;
  std::condition_variable cv_;
  std::deque<std::unique_ptr<v1::ClientMessage>> writes_;  // front: in flight while writing_
  bool writing_ = false, closing_ = false, broken_ = false, accepted_ = false, done_ = false;
  bool read_done_ = false, writes_done_started_ = false, hold_released_ = false;
  uint64_t sent_ = 0, skipped_ = 0;
  grpc::Status status_;
};

TryOnStream::TryOnStream(std::unique_ptr<Reactor> reactor) : reactor_(std::move(reactor)) {}
TryOnStream::~TryOnStream() {
  if (!reactor_->done()) reactor_->Cancel();
  reactor_->Wait();
}
bool TryOnStream::Send(v1::Frame frame) { return reactor_->Send(std::move(frame)); }
void TryOnStream::CloseSend() { reactor_->CloseSend(); }
void TryOnStream::Cancel() { reactor_->Cancel(); }
grpc::Status TryOnStream::Wait() { return reactor_->Wait(); }
bool TryOnStream::WaitFor(std::chrono::milliseconds timeout) { return reactor_->WaitFor(timeout); }
bool TryOnStream::WaitAccepted(std::chrono::milliseconds timeout) { return reactor_->WaitAccepted(timeout); }
bool TryOnStream::done() const { return reactor_->done(); }
uint64_t TryOnStream::frames_sent() const { return reactor_->sent(); }
uint64_t TryOnStream::frames_skipped() const { return reactor_->skipped(); }

absl::StatusOr<std::unique_ptr<TryOnClient>> TryOnClient::Connect(const ClientOptions& options) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  std::unique_ptr<TryOnClient> c(new TryOnClient());
  c->options_ = options;
  std::shared_ptr<grpc::ChannelCredentials> creds = grpc::InsecureChannelCredentials();
  grpc::ChannelArguments args;
  if (options.tls) {
    grpc::SslCredentialsOptions ssl;
    ssl.pem_root_certs = options.tls_root_certs_pem;
    creds = grpc::SslCredentials(ssl);
    if (!options.tls_server_name.empty()) args.SetSslTargetNameOverride(options.tls_server_name);
  }
  args.SetMaxReceiveMessageSize(64 << 20);
  args.SetInt(GRPC_ARG_KEEPALIVE_TIME_MS, 20000);
  args.SetInt(GRPC_ARG_KEEPALIVE_TIMEOUT_MS, 10000);
  // Reconnect quickly after a server restart (the default backoff starts at 1 s).
  args.SetInt(GRPC_ARG_INITIAL_RECONNECT_BACKOFF_MS, 200);
  args.SetInt(GRPC_ARG_MAX_RECONNECT_BACKOFF_MS, 2000);
  c->channel_ = grpc::CreateCustomChannel(options.target, creds, args);
  c->stub_ = v1::TryOn::NewStub(c->channel_);
  return c;
}

bool TryOnClient::WaitConnected(std::chrono::milliseconds timeout) {
  return channel_->WaitForConnected(std::chrono::system_clock::now() + timeout);
}

absl::StatusOr<v1::ListAssetsResponse> TryOnClient::ListAssets(std::chrono::milliseconds timeout) {
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + timeout);
  if (!options_.bearer_token.empty()) ctx.AddMetadata("authorization", "Bearer " + options_.bearer_token);
  v1::ListAssetsResponse response;
  const grpc::Status s = stub_->ListAssets(&ctx, v1::ListAssetsRequest(), &response);
  if (!s.ok()) return absl::Status(static_cast<absl::StatusCode>(s.error_code()), s.error_message());
  return response;
}

std::unique_ptr<TryOnStream> TryOnClient::Open(const v1::SessionConfig& config, StreamCallbacks callbacks) {
  return std::unique_ptr<TryOnStream>(
      new TryOnStream(std::make_unique<TryOnStream::Reactor>(stub_.get(), options_, config, std::move(callbacks))));
}

bool TryOnClient::ShouldReconnect(const grpc::Status& status) {
  switch (status.error_code()) {
    case grpc::StatusCode::UNAVAILABLE:
    case grpc::StatusCode::ABORTED:
    case grpc::StatusCode::DEADLINE_EXCEEDED:
    case grpc::StatusCode::INTERNAL:
      return true;
    default:
      return false;
  }
}

}  // namespace vton::client
