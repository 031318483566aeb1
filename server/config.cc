#include "server/config.h"

#include <unistd.h>

#include <CLI/CLI.hpp>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "absl/strings/str_cat.h"
#include "yaml-cpp/yaml.h"

namespace vton::server {
namespace {

// CLI11's config reader for YAML: a flat map whose keys are the long flag names
// (`max-sessions: 16`); a list gives a flag several values.
class YamlConfig : public CLI::Config {
 public:
  explicit YamlConfig(const CLI::App* app) : app_(app) {}

  std::string to_config(const CLI::App* app, bool default_also, bool, std::string) const override {
    std::ostringstream out;
    for (const CLI::Option* opt : app->get_options()) {
      if (opt->get_lnames().empty() || opt->get_configurable() == false) continue;
      const std::string name = opt->get_lnames()[0];
      if (name == "help" || name == "config") continue;
      std::string value = opt->count() ? opt->results().back() : (default_also ? opt->get_default_str() : "");
      if (value.empty() && !default_also) continue;
      out << name << ": " << (value.empty() ? "\"\"" : value) << "\n";
    }
    return out.str();
  }

  std::vector<CLI::ConfigItem> from_config(std::istream& input) const override {
    YAML::Node root;
    try {
      root = YAML::Load(input);
    } catch (const YAML::Exception& e) {
      throw CLI::ConversionError(absl::StrCat("--config: not valid YAML: ", e.what()));
    }
    std::vector<CLI::ConfigItem> items;
    if (root.IsNull()) return items;
    if (!root.IsMap()) throw CLI::ConversionError("--config: the YAML file must be a map of flag names to values");
    for (const auto& kv : root) {
      CLI::ConfigItem item;
      item.name = kv.first.as<std::string>();
      if (item.name == "config" || app_->get_option_no_throw("--" + item.name) == nullptr) {
        throw CLI::ConversionError(absl::StrCat("--config: unknown key '", item.name,
                                                "' (the keys are the long flag names; see --help)"));
      }
      if (kv.second.IsSequence()) {
        for (const auto& v : kv.second) item.inputs.push_back(v.as<std::string>());
      } else if (kv.second.IsScalar()) {
        item.inputs.push_back(kv.second.as<std::string>());
      } else if (kv.second.IsNull()) {
        item.inputs.push_back("");
      } else {
        throw CLI::ConversionError(absl::StrCat("--config: key '", item.name, "' must be a value or a list"));
      }
      items.push_back(std::move(item));
    }
    return items;
  }

 private:
  const CLI::App* app_;
};

std::string HostName() {
  char buf[256] = {};
  if (gethostname(buf, sizeof(buf) - 1) != 0 || !buf[0]) return "vton-server";
  return buf;
}

// What the flags set beside ServerConfig's own fields, resolved into it after parsing.
struct FlagValues {
  std::string models = VTON_SOURCE_DIR "/assets/models";
  std::string backend;
  bool no_batching = false;
};

// gRPC, metrics, TLS and tokens.
void AddNetworkFlags(CLI::App* app, ServerConfig* c) {
  auto* net = "Network";
  app->add_option("--listen", c->listen, "gRPC address host:port (port 0: any free port)")->capture_default_str()->group(net);
  app->add_option("--metrics-listen", c->metrics_listen, "HTTP address of /metrics, /healthz, /readyz (\"\" = off)")
      ->capture_default_str()->group(net);
  app->add_option("--server-id", c->server_id, "this replica's name in results and logs (default: host name)")->group(net);
  app->add_option("--keepalive-time-s", c->keepalive_time_s, "HTTP/2 keepalive ping interval")->capture_default_str()->group(net);
  app->add_option("--keepalive-timeout-s", c->keepalive_timeout_s, "keepalive ping timeout")->capture_default_str()->group(net);
  app->add_option("--tls-cert", c->tls_cert, "PEM certificate chain (with --tls-key: TLS)")->check(CLI::ExistingFile)->group(net);
  app->add_option("--tls-key", c->tls_key, "PEM private key")->check(CLI::ExistingFile)->group(net);
  app->add_option("--auth-tokens", c->auth_tokens_file, "file of accepted bearer tokens, one per line")
      ->check(CLI::ExistingFile)->group(net);

}

// The page and the WebSocket sessions.
void AddWebFlags(CLI::App* app, ServerConfig* c) {
  auto* web = "Web page and WebSocket";
  c->web.root = VTON_WEB_DIR;
  app->add_option("--web-listen", c->web.listen,
                 "HTTP(S) address of the try-on page and the WebSocket sessions (\"\" = off; TLS with --tls-cert)")
      ->capture_default_str()->group(web);
  app->add_option("--web-root", c->web.root, "folder of the built page (index.html, app.js, ...)")->capture_default_str()
      ->group(web);
  app->add_option("--web-allowed-origins", c->web.allowed_origins,
                 "origins whose pages may open sessions (scheme://host[:port], or *); default: the page's own")
      ->group(web);
  app->add_option("--web-threads", c->web.threads, "I/O threads of the web endpoint")->capture_default_str()->group(web);

}

// What a client may take: sessions, frames, time.
void AddLimitFlags(CLI::App* app, ServerConfig* c) {
  auto* lim = "Limits";
  app->add_option("--max-sessions", c->service.max_sessions, "sessions held at once; more get RESOURCE_EXHAUSTED")
      ->capture_default_str()->group(lim);
  app->add_option("--max-frame-bytes", c->service.limits.max_frame_bytes, "largest JPEG accepted")->capture_default_str()->group(lim);
  app->add_option("--max-frame-pixels", c->service.limits.max_frame_pixels, "largest frame_width x frame_height")
      ->capture_default_str()->group(lim);
  app->add_option("--idle-timeout-s", c->service.idle_timeout_s, "end a stream silent this long (0 = never)")
      ->capture_default_str()->group(lim);
  app->add_option("--config-timeout-s", c->service.config_timeout_s,
                 "end a stream that has not sent its SessionConfig this long after it opened (0 = never)")
      ->capture_default_str()->group(lim);
  app->add_option("--max-pending-sessions", c->service.max_pending_sessions,
                 "streams waiting for their SessionConfig at once (they hold no session slot); more get RESOURCE_EXHAUSTED")
      ->capture_default_str()->group(lim);
  app->add_option("--max-sessions-per-peer", c->service.max_sessions_per_peer,
                 "sessions one peer address may hold (0 = no limit; behind a balancer, limit there)")
      ->capture_default_str()->group(lim);
  app->add_option("--max-sessions-per-token", c->service.max_sessions_per_token,
                 "sessions one bearer token may hold (0 = no limit)")->capture_default_str()->group(lim);
  app->add_option("--max-fps", c->service.max_fps,
                 "frames a second one session may send; faster frames are dropped on arrival and counted (0 = no limit)")
      ->capture_default_str()->group(lim);
  app->add_option("--max-fps-per-token", c->service.max_fps_per_token,
                 "frames a second all the sessions of one bearer token may send together; more are dropped (0 = no limit)")
      ->capture_default_str()->group(lim);
  app->add_option("--drain-timeout-s", c->drain_timeout_s, "on SIGTERM, how long open streams may take to end")
      ->capture_default_str()->group(lim);

}

// The networks, their batching, the session policy and rendering.
void AddEngineFlags(CLI::App* app, ServerConfig* c, FlagValues* f) {
  auto* eng = "Engine";
  app->add_option("--models", f->models, "folder of detector.onnx, classifier.onnx, keypointloc.onnx")
      ->capture_default_str()->check(CLI::ExistingDirectory)->group(eng);
  app->add_option("--catalog", c->engine.catalog, "shoe catalog (ListAssets)")->capture_default_str()
      ->check(CLI::ExistingFile)->group(eng);
  app->add_option("--keypoints", c->engine.keypoints, "canonical 40 keypoints")->capture_default_str()
      ->check(CLI::ExistingFile)->group(eng);
  app->add_option("--workers", c->engine.workers, "worker threads (0 = one per core)")->capture_default_str()->group(eng);
  app->add_option("--cv-threads", c->cv_threads,
                 "OpenCV threads per call (cv::setNumThreads): its image operations, and the networks with "
                 "--inference-backend opencv (XNNPACK runs on the calling thread)")
      ->capture_default_str()->group(eng);
  app->add_option("--detector-batch", c->engine.detector_batch.max_batch_size, "largest detector batch (frames)")
      ->capture_default_str()->group(eng);
  app->add_option("--detector-delay-us", c->engine.detector_batch.max_queue_delay_us, "longest wait for a detector batch")
      ->capture_default_str()->group(eng);
  app->add_option("--classifier-batch", c->engine.classifier_batch.max_batch_size, "largest classifier batch (crops)")
      ->capture_default_str()->group(eng);
  app->add_option("--classifier-delay-us", c->engine.classifier_batch.max_queue_delay_us, "longest wait for a classifier batch")
      ->capture_default_str()->group(eng);
  app->add_option("--keypointloc-batch", c->engine.keypointloc_batch.max_batch_size, "largest KeyPointLoc batch (crops)")
      ->capture_default_str()->group(eng);
  app->add_option("--keypointloc-delay-us", c->engine.keypointloc_batch.max_queue_delay_us,
                 "longest wait for a KeyPointLoc batch")->capture_default_str()->group(eng);
  app->add_option("--keypointloc-nice", c->engine.keypointloc_batch.nice,
                 "nice value of the KeyPointLoc threads (0..19): they yield to the sessions' workers")
      ->capture_default_str()->check(CLI::Range(0, 19))->group(eng);
  app->add_option("--keypointloc-instances", c->engine.keypointloc_instances,
                 "KeyPointLoc instances, each its own thread (0 = one per core)")->capture_default_str()->group(eng);
  app->add_option("--classifier-instances", c->engine.classifier_instances, "side classifier instances")
      ->capture_default_str()->group(eng);
  app->add_option("--detector-instances", c->engine.detector_instances, "detector instances")->capture_default_str()
      ->group(eng);
  app->add_flag("--no-batching", f->no_batching, "every network call takes one request (batch 1, no wait)")->group(eng);
  app->add_option("--track-skips-detection", c->service.policy.track_skips_detection,
                 "reuse confident tracks instead of running the detector")->capture_default_str()->group(eng);
  app->add_option("--detect-every", c->service.policy.detect_every,
                 "run the detector at least every N frames while tracking (0 = only when a track is lost)")
      ->capture_default_str()->check(CLI::Range(0, 1000))->group(eng);
  app->add_option("--unsettled-two-crops", c->service.policy.unsettled_two_crops,
                 "a track whose side is unsettled gets two KeyPointLoc crops (as left and as right), not one")
      ->capture_default_str()->group(eng);
  app->add_option("--redetect-on-rejection", c->service.policy.redetect_on_rejection,
                 "re-detect a tracked shoe whose pose failed the plausibility rules (its box may have left the shoe)")
      ->capture_default_str()->group(eng);
  app->add_option("--pnp-threshold-box-fraction", c->service.policy.pnp_threshold_box_fraction,
                 "PnP's inlier threshold is at least this share of the shoe's box (0 = its pixels alone)")
      ->capture_default_str()->check(CLI::Range(0.0, 0.99))->group(eng);
  app->add_option("--ransac-max-iterations", c->service.policy.pnp.ransac_max_iterations,
                 "PnP: most RANSAC hypotheses per search, when a track's previous pose does not explain its keypoints")
      ->capture_default_str()->check(CLI::Range(1, 100000))->group(eng);
  app->add_option("--roi-from-pose", c->service.policy.roi_from_pose,
                 "a tracked shoe's next box is its model's at the drawn pose, not its keypoints' box")
      ->capture_default_str()->group(eng);
  app->add_option("--track-max-size-change", c->service.policy.track_max_size_change,
                 "re-detect a track whose box side changed this much since its detection (0 = off)")
      ->capture_default_str()
      ->check(CLI::Validator(
          [](std::string& v) {
            const double x = std::strtod(v.c_str(), nullptr);
            return x == 0 || x > 1 ? std::string() : "must be > 1, or 0 = off, got " + v;
          },
          "X > 1 or 0"))
      ->group(eng);
  app->add_option("--classify-settled-every", c->service.policy.classify_settled_every,
                 "a track whose side has settled goes to the side classifier every N frames")
      ->capture_default_str()->check(CLI::Range(1, 1000))->group(eng);
  app->add_option("--inference-backend", f->backend, "the engine that runs the networks: xnnpack, or opencv (OpenCV DNN)")
      ->capture_default_str()->check(CLI::IsMember({"xnnpack", "opencv"}))->group(eng);
  app->add_option("--decode-crops-only", c->engine.decode_crops_only,
                 "decode a tracked frame only where its crops read (not when the detector runs or a rendered frame "
                 "is asked for)")->capture_default_str()->group(eng);
  app->add_option("--render", c->engine.render, "start the render thread (EGL) for rendered_frame sessions")
      ->capture_default_str()->group(eng);
}

// Log level and format.
void AddLoggingFlags(CLI::App* app, ServerConfig* c) {
  app->add_option("--log-level", c->log_level, "trace, debug, info, warn, error")->capture_default_str()
      ->check(CLI::IsMember({"trace", "debug", "info", "warn", "error"}))->group("Logging");
  app->add_option("--log-format", c->log_format, "text, or json (one object per line, for log collectors)")
      ->capture_default_str()->check(CLI::IsMember({"text", "json"}))->group("Logging");

}

// The parsed flags into the config: the model files, the backend, batching off, the web
// endpoint's share of TLS and limits, the server's name, the bearer tokens; then Validate.
absl::Status Resolve(const FlagValues& f, ServerConfig* c) {
  c->engine.backend = *core::inference::ParseBackend(f.backend);  // checked by IsMember
  c->engine.detector_model = f.models + "/detector.onnx";
  c->engine.classifier_model = f.models + "/classifier.onnx";
  c->engine.keypointloc_model = f.models + "/keypointloc.onnx";
  if (f.no_batching) {
    for (auto* b : {&c->engine.detector_batch, &c->engine.classifier_batch, &c->engine.keypointloc_batch}) {
      b->max_batch_size = 1;
      b->max_queue_delay_us = 0;
    }
  }
  c->web.tls_cert = c->tls_cert;
  c->web.tls_key = c->tls_key;
  c->web.assets_dir = std::filesystem::absolute(c->engine.catalog).parent_path().string();
  c->web.max_message_bytes = MaxMessageBytes(c->service.limits);
  if (c->server_id.empty()) c->server_id = HostName();
  c->service.server_id = c->server_id;
  if (!c->auth_tokens_file.empty()) {
    std::ifstream in(c->auth_tokens_file);
    std::string line;
    while (std::getline(in, line)) {
      while (!line.empty() && (line.back() == '\r' || line.back() == ' ')) line.pop_back();
      if (!line.empty() && line[0] != '#') c->service.bearer_tokens.insert(line);
    }
    if (c->service.bearer_tokens.empty()) {
      return absl::InvalidArgumentError(absl::StrCat("--auth-tokens = '", c->auth_tokens_file, "': no token in it"));
    }
  }
  return c->Validate();
}

}  // namespace

absl::Status ServerConfig::Validate() const {
  if (listen.empty()) return absl::InvalidArgumentError("--listen is empty: give host:port");
  if (cv_threads < 0) return absl::InvalidArgumentError(absl::StrCat("--cv-threads = ", cv_threads, ": must be >= 0"));
  if (tls_cert.empty() != tls_key.empty()) {
    return absl::InvalidArgumentError("--tls-cert and --tls-key go together (both or neither)");
  }
  if (service.max_sessions < 1) {
    return absl::InvalidArgumentError(absl::StrCat("--max-sessions = ", service.max_sessions, ": must be >= 1"));
  }
  if (service.max_pending_sessions < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("--max-pending-sessions = ", service.max_pending_sessions, ": must be >= 1"));
  }
  if (service.max_sessions_per_peer < 0 || service.max_sessions_per_token < 0) {
    return absl::InvalidArgumentError(absl::StrCat("--max-sessions-per-peer = ", service.max_sessions_per_peer,
                                                   ", --max-sessions-per-token = ", service.max_sessions_per_token,
                                                   ": must be >= 0 (0 = no limit)"));
  }
  if (!(service.max_fps >= 0 && service.max_fps <= 1000)) {
    return absl::InvalidArgumentError(absl::StrCat("--max-fps = ", service.max_fps, ": must be in [0, 1000] (0 = no limit)"));
  }
  if (!(service.max_fps_per_token >= 0 && service.max_fps_per_token <= 100000)) {
    return absl::InvalidArgumentError(
        absl::StrCat("--max-fps-per-token = ", service.max_fps_per_token, ": must be in [0, 100000] (0 = no limit)"));
  }
  if (!(service.config_timeout_s >= 0)) {
    return absl::InvalidArgumentError(absl::StrCat("--config-timeout-s = ", service.config_timeout_s, ": must be >= 0"));
  }
  if (service.limits.max_frame_bytes < 1024) {
    return absl::InvalidArgumentError(absl::StrCat("--max-frame-bytes = ", service.limits.max_frame_bytes, ": must be >= 1024"));
  }
  if (service.limits.max_frame_pixels < 32 * 32) {
    return absl::InvalidArgumentError(absl::StrCat("--max-frame-pixels = ", service.limits.max_frame_pixels, ": must be >= 1024"));
  }
  if (service.idle_timeout_s < 0 || drain_timeout_s < 0 || keepalive_time_s <= 0 || keepalive_timeout_s <= 0) {
    return absl::InvalidArgumentError("--idle-timeout-s and --drain-timeout-s must be >= 0, the keepalive times > 0");
  }
  if (!web.listen.empty()) {
    if (absl::Status s = web.Validate(); !s.ok()) return s;
  }
  return engine.Validate();
}

absl::StatusOr<ServerConfig> ParseServerConfig(int argc, char** argv, int* exit_code) {
  ServerConfig c;
  const std::string assets = VTON_SOURCE_DIR "/assets";
  FlagValues f;
  f.backend = core::inference::BackendName(c.engine.backend);
  c.engine.catalog = assets + "/shoes/catalog.json";
  c.engine.keypoints = assets + "/keypoints/canonical_shoe_40.json";
  CLI::App app{
      "vton-server: the VTONShoes try-on service (gRPC, proto/vton/v1/tryon.proto).\n"
      "With no flags it serves the shipped models and catalog on 127.0.0.1:50051 (gRPC) and the try-on\n"
      "page, with its WebSocket sessions, on http://127.0.0.1:8080."};
  app.config_formatter(std::make_shared<YamlConfig>(&app));
  app.set_config("--config", "", "YAML file of flag names and values (deploy/vton-server.yaml); flags win");
  app.allow_config_extras(false);
  app.get_formatter()->column_width(36);

  AddNetworkFlags(&app, &c);
  AddWebFlags(&app, &c);
  AddLimitFlags(&app, &c);
  AddEngineFlags(&app, &c, &f);
  AddLoggingFlags(&app, &c);

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    // CLI11 prints the usage (exit 0) or the error naming the flag and its value (exit 2).
    *exit_code = app.exit(e) == 0 ? 0 : 2;
    return absl::InvalidArgumentError("");
  }
  *exit_code = 0;
  if (absl::Status s = Resolve(f, &c); !s.ok()) {
    *exit_code = 2;
    return s;
  }
  return c;
}

}  // namespace vton::server
