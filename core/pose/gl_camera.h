#pragma once

#include <Eigen/Core>
#include <array>

#include "core/geometry/camera.h"
#include "core/geometry/rigid3.h"

namespace vton::core::pose {

// OpenCV -> OpenGL camera conversion (paper §3.5, eq. 6-8).
//
// OpenCV camera: x right, y down, z forward; pixel (0, 0) is the centre of the top-left
// pixel, v grows downward. OpenGL camera: x right, y up, looking down -z; window
// coordinates have (0, 0) at the bottom-left corner of the bottom-left pixel, so pixel
// centres sit at +0.5 and window y grows upward. An image row r of the frame is
// window y = height - r - 0.5 (and glReadPixels returns rows bottom-up).

// Near and far clip planes in metres (both > 0, near < far). Shoes are seen from
// 0.2-3 m; near 0.05 / far 20 keeps depth precision where the shoes are.
struct GlClipPlanes {
  double near_m = 0.05;
  double far_m = 20.0;
};

// gl_from_cv = diag(1, -1, -1): rotation of 180 degrees about x (paper eq. 6).
Eigen::Matrix4d GlFromCv();

// Paper eq. 6-7: modelview = gl_from_cv * [R | t; 0 0 0 1] for cam_from_model.
Eigen::Matrix4d GlModelview(const geometry::Rigid3d& cam_from_model);

// Paper eq. 8, with the principal point shifted by half a pixel so that the OpenCV
// pixel-centre convention is kept exactly: P = [2fx/W 0 1-2(cx+.5)/W 0;
// 0 2fy/H 2(cy+.5)/H-1 0; 0 0 -(f+n)/(f-n) -2fn/(f-n); 0 0 -1 0].
Eigen::Matrix4d GlProjection(const geometry::Intrinsics& intrinsics, const GlClipPlanes& clip);

// Clip coordinates -> window coordinates for a viewport of width x height at (0, 0).
Eigen::Vector3d GlWindowFromClip(const Eigen::Vector4d& clip, int width, int height);

// Window coordinates (x, y up) -> OpenCV pixel (u, v down).
Eigen::Vector2d CvPixelFromGlWindow(const Eigen::Vector2d& window, int height);

// Matrix as 16 floats in column-major order (glUniformMatrix4fv, the wire protocol).
std::array<float, 16> ColumnMajor(const Eigen::Matrix4d& m);

}  // namespace vton::core::pose
