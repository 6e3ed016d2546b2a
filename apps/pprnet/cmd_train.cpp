// pprnet train — train PPR-Net on a Siléane-layout dataset (src/pprnet/train/trainer.h).
#include "command.h"
#include "pprnet/core/progress.h"
#include "pprnet/model/net_config.h"
#include "pprnet/train/trainer.h"

#include <fmt/format.h>

#include <cstdio>
#include <memory>

namespace {

void setup(CLI::App& root) {
  auto* cmd = pprnet::cli::subcommand(root, "train", "Train PPR-Net on a dataset (Siléane layout)");
  auto o = std::make_shared<pprnet::train::TrainOptions>();
  auto crop = std::make_shared<std::string>(pprnet::cloud::to_string(o->samples.crop));
  cmd->add_option("--data", o->data_dirs,
                  "Training dataset folder; repeat for several (the same classes in each), "
                  "e.g. heaps of two seeds")
      ->required();
  cmd->add_option("--val", o->val_dir, "Validation dataset folder (validation loss each epoch)");
  cmd->add_option("--out", o->out_dir, "Run folder (checkpoints, metrics, curve)")->required();
  cmd->add_option("--preset", o->preset,
                  "Network preset: fast (the default), wide (fast with every layer twice as "
                  "wide) or paper (SPEC); with --resume the checkpoint's, and another "
                  "one is refused")
      ->check(CLI::IsMember(pprnet::model::preset_names()));
  cmd->add_option("--rotation", o->rotation_output,
                  "Rotation output of a new network: euler (the paper's, default), 6d or quat "
                  "(docs/model.md, the ablation)")
      ->check(CLI::IsMember(pprnet::model::rotation_output_names()));
  cmd->add_option("--point-features", o->point_features,
                  "Per-point input features: normals (each point's surface normal, estimated on "
                  "the whole cropped cloud; docs/model.md). With --init-from a network without "
                  "them grows its input layers by zero columns")
      ->check(CLI::IsMember(pprnet::model::point_feature_names()));
  cmd->add_option("--num-points", o->num_points,
                  "Points per cloud (default: the preset's, or the --init-from/--resume "
                  "checkpoint's); saved in the checkpoint")
      ->check(CLI::Range(int64_t{16}, pprnet::cli::kMaxPoints));
  cmd->add_option("--epochs", o->epochs, "Epochs")
      ->check(CLI::Range(1, 100000))
      ->capture_default_str();
  cmd->add_option("--batch", o->batch, "Samples per step and process")
      ->check(CLI::Range(1, 4096))
      ->capture_default_str();
  cmd->add_option("--lr", o->lr, "Initial learning rate (Adam)")->capture_default_str();
  cmd->add_option("--lr-decay", o->lr_decay, "Learning-rate factor every --decay-epochs")
      ->capture_default_str();
  cmd->add_option("--decay-epochs", o->decay_epochs, "Epochs between decays (0: no decay)")
      ->check(CLI::Range(0, 100000))
      ->capture_default_str();
  cmd->add_flag("--resume", o->resume, "Continue the run in --out from its last.ckpt");
  cmd->add_option("--init-from", o->init_from,
                  "Start from this checkpoint's weights (fine-tuning; fresh optimiser)");
  cmd->add_option("--crop", *crop,
                  "How the bin is removed: empty-bin (the dataset's empty/ captures) | none | "
                  "oracle-segmentation (ground truth, ablations)")
      ->capture_default_str();
  cmd->add_option("--uncropped-fraction", o->samples.uncropped_fraction,
                  "With --crop empty-bin: share of the scenes left uncropped")
      ->capture_default_str();
  cmd->add_option("--empty-bin-margin", o->samples.reference_margin,
                  "empty-bin: least margin (m) by which a kept pixel is nearer than the empty bin")
      ->capture_default_str();
  cmd->add_option("--empty-bin-sigmas", o->samples.reference_sigmas,
                  "empty-bin: margin = max(least, this x the noise measured on the capture)")
      ->capture_default_str();
  cmd->add_option("--checkpoint-every", o->checkpoint_every, "Steps between last.ckpt writes")
      ->check(CLI::Range(int64_t{1}, int64_t{1} << 40))
      ->capture_default_str();
  cmd->add_option("--max-steps", o->max_steps, "Stop after this many steps (-1: all epochs)")
      ->check(CLI::Range(int64_t{-1}, int64_t{1} << 40))
      ->capture_default_str();
  cmd->add_option("--cache", o->cache_dir, "Folder of preprocessed samples (default RUN/cache)");
  cmd->add_option("--cache-points", o->samples.cache_points,
                  "Points kept per preprocessed scene (each epoch draws the preset's count)")
      ->check(CLI::Range(int64_t{1}, pprnet::cli::kMaxPoints * 4))
      ->capture_default_str();
  pprnet::cli::add_tile_options(cmd, o->samples.tiles, o->samples.tile_margin,
                                "Tiled training: draw each sample from a random window of the size an NxN "
                                "tiling gives (for `predict --tiles N`; raise --cache-points to match)");
  cmd->add_option("--min-instances", o->samples.min_instances,
                  "Train only on scenes of at least this many parts (0: all): the fuller bins "
                  "of each drop cycle (the validation loss stays on every scene)")
      ->check(CLI::Range(0, 1 << 20))
      ->capture_default_str();
  cmd->add_flag("--ideal-depth", o->samples.use_ideal_depth, "Train on depth_gt (no sensor noise)");
  cmd->add_option("--workers", o->workers, "Data loader threads")
      ->check(CLI::Range(1, pprnet::cli::kMaxThreads))
      ->capture_default_str();
  cmd->add_option("--seed", o->seed, "Seed (data order, augmentation, initial weights)")
      ->check(pprnet::cli::seed_check())
      ->capture_default_str();
  cmd->add_flag("!--no-augment", o->augment_enabled, "Disable augmentation");
  cmd->add_option("--rotate-max", o->augment.rotate_z_max_deg,
                  "Augmentation: scene rotation about the camera axis, ±degrees")
      ->capture_default_str();
  cmd->add_option("--jitter", o->augment.jitter_sigma, "Augmentation: point jitter sigma (m)")
      ->capture_default_str();
  cmd->add_option("--dropout", o->augment.dropout_max, "Augmentation: max point dropout fraction")
      ->capture_default_str();
  cmd->add_option("--depth-noise", o->augment.depth_noise_sigma,
                  "Augmentation: noise along the viewing ray (m)")
      ->capture_default_str();
  cmd->add_option("--w-translation", o->w_translation, "Loss weight")->capture_default_str();
  cmd->add_option("--w-rotation", o->w_rotation, "Loss weight")->capture_default_str();
  cmd->add_option("--w-visibility", o->w_visibility, "Loss weight")->capture_default_str();
  cmd->add_option("--w-semantic", o->w_semantic, "Loss weight")->capture_default_str();
  cmd->add_option("--w-confidence", o->w_confidence, "Loss weight (with --confidence-head)")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  cmd->add_flag("--confidence-head", o->confidence_head,
                "Add the PPR-Net++ confidence head (which points' votes are good; predict "
                "--confidence-select uses it); with --init-from it starts fresh on the given "
                "weights");
  cmd->add_option("--class-balance", o->class_balance,
                  "Class balance α in [0, 1]: weigh each point by (mean class count / its "
                  "class's count in the batch)^α, so that small parts of a mixed bin count "
                  "(0 = the paper)")
      ->check(CLI::Range(0.0, 1.0))
      ->capture_default_str();
  cmd->add_option("--visibility-power", o->visibility_power,
                  "Visibility power γ in [-1, 2]: the pose terms weigh a point by its visibility "
                  "label^γ (1 = the paper: a half-hidden part counts a quarter; 0 = every part "
                  "point alike; < 0 = hidden parts' points more, the label floored at 0.05)")
      ->check(CLI::Range(-1.0, 2.0))
      ->capture_default_str();
  cmd->add_option("--size-norm", o->size_norm,
                  "Size normalisation β in [0, 1]: weigh each point's pose errors by (mean "
                  "class threshold / its class's threshold)^β, so that a small part's "
                  "millimetres count as much as its pass threshold says (0 = the paper)")
      ->check(CLI::Range(0.0, 1.0))
      ->capture_default_str();
  cmd->add_option("--world-size", o->distributed.world_size, "Data-parallel processes")
      ->check(CLI::Range(1, 1024))
      ->capture_default_str();
  cmd->add_option("--rank", o->distributed.rank, "This process's rank")
      ->check(CLI::Range(0, 1023))
      ->capture_default_str();
  cmd->add_option("--master", o->distributed.master, "HOST:PORT of rank 0's rendezvous store")
      ->capture_default_str();
  cmd->callback([o, crop] {
    o->samples.crop = pprnet::cloud::parse_crop_kind(*crop);
    const auto r = pprnet::train::train(*o);
    if (o->distributed.rank != 0) return;
    std::printf("trained %lld steps (from %lld) in %s, %.2f samples/s per process\n",
                static_cast<long long>(r.steps), static_cast<long long>(r.start_step),
                pprnet::format_duration(r.wall_s).c_str(), r.samples_per_s);
    std::printf("last checkpoint: %s\nbest checkpoint: %s (loss %.5f)\n", r.last_checkpoint.c_str(),
                r.best_checkpoint.c_str(), r.best_loss);
  });
}

PPRNET_REGISTER_COMMAND(setup);

}  // namespace
