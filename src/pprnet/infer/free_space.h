// pprnet/infer/free_space.h — does a pose put the part where the camera saw
// empty space? The check that keeps ICP from sliding a part onto its
// neighbours.
//
// Usage:
//   infer::ObservedDepth obs(camera, xyz, n);              // once per scene
//   auto c = infer::free_space_violations(model, T_cam_obj, obs, 0.004);
//   if (c.fraction() > 0.1) ...                           // the part floats in front of the data
//
// A camera sees the first surface along each ray. A model sample that faces
// the camera and projects to a pixel where the observed surface lies more
// than `tolerance` BEHIND it would have been seen instead of that surface:
// the pose contradicts the image (a free-space violation). Samples behind
// the observed surface are consistent (hidden by other parts or by the part
// itself), and pixels with no observation (dropouts, cropped background)
// give no evidence either way. The observed depth of a pixel is the nearest
// observation within one pixel (3×3 minimum), so a correct pose's silhouette
// edge, half a pixel off, does not count against it.
//
// Frames: camera frame, metres; the model in its object frame; poses map
// object to camera (x_cam = R x_obj + t).
#pragma once

#include "pprnet/geometry/types.h"
#include "pprnet/io/camera_io.h"
#include "pprnet/registration/icp.h"

#include <cstdint>
#include <vector>

namespace pprnet::infer {

/// The nearest observed depth per pixel of `camera`'s image, from
/// camera-frame points (z > 0; others, and points projecting outside the
/// image, are ignored), then a 3×3 minimum.
class ObservedDepth {
 public:
  /// `points`: camera frame. Throws pprnet::Error when the camera has no
  /// pixels.
  ObservedDepth(const Camera& camera, const PointSet& points);

  /// Nearest observed depth within one pixel of the projection (u, v);
  /// +infinity where nothing was observed or (u, v) is outside the image.
  float near_depth(double u, double v) const;
  const Camera& camera() const { return camera_; }
  /// Pixels with an observation (before the 3×3 minimum).
  int64_t observed_pixels() const { return observed_; }

 private:
  Camera camera_;
  std::vector<float> zmin_;  ///< width × height, after the 3×3 minimum
  int64_t observed_ = 0;
};

struct FreeSpaceCheck {
  int64_t tested = 0;      ///< camera-facing samples on an observed pixel
  int64_t violations = 0;  ///< of those, in front of the observation by > tolerance
  /// violations / tested; 0 when nothing was tested.
  double fraction() const { return tested > 0 ? double(violations) / double(tested) : 0.0; }
};

/// Counts the model's camera-facing samples (outward normal towards the
/// camera) at `T_cam_obj` that lie more than `tolerance` metres in front of
/// the observed surface. Throws pprnet::Error when tolerance is negative or
/// not finite.
FreeSpaceCheck free_space_violations(const registration::IcpModel& model, const Pose& T_cam_obj,
                                     const ObservedDepth& observed, double tolerance);

}  // namespace pprnet::infer
