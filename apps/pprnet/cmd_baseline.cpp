// pprnet baseline ppf — the PPF (Drost) baseline over a dataset, one
// Siléane results file per scene (pprnet/baseline/run_dataset.h).
#include "command.h"
#include "crop_cli.h"
#include "pprnet/baseline/run_dataset.h"
#include "pprnet/core/error.h"

#include <cstdio>
#include <memory>

namespace {

struct BaselineCli {
  pprnet::baseline::PpfRunOptions opts;
  pprnet::cli::CropCli crop;
};

void setup(CLI::App& root) {
  auto* base = pprnet::cli::subcommand(root, "baseline", "Baseline methods");
  auto* cmd = pprnet::cli::subcommand(
      *base, "ppf", "PPF (Drost et al.) detection over a dataset, results in Siléane format");
  auto c = std::make_shared<BaselineCli>();
  cmd->add_option("--dataset", c->opts.dataset_dir, "Dataset folder")->required();
  cmd->add_option("--out", c->opts.out_dir, "Results folder (one NAME.json per scene)")->required();
  cmd->add_flag("--icp", c->opts.ppf.icp, "Refine each detection with ICP");
  cmd->add_option("--scenes", c->opts.max_scenes, "First N scenes (-1: all)")
      ->check(pprnet::cli::scenes_or_all())
      ->capture_default_str();
  cmd->add_option("--max-results", c->opts.ppf.max_results, "Detections kept per scene and class")
      ->capture_default_str();
  auto& p = c->opts.ppf;
  cmd->add_option("--hypotheses", p.hypotheses, "With --icp: hypotheses refined per class")
      ->capture_default_str();
  cmd->add_option("--icp-gate", p.icp_gate_rel, "With --icp: initial ICP gate / part diameter")
      ->capture_default_str();
  cmd->add_option("--normal-neighbours", p.normal_neighbours, "k for the scene normals")
      ->capture_default_str();
  cmd->add_option("--sampling-step", p.relative_sampling_step,
                  "Model sampling step / diameter")->capture_default_str();
  cmd->add_option("--distance-step", p.relative_distance_step,
                  "PPF distance quantisation / diameter")->capture_default_str();
  cmd->add_option("--scene-distance", p.relative_scene_distance,
                  "Scene subsampling distance / diameter")->capture_default_str();
  cmd->add_option("--scene-step", p.relative_scene_sample_step,
                  "Fraction of scene points used as reference points")->capture_default_str();
  cmd->add_option("--angles", p.num_angles, "PPF angle bins")->capture_default_str();
  pprnet::cli::add_crop_options(cmd, c->crop,
                                "empty-bin (the dataset's empty/ captures), as PPR-Net gets; "
                                "bin-box without a box: the tote of dataset.json, else "
                                "everything above the floor");
  cmd->callback([c] {
    c->opts.crop = pprnet::cli::crop_spec(c->crop, pprnet::cloud::CropKind::EmptyBin);
    const auto r = pprnet::baseline::run_ppf_on_dataset(c->opts);
    std::printf("%lld scenes, %lld detections -> %s (training %.1f s, detection %.1f s%s)\n",
                static_cast<long long>(r.scenes), static_cast<long long>(r.detections),
                c->opts.out_dir.c_str(), r.train_s, r.detect_s,
                r.used_floor_only ? ", kept everything above the floor" : "");
  });
}
PPRNET_REGISTER_COMMAND(setup);

}  // namespace
