// Benchmarks of the evaluation (pprnet/eval): synthetic datasets of the
// Siléane scale (up to 1,000 scenes × 150 instances, ~150 results each, all
// scores distinct: the worst case for the mean curve), the official bunny
// sample, loading scene files, and the k-d tree.
//
//   ./bench_eval                      # everything
//   ./bench_eval --benchmark_filter=Synthetic
#include "pprnet/eval/evaluation.h"
#include "pprnet/eval/pose_distance.h"
#include "pprnet/io/poseutils_io.h"
#include "pprnet/io/scene_io.h"

#include <benchmark/benchmark.h>

#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <map>
#include <random>

namespace fs = std::filesystem;
using namespace pprnet;
using namespace pprnet::eval;

namespace {

Mat3 random_rotation(std::mt19937& rng) {
  std::normal_distribution<double> n;
  return Quat(n(rng), n(rng), n(rng), n(rng)).normalized().toRotationMatrix();
}

/// 0: bunny-like (no symmetry), 1: cyclic order 2, 2: revolution with flip.
PoseUtils make_poseutils(int kind) {
  PoseUtils pu;
  pu.distance_threshold = 0.0234;
  if (kind == 2) {
    pu.type = PoseUtils::Type::Revolution;
    pu.lambda = 0.05;
    pu.rotoreflection = true;
  } else {
    pu.Lambda = Vec3(0.026, 0.034, 0.048).asDiagonal();
    if (kind == 1) pu.G.push_back(axis_angle(Vec3::UnitZ(), M_PI));
  }
  return pu;
}

/// A pile of `instances` parts in a 0.4 × 0.3 × 0.2 m bin; one result on
/// ~85% of them (noise around the threshold), 10% duplicates, the rest far.
std::vector<SceneInput> synthetic(int scenes, int instances, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  std::normal_distribution<double> n(0, 1);
  std::vector<SceneInput> out(scenes);
  for (int i = 0; i < scenes; ++i) {
    SceneInput& s = out[i];
    s.name = "scene_" + std::to_string(i);
    for (int k = 0; k < instances; ++k) {
      GtInstance g;
      g.T_world_obj = {random_rotation(rng), Vec3(0.4 * u(rng), 0.3 * u(rng), 0.2 * u(rng))};
      g.occlusion_rate = u(rng);
      g.segmentation_id = k + 1;
      s.gt.push_back(g);
    }
    for (int k = 0; k < instances; ++k) {
      ScoredPose d;
      const double p = u(rng);
      if (p < 0.85 || p >= 0.95) {
        const auto& g = s.gt[k].T_world_obj;
        d.T_world_obj = {g.R * axis_angle(Vec3(n(rng), n(rng), n(rng)), 0.2 * u(rng)),
                         g.t + 0.008 * Vec3(n(rng), n(rng), n(rng))};
      } else {
        d.T_world_obj = {random_rotation(rng), Vec3(0.4 * u(rng), 0.3 * u(rng), 0.2 * u(rng))};
      }
      d.score = u(rng);
      s.results.push_back(d);
    }
  }
  return out;
}

/// The bunny sample: $PPRNET_SHARED_DATA_DIR, else ../shared/data or
/// ../../shared/data from the working directory (a build folder of the repo).
fs::path bunny_dir() {
  std::vector<fs::path> roots;
  if (const char* env = std::getenv("PPRNET_SHARED_DATA_DIR")) roots.emplace_back(env);
  roots.emplace_back("../shared/data");
  roots.emplace_back("../../shared/data");
  for (const auto& r : roots)
    if (fs::exists(r / "sileane-bunny-sample" / "gt")) return r / "sileane-bunny-sample";
  return {};
}

const std::vector<SceneInput>& cached_synthetic(int scenes) {
  static std::map<int, std::vector<SceneInput>> cache;
  auto it = cache.find(scenes);
  if (it == cache.end()) it = cache.emplace(scenes, synthetic(scenes, 150, 42)).first;
  return it->second;
}

void BM_EvaluateSynthetic(benchmark::State& state) {
  const auto& scenes = cached_synthetic(static_cast<int>(state.range(0)));
  const PoseUtils pu = make_poseutils(static_cast<int>(state.range(2)));
  EvalOptions opt;
  opt.num_threads = static_cast<int>(state.range(1));
  EvalResult r;
  for (auto _ : state) {
    r = evaluate(scenes, pu, opt);
    benchmark::DoNotOptimize(r.ap);
  }
  state.counters["scenes"] = static_cast<double>(scenes.size());
  state.counters["thresholds"] = static_cast<double>(r.mean_curve.size());
  state.counters["AP"] = r.ap;
  state.SetItemsProcessed(state.iterations() * r.num_results);
}
// {scenes, threads, poseutils kind}
BENCHMARK(BM_EvaluateSynthetic)
    ->ArgNames({"scenes", "threads", "sym"})
    ->Args({100, 1, 0})
    ->Args({1000, 1, 0})
    ->Args({1000, 2, 0})
    ->Args({1000, 2, 1})
    ->Args({1000, 2, 2})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

void BM_Bunny(benchmark::State& state) {
  const fs::path dir = bunny_dir();
  if (dir.empty()) {
    state.SkipWithError("no bunny sample (set PPRNET_SHARED_DATA_DIR)");
    return;
  }
  const bool with_loading = state.range(0) != 0;
  const PoseUtils pu = io::read_poseutils((dir / "poseutils.json").string());
  auto scenes = load_scenes((dir / "gt").string(), (dir / "results").string());
  EvalResult r;
  for (auto _ : state) {
    if (with_loading) scenes = load_scenes((dir / "gt").string(), (dir / "results").string());
    r = evaluate(scenes, pu, {});
    benchmark::DoNotOptimize(r.ap);
  }
  state.counters["AP"] = r.ap;
}
BENCHMARK(BM_Bunny)->ArgName("with_loading")->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);

void BM_LoadScenes(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  const fs::path dir =
      fs::temp_directory_path() / ("pprnet_bench_eval_" + std::to_string(::getpid()));
  fs::create_directories(dir / "gt");
  fs::create_directories(dir / "results");
  const auto scenes = synthetic(n, 150, 7);
  for (const auto& s : scenes) {
    io::write_ground_truth((dir / "gt" / (s.name + ".json")).string(), s.gt);
    io::write_results((dir / "results" / (s.name + ".json")).string(), s.results);
  }
  for (auto _ : state) {
    auto loaded = load_scenes((dir / "gt").string(), (dir / "results").string());
    benchmark::DoNotOptimize(loaded.data());
  }
  state.counters["scenes"] = n;
  fs::remove_all(dir);
}
BENCHMARK(BM_LoadScenes)->Arg(100)->Unit(benchmark::kMillisecond);

void BM_IndexNearest(benchmark::State& state) {
  const auto& s = cached_synthetic(100)[0];
  const PoseUtils pu = make_poseutils(static_cast<int>(state.range(0)));
  std::vector<Pose> poses;
  for (const auto& g : s.gt) poses.push_back(g.T_world_obj);
  const RepresentativeIndex index(pu, poses);
  size_t k = 0;
  for (auto _ : state) {
    benchmark::DoNotOptimize(index.nearest(s.results[k % s.results.size()].T_world_obj));
    ++k;
  }
}
BENCHMARK(BM_IndexNearest)->ArgName("sym")->Arg(0)->Arg(1)->Arg(2);

}  // namespace

BENCHMARK_MAIN();
