#include "pprnet/infer/predictor.h"

#include "pprnet/cloud/normals.h"
#include "pprnet/cloud/tiles.h"
#include "pprnet/core/error.h"
#include "pprnet/core/log.h"
#include "pprnet/core/stopwatch.h"
#include "pprnet/io/mesh_io.h"
#include "pprnet/io/poseutils_io.h"
#include "pprnet/model/checkpoint.h"
#include "pprnet/model/pprnet_net.h"

#include <torch/torch.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <mutex>

namespace pprnet::infer {
namespace {

namespace fs = std::filesystem;

// The predictions of the points whose `keep` is 1, in order.
NetworkPredictions keep_points(NetworkPredictions in, const std::vector<uint8_t>& keep) {
  PPRNET_CHECK(static_cast<int64_t>(keep.size()) == in.size(), "keep_points: {} flags for {} points",
               keep.size(), in.size());
  NetworkPredictions out;
  auto pick = [&](const auto& v, auto& o, size_t width) {
    if (v.empty()) return;
    for (size_t i = 0; i < keep.size(); ++i)
      if (keep[i]) o.insert(o.end(), v.begin() + i * width, v.begin() + (i + 1) * width);
  };
  pick(in.points, out.points, 1);
  pick(in.centres, out.centres, 3);
  pick(in.rotations, out.rotations, 9);
  pick(in.visibility, out.visibility, 1);
  pick(in.classes, out.classes, 1);
  pick(in.confidence, out.confidence, 1);
  return out;
}

}  // namespace

cluster::PointPredictions NetworkPredictions::view() const {
  cluster::PointPredictions p;
  p.num_points = size();
  p.points = &points;
  p.centres = centres.data();
  p.rotations = rotations.data();
  p.visibility = visibility.data();
  p.classes = classes.empty() ? nullptr : classes.data();
  p.confidence = confidence.empty() ? nullptr : confidence.data();
  return p;
}

std::string find_class_mesh(const std::string& dir, const std::string& name, int num_classes) {
  if (dir.empty()) return "";
  const fs::path d(dir);
  for (const fs::path& p : {d / "objects" / name / "mesh.ply", d / name / "mesh.ply"})
    if (fs::is_regular_file(p)) return p.string();
  if (num_classes == 1 && fs::is_regular_file(d / "mesh.ply")) return (d / "mesh.ply").string();
  return "";
}

std::vector<ClassInfo> classes_from_meta(const nlohmann::json& meta, const std::string& where,
                                         const std::string& objects_dir) {
  PPRNET_CHECK(meta.is_object() && meta.contains("classes") && meta["classes"].is_array() &&
                   !meta["classes"].empty(),
               "{}: the checkpoint's meta has no \"classes\" list (name and poseutils per "
               "class, written by `pprnet train`)",
               where);
  const auto& list = meta["classes"];
  const int nc = static_cast<int>(list.size());
  if (!objects_dir.empty())
    PPRNET_CHECK(fs::is_directory(objects_dir), "objects folder {} does not exist", objects_dir);
  std::vector<ClassInfo> out;
  for (int c = 0; c < nc; ++c) {
    const std::string w = fmt::format("{}: meta.classes[{}]", where, c);
    const auto& e = list[c];
    PPRNET_CHECK(e.is_object() && e.contains("name") && e["name"].is_string(),
                 "{}: missing string field \"name\"", w);
    PPRNET_CHECK(e.contains("poseutils"), "{}: missing field \"poseutils\"", w);
    const std::string name = e["name"].get<std::string>();
    const PoseUtils pu = io::poseutils_from_json(e["poseutils"], w + ".poseutils");
    TriangleMesh mesh;
    const std::string mp = find_class_mesh(objects_dir, name, nc);
    if (!mp.empty())
      mesh = io::load_mesh(mp);
    else if (!objects_dir.empty())
      log::warn("no mesh for class '{}' in {} (ICP unavailable for it)", name, objects_dir);
    out.push_back(ClassInfo::make(name, pu, std::move(mesh)));
  }
  return out;
}

struct Predictor::Impl {
  model::PPRNet net{nullptr};
  model::NetConfig config;
  std::vector<ClassInfo> classes;
  std::string path;
  mutable std::mutex net_mutex;
};

Predictor::Predictor(const std::string& model_path, const PredictorSetup& setup)
    : impl_(std::make_unique<Impl>()) {
  PPRNET_CHECK(fs::is_regular_file(model_path), "model file {} does not exist", model_path);
  if (setup.threads > 0) torch::set_num_threads(setup.threads);
  model::LoadedModel m = model::load_model(model_path);
  impl_->net = m.net;
  impl_->net->eval();
  impl_->config = impl_->net->config();
  impl_->path = model_path;
  impl_->classes = classes_from_meta(m.meta, model_path, setup.objects_dir);
  PPRNET_CHECK(static_cast<int64_t>(impl_->classes.size()) == impl_->config.num_classes,
               "{}: meta lists {} classes but the network has {}", model_path,
               impl_->classes.size(), impl_->config.num_classes);
}

Predictor::Predictor(const model::NetConfig& config, std::vector<ClassInfo> classes, uint64_t seed,
                     int threads)
    : impl_(std::make_unique<Impl>()) {
  config.validate();
  PPRNET_CHECK(static_cast<int64_t>(classes.size()) == config.num_classes,
               "Predictor: {} classes given for a network of {}", classes.size(),
               config.num_classes);
  if (threads > 0) torch::set_num_threads(threads);
  torch::manual_seed(seed);
  impl_->net = model::PPRNet(config);
  impl_->net->eval();
  impl_->config = config;
  impl_->classes = std::move(classes);
}

Predictor::~Predictor() = default;
Predictor::Predictor(Predictor&&) noexcept = default;
Predictor& Predictor::operator=(Predictor&&) noexcept = default;

const model::NetConfig& Predictor::config() const { return impl_->config; }
const std::vector<ClassInfo>& Predictor::classes() const { return impl_->classes; }
const std::string& Predictor::model_path() const { return impl_->path; }

NetworkPredictions Predictor::run_network(const PointSet& points, int64_t passes,
                                          const PointSet* normals) const {
  const int64_t n = static_cast<int64_t>(points.size());
  PPRNET_CHECK(n >= 1, "run_network: need N >= 1 points, got none");
  PPRNET_CHECK(passes >= 1 && n % passes == 0,
               "run_network: {} points do not split into {} samples of equal size", n, passes);
  const bool wants_normals = impl_->config.point_features == "normals";
  PPRNET_CHECK(wants_normals == (normals != nullptr),
               wants_normals ? "run_network: the network reads normals; none were given"
                             : "run_network: normals given to a network that does not read them");
  PPRNET_CHECK(!normals || normals->size() == points.size(),
               "run_network: {} normals for {} points", normals ? normals->size() : 0,
               points.size());
  NetworkPredictions out;
  out.points = points;
  // Read in place (PointSet is [N, 3] packed floats); the forward pass does
  // not write its input.
  const torch::Tensor in =
      torch::from_blob(const_cast<float*>(points.data()->data()), {passes, n / passes, 3},
                       torch::kFloat32);
  model::NetOutput o;
  {
    std::lock_guard<std::mutex> lock(impl_->net_mutex);
    torch::NoGradGuard ng;
    torch::Tensor features;  // [passes, 3, N / passes]
    if (normals)
      features = torch::from_blob(const_cast<float*>(normals->data()->data()),
                                  {passes, n / passes, 3}, torch::kFloat32)
                     .transpose(1, 2)
                     .contiguous();
    o = impl_->net->forward(in, features);
  }
  auto copy = [](const torch::Tensor& t, std::vector<float>& v) {
    const torch::Tensor c = t.to(torch::kFloat32).contiguous();
    v.assign(c.data_ptr<float>(), c.data_ptr<float>() + c.numel());
  };
  copy(o.centres, out.centres);
  copy(o.rotations, out.rotations);
  copy(o.visibility, out.visibility);
  if (o.confidence.defined()) copy(torch::sigmoid(o.confidence), out.confidence);
  if (o.logits.defined()) {
    const torch::Tensor a = o.logits.argmax(-1).to(torch::kInt64).contiguous();
    out.classes.assign(a.data_ptr<int64_t>(), a.data_ptr<int64_t>() + a.numel());
  }
  return out;
}

PredictResult Predictor::predict_depth(const DepthImage& depth, const Camera& camera,
                                       const PredictOptions& options,
                                       const cloud::CropOptions& crop,
                                       const Image16* segmentation) const {
  const Stopwatch t0;
  PPRNET_CHECK(depth.channels == 1, "depth image has {} channels (expected 1)", depth.channels);
  PPRNET_CHECK(depth.width == camera.width && depth.height == camera.height,
               "depth image is {}x{} but the camera is {}x{}", depth.width, depth.height,
               camera.width, camera.height);
  cloud::PointCloud pc = cloud::depth_to_cloud(depth, camera, crop, segmentation);
  const double ms = t0.ms();
  PredictResult r = predict_cloud(std::move(pc), camera, options);
  r.timings.preprocess_ms += ms;
  r.timings.end_to_end_ms += ms;
  return r;
}

PredictResult Predictor::predict_cloud(cloud::PointCloud pc, const Camera& camera,
                                       const PredictOptions& options) const {
  const Stopwatch t_all;
  options.validate();
  Stopwatch t0;
  const size_t dropped = cloud::remove_non_finite(pc);
  if (dropped > 0) log::warn("dropped {} points of the input cloud that are non-finite (NaN/Inf) or farther "
              "than {:g} m",
              dropped, cloud::kMaxPointCoordinate);
  const int64_t n =
      options.num_points > 0 ? options.num_points : static_cast<int64_t>(impl_->config.npoints);
  // network_passes samples of n points (seeds seed, seed + 1, ...), one batch;
  // with tiles, one sample per tile and pass, drawn from the tile's window.
  const int64_t passes = options.network_passes;
  // A point-features network: each drawn point's normal, estimated among
  // the whole cropped cloud's points (the training samples' way; the pixel
  // grid for a depth image, cloud/normals.h), once per distinct point.
  const bool normals = impl_->config.point_features == "normals";
  // drawn[k]: the cloud index of the network's k-th point (all samples).
  std::vector<int32_t> drawn;
  std::vector<uint8_t> votes;  // tiled: 1 where the sampled point lies in its tile's core
  int64_t samples = 0;
  if (!pc.empty()) {
    if (options.tiles == 1) {
      drawn.reserve(static_cast<size_t>(passes * n));
      for (int64_t k = 0; k < passes; ++k) {
        const auto idx =
            cloud::resample_indices(pc.points, static_cast<size_t>(n), cloud::Resample::Random,
                                    options.seed + static_cast<uint64_t>(k));
        drawn.insert(drawn.end(), idx.begin(), idx.end());
      }
      samples = passes;
    } else {
      double margin = options.tile_margin;
      if (margin <= 0)
        for (const auto& c : impl_->classes) margin = std::max(margin, 0.5 * c.diameter);
      const auto tiles = cloud::make_tiles(pc.points, options.tiles, margin);
      std::vector<PointSet> window_points;  // each window's points, gathered once for every pass
      for (const auto& tile : tiles) window_points.push_back(cloud::gather(pc.points, tile.window));
      for (int64_t k = 0; k < passes; ++k)
        for (size_t t = 0; t < tiles.size(); ++t) {
          const auto& tile = tiles[t];
          const auto idx = cloud::resample_indices(
              window_points[t], static_cast<size_t>(n), cloud::Resample::Random,
              options.seed + static_cast<uint64_t>(k * static_cast<int64_t>(tiles.size()) +
                                                   static_cast<int64_t>(t)));
          for (int32_t i : idx) {
            drawn.push_back(static_cast<int32_t>(tile.window[static_cast<size_t>(i)]));
            votes.push_back(tile.in_core[static_cast<size_t>(i)]);
          }
          ++samples;
        }
    }
  }
  const PointSet net_points = cloud::gather(pc.points, drawn);
  PointSet net_normals;
  if (normals && !drawn.empty()) {
    std::vector<int32_t> distinct = drawn;
    std::sort(distinct.begin(), distinct.end());
    distinct.erase(std::unique(distinct.begin(), distinct.end()), distinct.end());
    cloud::NormalOptions normal_options;
    normal_options.k = static_cast<size_t>(impl_->config.normal_neighbours);
    const PointSet found = cloud::estimate_normals_at(pc, camera, distinct, normal_options);
    PointSet by_point(pc.size());
    for (size_t j = 0; j < distinct.size(); ++j) by_point[static_cast<size_t>(distinct[j])] = found[j];
    net_normals = cloud::gather(by_point, drawn);
  }
  const double pre_ms = t0.ms();

  NetworkPredictions np;
  double net_ms = 0;
  if (!net_points.empty()) {
    t0.reset();
    np = run_network(net_points, samples, normals ? &net_normals : nullptr);
    net_ms = t0.ms();
  }
  // Every pass votes: the cluster sizes scale with the votes per point of
  // the cloud, `passes` untiled; tiled, the core points' votes over n.
  double scale = static_cast<double>(passes);
  if (!votes.empty()) {
    np = keep_points(std::move(np), votes);
    scale = static_cast<double>(np.size()) / static_cast<double>(n);
  }
  PredictOptions o = options;
  o.min_members = std::max<int64_t>(1, std::llround(static_cast<double>(o.min_members) * scale));
  o.min_bin_freq = std::max(1, static_cast<int>(std::lround(o.min_bin_freq * scale)));
  // ICP fits to the whole (cropped) cloud, not only the network's N points.
  PredictResult r = detect_instances(np.view(), impl_->classes, camera, o, &pc.points);
  r.cloud_points = static_cast<int64_t>(pc.size());
  r.dropped_non_finite = static_cast<int64_t>(dropped);
  r.timings.preprocess_ms = pre_ms;
  r.timings.network_ms = net_ms;
  r.timings.end_to_end_ms = t_all.ms();
  return r;
}

}  // namespace pprnet::infer
