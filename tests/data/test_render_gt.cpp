// Rendering given poses into a dataset folder (pprnet render).
#include "pprnet/data/render_gt.h"

#include "pprnet/core/error.h"
#include "pprnet/data/generate.h"
#include "pprnet/io/json_io.h"
#include "test_util.h"

#include <gtest/gtest.h>

#include <cmath>

namespace pprnet::data {
namespace {

using testing::TempDir;
namespace fs = std::filesystem;

Camera tiny_default_camera() {
  Camera c = default_camera();  // (0, 0, 1.4) looking straight down
  c.width = 64;
  c.height = 48;
  c.fu = c.fv = 850.0 * 64 / 506;
  c.cu = 31.5;
  c.cv = 23.5;
  return c;
}

TEST(RenderGt, StackedBricksOcclusionIdsAndFloor) {
  TempDir tmp;
  // Two bricks (80×50×30 mm) lying flat, centred under the camera, the
  // second 50 mm higher and turned a quarter turn: it hides the middle of the first.
  GtInstance low, high;
  low.T_world_obj.t = Vec3(0, 0, 0.015);
  low.segmentation_id = 700;
  high.T_world_obj.R = axis_angle(Vec3::UnitZ(), M_PI / 2);
  high.T_world_obj.t = Vec3(0, 0, 0.065);
  high.segmentation_id = 9;
  io::write_ground_truth(tmp.sub("pair.json"), {low, high});

  RenderGtOptions o;
  o.gt_file = tmp.sub("pair.json");
  o.objects = {ObjectSpec::part("brick")};
  o.camera = tiny_default_camera();
  o.out_dir = tmp.sub("out");
  o.noise = false;
  o.backdrop = Backdrop::kFloor;
  const RenderGtReport r = render_gt_scene(o);
  EXPECT_EQ(r.scene, "pair");
  EXPECT_EQ(r.instances, 2);
  EXPECT_EQ(r.visible, 2);
  EXPECT_EQ(r.depth_pixels, 64 * 48) << "the floor fills the view";

  const SileaneDataset ds(o.out_dir);
  ASSERT_EQ(ds.scene_names(), std::vector<std::string>{"pair"});
  const auto gt = ds.read_ground_truth("pair");
  ASSERT_EQ(gt.size(), 2u);
  EXPECT_EQ(gt[0].segmentation_id, 700) << "valid ids of the gt file are kept";
  EXPECT_EQ(gt[1].segmentation_id, 9);
  EXPECT_GT(gt[0].occlusion_rate, 0.2) << "the lower brick is partly hidden";
  EXPECT_LT(gt[0].occlusion_rate, 0.9);
  EXPECT_NEAR(gt[1].occlusion_rate, 0.0, 1e-12) << "nothing hides the upper brick";
  // Depths: floor at 1.4 m, the top face of the upper brick at 1.4 − 0.08 m.
  const DepthImage d = ds.read_depth_gt("pair");
  const double q = io::depth_quantum(o.camera.clip_start, o.camera.clip_end);
  EXPECT_NEAR(d(0, 0), 1.4, q);
  EXPECT_NEAR(d(32, 24), 1.4 - 0.08, q);
  const Image16 seg = ds.read_segmentation("pair");
  EXPECT_EQ(seg(32, 24), 9);
  EXPECT_EQ(seg(0, 0), 0);
  // Noise off: the noisy depth is the ideal one.
  EXPECT_EQ(ds.read_depth_raw("pair").data,
            io::encode_depth_image(d, o.camera.clip_start, o.camera.clip_end).data);

  // A second gt file of the same options appends; duplicate ids are renumbered.
  high.segmentation_id = 700;
  io::write_ground_truth(tmp.sub("dup.json"), {low, high});
  o.gt_file = tmp.sub("dup.json");
  EXPECT_THROW(render_gt_scene(o), Error) << "existing folder refused without append";
  o.existing = ExistingOutput::kAppend;
  render_gt_scene(o);
  const auto dup = SileaneDataset(o.out_dir).read_ground_truth("dup");
  ASSERT_EQ(dup.size(), 2u);
  EXPECT_EQ(dup[0].segmentation_id, 1);
  EXPECT_EQ(dup[1].segmentation_id, 2);
}

TEST(RenderGt, EmptyBinCaptureIsTheBackdropAloneSharedByTheFolder) {
  TempDir tmp;
  GtInstance g;
  g.T_world_obj.t = Vec3(0, 0, 0.015);
  io::write_ground_truth(tmp.sub("a.json"), {g});
  g.T_world_obj.t = Vec3(0.01, 0, 0.015);
  io::write_ground_truth(tmp.sub("b.json"), {g});
  RenderGtOptions o;
  o.gt_file = tmp.sub("a.json");
  o.objects = {ObjectSpec::part("brick")};
  o.camera = tiny_default_camera();
  o.out_dir = tmp.sub("out");
  o.backdrop = Backdrop::kFloor;
  o.sensor.seed = 5;
  EXPECT_TRUE(render_gt_scene(o).wrote_empty);
  o.gt_file = tmp.sub("b.json");
  o.existing = ExistingOutput::kAppend;
  EXPECT_FALSE(render_gt_scene(o).wrote_empty) << "one capture per folder";

  const SileaneDataset ds(o.out_dir);
  for (const char* scene : {"a", "b"}) {
    const auto empty = ds.read_empty_depth(scene, /*ideal=*/true);
    ASSERT_TRUE(empty.has_value()) << scene;
    const double q = io::depth_quantum(o.camera.clip_start, o.camera.clip_end);
    EXPECT_NEAR((*empty)(32, 24), 1.4, q) << "the floor where the brick lies";
    const auto noisy = ds.read_empty_depth(scene);
    ASSERT_TRUE(noisy.has_value());
    EXPECT_NE(noisy->data, ds.read_depth("a").data);
  }
  // Noise seed of the capture differs from the scene's: the noisy floor
  // pixels away from the brick are not all equal between the two images.
  const DepthImage e = *ds.read_empty_depth("a");
  const DepthImage d = ds.read_depth("a");
  int differ = 0, both = 0;
  for (int v = 0; v < 48; ++v)
    for (int u = 0; u < 10; ++u)
      if (e(u, v) > 0 && d(u, v) > 0) {
        ++both;
        differ += e(u, v) != d(u, v);
      }
  ASSERT_GT(both, 100);
  EXPECT_GT(differ, both / 4);

  // No backdrop: nothing to capture.
  o.backdrop = Backdrop::kNone;
  o.out_dir = tmp.sub("none");
  o.existing = ExistingOutput::kRefuse;
  EXPECT_FALSE(render_gt_scene(o).wrote_empty);
  EXPECT_FALSE(SileaneDataset(o.out_dir).read_empty_depth("b").has_value());
}

TEST(RenderGt, ClassWithoutObjectIsNamed) {
  TempDir tmp;
  GtInstance g;
  g.class_id = 1;
  io::write_ground_truth(tmp.sub("g.json"), {g});
  RenderGtOptions o;
  o.gt_file = tmp.sub("g.json");
  o.objects = {ObjectSpec::part("brick")};
  o.camera = tiny_default_camera();
  o.out_dir = tmp.sub("out");
  try {
    render_gt_scene(o);
    FAIL() << "class 1 without object accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("class 1"), std::string::npos) << e.what();
  }
  EXPECT_THROW(parse_backdrop("wall"), Error);
}

TEST(RenderGt, SileaneBunnyGroundTruth) {
  const fs::path shared(PPRNET_SHARED_DATA_DIR);
  const fs::path gt = shared / "sileane-bunny-sample" / "gt" / "bunny_3_070.json";
  const fs::path mesh = shared / "meshes" / "SileaneBunny.obj";
  const fs::path cam = shared / "sileane-camera_params.txt";
  if (!fs::exists(gt) || !fs::exists(mesh) || !fs::exists(cam))
    GTEST_SKIP() << "reference data not found at " << shared;
  TempDir tmp;
  RenderGtOptions o;
  o.gt_file = gt.string();
  ObjectSpec bunny = ObjectSpec::mesh(mesh.string());
  bunny.poseutils_file = (shared / "sileane-bunny-sample" / "poseutils.json").string();
  o.objects = {bunny};
  // Siléane's camera at a quarter of its resolution.
  o.camera = io::read_camera_params(cam.string());
  const double s = 0.25;
  o.camera.width = static_cast<int>(std::round(o.camera.width * s));
  o.camera.height = static_cast<int>(std::round(o.camera.height * s));
  o.camera.fu *= s;
  o.camera.fv *= s;
  o.camera.cu = (o.camera.cu + 0.5) * s - 0.5;
  o.camera.cv = (o.camera.cv + 0.5) * s - 0.5;
  o.out_dir = tmp.sub("bunny");
  o.backdrop = Backdrop::kFloor;
  render_gt_scene(o);
  const auto theirs = io::read_ground_truth(gt.string());
  const auto ours = SileaneDataset(o.out_dir).read_ground_truth("bunny_3_070");
  ASSERT_EQ(ours.size(), theirs.size());
  // Our occlusion rates follow Siléane's: the instances it says are to be
  // found (rate ≤ 0.5) are visible here, the hidden ones (rate 1) are not.
  int found_visible = 0, to_find = 0, hidden_hidden = 0, hidden = 0;
  double sum_abs = 0;
  for (size_t i = 0; i < ours.size(); ++i) {
    EXPECT_EQ(ours[i].segmentation_id, theirs[i].segmentation_id);
    if (theirs[i].occlusion_rate <= 0.5) {
      ++to_find;
      found_visible += ours[i].occlusion_rate < 0.9;
      sum_abs += std::abs(ours[i].occlusion_rate - theirs[i].occlusion_rate);
    }
    if (theirs[i].occlusion_rate >= 0.999) {
      ++hidden;
      hidden_hidden += ours[i].occlusion_rate > 0.9;
    }
  }
  ASSERT_GT(to_find, 5);
  EXPECT_EQ(found_visible, to_find);
  EXPECT_GE(hidden_hidden, hidden * 9 / 10);
  EXPECT_LT(sum_abs / to_find, 0.15) << "mean |our rate − Siléane's| over instances to find";
}

}  // namespace
}  // namespace pprnet::data
