#include "core/temporal/one_euro.h"

#include <cmath>

#include "absl/strings/str_cat.h"

namespace vton::core::temporal {

absl::Status OneEuroOptions::Validate() const {
  if (!(min_cutoff > 0) || !(d_cutoff > 0) || !(beta >= 0) || !std::isfinite(min_cutoff) ||
      !std::isfinite(beta) || !std::isfinite(d_cutoff)) {
    return absl::InvalidArgumentError(absl::StrCat("one_euro: min_cutoff = ", min_cutoff,
                                                   ", beta = ", beta, ", d_cutoff = ", d_cutoff,
                                                   " (need cutoffs > 0, beta >= 0)"));
  }
  return absl::OkStatus();
}

double OneEuroAlpha(double cutoff_hz, double dt_s) {
  const double tau = 1.0 / (2.0 * M_PI * cutoff_hz);
  return 1.0 / (1.0 + tau / dt_s);
}

double OneEuroFilter::Filter(double value, double time_s) {
  if (!initialized_) {
    initialized_ = true;
    x_ = value;
    dx_ = 0;
    t_ = time_s;
    return x_;
  }
  const double dt = time_s - t_;
  if (!(dt > 0)) return x_;
  t_ = time_s;
  const double dx = (value - x_) / dt;
  dx_ += OneEuroAlpha(options_.d_cutoff, dt) * (dx - dx_);
  const double cutoff = options_.min_cutoff + options_.beta * std::abs(dx_);
  x_ += OneEuroAlpha(cutoff, dt) * (value - x_);
  return x_;
}

Eigen::VectorXd OneEuroVectorFilter::Filter(const Eigen::VectorXd& value, double time_s) {
  // Components beyond the filter's size pass through unfiltered.
  Eigen::VectorXd out = value;
  for (int i = 0; i < value.size() && i < size(); ++i) out[i] = filters_[i].Filter(value[i], time_s);
  return out;
}

void OneEuroVectorFilter::Reset() {
  for (auto& f : filters_) f.Reset();
}

absl::Status PoseFilterOptions::Validate() const {
  if (absl::Status s = translation.Validate(); !s.ok()) return s;
  return rotation.Validate();
}

void PoseFilter::Reset() {
  initialized_ = false;
  translation_.Reset();
  velocity_ = {};
}

geometry::Rigid3d PoseFilter::Filter(const geometry::Rigid3d& cam_from_model, double time_s) {
  Eigen::Quaterniond q = cam_from_model.rotation.normalized();
  const Eigen::Vector3d t = translation_.Filter(cam_from_model.translation, time_s);
  if (!initialized_) {
    initialized_ = true;
    q_ = q;
    angular_speed_ = 0;
    t_ = time_s;
    last_ = geometry::Rigid3d(q_, t);
    velocity_ = {};
    return last_;
  }
  const double dt = time_s - t_;
  if (!(dt > 0)) return last_;
  t_ = time_s;
  if (q_.dot(q) < 0) q.coeffs() = -q.coeffs();  // same hemisphere: shortest path
  const double angle = geometry::AngleAxisFromQuaternion(q_.conjugate() * q).norm();
  angular_speed_ += OneEuroAlpha(options_.rotation.d_cutoff, dt) * (angle / dt - angular_speed_);
  const double cutoff = options_.rotation.min_cutoff + options_.rotation.beta * angular_speed_;
  const Eigen::Quaterniond q_before = q_;
  q_ = q_.slerp(OneEuroAlpha(cutoff, dt), q).normalized();
  // Velocity of the output (not of the raw input, which a lagging filter would
  // overstate): R_now = exp(w dt) R_before, so w dt = log(R_now R_before^-1).
  const Eigen::Vector3d w = geometry::AngleAxisFromQuaternion(q_ * q_before.conjugate()) / dt;
  const Eigen::Vector3d v = (t - last_.translation) / dt;
  velocity_.linear_mps += OneEuroAlpha(options_.translation.d_cutoff, dt) * (v - velocity_.linear_mps);
  velocity_.angular_radps += OneEuroAlpha(options_.rotation.d_cutoff, dt) * (w - velocity_.angular_radps);
  last_ = geometry::Rigid3d(q_, t);
  return last_;
}

}  // namespace vton::core::temporal
