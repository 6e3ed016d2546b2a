// pprnet bench net — speed of the point operators and of the network
// (pprnet/model/benchmark.h does the work).
#include "command.h"
#include "pprnet/model/benchmark.h"

#include <nlohmann/json.hpp>

#include <cstdio>
#include <memory>

namespace {

struct BenchNetCli {
  pprnet::model::NetBenchOptions opts;
  bool json = false;
  bool no_reference = false, no_ops = false, no_train = false;
};

void setup(CLI::App& root) {
  auto* bench = pprnet::cli::subcommand(root, "bench", "Benchmarks that print figures");
  auto* cmd = pprnet::cli::subcommand(
      *bench, "net", "Point operators (custom vs plain torch) and network forward/backward times");
  auto cli = std::make_shared<BenchNetCli>();
  cmd->add_flag("--json", cli->json, "Print the report as JSON");
  cmd->add_option("--preset", cli->opts.presets, "Presets to time (repeatable): paper, fast, wide")
      ->capture_default_str();
  cmd->add_option("--iters", cli->opts.iters, "Timed repetitions (median reported)")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--warmup", cli->opts.warmup, "Untimed repetitions first")
      ->capture_default_str()
      ->check(pprnet::cli::thread_count());
  cmd->add_option("--train-batch", cli->opts.train_batch, "Batch of the forward+backward timing")
      ->capture_default_str()
      ->check(CLI::Range(2, 64));
  cmd->add_option("--threads", cli->opts.threads, "Torch threads (0 = default)")
      ->capture_default_str()
      ->check(pprnet::cli::thread_count());
  cmd->add_option("--classes", cli->opts.num_classes, "Number of classes of the network")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_flag("--no-reference", cli->no_reference, "Skip the plain-torch operator timings");
  cmd->add_flag("--no-ops", cli->no_ops, "Skip the per-operator timings");
  cmd->add_flag("--no-train", cli->no_train, "Skip the forward+backward timings");
  cmd->add_flag("--profile", cli->opts.profile,
                "Also record one forward and one training step with LibTorch's profiler: time "
                "by layer and by operator");
  cmd->add_option("--profile-top", cli->opts.profile_top, "Operator rows shown (the rest summed)")
      ->capture_default_str();
  cmd->callback([cli] {
    cli->opts.with_reference = !cli->no_reference;
    cli->opts.with_ops = !cli->no_ops;
    cli->opts.with_train = !cli->no_train;
    const auto report = pprnet::model::run_net_benchmark(cli->opts);
    if (cli->json)
      std::printf("%s\n", pprnet::model::to_json(report).dump(2).c_str());
    else
      std::printf("%s", pprnet::model::to_text(report).c_str());
  });
}
PPRNET_REGISTER_COMMAND(setup);

}  // namespace
