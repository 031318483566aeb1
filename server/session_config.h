#pragma once

#include <algorithm>
#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "core/geometry/camera.h"
#include "core/pipeline/shoe_session.h"
#include "render/catalog.h"
#include "server/jpeg_decode.h"
#include "vton/v1/tryon.pb.h"

namespace vton::server {

// The longest strings a SessionConfig may carry (bytes); longer ones are INVALID_ARGUMENT
// naming the field and its length.
inline constexpr size_t kMaxClientNameBytes = 256;
inline constexpr size_t kMaxTokenBytes = 4096;
inline constexpr size_t kMaxNameBytes = 256;  // shoe_asset_id, shoe_variant

// What the server allows a session and a frame (ServerConfig fills it).
struct FrameLimits {
  int64_t max_frame_bytes = 2 << 20;          // JPEG bytes of one frame
  int64_t max_frame_pixels = 1920 * 1080;     // frame_width * frame_height
  int min_frame_side = 32, max_frame_side = 4096;
};

// The largest message a transport reads (gRPC's receive limit, the WebSocket's message
// limit): well above the frame limit, so that an oversized frame still gets its
// FRAME_TOO_LARGE result and the session goes on; at least 32 MiB.
inline int64_t MaxMessageBytes(const FrameLimits& limits) {
  return std::min<int64_t>(INT32_MAX, std::max<int64_t>(32 << 20, 4 * limits.max_frame_bytes));
}

// A SessionConfig checked and turned into what the session runs with.
struct SessionSetup {
  core::pipeline::SessionPolicy policy;
  core::geometry::Intrinsics intrinsics;
  v1::SessionConfig effective;  // the config with every default filled in (SessionAccepted)
  int render_width = 0, render_height = 0;
  int jpeg_quality = 85;
  std::string asset_id, variant;  // the resolved catalog shoe (variant never empty)
};

// Checks a client's SessionConfig against the server's limits and catalog, fills its
// defaults and maps it onto the session policy (smoothing, max_shoes). `base` is the
// server's default policy. Errors are INVALID_ARGUMENT naming the field and its value
// (`config.frame_width = 0: must be 32..4096`); an unknown asset or variant is
// NOT_FOUND; a rendered frame on a server without a renderer is FAILED_PRECONDITION.
absl::StatusOr<SessionSetup> ValidateSessionConfig(const v1::SessionConfig& config, const FrameLimits& limits,
                                                   const std::vector<render::CatalogEntry>& catalog,
                                                   bool render_available,
                                                   const core::pipeline::SessionPolicy& base);

// A frame's JPEG checked before any pixel is decoded, as every transport's frames are:
// the size limit (FRAME_TOO_LARGE), the header (ReadJpegHeader; FRAME_DECODE_ERROR), the session's frame
// size (FRAME_SIZE_MISMATCH), the end-of-image marker (FRAME_DECODE_ERROR, truncated).
// FRAME_OK with the header's info, or the code and a message naming frame.jpeg.
struct FrameCheck {
  v1::FrameStatusCode code = v1::FRAME_OK;
  std::string message;
  JpegInfo info;
};
FrameCheck CheckFrameJpeg(const std::string& jpeg, int width, int height, const FrameLimits& limits);

}  // namespace vton::server
