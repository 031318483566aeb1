#pragma once

#include <cstdint>
#include <opencv2/core/mat.hpp>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "core/geometry/camera.h"
#include "core/pipeline/shoe_session.h"
#include "vton/v1/tryon.pb.h"

namespace vton::server {

// Turns the pipeline's shoes into the wire protocol's, with only what the session's
// OutputOptions asked for: the pose with its OpenGL matrices (paper eq. 6-8) and
// velocity, the 40 keypoints, and the leg mask in frame pixels (RLE or PNG; masks stay
// in crop space until here). The box, side, score and display status always go.
void EncodeShoe(const core::pipeline::PipelineShoe& shoe, const core::geometry::Intrinsics& intrinsics,
                const v1::OutputOptions& outputs, v1::Shoe* out);

// Row-major run lengths of a CV_8U mask (non-zero = 1), starting with a run of zeros
// (LegMask.rle); they sum to rows * cols. The client library decodes it
// (client/leg_mask.h).
// `content`: where the mask may be non-zero (all of it by default); the rest is taken
// as zero without being read, so a shoe's mask costs its footprint, not the frame.
std::vector<uint32_t> EncodeRle(const cv::Mat& mask, cv::Rect content = cv::Rect(0, 0, INT32_MAX, INT32_MAX));
// The same of a frame of `frame` pixels that is zero but for `part` (CV_8U), whose
// top-left pixel is frame pixel `at`; what of `part` falls outside the frame is ignored.
std::vector<uint32_t> EncodeRle(cv::Size frame, const cv::Mat& part, cv::Point at);
}  // namespace vton::server
