// vton-loadtest: how many sessions a vton-server deployment holds.
//
//   vton-loadtest --clip DIR [--target 127.0.0.1:50051] [--concurrency 8] [--rate 15]
//                 [--duration 10] [--json report.json]
//   vton-loadtest --clip DIR --capacity --rate 30 [--p99-limit-ms 60] [--max-drop-rate 0.01]
//
// Flags follow ghz / perf_analyzer: concurrency (sessions), rate (frames/s per session),
// duration, per-percentile latency, errors by code. It refuses targets other than
// loopback and the hosts named with --allow-host. `vton-loadtest --help` lists all flags.
#include <CLI/CLI.hpp>
#include <cstdio>
#include <fstream>
#include <nlohmann/json.hpp>

#include "loadtest/html_report.h"
#include "loadtest/load_run.h"

namespace {

using vton::loadtest::LoadReport;

bool Loopback(const std::string& host) {
  return host == "localhost" || host == "::1" || host == "[::1]" || host.rfind("127.", 0) == 0;
}

void PrintLevel(const LoadReport& r) {
  std::printf("  %3d sessions x %5.1f fps: served %7.1f frames/s, latency p50 %6.1f  p90 %6.1f  p99 %6.1f  p99.9 %6.1f ms, "
              "dropped %5.1f %%, errors %llu\n",
              r.options.sessions, r.options.fps, r.served_fps, r.p50_ms, r.p90_ms, r.p99_ms, r.p999_ms,
              100 * r.drop_rate(), static_cast<unsigned long long>(r.frame_errors));
  std::fflush(stdout);
}

nlohmann::json ToJson(const LoadReport& r) {
  nlohmann::json stages = nlohmann::json::object();
  for (const auto& [k, v] : r.stage_median_ms) stages[k] = v;
  nlohmann::json errors = nlohmann::json::object();
  for (const auto& [k, v] : r.errors_by_code) errors[k] = v;
  nlohmann::json timeline = nlohmann::json::array();
  for (const auto& p : r.timeline) {
    timeline.push_back({{"t_s", p.t_s}, {"sessions", p.sessions}, {"served_fps", p.served_fps},
                        {"p50_ms", p.served_fps > 0 ? nlohmann::json(p.p50_ms) : nlohmann::json(nullptr)},
                        {"p99_ms", p.served_fps > 0 ? nlohmann::json(p.p99_ms) : nlohmann::json(nullptr)}});
  }
  nlohmann::json sessions = nlohmann::json::array();
  for (const auto& p : r.per_session) {
    sessions.push_back({{"replicas", p.replicas}, {"reconnects", p.reconnects}, {"reconnect_ms", p.reconnect_ms},
                        {"frames_lost", p.frames_lost}, {"in_flight_at_break", p.in_flight_at_break},
                        {"frames_not_sent", p.frames_not_sent},
                        {"break_codes", p.break_codes}});
  }
  nlohmann::json histogram = nlohmann::json::array();
  for (const auto& [le, n] : r.histogram) histogram.push_back({{"le_ms", le}, {"count", n}});
  return {{"concurrency", r.options.sessions},
          {"schedule", vton::loadtest::ScheduleName(r.options.schedule)},
          {"rate_fps_per_session", r.options.fps},
          {"duration_s", r.options.duration_s},
          {"warmup_s", r.options.warmup_s},
          {"channels", r.options.shared_channel ? "shared" : "per-session"},
          {"frames_sent", r.frames_sent},
          {"results", r.results},
          {"served_fps", r.served_fps},
          {"frames_dropped", r.frames_dropped},
          {"drop_rate", r.drop_rate()},
          {"dropped_by_reason",
           {{"server_flow_control_newer_frame_replaced_it", r.frames_dropped}, {"client_link_busy", r.client_skipped}}},
          {"frame_errors", r.frame_errors},
          {"streams_cancelled_after_grace", r.streams_cancelled},
          {"latency_ms", {{"p50", r.p50_ms}, {"p90", r.p90_ms}, {"p99", r.p99_ms}, {"p99.9", r.p999_ms}, {"max", r.max_ms}}},
          {"errors_by_code", errors},
          {"reconnects", r.reconnects},
          {"reconnect_ms", {{"p50", r.reconnect_p50_ms}, {"max", r.reconnect_max_ms}}},
          {"frames_lost_on_broken_streams", r.frames_lost},
          {"frames_not_sent_while_reconnecting", r.frames_not_sent},
          {"sessions", sessions},
          {"server_stage_median_ms", stages},
          {"timeline", timeline},
          {"latency_histogram", histogram}};
}

}  // namespace

// --compare A.json B.json: the last level of each report, side by side.
int Compare(const std::string& a_path, const std::string& b_path) {
  nlohmann::json a, b;
  try {
    a = nlohmann::json::parse(std::ifstream(a_path)).at("levels").back();
    b = nlohmann::json::parse(std::ifstream(b_path)).at("levels").back();
  } catch (const std::exception& e) {
    std::fprintf(stderr, "vton-loadtest: --compare: %s\n", e.what());
    return 2;
  }
  std::printf("%-34s %16s %16s %10s\n", "", "A", "B", "B / A");
  auto row = [&](const char* name, double x, double y) {
    std::printf("%-34s %16.2f %16.2f %10s\n", name, x, y, x != 0 ? std::to_string(y / x).substr(0, 5).c_str() : "-");
  };
  std::printf("%-34s %16s %16s\n", "report", a_path.substr(a_path.find_last_of('/') + 1).c_str(),
              b_path.substr(b_path.find_last_of('/') + 1).c_str());
  row("concurrency (sessions)", a["concurrency"], b["concurrency"]);
  row("rate per session (fps)", a["rate_fps_per_session"], b["rate_fps_per_session"]);
  row("served (frames/s)", a["served_fps"], b["served_fps"]);
  for (const char* p : {"p50", "p90", "p99", "p99.9"}) {
    row((std::string("latency ") + p + " (ms)").c_str(), a["latency_ms"][p], b["latency_ms"][p]);
  }
  row("dropped by the server (%)", 100 * a["drop_rate"].get<double>(), 100 * b["drop_rate"].get<double>());
  row("frame errors", a["frame_errors"], b["frame_errors"]);
  return 0;
}

int main(int argc, char** argv) {
  vton::loadtest::LoadOptions o;
  std::string clip_dir, json_path, html_path, channels = "shared", schedule = "constant";
  std::vector<std::string> compare;
  std::vector<std::string> allow_hosts;
  bool capacity = false;
  double p99_limit_ms = 60, max_drop_rate = 0.01;
  int max_sessions = 32, jpeg_quality = 85;
  CLI::App app{"vton-loadtest: concurrent try-on sessions against vton-server, per-message latency, reports."};
  app.add_option("--target", o.target, "server address host:port")->capture_default_str();
  app.add_option("--allow-host", allow_hosts, "a non-loopback host that may be targeted (repeat for several)");
  app.add_option("--token", o.bearer_token, "bearer token");
  std::string tls_ca;
  app.add_flag("--tls", o.tls, "TLS to the server (or the balancer in front of it)");
  app.add_option("--tls-ca", tls_ca, "PEM file of the roots to trust (default: the system's)")->check(CLI::ExistingFile);
  app.add_option("--tls-server-name", o.tls_server_name, "the name the server's certificate must carry");
  app.add_option("--reconnect", o.reconnect, "reopen a session whose stream breaks (failover) and go on")
      ->capture_default_str();
  auto* clip_opt = app.add_option("--clip", clip_dir, "folder of the clip's frames (.jpg/.png, one size), looped")
                       ->check(CLI::ExistingDirectory);
  auto* compare_opt = app.add_option("--compare", compare, "A.json B.json: show two reports side by side, run nothing")
                          ->expected(2)->check(CLI::ExistingFile);
  clip_opt->excludes(compare_opt);
  app.add_option("--jpeg-quality", jpeg_quality, "JPEG quality of the frames sent")->capture_default_str()
      ->check(CLI::Range(1, 100));
  app.add_option("-c,--concurrency", o.sessions, "concurrent sessions")->capture_default_str()->check(CLI::Range(1, 1024));
  app.add_option("-r,--rate", o.fps, "frames per second per session")->capture_default_str()->check(CLI::Range(0.1, 240.0));
  app.add_option("-z,--duration", o.duration_s, "seconds each level runs")->capture_default_str()
      ->check(CLI::Range(0.5, 3600.0));
  app.add_option("--warmup", o.warmup_s, "seconds at the start not counted")->capture_default_str()
      ->check(CLI::Range(0.0, 600.0));
  app.add_option("--channels", channels, "shared: one connection for all sessions; per-session: one each")
      ->capture_default_str()->check(CLI::IsMember({"shared", "per-session"}));
  app.add_flag("--rendered", o.rendered_frame, "kiosk sessions: the server renders each frame");
  app.add_option("--schedule", schedule, "sessions over time: constant, step (--step-size more every --step-every s), "
                 "ramp (start evenly over --ramp s)")->capture_default_str()->check(CLI::IsMember({"constant", "step", "ramp"}));
  app.add_option("--step-size", o.step_size, "step schedule: sessions added per step")->capture_default_str()
      ->check(CLI::Range(1, 1024));
  app.add_option("--step-every", o.step_every_s, "step schedule: seconds between steps")->capture_default_str()
      ->check(CLI::Range(0.1, 3600.0));
  app.add_option("--ramp", o.ramp_s, "ramp schedule: seconds over which sessions start (0 = half the duration)")
      ->capture_default_str()->check(CLI::Range(0.0, 3600.0));
  app.add_option("--grace", o.grace_s, "seconds after the duration the server may take to answer; then the "
                 "streams are cancelled (the run never outlasts duration + grace)")->capture_default_str()
      ->check(CLI::Range(0.0, 600.0));
  app.add_option("--html", html_path, "write an HTML report with plots here");
  app.add_option("--hfov", o.hfov_deg, "camera field of view sent in the config, degrees")->capture_default_str();
  app.add_flag("--capacity", capacity, "raise the sessions one by one until p99 or drops pass their limits");
  app.add_option("--p99-limit-ms", p99_limit_ms, "capacity: the p99 a level must stay under")->capture_default_str();
  app.add_option("--max-drop-rate", max_drop_rate, "capacity: the share of frames a level may drop")->capture_default_str();
  app.add_option("--max-sessions", max_sessions, "capacity: stop at this many sessions")->capture_default_str();
  app.add_option("--json", json_path, "write the report as JSON here");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : 2;
  }
  if (!compare.empty()) return Compare(compare[0], compare[1]);
  if (clip_dir.empty()) {
    std::fprintf(stderr, "vton-loadtest: --clip is required (a folder of frames); see --help\n");
    return 2;
  }
  o.shared_channel = channels == "shared";
  if (!tls_ca.empty()) {
    std::ifstream in(tls_ca);
    o.tls_root_certs_pem.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
    o.tls = true;
  }
  o.schedule = schedule == "step" ? vton::loadtest::Schedule::kStep
               : schedule == "ramp" ? vton::loadtest::Schedule::kRamp
                                    : vton::loadtest::Schedule::kConstant;
  const std::string host = o.target.substr(0, o.target.rfind(':'));
  if (!Loopback(host) && std::find(allow_hosts.begin(), allow_hosts.end(), host) == allow_hosts.end()) {
    std::fprintf(stderr, "vton-loadtest: --target = '%s': not loopback; name the host with --allow-host %s to load it\n",
                 o.target.c_str(), host.c_str());
    return 2;
  }
  auto clip = vton::loadtest::LoadClip(clip_dir, jpeg_quality);
  if (!clip.ok()) {
    std::fprintf(stderr, "vton-loadtest: %s\n", std::string(clip.status().message()).c_str());
    return 2;
  }
  std::printf("vton-loadtest: %s, clip %zu frames %dx%d, %s channel%s, %s schedule, %.1f s per level (%.1f s warm-up)\n",
              o.target.c_str(), clip->jpegs.size(), clip->width, clip->height, channels.c_str(),
              o.shared_channel ? "" : "s", schedule.c_str(), o.duration_s, o.warmup_s);
  std::vector<LoadReport> levels;
  int held = 0;
  for (int n = capacity ? 1 : o.sessions; n <= (capacity ? max_sessions : o.sessions); ++n) {
    o.sessions = n;
    auto r = vton::loadtest::RunLoad(o, *clip);
    if (!r.ok()) {
      std::fprintf(stderr, "vton-loadtest: %s\n", r.status().ToString().c_str());
      return 1;
    }
    PrintLevel(*r);
    levels.push_back(*r);
    const bool ok = r->p99_ms <= p99_limit_ms && r->drop_rate() <= max_drop_rate && r->errors_by_code.empty();
    if (capacity && !ok) break;
    if (ok) held = n;
  }
  const LoadReport& last = levels.back();
  std::printf("\nSummary\n");
  if (capacity) {
    std::printf("  capacity at %.1f fps per session: %d sessions held p99 <= %.0f ms with <= %.1f %% drops\n", o.fps,
                held, p99_limit_ms, 100 * max_drop_rate);
  }
  std::printf("  %d sessions: %llu frames sent, %llu results (%.1f frames/s), %llu dropped by the server (%.1f %%: "
              "a newer frame replaced them in its queue), %llu skipped by the client (link busy)\n",
              last.options.sessions, static_cast<unsigned long long>(last.frames_sent),
              static_cast<unsigned long long>(last.results), last.served_fps,
              static_cast<unsigned long long>(last.frames_dropped), 100 * last.drop_rate(),
              static_cast<unsigned long long>(last.client_skipped));
  std::printf("  latency from frame due to result: p50 %.1f, p90 %.1f, p99 %.1f, p99.9 %.1f, max %.1f ms\n", last.p50_ms,
              last.p90_ms, last.p99_ms, last.p999_ms, last.max_ms);
  std::printf("  server stages, median ms:");
  for (const auto& [k, v] : last.stage_median_ms) std::printf(" %s %.2f", k.c_str(), v);
  if (last.streams_cancelled) {
    std::printf("\n  %d streams were still open %.0f s after the end and were cancelled (a stalled server)",
                last.streams_cancelled, o.grace_s);
  }
  if (last.reconnects || !last.options.reconnect) {
    std::printf("\n  reconnects: %d (stream end to the next SessionAccepted: median %.0f ms, max %.0f ms), "
                "frames lost on broken streams %llu, not sent while reconnecting %llu",
                last.reconnects, last.reconnect_p50_ms, last.reconnect_max_ms,
                static_cast<unsigned long long>(last.frames_lost), static_cast<unsigned long long>(last.frames_not_sent));
  }
  std::map<std::string, int> by_replica;
  for (const auto& p : last.per_session) {
    if (!p.replicas.empty()) ++by_replica[p.replicas.back()];
  }
  if (by_replica.size() > 1) {
    std::printf("\n  sessions by replica at the end:");
    for (const auto& [k, v] : by_replica) std::printf(" %s %d", k.c_str(), v);
  }
  std::printf("\n  stream errors: ");
  if (last.errors_by_code.empty()) std::printf("none");
  for (const auto& [k, v] : last.errors_by_code) std::printf("%s %llu ", k.c_str(), static_cast<unsigned long long>(v));
  std::printf("\n");
  if (!json_path.empty()) {
    nlohmann::json j = {{"format", "vton-loadtest/1"}, {"target", o.target}, {"levels", nlohmann::json::array()}};
    for (const auto& l : levels) j["levels"].push_back(ToJson(l));
    if (capacity) j["capacity"] = {{"rate_fps", o.fps}, {"p99_limit_ms", p99_limit_ms}, {"max_drop_rate", max_drop_rate},
                                   {"sessions_held", held}};
    std::ofstream(json_path) << j.dump(2) << "\n";
    std::printf("  wrote %s\n", json_path.c_str());
  }
  if (!html_path.empty()) {
    std::ofstream(html_path) << vton::loadtest::HtmlReport(levels, "vton-loadtest: " + o.target);
    std::printf("  wrote %s (open it in a browser)\n", html_path.c_str());
  }
  return 0;
}
