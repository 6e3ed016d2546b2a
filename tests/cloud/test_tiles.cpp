// cloud/tiles.h: the tiles' cores partition the points, each window is its
// core grown by the margin, and training's random window has the tiles' size.
#include "pprnet/cloud/tiles.h"
#include "pprnet/core/error.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <random>

namespace pprnet::cloud {
namespace {

PointSet uniform_points(size_t n, float w, float h, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<float> ux(-w / 2, w / 2), uy(-h / 2, h / 2), uz(0.6f, 0.8f);
  PointSet p;
  for (size_t i = 0; i < n; ++i) p.emplace_back(ux(rng), uy(rng), uz(rng));
  return p;
}

struct Rect {
  double x0, x1, y0, y1;
  bool contains(const Vec3f& p, double m = 0) const {
    return p.x() >= x0 - m && p.x() <= x1 + m && p.y() >= y0 - m && p.y() <= y1 + m;
  }
};

// The bounding rectangle of some of the points.
Rect rect_of(const PointSet& p, const std::vector<int32_t>& idx) {
  Rect r{1e9, -1e9, 1e9, -1e9};
  for (int32_t i : idx) {
    r.x0 = std::min(r.x0, double(p[i].x()));
    r.x1 = std::max(r.x1, double(p[i].x()));
    r.y0 = std::min(r.y0, double(p[i].y()));
    r.y1 = std::max(r.y1, double(p[i].y()));
  }
  return r;
}

TEST(Tiles, CoresPartitionThePointsAndWindowsGrowThemByTheMargin) {
  for (uint64_t seed = 0; seed < 8; ++seed) {
    const PointSet pts = uniform_points(3000, 0.5f, 0.35f, seed);
    for (int g : {1, 2, 3, 5}) {
      const double margin = 0.01 + 0.02 * static_cast<double>(seed % 3);
      const auto tiles = make_tiles(pts, g, margin);
      ASSERT_EQ(tiles.size(), static_cast<size_t>(g * g));  // dense points: no empty core
      std::vector<int> core_count(pts.size(), 0);
      for (const auto& t : tiles) {
        ASSERT_EQ(t.window.size(), t.in_core.size());
        ASSERT_TRUE(std::is_sorted(t.window.begin(), t.window.end()));
        std::vector<int32_t> core;
        for (size_t k = 0; k < t.window.size(); ++k)
          if (t.in_core[k]) core.push_back(t.window[k]);
        ASSERT_EQ(core.size(), t.core_size);
        for (int32_t i : core) ++core_count[i];
        // Every window point lies within the margin of the core's rectangle
        // (the true core is at least as large as its points' box), and every
        // point within that box grown by the margin is in the window.
        const Rect c = rect_of(pts, core);
        const double cell_x = 0.5 / g + 1e-3, cell_y = 0.35 / g + 1e-3;
        for (int32_t i : t.window) {
          ASSERT_TRUE(pts[i].x() >= c.x1 - cell_x - margin - 1e-6 &&
                      pts[i].x() <= c.x0 + cell_x + margin + 1e-6);
          ASSERT_TRUE(pts[i].y() >= c.y1 - cell_y - margin - 1e-6 &&
                      pts[i].y() <= c.y0 + cell_y + margin + 1e-6);
        }
        size_t inside = 0;
        for (const auto& q : pts) inside += c.contains(q, margin - 1e-6) ? 1 : 0;
        ASSERT_GE(t.window.size(), inside);
      }
      for (int n : core_count) ASSERT_EQ(n, 1);  // each point in exactly one core
    }
  }
}

TEST(Tiles, OneTileIsTheWholeCloudAndEmptyCoresAreLeftOut) {
  const PointSet pts = uniform_points(500, 0.3f, 0.2f, 1);
  const auto one = make_tiles(pts, 1, 0.05);
  ASSERT_EQ(one.size(), 1u);
  EXPECT_EQ(one[0].window.size(), pts.size());
  EXPECT_EQ(one[0].core_size, pts.size());
  // Two clumps at opposite corners: of a 4 × 4 grid only the corner cores hold points.
  PointSet two;
  for (int i = 0; i < 50; ++i) {
    two.emplace_back(-0.2f + 0.001f * (i % 5), -0.1f + 0.001f * (i / 5), 0.7f);
    two.emplace_back(0.2f - 0.001f * (i % 5), 0.1f - 0.001f * (i / 5), 0.7f);
  }
  const auto t = make_tiles(two, 4, 0.01);
  ASSERT_EQ(t.size(), 2u);
  EXPECT_EQ(t[0].core_size + t[1].core_size, two.size());
  EXPECT_TRUE(make_tiles({}, 3, 0.01).empty());
  EXPECT_THROW(make_tiles(pts, 0, 0.01), Error);
  EXPECT_THROW(make_tiles(pts, 2, -0.01), Error);
  EXPECT_THROW(make_tiles(pts, 2, std::numeric_limits<double>::quiet_NaN()), Error);
}

TEST(Tiles, RandomWindowIsATileOfTheGridAnywhere) {
  const PointSet pts = uniform_points(20000, 0.4f, 0.3f, 2);
  const double margin = 0.03;
  int moved = 0, at_edge = 0;
  Rect first{};
  for (uint64_t seed = 0; seed < 40; ++seed) {
    const Window w = random_window(pts, 2, margin, seed);
    ASSERT_TRUE(std::is_sorted(w.indices.begin(), w.indices.end()));
    ASSERT_EQ(w.in_core.size(), w.indices.size());
    std::vector<int32_t> core;
    for (size_t k = 0; k < w.indices.size(); ++k)
      if (w.in_core[k]) core.push_back(w.indices[k]);
    // The core is a cell of the 2 × 2 grid in size (0.2 × 0.15; dense points
    // fill it to ~1 mm), the window that core grown by the margin, clipped
    // to the cloud.
    const Rect c = rect_of(pts, core), r = rect_of(pts, w.indices);
    EXPECT_NEAR(c.x1 - c.x0, 0.2, 0.004);
    EXPECT_NEAR(c.y1 - c.y0, 0.15, 0.004);
    EXPECT_NEAR(r.x0, std::max(c.x0 - margin, -0.2), 0.004);
    EXPECT_NEAR(r.x1, std::min(c.x1 + margin, 0.2), 0.004);
    EXPECT_NEAR(r.y0, std::max(c.y0 - margin, -0.15), 0.004);
    EXPECT_NEAR(r.y1, std::min(c.y1 + margin, 0.15), 0.004);
    // Every point inside the window's rectangle is in it, and in the core
    // exactly when inside the core's.
    size_t inside = 0, inside_core = 0;
    for (const auto& q : pts) {
      inside += r.contains(q) ? 1 : 0;
      inside_core += c.contains(q) ? 1 : 0;
    }
    EXPECT_EQ(inside, w.indices.size());
    EXPECT_EQ(inside_core, core.size());
    if (c.x0 < -0.2 + 1e-3 || c.x1 > 0.2 - 1e-3) ++at_edge;  // an edge tile's core
    if (seed == 0) first = c;
    else if (std::abs(c.x0 - first.x0) > 0.01 || std::abs(c.y0 - first.y0) > 0.01) ++moved;
    const Window again = random_window(pts, 2, margin, seed);  // deterministic
    EXPECT_EQ(again.indices, w.indices);
    EXPECT_EQ(again.in_core, w.in_core);
  }
  EXPECT_GT(moved, 30);
  // The corner is uniform over 0.2 + 2 × 0.03 and clamped: ≈ 23 % of the
  // draws land on each edge of x.
  EXPECT_GT(at_edge, 6);
  EXPECT_LT(at_edge, 34);
  const Window all = random_window(pts, 1, margin, 3);
  EXPECT_EQ(all.indices.size(), pts.size());
  EXPECT_EQ(std::count(all.in_core.begin(), all.in_core.end(), 1), static_cast<long>(pts.size()));
}

}  // namespace
}  // namespace pprnet::cloud
