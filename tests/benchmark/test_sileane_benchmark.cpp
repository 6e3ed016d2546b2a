// The Siléane benchmark (pprnet benchmark sileane): scoring, the table, and a
// whole run on generated piles with an untrained tiny network (no ../shared).
#include "pprnet/benchmark/sileane.h"

#include "data/tiny_dataset.h"
#include "model/model_test_util.h"
#include "pprnet/core/error.h"
#include "pprnet/data/dataset.h"
#include "pprnet/io/poseutils_io.h"
#include "pprnet/model/checkpoint.h"

#include <gtest/gtest.h>

#include <unistd.h>
#include <filesystem>

namespace pprnet::benchmark {
namespace {

namespace fs = std::filesystem;

fs::path temp_root(const std::string& tag) {
  const fs::path p =
      fs::temp_directory_path() / ("pprnet_bm_" + tag + "_" + std::to_string(::getpid()));
  fs::remove_all(p);
  fs::create_directories(p);
  return p;
}

/// A scene of `n` unoccluded instances in a row; results at the gt poses
/// shifted along x by `shift` metres.
eval::SceneInput scene(const std::string& name, int n, double shift) {
  eval::SceneInput s;
  s.name = name;
  for (int i = 0; i < n; ++i) {
    GtInstance g;
    g.T_world_obj.t = Vec3(0.2 * i, 0, 0);
    g.occlusion_rate = 0.1;
    s.gt.push_back(g);
    ScoredPose d;
    d.T_world_obj = g.T_world_obj;
    d.T_world_obj.t.x() += shift;
    d.score = 1.0 - 0.01 * i;
    s.results.push_back(d);
  }
  return s;
}

PoseUtils bunny_like_poseutils() {
  PoseUtils pu;
  pu.Lambda = Mat3::Identity() * 0.03;
  pu.distance_threshold = 0.02;  // 0.1 × a 0.2 m diameter
  return pu;
}

TEST(SileaneBenchmark, ScoresPooledPerSeedAndStrict) {
  const PoseUtils pu = bunny_like_poseutils();
  const double strict = 0.004;  // 0.02 × diameter
  // Seed 1: exact poses; seed 2: 10 mm off (inside 20 mm, outside 4 mm).
  const std::vector<eval::SceneInput> scenes = {scene("s1_a", 5, 0), scene("s1_b", 3, 0),
                                                scene("s2_a", 5, 0.010), scene("s2_b", 3, 0.010)};
  const MethodScore m = score_results(scenes, pu, strict, {"s1_", "s2_"});
  EXPECT_NEAR(m.ap, 1.0, 1e-9) << "every result is within the 0.1 d threshold";
  ASSERT_EQ(m.ap_per_seed.size(), 2u);
  EXPECT_NEAR(m.ap_per_seed[0], 1.0, 1e-9);
  EXPECT_NEAR(m.ap_per_seed[1], 1.0, 1e-9);
  EXPECT_GT(m.ap_strict, 0.2) << "seed 1's exact poses pass the strict threshold";
  EXPECT_LT(m.ap_strict, 0.8) << "seed 2's 10 mm errors do not";
  EXPECT_EQ(m.detections, 16);
  // A prefix with no scene adds no per-seed figure; a bad threshold is refused.
  EXPECT_EQ(score_results(scenes, pu, strict, {"s9_"}).ap_per_seed.size(), 0u);
  EXPECT_THROW(score_results(scenes, pu, 0.0, {}), Error);
  EXPECT_THROW(score_results({}, pu, strict, {}), Error);
}

TEST(SileaneBenchmark, TableHasOurRowsBesideThePublishedFigures) {
  SileaneBenchmarkReport r;
  r.model = "bunny.ckpt";
  r.score = "agreement";
  r.network_passes = 4;
  r.piles = 11;
  r.seeds = 3;
  r.scenes = 33;
  r.to_find = 500;
  r.threshold = 0.0234;
  r.strict_threshold = 0.00469;
  MethodScore m;
  m.method = "pprnet";
  m.crop = "empty-bin";
  m.ap = 0.6543;
  m.ap_strict = 0.1234;
  m.ap_per_seed = {0.6, 0.7};
  r.rows.push_back(m);
  const std::string t = format_table(r);
  EXPECT_NE(t.find("0.654"), std::string::npos) << t;
  EXPECT_NE(t.find("0.123"), std::string::npos) << t;
  EXPECT_NE(t.find("0.650 ± 0.071"), std::string::npos) << t;
  for (const auto& p : published_sileane_bunny()) {
    EXPECT_NE(t.find(p.method), std::string::npos) << p.method;
    EXPECT_NE(t.find(fmt::format("{:.2f}", p.ap)), std::string::npos) << p.method;
  }
  EXPECT_NE(t.find("23.4 mm"), std::string::npos) << t;
  EXPECT_NE(t.find("AP (0.02 d)"), std::string::npos) << t;
  EXPECT_NE(t.find("4 network pass(es), detections scored by agreement"), std::string::npos) << t;
  const auto j = to_json(r);
  EXPECT_EQ(j["score"], "agreement");
  EXPECT_EQ(j["network_passes"], 4);
  EXPECT_EQ(j["rows"][0]["ap"].get<double>(), 0.6543);
  EXPECT_EQ(j["published"].size(), published_sileane_bunny().size());
  // The published table of the issue.
  std::map<std::string, double> pub;
  for (const auto& p : published_sileane_bunny()) pub[p.method] = p.ap;
  EXPECT_EQ(pub.at("PPR-Net"), 0.82);
  EXPECT_EQ(pub.at("PPR-Net + ICP"), 0.89);
  EXPECT_EQ(pub.at("PPR-Net++"), 0.99);
  EXPECT_EQ(pub.at("PPF (Drost et al.)"), 0.29);
}

TEST(SileaneBenchmark, MissingInputsAreNamed) {
  const fs::path root = temp_root("missing");
  try {
    sileane_inputs(root.string());
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("sileane-bunny-sample"), std::string::npos) << e.what();
  }
  fs::create_directories(root / "sileane-bunny-sample" / "gt");
  try {
    sileane_inputs(root.string());
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("poseutils.json"), std::string::npos) << e.what();
  }
  fs::remove_all(root);
}

TEST(SileaneBenchmark, RunsOnGeneratedPilesAndReusesItsRenders) {
  const fs::path root = temp_root("run");
  const std::string src = (root / "src").string();
  data::testing::make_tiny_dataset(src, 2, 4);
  const data::SileaneDataset ds(src);
  // The generated dataset stands in for Siléane's files: its gt, mesh,
  // poseutils (canonical frame) and camera.
  SileaneBenchmarkOptions o;
  o.inputs.gt_dir = (fs::path(src) / "gt").string();
  o.inputs.mesh = ds.mesh_path(0);
  o.inputs.poseutils = (root / "poseutils.json").string();
  io::write_poseutils(o.inputs.poseutils, ds.poseutils(0));
  o.inputs.camera = (fs::path(src) / "camera_params.txt").string();
  o.model = (root / "tiny.ckpt").string();
  {
    torch::manual_seed(3);
    model::PPRNet net(model::testing::tiny_config(1, 64));
    nlohmann::json classes = nlohmann::json::array();
    classes.push_back({{"name", "brick"}, {"poseutils", io::poseutils_to_json(ds.poseutils(0))}});
    model::save_checkpoint(o.model, net, nullptr, 0, {{"classes", classes}});
  }
  o.out_dir = (root / "out").string();
  o.seeds = 2;
  o.ppf = false;
  o.progress = false;
  o.threads = 1;

  const SileaneBenchmarkReport r = run_sileane_benchmark(o);
  EXPECT_EQ(r.piles, 2);
  EXPECT_EQ(r.scenes, 4) << "2 piles x 2 seeds";
  ASSERT_EQ(r.rows.size(), 4u) << "empty-bin and none, each without and with ICP";
  EXPECT_EQ(r.rows[0].crop, "empty-bin");
  EXPECT_EQ(r.rows[2].crop, "none");
  EXPECT_EQ(r.rows[1].method, "pprnet + ICP");
  for (const auto& m : r.rows) {
    EXPECT_GE(m.ap, 0.0);
    EXPECT_LE(m.ap, 1.0);
    EXPECT_EQ(m.ap_per_seed.size(), 2u);
    EXPECT_GT(m.ms_per_scene, 0.0);
  }
  EXPECT_NEAR(r.strict_threshold, r.threshold * 0.2, 1e-12);
  // Instances to find: by the input gt files' own occlusion rates (both seeds).
  int to_find = 0;
  for (const auto& name : ds.scene_names())
    for (const auto& g : ds.read_ground_truth(name)) to_find += g.occlusion_rate <= 0.5;
  EXPECT_EQ(r.to_find, 2 * to_find);
  EXPECT_TRUE(fs::exists(fs::path(o.out_dir) / "report.json"));
  EXPECT_TRUE(fs::exists(fs::path(o.out_dir) / "table.md"));
  // The renders: both seeds of each pile, the backdrop's capture, distinct noise.
  const data::SileaneDataset rendered((fs::path(o.out_dir) / "scenes").string());
  ASSERT_EQ(rendered.num_scenes(), 4u);
  const std::string a = rendered.scene_names()[0];
  EXPECT_EQ(a.rfind("s1_", 0), 0u) << a;
  EXPECT_TRUE(rendered.read_empty_depth(a).has_value());
  const std::string twin = "s2_" + a.substr(3);
  ASSERT_TRUE(rendered.has_scene(twin));
  EXPECT_EQ(rendered.read_depth_gt(a).data, rendered.read_depth_gt(twin).data)
      << "same poses, same ideal depth";
  EXPECT_NE(rendered.read_depth(a).data, rendered.read_depth(twin).data) << "other noise";

  // A second run reuses the renders (their files are untouched).
  const auto stamp = fs::last_write_time(rendered.depth_path(a));
  o.icp = false;
  o.crops.resize(1);
  const SileaneBenchmarkReport again = run_sileane_benchmark(o);
  EXPECT_EQ(fs::last_write_time(rendered.depth_path(a)), stamp);
  ASSERT_EQ(again.rows.size(), 1u);
  EXPECT_EQ(again.rows[0].ap, r.rows[0].ap) << "same renders, same model, same figure";

  // The oracle crop is not a benchmark figure.
  o.crops[0].kind = cloud::CropKind::OracleSegmentation;
  EXPECT_THROW(run_sileane_benchmark(o), Error);
  fs::remove_all(root);
}

}  // namespace
}  // namespace pprnet::benchmark
