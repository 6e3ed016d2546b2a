#include "pprnet/cloud/tiles.h"

#include "pprnet/core/error.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>

namespace pprnet::cloud {
namespace {

struct Box2 {
  double x0 = std::numeric_limits<double>::infinity(), y0 = x0;
  double x1 = -std::numeric_limits<double>::infinity(), y1 = x1;
};

Box2 bounds(const PointSet& points) {
  Box2 b;
  for (const auto& p : points) {
    b.x0 = std::min(b.x0, double(p.x()));
    b.x1 = std::max(b.x1, double(p.x()));
    b.y0 = std::min(b.y0, double(p.y()));
    b.y1 = std::max(b.y1, double(p.y()));
  }
  return b;
}

void check(int grid, double margin) {
  PPRNET_CHECK(grid >= 1 && grid <= 16, "tiles: the grid must be 1..16 per side, got {}", grid);
  PPRNET_CHECK(std::isfinite(margin) && margin >= 0,
               "tiles: the margin must be a finite number of metres >= 0, got {}", margin);
}

// The core cell of coordinate v in [lo, lo + g·step]: the last cell includes
// its far edge.
int cell(double v, double lo, double step, int g) {
  if (!(step > 0)) return 0;
  return std::clamp(static_cast<int>(std::floor((v - lo) / step)), 0, g - 1);
}

}  // namespace

std::vector<Tile> make_tiles(const PointSet& points, int grid, double margin) {
  check(grid, margin);
  std::vector<Tile> tiles;
  if (points.empty()) return tiles;
  const Box2 b = bounds(points);
  const double sx = (b.x1 - b.x0) / grid, sy = (b.y1 - b.y0) / grid;
  tiles.resize(static_cast<size_t>(grid) * grid);
  for (size_t i = 0; i < points.size(); ++i) {
    const double x = points[i].x(), y = points[i].y();
    const int cx = cell(x, b.x0, sx, grid), cy = cell(y, b.y0, sy, grid);
    // Every window that contains the point, in cell order (so each tile's
    // indices stay ascending).
    const int ix0 = cell(x - margin, b.x0, sx, grid), ix1 = cell(x + margin, b.x0, sx, grid);
    const int iy0 = cell(y - margin, b.y0, sy, grid), iy1 = cell(y + margin, b.y0, sy, grid);
    for (int ty = iy0; ty <= iy1; ++ty)
      for (int tx = ix0; tx <= ix1; ++tx) {
        // Window (tx, ty) = core grown by the margin; `cell` clamps, so
        // check the exact distance to the core rectangle.
        const double wx0 = b.x0 + tx * sx - margin, wx1 = b.x0 + (tx + 1) * sx + margin;
        const double wy0 = b.y0 + ty * sy - margin, wy1 = b.y0 + (ty + 1) * sy + margin;
        const bool core = tx == cx && ty == cy;
        if (!core && (x < wx0 || x > wx1 || y < wy0 || y > wy1)) continue;
        Tile& t = tiles[static_cast<size_t>(ty) * grid + tx];
        t.window.push_back(static_cast<int32_t>(i));
        t.in_core.push_back(core ? 1 : 0);
        t.core_size += core ? 1 : 0;
      }
  }
  tiles.erase(std::remove_if(tiles.begin(), tiles.end(),
                             [](const Tile& t) { return t.core_size == 0; }),
              tiles.end());
  return tiles;
}

Window random_window(const PointSet& points, int grid, double margin, uint64_t seed) {
  check(grid, margin);
  Window out;
  if (grid == 1 || points.empty()) {
    out.indices.resize(points.size());
    for (size_t i = 0; i < points.size(); ++i) out.indices[i] = static_cast<int32_t>(i);
    out.in_core.assign(points.size(), 1);
    return out;
  }
  const Box2 b = bounds(points);
  const double cw = (b.x1 - b.x0) / grid, ch = (b.y1 - b.y0) / grid;
  std::mt19937_64 rng(seed ^ 0x7f4a7c159e3779b9ull);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  auto corner = [&](double lo, double hi) {  // in [lo − m, hi + m], clamped to [lo, hi]
    return std::clamp(lo - margin + u(rng) * (hi - lo + 2 * margin), lo, hi);
  };
  const double cx = corner(b.x0, b.x1 - cw), cy = corner(b.y0, b.y1 - ch);
  for (size_t i = 0; i < points.size(); ++i) {
    const double x = points[i].x(), y = points[i].y();
    if (x < cx - margin || x > cx + cw + margin || y < cy - margin || y > cy + ch + margin) continue;
    out.indices.push_back(static_cast<int32_t>(i));
    out.in_core.push_back(x >= cx && x <= cx + cw && y >= cy && y <= cy + ch ? 1 : 0);
  }
  return out;
}

}  // namespace pprnet::cloud
