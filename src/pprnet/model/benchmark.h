// pprnet/model/benchmark.h — `pprnet bench net`: speed of the point
// operators and of the network on this machine.
//
// Measures (median over `iters` after `warmup` runs, milliseconds):
//   - each point operator at the paper's sizes, custom kernel vs the
//     plain-torch reference (ops.h);
//   - per preset, forward at its point count (batch 1, eval, no grad), with
//     the custom ops and with the reference ops → forward_speedup_vs_torch_ops;
//   - per preset, forward + backward per sample (train mode, batch
//     `train_batch`, the full loss);
//   - with `profile`, one forward and one training step recorded by
//     LibTorch's profiler: time per layer and per operator (profile.h);
//   - the network's conv MACs (analytic, net_config.h) and the fraction of
//     this CPU's measured matrix-multiply throughput (large torch::mm) that
//     the forward reaches.
#pragma once

#include "pprnet/model/profile.h"

#include <nlohmann/json_fwd.hpp>

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace pprnet::model {

struct NetBenchOptions {
  std::vector<std::string> presets{"paper", "fast"};
  int iters = 5;               ///< timed repetitions (median reported)
  int warmup = 2;              ///< untimed repetitions first
  int train_batch = 2;         ///< batch of the forward+backward measurement (>= 2)
  int threads = 0;             ///< torch intra-op threads; 0 = leave the default
  bool with_reference = true;  ///< also time the plain-torch ops (slow)
  bool with_ops = true;        ///< time the operators alone
  bool with_train = true;      ///< time forward+backward
  /// Also record one forward (and one training step, with with_train) with
  /// LibTorch's profiler: time by layer and by operator (profile.h).
  bool profile = false;
  size_t profile_top = 15;     ///< operator rows kept (the rest: "(other)")
  int64_t num_classes = 1;
};

struct OpTiming {
  std::string name, sizes;
  double custom_ms = 0, reference_ms = 0;  ///< reference_ms 0 when not measured
  std::string reference_error;             ///< why the reference run failed, if it did
};

struct PresetTiming {
  std::string preset;
  int64_t npoints = 0, parameters = 0;
  double gmacs = 0;           ///< conv multiply-accumulates per forward, 1e9 (nominal)
  double gmacs_as_run = 0;    ///< the same as pprnet executes them (MacMode::AsRun)
  double forward_ms = 0;      ///< custom ops
  double forward_ref_ms = 0;  ///< reference ops (0 when not measured)
  double forward_speedup_vs_torch_ops = 0;
  std::string reference_error;  ///< why the reference-ops run failed, if it did
  double achieved_gflops = 0;   ///< 2·nominal MACs / forward time (effective)
  double fraction_of_mm = 0;    ///< achieved / mm_gflops
  int train_batch = 0;
  double train_ms_per_sample = 0;  ///< forward + loss + backward, per cloud
  std::optional<Profile> forward_profile;  ///< one eval forward (batch 1), with `profile`
  std::optional<Profile> train_profile;    ///< one training step, with `profile` and with_train
};

struct NetBenchReport {
  int threads = 0;
  double mm_gflops = 0;  ///< torch::mm 2048², float32
  std::vector<OpTiming> ops;
  std::vector<PresetTiming> presets;
};

/// Runs the benchmark; throws pprnet::Error for an unknown preset.
NetBenchReport run_net_benchmark(const NetBenchOptions& opts);
nlohmann::json to_json(const NetBenchReport& r);
std::string to_text(const NetBenchReport& r);

}  // namespace pprnet::model
