#pragma once

#include <Eigen/Core>
#include <optional>
#include <vector>

#include "absl/status/status.h"
#include "core/geometry/rigid3.h"

namespace vton::core::temporal {

// The 1€ filter (Casiez, Roussel, Vogel, CHI 2012): a low-pass filter whose cutoff
// rises with speed, cutoff = min_cutoff + beta * |filtered derivative|, so slow motion
// is smoothed hard (no jitter) and fast motion follows closely (little lag).
struct OneEuroOptions {
  double min_cutoff = 1.0;  // Hz
  double beta = 0.0;        // 1 / (signal unit): speed coefficient
  double d_cutoff = 1.0;    // Hz, for the derivative
  absl::Status Validate() const;
};

// Smoothing factor of an exponential filter with the given cutoff at time step dt.
double OneEuroAlpha(double cutoff_hz, double dt_s);

// One scalar signal. Timestamps in seconds; a non-increasing timestamp returns the last
// output unchanged.
class OneEuroFilter {
 public:
  explicit OneEuroFilter(const OneEuroOptions& options = {}) : options_(options) {}
  double Filter(double value, double time_s);
  void Reset() { initialized_ = false; }

 private:
  OneEuroOptions options_;
  bool initialized_ = false;
  double x_ = 0, dx_ = 0, t_ = 0;
};

// A fixed-size vector, each component filtered on its own (keypoint pixels: 2 per point).
class OneEuroVectorFilter {
 public:
  OneEuroVectorFilter(int size, const OneEuroOptions& options)
      : filters_(size, OneEuroFilter(options)) {}
  Eigen::VectorXd Filter(const Eigen::VectorXd& value, double time_s);
  void Reset();
  int size() const { return static_cast<int>(filters_.size()); }

 private:
  std::vector<OneEuroFilter> filters_;
};

struct PoseFilterOptions {
  OneEuroOptions translation{1.5, 4.0, 1.0};  // beta in 1/(m/s)
  OneEuroOptions rotation{1.5, 3.0, 1.0};     // beta in 1/(rad/s)
  absl::Status Validate() const;
};

// How fast a filtered pose moves, in the camera frame: metres per second and an angular
// velocity vector (axis times rad/s), such that over a short dt the pose becomes
// R' = exp(angular dt) R, t' = t + linear dt. A client extrapolates a shoe to display
// time with it.
struct PoseVelocity {
  Eigen::Vector3d linear_mps = Eigen::Vector3d::Zero();
  Eigen::Vector3d angular_radps = Eigen::Vector3d::Zero();
};

// 1€ filter on a rigid pose: translation per component; rotation on the quaternion
// manifold -- the speed is the angular velocity |log(q_prev^-1 q)| / dt, and the
// estimate moves toward the new rotation by slerp with the 1€ alpha.
class PoseFilter {
 public:
  explicit PoseFilter(const PoseFilterOptions& options = {})
      : options_(options), translation_(3, options.translation) {}
  geometry::Rigid3d Filter(const geometry::Rigid3d& cam_from_model, double time_s);
  void Reset();
  // The filtered pose's velocity: the difference of consecutive outputs over their time
  // step, low-passed at the derivative cutoffs (zero after the first pose).
  const PoseVelocity& velocity() const { return velocity_; }

 private:
  PoseFilterOptions options_;
  OneEuroVectorFilter translation_;
  bool initialized_ = false;
  Eigen::Quaterniond q_ = Eigen::Quaterniond::Identity();
  double angular_speed_ = 0;  // filtered, rad/s
  double t_ = 0;
  geometry::Rigid3d last_;
  PoseVelocity velocity_;
};

}  // namespace vton::core::temporal
