// bench_cluster — speed of the clustering stage (mean shift on predicted
// centres, symmetry-aware rotation averaging, instance building).
//
//   ./bench_cluster                                  run the benchmarks
//   ./bench_cluster --write_votes=DIR                also write DIR/votes_f32.bin ([N,3]
//                                                    float32, the 16384 synthetic centres) and
//                                                    DIR/labels_pprnet.txt (our labels), for
//                                                    bench/sklearn_meanshift.py
// Arg = OpenMP threads (1 = serial).
#include "pprnet/cluster/instances.h"
#include "pprnet/cluster/mean_shift.h"
#include "pprnet/cluster/rotation_average.h"
#include "pprnet/cluster/synthetic.h"

#include <benchmark/benchmark.h>
#include <omp.h>

#include <cstdio>
#include <cstring>
#include <fstream>
#include <random>
#include <string>

namespace pc = pprnet::cluster;

namespace {

const pc::SyntheticVotes& votes() {
  static const pc::SyntheticVotes v = pc::make_synthetic_votes({});
  return v;
}

void BM_MeanShift16384(benchmark::State& state) {
  const auto& v = votes();
  omp_set_num_threads(static_cast<int>(state.range(0)));
  pc::MeanShiftOptions opt;  // reference: bandwidth 40 mm, min_bin_freq 40, cluster_all false
  size_t modes = 0;
  for (auto _ : state) {
    auto r = pc::mean_shift(v.centres, opt);
    modes = r.modes.size();
    benchmark::DoNotOptimize(r.labels.data());
  }
  state.counters["modes"] = static_cast<double>(modes);
  state.counters["points"] = static_cast<double>(v.centres.rows());
}
BENCHMARK(BM_MeanShift16384)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond);

std::vector<pprnet::Mat3> noisy_rotations(int n, const pprnet::Symmetry& sym, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> nd(0.0, 1.0);
  const pprnet::Mat3 R0 = pprnet::Quat(0.3, 0.5, -0.2, 0.7).normalized().toRotationMatrix();
  std::uniform_int_distribution<size_t> pick(0, sym.group.size() - 1);
  std::vector<pprnet::Mat3> out;
  for (int i = 0; i < n; ++i) {
    const pprnet::Vec3 w(nd(rng), nd(rng), nd(rng));
    const pprnet::Mat3 noise = pprnet::axis_angle(w, 0.05 * w.norm());
    out.push_back(noise * R0 * sym.group[pick(rng)]);
  }
  return out;
}

pprnet::Symmetry cyclic_z(int n) {
  pprnet::Symmetry s;
  s.kind = pprnet::Symmetry::Kind::Finite;
  s.group.clear();
  for (int k = 0; k < n; ++k)
    s.group.push_back(pprnet::axis_angle(pprnet::Vec3::UnitZ(), 2 * M_PI * k / n));
  return s;
}

// Averaging the rotations of one cluster of `range(0)` members, cyclic
// group of order 4 (symmetry-aware) vs the reference quaternion average.
void BM_SymmetricAverageC4(benchmark::State& state) {
  const auto sym = cyclic_z(4);
  const auto Rs = noisy_rotations(static_cast<int>(state.range(0)), sym, 7);
  for (auto _ : state) {
    auto R = pc::average_rotations(Rs, sym);
    benchmark::DoNotOptimize(R.data());
  }
}
BENCHMARK(BM_SymmetricAverageC4)->Arg(500)->Arg(2000)->Unit(benchmark::kMicrosecond);

void BM_QuaternionAverage(benchmark::State& state) {
  const auto Rs = noisy_rotations(static_cast<int>(state.range(0)), pprnet::Symmetry::none(), 7);
  for (auto _ : state) {
    auto R = pc::quaternion_average(Rs);
    benchmark::DoNotOptimize(R.data());
  }
}
BENCHMARK(BM_QuaternionAverage)->Arg(500)->Arg(2000)->Unit(benchmark::kMicrosecond);

// The whole clustering stage on 16384 points: visibility filter, mean shift,
// per-cluster centre / rotation average (C4) / score.
void BM_ClusterInstances16384(benchmark::State& state) {
  const auto& v = votes();
  omp_set_num_threads(static_cast<int>(state.range(0)));
  const int64_t n = v.centres.rows();
  const auto sym = cyclic_z(4);
  const auto Rs = noisy_rotations(static_cast<int>(n), sym, 11);
  std::vector<float> rot(static_cast<size_t>(9 * n)), vis(static_cast<size_t>(n));
  for (int64_t i = 0; i < n; ++i) {
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) rot[9 * i + 3 * r + c] = static_cast<float>(Rs[i](r, c));
    vis[i] = v.truth[i] >= 0 ? 0.8f : 0.2f;
  }
  pc::PointPredictions pred;
  pred.num_points = n;
  pred.centres = v.centres.data();
  pred.rotations = rot.data();
  pred.visibility = vis.data();
  pc::ClusterOptions opt;
  std::vector<pc::ClassSymmetry> classes(1);
  classes[0].symmetry = sym;
  size_t count = 0;
  for (auto _ : state) {
    auto inst = pc::cluster_instances(pred, opt, classes);
    count = inst.size();
    benchmark::DoNotOptimize(inst.data());
  }
  state.counters["instances"] = static_cast<double>(count);
}
BENCHMARK(BM_ClusterInstances16384)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond);

void write_votes(const std::string& dir) {
  const auto& v = votes();
  {
    std::ofstream f(dir + "/votes_f32.bin", std::ios::binary);
    f.write(reinterpret_cast<const char*>(v.centres.data()),
            static_cast<std::streamsize>(sizeof(float) * v.centres.size()));
    if (!f) throw std::runtime_error("cannot write " + dir + "/votes_f32.bin");
  }
  const auto r = pc::mean_shift(v.centres, {});
  std::ofstream f(dir + "/labels_pprnet.txt");
  for (int32_t l : r.labels) f << l << '\n';
  std::printf("wrote %s/votes_f32.bin (%ld points) and labels_pprnet.txt (%zu modes)\n",
              dir.c_str(), static_cast<long>(v.centres.rows()), r.modes.size());
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<char*> rest;
  for (int i = 0; i < argc; ++i) {
    if (std::strncmp(argv[i], "--write_votes=", 14) == 0)
      write_votes(argv[i] + 14);
    else
      rest.push_back(argv[i]);
  }
  int n = static_cast<int>(rest.size());
  benchmark::Initialize(&n, rest.data());
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
