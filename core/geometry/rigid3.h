#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace vton::core::geometry {

// A rigid transform `target_from_source`: p_target = rotation * p_source + translation.
// Used for `cam_from_model` (OpenCV camera from shoe model space, metres) everywhere in
// the project. The rotation is kept as a unit quaternion (w, x, y, z).
struct Rigid3d {
  Eigen::Quaterniond rotation = Eigen::Quaterniond::Identity();
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();

  Rigid3d() = default;
  Rigid3d(const Eigen::Quaterniond& r, const Eigen::Vector3d& t)
      : rotation(r.normalized()), translation(t) {}

  Eigen::Vector3d operator*(const Eigen::Vector3d& p) const { return rotation * p + translation; }
  Rigid3d operator*(const Rigid3d& b) const {
    return Rigid3d(rotation * b.rotation, rotation * b.translation + translation);
  }
  Rigid3d Inverse() const {
    const Eigen::Quaterniond inv = rotation.conjugate();
    return Rigid3d(inv, -(inv * translation));
  }
  // 3x4 [R | t].
  Eigen::Matrix<double, 3, 4> ToMatrix3x4() const;
  // 4x4 homogeneous matrix.
  Eigen::Matrix4d ToMatrix4() const;
  static Rigid3d FromRotationMatrix(const Eigen::Matrix3d& r, const Eigen::Vector3d& t);
};

// Angle of the relative rotation between a and b, in degrees (0..180).
double RotationErrorDeg(const Eigen::Quaterniond& a, const Eigen::Quaterniond& b);

// Rodrigues axis-angle vector (radians) <-> quaternion.
Eigen::Quaterniond QuaternionFromAngleAxis(const Eigen::Vector3d& angle_axis);
Eigen::Vector3d AngleAxisFromQuaternion(const Eigen::Quaterniond& q);

// Rotation that makes an OpenCV camera at `eye` look at `target` with `up_hint` pointing
// roughly up in the image (image y is down, so the camera's -y follows up_hint).
// Returns cam_from_world for world points.
Rigid3d LookAt(const Eigen::Vector3d& eye, const Eigen::Vector3d& target,
               const Eigen::Vector3d& up_hint);

}  // namespace vton::core::geometry
