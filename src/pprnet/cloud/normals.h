// pprnet/cloud/normals.h — surface normals of a camera-frame point cloud,
// the network's optional per-point input (NetConfig::point_features
// "normals"; `pprnet train --point-features normals`).
//
// Why: the network sees a few thousand points of a cloud that holds ten
// times as many; a normal estimated on the whole cropped cloud carries the
// local surface orientation that the sparse sample has lost (a part seen
// by 30 network points is seen by 300 cloud points). Training and inference
// estimate them the same way on the same kind of cloud — the cropped,
// full-resolution cloud, before the resampling to the network's N points —
// so a model meets at inference the normals it learned on.
//
// Method: principal component analysis of each point's k nearest neighbours
// (itself included; k-d tree, nanoflann): the eigenvector of the smallest
// eigenvalue of their covariance, oriented towards the camera (the camera
// frame's origin: n · p ≤ 0), unit length. A point with fewer than three
// neighbours in the cloud, or whose neighbours are all one point, gets the
// direction towards the camera (−p / |p|; (0, 0, −1) at the origin).
#pragma once

#include "pprnet/geometry/types.h"

#include <cstddef>

namespace pprnet::cloud {

struct NormalOptions {
  /// Neighbours per point, the point itself included (≥ 3). 64 on a
  /// full-resolution depth cloud spans ≈ 8 × 8 pixels (≈ 6.5 mm at the bulk
  /// heaps' 0.7 m): measured on the L-bracket heaps' structured-light depth
  /// against their ideal depth, the normals of a 4 × 4 patch (k ≈ 16) are
  /// 20.7° off (median), of 8 × 8 3.8°, of 12 × 12 1.6° — the sensor's
  /// noise dominates small patches; 8 × 8 stays narrow beside a part's
  /// faces (docs/model.md, "Point features").
  size_t k = 64;
};

/// One unit normal per point (same order). Throws pprnet::Error when k < 3
/// or a point is not finite (remove them first: cloud::remove_non_finite).
PointSet estimate_normals(const PointSet& points, const NormalOptions& opts = {});

}  // namespace pprnet::cloud
