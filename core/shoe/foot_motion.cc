#include "core/shoe/foot_motion.h"

#include <algorithm>
#include <cmath>

namespace vton::core::shoe {
namespace {

double Smoothstep(double e0, double e1, double x) {
  const double t = std::clamp((x - e0) / (e1 - e0), 0.0, 1.0);
  return t * t * (3 - 2 * t);
}

}  // namespace

geometry::Rigid3d WorldFromFoot(const FootMotion& m, Side side, double t) {
  const double cycle = t / m.step_period_s + (side == Side::kLeft ? 0.0 : m.phase_offset);
  const double phase = cycle - std::floor(cycle);
  // Stance, heel-off (pitch about the toe), swing (lift, travel), heel strike (toe up).
  const double heel_off = Smoothstep(0.05, 0.30, phase) * (1.0 - Smoothstep(0.45, 0.60, phase));
  const double lift = m.lift_m * std::sin(M_PI * std::clamp((phase - 0.25) / 0.35, 0.0, 1.0));
  const double toe_up = 0.25 * std::sin(M_PI * std::clamp((phase - 0.55) / 0.2, 0.0, 1.0));
  const double pitch = m.heel_lift_rad * heel_off - toe_up;
  const double travel = m.stride_m * (std::floor(cycle) + Smoothstep(0.3, 0.65, phase));
  const double half_length = 0.14;
  const Eigen::Quaterniond q_pitch(Eigen::AngleAxisd(-pitch, Eigen::Vector3d::UnitZ()));
  const Eigen::Vector3d toe(half_length, 0, 0);
  const geometry::Rigid3d foot_from_model(q_pitch, toe - q_pitch * toe + Eigen::Vector3d(travel, lift, 0));
  double z = (side == Side::kLeft ? -0.5 : 0.5) * m.stance_width_m;
  if (m.crossed) z = -0.6 * z;
  const double yaw = m.yaw0_rad + m.turn_rate_rad_s * t;
  const Eigen::Quaterniond q_body(Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitY()));
  return geometry::Rigid3d(q_body, q_body * Eigen::Vector3d(0, 0, z)) * foot_from_model;
}

}  // namespace vton::core::shoe
