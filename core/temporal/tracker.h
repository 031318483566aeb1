#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <memory>
#include <optional>
#include <vector>

#include "absl/status/status.h"
#include "core/geometry/box.h"
#include "core/geometry/keypoint.h"
#include "core/geometry/rigid3.h"
#include "core/shoe/shoe_model.h"
#include "core/temporal/box_smoother.h"
#include "core/temporal/one_euro.h"
#include "core/temporal/side_filter.h"

namespace vton::core::temporal {

// One shoe seen in one frame (detector / KeyPointLoc / PnP output), frame pixels.
struct ShoeObservation {
  geometry::Box2f box_px;
  float score = 1;
  std::optional<shoe::Side> side_raw;                   // this frame's side decision
  float side_confidence = 1;                            // its probability
  std::vector<geometry::Keypoint2d> keypoints;          // empty or 40, frame pixels
  std::optional<geometry::Rigid3d> cam_from_model;      // PnP output
};

// A tracked shoe after this frame's update, smoothed.
struct TrackedShoe {
  uint32_t track_id = 0;
  bool observed = false;  // matched an observation this frame (else coasting)
  int observation = -1;   // index into this frame's observations when observed
  int age = 0;            // frames this track has existed, including the current one
  int missed = 0;         // consecutive frames without an observation
  float score = 0;
  geometry::Box2f box_px;                       // paper eq. 1
  SideEstimate side;                            // invariant-subarray filter
  std::vector<geometry::Keypoint2d> keypoints;  // positions 1€-filtered, confidences this frame's
  std::optional<geometry::Rigid3d> cam_from_model;  // 1€-filtered on SE(3)
  PoseVelocity pose_velocity;                       // of the filtered pose (PoseFilter)
};

struct TrackerOptions {
  float match_iou = 0.3f;  // an observation continues a track when IoU >= this
  int max_missed = 5;      // frames a track coasts unseen before it is retired
  int max_tracks = 4;
  bool smoothing = true;   // false: pass raw values through (for evaluation)
  BoxSmootherOptions box;
  SideFilterOptions side;
  OneEuroOptions keypoints{1.5, 0.02, 1.0};  // beta in 1/(px/s)
  PoseFilterOptions pose;
  absl::Status Validate() const;
};

// Multi-shoe tracker of one session: matches this frame's observations to live tracks
// by IoU (greedy, best pair first), keeps each track's temporal filters, creates tracks
// for unmatched observations and retires tracks unseen for more than max_missed frames.
// Not thread-safe: one session, one thread at a time.
class ShoeTracker {
 public:
  explicit ShoeTracker(const TrackerOptions& options = {});
  ~ShoeTracker();
  ShoeTracker(ShoeTracker&&) noexcept;
  ShoeTracker& operator=(ShoeTracker&&) noexcept;

  // Returns every live track after the update (observed ones first, by track id).
  std::vector<TrackedShoe> Update(const std::vector<ShoeObservation>& observations, double time_s);
  int num_tracks() const;
  void Reset();

 private:
  struct Track;
  TrackerOptions options_;
  std::vector<std::unique_ptr<Track>> tracks_;
  uint32_t next_id_ = 1;
};

}  // namespace vton::core::temporal
