#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "core/geometry/box.h"
#include "core/geometry/camera.h"
#include "core/geometry/rigid3.h"

namespace vton::core::pipeline {

// "Drawing a wrong shoe is worse than drawing none" (DESIGN.md): the rules a pose must
// pass before a shoe is drawn with it. The per-session part of the pipeline applies them
// to every pose (FramePipeline, so vton-infer, vton-eval and the server alike); a shoe
// whose pose fails holds its track's last good pose for a few frames, or is shown
// without a pose (PoseDisplay::kHidden), and says why.
struct PlausibilityOptions {
  bool enabled = true;
  // Where a phone or kiosk camera sees feet, metres from the camera to the shoe's origin.
  double min_depth_m = 0.2, max_depth_m = 4.0;
  // The depth must fit the box: a 22-32 cm shoe seen from any side spans, along its
  // box's longer side, between min_extent_m (toe-on, a narrow shoe) and max_extent_m
  // (side-on, a long one), so depth * box_long_px / fx lies between the two. A box cut
  // by the frame border only bounds the depth from above.
  double min_extent_m = 0.06, max_extent_m = 0.40;
  // Reprojection RMS of the keypoints PnP kept, as a share of the box's longer side
  // (and at least min_reprojection_bound_px).
  double max_reprojection_fraction = 0.08;
  double min_reprojection_bound_px = 6.0;
  // The drawn shoe's projected bounding box (the model's keypoint extent, ~ the mesh)
  // no larger than this times the box on either axis (the box's shorter side taken as
  // at least half its longer one, so a thin box does not reject a fair pose).
  double max_render_to_box = 1.5;
  // ... and over its box: their IoU at least this (0 = off). A pose whose drawn shoe
  // stands up out of the box, lies across a toe-on foot or sits beside a false box
  // overlaps it poorly: on the synthetic test split 8 of 672 poses that passed the other
  // rules fall below 0.4, on the real photos 17 of 278, most of them wrong (the
  // KeyPointLoc card). The drawn box is clipped to the frame, as boxes are.
  double min_render_box_iou = 0.4;
  // Keypoints with at least keypoint_confidence.
  int min_confident_keypoints = 12;
  double keypoint_confidence = 0.3;
  // A track whose pose fails shows its last good pose for at most this many frames.
  int hold_frames = 5;
  absl::Status Validate() const;
};

// What a shoe of a result shows (the wire's ShoeResult.display).
enum class PoseDisplay { kShown, kHeld, kHidden };
// Why a pose was not shown (kNone when it was).
enum class PoseRejection {
  kNone,
  kNoPose,            // PnP found none
  kTooFewKeypoints,
  kReprojection,      // reprojection RMS above the bound
  kTooClose,          // nearer than min_depth_m (or a model corner behind the camera)
  kTooFar,
  kDepthMismatch,     // depth does not fit the box size and a 22-32 cm shoe
  kTooLarge,          // the drawn shoe would be much larger than its box
  kMisplaced,         // the drawn shoe would overlap its box too little
};
const char* PoseDisplayName(PoseDisplay d);      // "shown", "held", "hidden"
const char* PoseRejectionName(PoseRejection r);  // "none", "no_pose", "too_few_keypoints", ...

struct PlausibilityVerdict {
  PoseRejection rejection = PoseRejection::kNone;
  std::string detail;  // the measured value and the bound, for logs and clients
  bool ok() const { return rejection == PoseRejection::kNone; }
};

// The evidence one frame gives about a shoe's pose.
struct PoseEvidence {
  geometry::Box2f box_px;                 // the shoe's box in the frame
  std::vector<double> keypoint_confidences;
  double reprojection_rms_px = 0;
};

// Checks a pose against every rule. model_extent: the model's points (metres, model
// space) whose projection stands for the drawn shoe (the 40 keypoints of its side).
PlausibilityVerdict CheckPose(const geometry::Rigid3d& cam_from_model, const PoseEvidence& evidence,
                              const std::vector<Eigen::Vector3d>& model_extent, const geometry::Intrinsics& k,
                              const PlausibilityOptions& o);

// Only the geometric rules (depth, depth against the box, size against the box): what a
// held pose must still pass against the current frame's box.
PlausibilityVerdict CheckPoseGeometry(const geometry::Rigid3d& cam_from_model, const geometry::Box2f& box_px,
                                      const std::vector<Eigen::Vector3d>& model_extent,
                                      const geometry::Intrinsics& k, const PlausibilityOptions& o);

}  // namespace vton::core::pipeline
