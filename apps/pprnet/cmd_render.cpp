// pprnet render — render a scene from given poses (a Siléane gt file) into a
// dataset folder: ideal + noisy depth, segmentation, gt with occlusion rates
// (pprnet/data/render_gt.h).
#include "command.h"
#include "object_cli.h"
#include "pprnet/core/error.h"
#include "pprnet/data/generate.h"
#include "pprnet/data/render_gt.h"
#include "pprnet/io/camera_io.h"

#include <cstdio>
#include <memory>
#include <string>
#include <vector>

namespace {

struct Args {
  std::vector<std::string> gt, parts, objects;
  std::string mesh, units = "m", symmetry = "none", poseutils;
  std::string out, camera, noise = "default", bin = "none", tote, name;
  uint64_t seed = 0;
  bool append = false, force = false, no_empty = false;
};

void run(const Args& a) {
  namespace data = pprnet::data;
  PPRNET_CHECK(!(a.append && a.force), "render: --append and --force exclude each other");
  PPRNET_CHECK(!a.gt.empty(), "render: --gt FILE.json is required");
  PPRNET_CHECK(a.name.empty() || a.gt.size() == 1, "render: --name needs a single --gt file");
  data::RenderGtOptions o;
  pprnet::cli::append_object_specs(a.parts, a.objects, a.mesh, a.units, a.symmetry, a.poseutils,
                                   o.objects);
  o.camera = a.camera.empty() ? pprnet::default_camera() : pprnet::io::read_camera_params(a.camera);
  o.out_dir = a.out;
  o.scene_name = a.name;
  data::parse_noise_spec(a.noise, o.noise, o.sensor);
  o.sensor.seed = a.seed;
  o.backdrop = data::parse_backdrop(a.bin);
  o.empty_bin = !a.no_empty;
  if (!a.tote.empty()) data::parse_tote_spec(a.tote, o.tote);
  o.existing = a.force    ? data::ExistingOutput::kOverwrite
               : a.append ? data::ExistingOutput::kAppend
                          : data::ExistingOutput::kRefuse;
  for (size_t i = 0; i < a.gt.size(); ++i) {
    o.gt_file = a.gt[i];
    const data::RenderGtReport r = data::render_gt_scene(o);
    std::printf(
        "%s/%s: %d instances, %d visible, %d with occlusion rate <= 0.5, %lld depth pixels; "
        "render %.0f ms\n",
        r.out_dir.c_str(), r.scene.c_str(), r.instances, r.visible, r.to_find,
        static_cast<long long>(r.depth_pixels), r.render_s * 1000);
    if (r.wrote_empty)
      std::printf("%s/empty/empty.PNG: the backdrop alone (the empty bin's capture)\n",
                  r.out_dir.c_str());
    if (o.existing == data::ExistingOutput::kOverwrite) o.existing = data::ExistingOutput::kAppend;
    if (i == 0 && o.existing == data::ExistingOutput::kRefuse)
      o.existing = data::ExistingOutput::kAppend;  // the next files go into the folder just made
  }
}

void setup(CLI::App& root) {
  auto* cmd = pprnet::cli::subcommand(
      root, "render",
      "Render scenes from given poses (Siléane gt files) into a dataset folder (same outputs as "
      "generate)");
  auto a = std::make_shared<Args>();
  cmd->add_option("--gt", a->gt, "Ground-truth JSON file(s): one scene each")->required();
  cmd->add_option("--part", a->parts, "Library part (repeatable, class order)");
  cmd->add_option("--object", a->objects, "Object description FILE.json (repeatable)");
  cmd->add_option("--mesh", a->mesh, "A mesh file as the object");
  cmd->add_option("--units", a->units, "Units of --mesh: m or mm")->capture_default_str();
  cmd->add_option("--symmetry", a->symmetry, "Symmetry of --mesh (see generate --help)")
      ->capture_default_str();
  cmd->add_option("--poseutils", a->poseutils,
                  "poseutils.json for --mesh; the poses then refer to the mesh file's frame "
                  "(Siléane's convention)");
  cmd->add_option("--camera", a->camera, "camera_params.txt (default: pprnet's camera)");
  cmd->add_option("--out", a->out, "Output dataset folder")->required();
  cmd->add_option("--name", a->name, "Scene name (default: the gt file's stem)");
  cmd->add_option(
         "--noise", a->noise,
         "Sensor model: default (fitted structured light) | none | key=value,... (as generate)")
      ->capture_default_str();
  cmd->add_option("--seed", a->seed, "Noise seed")
      ->check(pprnet::cli::seed_check())
      ->capture_default_str();
  cmd->add_option("--bin", a->bin, "Backdrop: none | floor (z = 0) | tote")->capture_default_str();
  cmd->add_option("--tote", a->tote, "Tote inner size LxWxH in metres, for --bin tote");
  cmd->add_flag("--no-empty-bin", a->no_empty,
                "Do not write the backdrop's capture (empty/empty.PNG, used by --crop empty-bin)");
  cmd->add_flag("--append", a->append, "Add to a dataset folder of the same options");
  cmd->add_flag("--force", a->force, "Replace a dataset there");
  cmd->callback([a] { run(*a); });
}

PPRNET_REGISTER_COMMAND(setup);

}  // namespace
