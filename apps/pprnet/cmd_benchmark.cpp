// pprnet benchmark sileane — a bunny model scored on Siléane's own piles
// (re-rendered with pprnet's sensor model), beside the published figures
// (pprnet/benchmark/sileane.h). Thin: options → library call → table.
#include "command.h"
#include "pprnet/benchmark/sileane.h"
#include "pprnet/cluster/instances.h"
#include "pprnet/cloud/point_cloud.h"
#include "pprnet/core/error.h"
#include "pprnet/infer/settings_json.h"

#include <cstdio>
#include <memory>
#include <set>
#include <sstream>

namespace {

struct Args {
  std::string data = "../shared/data", gt, mesh, poseutils, camera;
  std::string model = "models/sileane_bunny/model.ckpt", out = "work/sileane-benchmark";
  std::string crops = "empty-bin,none";
  int seeds = 3;
  uint64_t first_seed = 1;
  double strict = 0.02;
  bool no_icp = false, no_ppf = false, json = false, quiet = false, recomputed = false;
  int threads = 0;
  std::string score = "agreement";
  int64_t passes = pprnet::infer::PredictOptions().network_passes;
};

void run(const Args& a, const std::set<std::string>& given) {
  namespace bm = pprnet::benchmark;
  bm::SileaneBenchmarkOptions o;
  const bool all_given =
      !a.gt.empty() && !a.mesh.empty() && !a.poseutils.empty() && !a.camera.empty();
  if (!all_given) o.inputs = bm::sileane_inputs(a.data);
  if (!a.gt.empty()) o.inputs.gt_dir = a.gt;
  if (!a.mesh.empty()) o.inputs.mesh = a.mesh;
  if (!a.poseutils.empty()) o.inputs.poseutils = a.poseutils;
  if (!a.camera.empty()) o.inputs.camera = a.camera;
  o.model = a.model;
  o.out_dir = a.out;
  o.seeds = a.seeds;
  o.first_seed = a.first_seed;
  o.strict_factor = a.strict;
  o.icp = !a.no_icp;
  o.ppf = !a.no_ppf;
  o.input_occlusion = !a.recomputed;
  o.threads = a.threads;
  o.predict.score = pprnet::cluster::parse_instance_score(a.score);
  o.predict.network_passes = a.passes;
  // The model's own settings (MODEL_DIR/inference.json, chosen on its
  // validation heaps) as predict uses them; --score / --passes given win,
  // and the benchmark runs with and without ICP itself.
  o.predict =
      pprnet::infer::apply_model_settings_logged(a.model, o.predict, given, "benchmark", a.quiet);
  o.progress = !a.quiet;
  std::stringstream ss(a.crops);
  for (std::string item; std::getline(ss, item, ',');) {
    pprnet::data::CropSpec c;
    c.kind = pprnet::cloud::parse_crop_kind(item);
    o.crops.push_back(c);
  }
  PPRNET_CHECK(!o.crops.empty(), "benchmark sileane: --crops is empty");
  const auto rep = bm::run_sileane_benchmark(o);
  if (a.json)
    std::printf("%s\n", bm::to_json(rep).dump(2).c_str());
  else
    std::printf("%s\nreport: %s/report.json, %s/table.md (%.0f s)\n", bm::format_table(rep).c_str(),
                a.out.c_str(), a.out.c_str(), rep.wall_s);
}

void setup(CLI::App& root) {
  auto* bench = pprnet::cli::subcommand(
      root, "benchmark", "Public benchmarks: a model scored on an anchor's own scenes");
  bench->require_subcommand(1);
  auto* cmd = pprnet::cli::subcommand(
      *bench, "sileane",
      "Siléane bunny piles re-rendered with the sensor model, scored with the Siléane protocol "
      "beside the published PPF / PPR-Net / PPR-Net++ figures");
  auto a = std::make_shared<Args>();
  cmd->add_option("--data", a->data,
                  "Reference data folder (sileane-bunny-sample/, meshes/SileaneBunny.obj, "
                  "sileane-camera_params.txt)")
      ->capture_default_str();
  cmd->add_option("--gt", a->gt, "Siléane gt folder (overrides --data's)");
  cmd->add_option("--mesh", a->mesh, "Bunny mesh, metres (overrides --data's)");
  cmd->add_option("--poseutils", a->poseutils, "Bunny poseutils.json (overrides --data's)");
  cmd->add_option("--camera", a->camera, "Siléane camera_params.txt (overrides --data's)");
  cmd->add_option("--model", a->model, "Bunny model checkpoint")->capture_default_str();
  cmd->add_option("--out", a->out, "Output folder (renders, results, report.json, table.md)")
      ->capture_default_str();
  cmd->add_option("--seeds", a->seeds, "Noise seeds per pile")
      ->check(CLI::Range(1, 1000))
      ->capture_default_str();
  cmd->add_option("--first-seed", a->first_seed, "First noise seed")->capture_default_str();
  cmd->add_option("--crops", a->crops, "Crops tried, comma-separated: empty-bin, bin-box, none")
      ->capture_default_str();
  cmd->add_option("--strict", a->strict, "Strict threshold / diameter")->capture_default_str();
  cmd->add_flag("--recomputed-occlusion", a->recomputed,
                "Instances to find by the occlusion rates of our renders, not the gt files' own");
  cmd->add_flag("--no-icp", a->no_icp, "Skip the runs with ICP");
  cmd->add_flag("--no-ppf", a->no_ppf, "Skip the PPF baseline");
  cmd->add_option("--threads", a->threads, "Torch threads (0: default)")->capture_default_str();
  cmd->add_option("--score", a->score,
                  "How pprnet's detections are scored: agreement | visibility (the reference's)")
      ->check(CLI::IsMember(pprnet::cluster::instance_score_names()))
      ->capture_default_str();
  cmd->add_option("--passes", a->passes,
                  "Test-time samples of the network's points, all voting (predict --passes)")
      ->check(CLI::Range(int64_t{1}, int64_t{64}))
      ->capture_default_str();
  cmd->add_flag("--json", a->json, "Print the report as JSON");
  cmd->add_flag("--quiet", a->quiet, "No progress lines");
  cmd->callback([a, cmd] {
    std::set<std::string> given{"icp"};
    if (cmd->count("--score") > 0) given.insert("score");
    if (cmd->count("--passes") > 0) given.insert("passes");
    run(*a, given);
  });
}

PPRNET_REGISTER_COMMAND(setup);

}  // namespace
