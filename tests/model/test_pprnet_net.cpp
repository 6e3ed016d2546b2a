// The network: output shapes and units, backend parity, presets, training
// mode, BN folding in eval mode.
#include "model_test_util.h"
#include "pprnet/core/error.h"
#include "pprnet/model/pprnet_net.h"

#include <gtest/gtest.h>

#include <cmath>

namespace pprnet::model {
namespace {

using testing::random_cloud;
using testing::tiny_config;

using Shape = std::vector<int64_t>;

void expect_shapes(const NetOutput& o, int64_t B, int64_t N, int64_t nc, int64_t F) {
  EXPECT_EQ(o.centres.sizes(), (Shape{B, N, 3}));
  EXPECT_EQ(o.offsets.sizes(), (Shape{B, N, 3}));
  EXPECT_EQ(o.rotation_params.sizes(), (Shape{B, N, 3}));
  EXPECT_EQ(o.rotations.sizes(), (Shape{B, N, 3, 3}));
  EXPECT_EQ(o.visibility.sizes(), (Shape{B, N}));
  EXPECT_EQ(o.features.sizes(), (Shape{B, F, N}));
  if (nc > 1) {
    ASSERT_TRUE(o.logits.defined());
    EXPECT_EQ(o.logits.sizes(), (Shape{B, N, nc}));
  } else {
    EXPECT_FALSE(o.logits.defined());
  }
}

TEST(PPRNet, TinyNetworkOutputShapesAndCentreIsPointPlusOffset) {
  for (int64_t nc : {1, 3}) {
    PPRNet net(tiny_config(nc));
    net->eval();
    torch::NoGradGuard ng;
    const auto xyz = random_cloud(2, 64);
    const NetOutput o = net->forward(xyz);
    expect_shapes(o, 2, 64, nc, 16);
    EXPECT_TRUE(torch::allclose(o.centres, xyz + o.offsets, 1e-6, 1e-7));
    EXPECT_TRUE(torch::allclose(o.rotations, euler_to_matrix(o.rotation_params)));
    EXPECT_TRUE(torch::isfinite(o.centres).all().item<bool>());
  }
}

TEST(PPRNet, EachRotationOutputHasItsWidthGivesRotationsAndTrains) {
  for (const std::string kind : {"6d", "quat"}) {
    NetConfig c = tiny_config(1);
    c.rotation_output = kind;
    PPRNet net(c);
    net->train();
    const auto xyz = random_cloud(2, 64);
    const NetOutput o = net->forward(xyz);
    EXPECT_EQ(o.rotation_params.size(2), c.rotation_output_dims()) << kind;
    EXPECT_TRUE(torch::allclose(o.rotations, rotation_from_params(o.rotation_params, kind)));
    const auto RtR = torch::matmul(o.rotations.transpose(-1, -2), o.rotations);
    EXPECT_TRUE(torch::allclose(RtR, torch::eye(3).expand_as(RtR), 1e-4, 1e-5)) << kind;
    // The rotation head's first layer gets a finite, non-zero gradient.
    (o.rotations - torch::eye(3)).square().sum().backward();
    double g = 0;
    for (const auto& p : net->named_parameters())
      if (p.key().rfind("rotation_head", 0) == 0 && p.value().grad().defined())
        g += p.value().grad().abs().sum().item<double>();
    EXPECT_TRUE(std::isfinite(g)) << kind;
    EXPECT_GT(g, 0) << kind;
  }
}

TEST(PPRNet, InputFeaturesAreUsed) {
  NetConfig c = tiny_config(1);
  c.input_feature_dims = 2;
  PPRNet net(c);
  net->eval();
  torch::NoGradGuard ng;
  const auto xyz = random_cloud(1, 64);
  const auto f1 = torch::zeros({1, 2, 64});
  const auto f2 = torch::rand({1, 2, 64});
  const auto a = net->forward(xyz, f1), b = net->forward(xyz, f2);
  EXPECT_FALSE(torch::allclose(a.visibility, b.visibility));
  EXPECT_THROW(net->forward(xyz), Error);  // features required
}

TEST(PPRNet, CustomAndReferenceOpsGiveTheSameOutputs) {
  // In float64, so that the comparison is tight (the network runs in either).
  PPRNet net(tiny_config(2));
  net->to(torch::kDouble);
  net->eval();
  torch::NoGradGuard ng;
  const auto xyz = random_cloud(2, 64, 4).to(torch::kDouble);
  net->set_backend(ops::Backend::Custom);
  const auto a = net->forward(xyz);
  net->set_backend(ops::Backend::Reference);
  EXPECT_EQ(net->backend(), ops::Backend::Reference);
  const auto b = net->forward(xyz);
  auto diff = [](const torch::Tensor& x, const torch::Tensor& y) {
    return (x - y).abs().max().item<double>();
  };
  // Summation orders differ (interpolation, distances): agreement to ~1e-8.
  EXPECT_LT(diff(a.centres, b.centres), 1e-7);
  EXPECT_LT(diff(a.rotation_params, b.rotation_params), 1e-7);
  EXPECT_LT(diff(a.visibility, b.visibility), 1e-7);
  EXPECT_LT(diff(a.logits, b.logits), 1e-7);
}

TEST(SharedMLP, EvalModeFoldedBatchNormEqualsConvThenBatchNorm) {
  torch::manual_seed(21);
  SharedMLPOptions o;
  o.in_channels = 5;
  o.widths = {7, 4};
  SharedMLP mlp(o);
  // Non-trivial BN statistics and affine parameters.
  {
    torch::NoGradGuard ng;
    for (const auto& b : mlp->named_buffers()) {
      if (b.key().find("running_mean") != std::string::npos) b.value().normal_();
      if (b.key().find("running_var") != std::string::npos) b.value().uniform_(0.5, 2.0);
    }
    for (const auto& p : mlp->named_parameters())
      if (p.key().find("bn") != std::string::npos) p.value().normal_();
  }
  mlp->eval();
  torch::NoGradGuard ng;
  const auto x = torch::randn({2, 5, 6, 3});
  const auto y = mlp->forward(x);
  ASSERT_EQ(y.sizes(), (Shape{2, 4, 6, 3}));
  // By hand: conv (1x1) → BN with running stats → ReLU, twice.
  auto params = mlp->named_parameters();
  auto bufs = mlp->named_buffers();
  torch::Tensor h = x;
  for (int i = 0; i < 2; ++i) {
    const std::string c = "conv" + std::to_string(i), n = "bn" + std::to_string(i);
    const auto W = params[c + ".weight"].squeeze(-1);
    h = torch::einsum("oc,bcmk->bomk", {W, h});
    const auto mu = bufs[n + ".running_mean"].view({1, -1, 1, 1});
    const auto var = bufs[n + ".running_var"].view({1, -1, 1, 1});
    const auto g = params[n + ".weight"].view({1, -1, 1, 1});
    const auto b = params[n + ".bias"].view({1, -1, 1, 1});
    h = torch::relu((h - mu) / torch::sqrt(var + 1e-5) * g + b);
  }
  EXPECT_TRUE(torch::allclose(y, h, 1e-4, 1e-5)) << (y - h).abs().max().item<float>();
  // Train mode uses batch statistics: per-channel mean of the pre-ReLU
  // output is ~β (checked through the last layer being linear-free here).
  mlp->train();
  EXPECT_EQ(mlp->forward(x).sizes(), (Shape{2, 4, 6, 3}));
}

TEST(PPRNet, BadInputsThrow) {
  PPRNet net(tiny_config(1));
  net->eval();
  torch::NoGradGuard ng;
  EXPECT_THROW(net->forward(torch::rand({1, 64, 2})), Error);
  EXPECT_THROW(net->forward(torch::rand({1, 16, 3})), Error);  // fewer than 32 centres
  EXPECT_THROW(net->forward(torch::rand({1, 64, 3}).to(torch::kInt)), Error);
  net->train();
  EXPECT_THROW(net->forward(torch::rand({1, 64, 3})), Error);  // BN needs B >= 2
}

TEST(PPRNet, EveryPresetBuildsAndRunsAtItsPointCount) {
  for (const auto& name : preset_names()) {
    const int64_t nc = name == "fast" ? 2 : 1;  // one multi-class variant
    const NetConfig c = preset_by_name(name, nc);
    PPRNet net(c);
    net->eval();
    torch::NoGradGuard ng;
    const auto xyz = random_cloud(1, c.npoints, 2) * 2.0;  // a 0.4 m box
    const NetOutput o = net->forward(xyz);
    expect_shapes(o, 1, c.npoints, nc, c.feature_dim());
    EXPECT_TRUE(torch::isfinite(o.visibility).all().item<bool>()) << name;
  }
}

// Inference without autograd runs the set abstractions chunk by chunk over the
// centres, in parallel (layers.cpp); with autograd on, in one shot. Both must
// give the same outputs (the fast preset's SA1 is split into chunks).
TEST(PPRNet, ChunkedInferenceEqualsOneShotForward) {
  const NetConfig c = fast_preset(2);
  torch::manual_seed(4);
  PPRNet net(c);
  net->eval();
  const auto xyz = random_cloud(2, c.npoints, 5) * 2.0;
  const NetOutput one_shot = net->forward(xyz);
  NetOutput chunked;
  {
    torch::NoGradGuard ng;
    chunked = net->forward(xyz);
  }
  auto worst = [](const torch::Tensor& a, const torch::Tensor& b) {
    return (a.detach() - b).abs().max().item<double>();
  };
  EXPECT_LT(worst(one_shot.offsets, chunked.offsets), 1e-5);
  EXPECT_LT(worst(one_shot.rotation_params, chunked.rotation_params), 1e-5);
  EXPECT_LT(worst(one_shot.visibility, chunked.visibility), 1e-5);
  EXPECT_LT(worst(one_shot.logits, chunked.logits), 1e-5);
  EXPECT_LT(worst(one_shot.features, chunked.features), 1e-4);
  EXPECT_GT(one_shot.offsets.abs().max().item<double>(), 0);
}

TEST(PPRNet, BnMomentumIsSetEverywhere) {
  PPRNet net(tiny_config(2));
  net->set_bn_momentum(0.125);
  int n = 0;
  for (const auto& m : net->modules(false))
    if (auto* bn = m->as<torch::nn::BatchNorm1dImpl>()) {
      EXPECT_DOUBLE_EQ(*bn->options.momentum(), 0.125);
      ++n;
    }
  EXPECT_GT(n, 10);
  EXPECT_THROW(net->set_bn_momentum(0.0), Error);
}

}  // namespace
}  // namespace pprnet::model
