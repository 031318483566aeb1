#include "core/geometry/rigid3.h"

#include <algorithm>
#include <cmath>

namespace vton::core::geometry {

Eigen::Matrix<double, 3, 4> Rigid3d::ToMatrix3x4() const {
  Eigen::Matrix<double, 3, 4> m;
  m.leftCols<3>() = rotation.toRotationMatrix();
  m.col(3) = translation;
  return m;
}

Eigen::Matrix4d Rigid3d::ToMatrix4() const {
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  m.topRows<3>() = ToMatrix3x4();
  return m;
}

Rigid3d Rigid3d::FromRotationMatrix(const Eigen::Matrix3d& r, const Eigen::Vector3d& t) {
  return Rigid3d(Eigen::Quaterniond(r), t);
}

double RotationErrorDeg(const Eigen::Quaterniond& a, const Eigen::Quaterniond& b) {
  // 2*atan2(|v|, |w|) of the relative quaternion is accurate near 0, unlike acos.
  const Eigen::Quaterniond rel = a.normalized().conjugate() * b.normalized();
  const double angle = 2.0 * std::atan2(rel.vec().norm(), std::abs(rel.w()));
  return angle * 180.0 / M_PI;
}

Eigen::Quaterniond QuaternionFromAngleAxis(const Eigen::Vector3d& angle_axis) {
  const double angle = angle_axis.norm();
  if (angle < 1e-12) {
    return Eigen::Quaterniond(1.0, 0.5 * angle_axis.x(), 0.5 * angle_axis.y(),
                              0.5 * angle_axis.z())
        .normalized();
  }
  return Eigen::Quaterniond(Eigen::AngleAxisd(angle, angle_axis / angle));
}

Eigen::Vector3d AngleAxisFromQuaternion(const Eigen::Quaterniond& q_in) {
  Eigen::Quaterniond q = q_in.normalized();
  if (q.w() < 0) q.coeffs() = -q.coeffs();
  const double s = q.vec().norm();
  if (s < 1e-12) return 2.0 * q.vec();
  const double angle = 2.0 * std::atan2(s, q.w());
  return q.vec() / s * angle;
}

Rigid3d LookAt(const Eigen::Vector3d& eye, const Eigen::Vector3d& target,
               const Eigen::Vector3d& up_hint) {
  const Eigen::Vector3d z = (target - eye).normalized();  // camera forward
  Eigen::Vector3d up = up_hint - up_hint.dot(z) * z;
  if (up.norm() < 1e-9) {
    // Looking along up_hint: any perpendicular up will do.
    up = z.unitOrthogonal();
  }
  const Eigen::Vector3d y = -up.normalized();  // image y points down
  const Eigen::Vector3d x = y.cross(z);
  Eigen::Matrix3d world_from_cam;
  world_from_cam << x, y, z;
  const Eigen::Matrix3d cam_from_world = world_from_cam.transpose();
  return Rigid3d::FromRotationMatrix(cam_from_world, -(cam_from_world * eye));
}

}  // namespace vton::core::geometry
