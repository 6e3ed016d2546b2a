// The generation pipeline: determinism, shards, existing folders, gt consistency.
#include "pprnet/data/generate.h"

#include "pprnet/core/error.h"
#include "pprnet/io/mesh_io.h"
#include "pprnet/render/primitives.h"
#include "test_util.h"

#include <gtest/gtest.h>

#include <map>
#include <set>

namespace pprnet::data {
namespace {

using testing::all_files;
using testing::TempDir;
namespace fs = std::filesystem;

// Small and quick: a 64×48 camera over a small tote, a few bricks per cycle.
GenerateOptions tiny_options(const std::string& out) {
  GenerateOptions o;
  o.objects = {ObjectSpec::part("brick")};
  o.out_dir = out;
  o.num_scenes = 5;  // cycles of 3 + 2 scenes
  o.max_instances = 3;
  o.seed = 1234;
  o.camera = default_camera();
  o.camera.width = 64;
  o.camera.height = 48;
  o.camera.fu = o.camera.fv = 850.0 * 64 / 506;
  o.camera.cu = 31.5;
  o.camera.cv = 23.5;
  o.pile.tote.length = 0.3;
  o.pile.tote.width = 0.2;
  o.pile.tote.height = 0.12;
  o.threads = 1;
  o.progress = false;
  return o;
}

TEST(Generate, NamesSeedsAndShards) {
  EXPECT_EQ(scene_name("scene", 12, 3), "scene_0012_003");
  EXPECT_NE(cycle_seed(1, 0), cycle_seed(1, 1));
  EXPECT_NE(cycle_seed(1, 0), cycle_seed(2, 0));
  EXPECT_NE(noise_seed(1, 0, 1), noise_seed(1, 0, 2));
  EXPECT_EQ(cycle_seed(7, 5), cycle_seed(7, 5));
  const Shard s = parse_shard("1/3");
  EXPECT_EQ(s.index, 1);
  EXPECT_EQ(s.count, 3);
  EXPECT_TRUE(s.contains(4));
  EXPECT_FALSE(s.contains(3));
  for (const char* bad : {"3/3", "-1/2", "1", "a/b", "1/0", "1/2x", "/2"})
    EXPECT_THROW(parse_shard(bad), Error) << bad;
}

TEST(Generate, ParseMix) {
  const auto m = parse_mix("hex_nut:2,brick,my_part.json:0.5");
  ASSERT_EQ(m.size(), 3u);
  EXPECT_EQ(m[0].source, "hex_nut");
  EXPECT_DOUBLE_EQ(m[0].weight, 2);
  EXPECT_DOUBLE_EQ(m[1].weight, 1);
  EXPECT_EQ(m[2].kind, ObjectSpec::Kind::kObjectFile);
  EXPECT_DOUBLE_EQ(m[2].weight, 0.5);
  for (const char* bad : {"", "a:0", "a:-1", "a:x", "a,,b", ":2"})
    EXPECT_THROW(parse_mix(bad), Error) << bad;
}

TEST(Generate, UnknownPartListsTheKnownOnes) {
  try {
    resolve_object(ObjectSpec::part("sprocket"));
    FAIL() << "unknown part accepted";
  } catch (const Error& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("sprocket"), std::string::npos) << msg;
    EXPECT_NE(msg.find("hex_nut"), std::string::npos) << msg;
  }
  TempDir tmp;
  testing::write_bytes(tmp.sub("broken.ply"), "ply\nformat ascii 1.0\nend_header\n");
  EXPECT_THROW(resolve_object(ObjectSpec::mesh(tmp.sub("broken.ply"))), Error);
  EXPECT_THROW(resolve_object(ObjectSpec::mesh(tmp.sub("missing.stl"))), Error);
}

TEST(Generate, DeterministicByteIdenticalAndGtConsistent) {
  TempDir tmp;
  const GenerateReport ra = generate_dataset(tiny_options(tmp.sub("a")));
  const GenerateReport rb = generate_dataset(tiny_options(tmp.sub("b")));
  EXPECT_EQ(ra.scenes_written, 5);
  EXPECT_EQ(ra.scenes_missing, 0);
  EXPECT_EQ(ra.cycles, 2);
  const auto fa = all_files(tmp.sub("a")), fb = all_files(tmp.sub("b"));
  ASSERT_EQ(fa.size(), fb.size());
  for (const auto& [path, bytes] : fa) {
    ASSERT_TRUE(fb.count(path)) << path;
    EXPECT_TRUE(bytes == fb.at(path)) << path << " differs between two runs";
  }
  // Other seed, other piles.
  GenerateOptions other = tiny_options(tmp.sub("c"));
  other.seed = 99;
  generate_dataset(other);
  EXPECT_NE(testing::read_bytes(tmp.sub("a") + "/gt/scene_0000_003.json"),
            testing::read_bytes(tmp.sub("c") + "/gt/scene_0000_003.json"));

  // Ground truth against the images.
  const SileaneDataset ds(tmp.sub("a"));
  ASSERT_EQ(static_cast<int64_t>(ds.num_scenes()), ra.scenes_written);
  EXPECT_EQ(ds.scene_names().front(), "scene_0000_001");
  for (const auto& name : ds.scene_names()) {
    const SceneRecord s = ds.read_scene(name);
    const int k = std::stoi(name.substr(name.size() - 3));
    EXPECT_LE(static_cast<int>(s.gt.size()), k) << name;
    std::map<int, int64_t> pixels;
    for (uint16_t v : s.segmentation.data) ++pixels[v];
    std::set<int> ids;
    for (const auto& g : s.gt) {
      EXPECT_GE(g.occlusion_rate, 0.0) << name;
      EXPECT_LE(g.occlusion_rate, 1.0) << name;
      EXPECT_GT(g.segmentation_id, 0) << name;
      EXPECT_TRUE(ids.insert(g.segmentation_id).second) << name << ": duplicate id";
      EXPECT_EQ(g.class_id, -1) << "single-class gt carries no class";
      // Visible ⇔ its id is in the segmentation image.
      EXPECT_EQ(g.occlusion_rate<1.0, pixels.count(g.segmentation_id)> 0)
          << name << " id " << g.segmentation_id << " rate " << g.occlusion_rate;
    }
    for (const auto& [v, n] : pixels) {
      if (v != 0) {
        EXPECT_TRUE(ids.count(v)) << name << ": segmentation id " << v << " not in gt";
      }
    }
    // The noisy depth differs from the ideal one, and both see the pile.
    int64_t differ = 0, seen = 0;
    for (size_t i = 0; i < s.depth.data.size(); ++i) {
      differ += s.depth.data[i] != s.depth_gt.data[i];
      seen += s.depth_gt.data[i] > 0;
    }
    EXPECT_GT(differ, 0) << name;
    EXPECT_GT(seen, static_cast<int64_t>(s.depth.data.size() / 20)) << name << ": tote not in view";
  }
}

TEST(Generate, ShardUnionEqualsUnshardedRun) {
  TempDir tmp;
  GenerateOptions o = tiny_options(tmp.sub("all"));
  o.num_scenes = 8;  // cycles 0, 1 (3 scenes) and 2 (2 scenes)
  o.threads = 2;     // and the shards with one: output independent of the thread count
  generate_dataset(o);
  o.threads = 1;
  std::map<std::string, std::string> merged;
  for (int i = 0; i < 2; ++i) {
    GenerateOptions s = o;
    s.out_dir = tmp.sub("shard" + std::to_string(i));
    s.shard = {i, 2};
    const GenerateReport r = generate_dataset(s);
    EXPECT_EQ(r.cycles, i == 0 ? 2 : 1);
    for (const auto& [path, bytes] : all_files(s.out_dir)) {
      const auto it = merged.find(path);
      if (it != merged.end()) {
        EXPECT_TRUE(it->second == bytes) << path << " differs between shards";
        EXPECT_EQ(path.rfind("gt/", 0), std::string::npos) << "scene in two shards: " << path;
      }
      merged[path] = bytes;
    }
  }
  const auto all = all_files(o.out_dir);
  ASSERT_EQ(merged.size(), all.size());
  for (const auto& [path, bytes] : all) {
    ASSERT_TRUE(merged.count(path)) << path << " missing from the shards";
    EXPECT_TRUE(merged.at(path) == bytes) << path << " differs from the unsharded run";
  }
}

TEST(Generate, ExistingFolderRefusedAppendResumesForceReplaces) {
  TempDir tmp;
  GenerateOptions o = tiny_options(tmp.sub("ds"));
  const GenerateReport first = generate_dataset(o);
  const auto before = all_files(o.out_dir);
  try {
    generate_dataset(o);
    FAIL() << "existing dataset not refused";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("--append"), std::string::npos) << e.what();
  }
  // A killed run: one scene lost its gt (incomplete), another only has images.
  fs::remove(fs::path(o.out_dir) / "gt" / "scene_0000_002.json");
  fs::remove(fs::path(o.out_dir) / "gt" / "scene_0001_002.json");
  fs::remove(fs::path(o.out_dir) / "depth" / "scene_0001_002.PNG");
  o.existing = ExistingOutput::kAppend;
  const GenerateReport resumed = generate_dataset(o);
  EXPECT_EQ(resumed.scenes_written, 2);
  EXPECT_EQ(resumed.scenes_skipped, first.scenes_written - 2);
  const auto after = all_files(o.out_dir);
  ASSERT_EQ(after.size(), before.size());
  for (const auto& [path, bytes] : before)
    EXPECT_TRUE(after.count(path) && after.at(path) == bytes) << path << " not restored exactly";
  // Appending with other options is refused.
  GenerateOptions changed = o;
  changed.max_instances = 4;
  EXPECT_THROW(generate_dataset(changed), Error);
  // --force replaces.
  changed.existing = ExistingOutput::kOverwrite;
  const GenerateReport forced = generate_dataset(changed);
  EXPECT_EQ(forced.scenes_skipped, 0);
  EXPECT_TRUE(fs::exists(fs::path(o.out_dir) / "gt" / "scene_0000_004.json"));
}

TEST(Generate, MixedPileWritesClassesAndObjects) {
  TempDir tmp;
  // A second class from a mesh file (a box, 40×30×20 mm).
  io::write_mesh_ply(tmp.sub("block.ply"), render::make_box(0.04, 0.03, 0.02));
  GenerateOptions o = tiny_options(tmp.sub("mix"));
  ObjectSpec block = ObjectSpec::mesh(tmp.sub("block.ply"), "m", "dihedral:2:z");
  block.weight = 2;
  o.objects = {ObjectSpec::part("brick"), block};
  o.num_scenes = 3;
  generate_dataset(o);
  const SileaneDataset ds(o.out_dir);
  EXPECT_EQ(ds.class_names(), (std::vector<std::string>{"brick", "block"}));
  EXPECT_FALSE(fs::exists(fs::path(o.out_dir) / "mesh.ply"));
  EXPECT_TRUE(fs::exists(fs::path(o.out_dir) / "objects" / "block" / "object.json"));
  EXPECT_EQ(ds.poseutils(1).G.size(), 4u);
  const auto gt = ds.read_ground_truth(ds.scene_names().back());
  ASSERT_FALSE(gt.empty());
  for (const auto& g : gt) EXPECT_TRUE(g.class_id == 0 || g.class_id == 1);
}

TEST(Generate, OverfullToteIsReported) {
  TempDir tmp;
  GenerateOptions o = tiny_options(tmp.sub("full"));
  o.pile.tote.length = 0.09;  // room for one brick (80×50×30 mm) on the floor
  o.pile.tote.width = 0.06;
  o.pile.tote.height = 0.03;
  o.pile.overflow_margin = 0.0;
  o.max_instances = 12;
  o.num_scenes = 12;
  const GenerateReport r = generate_dataset(o);
  EXPECT_EQ(r.scenes_written + r.scenes_missing, 12);
  EXPECT_EQ(r.cycles_stopped_early, 1);
  EXPECT_GT(r.scenes_missing, 0);
  ASSERT_FALSE(r.warnings.empty());
  EXPECT_NE(r.warnings.front().find("tote"), std::string::npos) << r.warnings.front();
  EXPECT_EQ(static_cast<int64_t>(SileaneDataset(o.out_dir).num_scenes()), r.scenes_written);
}

// A strided run records every E-th state of the same piles: its scenes are
// byte for byte the same-named scenes of the run that records every state.
TEST(Generate, StateEveryRecordsEveryEthStateOfTheSamePiles) {
  TempDir tmp;
  GenerateOptions all = tiny_options(tmp.sub("all"));
  all.max_instances = 4;
  all.num_scenes = 8;  // cycles 0 and 1, states 1…4
  generate_dataset(all);
  GenerateOptions strided = tiny_options(tmp.sub("every2"));
  strided.max_instances = 4;
  strided.state_every = 2;
  strided.num_scenes = 3;  // two scenes a cycle: cycle 0 states 2, 4; cycle 1 state 2
  const GenerateReport r = generate_dataset(strided);
  EXPECT_EQ(r.cycles, 2);
  EXPECT_EQ(r.scenes_planned, 3);
  EXPECT_EQ(r.scenes_written, 3);
  const SileaneDataset ds(tmp.sub("every2"));
  EXPECT_EQ(ds.scene_names(),
            (std::vector<std::string>{"scene_0000_002", "scene_0000_004", "scene_0001_002"}));
  const auto fa = all_files(tmp.sub("all")), fs2 = all_files(tmp.sub("every2"));
  int compared = 0;
  for (const auto& [path, bytes] : fs2) {
    if (path.find("scene_") == std::string::npos) continue;  // dataset-level files
    ASSERT_TRUE(fa.count(path)) << path << " is not a state of the unstrided run";
    EXPECT_TRUE(bytes == fa.at(path)) << path << " differs from the unstrided run's";
    ++compared;
  }
  EXPECT_GE(compared, 3 * 4);  // at least depth, ideal depth, segmentation, gt per scene
  // The manifest records the stride, so an --append with another one is refused.
  strided.existing = ExistingOutput::kAppend;
  strided.state_every = 1;
  EXPECT_THROW(generate_dataset(strided), Error);
}

TEST(Generate, LargestStateStrideFitsTheBudget) {
  // The fit's cases: 160 validation + test scenes, 5 % of two hours.
  EXPECT_EQ(largest_state_stride(60, 160, 6.3, 360), 6);  // T-pipe: ten states a pile
  EXPECT_EQ(largest_state_stride(60, 160, 1.0, 360), 2);  // 320 drops
  EXPECT_EQ(largest_state_stride(60, 160, 0.4, 360), 1);  // the bushing: every state
  EXPECT_EQ(largest_state_stride(60, 160, 0.0, 360), 1);  // rate unknown
  EXPECT_EQ(largest_state_stride(60, 160, std::nan(""), 360), 1);
  EXPECT_EQ(largest_state_stride(6, 8, 100.0, 1e9), 1);  // no stride leaves ten states
  EXPECT_EQ(largest_state_stride(6, 8, 100.0, 1e9, 3), 2);
  for (int k : {1, 7, 12, 40, 60, 90}) {
    int last = 1;
    for (double budget : {0.0, 10.0, 60.0, 300.0, 1e4, 1e9}) {
      const int e = largest_state_stride(k, 100, 5.0, budget);
      EXPECT_EQ(k % e, 0) << k << " " << budget;
      EXPECT_TRUE(e == 1 || (k / e >= 10 && 100.0 * e / 5.0 <= budget)) << k << " " << budget;
      EXPECT_GE(e, last) << "a larger budget never gives a smaller stride";
      last = e;
    }
  }
}

TEST(Generate, BadOptionsAreNamed) {
  TempDir tmp;
  GenerateOptions o = tiny_options(tmp.sub("x"));
  o.num_scenes = 0;
  EXPECT_THROW(generate_dataset(o), Error);
  o = tiny_options(tmp.sub("x"));
  o.objects.clear();
  EXPECT_THROW(generate_dataset(o), Error);
  o = tiny_options(tmp.sub("x"));
  o.objects = {ObjectSpec::part("brick"), ObjectSpec::part("brick")};
  EXPECT_THROW(generate_dataset(o), Error);
  o = tiny_options(tmp.sub("x"));
  o.objects[0].weight = 0;
  EXPECT_THROW(generate_dataset(o), Error);
  o = tiny_options(tmp.sub("x"));
  o.state_every = 2;  // does not divide max_instances 3
  EXPECT_THROW(
      {
        try {
          generate_dataset(o);
        } catch (const Error& e) {
          EXPECT_NE(std::string(e.what()).find("--state-every"), std::string::npos) << e.what();
          throw;
        }
      },
      Error);
  EXPECT_FALSE(fs::exists(tmp.sub("x") + "/dataset.json"));
}

}  // namespace
}  // namespace pprnet::data
