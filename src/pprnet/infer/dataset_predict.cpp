#include "pprnet/infer/dataset_predict.h"

#include "pprnet/core/error.h"
#include "pprnet/core/stopwatch.h"
#include "pprnet/core/log.h"
#include "pprnet/core/progress.h"
#include "pprnet/data/dataset.h"
#include "pprnet/data/scene_crop.h"
#include "pprnet/infer/overlay.h"
#include "pprnet/infer/point_file.h"

#include <fmt/format.h>

#include <filesystem>

namespace pprnet::infer {
namespace {
namespace fs = std::filesystem;

const char* const kDatasetFolders[] = {"gt",  "depth", "depth_gt", "segmentation",
                                       "empty", "empty_gt", "rgb", "objects"};

/// A Siléane-layout dataset folder: camera_params.txt next to gt/ or depth/.
bool looks_like_dataset(const fs::path& d) {
  std::error_code ec;
  return fs::is_regular_file(d / "camera_params.txt", ec) &&
         (fs::is_directory(d / "gt", ec) || fs::is_directory(d / "depth", ec));
}

bool is_dataset_folder_name(const std::string& n) {
  for (const char* f : kDatasetFolders)
    if (n == f) return true;
  return false;
}
}  // namespace

void check_results_destination(const std::string& out, const std::string& dataset_dir,
                               bool is_folder, bool force) {
  PPRNET_CHECK(!out.empty(), "--out is required");
  std::error_code ec;
  const fs::path target = fs::weakly_canonical(fs::absolute(out), ec);
  // Walk up from the destination: a dataset folder itself, or one of a
  // dataset's own folders above it, is never a destination.
  fs::path dataset;
  if (!dataset_dir.empty()) dataset = fs::weakly_canonical(fs::absolute(dataset_dir), ec);
  const fs::path first = is_folder ? target : target.parent_path();
  for (fs::path p = first; !p.empty(); p = p.parent_path()) {
    const bool is_given = !dataset.empty() && p == dataset;
    if (is_given || looks_like_dataset(p)) {
      PPRNET_CHECK(p != first || !is_folder,
                   "--out {}: that is a dataset folder; write results to a folder of their own "
                   "(e.g. {}-results)",
                   out, p.filename().string());
      // Inside a dataset: fine in a folder of its own (DATASET/results),
      // never in the dataset's own folders.
      const fs::path rel = first.lexically_relative(p);
      const std::string top = rel.empty() ? "" : rel.begin()->string();
      PPRNET_CHECK(top != "." && !is_dataset_folder_name(top),
                   "--out {}: inside the dataset {} ({}); predict never writes into a "
                   "dataset's own folders (it would overwrite the dataset's files)",
                   out, p.string(), top == "." ? "its top folder" : top + "/");
    }
    if (p == p.root_path()) break;
  }
  if (is_folder && !force && fs::is_directory(target, ec) &&
      !fs::is_empty(target, ec))
    fail("--out {}: the folder already holds files (earlier results?); pass --force to "
         "overwrite them or choose another --out",
         out);
}

namespace {

// The columns of NAME.points.ply (DatasetPredictOptions::point_labels / point_votes).
std::vector<PlyProperty> point_properties(const PredictResult& r, bool votes) {
  std::vector<PlyProperty> props;
  props.push_back({"detection", r.point_detection});
  if (!votes) return props;
  const PointVotes& v = r.votes;
  const size_t n = r.points.size();
  PPRNET_CHECK(v.centres.size() == 3 * n && v.rotations.size() == 9 * n && v.visibility.size() == n,
               "point votes: {} points but {} centres, {} rotations, {} visibilities", n,
               v.centres.size() / 3, v.rotations.size() / 9, v.visibility.size());
  auto column = [&](std::string name, const std::vector<float>& src, size_t stride, size_t k) {
    std::vector<float> values(n);
    for (size_t i = 0; i < n; ++i) values[i] = src[stride * i + k];
    props.push_back({std::move(name), std::move(values)});
  };
  for (size_t k = 0; k < 3; ++k) column(std::string("c") + "xyz"[k], v.centres, 3, k);
  for (size_t k = 0; k < 9; ++k) column(fmt::format("r{}{}", k / 3, k % 3), v.rotations, 9, k);
  column("visibility", v.visibility, 1, 0);
  if (!v.classes.empty()) props.push_back({"class", v.classes});
  if (!v.confidence.empty()) column("confidence", v.confidence, 1, 0);
  return props;
}

}  // namespace

DatasetPredictReport predict_dataset(const Predictor& predictor, const DatasetPredictOptions& o) {
  const Stopwatch t0;
  PPRNET_CHECK(!o.out_dir.empty(), "predict_dataset: no output folder given");
  const data::SileaneDataset ds(o.dataset_dir);
  std::vector<std::string> names = ds.scene_names();
  if (o.max_scenes >= 0 && static_cast<int64_t>(names.size()) > o.max_scenes)
    names.resize(static_cast<size_t>(o.max_scenes));
  std::error_code ec;
  fs::create_directories(o.out_dir, ec);
  PPRNET_CHECK(fs::is_directory(o.out_dir), "cannot create the output folder {}: {}", o.out_dir,
               ec.message());
  data::SceneCropper cropper(ds, o.crop);
  PPRNET_CHECK(!o.point_votes || o.point_labels,
               "predict_dataset: point_votes is written into the point_labels file: set both");
  PredictOptions popt = o.predict;
  popt.keep_votes = popt.keep_votes || o.point_votes;
  DatasetPredictReport rep;
  Progress progress("predict", static_cast<int64_t>(names.size()), "scenes");
  progress.set_enabled(o.progress);
  for (const auto& name : names) {
    data::SceneInput in;
    PredictResult r;
    try {
      in = cropper.load(name, o.use_ideal_depth);
      r = predictor.predict_depth(in.depth, in.camera, popt, in.crop.options,
                                  in.crop.segmentation());
    } catch (const Error& e) {
      fail("scene {}: {}", name, e.what());
    }
    io::write_results((fs::path(o.out_dir) / (name + ".json")).string(), to_result_entries(r));
    if (o.overlays)
      io::write_png_rgb((fs::path(o.out_dir) / (name + ".png")).string(),
                        draw_overlay(r, predictor.classes(), &in.depth));
    if (o.point_labels)
      write_points_ply((fs::path(o.out_dir) / (name + ".points.ply")).string(), r.points,
                       point_properties(r, o.point_votes));
    ++rep.scenes;
    rep.detections += static_cast<int64_t>(r.detections.size());
    if (r.cloud_points == 0) ++rep.empty_clouds;
    auto& m = rep.mean;
    m.preprocess_ms += r.timings.preprocess_ms;
    m.network_ms += r.timings.network_ms;
    m.cluster_ms += r.timings.cluster_ms;
    m.averaging_ms += r.timings.averaging_ms;
    m.refine_ms += r.timings.refine_ms;
    m.pick_ms += r.timings.pick_ms;
    m.end_to_end_ms += r.timings.end_to_end_ms;
    progress.tick(1, fmt::format("{} detections", r.detections.size()));
  }
  progress.finish(fmt::format("{} detections", rep.detections));
  if (rep.empty_clouds > 0)
    log::warn("{}: the crop ({}) left no point in {} of {} scenes: no detection there",
              o.dataset_dir, cloud::to_string(o.crop.kind), rep.empty_clouds, rep.scenes);
  if (rep.scenes > 0) {
    auto& m = rep.mean;
    const double k = 1.0 / static_cast<double>(rep.scenes);
    m.preprocess_ms *= k, m.network_ms *= k, m.cluster_ms *= k, m.averaging_ms *= k;
    m.refine_ms *= k, m.pick_ms *= k, m.end_to_end_ms *= k;
  }
  rep.wall_s = t0.s();
  return rep;
}

}  // namespace pprnet::infer
