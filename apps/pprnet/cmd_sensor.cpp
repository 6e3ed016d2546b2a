// pprnet sensor fit — fit the structured-light sensor model to a published
// noisy depth picture of a scene with known poses (pprnet/data/sensor_fit.h).
#include "command.h"
#include "object_cli.h"
#include "pprnet/core/error.h"
#include "pprnet/data/sensor_fit.h"
#include "pprnet/io/camera_io.h"
#include "pprnet/io/json_io.h"

#include <nlohmann/json.hpp>

#include <cstdio>
#include <memory>
#include <string>
#include <vector>

namespace {

struct Args {
  std::vector<std::string> objects;
  std::string gt, mesh, units = "m", symmetry = "none", poseutils, camera, bin = "floor";
  std::string reference, reference_gt, out, picture;
  int rounds = 2;
  bool quiet = false, list = false;
};

void run(const Args& a) {
  namespace data = pprnet::data;
  data::SensorFitOptions o;
  o.gt_file = a.gt;
  pprnet::cli::append_object_specs({}, a.objects, a.mesh, a.units, a.symmetry, a.poseutils,
                                   o.objects);
  o.camera = a.camera.empty() ? pprnet::default_camera() : pprnet::io::read_camera_params(a.camera);
  o.backdrop = data::parse_backdrop(a.bin);
  o.reference_png = a.reference;
  o.reference_gt_png = a.reference_gt;
  o.picture_png = a.picture;
  o.rounds = a.rounds;
  o.progress = !a.quiet;
  const data::SensorFitResult r = data::fit_sensor_model(o);

  if (a.list) {
    for (const auto& c : r.candidates) {
      std::printf(
          "  baseline %.3f m at %5.1f deg, window %2d support %.2f tol %.3f m: missing %5.1f%%, "
          "IoU %.3f\n",
          c.baseline_length_m, c.baseline_angle_deg, c.sensor.window_px, c.sensor.window_support,
          c.sensor.window_tol_m, 100 * c.missing_fraction, c.iou);
    }
  }
  std::printf("reference %dx%d: missing %.1f%%; aligned at column offset %d (missing column",
              r.reference_width, r.reference_height, 100 * r.reference_missing_fraction,
              r.column_offset);
  for (int c : r.missing_columns) std::printf(" %d", c);
  std::printf("; correlation");
  for (double c : r.alignment_correlation) std::printf(" %.4f", c);
  std::printf(")\n");
  std::printf("ideal render: missing %.1f%%\n", 100 * r.ideal_missing_fraction);
  std::printf("band model (old default): missing %.1f%%, IoU %.3f\n", 100 * r.band.missing_fraction,
              r.band.iou);
  const auto& b = r.best;
  std::printf(
      "best of %zu: baseline (%.4f, %.4f, %.4f) m = %.3f m at %.1f deg, window %d, support %.2f, "
      "tol %.3f m: missing %.1f%%, IoU %.3f\n",
      r.candidates.size(), b.sensor.baseline_m.x(), b.sensor.baseline_m.y(),
      b.sensor.baseline_m.z(), b.baseline_length_m, b.baseline_angle_deg, b.sensor.window_px,
      b.sensor.window_support, b.sensor.window_tol_m, 100 * b.missing_fraction, b.iou);
  if (!a.out.empty()) {
    pprnet::io::write_file_atomic(a.out, data::sensor_fit_json(r).dump(2) + "\n");
    std::printf("wrote %s\n", a.out.c_str());
  }
  if (!a.picture.empty())
    std::printf("wrote %s (red: ours only, blue: theirs only, white: both)\n", a.picture.c_str());
}

void setup(CLI::App& root) {
  auto* sensor = pprnet::cli::subcommand(root, "sensor", "Depth sensor model tools");
  auto* cmd = pprnet::cli::subcommand(
      *sensor, "fit",
      "Fit the structured-light sensor model to a reference noisy depth picture of a scene with "
      "known poses");
  auto a = std::make_shared<Args>();
  cmd->add_option("--gt", a->gt, "Ground-truth JSON file of the scene")->required();
  cmd->add_option("--object", a->objects, "Object description FILE.json (repeatable)");
  cmd->add_option("--mesh", a->mesh, "A mesh file as the object");
  cmd->add_option("--units", a->units, "Units of --mesh: m or mm")->capture_default_str();
  cmd->add_option("--symmetry", a->symmetry, "Symmetry of --mesh")->capture_default_str();
  cmd->add_option("--poseutils", a->poseutils, "poseutils.json for --mesh");
  cmd->add_option("--camera", a->camera, "camera_params.txt (default: pprnet's camera)");
  cmd->add_option("--bin", a->bin, "Backdrop: none | floor (z = 0) | tote")->capture_default_str();
  cmd->add_option("--reference", a->reference,
                  "Reference noisy depth picture (colour-mapped PNG; white/transparent = no data)")
      ->required();
  cmd->add_option("--reference-gt", a->reference_gt,
                  "Its ideal depth picture (same colour map), to align the columns");
  cmd->add_option("--rounds", a->rounds, "Coordinate-search rounds")->capture_default_str();
  cmd->add_option("--out", a->out, "Write the fit as JSON");
  cmd->add_option("--picture", a->picture, "Write a PNG comparing the missing-pixel masks");
  cmd->add_flag("--list", a->list, "Print every candidate");
  cmd->add_flag("--quiet", a->quiet, "No progress line");
  cmd->callback([a] { run(*a); });
}

PPRNET_REGISTER_COMMAND(setup);

}  // namespace
