// Tests for pprnet/io/scene_io.h: round trips, the official files, and bad
// input whose errors must name the file, the entry and the field.
#include "pprnet/core/error.h"
#include "pprnet/geometry/types.h"
#include "pprnet/io/json_io.h"
#include "pprnet/io/scene_io.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <filesystem>
#include <fstream>
#include <random>
#include <string>

namespace fs = std::filesystem;
using nlohmann::json;
using namespace pprnet;

namespace {

fs::path temp_dir(const std::string& name) {
  const fs::path d = fs::temp_directory_path() /
                     ("pprnet_test_scene_io_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

void write_text(const fs::path& p, const std::string& s) { std::ofstream(p) << s; }

Mat3 random_rotation(std::mt19937& rng) {
  std::normal_distribution<double> n;
  return Quat(n(rng), n(rng), n(rng), n(rng)).normalized().toRotationMatrix();
}

/// Expects fn() to throw pprnet::Error whose message contains every needle.
template <typename F>
void expect_error(F fn, std::initializer_list<std::string> needles) {
  try {
    fn();
    ADD_FAILURE() << "no exception";
  } catch (const Error& e) {
    const std::string msg = e.what();
    for (const auto& n : needles) EXPECT_NE(msg.find(n), std::string::npos) << msg << " / " << n;
  }
}

std::string gt_entry(const std::string& R = "[[1,0,0],[0,1,0],[0,0,1]]",
                     const std::string& extra = "") {
  return R"({"R": )" + R +
         R"(, "t": [0.1, 0.2, 0.3], "segmentation_id": 7, "occlusion_rate": 0.25)" + extra + "}";
}

}  // namespace

TEST(SceneIo, GroundTruthRoundTripIsExact) {
  std::mt19937 rng(1);
  std::uniform_real_distribution<double> u(-1, 1);
  std::vector<GtInstance> gt;
  for (int k = 0; k < 50; ++k) {
    GtInstance g;
    g.T_world_obj.R = random_rotation(rng);
    g.T_world_obj.t = Vec3(u(rng), u(rng), u(rng));
    g.segmentation_id = 65535 - k;
    g.occlusion_rate = 0.5 * (u(rng) + 1);
    g.class_id = k % 3 == 0 ? -1 : k % 3;
    if (k == 4) g.extra["visible_pixels"] = 123;
    gt.push_back(g);
  }
  const fs::path d = temp_dir("gt_roundtrip");
  const std::string path = (d / "scene.json").string();
  io::write_ground_truth(path, gt);
  const auto back = io::read_ground_truth(path);
  ASSERT_EQ(back.size(), gt.size());
  for (size_t k = 0; k < gt.size(); ++k) {
    EXPECT_EQ(back[k].T_world_obj.R, gt[k].T_world_obj.R) << k;  // bit-exact
    EXPECT_EQ(back[k].T_world_obj.t, gt[k].T_world_obj.t) << k;
    EXPECT_EQ(back[k].segmentation_id, gt[k].segmentation_id);
    EXPECT_EQ(back[k].occlusion_rate, gt[k].occlusion_rate);
    EXPECT_EQ(back[k].class_id, gt[k].class_id);
    EXPECT_EQ(back[k].extra, gt[k].extra);
  }
  // No temporary file left behind by the atomic write.
  int n = 0;
  for ([[maybe_unused]] const auto& e : fs::directory_iterator(d)) ++n;
  EXPECT_EQ(n, 1);
  fs::remove_all(d);
}

TEST(SceneIo, ResultsRoundTripKeepsUnknownFields) {
  const std::string text =
      R"([{"R": [[0,-1,0],[1,0,0],[0,0,1]], "t": [[1],[2],[3]], "score": 0.75, "class": 2,
           "num_points": 812, "visibility": 0.6, "note": {"a": [1, 2]}},
          {"R": [[1,0,0],[0,1,0],[0,0,1]], "t": [0,0,0], "score": -3}])";
  const auto dets = io::results_from_json(json::parse(text), "mem");
  ASSERT_EQ(dets.size(), 2u);
  EXPECT_EQ(dets[0].T_world_obj.t, Vec3(1, 2, 3));
  EXPECT_EQ(dets[0].score, 0.75);
  EXPECT_EQ(dets[0].class_id, 2);
  EXPECT_EQ(dets[0].extra["num_points"], 812);
  EXPECT_EQ(dets[0].extra["note"]["a"][1], 2);
  EXPECT_FALSE(dets[0].extra.contains("score"));
  EXPECT_EQ(dets[1].class_id, -1);
  EXPECT_TRUE(dets[1].extra.empty());

  const fs::path d = temp_dir("res_roundtrip");
  const std::string path = (d / "r.json").string();
  io::write_results(path, dets);
  const json written = io::read_json_file(path);
  EXPECT_EQ(written[0]["num_points"], 812);
  EXPECT_EQ(written[0]["visibility"], 0.6);
  EXPECT_FALSE(written[1].contains("class"));
  const auto back = io::read_results(path);
  ASSERT_EQ(back.size(), 2u);
  EXPECT_EQ(back[0].extra, dets[0].extra);
  EXPECT_EQ(back[0].T_world_obj.R, dets[0].T_world_obj.R);
  fs::remove_all(d);
}

TEST(SceneIo, EmptyListIsValid) {
  EXPECT_TRUE(io::ground_truth_from_json(json::array(), "x").empty());
  EXPECT_TRUE(io::results_from_json(json::array(), "x").empty());
}

// A gt/ + results/ pair laid out as the official Siléane files are (one
// line per file, keys R, segmentation_id, occlusion_rate, t; results with
// score, no class), values written for this test.
void write_official_layout_sample(const fs::path& dir) {
  fs::create_directories(dir / "gt");
  fs::create_directories(dir / "results");
  write_text(dir / "gt" / "part_0_001.json",
             "[{\"R\": [[-0.3566425243013265, -0.8250776361023102, 0.4382385243948794], "
             "[0.45983937684029086, -0.5633587301915122, -0.6864216551247053], "
             "[0.8132366552038284, -0.04328782185361957, 0.5803208656528376]], "
             "\"segmentation_id\": 65535, \"occlusion_rate\": 0.12437816549001862, "
             "\"t\": [-0.120417, -0.051902, 0.230718]}, "
             "{\"R\": [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]], "
             "\"segmentation_id\": 64599, \"occlusion_rate\": 1.0, \"t\": [0.05, 0.1, 0.2]}]");
  write_text(dir / "results" / "part_0_001.json",
             "[{\"R\": [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]], "
             "\"score\": 152.375, \"t\": [0.05012, 0.09871, 0.20064]}]");
}

// Every gt file with its results file: valid rotations, rates, no class.
void check_official_layout(const fs::path& dir, size_t min_gt, size_t min_results) {
  SCOPED_TRACE(dir.string());
  size_t n_gt = 0, n_res = 0;
  for (const auto& e : fs::directory_iterator(dir / "gt")) {
    const auto gt = io::read_ground_truth(e.path().string());
    for (const auto& g : gt) {
      EXPECT_TRUE(is_rotation(g.T_world_obj.R, 1e-3));
      EXPECT_GE(g.occlusion_rate, 0.0);
      EXPECT_EQ(g.class_id, -1);
    }
    n_gt += gt.size();
    n_res += io::read_results((dir / "results" / e.path().filename()).string()).size();
  }
  EXPECT_GE(n_gt, min_gt);
  EXPECT_GE(n_res, min_results);
}

TEST(SceneIo, ReadsOfficialSileaneFiles) {
  const fs::path sample = temp_dir("official_layout");
  write_official_layout_sample(sample);
  check_official_layout(sample, 2, 1);
  const auto gt = io::read_ground_truth((sample / "gt" / "part_0_001.json").string());
  ASSERT_EQ(gt.size(), 2u);
  EXPECT_EQ(gt[0].segmentation_id, 65535);
  EXPECT_DOUBLE_EQ(gt[1].occlusion_rate, 1.0);
  EXPECT_DOUBLE_EQ(gt[0].T_world_obj.t.z(), 0.230718);
  const auto res = io::read_results((sample / "results" / "part_0_001.json").string());
  ASSERT_EQ(res.size(), 1u);
  EXPECT_DOUBLE_EQ(res[0].score, 152.375);
  fs::remove_all(sample);
  // The official bunny sample, where present.
  const fs::path dir = fs::path(PPRNET_SHARED_DATA_DIR) / "sileane-bunny-sample";
  if (fs::exists(dir / "gt")) check_official_layout(dir, 1, 1);
}

TEST(SceneIo, MalformedJsonNamesFile) {
  const fs::path d = temp_dir("malformed");
  const std::string path = (d / "bad.json").string();
  write_text(path, "[{\"R\": [[1,0,0],");
  expect_error([&] { io::read_ground_truth(path); }, {path, "malformed JSON"});
  fs::remove_all(d);
}

TEST(SceneIo, MissingFileNamesFile) {
  expect_error([] { io::read_results("/nonexistent/dir/r.json"); }, {"/nonexistent/dir/r.json"});
}

TEST(SceneIo, NotAListIsRejected) {
  expect_error([] { io::ground_truth_from_json(json::object(), "f.json"); }, {"f.json", "list"});
}

TEST(SceneIo, MissingFieldNamesEntryAndField) {
  const json j =
      json::parse("[" + gt_entry() +
                  R"(, {"R": [[1,0,0],[0,1,0],[0,0,1]], "t": [0,0,0], "occlusion_rate": 0}])");
  expect_error([&] { io::ground_truth_from_json(j, "scene.json"); },
               {"scene.json", "entry 1", "segmentation_id"});
  const json r = json::parse(R"([{"R": [[1,0,0],[0,1,0],[0,0,1]], "t": [0,0,0]}])");
  expect_error([&] { io::results_from_json(r, "res.json"); }, {"res.json", "entry 0", "score"});
}

TEST(SceneIo, NonFiniteAndWrongTypesAreRejected) {
  // JSON has no NaN literal; a null or string where a number belongs must fail.
  json j = json::parse("[" + gt_entry() + "]");
  j[0]["t"][1] = nullptr;
  expect_error([&] { io::ground_truth_from_json(j, "s.json"); }, {"s.json", "entry 0", "\"t\""});
  j = json::parse("[" + gt_entry() + "]");
  j[0]["occlusion_rate"] = std::numeric_limits<double>::infinity();
  expect_error([&] { io::ground_truth_from_json(j, "s.json"); },
               {"s.json", "entry 0", "occlusion_rate"});
  j = json::parse("[" + gt_entry() + "]");
  j[0]["segmentation_id"] = 2.5;
  expect_error([&] { io::ground_truth_from_json(j, "s.json"); }, {"entry 0", "segmentation_id"});
  json r = json::parse(R"([{"R": [[1,0,0],[0,1,0],[0,0,1]], "t": [0,0,0], "score": "high"}])");
  expect_error([&] { io::results_from_json(r, "r.json"); }, {"r.json", "entry 0", "score"});
  j = json::parse("[" + gt_entry() + "]");
  j[0]["occlusion_rate"] = 1.5;
  expect_error([&] { io::ground_truth_from_json(j, "s.json"); }, {"entry 0", "occlusion_rate"});
}

TEST(SceneIo, NonOrthonormalRotationIsRejected) {
  // Scaled by 1.01: beyond the 1e-3 tolerance.
  json j = json::parse("[" + gt_entry() + "," + gt_entry("[[1.01,0,0],[0,1,0],[0,0,1]]") + "]");
  expect_error([&] { io::ground_truth_from_json(j, "scene_3.json"); },
               {"scene_3.json", "entry 1", "\"R\"", "not a rotation"});
  // A reflection (det −1) is not a rotation either.
  j = json::parse("[" + gt_entry("[[-1,0,0],[0,1,0],[0,0,1]]") + "]");
  expect_error([&] { io::ground_truth_from_json(j, "s.json"); }, {"entry 0", "not a rotation"});
  // Rounding noise of 1e-4 (as in the official files) is accepted, kept as is.
  j = json::parse("[" + gt_entry("[[1.0001,0,0],[0,1,0],[0,0,1]]") + "]");
  const auto gt = io::ground_truth_from_json(j, "s.json");
  EXPECT_EQ(gt[0].T_world_obj.R(0, 0), 1.0001);
  // Wrong shape.
  j = json::parse("[" + gt_entry("[[1,0,0],[0,1,0]]") + "]");
  expect_error([&] { io::ground_truth_from_json(j, "s.json"); }, {"entry 0", "\"R\""});
}
