// pprnet/data/generate_bench.h — how fast datasets are generated (the
// figures `pprnet bench generate` prints): the whole pipeline (physics,
// rendering, noise, writing) on piles of `instances` parts, and one depth
// image with per-instance visibility rendered on its own.
#pragma once

#include "pprnet/io/camera_io.h"
#include "pprnet/render/sensor_model.h"

#include <cstdint>
#include <string>

namespace pprnet::data {

struct GenerateBenchOptions {
  std::string part = "hex_nut";      ///< library part of the piles
  int instances = 30;                ///< K: instances per cycle (the last scene has K)
  int64_t scenes = 30;               ///< scenes generated (cycles of K)
  int render_repeats = 20;           ///< renders of the K-instance scene timed on their own
  int threads = 0;                   ///< generation workers (0: all cores)
  Camera camera = default_camera();  ///< 506×474
  uint64_t seed = 1;
  /// The noisy depth's sensor model (generation's default: structured light).
  render::SensorModelOptions sensor = render::structured_light_sensor();
  bool noise = true;
  std::string work_dir;  ///< where the dataset is written (empty: a temporary folder, removed)
  /// Bulk piles (GenerateOptions::pile_mode = kBulk: tote sized to the part,
  /// camera re-placed above it) of `bulk_instances` parts: `bulk_scenes`
  /// scenes (0: not measured).
  int bulk_instances = 80;
  int64_t bulk_scenes = 80;
};

struct GenerateBenchResult {
  std::string part;
  int width = 0, height = 0, instances = 0, threads = 0;
  int64_t scenes = 0;
  double wall_s = 0;        ///< whole generate_dataset run
  double scenes_per_s = 0;  ///< scenes / wall_s
  /// Per scene, summed over workers (wall-clock of each stage).
  double physics_ms_per_scene = 0, render_ms_per_scene = 0, noise_ms_per_scene = 0,
         write_ms_per_scene = 0;
  double shadow_ms_per_scene = 0;  ///< structured-light shadow rays (Renderer::lit_mask)
  /// One render of the last scene (K instances): depth + segmentation +
  /// per-instance visibility (occlusion rates), all cores; median of repeats.
  double render_ms = 0;
  double render_depth_only_ms = 0;  ///< the same without occlusion rates
  double noise_ms = 0;              ///< the sensor model on that image (lit mask given), median
  double shadow_ms = 0;             ///< its shadow rays (Renderer::lit_mask), median
  int render_scene_instances = 0;   ///< instances in that scene (after settling)
  /// The bulk run (zeros when bulk_scenes = 0): same fields as above.
  int bulk_instances = 0;
  int64_t bulk_scenes = 0;
  double bulk_wall_s = 0, bulk_scenes_per_s = 0;
  double bulk_physics_ms_per_scene = 0, bulk_render_ms_per_scene = 0, bulk_noise_ms_per_scene = 0,
         bulk_write_ms_per_scene = 0;
};

/// Runs the benchmark; throws pprnet::Error on bad options.
GenerateBenchResult bench_generate(const GenerateBenchOptions& opt);

}  // namespace pprnet::data
