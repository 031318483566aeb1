#pragma once

#include <Eigen/Core>
#include <map>
#include <memory>
#include <opencv2/core/mat.hpp>
#include <optional>
#include <vector>

#include "absl/status/statusor.h"
#include "core/geometry/box.h"
#include "core/geometry/camera.h"
#include "core/geometry/rigid3.h"
#include "core/inference/detector.h"
#include "core/inference/keypointloc.h"
#include "core/inference/side_classifier.h"
#include "core/pipeline/plausibility.h"
#include "core/pose/solve_pnp.h"
#include "core/shoe/canonical_keypoints.h"
#include "core/temporal/tracker.h"

namespace vton::core::pipeline {

// The single-process pipeline of DESIGN.md's data flow, shared by tools, tests and the
// server: ROI per shoe (from the previous frame's keypoints when the track is confident,
// else from the detector) -> side classifier -> KeyPointLoc -> weighted PnP -> the
// tracker's temporal filters (box smoothing eq. 1, left/right filter, 1€ on keypoints and
// pose). One pipeline per worker thread (the networks are not thread-safe); the
// per-session state lives in SessionState.
struct FramePipelineOptions {
  inference::OnnxModelOptions detector_model, classifier_model, keypointloc_model;
  inference::DetectorOptions detector;
  inference::SideClassifierOptions classifier;
  inference::KeyPointLocOptions keypointloc;
  pose::PnpOptions pnp;
  temporal::TrackerOptions tracker;
  int max_shoes = 2;
  // Tracking instead of detection: reuse the previous keypoints' box when their mean
  // confidence is at least this, and run the detector only every `detect_every` frames
  // (0 = never forced), when no track is left, or (below) when a shoe is missing.
  bool track_skips_detection = true;
  // Left/right from geometry too: KeyPointLoc labels each crop as a left and as a right
  // shoe (twice the crops), PnP fits each labelling with its side's model, and the one
  // that reprojects better adds evidence to the classifier (see CombineSide). false:
  // the classifier alone, one KeyPointLoc crop and one PnP per shoe.
  bool side_from_pose = false;
  double side_pose_sigma_px = 3.0;
  // The pair prior (DecideSides): two shoes within pair_max_distance_m of each other are
  // one person's feet, one left and one right, the right one on the wearer's right. Its
  // weight is the log-odds of uncrossed feet (log(0.88 / 0.12) for the synthetic data's
  // 12 % crossed); 0 = off.
  double pair_log_odds = 2.0;
  double pair_max_distance_m = 0.6;
  double track_min_confidence = 0.35;
  int detect_every = 15;
  // With fewer tracked shoes than max_shoes (one foot not found yet, or lost), the
  // detector runs at least every this many frames (0 = only by detect_every).
  int detect_every_when_missing = 3;
  // What a pose must pass to be drawn (plausibility.h); a failing pose is not given to
  // the pose filter either.
  PlausibilityOptions plausibility;
  absl::Status Validate() const;
};

// The side of a shoe from the classifier and from PnP of each side's labelling with that
// side's model. A mirrored model cannot fit a real shoe's keypoints by a rigid motion, so
// the reprojection RMS (px) of each side's fit is evidence: as log-odds of "right",
//   log(p_right / p_left) + clamp((rms_left^2 - rms_right^2) / (2 sigma^2), +-8),
// with a failed fit counting as rms = 4 sigma. Returns the side and its probability.
inference::SidePrediction CombineSide(const inference::SidePrediction& classifier, std::optional<double> rms_left,
                                      std::optional<double> rms_right, double sigma_px);

// PnP of one shoe's keypoints as labelled for each side (KeyPointLoc run as that side)
// with that side's model, and CombineSide of the two fits.
struct SideFits {
  absl::StatusOr<pose::PnpResult> left, right;
  inference::SidePrediction side;  // the combined decision
  const absl::StatusOr<pose::PnpResult>& For(shoe::Side s) const { return s == shoe::Side::kLeft ? left : right; }
};
SideFits FitBothSides(const std::vector<Eigen::Vector3d>& model_left, const std::vector<Eigen::Vector3d>& model_right,
                      const inference::ShoeKeypoints& as_left, const inference::ShoeKeypoints& as_right,
                      const inference::SidePrediction& classifier, const geometry::Intrinsics& intrinsics,
                      const pose::PnpOptions& pnp, double sigma_px);

// Left/right for the shoes of one frame: each shoe's own evidence (`own`: classifier, and
// PnP when side_from_pose) and the pair prior. Shoes are paired nearest first (at most
// max_distance_m apart across the line of sight); a pair takes the better of "a left, b right" and "a right, b
// left", scoring each shoe's own log-odds plus the pair's. The pair's, in the image:
// with f the sum of the two toe directions (PnP's model x, projected), the wearer's
// right seen from above is f turned a quarter clockwise, and b's offset from a along it,
// d, gives log-odds pair_log_odds * clamp(d / 5 cm, -1, 1) that b is the right foot.
// A crop rarely shows which foot a shoe is for; two feet side by side nearly always do,
// and the toe direction holds whichever side KeyPointLoc and PnP took (a shoe and its
// mirror image point the same way). The camera is above the floor. Unpaired shoes keep
// their own decision. Returns one decision per shoe, its probability that of the pair's.
std::vector<inference::SidePrediction> DecideSides(const std::vector<inference::SidePrediction>& own,
                                                   const std::vector<std::optional<geometry::Rigid3d>>& cam_from_model,
                                                   const geometry::Intrinsics& intrinsics, double pair_log_odds,
                                                   double max_distance_m);

// Where one shoe is looked for in a frame: a detection, or a box around the previous
// frame's keypoints (tracking).
struct Roi {
  geometry::Box2f box_px;
  float score = 0;                 // the detector's score, or the keypoints' mean confidence
  std::optional<shoe::Side> side;  // tracked: the track's side, once settled
};

// A track's last pose that passed the plausibility rules, for holding it briefly.
struct GoodPose {
  geometry::Rigid3d cam_from_model;
  shoe::Side side = shoe::Side::kLeft;  // the model it was fitted with
  int frames_held = 0;
};

struct SessionState {
  temporal::ShoeTracker tracker;
  std::vector<Roi> tracked;  // the next frame's ROIs, from this frame's keypoints
  int frames_since_detection = 0;
  std::map<uint32_t, GoodPose> last_good;  // by track id
  explicit SessionState(const temporal::TrackerOptions& o = {}) : tracker(o) {}
};

struct PipelineShoe {
  uint32_t track_id = 0;
  // The detector's score on frames it ran; on tracked frames the mean keypoint
  // confidence of the previous frame that placed the ROI (both in [0, 1]).
  float score = 0;
  temporal::SideEstimate side;
  // This frame's probability of the side it decided, before the temporal filter: the
  // classifier (+ pose when on), then the pair-of-feet prior (DecideSides).
  float side_confidence_raw = 0;
  geometry::Box2f box_px;
  std::vector<Eigen::Vector2d> keypoints_px;
  std::vector<double> keypoint_confidences;
  // The pose to draw the shoe with: this frame's (filtered) pose when it passed the
  // plausibility rules (display kShown), the track's last good one (kHeld), or none
  // (kHidden: do not draw this shoe). `rejection` says why a pose was not shown.
  std::optional<geometry::Rigid3d> cam_from_model;
  PoseDisplay display = PoseDisplay::kHidden;
  PoseRejection rejection = PoseRejection::kNoPose;
  std::string rejection_detail;
  double reprojection_error_px = 0;
  cv::Mat leg_mask;  // CV_8U frame-sized
};

struct StageTimes {
  int64_t detect_us = 0, classify_us = 0, keypoints_us = 0, pose_us = 0;
};

struct FrameResult {
  std::vector<PipelineShoe> shoes;
  bool detector_ran = false;
  StageTimes times;
};

class FramePipeline {
 public:
  static absl::StatusOr<std::unique_ptr<FramePipeline>> Create(const FramePipelineOptions& options,
                                                               shoe::CanonicalKeypoints keypoints);
  SessionState NewSession() const { return SessionState(options_.tracker); }
  // frame: CV_8UC3 BGR of the intrinsics' size; time in seconds (for the filters).
  absl::StatusOr<FrameResult> Process(const cv::Mat& frame_bgr, const geometry::Intrinsics& intrinsics,
                                      double time_s, SessionState* session);
  // The model points that stand for the drawn shoe of a side (its 40 keypoints).
  const std::vector<Eigen::Vector3d>& ModelPoints(shoe::Side side) const {
    return side == shoe::Side::kLeft ? model_left_ : model_right_;
  }

 private:
  FramePipeline() = default;
  // Sets s's pose and display from this frame's verdict on the track's observation:
  // shown, held (the last good pose), or hidden.
  void ShowPlausiblePose(const temporal::TrackedShoe& t, const PlausibilityVerdict& raw, const geometry::Intrinsics& k,
                         SessionState* session, PipelineShoe* s) const;
  FramePipelineOptions options_;
  shoe::CanonicalKeypoints keypoints_;
  std::vector<Eigen::Vector3d> model_left_, model_right_;  // keypoints per side, made once
  std::unique_ptr<inference::ShoeDetector> detector_;
  std::unique_ptr<inference::SideClassifier> classifier_;
  std::unique_ptr<inference::KeyPointLoc> keypointloc_;
};

}  // namespace vton::core::pipeline
