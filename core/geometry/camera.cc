#include "core/geometry/camera.h"

#include <cmath>
#include <string>

#include "absl/strings/str_cat.h"

namespace vton::core::geometry {

absl::Status Intrinsics::Validate() const {
  auto bad = [](const char* field, double v) {
    return absl::InvalidArgumentError(absl::StrCat("intrinsics.", field, " = ", v,
                                                   " is invalid (must be finite and > 0)"));
  };
  if (!std::isfinite(fx) || fx <= 0) return bad("fx", fx);
  if (!std::isfinite(fy) || fy <= 0) return bad("fy", fy);
  if (!std::isfinite(cx)) {
    return absl::InvalidArgumentError(absl::StrCat("intrinsics.cx = ", cx, " is not finite"));
  }
  if (!std::isfinite(cy)) {
    return absl::InvalidArgumentError(absl::StrCat("intrinsics.cy = ", cy, " is not finite"));
  }
  if (width <= 0) return bad("width", width);
  if (height <= 0) return bad("height", height);
  return absl::OkStatus();
}

Eigen::Matrix3d Intrinsics::K() const {
  Eigen::Matrix3d k;
  k << fx, 0, cx, 0, fy, cy, 0, 0, 1;
  return k;
}

absl::StatusOr<Intrinsics> Intrinsics::FromHorizontalFov(double hfov_deg, int width, int height) {
  if (!std::isfinite(hfov_deg) || hfov_deg <= 0 || hfov_deg >= 180) {
    return absl::InvalidArgumentError(
        absl::StrCat("horizontal_fov_deg = ", hfov_deg, " is invalid (must be in (0, 180))"));
  }
  Intrinsics k;
  k.width = width;
  k.height = height;
  k.fx = k.fy = 0.5 * width / std::tan(0.5 * hfov_deg * M_PI / 180.0);
  k.cx = 0.5 * (width - 1);
  k.cy = 0.5 * (height - 1);
  if (absl::Status s = k.Validate(); !s.ok()) return s;
  return k;
}

Eigen::Vector2d Project(const Intrinsics& k, const Eigen::Vector3d& p) {
  return {k.fx * p.x() / p.z() + k.cx, k.fy * p.y() / p.z() + k.cy};
}

}  // namespace vton::core::geometry
