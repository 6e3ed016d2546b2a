// pprnet/geometry/types.h — basic geometric types (double precision, metres).
//
// Conventions used throughout the project (see docs/conventions.md):
// - Units: metres, unless a name or comment says mm.
// - A Pose maps object coordinates to a parent frame: x_parent = R x_obj + t.
//   Names say which frames: T_world_obj, T_cam_obj (Siléane files give
//   object-to-world poses).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <vector>

namespace pprnet {

using Vec2 = Eigen::Vector2d;
using Vec3 = Eigen::Vector3d;
using Vec3f = Eigen::Vector3f;
using Vec3i = Eigen::Vector3i;
using Mat3 = Eigen::Matrix3d;
using Mat4 = Eigen::Matrix4d;
using Quat = Eigen::Quaterniond;

/// The one point-set type: observed points (metres, the camera frame unless
/// a name says otherwise), float32 like the network's input. It is passed by
/// const reference from the depth image to the detections: the cloud
/// (cloud::PointCloud::points), the network's N points, the scene ICP fits
/// to and the neighbourhood it crops. Vec3f is three packed floats, so
/// `points.data()->data()` is an [N, 3] row-major array (the network's
/// tensor is built on it without a copy).
using PointSet = std::vector<Vec3f>;
static_assert(sizeof(Vec3f) == 3 * sizeof(float), "PointSet must be [N, 3] packed floats");

/// A rigid transform: x_parent = R * x_child + t. R is a proper rotation.
struct Pose {
  Mat3 R = Mat3::Identity();
  Vec3 t = Vec3::Zero();

  static Pose identity() { return {}; }
  Vec3 operator*(const Vec3& x) const { return R * x + t; }
  /// (this * other)(x) = this(other(x)).
  Pose operator*(const Pose& o) const { return {R * o.R, R * o.t + t}; }
  Pose inverse() const { return {R.transpose(), -(R.transpose() * t)}; }
  Mat4 matrix() const {
    Mat4 m = Mat4::Identity();
    m.topLeftCorner<3, 3>() = R;
    m.topRightCorner<3, 1>() = t;
    return m;
  }
};

/// True when R is orthonormal with det +1, within `tol` (max abs entry of
/// R Rᵀ − I, and |det − 1|).
inline bool is_rotation(const Mat3& R, double tol = 1e-4) {
  if (!R.allFinite()) return false;
  const double orth = (R * R.transpose() - Mat3::Identity()).cwiseAbs().maxCoeff();
  return orth <= tol && std::abs(R.determinant() - 1.0) <= tol;
}

/// Closest rotation to M in the Frobenius sense (SVD projection onto SO(3)).
Mat3 project_to_rotation(const Mat3& M);

/// Rotation of `angle` radians about unit `axis`.
inline Mat3 axis_angle(const Vec3& axis, double angle) {
  return Eigen::AngleAxisd(angle, axis.normalized()).toRotationMatrix();
}

}  // namespace pprnet
