// Bulk piles rendered (occlusion statistics), empty-bin images, dataset stats.
#include "pprnet/core/error.h"
#include "pprnet/data/dataset_stats.h"
#include "pprnet/data/generate.h"
#include "pprnet/io/png_io.h"
#include "test_util.h"

#include <gtest/gtest.h>

#include <fstream>

namespace pprnet::data {
namespace {

using testing::all_files;
using testing::TempDir;
using testing::write_bytes;
namespace fs = std::filesystem;

// 20 hex nuts heaped (one cycle), a 128×120 camera re-placed above the tote.
GenerateOptions small_bulk(const std::string& out) {
  GenerateOptions o;
  o.objects = {ObjectSpec::part("hex_nut")};
  o.out_dir = out;
  o.num_scenes = 20;
  o.max_instances = 20;
  o.seed = 5;
  o.camera = default_camera();
  o.camera.width = 128;
  o.camera.height = 120;
  o.camera.fu = o.camera.fv = 850.0 * 128 / 506;
  o.camera.cu = 63.5;
  o.camera.cv = 59.5;
  o.pile_mode = PileMode::kBulk;
  o.pile.max_steps_per_drop = 480;  // 2 s a drop: keeps the test's physics time small
  o.threads = 1;
  o.progress = false;
  return o;
}

TEST(BulkGenerate, SmallBulkPileHidesMostParts) {
  TempDir tmp;
  const GenerateOptions o = small_bulk(tmp.sub("bulk"));
  const GenerateReport r = generate_dataset(o);
  ASSERT_EQ(r.scenes_written, 20);
  const SileaneDataset ds(o.out_dir);
  // The manifest records the sized tote and the re-placed camera.
  const auto& opts = ds.manifest()->options;
  EXPECT_EQ(opts.at("pile_mode").at("mode"), "bulk");
  EXPECT_LT(opts.at("pile").at("tote").at("length").get<double>(), 0.2);
  EXPECT_LT(ds.camera().T_world_cam.t.z(), 0.6);
  // The last scene (20 parts) counted: most parts are partly hidden.
  DatasetStatsOptions so;
  so.min_instances = 18;
  const DatasetStats s = dataset_stats(o.out_dir, so);
  ASSERT_GE(s.scenes, 1);
  int64_t partly = 0;
  for (const auto& name : ds.scene_names()) {
    const auto gt = ds.read_ground_truth(name);
    if (gt.size() < 18) continue;
    for (const auto& g : gt) partly += g.occlusion_rate > 0.05;
  }
  EXPECT_GT(static_cast<double>(partly) / s.instances, 0.5)
      << "share at most half visible " << 1 - s.share_half_visible;
  EXPECT_LT(s.share_half_visible, 0.95);
  // The scatter tote for comparison: the same 20 nuts lie nearly all visible.
  GenerateOptions sc = o;
  sc.out_dir = tmp.sub("scatter");
  sc.pile_mode = PileMode::kScatter;
  generate_dataset(sc);
  EXPECT_GT(dataset_stats(sc.out_dir, so).share_half_visible, s.share_half_visible);
}

TEST(EmptyBin, WrittenPerCycleReadBackDeterministic) {
  TempDir tmp;
  GenerateOptions o = small_bulk(tmp.sub("a"));
  o.num_scenes = 5;
  o.max_instances = 2;  // cycles of 2, 2, 1 scenes
  generate_dataset(o);
  const SileaneDataset ds(o.out_dir);
  ASSERT_EQ(ds.num_scenes(), 5u);
  for (const auto& name : ds.scene_names()) {
    const std::string p = ds.empty_depth_path(name), pg = ds.empty_depth_path(name, true);
    ASSERT_FALSE(p.empty()) << name;
    ASSERT_FALSE(pg.empty()) << name;
    EXPECT_EQ(fs::path(p).filename().string(), name.substr(0, name.rfind('_')) + ".PNG");
    EXPECT_EQ(fs::path(pg).parent_path().filename().string(), "empty_gt");
    const auto e = ds.read_empty_depth(name), eg = ds.read_empty_depth(name, true);
    ASSERT_TRUE(e && eg);
    EXPECT_EQ(e->width, ds.camera().width);
    // The ideal empty bin is the floor and walls: depth everywhere in view,
    // never nearer than any scene's depth at the same pixel.
    const DepthImage scene = ds.read_depth_gt(name);
    int64_t floor_px = 0, noisy_differs = 0;
    for (size_t i = 0; i < eg->data.size(); ++i) {
      if (eg->data[i] > 0) ++floor_px;
      if (scene.data[i] > 0 && eg->data[i] > 0) {
        EXPECT_GE(eg->data[i], scene.data[i] - 1e-4);
      }
      noisy_differs += e->data[i] != eg->data[i];
    }
    EXPECT_GT(floor_px, static_cast<int64_t>(eg->data.size() * 9 / 10));
    EXPECT_GT(noisy_differs, 0);
  }
  // Cycles differ in noise only; the same cycle is byte-identical run to run.
  GenerateOptions b = o;
  b.out_dir = tmp.sub("b");
  generate_dataset(b);
  const auto fa = all_files(o.out_dir), fb = all_files(b.out_dir);
  ASSERT_TRUE(fa.count("empty/scene_0000.PNG") && fa.count("empty/scene_0002.PNG"));
  EXPECT_EQ(fa.at("empty/scene_0000.PNG"), fb.at("empty/scene_0000.PNG"));
  EXPECT_EQ(fa.at("empty_gt/scene_0001.PNG"), fb.at("empty_gt/scene_0001.PNG"));
  EXPECT_NE(fa.at("empty/scene_0000.PNG"), fa.at("empty/scene_0001.PNG"));
  EXPECT_EQ(fa.at("empty_gt/scene_0000.PNG"), fa.at("empty_gt/scene_0001.PNG"));
  // A scene without its empty image: removed ones come back on --append.
  fs::remove(fs::path(o.out_dir) / "empty" / "scene_0001.PNG");
  EXPECT_TRUE(ds.empty_depth_path("scene_0001_001").empty());
  EXPECT_FALSE(ds.read_empty_depth("scene_0001_001").has_value());
  o.existing = ExistingOutput::kAppend;
  generate_dataset(o);
  EXPECT_EQ(all_files(o.out_dir), fa);
}

TEST(EmptyBin, OneImageServesAUsersFolder) {
  TempDir tmp;
  GenerateOptions o = small_bulk(tmp.sub("d"));
  o.num_scenes = 1;
  o.max_instances = 1;
  generate_dataset(o);
  // Rename the scene and its cycle's image the way a user's folder has them.
  const fs::path d(o.out_dir);
  for (const char* sub : {"depth", "depth_gt", "segmentation"})
    fs::rename(d / sub / "scene_0000_001.PNG", d / sub / "shot.PNG");
  fs::rename(d / "gt" / "scene_0000_001.json", d / "gt" / "shot.json");
  fs::rename(d / "empty" / "scene_0000.PNG", d / "empty.PNG");
  fs::remove_all(d / "empty_gt");
  const SileaneDataset ds(o.out_dir);
  EXPECT_EQ(ds.empty_depth_path("shot"), (d / "empty.PNG").string());
  EXPECT_TRUE(ds.empty_depth_path("shot", true).empty());
  EXPECT_TRUE(ds.read_empty_depth("shot").has_value());
}

void write_gt(const std::string& path, const std::vector<double>& rates) {
  std::string j = "[";
  for (size_t i = 0; i < rates.size(); ++i)
    j += fmt::format(
        "{}{{\"R\": [[1,0,0],[0,1,0],[0,0,1]], \"t\": [0,0,0], \"segmentation_id\": {}, "
        "\"occlusion_rate\": {}}}",
        i ? ", " : "", i + 1, rates[i]);
  write_bytes(path, j + "]\n");
}

TEST(DatasetStats, HandMadeGtFolderCounts) {
  TempDir tmp;
  const std::string gt = tmp.sub("gt");
  write_gt(gt + "/a.json", {0.0, 0.5, 0.51, 1.0});
  write_gt(gt + "/b.json", {0.2, 0.9995});
  write_gt(gt + "/c.json", {0.05, 0.15, 0.25, 0.35, 0.45, 0.999});
  write_bytes(gt + "/.d.json.tmp", "garbage");       // a writer's temporary file: ignored
  for (const std::string& dir : {gt, tmp.path()}) {  // a bare gt folder, and its parent
    const DatasetStats s = dataset_stats(dir);
    EXPECT_EQ(s.files, 3);
    EXPECT_EQ(s.scenes, 3);
    EXPECT_EQ(s.instances, 12);
    EXPECT_EQ(s.min_per_scene, 2);
    EXPECT_EQ(s.max_per_scene, 6);
    EXPECT_DOUBLE_EQ(s.mean_per_scene, 4);
    EXPECT_DOUBLE_EQ(s.share_half_visible, 8.0 / 12);  // 0, 0.5, 0.2, 0.05 … 0.45
    EXPECT_DOUBLE_EQ(s.share_hidden, 3.0 / 12);        // 1.0, 0.9995, 0.999
    ASSERT_EQ(s.histogram.size(), 10u);
    EXPECT_EQ(s.histogram[0], 2);  // 0, 0.05
    EXPECT_EQ(s.histogram[5], 2);  // 0.5, 0.51
    EXPECT_EQ(s.histogram[9], 3);  // 0.999, 0.9995, 1
  }
  DatasetStatsOptions o;
  o.min_instances = 3;
  o.max_instances = 4;
  const DatasetStats f = dataset_stats(gt, o);
  EXPECT_EQ(f.scenes, 1);
  EXPECT_EQ(f.instances, 4);
  EXPECT_EQ(to_json(f).at("instances_per_scene").at("max"), 4);
  EXPECT_NE(stats_table({f, f}, o).find("50.0 %"), std::string::npos);
}

TEST(DatasetStats, BadInputIsOneClearError) {
  TempDir tmp;
  fs::create_directories(tmp.sub("gt"));
  const auto message = [](const std::string& dir) {
    try {
      dataset_stats(dir);
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_NE(message(tmp.sub("gt")).find("holds no gt file"), std::string::npos);
  EXPECT_NE(message(tmp.sub("nowhere")).find("is not a folder"), std::string::npos);
  write_gt(tmp.sub("gt/good.json"), {0.1});
  write_bytes(tmp.sub("gt/broken.json"), "[{\"R\": [[1,0,0]");
  EXPECT_NE(message(tmp.sub("gt")).find("broken.json"), std::string::npos)
      << message(tmp.sub("gt"));
}

TEST(DatasetStats, SileaneSampleMatchesItsFigures) {
  const fs::path gt = fs::path(PPRNET_SHARED_DATA_DIR) / "sileane-bunny-sample" / "gt";
  if (!fs::is_directory(gt)) GTEST_SKIP() << "reference data not found at " << gt;
  const DatasetStats s = dataset_stats(gt.string());
  EXPECT_EQ(s.scenes, 11);
  EXPECT_EQ(s.instances, 825);
  EXPECT_EQ(s.min_per_scene, 70);
  EXPECT_EQ(s.max_per_scene, 80);
  EXPECT_NEAR(s.share_half_visible, 0.213, 0.001);
  EXPECT_NEAR(s.share_hidden, 0.184, 0.001);
}

}  // namespace
}  // namespace pprnet::data
