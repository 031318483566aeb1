#include "server/server_metrics.h"

namespace vton::server {

ServerMetrics::ServerMetrics(Metrics* m) : registry(m) {
  frames_received = m->GetCounter("vton_frames_received_total", "Frames received from clients");
  frames_dropped = m->GetCounter("vton_frames_dropped_total",
                                 "Frames skipped by flow control (a newer frame replaced them in the queue)");
  frames_rate_limited = m->GetCounter("vton_frames_rate_limited_total",
                                      "Frames dropped on arrival because their session sent faster than --max-fps");
  results_sent = m->GetCounter("vton_results_sent_total", "Results written to clients");
  sessions_active = m->GetGauge("vton_sessions", "Sessions open now");
  sessions_total = m->GetCounter("vton_sessions_total", "Sessions accepted since start");
  for (Transport t : {Transport::kGrpc, Transport::kWebSocket}) {
    const Metrics::Labels l = {{"transport", TransportName(t)}};
    per_transport[static_cast<size_t>(t)] = {
        m->GetGauge("vton_transport_sessions", "Sessions open now, by transport", l),
        m->GetCounter("vton_transport_sessions_total", "Sessions accepted since start, by transport", l),
        m->GetCounter("vton_transport_frames_received_total", "Frames received from clients, by transport", l),
        m->GetCounter("vton_transport_frames_dropped_total", "Frames skipped by flow control, by transport", l),
        m->GetCounter("vton_transport_results_sent_total", "Results written to clients, by transport", l)};
  }
  auto stage = [m](const char* name) {
    return m->GetHistogram("vton_stage_seconds", "Server wall time per frame and stage", Metrics::LatencyBuckets(),
                           {{"stage", name}});
  };
  queue = stage("queue");
  decode = stage("decode");
  detect = stage("detect");
  classify = stage("classify");
  keypoints = stage("keypoints");
  pose = stage("pose");
  render = stage("render");
  encode = stage("encode");
  total = stage("total");
  pnp_from_prior = m->GetCounter("vton_pnp_solves_total", "PnP solves, by path: the track's prior pose refined, or a "
                                 "search (RANSAC)", {{"path", "prior"}});
  pnp_searched = m->GetCounter("vton_pnp_solves_total", "PnP solves, by path: the track's prior pose refined, or a "
                               "search (RANSAC)", {{"path", "search"}});
  pnp_hypotheses = m->GetCounter("vton_pnp_ransac_hypotheses_total", "RANSAC hypotheses PnP solved (EPnP on a sample)");
  for (int c = v1::FrameStatusCode_MIN; c <= v1::FrameStatusCode_MAX; ++c) {
    frame_status.push_back(m->GetCounter("vton_frames_processed_total", "Frames answered, by FrameStatusCode",
                                         {{"status", v1::FrameStatusCode_Name(static_cast<v1::FrameStatusCode>(c))}}));
  }
}

Metrics::Counter* ServerMetrics::FrameStatus(v1::FrameStatusCode code) {
  // Registered once per code (the per-frame path takes no registry lock).
  return frame_status.at(static_cast<size_t>(code));
}

Metrics::Counter* ServerMetrics::StreamEnd(Transport t, const std::string& grpc_code) {
  return registry->GetCounter("vton_streams_ended_total", "Session streams ended, by gRPC status code and transport",
                              {{"code", grpc_code}, {"transport", TransportName(t)}});
}

Metrics::Counter* ServerMetrics::SessionsRefused(const std::string& limit) {
  return registry->GetCounter("vton_sessions_refused_total", "Sessions refused by a limit, by limit", {{"limit", limit}});
}

}  // namespace vton::server
