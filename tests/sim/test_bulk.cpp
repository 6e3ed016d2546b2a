// Bulk piles: the tote sizing rule and the camera framing (sim/bulk.h).
#include "pprnet/sim/bulk.h"

#include "pprnet/core/error.h"

#include <gtest/gtest.h>

#include <cmath>

namespace pprnet::sim {
namespace {

TEST(BulkTote, ScalesWithPartSizeAndCount) {
  const std::vector<Part> nut{make_part("hex_nut")}, brick{make_part("brick")};
  const ToteOptions n20 = bulk_tote(nut, {}, 20), n80 = bulk_tote(nut, {}, 80);
  const ToteOptions b80 = bulk_tote(brick, {}, 80);
  // Four times the parts, four times the floor (same depth in layers).
  EXPECT_NEAR(n80.length * n80.width, 4 * n20.length * n20.width, 1e-9);
  EXPECT_NEAR(n80.length / n80.width, 4.0 / 3.0, 1e-9);
  // Bigger parts, bigger tote and higher walls.
  EXPECT_GT(b80.length, 2 * n80.length);
  EXPECT_GT(b80.height, n80.height);
  // The rule: N e0 e1 / layers.
  const PartSize s = part_size(brick[0]);
  EXPECT_NEAR(s.e0, 0.08, 1e-6);
  EXPECT_NEAR(s.e1, 0.05, 1e-6);
  EXPECT_NEAR(s.e2, 0.03, 1e-6);
  EXPECT_NEAR(b80.length * b80.width, 80 * 0.08 * 0.05 / 3, 1e-6);
  // More layers, smaller floor; never narrower than 1.5 diameters.
  BulkSizingOptions deep;
  deep.layers = 6;
  EXPECT_LT(bulk_tote(brick, {}, 80, deep).length, b80.length);
  const ToteOptions one = bulk_tote(brick, {}, 1);
  EXPECT_GE(one.width, 1.5 * s.diameter - 1e-12);
  EXPECT_GE(one.height, s.diameter - 1e-12);
  // Mixed: weights shift the footprint towards the heavier class.
  const std::vector<Part> mix{nut[0], brick[0]};
  const double a_nuts = bulk_tote(mix, {9, 1}, 80).length,
               a_bricks = bulk_tote(mix, {1, 9}, 80).length;
  EXPECT_LT(a_nuts, a_bricks);
  EXPECT_THROW(bulk_tote(nut, {}, 0), Error);
  EXPECT_THROW(bulk_tote({}, {}, 10), Error);
  EXPECT_THROW(bulk_tote(mix, {1}, 10), Error);
}

TEST(BulkPile, OptionsHeapRatherThanScatter) {
  const std::vector<Part> nut{make_part("hex_nut")};
  const PileOptions p = bulk_pile_options(nut, {}, 50);
  EXPECT_EQ(p.max_instances, 50);
  EXPECT_EQ(p.drop_batch, 1);
  EXPECT_DOUBLE_EQ(p.drop_area, 1.0);
  EXPECT_TRUE(p.freeze_distant);
  EXPECT_LE(p.drop_height_max, part_size(nut[0]).diameter);
}

// freeze_buried_depth: of the instances near a drop, only those within the
// depth of the highest top may move. With a depth of ~0 at most one earlier
// instance (the top-most near one) can change pose per drop; with a huge
// depth the rule changes nothing (same poses as without it).
TEST(BulkPile, BuriedInstancesStayPutDuringADrop) {
  const std::vector<Part> nut{make_part("hex_nut")};
  PileOptions o = bulk_pile_options(nut, {}, 12);
  o.seed = 3;
  o.max_steps_per_drop = 480;
  o.freeze_buried_depth = 1e-9;
  PileSimulator tight(nut, o);
  std::vector<PileObject> before;
  int drops = 0;
  while (tight.drop_next()) {
    const auto& now = tight.last_state().objects;
    int moved = 0;
    for (const auto& b : before)
      for (const auto& a : now)
        if (a.instance_id == b.instance_id &&
            (a.T_world_obj.t != b.T_world_obj.t || a.T_world_obj.R != b.T_world_obj.R))
          ++moved;
    EXPECT_LE(moved, 1) << "drop " << tight.last_state().k;
    before = now;
    ++drops;
  }
  EXPECT_EQ(drops, 12);

  auto run = [&](double depth) {
    PileOptions p = o;
    p.freeze_buried_depth = depth;
    return simulate_cycle(nut, p).back().objects;
  };
  const auto off = run(0.0), huge = run(1e3);
  ASSERT_EQ(off.size(), huge.size());
  for (size_t i = 0; i < off.size(); ++i) EXPECT_EQ(off[i].T_world_obj.t, huge[i].T_world_obj.t);
  PileOptions bad = o;
  bad.freeze_buried_depth = -1;
  EXPECT_THROW(PileSimulator(nut, bad), Error);
}

TEST(FrameTote, CameraSeesTheWholeToteInterior) {
  const std::vector<Part> parts{make_part("brick")};
  for (int n : {5, 40, 200}) {
    BulkSizingOptions b;
    b.aspect = image_aspect(default_camera());
    const ToteOptions t = bulk_tote(parts, {}, n, b);
    const Camera c = frame_tote(t, default_camera());
    c.validate("framed camera");
    double fill = 0;
    for (double z : {0.0, t.height})
      for (double sx : {-1.0, 1.0})
        for (double sy : {-1.0, 1.0}) {
          const Vec3 p_world(sx * t.length / 2, sy * t.width / 2, z);
          const Vec3 p_cam = c.T_world_cam.inverse() * p_world;
          ASSERT_GT(p_cam.z(), c.clip_start);
          ASSERT_LT(p_cam.z(), c.clip_end);
          const Eigen::Vector2d uv = c.project(p_cam);
          EXPECT_GE(uv.x(), 0) << n;
          EXPECT_LE(uv.x(), c.width - 1) << n;
          EXPECT_GE(uv.y(), 0) << n;
          EXPECT_LE(uv.y(), c.height - 1) << n;
          if (z == t.height)
            fill = std::max(
                fill, std::max(std::abs(uv.x() - c.cu) / c.cu, std::abs(uv.y() - c.cv) / c.cv));
        }
    // The rim fills the image (up to the 5 % margin).
    EXPECT_NEAR(fill, 1 / 1.05, 1e-6) << n;
  }
  EXPECT_THROW(frame_tote(ToteOptions{}, default_camera(), 0.5), Error);
}

}  // namespace
}  // namespace pprnet::sim
