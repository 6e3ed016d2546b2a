// pprnet/train/sample_set.h — a dataset's scenes turned into labelled point
// clouds once, cached on disk, and served to the trainer (torch-free).
//
// Preprocessing of a scene (shared with inference, pprnet/cloud/):
// depth (noisy by default, or ideal) → camera-frame points → the bin removed
// the way inference will remove it (`crop`: by default the cycle's empty-bin
// image, DIR/empty/; a share of the scenes, `uncropped_fraction`, with no crop
// at all) — what the crop leaves of bin and floor stays in the sample as
// background points (instance −1, visibility 0), so that the network learns
// to reject them → `cache_points` points chosen at random
// (repeating when short) → per-point labels (cloud/sample.h). Each epoch then
// draws `num_points` of the cached points afresh, so the network does not see
// the same subset every epoch, and the cache stays small.
//
// Cache: <cache_dir>/<scene>.pprs (cloud/sample.h format), keyed by the
// preprocessing options (a different key → a different subfolder), written
// atomically; a scene whose file exists is not preprocessed again.
//
// Several folders (`pprnet train --data A --data B`: heaps of two seeds, or
// of two pile kinds, which `generate --append` refuses to mix in one
// folder) make one set: their scenes in the order given, each folder's
// cache in <cache_dir>/<folder name>-<hash of its absolute path>/ so that
// equal scene names cannot collide; every folder must hold the same classes
// (names, order and poseutils), else one error names the folder that
// differs. A single folder keeps the flat layout above.
#pragma once

#include "pprnet/cloud/sample.h"
#include "pprnet/geometry/pose_utils.h"

#include <cstdint>
#include <string>
#include <vector>

namespace pprnet::data {
class SileaneDataset;
}

namespace pprnet::train {

struct SampleSetOptions {
  size_t num_points = 4096;    ///< points per training sample (the preset's)
  size_t cache_points = 8192;  ///< points kept per cached scene (≥ num_points)
  bool use_ideal_depth = false;  ///< train on depth_gt instead of the noisy depth
  cloud::VisibilityLabel visibility = cloud::VisibilityLabel::PointRatio;
  uint64_t seed = 0;           ///< cache subsampling seed
  int threads = 0;             ///< preprocessing threads (0: all cores)
  bool progress = true;
  /// Scenes with fewer points than this after the crop are skipped (warned).
  size_t min_points = 32;
  /// How the bin is removed: EmptyBin (the dataset's per-cycle empty-bin
  /// capture, data::SileaneDataset::read_empty_depth; a scene without one is
  /// an error), None, or OracleSegmentation (the ground-truth mask: the old
  /// behaviour, for ablations). BinBox is not offered for training.
  cloud::CropKind crop = cloud::CropKind::EmptyBin;
  /// With EmptyBin: this share of the scenes (chosen per scene from its name
  /// and the seed) is preprocessed with no crop, so that a model also works
  /// on uncropped input (pprnet predict --crop none).
  double uncropped_fraction = 0.25;
  double reference_margin = 0.002;  ///< least margin (cloud::empty_bin_crop)
  double reference_sigmas = 2.0;    ///< margin = max(least, this × measured noise)
  int reference_median_radius = 2;  ///< cloud::empty_bin_reference
  /// Tiled training (cloud/tiles.h, matching PredictOptions::tiles): each
  /// sample is drawn from a random window shaped like a tiles × tiles tiling
  /// of the cached points (cloud::random_window), so the network learns the
  /// denser view that tiled inference shows it; the points outside the
  /// window's core are input only (instance cloud::kIgnoredInstance: no
  /// loss), as their votes are dropped at inference. 1 = the whole scene.
  /// Applied per sample (not cached); cache_points must then hold
  /// num_points within a window (≈ 1/tiles² + its margins of them).
  int tiles = 1;
  /// Metres a tile's core is grown by; 0 = half the largest class diameter
  /// (10 × poseutils distance_threshold), as inference's default.
  double tile_margin = 0;
  /// > 0: estimate each point's normal from this many neighbours on the
  /// whole cropped cloud before the cache's resampling (cloud/normals.h; the
  /// network's point_features "normals", NetConfig::normal_neighbours).
  /// Part of the cache key ("…-normals64").
  size_t normal_neighbours = 0;
  /// Only scenes whose ground truth holds at least this many instances
  /// (0: all). A drop cycle records its bin from one part to full; the
  /// near-empty states score near 1 already (docs/evaluation.md, "The AP
  /// by scene size"), so training on the fuller ones spends the steps where
  /// a robot picks. Counted from the ground-truth file (every instance in
  /// the bin, hidden or not); not part of the cache key (a scene's sample
  /// does not depend on it).
  int min_instances = 0;
};

/// One dataset folder, preprocessed.
class SampleSet {
 public:
  /// Opens the dataset (data::SileaneDataset) and preprocesses every scene
  /// not yet in `cache_dir`. Throws pprnet::Error when the folder is not a
  /// dataset or holds no usable scene.
  SampleSet(const std::string& dataset_dir, const std::string& cache_dir,
            const SampleSetOptions& opts);
  /// Several folders as one set (see the file comment); at least one, none
  /// twice.
  SampleSet(const std::vector<std::string>& dataset_dirs, const std::string& cache_dir,
            const SampleSetOptions& opts);

  size_t size() const { return files_.size(); }
  const std::string& scene(size_t i) const { return scenes_[i]; }
  int num_classes() const { return num_classes_; }
  /// The options' cache folder (each folder's subfolder in it with several).
  const std::string& cache_dir() const { return cache_dir_; }
  /// The dataset folder sample i comes from (an index into the folders given).
  size_t folder_of(size_t i) const { return folder_[i]; }
  /// poseutils of each class, read from the dataset.
  const std::vector<PoseUtils>& poseutils() const { return poseutils_; }
  const std::vector<std::string>& class_names() const { return class_names_; }
  /// The tile margin in use (SampleSetOptions::tile_margin, resolved).
  double tile_margin() const { return tile_margin_; }

  /// Sample i with `num_points` points drawn from the cached ones
  /// (deterministic in `seed`), augmented when `augment` is not null.
  cloud::Sample get(size_t i, uint64_t seed, const cloud::AugmentOptions* augment) const;

  /// The cache subfolder name for these options ("pprs-v1-p8192-noisy-ratio-s0").
  static std::string cache_key(const SampleSetOptions& opts);

 private:
  // Preprocesses folder `folder`'s scenes into cache folder `dir`.
  void add_folder(const data::SileaneDataset& ds, const std::string& dataset_dir,
                  const std::string& dir, size_t folder);

  SampleSetOptions opts_;
  std::string cache_dir_;
  std::vector<std::string> scenes_, files_;
  std::vector<size_t> folder_;
  std::vector<PoseUtils> poseutils_;
  std::vector<std::string> class_names_;
  int num_classes_ = 1;
  double tile_margin_ = 0;
};

/// True when scene `scene` is one of the uncropped share (see
/// SampleSetOptions::uncropped_fraction): a hash of the name and the seed,
/// so the choice does not depend on the order or number of scenes.
bool scene_is_uncropped(const std::string& scene, uint64_t seed, double fraction);

/// Picks `n` of the sample's points (deterministic in `seed`; repeats when
/// the sample has fewer).
cloud::Sample subsample(const cloud::Sample& s, size_t n, uint64_t seed);
/// The sample's points `idx` (in that order, repeats allowed); pprnet::Error
/// for an index outside it.
cloud::Sample subsample_indices(const cloud::Sample& s, const std::vector<int32_t>& idx);

}  // namespace pprnet::train
