// Set abstraction: its MLP's first layer run before the grouping
// (FirstLayerOrder::ProjectFirst) must give what the grouped tensor run
// through the MLP gives (GatherFirst) — outputs, batch statistics and
// gradients, in training and in eval mode, one shot and chunked.
#include "pprnet/model/layers.h"

#include <gtest/gtest.h>

#include <string>
#include <vector>

namespace pprnet::model {
namespace {

double worst(const torch::Tensor& a, const torch::Tensor& b) {
  return (a.detach() - b.detach()).abs().max().item<double>();
}

SALevel two_scale_level() {
  SALevel l;
  l.npoint = 48;
  l.radius = {0.35, 0.6};
  l.nsample = {8, 16};
  l.mlps = {{4, 6}, {5, 3, 7}};
  return l;
}

struct Inputs {
  torch::Tensor xyz, features;
};

// Points in net-unit-like magnitudes: a unit cube 1000 units from the origin
// (the camera distance), so that the project-first shift matters in float32.
Inputs random_inputs(int64_t B, int64_t N, int64_t C, torch::ScalarType t, uint64_t seed) {
  torch::manual_seed(seed);
  Inputs in;
  in.xyz = torch::rand({B, N, 3}, torch::kDouble);
  in.xyz.select(2, 2).add_(1000.0);
  in.features = torch::randn({B, C, N}, torch::kDouble);
  in.xyz = in.xyz.to(t);
  in.features = in.features.to(t);
  return in;
}

// Gives every BN non-trivial running statistics and affine parameters, so
// that eval mode's folding is exercised.
void randomise_batch_norms(torch::nn::Module& m, uint64_t seed) {
  torch::manual_seed(seed);
  torch::NoGradGuard ng;
  for (auto& item : m.named_buffers()) {
    const std::string& name = item.key();
    if (name.find("running_mean") != std::string::npos) item.value().normal_(0, 0.5);
    if (name.find("running_var") != std::string::npos) item.value().uniform_(0.5, 2.0);
  }
  for (auto& item : m.named_parameters()) {
    if (item.key().find("bn") != std::string::npos) item.value().uniform_(0.5, 1.5);
  }
}

TEST(SetAbstraction, AutoProjectsFirstWhereTheGroupedInputIsAtLeastAsWide) {
  SALevel l = two_scale_level();  // first widths 4 and 5
  SetAbstraction xyz_only(l, 0, 0.5, 1e-5);  // grouped input: 3 channels
  EXPECT_FALSE(xyz_only->projects_first(0));
  EXPECT_FALSE(xyz_only->projects_first(1));
  SetAbstraction narrow(l, 1, 0.5, 1e-5);  // 4 channels: ≥ 4, < 5
  EXPECT_TRUE(narrow->projects_first(0));
  EXPECT_FALSE(narrow->projects_first(1));
  narrow->set_first_layer_order(FirstLayerOrder::GatherFirst);
  EXPECT_FALSE(narrow->projects_first(0));
  xyz_only->set_first_layer_order(FirstLayerOrder::ProjectFirst);
  EXPECT_TRUE(xyz_only->projects_first(1));
}

TEST(SetAbstraction, ProjectFirstEqualsGroupFirstInTrainingWithGradients) {
  const int64_t B = 2, N = 200, C = 6;
  SetAbstraction sa(two_scale_level(), C, 0.5, 1e-5);
  sa->to(torch::kDouble);
  sa->train();
  const Inputs in = random_inputs(B, N, C, torch::kDouble, 3);
  std::vector<torch::Tensor> out, feature_grad;
  std::vector<std::vector<torch::Tensor>> param_grad;
  std::vector<std::vector<torch::Tensor>> running;
  for (FirstLayerOrder o : {FirstLayerOrder::GatherFirst, FirstLayerOrder::ProjectFirst}) {
    torch::manual_seed(8);
    SetAbstraction copy(two_scale_level(), C, 0.5, 1e-5);
    copy->to(torch::kDouble);
    {
      torch::NoGradGuard ng;
      auto src = sa->parameters(), dst = copy->parameters();
      for (size_t i = 0; i < src.size(); ++i) dst[i].copy_(src[i]);
    }
    copy->train();
    copy->set_first_layer_order(o);
    torch::Tensor f = in.features.clone().requires_grad_(true);
    const auto r = copy->forward(in.xyz, f);
    const torch::Tensor weights = torch::linspace(-1, 2, r.features.numel(), torch::kDouble)
                                      .view_as(r.features);
    (r.features * weights).sum().backward();
    out.push_back(r.features.detach());
    feature_grad.push_back(f.grad());
    param_grad.emplace_back();
    for (const auto& p : copy->parameters()) param_grad.back().push_back(p.grad().clone());
    running.emplace_back();
    for (const auto& b : copy->buffers()) running.back().push_back(b.clone());
  }
  EXPECT_GT(out[0].abs().max().item<double>(), 0);
  EXPECT_LT(worst(out[0], out[1]), 1e-9);
  EXPECT_LT(worst(feature_grad[0], feature_grad[1]), 1e-9);
  ASSERT_EQ(param_grad[0].size(), param_grad[1].size());
  for (size_t i = 0; i < param_grad[0].size(); ++i) {
    EXPECT_GT(param_grad[0][i].abs().max().item<double>(), 0) << "parameter " << i;
    EXPECT_LT(worst(param_grad[0][i], param_grad[1][i]), 1e-8) << "parameter " << i;
  }
  // The BN running statistics saw the same batches.
  for (size_t i = 0; i < running[0].size(); ++i)
    EXPECT_LT(worst(running[0][i].to(torch::kDouble), running[1][i].to(torch::kDouble)), 1e-9)
        << "buffer " << i;
}

TEST(SetAbstraction, ProjectFirstEqualsGroupFirstInEvalOneShotAndChunked) {
  const int64_t B = 2, N = 3000, C = 6;
  SALevel l = two_scale_level();
  l.npoint = 1024;  // enough centres and width for the inference path to chunk
  l.mlps = {{40, 48}, {5, 3, 70}};
  SetAbstraction sa(l, C, 0.5, 1e-5);
  sa->to(torch::kDouble);
  randomise_batch_norms(*sa, 5);
  sa->eval();
  const Inputs in = random_inputs(B, N, C, torch::kDouble, 4);
  sa->set_first_layer_order(FirstLayerOrder::GatherFirst);
  const torch::Tensor ref = sa->forward(in.xyz, in.features).features.detach();
  sa->set_first_layer_order(FirstLayerOrder::ProjectFirst);
  const torch::Tensor one_shot = sa->forward(in.xyz, in.features).features.detach();
  torch::Tensor chunked;
  {
    torch::NoGradGuard ng;
    chunked = sa->forward(in.xyz, in.features).features;
  }
  EXPECT_GT(ref.abs().max().item<double>(), 0);
  EXPECT_LT(worst(ref, one_shot), 1e-9);
  EXPECT_LT(worst(ref, chunked), 1e-9);
}

// float32 at the camera distance: the project-first path shifts the
// coordinates to the centres' mean before projecting, so its rounding stays
// at the scale of the neighbourhood (without the shift, W·x at |x| ≈ 1000
// loses ~4 digits to the cancellation against W·c).
TEST(SetAbstraction, ProjectFirstKeepsFloat32PrecisionFarFromTheOrigin) {
  const int64_t B = 1, N = 400, C = 6;
  SetAbstraction sa(two_scale_level(), C, 0.5, 1e-5);
  randomise_batch_norms(*sa, 6);
  sa->eval();
  torch::NoGradGuard ng;
  const Inputs in = random_inputs(B, N, C, torch::kFloat, 7);
  sa->set_first_layer_order(FirstLayerOrder::ProjectFirst);
  const torch::Tensor fast = sa->forward(in.xyz, in.features).features;
  sa->to(torch::kDouble);
  sa->set_first_layer_order(FirstLayerOrder::GatherFirst);
  const torch::Tensor exact =
      sa->forward(in.xyz.to(torch::kDouble), in.features.to(torch::kDouble)).features;
  const double scale = exact.abs().max().item<double>();
  ASSERT_GT(scale, 0);
  EXPECT_LT(worst(fast.to(torch::kDouble), exact) / scale, 1e-5);
}

// Feature propagation: the first layer's interpolated part projected on the
// known points, then interpolated, plus the skip part, equals the
// concatenation through the MLP — with and without skip features, training
// (gradients to both inputs and every parameter) and eval (folded BN, chunked).
class FeaturePropagationOrder : public ::testing::TestWithParam<bool> {};

TEST_P(FeaturePropagationOrder, ProjectFirstEqualsGatherFirst) {
  const bool skip = GetParam();
  const int64_t B = 2, n = 1500, m = 300, C1 = skip ? 5 : 0, C2 = 9;
  const std::vector<int64_t> widths = {8, 400, 6};  // wide enough for eval to chunk
  torch::manual_seed(11);
  const torch::Tensor unknown = torch::rand({B, n, 3}, torch::kDouble) + 1000.0;
  const torch::Tensor known = torch::rand({B, m, 3}, torch::kDouble) + 1000.0;
  const torch::Tensor fu = skip ? torch::randn({B, C1, n}, torch::kDouble) : torch::Tensor();
  const torch::Tensor fk = torch::randn({B, C2, m}, torch::kDouble);
  FeaturePropagation fp(C1 + C2, widths, 0.5, 1e-5);
  fp->to(torch::kDouble);
  EXPECT_TRUE(fp->projects_first(C2));       // 9 ≥ 8
  EXPECT_FALSE(fp->projects_first(7));       // 7 < 8
  // Training: outputs and gradients.
  std::vector<torch::Tensor> out, grads;
  for (FirstLayerOrder o : {FirstLayerOrder::GatherFirst, FirstLayerOrder::ProjectFirst}) {
    fp->train();
    fp->zero_grad();
    fp->set_first_layer_order(o);
    torch::Tensor a = skip ? fu.clone().requires_grad_(true) : torch::Tensor();
    torch::Tensor k = fk.clone().requires_grad_(true);
    const torch::Tensor y = fp->forward(unknown, known, a, k);
    (y * torch::linspace(-1, 2, y.numel(), torch::kDouble).view_as(y)).sum().backward();
    out.push_back(y.detach());
    grads.push_back(k.grad());
    if (skip) grads.push_back(a.grad());
    for (const auto& p : fp->parameters()) grads.push_back(p.grad().clone());
  }
  EXPECT_GT(out[0].abs().max().item<double>(), 0);
  EXPECT_LT(worst(out[0], out[1]), 1e-9);
  const size_t per = grads.size() / 2;
  for (size_t i = 0; i < per; ++i) {
    EXPECT_GT(grads[i].abs().max().item<double>(), 0) << "gradient " << i;
    EXPECT_LT(worst(grads[i], grads[per + i]), 1e-8) << "gradient " << i;
  }
  // Eval, one shot (autograd on) and chunked (off).
  randomise_batch_norms(*fp, 12);
  fp->eval();
  fp->set_first_layer_order(FirstLayerOrder::GatherFirst);
  const torch::Tensor ref = fp->forward(unknown, known, fu, fk).detach();
  fp->set_first_layer_order(FirstLayerOrder::ProjectFirst);
  const torch::Tensor one_shot = fp->forward(unknown, known, fu, fk).detach();
  torch::Tensor chunked;
  {
    torch::NoGradGuard ng;
    chunked = fp->forward(unknown, known, fu, fk);
  }
  EXPECT_LT(worst(ref, one_shot), 1e-9);
  EXPECT_LT(worst(ref, chunked), 1e-9);
}

INSTANTIATE_TEST_SUITE_P(SkipFeatures, FeaturePropagationOrder, ::testing::Bool());

}  // namespace
}  // namespace pprnet::model
