#include "loadtest/load_run.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <mutex>
#include <optional>
#include <opencv2/imgcodecs.hpp>
#include <thread>

#include "absl/strings/str_cat.h"
#include "client/tryon_session.h"

namespace vton::loadtest {
namespace {

using Clock = std::chrono::steady_clock;

double Percentile(std::vector<double>& sorted, double p) {
  if (sorted.empty()) return 0;
  const double rank = p / 100.0 * (sorted.size() - 1);
  const size_t lo = static_cast<size_t>(std::floor(rank)), hi = std::min(sorted.size() - 1, lo + 1);
  return sorted[lo] + (rank - lo) * (sorted[hi] - sorted[lo]);
}

std::string CodeName(grpc::StatusCode c) { return absl::StatusCodeToString(static_cast<absl::StatusCode>(c)); }


// One session's stream and what it measured.
struct SessionRun {
  std::mutex mu;
  std::vector<Clock::time_point> due;  // by sequence - 1
  std::vector<double> latency_ms;
  std::vector<std::pair<double, double>> arrivals;  // (seconds since the run's start, latency ms), all results
  std::map<std::string, std::vector<double>> stages_ms;
  uint64_t results = 0, errors = 0, dropped = 0, skipped = 0;
  // The current stream's counts, so that a broken one's unanswered frames can be told apart.
  struct StreamCount {
    uint64_t results = 0, dropped = 0;
    uint64_t last_answered = 0;  // the highest sequence a result answered
  } stream;
  bool cancelled = false;
  grpc::Status status;
  SessionReport report;
};

}  // namespace

const char* ScheduleName(Schedule s) {
  switch (s) {
    case Schedule::kConstant: return "constant";
    case Schedule::kStep: return "step";
    case Schedule::kRamp: return "ramp";
  }
  return "?";
}

double LoadOptions::StartOf(int s) const {
  switch (schedule) {
    case Schedule::kConstant: return s / (fps * sessions);  // spread over one frame period
    case Schedule::kStep: return (s / step_size) * step_every_s + (s % step_size) / (fps * step_size);
    case Schedule::kRamp: return sessions > 1 ? s * (ramp_s > 0 ? ramp_s : duration_s / 2) / (sessions - 1) : 0;
  }
  return 0;
}

absl::Status LoadOptions::Validate() const {
  if (sessions < 1) return absl::InvalidArgumentError(absl::StrCat("--concurrency = ", sessions, ": must be >= 1"));
  if (!(fps > 0 && fps <= 240)) return absl::InvalidArgumentError(absl::StrCat("--rate = ", fps, ": must be in (0, 240] frames/s per session"));
  if (!(duration_s > 0)) return absl::InvalidArgumentError(absl::StrCat("--duration = ", duration_s, ": must be > 0 s"));
  if (step_size < 1 || !(step_every_s > 0)) {
    return absl::InvalidArgumentError(absl::StrCat("--step-size = ", step_size, ", --step-every = ", step_every_s,
                                                   ": must be >= 1 and > 0"));
  }
  if (ramp_s < 0 || ramp_s > duration_s) {
    return absl::InvalidArgumentError(absl::StrCat("--ramp = ", ramp_s, ": must be in [0, duration]"));
  }
  if (StartOf(sessions - 1) >= duration_s) {
    return absl::InvalidArgumentError(absl::StrCat("the ", ScheduleName(schedule), " schedule starts its last session at ",
                                                   StartOf(sessions - 1), " s, after the end of --duration = ",
                                                   duration_s, " s"));
  }
  if (!(grace_s >= 0)) return absl::InvalidArgumentError(absl::StrCat("--grace = ", grace_s, ": must be >= 0 s"));
  if (warmup_s < 0 || warmup_s >= duration_s) {
    return absl::InvalidArgumentError(absl::StrCat("--warmup = ", warmup_s, ": must be in [0, duration)"));
  }
  return absl::OkStatus();
}

absl::StatusOr<Clip> LoadClip(const std::string& folder, int jpeg_quality) {
  namespace fs = std::filesystem;
  if (!fs::is_directory(folder)) return absl::NotFoundError(absl::StrCat("--clip = '", folder, "': not a folder"));
  std::vector<std::string> files;
  for (const auto& e : fs::directory_iterator(folder)) {
    const std::string ext = e.path().extension().string();
    if (ext == ".jpg" || ext == ".png") files.push_back(e.path().string());
  }
  std::sort(files.begin(), files.end());
  if (files.empty()) return absl::NotFoundError(absl::StrCat("--clip = '", folder, "': no .jpg or .png in it"));
  Clip clip;
  for (const auto& f : files) {
    cv::Mat img = cv::imread(f, cv::IMREAD_COLOR);
    if (img.empty()) return absl::InvalidArgumentError(absl::StrCat("--clip: cannot read '", f, "'"));
    if (clip.jpegs.empty()) {
      clip.width = img.cols;
      clip.height = img.rows;
    } else if (img.cols != clip.width || img.rows != clip.height) {
      return absl::InvalidArgumentError(absl::StrCat("--clip: '", f, "' is ", img.cols, "x", img.rows,
                                                     ", the first frame ", clip.width, "x", clip.height));
    }
    std::vector<uchar> jpeg;
    cv::imencode(".jpg", img, jpeg, {cv::IMWRITE_JPEG_QUALITY, jpeg_quality});
    clip.jpegs.emplace_back(jpeg.begin(), jpeg.end());
  }
  return clip;
}

absl::StatusOr<LoadReport> RunLoad(const LoadOptions& o, const Clip& clip) {
  if (absl::Status s = o.Validate(); !s.ok()) return s;
  client::ClientOptions co;
  co.target = o.target;
  co.bearer_token = o.bearer_token;
  co.tls = o.tls;
  co.tls_root_certs_pem = o.tls_root_certs_pem;
  co.tls_server_name = o.tls_server_name;
  co.max_queued_frames = 100000;  // the client never skips: the server's flow control decides
  std::vector<std::unique_ptr<client::TryOnClient>> clients;
  for (int i = 0; i < (o.shared_channel ? 1 : o.sessions); ++i) {
    auto c = client::TryOnClient::Connect(co);
    if (!c.ok()) return c.status();
    if (!(*c)->WaitConnected(std::chrono::seconds(10))) {
      return absl::UnavailableError(absl::StrCat("cannot connect to ", o.target, " within 10 s"));
    }
    clients.push_back(std::move(*c));
  }
  v1::SessionConfig config;
  config.set_frame_width(clip.width);
  config.set_frame_height(clip.height);
  config.set_horizontal_fov_deg(o.hfov_deg);
  config.mutable_outputs()->set_pose(true);
  config.mutable_outputs()->set_leg_mask(!o.rendered_frame);
  config.mutable_outputs()->set_rendered_frame(o.rendered_frame);
  config.set_client_name("vton-loadtest");

  const int64_t frames_per_session = static_cast<int64_t>(std::floor(o.duration_s * o.fps));
  const auto period = std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(1.0 / o.fps));
  std::vector<std::unique_ptr<SessionRun>> runs;
  for (int s = 0; s < o.sessions; ++s) {
    runs.push_back(std::make_unique<SessionRun>());
    runs.back()->due.resize(frames_per_session + 1);
  }
  const auto t0 = Clock::now() + std::chrono::milliseconds(200);
  const auto counted_from = t0 + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(o.warmup_s));
  std::vector<std::thread> threads;
  std::vector<uint64_t> sent(o.sessions, 0);
  // Each session reopens its stream when it breaks (through a balancer: on another
  // replica): the first try at once, then waits of 50 ms doubling to 1 s, until the run's
  // time is up.
  client::ReconnectPolicy policy;
  policy.enabled = o.reconnect;
  policy.max_attempts = std::numeric_limits<int>::max();
  policy.initial_backoff_ms = 50;
  policy.max_backoff_ms = 1000;
  policy.first_at_once = true;
  policy.accept_timeout = std::chrono::seconds(5);
  for (int s = 0; s < o.sessions; ++s) {
    threads.emplace_back([&, s] {
      SessionRun* run = runs[s].get();
      client::TryOnSession::Events events;
      events.result = [run, counted_from, t0](v1::Result r) {
        const auto now = Clock::now();
        std::lock_guard<std::mutex> l(run->mu);
        ++run->stream.results;
        run->stream.dropped = r.frames_dropped();
        run->stream.last_answered = std::max<uint64_t>(run->stream.last_answered, r.sequence());
        if (r.sequence() < 1 || r.sequence() > run->due.size()) return;
        const auto due = run->due[r.sequence() - 1];
        const double latency = std::chrono::duration<double, std::milli>(now - due).count();
        run->arrivals.emplace_back(std::chrono::duration<double>(now - t0).count(), latency);
        if (due < counted_from) return;
        ++run->results;
        if (r.status().code() != v1::FRAME_OK) ++run->errors;
        run->latency_ms.push_back(latency);
        const auto& t = r.timings();
        for (auto [name, us] : {std::pair{"queue", t.queue_us()}, {"decode", t.decode_us()}, {"detect", t.detect_us()},
                                {"classify", t.classify_us()}, {"keypoints", t.keypoints_us()}, {"pose", t.pose_us()},
                                {"render", t.render_us()}, {"encode", t.encode_us()}, {"total", t.total_us()}}) {
          run->stages_ms[name].push_back(us / 1000.0);
        }
      };
      // Sessions start as the schedule says (constant: spread over one frame period, as
      // independent cameras would) and all stop at the end of the duration.
      const auto start = t0 + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(o.StartOf(s)));
      const auto end = t0 + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(o.duration_s));
      const int64_t frames = static_cast<int64_t>(std::floor((o.duration_s - o.StartOf(s)) * o.fps));
      std::this_thread::sleep_until(start);
      auto created = client::TryOnSession::Create(clients[o.shared_channel ? 0 : s].get(), config, policy, events);
      if (!created.ok()) {  // the policy above is valid
        std::lock_guard<std::mutex> l(run->mu);
        run->status = grpc::Status(grpc::StatusCode::INTERNAL, std::string(created.status().message()));
        return;
      }
      client::TryOnSession& session = **created;
      // A first stream that fails has ended: the first Send below refuses its frame, and it
      // is handled as any broken stream (retried, or its refusal kept as the status).
      if (session.Start().ok()) {
        std::lock_guard<std::mutex> l(run->mu);
        run->report.replicas.push_back(session.accepted().server_id());
      }
      uint64_t stream_sent = 0;
      for (int64_t i = 0; i < frames; ++i) {
        const auto due = start + period * i;
        std::this_thread::sleep_until(due);
        {
          std::lock_guard<std::mutex> l(run->mu);
          run->due[i] = due;
        }
        v1::Frame f;
        f.set_sequence(i + 1);
        f.set_capture_time_us(std::chrono::duration_cast<std::chrono::microseconds>(due - t0).count() + 1);
        f.set_jpeg(clip.jpegs[(i + s * 7) % clip.jpegs.size()]);
        if (session.Send(std::move(f))) {
          ++sent[s];
          ++stream_sent;
          continue;
        }
        // The stream ended under the session (its last result is in once it has ended).
        while (!session.WaitEnded(std::chrono::seconds(10))) {
        }
        const grpc::Status why = *session.Ended();
        if (!o.reconnect || !client::TryOnClient::ShouldReconnect(why)) break;
        {
          std::lock_guard<std::mutex> l(run->mu);
          run->report.break_codes.push_back(CodeName(why.error_code()));
          // Sent on it, neither answered nor counted dropped by the server: lost with it.
          const uint64_t accounted = run->stream.results + run->stream.dropped;
          run->report.frames_lost += stream_sent > accounted ? stream_sent - accounted : 0;
          // Sequences run on across streams: frame i + 1 was the one refused, i the last sent.
          const uint64_t first_on_stream = static_cast<uint64_t>(i) + 1 - stream_sent;
          const uint64_t answered_up_to = std::max(run->stream.last_answered, first_on_stream - 1);
          run->report.in_flight_at_break.push_back(static_cast<uint64_t>(i) - answered_up_to);
          run->stream = {};  // the next stream counts its own
        }
        const Clock::time_point broke = session.ended_at().value_or(Clock::now());
        if (!session.Reconnect(end)) break;
        stream_sent = 0;
        const auto back = Clock::now();
        // The frames due while reconnecting are not sent; the session goes on from the next.
        const int64_t next = static_cast<int64_t>(std::ceil((back - start) / period));
        {
          std::lock_guard<std::mutex> l(run->mu);
          run->report.replicas.push_back(session.accepted().server_id());
          ++run->report.reconnects;
          run->report.reconnect_ms.push_back(std::chrono::duration<double, std::milli>(back - broke).count());
          run->report.frames_not_sent += std::max<int64_t>(0, std::min(next, frames) - i - 1);
        }
        i = std::max(i, next - 1);  // the loop's ++i makes it `next`
      }
      session.CloseSend();
      // A stalled server cannot hold the run past its bound: cancel after the grace time.
      if (!session.WaitEnded(std::chrono::milliseconds(static_cast<int64_t>(o.grace_s * 1000)))) {
        session.Cancel();
        std::lock_guard<std::mutex> l(run->mu);
        run->cancelled = true;
      }
      while (!session.WaitEnded(std::chrono::seconds(10))) {
      }
      std::lock_guard<std::mutex> l(run->mu);
      run->status = *session.Ended();
      run->dropped = session.frames_dropped();
      run->skipped = session.frames_skipped();
    });
  }
  for (auto& t : threads) t.join();
  LoadReport rep;
  rep.options = o;
  rep.elapsed_s = std::chrono::duration<double>(Clock::now() - counted_from).count();
  std::vector<double> all, reconnect_ms;
  std::vector<std::pair<double, double>> arrivals;
  std::map<std::string, std::vector<double>> stages;
  for (int s = 0; s < o.sessions; ++s) {
    SessionRun& r = *runs[s];
    rep.frames_sent += sent[s];
    rep.results += r.results;
    rep.frames_dropped += r.dropped;
    rep.frame_errors += r.errors;
    rep.client_skipped += r.skipped;
    rep.streams_cancelled += r.cancelled;
    arrivals.insert(arrivals.end(), r.arrivals.begin(), r.arrivals.end());
    all.insert(all.end(), r.latency_ms.begin(), r.latency_ms.end());
    for (auto& [k, v] : r.stages_ms) stages[k].insert(stages[k].end(), v.begin(), v.end());
    if (!r.status.ok()) ++rep.errors_by_code[CodeName(r.status.error_code())];
    rep.reconnects += r.report.reconnects;
    rep.frames_lost += r.report.frames_lost;
    rep.frames_not_sent += r.report.frames_not_sent;
    reconnect_ms.insert(reconnect_ms.end(), r.report.reconnect_ms.begin(), r.report.reconnect_ms.end());
    rep.per_session.push_back(r.report);
  }
  std::sort(reconnect_ms.begin(), reconnect_ms.end());
  rep.reconnect_p50_ms = Percentile(reconnect_ms, 50);
  rep.reconnect_max_ms = reconnect_ms.empty() ? 0 : reconnect_ms.back();
  std::sort(all.begin(), all.end());
  rep.served_fps = rep.results / std::max(1e-9, o.duration_s - o.warmup_s);
  rep.p50_ms = Percentile(all, 50);
  rep.p90_ms = Percentile(all, 90);
  rep.p99_ms = Percentile(all, 99);
  rep.p999_ms = Percentile(all, 99.9);
  rep.max_ms = all.empty() ? 0 : all.back();
  for (auto& [k, v] : stages) {
    std::sort(v.begin(), v.end());
    rep.stage_median_ms[k] = Percentile(v, 50);
  }
  // Per second of the run: sessions open, results, their p50 and p99.
  const int seconds = static_cast<int>(std::ceil(o.duration_s)) + 1;
  std::vector<std::vector<double>> per_second(seconds);
  for (const auto& [t, ms] : arrivals) {
    if (t >= 0 && t < seconds) per_second[static_cast<int>(t)].push_back(ms);
  }
  for (int i = 0; i < seconds; ++i) {
    TimePoint p;
    p.t_s = i + 0.5;
    for (int s = 0; s < o.sessions; ++s) p.sessions += o.StartOf(s) <= p.t_s && p.t_s < o.duration_s;
    std::sort(per_second[i].begin(), per_second[i].end());
    p.served_fps = per_second[i].size();
    p.p50_ms = Percentile(per_second[i], 50);
    p.p99_ms = Percentile(per_second[i], 99);
    rep.timeline.push_back(p);
  }
  // Latency histogram (counted results): 5 ms bins up to 200 ms, then 50 ms bins.
  std::vector<double> bounds;
  for (double b = 5; b <= 200; b += 5) bounds.push_back(b);
  for (double b = 250; b <= std::max(250.0, rep.max_ms + 50); b += 50) bounds.push_back(b);
  for (double b : bounds) rep.histogram.emplace_back(b, 0);
  for (double ms : all) {
    const size_t i = std::min<size_t>(bounds.size() - 1, std::lower_bound(bounds.begin(), bounds.end(), ms) - bounds.begin());
    ++rep.histogram[i].second;
  }
  while (!rep.histogram.empty() && rep.histogram.back().second == 0) rep.histogram.pop_back();
  return rep;
}

}  // namespace vton::loadtest
