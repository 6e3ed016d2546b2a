// pprnet/data/render_gt.h — render a scene from given poses (a ground-truth
// file) into a Siléane-layout dataset folder: the same outputs as
// generate_dataset (ideal and noisy depth, segmentation, gt with occlusion
// rates recomputed), e.g. to re-render Siléane's own ground truth.
//
// Usage:
//   data::RenderGtOptions o;
//   o.gt_file = "gt/bunny_3_070.json";
//   data::ObjectSpec bunny = data::ObjectSpec::mesh("SileaneBunny.obj");
//   bunny.poseutils_file = "poseutils.json";  // poses refer to the mesh file's frame
//   o.objects = {bunny};
//   o.camera = io::read_camera_params("camera_params.txt");
//   o.out_dir = "rerendered";
//   data::render_gt_scene(o);
#pragma once

#include "pprnet/data/dataset.h"
#include "pprnet/data/object_source.h"
#include "pprnet/io/camera_io.h"
#include "pprnet/render/sensor_model.h"
#include "pprnet/sim/pile.h"

#include <optional>
#include <string>
#include <vector>

namespace pprnet::data {

/// What else is in the scene besides the instances.
enum class Backdrop {
  kNone,   ///< nothing: pixels that miss every instance have no depth
  kFloor,  ///< a 2 m × 2 m floor at world z = 0 (Siléane's bin floor is near it)
  kTote,   ///< pprnet's tote (sim::tote_mesh of `tote`), inner floor at z = 0
};
/// "none" | "floor" | "tote"; throws naming the bad value.
Backdrop parse_backdrop(const std::string& text);

struct RenderGtOptions {
  std::string gt_file;              ///< Siléane gt JSON (poses T_world_obj, metres)
  std::vector<ObjectSpec> objects;  ///< class id (gt "class", default 0) -> object
  Camera camera = default_camera();
  std::string out_dir;
  std::string scene_name;  ///< empty: the gt file's stem
  /// Noise model; its seed is used as given. Default: the fitted structured-light model.
  render::SensorModelOptions sensor = render::structured_light_sensor();
  bool noise = true;
  Backdrop backdrop = Backdrop::kNone;
  sim::ToteOptions tote;  ///< for Backdrop::kTote
  ExistingOutput existing = ExistingOutput::kRefuse;
  /// Also write the backdrop alone (the empty bin's capture a user takes
  /// before filling it) as DIR/empty/empty.PNG (+ empty_gt/), once per
  /// folder: every scene of the folder shares it
  /// (SileaneDataset::empty_depth_path). Its noise seed is derived from the
  /// sensor seed, distinct from every scene's. Ignored with Backdrop::kNone.
  bool empty_bin = true;
  /// The seed recorded in the folder's manifest (appending needs the same);
  /// unset: the sensor's seed. Set it to render scenes of one folder with
  /// a noise seed each (the benchmark's renders).
  std::optional<uint64_t> dataset_seed;
};

struct RenderGtReport {
  std::string scene;  ///< name written
  std::string out_dir;
  int instances = 0;
  int visible = 0;           ///< instances with occlusion rate < 1
  int to_find = 0;           ///< instances with occlusion rate ≤ 0.5
  int64_t depth_pixels = 0;  ///< pixels with an ideal depth
  double render_s = 0;
  bool wrote_empty = false;  ///< the empty-bin capture was written by this call
};

/// Renders the gt file's poses and writes one scene. Segmentation ids: those
/// of the gt file when they are all in 1…65535 and distinct, else 1…n in
/// file order. Throws pprnet::Error (unreadable gt, a class without object,
/// output folder with a dataset of other options unless kOverwrite, …).
/// Several gt files of the same options can go into one folder (kAppend).
RenderGtReport render_gt_scene(const RenderGtOptions& opt);

}  // namespace pprnet::data
