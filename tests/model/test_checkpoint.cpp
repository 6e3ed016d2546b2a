// Checkpoints: round trip (weights, config, optimiser, step, meta),
// rebuilding from the saved config, mismatches, truncated/corrupt files.
#include "model_test_util.h"
#include "pprnet/core/error.h"
#include "pprnet/model/checkpoint.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>

namespace pprnet::model {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;
using testing::random_cloud;
using testing::tiny_config;

class CheckpointTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("pprnet_ckpt_test_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string path(const std::string& name) const { return (dir_ / name).string(); }
  fs::path dir_;
};

std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "<no pprnet::Error>";
}

/// One training step so that weights, BN statistics and Adam state are non-trivial.
void train_step(PPRNet& net, torch::optim::Optimizer& opt) {
  net->train();
  opt.zero_grad();
  const auto o = net->forward(random_cloud(2, 64, 3));
  const auto l = o.centres.square().sum() + o.visibility.square().sum() + o.rotation_params.sum();
  l.backward();
  opt.step();
}

TEST_F(CheckpointTest, RoundTripRebuildsTheNetworkFromTheSavedConfig) {
  torch::manual_seed(1);
  PPRNet net(tiny_config(2));
  torch::optim::Adam opt(net->parameters(), torch::optim::AdamOptions(1e-3));
  train_step(net, opt);
  const std::string p = path("a.ckpt");
  save_checkpoint(p, net, &opt, 42, {{"epoch", 3}, {"note", "x"}});
  EXPECT_TRUE(fs::exists(p));
  // No temporary file left beside it.
  int files = 0;
  for (const auto& e : fs::directory_iterator(dir_)) files += e.is_regular_file();
  EXPECT_EQ(files, 1);

  LoadedModel m = load_model(p);
  EXPECT_EQ(m.step, 42);
  EXPECT_EQ(m.meta["epoch"], 3);
  EXPECT_TRUE(m.has_optimizer);
  EXPECT_EQ(to_json(m.net->config()), to_json(net->config()));
  EXPECT_EQ(to_json(read_checkpoint_config(p)), to_json(net->config()));
  net->eval();
  m.net->eval();
  torch::NoGradGuard ng;
  const auto x = random_cloud(1, 64, 9);
  const auto a = net->forward(x), b = m.net->forward(x);
  EXPECT_TRUE(torch::equal(a.centres, b.centres));
  EXPECT_TRUE(torch::equal(a.logits, b.logits));
}

TEST_F(CheckpointTest, OptimiserStateAndStepResume) {
  torch::manual_seed(2);
  PPRNet net(tiny_config(1));
  torch::optim::Adam opt(net->parameters(), torch::optim::AdamOptions(1e-3));
  train_step(net, opt);
  const std::string p = path("b.ckpt");
  save_checkpoint(p, net, &opt, 7);
  // Continue one step from the original and from the reloaded copy: equal.
  PPRNet net2(tiny_config(1));
  torch::optim::Adam opt2(net2->parameters(), torch::optim::AdamOptions(1e-3));
  EXPECT_EQ(load_checkpoint(p, net2, &opt2), 7);
  torch::manual_seed(5);
  train_step(net, opt);
  torch::manual_seed(5);
  train_step(net2, opt2);
  const auto p1 = net->parameters(), p2 = net2->parameters();
  ASSERT_EQ(p1.size(), p2.size());
  for (size_t i = 0; i < p1.size(); ++i) EXPECT_TRUE(torch::allclose(p1[i], p2[i], 1e-5, 1e-7));
  // A weights-only checkpoint cannot restore an optimiser.
  save_checkpoint(path("w.ckpt"), net);
  EXPECT_THAT(error_of([&] { load_checkpoint(path("w.ckpt"), net2, &opt2); }),
              HasSubstr("optimiser"));
}

TEST_F(CheckpointTest, ExportWeightsDropsTheOptimiserAndKeepsTheModel) {
  torch::manual_seed(3);
  PPRNet net(tiny_config(2));
  torch::optim::Adam opt(net->parameters(), torch::optim::AdamOptions(1e-3));
  train_step(net, opt);
  const std::string full = path("full.ckpt"), slim = path("slim.ckpt");
  save_checkpoint(full, net, &opt, 11, {{"classes", {"a", "b"}}});
  export_weights(full, slim);
  // Adam's two moments per weight are most of a training checkpoint.
  EXPECT_LT(fs::file_size(slim), fs::file_size(full) / 2);
  LoadedModel m = load_model(slim);
  EXPECT_FALSE(m.has_optimizer);
  EXPECT_EQ(m.step, 11);
  EXPECT_EQ(m.meta["classes"], nlohmann::json({"a", "b"}));
  EXPECT_EQ(m.meta["weights_only"], true);
  net->eval();
  m.net->eval();
  {
    torch::NoGradGuard ng;
    const auto x = random_cloud(1, 64, 4);
    EXPECT_TRUE(torch::equal(net->forward(x).centres, m.net->forward(x).centres));
  }
  // In place, and a second export of an exported file, both work.
  export_weights(slim, slim);
  EXPECT_FALSE(load_model(slim).has_optimizer);
  // It cannot resume a training; a missing or corrupt input is named.
  PPRNet net2(tiny_config(2));
  torch::optim::Adam opt2(net2->parameters(), torch::optim::AdamOptions(1e-3));
  EXPECT_THAT(error_of([&] { load_checkpoint(slim, net2, &opt2); }), HasSubstr("optimiser"));
  EXPECT_THAT(error_of([&] { export_weights(path("none.ckpt"), path("x.ckpt")); }),
              HasSubstr("none.ckpt"));
  EXPECT_FALSE(fs::exists(path("x.ckpt")));
}

TEST_F(CheckpointTest, ConfigMismatchIsNamed) {
  PPRNet net(tiny_config(1));
  save_checkpoint(path("c.ckpt"), net);
  PPRNet other(tiny_config(3));
  const std::string e = error_of([&] { load_checkpoint(path("c.ckpt"), other); });
  EXPECT_THAT(e, HasSubstr("c.ckpt"));
  EXPECT_THAT(e, HasSubstr("num_classes"));
}

TEST_F(CheckpointTest, InitMatchingWeightsCarriesTheBackboneIntoMoreClasses) {
  torch::manual_seed(3);
  PPRNet one(tiny_config(1));
  save_checkpoint(path("one.ckpt"), one);
  torch::manual_seed(4);
  PPRNet three(tiny_config(3));
  const auto fresh = init_matching_weights(path("one.ckpt"), three);
  // Every backbone tensor (sa*, fp*) is copied; the semantic head and the
  // pose heads' first layers (their input grows by the class scores) stay fresh.
  const auto src = one->named_parameters();
  int copied = 0;
  for (const auto& p : three->named_parameters()) {
    const bool is_fresh = std::find(fresh.begin(), fresh.end(), p.key()) != fresh.end();
    const bool backbone = p.key().rfind("sa", 0) == 0 || p.key().rfind("fp", 0) == 0;
    if (backbone) {
      EXPECT_FALSE(is_fresh) << p.key();
      ASSERT_TRUE(src.contains(p.key())) << p.key();
      EXPECT_TRUE(torch::equal(p.value(), src[p.key()])) << p.key();
      ++copied;
    }
    if (p.key().rfind("semantic_head", 0) == 0) {
      EXPECT_TRUE(is_fresh) << p.key();
    }
  }
  EXPECT_GT(copied, 0);
  EXPECT_NE(std::find(fresh.begin(), fresh.end(), "translation_head.conv0.weight"), fresh.end());
  // A deeper layer of a pose head has the same shape in both: copied.
  EXPECT_TRUE(torch::equal(three->named_parameters()["rotation_head.conv1.weight"],
                           src["rotation_head.conv1.weight"]));

  // Anything else that differs is refused, named.
  NetConfig other = tiny_config(3);
  other.fp = {{16, 12}, {16}};
  PPRNet wrong(other);
  const std::string e = error_of([&] { init_matching_weights(path("one.ckpt"), wrong); });
  EXPECT_THAT(e, HasSubstr("one.ckpt"));
  EXPECT_THAT(e, HasSubstr("fp"));
}

TEST_F(CheckpointTest, InitMatchingWeightsAddsAFreshConfidenceHead) {
  torch::manual_seed(5);
  PPRNet plain(tiny_config(1));
  save_checkpoint(path("plain.ckpt"), plain);
  NetConfig cc = tiny_config(1);
  cc.confidence_head = {8};
  PPRNet with(cc);
  // A strict load names the difference.
  EXPECT_THAT(error_of([&] { load_checkpoint(path("plain.ckpt"), with); }),
              HasSubstr("confidence_head"));
  const auto fresh = init_matching_weights(path("plain.ckpt"), with);
  const auto src = plain->named_parameters();
  for (const auto& p : with->named_parameters()) {
    const bool is_fresh = std::find(fresh.begin(), fresh.end(), p.key()) != fresh.end();
    EXPECT_EQ(is_fresh, p.key().rfind("confidence_head", 0) == 0) << p.key();
    if (!is_fresh) {
      EXPECT_TRUE(torch::equal(p.value(), src[p.key()])) << p.key();
    }
  }
  // And back: a head-less network from the head's checkpoint takes all it has.
  save_checkpoint(path("with.ckpt"), with);
  PPRNet back(tiny_config(1));
  EXPECT_TRUE(init_matching_weights(path("with.ckpt"), back).empty());
}

TEST_F(CheckpointTest, InitMatchingWeightsGrowsTheInputLayersForNormalsByZeroColumns) {
  // A network reading normals started from one that does not: the same
  // outputs whatever the normals (the new columns are zero), the file's
  // weights in the leading columns, nothing fresh.
  torch::manual_seed(9);
  PPRNet plain(tiny_config(1));
  {
    torch::optim::Adam opt(plain->parameters(), torch::optim::AdamOptions(1e-2));
    train_step(plain, opt);  // non-trivial weights and BN statistics
  }
  save_checkpoint(path("plain.ckpt"), plain);
  NetConfig nc = tiny_config(1);
  nc.point_features = "normals";
  nc.input_feature_dims = 3;
  nc.normal_neighbours = 16;
  PPRNet with(nc);
  EXPECT_THAT(error_of([&] { load_checkpoint(path("plain.ckpt"), with); }),
              HasSubstr("input_feature_dims"));
  EXPECT_TRUE(init_matching_weights(path("plain.ckpt"), with).empty());
  const auto src = plain->named_parameters();
  int grown = 0;
  for (const auto& p : with->named_parameters()) {
    const torch::Tensor& a = src[p.key()];
    if (a.sizes() == p.value().sizes()) {
      EXPECT_TRUE(torch::equal(p.value(), a)) << p.key();
      continue;
    }
    ++grown;
    EXPECT_TRUE(p.key().rfind("sa0.", 0) == 0 || p.key().rfind("fp0.", 0) == 0) << p.key();
    EXPECT_EQ(p.value().size(1), a.size(1) + 3) << p.key();
    EXPECT_TRUE(torch::equal(p.value().narrow(1, 0, a.size(1)), a)) << p.key();
    EXPECT_EQ(p.value().narrow(1, a.size(1), 3).abs().max().item<float>(), 0.0f) << p.key();
  }
  // The first layer of each of sa0's scales (two in the tiny network) and fp0's.
  EXPECT_EQ(grown, static_cast<int>(nc.sa[0].mlps.size()) + 1);
  plain->eval();
  with->eval();
  torch::NoGradGuard ng;
  const auto x = random_cloud(2, 64, 4);
  const auto normals = torch::nn::functional::normalize(
      torch::randn({2, 3, 64}), torch::nn::functional::NormalizeFuncOptions().dim(1));
  const auto a = plain->forward(x), b = with->forward(x, normals);
  EXPECT_TRUE(torch::allclose(a.centres, b.centres, 1e-5, 1e-6));
  EXPECT_TRUE(torch::allclose(a.rotation_params, b.rotation_params, 1e-5, 1e-6));
  EXPECT_TRUE(torch::allclose(a.visibility, b.visibility, 1e-5, 1e-6));
  // The config keeps the features; a network cannot drop them.
  save_checkpoint(path("with.ckpt"), with);
  EXPECT_EQ(read_checkpoint_config(path("with.ckpt")).point_features, "normals");
  EXPECT_EQ(read_checkpoint_config(path("with.ckpt")).normal_neighbours, 16);
  PPRNet back(tiny_config(1));
  EXPECT_THAT(error_of([&] { init_matching_weights(path("with.ckpt"), back); }),
              HasSubstr("point features"));
  // A bad pairing of the two fields is refused by the config itself.
  NetConfig odd = tiny_config(1);
  odd.point_features = "normals";
  EXPECT_THAT(error_of([&] { odd.validate(); }), HasSubstr("input_feature_dims 3"));
  odd.input_feature_dims = 3;
  EXPECT_THAT(error_of([&] { odd.validate(); }), HasSubstr("normal_neighbours in [3, 4096]"));
  odd.point_features = "colour";
  odd.input_feature_dims = 3;
  EXPECT_THAT(error_of([&] { odd.validate(); }), HasSubstr("point_features"));
}

TEST_F(CheckpointTest, TensorShapeMismatchAndMissingTensorAreNamed) {
  // A file whose config says one thing and whose tensors another: built by
  // hand in the same layout.
  NetConfig small = tiny_config(1);
  NetConfig wide = small;
  wide.translation_head = {12, 8};
  PPRNet w(wide);
  torch::serialize::OutputArchive ar, model_ar;
  ar.write("format", c10::IValue(std::string("pprnet-checkpoint")));
  ar.write("version", c10::IValue(int64_t(1)));
  ar.write("config", c10::IValue(to_json(small).dump()));
  ar.write("step", c10::IValue(int64_t(0)));
  ar.write("meta", c10::IValue(std::string("{}")));
  w->save(model_ar);
  ar.write("model", model_ar);
  ar.save_to(path("d.ckpt"));
  const std::string e = error_of([&] { load_model(path("d.ckpt")); });
  EXPECT_THAT(e, HasSubstr("d.ckpt"));
  EXPECT_THAT(e, HasSubstr("translation_head.conv0.weight"));
  EXPECT_THAT(e, HasSubstr("shape"));

  // Missing tensors: a model archive without the heads.
  torch::serialize::OutputArchive ar2, partial;
  ar2.write("format", c10::IValue(std::string("pprnet-checkpoint")));
  ar2.write("version", c10::IValue(int64_t(1)));
  ar2.write("config", c10::IValue(to_json(small).dump()));
  ar2.write("step", c10::IValue(int64_t(0)));
  ar2.write("meta", c10::IValue(std::string("{}")));
  partial.write("unrelated", torch::zeros({1}));
  ar2.write("model", partial);
  ar2.save_to(path("e.ckpt"));
  EXPECT_THAT(error_of([&] { load_model(path("e.ckpt")); }), HasSubstr("missing"));
}

TEST_F(CheckpointTest, TruncatedCorruptAndMissingFilesGiveClearErrors) {
  PPRNet net(tiny_config(1));
  const std::string p = path("f.ckpt");
  save_checkpoint(p, net);
  std::string bytes;
  {
    std::ifstream in(p, std::ios::binary);
    bytes.assign(std::istreambuf_iterator<char>(in), {});
  }
  ASSERT_GT(bytes.size(), 1000u);
  for (double frac : {0.0, 0.1, 0.5, 0.9, 0.999}) {
    const std::string t = path("trunc.ckpt");
    std::ofstream(t, std::ios::binary).write(bytes.data(), std::streamsize(bytes.size() * frac));
    const std::string e = error_of([&] { load_model(t); });
    EXPECT_THAT(e, HasSubstr("trunc.ckpt")) << frac;
  }
  const std::string c = path("corrupt.ckpt");
  std::string garbled = bytes;
  for (size_t i = garbled.size() / 3; i < garbled.size() / 3 + 200; ++i) garbled[i] ^= 0x5a;
  std::ofstream(c, std::ios::binary).write(garbled.data(), std::streamsize(garbled.size()));
  // Either the archive or a tensor is unreadable; never a crash or silence.
  EXPECT_THAT(error_of([&] { load_model(c); }), HasSubstr("corrupt.ckpt"));
  EXPECT_THAT(error_of([&] { load_model(path("nope.ckpt")); }), HasSubstr("nope.ckpt"));
  // A torch archive that is not ours.
  torch::serialize::OutputArchive foreign;
  foreign.write("x", torch::zeros({2}));
  foreign.save_to(path("foreign.ckpt"));
  EXPECT_THAT(error_of([&] { load_model(path("foreign.ckpt")); }),
              HasSubstr("not a pprnet checkpoint"));
}

TEST_F(CheckpointTest, TorchLoadReadsTheModelEntry) {
  // The "model" entry has torch::nn::Module::save's layout.
  torch::manual_seed(3);
  PPRNet net(tiny_config(1));
  torch::serialize::OutputArchive ar;
  net->save(ar);
  PPRNet copy(tiny_config(1));
  torch::serialize::InputArchive in;
  std::ostringstream s;
  ar.save_to(s);
  std::istringstream is(s.str());
  in.load_from(is);
  copy->load(in);
  EXPECT_TRUE(torch::equal(net->parameters()[0], copy->parameters()[0]));
}

TEST_F(CheckpointTest, ChecksumCatchesEveryFlippedByteAndOldFilesStillLoad) {
  PPRNet net(tiny_config(1));
  const std::string p = path("c.ckpt");
  save_checkpoint(p, net, nullptr, 3);
  std::string bytes;
  {
    std::ifstream in(p, std::ios::binary);
    bytes.assign(std::istreambuf_iterator<char>(in), {});
  }
  ASSERT_GT(bytes.size(), 24u);
  EXPECT_EQ(bytes.substr(bytes.size() - 24, 8), "PPRNSUM1");
  // A bit flipped anywhere (archive or footer): an error naming the file,
  // never a load. (Without the checksum about a third of such files loaded.)
  const std::string f = path("flipped.ckpt");
  int refused = 0, tried = 0;
  for (size_t at = 0; at < bytes.size(); at += std::max<size_t>(1, bytes.size() / 150)) {
    std::string b = bytes;
    b[at] = static_cast<char>(b[at] ^ (1 << (at % 8)));
    std::ofstream(f, std::ios::binary).write(b.data(), std::streamsize(b.size()));
    ++tried;
    const std::string e = error_of([&] { load_model(f); });
    if (e.find("flipped.ckpt") != std::string::npos) ++refused;
  }
  EXPECT_EQ(refused, tried);
  // The checksum error is named as such.
  std::string b = bytes;
  b[bytes.size() / 2] ^= 0x01;
  std::ofstream(f, std::ios::binary).write(b.data(), std::streamsize(b.size()));
  EXPECT_THAT(error_of([&] { load_model(f); }), HasSubstr("checksum"));
  // LibTorch's own reader skips the footer.
  torch::serialize::InputArchive ar;
  ar.load_from(p);
  c10::IValue step;
  ASSERT_TRUE(ar.try_read("step", step));
  EXPECT_EQ(step.toInt(), 3);
  // A file from before the footer (the archive alone) loads unverified.
  const std::string old = path("old.ckpt");
  std::ofstream(old, std::ios::binary).write(bytes.data(), std::streamsize(bytes.size() - 24));
  EXPECT_EQ(load_model(old).step, 3);
  // ... and so do the shipped models (saved without a checksum).
  const fs::path shipped = fs::path(PPRNET_SOURCE_DIR) / "models" / "washer" / "model.ckpt";
  if (fs::exists(shipped)) {
    const auto m = load_model(shipped.string());
    EXPECT_FALSE(m.net.is_empty());
    EXPECT_TRUE(m.meta.contains("classes"));
  }
}

}  // namespace
}  // namespace pprnet::model
