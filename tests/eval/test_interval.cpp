// Tests of the AP's spread over piles (pprnet/eval/interval.h): the units a
// scene name gives, the weighted mean-curve AP against evaluate() on copies
// and subsets, the bootstrap's degenerate cases, the multi-class mean.
#include "eval/eval_test_util.h"
#include "pprnet/core/error.h"
#include "pprnet/eval/evaluation.h"
#include "pprnet/eval/interval.h"

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <random>

using namespace pprnet;
using namespace pprnet::eval;
using namespace pprnet::eval::testing;

namespace {

PoseUtils plain_pu(double threshold = 0.01) {
  PoseUtils pu;
  pu.Lambda = Vec3(0.01, 0.01, 0.02).asDiagonal();
  pu.G = {Mat3::Identity()};
  pu.distance_threshold = threshold;
  return pu;
}

/// `piles` drop cycles of `per_pile` scenes ("val_CCCC_KKK"); pile c finds
/// its parts with probability hit[c % hit.size()]; misses are far off.
/// Classes 0..classes-1 in turn.
std::vector<SceneInput> piles_dataset(std::mt19937& rng, int piles, int per_pile,
                                      const std::vector<double>& hit, int classes = 1) {
  std::uniform_real_distribution<double> u(0, 1);
  std::vector<SceneInput> out;
  for (int c = 0; c < piles; ++c)
    for (int k = 1; k <= per_pile; ++k) {
      SceneInput s;
      s.name = fmt::format("val_{:04d}_{:03d}", c, k);
      for (int i = 0; i < k + 2; ++i) {
        GtInstance g;
        g.T_world_obj = random_pose(rng);
        g.occlusion_rate = 0.6 * u(rng);
        g.class_id = classes > 1 ? i % classes : -1;
        s.gt.push_back(g);
        if (u(rng) < 0.15) continue;  // no result
        ScoredPose d;
        d.T_world_obj = g.T_world_obj;
        const bool good = u(rng) < hit[c % hit.size()];
        d.T_world_obj.t.x() += good ? 0.002 * u(rng) : 0.05 + 0.05 * u(rng);
        d.score = std::round(u(rng) * 50) / 50 + (good ? 0.3 : 0);  // ties across scenes
        d.class_id = g.class_id;
        s.results.push_back(d);
      }
      out.push_back(std::move(s));
    }
  return out;
}

std::vector<SceneInput> pile(const std::vector<SceneInput>& scenes, const std::string& unit) {
  std::vector<SceneInput> sub;
  for (const auto& s : scenes)
    if (scene_unit(s.name) == unit) sub.push_back(s);
  return sub;
}

}  // namespace

TEST(ApInterval, ASceneNamesItsDropCycle) {
  EXPECT_EQ(scene_unit("val_0002_017"), "val_0002");
  EXPECT_EQ(scene_unit("train_0000_001"), "train_0000");
  EXPECT_EQ(scene_unit("my_bin_0003_010"), "my_bin_0003");
  EXPECT_EQ(scene_unit("0002_017"), "0002");
  // Not PREFIX_CCCC_KKK: a unit of its own.
  EXPECT_EQ(scene_unit("000"), "000");
  EXPECT_EQ(scene_unit("val_x_017"), "val_x_017");
  EXPECT_EQ(scene_unit("val_0002_a"), "val_0002_a");
  EXPECT_EQ(scene_unit("_017"), "_017");
  EXPECT_EQ(scene_unit("scene"), "scene");
}

TEST(ApInterval, WeightedApCountsAWeightAsCopiesOfTheScene) {
  std::mt19937 rng(5);
  const PoseUtils pu = plain_pu();
  const auto scenes = piles_dataset(rng, 3, 6, {0.9, 0.5, 0.7});
  const EvalResult r = evaluate(scenes, pu);
  ASSERT_GT(r.ap, 0.05);
  ASSERT_LT(r.ap, 0.95);
  EXPECT_NEAR(weighted_ap(r, std::vector<double>(scenes.size(), 1.0)), r.ap, 1e-12);
  // Scene 2 twice, scene 7 three times, scenes 0 and 11 left out.
  std::vector<double> w(scenes.size(), 1.0);
  w[2] = 2;
  w[7] = 3;
  w[0] = w[11] = 0;
  std::vector<SceneInput> copies;
  for (size_t i = 0; i < scenes.size(); ++i)
    for (int n = 0; n < static_cast<int>(w[i]); ++n) {
      SceneInput s = scenes[i];
      s.name += fmt::format("_copy{}", n);
      copies.push_back(s);
    }
  EXPECT_NEAR(weighted_ap(r, w), evaluate(copies, pu).ap, 1e-12);
  EXPECT_TRUE(std::isnan(weighted_ap(r, std::vector<double>(scenes.size(), 0.0))));
  EXPECT_THROW(weighted_ap(r, std::vector<double>(3, 1.0)), Error);
  w[1] = -1;
  EXPECT_THROW(weighted_ap(r, w), Error);
}

TEST(ApInterval, EachPilesApIsItsScenesAloneAndTheIntervalSpansThem) {
  std::mt19937 rng(11);
  const PoseUtils pu = plain_pu();
  const auto scenes = piles_dataset(rng, 6, 8, {0.95, 0.4, 0.7});
  const EvalResult r = evaluate(scenes, pu);
  const ApInterval iv = ap_interval(r);
  ASSERT_EQ(iv.units, 6);
  EXPECT_EQ(iv.ap, r.ap);
  for (int u = 0; u < iv.units; ++u) {
    EXPECT_EQ(iv.unit_names[u], fmt::format("val_{:04d}", u));
    EXPECT_EQ(iv.unit_scenes[u], 8);
    EXPECT_NEAR(iv.unit_ap[u], evaluate(pile(scenes, iv.unit_names[u]), pu).ap, 1e-12);
  }
  // Piles this different give a wide interval around the AP, within the
  // piles' range; the same seed the same draws.
  const double lo = *std::min_element(iv.unit_ap.begin(), iv.unit_ap.end());
  const double hi = *std::max_element(iv.unit_ap.begin(), iv.unit_ap.end());
  EXPECT_GT(hi - lo, 0.2);
  EXPECT_LT(iv.low, r.ap);
  EXPECT_GT(iv.high, r.ap);
  EXPECT_GT(iv.low, lo);
  EXPECT_LT(iv.high, hi);
  EXPECT_GT(iv.std_error, 0.01);
  EXPECT_EQ(iv.replicates, 2000);
  const ApInterval again = ap_interval(r);
  EXPECT_EQ(again.low, iv.low);
  EXPECT_EQ(again.high, iv.high);
  // A narrower level lies inside the wider one.
  IntervalOptions o;
  o.level = 0.5;
  const ApInterval half = ap_interval(r, o);
  EXPECT_GE(half.low, iv.low);
  EXPECT_LE(half.high, iv.high);
}

TEST(ApInterval, IdenticalPilesGiveNoSpreadAndOnePileNoInterval) {
  std::mt19937 rng(3);
  const PoseUtils pu = plain_pu();
  const auto one = piles_dataset(rng, 1, 10, {0.6});
  // The same pile under four cycle numbers: every draw is the same data set.
  std::vector<SceneInput> four;
  for (int c = 0; c < 4; ++c)
    for (auto s : one) {
      s.name = fmt::format("val_{:04d}_{}", c, s.name.substr(9));
      four.push_back(s);
    }
  const ApInterval same = ap_interval(evaluate(four, pu));
  ASSERT_EQ(same.units, 4);
  EXPECT_NEAR(same.low, same.ap, 1e-12);
  EXPECT_NEAR(same.high, same.ap, 1e-12);
  EXPECT_NEAR(same.std_error, 0, 1e-12);
  const EvalResult r1 = evaluate(one, pu);
  EXPECT_NEAR(same.ap, r1.ap, 1e-12);
  // One pile: its AP, no draws.
  const ApInterval single = ap_interval(r1);
  EXPECT_EQ(single.units, 1);
  EXPECT_EQ(single.replicates, 0);
  EXPECT_EQ(single.low, r1.ap);
  EXPECT_EQ(single.high, r1.ap);
}

TEST(ApInterval, SeveralClassesUseTheMeanOverClasses) {
  std::mt19937 rng(8);
  const std::map<int, PoseUtils> pus = {{0, plain_pu()}, {1, plain_pu(0.02)}, {2, plain_pu()}};
  const auto scenes = piles_dataset(rng, 4, 5, {0.9, 0.3}, 3);
  const MultiClassEvalResult r = evaluate_multiclass(scenes, pus);
  const ApInterval iv = ap_interval(r);
  ASSERT_EQ(iv.units, 4);
  EXPECT_NEAR(iv.ap, r.ap, 1e-12);
  for (int u = 0; u < iv.units; ++u)
    EXPECT_NEAR(iv.unit_ap[u], evaluate_multiclass(pile(scenes, iv.unit_names[u]), pus).ap, 1e-12)
        << iv.unit_names[u];
  EXPECT_LT(iv.low, iv.high);
}

// Scenes grouped by their instance count: the bins partition the scenes and
// each bin's AP is evaluate() on its scenes alone (one class and three).
TEST(ApBySceneSize, EachBinIsItsScenesAlone) {
  std::mt19937 rng(5);
  const PoseUtils pu = plain_pu();
  // piles_dataset's scene k holds k + 2 instances: 3…14 over two piles.
  const auto scenes = piles_dataset(rng, 2, 12, {0.9, 0.5});
  const EvalResult r = evaluate(scenes, pu);
  const auto bins = ap_by_scene_size(r, 5);
  ASSERT_EQ(bins.size(), 3u);  // 1–5, 6–10, 11–15
  int total = 0;
  for (const auto& b : bins) {
    std::vector<SceneInput> sub;
    for (const auto& s : scenes) {
      const int n = static_cast<int>(s.gt.size());
      if (n >= b.lo && n <= b.hi) sub.push_back(s);
    }
    EXPECT_EQ(b.hi - b.lo, 4);
    EXPECT_EQ(b.scenes, static_cast<int>(sub.size())) << b.lo;
    EXPECT_NEAR(b.ap, evaluate(sub, pu).ap, 1e-12) << b.lo << "–" << b.hi;
    total += b.scenes;
  }
  EXPECT_EQ(total, static_cast<int>(scenes.size()));
  EXPECT_EQ(bins[0].lo, 1);
  EXPECT_EQ(bins[0].scenes, 2 * 3);  // sizes 3, 4, 5 in each pile
  // One bin wide enough for all: the AP itself.
  const auto all = ap_by_scene_size(r, 100);
  ASSERT_EQ(all.size(), 1u);
  EXPECT_NEAR(all[0].ap, r.ap, 1e-12);
  EXPECT_THROW(ap_by_scene_size(r, 0), Error);

  // Three classes: a scene's size counts every class; the bin's statistic
  // is the class mean on its scenes.
  const std::map<int, PoseUtils> pus = {{0, plain_pu()}, {1, plain_pu(0.02)}, {2, plain_pu()}};
  const auto mixed = piles_dataset(rng, 2, 12, {0.8, 0.4}, 3);
  const MultiClassEvalResult m = evaluate_multiclass(mixed, pus);
  const auto mbins = ap_by_scene_size(m, 5);
  ASSERT_EQ(mbins.size(), 3u);
  for (const auto& b : mbins) {
    std::vector<SceneInput> sub;
    for (const auto& s : mixed) {
      const int n = static_cast<int>(s.gt.size());
      if (n >= b.lo && n <= b.hi) sub.push_back(s);
    }
    EXPECT_EQ(b.scenes, static_cast<int>(sub.size()));
    EXPECT_NEAR(b.ap, evaluate_multiclass(sub, pus).ap, 1e-12) << b.lo;
  }
}

TEST(ApInterval, BadOptionsAreRefused) {
  std::mt19937 rng(1);
  const EvalResult r = evaluate(piles_dataset(rng, 2, 3, {0.5}), plain_pu());
  IntervalOptions o;
  o.replicates = 10;
  EXPECT_THROW(ap_interval(r, o), Error);
  o = {};
  o.level = 1;
  EXPECT_THROW(ap_interval(r, o), Error);
  o.level = 0;
  EXPECT_THROW(ap_interval(r, o), Error);
}

namespace {

/// `scenes` with the first result of every scene moved 10 cm off (a miss):
/// worse on every scene that has a result.
std::vector<SceneInput> worse(std::vector<SceneInput> scenes) {
  for (auto& s : scenes)
    if (!s.results.empty()) s.results.front().T_world_obj.t.x() += 0.1;
  return scenes;
}

}  // namespace

// The paired difference: its point values are evaluate()'s, a set against
// itself moves nothing, a set worse on every scene is worse in every draw,
// and pairing gives a tighter interval than the two intervals side by side.
TEST(ApDifference, IsThePairedBootstrapOfTheSamePiles) {
  std::mt19937 rng(21);
  const PoseUtils pu = plain_pu();
  const auto scenes = piles_dataset(rng, 6, 12, {0.95, 0.4, 0.7});
  const EvalResult a = evaluate(scenes, pu);
  const EvalResult b = evaluate(worse(scenes), pu);
  const auto d = ap_difference(a, b, {}, 5);
  // Every scene, then 1–5, 6–10, 11–15 (sizes 3…14).
  ASSERT_EQ(d.size(), 4u);
  EXPECT_EQ(d[0].scenes, 72);
  EXPECT_EQ(d[0].units, 6);
  EXPECT_NEAR(d[0].a, a.ap, 1e-12);
  EXPECT_NEAR(d[0].b, b.ap, 1e-12);
  EXPECT_NEAR(d[0].diff, a.ap - b.ap, 1e-12);
  const auto bins_a = ap_by_scene_size(a, 5), bins_b = ap_by_scene_size(b, 5);
  for (size_t k = 1; k < d.size(); ++k) {
    EXPECT_EQ(d[k].lo, bins_a[k - 1].lo);
    EXPECT_EQ(d[k].scenes, bins_a[k - 1].scenes);
    EXPECT_NEAR(d[k].a, bins_a[k - 1].ap, 1e-12) << d[k].lo;
    EXPECT_NEAR(d[k].b, bins_b[k - 1].ap, 1e-12) << d[k].lo;
    EXPECT_LE(d[k].low, d[k].diff);
    EXPECT_GE(d[k].high, d[k].diff);
  }
  // Worse on every scene: A higher in (nearly) every draw, the interval above 0.
  EXPECT_GT(d[0].diff, 0);
  EXPECT_GT(d[0].low, 0);
  EXPECT_GT(d[0].share_a_better, 0.99);
  EXPECT_EQ(d[0].replicates, 2000);
  // Pairing: the piles' own spread cancels, so the difference's standard
  // error is well under that of two independent intervals.
  const ApInterval ia = ap_interval(a), ib = ap_interval(b);
  EXPECT_LT(d[0].std_error,
            0.5 * std::sqrt(ia.std_error * ia.std_error + ib.std_error * ib.std_error));
  // A against itself: zero, with no spread, never higher.
  for (const auto& s : ap_difference(a, a)) {
    EXPECT_EQ(s.diff, 0);
    EXPECT_EQ(s.low, 0);
    EXPECT_EQ(s.high, 0);
    EXPECT_EQ(s.share_a_better, 0);
  }
  // Deterministic in the seed; swapping the sides negates.
  const auto again = ap_difference(a, b, {}, 5);
  EXPECT_EQ(again[0].low, d[0].low);
  const auto swapped = ap_difference(b, a, {}, 5);
  EXPECT_NEAR(swapped[0].diff, -d[0].diff, 1e-12);
  EXPECT_NEAR(swapped[0].high, -d[0].low, 1e-12);
}

TEST(ApDifference, SeveralClassesUseTheClassMean) {
  std::mt19937 rng(9);
  const std::map<int, PoseUtils> pus = {{0, plain_pu()}, {1, plain_pu(0.02)}, {2, plain_pu()}};
  const auto scenes = piles_dataset(rng, 4, 6, {0.9, 0.5}, 3);
  const auto a = evaluate_multiclass(scenes, pus);
  const auto b = evaluate_multiclass(worse(scenes), pus);
  const auto d = ap_difference(a, b);
  ASSERT_FALSE(d.empty());
  EXPECT_NEAR(d[0].diff, a.ap - b.ap, 1e-12);
  EXPECT_EQ(d[0].units, 4);
}

TEST(ApDifference, OtherScenesAreRefusedNamingOne) {
  std::mt19937 rng(4);
  const PoseUtils pu = plain_pu();
  const auto scenes = piles_dataset(rng, 2, 4, {0.8});
  const EvalResult a = evaluate(scenes, pu);
  auto fewer = scenes;
  fewer.pop_back();
  auto message = [&](const std::vector<SceneInput>& other) {
    try {
      ap_difference(a, evaluate(other, pu));
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string("<no error>");
  };
  EXPECT_NE(message(fewer).find(scenes.back().name), std::string::npos) << message(fewer);
  auto other_gt = scenes;
  other_gt[1].gt.pop_back();  // the same name, another ground truth
  EXPECT_NE(message(other_gt).find(scenes[1].name), std::string::npos) << message(other_gt);
  IntervalOptions o;
  o.replicates = 5;
  EXPECT_THROW(ap_difference(a, a, o), Error);
  EXPECT_THROW(ap_difference(a, a, {}, 0), Error);
}
