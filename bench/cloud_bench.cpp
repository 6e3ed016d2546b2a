// bench_cloud — speed of the cloud stage's surface normals (cloud/normals.h),
// the input of a `--point-features normals` network: the pixel grid against
// the k-d tree, for every point of a crop and for the points a training
// sample keeps (8192).
//
//   ./bench_cloud
//
// The cloud: the Siléane camera (506 × 474) looking at a 6 × 5 grid of 4 cm
// spheres on a floor 1.15 m away — every pixel a point (≈ 240 k), curved
// surfaces and depth steps as in a heap. Args: k (neighbours), points
// asked (0 = all), OpenMP threads.
#include "pprnet/cloud/normals.h"

#include <benchmark/benchmark.h>
#include <omp.h>

#include <algorithm>
#include <cmath>
#include <numeric>
#include <random>

namespace pcl = pprnet::cloud;

namespace {

const pcl::PointCloud& spheres_cloud() {
  static const pcl::PointCloud cloud = [] {
    const pprnet::Camera cam;
    pprnet::DepthImage d(cam.width, cam.height, 1, 0.f);
    for (int y = 0; y < cam.height; ++y)
      for (int x = 0; x < cam.width; ++x) {
        const pprnet::Vec3 dir = cam.back_project(x, y, 1.0).normalized();
        double t_best = 1.15 / dir.z();
        for (int i = 0; i < 6; ++i)
          for (int j = 0; j < 5; ++j) {
            const pprnet::Vec3 c(-0.2 + 0.08 * i, -0.16 + 0.08 * j, 1.1);
            const double b = dir.dot(c), disc = b * b - (c.squaredNorm() - 0.04 * 0.04);
            if (disc > 0) t_best = std::min(t_best, b - std::sqrt(disc));
          }
        d(x, y) = static_cast<float>(t_best * dir.z());
      }
    return pcl::depth_to_cloud(d, cam);
  }();
  return cloud;
}

void BM_Normals(benchmark::State& state, bool grid) {
  const pprnet::Camera cam;
  pcl::PointCloud cloud = spheres_cloud();
  if (!grid) cloud.pixel.clear();  // the tree
  const size_t asked = state.range(1) > 0 ? static_cast<size_t>(state.range(1)) : cloud.size();
  std::vector<int32_t> at(cloud.size());
  std::iota(at.begin(), at.end(), 0);
  std::shuffle(at.begin(), at.end(), std::mt19937_64(1));
  at.resize(asked);
  pcl::NormalOptions o;
  o.k = static_cast<size_t>(state.range(0));
  omp_set_num_threads(static_cast<int>(state.range(2)));
  for (auto _ : state) {
    const auto n = pcl::estimate_normals_at(cloud, cam, at, o);
    benchmark::DoNotOptimize(n.data());
  }
  state.counters["cloud_points"] = static_cast<double>(cloud.size());
  state.counters["points_per_s"] =
      benchmark::Counter(static_cast<double>(asked) * static_cast<double>(state.iterations()),
                         benchmark::Counter::kIsRate);
}

void args(benchmark::internal::Benchmark* b) {
  for (int threads : {1, 2}) {
    b->Args({64, 0, threads});
    b->Args({64, 8192, threads});
  }
  b->Args({16, 0, 2});
  b->ArgNames({"k", "asked", "threads"})->Unit(benchmark::kMillisecond)->UseRealTime();
}

BENCHMARK_CAPTURE(BM_Normals, grid, true)->Apply(args);
BENCHMARK_CAPTURE(BM_Normals, tree, false)->Apply(args);

}  // namespace

BENCHMARK_MAIN();
