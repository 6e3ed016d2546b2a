// Tests of the error breakdown (pprnet/eval/breakdown.h): its counts are
// the protocol's, each cause is recognised in a scene built to hold it, the
// symmetric angle error is a property of the symmetry.
#include "eval/eval_test_util.h"
#include "pprnet/core/error.h"
#include "pprnet/eval/breakdown.h"
#include "pprnet/eval/evaluation.h"

#include <gtest/gtest.h>

#include <random>

using namespace pprnet;
using namespace pprnet::eval;
using namespace pprnet::eval::testing;

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

PoseUtils plain_pu() {
  PoseUtils pu;
  pu.Lambda = Vec3(0.01, 0.01, 0.02).asDiagonal();
  pu.distance_threshold = 0.01;
  return pu;
}

GtInstance truth(const Vec3& t, double occlusion = 0.1, const Mat3& R = Mat3::Identity()) {
  GtInstance g;
  g.T_world_obj = {R, t};
  g.occlusion_rate = occlusion;
  return g;
}

ScoredPose det(const Vec3& t, double score, const Mat3& R = Mat3::Identity()) {
  ScoredPose d;
  d.T_world_obj = {R, t};
  d.score = score;
  return d;
}

/// Scenes of truths and results of every kind: near copies, rotated and
/// shifted copies, duplicates, strays; occlusions on both sides of 0.5.
std::vector<SceneInput> random_scenes(std::mt19937& rng, int count) {
  std::uniform_real_distribution<double> u(0, 1), pos(-0.2, 0.2);
  std::vector<SceneInput> out;
  for (int s = 0; s < count; ++s) {
    SceneInput in;
    in.name = "s" + std::to_string(s);
    const int m = static_cast<int>(u(rng) * 8);
    for (int t = 0; t < m; ++t)
      in.gt.push_back(truth({pos(rng), pos(rng), pos(rng)}, u(rng), random_rotation(rng)));
    for (const auto& g : in.gt) {
      const int copies = static_cast<int>(u(rng) * 3);
      for (int c = 0; c < copies; ++c) {
        const Mat3 R = g.T_world_obj.R * rot(Vec3::UnitX(), (u(rng) - 0.5) * (u(rng) < 0.5 ? 0.3 : 3));
        const Vec3 t = g.T_world_obj.t + 0.01 * Vec3(u(rng), u(rng), u(rng)) * (u(rng) < 0.7 ? 0.4 : 3);
        in.results.push_back(det(t, std::round(u(rng) * 10) / 10, R));
      }
    }
    const int strays = static_cast<int>(u(rng) * 3);
    for (int k = 0; k < strays; ++k)
      in.results.push_back(det({pos(rng), pos(rng), pos(rng)}, u(rng), random_rotation(rng)));
    out.push_back(std::move(in));
  }
  return out;
}

}  // namespace

TEST(ErrorBreakdown, CountsAreTheProtocolsAndTheCausesAddUp) {
  std::mt19937 rng(7);
  const std::vector<PoseUtils> pus = {plain_pu(), affine_pu(rng, cyclic_z(2), false, 0.01),
                                      revolution_pu(rng, true, 0.02, 0.01)};
  int checked = 0;
  for (const PoseUtils& pu : pus) {
    for (int limit : {-1, 2}) {
      EvalOptions o;
      o.max_results = limit;
      const auto scenes = random_scenes(rng, 15);
      const EvalResult r = evaluate(scenes, pu, o);
      const ErrorBreakdown b = error_breakdown(scenes, pu, o, r.f1_score_threshold);
      EXPECT_EQ(b.tp, r.total_at_best_f1.tp);
      EXPECT_EQ(b.fp, r.total_at_best_f1.fp);
      EXPECT_EQ(b.fn, r.total_at_best_f1.fn);
      EXPECT_EQ(b.ignored, r.total_at_best_f1.ignored);
      EXPECT_EQ(b.num_to_find, r.num_to_find);
      EXPECT_EQ(b.fp, b.fp_duplicate + b.fp_orientation + b.fp_orientation_hidden + b.fp_position +
                          b.fp_background);
      EXPECT_EQ(b.fn, b.fn_orientation + b.fn_position + b.fn_neighbour + b.fn_missed_visible +
                          b.fn_missed_occluded);
      int in_bins = 0;
      for (int x : b.fp_orientation_angles) in_bins += x;
      EXPECT_EQ(in_bins, b.fp_orientation + b.fp_orientation_hidden);
      int to_find = 0, found = 0;
      for (int k = 0; k < ErrorBreakdown::kOcclusionBins; ++k) {
        to_find += b.to_find_by_occlusion[static_cast<size_t>(k)];
        found += b.found_by_occlusion[static_cast<size_t>(k)];
        EXPECT_LE(b.found_by_occlusion[static_cast<size_t>(k)],
                  b.to_find_by_occlusion[static_cast<size_t>(k)]);
        if (k >= 5) {
          EXPECT_EQ(b.to_find_by_occlusion[static_cast<size_t>(k)], 0) << "above 0.5";
        }
      }
      EXPECT_EQ(to_find, b.num_to_find);
      EXPECT_EQ(found, b.tp);
      checked += b.fp > 0 && b.tp > 0;
    }
  }
  EXPECT_GE(checked, 4);  // the random scenes do hold both kinds
}

TEST(ErrorBreakdown, EachCauseIsRecognised) {
  const PoseUtils pu = plain_pu();
  const Mat3 quarter = rot(Vec3::UnitX(), M_PI / 2 + 0.1);  // 95.7°
  SceneInput in;
  in.name = "built";
  in.gt = {truth({0, 0, 0}),                    // A: found
           truth({0.1, 0, 0}),                  // B: a result at its place, turned
           truth({0.2, 0, 0}),                  // C: a result 3 thresholds away
           truth({0.3, 0, 0}, 0.8),             // D: hidden, a turned result on it
           truth({0.4, 0, 0}, 0.1),             // E: nothing near, well visible
           truth({0.5, 0, 0}, 0.4),             // F: nothing near, occluded
           truth({0.6, 0, 0}, 0.3),             // G: only H's result near (2.5 thresholds)
           truth({0.625, 0, 0})};               // H: found
  in.results = {det({0, 0, 0}, 0.9),            // TP of A
                det({0.001, 0, 0}, 0.8),        // duplicate of A
                det({0.1, 0, 0}, 0.7, quarter), // orientation FP at B
                det({0.2, 0.03, 0}, 0.6),       // position FP near C
                det({0.3, 0, 0}, 0.5, quarter), // orientation FP on hidden D
                det({0, 0.5, 0}, 0.4),          // background
                det({0.625, 0, 0}, 0.3)};       // TP of H, the nearest positive to G
  const ErrorBreakdown b = error_breakdown({in}, pu);
  EXPECT_EQ(b.tp, 2);
  EXPECT_EQ(b.fp, 5);
  EXPECT_EQ(b.fp_duplicate, 1);
  EXPECT_EQ(b.fp_orientation, 1);
  EXPECT_EQ(b.fp_orientation_hidden, 1);
  EXPECT_EQ(b.fp_position, 1);
  EXPECT_EQ(b.fp_background, 1);
  EXPECT_EQ(b.fp_orientation_angles[4], 2);  // [90, 135)
  EXPECT_EQ(b.fn, 5);                        // B, C, E, F, G (D is not to be found)
  EXPECT_EQ(b.fn_orientation, 1);
  EXPECT_EQ(b.fn_position, 1);               // C: its own result, 3 thresholds off
  EXPECT_EQ(b.fn_neighbour, 1);              // G: the result near it is H's
  EXPECT_EQ(b.fn_missed_visible, 1);
  EXPECT_EQ(b.fn_missed_occluded, 1);
  EXPECT_NEAR(b.tp_centre_error_median, 0.0, 1e-12);
  EXPECT_NEAR(b.tp_angle_deg_median, 0.0, 1e-6);
  // By occlusion: A, B, C, E, H at 0.1 (bin 0: found A, H), G at 0.3 (bin
  // 2), F at 0.4 (bin 3); D (0.8) is not to be found.
  const std::array<int, 10> want_to_find{5, 0, 1, 1, 0, 0, 0, 0, 0, 0};
  const std::array<int, 10> want_found{2, 0, 0, 0, 0, 0, 0, 0, 0, 0};
  EXPECT_EQ(b.to_find_by_occlusion, want_to_find);
  EXPECT_EQ(b.found_by_occlusion, want_found);
  EXPECT_EQ(ErrorBreakdown::occlusion_bin(0.0), 0);
  EXPECT_EQ(ErrorBreakdown::occlusion_bin(-0.05), 0);
  EXPECT_EQ(ErrorBreakdown::occlusion_bin(0.1), 0);
  EXPECT_EQ(ErrorBreakdown::occlusion_bin(0.10001), 1);
  EXPECT_EQ(ErrorBreakdown::occlusion_bin(0.5), 4);
  EXPECT_EQ(ErrorBreakdown::occlusion_bin(1.0), 9);
  EXPECT_EQ(ErrorBreakdown::occlusion_bin(3.0), 9);

  // Above every score nothing is positive: every truth to find is missed.
  const ErrorBreakdown none = error_breakdown({in}, pu, {}, kInf);
  EXPECT_EQ(none.num_positives, 0);
  EXPECT_EQ(none.fn, 7);
  EXPECT_EQ(none.fn_missed_visible + none.fn_missed_occluded, 7);
  // At score 0.75 only A's two results are positive: B and C are missed outright too.
  const ErrorBreakdown top = error_breakdown({in}, pu, {}, 0.75);
  EXPECT_EQ(top.fp, 1);
  EXPECT_EQ(top.fn, 6);
  EXPECT_EQ(top.fn_orientation + top.fn_position + top.fn_neighbour, 0);
  EXPECT_EQ(top.fn_missed_visible, 4);  // B, C, E, H
  EXPECT_EQ(top.fn_missed_occluded, 2); // F, G

  const auto j = to_json(b);
  EXPECT_EQ(j["false_positives"]["orientation"], 1);
  EXPECT_EQ(j["missed"]["only_neighbours"], 1);
  EXPECT_EQ(j["orientation_fp_angles_deg"]["90-135"], 2);
  ASSERT_EQ(j["recall_by_occlusion"].size(), 3u);  // bins with truths only
  EXPECT_EQ(j["recall_by_occlusion"][0]["to_find"], 5);
  EXPECT_EQ(j["recall_by_occlusion"][0]["found"], 2);
  EXPECT_NEAR(j["recall_by_occlusion"][0]["recall"].get<double>(), 0.4, 1e-12);
  EXPECT_NEAR(j["recall_by_occlusion"][2]["occlusion"][0].get<double>(), 0.3, 1e-12);
  EXPECT_NE(format_breakdown(b, "t").find("found by occlusion: 0.0-0.1: 2/5 (40 %)"),
            std::string::npos);
  EXPECT_TRUE(j["score_threshold"].is_null());
  EXPECT_NE(format_breakdown(b, "t").find("background 1"), std::string::npos);
}

TEST(ErrorBreakdown, SymmetricAngleRespectsTheSymmetry) {
  std::mt19937 rng(11);
  const PoseUtils c4 = affine_pu(rng, cyclic_z(4), true, 0.01);
  const PoseUtils none = plain_pu();
  const PoseUtils rev = revolution_pu(rng, false);
  const PoseUtils rev_flip = revolution_pu(rng, true);
  for (int k = 0; k < 50; ++k) {
    const Mat3 A = random_rotation(rng), B = random_rotation(rng);
    const double plain = symmetric_angle_deg(none, A, B);
    // No symmetry: the geodesic angle, symmetric in its arguments.
    EXPECT_NEAR(plain, Eigen::AngleAxisd(A.transpose() * B).angle() * 180 / M_PI, 1e-6);
    EXPECT_NEAR(plain, symmetric_angle_deg(none, B, A), 1e-9);
    // A group element changes nothing; a group never increases the error.
    EXPECT_NEAR(symmetric_angle_deg(c4, A, B), symmetric_angle_deg(c4, A, B * c4.G[static_cast<size_t>(k % 4)]), 1e-6);
    EXPECT_LE(symmetric_angle_deg(c4, A, B), plain + 1e-9);
    // Revolution: a turn about the axis is free; with the flip, so is turning it over.
    // (poses are compared in the frame where the axis is z: R -> R·Rz(θ), R·Rx(π)).
    EXPECT_NEAR(symmetric_angle_deg(rev, A, A * rot(Vec3::UnitZ(), 1.0)), 0.0, 1e-4);
    EXPECT_NEAR(symmetric_angle_deg(rev, A, A * rot(Vec3::UnitX(), M_PI)), 180.0, 1e-4);
    EXPECT_NEAR(symmetric_angle_deg(rev_flip, A, A * rot(Vec3::UnitX(), M_PI)), 0.0, 1e-4);
    EXPECT_LE(symmetric_angle_deg(rev_flip, A, B), 90.0 + 1e-9);
  }
  // A known angle: 30° about x, no symmetry.
  EXPECT_NEAR(symmetric_angle_deg(none, Mat3::Identity(), rot(Vec3::UnitX(), M_PI / 6)), 30.0, 1e-9);
}

TEST(ErrorBreakdown, RefusesNoScenesAndABadPoseutils) {
  PoseUtils bad = plain_pu();
  bad.distance_threshold = 0;
  SceneInput in;
  in.name = "x";
  EXPECT_THROW(error_breakdown({}, plain_pu()), Error);
  EXPECT_THROW(error_breakdown({in}, bad), Error);
}

// A model that makes one systematic mistake — every first part of a scene
// reported as the part turned 109° and moved 18 mm in its own frame, in
// either of its symmetric representatives — shows it as the largest
// confusion, whatever the poses and beside random mistakes.
TEST(ErrorBreakdown, ConfusionsFindAModelsSystematicMistake) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(0, 1);
  const PoseUtils pu = affine_pu(rng, cyclic_z(2), true, 0.01);
  const Mat3 XR = rot(Vec3(0.73, -0.48, -0.48).normalized(), 1.9);
  const Vec3 Xt(0.015, 0.003, 0.010);
  std::vector<SceneInput> scenes;
  const int n = 30;
  for (int s = 0; s < n; ++s) {
    SceneInput in;
    in.name = "s" + std::to_string(s);
    for (int k = 0; k < 3; ++k)
      in.gt.push_back(truth({0.3 * k, 0.05 * u(rng), 0.5}, 0.1, random_rotation(rng)));
    // The systematic mistake: truth = positive ∘ X, a little noise.
    const Pose& a = in.gt[0].T_world_obj;
    const Mat3 Rd = a.R * rot(Vec3(u(rng), u(rng), u(rng)).normalized(), 0.01) * XR.transpose();
    in.results.push_back(det(a.t - Rd * Xt + 0.0005 * Vec3(u(rng), u(rng), u(rng)), 0.9,
                             Rd * pu.G[static_cast<size_t>(s % 2)]));
    // A random mistake near the second part, a right answer on the third.
    const Pose& b = in.gt[1].T_world_obj;
    in.results.push_back(det(b.t + 0.02 * Vec3(u(rng), u(rng), u(rng)), 0.8, random_rotation(rng)));
    in.results.push_back(det(in.gt[2].T_world_obj.t, 0.7, in.gt[2].T_world_obj.R));
    scenes.push_back(std::move(in));
  }
  const ErrorBreakdown b = error_breakdown(scenes, pu);
  EXPECT_EQ(b.tp, n);
  EXPECT_EQ(b.confusion_pool, 2 * n);
  ASSERT_FALSE(b.confusions.empty());
  const Confusion& c = b.confusions[0];
  EXPECT_EQ(c.count, n);
  // The reported offset is X up to the symmetry on either side: the same
  // shift length, and X's least-turning representative.
  EXPECT_NEAR(c.offset.t.norm(), Xt.norm(), 1e-3);
  double least = 180;
  for (const Mat3& gl : pu.G)
    for (const Mat3& gr : pu.G)
      least = std::min(least, Eigen::AngleAxisd(gl.transpose() * XR * gr).angle() * 180 / M_PI);
  EXPECT_NEAR(c.angle_deg(), least, 1.5);
  EXPECT_NEAR(c.axis().norm(), 1.0, 1e-9);
  // The random mistakes do not form a group as large.
  for (size_t k = 1; k < b.confusions.size(); ++k) EXPECT_LT(b.confusions[k].count, n / 3);
  const auto j = to_json(b);
  EXPECT_EQ(j["confusions"][0]["n"].get<int>(), n);
  EXPECT_NE(format_breakdown(b, "t").find("confusions"), std::string::npos);

  // Without the mistake there is no large group; a revolution has none at all.
  for (auto& in : scenes) in.results.erase(in.results.begin());
  const ErrorBreakdown clean = error_breakdown(scenes, pu);
  EXPECT_EQ(clean.confusion_pool, n);
  for (const Confusion& k : clean.confusions) EXPECT_LT(k.count, n / 3);
  const ErrorBreakdown rev = error_breakdown(scenes, revolution_pu(rng, false));
  EXPECT_EQ(rev.confusion_pool, 0);
  EXPECT_TRUE(rev.confusions.empty());
}
