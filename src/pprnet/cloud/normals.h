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
//
// Two ways to find the neighbours, one result: `estimate_normals` searches
// a k-d tree of the whole cloud; `estimate_normals_at` — what training and
// inference call — uses the depth image's pixel grid where the cloud came
// from one (every point knows its pixel): the k nearest (in 3-D) of the
// points whose pixels lie in a square window around the point's pixel. The
// window (side 2r + 1, r = ⌈0.75 √k⌉: 13 × 13 pixels for k 64) holds the
// 3-D k nearest neighbours of a surface tilted up to ≈ 60° from the view,
// so the two agree (test Normals.ThePixelGridAgreesWithTheTreeOnADepthImage:
// 99 % of the normals within 0.03° of the tree's, the rest at part edges
// and silhouettes) while the window costs at most (2r + 1)² distance
// tests and a selection per point instead of a tree search — 4× less for
// every point of an image, 6× for a training sample's 8192
// (bench/cloud_bench.cpp; docs/model.md, "Point features"). Clouds
// without pixels (a PLY) fall back to the tree, so a model trained on
// depth images meets the same normals on a point-cloud input. Both compute
// normals only where asked: training keeps 8192 points of a crop ten times
// larger, inference draws its passes' points.
#pragma once

#include "pprnet/cloud/point_cloud.h"
#include "pprnet/geometry/camera.h"
#include "pprnet/geometry/types.h"

#include <cstddef>
#include <cstdint>
#include <vector>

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

/// The normals of the points cloud.points[at[j]] (same order as `at`;
/// repeats allowed), each estimated among the whole cloud's points: by the
/// pixel grid when every point has a distinct pixel of `camera`'s image,
/// else by the k-d tree (as estimate_normals). Throws pprnet::Error when
/// k < 3, a point is not finite or an index is out of range.
PointSet estimate_normals_at(const PointCloud& cloud, const Camera& camera,
                             const std::vector<int32_t>& at, const NormalOptions& opts = {});

/// Whether estimate_normals_at would use the pixel grid for this cloud.
bool normals_use_pixel_grid(const PointCloud& cloud, const Camera& camera);

}  // namespace pprnet::cloud
