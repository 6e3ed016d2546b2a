#include "pprnet/data/generate.h"

#include "pprnet/core/error.h"
#include "pprnet/core/stopwatch.h"
#include "pprnet/core/log.h"
#include "pprnet/core/progress.h"
#include "pprnet/data/object_source.h"
#include "pprnet/render/renderer.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <condition_variable>
#include <cstdlib>
#include <deque>
#include <exception>
#include <filesystem>
#include <limits>
#include <mutex>
#include <set>
#include <thread>

namespace pprnet::data {

using nlohmann::json;

namespace {

uint64_t splitmix64(uint64_t x) {
  x += 0x9E3779B97F4A7C15ULL;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ULL;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBULL;
  return x ^ (x >> 31);
}

json sensor_json(const render::SensorModelOptions& s) {
  return {
      {"sigma_a_m", s.sigma_a_m},
      {"sigma_b_per_m", s.sigma_b_per_m},
      {"grazing_start_deg", s.grazing_start_deg},
      {"grazing_power", s.grazing_power},
      {"edge_jump_m", s.edge_jump_m},
      {"edge_band_px", s.edge_band_px},
      {"edge_dropout_prob", s.edge_dropout_prob},
      {"shadow_side", s.shadow_side},
      {"quantize", s.quantize},
      {"model", render::sensor_kind_name(s.model)},
      {"baseline_m", {s.baseline_m.x(), s.baseline_m.y(), s.baseline_m.z()}},
      {"use_second_camera", s.use_second_camera},
      {"second_camera_m", {s.second_camera_m.x(), s.second_camera_m.y(), s.second_camera_m.z()}},
      {"window_px", s.window_px},
      {"window_support", s.window_support},
      {"window_tol_m", s.window_tol_m},
      {"shadow_epsilon_m", s.shadow_epsilon_m}};
}

json pile_json(const sim::PileOptions& p) {
  const auto& d = p.decomposition;
  return {{"tote",
           {{"length", p.tote.length},
            {"width", p.tote.width},
            {"height", p.tote.height},
            {"wall", p.tote.wall}}},
          {"drop_height_min", p.drop_height_min},
          {"drop_height_max", p.drop_height_max},
          {"drop_area", p.drop_area},
          {"lin_vel_threshold", p.lin_vel_threshold},
          {"ang_vel_threshold", p.ang_vel_threshold},
          {"rest_steps", p.rest_steps},
          {"max_steps_per_drop", p.max_steps_per_drop},
          {"time_step", p.time_step},
          {"solver_iterations", p.solver_iterations},
          {"gravity", p.gravity},
          {"friction", p.friction},
          {"restitution", p.restitution},
          {"density", p.density},
          {"margin", p.margin},
          {"overflow_margin", p.overflow_margin},
          {"max_consecutive_losses", p.max_consecutive_losses},
          {"decomposition",
           {{"min_clusters", d.min_clusters},
            {"concavity", d.concavity},
            {"max_hull_vertices", d.max_hull_vertices},
            {"add_extra_dist_points", d.add_extra_dist_points},
            {"add_faces_points", d.add_faces_points},
            {"min_triangles", d.min_triangles}}}};
}

// Writes scenes on background threads, so that fsync waits overlap with
// physics and rendering. push() blocks while `capacity` scenes are queued;
// the first write error is rethrown by push() and finish().
class AsyncSceneWriter {
 public:
  AsyncSceneWriter(const SileaneDatasetWriter& writer, int threads, size_t capacity)
      : writer_(writer), capacity_(capacity) {
    for (int i = 0; i < threads; ++i) pool_.emplace_back([this] { loop(); });
  }
  ~AsyncSceneWriter() {
    try {
      finish();
    } catch (...) {
    }
  }
  void push(SceneRecord&& rec) {
    std::unique_lock<std::mutex> lock(mu_);
    space_.wait(lock, [&] { return queue_.size() < capacity_ || error_; });
    if (error_) std::rethrow_exception(error_);
    queue_.push_back(std::move(rec));
    ready_.notify_one();
  }
  /// Waits for every queued scene; rethrows the first error.
  void finish() {
    {
      std::lock_guard<std::mutex> lock(mu_);
      done_ = true;
    }
    ready_.notify_all();
    for (auto& t : pool_)
      if (t.joinable()) t.join();
    if (error_) std::rethrow_exception(error_);
  }
  double write_s() const { return write_s_; }
  int64_t written() const { return written_; }

 private:
  void loop() {
    for (;;) {
      SceneRecord rec;
      {
        std::unique_lock<std::mutex> lock(mu_);
        ready_.wait(lock, [&] { return !queue_.empty() || done_ || error_; });
        if (error_ || queue_.empty()) return;
        rec = std::move(queue_.front());
        queue_.pop_front();
        space_.notify_one();
      }
      try {
        const Stopwatch t0;
        writer_.write_scene(rec);
        std::lock_guard<std::mutex> lock(mu_);
        write_s_ += t0.s();
        ++written_;
      } catch (...) {
        std::lock_guard<std::mutex> lock(mu_);
        if (!error_) error_ = std::current_exception();
        space_.notify_all();
        ready_.notify_all();
        return;
      }
    }
  }
  const SileaneDatasetWriter& writer_;
  size_t capacity_;
  std::mutex mu_;
  std::condition_variable ready_, space_;
  std::deque<SceneRecord> queue_;
  std::vector<std::thread> pool_;
  bool done_ = false;
  std::exception_ptr error_;
  double write_s_ = 0;
  int64_t written_ = 0;
};

void validate(const GenerateOptions& o) {
  PPRNET_CHECK(!o.objects.empty(), "generate: no object given (--part, --object or --mix)");
  PPRNET_CHECK(!o.out_dir.empty(), "generate: no output folder given (--out)");
  PPRNET_CHECK(o.num_scenes >= 1, "generate: --scenes must be at least 1 (got {})", o.num_scenes);
  PPRNET_CHECK(o.max_instances >= 1 && o.max_instances <= 65535,
               "generate: --max-instances must be in 1…65535 (got {})", o.max_instances);
  PPRNET_CHECK(o.state_every >= 1 && o.state_every <= o.max_instances &&
                   o.max_instances % o.state_every == 0,
               "generate: --state-every must divide --max-instances ({}; got {})",
               o.max_instances, o.state_every);
  PPRNET_CHECK(o.shard.count >= 1 && o.shard.index >= 0 && o.shard.index < o.shard.count,
               "generate: bad shard {}/{}", o.shard.index, o.shard.count);
  PPRNET_CHECK(o.pile.drop_batch == 1,
               "generate: drop_batch must be 1 (each dropped instance gives one scene), got {}",
               o.pile.drop_batch);
  for (const auto& s : o.objects)
    PPRNET_CHECK(s.weight > 0 && std::isfinite(s.weight),
                 "generate: the weight of \"{}\" must be a positive number (got {})", s.source,
                 s.weight);
  check_scene_name(o.name_prefix);
  o.camera.validate("generate camera");
}

}  // namespace

// ---------------------------------------------------------------------------
// Names, seeds, shards
// ---------------------------------------------------------------------------

int largest_state_stride(int max_instances, int64_t scenes, double scenes_per_s, double budget_s,
                         int min_states) {
  int best = 1;
  if (!(scenes_per_s > 0) || !std::isfinite(scenes_per_s) || !(budget_s >= 0)) return best;
  for (int e = 2; e <= max_instances; ++e)
    if (max_instances % e == 0 && max_instances / e >= min_states &&
        static_cast<double>(scenes) * e / scenes_per_s <= budget_s)
      best = e;
  return best;
}

std::string scene_name(const std::string& prefix, int64_t cycle, int k) {
  return fmt::format("{}_{:04d}_{:03d}", prefix, cycle, k);
}

uint64_t cycle_seed(uint64_t seed, int64_t cycle) {
  return splitmix64(splitmix64(seed) ^ splitmix64(static_cast<uint64_t>(cycle) + 1));
}

std::string cycle_name(const std::string& prefix, int64_t cycle) {
  return fmt::format("{}_{:04d}", prefix, cycle);
}

uint64_t empty_noise_seed(uint64_t seed, int64_t cycle) {
  return splitmix64(cycle_seed(seed, cycle) ^ splitmix64(0xE3971B1E00000000ULL));
}

const char* to_string(PileMode m) { return m == PileMode::kBulk ? "bulk" : "scatter"; }

PileMode parse_pile_mode(const std::string& text) {
  if (text == "scatter") return PileMode::kScatter;
  if (text == "bulk") return PileMode::kBulk;
  fail("--pile \"{}\": expected scatter or bulk", text);
}

GenerateOptions resolve_pile_mode(const GenerateOptions& opt, const std::vector<sim::Part>& parts) {
  GenerateOptions o = opt;
  if (o.pile_mode != PileMode::kBulk) return o;
  std::vector<double> weights;
  for (const auto& s : o.objects) weights.push_back(s.weight);
  sim::BulkSizingOptions b = o.bulk;
  b.aspect = sim::image_aspect(o.camera);
  const sim::ToteOptions given = o.pile.tote;
  o.pile = sim::bulk_pile_options(parts, weights, o.max_instances, b, o.pile);
  if (o.bulk_keep_tote) o.pile.tote = given;
  if (!o.bulk_keep_camera) o.camera = sim::frame_tote(o.pile.tote, o.camera);
  return o;
}

uint64_t noise_seed(uint64_t seed, int64_t cycle, int k) {
  return splitmix64(cycle_seed(seed, cycle) ^ splitmix64(0x5EED0000ULL + static_cast<uint64_t>(k)));
}

Shard parse_shard(const std::string& text) {
  const auto slash = text.find('/');
  Shard s;
  try {
    PPRNET_CHECK(slash != std::string::npos, "");
    size_t a = 0, b = 0;
    const std::string is = text.substr(0, slash), ns = text.substr(slash + 1);
    s.index = std::stoi(is, &a);
    s.count = std::stoi(ns, &b);
    PPRNET_CHECK(a == is.size() && b == ns.size() && !is.empty() && !ns.empty(), "");
  } catch (const std::exception&) {
    fail("--shard \"{}\": expected I/N, e.g. 0/4", text);
  }
  PPRNET_CHECK(s.count >= 1 && s.index >= 0 && s.index < s.count,
               "--shard \"{}\": need N ≥ 1 and 0 ≤ I < N", text);
  return s;
}

namespace {
double parse_number(const std::string& s, const std::string& what) {
  char* end = nullptr;
  const double v = std::strtod(s.c_str(), &end);
  PPRNET_CHECK(!s.empty() && end == s.c_str() + s.size() && std::isfinite(v),
               "{}: \"{}\" is not a number", what, s);
  return v;
}
}  // namespace

json sensor_options_json(const render::SensorModelOptions& sensor) { return sensor_json(sensor); }

void parse_physics_spec(const std::string& text, sim::PileOptions& pile) {
  if (text.empty() || text == "default") return;
  size_t start = 0;
  while (start <= text.size()) {
    size_t end = text.find(',', start);
    if (end == std::string::npos) end = text.size();
    const std::string item = text.substr(start, end - start);
    start = end + 1;
    const size_t eq = item.find('=');
    PPRNET_CHECK(eq != std::string::npos && eq > 0,
                 "--physics \"{}\": entry \"{}\" is not key=value", text, item);
    const std::string key = item.substr(0, eq), value = item.substr(eq + 1);
    const char* b = value.c_str();
    char* e = nullptr;
    const double v = std::strtod(b, &e);
    PPRNET_CHECK(!value.empty() && e == b + value.size() && std::isfinite(v),
                 "--physics {}: \"{}\" is not a number", key, value);
    auto positive_int = [&](int lo, int hi) {
      PPRNET_CHECK(v == std::floor(v) && v >= lo && v <= hi, "--physics {}={}: expected an integer in {}…{}",
                   key, value, lo, hi);
      return static_cast<int>(v);
    };
    if (key == "concavity") {
      PPRNET_CHECK(v > 0 && v < 1, "--physics concavity={}: expected metres in (0, 1)", value);
      pile.decomposition.concavity = v;
    } else if (key == "hull_vertices") {
      pile.decomposition.max_hull_vertices = positive_int(8, 1024);
    } else if (key == "hz") {
      PPRNET_CHECK(v >= 30 && v <= 10000, "--physics hz={}: expected 30…10000", value);
      pile.time_step = 1.0 / v;
    } else if (key == "iterations") {
      pile.solver_iterations = positive_int(1, 1000);
    } else if (key == "max_steps") {
      pile.max_steps_per_drop = positive_int(1, 10000000);
    } else if (key == "rest_steps") {
      pile.rest_steps = positive_int(1, 100000);
    } else if (key == "friction") {
      PPRNET_CHECK(v >= 0 && v <= 10, "--physics friction={}: expected 0…10", value);
      pile.friction = v;
    } else if (key == "restitution") {
      PPRNET_CHECK(v >= 0 && v <= 1, "--physics restitution={}: expected 0…1", value);
      pile.restitution = v;
    } else {
      fail("--physics: unknown key \"{}\" (concavity, hull_vertices, hz, iterations, max_steps, "
           "rest_steps, friction, restitution)",
           key);
    }
  }
}

void parse_noise_spec(const std::string& text, bool& noise, render::SensorModelOptions& sensor) {
  if (text == "none" || text == "off") {
    noise = false;
    return;
  }
  noise = true;
  sensor = render::structured_light_sensor();
  if (text == "default" || text.empty()) return;
  // Split into key=value items.
  std::vector<std::pair<std::string, std::string>> items;
  size_t start = 0;
  while (start <= text.size()) {
    size_t end = text.find(',', start);
    if (end == std::string::npos) end = text.size();
    const std::string item = text.substr(start, end - start);
    const size_t eq = item.find('=');
    PPRNET_CHECK(eq != std::string::npos,
                 "--noise \"{}\": entry \"{}\" is not key=value (or use none / default)", text,
                 item);
    items.emplace_back(item.substr(0, eq), item.substr(eq + 1));
    start = end + 1;
  }
  // The model: given, or band when a band-only key is used (specs written
  // before the structured-light model), else structured light.
  static const std::set<std::string> band_keys{"edge_jump", "edge_band", "edge_dropout",
                                               "shadow_side"};
  static const std::set<std::string> sl_keys{
      "baseline_x",    "baseline_y", "baseline_z", "baseline", "baseline_angle",
      "second_camera", "second_x",   "second_y",   "second_z", "window",
      "support",       "window_tol", "shadow_eps"};
  bool model_given = false, band = false;
  for (const auto& [key, value] : items) {
    if (key != "model") continue;
    PPRNET_CHECK(!model_given, "--noise model: given twice");
    model_given = true;
    PPRNET_CHECK(value == "band" || value == "structured-light",
                 "--noise model: \"{}\" (expected band or structured-light)", value);
    band = value == "band";
  }
  if (!model_given)
    for (const auto& kv : items) band |= band_keys.count(kv.first) > 0;
  if (band) sensor = render::SensorModelOptions{};  // the band model's defaults
  double length = -1, angle_deg = std::numeric_limits<double>::quiet_NaN();
  for (const auto& [key, value] : items) {
    if (key == "model") continue;
    const std::string what = fmt::format("--noise {}", key);
    PPRNET_CHECK(!(band && sl_keys.count(key)), "{}: only for model=structured-light", what);
    PPRNET_CHECK(!(!band && band_keys.count(key)), "{}: only for model=band", what);
    const double v = parse_number(value, what);
    const auto non_negative = [&](double x) {
      PPRNET_CHECK(x >= 0, "{}: must be ≥ 0 (got {})", what, x);
      return x;
    };
    const auto flag = [&](double x) {
      PPRNET_CHECK(x == 0 || x == 1, "{}: must be 0 or 1 (got {})", what, x);
      return x == 1;
    };
    if (key == "sigma_a") {
      sensor.sigma_a_m = non_negative(v);
    } else if (key == "sigma_b") {
      sensor.sigma_b_per_m = non_negative(v);
    } else if (key == "grazing_start") {
      PPRNET_CHECK(v >= 0 && v <= 90, "{}: must be in [0, 90] degrees (got {})", what, v);
      sensor.grazing_start_deg = v;
    } else if (key == "grazing_power") {
      sensor.grazing_power = non_negative(v);
    } else if (key == "edge_jump") {
      sensor.edge_jump_m = non_negative(v);
    } else if (key == "edge_band") {
      PPRNET_CHECK(v >= 0 && v == std::floor(v) && v < 1000, "{}: must be a pixel count (got {})",
                   what, v);
      sensor.edge_band_px = static_cast<int>(v);
    } else if (key == "edge_dropout") {
      PPRNET_CHECK(v >= 0 && v <= 1, "{}: must be a probability (got {})", what, v);
      sensor.edge_dropout_prob = v;
    } else if (key == "shadow_side") {
      PPRNET_CHECK(v == 1 || v == -1, "{}: must be +1 or -1 (got {})", what, v);
      sensor.shadow_side = static_cast<int>(v);
    } else if (key == "quantize") {
      sensor.quantize = flag(v);
    } else if (key == "baseline_x") {
      sensor.baseline_m.x() = v;
    } else if (key == "baseline_y") {
      sensor.baseline_m.y() = v;
    } else if (key == "baseline_z") {
      sensor.baseline_m.z() = v;
    } else if (key == "baseline") {
      PPRNET_CHECK(v > 0 && v < 10, "{}: must be a length in (0, 10) m (got {})", what, v);
      length = v;
    } else if (key == "baseline_angle") {
      angle_deg = v;
    } else if (key == "second_camera") {
      sensor.use_second_camera = flag(v);
    } else if (key == "second_x") {
      sensor.second_camera_m.x() = v;
    } else if (key == "second_y") {
      sensor.second_camera_m.y() = v;
    } else if (key == "second_z") {
      sensor.second_camera_m.z() = v;
    } else if (key == "window") {
      PPRNET_CHECK(v >= 1 && v <= 101 && v == std::floor(v) && std::fmod(v, 2) == 1,
                   "{}: must be an odd pixel count in 1…101 (got {})", what, v);
      sensor.window_px = static_cast<int>(v);
    } else if (key == "support") {
      PPRNET_CHECK(v >= 0 && v <= 1, "{}: must be a fraction in [0, 1] (got {})", what, v);
      sensor.window_support = v;
    } else if (key == "window_tol") {
      PPRNET_CHECK(v > 0, "{}: must be > 0 m (got {})", what, v);
      sensor.window_tol_m = v;
    } else if (key == "shadow_eps") {
      sensor.shadow_epsilon_m = non_negative(v);
    } else {
      fail(
          "--noise: unknown key \"{}\" (known: model, sigma_a, sigma_b, grazing_start, "
          "grazing_power, quantize; band: edge_jump, edge_band, edge_dropout, shadow_side; "
          "structured-light: baseline_x, baseline_y, baseline_z, baseline, baseline_angle, "
          "second_camera, second_x, second_y, second_z, window, support, window_tol, shadow_eps)",
          key);
    }
  }
  // baseline / baseline_angle: the projector's offset in the image plane
  // (angle from +x towards +y, degrees), over baseline_x/y (z kept).
  if (length > 0 || std::isfinite(angle_deg)) {
    Vec3& b = sensor.baseline_m;
    const double L = length > 0 ? length : std::hypot(b.x(), b.y());
    const double a = std::isfinite(angle_deg) ? angle_deg * M_PI / 180.0 : std::atan2(b.y(), b.x());
    b.x() = L * std::cos(a);
    b.y() = L * std::sin(a);
  }
  render::validate_sensor_options(sensor);
}

void parse_tote_spec(const std::string& text, sim::ToteOptions& tote) {
  double v[3];
  size_t start = 0;
  for (int i = 0; i < 3; ++i) {
    size_t end = text.find('x', start);
    if (i == 2) end = text.size();
    PPRNET_CHECK(end != std::string::npos,
                 "--tote \"{}\": expected LxWxH in metres, e.g. 0.6x0.4x0.2", text);
    v[i] = parse_number(text.substr(start, end - start), fmt::format("--tote \"{}\"", text));
    PPRNET_CHECK(v[i] > 0 && v[i] < 10, "--tote \"{}\": sizes must be in (0, 10) m", text);
    start = end + 1;
  }
  tote.length = v[0];
  tote.width = v[1];
  tote.height = v[2];
}

// ---------------------------------------------------------------------------
// Options as JSON (the manifest)
// ---------------------------------------------------------------------------

json generation_options_json(const GenerateOptions& o, const std::vector<ResolvedObject>& objects) {
  json objs = json::array();
  for (size_t i = 0; i < o.objects.size(); ++i) {
    const auto& s = o.objects[i];
    json e = {{"name", i < objects.size() ? objects[i].dataset.name : s.name},
              {"kind", s.kind == ObjectSpec::Kind::kPart         ? "part"
                       : s.kind == ObjectSpec::Kind::kObjectFile ? "object"
                                                                 : "mesh"},
              {"source", s.source},
              {"weight", s.weight}};
    if (s.kind == ObjectSpec::Kind::kMesh) {
      e["units"] = s.units;
      e["symmetry"] = s.symmetry;
      if (!s.poseutils_file.empty()) e["poseutils"] = s.poseutils_file;
    }
    objs.push_back(std::move(e));
  }
  json j = {{"objects", objs},
            {"max_instances", o.max_instances},
            {"name_prefix", o.name_prefix},
            {"camera", io::camera_params_to_string(o.camera)},
            {"noise", o.noise},
            {"sensor", sensor_json(o.sensor)},
            {"render_tote", o.render_tote},
            {"pile", pile_json(o.pile)}};
  // Only strided runs carry the stride: older manifests stay as they were.
  if (o.state_every != 1) j["state_every"] = o.state_every;
  // Only bulk runs carry the mode: scatter manifests stay as they were.
  if (o.pile_mode == PileMode::kBulk)
    j["pile_mode"] = {{"mode", "bulk"}, {"layers", o.bulk.layers}};
  return j;
}

// ---------------------------------------------------------------------------
// One scene
// ---------------------------------------------------------------------------

SceneRecord render_scene(render::Renderer& renderer, const std::vector<int>& mesh_handles,
                         const std::vector<SceneInstance>& instances, const Camera& camera,
                         const SceneRenderOptions& opt, const std::string& name, double* render_s,
                         double* noise_s, double* shadow_s) {
  renderer.clear_instances();
  for (const auto& inst : instances) {
    PPRNET_CHECK(inst.class_id >= 0 && inst.class_id < static_cast<int>(mesh_handles.size()),
                 "scene {}: class {} out of range (0…{})", name, inst.class_id,
                 mesh_handles.size() - 1);
    renderer.add_instance(mesh_handles[inst.class_id], inst.T_world_obj, inst.segmentation_id);
  }
  const Stopwatch t0;
  render::RenderOptions ro;
  ro.compute_occlusion = true;
  ro.compute_normals = opt.noise;
  ro.num_threads = opt.render_threads;
  render::RenderResult rr = renderer.render(camera, ro);
  if (render_s) *render_s += t0.s();

  SceneRecord rec;
  rec.name = name;
  const Stopwatch t1;
  if (opt.noise) {
    Image<uint8_t> lit;
    if (opt.sensor.model == render::SensorKind::kStructuredLight) {
      lit = renderer.lit_mask(camera, rr.depth, rr.normals, render::sensor_emitters(opt.sensor),
                              opt.sensor.shadow_epsilon_m, opt.render_threads);
      if (shadow_s) *shadow_s += t1.s();
    }
    const Stopwatch t2;
    rec.depth = render::apply_sensor_model(rr.depth, rr.normals, camera, opt.sensor, lit);
    if (noise_s) *noise_s += t2.s();
  } else {
    // Still quantised to the file encoding when written; same as depth_gt.
    rec.depth = rr.depth;
  }
  rec.depth_gt = std::move(rr.depth);
  rec.segmentation = std::move(rr.segmentation);
  rec.gt.reserve(instances.size());
  for (size_t i = 0; i < instances.size(); ++i) {
    GtInstance g;
    g.T_world_obj = instances[i].T_world_obj;
    g.segmentation_id = instances[i].segmentation_id;
    g.occlusion_rate = std::clamp(rr.instances[i].occlusion_rate, 0.0, 1.0);
    g.class_id = opt.write_class ? instances[i].class_id : -1;
    rec.gt.push_back(std::move(g));
  }
  return rec;
}

// ---------------------------------------------------------------------------
// The generator
// ---------------------------------------------------------------------------

GenerateReport generate_dataset(const GenerateOptions& options) {
  const Stopwatch t_start;
  validate(options);

  std::vector<ResolvedObject> objects;
  std::set<std::string> names;
  for (const auto& spec : options.objects) {
    objects.push_back(resolve_object(spec, static_cast<int>(objects.size())));
    PPRNET_CHECK(names.insert(objects.back().dataset.name).second,
                 "generate: two objects are named \"{}\" (give each class once)",
                 objects.back().dataset.name);
  }
  std::vector<sim::Part> parts;
  for (const auto& o : objects) parts.push_back(o.part);
  const GenerateOptions opt = resolve_pile_mode(options, parts);

  DatasetManifest manifest;
  manifest.generator = "pprnet generate";
  manifest.seed = opt.seed;
  manifest.options = generation_options_json(opt, objects);
  manifest.num_scenes = opt.num_scenes;
  std::vector<DatasetObject> dobjs;
  for (const auto& o : objects) {
    manifest.classes.push_back(o.dataset.name);
    dobjs.push_back(o.dataset);
  }
  SileaneDatasetWriter writer(opt.out_dir, manifest, dobjs, opt.camera, opt.existing);

  const int K = opt.max_instances;
  const int E = opt.state_every;
  const int S = K / E;  // scenes per full cycle
  const int64_t total_cycles = (opt.num_scenes + S - 1) / S;
  std::vector<int64_t> my_cycles;
  for (int64_t c = 0; c < total_cycles; ++c)
    if (opt.shard.contains(c)) my_cycles.push_back(c);
  const auto cycle_size = [&](int64_t c) {  // scenes of cycle c
    return static_cast<int>(std::min<int64_t>(S, opt.num_scenes - c * S));
  };

  GenerateReport report;
  report.cycles = static_cast<int64_t>(my_cycles.size());
  for (int64_t c : my_cycles) report.scenes_planned += cycle_size(c);

  sim::PileOptions pile = opt.pile;
  pile.max_instances = K;
  pile.class_weights.clear();
  for (const auto& s : opt.objects) pile.class_weights.push_back(s.weight);
  const TriangleMesh tote = opt.render_tote ? sim::tote_mesh(pile.tote) : TriangleMesh{};

  const int hw = std::max(1u, std::thread::hardware_concurrency());
  const int workers = static_cast<int>(std::clamp<int64_t>(opt.threads > 0 ? opt.threads : hw, 1,
                                                           std::max<int64_t>(1, report.cycles)));

  Progress progress(fmt::format("generate {}", opt.out_dir), report.scenes_planned, "scenes");
  progress.set_enabled(opt.progress);
  std::mutex mu;  // report, progress, warnings
  std::atomic<size_t> next{0};
  std::atomic<bool> stop{false};
  std::exception_ptr error;

  const auto warn = [&](std::string msg) {
    log::warn("{}", msg);
    report.warnings.push_back(std::move(msg));
  };

  // Scenes are written in the background (2 writers per worker, a few scenes queued).
  AsyncSceneWriter async_writer(writer, 2 * workers, static_cast<size_t>(2 * workers));

  const auto work = [&]() {
    try {
      sim::PileSimulator simulator(parts, pile);
      render::Renderer renderer;
      std::vector<int> handles;
      for (const auto& p : parts) handles.push_back(renderer.add_mesh(p.mesh));
      if (!tote.empty()) renderer.set_bin(tote);
      SceneRenderOptions ro;
      ro.sensor = opt.sensor;
      ro.noise = opt.noise;
      ro.write_class = objects.size() > 1;
      ro.render_threads = std::max(1, hw / workers);
      Camera cam = opt.camera;

      while (!stop) {
        const size_t idx = next.fetch_add(1);
        if (idx >= my_cycles.size()) break;
        const int64_t c = my_cycles[idx];
        const int kc = cycle_size(c);
        int have = 0;
        for (int j = 1; j <= kc; ++j)
          have += writer.has_scene(scene_name(opt.name_prefix, c, j * E));
        const std::string empty_name = cycle_name(opt.name_prefix, c);
        double rend = 0, noise = 0, shadow = 0;
        if (!writer.has_empty(empty_name)) {
          // The empty bin, written (synchronously) before any scene of the
          // cycle is queued: a complete scene always has its empty image.
          ro.sensor.seed = empty_noise_seed(opt.seed, c);
          const SceneRecord e =
              render_scene(renderer, handles, {}, cam, ro, empty_name, &rend, &noise, &shadow);
          writer.write_empty(empty_name, e.depth, e.depth_gt);
        }
        if (have == kc) {
          std::lock_guard<std::mutex> lock(mu);
          report.scenes_skipped += kc;
          progress.tick(kc);
          continue;
        }
        double physics = 0;
        int64_t written = 0, skipped = 0, unsettled = 0;
        simulator.reset(cycle_seed(opt.seed, c));
        int last_k = 0;
        bool full = false;
        int removed = 0;
        while (last_k < kc * E && !stop) {
          const Stopwatch tp;
          const bool dropped = simulator.drop_next();
          physics += tp.s();
          if (!dropped) {
            full = true;
            break;
          }
          const sim::PileState& s = simulator.last_state();
          last_k = s.k;
          removed = s.removed;
          if (s.k % E != 0) {  // a drop between two recorded states
            if (s.full) {
              full = true;
              break;
            }
            continue;
          }
          const std::string name = scene_name(opt.name_prefix, c, s.k);
          if (writer.has_scene(name)) {
            ++skipped;
          } else {
            if (!s.settled) ++unsettled;
            std::vector<SceneInstance> inst;
            inst.reserve(s.objects.size());
            for (const auto& o : s.objects)
              inst.push_back({o.part_index, o.T_world_obj, o.instance_id});
            ro.sensor.seed = noise_seed(opt.seed, c, s.k);
            async_writer.push(
                render_scene(renderer, handles, inst, cam, ro, name, &rend, &noise, &shadow));
            ++written;
          }
          std::lock_guard<std::mutex> lock(mu);
          progress.tick(1);
          if (s.full) {
            full = true;
            break;
          }
        }
        std::lock_guard<std::mutex> lock(mu);
        report.physics_s += physics;
        report.render_s += rend;
        report.noise_s += noise;
        report.shadow_s += shadow;
        report.scenes_written += written;
        report.scenes_skipped += skipped;
        report.states_unsettled += unsettled;
        report.instances_removed += removed;
        if (last_k < kc * E && !stop) {
          const int missing = kc - last_k / E;
          report.cycles_stopped_early += 1;
          report.scenes_missing += missing;
          progress.tick(missing);
          warn(fmt::format(
              "cycle {}: the tote held no more after {} of {} drops ({} instances fell out); {} "
              "scenes of this cycle not generated (lower --max-instances or enlarge the tote)",
              c, last_k, kc * E, removed, missing));
        }
        (void)full;
      }
    } catch (...) {
      std::lock_guard<std::mutex> lock(mu);
      if (!error) error = std::current_exception();
      stop = true;
    }
  };

  if (workers == 1) {
    work();
  } else {
    std::vector<std::thread> pool;
    for (int i = 0; i < workers; ++i) pool.emplace_back(work);
    for (auto& t : pool) t.join();
  }
  try {
    async_writer.finish();
  } catch (...) {
    if (!error) error = std::current_exception();
  }
  report.write_s = async_writer.write_s();
  if (error) std::rethrow_exception(error);
  if (report.states_unsettled > 0)
    warn(
        fmt::format("{} scenes were recorded before every body came to rest (max_steps_per_drop "
                    "reached)",
                    report.states_unsettled));
  report.wall_s = t_start.s();
  progress.finish();
  return report;
}

}  // namespace pprnet::data
