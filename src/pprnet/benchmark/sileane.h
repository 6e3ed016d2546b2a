// pprnet/benchmark/sileane.h — the Siléane bunny benchmark
// (`pprnet benchmark sileane`): a model scored on Siléane's own piles, beside
// the published figures.
//
// Siléane's depth images are not distributed with pprnet; its ground truth
// is (a user path, e.g. ../shared/data/sileane-bunny-sample/gt: 11 piles of
// 70–80 bunnies). The benchmark
//   1. re-renders every pile with Siléane's camera, a floor at world z = 0
//      (their ideal depth has one everywhere; their bin walls are not
//      published) and pprnet's structured-light sensor model, once per noise
//      seed: scene "s<SEED>_<pile>" (data/render_gt.h), plus the backdrop's
//      own capture (empty/empty.PNG: what a user photographs before filling
//      the bin);
//   2. runs the model on every render with each crop a user can have (the
//      empty bin's capture, or nothing; never the ground-truth mask), without
//      and with ICP;
//   3. runs the PPF baseline (OpenCV surface_matching) on the same renders
//      with the first crop, without and with ICP;
//   4. scores everything with the Siléane protocol (occlusion ≤ 0.5, no
//      result limit) at the threshold of the poseutils (0.1 × the bunny's
//      diameter) and at a strict one (default 0.02 × diameter), pooled over
//      all renders and per seed.
// What differs from the papers' figures: they score detections on
// Siléane's own depth renders (their sensor simulation, their bin); we score
// on our re-render of their poses. The poses, the object and the protocol
// are theirs.
//
// Usage:
//   benchmark::SileaneBenchmarkOptions o;
//   o.inputs = benchmark::sileane_inputs("../shared/data");
//   o.model = "models/sileane_bunny/model.ckpt";
//   o.out_dir = "work/sileane-benchmark";
//   const auto report = benchmark::run_sileane_benchmark(o);
//   std::puts(benchmark::format_table(report).c_str());
#pragma once

#include "pprnet/data/scene_crop.h"
#include "pprnet/eval/evaluation.h"
#include "pprnet/infer/detect.h"

#include <nlohmann/json.hpp>

#include <cstdint>
#include <string>
#include <vector>

namespace pprnet::benchmark {

/// A published bunny AP on Siléane (occlusion ≤ 0.5).
struct PublishedFigure {
  std::string method;
  double ap = 0;
  double threshold_factor = 0.1;  ///< distance threshold / diameter
  std::string source;
};
/// PPF 0.29, PPR-Net 0.82, PPR-Net + ICP 0.89, PPR-Net++ 0.99 (threshold
/// 0.1 × diameter; PPR-Net++ journal paper, Table II), and PPR-Net 0.931 at
/// 0.02 × diameter on synthetic IPA bunnies (same paper; another data set).
const std::vector<PublishedFigure>& published_sileane_bunny();

/// Where the Siléane inputs are.
struct SileaneInputs {
  std::string gt_dir;     ///< gt/*.json: the piles (the test set; never train on them)
  std::string mesh;       ///< SileaneBunny.obj (metres)
  std::string poseutils;  ///< the bunny's poseutils.json (Λ, G, frame, threshold)
  std::string camera;     ///< Siléane's camera_params.txt
};
/// The inputs inside a folder laid out as pprnet's reference data:
/// sileane-bunny-sample/{gt/,poseutils.json}, meshes/SileaneBunny.obj,
/// sileane-camera_params.txt. Throws pprnet::Error naming what is missing.
SileaneInputs sileane_inputs(const std::string& data_dir);

struct SileaneBenchmarkOptions {
  SileaneInputs inputs;
  std::string model;    ///< checkpoint of a bunny model
  std::string out_dir;  ///< renders (OUT/scenes), results, report.json, table.md
  int seeds = 3;        ///< noise seeds per pile (≥ 1)
  uint64_t first_seed = 1;
  /// Crops tried with the model (default: empty-bin, none). The
  /// oracle-segmentation crop is refused: no user has it.
  std::vector<data::CropSpec> crops;
  bool icp = true;              ///< also every crop with ICP
  bool ppf = true;              ///< the PPF baseline (plain and + ICP) with the first crop
  double strict_factor = 0.02;  ///< strict threshold / diameter (> 0)
  /// Which instances are to be found (occlusion ≤ 0.5): by the occlusion
  /// rates of the input gt files (Siléane's own, default: their protocol on
  /// their ground truth) or by the rates our renderer recomputes (false;
  /// ours run ≈ 0.05 lower, docs/rendering.md).
  bool input_occlusion = true;
  infer::PredictOptions predict;
  int threads = 0;  ///< torch threads (0: LibTorch's default)
  bool progress = true;
};

/// One method's scores.
struct MethodScore {
  std::string method;  ///< e.g. "pprnet", "pprnet + ICP", "PPF", "PPF + ICP"
  std::string crop;
  double ap = 0;                    ///< pooled over every render, threshold of the poseutils
  double ap_strict = 0;             ///< pooled, strict threshold
  std::vector<double> ap_per_seed;  ///< threshold of the poseutils
  double ms_per_scene = 0;          ///< mean wall time per scene (end to end)
  int64_t detections = 0;
  std::string results_dir;
};

struct SileaneBenchmarkReport {
  std::string model;
  std::string score;  ///< how pprnet's detections were scored (cluster::InstanceScore)
  int64_t network_passes = 1;  ///< test-time samples (infer::PredictOptions::network_passes)
  int piles = 0, seeds = 0, scenes = 0;
  int to_find = 0;              ///< instances with occlusion ≤ 0.5, over every render
  bool input_occlusion = true;  ///< rates of the input gt files (else recomputed)
  double threshold = 0, strict_threshold = 0;  ///< metres
  std::vector<MethodScore> rows;
  double wall_s = 0;
};

/// Runs the whole benchmark (see the header comment). Renders are reused
/// when OUT/scenes already holds this seed set; results are recomputed.
/// Throws pprnet::Error (missing inputs, a bad option, a model that is not
/// one-class, …).
SileaneBenchmarkReport run_sileane_benchmark(const SileaneBenchmarkOptions& options);

/// Scores one results set: pooled AP at the poseutils' threshold and at
/// `strict_threshold` (metres), and the AP of the scenes of each name
/// prefix in `seed_prefixes` (e.g. "s1_"). Scenes not matching any prefix
/// count in the pooled figures only.
MethodScore score_results(const std::vector<eval::SceneInput>& scenes, const PoseUtils& pu,
                          double strict_threshold, const std::vector<std::string>& seed_prefixes);

/// The table: our rows (AP at 0.1 d and at the strict threshold, spread over
/// seeds, ms per scene) and the published figures beside them (Markdown).
std::string format_table(const SileaneBenchmarkReport& report);
nlohmann::json to_json(const SileaneBenchmarkReport& report);

}  // namespace pprnet::benchmark
