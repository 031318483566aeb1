#pragma once

#include <array>
#include <string>
#include <vector>

#include "server/metrics.h"
#include "vton/v1/tryon.pb.h"

namespace vton::server {

// The two ways a session reaches the server: the gRPC Session stream and the
// WebSocket endpoint (web_endpoint.h). One Session behind both (session.h).
enum class Transport { kGrpc = 0, kWebSocket = 1 };
inline const char* TransportName(Transport t) { return t == Transport::kGrpc ? "grpc" : "websocket"; }

// The counters and histograms every session updates (registered once per server).
// Totals over all transports keep their plain names (vton_frames_received_total, ...);
// the same per transport carry a `transport` label ("grpc", "websocket").
struct ServerMetrics {
  explicit ServerMetrics(Metrics* m);
  Metrics* registry;
  Metrics::Counter *frames_received, *frames_dropped, *results_sent;
  Metrics::Counter* frames_rate_limited;  // of frames_dropped, those over the session's --max-fps
  // Sessions refused by a limit (vton_sessions_refused_total{limit}): "sessions",
  // "pending", "per_peer", "per_token".
  Metrics::Counter* SessionsRefused(const std::string& limit);
  Metrics::Gauge* sessions_active;
  Metrics::Counter* sessions_total;
  struct PerTransport {
    Metrics::Gauge* sessions;            // vton_transport_sessions{transport}
    Metrics::Counter* sessions_total;    // vton_transport_sessions_total{transport}
    Metrics::Counter* frames_received;   // vton_transport_frames_received_total{transport}
    Metrics::Counter* frames_dropped;    // vton_transport_frames_dropped_total{transport}
    Metrics::Counter* results_sent;      // vton_transport_results_sent_total{transport}
  };
  PerTransport& transport(Transport t) { return per_transport[static_cast<size_t>(t)]; }
  std::array<PerTransport, 2> per_transport;
  Metrics::Histogram *queue, *decode, *detect, *classify, *keypoints, *pose, *render, *encode, *total;
  // PnP: solves that took the track's prior pose, solves that ran RANSAC (or fitted all
  // points), and RANSAC's hypotheses (vton_pnp_solves_total{path}, vton_pnp_ransac_hypotheses_total).
  Metrics::Counter *pnp_from_prior, *pnp_searched, *pnp_hypotheses;
  Metrics::Counter* FrameStatus(v1::FrameStatusCode code);  // vton_frames_processed_total{status}
  std::vector<Metrics::Counter*> frame_status;              // by code
  // vton_streams_ended_total{code, transport}; code: a gRPC code name ("UNAVAILABLE").
  Metrics::Counter* StreamEnd(Transport t, const std::string& grpc_code);
};

}  // namespace vton::server
