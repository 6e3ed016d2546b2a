// pprnet/data/generate.h — synthetic datasets as Siléane and Fraunhofer IPA
// made theirs (SPEC §5): cycles of "drop k = 1…N instances into the tote,
// let them settle, record the pile": each state is one scene, rendered
// (ideal depth, noisy depth, segmentation, per-instance occlusion rates) and
// written in Siléane's layout (pprnet/data/dataset.h).
//
// Usage:
//   data::GenerateOptions opt;
//   opt.objects = {data::ObjectSpec::part("hex_nut")};
//   opt.out_dir = "bins/nuts"; opt.num_scenes = 200; opt.seed = 7;
//   data::GenerateReport r = data::generate_dataset(opt);
//
// Scenes and cycles: with state_every E (default 1) a cycle drops K =
// max_instances parts and records the pile after every E-th drop, so it
// has S = K / E scenes (E divides K); scene s (0-based) of the run is state
// k = (s mod S + 1) E of cycle c = s div S; a run of N scenes has
// ceil(N / S) cycles, the last one possibly shorter. Scene names are
// "<prefix>_CCCC_KKK" (cycle, instances dropped), the same in every run and
// shard. A cycle whose tote fills up (the simulator stops it) has fewer
// scenes; the report counts them.
//
// Why E > 1: the states of one cycle are one pile growing a part at a time,
// so they are far from independent — an AP's spread is over piles
// (eval/interval.h). E = 6 at K = 60 gives ten piles for the same hundred
// scenes that E = 1 spends on two: the same cost to predict and score, six
// times the physics (which is cheap next to the network).
//
// Determinism: cycle c's pile is seeded from (seed, c), its scene (c, k)'s
// sensor noise from (seed, c, k) — nothing depends on threads, shards or
// the order of work — so the same options give byte-identical files.
// Shard I/N generates the cycles c ≡ I (mod N); shards merge by copying
// their folders together (every shard writes the same dataset-level files).
//
// Threads: cycles are spread over `threads` workers, each with its own
// simulator and renderer (physics is single-threaded per cycle).
#pragma once

#include "pprnet/data/dataset.h"
#include "pprnet/data/object_source.h"
#include "pprnet/io/camera_io.h"
#include "pprnet/render/renderer.h"
#include "pprnet/render/sensor_model.h"
#include "pprnet/sim/bulk.h"
#include "pprnet/sim/pile.h"

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

namespace pprnet::data {

/// Shard I of N: the cycles c with c mod N == I.
struct Shard {
  int index = 0;  ///< I, 0 ≤ I < N
  int count = 1;  ///< N ≥ 1
  bool contains(int64_t cycle) const { return cycle % count == index; }
};
/// Parses "I/N"; throws pprnet::Error on anything else or I ∉ [0, N).
Shard parse_shard(const std::string& text);

/// Applies a sensor-noise specification (CLI --noise): "none" (the noisy
/// depth is the ideal one), "default" (render::structured_light_sensor(),
/// the fitted structured-light model), or a comma-separated list of
/// key=value over a model's defaults:
///   model = structured-light | band (default: structured-light, or band
///     when a band-only key is given without model=, as specs written
///     before the structured-light model were);
///   both: sigma_a (m), sigma_b (1/m), grazing_start (deg), grazing_power,
///     quantize (0/1);
///   band (over render::SensorModelOptions{}): edge_jump (m), edge_band
///     (px), edge_dropout (probability), shadow_side (+1/-1);
///   structured-light (over structured_light_sensor()): baseline_x,
///     baseline_y, baseline_z (projector in the camera frame, m), or
///     baseline (length, m) and baseline_angle (deg, in the image plane from
///     +x towards +y) which override x/y; second_camera (0/1), second_x,
///     second_y, second_z (m); window (odd px), support (fraction),
///     window_tol (m); shadow_eps (m).
/// Example: "model=structured-light,baseline=0.2,baseline_angle=180,window=7".
/// Throws pprnet::Error naming the bad key or value.
void parse_noise_spec(const std::string& text, bool& noise, render::SensorModelOptions& sensor);

/// The sensor options as JSON (the manifest's "sensor").
nlohmann::json sensor_options_json(const render::SensorModelOptions& sensor);

/// Parses a tote size "LxWxH" (inner length, width, height, metres, e.g.
/// "0.6x0.4x0.2") into `tote` (wall unchanged). Throws naming the bad value.
void parse_tote_spec(const std::string& text, sim::ToteOptions& tote);
/// `--physics KEY=VALUE,...` into `pile`: concavity (metres, HACD's largest
/// accepted concavity: larger = fewer convex pieces = faster physics),
/// hull_vertices, hz (1 / time step), iterations (solver), max_steps (per
/// drop), rest_steps, friction, restitution. "default" or "" changes
/// nothing. Throws pprnet::Error naming an unknown key or a value out of range.
void parse_physics_spec(const std::string& text, sim::PileOptions& pile);

/// How piles are made.
enum class PileMode {
  kScatter,  ///< `pile` as given (default: up to 30 parts in a 600 × 400 mm tote)
  kBulk,     ///< heaps: tote, drops (and camera) from the bulk sizing rule (sim/bulk.h)
};
/// "scatter" | "bulk".
const char* to_string(PileMode m);
/// Parses "scatter" | "bulk"; throws pprnet::Error naming the value.
PileMode parse_pile_mode(const std::string& text);

struct GenerateOptions {
  std::vector<ObjectSpec> objects;   ///< the classes (class id = position); ≥ 1
  std::string out_dir;               ///< the dataset folder
  int64_t num_scenes = 100;          ///< N scenes of the whole run (all shards)
  int max_instances = 30;            ///< K: instances dropped per cycle (≥ 1)
  int state_every = 1;               ///< E: record the pile after every E-th drop (E divides K)
  uint64_t seed = 0;                 ///< master seed
  Camera camera = default_camera();  ///< see io/camera_io.h; must see the tote
  /// Sensor model of the noisy depth; its `seed` is ignored (derived per
  /// scene). Default: the fitted structured-light model.
  render::SensorModelOptions sensor = render::structured_light_sensor();
  bool noise = true;  ///< false: the noisy depth is the ideal one
  /// Physics and tote. max_instances, class_weights and seed are set from the
  /// fields above and the objects' weights.
  sim::PileOptions pile;
  bool render_tote = true;            ///< render the tote (it occludes; segmentation id 0)
  /// kBulk: the tote and drop settings come from sim::bulk_pile_options
  /// (aspect = the camera's image aspect) unless `bulk_keep_tote`, and the
  /// camera's intrinsics are re-placed above the tote (sim::frame_tote)
  /// unless `bulk_keep_camera` (e.g. Siléane's camera given by the user).
  PileMode pile_mode = PileMode::kScatter;
  sim::BulkSizingOptions bulk;        ///< kBulk: layers (aspect is taken from the camera)
  bool bulk_keep_tote = false;        ///< kBulk: keep pile.tote (the user gave --tote)
  bool bulk_keep_camera = false;      ///< kBulk: keep `camera` where it is (the user gave --camera)
  std::string name_prefix = "scene";  ///< scene names "<prefix>_CCCC_KKK"
  Shard shard;
  ExistingOutput existing = ExistingOutput::kRefuse;
  int threads = 0;       ///< workers (cycles in parallel); 0: all cores
  bool progress = true;  ///< print a progress line (core/progress.h)
};

/// The options that shape the output, as JSON (the manifest's "options":
/// objects, scene count, physics, camera, sensor; not the shard, the
/// folder, threads or progress).
nlohmann::json generation_options_json(const GenerateOptions& opt,
                                       const std::vector<ResolvedObject>& objects);

/// `opt` with the pile mode applied: for kBulk, pile (tote, drops) and
/// camera as described at GenerateOptions::pile_mode, for the classes'
/// `parts` (in class order); kScatter: `opt` unchanged. generate_dataset
/// calls it; the manifest records the result.
GenerateOptions resolve_pile_mode(const GenerateOptions& opt, const std::vector<sim::Part>& parts);

/// Timings are wall-clock seconds summed over workers.
struct GenerateReport {
  int64_t scenes_planned = 0;  ///< scenes of this shard's cycles
  int64_t scenes_written = 0;
  int64_t scenes_skipped = 0;  ///< already complete in the folder (append)
  int64_t scenes_missing = 0;  ///< not produced: their cycle's tote filled up
  int64_t cycles = 0;          ///< cycles of this shard
  int64_t cycles_stopped_early = 0;
  int64_t states_unsettled = 0;   ///< written although not every body came to rest
  int64_t instances_removed = 0;  ///< fell out of the tote (not in any scene)
  double physics_s = 0, render_s = 0, noise_s = 0, write_s = 0;
  double shadow_s = 0;  ///< the sensor's shadow rays (Renderer::lit_mask), beside noise_s
  double wall_s = 0;    ///< whole run
  std::vector<std::string> warnings;  ///< one line each (also logged)
  double scenes_per_s() const { return wall_s > 0 ? scenes_written / wall_s : 0; }
};

/// Generates (this shard of) the dataset described by `opt`. Throws
/// pprnet::Error on bad options (named), an output folder that holds a
/// dataset (unless kAppend / kOverwrite), or an I/O error (the scene being
/// written is left incomplete, never half-complete).
GenerateReport generate_dataset(const GenerateOptions& opt);

/// The largest state stride E (GenerateOptions::state_every: E divides K =
/// max_instances and leaves at least `min_states` states a pile) whose
/// physics for `scenes` scenes — scenes·E drops at `scenes_per_s`, the rate
/// of an unstrided run of the same part — fits in `budget_s`; 1 where none
/// does or the rate is not a positive number. `pprnet fit` picks its
/// validation / test stride with it (5 % of its budget).
int largest_state_stride(int max_instances, int64_t scenes, double scenes_per_s, double budget_s,
                         int min_states = 10);

/// Scene name of state k of cycle c.
std::string scene_name(const std::string& prefix, int64_t cycle, int k);
/// Name of cycle c's empty-bin images ("<prefix>_CCCC": empty/NAME.PNG).
std::string cycle_name(const std::string& prefix, int64_t cycle);

/// Seeds derived from the master seed (SplitMix64 mixing).
uint64_t cycle_seed(uint64_t seed, int64_t cycle);
uint64_t noise_seed(uint64_t seed, int64_t cycle, int k);
/// Sensor-noise seed of cycle c's empty-bin image.
uint64_t empty_noise_seed(uint64_t seed, int64_t cycle);

// ---------------------------------------------------------------------------
// Rendering one scene from given poses (pprnet render, and the generator).
// ---------------------------------------------------------------------------

struct SceneInstance {
  int class_id = 0;  ///< index into the objects
  Pose T_world_obj;
  int segmentation_id = 0;  ///< 1…65535, unique in the scene
};

struct SceneRenderOptions {
  /// Seed used as given. Default: the fitted structured-light model.
  render::SensorModelOptions sensor = render::structured_light_sensor();
  bool noise = true;
  bool write_class = true;  ///< gt entries carry "class" (multi-class datasets)
  int render_threads = 0;   ///< RenderOptions::num_threads (0: all cores)
};

/// Renders a scene (ideal depth, noisy depth, segmentation, occlusion rates)
/// with an already populated renderer: meshes added in class order, the bin
/// set if wanted; instances are replaced by `instances`. Times (seconds)
/// are added to *render_s (ideal render), *noise_s (apply_sensor_model) and
/// *shadow_s (the structured-light model's shadow rays).
SceneRecord render_scene(render::Renderer& renderer, const std::vector<int>& mesh_handles,
                         const std::vector<SceneInstance>& instances, const Camera& camera,
                         const SceneRenderOptions& opt, const std::string& name,
                         double* render_s = nullptr, double* noise_s = nullptr,
                         double* shadow_s = nullptr);

}  // namespace pprnet::data
