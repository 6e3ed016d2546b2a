#include "pprnet/infer/predict_bench.h"

#include "pprnet/data/scene_crop.h"

#include "pprnet/cloud/sample.h"
#include "pprnet/core/error.h"
#include "pprnet/data/dataset.h"
#include "pprnet/data/generate.h"
#include "pprnet/infer/predictor.h"
#include "pprnet/io/mesh_io.h"

#include <fmt/format.h>
#include <torch/torch.h>
#include <unistd.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <thread>

namespace pprnet::infer {
namespace {

namespace fs = std::filesystem;

double median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

struct TempDir {
  fs::path path;
  ~TempDir() {
    std::error_code ec;
    if (!path.empty()) fs::remove_all(path, ec);
  }
};

}  // namespace

PredictBenchReport run_predict_benchmark(const PredictBenchOptions& o) {
  PPRNET_CHECK(o.scenes >= 1 && o.iters >= 1 && o.warmup >= 0,
               "bench predict: scenes and iters must be >= 1, warmup >= 0");
  TempDir tmp;
  std::string dir = o.dataset_dir;
  if (dir.empty()) {
    tmp.path = fs::temp_directory_path() / fmt::format("pprnet_bench_predict_{}", ::getpid());
    fs::remove_all(tmp.path);
    data::GenerateOptions g;
    g.objects = {data::ObjectSpec::part("brick")};
    g.out_dir = (tmp.path / "data").string();
    g.num_scenes = o.scenes;
    g.max_instances = std::max(o.max_instances, 1);
    g.seed = o.seed;
    g.progress = false;
    // One cycle of `scenes` states would give piles of 1..scenes parts:
    // generate a full cycle and keep its last (fullest) states instead.
    g.num_scenes = g.max_instances;
    data::generate_dataset(g);
    dir = g.out_dir;
  }
  const data::SileaneDataset ds(dir);
  std::vector<std::string> names = ds.scene_names();
  PPRNET_CHECK(!names.empty(), "bench predict: {} has no scenes", dir);
  if (o.dataset_dir.empty()) {
    // The fullest piles are the last states of the cycle.
    std::reverse(names.begin(), names.end());
  }
  if (static_cast<int>(names.size()) > o.scenes) names.resize(static_cast<size_t>(o.scenes));

  std::vector<ClassInfo> classes;
  for (int c = 0; c < ds.num_classes(); ++c)
    classes.push_back(
        ClassInfo::make(ds.class_names()[c], ds.poseutils(c), io::load_mesh(ds.mesh_path(c))));
  std::unique_ptr<Predictor> pred;
  PredictBenchReport rep;
  if (o.model_path.empty()) {
    pred = std::make_unique<Predictor>(model::preset_by_name(o.preset, ds.num_classes()), classes,
                                       o.seed, o.threads);
    rep.model = "untrained " + o.preset;
  } else {
    PredictorSetup s;
    s.objects_dir = dir;
    s.threads = o.threads;
    pred = std::make_unique<Predictor>(o.model_path, s);
    rep.model = o.model_path;
  }
  rep.preset = pred->config().preset;
  rep.crop = cloud::to_string(o.crop.kind);
  rep.num_points = pred->config().npoints;
  rep.torch_threads = torch::get_num_threads();
  rep.hardware_threads = static_cast<int>(std::thread::hardware_concurrency());

  std::vector<double> pre, net, clu, avg, ref, pick, e2e, pclu, pavg;
  double dets = 0, pinst = 0;
  // End to end with the crop a user has (o.crop); the perfect-prediction
  // clustering figures below label the scene's points with the ground truth.
  data::SceneCropper cropper(ds, o.crop);
  cloud::CropOptions crop;
  crop.mode = cloud::CropOptions::Mode::Segmentation;
  for (const auto& name : names) {
    const DepthImage depth = ds.read_depth(name);
    const Image16 seg = ds.read_segmentation(name);
    const data::SceneCrop& user_crop = cropper.for_scene(name);
    for (int k = 0; k < o.warmup + o.iters; ++k) {
      const PredictResult r = pred->predict_depth(depth, ds.camera(), o.predict, user_crop.options,
                                                  user_crop.segmentation());
      if (k < o.warmup) continue;
      pre.push_back(r.timings.preprocess_ms);
      net.push_back(r.timings.network_ms);
      clu.push_back(r.timings.cluster_ms);
      avg.push_back(r.timings.averaging_ms);
      ref.push_back(r.timings.refine_ms);
      pick.push_back(r.timings.pick_ms);
      e2e.push_back(r.timings.end_to_end_ms);
      dets += static_cast<double>(r.detections.size());
      ++rep.runs;
    }
    // Perfect predictions on N network points of the same scene.
    const auto gt = ds.read_ground_truth(name);
    const auto pc = cloud::depth_to_cloud(depth, ds.camera(), crop, &seg);
    if (pc.empty()) continue;
    cloud::SampleOptions so;
    so.num_points = static_cast<size_t>(rep.num_points);
    so.visibility = cloud::VisibilityLabel::OcclusionRate;
    so.seed = o.seed;
    const cloud::Sample s = cloud::make_sample(pc, seg, gt, ds.camera(), so);
    cluster::PointPredictions p;
    p.num_points = static_cast<int64_t>(s.num_points());
    p.points = &s.xyz;
    p.centres = s.centre.data();
    p.rotations = s.rotation.data();
    p.visibility = s.visibility.data();
    PredictOptions po = o.predict;
    po.icp = false;
    po.pick_order = false;
    for (int k = 0; k < o.warmup + o.iters; ++k) {
      const PredictResult r = detect_instances(p, classes, ds.camera(), po);
      if (k < o.warmup) continue;
      pclu.push_back(r.timings.cluster_ms);
      pavg.push_back(r.timings.averaging_ms);
      pinst += static_cast<double>(r.detections.size());
    }
  }
  rep.scenes = static_cast<int>(names.size());
  rep.median.preprocess_ms = median(pre);
  rep.median.network_ms = median(net);
  rep.median.cluster_ms = median(clu);
  rep.median.averaging_ms = median(avg);
  rep.median.refine_ms = median(ref);
  rep.median.pick_ms = median(pick);
  rep.median.end_to_end_ms = median(e2e);
  rep.mean_detections = rep.runs ? dets / rep.runs : 0;
  rep.perfect_cluster_ms = median(pclu);
  rep.perfect_averaging_ms = median(pavg);
  rep.perfect_instances = pclu.empty() ? 0 : pinst / static_cast<double>(pclu.size());
  std::ifstream la("/proc/loadavg");
  la >> rep.load_average[0] >> rep.load_average[1] >> rep.load_average[2];
  return rep;
}

nlohmann::json to_json(const PredictBenchReport& r) {
  nlohmann::json j = r.median.to_json();
  j["model"] = r.model;
  j["preset"] = r.preset;
  j["crop"] = r.crop;
  j["num_points"] = r.num_points;
  j["scenes"] = r.scenes;
  j["runs"] = r.runs;
  j["mean_detections"] = r.mean_detections;
  j["perfect_cluster_ms"] = r.perfect_cluster_ms;
  j["perfect_averaging_ms"] = r.perfect_averaging_ms;
  j["perfect_instances"] = r.perfect_instances;
  j["load_average"] = {r.load_average[0], r.load_average[1], r.load_average[2]};
  j["torch_threads"] = r.torch_threads;
  j["hardware_threads"] = r.hardware_threads;
  j["statistic"] = "median over runs, wall-clock milliseconds";
  return j;
}

std::string to_text(const PredictBenchReport& r) {
  const auto& m = r.median;
  return fmt::format(
      "model {} (preset {}, {} points), {} scenes, {} timed runs, torch threads {} of {} "
      "hardware threads, load average {:.2f} {:.2f} {:.2f}\n"
      "median wall ms: preprocess {:.1f} | network {:.1f} | cluster {:.2f} | averaging {:.2f} | "
      "refine {:.1f} | pick {:.2f} | end to end {:.1f}   ({:.1f} detections)\n"
      "perfect predictions: cluster {:.2f} ms, averaging {:.2f} ms, {:.1f} instances\n",
      r.model, r.preset, r.num_points, r.scenes, r.runs, r.torch_threads, r.hardware_threads,
      r.load_average[0], r.load_average[1], r.load_average[2], m.preprocess_ms, m.network_ms,
      m.cluster_ms, m.averaging_ms, m.refine_ms, m.pick_ms, m.end_to_end_ms, r.mean_detections,
      r.perfect_cluster_ms, r.perfect_averaging_ms, r.perfect_instances);
}

}  // namespace pprnet::infer
