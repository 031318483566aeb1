#include "core/pipeline/plausibility.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace vton::core::pipeline {

absl::Status PlausibilityOptions::Validate() const {
  if (!(min_depth_m > 0 && max_depth_m > min_depth_m)) {
    return absl::InvalidArgumentError(
        absl::StrCat("plausibility: min_depth_m = ", min_depth_m, ", max_depth_m = ", max_depth_m, " (need 0 < min < max)"));
  }
  if (!(min_extent_m > 0 && max_extent_m > min_extent_m)) {
    return absl::InvalidArgumentError(absl::StrCat("plausibility: min_extent_m = ", min_extent_m,
                                                   ", max_extent_m = ", max_extent_m, " (need 0 < min < max)"));
  }
  if (!(max_reprojection_fraction > 0) || !(min_reprojection_bound_px >= 0)) {
    return absl::InvalidArgumentError(absl::StrCat("plausibility: max_reprojection_fraction = ", max_reprojection_fraction,
                                                   ", min_reprojection_bound_px = ", min_reprojection_bound_px));
  }
  if (!(min_render_box_iou >= 0 && min_render_box_iou < 1)) {
    return absl::InvalidArgumentError(
        absl::StrCat("plausibility: min_render_box_iou = ", min_render_box_iou, " (need 0 <= x < 1; 0 = off)"));
  }
  if (!(max_render_to_box >= 1)) {
    return absl::InvalidArgumentError(absl::StrCat("plausibility: max_render_to_box = ", max_render_to_box, " (need >= 1)"));
  }
  if (min_confident_keypoints < 0 || !(keypoint_confidence >= 0 && keypoint_confidence <= 1) || hold_frames < 0) {
    return absl::InvalidArgumentError(absl::StrCat("plausibility: min_confident_keypoints = ", min_confident_keypoints,
                                                   ", keypoint_confidence = ", keypoint_confidence,
                                                   ", hold_frames = ", hold_frames));
  }
  return absl::OkStatus();
}

const char* PoseDisplayName(PoseDisplay d) {
  switch (d) {
    case PoseDisplay::kShown: return "shown";
    case PoseDisplay::kHeld: return "held";
    case PoseDisplay::kHidden: return "hidden";
  }
  return "?";
}

const char* PoseRejectionName(PoseRejection r) {
  switch (r) {
    case PoseRejection::kNone: return "none";
    case PoseRejection::kNoPose: return "no_pose";
    case PoseRejection::kTooFewKeypoints: return "too_few_keypoints";
    case PoseRejection::kReprojection: return "reprojection";
    case PoseRejection::kTooClose: return "too_close";
    case PoseRejection::kTooFar: return "too_far";
    case PoseRejection::kDepthMismatch: return "depth_mismatch";
    case PoseRejection::kTooLarge: return "too_large";
    case PoseRejection::kMisplaced: return "misplaced";
  }
  return "?";
}

PlausibilityVerdict CheckPoseGeometry(const geometry::Rigid3d& cam_from_model, const geometry::Box2f& box,
                                      const std::vector<Eigen::Vector3d>& model_extent, const geometry::Intrinsics& k,
                                      const PlausibilityOptions& o) {
  const double z = cam_from_model.translation.z();
  if (!std::isfinite(z) || z < o.min_depth_m) {
    return {PoseRejection::kTooClose, absl::StrFormat("depth %.3f m < %.2f m", z, o.min_depth_m)};
  }
  if (z > o.max_depth_m) return {PoseRejection::kTooFar, absl::StrFormat("depth %.2f m > %.2f m", z, o.max_depth_m)};
  const double box_long = std::max<double>({box.width, box.height, 1.0});
  // The extent along the box's longer side that this depth implies, in metres.
  const double extent_m = z * box_long / k.fx;
  const bool cut = box.x <= 1 || box.y <= 1 || box.x + box.width >= k.width - 1 || box.y + box.height >= k.height - 1;
  if (extent_m > o.max_extent_m || (!cut && extent_m < o.min_extent_m)) {
    return {PoseRejection::kDepthMismatch,
            absl::StrFormat("depth %.2f m makes the %.0f px box %.3f m across (a shoe: %.2f-%.2f m)", z, box_long,
                            extent_m, o.min_extent_m, o.max_extent_m)};
  }
  double x0 = 1e18, y0 = 1e18, x1 = -1e18, y1 = -1e18;
  for (const Eigen::Vector3d& p : model_extent) {
    const Eigen::Vector3d c = cam_from_model * p;
    if (c.z() < 0.5 * o.min_depth_m) {
      return {PoseRejection::kTooClose, absl::StrFormat("a model point at depth %.3f m", c.z())};
    }
    const Eigen::Vector2d u = geometry::Project(k, c);
    x0 = std::min(x0, u.x()), y0 = std::min(y0, u.y()), x1 = std::max(x1, u.x()), y1 = std::max(y1, u.y());
  }
  const double bw = std::max<double>(box.width, 0.5 * box_long), bh = std::max<double>(box.height, 0.5 * box_long);
  const double ratio = std::max((x1 - x0) / bw, (y1 - y0) / bh);
  if (!model_extent.empty() && ratio > o.max_render_to_box) {
    return {PoseRejection::kTooLarge,
            absl::StrFormat("drawn %.0fx%.0f px for a %.0fx%.0f px box (%.2fx > %.2fx)", x1 - x0, y1 - y0, box.width,
                            box.height, ratio, o.max_render_to_box)};
  }
  if (!model_extent.empty() && o.min_render_box_iou > 0) {
    // The part of the drawn shoe inside the frame (boxes are clipped to it too).
    const float iou = geometry::IoU(geometry::ClippedBox(x0, y0, x1, y1, k.width, k.height), box);
    if (iou < o.min_render_box_iou) {
      return {PoseRejection::kMisplaced,
              absl::StrFormat("drawn at (%.0f, %.0f) %.0fx%.0f px, its box (%.0f, %.0f) %.0fx%.0f px: IoU %.2f < %.2f",
                              x0, y0, x1 - x0, y1 - y0, box.x, box.y, box.width, box.height, iou,
                              o.min_render_box_iou)};
    }
  }
  return {};
}

PlausibilityVerdict CheckPose(const geometry::Rigid3d& cam_from_model, const PoseEvidence& e,
                              const std::vector<Eigen::Vector3d>& model_extent, const geometry::Intrinsics& k,
                              const PlausibilityOptions& o) {
  const int confident = static_cast<int>(std::count_if(e.keypoint_confidences.begin(), e.keypoint_confidences.end(),
                                                       [&](double c) { return c >= o.keypoint_confidence; }));
  if (confident < o.min_confident_keypoints) {
    return {PoseRejection::kTooFewKeypoints,
            absl::StrFormat("%d keypoints at confidence >= %.2f (need %d)", confident, o.keypoint_confidence,
                            o.min_confident_keypoints)};
  }
  const double bound = std::max(o.min_reprojection_bound_px,
                                o.max_reprojection_fraction * std::max<double>(e.box_px.width, e.box_px.height));
  if (!(e.reprojection_rms_px <= bound)) {
    return {PoseRejection::kReprojection,
            absl::StrFormat("reprojection RMS %.1f px > %.1f px", e.reprojection_rms_px, bound)};
  }
  return CheckPoseGeometry(cam_from_model, e.box_px, model_extent, k, o);
}

}  // namespace vton::core::pipeline
