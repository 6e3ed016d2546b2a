// The loss: zero at a perfect prediction, invariant under each class's
// symmetries, weights and visibility weighting, gradients to every head.
#include "model_test_util.h"
#include "pprnet/core/error.h"
#include "pprnet/geometry/symmetry.h"
#include "pprnet/model/loss.h"

#include <gtest/gtest.h>

namespace pprnet::model {
namespace {

using testing::random_rotation;
using testing::to_tensor;

constexpr int64_t B = 2, N = 50;

ClassSymmetry finite(const std::vector<Mat3>& G, const Vec3& lambda_diag) {
  ClassSymmetry s;
  s.kind = ClassSymmetry::Kind::Finite;
  s.G = G;
  s.Lambda = lambda_diag.asDiagonal();
  return s;
}
ClassSymmetry revolution(double lambda, bool flip) {
  ClassSymmetry s;
  s.kind = ClassSymmetry::Kind::Revolution;
  s.lambda = lambda;
  s.flip = flip;
  return s;
}

/// Random targets: rotations per point, centres, visibilities in [0, 1]
/// (some zero), classes in [0, nc) with a few background points (−1).
LossTargets random_targets(int64_t nc, std::mt19937_64& rng) {
  LossTargets t;
  auto R = torch::empty({B, N, 3, 3}, torch::kDouble);
  for (int64_t b = 0; b < B; ++b)
    for (int64_t i = 0; i < N; ++i) R[b][i] = to_tensor(random_rotation(rng));
  t.rotations = R.to(torch::kFloat);
  t.centres = torch::rand({B, N, 3}) * 0.3;
  t.visibility = torch::rand({B, N});
  t.visibility.index_put_({0, torch::indexing::Slice(0, 5)}, 0.0);
  t.class_ids = torch::randint(0, nc, {B, N}, torch::kLong);
  if (nc > 1) t.class_ids.index_put_({1, torch::indexing::Slice(0, 3)}, -1);
  return t;
}

/// A prediction equal to the targets (large logits for the right class).
NetOutput perfect(const LossTargets& t, int64_t nc) {
  NetOutput o;
  o.centres = t.centres.clone();
  o.rotations = t.rotations.clone();
  o.visibility = t.visibility.clone();
  if (nc > 1)
    o.logits = torch::one_hot(t.class_ids.clamp_min(0), nc).to(torch::kFloat) * 60.0 - 30.0;
  return o;
}

NetOutput random_prediction(const LossTargets& t, int64_t nc, std::mt19937_64& rng) {
  NetOutput o = perfect(t, nc);
  LossTargets other = random_targets(nc, rng);
  o.centres = t.centres + torch::randn({B, N, 3}) * 0.01;
  o.rotations = other.rotations;
  o.visibility = torch::rand({B, N});
  if (nc > 1) o.logits = torch::randn({B, N, nc});
  return o;
}

/// Replaces each point's ground-truth rotation R by R·s(point) with s a
/// symmetry of its class.
LossTargets symmetric_targets(const LossTargets& t, const std::vector<ClassSymmetry>& classes,
                              std::mt19937_64& rng) {
  LossTargets u = t;
  u.rotations = t.rotations.clone();
  std::uniform_real_distribution<double> angle(-M_PI, M_PI);
  for (int64_t b = 0; b < B; ++b)
    for (int64_t i = 0; i < N; ++i) {
      const int64_t k = std::max<int64_t>(0, t.class_ids[b][i].item<int64_t>());
      const ClassSymmetry& c = classes[size_t(k)];
      Mat3 s;
      if (c.kind == ClassSymmetry::Kind::Finite) {
        s = c.G[std::uniform_int_distribution<size_t>(0, c.G.size() - 1)(rng)];
      } else {
        s = axis_angle(Vec3::UnitZ(), angle(rng));
        if (c.flip && (rng() & 1)) s = s * Mat3(Vec3(1, -1, -1).asDiagonal());
      }
      const Mat3 R = testing::to_mat3(t.rotations[b][i]);
      u.rotations[b][i] = to_tensor(R * s).to(torch::kFloat);
    }
  return u;
}

std::vector<std::vector<ClassSymmetry>> class_sets() {
  return {
      {finite({Mat3::Identity()}, Vec3(0.026, 0.034, 0.048))},        // bunny-like
      {finite(Symmetry::cyclic(2).group, Vec3(0.03, 0.02, 0.01))},    // brick
      {finite(Symmetry::dihedral(4).group, Vec3(0.02, 0.02, 0.04))},  // order 8
      {revolution(0.05, false)},                                      // pepper-like
      {revolution(0.04, true)},                                       // gear
      {finite(Symmetry::cyclic(3).group, Vec3(0.02, 0.03, 0.04)), revolution(0.03, true),
       finite({Mat3::Identity()}, Vec3(0.01, 0.02, 0.03))},  // 3 classes
  };
}

TEST(Loss, ZeroForAPerfectPrediction) {
  std::mt19937_64 rng(1);
  for (const auto& classes : class_sets())
    for (RotationNorm norm : {RotationNorm::L1, RotationNorm::Frobenius}) {
      const int64_t nc = int64_t(classes.size());
      const LossTargets t = random_targets(nc, rng);
      LossOptions o;
      o.rotation_norm = norm;
      // Perfect up to symmetry: the prediction is the symmetric ground truth.
      const NetOutput p = perfect(symmetric_targets(t, classes, rng), nc);
      const LossTerms L = compute_loss(p, t, classes, o);
      // Float32 rounding (L1), sqrt(eps) = 1e-6 per point (Frobenius), ×200.
      EXPECT_LT(L.rotation.item<double>(), 200 * 2e-6) << classes.size();
      EXPECT_NEAR(L.total.item<double>(), 0.0, 5e-4);
      EXPECT_NEAR(L.translation.item<double>(), 0.0, 1e-9);
      EXPECT_NEAR(L.visibility.item<double>(), 0.0, 1e-9);
      if (nc > 1) {
        EXPECT_NEAR(L.semantic.item<double>(), 0.0, 1e-6);
      }
    }
}

TEST(Loss, UnchangedWhenTheGroundTruthIsReplacedByASymmetricPose) {
  std::mt19937_64 rng(2);
  for (const auto& classes : class_sets())
    for (RotationNorm norm : {RotationNorm::L1, RotationNorm::Frobenius})
      for (int rep = 0; rep < 3; ++rep) {
        const int64_t nc = int64_t(classes.size());
        const LossTargets t = random_targets(nc, rng);
        const NetOutput p = random_prediction(t, nc, rng);
        LossOptions o;
        o.rotation_norm = norm;
        const double a = compute_loss(p, t, classes, o).rotation.item<double>();
        const double b =
            compute_loss(p, symmetric_targets(t, classes, rng), classes, o).rotation.item<double>();
        EXPECT_GT(a, 1.0);
        EXPECT_NEAR(a, b, 1e-4 * a) << "classes " << classes.size();
      }
}

TEST(Loss, FlipIsOnlyASymmetryWhenDeclared) {
  // The prediction is the ground truth turned by at most ~6 degrees, so the
  // unflipped loss is small and the flipped one (axis reversed) is large
  // whatever the random draws: the margins below do not depend on luck.
  // (A fully random prediction made |a - b| a difference of two equal-mean
  // sums, which fell under the margin on another CPU's random stream.)
  torch::manual_seed(3);
  std::mt19937_64 rng(3);
  const LossTargets t = random_targets(1, rng);
  NetOutput p = perfect(t, 1);
  std::uniform_real_distribution<double> small(-0.1, 0.1);
  for (int64_t b = 0; b < B; ++b)
    for (int64_t i = 0; i < N; ++i) {
      const Mat3 R = testing::to_mat3(t.rotations[b][i]);
      const Vec3 axis = Vec3(small(rng), small(rng), small(rng)).normalized();
      p.rotations[b][i] = to_tensor(R * axis_angle(axis, small(rng))).to(torch::kFloat);
    }
  p.visibility = torch::rand({B, N});
  LossTargets flipped = t;
  flipped.rotations = torch::matmul(t.rotations, torch::diag(torch::tensor({1.f, -1.f, -1.f})));
  const std::vector<ClassSymmetry> no_flip{revolution(0.05, false)};
  const std::vector<ClassSymmetry> with_flip{revolution(0.05, true)};
  const double a = compute_loss(p, t, no_flip).rotation.item<double>();
  const double b = compute_loss(p, flipped, no_flip).rotation.item<double>();
  EXPECT_GT(b, 5.0 * a) << "a reversed axis must cost much more than a small turn";
  const double a_flip = compute_loss(p, t, with_flip).rotation.item<double>();
  EXPECT_NEAR(a_flip, a, 1e-5 * a) << "near the truth the flip branch is not taken";
  EXPECT_NEAR(compute_loss(p, flipped, with_flip).rotation.item<double>(), a_flip, 1e-5 * a);
  // And a non-symmetry of a finite class changes the loss.
  const std::vector<ClassSymmetry> plain{finite({Mat3::Identity()}, Vec3(0.02, 0.03, 0.04))};
  EXPECT_GT(compute_loss(p, flipped, plain).rotation.item<double>(),
            5.0 * compute_loss(p, t, plain).rotation.item<double>());
}

TEST(Loss, TermsFollowTheDocumentedFormulas) {
  // One cloud, three points; only translation wrong on point 0, rotation on 1.
  LossTargets t;
  t.centres = torch::zeros({1, 3, 3});
  t.rotations = torch::eye(3).expand({1, 3, 3, 3}).clone();
  t.visibility = torch::tensor({{1.0f, 0.5f, 0.0f}});
  NetOutput p;
  p.centres = t.centres.clone();
  p.centres[0][0][0] = 0.01f;  // 1 cm on x
  p.centres[0][2][1] = 0.5f;   // invisible: must not count
  p.rotations = t.rotations.clone();
  p.rotations[0][1] = to_tensor(axis_angle(Vec3::UnitZ(), M_PI / 2)).to(torch::kFloat);
  p.visibility = torch::tensor({{0.8f, 0.5f, 0.1f}});
  const ClassSymmetry c = finite({Mat3::Identity()}, Vec3(0.1, 0.2, 0.3));
  const LossTerms L = compute_loss(p, t, {c});
  EXPECT_NEAR(L.translation.item<double>(), 200.0 * (1.0 * 0.01) / 1.5, 1e-5);
  // Rz(90°)·Λ − Λ, entry-wise L1: |−0.1| + |−0.2| + |0.1| ... = 0.1+0.2+0.1+0.2 = 0.6
  EXPECT_NEAR(L.rotation.item<double>(), 200.0 * 0.5 * 0.6 / 1.5, 1e-4);
  EXPECT_NEAR(L.visibility.item<double>(), 50.0 * (0.2 + 0.0 + 0.1) / 3.0, 1e-5);
  EXPECT_NEAR(
      L.total.item<double>(),
      L.translation.item<double>() + L.rotation.item<double>() + L.visibility.item<double>(), 1e-5);
  LossOptions frob;
  frob.rotation_norm = RotationNorm::Frobenius;
  EXPECT_NEAR(compute_loss(p, t, {c}, frob).rotation.item<double>(),
              200.0 * 0.5 * std::sqrt(0.01 + 0.04 + 0.01 + 0.04) / 1.5, 1e-3);  // float32
}

TEST(Loss, BackgroundPointsAndEmptyScenesAreHandled) {
  std::mt19937_64 rng(4);
  const std::vector<ClassSymmetry> classes{finite({Mat3::Identity()}, Vec3(0.02, 0.03, 0.04)),
                                           revolution(0.03, false)};
  LossTargets t = random_targets(2, rng);
  t.visibility.zero_();
  t.class_ids.fill_(-1);
  const NetOutput p = random_prediction(t, 2, rng);
  const LossTerms L = compute_loss(p, t, classes);
  EXPECT_TRUE(torch::isfinite(L.total).item<bool>());
  EXPECT_NEAR(L.translation.item<double>(), 0.0, 1e-12);
  EXPECT_NEAR(L.rotation.item<double>(), 0.0, 1e-12);
  EXPECT_NEAR(L.semantic.item<double>(), 0.0, 1e-12);
}

// Input-only points (weight 0, class −1: tiled training's margin) add
// nothing: whatever the network predicts for them, every term is the loss of
// the other points alone; with weights 1 the loss is the unweighted one.
// The visibility power γ: the pose terms weigh a point by v̂^γ — checked
// against the translation term computed by hand for γ = 0, 1, 2.
TEST(Loss, VisibilityPowerWeighsPointsByTheirLabelToThatPower) {
  std::mt19937_64 rng(21);
  const std::vector<ClassSymmetry> classes{finite({Mat3::Identity()}, Vec3(0.02, 0.03, 0.04))};
  LossTargets t = random_targets(1, rng);
  const NetOutput p = random_prediction(t, 1, rng);
  const torch::Tensor d = (p.centres - t.centres).abs().sum(-1).reshape({-1}).to(torch::kDouble);
  const torch::Tensor v = t.visibility.reshape({-1}).to(torch::kDouble);
  const torch::Tensor fg = (t.class_ids.defined() ? (t.class_ids.reshape({-1}) >= 0)
                                                  : (v > 0)).to(torch::kDouble);
  for (double g : {-1.0, -0.5, 0.0, 1.0, 2.0}) {
    LossOptions lo;
    lo.visibility_power = g;
    // Below 0 the label is floored (else the background's 0 gives inf × 0).
    const torch::Tensor w = (g < 0 ? v.clamp_min(kNegativePowerFloor) : v).pow(g) * fg;
    ASSERT_TRUE(torch::isfinite(w).all().item<bool>()) << g;
    const double want = (d * w).sum().item<double>() / w.sum().item<double>() * lo.translation_weight;
    EXPECT_NEAR(compute_loss(p, t, classes, lo).translation.item<double>(), want, 1e-4 * want) << g;
  }
  LossOptions bad;
  bad.visibility_power = -1.5;
  EXPECT_THROW(compute_loss(p, t, classes, bad), Error);
  bad.visibility_power = std::nan("");
  EXPECT_THROW(compute_loss(p, t, classes, bad), Error);
}

TEST(Loss, PointsOfWeightZeroAddNothing) {
  std::mt19937_64 rng(9);
  for (int64_t nc : {1, 2}) {
    const std::vector<ClassSymmetry> classes =
        nc == 1 ? std::vector<ClassSymmetry>{finite({Mat3::Identity()}, Vec3(0.02, 0.03, 0.04))}
                : std::vector<ClassSymmetry>{finite({Mat3::Identity()}, Vec3(0.02, 0.03, 0.04)),
                                             revolution(0.03, false)};
    LossTargets t = random_targets(nc, rng);
    const NetOutput p = random_prediction(t, nc, rng);
    LossOptions lo;
    lo.class_balance = 0;
    t.point_weights = torch::ones({B, N});
    const LossTerms ones = compute_loss(p, t, classes, lo);
    t.point_weights = torch::Tensor();
    const LossTerms none = compute_loss(p, t, classes, lo);
    EXPECT_NEAR(ones.total.item<double>(), none.total.item<double>(), 1e-5);

    // The last 20 points of each cloud become input only; the same loss as
    // the first 30 alone, whatever is predicted for the 20.
    const int64_t keep = 30;
    LossTargets w = t;
    w.class_ids = t.class_ids.clone();
    w.class_ids.index_put_({torch::indexing::Slice(), torch::indexing::Slice(keep, N)}, -1);
    w.point_weights = torch::ones({B, N});
    w.point_weights.index_put_({torch::indexing::Slice(), torch::indexing::Slice(keep, N)}, 0.0);
    auto head = [&](const torch::Tensor& x) { return x.narrow(1, 0, keep).contiguous(); };
    LossTargets cut;
    cut.centres = head(t.centres);
    cut.rotations = head(t.rotations);
    cut.visibility = head(t.visibility);
    cut.class_ids = head(t.class_ids);
    NetOutput pc;
    pc.centres = head(p.centres);
    pc.rotations = head(p.rotations);
    pc.visibility = head(p.visibility);
    if (nc > 1) pc.logits = head(p.logits);
    const LossTerms a = compute_loss(p, w, classes, lo), b = compute_loss(pc, cut, classes, lo);
    NetOutput q = p;
    q.visibility = p.visibility.clone();
    q.visibility.index_put_({torch::indexing::Slice(), torch::indexing::Slice(keep, N)}, 50.0);
    q.centres = p.centres.clone();
    q.centres.index_put_({torch::indexing::Slice(), torch::indexing::Slice(keep, N)}, 9.0);
    const LossTerms c = compute_loss(q, w, classes, lo);
    for (const auto& [x, y] : {std::pair{a.total, b.total}, std::pair{a.visibility, b.visibility},
                               std::pair{a.translation, b.translation},
                               std::pair{a.rotation, b.rotation}, std::pair{c.total, a.total}})
      EXPECT_NEAR(x.item<double>(), y.item<double>(), 1e-5 * (1 + std::abs(y.item<double>())));
    // Without the weights the margin's visibility counts (label vs 50).
    LossTargets unweighted = w;
    unweighted.point_weights = torch::Tensor();
    EXPECT_GT(compute_loss(q, unweighted, classes, lo).visibility.item<double>(),
              10 * a.visibility.item<double>());
    w.point_weights = torch::ones({B, N + 1});
    EXPECT_THROW(compute_loss(p, w, classes, lo), Error);
  }
}

/// n points of one scene, all visible: the first n0 of class 0, each 1 cm
/// off on x; the rest class 1, exact. Two classes (finite, revolution).
struct TwoClassCase {
  LossTargets t;
  NetOutput p;
  std::vector<ClassSymmetry> classes;
};
TwoClassCase two_classes_first_off(int64_t n, int64_t n0) {
  TwoClassCase c;
  c.t.centres = torch::zeros({1, n, 3});
  c.t.rotations = torch::eye(3).expand({1, n, 3, 3}).clone();
  c.t.visibility = torch::ones({1, n});
  c.t.class_ids = torch::ones({1, n}, torch::kLong);
  c.t.class_ids.index_put_({0, torch::indexing::Slice(0, n0)}, 0);
  c.p = perfect(c.t, 2);
  c.p.centres.index_put_({0, torch::indexing::Slice(0, n0), 0}, 0.01f);
  c.classes = {finite({Mat3::Identity()}, Vec3(0.02, 0.03, 0.04)), revolution(0.03, false)};
  return c;
}

TEST(Loss, ClassBalanceWeighsEachClassByItsShareOfThePoints) {
  // 10 points of class 0 (each 1 cm off on x), 90 of class 1 (exact): the
  // translation term is 200·Σ w·d / Σ w, and the balance multiplies the
  // points' weights by (mean count / own count)^α, renormalised to mean 1.
  const int64_t n = 100, n0 = 10;
  TwoClassCase tc = two_classes_first_off(n, n0);
  const LossTargets& t = tc.t;
  const NetOutput& p = tc.p;
  const std::vector<ClassSymmetry>& classes = tc.classes;
  auto translation = [&](double alpha, const LossTargets& tt) {
    LossOptions o;
    o.class_balance = alpha;
    return compute_loss(p, tt, classes, o).translation.item<double>();
  };
  EXPECT_NEAR(translation(0.0, t), 200.0 * n0 * 0.01 / n, 1e-5);  // the paper: 0.2
  // α = 1: multipliers 50/10 = 5 and 50/90; their mean over the points is 1.
  EXPECT_NEAR(translation(1.0, t), 200.0 * n0 * 5 * 0.01 / n, 1e-4);  // 1.0
  // α = 0.5: √5 and √(5/9), renormalised by 100 / (10√5 + 90√(5/9)): class 0 gets 2.5.
  EXPECT_NEAR(translation(0.5, t), 200.0 * n0 * 2.5 * 0.01 / n, 1e-4);  // 0.5
  // Background points count for no class; one class present: no change.
  LossTargets bg = t;
  bg.class_ids.index_put_({0, torch::indexing::Slice(n0, n)}, -1);
  bg.visibility.index_put_({0, torch::indexing::Slice(n0, n)}, 0.0);
  EXPECT_NEAR(translation(1.0, bg), translation(0.0, bg), 1e-6);
  EXPECT_NEAR(translation(0.0, bg), 200.0 * 0.01, 1e-4);
  // Balanced classes: unchanged.
  LossTargets even = t;
  even.class_ids.index_put_({0, torch::indexing::Slice(0, n / 2)}, 0);
  EXPECT_NEAR(translation(1.0, even), translation(0.0, even), 1e-6);
  LossOptions bad;
  bad.class_balance = 1.5;
  EXPECT_THROW(compute_loss(p, t, classes, bad), Error);
  bad.class_balance = std::nan("");
  EXPECT_THROW(compute_loss(p, t, classes, bad), Error);
}

TEST(Loss, SizeNormWeighsEachClasssPoseErrorsByItsThreshold) {
  // 50 points of class 0 (threshold 2 mm) each 1 cm off on x, 50 of class 1
  // (8 mm) exact. Geometric mean 4 mm: multipliers (4/2)^β and (4/8)^β,
  // scaled so that the weights keep their sum.
  const int64_t n = 100, n0 = 50;
  TwoClassCase tc = two_classes_first_off(n, n0);
  const LossTargets& t = tc.t;
  const NetOutput& p = tc.p;
  const std::vector<ClassSymmetry>& classes = tc.classes;
  auto loss = [&](double beta, std::vector<double> sizes, const NetOutput& pp) {
    LossOptions o;
    o.size_norm = beta;
    o.class_sizes = std::move(sizes);
    return compute_loss(pp, t, classes, o);
  };
  const double plain = 200.0 * n0 * 0.01 / n;  // 1.0
  EXPECT_NEAR(loss(0.0, {}, p).translation.item<double>(), plain, 1e-5);
  // β = 1: 2 and 0.5, mean 1.25 → class 0 weighs 2 / 1.25 = 1.6.
  EXPECT_NEAR(loss(1.0, {0.002, 0.008}, p).translation.item<double>(), plain * 1.6, 1e-4);
  // β = 0.5: √2 and √0.5, mean (√2 + √0.5) / 2 → class 0: 2√2 / (√2 + √0.5) = 4/3.
  EXPECT_NEAR(loss(0.5, {0.002, 0.008}, p).translation.item<double>(), plain * 4.0 / 3.0, 1e-4);
  // Equal sizes: no change; the visibility and semantic terms never change.
  EXPECT_NEAR(loss(1.0, {0.005, 0.005}, p).translation.item<double>(), plain, 1e-5);
  const LossTerms a = loss(0.0, {}, p), b = loss(1.0, {0.002, 0.008}, p);
  EXPECT_NEAR(a.visibility.item<double>(), b.visibility.item<double>(), 1e-7);
  EXPECT_NEAR(a.semantic.item<double>(), b.semantic.item<double>(), 1e-7);
  // The rotation term is weighted the same way: class 1's points tilted (its axis moves).
  NetOutput q = perfect(t, 2);
  const Mat3 Rz = Eigen::AngleAxisd(0.3, Vec3::UnitX()).toRotationMatrix();
  torch::Tensor r = torch::empty({3, 3});
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) r[i][j] = static_cast<float>(Rz(i, j));
  q.rotations.index_put_({0, torch::indexing::Slice(n0, n)}, r);
  const double rot0 = loss(0.0, {}, q).rotation.item<double>();
  ASSERT_GT(rot0, 0.0);
  EXPECT_NEAR(loss(1.0, {0.002, 0.008}, q).rotation.item<double>(), rot0 * 0.4, 1e-4 * rot0);
  // Bad: β out of range, sizes missing, of the wrong count or not positive.
  EXPECT_THROW(loss(1.5, {0.002, 0.008}, p), Error);
  EXPECT_THROW(loss(std::nan(""), {0.002, 0.008}, p), Error);
  EXPECT_THROW(loss(1.0, {}, p), Error);
  EXPECT_THROW(loss(1.0, {0.002}, p), Error);
  EXPECT_THROW(loss(1.0, {0.002, 0.0}, p), Error);
  EXPECT_THROW(loss(1.0, {0.002, std::nan("")}, p), Error);
}

TEST(Loss, BadArgumentsThrow) {
  std::mt19937_64 rng(5);
  const LossTargets t = random_targets(2, rng);
  const NetOutput p = random_prediction(t, 2, rng);
  const std::vector<ClassSymmetry> one{revolution(0.03, false)};
  EXPECT_THROW(compute_loss(p, t, one), Error);  // 1 symmetry for 2 classes
  LossTargets bad = t;
  bad.class_ids = t.class_ids.clone().fill_(2);
  EXPECT_THROW(compute_loss(p, bad, {one[0], one[0]}), Error);
  bad = t;
  bad.visibility = torch::rand({B, N + 1});
  EXPECT_THROW(compute_loss(p, bad, {one[0], one[0]}), Error);
}

TEST(Loss, ConfidenceLabelsMarkTheVotesBetterThanHalfTheMeanErrorOnBothCounts) {
  // Foreground points 0..5 (5 is background); mean centre error over the
  // foreground 0.02 → threshold max(0.005, 0.01) = 0.01; mean rotation
  // distance 0.1 → threshold 0.05.
  const torch::Tensor et = torch::tensor({0.001, 0.009, 0.011, 0.002, 0.077, 0.0});
  const torch::Tensor er = torch::tensor({0.01, 0.04, 0.01, 0.3, 0.14, 0.0});
  const torch::Tensor fg = torch::tensor({1, 1, 1, 1, 1, 0}).to(torch::kBool);
  const torch::Tensor y = confidence_targets(et, er, fg);
  const std::vector<float> want{1, 1, 0, 0, 0, 0};
  for (int i = 0; i < 6; ++i) EXPECT_EQ(y[i].item<float>(), want[size_t(i)]) << i;
  // The floors: errors all tiny → every foreground point is good.
  const torch::Tensor y2 = confidence_targets(et * 0.01, er * 0.01, fg);
  EXPECT_EQ(y2.sum().item<float>(), 5.f);
  // No foreground: no positive, no NaN.
  EXPECT_EQ(confidence_targets(et, er, torch::zeros({6}, torch::kBool)).sum().item<float>(), 0.f);
  EXPECT_THROW(confidence_targets(et, er.narrow(0, 0, 3), fg), Error);
}

TEST(Loss, ConfidenceTermIsTheCrossEntropyOfTheLabelsOverVisiblePoints) {
  torch::manual_seed(8);
  std::mt19937_64 rng(8);
  const std::vector<ClassSymmetry> classes{finite({Mat3::Identity()}, Vec3(0.02, 0.03, 0.04))};
  const LossTargets t = random_targets(1, rng);
  NetOutput p = random_prediction(t, 1, rng);
  // Every other point votes exactly (so some votes are good whatever the
  // random draw); the others have random rotations.
  p.rotations = p.rotations.clone();
  p.centres = p.centres.clone();
  for (int64_t i = 0; i < N; i += 2) {
    p.rotations.select(1, i).copy_(t.rotations.select(1, i));
    p.centres.select(1, i).copy_(t.centres.select(1, i));
  }
  // Without a confidence head there is no such term.
  EXPECT_FALSE(compute_loss(p, t, classes).confidence.defined());
  // Logits that agree with the labels score lower than ones that contradict them.
  const torch::Tensor tdist = (p.centres - t.centres).abs().sum(-1).reshape({B * N});
  const torch::Tensor rdist = rotation_distance(p.rotations.reshape({B * N, 3, 3}),
                                                t.rotations.reshape({B * N, 3, 3}), classes[0]);
  // Labels per sample (the loss is per sample, as the trainer calls it).
  LossTargets t0 = t;
  auto first = [](const torch::Tensor& x) { return x.narrow(0, 0, 1); };
  t0.centres = first(t.centres);
  t0.rotations = first(t.rotations);
  t0.visibility = first(t.visibility);
  t0.class_ids = first(t.class_ids);
  NetOutput p0 = p.sample(0);
  const torch::Tensor fg = t0.visibility.reshape({N}) > 0;
  const torch::Tensor y = confidence_targets(tdist.narrow(0, 0, N), rdist.narrow(0, 0, N), fg);
  ASSERT_GT(y.sum().item<float>(), 0.f);
  ASSERT_LT(y.sum().item<float>(), fg.sum().item<float>());
  LossOptions o;
  o.confidence_weight = 2.0;
  p0.confidence = ((y * 2 - 1) * 8).reshape({1, N});  // agrees
  const double agree = compute_loss(p0, t0, classes, o).confidence.item<double>();
  p0.confidence = -p0.confidence;  // contradicts
  const LossTerms L = compute_loss(p0, t0, classes, o);
  const double contra = L.confidence.item<double>();
  EXPECT_LT(agree, 2.0 * 0.001);
  EXPECT_NEAR(contra, 2.0 * 8.0, 0.01);  // BCE of a wrong logit of 8 ≈ 8
  // It is part of the total.
  EXPECT_NEAR(L.total.item<double>(),
              (L.translation + L.rotation + L.visibility + L.confidence).item<double>(), 1e-4);
}

TEST(Loss, GradientsReachEveryParameterOfEveryHead) {
  for (int64_t nc : {1, 2, 3}) {
    torch::manual_seed(30 + nc);
    // nc = 3: two classes and a confidence head.
    const int64_t ncls = std::min<int64_t>(nc, 2);
    NetConfig cfg = testing::tiny_config(ncls);
    if (nc == 3) cfg.confidence_head = {8};
    PPRNet net(cfg);
    net->train();
    std::mt19937_64 rng(6);
    LossTargets t = random_targets(ncls, rng);
    // The tiny network runs on 64 points: pad the targets to N = 64.
    const int64_t n = 64;
    auto pad = [&](const torch::Tensor& x) {
      std::vector<int64_t> reps(size_t(x.dim()), 1);
      reps[1] = 2;
      return x.repeat(reps).narrow(1, 0, n).contiguous();
    };
    t.centres = pad(t.centres);
    t.rotations = pad(t.rotations);
    t.visibility = pad(t.visibility);
    t.class_ids = pad(t.class_ids);
    std::vector<ClassSymmetry> classes{finite(Symmetry::cyclic(2).group, Vec3(0.02, 0.03, 0.04))};
    if (ncls == 2) classes.push_back(revolution(0.03, true));
    const NetOutput o = net->forward(torch::rand({B, n, 3}) * 0.2);
    const LossTerms L = compute_loss(o, t, classes);
    EXPECT_EQ(L.confidence.defined(), nc == 3);
    L.total.backward();
    int checked = 0;
    for (const auto& p : net->named_parameters()) {
      ASSERT_TRUE(p.value().grad().defined()) << p.key();
      EXPECT_GT(p.value().grad().abs().sum().item<double>(), 0.0) << p.key();
      ++checked;
    }
    EXPECT_EQ(checked, int(net->parameters().size()));
    // The semantic head learns only from the semantic term (its logits are
    // detached before the other heads).
    if (nc == 2) {
      net->zero_grad();
      const NetOutput o2 = net->forward(torch::rand({B, n, 3}) * 0.2);
      compute_loss(o2, t, classes).translation.backward();
      for (const auto& p : net->named_parameters())
        if (p.key().rfind("semantic_head", 0) == 0) {
          EXPECT_TRUE(!p.value().grad().defined() ||
                      p.value().grad().abs().sum().item<double>() == 0.0)
              << p.key();
        }
    }
    // The pose heads learn nothing from the confidence term (their outputs
    // enter the confidence head detached); the backbone does.
    if (nc == 3) {
      net->zero_grad();
      const NetOutput o3 = net->forward(torch::rand({B, n, 3}) * 0.2);
      compute_loss(o3, t, classes).confidence.backward();
      for (const auto& p : net->named_parameters()) {
        const bool head = p.key().rfind("translation_head", 0) == 0 ||
                          p.key().rfind("rotation_head", 0) == 0 ||
                          p.key().rfind("visibility_head", 0) == 0;
        const double g = p.value().grad().defined() ? p.value().grad().abs().sum().item<double>() : 0;
        if (head) {
          EXPECT_EQ(g, 0.0) << p.key();
        }
        if (p.key().rfind("confidence_head", 0) == 0 || p.key().rfind("fp0", 0) == 0) {
          EXPECT_GT(g, 0.0) << p.key();
        }
      }
    }
  }
}

TEST(ClassSymmetry, FromPoseUtils) {
  PoseUtils a;
  a.type = PoseUtils::Type::Affine;
  a.Lambda = Vec3(0.0263663, 0.0338224, 0.0484393).asDiagonal();
  a.G = Symmetry::cyclic(2).group;
  const ClassSymmetry s = ClassSymmetry::from_pose_utils(a);
  EXPECT_EQ(s.kind, ClassSymmetry::Kind::Finite);
  EXPECT_EQ(s.G.size(), 2u);
  EXPECT_DOUBLE_EQ(s.Lambda(2, 2), 0.0484393);
  PoseUtils r;
  r.type = PoseUtils::Type::Revolution;
  r.lambda = 0.04;
  r.rotoreflection = true;
  const ClassSymmetry v = ClassSymmetry::from_pose_utils(r);
  EXPECT_EQ(v.kind, ClassSymmetry::Kind::Revolution);
  EXPECT_TRUE(v.flip);
  EXPECT_DOUBLE_EQ(v.lambda, 0.04);
  a.G = {Mat3(Vec3(1, 1, -1).asDiagonal())};  // a reflection
  EXPECT_THROW(ClassSymmetry::from_pose_utils(a), Error);
  r.lambda = 0;
  EXPECT_THROW(ClassSymmetry::from_pose_utils(r), Error);
}

}  // namespace
}  // namespace pprnet::model
