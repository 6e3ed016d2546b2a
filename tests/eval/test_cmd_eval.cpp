// End-to-end tests of `pprnet eval` (skip when the pprnet binary is absent):
// JSON output, SVG plot, exit codes, on scenes written by the test and on
// the official bunny sample (where present).
#include "pprnet/eval/breakdown.h"
#include "pprnet/eval/evaluation.h"
#include "pprnet/eval/interval.h"
#include "pprnet/io/json_io.h"
#include "pprnet/io/poseutils_io.h"
#include "pprnet/io/scene_io.h"

#include <fmt/format.h>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <sys/wait.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <random>
#include <string>
#include <vector>

namespace fs = std::filesystem;

namespace {

struct Proc {
  int status = -1;
  std::string out;
};

Proc run(const std::string& cmd) {
  Proc r;
  FILE* p = ::popen((cmd + " 2>&1").c_str(), "r");
  if (!p) return r;
  char buf[4096];
  size_t n;
  while ((n = std::fread(buf, 1, sizeof buf, p)) > 0) r.out.append(buf, n);
  const int st = ::pclose(p);
  r.status = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
  return r;
}

}  // namespace

namespace {

// JSON output (the library's figures), the SVG plot, the table and a clear
// error with exit status 1, on a Siléane-layout folder `dir` (gt/,
// results/, poseutils.json); `ref` holds the expected AP, MAP, F1, R99,
// R50, `scenes` their count and `piles` the drop cycles they come from.
void check_cmd_eval(const fs::path& dir, const nlohmann::json& ref, size_t scenes, int piles) {
  SCOPED_TRACE(dir.string());
  const fs::path bin = fs::path(PPRNET_BINARY_DIR) / "pprnet";
  const fs::path svg =
      fs::temp_directory_path() / ("pprnet_cmd_eval_" + std::to_string(::getpid()) + ".svg");
  const std::string base = bin.string() + " eval --gt " + (dir / "gt").string() + " --results " +
                           (dir / "results").string() + " --poseutils " +
                           (dir / "poseutils.json").string();
  const Proc r = run(base + " --json --plot " + svg.string());
  ASSERT_EQ(r.status, 0) << r.out;
  const auto j = nlohmann::json::parse(r.out.substr(r.out.find('{')));
  for (const char* k : {"AP", "MAP", "F1", "R99", "R50"})
    EXPECT_NEAR(j[k].get<double>(), ref[k].get<double>(), 1e-9) << k;
  EXPECT_EQ(j["scenes"].size(), scenes);
  EXPECT_TRUE(j.contains("timing_s"));
  ASSERT_TRUE(fs::exists(svg));
  EXPECT_GT(fs::file_size(svg), 500u);
  fs::remove(svg);
  // Table output names the metrics and the wall time.
  const Proc t = run(base);
  EXPECT_EQ(t.status, 0);
  EXPECT_NE(t.out.find(fmt::format("AP  {:.4f}", ref["AP"].get<double>())), std::string::npos)
      << t.out;
  EXPECT_NE(t.out.find(fmt::format("Evaluated {} scenes in", scenes)), std::string::npos) << t.out;
  // --breakdown: the library's breakdown at the best F1, in the JSON and the table.
  const Proc b = run(base + " --json --breakdown");
  ASSERT_EQ(b.status, 0) << b.out;
  const auto jb = nlohmann::json::parse(b.out.substr(b.out.find('{')));
  const auto scenes_in = pprnet::eval::load_scenes((dir / "gt").string(), (dir / "results").string());
  const auto pu = pprnet::io::read_poseutils((dir / "poseutils.json").string());
  const auto lib = pprnet::eval::error_breakdown(
      scenes_in, pu, {}, pprnet::eval::evaluate(scenes_in, pu).f1_score_threshold);
  EXPECT_EQ(jb["breakdown"]["at_best_f1"], pprnet::eval::to_json(lib));
  EXPECT_EQ(jb["breakdown"]["at_best_f1"]["tp"], jb["best_F1"]["tp"]);
  // The AP's interval over the piles: the library's, in the JSON and the table.
  const auto iv = pprnet::eval::ap_interval(pprnet::eval::evaluate(scenes_in, pu));
  ASSERT_TRUE(j.contains("ap_interval")) << r.out;
  EXPECT_EQ(j["ap_interval"]["units"].size(), static_cast<size_t>(iv.units));
  EXPECT_NEAR(j["ap_interval"]["low"].get<double>(), iv.low, 1e-12);
  EXPECT_NEAR(j["ap_interval"]["high"].get<double>(), iv.high, 1e-12);
  EXPECT_EQ(iv.units, piles);
  if (piles > 1) {
    EXPECT_LT(iv.low, iv.high);
    EXPECT_NE(t.out.find(fmt::format("over {} piles", piles)), std::string::npos) << t.out;
  } else {
    EXPECT_EQ(iv.low, iv.high);
    EXPECT_NE(t.out.find("from one pile"), std::string::npos) << t.out;
  }
  // The AP by scene size: the library's bins, in the JSON (and a table line
  // when there are two or more).
  const auto bins = pprnet::eval::ap_by_scene_size(pprnet::eval::evaluate(scenes_in, pu));
  ASSERT_TRUE(j.contains("ap_by_size")) << r.out;
  ASSERT_EQ(j["ap_by_size"].size(), bins.size());
  for (size_t i = 0; i < bins.size(); ++i) {
    EXPECT_EQ(j["ap_by_size"][i]["min_instances"].get<int>(), bins[i].lo);
    EXPECT_EQ(j["ap_by_size"][i]["scenes"].get<int>(), bins[i].scenes);
    EXPECT_NEAR(j["ap_by_size"][i]["ap"].get<double>(), bins[i].ap, 1e-12);
  }
  EXPECT_EQ(t.out.find("by scene size") != std::string::npos, bins.size() >= 2) << t.out;
  // --against: these results minus others on the same scenes (here each
  // scene's best-scored result dropped), the library's paired difference.
  {
    const fs::path other = dir.parent_path() / (dir.filename().string() + "_against");
    fs::remove_all(other);
    fs::create_directories(other);
    for (const auto& f : fs::directory_iterator(dir / "results")) {
      auto res = pprnet::io::read_results(f.path().string());
      if (!res.empty())
        res.erase(std::max_element(res.begin(), res.end(),
                                   [](const auto& x, const auto& y) { return x.score < y.score; }));
      pprnet::io::write_results((other / f.path().filename()).string(), res);
    }
    const auto lib = pprnet::eval::ap_difference(
        pprnet::eval::evaluate(scenes_in, pu),
        pprnet::eval::evaluate(pprnet::eval::load_scenes((dir / "gt").string(), other.string()), pu));
    const Proc a = run(base + " --json --against " + other.string());
    ASSERT_EQ(a.status, 0) << a.out;
    const auto ja = nlohmann::json::parse(a.out.substr(a.out.find('{')));
    ASSERT_TRUE(ja.contains("against")) << a.out;
    ASSERT_EQ(ja["against"]["by_size"].size(), lib.size());
    for (size_t i = 0; i < lib.size(); ++i) {
      EXPECT_NEAR(ja["against"]["by_size"][i]["diff"].get<double>(), lib[i].diff, 1e-12);
      EXPECT_NEAR(ja["against"]["by_size"][i]["low"].get<double>(), lib[i].low, 1e-12);
    }
    EXPECT_NEAR(lib[0].a, ref["AP"].get<double>(), 1e-12);
    const Proc at = run(base + " --against " + other.string());
    EXPECT_EQ(at.status, 0);
    EXPECT_NE(at.out.find(fmt::format("difference {:+.4f}", lib[0].diff)), std::string::npos)
        << at.out;
    // Results of one scene fewer (--skip-missing-results leaves it out of
    // the other set only): one error naming the scene, exit 1.
    const auto first = fs::directory_iterator(other)->path();
    fs::remove(first);
    const Proc bad = run(base + " --skip-missing-results --against " + other.string());
    EXPECT_EQ(bad.status, 1) << bad.out;
    EXPECT_NE(bad.out.find(first.stem().string()), std::string::npos) << bad.out;
    fs::remove_all(other);
  }
  const Proc bt = run(base + " --breakdown");
  EXPECT_EQ(bt.status, 0);
  EXPECT_NE(bt.out.find("Where the AP is lost, every result:"), std::string::npos) << bt.out;
  // A missing folder: one error line, exit 1.
  const Proc e =
      run(bin.string() + " eval --gt /nonexistent_gt --results " + (dir / "results").string() +
          " --poseutils " + (dir / "poseutils.json").string());
  EXPECT_EQ(e.status, 1);
  EXPECT_NE(e.out.find("/nonexistent_gt"), std::string::npos) << e.out;
}

}  // namespace

// Scenes written here: per scene a few parts, results found exactly,
// slightly off, far off (false positives) or missing, with scores; the
// figures `pprnet eval` prints must be the library's.
TEST(CmdEval, JsonPlotAndErrorsOnWrittenScenes) {
  const fs::path bin = fs::path(PPRNET_BINARY_DIR) / "pprnet";
  if (!fs::exists(bin)) GTEST_SKIP() << "no " << bin;
  const fs::path dir =
      fs::temp_directory_path() / ("pprnet_cmd_eval_scenes_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir / "gt");
  fs::create_directories(dir / "results");
  pprnet::PoseUtils pu;
  pu.type = pprnet::PoseUtils::Type::Affine;
  pu.Lambda = pprnet::Vec3(0.02, 0.03, 0.04).asDiagonal();
  pu.distance_threshold = 0.01;
  pprnet::io::write_poseutils((dir / "poseutils.json").string(), pu);
  std::mt19937 rng(17);
  std::uniform_real_distribution<double> u(0, 1);
  for (int s = 0; s < 4; ++s) {
    std::vector<pprnet::GtInstance> gt;
    std::vector<pprnet::ScoredPose> res;
    for (int i = 0; i < 6 + s; ++i) {
      pprnet::GtInstance g;
      g.T_world_obj.R = pprnet::Quat(u(rng) - 0.5, u(rng) - 0.5, u(rng) - 0.5, u(rng) - 0.5)
                            .normalized()
                            .toRotationMatrix();
      g.T_world_obj.t = pprnet::Vec3(0.05 * i, 0.02 * s, 0.1);
      g.segmentation_id = 100 + i;
      g.occlusion_rate = std::round(u(rng) * 10) / 10;
      gt.push_back(g);
      const double kind = u(rng);
      if (kind < 0.2) continue;  // missed
      pprnet::ScoredPose d;
      d.T_world_obj = g.T_world_obj;
      if (kind > 0.8)
        d.T_world_obj.t.x() += 0.03;  // a false positive
      else if (kind > 0.5)
        d.T_world_obj.t.y() += 0.002;  // slightly off, found
      d.score = u(rng);
      res.push_back(d);
    }
    // Two drop cycles ("piles") of two scenes each.
    const std::string name = fmt::format("scene_{:04d}_{:03d}.json", s / 2, s % 2 + 1);
    pprnet::io::write_ground_truth((dir / "gt" / name).string(), gt);
    pprnet::io::write_results((dir / "results" / name).string(), res);
  }
  const auto r = pprnet::eval::evaluate(
      pprnet::eval::load_scenes((dir / "gt").string(), (dir / "results").string()), pu, {});
  ASSERT_GT(r.ap, 0.0);
  ASSERT_LT(r.ap, 1.0);
  const nlohmann::json ref = {
      {"AP", r.ap}, {"MAP", r.map}, {"F1", r.f1}, {"R99", r.r99}, {"R50", r.r50}};
  check_cmd_eval(dir, ref, 4, 2);
  fs::remove_all(dir);
}

// The official bunny sample: the official tool's figures (where present).
TEST(CmdEval, BunnyJsonPlotAndErrors) {
  const fs::path bin = fs::path(PPRNET_BINARY_DIR) / "pprnet";
  const fs::path dir = fs::path(PPRNET_SHARED_DATA_DIR) / "sileane-bunny-sample";
  if (!fs::exists(bin)) GTEST_SKIP() << "no " << bin;
  if (!fs::exists(dir / "gt")) GTEST_SKIP() << "no " << dir;
  const auto ref = pprnet::io::read_json_file((dir / "reference_metrics.json").string());
  check_cmd_eval(dir, ref, 11, 1);  // bunny_3_070 … _080: one sequence
  EXPECT_NEAR(ref["AP"].get<double>(), 0.7979, 5e-5);
}
