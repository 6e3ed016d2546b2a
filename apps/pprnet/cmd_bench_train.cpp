// pprnet bench train — training throughput and memory, one process and two
// data-parallel processes on loopback.
//
// Every measurement is a child `pprnet train` process (this executable), so
// the figures are those of the real trainer, data loader and c10d/Gloo
// allreduce included. Throughput comes from the difference of two runs (S and
// 2S steps), which cancels start-up (loading the sample cache, building the
// network, the final checkpoint write):
//   samples/s = ranks × batch × S / (t(2S) − t(S)).
// Memory: the children's peak resident set (wait4's ru_maxrss); per sample =
// (peak at batch 2b − peak at batch b) / b.
// Two processes run with one intra-op thread each (OMP_NUM_THREADS=1), one
// process with all cores and with one thread; scaling = two-process
// samples/s / one-process. The time split per step (loader wait, forward +
// loss, backward, allreduce, optimiser) is the trainer's own ("kind":
// "timing" in metrics.jsonl) of the long runs.
#include "child_process.h"
#include "command.h"
#include "pprnet/core/error.h"
#include "pprnet/core/stopwatch.h"

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include <unistd.h>

namespace {

namespace fs = std::filesystem;

struct Args {
  std::vector<std::string> presets{"fast"};
  std::string data;
  std::string part = "hex_nut";
  int scenes = 16;
  int steps = 6;
  int batch = 4;
  bool json = false;
  bool keep = false;
};

using pprnet::cli::self_exe;

struct RunResult {
  double wall_s = 0;
  double peak_rss_mb = 0;  // largest child's
  nlohmann::json split;    // rank 0's time split per step (metrics.jsonl "timing")
};

// Runs `ranks` trainer processes together and waits for all of them.
RunResult run_trainers(const fs::path& tmp, const std::string& data,
                       const std::string& preset, int ranks, int steps, int batch,
                       const std::string& tag, int threads = 0) {
  static std::mt19937 rng(static_cast<unsigned>(::getpid()));
  const int port = 21000 + static_cast<int>(rng() % 20000);
  const fs::path out = tmp / ("run_" + tag);
  fs::remove_all(out);
  const std::string log = (tmp / "bench_train.log").string();
  const pprnet::Stopwatch t0;
  std::vector<pid_t> pids;
  for (int r = 0; r < ranks; ++r) {
    std::vector<std::string> args = {self_exe(),
                                     "train",
                                     "--data",
                                     data,
                                     "--out",
                                     out.string(),
                                     "--cache",
                                     (tmp / "cache").string(),
                                     "--preset",
                                     preset,
                                     "--batch",
                                     std::to_string(batch),
                                     "--epochs",
                                     "1000",
                                     "--max-steps",
                                     std::to_string(steps),
                                     "--checkpoint-every",
                                     "1000000",
                                     "--workers",
                                     "1"};
    std::vector<std::string> env;
    if (ranks > 1) {
      args.insert(args.end(), {"--world-size", std::to_string(ranks), "--rank", std::to_string(r),
                               "--master", fmt::format("127.0.0.1:{}", port)});
      env.push_back("OMP_NUM_THREADS=1");
    } else if (threads > 0) {
      env.push_back("OMP_NUM_THREADS=" + std::to_string(threads));
    }
    pids.push_back(pprnet::cli::spawn_child(args, env, log));
  }
  RunResult res;
  bool ok = true;
  for (pid_t pid : pids) {
    const pprnet::cli::ChildExit e = pprnet::cli::wait_child(pid);
    ok = ok && e.ok;
    res.peak_rss_mb = std::max(res.peak_rss_mb, e.peak_rss_mb);
  }
  res.wall_s = t0.s();
  PPRNET_CHECK(ok, "bench train: a trainer process failed ({} ranks, preset {}); see {}", ranks,
               preset, log);
  std::ifstream metrics(out / "metrics.jsonl");
  for (std::string line; std::getline(metrics, line);) {
    const auto j = nlohmann::json::parse(line, nullptr, false);
    if (!j.is_discarded() && j.value("kind", "") == "timing") res.split = j;
  }
  return res;
}

void run(const Args& a) {
  PPRNET_CHECK(a.steps >= 1 && a.batch >= 1, "bench train: --steps and --batch must be >= 1");
  const fs::path tmp = fs::temp_directory_path() / fmt::format("pprnet_bench_train_{}", ::getpid());
  fs::create_directories(tmp);
  std::string data = a.data;
  if (data.empty()) {
    data = (tmp / "data").string();
    const pid_t pid = pprnet::cli::spawn_child(
        {self_exe(), "generate", "--part", a.part, "--out", data, "--scenes",
         std::to_string(a.scenes), "--seed", "5", "--force"},
        {}, (tmp / "generate.log").string());
    PPRNET_CHECK(pprnet::cli::wait_child(pid).ok, "bench train: generating the data failed; see {}",
                 (tmp / "generate.log").string());
  }
  nlohmann::json out = nlohmann::json::object();
  out["steps"] = a.steps;
  out["batch"] = a.batch;
  out["cores"] = static_cast<int>(::sysconf(_SC_NPROCESSORS_ONLN));
  for (const auto& preset : a.presets) {
    if (!a.json) std::printf("bench train: preset %s ...\n", preset.c_str());
    std::fflush(stdout);
    // Warm-up: builds the sample cache, excluded from every figure.
    run_trainers(tmp, data, preset, 1, 1, a.batch, preset + "_warm");
    const RunResult s1 = run_trainers(tmp, data, preset, 1, a.steps, a.batch, preset + "_s1");
    const RunResult s2 =
        run_trainers(tmp, data, preset, 1, 2 * a.steps, a.batch, preset + "_s2");
    const RunResult b2 =
        run_trainers(tmp, data, preset, 1, a.steps, 2 * a.batch, preset + "_b2");
    const RunResult t1 =
        run_trainers(tmp, data, preset, 1, a.steps, a.batch, preset + "_t1", 1);
    const RunResult t2 =
        run_trainers(tmp, data, preset, 1, 2 * a.steps, a.batch, preset + "_t2", 1);
    const RunResult d1 = run_trainers(tmp, data, preset, 2, a.steps, a.batch, preset + "_d1");
    const RunResult d2 =
        run_trainers(tmp, data, preset, 2, 2 * a.steps, a.batch, preset + "_d2");
    const double one = a.batch * a.steps / std::max(1e-9, s2.wall_s - s1.wall_s);
    const double two = 2.0 * a.batch * a.steps / std::max(1e-9, d2.wall_s - d1.wall_s);
    const double one_t1 = a.batch * a.steps / std::max(1e-9, t2.wall_s - t1.wall_s);
    const double per_sample_mb = (b2.peak_rss_mb - s1.peak_rss_mb) / a.batch;
    auto split = [](const nlohmann::json& j) {
      nlohmann::json o = nlohmann::json::object();
      for (const char* k :
           {"loader_wait_ms", "forward_ms", "backward_ms", "allreduce_ms", "optimizer_ms"})
        if (j.contains(k)) o[k] = j[k];
      return o;
    };
    out[preset] = {{"samples_per_s_1proc", one},
                   {"samples_per_s_1proc_1thread", one_t1},
                   {"split_ms_per_step_1proc", split(s2.split)},
                   {"split_ms_per_step_2proc", split(d2.split)},
                   {"samples_per_s_2proc", two},
                   {"scaling_2proc", two / one},
                   {"peak_rss_mb", s1.peak_rss_mb},
                   {"peak_rss_mb_2x_batch", b2.peak_rss_mb},
                   {"memory_per_sample_mb", per_sample_mb},
                   {"peak_rss_mb_per_rank_2proc", d1.peak_rss_mb}};
    if (!a.json) {
      std::printf(
          "  %-5s 1 process (all cores): %.2f samples/s   1 process, 1 thread: %.2f samples/s   "
          "2 processes (1 thread each, loopback Gloo): %.2f samples/s   scaling %.2fx\n"
          "        peak RSS %.0f MB at batch %d, %.0f MB at batch %d: %.1f MB per sample; "
          "%.0f MB per rank with 2 processes\n",
          preset.c_str(), one, one_t1, two, two / one, s1.peak_rss_mb, a.batch, b2.peak_rss_mb,
          2 * a.batch, per_sample_mb, d1.peak_rss_mb);
      for (const auto* r : {&s2, &d2}) {
        const auto& j = r->split;
        if (j.is_null()) continue;
        std::printf(
            "        per step, %s: loader wait %.1f ms, forward+loss %.1f, backward %.1f, "
            "allreduce %.1f, optimiser %.1f\n",
            r == &s2 ? "1 process" : "2 processes (rank 0)", j.value("loader_wait_ms", 0.0),
            j.value("forward_ms", 0.0), j.value("backward_ms", 0.0),
            j.value("allreduce_ms", 0.0), j.value("optimizer_ms", 0.0));
      }
    }
  }
  if (a.json) std::printf("%s\n", out.dump().c_str());
  if (!a.keep) fs::remove_all(tmp);
}

void setup(CLI::App& root) {
  auto* bench = pprnet::cli::subcommand(root, "bench", "Benchmarks (print figures)");
  auto* cmd = pprnet::cli::subcommand(
      *bench, "train",
      "Training samples/s with 1 and 2 processes (loopback), memory per sample");
  auto a = std::make_shared<Args>();
  cmd->add_option("--preset", a->presets, "Network preset (repeatable)")->capture_default_str();
  cmd->add_option("--data", a->data, "Training dataset (default: generate --scenes of --part)");
  cmd->add_option("--part", a->part, "Library part for the generated data")->capture_default_str();
  cmd->add_option("--scenes", a->scenes, "Generated scenes")
      ->check(pprnet::cli::scene_count())
      ->capture_default_str();
  cmd->add_option("--steps", a->steps, "Steps S of the short run (the long one: 2S)")
      ->capture_default_str();
  cmd->add_option("--batch", a->batch, "Samples per step and process")->capture_default_str();
  cmd->add_flag("--json", a->json, "Print one JSON object");
  cmd->add_flag("--keep", a->keep, "Keep the temporary folder (logs, runs)");
  cmd->callback([a] { run(*a); });
}
PPRNET_REGISTER_COMMAND(setup);

}  // namespace
