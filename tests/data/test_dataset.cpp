// Siléane-layout datasets: writer, reader, atomic scenes, existing folders.
#include "pprnet/data/dataset.h"

#include "pprnet/core/error.h"
#include "pprnet/io/camera_io.h"
#include "pprnet/io/json_io.h"
#include "pprnet/io/poseutils_io.h"
#include "pprnet/io/scene_io.h"
#include "pprnet/render/primitives.h"
#include "test_util.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

namespace pprnet::data {
namespace {

using testing::TempDir;
namespace fs = std::filesystem;

Camera tiny_camera() {
  Camera c = default_camera();
  c.width = 64;
  c.height = 48;
  c.fu = c.fv = 850.0 * 64 / 506;
  c.cu = 31.5;
  c.cv = 23.5;
  return c;
}

DatasetObject box_object(const std::string& name, double size) {
  DatasetObject o;
  o.name = name;
  o.mesh = render::make_box(size, size * 0.8, size * 0.5);
  o.poseutils.type = PoseUtils::Type::Affine;
  o.poseutils.Lambda = Vec3(size * 0.3, size * 0.25, size * 0.15).asDiagonal();
  o.poseutils.distance_threshold = size * 0.1;
  o.description = {{"name", name}, {"symmetry", "dihedral:2:z"}};
  return o;
}

DatasetManifest manifest_for(const std::vector<DatasetObject>& objs, uint64_t seed = 3) {
  DatasetManifest m;
  m.generator = "test";
  m.seed = seed;
  m.options = {{"max_instances", 4}, {"note", "unit test"}};
  for (const auto& o : objs) m.classes.push_back(o.name);
  m.num_scenes = 2;
  return m;
}

// A scene with random depths (some "no depth"), ids and poses.
SceneRecord random_scene(const std::string& name, const Camera& cam, std::mt19937_64& rng,
                         int num_classes = 1) {
  std::uniform_real_distribution<double> u(0, 1);
  SceneRecord s;
  s.name = name;
  s.depth = DepthImage(cam.width, cam.height);
  s.depth_gt = DepthImage(cam.width, cam.height);
  s.segmentation = Image16(cam.width, cam.height);
  for (size_t i = 0; i < s.depth.data.size(); ++i) {
    // Inside the clip range with a margin, so the noisy value stays encodable.
    const double z = cam.clip_start + (0.01 + 0.98 * u(rng)) * (cam.clip_end - cam.clip_start);
    s.depth_gt.data[i] = static_cast<float>(z);
    s.depth.data[i] = u(rng) < 0.1 ? 0.0f : static_cast<float>(z + 0.001 * (u(rng) - 0.5));
    s.segmentation.data[i] = static_cast<uint16_t>(u(rng) < 0.3 ? 0 : 1 + (i % 5));
  }
  for (int k = 1; k <= 5; ++k) {
    GtInstance g;
    g.T_world_obj.R = Eigen::Quaterniond(u(rng) - 0.5, u(rng) - 0.5, u(rng) - 0.5, u(rng) - 0.5)
                          .normalized()
                          .toRotationMatrix();
    g.T_world_obj.t = Vec3(u(rng) - 0.5, u(rng) - 0.5, u(rng) * 0.3);
    g.segmentation_id = k;
    g.occlusion_rate = u(rng);
    g.class_id = num_classes > 1 ? k % num_classes : -1;
    s.gt.push_back(g);
  }
  return s;
}

TEST(DatasetManifest, JsonRoundTripAndErrors) {
  DatasetManifest m;
  m.seed = 18446744073709551615ULL;  // the largest seed survives JSON
  m.options = {{"a", 1.5}, {"b", {{"c", "d"}}}};
  m.classes = {"hex_nut", "brick"};
  m.num_scenes = 40;
  const DatasetManifest back = DatasetManifest::from_json(m.to_json(), "test");
  EXPECT_EQ(back.seed, m.seed);
  EXPECT_EQ(back.options, m.options);
  EXPECT_EQ(back.classes, m.classes);
  EXPECT_EQ(back.num_scenes, 40);
  EXPECT_TRUE(back.same_generation(m));
  DatasetManifest other = m;
  other.num_scenes = 80;  // the count is not part of the generation's identity
  EXPECT_TRUE(other.same_generation(m));
  other.seed = 1;
  EXPECT_FALSE(other.same_generation(m));

  nlohmann::json j = m.to_json();
  j.erase("classes");
  try {
    DatasetManifest::from_json(j, "dataset.json");
    FAIL() << "missing classes accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("classes"), std::string::npos) << e.what();
  }
  j = m.to_json();
  j["format"] = "something-else";
  EXPECT_THROW(DatasetManifest::from_json(j, "dataset.json"), Error);
  j = m.to_json();
  j["format_version"] = kDatasetFormatVersion + 1;
  EXPECT_THROW(DatasetManifest::from_json(j, "dataset.json"), Error);
}

TEST(SileaneDataset, LayoutRoundTrip) {
  TempDir tmp;
  const std::string dir = tmp.sub("ds");
  const Camera cam = tiny_camera();
  const std::vector<DatasetObject> objs{box_object("box", 0.05)};
  std::mt19937_64 rng(11);
  std::vector<SceneRecord> scenes{random_scene("scene_0000_001", cam, rng),
                                  random_scene("scene_0000_002", cam, rng)};
  {
    SileaneDatasetWriter w(dir, manifest_for(objs), objs, cam);
    for (const auto& s : scenes) w.write_scene(s);
    EXPECT_TRUE(w.has_scene("scene_0000_001"));
    EXPECT_FALSE(w.has_scene("scene_0000_003"));
  }
  // Siléane's file names and the single-object files at the top.
  for (const char* f :
       {"depth/scene_0000_001.PNG", "depth_gt/scene_0000_001.PNG",
        "segmentation/scene_0000_001.PNG", "gt/scene_0000_001.json", "camera_params.txt",
        "dataset.json", "mesh.ply", "poseutils.json", "objects/box/mesh.ply",
        "objects/box/poseutils.json", "objects/box/object.json"})
    EXPECT_TRUE(fs::is_regular_file(fs::path(dir) / f)) << f;

  const SileaneDataset ds(dir);
  ASSERT_EQ(ds.scene_names(), (std::vector<std::string>{"scene_0000_001", "scene_0000_002"}));
  ASSERT_TRUE(ds.manifest().has_value());
  EXPECT_EQ(ds.manifest()->classes, std::vector<std::string>{"box"});
  EXPECT_EQ(ds.class_names(), std::vector<std::string>{"box"});
  EXPECT_EQ(ds.camera().width, cam.width);
  EXPECT_DOUBLE_EQ(ds.camera().fu, cam.fu);
  EXPECT_DOUBLE_EQ(ds.camera().clip_end, cam.clip_end);
  const PoseUtils pu = ds.poseutils(0);
  EXPECT_NEAR((pu.Lambda - objs[0].poseutils.Lambda).norm(), 0, 1e-12);
  EXPECT_DOUBLE_EQ(pu.distance_threshold, objs[0].poseutils.distance_threshold);
  EXPECT_TRUE(fs::is_regular_file(ds.mesh_path(0)));
  EXPECT_THROW(ds.poseutils(1), Error);

  const double quantum = io::depth_quantum(cam.clip_start, cam.clip_end);
  for (const auto& s : scenes) {
    const SceneRecord r = ds.read_scene(s.name);
    ASSERT_EQ(r.depth.width, cam.width);
    ASSERT_EQ(r.depth.height, cam.height);
    double worst = 0;
    for (size_t i = 0; i < s.depth.data.size(); ++i) {
      if (s.depth.data[i] == 0) {
        EXPECT_EQ(r.depth.data[i], 0) << "no-depth pixel " << i;
      } else {
        worst = std::max(worst, std::abs(double(r.depth.data[i]) - s.depth.data[i]));
      }
      worst = std::max(worst, std::abs(double(r.depth_gt.data[i]) - s.depth_gt.data[i]));
    }
    EXPECT_LE(worst, 0.5 * quantum + 1e-6) << "depth round trip within half a 16-bit step";
    EXPECT_EQ(r.segmentation.data, s.segmentation.data);
    ASSERT_EQ(r.gt.size(), s.gt.size());
    for (size_t i = 0; i < s.gt.size(); ++i) {
      EXPECT_NEAR((r.gt[i].T_world_obj.R - s.gt[i].T_world_obj.R).norm(), 0, 1e-12);
      EXPECT_NEAR((r.gt[i].T_world_obj.t - s.gt[i].T_world_obj.t).norm(), 0, 1e-12);
      EXPECT_EQ(r.gt[i].segmentation_id, s.gt[i].segmentation_id);
      EXPECT_DOUBLE_EQ(r.gt[i].occlusion_rate, s.gt[i].occlusion_rate);
      EXPECT_EQ(r.gt[i].class_id, -1);
    }
    // Raw values: "no depth" is 65535 on disk.
    const Image16 raw = ds.read_depth_raw(s.name);
    for (size_t i = 0; i < raw.data.size(); ++i) {
      if (s.depth.data[i] == 0) {
        EXPECT_EQ(raw.data[i], kNoDepth16);
      }
    }
  }
}

TEST(SileaneDataset, MultiClassHasNoTopLevelObjectFiles) {
  TempDir tmp;
  const std::string dir = tmp.sub("ds");
  const Camera cam = tiny_camera();
  const std::vector<DatasetObject> objs{box_object("small", 0.03), box_object("large", 0.06)};
  std::mt19937_64 rng(5);
  {
    SileaneDatasetWriter w(dir, manifest_for(objs), objs, cam);
    w.write_scene(random_scene("s1", cam, rng, 2));
  }
  EXPECT_FALSE(fs::exists(fs::path(dir) / "mesh.ply"));
  EXPECT_FALSE(fs::exists(fs::path(dir) / "poseutils.json"));
  const SileaneDataset ds(dir);
  ASSERT_EQ(ds.num_classes(), 2);
  EXPECT_NEAR(ds.poseutils(1).distance_threshold, 0.006, 1e-12);
  EXPECT_NEAR(ds.poseutils(0).distance_threshold, 0.003, 1e-12);
  const auto gt = ds.read_ground_truth("s1");
  for (const auto& g : gt) EXPECT_TRUE(g.class_id == 0 || g.class_id == 1);
}

TEST(SileaneDataset, AcceptsLowerCasePngAndIgnoresOrphansAndTemporaries) {
  TempDir tmp;
  const std::string dir = tmp.sub("ds");
  const Camera cam = tiny_camera();
  const std::vector<DatasetObject> objs{box_object("box", 0.05)};
  std::mt19937_64 rng(2);
  const SceneRecord s = random_scene("a", cam, rng);
  {
    SileaneDatasetWriter w(dir, manifest_for(objs), objs, cam);
    w.write_scene(s);
    w.write_scene(random_scene("orphan", cam, rng));
  }
  for (const char* sub : {"depth", "depth_gt", "segmentation"})
    fs::rename(fs::path(dir) / sub / "a.PNG", fs::path(dir) / sub / "a.png");
  fs::remove(fs::path(dir) / "gt" / "orphan.json");  // images left without gt
  testing::write_bytes(dir + "/gt/.b.json.tmp", "[]");
  const SileaneDataset ds(dir);
  ASSERT_EQ(ds.scene_names(), std::vector<std::string>{"a"});
  EXPECT_EQ(ds.read_segmentation("a").data, s.segmentation.data);
  EXPECT_NE(ds.depth_path("a").find("a.png"), std::string::npos);
}

TEST(SileaneDataset, FailureMidSceneLeavesNothingThatLooksComplete) {
  const Camera cam = tiny_camera();
  const std::vector<DatasetObject> objs{box_object("box", 0.05)};
  std::mt19937_64 rng(9);
  const SceneRecord s = random_scene("scene_0001_004", cam, rng);
  // Fail after each of the four temporary files in turn.
  for (int fail_at = 0; fail_at < 4; ++fail_at) {
    TempDir tmp;
    const std::string dir = tmp.sub("ds");
    SileaneDatasetWriter w(dir, manifest_for(objs), objs, cam);
    int count = 0;
    w.after_temp_file = [&](const std::string& path) {
      if (count++ == fail_at) throw Error("simulated failure (disk full) after " + path);
    };
    EXPECT_THROW(w.write_scene(s), Error) << "fail_at " << fail_at;
    EXPECT_FALSE(w.has_scene(s.name));
    const SileaneDataset ds(dir);
    EXPECT_TRUE(ds.scene_names().empty()) << "fail_at " << fail_at;
    // No final-named file of the scene, and no temporary left behind.
    for (const char* sub : {"depth", "depth_gt", "segmentation", "gt"})
      for (const auto& e : fs::directory_iterator(fs::path(dir) / sub))
        ADD_FAILURE() << "left behind: " << e.path() << " (fail_at " << fail_at << ")";
    // The same writer then writes the scene completely.
    w.after_temp_file = nullptr;
    w.write_scene(s);
    EXPECT_EQ(SileaneDataset(dir).scene_names(), std::vector<std::string>{s.name});
  }
}

TEST(SileaneDataset, ExistingFolderRefusedAppendedOrOverwritten) {
  TempDir tmp;
  const std::string dir = tmp.sub("ds");
  const Camera cam = tiny_camera();
  const std::vector<DatasetObject> objs{box_object("box", 0.05)};
  std::mt19937_64 rng(4);
  {
    SileaneDatasetWriter w(dir, manifest_for(objs), objs, cam);
    w.write_scene(random_scene("one", cam, rng));
  }
  testing::write_bytes(dir + "/notes.txt", "mine");
  ASSERT_TRUE(is_dataset_folder(dir));
  try {
    SileaneDatasetWriter w(dir, manifest_for(objs), objs, cam);
    FAIL() << "existing dataset not refused";
  } catch (const Error& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("--append"), std::string::npos) << msg;
    EXPECT_NE(msg.find("--force"), std::string::npos) << msg;
  }
  // Append with the same generation keeps the scene.
  {
    DatasetManifest m = manifest_for(objs);
    m.num_scenes = 10;
    SileaneDatasetWriter w(dir, m, objs, cam, ExistingOutput::kAppend);
    EXPECT_TRUE(w.has_scene("one"));
    w.write_scene(random_scene("two", cam, rng));
  }
  EXPECT_EQ(SileaneDataset(dir).scene_names(), (std::vector<std::string>{"one", "two"}));
  EXPECT_EQ(SileaneDataset(dir).manifest()->num_scenes, 10);
  // Append with another seed is refused, naming the difference.
  try {
    SileaneDatasetWriter w(dir, manifest_for(objs, 99), objs, cam, ExistingOutput::kAppend);
    FAIL() << "append to another generation accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("seed"), std::string::npos) << e.what();
  }
  // Overwrite removes the dataset, not the user's other files.
  { SileaneDatasetWriter w(dir, manifest_for(objs), objs, cam, ExistingOutput::kOverwrite); }
  EXPECT_TRUE(SileaneDataset(dir).scene_names().empty());
  EXPECT_EQ(testing::read_bytes(dir + "/notes.txt"), "mine");
}

TEST(SileaneDataset, BadInputIsNamed) {
  TempDir tmp;
  const Camera cam = tiny_camera();
  const std::vector<DatasetObject> objs{box_object("box", 0.05)};
  SileaneDatasetWriter w(tmp.sub("ds"), manifest_for(objs), objs, cam);
  std::mt19937_64 rng(1);
  SceneRecord s = random_scene("ok", cam, rng);
  s.name = "../escape";
  EXPECT_THROW(w.write_scene(s), Error);
  s.name = ".hidden";
  EXPECT_THROW(w.write_scene(s), Error);
  s.name = "wrong_size";
  s.segmentation = Image16(10, 10);
  try {
    w.write_scene(s);
    FAIL() << "wrong image size accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("segmentation"), std::string::npos) << e.what();
  }
  EXPECT_THROW(SileaneDataset(tmp.sub("nope")), Error);
  fs::create_directories(tmp.sub("empty"));
  EXPECT_THROW(SileaneDataset(tmp.sub("empty")), Error);  // no camera_params.txt
  // Objects and classes must agree.
  DatasetManifest m = manifest_for(objs);
  m.classes = {"other"};
  EXPECT_THROW(SileaneDatasetWriter(tmp.sub("ds2"), m, objs, cam), Error);
}

// A folder as the Siléane dataset ships it (gt/, poseutils.json,
// camera_params.txt; no manifest, no objects/): one written here, and the
// official bunny sample's, where present.
void expect_reads_folder_without_manifest(const fs::path& dir, size_t scenes,
                                          const std::string& first, size_t first_instances,
                                          double threshold) {
  SCOPED_TRACE(dir.string());
  const SileaneDataset ds(dir.string());
  EXPECT_FALSE(ds.manifest().has_value());
  EXPECT_EQ(ds.num_classes(), 1);
  EXPECT_EQ(ds.num_scenes(), scenes);
  EXPECT_EQ(ds.scene_names().front(), first);
  EXPECT_EQ(ds.camera().width, 506);
  EXPECT_NEAR(ds.poseutils().distance_threshold, threshold, 1e-9);
  EXPECT_GE(ds.read_ground_truth(first).size(), first_instances);
  EXPECT_TRUE(is_dataset_folder(dir.string()));
}

TEST(SileaneDataset, ReadsSileaneFolderWithoutManifest) {
  TempDir tmp;
  const fs::path dir = fs::path(tmp.sub("parts"));
  fs::create_directories(dir / "gt");
  for (int s = 0; s < 3; ++s) {
    std::vector<GtInstance> gt(70 + s);
    for (size_t i = 0; i < gt.size(); ++i) {
      gt[i].T_world_obj.t = Vec3(0.004 * static_cast<double>(i), -0.1, 0.2);
      gt[i].segmentation_id = 65535 - static_cast<int>(i);
      gt[i].occlusion_rate = static_cast<double>(i % 10) / 10;
    }
    io::write_ground_truth((dir / "gt" / ("part_3_0" + std::to_string(70 + s) + ".json")).string(),
                           gt);
  }
  PoseUtils pu;
  pu.type = PoseUtils::Type::Affine;
  pu.Lambda = Vec3(0.021, 0.034, 0.047).asDiagonal();
  pu.distance_threshold = 0.0231;
  io::write_poseutils((dir / "poseutils.json").string(), pu);
  Camera cam = default_camera();
  cam.width = 506;
  cam.height = 474;
  io::write_camera_params((dir / "camera_params.txt").string(), cam);
  expect_reads_folder_without_manifest(dir, 3, "part_3_070", 70, 0.0231);

  const fs::path shared = fs::path(PPRNET_SHARED_DATA_DIR);
  const fs::path sample = shared / "sileane-bunny-sample";
  if (!fs::exists(sample / "gt") || !fs::exists(shared / "sileane-camera_params.txt")) return;
  const fs::path bunny = fs::path(tmp.sub("bunny"));
  fs::create_directories(bunny);
  fs::copy(sample / "gt", bunny / "gt");
  fs::copy_file(sample / "poseutils.json", bunny / "poseutils.json");
  fs::copy_file(shared / "sileane-camera_params.txt", bunny / "camera_params.txt");
  expect_reads_folder_without_manifest(bunny, 11, "bunny_3_070", 70, 0.023435524106);
}

}  // namespace
}  // namespace pprnet::data
