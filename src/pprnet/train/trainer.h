// pprnet/train/trainer.h — training PPR-Net on a Siléane-layout dataset.
//
//   train::TrainOptions o;
//   o.data_dirs = {"bins/nuts"}; o.out_dir = "runs/nuts"; o.preset = "fast";
//   train::TrainReport r = train::train(o);
//
// The run folder (out_dir) gets:
//   last.ckpt      every `checkpoint_every` steps and at each epoch's end
//                  (model, optimiser state, step, epoch; atomic)
//   best.ckpt      the checkpoint with the lowest validation loss (training
//                  loss when there is no validation set)
//   metrics.jsonl  one JSON object per logged step and per epoch
//   curve.png      the training curve (loss against step), redrawn each epoch
//   options.json   the options the run started with
//   cache/         preprocessed samples (unless cache_dir says otherwise)
// A checkpoint's meta carries the classes (names and poseutils), so a model
// file is all inference needs.
//
// Schedules (SPEC §2.7, the reference's defaults): Adam, lr = lr0 ·
// decay^⌊epoch/decay_epochs⌋ (floor lr_min); BN momentum = bn0 ·
// bn_decay^⌊epoch/decay_epochs⌋ (floor bn_min, PyTorch convention).
//
// Batches: each step takes `batch` samples per process from a permutation of
// the scenes seeded by (seed, epoch); rank r of W takes the r-th slice of
// the step's global batch of W·batch. The loss of a batch is the mean of the
// per-sample losses (each normalised by its own Σ visibility), so the
// data-parallel mean of the ranks' gradients is exactly the gradient of the
// global batch (docs/training.md).
//
// Resume: with `resume`, training continues from last.ckpt at the step it
// was saved (the permutation and each sample's augmentation are functions of
// (seed, epoch, position), so the data order is the one the run would have
// had); a killed run loses at most `checkpoint_every` steps. Any checkpoint
// resumes, also one written before the first epoch ended (its best loss is
// still +inf, stored as null). The checkpoint's preset, network
// configuration and seed must be the run's: another --preset, config
// override or seed is refused, naming both. Stale temporary files of an
// interrupted write (.NAME.tmpXXXXXX) are removed at the start.
#pragma once

#include "pprnet/cloud/sample.h"
#include "pprnet/train/distributed.h"
#include "pprnet/train/sample_set.h"

#include <nlohmann/json.hpp>

#include <functional>
#include <optional>
#include <string>
#include <vector>

namespace pprnet::train {

struct TrainOptions {
  /// Training dataset folders (Siléane layout), one set (SampleSet: the same
  /// classes in each; each folder cached apart).
  std::vector<std::string> data_dirs;
  std::string val_dir;          ///< validation dataset ("" = none)
  std::string out_dir;          ///< the run folder
  std::string cache_dir;        ///< preprocessed samples ("" = out_dir/cache)
  /// "fast" | "wide" | "paper"; "" = "fast" for a new run, the checkpoint's on
  /// resume. A resume with another preset than the checkpoint's is refused.
  std::string preset;
  /// Network configuration as JSON (model::NetConfig) overriding the preset
  /// (tests, experiments); its num_classes is set from the data.
  nlohmann::json config_override;
  /// The rotation head's output (model::NetConfig::rotation_output: "euler",
  /// "6d", "quat"); "" = the preset's / checkpoint's. Set on a resume or with
  /// init_from, it must be the checkpoint's (the head's width differs).
  std::string rotation_output;
  /// Points per cloud the network trains on (NetConfig::npoints; saved in
  /// the checkpoint, so predict uses it by default); 0 = the preset's /
  /// checkpoint's. The weights do not depend on it: with init_from it may
  /// differ from the checkpoint's; on a resume it must be the run's.
  int64_t num_points = 0;
  /// Add the PPR-Net++ confidence head (model::NetConfig::confidence_head,
  /// model::kConfidenceHeadWidths) to a new network, or to one started from
  /// init_from without it (the rest of its weights carry over, the head
  /// starts fresh). A resume keeps the run's network; asking for the head
  /// on a run without it is refused.
  bool confidence_head = false;
  /// Per-point input features (model::NetConfig::point_features: "" none,
  /// "normals"). For a new network, or added to an init_from network
  /// without any (its input layers grow by zero columns: it starts as that
  /// network). A resume keeps the run's; asking for others is refused, as is
  /// dropping an init_from network's features. The samples then carry
  /// normals (SampleSetOptions::normals, their own cache folder).
  std::string point_features;
  int epochs = 250;             ///< reference 250
  int batch = 8;                ///< samples per step and process (reference 8)
  double lr = 1e-3;
  double lr_decay = 0.7;
  int decay_epochs = 80;
  double lr_min = 1e-6;
  double bn_momentum = 0.5;
  double bn_decay = 0.5;
  double bn_min = 0.001;
  bool resume = false;
  /// Start from the weights of this checkpoint (its network configuration;
  /// the class count must match the data) with a fresh optimiser and
  /// schedule — fine-tuning a model on new data. Ignored when resuming.
  std::string init_from;
  int64_t checkpoint_every = 100;  ///< steps between last.ckpt writes
  int64_t log_every = 10;          ///< steps between metrics lines
  int64_t max_steps = -1;          ///< stop after this global step (−1: run all epochs)
  int workers = 2;                 ///< loader threads
  uint64_t seed = 0;
  bool progress = true;
  SampleSetOptions samples;        ///< num_points is set from the network's npoints
  cloud::AugmentOptions augment;   ///< training only
  bool augment_enabled = true;
  /// Loss weights (model::LossOptions): translation, rotation, visibility, semantic.
  double w_translation = 200, w_rotation = 200, w_visibility = 50, w_semantic = 1;
  /// The confidence term's weight (model::LossOptions::confidence_weight).
  double w_confidence = 1;
  /// Class balance α (model::LossOptions::class_balance): 0 = the paper.
  double class_balance = 0;
  /// Size normalisation β (model::LossOptions::size_norm): 0 = the paper;
  /// the class sizes are the dataset's pass thresholds (poseutils).
  double size_norm = 0;
  /// Visibility power γ (model::LossOptions::visibility_power): 1 = the paper.
  double visibility_power = 1;
  DistributedOptions distributed;
  /// Test seam: called after each optimiser step with the global step;
  /// throwing from it stops training at once, as a kill would (no checkpoint).
  std::function<void(int64_t step)> after_step;
};

/// Wall time of this session's steps by part, milliseconds summed over
/// `steps` (forward includes the loss; loader = waiting for the batch).
struct StepSplit {
  int64_t steps = 0;
  double loader_ms = 0, forward_ms = 0, backward_ms = 0, allreduce_ms = 0, optimizer_ms = 0;
};

struct TrainReport {
  int64_t steps = 0;              ///< global steps at the end
  int64_t start_step = 0;         ///< 0, or the step resumed from
  int epochs_completed = 0;
  double last_train_loss = 0;     ///< mean loss of the last epoch (or partial epoch)
  double best_loss = 0;           ///< the best checkpoint's (validation or training) loss
  double samples_per_s = 0;       ///< training throughput of this process
  double wall_s = 0;
  StepSplit split;  ///< also the last line of metrics.jsonl ("kind": "timing")
  std::string last_checkpoint, best_checkpoint;
};

/// Trains; throws pprnet::Error on bad options, data that cannot be read, a
/// run folder that already holds a training without `resume`, or a loss
/// that is not finite (naming the step; last.ckpt is left as it was).
TrainReport train(const TrainOptions& opts);

/// Learning rate and BN momentum of an epoch under the options' schedules.
double learning_rate_at(const TrainOptions& o, int epoch);
double bn_momentum_at(const TrainOptions& o, int epoch);

}  // namespace pprnet::train
