#pragma once

#include <Eigen/Core>
#include <array>
#include <map>
#include <memory>
#include <opencv2/core/mat.hpp>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "core/geometry/box.h"
#include "core/geometry/camera.h"
#include "core/geometry/rigid3.h"
#include "core/inference/detector.h"
#include "core/inference/keypointloc.h"
#include "core/inference/preprocess.h"
#include "core/inference/side_classifier.h"
#include "core/pipeline/plausibility.h"
#include "core/pose/solve_pnp.h"
#include "core/shoe/canonical_keypoints.h"
#include "core/temporal/tracker.h"

namespace vton::core::pipeline {

// The per-session half of the pipeline (DESIGN.md's data flow), with no network in it:
// the tracker and its filters, the intrinsics, the last good poses, and the session's
// own policy. A frame goes through at most two dependent network rounds, which the
// caller runs (batched across sessions by a server, one frame at a time by
// FramePipeline):
//
//   round 1  NeedsDetection() ? the detector on the frame : nothing (tracking)
//            Plan(frame, detections or null) -> the frame's ROIs and its crop rows
//   round 2  the side classifier on plan.classifier_rows and KeyPointLoc on
//            plan.keypoint_rows, together (neither needs the other's output)
//            Finish(plan, sides, keypoints, time) -> PnP, the side decision, the
//            tracker, the plausibility rules, the next frame's ROIs.
//
// KeyPointLoc must be told which side a crop is for before the classifier has spoken: a
// tracked ROI (and a detection on a track) gets one crop as the track's side, settled or
// its newest guess (with unsettled_two_crops, settled only); a new shoe gets two (as left
// and as right), and Finish keeps the one of the side it decides. A tracked crop keeps
// its labelling for the frame; the side decision goes to the side filter and labels the
// next frame's crop. A settled track's ROI goes to the classifier only every
// classify_settled_every frames. Not thread-safe: one frame of a session at a time.

// What a session decides for itself (the server fills it from SessionConfig).
struct SessionPolicy {
  int max_shoes = 2;
  temporal::TrackerOptions tracker;  // matching and the temporal filters (smoothing)
  // Tracking instead of detection: reuse the previous keypoints' box when their mean
  // confidence is at least track_min_confidence, and run the detector only every
  // `detect_every` frames (0 = never forced), when no track is left, or when fewer
  // shoes than max_shoes are tracked, at least every detect_every_when_missing frames.
  bool track_skips_detection = true;
  double track_min_confidence = 0.35;
  int detect_every = 15;
  int detect_every_when_missing = 3;
  // Two tracks whose next-frame boxes overlap by at least this IoU follow one shoe (the
  // detector's NMS never reports two such boxes): the less confident one is not carried
  // to the next frame, and the detector looks for the other shoe (1 = off).
  float track_duplicate_iou = 0.5f;
  // A track whose keypoint box has grown or shrunk by more than this factor (in side,
  // the square root of its area) since the keypoint box of the frame it was last
  // detected on is not carried on, and the detector runs on the next frame (0 = off;
  // only while tracking skips detection). The detection there keeps the track's side
  // and pose prior. Keypoints that collapse onto
  // part of a shoe give a smaller box, a closer crop and smaller keypoints again: a
  // shrinking spiral that only the detector ends. 1.5 x in side is the shoe's distance
  // halved or doubled, or a turn from side-on to toe-on: a detection settles either.
  double track_max_size_change = 1.5;
  // A tracked box that has left its shoe must be caught within a frame or two (issue 27:
  // on a walking clip the far shoe's box rode up onto the sock, and its keypoints stayed
  // confident there). A track is re-detected on the next frame, like a resized one, when
  // on a tracked frame
  //  - its pose failed the plausibility rules (redetect_on_rejection): the keypoints no
  //    longer fit a rigid shoe where the box is, or the shoe drawn there misses the box.
  //    Tracked drawn-on-shoe rate (vton-eval, 2026-12-20), off -> on: the demo clip 0.500
  //    -> 0.633 (detector every frame: 0.667), test clips 0.887 -> 0.896, unseen 0.775 ->
  //    0.812; the detector ran on 17 -> 16 %, 8 -> 8 %, 10 -> 13 % of frames;
  //  - at least track_max_leg_share of its confident keypoints lie on its own leg mask
  //    (1 = off). Off: a shoe's collar keypoints sit on the leg mask's edge anyway (0.1-0.3
  //    of them on freshly detected shoes), and a box on the sock was not seen as more;
  //    at 0.5 the same clips gave 0.639, 0.898 and 0.775, at 0.7 0.633, 0.869 and 0.754
  //    (measured with a lookup half a heatmap cell off, fixed since).
  bool redetect_on_rejection = true;
  double track_max_leg_share = 1.0;
  // The next frame's ROI of a track whose pose was shown: the box of its side's 40 model
  // keypoints projected at the drawn pose (a rigid shoe's extent, which a few stray
  // keypoints cannot stretch, shrink or drag up the leg), not the box of its confident
  // keypoints (still the ROI of a track shown held or hidden). Tracked drawn-on-shoe off ->
  // on (vton-eval --roi-from-pose, 2026-12-21, shipped models): test clips 0.896 -> 0.908,
  // 12 more test-like clips 0.909 -> 0.929, unseen 0.812 -> 0.842, 6 more unseen clips
  // 0.881 -> 0.892, the demo clip 0.633 -> 0.617; tracked OPA mean lower except on the demo
  // clip (9.45 -> 8.94, 8.89 -> 7.89, 13.5 -> 11.9, 7.89 -> 7.59, 41.1 -> 42.4 deg); drawn on
  // nothing 0 -> 0, 3 -> 7, 1 -> 6, 0 -> 7, 9 -> 4 (a shoe hidden behind the other foot drawn
  // small on its heel; two close feet, the back one drawn between them). Halfway between
  // the two boxes gave 0.898, 0.912, -, 0.886 and 0.661 (docs/perception.md).
  bool roi_from_pose = true;
  // A track whose side has settled asks the classifier only on every Nth frame (1 =
  // every frame); on the others the pair-of-feet prior alone adds side evidence. The
  // side filter (a window of raw sides) needs a vote now and then, not every frame.
  // 6, not 3 (2026-12-17): on the test / unseen clips and side clips s31-s33, tracked side
  // Acc 1.000 / 0.982 / 0.998 / 0.979 / 0.977 against 1.000 / 0.982 / 0.998 / 0.980 / 0.977,
  // recall 0.915 against 0.917 and OPA 10.52 against 10.56 degrees (means of the five);
  // on the demo clip at 8 x 15 fps 0.86 classifier rows per frame instead of 1.10, about
  // 0.2 ms of server CPU.
  int classify_settled_every = 6;
  // A track whose side is still unsettled gets two KeyPointLoc crops (as left and as
  // right) rather than one as its newest guess: twice the network cost on such frames.
  // Off: on 22 further synthetic clips (1320 frames, vton-synth seeds 31-33) the tracked
  // side Acc was 0.964 with one crop and with two, on the unseen split's 2 clips 0.911
  // against 0.965 (one clip's flips); the demo clip then takes 2.17 KeyPointLoc
  // crops per frame, not 2.78.
  bool unsettled_two_crops = false;
  // Left/right from geometry too: every crop is labelled as both sides, PnP fits each
  // labelling with its side's model, and the one that reprojects better adds evidence
  // to the classifier (CombineSide).
  bool side_from_pose = false;
  double side_pose_sigma_px = 3.0;
  // The pair prior (DecideSides): two shoes within pair_max_distance_m of each other are
  // one person's feet, one left and one right, the right one on the wearer's right. Its
  // weight is the log-odds of uncrossed feet (log(0.88 / 0.12) for the synthetic data's
  // 12 % crossed); 0 = off.
  double pair_log_odds = 2.0;
  double pair_max_distance_m = 0.6;
  pose::PnpOptions pnp;
  // PnP's inlier threshold and Huber scale grow with the shoe: at least this share of its
  // box's longer side (0 = pnp's pixels alone). KeyPointLoc's error is a share of its
  // crop, so a fixed pixel bound that suits a far shoe calls most keypoints of a close one
  // outliers: its tracked prior is refused and RANSAC runs all its hypotheses (on the
  // real-photo clip, bench/make_real_clip.py, every search ran to the cap: 1,122 of 2,230
  // solves searched, 111,841 hypotheses). The plausibility rules still judge the pose by
  // pnp's own threshold (pose::ConsensusRms), so only the search changes. 0 -> 0.06
  // (2026-12-21, AMD EPYC 2-core): the real clip at 8 x 15 fps, 5 alternated rounds, server
  // CPU per frame 6.87 / 7.41 / 6.94 / 7.28 / 8.24 -> 6.56 / 5.94 / 6.20 / 6.21 / 7.42 ms
  // (pose stage median 2.10 -> 0.34 ms, 497 searches); real photos drawn-on-shoe 0.408 ->
  // 0.439, drawn on nothing 8 -> 11; tracked clips 0.908 -> 0.917 (test), 0.929 -> 0.926,
  // 0.842 -> 0.817 (unseen, 240 shoe-frames), 0.892 -> 0.899, demo 0.617 -> 0.617 (its shoes
  // are under 100 px: the threshold stays 6 px), drawn on nothing 7 -> 2 and 7 -> 0 on the
  // 12 and 6 more clips.
  double pnp_threshold_box_fraction = 0.06;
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

// The canonical model's 40 keypoints for each side (the same for every session).
struct ShoeModelPoints {
  std::vector<Eigen::Vector3d> left, right;
  explicit ShoeModelPoints(const shoe::CanonicalKeypoints& keypoints);
  const std::vector<Eigen::Vector3d>& For(shoe::Side side) const { return side == shoe::Side::kLeft ? left : right; }
};

// Where one shoe is looked for in a frame: a detection, or a box around the previous
// frame's keypoints (tracking).
struct Roi {
  geometry::Box2f box_px;
  float score = 0;                 // the detector's score, or the keypoints' mean confidence
  // Tracked: the track's side, and whether its side filter has settled (an unsettled
  // side is the newest guess).
  std::optional<shoe::Side> side;
  bool side_settled = false;
  // Tracked: the previous frame's plausible pose; PnP of this ROI's keypoints starts
  // from it (PnpOptions::prior_*), whichever side's model it was fitted with (a shoe and
  // its mirror image sit and point alike, so either side's fit starts close; the inlier
  // test of the refined prior decides).
  std::optional<geometry::Rigid3d> prior_cam_from_model;
  int frames_unclassified = 0;  // frames since the classifier last saw this track
  // sqrt(width x height) of the keypoint box on the frame of the track's last detection
  // (0: not known), the reference of SessionPolicy::track_max_size_change.
  float reference_side_px = 0;
};

// A track's last pose that passed the plausibility rules, for holding it briefly.
struct GoodPose {
  geometry::Rigid3d cam_from_model;
  shoe::Side side = shoe::Side::kLeft;  // the model it was fitted with
  int frames_held = 0;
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
  std::vector<geometry::Keypoint2d> keypoints;  // frame pixels, 1€-filtered; confidences this frame's
  // The pose to draw the shoe with: this frame's (filtered) pose when it passed the
  // plausibility rules (display kShown), the track's last good one (kHeld), or none
  // (kHidden: do not draw this shoe). `rejection` says why a pose was not shown.
  std::optional<geometry::Rigid3d> cam_from_model;
  PoseDisplay display = PoseDisplay::kHidden;
  PoseRejection rejection = PoseRejection::kNoPose;
  std::string rejection_detail;
  // How fast the drawn pose moves (the pose filter's; zero for a held pose or none).
  temporal::PoseVelocity pose_velocity;
  double reprojection_error_px = 0;
  // In crop space; leg_mask.InFrame(size) or PasteInto() when frame pixels are needed.
  inference::LegMaskCrop leg_mask;
};

struct StageTimes {
  int64_t detect_us = 0, classify_us = 0, keypoints_us = 0, pose_us = 0;
};

// How the frame's poses were found (the server's vton_pnp_* metrics): PnP solves, those
// that took the track's prior pose (no RANSAC), and the RANSAC hypotheses of the others
// (side_from_pose's fits of each crop as both sides are not counted).
struct PnpStats {
  int solves = 0, from_prior = 0, ransac_iterations = 0;
};

struct FrameResult {
  std::vector<PipelineShoe> shoes;
  bool detector_ran = false;
  StageTimes times;
  PnpStats pnp;
};

// What round 2 of one frame needs, from Plan(); its crop rows share the frame's pixels.
struct FramePlan {
  bool detector_ran = false;
  std::vector<Roi> rois;
  std::vector<inference::CropRow> classifier_rows;  // at most one per ROI, in ROI order
  std::vector<inference::CropRow> keypoint_rows;    // one or two per ROI
  // classifier_rows' index of ROI i's crop, or -1 (a settled track between votes).
  std::vector<int> classifier_row;
  // keypoint_rows' index of ROI i's crop taken as a left [0] / right [1] shoe, or -1.
  std::vector<std::array<int, 2>> keypoint_row;
};

class ShoeSession {
 public:
  ShoeSession(const SessionPolicy& policy, std::shared_ptr<const ShoeModelPoints> models);
  // Before the first frame, and whenever the camera changes (validated).
  absl::Status SetIntrinsics(const geometry::Intrinsics& k);
  const geometry::Intrinsics& intrinsics() const { return intrinsics_; }
  const SessionPolicy& policy() const { return policy_; }

  // The frame a Plan() takes: CV_8UC3 BGR of the intrinsics' size (the error says what
  // it got); a caller checks before spending the detector on it.
  absl::Status CheckFrame(const cv::Mat& frame_bgr) const;
  // Round 1: does this frame need the detector?
  bool NeedsDetection() const;
  // The frame's ROIs (the detections, best first, when the detector ran; else the
  // tracked ones) and the crops round 2 takes. frame: CV_8UC3 BGR of the intrinsics'
  // size (checked).
  absl::StatusOr<FramePlan> Plan(const cv::Mat& frame_bgr, const std::vector<inference::Detection>* detections);
  // After round 2: sides[i] for plan.classifier_rows[i], keypoints[j] for
  // plan.keypoint_rows[j]; time in seconds (for the filters). Fills times.pose_us. Its
  // steps, in order: FitPoses (each ROI's side evidence, labelling and PnP), DecidePair
  // (the pair of feet), Observe (the plausibility rules), the tracker, then per observed
  // track Report (the result) and PlanNextRoi (the next frame's ROI), DropDuplicateTracks,
  // and the held poses of ended tracks forgotten.
  absl::StatusOr<FrameResult> Finish(const FramePlan& plan, const std::vector<inference::SidePrediction>& sides,
                                     std::vector<inference::ShoeKeypoints> keypoints, double time_s);

 private:
  struct RoiFit;  // one ROI's way through Finish (shoe_session.cc)
  // PnP of a ROI's keypoints taken as `side`, its search bounds grown with the box
  // (pnp_threshold_box_fraction); counted in stats.
  absl::StatusOr<pose::PnpResult> Fit(const Roi& roi, shoe::Side side, const inference::ShoeKeypoints& kp,
                                      PnpStats* stats) const;
  std::vector<RoiFit> FitPoses(const FramePlan& plan, const std::vector<inference::SidePrediction>& classified,
                               const std::vector<inference::ShoeKeypoints>& keypoints, PnpStats* stats) const;
  void DecidePair(const std::vector<inference::ShoeKeypoints>& keypoints, std::vector<RoiFit>* fits,
                  PnpStats* stats) const;
  std::vector<temporal::ShoeObservation> Observe(const std::vector<inference::ShoeKeypoints>& keypoints,
                                                 std::vector<RoiFit>* fits) const;
  PipelineShoe Report(const temporal::TrackedShoe& t, const RoiFit& fit);
  void PlanNextRoi(const FramePlan& plan, const temporal::TrackedShoe& t, const RoiFit& fit,
                   const inference::ShoeKeypoints& keypoints, const PipelineShoe& shown);
  void DropDuplicateTracks();
  // Sets s's pose and display from this frame's verdict on the track's observation:
  // shown, held (the last good pose), or hidden.
  // fitted: the side whose model the pose was fitted with (its crop's); the shoe is
  // reported and drawn as that side.
  void ShowPlausiblePose(const temporal::TrackedShoe& t, const PlausibilityVerdict& raw, shoe::Side fitted,
                         PipelineShoe* s);
  SessionPolicy policy_;
  std::shared_ptr<const ShoeModelPoints> models_;
  geometry::Intrinsics intrinsics_;
  bool has_intrinsics_ = false;
  temporal::ShoeTracker tracker_;
  std::vector<Roi> tracked_;  // the next frame's ROIs, from this frame's keypoints
  int frames_since_detection_ = 0;
  // Tracks dropped for track_max_size_change or for drifting (redetect_on_rejection,
  // track_max_leg_share): the next frame runs the detector, and its detections are
  // matched against these too (side, prior); then they are gone.
  std::vector<Roi> stale_;
  std::map<uint32_t, GoodPose> last_good_;  // by track id
};

}  // namespace vton::core::pipeline
