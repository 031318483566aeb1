// The frame path's JPEG handling on untrusted bytes, as every frame of every session
// meets it before the networks: CheckFrameJpeg (size limit, libjpeg's header reader
// ReadJpegHeader, the session's size, the end marker), then libjpeg-turbo's full decode or
// its region decode (server/jpeg_decode.h), which the tracker uses.
#include <fuzzer/FuzzedDataProvider.h>

#include <cstdint>
#include <cstdlib>

#include "server/jpeg_decode.h"
#include "server/session_config.h"

using namespace vton::server;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  FuzzedDataProvider in(data, size);
  const bool region = in.ConsumeBool();
  const uint16_t rx = in.ConsumeIntegral<uint16_t>(), ry = in.ConsumeIntegral<uint16_t>();
  const uint16_t rw = in.ConsumeIntegral<uint16_t>(), rh = in.ConsumeIntegral<uint16_t>();
  const std::string jpeg = in.ConsumeRemainingBytesAsString();
  FrameLimits limits;
  // The session's size is what the header says when it is within the server's limits (so
  // that the decoders run), else a usual one (so that the mismatch path runs).
  const auto info = ReadJpegHeader(jpeg);
  int w = 640, h = 480;
  if (info.ok() && info->width >= limits.min_frame_side && info->height >= limits.min_frame_side &&
      info->width <= limits.max_frame_side && info->height <= limits.max_frame_side &&
      int64_t{info->width} * info->height <= limits.max_frame_pixels) {
    w = info->width;
    h = info->height;
  }
  const FrameCheck check = CheckFrameJpeg(jpeg, w, h, limits);
  if (check.code != vton::v1::FRAME_OK) {
    if (check.message.find("frame.jpeg") == std::string::npos) std::abort();  // every error names the field
    return 0;
  }
  if (check.info.width != w || check.info.height != h || !check.info.complete) std::abort();
  if (!region) {
    auto image = DecodeJpegBgr(jpeg);
    if (image.ok() && (image->empty() || image->type() != CV_8UC3)) std::abort();
    return 0;
  }
  cv::Mat image(h, w, CV_8UC3);
  const cv::Rect want(rx % w, ry % h, 1 + rw % w, 1 + rh % h);
  auto got = DecodeJpegBgrRegion(jpeg, want, &image);
  // The decoded rows cover the region asked for, within the frame.
  if (got.ok() && ((*got & want) != (want & cv::Rect(0, 0, w, h)) || (*got & cv::Rect(0, 0, w, h)) != *got)) std::abort();
  return 0;
}
