#include "core/geometry/viewpoints.h"

#include <cmath>
#include <random>

namespace vton::core::geometry {

std::vector<Rigid3d> SphereViewpoints(const SphereViewpointOptions& o) {
  std::mt19937 rng(o.seed);
  std::uniform_real_distribution<double> dist(o.min_distance_m, o.max_distance_m);
  std::uniform_real_distribution<double> roll(-M_PI, M_PI), shift(-o.max_offset_m, o.max_offset_m);
  std::vector<Eigen::Vector3d> dirs;
  const double golden = M_PI * (3.0 - std::sqrt(5.0));
  for (int i = 0; i < o.count; ++i) {
    const double y = 1.0 - 2.0 * (i + 0.5) / o.count;
    const double r = std::sqrt(std::max(0.0, 1.0 - y * y));
    dirs.emplace_back(r * std::cos(golden * i), y, r * std::sin(golden * i));
  }
  for (int axis = 0; axis < 3; ++axis) {
    for (double sign : {1.0, -1.0}) dirs.push_back(sign * Eigen::Vector3d::Unit(axis));
  }
  std::vector<Rigid3d> out;
  for (const auto& d : dirs) {
    const Eigen::Vector3d up =
        std::abs(d.y()) > 0.99 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY();
    const Rigid3d cam_from_object = LookAt(d * dist(rng), Eigen::Vector3d::Zero(), up);
    const Rigid3d rolled(Eigen::Quaterniond(Eigen::AngleAxisd(roll(rng), Eigen::Vector3d::UnitZ())),
                         Eigen::Vector3d(shift(rng), shift(rng), 0));
    out.push_back(rolled * cam_from_object);
  }
  return out;
}

}  // namespace vton::core::geometry
