#include "server/session_manager.h"

#include <filesystem>
#include <string_view>
#include <vector>

#include "absl/strings/str_cat.h"
#include "openssl/crypto.h"
#include "openssl/sha.h"
#include "server/frame_processor.h"
#include "spdlog/spdlog.h"

namespace vton::server {

using Clock = std::chrono::steady_clock;

std::string BearerToken(const std::string& authorization) {
  return authorization.rfind("Bearer ", 0) == 0 ? authorization.substr(7) : authorization;
}

std::string PeerHost(const std::string& peer) {
  std::string_view p = peer;
  for (std::string_view scheme : {"ipv4:", "ipv6:", "unix:"}) {
    if (p.starts_with(scheme)) p.remove_prefix(scheme.size());
  }
  if (p.starts_with("[")) {  // [v6 address]:port
    const size_t close = p.find(']');
    return std::string(close == std::string_view::npos ? p : p.substr(0, close + 1));
  }
  const size_t colon = p.rfind(':');
  // One colon: host:port. None, or several (a bare v6 address): the whole.
  if (colon != std::string_view::npos && p.find(':') == colon) p = p.substr(0, colon);
  return std::string(p);
}

namespace {

std::array<unsigned char, 32> Sha256(const std::string& s) {
  std::array<unsigned char, 32> d;
  SHA256(reinterpret_cast<const unsigned char*>(s.data()), s.size(), d.data());
  return d;
}

}  // namespace

SessionManager::SessionManager(Engine* engine, ServerMetrics* metrics, ServiceOptions options, ProcessorFactory factory)
    : engine_(engine), metrics_(metrics), options_(std::move(options)), factory_(std::move(factory)) {
  for (const auto& t : options_.bearer_tokens) token_digests_.push_back(Sha256(t));
  if (options_.idle_timeout_s > 0 || options_.config_timeout_s > 0) reaper_ = std::thread([this] { ReapIdle(); });
}

SessionManager::~SessionManager() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    stop_reaper_ = true;
  }
  cv_.notify_all();
  if (reaper_.joinable()) reaper_.join();
}

std::shared_ptr<FrameProcessor> SessionManager::MakeProcessor(const SessionSetup& setup) const {
  if (factory_) return factory_(setup);
  return std::make_shared<PipelineProcessor>(engine_, metrics_, setup, options_.limits);
}

absl::Status SessionManager::CheckToken(const std::optional<std::string>& token, Transport transport) const {
  if (options_.bearer_tokens.empty()) return absl::OkStatus();
  if (!token) {
    return absl::UnauthenticatedError(
        transport == Transport::kGrpc
            ? "no 'authorization: Bearer <token>' metadata"
            : "no bearer token: send it in SessionConfig.auth_token or as Sec-WebSocket-Protocol 'bearer.<token>'");
  }
  // In constant time: the candidate's digest against every token's, no early exit, so
  // the answer's timing says nothing about how much of a token was right (nor its length).
  const auto digest = Sha256(*token);
  int matches = 0;
  for (const auto& d : token_digests_) matches |= CRYPTO_memcmp(d.data(), digest.data(), d.size()) == 0;
  if (!matches) return absl::UnauthenticatedError("the bearer token is not valid");
  return absl::OkStatus();
}

std::shared_ptr<Session> SessionManager::Open(Transport transport, std::string peer, SessionTransport* stream,
                                              std::optional<std::string> token) {
  const std::string id = absl::StrCat(options_.server_id, "-", next_session_.fetch_add(1));
  absl::Status admission;
  bool authenticated = options_.bearer_tokens.empty();
  if (token || transport == Transport::kGrpc) {
    admission = CheckToken(token, transport);
    authenticated = admission.ok();
  }
  auto session = std::make_shared<Session>(this, transport, id, peer, stream, authenticated);
  if (authenticated && token && !options_.bearer_tokens.empty()) session->token_ = *token;
  if (admission.ok()) {
    std::lock_guard<std::mutex> lock(mu_);
    if (draining_) {
      admission = absl::UnavailableError("the server is shutting down; reconnect to another replica");
    } else if (static_cast<int>(sessions_.size() - configured_.size()) >= options_.max_pending_sessions) {
      admission = absl::ResourceExhaustedError(absl::StrCat("the server holds its maximum of ", options_.max_pending_sessions,
                                                            " streams that have not sent their SessionConfig"));
      metrics_->SessionsRefused("pending")->Add();
    } else {
      sessions_.emplace(session.get(), session);
    }
  }
  if (admission.ok()) {
    metrics_->sessions_active->Add(1);
    metrics_->sessions_total->Add(1);
    metrics_->transport(transport).sessions->Add(1);
    metrics_->transport(transport).sessions_total->Add(1);
  } else {
    spdlog::info("session {} ({}) from {} refused: {}", id, TransportName(transport), peer,
                 std::string(admission.message()));
  }
  session->Admit(admission);
  return session;
}

v1::ListAssetsResponse SessionManager::Assets() const {
  v1::ListAssetsResponse response;
  const std::filesystem::path catalog_dir = std::filesystem::path(engine_->options().catalog).parent_path();
  for (const auto& e : engine_->catalog()) {
    auto* a = response.add_assets();
    a->set_id(e.id);
    a->set_name(e.name);
    a->set_default_variant(e.default_variant);
    a->set_credit(e.credit);
    for (const auto& v : e.variants) {
      auto* pv = a->add_variants();
      pv->set_id(v.id);
      pv->set_name(v.name);
    }
    // Where the web endpoint serves the file (it serves the catalog's folder there).
    const std::string relative = std::filesystem::path(e.path).lexically_relative(catalog_dir).generic_string();
    if (!relative.empty() && relative.rfind("..", 0) != 0) a->set_model_url("/assets/shoes/" + relative);
    a->set_native_side(e.native_side == core::shoe::Side::kLeft ? v1::SIDE_LEFT : v1::SIDE_RIGHT);
    for (int c = 0; c < 4; ++c) {
      for (int r = 0; r < 4; ++r) a->add_canonical_from_asset(static_cast<float>(e.canonical_from_asset(r, c)));
    }
  }
  return response;
}

void SessionManager::ReleaseSlotsLocked(Session* s) {
  if (!configured_.erase(s)) return;
  auto release = [](std::map<std::string, int>& counts, const std::string& key) {
    auto it = counts.find(key);
    if (it != counts.end() && --it->second <= 0) counts.erase(it);
  };
  release(per_peer_, PeerHost(s->peer_));
  if (s->token_) release(per_token_, *s->token_);
}

void SessionManager::ReleaseSlots(Session* s) {
  std::lock_guard<std::mutex> lock(mu_);
  ReleaseSlotsLocked(s);
}

void SessionManager::Unregister(Session* s) {
  std::lock_guard<std::mutex> lock(mu_);
  sessions_.erase(s);
  ReleaseSlotsLocked(s);
  expiring_.erase(s);
  cv_.notify_all();
}

absl::Status SessionManager::Configure(Session* s) {
  std::lock_guard<std::mutex> lock(mu_);
  if (draining_) return absl::UnavailableError("the server is shutting down; reconnect to another replica");
  // The reaper picked this stream for the config timeout and ends it outside the lock: its
  // config came too late, and it must not take a slot (nor be accepted, then ended). A
  // stream not in the registry must not take one either: Unregister would never free it.
  if (expiring_.count(s) || !sessions_.count(s)) return ConfigTimeoutError();
  if (static_cast<int>(configured_.size()) >= options_.max_sessions) {
    metrics_->SessionsRefused("sessions")->Add();
    return absl::ResourceExhaustedError(absl::StrCat("the server holds its maximum of ", options_.max_sessions, " sessions"));
  }
  const std::string host = PeerHost(s->peer_);
  auto held = [](const std::map<std::string, int>& counts, const std::string& key) {
    const auto it = counts.find(key);
    return it == counts.end() ? 0 : it->second;
  };
  if (options_.max_sessions_per_peer > 0 && held(per_peer_, host) >= options_.max_sessions_per_peer) {
    metrics_->SessionsRefused("per_peer")->Add();
    return absl::ResourceExhaustedError(absl::StrCat("the peer ", host, " holds its maximum of ",
                                                     options_.max_sessions_per_peer, " sessions (--max-sessions-per-peer)"));
  }
  // The token is never named: logs and statuses do not carry it.
  if (s->token_ && options_.max_sessions_per_token > 0 && held(per_token_, *s->token_) >= options_.max_sessions_per_token) {
    metrics_->SessionsRefused("per_token")->Add();
    return absl::ResourceExhaustedError(absl::StrCat("this bearer token holds its maximum of ",
                                                     options_.max_sessions_per_token, " sessions (--max-sessions-per-token)"));
  }
  configured_.insert(s);
  ++per_peer_[host];
  if (s->token_) ++per_token_[*s->token_];
  return absl::OkStatus();
}

std::shared_ptr<SharedRateLimiter> SessionManager::TokenRate(Session* s) {
  if (!s->token_ || options_.max_fps_per_token <= 0) return nullptr;
  std::lock_guard<std::mutex> lock(mu_);
  auto& weak = token_rates_[*s->token_];
  auto shared = weak.lock();
  if (!shared) {
    shared = std::make_shared<SharedRateLimiter>(options_.max_fps_per_token, options_.max_fps_per_token);
    weak = shared;
  }
  // Drop the entries of tokens with no session left.
  for (auto it = token_rates_.begin(); it != token_rates_.end();) it = it->second.expired() ? token_rates_.erase(it) : std::next(it);
  return shared;
}

int SessionManager::sessions() const {
  std::lock_guard<std::mutex> lock(mu_);
  return static_cast<int>(sessions_.size());
}

absl::Status SessionManager::ConfigTimeoutError() const {
  return absl::DeadlineExceededError(absl::StrCat("no SessionConfig within ", options_.config_timeout_s,
                                                  " s of the stream's start (the server's config timeout)"));
}

void SessionManager::BeginDrain() {
  std::vector<std::shared_ptr<Session>> open;
  {
    std::lock_guard<std::mutex> lock(mu_);
    draining_ = true;
    for (auto& [raw, weak] : sessions_) {
      if (auto s = weak.lock()) open.push_back(std::move(s));
    }
  }
  for (auto& s : open) s->EndWith(absl::UnavailableError("the server is shutting down; reconnect"));
}

bool SessionManager::WaitForSessions(std::chrono::milliseconds timeout) {
  std::unique_lock<std::mutex> lock(mu_);
  return cv_.wait_for(lock, timeout, [&] { return sessions_.empty(); });
}

void SessionManager::ReapIdle() {
  const auto idle_timeout = std::chrono::duration<double>(options_.idle_timeout_s);
  const auto config_timeout = std::chrono::duration<double>(options_.config_timeout_s);
  // A short config timeout is kept to a tenth of a second, the rest to half a second.
  const auto tick = std::chrono::milliseconds(options_.config_timeout_s > 0 && options_.config_timeout_s < 2 ? 100 : 500);
  std::unique_lock<std::mutex> lock(mu_);
  while (!stop_reaper_) {
    cv_.wait_for(lock, tick);
    if (stop_reaper_) break;
    std::vector<std::pair<std::shared_ptr<Session>, absl::Status>> ending;
    const auto now = Clock::now();
    for (auto& [raw, weak] : sessions_) {
      auto s = weak.lock();
      if (!s) continue;
      // A stream that has sent no config has sent nothing yet: its last activity is its start.
      const auto silent = now - s->last_activity();
      if (!configured_.count(raw) && options_.config_timeout_s > 0 && silent > config_timeout) {
        if (!expiring_.insert(raw).second) continue;  // already being ended
        ending.emplace_back(std::move(s), ConfigTimeoutError());
      } else if (options_.idle_timeout_s > 0 && silent > idle_timeout) {
        ending.emplace_back(std::move(s), absl::DeadlineExceededError(absl::StrCat(
                                              "no message for ", options_.idle_timeout_s, " s (the server's idle timeout)")));
      }
    }
    lock.unlock();
    for (auto& [s, status] : ending) {
      spdlog::info("session {}: {}, ending it", s->id(), std::string(status.message()));
      s->EndWith(status);
    }
    ending.clear();  // the last owner may be here: destroy outside the lock
    lock.lock();
  }
}

}  // namespace vton::server
