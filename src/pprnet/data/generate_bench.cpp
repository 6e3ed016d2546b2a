#include "pprnet/data/generate_bench.h"

#include "pprnet/core/error.h"
#include "pprnet/core/stopwatch.h"
#include "pprnet/data/generate.h"
#include "pprnet/render/renderer.h"

#include <algorithm>
#include <filesystem>
#include <random>
#include <thread>

namespace pprnet::data {

namespace fs = std::filesystem;

namespace {
double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0 : v[v.size() / 2];
}
}  // namespace

GenerateBenchResult bench_generate(const GenerateBenchOptions& opt) {
  PPRNET_CHECK(opt.scenes >= 1 && opt.instances >= 1 && opt.render_repeats >= 1,
               "bench generate: scenes, instances and repeats must be ≥ 1");
  std::string dir = opt.work_dir;
  bool remove_dir = false;
  if (dir.empty()) {
    std::random_device rd;
    dir = (fs::temp_directory_path() / ("pprnet_bench_generate_" + std::to_string(rd()))).string();
    remove_dir = true;
  }
  struct Cleanup {
    std::string dir;
    bool on;
    ~Cleanup() {
      std::error_code ec;
      if (on) fs::remove_all(dir, ec);
    }
  } cleanup{dir, remove_dir};

  GenerateOptions g;
  g.objects = {ObjectSpec::part(opt.part)};
  g.out_dir = dir;
  g.num_scenes = opt.scenes;
  g.max_instances = opt.instances;
  g.seed = opt.seed;
  g.camera = opt.camera;
  g.threads = opt.threads;
  g.sensor = opt.sensor;
  g.noise = opt.noise;
  g.progress = false;
  g.existing = ExistingOutput::kOverwrite;
  const GenerateReport rep = generate_dataset(g);

  GenerateBenchResult r;
  r.part = opt.part;
  r.width = opt.camera.width;
  r.height = opt.camera.height;
  r.instances = opt.instances;
  const int hw = std::max(1u, std::thread::hardware_concurrency());
  r.threads = static_cast<int>(
      std::clamp<int64_t>(g.threads > 0 ? g.threads : hw, 1, std::max<int64_t>(1, rep.cycles)));
  r.scenes = rep.scenes_written;
  r.wall_s = rep.wall_s;
  r.scenes_per_s = rep.scenes_per_s();
  const double per = rep.scenes_written > 0 ? 1000.0 / rep.scenes_written : 0;
  r.physics_ms_per_scene = rep.physics_s * per;
  r.render_ms_per_scene = rep.render_s * per;
  r.noise_ms_per_scene = rep.noise_s * per;
  r.write_ms_per_scene = rep.write_s * per;
  r.shadow_ms_per_scene = rep.shadow_s * per;

  // The last scene (the fullest pile) rendered on its own.
  const SileaneDataset ds(dir);
  PPRNET_CHECK(ds.num_scenes() > 0, "bench generate: no scene was generated");
  std::string last = ds.scene_names().back();
  for (const auto& n : ds.scene_names())
    if (ds.read_ground_truth(n).size() > ds.read_ground_truth(last).size()) last = n;
  const auto gt = ds.read_ground_truth(last);
  r.render_scene_instances = static_cast<int>(gt.size());
  const ResolvedObject obj = resolve_object(g.objects[0]);
  render::Renderer renderer;
  const std::vector<int> handles{renderer.add_mesh(obj.part.mesh)};
  renderer.set_bin(sim::tote_mesh(g.pile.tote));
  for (const auto& e : gt) renderer.add_instance(handles[0], e.T_world_obj, e.segmentation_id);
  std::vector<double> full, depth_only, noise, shadow;
  render::RenderOptions with_occ;
  with_occ.compute_normals = true;
  render::RenderOptions no_occ;
  no_occ.compute_occlusion = false;
  renderer.render(opt.camera, with_occ);  // warm-up
  for (int i = 0; i < opt.render_repeats; ++i) {
    Stopwatch t0;
    const render::RenderResult rr = renderer.render(opt.camera, with_occ);
    full.push_back(t0.ms());
    t0.reset();
    renderer.render(opt.camera, no_occ);
    depth_only.push_back(t0.ms());
    render::SensorModelOptions so = g.sensor;
    so.seed = static_cast<uint64_t>(i);
    t0.reset();
    Image<uint8_t> lit;
    if (so.model == render::SensorKind::kStructuredLight) {
      lit = renderer.lit_mask(opt.camera, rr.depth, rr.normals, render::sensor_emitters(so),
                              so.shadow_epsilon_m);
    }
    shadow.push_back(t0.ms());
    t0.reset();
    render::apply_sensor_model(rr.depth, rr.normals, opt.camera, so, lit);
    noise.push_back(t0.ms());
  }
  if (opt.bulk_scenes > 0) {
    GenerateOptions b = g;
    b.out_dir = dir + "_bulk";
    struct CleanupBulk {
      std::string dir;
      ~CleanupBulk() {
        std::error_code ec;
        fs::remove_all(dir, ec);
      }
    } cleanup_bulk{b.out_dir};
    b.num_scenes = opt.bulk_scenes;
    b.max_instances = opt.bulk_instances;
    b.pile_mode = PileMode::kBulk;
    const GenerateReport rb = generate_dataset(b);
    const double perb = rb.scenes_written > 0 ? 1000.0 / rb.scenes_written : 0;
    r.bulk_instances = opt.bulk_instances;
    r.bulk_scenes = rb.scenes_written;
    r.bulk_wall_s = rb.wall_s;
    r.bulk_scenes_per_s = rb.scenes_per_s();
    r.bulk_physics_ms_per_scene = rb.physics_s * perb;
    r.bulk_render_ms_per_scene = rb.render_s * perb;
    r.bulk_noise_ms_per_scene = rb.noise_s * perb;
    r.bulk_write_ms_per_scene = rb.write_s * perb;
  }
  r.render_ms = median(full);
  r.render_depth_only_ms = median(depth_only);
  r.noise_ms = median(noise);
  r.shadow_ms = median(shadow);
  return r;
}

}  // namespace pprnet::data
