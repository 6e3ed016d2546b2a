#include "pprnet/train/trainer.h"

#include "pprnet/cloud/normals.h"
#include "pprnet/core/error.h"
#include "pprnet/core/log.h"
#include "pprnet/core/progress.h"
#include "pprnet/core/stopwatch.h"
#include "pprnet/draw/curve_plot.h"
#include "pprnet/io/json_io.h"
#include "pprnet/io/poseutils_io.h"
#include "pprnet/model/checkpoint.h"
#include "pprnet/model/class_symmetry.h"
#include "pprnet/model/loss.h"
#include "pprnet/model/net_config.h"
#include "pprnet/model/pprnet_net.h"
#include "pprnet/ops/ops.h"

#include <fmt/ranges.h>
#include <torch/torch.h>

#include <algorithm>
#include <cmath>
#include <condition_variable>
#include <filesystem>
#include <fstream>
#include <map>
#include <mutex>
#include <numeric>
#include <random>
#include <thread>

namespace pprnet::train {

namespace fs = std::filesystem;
using nlohmann::json;

double learning_rate_at(const TrainOptions& o, int epoch) {
  const int k = o.decay_epochs > 0 ? epoch / o.decay_epochs : 0;
  return std::max(o.lr * std::pow(o.lr_decay, k), o.lr_min);
}

double bn_momentum_at(const TrainOptions& o, int epoch) {
  const int k = o.decay_epochs > 0 ? epoch / o.decay_epochs : 0;
  return std::max(o.bn_momentum * std::pow(o.bn_decay, k), o.bn_min);
}

namespace {

uint64_t mix(uint64_t a, uint64_t b) {
  uint64_t z = a + 0x9E3779B97F4A7C15ull * (b + 1);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

/// The scene order of an epoch (same on every rank).
std::vector<size_t> epoch_permutation(size_t n, uint64_t seed, int epoch) {
  std::vector<size_t> p(n);
  std::iota(p.begin(), p.end(), 0);
  std::mt19937_64 rng(mix(seed, static_cast<uint64_t>(epoch)));
  std::shuffle(p.begin(), p.end(), rng);
  return p;
}

struct Batch {
  torch::Tensor xyz, centres, rotations, visibility, class_ids;
  torch::Tensor features;  ///< [B, 3, N] normals; undefined without point features
  torch::Tensor weights;  ///< [B, N] 0 for input-only points; undefined when there are none
};

Batch make_batch(const std::vector<cloud::Sample>& samples) {
  const int64_t B = static_cast<int64_t>(samples.size());
  const int64_t N = static_cast<int64_t>(samples.front().num_points());
  Batch b;
  b.xyz = torch::empty({B, N, 3}, torch::kFloat32);
  b.centres = torch::empty({B, N, 3}, torch::kFloat32);
  b.rotations = torch::empty({B, N, 3, 3}, torch::kFloat32);
  b.visibility = torch::empty({B, N}, torch::kFloat32);
  b.class_ids = torch::empty({B, N}, torch::kInt64);
  const bool normals = !samples.front().normal.empty();
  torch::Tensor normal_rows;  // [B, N, 3], transposed to the network's [B, 3, N] below
  if (normals) normal_rows = torch::empty({B, N, 3}, torch::kFloat32);
  for (int64_t i = 0; i < B; ++i) {
    const auto& s = samples[i];
    PPRNET_CHECK(static_cast<int64_t>(s.num_points()) == N, "samples of one batch differ in size");
    std::copy_n(s.xyz.data()->data(), 3 * s.xyz.size(), b.xyz[i].data_ptr<float>());
    std::copy(s.centre.begin(), s.centre.end(), b.centres[i].data_ptr<float>());
    std::copy(s.rotation.begin(), s.rotation.end(), b.rotations[i].data_ptr<float>());
    std::copy(s.visibility.begin(), s.visibility.end(), b.visibility[i].data_ptr<float>());
    if (normals) {
      PPRNET_CHECK(s.normal.size() == 3 * s.num_points(), "samples of one batch differ in normals");
      std::copy(s.normal.begin(), s.normal.end(), normal_rows[i].data_ptr<float>());
    }
    int64_t* c = b.class_ids[i].data_ptr<int64_t>();
    for (int64_t k = 0; k < N; ++k) c[k] = s.instance[k] < 0 ? -1 : s.class_id[k];
    for (int64_t k = 0; k < N; ++k) {
      if (s.instance[k] != cloud::kIgnoredInstance) continue;
      if (!b.weights.defined()) b.weights = torch::ones({B, N}, torch::kFloat32);
      b.weights.data_ptr<float>()[i * N + k] = 0.0f;
    }
  }
  if (normals) b.features = normal_rows.transpose(1, 2).contiguous();
  return b;
}

/// Builds the batches of upcoming steps in worker threads, at most
/// `ahead` steps in advance; get(step) blocks until that step's batch is ready.
class BatchLoader {
 public:
  using Producer = std::function<Batch(int64_t step)>;
  BatchLoader(Producer produce, int64_t first, int64_t last, int workers, int ahead = 4)
      : produce_(std::move(produce)), next_(first), last_(last), ahead_(ahead) {
    for (int w = 0; w < std::max(1, workers); ++w) threads_.emplace_back([this] { run(); });
  }
  ~BatchLoader() {
    {
      std::lock_guard<std::mutex> lk(mu_);
      stop_ = true;
    }
    cv_.notify_all();
    for (auto& t : threads_) t.join();
  }
  Batch get(int64_t step) {
    std::unique_lock<std::mutex> lk(mu_);
    consumer_at_ = step;
    cv_.notify_all();
    cv_.wait(lk, [&] { return ready_.count(step) || !error_.empty(); });
    if (!error_.empty()) fail("{}", error_);
    Batch b = std::move(ready_[step]);
    ready_.erase(step);
    consumer_at_ = step + 1;
    cv_.notify_all();
    return b;
  }

 private:
  void run() {
    for (;;) {
      int64_t step;
      {
        std::unique_lock<std::mutex> lk(mu_);
        cv_.wait(lk, [&] { return stop_ || (next_ < last_ && next_ < consumer_at_ + ahead_); });
        if (stop_) return;
        step = next_++;
      }
      try {
        Batch b = produce_(step);
        std::lock_guard<std::mutex> lk(mu_);
        ready_[step] = std::move(b);
      } catch (const std::exception& e) {
        std::lock_guard<std::mutex> lk(mu_);
        if (error_.empty()) error_ = e.what();
      }
      cv_.notify_all();
    }
  }
  Producer produce_;
  int64_t next_, last_, ahead_, consumer_at_ = 0;
  std::map<int64_t, Batch> ready_;
  std::string error_;
  bool stop_ = false;
  std::mutex mu_;
  std::condition_variable cv_;
  std::vector<std::thread> threads_;
};

struct Terms {
  double total = 0, translation = 0, rotation = 0, visibility = 0, semantic = 0, confidence = 0;
  void add(const model::LossTerms& t, double w) {
    if (t.confidence.defined()) confidence += w * t.confidence.item<double>();
    total += w * t.total.item<double>();
    translation += w * t.translation.item<double>();
    rotation += w * t.rotation.item<double>();
    visibility += w * t.visibility.item<double>();
    if (t.semantic.defined()) semantic += w * t.semantic.item<double>();
  }
  json to_json() const {
    return {{"loss", total}, {"translation", translation}, {"rotation", rotation},
            {"visibility", visibility}, {"semantic", semantic}, {"confidence", confidence}};
  }
};

/// Mean over the batch of per-sample losses; returns the differentiable total.
torch::Tensor batch_loss(const model::NetOutput& out, const Batch& b,
                         const std::vector<model::ClassSymmetry>& classes,
                         const model::LossOptions& lo, Terms& terms) {
  const int64_t B = b.xyz.size(0);
  torch::Tensor total;
  for (int64_t i = 0; i < B; ++i) {
    model::LossTargets t;
    t.centres = b.centres.narrow(0, i, 1);
    t.rotations = b.rotations.narrow(0, i, 1);
    t.visibility = b.visibility.narrow(0, i, 1);
    t.class_ids = b.class_ids.narrow(0, i, 1);
    if (b.weights.defined()) t.point_weights = b.weights.narrow(0, i, 1);
    const model::LossTerms lt = model::compute_loss(out.sample(i), t, classes, lo);
    terms.add(lt, 1.0 / static_cast<double>(B));
    total = total.defined() ? total + lt.total : lt.total;
  }
  return total / static_cast<double>(B);
}

void set_lr(torch::optim::Adam& opt, double lr) {
  for (auto& g : opt.param_groups()) static_cast<torch::optim::AdamOptions&>(g.options()).lr(lr);
}

/// Keeps the metrics lines up to `step` (after a resume), returns them.
std::vector<json> load_metrics(const std::string& path, int64_t max_step) {
  std::vector<json> lines;
  std::ifstream in(path);
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty()) continue;
    try {
      json j = json::parse(line);
      if (j.value("step", int64_t{0}) <= max_step) lines.push_back(std::move(j));
    } catch (const std::exception&) {
      // A line cut by a kill: dropped.
    }
  }
  return lines;
}

/// Removes what an interrupted atomic write leaves (io::write_file_atomic's
/// ".NAME.tmpXXXXXX" files) from the run folder.
void remove_stale_temporaries(const fs::path& run) {
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(run, ec)) {
    const std::string name = e.path().filename().string();
    const auto at = name.rfind(".tmp");
    if (name.size() > 1 && name[0] == '.' && at != std::string::npos && at > 1 &&
        name.size() - at == 10 && e.is_regular_file()) {
      std::error_code rm;
      fs::remove(e.path(), rm);
      if (!rm) log::info("removed {} (left by an interrupted write)", e.path().string());
    }
  }
}

void write_metrics(const std::string& path, const std::vector<json>& lines) {
  std::string s;
  for (const auto& j : lines) s += j.dump() + "\n";
  io::write_file_atomic(path, s);
}

void draw_curve(const std::string& path, const std::vector<json>& lines) {
  draw::CurveSeries tr{"TRAIN", {30, 90, 200}, {}, {}}, va{"VALIDATION", {220, 60, 30}, {}, {}};
  draw::CurveSeries tr_epoch{"TRAIN (EPOCH)", {40, 160, 60}, {}, {}};
  for (const auto& j : lines) {
    const double step = j.value("step", 0.0);
    if (j.value("kind", "") == "step") {
      tr.x.push_back(step);
      tr.y.push_back(j.value("loss", 0.0));
    } else if (j.value("kind", "") == "epoch") {
      tr_epoch.x.push_back(step);
      tr_epoch.y.push_back(j.value("train_loss", 0.0));
      if (j.contains("val_loss")) {
        va.x.push_back(step);
        va.y.push_back(j["val_loss"].get<double>());
      }
    }
  }
  std::vector<draw::CurveSeries> s{tr, tr_epoch};
  if (!va.x.empty()) s.push_back(va);
  draw::write_curve_png(path, s, "PPR-NET TRAINING LOSS");
}

}  // namespace

TrainReport train(const TrainOptions& o) {
  const Stopwatch t_start;
  PPRNET_CHECK(!o.data_dirs.empty(), "train: --data is required");
  PPRNET_CHECK(!o.out_dir.empty(), "train: --out is required");
  PPRNET_CHECK(o.epochs >= 1, "--epochs must be at least 1, got {}", o.epochs);
  PPRNET_CHECK(o.batch >= 1, "--batch must be at least 1, got {}", o.batch);
  PPRNET_CHECK(o.checkpoint_every >= 1, "checkpoint interval must be at least 1 step");
  ops::use_all_cores();  // Debian LibTorch defaults to one intra-op thread here
  Distributed dist(o.distributed);
  const bool chief = dist.rank() == 0;
  const int W = dist.world_size();

  const fs::path run(o.out_dir);
  const std::string last_path = (run / "last.ckpt").string();
  const std::string best_path = (run / "best.ckpt").string();
  const std::string metrics_path = (run / "metrics.jsonl").string();
  const bool have_last = fs::exists(last_path);
  PPRNET_CHECK(o.resume || !have_last,
               "{}: the run folder already holds a training (last.ckpt); pass --resume to "
               "continue it or choose another --out",
               o.out_dir);
  std::error_code ec;
  fs::create_directories(run, ec);
  PPRNET_CHECK(!ec, "{}: cannot create the run folder ({})", o.out_dir, ec.message());
  if (chief) remove_stale_temporaries(run);

  // Network configuration.
  model::NetConfig cfg;
  const bool init = !(o.resume && have_last) && !o.init_from.empty();
  int64_t init_classes = 0, init_points = 0;  // of the --init-from checkpoint
  bool init_confidence = false;               // its network has a confidence head
  int64_t init_features = 0;                  // its input feature channels
  if (o.resume && have_last) {
    cfg = model::read_checkpoint_config(last_path);
  } else if (init) {
    cfg = model::read_checkpoint_config(o.init_from);  // the network of the weights
    init_classes = cfg.num_classes;
    init_points = cfg.npoints;
    init_confidence = cfg.has_confidence_head();
    init_features = cfg.input_feature_dims;
  } else if (!o.config_override.is_null() && !o.config_override.empty()) {
    cfg = model::net_config_from_json(o.config_override, "config override");
  } else {
    cfg = model::preset_by_name(o.preset.empty() ? "fast" : o.preset);
  }
  if (!o.rotation_output.empty()) {
    if ((o.resume && have_last) || init)
      PPRNET_CHECK(o.rotation_output == cfg.rotation_output,
                   "--rotation {}: {} has a rotation head of \"{}\" output; drop --rotation or "
                   "start a new run from random weights",
                   o.rotation_output, (o.resume && have_last) ? last_path : o.init_from,
                   cfg.rotation_output);
    cfg.rotation_output = o.rotation_output;
  }

  if (o.num_points > 0) {
    PPRNET_CHECK(!(o.resume && have_last) || o.num_points == cfg.npoints,
                 "--num-points {}: the run in {} trains on {} points; drop --num-points to "
                 "continue it",
                 o.num_points, last_path, cfg.npoints);
    cfg.npoints = o.num_points;
  }
  if (o.confidence_head) {
    PPRNET_CHECK(!(o.resume && have_last) || cfg.has_confidence_head(),
                 "--confidence-head: the run in {} was started without one; drop "
                 "--confidence-head to continue it, or start a new run with --init-from",
                 last_path);
    if (!cfg.has_confidence_head()) cfg.confidence_head = model::kConfidenceHeadWidths;
  }
  if (!o.point_features.empty()) {
    if (!cfg.point_features.empty()) {  // the resumed or given network's own
      PPRNET_CHECK(o.point_features == cfg.point_features,
                   "--point-features {}: {} reads point features \"{}\"; drop --point-features "
                   "to continue it",
                   o.point_features, (o.resume && have_last) ? last_path : o.init_from,
                   cfg.point_features);
    } else {
      PPRNET_CHECK(!(o.resume && have_last),
                   "--point-features {}: the run in {} reads none; drop --point-features to "
                   "continue it, or start a new run with --init-from",
                   o.point_features, last_path);
      cfg.point_features = o.point_features;
      cfg.input_feature_dims = model::point_feature_dims(o.point_features);
      cfg.normal_neighbours = static_cast<int64_t>(cloud::NormalOptions{}.k);
    }
  }
  PPRNET_CHECK(cfg.point_features == "normals" || cfg.input_feature_dims == 0,
               "the network reads {} input feature channels that training cannot supply "
               "(point_features \"{}\"; only \"normals\" is built)",
               cfg.input_feature_dims, cfg.point_features);
  if (o.resume && have_last) {
    PPRNET_CHECK(o.preset.empty() || o.preset == cfg.preset,
                 "--resume: {} was trained with preset \"{}\", not \"{}\"; drop --preset (or "
                 "give --preset {}) to continue it, or start a new run with another --out",
                 last_path, cfg.preset, o.preset, cfg.preset);
    if (!o.config_override.is_null() && !o.config_override.empty()) {
      model::NetConfig want = model::net_config_from_json(o.config_override, "config override");
      want.num_classes = cfg.num_classes;
      want.rotation_output = cfg.rotation_output;  // checked above
      want.confidence_head = cfg.confidence_head;  // the run's (checked above)
      want.point_features = cfg.point_features;    // the run's (checked above)
      want.input_feature_dims = cfg.input_feature_dims;
      want.normal_neighbours = cfg.normal_neighbours;
      if (o.num_points > 0) want.npoints = o.num_points;  // checked above too
      json a = model::to_json(want), b = model::to_json(cfg);
      a.erase("bn_momentum");  // a schedule, not the architecture
      b.erase("bn_momentum");
      PPRNET_CHECK(a == b,
                   "--resume: the network configuration given differs from the one {} was "
                   "trained with",
                   last_path);
    }
  }

  // Data.
  SampleSetOptions so = o.samples;
  so.num_points = static_cast<size_t>(cfg.npoints);
  so.normal_neighbours =
      cfg.point_features == "normals" ? static_cast<size_t>(cfg.normal_neighbours) : 0;
  so.cache_points = std::max(so.cache_points, so.num_points);
  so.progress = o.progress && chief;
  const std::string cache = o.cache_dir.empty() ? (run / "cache").string() : o.cache_dir;
  const SampleSet train_set(o.data_dirs, cache, so);
  const std::string data_name = fmt::format("{}", fmt::join(o.data_dirs, ", "));
  const json data_json = o.data_dirs.size() == 1 ? json(o.data_dirs[0]) : json(o.data_dirs);
  std::optional<SampleSet> val_set;
  if (!o.val_dir.empty()) {
    SampleSetOptions vo = so;  // the validation loss is every scene's
    vo.min_instances = 0;
    val_set.emplace(o.val_dir, cache, vo);
  }
  if (!(o.resume && have_last)) cfg.num_classes = train_set.num_classes();
  PPRNET_CHECK(cfg.num_classes == train_set.num_classes(),
               "the checkpoint's network has {} classes but {} has {}", cfg.num_classes,
               data_name, train_set.num_classes());
  cfg.validate();

  std::vector<model::ClassSymmetry> classes;
  json class_meta = json::array();
  for (int c = 0; c < train_set.num_classes(); ++c) {
    classes.push_back(model::ClassSymmetry::from_pose_utils(train_set.poseutils()[c]));
    class_meta.push_back({{"name", train_set.class_names()[c]},
                          {"poseutils", io::poseutils_to_json(train_set.poseutils()[c])}});
  }
  model::LossOptions lo;
  lo.translation_weight = o.w_translation;
  lo.rotation_weight = o.w_rotation;
  lo.visibility_weight = o.w_visibility;
  lo.semantic_weight = o.w_semantic;
  lo.class_balance = o.class_balance;
  lo.size_norm = o.size_norm;
  lo.visibility_power = o.visibility_power;
  for (int c = 0; c < train_set.num_classes(); ++c) {
    const double s = train_set.poseutils()[c].distance_threshold;
    PPRNET_CHECK(o.size_norm == 0 || (std::isfinite(s) && s > 0),
                 "--size-norm: class '{}' of {} has no pass threshold (poseutils "
                 "distance_threshold {})",
                 train_set.class_names()[c], data_name, s);
    lo.class_sizes.push_back(s);
  }
  lo.confidence_weight = o.w_confidence;

  torch::manual_seed(o.seed);
  model::PPRNet net(cfg);
  torch::optim::Adam opt(net->parameters(), torch::optim::AdamOptions(o.lr));
  int64_t step = 0;
  json resumed_meta = json::object();
  if (o.resume && have_last) {
    step = model::load_checkpoint(last_path, net, &opt);
    resumed_meta = model::load_model(last_path).meta;  // small: only the meta is used
    if (resumed_meta.contains("seed") && resumed_meta["seed"].is_number_unsigned())
      PPRNET_CHECK(resumed_meta["seed"].get<uint64_t>() == o.seed,
                   "--resume: {} was trained with --seed {}, not {}: the data order would "
                   "change; give --seed {}",
                   last_path, resumed_meta["seed"].get<uint64_t>(), o.seed,
                   resumed_meta["seed"].get<uint64_t>());
    // The scene set fixes the data order: a resume on other scenes is refused
    // (a checkpoint without the field was trained on every scene).
    const int was = resumed_meta.value("min_instances", 0);
    PPRNET_CHECK(was == o.samples.min_instances,
                 "--resume: {} was trained with --min-instances {}, not {}: the scenes and "
                 "their order would change; give --min-instances {}",
                 last_path, was, o.samples.min_instances, was);
    if (chief) log::info("resuming {} at step {}", last_path, step);
  } else if (init) {
    // Weights only; a fresh schedule. A checkpoint with another number of
    // classes (a single-part model starting a mixed bin) gives what fits;
    // one with another point count, all of its weights.
    if (init_classes == cfg.num_classes && init_points == cfg.npoints &&
        init_confidence == cfg.has_confidence_head() && init_features == cfg.input_feature_dims) {
      model::load_checkpoint(o.init_from, net, nullptr);
      if (chief) log::info("initialised from the weights of {}", o.init_from);
    } else {
      const auto fresh = model::init_matching_weights(o.init_from, net);
      if (chief && init_features != cfg.input_feature_dims)
        log::info("the input layers of {} (sa0, fp0) grown by {} zero columns for the point "
                  "features \"{}\"",
                  o.init_from, cfg.input_feature_dims - init_features, cfg.point_features);
      if (chief && fresh.empty() && init_points == cfg.npoints)
        log::info("initialised from the weights of {}", o.init_from);
      else if (chief && fresh.empty())
        log::info("initialised from the weights of {} (trained on {} points, now {})",
                  o.init_from, init_points, cfg.npoints);
      else if (chief)
        log::info("initialised from the weights of {} where they fit ({} tensors left fresh: a "
                  "new semantic or confidence head and the heads' first layers)",
                  o.init_from, fresh.size());
    }
  }
  {
    std::vector<torch::Tensor> params;
    for (auto& p : net->parameters()) params.push_back(p.data());
    for (auto& b : net->buffers()) params.push_back(b.data());
    dist.broadcast(params, 0);
  }

  const int64_t n = static_cast<int64_t>(train_set.size());
  const int64_t global_batch = static_cast<int64_t>(o.batch) * W;
  const int64_t steps_per_epoch = std::max<int64_t>(1, n / global_batch);
  const int64_t total_steps = o.max_steps >= 0
                                  ? std::min<int64_t>(o.max_steps, steps_per_epoch * o.epochs)
                                  : steps_per_epoch * o.epochs;
  if (chief && n < global_batch)
    log::warn("{} scenes for a global batch of {}: samples repeat within a step", n, global_batch);

  if (chief) {
    json opts_json = {{"data", data_json}, {"val", o.val_dir}, {"preset", cfg.preset},
                      {"epochs", o.epochs}, {"batch", o.batch}, {"lr", o.lr},
                      {"world_size", W}, {"seed", o.seed}, {"config", model::to_json(cfg)},
                      {"class_balance", o.class_balance}, {"size_norm", o.size_norm},
                      {"visibility_power", o.visibility_power},
                      {"loss_weights", {{"translation", o.w_translation},
                                        {"rotation", o.w_rotation},
                                        {"visibility", o.w_visibility},
                                        {"semantic", o.w_semantic}}},
                      {"min_instances", o.samples.min_instances},
                      {"scenes", n}, {"steps_per_epoch", steps_per_epoch}};
    io::write_json_file((run / "options.json").string(), opts_json);
  }
  std::vector<json> metrics = chief ? load_metrics(metrics_path, step) : std::vector<json>{};
  if (chief) write_metrics(metrics_path, metrics);

  // No best yet (+inf) is stored as null (JSON has no infinity).
  double best = std::numeric_limits<double>::infinity();
  if (const auto it = resumed_meta.find("best_loss");
      it != resumed_meta.end() && it->is_number() && std::isfinite(it->get<double>()))
    best = it->get<double>();
  auto meta_for = [&](int64_t at_step, double best_loss) {
    return json{{"epoch", at_step / steps_per_epoch}, {"steps_per_epoch", steps_per_epoch},
                {"best_loss", std::isfinite(best_loss) ? json(best_loss) : json(nullptr)},
                {"classes", class_meta},
                {"data", data_json}, {"preset", cfg.preset}, {"seed", o.seed},
                {"world_size", W}, {"tiles", o.samples.tiles},
                {"min_instances", o.samples.min_instances},
                {"tile_margin", train_set.tile_margin()}};
  };

  // Producer of step s's local batch.
  const auto produce = [&](int64_t s) {
    const int epoch = static_cast<int>(s / steps_per_epoch);
    const int64_t in_epoch = s % steps_per_epoch;
    const auto perm = epoch_permutation(static_cast<size_t>(n), o.seed, epoch);
    std::vector<cloud::Sample> samples;
    for (int64_t k = 0; k < o.batch; ++k) {
      const int64_t pos = in_epoch * global_batch + dist.rank() * o.batch + k;
      const size_t idx = perm[static_cast<size_t>(pos % n)];
      const uint64_t sseed = mix(mix(o.seed, static_cast<uint64_t>(epoch)), static_cast<uint64_t>(pos));
      samples.push_back(train_set.get(idx, sseed, o.augment_enabled ? &o.augment : nullptr));
    }
    return make_batch(samples);
  };

  TrainReport rep;
  rep.start_step = step;
  rep.last_checkpoint = last_path;
  rep.best_checkpoint = best_path;
  Progress progress("train", total_steps - step, "steps");
  progress.set_enabled(o.progress && chief);
  BatchLoader loader(produce, step, total_steps, o.workers);
  Terms epoch_terms;
  int64_t epoch_count = 0;
  int64_t samples_done = 0;
  double compute_s = 0;
  int current_epoch = -1;

  auto validate = [&]() -> std::optional<double> {
    if (!val_set) return std::nullopt;
    torch::NoGradGuard ng;
    net->eval();
    Terms vt;
    const int64_t nv = static_cast<int64_t>(val_set->size());
    int64_t count = 0;
    for (int64_t i0 = 0; i0 < nv; i0 += o.batch) {
      std::vector<cloud::Sample> ss;
      for (int64_t i = i0; i < std::min(nv, i0 + o.batch); ++i)
        ss.push_back(val_set->get(static_cast<size_t>(i), mix(o.seed, 777 + i), nullptr));
      const Batch b = make_batch(ss);
      Terms t;
      batch_loss(net->forward(b.xyz, b.features), b, classes, lo, t);
      vt.total += t.total * static_cast<double>(ss.size());
      count += static_cast<int64_t>(ss.size());
    }
    net->train();
    return vt.total / std::max<int64_t>(1, count);
  };

  net->train();
  StepSplit split;
  while (step < total_steps) {
    const int epoch = static_cast<int>(step / steps_per_epoch);
    if (epoch != current_epoch) {
      current_epoch = epoch;
      set_lr(opt, learning_rate_at(o, epoch));
      net->set_bn_momentum(bn_momentum_at(o, epoch));
    }
    const Batch b = timed_ms(split.loader_ms, [&] { return loader.get(step); });
    const Stopwatch t0;
    opt.zero_grad();
    Terms terms;
    torch::Tensor loss = timed_ms(split.forward_ms, [&] {
      const model::NetOutput out = net->forward(b.xyz, b.features);
      return batch_loss(out, b, classes, lo, terms);
    });
    PPRNET_CHECK(std::isfinite(terms.total),
                 "the loss is not finite at step {} (epoch {}): translation {} rotation {} "
                 "visibility {} semantic {}; last.ckpt is kept as it was",
                 step, epoch, terms.translation, terms.rotation, terms.visibility,
                 terms.semantic);
    timed_ms(split.backward_ms, [&] { loss.backward(); });
    if (dist.enabled()) {
      timed_ms(split.allreduce_ms, [&] {
        std::vector<torch::Tensor> grads;
        for (auto& p : net->parameters())
          if (p.grad().defined()) grads.push_back(p.grad());
        dist.allreduce_mean(grads);
      });
    }
    timed_ms(split.optimizer_ms, [&] { opt.step(); });
    compute_s += t0.s();
    ++split.steps;
    ++step;
    samples_done += o.batch;
    epoch_terms.total += terms.total;
    epoch_terms.translation += terms.translation;
    epoch_terms.rotation += terms.rotation;
    epoch_terms.visibility += terms.visibility;
    epoch_terms.semantic += terms.semantic;
    epoch_terms.confidence += terms.confidence;
    ++epoch_count;
    if (o.after_step) o.after_step(step);

    const double rate = samples_done / std::max(1e-9, compute_s);
    if (chief && (step % o.log_every == 0 || step == total_steps)) {
      json line = terms.to_json();
      line["kind"] = "step";
      line["step"] = step;
      line["epoch"] = epoch;
      line["lr"] = learning_rate_at(o, epoch);
      line["samples_per_s"] = rate * W;
      metrics.push_back(line);
      std::ofstream(metrics_path, std::ios::app) << line.dump() << "\n";
    }
    progress.tick(
        1, fmt::format("epoch {} loss {:.4f} (t {:.4f} r {:.4f} v {:.4f}{}{}) {:.2f} samples/s",
                       epoch, terms.total, terms.translation, terms.rotation, terms.visibility,
                       cfg.num_classes > 1 ? fmt::format(" s {:.4f}", terms.semantic) : "",
                       cfg.has_confidence_head() ? fmt::format(" c {:.4f}", terms.confidence) : "",
                       rate * W));

    const bool epoch_end = step % steps_per_epoch == 0 || step == total_steps;
    if (epoch_end) {
      const double train_loss = epoch_terms.total / std::max<int64_t>(1, epoch_count);
      rep.last_train_loss = train_loss;
      const auto val = validate();
      const double score = val ? *val : train_loss;
      if (chief) {
        json line{{"kind", "epoch"}, {"step", step}, {"epoch", epoch}, {"train_loss", train_loss}};
        if (val) line["val_loss"] = *val;
        metrics.push_back(line);
        std::ofstream(metrics_path, std::ios::app) << line.dump() << "\n";
        if (score < best) {
          best = score;
          // Weights only: best.ckpt is the deployable model (3x smaller).
          model::save_checkpoint(best_path, net, nullptr, step, meta_for(step, best));
        }
        model::save_checkpoint(last_path, net, &opt, step, meta_for(step, best));
        draw_curve((run / "curve.png").string(), metrics);
        log::info("epoch {} done: train loss {:.5f}{} (step {})", epoch, train_loss,
                  val ? fmt::format(", validation loss {:.5f}", *val) : "", step);
      }
      if (step % steps_per_epoch == 0) ++rep.epochs_completed;
      epoch_terms = Terms{};
      epoch_count = 0;
    } else if (chief && step % o.checkpoint_every == 0) {
      model::save_checkpoint(last_path, net, &opt, step, meta_for(step, best));
    }
  }
  progress.finish();
  dist.barrier();
  rep.split = split;
  if (chief && split.steps > 0) {
    // Where this session's steps spent their time (pprnet bench train).
    const double k = 1.0 / static_cast<double>(split.steps);
    json line{{"kind", "timing"},
              {"step", step},
              {"steps", split.steps},
              {"loader_wait_ms", split.loader_ms * k},
              {"forward_ms", split.forward_ms * k},
              {"backward_ms", split.backward_ms * k},
              {"allreduce_ms", split.allreduce_ms * k},
              {"optimizer_ms", split.optimizer_ms * k}};
    std::ofstream(metrics_path, std::ios::app) << line.dump() << "\n";
  }
  rep.steps = step;
  rep.best_loss = best;
  rep.samples_per_s = samples_done / std::max(1e-9, compute_s);
  rep.wall_s = t_start.s();
  return rep;
}

}  // namespace pprnet::train
