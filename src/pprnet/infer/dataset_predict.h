// pprnet/infer/dataset_predict.h — prediction over a whole dataset folder
// (`pprnet predict --dataset DIR --out RESULTS_DIR`): one Siléane results
// file per scene, RESULTS_DIR/NAME.json for DIR/gt/NAME.json, so that
// `pprnet eval --gt DIR/gt --results RESULTS_DIR` reads them directly.
//
// Each scene's noisy depth (or depth_gt with use_ideal_depth) goes through
// Predictor::predict_depth with the dataset's camera. Background removal
// (`crop`, data/scene_crop.h): what a user has — the empty bin's capture
// (default: the dataset's per-cycle DIR/empty/ image, or one file for all
// scenes), a world-frame bin box, or nothing; the ground-truth segmentation
// only as the named oracle (oracle-segmentation, ablations).
#pragma once

#include "pprnet/data/scene_crop.h"
#include "pprnet/infer/predictor.h"

#include <cstdint>
#include <string>
#include <vector>

namespace pprnet::infer {

struct DatasetPredictOptions {
  std::string dataset_dir;
  std::string out_dir;  ///< created when absent; files written atomically
  PredictOptions predict;
  data::CropSpec crop;                ///< default: empty-bin (the dataset's captures)
  bool use_ideal_depth = false;       ///< depth_gt instead of the noisy depth
  int64_t max_scenes = -1;            ///< first N scenes (by name); < 0: all
  bool progress = true;               ///< progress line (scenes, rate, ETA)
  /// Also write OUT/NAME.png overlays (overlay.h).
  bool overlays = false;
  /// Also write OUT/NAME.points.ply: the network's input points (every
  /// pass's, camera frame) with the index of the detection each joined
  /// (property `detection`, into NAME.json's list; −1: none — dropped by
  /// the visibility threshold or in no cluster). For finding out why a part
  /// was missed: are its points in a neighbour's detection or in none?
  bool point_labels = false;
  /// With point_labels: the file also holds each point's vote, as the
  /// clustering saw it — float cx cy cz (the predicted centre, camera frame,
  /// metres), r00 … r22 (the predicted rotation, row-major, object →
  /// camera), visibility, and when the network has them int class and float
  /// confidence. Is a missed part's vote its own pose or its neighbour's?
  bool point_votes = false;
};

struct DatasetPredictReport {
  int64_t scenes = 0;
  int64_t detections = 0;
  int64_t empty_clouds = 0;  ///< scenes whose crop left no point (warned)
  PredictTimings mean;  ///< mean per-scene timings
  double wall_s = 0;
};

/// Runs the predictor on every scene; throws pprnet::Error on a bad option,
/// a folder that is not a dataset, or an unreadable scene (naming it).
DatasetPredictReport predict_dataset(const Predictor& predictor,
                                     const DatasetPredictOptions& options);

/// Where `pprnet predict` may write (the CLI calls it before any work):
/// throws pprnet::Error when `out` is a dataset folder or lies inside one of
/// a dataset's own folders (gt/, depth/, depth_gt/, segmentation/, empty/,
/// empty_gt/, rgb/, objects/ — of `dataset_dir` when given, or of any
/// folder above `out` that holds a dataset), or, for a results folder
/// (`is_folder`), when `out` already holds files and `force` is false.
void check_results_destination(const std::string& out, const std::string& dataset_dir,
                               bool is_folder, bool force);


}  // namespace pprnet::infer
