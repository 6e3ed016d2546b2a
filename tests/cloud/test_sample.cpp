#include "pprnet/cloud/normals.h"
#include "pprnet/cloud/point_cloud.h"
#include "pprnet/cloud/sample.h"
#include "pprnet/core/error.h"

#include <gtest/gtest.h>

#include <cstring>
#include <filesystem>
#include <fstream>
#include <numeric>
#include <random>

namespace pprnet::cloud {
namespace {

// A small downward-looking camera (Siléane-like orientation).
Camera small_camera() {
  Camera c;
  c.width = 40;
  c.height = 30;
  c.fu = c.fv = 50;
  c.cu = 19.5;
  c.cv = 14.5;
  c.clip_start = 0.5;
  c.clip_end = 2.0;
  c.T_world_cam.R = Eigen::Vector3d(1, -1, -1).asDiagonal();
  c.T_world_cam.t = Vec3(0.05, -0.02, 1.2);
  return c;
}

// Floor at 1.2 m; two "instances": a square patch at 1.0 m (id 7) and one at
// 1.1 m (id 9), the rest of the picture floor (id 0).
struct Scene {
  Camera cam = small_camera();
  DepthImage depth;
  Image16 seg;
  std::vector<GtInstance> gt;
};

Scene make_scene() {
  Scene s;
  s.depth = DepthImage(s.cam.width, s.cam.height, 1, 1.2f);
  s.seg = Image16(s.cam.width, s.cam.height, 1, 0);
  for (int y = 5; y < 15; ++y)
    for (int x = 5; x < 15; ++x) {
      s.depth(x, y) = 1.0f;
      s.seg(x, y) = 7;
    }
  for (int y = 18; y < 23; ++y)
    for (int x = 25; x < 30; ++x) {
      s.depth(x, y) = 1.1f;
      s.seg(x, y) = 9;
    }
  s.depth(0, 0) = 0.0f;  // a hole
  GtInstance a, b, hidden;
  a.segmentation_id = 7;
  a.T_world_obj.t = Vec3(0.1, 0.0, 0.2);
  a.T_world_obj.R = axis_angle(Vec3(1, 2, 3), 0.7);
  a.occlusion_rate = 0.1;
  b.segmentation_id = 9;
  b.T_world_obj.t = Vec3(-0.1, 0.05, 0.1);
  b.occlusion_rate = 0.6;
  hidden.segmentation_id = 11;  // no pixels
  hidden.occlusion_rate = 1.0;
  s.gt = {a, b, hidden};
  return s;
}

TEST(DepthToCloud, BackProjectionReprojectsToItsPixel) {
  const Scene s = make_scene();
  const PointCloud c = depth_to_cloud(s.depth, s.cam);
  ASSERT_EQ(c.size(), s.depth.num_pixels() - 1);  // one hole
  for (size_t i = 0; i < c.size(); ++i) {
    const Vec2 uv = s.cam.project(c.points[i].cast<double>());
    const int px = c.pixel[i];
    EXPECT_NEAR(uv.x(), px % s.cam.width, 1e-4);
    EXPECT_NEAR(uv.y(), px / s.cam.width, 1e-4);
    EXPECT_NEAR(c.points[i].z(), s.depth.data[px], 1e-6);
  }
}

TEST(DepthToCloud, CropModesRemoveTheBackground) {
  const Scene s = make_scene();
  CropOptions seg;
  seg.mode = CropOptions::Mode::Segmentation;
  EXPECT_EQ(depth_to_cloud(s.depth, s.cam, seg, &s.seg).size(), 100u + 25u);

  // Empty-bin reference: the floor everywhere.
  DepthImage ref(s.cam.width, s.cam.height, 1, 1.2f);
  CropOptions refc;
  refc.mode = CropOptions::Mode::ReferenceDepth;
  refc.reference = &ref;
  EXPECT_EQ(depth_to_cloud(s.depth, s.cam, refc).size(), 125u);

  // A world box above the floor (floor at world z = 0; patches at z 0.2 and 0.1).
  CropOptions box;
  box.mode = CropOptions::Mode::BinBox;
  box.box_world = Eigen::AlignedBox3d(Vec3(-1, -1, 0.05), Vec3(1, 1, 0.5));
  EXPECT_EQ(depth_to_cloud(s.depth, s.cam, box).size(), 125u);

  CropOptions missing;
  missing.mode = CropOptions::Mode::Segmentation;
  EXPECT_THROW(depth_to_cloud(s.depth, s.cam, missing, nullptr), Error);
}

TEST(DepthToCloud, RejectsSizeMismatch) {
  const Scene s = make_scene();
  DepthImage wrong(10, 10, 1, 1.0f);
  EXPECT_THROW(depth_to_cloud(wrong, s.cam), Error);
}

TEST(Resample, SubsetWithoutRepeatsAndRepeatsWhenShort) {
  std::vector<Vec3f> pts(100);
  std::mt19937 rng(1);
  std::uniform_real_distribution<float> u(-1, 1);
  for (auto& p : pts) p = Vec3f(u(rng), u(rng), u(rng));
  for (auto mode : {Resample::Random, Resample::FarthestPoint}) {
    auto idx = resample_indices(pts, 40, mode, 3);
    ASSERT_EQ(idx.size(), 40u);
    std::sort(idx.begin(), idx.end());
    EXPECT_EQ(std::unique(idx.begin(), idx.end()), idx.end());
    auto more = resample_indices(pts, 250, mode, 3);
    ASSERT_EQ(more.size(), 250u);
    std::vector<int> seen(100, 0);
    for (int i : more) seen[i]++;
    for (int c : seen) EXPECT_GE(c, 1);  // every point kept before repeating
  }
  EXPECT_EQ(resample_indices(pts, 40, Resample::Random, 5),
            resample_indices(pts, 40, Resample::Random, 5));
  EXPECT_THROW(resample_indices({}, 10, Resample::Random, 0), Error);
}

TEST(Resample, GatherTakesThePointsOfTheIndicesAndChecksThem) {
  const PointSet pts{{0, 0, 1}, {1, 0, 1}, {2, 0, 1}};
  const PointSet g = gather(pts, {2, 0, 2});
  ASSERT_EQ(g.size(), 3u);
  EXPECT_EQ(g[0], pts[2]);
  EXPECT_EQ(g[1], pts[0]);
  EXPECT_EQ(g[2], pts[2]);
  // A PointSet is [N, 3] packed floats: the network reads it in place.
  EXPECT_EQ(g.data()->data()[3 * 1 + 0], 0.0f);
  EXPECT_EQ(g.data()->data()[3 * 2 + 0], 2.0f);
  EXPECT_TRUE(gather(pts, {}).empty());
  EXPECT_THROW(gather(pts, {3}), Error);
  EXPECT_THROW(gather(pts, {-1}), Error);
}

// Regression: when short (fewer points than asked for) the result began with
// the points in input order — image row order — so the network's ball query
// (first K points in a ball) saw one-sided neighbourhoods on sparse scenes
// (L-bracket demo scenes with 1–5 parts: every pose 16–18 mm off).
TEST(Resample, ShortCloudsComeOutShuffled) {
  std::vector<Vec3f> pts(300, Vec3f::Zero());
  const auto idx = resample_indices(pts, 1000, Resample::Random, 7);
  ASSERT_EQ(idx.size(), 1000u);
  int in_order = 0;
  for (size_t i = 1; i < 300; ++i) in_order += idx[i] == idx[i - 1] + 1;
  EXPECT_LT(in_order, 30) << "the first points are still in input order";
  std::vector<int> seen(300, 0);
  for (int i : idx) seen[static_cast<size_t>(i)]++;
  for (int c : seen) EXPECT_GE(c, 1);
}

TEST(Resample, FarthestPointSpreadsBetterThanClusters) {
  // Two clusters of very different sizes: FPS must take points from both.
  std::vector<Vec3f> pts;
  for (int i = 0; i < 1000; ++i) pts.emplace_back(0.001f * (i % 10), 0.001f * (i / 10 % 10), 0);
  for (int i = 0; i < 5; ++i) pts.emplace_back(1.0f + 0.001f * i, 0, 0);
  const auto idx = resample_indices(pts, 10, Resample::FarthestPoint, 0);
  int far = 0;
  for (int i : idx) far += i >= 1000;
  EXPECT_GE(far, 1);
}

TEST(MakeSample, LabelsFollowTheGroundTruth) {
  const Scene s = make_scene();
  SampleOptions o;
  o.num_points = 64;
  const Sample smp = make_sample_from_scene(s.depth, s.seg, s.gt, s.cam, o);
  ASSERT_EQ(smp.num_points(), 64u);
  ASSERT_EQ(smp.instances.size(), 3u);
  EXPECT_EQ(smp.instances[0].num_points, 100);
  EXPECT_EQ(smp.instances[1].num_points, 25);
  EXPECT_EQ(smp.instances[2].num_points, 0);
  EXPECT_DOUBLE_EQ(smp.instances[0].visibility, 1.0);   // N_i / N_max
  EXPECT_DOUBLE_EQ(smp.instances[1].visibility, 0.25);
  const Pose T_cam_world = s.cam.T_world_cam.inverse();
  for (size_t k = 0; k < smp.num_points(); ++k) {
    const int inst = smp.instance[k];
    ASSERT_TRUE(inst == 0 || inst == 1);
    const Pose T = T_cam_world * s.gt[inst].T_world_obj;
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(smp.centre[3 * k + c], T.t[c], 1e-6);
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) EXPECT_NEAR(smp.rotation[9 * k + 3 * r + c], T.R(r, c), 1e-6);
    EXPECT_FLOAT_EQ(smp.visibility[k], inst == 0 ? 1.0f : 0.25f);
  }
  SampleOptions occ = o;
  occ.visibility = VisibilityLabel::OcclusionRate;
  const Sample smp2 = make_sample_from_scene(s.depth, s.seg, s.gt, s.cam, occ);
  EXPECT_NEAR(smp2.instances[1].visibility, 0.4, 1e-12);
}

TEST(MakeSample, EmptySceneAndDuplicateIdsAreErrors) {
  Scene s = make_scene();
  Image16 none(s.cam.width, s.cam.height, 1, 0);
  SampleOptions o;
  o.num_points = 16;
  EXPECT_THROW(make_sample_from_scene(s.depth, none, s.gt, s.cam, o), Error);
  s.gt[1].segmentation_id = 7;
  EXPECT_THROW(make_sample_from_scene(s.depth, s.seg, s.gt, s.cam, o), Error);
}

TEST(MakeSample, NormalsAreTheWholeCloudsAtEachDrawnPoint) {
  // Each sample point's normal is the one estimated on the whole cloud (all
  // its points, before the resampling), not on the drawn ones. The first
  // patch is bent (a parabola in x), so that neighbourhoods matter.
  Scene s = make_scene();
  for (int y = 5; y < 15; ++y)
    for (int x = 5; x < 15; ++x)
      s.depth(x, y) = 1.0f + 0.004f * static_cast<float>((x - 10) * (x - 10));
  SampleOptions o;
  o.num_points = 40;
  const Sample plain = make_sample_from_scene(s.depth, s.seg, s.gt, s.cam, o);
  EXPECT_TRUE(plain.normal.empty());
  o.normal_neighbours = 16;
  const Sample smp = make_sample_from_scene(s.depth, s.seg, s.gt, s.cam, o);
  ASSERT_EQ(smp.normal.size(), 3 * smp.num_points());
  EXPECT_EQ(smp.xyz, plain.xyz);  // the same points, normals added
  CropOptions crop;
  crop.mode = CropOptions::Mode::Segmentation;
  const PointCloud cloud = depth_to_cloud(s.depth, s.cam, crop, &s.seg);
  NormalOptions no;
  no.k = 16;
  std::vector<int32_t> every(cloud.size());
  std::iota(every.begin(), every.end(), 0);
  const PointSet whole = estimate_normals_at(cloud, s.cam, every, no);
  const PointSet drawn_only = estimate_normals(smp.xyz, no);
  int differs_from_drawn_only = 0;
  for (size_t k = 0; k < smp.num_points(); ++k) {
    const Eigen::Map<const Vec3f> n(&smp.normal[3 * k]);
    EXPECT_NEAR(n.norm(), 1.0f, 1e-5f);
    size_t i = 0;
    while (i < cloud.size() && cloud.points[i] != smp.xyz[k]) ++i;
    ASSERT_LT(i, cloud.size());
    EXPECT_EQ(Vec3f(n), whole[i]) << "point " << k;
    differs_from_drawn_only += (n - drawn_only[k]).norm() > 1e-3f;
  }
  EXPECT_GT(differs_from_drawn_only, 0);
}

class SampleFile : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = std::filesystem::temp_directory_path() /
           ("pprnet_sample_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    std::filesystem::create_directories(dir_);
  }
  void TearDown() override { std::filesystem::remove_all(dir_); }
  std::filesystem::path dir_;
};

TEST_F(SampleFile, RoundTripIsExact) {
  const Scene s = make_scene();
  SampleOptions o;
  o.num_points = 50;
  const Sample a = make_sample_from_scene(s.depth, s.seg, s.gt, s.cam, o);
  const std::string path = (dir_ / "a.pprs").string();
  write_sample(path, a);
  const Sample b = read_sample(path);
  EXPECT_EQ(a.xyz, b.xyz);
  EXPECT_EQ(a.instance, b.instance);
  EXPECT_EQ(a.class_id, b.class_id);
  EXPECT_EQ(a.centre, b.centre);
  EXPECT_EQ(a.rotation, b.rotation);
  EXPECT_EQ(a.visibility, b.visibility);
  ASSERT_EQ(a.instances.size(), b.instances.size());
  for (size_t i = 0; i < a.instances.size(); ++i) {
    EXPECT_EQ(a.instances[i].num_points, b.instances[i].num_points);
    EXPECT_EQ(a.instances[i].T_cam_obj.matrix(), b.instances[i].T_cam_obj.matrix());
  }
}

TEST_F(SampleFile, NormalsRoundTripInAVersion2FileAndPlainFilesStayVersion1) {
  const Scene s = make_scene();
  SampleOptions o;
  o.num_points = 50;
  const std::string plain = (dir_ / "plain.pprs").string(), with = (dir_ / "with.pprs").string();
  write_sample(plain, make_sample_from_scene(s.depth, s.seg, s.gt, s.cam, o));
  o.normal_neighbours = 16;
  const Sample a = make_sample_from_scene(s.depth, s.seg, s.gt, s.cam, o);
  write_sample(with, a);
  auto version = [](const std::string& p) {
    std::ifstream in(p, std::ios::binary);
    char head[8];
    in.read(head, 8);
    uint32_t v;
    std::memcpy(&v, head + 4, 4);
    return v;
  };
  EXPECT_EQ(version(plain), 1u);
  EXPECT_EQ(version(with), 2u);
  EXPECT_EQ(std::filesystem::file_size(with), std::filesystem::file_size(plain) + 50 * 3 * 4);
  const Sample b = read_sample(with);
  EXPECT_EQ(a.normal, b.normal);
  EXPECT_EQ(a.xyz, b.xyz);
  EXPECT_EQ(a.visibility, b.visibility);
  EXPECT_TRUE(read_sample(plain).normal.empty());
  std::filesystem::resize_file(with, std::filesystem::file_size(with) - 13);
  try {
    read_sample(with);
    FAIL() << "no error for a truncated file";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("truncated"), std::string::npos) << e.what();
  }
  Sample bad = a;
  bad.normal.pop_back();
  EXPECT_THROW(write_sample((dir_ / "bad.pprs").string(), bad), Error);
  EXPECT_FALSE(std::filesystem::exists(dir_ / "bad.pprs"));
}

TEST_F(SampleFile, TruncatedOrForeignFilesAreNamedErrors) {
  const Scene s = make_scene();
  SampleOptions o;
  o.num_points = 50;
  const std::string path = (dir_ / "a.pprs").string();
  write_sample(path, make_sample_from_scene(s.depth, s.seg, s.gt, s.cam, o));
  const auto size = std::filesystem::file_size(path);
  std::filesystem::resize_file(path, size - 7);
  try {
    read_sample(path);
    FAIL() << "no error for a truncated file";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("truncated"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
  }
  std::ofstream(dir_ / "junk.pprs") << "not a sample";
  EXPECT_THROW(read_sample((dir_ / "junk.pprs").string()), Error);
  EXPECT_THROW(read_sample((dir_ / "missing.pprs").string()), Error);
}

// Augmentation moves labels with the points: each point's coordinates in its
// object's frame, R^T (p - centre), are unchanged by the scene rotation.
TEST(Augment, RotationKeepsObjectFrameCoordinates) {
  const Scene s = make_scene();
  SampleOptions o;
  o.num_points = 80;
  Sample a = make_sample_from_scene(s.depth, s.seg, s.gt, s.cam, o);
  const Sample before = a;
  AugmentOptions opt;
  opt.rotate_z_max_deg = 180;
  for (uint64_t seed = 0; seed < 20; ++seed) {
    a = before;
    augment(a, opt, seed);
    for (size_t k = 0; k < a.num_points(); ++k) {
      auto local = [](const Sample& x, size_t k) {
        Eigen::Map<const Eigen::Matrix<float, 3, 3, Eigen::RowMajor>> R(&x.rotation[9 * k]);
        const Vec3f d = x.xyz[k] - Eigen::Map<const Vec3f>(&x.centre[3 * k]);
        return Vec3f(R.transpose() * d);
      };
      EXPECT_LT((local(a, k) - local(before, k)).norm(), 1e-5);
      Eigen::Map<const Eigen::Matrix<float, 3, 3, Eigen::RowMajor>> R(&a.rotation[9 * k]);
      EXPECT_TRUE(is_rotation(R.cast<double>(), 1e-5));
      EXPECT_FLOAT_EQ(a.xyz[k].z(), before.xyz[k].z());  // about the camera z
    }
  }
}

TEST(Augment, NormalsTurnWithTheSceneAndStayWithTheirPoints) {
  // The scene rotation Rz is read off a part point's rotation label
  // (R' = Rz R); every normal must be Rz n. Dropout copies a point's normal
  // with its coordinates.
  const Scene s = make_scene();
  SampleOptions o;
  o.num_points = 80;
  o.normal_neighbours = 16;
  const Sample before = make_sample_from_scene(s.depth, s.seg, s.gt, s.cam, o);
  size_t part = 0;
  while (before.instance[part] < 0) ++part;
  AugmentOptions opt;
  opt.rotate_z_max_deg = 180;
  for (uint64_t seed = 0; seed < 10; ++seed) {
    Sample a = before;
    augment(a, opt, seed);
    using M = Eigen::Map<const Eigen::Matrix<float, 3, 3, Eigen::RowMajor>>;
    const Eigen::Matrix3f Rz = M(&a.rotation[9 * part]) * M(&before.rotation[9 * part]).transpose();
    for (size_t k = 0; k < a.num_points(); ++k) {
      const Vec3f want = Rz * Eigen::Map<const Vec3f>(&before.normal[3 * k]);
      EXPECT_LT((Eigen::Map<const Vec3f>(&a.normal[3 * k]) - want).norm(), 1e-5f) << k;
    }
  }
  Sample d = before;
  AugmentOptions drop;
  drop.rotate_z_max_deg = 0;
  drop.dropout_max = 0.9;
  augment(d, drop, 7);
  int moved = 0;
  for (size_t k = 0; k < d.num_points(); ++k) {
    size_t src = 0;  // the original point it now is a copy of (or itself)
    while (src < before.num_points() && before.xyz[src] != d.xyz[k]) ++src;
    ASSERT_LT(src, before.num_points());
    moved += src != k;
    for (int c = 0; c < 3; ++c) EXPECT_EQ(d.normal[3 * k + c], before.normal[3 * src + c]);
  }
  EXPECT_GT(moved, 0);
}

TEST(Augment, DropoutKeepsSizeAndConsistency) {
  const Scene s = make_scene();
  SampleOptions o;
  o.num_points = 100;
  Sample a = make_sample_from_scene(s.depth, s.seg, s.gt, s.cam, o);
  AugmentOptions opt;
  opt.rotate_z_max_deg = 0;
  opt.dropout_max = 0.5;
  opt.jitter_sigma = 0.001;
  augment(a, opt, 42);
  ASSERT_EQ(a.num_points(), 100u);
  for (size_t k = 0; k < a.num_points(); ++k) {
    const int inst = a.instance[k];
    ASSERT_GE(inst, 0);
    EXPECT_FLOAT_EQ(a.visibility[k], static_cast<float>(a.instances[inst].visibility));
  }
  Sample b = make_sample_from_scene(s.depth, s.seg, s.gt, s.cam, o);
  augment(b, opt, 42);
  EXPECT_EQ(a.xyz, b.xyz);  // deterministic
}

}  // namespace
}  // namespace pprnet::cloud
