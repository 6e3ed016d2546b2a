// pprnet generate — synthetic bin-picking datasets in Siléane's layout
// (pprnet/data/generate.h, docs/datasets.md).
#include "command.h"
#include "object_cli.h"
#include "pprnet/core/error.h"
#include "pprnet/data/generate.h"
#include "pprnet/io/camera_io.h"
#include "pprnet/sim/parts.h"

#include <fmt/format.h>

#include <cstdio>
#include <memory>
#include <string>
#include <vector>

namespace {

struct Args {
  std::vector<std::string> parts, objects;
  std::string mesh, units = "m", symmetry = "none", poseutils, mix;
  std::string out, camera, noise = "default", shard = "0/1", tote, prefix = "scene";
  std::string pile = "scatter", physics = "default";
  double layers = 3.0;
  int64_t scenes = 0;
  int max_instances = 30, state_every = 1;
  uint64_t seed = 0;
  int threads = 0;
  bool append = false, force = false, no_tote = false, list_parts = false;
};

void run(const Args& a) {
  if (a.list_parts) {
    for (const auto& name : pprnet::sim::part_names())
      std::printf("%-16s %s\n", name.c_str(), pprnet::sim::make_part(name).description.c_str());
    return;
  }
  PPRNET_CHECK(!(a.append && a.force), "generate: --append and --force exclude each other");
  PPRNET_CHECK(!a.out.empty(), "generate: --out DIR is required");
  PPRNET_CHECK(a.scenes > 0, "generate: --scenes N (N ≥ 1) is required");
  namespace data = pprnet::data;
  data::GenerateOptions o;
  pprnet::cli::append_object_specs(a.parts, a.objects, a.mesh, a.units, a.symmetry, a.poseutils,
                                   o.objects);
  if (!a.mix.empty())
    for (auto& s : data::parse_mix(a.mix)) o.objects.push_back(s);
  PPRNET_CHECK(!o.objects.empty(),
               "generate: give the parts: --part NAME, --object FILE.json, --mesh FILE or --mix "
               "NAME:WEIGHT,... (--list-parts shows the library)");
  o.out_dir = a.out;
  o.num_scenes = a.scenes;
  o.max_instances = a.max_instances;
  o.state_every = a.state_every;
  o.seed = a.seed;
  if (!a.camera.empty()) o.camera = pprnet::io::read_camera_params(a.camera);
  data::parse_noise_spec(a.noise, o.noise, o.sensor);
  if (!a.tote.empty()) data::parse_tote_spec(a.tote, o.pile.tote);
  data::parse_physics_spec(a.physics, o.pile);
  o.pile_mode = data::parse_pile_mode(a.pile);
  o.bulk.layers = a.layers;
  o.bulk_keep_tote = !a.tote.empty();
  o.bulk_keep_camera = !a.camera.empty();
  o.render_tote = !a.no_tote;
  o.name_prefix = a.prefix;
  o.shard = data::parse_shard(a.shard);
  o.existing = a.force    ? data::ExistingOutput::kOverwrite
               : a.append ? data::ExistingOutput::kAppend
                          : data::ExistingOutput::kRefuse;
  o.threads = a.threads;

  const data::GenerateReport r = data::generate_dataset(o);
  const double per = r.scenes_written > 0 ? 1000.0 / r.scenes_written : 0;
  std::printf(
      "%s: %lld scenes written, %lld already there, %lld not generated (tote full), %lld cycles; "
      "%.1f s, %.2f scenes/s; per scene: physics %.0f ms, render %.0f ms, shadow rays %.0f ms, "
      "noise %.0f ms, write %.0f ms (summed over workers)\n",
      o.out_dir.c_str(), static_cast<long long>(r.scenes_written),
      static_cast<long long>(r.scenes_skipped), static_cast<long long>(r.scenes_missing),
      static_cast<long long>(r.cycles), r.wall_s, r.scenes_per_s(), r.physics_s * per,
      r.render_s * per, r.shadow_s * per, r.noise_s * per, r.write_s * per);
}

void setup(CLI::App& root) {
  auto* cmd = pprnet::cli::subcommand(
      root, "generate",
      "Generate a synthetic dataset (Siléane layout): cycles of drop k = 1…N parts into a tote, "
      "settle, render ideal + noisy depth, segmentation, occlusion rates");
  auto a = std::make_shared<Args>();
  cmd->add_option("--part", a->parts, "Library part (repeatable; --list-parts)");
  cmd->add_option("--object", a->objects, "Object description FILE.json (repeatable)");
  cmd->add_option("--mesh", a->mesh, "A mesh file as the object (PLY/OBJ/STL...)");
  cmd->add_option("--units", a->units, "Units of --mesh: m or mm")->capture_default_str();
  cmd->add_option("--symmetry", a->symmetry,
                  "Symmetry of --mesh: none | cyclic:N[:x|y|z] | dihedral:N[:axis] | "
                  "revolution[:axis] | revolution-flip[:axis]")
      ->capture_default_str();
  cmd->add_option("--poseutils", a->poseutils,
                  "poseutils.json for --mesh (poses then refer to the mesh file's frame)");
  cmd->add_option("--mix", a->mix, "Classes and drop weights: NAME:WEIGHT,NAME:WEIGHT,...");
  cmd->add_option("--out", a->out, "Output dataset folder");
  cmd->add_option("--scenes", a->scenes, "Scenes in the whole run (all shards)")
      ->check(pprnet::cli::scene_count());
  cmd->add_option("--max-instances", a->max_instances, "Instances dropped per cycle (K)")
      ->capture_default_str();
  cmd->add_option("--state-every", a->state_every,
                  "Record the pile after every E-th drop (E divides K): K/E scenes per cycle, "
                  "more piles for the same scene count (test and validation sets)")
      ->capture_default_str();
  cmd->add_option("--seed", a->seed, "Master seed")
      ->check(pprnet::cli::seed_check())
      ->capture_default_str();
  cmd->add_option("--camera", a->camera, "camera_params.txt (default: pprnet's 506x474 camera)");
  cmd->add_option("--noise", a->noise,
                  "Sensor model: default (fitted structured light) | none | key=value,... "
                  "(model=structured-light|band; sigma_a, sigma_b, grazing_start, grazing_power, "
                  "quantize; structured-light: baseline_x/y/z or baseline + baseline_angle, "
                  "second_camera, second_x/y/z, window, support, window_tol, shadow_eps; band: "
                  "edge_jump, edge_band, edge_dropout, shadow_side; see docs/rendering.md)")
      ->capture_default_str();
  cmd->add_option("--tote", a->tote, "Tote inner size LxWxH in metres (default 0.6x0.4x0.2)");
  cmd->add_option("--pile", a->pile,
                  "Pile mode: scatter (the tote as given) | bulk (tens of parts heaped several "
                  "layers deep: tote sized to the parts and --max-instances, camera re-placed "
                  "above it, unless --tote / --camera are given; docs/sim.md)")
      ->capture_default_str();
  cmd->add_option("--layers", a->layers,
                  "Bulk piles: how many times the parts' flat footprints cover the tote floor")
      ->capture_default_str();
  cmd->add_option("--physics", a->physics,
                  "Physics: default | key=value,... of concavity (m; larger = fewer convex "
                  "pieces, faster), hull_vertices, hz, iterations, max_steps, rest_steps, "
                  "friction, restitution")
      ->capture_default_str();
  cmd->add_flag("--no-tote-render", a->no_tote, "Do not render the tote (physics keeps it)");
  cmd->add_option("--prefix", a->prefix, "Scene name prefix (PREFIX_CCCC_KKK)")
      ->capture_default_str();
  cmd->add_option("--shard", a->shard, "Generate shard I of N (cycles c with c mod N = I)")
      ->capture_default_str();
  cmd->add_flag("--append", a->append, "Continue a dataset there (complete scenes are kept)");
  cmd->add_flag("--force", a->force, "Replace a dataset there");
  cmd->add_option("--threads", a->threads, "Worker threads (0: all cores)")
      ->check(pprnet::cli::thread_count())
      ->capture_default_str();
  cmd->add_flag("--list-parts", a->list_parts, "List the library's parts and exit");
  cmd->callback([a] { run(*a); });
}

PPRNET_REGISTER_COMMAND(setup);

}  // namespace
