#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "client/tryon_client.h"

namespace vton::loadtest {

// One load level: `sessions` concurrent streams, each sending the clip's frames (looped)
// at `fps` for `duration_s`. Latency is measured per message from the moment its frame
// was due to be sent to the moment its result arrived (DESIGN.md), so a stalled server
// cannot hide its delay behind a sender that waits for it (coordinated omission).
enum class Schedule {
  kConstant,  // every session from the start
  kStep,      // step_size more sessions every step_every_s
  kRamp,      // sessions start evenly over ramp_s, from 1 to `sessions`
};
const char* ScheduleName(Schedule s);

struct LoadOptions {
  std::string target = "127.0.0.1:50051";
  std::string bearer_token;
  bool tls = false;
  std::string tls_root_certs_pem;  // trusted roots (PEM text); empty = the system's
  std::string tls_server_name;     // the name the certificate must carry, if not the target's
  // A stream that breaks (a replica killed or draining, the balancer's failover) is
  // reopened, as the client library's users do, and the session goes on with the frames
  // due from then; frames due while it reconnects are not sent (counted).
  bool reconnect = true;
  int sessions = 1;           // concurrency
  double fps = 30;            // per session
  double duration_s = 10;
  double warmup_s = 1;        // results of the first warmup_s are not counted
  bool shared_channel = true; // one HTTP/2 connection for all sessions, or one each
  bool rendered_frame = false;  // kiosk sessions (the server renders) instead of poses + masks
  double hfov_deg = 60;
  Schedule schedule = Schedule::kConstant;
  int step_size = 1;
  double step_every_s = 5;
  double ramp_s = 0;          // 0 = half the duration
  double grace_s = 10;        // after the duration, how long the server may take to answer; then cancel
  absl::Status Validate() const;
  // When session s (0-based) starts, seconds after the run's start.
  double StartOf(int s) const;
};

// One second of the run: sessions open, results that arrived in it, their latency.
struct TimePoint {
  double t_s = 0;
  int sessions = 0;
  double served_fps = 0;
  double p50_ms = 0, p99_ms = 0;
};

// One session's streams: which replica served each, and what its breaks cost.
struct SessionReport {
  std::vector<std::string> replicas;  // SessionAccepted.server_id of each stream, in order
  int reconnects = 0;
  std::vector<double> reconnect_ms;   // per break: from the stream's end to the next SessionAccepted
  uint64_t frames_lost = 0;           // sent on a stream that broke, neither answered nor counted dropped
  // Per break: the frames in flight when the stream broke, sent after its last answered
  // one (the server answers in order, so only these can be lost: frames_lost <= their sum).
  std::vector<uint64_t> in_flight_at_break;
  uint64_t frames_not_sent = 0;       // due while the session was reconnecting
  std::vector<std::string> break_codes;  // the gRPC code each broken stream ended with
};

// What one level measured.
struct LoadReport {
  LoadOptions options;
  double elapsed_s = 0;
  uint64_t frames_sent = 0, results = 0, frames_dropped = 0, frame_errors = 0;
  double served_fps = 0;                         // results per second, all sessions
  double p50_ms = 0, p90_ms = 0, p99_ms = 0, p999_ms = 0, max_ms = 0;
  std::map<std::string, uint64_t> errors_by_code;  // stream ends other than OK, by gRPC code
  std::map<std::string, double> stage_median_ms;   // the server's per-stage timings (Result.timings)
  uint64_t client_skipped = 0;                     // frames the client library skipped (link busy)
  int streams_cancelled = 0;                       // streams still open grace_s after the end
  std::vector<TimePoint> timeline;                 // per second, warm-up included
  std::vector<SessionReport> per_session;
  int reconnects = 0;                              // over all sessions
  uint64_t frames_lost = 0, frames_not_sent = 0;   // over all sessions (SessionReport)
  double reconnect_p50_ms = 0, reconnect_max_ms = 0;
  std::vector<std::pair<double, uint64_t>> histogram;  // latency bins: upper bound (ms), count
  double drop_rate() const { return frames_sent ? double(frames_dropped) / frames_sent : 0; }
};

// Frames of the clip, JPEG-encoded once (all the same size).
struct Clip {
  int width = 0, height = 0;
  std::vector<std::string> jpegs;
};
absl::StatusOr<Clip> LoadClip(const std::string& folder, int jpeg_quality);

absl::StatusOr<LoadReport> RunLoad(const LoadOptions& options, const Clip& clip);

}  // namespace vton::loadtest
