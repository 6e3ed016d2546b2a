// Every op on every available device against pprnet::ops::reference (plain
// torch), on random inputs of several sizes and the edge cases; plus property
// checks that do not depend on the reference where rounding near a boundary
// or a tie could legitimately make the two differ.
#include <gtest/gtest.h>

#include <ATen/Parallel.h>
#include <ATen/core/dispatch/Dispatcher.h>

#include <cmath>
#include <limits>
#include <cstdlib>
#include <thread>

#include "ops/ops_test_util.h"
#include "pprnet/ops/ops.h"

namespace pprnet::ops::test {
namespace {

class OpsForward : public testing::TestWithParam<torch::Device> {
 protected:
  void SetUp() override { torch::manual_seed(1234); }
  torch::Device dev() const { return GetParam(); }
};

// Worst absolute difference, printed on failure.
double max_abs_diff(const torch::Tensor& a, const torch::Tensor& b) {
  if (a.numel() == 0) return 0;
  return (a.to(torch::kCPU, torch::kDouble) - b.to(torch::kCPU, torch::kDouble))
      .abs()
      .max()
      .item<double>();
}

void expect_same_indices(const torch::Tensor& got, const torch::Tensor& want,
                         const std::string& what) {
  ASSERT_EQ(got.sizes(), want.sizes()) << what;
  ASSERT_EQ(got.scalar_type(), torch::kLong) << what;
  const torch::Tensor g = got.cpu(), w = want.cpu();
  const int64_t mismatches = g.ne(w).sum().item<int64_t>();
  EXPECT_EQ(mismatches, 0) << what << ": " << mismatches << " of " << g.numel()
                           << " indices differ, worst |diff| " << max_abs_diff(g, w);
}

// ---------------------------------------------------------------------------
// furthest_point_sample
// ---------------------------------------------------------------------------

// Checks the FPS definition directly (double arithmetic): every pick after
// the first is a farthest point from the ones already picked, up to `tol`.
void expect_valid_fps(const torch::Tensor& xyz_in, const torch::Tensor& idx_in, double tol) {
  const torch::Tensor xyz = xyz_in.cpu().to(torch::kDouble);
  const torch::Tensor idx = idx_in.cpu();
  const int64_t B = xyz.size(0), N = xyz.size(1), S = idx.size(1);
  double worst = 0;
  auto pall = xyz.accessor<double, 3>();
  auto iall = idx.accessor<int64_t, 2>();
  for (int64_t b = 0; b < B; ++b) {
    auto p = pall[b];
    auto ix = iall[b];
    ASSERT_EQ(ix[0], 0);
    std::vector<double> mind(N, std::numeric_limits<double>::infinity());
    int64_t last = 0;
    for (int64_t s = 1; s < S; ++s) {
      double best = -1;
      for (int64_t i = 0; i < N; ++i) {
        const double dx = p[i][0] - p[last][0], dy = p[i][1] - p[last][1],
                     dz = p[i][2] - p[last][2];
        mind[i] = std::min(mind[i], dx * dx + dy * dy + dz * dz);
        best = std::max(best, mind[i]);
      }
      const int64_t pick = ix[s];
      ASSERT_GE(pick, 0);
      ASSERT_LT(pick, N);
      worst = std::max(worst, best - mind[pick]);
      last = pick;
    }
  }
  EXPECT_LE(worst, tol) << "an FPS pick is not a farthest point: short by " << worst;
}

TEST_P(OpsForward, FurthestPointSampleMatchesReferenceInDouble) {
  struct Case {
    int64_t B, N, npoint;
  };
  for (const Case c :
       {Case{1, 1, 1}, Case{1, 10, 10}, Case{3, 200, 50}, Case{2, 3000, 300}, Case{1, 700, 700}}) {
    const torch::Tensor xyz = uniform_cloud(c.B, c.N, torch::kDouble).to(dev());
    const torch::Tensor got = furthest_point_sample(xyz, c.npoint);
    const torch::Tensor want = reference::furthest_point_sample(xyz, c.npoint);
    expect_same_indices(got, want,
                        "fps B=" + std::to_string(c.B) + " N=" + std::to_string(c.N) +
                            " npoint=" + std::to_string(c.npoint));
    if (c.npoint == c.N) {  // a permutation
      EXPECT_EQ(std::get<0>(at::_unique(got.cpu())).numel(), c.N);
    }
  }
}

TEST_P(OpsForward, FurthestPointSamplePicksFarthestPointsInFloat) {
  const torch::Tensor xyz = surface_cloud(2, 4000, torch::kFloat).to(dev());
  const torch::Tensor idx = furthest_point_sample(xyz, 256);
  ASSERT_EQ(idx.sizes(), (std::vector<int64_t>{2, 256}));
  expect_valid_fps(xyz, idx, 1e-6);
  // Non-contiguous input gives the same result.
  expect_same_indices(furthest_point_sample(non_contiguous(xyz), 256), idx, "non-contiguous");
}

// The CPU kernel skips blocks of spatially sorted points that cannot change
// and breaks ties to the lowest index across blocks: on integer grids (every
// distance exact, ties at every step), duplicated points, a surface of many
// blocks, it must pick what the plain scan of the reference picks, in float
// and double.
TEST_P(OpsForward, FurthestPointSampleMatchesReferenceOnTiesAndManyBlocks) {
  for (torch::ScalarType t : {torch::kFloat, torch::kDouble}) {
    const std::string type = t == torch::kFloat ? "float" : "double";
    // 12 x 12 x 12 integer grid, shuffled, every point twice.
    torch::Tensor g = torch::stack(torch::meshgrid({torch::arange(12), torch::arange(12),
                                                    torch::arange(12)}),
                                   -1)
                          .reshape({1, -1, 3})
                          .to(t);
    g = g.index_select(1, torch::randperm(g.size(1)));
    const torch::Tensor grid = torch::cat({g, g.flip(1)}, 1).contiguous().to(dev());
    expect_same_indices(furthest_point_sample(grid, 1500),
                        reference::furthest_point_sample(grid, 1500), "fps grid " + type);
    const torch::Tensor surface = surface_cloud(2, 6000, t).to(dev());
    expect_same_indices(furthest_point_sample(surface, 1200),
                        reference::furthest_point_sample(surface, 1200), "fps surface " + type);
    // NaN coordinates (the predictor rejects them before the network; the
    // op's picks are then unspecified): valid indices, no crash.
    torch::Tensor with_nan = surface_cloud(1, 3000, t);
    with_nan[0][17][1] = std::numeric_limits<double>::quiet_NaN();
    const torch::Tensor picks = furthest_point_sample(with_nan.to(dev()), 300).cpu();
    EXPECT_TRUE((picks.ge(0) & picks.lt(3000)).all().item<bool>()) << type;
  }
}

TEST_P(OpsForward, FurthestPointSampleEmpty) {
  const torch::Tensor xyz = uniform_cloud(2, 5, torch::kFloat).to(dev());
  EXPECT_EQ(furthest_point_sample(xyz, 0).sizes(), (std::vector<int64_t>{2, 0}));
  const torch::Tensor none = torch::zeros({0, 5, 3}).to(dev());
  EXPECT_EQ(furthest_point_sample(none, 3).sizes(), (std::vector<int64_t>{0, 3}));
}

// ---------------------------------------------------------------------------
// ball_query
// ---------------------------------------------------------------------------

TEST_P(OpsForward, BallQueryMatchesReferenceOnExactInputs) {
  struct Case {
    int64_t B, N, M, nsample;
    double r2_numerator;  // radius^2 = (k + 0.5) / 256: never equal to a d^2
  };
  for (const auto dtype : {torch::kFloat, torch::kDouble}) {
    for (const Case c :
         {Case{2, 50, 20, 8, 10}, Case{2, 2000, 300, 32, 6}, Case{1, 2000, 64, 16, 1},
          Case{3, 10, 7, 32, 40}, Case{1, 2000, 100, 32, 200}}) {
      const torch::Tensor xyz = dyadic_cloud(c.B, c.N, dtype).to(dev());
      // Centres: some cloud points, some anywhere (incl. outside the cloud).
      const torch::Tensor new_xyz =
          torch::cat({xyz.slice(1, 0, c.M / 2),
                      dyadic_cloud(c.B, c.M - c.M / 2, dtype).to(dev()) * 1.5 - 0.25},
                     1);
      const double radius = std::sqrt((c.r2_numerator + 0.5) / 256.0);
      const std::string what = std::string(dtype == torch::kFloat ? "float" : "double") +
                               " B=" + std::to_string(c.B) + " N=" + std::to_string(c.N) +
                               " M=" + std::to_string(c.M) + " r=" + std::to_string(radius);
      const torch::Tensor got = ball_query(new_xyz, xyz, radius, c.nsample);
      expect_same_indices(got, reference::ball_query(new_xyz, xyz, radius, c.nsample), what);
      expect_same_indices(
          ball_query(non_contiguous(new_xyz), non_contiguous(xyz), radius, c.nsample), got,
          what + " non-contiguous");
    }
  }
}

// Checks the ball_query definition directly on continuous data: the distinct
// prefix is increasing, each hit is inside the ball, and no point inside the
// ball with a smaller index than the last hit was skipped (`tol` relative on
// r^2 for points on the boundary).
void expect_valid_ball_query(const torch::Tensor& new_xyz_in, const torch::Tensor& xyz_in,
                             double radius, const torch::Tensor& idx_in, double tol) {
  const torch::Tensor q = new_xyz_in.cpu().to(torch::kDouble);
  const torch::Tensor p = xyz_in.cpu().to(torch::kDouble);
  const torch::Tensor idx = idx_in.cpu();
  const int64_t B = p.size(0), N = p.size(1), M = q.size(1), K = idx.size(2);
  const double r2 = radius * radius;
  int64_t bad = 0;
  auto pall = p.accessor<double, 3>();
  auto qall = q.accessor<double, 3>();
  auto iall = idx.accessor<int64_t, 3>();
  for (int64_t b = 0; b < B; ++b) {
    auto pa = pall[b];
    auto qa = qall[b];
    auto ia = iall[b];
    for (int64_t m = 0; m < M; ++m) {
      auto d2 = [&](int64_t j) {
        double s = 0;
        for (int d = 0; d < 3; ++d) s += (qa[m][d] - pa[j][d]) * (qa[m][d] - pa[j][d]);
        return s;
      };
      int64_t cnt = 1;
      while (cnt < K && ia[m][cnt] > ia[m][cnt - 1]) ++cnt;
      for (int64_t k = cnt; k < K; ++k) bad += ia[m][k] != ia[m][0];
      const bool none = d2(ia[m][0]) >= r2 * (1 + tol);
      if (none) {  // then nothing may be inside, and all slots are 0
        for (int64_t j = 0; j < N; ++j) bad += d2(j) < r2 * (1 - tol);
        bad += ia[m][0] != 0;
        continue;
      }
      for (int64_t k = 0; k < cnt; ++k) bad += d2(ia[m][k]) >= r2 * (1 + tol);
      const int64_t limit = cnt == K ? ia[m][K - 1] : N;
      int64_t k = 0;
      for (int64_t j = 0; j < limit; ++j) {
        if (k < cnt && ia[m][k] == j) {
          ++k;
        } else {
          bad += d2(j) < r2 * (1 - tol);
        }
      }
    }
  }
  EXPECT_EQ(bad, 0) << "ball_query: " << bad << " violations of the definition";
}

TEST_P(OpsForward, BallQueryOnSurfaceSatisfiesDefinition) {
  for (const auto dtype : {torch::kFloat, torch::kDouble}) {
    const torch::Tensor xyz = surface_cloud(2, 4096, dtype).to(dev());
    const torch::Tensor centres =
        xyz.index_select(1, torch::randperm(4096).slice(0, 0, 200).to(dev()));
    for (const double radius : {0.01, 0.03, 0.1}) {
      const torch::Tensor idx = ball_query(centres, xyz, radius, 32);
      ASSERT_EQ(idx.sizes(), (std::vector<int64_t>{2, 200, 32}));
      expect_valid_ball_query(centres, xyz, radius, idx, 1e-5);
    }
    // Shuffled point order (not scan order) too.
    const torch::Tensor shuffled = xyz.index_select(1, torch::randperm(4096).to(dev()));
    expect_valid_ball_query(centres, shuffled, 0.05, ball_query(centres, shuffled, 0.05, 32), 1e-5);
  }
}

TEST_P(OpsForward, BallQueryEdgeCases) {
  const torch::Tensor xyz = uniform_cloud(2, 600, torch::kFloat).to(dev());
  // No point in the ball: all slots 0.
  const torch::Tensor far = torch::full({2, 40, 3}, 10.0).to(dev());
  EXPECT_EQ(ball_query(far, xyz, 0.1, 8).abs().sum().item<int64_t>(), 0);
  // Fewer points in the ball than nsample: the rest repeat the first hit.
  const torch::Tensor one = xyz.slice(1, 5, 6);  // a cloud point is its own neighbour
  const torch::Tensor idx = ball_query(one, xyz, 1e-4, 4).cpu();
  EXPECT_EQ(idx[0][0][0].item<int64_t>(), 5);
  EXPECT_TRUE(idx[0][0].eq(5).all().item<bool>()) << idx[0][0];
  // Empty shapes.
  EXPECT_EQ(ball_query(xyz.slice(1, 0, 0), xyz, 0.1, 8).sizes(), (std::vector<int64_t>{2, 0, 8}));
  const torch::Tensor zeros = ball_query(one, xyz.slice(1, 0, 0), 0.1, 3);
  EXPECT_EQ(zeros.sizes(), (std::vector<int64_t>{2, 1, 3}));
  EXPECT_EQ(zeros.abs().sum().item<int64_t>(), 0);
}

// ---------------------------------------------------------------------------
// group_points / gather_points
// ---------------------------------------------------------------------------

TEST_P(OpsForward, GroupAndGatherMatchReference) {
  for (const auto dtype : {torch::kFloat, torch::kDouble}) {
    for (const auto& [B, C, N, M, K] : std::vector<std::array<int64_t, 5>>{
             {1, 3, 100, 20, 8}, {2, 37, 1000, 100, 32}, {3, 1, 5, 2, 1}, {2, 4, 7, 0, 3}}) {
      const torch::Tensor f = torch::randn({B, C, N}, torch::TensorOptions().dtype(dtype));
      const torch::Tensor fd = f.to(dev());
      const torch::Tensor idx = torch::randint(0, N, {B, M, K}, torch::kLong).to(dev());
      const torch::Tensor g = group_points(fd, idx);
      ASSERT_EQ(g.sizes(), (std::vector<int64_t>{B, C, M, K}));
      EXPECT_EQ(max_abs_diff(g, reference::group_points(fd, idx)), 0.0);
      // Non-contiguous features ([B, N, C] storage).
      const torch::Tensor fnc = f.transpose(1, 2).contiguous().transpose(1, 2).to(dev());
      EXPECT_EQ(max_abs_diff(group_points(fnc, idx), g), 0.0);

      const torch::Tensor idx2 = torch::randint(0, N, {B, M}, torch::kLong).to(dev());
      const torch::Tensor h = gather_points(fd, idx2);
      ASSERT_EQ(h.sizes(), (std::vector<int64_t>{B, C, M}));
      EXPECT_EQ(max_abs_diff(h, reference::gather_points(fd, idx2)), 0.0);
      EXPECT_EQ(max_abs_diff(gather_points(fnc, idx2.t().contiguous().t()), h), 0.0);
    }
  }
}

// ---------------------------------------------------------------------------
// three_nn / three_interpolate
// ---------------------------------------------------------------------------

// The custom result agrees with the reference up to ties: distances within
// `tol` (relative), and where an index differs, its true distance equals the
// reference's distance within `tol`.
void expect_equivalent_three_nn(const torch::Tensor& unknown, const torch::Tensor& known,
                                const std::tuple<torch::Tensor, torch::Tensor>& got,
                                const std::tuple<torch::Tensor, torch::Tensor>& want, double tol,
                                const std::string& what) {
  const auto& [gd, gi] = got;
  const auto& [wd, wi] = want;
  ASSERT_EQ(gd.sizes(), wd.sizes()) << what;
  ASSERT_EQ(gi.sizes(), wi.sizes()) << what;
  const torch::Tensor u = unknown.cpu().to(torch::kDouble), k = known.cpu().to(torch::kDouble);
  const torch::Tensor gdc = gd.cpu().to(torch::kDouble), wdc = wd.cpu().to(torch::kDouble);
  const torch::Tensor gic = gi.cpu(), wic = wi.cpu();
  const double scale = 1e-3;  // absolute floor for the tolerance (unit-cube data)
  if (gdc.numel() > 0) {
    const torch::Tensor derr = (gdc - wdc).abs() / (wdc.abs() + scale);
    EXPECT_LE(derr.max().item<double>(), tol) << what << ": worst relative distance error";
  }
  int64_t bad = 0;
  const int64_t B = u.size(0), n = u.size(1);
  auto ga = gic.accessor<int64_t, 3>();
  auto wa = wic.accessor<int64_t, 3>();
  auto wda = wdc.accessor<double, 3>();
  auto uall = u.accessor<double, 3>();
  auto kall = k.accessor<double, 3>();
  for (int64_t b = 0; b < B; ++b) {
    auto ua = uall[b];
    auto ka = kall[b];
    for (int64_t i = 0; i < n; ++i) {
      for (int t = 0; t < 3; ++t) {
        if (ga[b][i][t] == wa[b][i][t]) continue;
        const int64_t j = ga[b][i][t];
        double d2 = 0;
        for (int d = 0; d < 3; ++d) d2 += (ua[i][d] - ka[j][d]) * (ua[i][d] - ka[j][d]);
        bad += std::abs(d2 - wda[b][i][t]) > tol * (std::abs(wda[b][i][t]) + scale);
      }
    }
  }
  EXPECT_EQ(bad, 0) << what << ": " << bad << " neighbours differ beyond ties";
}

TEST_P(OpsForward, ThreeNnMatchesReference) {
  struct Case {
    int64_t B, n, m;
  };
  for (const auto dtype : {torch::kFloat, torch::kDouble}) {
    const double tol = dtype == torch::kFloat ? 2e-3 : 1e-9;
    for (const Case c : {Case{1, 100, 3}, Case{2, 50, 40}, Case{2, 1000, 300}, Case{1, 1500, 600},
                         Case{1, 0, 5}}) {
      const std::string what = std::string(dtype == torch::kFloat ? "float" : "double") +
                               " B=" + std::to_string(c.B) + " n=" + std::to_string(c.n) +
                               " m=" + std::to_string(c.m);
      // Queries partly outside the known points' bounding box.
      const torch::Tensor unknown = (uniform_cloud(c.B, c.n, dtype) * 1.4 - 0.2).to(dev());
      const torch::Tensor known = uniform_cloud(c.B, c.m, dtype).to(dev());
      const auto got = three_nn(unknown, known);
      expect_equivalent_three_nn(unknown, known, got, reference::three_nn(unknown, known), tol,
                                 what);
      const auto got_nc = three_nn(non_contiguous(unknown), non_contiguous(known));
      EXPECT_EQ(max_abs_diff(std::get<1>(got_nc), std::get<1>(got)), 0.0) << what;
      if (c.n > 0) {  // ascending distances
        const torch::Tensor d = std::get<0>(got);
        EXPECT_TRUE((d.slice(2, 1, 3) >= d.slice(2, 0, 2)).all().item<bool>()) << what;
      }
    }
    // Surface data: dense unknown points, FPS-like sparse known points.
    const torch::Tensor surf = surface_cloud(1, 4096, dtype).to(dev());
    const torch::Tensor known =
        surf.index_select(1, torch::randperm(4096).slice(0, 0, 1024).to(dev()));
    expect_equivalent_three_nn(surf, known, three_nn(surf, known), reference::three_nn(surf, known),
                               tol, "surface");
  }
}

TEST_P(OpsForward, ThreeNnBreaksTiesByLowerIndex) {
  // Every known point twice: the lower index of each pair must win.
  const torch::Tensor base = uniform_cloud(1, 300, torch::kDouble);
  const torch::Tensor known = torch::cat({base, base}, 1).to(dev());
  const torch::Tensor unknown = uniform_cloud(1, 500, torch::kDouble).to(dev());
  const auto [d, idx] = three_nn(unknown, known);
  const torch::Tensor i = idx.cpu();
  // Nearest two are the same location: indices j and j + 300, in that order.
  EXPECT_TRUE(i.select(2, 0).lt(300).all().item<bool>());
  EXPECT_TRUE(i.select(2, 1).eq(i.select(2, 0) + 300).all().item<bool>());
  EXPECT_EQ(max_abs_diff(d.select(2, 0), d.select(2, 1)), 0.0);
}

TEST_P(OpsForward, ThreeInterpolateMatchesReference) {
  for (const auto dtype : {torch::kFloat, torch::kDouble}) {
    for (const auto& [B, C, m, n] :
         std::vector<std::array<int64_t, 4>>{{1, 3, 5, 20}, {2, 32, 300, 1000}, {2, 4, 3, 0}}) {
      const auto opts = torch::TensorOptions().dtype(dtype);
      const torch::Tensor f = torch::randn({B, C, m}, opts).to(dev());
      const torch::Tensor idx = torch::randint(0, m, {B, n, 3}, torch::kLong).to(dev());
      const torch::Tensor w = torch::rand({B, n, 3}, opts).to(dev());
      const torch::Tensor got = three_interpolate(f, idx, w);
      ASSERT_EQ(got.sizes(), (std::vector<int64_t>{B, C, n}));
      const double tol = dtype == torch::kFloat ? 1e-5 : 1e-12;
      EXPECT_LE(max_abs_diff(got, reference::three_interpolate(f, idx, w)), tol);
      EXPECT_LE(
          max_abs_diff(three_interpolate(non_contiguous(f), non_contiguous(idx), non_contiguous(w)),
                       got),
          0.0);
    }
  }
}

INSTANTIATE_TEST_SUITE_P(Devices, OpsForward, testing::ValuesIn(available_devices()), device_name);

// ---------------------------------------------------------------------------
// Registration and threading
// ---------------------------------------------------------------------------

TEST(OpsRegistration, SchemasAndKernelsAreRegistered) {
  for (const char* name :
       {"pprnet::furthest_point_sample", "pprnet::ball_query", "pprnet::group_points",
        "pprnet::gather_points", "pprnet::three_nn", "pprnet::three_interpolate",
        "pprnet::_group_points_backward", "pprnet::_gather_points_backward",
        "pprnet::_three_interpolate_backward"}) {
    const auto h = c10::Dispatcher::singleton().findSchema({name, ""});
    ASSERT_TRUE(h.has_value()) << name;
    EXPECT_TRUE(h->hasKernelForDispatchKey(c10::DispatchKey::CPU)) << name;
    EXPECT_TRUE(h->hasKernelForDispatchKey(c10::DispatchKey::Autograd) ||
                h->hasKernelForDispatchKey(c10::DispatchKey::AutogradCPU))
        << name;
    if (has_cuda_kernels()) {
      EXPECT_TRUE(h->hasKernelForDispatchKey(c10::DispatchKey::CUDA)) << name;
    }
  }
}

TEST(OpsThreads, IntraOpParallelismIsAvailable) {
  if (std::thread::hardware_concurrency() < 2) GTEST_SKIP() << "single-core machine";
  if (std::getenv("OMP_NUM_THREADS") != nullptr) GTEST_SKIP() << "OMP_NUM_THREADS is set";
  // LibTorch may default to 1 thread on a VM; use_all_cores() fixes that.
  EXPECT_GT(use_all_cores(), 1) << at::get_parallel_info();
  EXPECT_GT(at::get_num_threads(), 1) << at::get_parallel_info();
}

TEST(OpsBackend, BackendOverloadsPickTheImplementation) {
  const torch::Tensor xyz = uniform_cloud(1, 100, torch::kDouble);
  expect_same_indices(furthest_point_sample(Backend::Reference, xyz, 10),
                      furthest_point_sample(Backend::Custom, xyz, 10), "fps backend");
}

}  // namespace
}  // namespace pprnet::ops::test
