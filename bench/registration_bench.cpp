// bench_registration — ICP refinement of one detected instance: model of
// 4000 surface samples (built once per object), a partial view of ~700
// points plus a neighbouring part and clutter, initial error 4 mm / 4°.
#include "pprnet/geometry/mesh_sampling.h"
#include "pprnet/registration/icp.h"

#include <benchmark/benchmark.h>

#include <cmath>
#include <random>

namespace pr = pprnet::registration;
using pprnet::Pose;
using pprnet::Vec3;

namespace {

// Bumpy ellipsoid 12 x 8 x 6 cm (same shape as tests/registration).
pprnet::TriangleMesh blob_mesh() {
  pprnet::TriangleMesh m;
  const int nu = 48, nv = 24;
  m.vertices.emplace_back(0, 0, 0.03);
  for (int j = 1; j < nv; ++j) {
    const double th = M_PI * j / nv;
    for (int i = 0; i < nu; ++i) {
      const double ph = 2 * M_PI * i / nu;
      const double r = 1.0 + 0.25 * std::sin(2 * th) * std::cos(3 * ph + 0.4) +
                       0.1 * std::sin(th) * std::sin(ph);
      m.vertices.emplace_back(0.06 * r * std::sin(th) * std::cos(ph),
                              0.04 * r * std::sin(th) * std::sin(ph), 0.03 * r * std::cos(th));
    }
  }
  m.vertices.emplace_back(0, 0, -0.03);
  const int south = static_cast<int>(m.vertices.size()) - 1;
  auto id = [&](int j, int i) { return 1 + (j - 1) * nu + (i % nu); };
  for (int i = 0; i < nu; ++i) m.triangles.emplace_back(0, id(1, i), id(1, i + 1));
  for (int j = 1; j < nv - 1; ++j)
    for (int i = 0; i < nu; ++i) {
      m.triangles.emplace_back(id(j, i), id(j + 1, i), id(j + 1, i + 1));
      m.triangles.emplace_back(id(j, i), id(j + 1, i + 1), id(j, i + 1));
    }
  for (int i = 0; i < nu; ++i) m.triangles.emplace_back(south, id(nv - 1, i + 1), id(nv - 1, i));
  return m;
}

struct Setup {
  pprnet::TriangleMesh mesh = blob_mesh();
  pr::IcpModel model = pr::IcpModel::from_mesh(mesh, 4000, 1);
  Pose truth, init;
  pprnet::PointSet scene;
  Setup() {
    std::mt19937_64 rng(5);
    std::normal_distribution<double> nd(0.0, 0.0005);
    truth.R = pprnet::Quat(0.2, -0.6, 0.3, 0.7).normalized().toRotationMatrix();
    truth.t = Vec3(0.01, -0.02, -1.0);
    const Pose other{pprnet::Quat(0.9, 0.1, 0.3, -0.2).normalized().toRotationMatrix(),
                     truth.t + Vec3(0.09, 0.01, -0.01)};
    for (const Pose& T : {truth, other}) {
      const auto s = pprnet::sample_surface(mesh, 1500, &T == &truth ? 11 : 12);
      for (size_t i = 0; i < s.size(); ++i) {
        const Vec3 p = T * s.points[i];
        if ((T.R * s.normals[i]).dot(-p) > 0 && (p - truth.t).norm() < 0.08)
          scene.push_back((p + Vec3(nd(rng), nd(rng), nd(rng))).cast<float>());
      }
    }
    init.R = pprnet::axis_angle(Vec3(1, 2, -1), 4 * M_PI / 180) * truth.R;
    init.t = truth.t + Vec3(0.004, 0, 0);
  }
};

const Setup& setup() {
  static const Setup s;
  return s;
}

void BM_IcpRefineInstance(benchmark::State& state) {
  const auto& s = setup();
  pr::IcpOptions o;
  o.camera_facing_only = state.range(0) != 0;
  pr::IcpResult r;
  for (auto _ : state) {
    r = pr::refine_pose(s.model, s.scene, s.init, o);
    benchmark::DoNotOptimize(r.pose.t.data());
  }
  state.counters["scene_pts"] = static_cast<double>(s.scene.size());
  state.counters["iters"] = r.iterations;
  state.counters["t_err_mm"] = 1e3 * (r.pose.t - s.truth.t).norm();
  state.counters["fitness"] = r.fitness;
}
BENCHMARK(BM_IcpRefineInstance)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);

void BM_IcpModelFromMesh(benchmark::State& state) {
  const auto& s = setup();
  for (auto _ : state) {
    auto m = pr::IcpModel::from_mesh(s.mesh, 4000, 1);
    benchmark::DoNotOptimize(&m);
  }
}
BENCHMARK(BM_IcpModelFromMesh)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
