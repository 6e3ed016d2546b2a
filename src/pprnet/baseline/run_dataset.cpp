#include "pprnet/baseline/run_dataset.h"

#include "pprnet/core/error.h"
#include "pprnet/core/stopwatch.h"
#include "pprnet/core/progress.h"
#include "pprnet/io/camera_io.h"
#include "pprnet/io/json_io.h"
#include "pprnet/io/mesh_io.h"
#include "pprnet/io/png_io.h"
#include "pprnet/io/scene_io.h"

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <filesystem>
#include <memory>

namespace pprnet::baseline {
namespace {

namespace fs = std::filesystem;
}  // namespace

PpfRunReport run_ppf_on_dataset(const PpfRunOptions& o) {
  const fs::path dir(o.dataset_dir);
  PPRNET_CHECK(fs::is_directory(dir), "dataset folder {} does not exist", o.dataset_dir);
  PPRNET_CHECK(!o.out_dir.empty(), "baseline: no output folder given");
  PPRNET_CHECK(o.wall_margin >= 0 && o.floor_margin >= 0 && o.height_above_floor > o.floor_margin,
               "baseline: margins must be >= 0 and height_above_floor > floor_margin");

  // Classes and the tote from the manifest when there is one.
  std::vector<std::string> mesh_paths;
  std::optional<Eigen::AlignedBox3d> tote_box;
  const fs::path manifest = dir / "dataset.json";
  if (fs::is_regular_file(manifest)) {
    const auto j = io::read_json_file(manifest.string());
    const auto& classes = io::field(j, "classes", manifest.string());
    PPRNET_CHECK(classes.is_array() && !classes.empty(), "{}: \"classes\" is empty",
                 manifest.string());
    for (const auto& c : classes) {
      PPRNET_CHECK(c.is_string(), "{}: \"classes\" must list names", manifest.string());
      mesh_paths.push_back((dir / "objects" / c.get<std::string>() / "mesh.ply").string());
    }
    if (j.contains("options") && j["options"].contains("pile") &&
        j["options"]["pile"].contains("tote")) {
      const auto& t = j["options"]["pile"]["tote"];
      const std::string w = manifest.string() + ": options.pile.tote";
      const double L = io::get_number(io::field(t, "length", w), w + ".length");
      const double W = io::get_number(io::field(t, "width", w), w + ".width");
      const double hx = std::max(0.0, 0.5 * L - o.wall_margin);
      const double hy = std::max(0.0, 0.5 * W - o.wall_margin);
      tote_box =
          Eigen::AlignedBox3d(Vec3(-hx, -hy, o.floor_margin), Vec3(hx, hy, o.height_above_floor));
    }
  } else {
    mesh_paths.push_back((dir / "mesh.ply").string());
  }
  PpfRunReport rep;
  data::CropSpec spec = o.crop;
  if (spec.kind != cloud::CropKind::BinBox) {
  } else if (!spec.box_world.isEmpty()) {
    rep.box_world = spec.box_world;
  } else if (tote_box) {
    rep.box_world = *tote_box;
  } else {
    rep.box_world =
        Eigen::AlignedBox3d(Vec3(-1e3, -1e3, o.floor_margin), Vec3(1e3, 1e3, o.height_above_floor));
    rep.used_floor_only = true;
  }
  if (spec.kind == cloud::CropKind::BinBox) spec.box_world = rep.box_world;
  const data::SileaneDataset ds(o.dataset_dir);
  data::SceneCropper cropper(ds, spec);

  // Scenes: gt/NAME.json, sorted.
  const fs::path gt = dir / "gt";
  PPRNET_CHECK(fs::is_directory(gt), "dataset {} has no gt/ folder", o.dataset_dir);
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(gt)) {
    const std::string f = e.path().filename().string();
    if (e.is_regular_file() && e.path().extension() == ".json" && f[0] != '.')
      names.push_back(e.path().stem().string());
  }
  std::sort(names.begin(), names.end());
  PPRNET_CHECK(!names.empty(), "dataset {} has no scene (gt/*.json)", o.dataset_dir);
  if (o.max_scenes >= 0 && static_cast<int64_t>(names.size()) > o.max_scenes)
    names.resize(static_cast<size_t>(o.max_scenes));

  Stopwatch sw;
  std::vector<std::unique_ptr<PpfDetector>> detectors;
  for (const auto& mp : mesh_paths)
    detectors.push_back(std::make_unique<PpfDetector>(io::load_mesh(mp), o.ppf));
  rep.train_s = sw.s();

  std::error_code ec;
  fs::create_directories(o.out_dir, ec);
  PPRNET_CHECK(fs::is_directory(o.out_dir), "cannot create the output folder {}: {}", o.out_dir,
               ec.message());
  Progress progress("baseline ppf", static_cast<int64_t>(names.size()), "scenes");
  progress.set_enabled(o.progress);
  for (const auto& name : names) {
    const data::SceneInput in = cropper.load(name);
    const cloud::PointCloud pc =
        cloud::depth_to_cloud(in.depth, in.camera, in.crop.options, in.crop.segmentation());
    sw.reset();
    std::vector<ScoredPose> all;
    for (size_t c = 0; c < detectors.size(); ++c) {
      auto d = detectors[c]->detect(pc, in.camera);
      for (auto& x : d) {
        x.class_id = static_cast<int>(c);
        all.push_back(std::move(x));
      }
    }
    rep.detect_s += sw.s();
    io::write_results((fs::path(o.out_dir) / (name + ".json")).string(), all);
    ++rep.scenes;
    rep.detections += static_cast<int64_t>(all.size());
    progress.tick(1, fmt::format("{} points, {} detections", pc.size(), all.size()));
  }
  progress.finish();
  return rep;
}

}  // namespace pprnet::baseline
