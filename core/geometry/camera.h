#pragma once

#include <Eigen/Core>
#include <vector>

#include "absl/status/statusor.h"

namespace vton::core::geometry {

// Pinhole intrinsics of a frame, in pixels of that frame. (0, 0) is the centre of the
// top-left pixel (OpenCV convention), u right, v down.
struct Intrinsics {
  double fx = 0;
  double fy = 0;
  double cx = 0;
  double cy = 0;
  int width = 0;
  int height = 0;

  // OK when focal lengths are finite and positive, the size is positive and the
  // principal point is finite. The message names the bad field and its value.
  absl::Status Validate() const;
  Eigen::Matrix3d K() const;
  // Square pixels, principal point at the image centre, from a horizontal field of view.
  static absl::StatusOr<Intrinsics> FromHorizontalFov(double hfov_deg, int width, int height);
};

// OpenCV pinhole projection (no distortion) of camera-frame points (metres) to pixels.
Eigen::Vector2d Project(const Intrinsics& k, const Eigen::Vector3d& p_cam);

}  // namespace vton::core::geometry
