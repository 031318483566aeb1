#pragma once

#include <cstdint>
#include <vector>

#include "core/geometry/rigid3.h"

namespace vton::core::geometry {

struct SphereViewpointOptions {
  int count = 100;             // Fibonacci directions; the 6 axis directions are added
  double min_distance_m = 0.5;
  double max_distance_m = 1.2;
  double max_offset_m = 0.05;  // object shifted off the optical axis by up to this
  uint32_t seed = 1;
};

// cam_from_object poses of an OpenCV camera looking at the object's origin from
// directions spread over the whole sphere (with exactly +-x, +-y, +-z: for a shoe,
// toe-on, heel-on, top, sole and both sides), random distance and roll. Deterministic
// for a seed. Used by tests, benchmarks and the demo as synthesized truth.
std::vector<Rigid3d> SphereViewpoints(const SphereViewpointOptions& options);

}  // namespace vton::core::geometry
