// pprnet bench generate — dataset generation speed (pprnet/data/generate_bench.h).
#include "command.h"
#include "pprnet/data/generate.h"
#include "pprnet/data/generate_bench.h"

#include <nlohmann/json.hpp>

#include <cstdio>
#include <memory>

namespace {

struct Args {
  pprnet::data::GenerateBenchOptions opt;
  std::string noise = "default";
  bool json = false;
};

void run(const Args& a) {
  pprnet::data::GenerateBenchOptions opt = a.opt;
  pprnet::data::parse_noise_spec(a.noise, opt.noise, opt.sensor);
  const pprnet::data::GenerateBenchResult r = pprnet::data::bench_generate(opt);
  if (a.json) {
    const nlohmann::json j = {
        {"part", r.part},
        {"sensor", opt.noise ? pprnet::render::sensor_kind_name(opt.sensor.model) : "none"},
        {"width", r.width},
        {"height", r.height},
        {"instances", r.instances},
        {"threads", r.threads},
        {"scenes", r.scenes},
        {"wall_s", r.wall_s},
        {"scenes_per_s", r.scenes_per_s},
        {"physics_ms_per_scene", r.physics_ms_per_scene},
        {"render_ms_per_scene", r.render_ms_per_scene},
        {"noise_ms_per_scene", r.noise_ms_per_scene},
        {"shadow_ms_per_scene", r.shadow_ms_per_scene},
        {"write_ms", r.write_ms_per_scene},
        {"render_ms", r.render_ms},
        {"render_depth_only_ms", r.render_depth_only_ms},
        {"noise_ms", r.noise_ms},
        {"shadow_ms", r.shadow_ms},
        {"render_scene_instances", r.render_scene_instances},
        {"bulk",
         {{"instances", r.bulk_instances},
          {"scenes", r.bulk_scenes},
          {"wall_s", r.bulk_wall_s},
          {"scenes_per_s", r.bulk_scenes_per_s},
          {"physics_ms_per_scene", r.bulk_physics_ms_per_scene},
          {"render_ms_per_scene", r.bulk_render_ms_per_scene},
          {"noise_ms_per_scene", r.bulk_noise_ms_per_scene},
          {"write_ms", r.bulk_write_ms_per_scene}}}};
    std::printf("%s\n", j.dump().c_str());
    return;
  }
  std::printf(
      "generate: %lld scenes of up to %d x %s at %dx%d, %d worker(s): %.1f s, %.2f scenes/s\n",
      static_cast<long long>(r.scenes), r.instances, r.part.c_str(), r.width, r.height, r.threads,
      r.wall_s, r.scenes_per_s);
  std::printf(
      "  per scene (summed over workers): physics %.1f ms, render %.1f ms, shadow rays %.1f ms, "
      "noise %.1f ms, write %.1f ms\n",
      r.physics_ms_per_scene, r.render_ms_per_scene, r.shadow_ms_per_scene, r.noise_ms_per_scene,
      r.write_ms_per_scene);
  std::printf(
      "  one depth image with per-instance visibility (%d instances, all cores): %.1f ms "
      "(depth + segmentation only: %.1f ms; shadow rays: %.1f ms; sensor model: %.1f ms)\n",
      r.render_scene_instances, r.render_ms, r.render_depth_only_ms, r.shadow_ms, r.noise_ms);
  if (r.bulk_scenes > 0)
    std::printf(
        "bulk piles of %d (tote sized to the part): %lld scenes, %.1f s, %.2f scenes/s; per "
        "scene: physics %.1f ms, render %.1f ms, noise %.1f ms, write %.1f ms\n",
        r.bulk_instances, static_cast<long long>(r.bulk_scenes), r.bulk_wall_s, r.bulk_scenes_per_s,
        r.bulk_physics_ms_per_scene, r.bulk_render_ms_per_scene, r.bulk_noise_ms_per_scene,
        r.bulk_write_ms_per_scene);
}

void setup(CLI::App& root) {
  auto* bench = pprnet::cli::subcommand(root, "bench", "Benchmarks that print figures");
  auto* cmd = pprnet::cli::subcommand(*bench, "generate",
                                      "Dataset generation speed: physics, rendering, writing");
  auto a = std::make_shared<Args>();
  cmd->add_option("--scenes", a->opt.scenes, "Scenes to generate")
      ->check(pprnet::cli::scene_count())
      ->capture_default_str();
  cmd->add_option("--instances", a->opt.instances, "Instances per pile (cycle)")
      ->capture_default_str();
  cmd->add_option("--part", a->opt.part, "Library part")->capture_default_str();
  cmd->add_option("--repeats", a->opt.render_repeats, "Timed renders of the fullest scene")
      ->capture_default_str();
  cmd->add_option("--threads", a->opt.threads, "Generation workers (0: all cores)")
      ->check(pprnet::cli::thread_count())
      ->capture_default_str();
  cmd->add_option("--seed", a->opt.seed, "Seed")
      ->check(pprnet::cli::seed_check())
      ->capture_default_str();
  cmd->add_option("--bulk-instances", a->opt.bulk_instances, "Parts per bulk pile")
      ->capture_default_str();
  cmd->add_option("--bulk-scenes", a->opt.bulk_scenes, "Scenes of bulk piles (0: none)")
      ->capture_default_str();
  cmd->add_option("--noise", a->noise, "Sensor model: default | none | key=value,... (as generate)")
      ->capture_default_str();
  cmd->add_option("--work-dir", a->opt.work_dir, "Write the dataset here and keep it");
  cmd->add_flag("--json", a->json, "One JSON object");
  cmd->callback([a] { run(*a); });
}

PPRNET_REGISTER_COMMAND(setup);

}  // namespace
