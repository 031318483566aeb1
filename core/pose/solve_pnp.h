#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <random>
#include <vector>

#include "absl/status/statusor.h"
#include "core/geometry/camera.h"
#include "core/geometry/keypoint.h"
#include "core/geometry/rigid3.h"

namespace vton::core::pose {

// How the first pose is found (on all points, or on each RANSAC sample and then on the
// inliers).
enum class PnpInit : uint8_t {
  kSqpnp = 0,  // SQPnP (Terzakis & Lourakis 2020), globally optimal; OpenCV's
  kEpnp = 1,   // EPnP (Lepetit et al. 2009); ours in Eigen, after OpenCV's (RANSAC's hypotheses)
  kDlt = 2,    // the paper's Direct Linear Transform on normalized image points
};
const char* PnpInitName(PnpInit init);

struct PnpOptions {
  PnpInit init = PnpInit::kSqpnp;
  // Levenberg-Marquardt on the confidence-weighted (and Huber-robust) reprojection
  // error after the initial solve. The paper's method is {kDlt, refine=false, ransac=false}.
  bool refine = true;
  bool ransac = true;
  double ransac_threshold_px = 6.0;   // inlier if reprojection error below this
  // RANSAC is most of PnP's cost in the server (2026-12-16, the demo clip at 8 x 15 fps: 209
  // of 1000 solves ran it, 73 % of those to this cap, about 0.8 ms per frame). Cheaper
  // settings were measured and lost accuracy: 50 iterations, samples of 5 points (EPnP;
  // Validate's minimum lowered to 4 for the run), and OpenCV's AP3P on 3-point samples
  // (3x faster per solve, with or without an LM step on each new best) raised the unseen
  // split's tracked OPA mean from 12.6 to 15.8, 15.7 and 16.8 degrees; AP3P also showed
  // 24-27 more of the 342 real photos' poses.
  int ransac_max_iterations = 100;
  double ransac_confidence = 0.999;   // adaptive stop: P(one all-inlier sample)
  int ransac_sample_size = 6;         // >= 6 (DLT needs 6)
  uint32_t ransac_seed = 1;           // fixed seed: results are reproducible
  int lm_max_iterations = 20;
  double huber_px = 3.0;              // 0 = plain least squares
  double min_confidence = 0.05;       // keypoints below are not used
  // Tracking: a prior pose (the track's previous one), refined onto this frame's
  // keypoints (LM, Huber), that then explains at least this share of the usable
  // keypoints' confidence within ransac_threshold_px replaces RANSAC's hypotheses (a
  // tracked shoe then costs two LM runs, not up to 100 EPnP solves). 1 = never.
  // 0.25, not 0.35 (2026-12-17): tracked OPA on the test / unseen splits and side clips
  // s31-s33 7.80 / 12.72 / 13.49 / 10.94 / 7.87 degrees against 7.77 / 12.60 / 13.58 / 10.89 /
  // 7.88 (0.5: 7.85 / 12.62 / 13.62 / 10.96 / 7.85; 0.15 was worse: 7.61 / 13.00 / 13.79 /
  // 10.99 / 8.24), and 0.3 ms less server CPU per frame (fewer RANSAC runs).
  double prior_min_inlier_share = 0.25;
  absl::Status Validate() const;
};

struct PnpResult {
  geometry::Rigid3d cam_from_model;
  std::vector<uint8_t> inliers;       // per input keypoint: 1 if used in the final fit
  int num_inliers = 0;
  double rms_reprojection_px = 0;     // confidence-weighted RMS over the inliers
  int ransac_iterations = 0;
  // RANSAC found no hypothesis explaining 6 keypoints and fitted all usable ones: the
  // pose is unreliable (check rms_reprojection_px).
  bool ransac_fell_back = false;
  bool from_prior = false;            // the prior pose was good enough to skip RANSAC
  int lm_iterations = 0;
};

// Recovers cam_from_model from 2D keypoints (frame pixels, OpenCV convention) of known
// 3D model points (metres) with per-keypoint confidences in [0, 1] (empty = all 1).
// Distortion-free pinhole. Needs >= 6 keypoints at or above min_confidence. Errors name
// the bad input (sizes, non-finite values, too few points, degenerate configurations).
absl::StatusOr<PnpResult> SolvePnp(const std::vector<Eigen::Vector3d>& points_model,
                                   const std::vector<Eigen::Vector2d>& keypoints_px,
                                   const std::vector<double>& confidences,
                                   const geometry::Intrinsics& intrinsics,
                                   const PnpOptions& options = {},
                                   const geometry::Rigid3d* prior = nullptr);

// The same for keypoints that carry their confidences (KeyPointLoc's, the tracker's).
inline absl::StatusOr<PnpResult> SolvePnp(const std::vector<Eigen::Vector3d>& points_model,
                                          const std::vector<geometry::Keypoint2d>& keypoints,
                                          const geometry::Intrinsics& intrinsics, const PnpOptions& options = {},
                                          const geometry::Rigid3d* prior = nullptr) {
  return SolvePnp(points_model, geometry::Positions(keypoints), geometry::Confidences(keypoints), intrinsics,
                  options, prior);
}

// The reprojection RMS (px) a pose leaves on the keypoints it explains, as SolvePnp
// reports it with these options: the confidence-weighted RMS of the usable keypoints
// (confidence >= options.min_confidence) within options.ransac_threshold_px of their
// projection when at least 6 are, else of all usable ones (no consensus). For judging a
// pose that was searched with other options (a wider threshold) by this one's measure.
double ConsensusRms(const std::vector<Eigen::Vector3d>& points_model, const std::vector<Eigen::Vector2d>& keypoints_px,
                    const std::vector<double>& confidences, const geometry::Intrinsics& intrinsics,
                    const geometry::Rigid3d& cam_from_model, const PnpOptions& options = {});
inline double ConsensusRms(const std::vector<Eigen::Vector3d>& points_model,
                           const std::vector<geometry::Keypoint2d>& keypoints, const geometry::Intrinsics& intrinsics,
                           const geometry::Rigid3d& cam_from_model, const PnpOptions& options = {}) {
  return ConsensusRms(points_model, geometry::Positions(keypoints), geometry::Confidences(keypoints), intrinsics,
                      cam_from_model, options);
}

// The calibrated DLT alone (paper §3.5): linear solve of [R | t] from >= 6 weighted
// correspondences (weights in [0, 1], empty = all 1), then the closest rotation.
// Exposed for tests and benchmarks.
absl::StatusOr<geometry::Rigid3d> SolveDlt(const std::vector<Eigen::Vector3d>& points_model,
                                           const std::vector<Eigen::Vector2d>& keypoints_px,
                                           const std::vector<double>& weights,
                                           const geometry::Intrinsics& intrinsics);

namespace internal {
// RANSAC's sampler: one draw of std::discrete_distribution<int>(w.begin(), w.end())(rng),
// the same index for the same generator state, without allocating (`cumulative` is
// scratch). Exposed for its test.
int WeightedDraw(const std::vector<double>& w, std::mt19937& rng, std::vector<double>& cumulative);
}  // namespace internal

}  // namespace vton::core::pose
