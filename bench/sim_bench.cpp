// Physics piles: time per settled state and per full cycle (k = 1..N).
//
//   ./bench_sim                                  # all parts, 30 instances
//   ./bench_sim --benchmark_filter=Cycle/t_pipe
// Counters: states_per_s (physics only, wall clock), states_per_cpu_s and
// cpu_s_per_state (process CPU time), steps_per_state,
// max_penetration_mm (exact meshes, last state), in_tote.
#include "pprnet/sim/parts.h"

#include "pprnet/core/stopwatch.h"
#include "pprnet/sim/pile.h"

#include <benchmark/benchmark.h>

#include <ctime>

namespace {

using namespace pprnet::sim;

void BM_Cycle(benchmark::State& state, const std::string& part, int n, int batch) {
  const std::vector<Part> parts{make_part(part)};
  PileOptions opt;
  opt.max_instances = n;
  opt.drop_batch = batch;
  { PileSimulator warm(parts, opt); }  // decomposition into the cache
  double seconds = 0, cpu = 0, steps = 0, pen = 0, in_tote = 0;
  int states = 0;
  uint64_t seed = 1;
  for (auto _ : state) {
    opt.seed = seed++;
    const pprnet::Stopwatch t0;
    const std::clock_t c0 = std::clock();
    const auto cycle = simulate_cycle(parts, opt);
    cpu += static_cast<double>(std::clock() - c0) / CLOCKS_PER_SEC;
    seconds += t0.s();
    for (const auto& s : cycle) steps += s.steps;
    states += static_cast<int>(cycle.size());
    state.PauseTiming();
    pen = std::max(pen, measure_penetration(parts, cycle.back().objects, 200).max_depth);
    in_tote = static_cast<double>(cycle.back().objects.size());
    state.ResumeTiming();
  }
  // Wall-clock and CPU-time rates (they differ on a loaded machine; Bullet
  // runs on one thread, so CPU time is what an idle core would take).
  state.counters["states_per_s"] = states / seconds;
  state.counters["states_per_cpu_s"] = states / cpu;
  state.counters["cpu_s_per_state"] = cpu / states;
  state.counters["steps_per_state"] = steps / states;
  state.counters["max_penetration_mm"] = pen * 1e3;
  state.counters["in_tote"] = in_tote;
}

void BM_Decomposition(benchmark::State& state, const std::string& part) {
  const Part p = make_part(part);
  const pprnet::TriangleMesh& m = p.collision_mesh.empty() ? p.mesh : p.collision_mesh;
  size_t pieces = 0;
  for (auto _ : state) pieces = convex_decomposition(m).size();
  state.counters["pieces"] = static_cast<double>(pieces);
  state.counters["triangles"] = static_cast<double>(m.num_triangles());
}

const int registered = [] {
  for (const auto& name : part_names()) {
    benchmark::RegisterBenchmark(("Cycle/" + name + "/30x1").c_str(), BM_Cycle, name, 30, 1)
        ->Unit(benchmark::kSecond)
        ->Iterations(1);
    if (!is_convex(make_part(name).mesh))
      benchmark::RegisterBenchmark(("Decomposition/" + name).c_str(), BM_Decomposition, name)
          ->Unit(benchmark::kMillisecond)
          ->Iterations(1);
  }
  benchmark::RegisterBenchmark("Cycle/t_pipe/30x5", BM_Cycle, std::string("t_pipe"), 30, 5)
      ->Unit(benchmark::kSecond)
      ->Iterations(1);
  return 0;
}();

}  // namespace

BENCHMARK_MAIN();
