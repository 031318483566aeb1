#pragma once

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
std::vector<uint32_t> EncodeRle(const cv::Mat& mask);
}  // namespace vton::server
