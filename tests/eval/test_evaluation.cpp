// Tests of the Siléane evaluation protocol (pprnet/eval/evaluation.h):
// the official bunny figures, hand-checked cases, a literal re-statement of
// the official rules compared on random datasets, metrics, bad input.
#include "eval/eval_test_util.h"
#include "pprnet/core/error.h"
#include "pprnet/eval/evaluation.h"
#include "pprnet/io/json_io.h"
#include "pprnet/io/poseutils_io.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <functional>
#include <set>

namespace fs = std::filesystem;
using namespace pprnet;
using namespace pprnet::eval;
using namespace pprnet::eval::testing;

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

/// A simple object: Λ = diag(1, 1, 2) cm, no symmetry, threshold 1 cm.
PoseUtils plain_pu(std::vector<Mat3> G = {Mat3::Identity()}) {
  PoseUtils pu;
  pu.Lambda = Vec3(0.01, 0.01, 0.02).asDiagonal();
  pu.G = std::move(G);
  pu.distance_threshold = 0.01;
  return pu;
}

GtInstance truth(const Vec3& t, double occlusion = 0.1, const Mat3& R = Mat3::Identity(),
                     int cls = -1) {
  GtInstance g;
  g.T_world_obj = {R, t};
  g.occlusion_rate = occlusion;
  g.class_id = cls;
  return g;
}

ScoredPose det(const Vec3& t, double score, const Mat3& R = Mat3::Identity(), int cls = -1) {
  ScoredPose d;
  d.T_world_obj = {R, t};
  d.score = score;
  d.class_id = cls;
  return d;
}

SceneInput scene(std::string name, std::vector<GtInstance> gt, std::vector<ScoredPose> res) {
  return {std::move(name), std::move(gt), std::move(res)};
}

void expect_curve(const PrCurve& c, const std::vector<double>& p, const std::vector<double>& r) {
  ASSERT_EQ(c.size(), p.size());
  for (size_t k = 0; k < p.size(); ++k) {
    EXPECT_NEAR(c.precision[k], p[k], 1e-12) << "point " << k;
    EXPECT_NEAR(c.recall[k], r[k], 1e-12) << "point " << k;
  }
}

// ---------------------------------------------------------------------------
// A literal statement of the official rules (evaluation_tools.py), with
// brute-force nearest neighbours and direct classification at every dataset
// threshold — slow, obviously faithful; the fast implementation must agree.

struct RefCounts {
  int tp = 0, fp = 0, fn = 0;
};

RefCounts ref_classify(const SceneInput& s, const PoseUtils& pu, double min_score,
                       const EvalOptions& o) {
  const double thr = pu.distance_threshold;
  std::vector<int> positives;
  for (size_t j = 0; j < s.results.size(); ++j)
    if (s.results[j].score >= min_score) positives.push_back(static_cast<int>(j));
  if (o.max_results >= 0 && static_cast<int>(positives.size()) > o.max_results) {
    std::stable_sort(positives.begin(), positives.end(),
                     [&](int a, int b) { return s.results[a].score > s.results[b].score; });
    positives.resize(o.max_results);
  }
  std::vector<int> to_find;
  for (size_t t = 0; t < s.gt.size(); ++t)
    if (o.min_occlusion <= s.gt[t].occlusion_rate && s.gt[t].occlusion_rate <= o.max_occlusion)
      to_find.push_back(static_cast<int>(t));
  RefCounts c;
  if (positives.empty()) {
    c.fn = static_cast<int>(to_find.size());
    return c;
  }
  if (s.gt.empty()) {
    c.fp = static_cast<int>(positives.size());
    return c;
  }
  // Nearest truth of a result (its first representative against all of the truth's).
  auto nearest_truth = [&](int j, double* dist) {
    int best = -1;
    double bd = kInf;
    for (size_t t = 0; t < s.gt.size(); ++t) {
      const double d = pose_distance_directed(pu, s.results[j].T_world_obj, s.gt[t].T_world_obj);
      if (d < bd) {
        bd = d;
        best = static_cast<int>(t);
      }
    }
    *dist = bd;
    return best;
  };
  auto nearest_positive = [&](int t) {
    int best = -1;
    double bd = kInf;
    for (int p : positives) {
      const double d = pose_distance_directed(pu, s.gt[t].T_world_obj, s.results[p].T_world_obj);
      if (d < bd) {
        bd = d;
        best = p;
      }
    }
    return best;
  };
  const std::set<int> find_set(to_find.begin(), to_find.end());
  for (int p : positives) {
    double d;
    const int t = nearest_truth(p, &d);
    if (d > thr) {
      ++c.fp;
    } else if (nearest_positive(t) != p) {
      ++c.fp;  // duplicate (also on an instance not to be found)
    } else if (find_set.count(t)) {
      ++c.tp;
    }
  }
  for (int t : to_find) {
    const int p = nearest_positive(t);
    double d;
    if (nearest_truth(p, &d) != t || d > thr) ++c.fn;
  }
  return c;
}

std::pair<double, double> ref_pr(const RefCounts& c, int max_results) {
  const double p = c.tp + c.fp == 0 ? 1.0 : double(c.tp) / (c.tp + c.fp);
  double r;
  if (max_results <= 0) {
    r = c.tp + c.fn == 0 ? 1.0 : double(c.tp) / (c.tp + c.fn);
  } else {
    const int t = std::min(max_results, c.tp + c.fn);
    r = t == 0 ? 1.0 : double(c.tp) / t;
  }
  return {p, r};
}

struct RefResult {
  std::vector<double> p, r, scene_ap;
  double ap = 0, map = 0;
};

RefResult ref_evaluate(const std::vector<SceneInput>& scenes, const PoseUtils& pu,
                       const EvalOptions& o) {
  RefResult out;
  std::set<double, std::greater<>> all;
  for (const auto& s : scenes)
    for (const auto& d : s.results) all.insert(d.score);
  std::vector<double> thresholds{kInf};
  thresholds.insert(thresholds.end(), all.begin(), all.end());
  out.p.assign(thresholds.size(), 0);
  out.r.assign(thresholds.size(), 0);
  for (const auto& s : scenes) {
    for (size_t k = 0; k < thresholds.size(); ++k) {
      const auto [p, r] = ref_pr(ref_classify(s, pu, thresholds[k], o), o.max_results);
      out.p[k] += p / scenes.size();
      out.r[k] += r / scenes.size();
    }
    // Own curve.
    std::set<double, std::greater<>> own;
    for (const auto& d : s.results) own.insert(d.score);
    std::vector<double> ps, rs;
    std::vector<double> th{kInf};
    th.insert(th.end(), own.begin(), own.end());
    for (double t : th) {
      const auto [p, r] = ref_pr(ref_classify(s, pu, t, o), o.max_results);
      ps.push_back(p);
      rs.push_back(r);
    }
    out.scene_ap.push_back(average_precision(ps, rs));
    out.map += out.scene_ap.back() / scenes.size();
  }
  out.ap = average_precision(out.p, out.r);
  return out;
}

/// Random scenes with crowded truths (nearest-positive competitions),
/// near-threshold noise, duplicates, far results, ties in scores, empty scenes.
std::vector<SceneInput> random_dataset(std::mt19937& rng, const PoseUtils& pu, int num_scenes) {
  std::uniform_real_distribution<double> u(0, 1);
  std::normal_distribution<double> n(0, 1);
  std::vector<SceneInput> scenes;
  for (int i = 0; i < num_scenes; ++i) {
    SceneInput s;
    s.name = "scene_" + std::to_string(i);
    const int m = i % 7 == 3 ? 0 : 1 + static_cast<int>(u(rng) * 10);
    for (int t = 0; t < m; ++t)
      s.gt.push_back(
          truth(Vec3(0.04 * u(rng), 0.04 * u(rng), 0.02 * u(rng)), u(rng), random_rotation(rng)));
    if (i % 7 != 5) {
      for (const auto& g : s.gt) {
        const int copies = u(rng) < 0.2 ? 0 : (u(rng) < 0.3 ? 2 : 1);
        for (int c = 0; c < copies; ++c) {
          const double sigma = 0.006 * u(rng);
          const Mat3 dR = axis_angle(Vec3(n(rng), n(rng), n(rng)), 0.3 * u(rng));
          Mat3 R = g.T_world_obj.R * dR;
          if (pu.type == PoseUtils::Type::Affine && u(rng) < 0.5)
            R = R * pu.G[static_cast<size_t>(u(rng) * pu.G.size()) % pu.G.size()];
          s.results.push_back(det(g.T_world_obj.t + sigma * Vec3(n(rng), n(rng), n(rng)),
                                  std::round(u(rng) * 20) / 20, R));
        }
      }
      const int extra = static_cast<int>(u(rng) * 4);
      for (int k = 0; k < extra; ++k)
        s.results.push_back(det(Vec3(0.05 * u(rng), 0.05 * u(rng), 0.03 * u(rng)),
                                std::round(u(rng) * 20) / 20, random_rotation(rng)));
    }
    scenes.push_back(std::move(s));
  }
  return scenes;
}

}  // namespace

// ---------------------------------------------------------------------------

TEST(Evaluation, ReproducesOfficialBunnyFigures) {
  const fs::path dir = fs::path(PPRNET_SHARED_DATA_DIR) / "sileane-bunny-sample";
  if (!fs::exists(dir / "reference_metrics.json")) GTEST_SKIP() << "no " << dir;
  const nlohmann::json ref = io::read_json_file((dir / "reference_metrics.json").string());
  EvalOptions opt;
  opt.max_occlusion = ref["max_occlusion_rate"].get<double>();
  opt.max_results = ref["max_nb_results"].get<int>();
  const auto scenes = load_scenes((dir / "gt").string(), (dir / "results").string());
  const PoseUtils pu = io::read_poseutils((dir / "poseutils.json").string());
  const EvalResult r = evaluate(scenes, pu, opt);
  EXPECT_NEAR(r.ap, ref["AP"].get<double>(), 1e-9);
  EXPECT_NEAR(r.map, ref["MAP"].get<double>(), 1e-9);
  EXPECT_NEAR(r.f1, ref["F1"].get<double>(), 1e-9);
  EXPECT_NEAR(r.r99, ref["R99"].get<double>(), 1e-9);
  EXPECT_NEAR(r.r50, ref["R50"].get<double>(), 1e-9);
  EXPECT_EQ(r.scenes.size(), scenes.size());
  // And the official tool's scene list (only scenes with a results file) is the same here.
  EXPECT_EQ(
      load_scenes((dir / "gt").string(), (dir / "results").string(), MissingResults::Skip).size(),
      scenes.size());
}

TEST(Evaluation, AgreesWithLiteralRulesOnRandomDatasets) {
  std::mt19937 rng(2024);
  const std::vector<PoseUtils> pus = {plain_pu(), affine_pu(rng, klein_four(), false, 0.01),
                                      affine_pu(rng, cyclic_z(3), true, 0.01),
                                      revolution_pu(rng, true, 0.02, 0.01),
                                      revolution_pu(rng, false, 0.02, 0.01)};
  int checked = 0;
  for (size_t k = 0; k < pus.size(); ++k) {
    for (int variant = 0; variant < 3; ++variant) {
      EvalOptions o;
      o.max_occlusion = variant == 1 ? 0.7 : 0.5;
      o.max_results = variant == 2 ? 3 : -1;
      const auto scenes = random_dataset(rng, pus[k], 12);
      const EvalResult fast = evaluate(scenes, pus[k], o);
      const RefResult lit = ref_evaluate(scenes, pus[k], o);
      ASSERT_EQ(fast.mean_curve.size(), lit.p.size());
      for (size_t j = 0; j < lit.p.size(); ++j) {
        ASSERT_NEAR(fast.mean_curve.precision[j], lit.p[j], 1e-12)
            << k << "/" << variant << " @" << j;
        ASSERT_NEAR(fast.mean_curve.recall[j], lit.r[j], 1e-12) << k << "/" << variant << " @" << j;
      }
      for (size_t i = 0; i < scenes.size(); ++i)
        EXPECT_NEAR(fast.scenes[i].ap, lit.scene_ap[i], 1e-12) << scenes[i].name;
      EXPECT_NEAR(fast.ap, lit.ap, 1e-12);
      EXPECT_NEAR(fast.map, lit.map, 1e-12);
      ++checked;
    }
  }
  EXPECT_EQ(checked, 15);
}

TEST(Evaluation, SymmetricObjectRotatedByGroupElementIsTruePositive) {
  // One truth; one result rotated by a quarter turn about z.
  // C4 about z (Λxx = Λyy): it is the same pose → TP. Curve (p, r):
  // +inf (1, 0); score 1 (1, 1). AP = 1·(0−0) + 1·(1−0) = 1.
  const Mat3 quarter = rot(Vec3::UnitZ(), M_PI / 2);
  const Mat3 R0 = rot(Vec3(1, 2, 3), 0.7);
  const std::vector<SceneInput> s = {
      scene("a", {truth(Vec3(0.1, 0, 0), 0.1, R0)}, {det(Vec3(0.1, 0.001, 0), 1, R0 * quarter)})};
  const EvalResult r = evaluate(s, plain_pu(cyclic_z(4)));
  expect_curve(r.mean_curve, {1, 1}, {0, 1});
  EXPECT_NEAR(r.ap, 1.0, 1e-12);
  EXPECT_EQ(r.scenes[0].counts[1].tp, 1);
  // No symmetry: the distance is 0.01·|Rz(π/2) − I|_F = 0.02 > 0.01 → FP.
  // Curve: +inf (1, 0); score 1 (0, 0). AP = 0.
  const EvalResult r2 = evaluate(s, plain_pu());
  expect_curve(r2.mean_curve, {1, 0}, {0, 0});
  EXPECT_NEAR(r2.ap, 0.0, 1e-12);
  EXPECT_EQ(r2.scenes[0].counts[1].fp, 1);
  EXPECT_EQ(r2.scenes[0].counts[1].fn, 1);
}

TEST(Evaluation, RevolutionObjectWithAndWithoutFlip) {
  // One truth; result A spun 1 rad about the axis (score 0.9), result B
  // flipped upside down near another truth (score 0.8).
  PoseUtils pu;
  pu.type = PoseUtils::Type::Revolution;
  pu.lambda = 0.02;
  pu.distance_threshold = 0.01;
  const Mat3 R0 = rot(Vec3(0, 1, 1), 0.4);
  const std::vector<SceneInput> s = {
      scene("rev", {truth(Vec3(0, 0, 0), 0.1, R0), truth(Vec3(0.3, 0, 0), 0.1, R0)},
            {det(Vec3(0, 0, 0.002), 0.9, R0 * rot(Vec3::UnitZ(), 1.0)),
             det(Vec3(0.3, 0.002, 0), 0.8, R0 * rot(Vec3::UnitX(), M_PI))})};
  // Without flip symmetry B is 2λ = 0.04 away → FP.
  // +inf (1, 0); 0.9 (1, 1/2); 0.8 (1/2, 1/2). AP = 1·1/2 + 1/2·0 = 1/2.
  pu.rotoreflection = false;
  EvalResult r = evaluate(s, pu);
  expect_curve(r.mean_curve, {1, 1, 0.5}, {0, 0.5, 0.5});
  EXPECT_NEAR(r.ap, 0.5, 1e-12);
  // With it, B is a TP: 0.8 (1, 1). AP = 1/2 + 1·1/2 = 1.
  pu.rotoreflection = true;
  r = evaluate(s, pu);
  expect_curve(r.mean_curve, {1, 1, 1}, {0, 0.5, 1});
  EXPECT_NEAR(r.ap, 1.0, 1e-12);
  EXPECT_NEAR(r.f1, 1.0, 1e-12);
}

TEST(Evaluation, DuplicatesOneTruePositiveOneFalsePositive) {
  // Two results on one truth. +inf (1, 0); 0.9 {r1}: (1, 1);
  // 0.8 {r1, r2}: the truth's nearest positive is TP, the other FP → (1/2, 1).
  // AP = 1·1 + 1/2·0 = 1; F1 = 1 at 0.9.
  for (const bool closer_first : {true, false}) {
    const double d1 = closer_first ? 0.001 : 0.002, d2 = closer_first ? 0.002 : 0.001;
    const std::vector<SceneInput> s = {
        scene("dup", {truth(Vec3(0, 0, 0))}, {det(Vec3(d1, 0, 0), 0.9), det(Vec3(0, d2, 0), 0.8)})};
    const EvalResult r = evaluate(s, plain_pu());
    expect_curve(r.mean_curve, {1, 1, 0.5}, {0, 1, 1});
    EXPECT_NEAR(r.ap, 1.0, 1e-12);
    EXPECT_NEAR(r.f1, 1.0, 1e-12);
    EXPECT_EQ(r.f1_score_threshold, 0.9);
    const Counts c = r.scenes[0].counts[2];
    EXPECT_EQ(c.tp, 1);
    EXPECT_EQ(c.fp, 1);
    EXPECT_EQ(c.fn, 0);
  }
}

TEST(Evaluation, IgnoredInstanceMatchedIsNeitherTpNorFp) {
  // t0 to find (occlusion 0.2), t1 ignored (0.8). r1 on t1 (0.9), r0 on t0 (0.5).
  // +inf (1, 0); 0.9 {r1}: ignored → no TP, no FP → (1, 0); 0.5: (1, 1).
  // AP = 1·0 + 1·0 + 1·1 = 1.
  std::vector<SceneInput> s = {scene("ign",
                                     {truth(Vec3(0, 0, 0), 0.2), truth(Vec3(0.2, 0, 0), 0.8)},
                                     {det(Vec3(0.2, 0.001, 0), 0.9), det(Vec3(0, 0.001, 0), 0.5)})};
  EvalResult r = evaluate(s, plain_pu());
  expect_curve(r.mean_curve, {1, 1, 1}, {0, 0, 1});
  EXPECT_NEAR(r.ap, 1.0, 1e-12);
  EXPECT_EQ(r.scenes[0].num_to_find, 1);
  EXPECT_EQ(r.scenes[0].counts[1].ignored, 1);
  EXPECT_EQ(r.scenes[0].counts[1].fp, 0);
  // A second, farther result on the ignored instance is a duplicate: the
  // official tool counts it FP. Scores 0.9 r1, 0.7 r2 (dup), 0.5 r0:
  // +inf (1, 0); 0.9 (1, 0); 0.7 (0, 0); 0.5 {r1 ign, r2 FP, r0 TP}: (1/2, 1).
  // AP = 1/2·1 = 1/2.
  s[0].results.push_back(det(Vec3(0.2, 0.003, 0), 0.7));
  r = evaluate(s, plain_pu());
  expect_curve(r.mean_curve, {1, 1, 0, 0.5}, {0, 0, 0, 1});
  EXPECT_NEAR(r.ap, 0.5, 1e-12);
  // With max occlusion 0.9 both are to be found: 0.9 (1, 1/2); 0.7 (1/2, 1/2);
  // 0.5 (2/3, 1). AP = 1·1/2 + 1/2·0 + 2/3·1/2 = 5/6.
  EvalOptions o;
  o.max_occlusion = 0.9;
  r = evaluate(s, plain_pu(), o);
  expect_curve(r.mean_curve, {1, 1, 0.5, 2.0 / 3}, {0, 0.5, 0.5, 1});
  EXPECT_NEAR(r.ap, 5.0 / 6, 1e-12);
}

TEST(Evaluation, EmptyScenes) {
  // No truth, no result: the single point +inf (1, 1); AP = 1.
  EvalResult r = evaluate({scene("empty", {}, {})}, plain_pu());
  expect_curve(r.mean_curve, {1}, {1});
  EXPECT_NEAR(r.ap, 1.0, 1e-12);
  // No truth but results: all FP. +inf (1, 1); 0.6 (0, 1); 0.3 (0, 1).
  // AP = 1·1 = 1 (recall is 1 from the start: nothing to find), F1 = 1 at +inf.
  r = evaluate({scene("fp", {}, {det(Vec3(0, 0, 0), 0.6), det(Vec3(1, 0, 0), 0.3)})}, plain_pu());
  expect_curve(r.mean_curve, {1, 0, 0}, {1, 1, 1});
  EXPECT_NEAR(r.ap, 1.0, 1e-12);
  EXPECT_EQ(r.scenes[0].counts[2].fp, 2);
  EXPECT_TRUE(std::isinf(r.f1_score_threshold));
  // Truths but no result: +inf (1, 0) only; AP = 0.
  r = evaluate({scene("miss", {truth(Vec3(0, 0, 0))}, {})}, plain_pu());
  expect_curve(r.mean_curve, {1}, {0});
  EXPECT_NEAR(r.ap, 0.0, 1e-12);
  EXPECT_NEAR(r.f1, 0.0, 1e-12);
  EXPECT_EQ(r.scenes[0].at_best_f1.fn, 1);
}

TEST(Evaluation, SceneWithNothingToFind) {
  // Every truth occluded beyond the limit; results on them are ignored.
  // Every point (1, 1): AP = 1; MAP = 1.
  const EvalResult r =
      evaluate({scene("hidden", {truth(Vec3(0, 0, 0), 0.9), truth(Vec3(0.2, 0, 0), 0.6)},
                      {det(Vec3(0, 0, 0.001), 0.7), det(Vec3(0.2, 0, 0.001), 0.4)})},
               plain_pu());
  expect_curve(r.mean_curve, {1, 1, 1}, {1, 1, 1});
  EXPECT_NEAR(r.ap, 1.0, 1e-12);
  EXPECT_NEAR(r.map, 1.0, 1e-12);
  EXPECT_EQ(r.scenes[0].num_to_find, 0);
  EXPECT_EQ(r.scenes[0].counts[2].ignored, 2);
}

TEST(Evaluation, ResultLimit) {
  // Three truths; a (0.9, on t0), b (0.8, far → FP), c (0.7, on t1).
  const std::vector<SceneInput> s = {
      scene("lim", {truth(Vec3(0, 0, 0)), truth(Vec3(0.2, 0, 0)), truth(Vec3(0.4, 0, 0))},
            {det(Vec3(0, 0, 0.001), 0.9), det(Vec3(1, 1, 1), 0.8), det(Vec3(0.2, 0, 0.001), 0.7)})};
  // No limit: +inf (1, 0); 0.9 (1, 1/3); 0.8 (1/2, 1/3); 0.7 (2/3, 2/3).
  // AP = 1·1/3 + 1/2·0 + 2/3·1/3 = 5/9.
  EvalResult r = evaluate(s, plain_pu());
  expect_curve(r.mean_curve, {1, 1, 0.5, 2.0 / 3}, {0, 1.0 / 3, 1.0 / 3, 2.0 / 3});
  EXPECT_NEAR(r.ap, 5.0 / 9, 1e-12);
  // Limit 2: only {a, b} ever; recall = TP / min(2, TP+FN):
  // +inf (1, 0); 0.9 (1, 1/2); 0.8 (1/2, 1/2); 0.7 (1/2, 1/2). AP = 1/2.
  EvalOptions o;
  o.max_results = 2;
  r = evaluate(s, plain_pu(), o);
  expect_curve(r.mean_curve, {1, 1, 0.5, 0.5}, {0, 0.5, 0.5, 0.5});
  EXPECT_NEAR(r.ap, 0.5, 1e-12);
  EXPECT_EQ(r.scenes[0].counts[3].tp + r.scenes[0].counts[3].fp, 2);
}

TEST(Evaluation, MacroAverageOverScenes) {
  // S1: a TP at 0.9. S2: an FP at 0.5. Dataset thresholds +inf, 0.9, 0.5.
  // S1: (1,0) (1,1) (1,1); S2: (1,0) (1,0) (0,0). Mean: (1,0) (1,1/2) (1/2,1/2).
  // AP = 1·1/2 + 1/2·0 = 1/2. MAP = (1 + 0)/2. F1 = 2·1·1/2/(3/2) = 2/3 at 0.9.
  // R99: precision falls below 0.99 after (1, 1/2) → 1/2. R50: never below → last, 1/2.
  const std::vector<SceneInput> s = {
      scene("s1", {truth(Vec3(0, 0, 0))}, {det(Vec3(0, 0, 0.001), 0.9)}),
      scene("s2", {truth(Vec3(0, 0, 0))}, {det(Vec3(0.5, 0, 0), 0.5)})};
  const EvalResult r = evaluate(s, plain_pu());
  expect_curve(r.mean_curve, {1, 1, 0.5}, {0, 0.5, 0.5});
  EXPECT_NEAR(r.ap, 0.5, 1e-12);
  EXPECT_NEAR(r.map, 0.5, 1e-12);
  EXPECT_NEAR(r.f1, 2.0 / 3, 1e-12);
  EXPECT_EQ(r.f1_score_threshold, 0.9);
  EXPECT_NEAR(r.r99, 0.5, 1e-12);
  EXPECT_NEAR(r.r50, 0.5, 1e-12);
  EXPECT_EQ(r.total_at_best_f1.tp, 1);
  EXPECT_EQ(r.total_at_best_f1.fp, 0);
  EXPECT_EQ(r.total_at_best_f1.fn, 1);
  EXPECT_NEAR(r.scenes[0].ap, 1.0, 1e-12);
  EXPECT_NEAR(r.scenes[1].ap, 0.0, 1e-12);
}

TEST(Evaluation, ThreadCountDoesNotChangeResults) {
  std::mt19937 rng(5);
  const PoseUtils pu = plain_pu();
  const auto scenes = random_dataset(rng, pu, 40);
  EvalOptions one;
  one.num_threads = 1;
  EvalOptions two;
  two.num_threads = 2;
  const EvalResult a = evaluate(scenes, pu, one), b = evaluate(scenes, pu, two);
  EXPECT_EQ(a.ap, b.ap);
  EXPECT_EQ(a.map, b.map);
  EXPECT_EQ(a.mean_curve.precision, b.mean_curve.precision);
}

TEST(Evaluation, Metrics) {
  // AP: 1·0.2 + 1·0 + 0.8·0.2 + 0.995·0.2 + 0.4·0.2.
  const std::vector<double> p = {1, 1, 0.8, 0.995, 0.4}, r = {0, 0.2, 0.4, 0.6, 0.8};
  EXPECT_NEAR(average_precision(p, r), 0.2 + 0.16 + 0.199 + 0.08, 1e-12);
  // R99: falls below 0.99 at points 2 (after recall 0.2) and 4 (after 0.6) → 0.6.
  EXPECT_NEAR(recall_at_precision(p, r, 0.99), 0.6, 1e-12);
  EXPECT_NEAR(recall_at_precision(p, r, 0.5), 0.6, 1e-12);
  // Never below: the last recall.
  EXPECT_NEAR(recall_at_precision(p, r, 0.3), 0.8, 1e-12);
  int idx = -2;
  // F1 per point: 0, 1/3, 0.5333, 0.7495, 0.5333.
  EXPECT_NEAR(best_f1(p, r, &idx), 2 * 0.995 * 0.6 / 1.595, 1e-12);
  EXPECT_EQ(idx, 3);
  // p + r = 0 is skipped; nothing left → −1.
  EXPECT_EQ(best_f1({0, 0}, {0, 0}, &idx), -1);
  EXPECT_EQ(idx, -1);
  EXPECT_THROW(average_precision({1}, {0, 1}), Error);
}

TEST(Evaluation, MultiClassMatchesPerClassEvaluation) {
  std::mt19937 rng(9);
  std::map<int, PoseUtils> pus = {{0, plain_pu()}, {3, affine_pu(rng, klein_four(), false, 0.01)}};
  std::vector<SceneInput> mixed;
  std::map<int, std::vector<SceneInput>> split;
  for (const auto& [c, pu] : pus) split[c] = random_dataset(rng, pu, 10);
  for (int i = 0; i < 10; ++i) {
    SceneInput s;
    s.name = "s" + std::to_string(i);
    for (auto& [c, scenes] : split) {
      scenes[i].name = s.name;
      for (auto g : scenes[i].gt) {
        g.class_id = c;
        g.T_world_obj.t.x() += c;  // keep classes apart (it must not matter)
        s.gt.push_back(g);
      }
      for (auto d : scenes[i].results) {
        d.class_id = c;
        d.T_world_obj.t.x() += c;
        s.results.push_back(d);
      }
    }
    mixed.push_back(s);
  }
  const MultiClassEvalResult mc = evaluate_multiclass(mixed, pus);
  ASSERT_EQ(mc.per_class.size(), 2u);
  double mean_ap = 0;
  for (const auto& [c, scenes] : split) {
    std::vector<SceneInput> present;  // scenes where the class appears
    for (const auto& s : scenes)
      if (!s.gt.empty() || !s.results.empty()) present.push_back(s);
    const EvalResult alone = evaluate(present, pus.at(c));
    EXPECT_NEAR(mc.per_class.at(c).ap, alone.ap, 1e-12) << c;
    EXPECT_NEAR(mc.per_class.at(c).map, alone.map, 1e-12) << c;
    mean_ap += alone.ap / 2;
  }
  EXPECT_NEAR(mc.ap, mean_ap, 1e-12);
  // A result of a class without poseutils is an error naming scene, entry, class.
  mixed[1].results.push_back(det(Vec3(0, 0, 0), 0.5, Mat3::Identity(), 7));
  try {
    evaluate_multiclass(mixed, pus);
    ADD_FAILURE() << "no exception";
  } catch (const Error& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("s1"), std::string::npos) << msg;
    EXPECT_NE(msg.find("class 7"), std::string::npos) << msg;
  }
}

TEST(Evaluation, RejectsBadArguments) {
  EXPECT_THROW(evaluate({}, plain_pu()), Error);
  PoseUtils bad = plain_pu();
  bad.distance_threshold = -1;
  EXPECT_THROW(evaluate({scene("a", {}, {})}, bad), Error);
  EXPECT_THROW(
      evaluate({scene("a", {}, {det(Vec3(0, 0, 0), std::numeric_limits<double>::quiet_NaN())})},
               plain_pu()),
      Error);
}

// ---------------------------------------------------------------------------
// Folders

namespace {

struct TempDataset {
  fs::path root;
  explicit TempDataset(const std::string& name) {
    root =
        fs::temp_directory_path() / ("pprnet_test_eval_" + name + "_" + std::to_string(::getpid()));
    fs::remove_all(root);
    fs::create_directories(root / "gt");
    fs::create_directories(root / "results");
  }
  ~TempDataset() { fs::remove_all(root); }
  std::string gt() const { return (root / "gt").string(); }
  std::string res() const { return (root / "results").string(); }
  void write(const std::string& rel, const std::string& text) const {
    std::ofstream(root / rel) << text;
  }
};

const char* kOneTruth =
    R"([{"R": [[1,0,0],[0,1,0],[0,0,1]], "t": [0,0,0], "segmentation_id": 1, "occlusion_rate": 0.1}])";
const char* kOneResult = R"([{"R": [[1,0,0],[0,1,0],[0,0,1]], "t": [0,0,0.001], "score": 1}])";

template <typename F>
std::string error_of(F fn) {
  try {
    fn();
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST(EvaluationFolders, PairsFilesByNameAndCountsMissingResultsAsEmpty) {
  TempDataset d("pairs");
  d.write("gt/a.json", kOneTruth);
  d.write("gt/b.json", kOneTruth);
  d.write("results/a.json", kOneResult);
  d.write("results/notes.txt", "ignored: not .json");
  auto scenes = load_scenes(d.gt(), d.res());
  ASSERT_EQ(scenes.size(), 2u);
  EXPECT_EQ(scenes[0].name, "a");
  EXPECT_EQ(scenes[1].name, "b");
  EXPECT_EQ(scenes[0].results.size(), 1u);
  EXPECT_TRUE(scenes[1].results.empty());
  // a: AP 1; b (no results file): AP 0 → MAP 1/2.
  EXPECT_NEAR(evaluate(scenes, plain_pu()).map, 0.5, 1e-12);
  // The official tool only lists results/: b is left out.
  scenes = load_scenes(d.gt(), d.res(), MissingResults::Skip);
  ASSERT_EQ(scenes.size(), 1u);
  EXPECT_NE(error_of([&] { load_scenes(d.gt(), d.res(), MissingResults::Error); }).find("b.json"),
            std::string::npos);
}

TEST(EvaluationFolders, ResultWithoutGroundTruthIsAnError) {
  TempDataset d("orphan");
  d.write("gt/a.json", kOneTruth);
  d.write("results/a.json", kOneResult);
  d.write("results/zz.json", kOneResult);
  const std::string msg = error_of([&] { load_scenes(d.gt(), d.res()); });
  EXPECT_NE(msg.find("zz.json"), std::string::npos) << msg;
  EXPECT_NE(msg.find("no ground-truth"), std::string::npos) << msg;
}

TEST(EvaluationFolders, EmptyOrMissingFolderIsAnError) {
  TempDataset d("empty");
  EXPECT_NE(error_of([&] { load_scenes(d.gt(), d.res()); }).find("no ground-truth file"),
            std::string::npos);
  EXPECT_NE(error_of([&] { load_scenes((d.root / "nope").string(), d.res()); }).find("nope"),
            std::string::npos);
}

TEST(EvaluationFolders, BadFilesNameFileEntryAndField) {
  TempDataset d("bad");
  d.write("gt/a.json", kOneTruth);
  d.write("results/a.json", R"([{"R": [[1,0,0],[0,1,0],[0,0,1]], "t": [0,0,0]}])");
  std::string msg = error_of([&] { load_scenes(d.gt(), d.res()); });
  EXPECT_NE(msg.find("a.json: entry 0"), std::string::npos) << msg;
  EXPECT_NE(msg.find("score"), std::string::npos) << msg;
  d.write("results/a.json", "[{");
  msg = error_of([&] { load_scenes(d.gt(), d.res()); });
  EXPECT_NE(msg.find("malformed JSON"), std::string::npos) << msg;
  d.write("results/a.json", kOneResult);
  d.write(
      "gt/a.json",
      R"([{"R": [[2,0,0],[0,1,0],[0,0,1]], "t": [0,0,0], "segmentation_id": 1, "occlusion_rate": 0.1}])");
  msg = error_of([&] { load_scenes(d.gt(), d.res()); });
  EXPECT_NE(msg.find("not a rotation"), std::string::npos) << msg;
}

TEST(EvaluationFolders, ManyScenesLoadInOrderAndReportTheBadFile) {
  // ≥ 32 scenes: the parallel reading path.
  TempDataset d("many");
  for (int i = 0; i < 40; ++i) {
    const std::string name = fmt::format("scene_{:03d}.json", i);
    d.write("gt/" + name, kOneTruth);
    d.write("results/" + name, kOneResult);
  }
  auto scenes = load_scenes(d.gt(), d.res());
  ASSERT_EQ(scenes.size(), 40u);
  for (int i = 0; i < 40; ++i) {
    EXPECT_EQ(scenes[i].name, fmt::format("scene_{:03d}", i));
    EXPECT_EQ(scenes[i].gt.size(), 1u);
    EXPECT_EQ(scenes[i].results.size(), 1u);
  }
  EXPECT_NEAR(evaluate(scenes, plain_pu()).ap, 1.0, 1e-12);
  d.write("results/scene_017.json", "[1, 2");
  d.write("results/scene_031.json", "{}");
  const std::string msg = error_of([&] { load_scenes(d.gt(), d.res()); });
  EXPECT_NE(msg.find("scene_017.json"), std::string::npos) << msg;  // the first in name order
}
