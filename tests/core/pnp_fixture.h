#pragma once

// Synthetic truth for the pose tests: the shipped 40 keypoints seen from viewpoints over
// the whole sphere (heel-on, toe-on, top and sole included), at phone-like distances.

#include <Eigen/Core>
#include <vector>

#include "core/geometry/camera.h"
#include "core/geometry/rigid3.h"
#include "core/geometry/viewpoints.h"

namespace vton::core::testing {

inline geometry::Intrinsics PhoneCamera() { return {520.0, 520.0, 319.5, 239.5, 640, 480}; }

struct View {
  geometry::Rigid3d cam_from_model;
  std::vector<Eigen::Vector2d> keypoints_px;
};

inline std::vector<View> SphereViews(const std::vector<Eigen::Vector3d>& model, int count,
                                     uint32_t seed) {
  geometry::SphereViewpointOptions o;
  o.count = count;
  o.seed = seed;
  std::vector<View> views;
  for (const auto& cam_from_model : geometry::SphereViewpoints(o)) {
    View v{cam_from_model, {}};
    for (const auto& p : model) {
      v.keypoints_px.push_back(geometry::Project(PhoneCamera(), cam_from_model * p));
    }
    views.push_back(v);
  }
  return views;
}

}  // namespace vton::core::testing
