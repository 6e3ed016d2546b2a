// Euler convention: round trips over many random rotations, gimbal lock,
// the torch version against the Eigen one, and its gradient. The other
// rotation outputs (6D, quaternion): proper rotations, identity at zero,
// recovery of a known rotation, gradients.
#include "model_test_util.h"
#include "pprnet/core/error.h"
#include "pprnet/model/euler.h"
#include "pprnet/model/pprnet_net.h"

#include <gtest/gtest.h>

#include <cmath>

namespace pprnet::model {
namespace {

using testing::random_rotation;

Mat3 Rx(double a) { return axis_angle(Vec3::UnitX(), a); }
Mat3 Ry(double a) { return axis_angle(Vec3::UnitY(), a); }
Mat3 Rz(double a) { return axis_angle(Vec3::UnitZ(), a); }

TEST(Euler, MatchesTheDocumentedProductOfElementaryRotations) {
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(-M_PI, M_PI);
  for (int i = 0; i < 200; ++i) {
    const Vec3 a(u(rng), u(rng), u(rng));
    const Mat3 expected = Rz(a.z()) * Ry(a.y()) * Rx(a.x());
    EXPECT_LT((euler_to_matrix(a) - expected).cwiseAbs().maxCoeff(), 1e-12) << a.transpose();
  }
}

TEST(Euler, RoundTripOverRandomRotations) {
  std::mt19937_64 rng(7);
  double worst = 0;
  for (int i = 0; i < 5000; ++i) {
    const Mat3 R = random_rotation(rng);
    const Vec3 a = matrix_to_euler(R);
    EXPECT_GE(a.y(), -M_PI / 2 - 1e-12);
    EXPECT_LE(a.y(), M_PI / 2 + 1e-12);
    worst = std::max(worst, (euler_to_matrix(a) - R).cwiseAbs().maxCoeff());
  }
  EXPECT_LT(worst, 1e-12) << "worst entry error " << worst;
}

TEST(Euler, CanonicalAnglesRoundTrip) {
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> u(-M_PI + 1e-6, M_PI - 1e-6);
  std::uniform_real_distribution<double> ub(-M_PI / 2 + 1e-3, M_PI / 2 - 1e-3);
  for (int i = 0; i < 2000; ++i) {
    const Vec3 a(u(rng), ub(rng), u(rng));
    const Vec3 b = matrix_to_euler(euler_to_matrix(a));
    EXPECT_LT((a - b).cwiseAbs().maxCoeff(), 1e-9) << a.transpose() << " vs " << b.transpose();
  }
}

TEST(Euler, RoundTripNearGimbalLock) {
  std::mt19937_64 rng(13);
  std::uniform_real_distribution<double> u(-M_PI, M_PI);
  const double deltas[] = {0, 1e-3, -1e-3, 1e-6, -1e-6, 1e-8, -1e-8, 1e-10, -1e-10, 1e-13, -1e-13};
  double worst = 0;
  for (double sign : {1.0, -1.0})
    for (double d : deltas)
      for (int i = 0; i < 200; ++i) {
        const Vec3 a(u(rng), sign * M_PI / 2 + d, u(rng));
        const Mat3 R = euler_to_matrix(a);
        const Vec3 b = matrix_to_euler(R);
        ASSERT_TRUE(b.allFinite());
        worst = std::max(worst, (euler_to_matrix(b) - R).cwiseAbs().maxCoeff());
      }
  EXPECT_LT(worst, 1e-9) << "worst entry error near gimbal lock " << worst;
  // Exactly at the lock the canonical answer has alpha = 0.
  const Vec3 b = matrix_to_euler(euler_to_matrix(Vec3(0.3, M_PI / 2, -0.2)));
  EXPECT_NEAR(b.x(), 0.0, 1e-12);
}

TEST(Euler, TorchVersionMatchesEigenAndIsARotation) {
  torch::manual_seed(5);
  const auto angles = (torch::rand({64, 3}, torch::kDouble) * 2 - 1) * M_PI;
  const auto R = euler_to_matrix(angles);
  ASSERT_EQ(R.sizes(), (std::vector<int64_t>{64, 3, 3}));
  for (int64_t i = 0; i < 64; ++i) {
    const Vec3 a(angles[i][0].item<double>(), angles[i][1].item<double>(),
                 angles[i][2].item<double>());
    const Mat3 Rt = testing::to_mat3(R[i]);
    EXPECT_LT((Rt - pprnet::model::euler_to_matrix(a)).cwiseAbs().maxCoeff(), 1e-12);
    EXPECT_TRUE(is_rotation(Rt, 1e-10));
  }
  // Leading dimensions are kept.
  EXPECT_EQ(euler_to_matrix(torch::zeros({2, 5, 3})).sizes(), (std::vector<int64_t>{2, 5, 3, 3}));
}

TEST(Euler, TorchGradientMatchesFiniteDifferences) {
  torch::manual_seed(9);
  auto angles = torch::rand({8, 3}, torch::kDouble).requires_grad_(true);
  const auto W = torch::rand({8, 3, 3}, torch::kDouble);
  auto f = [&](const torch::Tensor& a) { return (euler_to_matrix(a) * W).sum(); };
  f(angles).backward();
  const auto g = angles.grad().clone();
  const double h = 1e-6;
  for (int64_t i = 0; i < 8; ++i)
    for (int64_t k = 0; k < 3; ++k) {
      auto p = angles.detach().clone(), m = angles.detach().clone();
      p[i][k] += h;
      m[i][k] -= h;
      const double fd = (f(p).item<double>() - f(m).item<double>()) / (2 * h);
      EXPECT_NEAR(g[i][k].item<double>(), fd, 1e-6);
    }
}

// ---- the 6D and quaternion outputs (NetConfig::rotation_output) ----

TEST(RotationOutput, EveryOutputGivesProperRotationsAndZeroIsTheIdentity) {
  torch::manual_seed(11);
  for (const std::string kind : {"euler", "6d", "quat"}) {
    const int64_t k = kind == "euler" ? 3 : kind == "6d" ? 6 : 4;
    const auto p = torch::randn({200, k}, torch::kDouble) * 2;
    const auto R = rotation_from_params(p, kind);
    ASSERT_EQ(R.sizes(), (std::vector<int64_t>{200, 3, 3})) << kind;
    for (int64_t i = 0; i < 200; ++i)
      EXPECT_TRUE(is_rotation(testing::to_mat3(R[i]), 1e-10)) << kind << " sample " << i;
    const auto I = rotation_from_params(torch::zeros({2, 4, k}, torch::kDouble), kind);
    EXPECT_EQ(I.sizes(), (std::vector<int64_t>{2, 4, 3, 3})) << kind;
    EXPECT_TRUE(torch::allclose(I, torch::eye(3, torch::kDouble).expand({2, 4, 3, 3}))) << kind;
  }
}

TEST(RotationOutput, SixDRecoversARotationFromItsFirstTwoColumnsAtAnyScale) {
  std::mt19937_64 rng(13);
  for (int i = 0; i < 100; ++i) {
    const Mat3 R = testing::random_rotation(rng);
    const double s1 = 0.2 + i * 0.05, s2 = 3.0 - i * 0.02;
    // A non-orthogonal second vector: its part along the first is removed.
    const Vec3 a = s1 * R.col(0), b = s2 * R.col(1) + 0.7 * R.col(0);
    auto p = torch::empty({6}, torch::kDouble);
    for (int j = 0; j < 3; ++j) {
      p[j] = a(j) - (j == 0 ? 1.0 : 0.0);  // the map adds e_x and e_y
      p[3 + j] = b(j) - (j == 1 ? 1.0 : 0.0);
    }
    const Mat3 got = testing::to_mat3(sixd_to_matrix(p));
    EXPECT_LT((got - R).cwiseAbs().maxCoeff(), 1e-12) << i;
  }
}

TEST(RotationOutput, QuaternionMatchesEigenUpToSignAndScale) {
  std::mt19937_64 rng(17);
  std::normal_distribution<double> n(0, 1);
  for (int i = 0; i < 100; ++i) {
    const Quat q(n(rng), n(rng), n(rng), n(rng));
    const double scale = (i % 2 ? -1.0 : 1.0) * (0.5 + 0.03 * i);  // q and −q: one rotation
    auto p = torch::empty({4}, torch::kDouble);
    p[0] = scale * q.w() - 1.0;  // the map adds (1, 0, 0, 0)
    p[1] = scale * q.x();
    p[2] = scale * q.y();
    p[3] = scale * q.z();
    const Mat3 want = q.normalized().toRotationMatrix();
    EXPECT_LT((testing::to_mat3(quaternion_to_matrix(p)) - want).cwiseAbs().maxCoeff(), 1e-12);
  }
}

TEST(RotationOutput, GradientsMatchFiniteDifferences) {
  torch::manual_seed(19);
  for (const std::string kind : {"6d", "quat"}) {
    const int64_t k = kind == "6d" ? 6 : 4;
    auto p = (torch::rand({6, k}, torch::kDouble) - 0.5).requires_grad_(true);
    const auto W = torch::rand({6, 3, 3}, torch::kDouble);
    auto f = [&](const torch::Tensor& x) { return (rotation_from_params(x, kind) * W).sum(); };
    f(p).backward();
    const auto g = p.grad().clone();
    const double h = 1e-6;
    for (int64_t i = 0; i < 6; ++i)
      for (int64_t j = 0; j < k; ++j) {
        auto a = p.detach().clone(), b = p.detach().clone();
        a[i][j] += h;
        b[i][j] -= h;
        const double fd = (f(a).item<double>() - f(b).item<double>()) / (2 * h);
        EXPECT_NEAR(g[i][j].item<double>(), fd, 1e-6) << kind;
      }
  }
}

TEST(RotationOutput, WrongWidthsAndUnknownKindsAreRefusedByName) {
  EXPECT_THROW(sixd_to_matrix(torch::zeros({2, 5})), Error);
  EXPECT_THROW(quaternion_to_matrix(torch::zeros({2, 3})), Error);
  try {
    rotation_from_params(torch::zeros({2, 6}), "rodrigues");
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("rodrigues"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace pprnet::model
