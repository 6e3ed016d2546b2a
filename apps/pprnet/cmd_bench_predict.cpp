// pprnet bench predict — end-to-end prediction timings per step
// (pprnet/infer/predict_bench.h does the work).
#include "command.h"
#include "crop_cli.h"
#include "pprnet/infer/predict_bench.h"
#include "pprnet/infer/settings_json.h"

#include <nlohmann/json.hpp>

#include <cstdio>
#include <memory>

namespace {

struct BenchPredictCli {
  pprnet::infer::PredictBenchOptions opts;
  pprnet::cli::CropCli crop;
  bool json = false;
};

void setup(CLI::App& root) {
  auto* bench = pprnet::cli::subcommand(root, "bench", "Benchmarks that print figures");
  auto* cmd = pprnet::cli::subcommand(
      *bench, "predict",
      "Prediction timings per step (preprocess, network, cluster, averaging, refine, pick)");
  auto c = std::make_shared<BenchPredictCli>();
  cmd->add_option("--model", c->opts.model_path,
                  "Model checkpoint (default: an untrained network of --preset; network times "
                  "do not depend on weights, clustering does)");
  cmd->add_option("--preset", c->opts.preset, "Preset of the untrained network")
      ->capture_default_str();
  cmd->add_option("--dataset", c->opts.dataset_dir, "Scenes to run on (default: generated)");
  cmd->add_option("--scenes", c->opts.scenes, "Scenes")
      ->capture_default_str()
      ->check(pprnet::cli::scene_count());
  cmd->add_option("--instances", c->opts.max_instances, "Parts per generated scene")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--iters", c->opts.iters, "Timed runs per scene")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--warmup", c->opts.warmup, "Untimed runs per scene first")
      ->capture_default_str();
  cmd->add_option("--threads", c->opts.threads, "Torch threads (0: default)")
      ->check(pprnet::cli::thread_count())
      ->capture_default_str();
  cmd->add_flag("--icp", c->opts.predict.icp, "Include ICP refinement");
  cmd->add_flag("--json", c->json, "Print one JSON object");
  pprnet::cli::add_crop_options(cmd, c->crop, "empty-bin (the dataset's empty/ captures)");
  cmd->callback([c] {
    c->opts.crop = pprnet::cli::crop_spec(c->crop, pprnet::cloud::CropKind::EmptyBin);
    // A trained model runs with its own settings (MODEL_DIR/inference.json)
    // as predict and serve do: the figures are the ones a user gets.
    if (!c->opts.model_path.empty())
      c->opts.predict = pprnet::infer::apply_model_settings_logged(
          c->opts.model_path, c->opts.predict, {"icp"}, "bench predict", c->json);
    const auto r = pprnet::infer::run_predict_benchmark(c->opts);
    if (c->json)
      std::printf("%s\n", pprnet::infer::to_json(r).dump(2).c_str());
    else
      std::printf("%s", pprnet::infer::to_text(r).c_str());
  });
}
PPRNET_REGISTER_COMMAND(setup);

}  // namespace
