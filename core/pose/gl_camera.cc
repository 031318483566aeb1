#include "core/pose/gl_camera.h"

namespace vton::core::pose {

Eigen::Matrix4d GlFromCv() { return Eigen::Vector4d(1, -1, -1, 1).asDiagonal(); }

Eigen::Matrix4d GlModelview(const geometry::Rigid3d& cam_from_model) {
  return GlFromCv() * cam_from_model.ToMatrix4();
}

Eigen::Matrix4d GlProjection(const geometry::Intrinsics& k, const GlClipPlanes& clip) {
  const double w = k.width, h = k.height, n = clip.near_m, f = clip.far_m;
  Eigen::Matrix4d p = Eigen::Matrix4d::Zero();
  p(0, 0) = 2 * k.fx / w;
  p(0, 2) = 1 - 2 * (k.cx + 0.5) / w;
  p(1, 1) = 2 * k.fy / h;
  p(1, 2) = 2 * (k.cy + 0.5) / h - 1;
  p(2, 2) = -(f + n) / (f - n);
  p(2, 3) = -2 * f * n / (f - n);
  p(3, 2) = -1;
  return p;
}

Eigen::Vector3d GlWindowFromClip(const Eigen::Vector4d& clip, int width, int height) {
  const Eigen::Vector3d ndc = clip.head<3>() / clip.w();
  return {(ndc.x() + 1) * 0.5 * width, (ndc.y() + 1) * 0.5 * height, (ndc.z() + 1) * 0.5};
}

Eigen::Vector2d CvPixelFromGlWindow(const Eigen::Vector2d& window, int height) {
  return {window.x() - 0.5, height - window.y() - 0.5};
}

std::array<float, 16> ColumnMajor(const Eigen::Matrix4d& m) {
  std::array<float, 16> out;
  for (int c = 0; c < 4; ++c) {
    for (int r = 0; r < 4; ++r) out[4 * c + r] = static_cast<float>(m(r, c));
  }
  return out;
}

}  // namespace vton::core::pose
