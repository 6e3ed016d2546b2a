// pprnet/infer/predict_bench.h — end-to-end prediction timings
// (`pprnet bench predict`).
//
// With a model file: that network. Without: an UNTRAINED network of the
// `preset` ("fast" by default) — the network's time does not depend on its
// weights, but clustering does (it depends on how the predicted centres
// group, and an untrained network's visibility is meaningless). So the
// report also times clustering + averaging on "perfect" predictions (the
// ground-truth labels of the same N network points: every point votes its
// instance's exact centre and rotation, visibility 1 − occlusion rate) —
// the cost with a well-trained network on that scene.
// Scenes: the given dataset's first `scenes`, or a scene set generated into
// a temporary folder (`max_instances` bricks per scene in a 0.6 × 0.4 m tote,
// the default 506×474 camera). Background removal: the segmentation (as in
// training). Each scene runs `warmup` untimed then `iters` timed times; the
// report gives medians over all timed runs.
#pragma once

#include "pprnet/data/scene_crop.h"
#include "pprnet/infer/detect.h"

#include <nlohmann/json_fwd.hpp>

#include <cstdint>
#include <string>

namespace pprnet::infer {

struct PredictBenchOptions {
  std::string model_path;  ///< "" = untrained `preset`
  std::string preset = "fast";
  std::string dataset_dir;  ///< "" = generate scenes
  int scenes = 3;
  int max_instances = 20;  ///< generated scenes: parts in the pile
  int iters = 3;
  int warmup = 1;
  int threads = 0;         ///< torch threads (0: default)
  PredictOptions predict;  ///< ICP off by default ("without refinement")
  data::CropSpec crop;     ///< the bin removal timed end to end (default: empty-bin)
  uint64_t seed = 1;
};

struct PredictBenchReport {
  std::string model;  ///< path, or "untrained <preset>"
  std::string preset;
  std::string crop;   ///< the crop timed (cloud::to_string)
  int64_t num_points = 0;
  int scenes = 0, runs = 0;
  PredictTimings median;  ///< medians over runs, ms
  double mean_detections = 0;
  double perfect_cluster_ms = 0;  ///< median, perfect predictions
  double perfect_averaging_ms = 0;
  double perfect_instances = 0;        ///< mean instances found from perfect predictions
  double load_average[3] = {0, 0, 0};  ///< /proc/loadavg at the end (1, 5, 15 min)
  int torch_threads = 0;
  int hardware_threads = 0;
};

PredictBenchReport run_predict_benchmark(const PredictBenchOptions& options);
nlohmann::json to_json(const PredictBenchReport& r);
std::string to_text(const PredictBenchReport& r);

}  // namespace pprnet::infer
