// pprnet/baseline/run_dataset.h — the PPF baseline over a dataset folder
// (`pprnet baseline ppf --dataset DIR --out RESULTS_DIR`): one Siléane
// results file per scene (RESULTS_DIR/NAME.json for DIR/gt/NAME.json), read
// directly by `pprnet eval`.
//
// Per scene: the noisy depth (DIR/depth/NAME.PNG) → camera-frame points →
// background removed by the crop PPR-Net gets in the same comparison
// (`crop`, data/scene_crop.h; default empty-bin), never the ground truth
// unless asked for by name (oracle-segmentation, ablations). With
// crop bin-box and no box given, the box is
//   - for a dataset written by pprnet (DIR/dataset.json with
//     options.pile.tote): the tote's inner volume shrunk by `wall_margin`
//     from every wall, from `floor_margin` above the floor (z = 0) up to
//     `height_above_floor`, else
//   - everything `floor_margin` above the world floor z = 0 (Siléane's own
//     scenes: floor near z = 0).
// Then one PpfDetector per class (trained once from DIR/objects/<name>/
// mesh.ply, or DIR/mesh.ply for a single-class dataset; seconds per class)
// detects in every scene; detections of every class are written together,
// each with its "class" (class id = position in the manifest's classes).
#pragma once

#include "pprnet/baseline/ppf.h"
#include "pprnet/data/scene_crop.h"

#include <Eigen/Geometry>

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace pprnet::baseline {

struct PpfRunOptions {
  std::string dataset_dir;
  std::string out_dir;                           ///< created when absent; files written atomically
  PpfOptions ppf;                                ///< ppf.icp, ppf.max_results, ...
  int64_t max_scenes = -1;                       ///< first N scenes by name; < 0: all
  /// The crop (kind, empty-bin file and margin, box). For bin-box with an
  /// empty box, the box comes from the tote (see above).
  data::CropSpec crop;
  double wall_margin = 0.01;                     ///< metres kept away from the tote walls
  double floor_margin = 0.005;                   ///< metres above the floor
  double height_above_floor = 1.0;               ///< top of the kept region, metres above the floor
  bool progress = true;
};

struct PpfRunReport {
  int64_t scenes = 0;
  int64_t detections = 0;
  double train_s = 0;             ///< model tables, all classes
  double detect_s = 0;            ///< summed over scenes
  Eigen::AlignedBox3d box_world;  ///< bin-box: the region kept (world frame)
  bool used_floor_only = false;   ///< bin-box, no tote known: only the floor cut
};

/// Runs the baseline; throws pprnet::Error naming the file at fault.
PpfRunReport run_ppf_on_dataset(const PpfRunOptions& options);

}  // namespace pprnet::baseline
