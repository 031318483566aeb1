// Leg-mask encoding and decoding: the server's RLE of a mask placed in the frame
// (EncodeRle(frame, part, at), what every result carries) must decode (the client
// library's DecodeRle) to exactly the frame that the part makes; and the client's
// decoder takes any LegMask a server (or an attacker in between) sends without harm.
#include <fuzzer/FuzzedDataProvider.h>

#include <cstdlib>
#include <opencv2/core.hpp>

#include "client/leg_mask.h"
#include "server/result_encoder.h"

using namespace vton;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  FuzzedDataProvider in(data, size);
  if (in.ConsumeBool()) {  // a LegMask from the wire
    v1::LegMask mask;
    const std::string bytes = in.ConsumeRemainingBytesAsString();
    if (!mask.ParseFromString(bytes)) return 0;
    // The client's frame sizes (the product in 64 bits unsigned: two uint32 sides overflow int64).
    if (uint64_t{mask.width()} * mask.height() > (1u << 22)) return 0;
    auto decoded = client::DecodeLegMask(mask);
    if (decoded.ok() && (decoded->cols != static_cast<int>(mask.width()) || decoded->rows != static_cast<int>(mask.height()))) {
      std::abort();
    }
    return 0;
  }
  const cv::Size frame(in.ConsumeIntegralInRange(1, 96), in.ConsumeIntegralInRange(1, 96));
  const cv::Size part(in.ConsumeIntegralInRange(1, 64), in.ConsumeIntegralInRange(1, 64));
  const cv::Point at(in.ConsumeIntegralInRange(-80, 120), in.ConsumeIntegralInRange(-80, 120));
  cv::Mat p(part, CV_8U);
  for (int r = 0; r < p.rows; ++r) {
    for (int c = 0; c < p.cols; ++c) p.at<uchar>(r, c) = in.ConsumeBool() ? 255 : 0;
  }
  const std::vector<uint32_t> rle = server::EncodeRle(frame, p, at);
  auto decoded = client::DecodeRle(rle, frame.width, frame.height);
  if (!decoded.ok()) std::abort();
  cv::Mat want = cv::Mat::zeros(frame, CV_8U);
  const cv::Rect inside = cv::Rect(at, part) & cv::Rect(cv::Point(), frame);
  if (!inside.empty()) p(inside - at).copyTo(want(inside));
  if (cv::countNonZero(want != *decoded) != 0) std::abort();
  // The frame-sized form gives the same runs.
  if (server::EncodeRle(want) != rle) std::abort();
  return 0;
}
