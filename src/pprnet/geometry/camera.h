// pprnet/geometry/camera.h — the pinhole depth camera (SPEC §5). Its file
// (camera_params.txt) and JSON forms are io's (io/camera_io.h).
//
// Camera frame (the OpenCV convention, checked against Siléane's data):
//   x to the right in the image, y down in the image, z forward along the
//   optical axis (the camera looks along its own +z). A point p_cam = (x, y, z)
//   with z > 0 projects to the pixel coordinates
//       u = fu * x / z + cu      (column, increasing to the right)
//       v = fv * y / z + cv      (row, increasing downwards)
//   and pixel (column c, row r) is centred on (u, v) = (c, r): integer pixel
//   coordinates are pixel centres, pixel c covers u in [c − 0.5, c + 0.5).
//   "Depth" everywhere in pprnet is this z (distance along the optical axis,
//   metres), not the distance along the ray.
// T_world_cam maps camera coordinates to world coordinates:
//   p_world = T_world_cam.R * p_cam + T_world_cam.t; t is the optical centre.
//
// Why this convention: Siléane's camera sits at (−0.1, 0, 1.5) m with the
// quaternion (w x y z) ≈ (0 1 0 0), R = diag(1, −1, −1). With "looks along
// +z" its viewing direction is R·(0,0,1) = (0,0,−1): straight down onto the
// bin floor (world z ≈ 0), and the pile's instances (world z ≈ 0.1–0.3 m) are
// at depths 1.2–1.4 m, inside [clip_start, clip_end] = [0.876, 1.706]. With
// Blender's convention (looks along −z) the same quaternion would look up,
// away from the bin. Projecting the ground-truth centres of the bunny sample
// with the formula above puts every instance with occlusion rate < 0.5 inside
// the 506×474 image and the fully occluded ones (rate 1) outside it
// (tests/io/test_camera_io.cpp checks this). Siléane's principal point
// (cu = 139.459, far from width/2 = 253) is genuine.
//
#pragma once

#include "pprnet/geometry/types.h"

#include <string>

namespace pprnet {

/// Sanity ranges of Camera::validate (values outside come from corrupt files
/// and overflow single-precision arithmetic downstream).
constexpr double kMinFocal = 1e-3, kMaxFocal = 1e7;  ///< pixels
constexpr double kMaxPrincipalPoint = 1e6;           ///< |cu|, |cv|, pixels
constexpr double kMaxCameraDistance = 1e4;           ///< clip_end, |location|, metres

struct Camera {
  int width = 506;                    ///< pixels
  int height = 474;                   ///< pixels
  double fu = 1152.31, fv = 1152.31;  ///< focal lengths, pixels
  double cu = 139.459, cv = 237.001;  ///< principal point, pixels (u = column, v = row)
  double clip_start = 0.87599;        ///< metres: nearest depth that is encoded
  double clip_end = 1.70602;          ///< metres: farthest depth that is encoded
  Pose T_world_cam;                   ///< camera-to-world (camera looks along its +z)

  /// Pixel coordinates (u, v) of a camera-frame point; precondition p_cam.z() > 0.
  Vec2 project(const Vec3& p_cam) const {
    return {fu * p_cam.x() / p_cam.z() + cu, fv * p_cam.y() / p_cam.z() + cv};
  }
  /// Camera-frame point at depth z (metres along the optical axis) seen at (u, v).
  Vec3 back_project(double u, double v, double z) const {
    return {(u - cu) * z / fu, (v - cv) * z / fv, z};
  }
  /// Direction (camera frame, not normalised, z = 1) of the ray through (u, v).
  Vec3 ray_direction(double u, double v) const { return {(u - cu) / fu, (v - cv) / fv, 1.0}; }
  /// Throws pprnet::Error naming `where` when a field is out of range
  /// (size ≤ 0 or beyond kMaxImageSide / kMaxImagePixels, focal outside
  /// [kMinFocal, kMaxFocal], |principal point| > kMaxPrincipalPoint,
  /// non-finite, clip_start ≤ 0 or ≥ clip_end, clip_end or |location| beyond
  /// kMaxCameraDistance, rotation not orthonormal).
  void validate(const std::string& where) const;
};

/// A camera for pprnet's generated scenes: 506×474 like Siléane, looking
/// straight down (quaternion w x y z = 0 1 0 0) from (0, 0, 1.4) m, principal
/// point at the image centre, fu = fv = 850 px, depth range [0.8, 1.6] m.
/// It assumes the tote centred on the world origin, floor at z = 0, long side
/// along world x: a 600×400 mm tote with rims up to 0.25 m high fits in view
/// with a margin (at 1.15 m the image spans 0.68 × 0.64 m; at the floor,
/// 0.83 × 0.78 m).
Camera default_camera();

}  // namespace pprnet
