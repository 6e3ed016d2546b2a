// pprnet/cloud/tiles.h — the cropped scene cut into overlapping windows, so
// that each network sample covers a part of the bin at a higher point density
// (PredictOptions::tiles; training's matching random windows,
// SampleSetOptions::tiles).
//
// Why: the network sees a fixed number of points (4096 in the fast preset).
// Over a whole bulk heap that is one point per ~50 mm², six or seven points
// across an L-bracket's 40 mm width and ~9 points on a mixed bin's hex nut.
// A g × g grid of windows gives each sample ≈ g²·(core / window) times the
// density at g² times the network time.
//
// Geometry (camera frame; tiles are rectangles in x–y, which is the image
// plane of a camera looking into the bin; a strongly tilted camera wants the
// image-plane tiles this is an approximation of):
//   the x–y bounding box of the points is cut into g × g equal *cores*;
//   each core grown by `margin` on every side is its *window*.
// Each point lies in exactly one core (the last row and column include their
// far edge). A sample is drawn from a window's points; only the predictions of
// points in its core vote, so every point votes once per pass and a part whose
// points are in the core is seen whole when the margin is at least its radius.
#pragma once

#include "pprnet/geometry/types.h"

#include <cstdint>
#include <vector>

namespace pprnet::cloud {

struct Tile {
  std::vector<int32_t> window;  ///< indices of the points in the window, ascending
  std::vector<uint8_t> in_core; ///< per window entry: 1 when the point lies in the core
  size_t core_size = 0;         ///< how many of them do
};

/// The g × g tiles of `points` (see the header comment); tiles whose core
/// holds no point are left out. g ≥ 1 and margin ≥ 0 (finite), else
/// pprnet::Error. g = 1 gives one tile of every point (empty input: none).
std::vector<Tile> make_tiles(const PointSet& points, int grid, double margin);

/// Training's window, shaped like inference's tiles: a core of the x–y
/// bounding box / g on each axis, its corner uniform in the box grown by the
/// margin and then clamped into the box (so that cores at the box's edges,
/// the edge tiles of inference, come up as often as a margin's width of
/// positions would give them), grown by the margin into the window.
/// Deterministic in `seed`. g = 1: every point, all in the core.
struct Window {
  std::vector<int32_t> indices;  ///< points in the window, ascending
  std::vector<uint8_t> in_core;  ///< per entry: 1 when the point lies in the core
};
Window random_window(const PointSet& points, int grid, double margin, uint64_t seed);

}  // namespace pprnet::cloud
