#include "data/tiny_dataset.h"
#include "model/model_test_util.h"
#include "pprnet/cloud/normals.h"
#include "pprnet/core/error.h"
#include "pprnet/data/dataset.h"
#include "pprnet/data/generate.h"
#include "pprnet/model/checkpoint.h"
#include "pprnet/model/class_symmetry.h"
#include "pprnet/model/loss.h"
#include "pprnet/model/net_config.h"
#include "pprnet/model/pprnet_net.h"
#include "pprnet/train/distributed.h"
#include "pprnet/train/sample_set.h"
#include "pprnet/train/trainer.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <torch/torch.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>
#include <thread>

#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

extern char** environ;

namespace pprnet::train {
namespace {

namespace fs = std::filesystem;

// The model tests' tiny network (64 points).
model::NetConfig tiny_net() { return model::testing::tiny_config(1, 64); }

class TrainerTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    root_ = fs::temp_directory_path() / ("pprnet_train_" + std::to_string(::getpid()));
    fs::remove_all(root_);
    data::testing::make_tiny_dataset((root_ / "data").string(), 6, 3, 5, 96);
  }
  static void TearDownTestSuite() { fs::remove_all(root_); }

  TrainOptions options(const std::string& run) const {
    TrainOptions o;
    o.data_dirs = {(root_ / "data").string()};
    o.out_dir = (root_ / run).string();
    o.cache_dir = (root_ / "cache").string();
    o.config_override = model::to_json(tiny_net());
    o.epochs = 3;
    o.batch = 2;
    o.checkpoint_every = 2;
    o.log_every = 1;
    o.workers = 2;
    o.seed = 11;
    o.progress = false;
    o.samples.cache_points = 128;
    o.samples.threads = 1;
    o.samples.progress = false;
    return o;
  }

  static fs::path root_;
};
fs::path TrainerTest::root_;

TEST(Schedules, FollowTheReference) {
  TrainOptions o;
  EXPECT_DOUBLE_EQ(learning_rate_at(o, 0), 1e-3);
  EXPECT_DOUBLE_EQ(learning_rate_at(o, 79), 1e-3);
  EXPECT_DOUBLE_EQ(learning_rate_at(o, 80), 0.7e-3);
  EXPECT_DOUBLE_EQ(learning_rate_at(o, 160), 0.49e-3);
  EXPECT_DOUBLE_EQ(learning_rate_at(o, 80 * 100), 1e-6);  // floor
  EXPECT_DOUBLE_EQ(bn_momentum_at(o, 0), 0.5);
  EXPECT_DOUBLE_EQ(bn_momentum_at(o, 80), 0.25);
  EXPECT_DOUBLE_EQ(bn_momentum_at(o, 80 * 20), 0.001);  // floor
}

TEST(Distributed, ParsesMaster) {
  std::string h;
  int p = 0;
  parse_master("127.0.0.1:29501", h, p);
  EXPECT_EQ(h, "127.0.0.1");
  EXPECT_EQ(p, 29501);
  for (const char* bad : {"nohost", ":123", "h:", "h:0", "h:70000", "h:12x"})
    EXPECT_THROW(parse_master(bad, h, p), Error) << bad;
  DistributedOptions d;
  d.world_size = 2;
  d.rank = 2;
  EXPECT_THROW(Distributed{d}, Error);
}

TEST_F(TrainerTest, TrainsEndToEndAndWritesTheRunFolder) {
  const TrainOptions o = options("run_a");
  const TrainReport r = train(o);
  const int64_t steps_per_epoch = 6 / 2;
  EXPECT_EQ(r.steps, 3 * steps_per_epoch);
  EXPECT_EQ(r.epochs_completed, 3);
  EXPECT_TRUE(std::isfinite(r.last_train_loss));
  EXPECT_GT(r.samples_per_s, 0);
  const fs::path run = o.out_dir;
  for (const char* f : {"last.ckpt", "best.ckpt", "metrics.jsonl", "curve.png", "options.json"})
    EXPECT_TRUE(fs::exists(run / f)) << f;
  // The model file carries the classes for inference.
  const auto m = model::load_model((run / "last.ckpt").string());
  EXPECT_EQ(m.step, r.steps);
  ASSERT_TRUE(m.meta.contains("classes"));
  EXPECT_EQ(m.meta["classes"][0]["name"], "brick");
  EXPECT_TRUE(m.meta["classes"][0].contains("poseutils"));
  EXPECT_TRUE(m.has_optimizer);  // last.ckpt resumes
  const auto best = model::load_model((run / "best.ckpt").string());
  EXPECT_FALSE(best.has_optimizer);  // best.ckpt is the deployable model, weights only
  EXPECT_EQ(best.meta["classes"][0]["name"], "brick");
  // Metrics: one line per step and per epoch, and the session's time split.
  std::ifstream in(run / "metrics.jsonl");
  int lines = 0;
  std::string last;
  for (std::string l; std::getline(in, l);) {
    ++lines;
    last = l;
  }
  EXPECT_EQ(lines, r.steps + 4);
  const auto timing = nlohmann::json::parse(last);
  EXPECT_EQ(timing.value("kind", ""), "timing");
  EXPECT_EQ(timing.value("steps", int64_t{0}), r.steps);
  EXPECT_GT(timing.value("forward_ms", 0.0), 0.0);
  EXPECT_GT(timing.value("backward_ms", 0.0), 0.0);
  EXPECT_EQ(r.split.steps, r.steps);
  // A second run into the same folder without --resume is refused.
  EXPECT_THROW(train(o), Error);
}

TEST_F(TrainerTest, KilledRunResumesToTheSameWeights) {
  TrainOptions full = options("run_full");
  full.max_steps = 7;
  train(full);

  TrainOptions killed = options("run_killed");
  killed.max_steps = 7;
  killed.after_step = [](int64_t step) {
    if (step == 5) throw std::runtime_error("killed");  // last.ckpt holds step 4
  };
  EXPECT_THROW(train(killed), std::runtime_error);
  EXPECT_EQ(model::load_model(killed.out_dir + "/last.ckpt").step, 4);
  killed.after_step = nullptr;
  killed.resume = true;
  const TrainReport r = train(killed);
  EXPECT_EQ(r.start_step, 4);
  EXPECT_EQ(r.steps, 7);

  auto a = model::load_model(full.out_dir + "/last.ckpt");
  auto b = model::load_model(killed.out_dir + "/last.ckpt");
  const auto pa = a.net->named_parameters();
  const auto pb = b.net->named_parameters();
  ASSERT_EQ(pa.size(), pb.size());
  double worst = 0;
  for (const auto& kv : pa) {
    const auto& ta = kv.value();
    const auto& tb = pb[kv.key()];
    worst = std::max(worst, (ta - tb).abs().max().item<double>());
  }
  EXPECT_LT(worst, 1e-5) << "largest weight difference after resume";
}

TEST_F(TrainerTest, RunKilledBeforeItsFirstEpochEndsResumes) {
  // The audit's case: the first checkpoint (step 2) is written while the best
  // loss is still +inf; the run dies at step 3, before the epoch's end.
  TrainOptions o = options("run_early");
  o.max_steps = 5;
  o.after_step = [](int64_t step) {
    if (step == 3) throw std::runtime_error("killed");
  };
  EXPECT_THROW(train(o), std::runtime_error);
  const auto m = model::load_model(o.out_dir + "/last.ckpt");
  EXPECT_EQ(m.step, 2);
  EXPECT_TRUE(m.meta["best_loss"].is_null()) << m.meta.dump();
  // Without --resume the folder is refused (it holds a training) ...
  o.after_step = nullptr;
  EXPECT_THROW(train(o), Error);
  // ... with it the run continues.
  o.resume = true;
  const TrainReport r = train(o);
  EXPECT_EQ(r.start_step, 2);
  EXPECT_EQ(r.steps, 5);
  EXPECT_TRUE(std::isfinite(r.best_loss));
}

// train(x)'s error message, or "<no error>".
std::string message(const TrainOptions& x) {
  try {
    train(x);
  } catch (const Error& e) {
    return e.what();
  }
  return "<no error>";
}

TEST_F(TrainerTest, ResumeRefusesAnotherPresetConfigOrSeed) {
  TrainOptions o = options("run_mismatch");
  o.max_steps = 2;
  train(o);
  TrainOptions other = o;
  other.resume = true;
  other.max_steps = 4;
  other.preset = "paper";
  EXPECT_NE(message(other).find("preset"), std::string::npos) << message(other);
  other.preset = "";
  other.seed = o.seed + 1;
  EXPECT_NE(message(other).find("--seed"), std::string::npos) << message(other);
  other.seed = o.seed;
  other.config_override = model::to_json(model::testing::tiny_config(1, 128));
  EXPECT_NE(message(other).find("configuration"), std::string::npos) << message(other);
  other.config_override = o.config_override;
  other.samples.min_instances = 2;  // other scenes, another data order
  EXPECT_NE(message(other).find("--min-instances"), std::string::npos) << message(other);
  other.samples.min_instances = 0;
  EXPECT_EQ(train(other).steps, 4);  // the same options resume
}

TEST_F(TrainerTest, MinInstancesTrainsOnTheFullerScenesAndRecordsIt) {
  TrainOptions o = options("run_fuller");
  o.val_dir = o.data_dirs[0];
  o.samples.min_instances = 2;
  o.epochs = 1;
  const TrainReport r = train(o);
  EXPECT_TRUE(std::isfinite(r.last_train_loss));
  const data::SileaneDataset ds(o.data_dirs[0]);
  int fuller = 0;
  for (const auto& n : ds.scene_names()) fuller += ds.read_ground_truth(n).size() >= 2;
  ASSERT_GT(fuller, 0);
  ASSERT_LT(fuller, static_cast<int>(ds.num_scenes()));
  std::ifstream f(o.out_dir + "/options.json");
  const auto j = nlohmann::json::parse(f);
  EXPECT_EQ(j.at("scenes").get<int>(), fuller);  // one epoch = the fuller scenes
  EXPECT_EQ(j.at("steps_per_epoch").get<int>(), fuller / o.batch);
  EXPECT_EQ(j.at("min_instances").get<int>(), 2);
  EXPECT_EQ(model::load_model(o.out_dir + "/last.ckpt").meta.at("min_instances").get<int>(), 2);
}

TEST_F(TrainerTest, TheRotationOutputIsTheCheckpointsAndAnotherOneIsRefused) {
  TrainOptions o = options("run_rotation");
  o.rotation_output = "6d";
  o.max_steps = 2;
  train(o);
  const std::string last = (fs::path(o.out_dir) / "last.ckpt").string();
  EXPECT_EQ(model::read_checkpoint_config(last).rotation_output, "6d");
  TrainOptions again = o;
  again.resume = true;
  again.max_steps = 4;
  again.rotation_output = "quat";
  EXPECT_NE(message(again).find("--rotation quat"), std::string::npos) << message(again);
  TrainOptions init = options("run_rotation_init");
  init.init_from = last;
  init.rotation_output = "euler";
  init.max_steps = 1;
  EXPECT_NE(message(init).find("\"6d\""), std::string::npos) << message(init);
  again.rotation_output = "6d";  // the same options resume, and so does no --rotation
  EXPECT_EQ(train(again).steps, 4);
  again.rotation_output = "";
  again.max_steps = 5;
  EXPECT_EQ(train(again).steps, 5);
  EXPECT_EQ(model::read_checkpoint_config(last).rotation_output, "6d");
}

TEST_F(TrainerTest, NumPointsIsSavedWithTheNetworkAndAResumeKeepsIt) {
  TrainOptions o = options("run_points");
  o.num_points = 96;
  o.max_steps = 2;
  train(o);
  const std::string last = (fs::path(o.out_dir) / "last.ckpt").string();
  EXPECT_EQ(model::read_checkpoint_config(last).npoints, 96);
  TrainOptions init = options("run_points_init");  // the same weights on another count
  init.init_from = last;
  init.num_points = 80;
  init.max_steps = 1;
  train(init);
  EXPECT_EQ(model::read_checkpoint_config((fs::path(init.out_dir) / "last.ckpt").string()).npoints,
            80);
  TrainOptions again = o;
  again.resume = true;
  again.max_steps = 3;
  again.num_points = 64;
  EXPECT_NE(message(again).find("--num-points 64"), std::string::npos) << message(again);
  again.num_points = 96;  // the same options resume
  EXPECT_EQ(train(again).steps, 3);
  again.num_points = 0;  // as the CLI resumes without --num-points: the run's count
  again.config_override = nullptr;
  again.max_steps = 4;
  EXPECT_EQ(train(again).steps, 4);
  EXPECT_EQ(model::read_checkpoint_config(last).npoints, 96);
  TrainOptions few = options("run_points_few");
  few.num_points = 16;  // fewer than the first level's 32 centres
  few.max_steps = 1;
  EXPECT_NE(message(few).find("npoint"), std::string::npos) << message(few);
}

TEST_F(TrainerTest, ConfidenceHeadIsAddedToGivenWeightsAndAResumeKeepsTheRunsNetwork) {
  TrainOptions plain = options("run_conf_plain");
  plain.max_steps = 2;
  train(plain);
  const std::string plain_last = (fs::path(plain.out_dir) / "last.ckpt").string();
  EXPECT_FALSE(model::read_checkpoint_config(plain_last).has_confidence_head());
  // Fine-tuning the plain weights with the head: the rest carries over.
  TrainOptions conf = options("run_conf");
  conf.init_from = plain_last;
  conf.confidence_head = true;
  conf.max_steps = 2;
  train(conf);
  const std::string last = (fs::path(conf.out_dir) / "last.ckpt").string();
  const model::NetConfig cc = model::read_checkpoint_config(last);
  EXPECT_EQ(cc.confidence_head, model::kConfidenceHeadWidths);
  {
    auto m = model::load_model(last);
    m.net->eval();
    torch::NoGradGuard ng;
    const auto out = m.net->forward(torch::rand({1, cc.npoints, 3}) * 0.2);
    ASSERT_TRUE(out.confidence.defined());
    EXPECT_EQ(out.confidence.sizes(), (std::vector<int64_t>{1, cc.npoints}));
    EXPECT_TRUE(torch::isfinite(out.confidence).all().item<bool>());
  }
  // The metrics carry the term.
  std::ifstream metrics(fs::path(conf.out_dir) / "metrics.jsonl");
  std::string line;
  bool seen = false;
  while (std::getline(metrics, line))
    if (line.find("\"kind\":\"step\"") != std::string::npos)
      seen = seen || nlohmann::json::parse(line).value("confidence", 0.0) > 0;
  EXPECT_TRUE(seen);
  // A resume of the plain run may not grow the head; of the head run it keeps it.
  TrainOptions again = plain;
  again.resume = true;
  again.max_steps = 3;
  again.confidence_head = true;
  EXPECT_NE(message(again).find("--confidence-head"), std::string::npos) << message(again);
  TrainOptions more = conf;
  more.resume = true;
  more.init_from = "";
  more.confidence_head = false;  // as the CLI resumes without the flag
  more.max_steps = 3;
  EXPECT_EQ(train(more).steps, 3);
  EXPECT_TRUE(model::read_checkpoint_config(last).has_confidence_head());
}

TEST_F(TrainerTest, NormalsAreAddedToGivenWeightsCachedApartAndKeptByAResume) {
  TrainOptions plain = options("run_norm_plain");
  plain.max_steps = 2;
  train(plain);
  const std::string plain_last = (fs::path(plain.out_dir) / "last.ckpt").string();
  TrainOptions with = options("run_norm");
  with.init_from = plain_last;
  with.point_features = "normals";
  with.max_steps = 2;
  train(with);
  const std::string last = (fs::path(with.out_dir) / "last.ckpt").string();
  const model::NetConfig nc = model::read_checkpoint_config(last);
  EXPECT_EQ(nc.point_features, "normals");
  EXPECT_EQ(nc.input_feature_dims, 3);
  EXPECT_EQ(nc.normal_neighbours, static_cast<int64_t>(cloud::NormalOptions{}.k));
  // Its samples carry normals, in their own cache folder.
  SampleSetOptions so = with.samples;
  so.num_points = static_cast<size_t>(nc.npoints);
  so.normal_neighbours = static_cast<size_t>(nc.normal_neighbours);
  const fs::path cache = fs::path(with.cache_dir) / SampleSet::cache_key(so);
  ASSERT_TRUE(fs::is_directory(cache)) << cache;
  EXPECT_NE(cache.string().find("-normals64"), std::string::npos);
  for (const auto& f : fs::directory_iterator(cache))
    EXPECT_EQ(cloud::read_sample(f.path().string()).normal.size(), 3 * so.cache_points) << f.path();
  // The network reads them: other normals, other outputs.
  {
    auto m = model::load_model(last);
    m.net->eval();
    torch::NoGradGuard ng;
    const auto x = torch::rand({1, nc.npoints, 3}) * 0.2;
    const auto n1 = torch::zeros({1, 3, nc.npoints}), n2 = torch::ones({1, 3, nc.npoints});
    EXPECT_FALSE(torch::allclose(m.net->forward(x, n1).centres, m.net->forward(x, n2).centres));
  }
  // A resume keeps them (the CLI resumes without the flag); a plain run's
  // resume may not add them; a start from the normals run keeps them.
  TrainOptions more = with;
  more.resume = true;
  more.init_from = "";
  more.point_features = "";
  more.max_steps = 3;
  EXPECT_EQ(train(more).steps, 3);
  EXPECT_EQ(model::read_checkpoint_config(last).point_features, "normals");
  TrainOptions again = plain;
  again.resume = true;
  again.max_steps = 3;
  again.point_features = "normals";
  EXPECT_NE(message(again).find("--point-features"), std::string::npos) << message(again);
  TrainOptions onward = options("run_norm_onward");
  onward.init_from = last;
  onward.max_steps = 1;
  train(onward);
  EXPECT_EQ(model::read_checkpoint_config((fs::path(onward.out_dir) / "last.ckpt").string())
                .point_features,
            "normals");
}

TEST_F(TrainerTest, StaleTemporaryFilesAreRemovedAtStart) {
  TrainOptions o = options("run_tmp");
  o.max_steps = 1;
  fs::create_directories(o.out_dir);
  const fs::path stale = fs::path(o.out_dir) / ".last.ckpt.tmpAb3xYz";
  std::ofstream(stale) << "half a checkpoint";
  const fs::path keep = fs::path(o.out_dir) / "notes.tmp.txt";
  std::ofstream(keep) << "not ours";
  train(o);
  EXPECT_FALSE(fs::exists(stale));
  EXPECT_TRUE(fs::exists(keep));
}

TEST_F(TrainerTest, TwoUninterruptedRunsGiveTheSameWeights) {
  // The premise of an exact resume: the same options give the same weights.
  // Each run preprocesses into its own cache (RUN/cache), as two separate
  // command-line runs would.
  auto run = [&](const std::string& name) {
    TrainOptions o = options(name);
    o.cache_dir = "";
    o.max_steps = 4;
    train(o);
    return model::load_model(o.out_dir + "/last.ckpt");
  };
  auto a = run("run_det_a");
  auto b = run("run_det_b");
  const auto pa = a.net->named_parameters();
  const auto pb = b.net->named_parameters();
  double worst = 0;
  for (const auto& kv : pa)
    worst = std::max(worst, (kv.value() - pb[kv.key()]).abs().max().item<double>());
  EXPECT_EQ(worst, 0.0) << "largest weight difference between two identical runs";
}

// Tiled training: the windows reach the steps (other weights than the
// whole-scene run of the same seed), the loss stays finite, and the
// checkpoint records the tiles and the margin used.
TEST_F(TrainerTest, TiledTrainingTrainsOnWindowsAndRecordsThem) {
  auto run = [&](const std::string& name, int tiles) {
    TrainOptions o = options(name);
    o.max_steps = 3;
    o.samples.tiles = tiles;
    const TrainReport r = train(o);
    EXPECT_TRUE(std::isfinite(r.last_train_loss));
    return model::load_model(o.out_dir + "/last.ckpt");
  };
  auto whole = run("run_whole", 1);
  auto tiled = run("run_tiled", 2);
  EXPECT_EQ(whole.meta.value("tiles", 0), 1);
  EXPECT_EQ(tiled.meta.value("tiles", 0), 2);
  EXPECT_GT(tiled.meta.value("tile_margin", 0.0), 0.0);
  const auto pa = whole.net->named_parameters();
  const auto pb = tiled.net->named_parameters();
  double worst = 0;
  for (const auto& kv : pa)
    worst = std::max(worst, (kv.value() - pb[kv.key()]).abs().max().item<double>());
  EXPECT_GT(worst, 0.0);
}

TEST_F(TrainerTest, TrainsOnSeveralFoldersAsOneSetAndRecordsThem) {
  const std::string second = (root_ / "data2").string();
  data::testing::make_tiny_dataset(second, 4, 3, 8, 96);
  TrainOptions o = options("run_two_folders");
  o.data_dirs.push_back(second);
  o.epochs = 1;
  const TrainReport r = train(o);
  EXPECT_TRUE(std::isfinite(r.last_train_loss));
  std::ifstream f(o.out_dir + "/options.json");
  const auto j = nlohmann::json::parse(f);
  EXPECT_EQ(j.at("scenes").get<int>(), 10);  // 6 + 4 scenes, names shared
  EXPECT_EQ(j.at("steps_per_epoch").get<int>(), 5);
  ASSERT_TRUE(j.at("data").is_array());
  EXPECT_EQ(j.at("data").size(), 2u);
  const auto m = model::load_model(o.out_dir + "/last.ckpt").meta;
  ASSERT_TRUE(m.at("data").is_array());
  EXPECT_EQ(m.at("data")[1].get<std::string>(), second);
}

TEST_F(TrainerTest, NonFiniteLossStopsNamingTheStep) {
  TrainOptions o = options("run_nan");
  o.w_translation = std::nan("");
  try {
    train(o);
    FAIL() << "no error for a NaN loss";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("step 0"), std::string::npos) << e.what();
  }
  EXPECT_FALSE(fs::exists(fs::path(o.out_dir) / "last.ckpt"));
}

// ---------------------------------------------------------------------------
// Data-parallel: two ranks, two processes (this test binary started again with
// PPRNET_RANK_WORKER set), over loopback TCP + Gloo, each on half of a global
// batch; their averaged gradients equal one process's gradient of the whole
// batch (BN in eval mode so the statistics do not depend on how the batch is
// split).

SampleSetOptions grad_test_samples() {
  SampleSetOptions so;
  so.num_points = 64;
  so.cache_points = 128;
  so.threads = 1;
  so.progress = false;
  return so;
}

model::PPRNet grad_test_net() {
  torch::manual_seed(3);
  model::PPRNet net(tiny_net());
  net->eval();
  return net;
}

// d(mean over `idx` of the per-sample loss) / d(parameters).
std::vector<torch::Tensor> batch_gradients(const SampleSet& set, model::PPRNet& net,
                                           const std::vector<size_t>& idx) {
  const auto sym = model::ClassSymmetry::from_pose_utils(set.poseutils()[0]);
  net->zero_grad();
  torch::Tensor total;
  for (size_t i : idx) {
    const cloud::Sample s = set.get(i, 100 + i, nullptr);
    const int64_t N = static_cast<int64_t>(s.num_points());
    auto f = [](const std::vector<float>& v, std::vector<int64_t> shape) {
      return torch::from_blob(const_cast<float*>(v.data()), shape, torch::kFloat32).clone();
    };
    model::LossTargets t;
    t.centres = f(s.centre, {1, N, 3});
    t.rotations = f(s.rotation, {1, N, 3, 3});
    t.visibility = f(s.visibility, {1, N});
    t.class_ids = torch::zeros({1, N}, torch::kInt64);
    const auto out = net->forward(
        torch::from_blob(const_cast<float*>(s.xyz.data()->data()), {1, N, 3}, torch::kFloat32)
            .clone());
    const auto l = model::compute_loss(out, t, {sym}).total;
    total = total.defined() ? total + l : l;
  }
  (total / static_cast<double>(idx.size())).backward();
  std::vector<torch::Tensor> g;
  for (auto& p : net->parameters()) g.push_back(p.grad().clone());
  return g;
}

// The worker: PPRNET_RANK_WORKER="RANK|PORT|DATA|CACHE|OUT". Runs before
// gtest's main and exits with the rank's status; the gradients it got after
// the allreduce go to OUT (torch::save, renamed into place when complete).
int rank_worker_main(const std::string& spec) {
  std::vector<std::string> f;
  size_t pos = 0;
  for (size_t bar; (bar = spec.find('|', pos)) != std::string::npos; pos = bar + 1)
    f.push_back(spec.substr(pos, bar - pos));
  f.push_back(spec.substr(pos));
  if (f.size() != 5) {
    std::fprintf(stderr, "PPRNET_RANK_WORKER: expected 5 fields, got %zu\n", f.size());
    return 2;
  }
  DistributedOptions d;
  d.world_size = 2;
  d.rank = std::stoi(f[0]);
  d.master = "127.0.0.1:" + f[1];
  d.timeout_s = 60;
  Distributed dist(d);
  const SampleSet set(f[2], f[3], grad_test_samples());
  model::PPRNet net = grad_test_net();
  auto g = batch_gradients(set, net, d.rank == 0 ? std::vector<size_t>{0, 1}
                                                 : std::vector<size_t>{2, 3});
  dist.allreduce_mean(g);
  torch::save(g, f[4] + ".tmp");
  fs::rename(f[4] + ".tmp", f[4]);
  return 0;
}

const bool rank_worker_hook = [] {
  if (const char* spec = std::getenv("PPRNET_RANK_WORKER")) {
    int rc = 1;
    try {
      rc = rank_worker_main(spec);
    } catch (const std::exception& e) {
      std::fprintf(stderr, "rank worker: %s\n", e.what());
    }
    std::fflush(nullptr);
    std::_Exit(rc);
  }
  return false;
}();

pid_t spawn_rank_worker(const std::string& spec) {
  std::vector<std::string> env_store;
  for (char** e = environ; *e != nullptr; ++e) env_store.emplace_back(*e);
  env_store.push_back("PPRNET_RANK_WORKER=" + spec);
  env_store.push_back("OMP_NUM_THREADS=1");
  std::vector<char*> envp;
  for (auto& e : env_store) envp.push_back(e.data());
  envp.push_back(nullptr);
  std::string exe = fs::read_symlink("/proc/self/exe").string();
  char* argv[] = {exe.data(), nullptr};
  pid_t pid = -1;
  const int rc = posix_spawn(&pid, exe.c_str(), nullptr, nullptr, argv, envp.data());
  return rc == 0 ? pid : -1;
}

TEST_F(TrainerTest, AveragedGradientsOfTwoRankProcessesEqualTheGlobalBatchGradient) {
  const std::string data = (root_ / "data").string(), cache = (root_ / "cache").string();
  const SampleSet set(data, cache, grad_test_samples());  // builds the cache the ranks read
  model::PPRNet single = grad_test_net();
  const auto reference = batch_gradients(set, single, {0, 1, 2, 3});

  std::mt19937 rng(static_cast<unsigned>(::getpid()));
  const int port = 20000 + static_cast<int>(rng() % 20000);
  std::vector<std::string> outs;
  std::vector<pid_t> pids;
  for (int r = 0; r < 2; ++r) {
    outs.push_back((root_ / fmt::format("grads_rank{}.pt", r)).string());
    pids.push_back(spawn_rank_worker(fmt::format("{}|{}|{}|{}|{}", r, port, data, cache, outs[r])));
    ASSERT_GT(pids.back(), 0) << "could not start rank " << r;
  }
  for (int r = 0; r < 2; ++r) {
    int status = 0;
    ASSERT_EQ(::waitpid(pids[r], &status, 0), pids[r]);
    ASSERT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0)
        << "rank " << r << " failed (status " << status << ")";
  }
  double worst = 0, scale = 0;
  for (int r = 0; r < 2; ++r) {
    std::vector<torch::Tensor> got;
    torch::load(got, outs[r]);
    ASSERT_EQ(got.size(), reference.size());
    for (size_t k = 0; k < reference.size(); ++k)
      worst = std::max(worst, (got[k] - reference[k]).abs().max().item<double>());
  }
  for (const auto& g : reference) scale = std::max(scale, g.abs().max().item<double>());
  EXPECT_GT(scale, 0);
  EXPECT_LT(worst, 1e-5 * std::max(1.0, scale)) << "worst gradient difference";
}

}  // namespace
}  // namespace pprnet::train
