// pprnet/model/layers.h — PointNet++ building blocks (torch::nn modules).
//
// Tensors are channel-first like the reference: features [B, C, ...],
// coordinates [B, N, 3]. Coordinates here are in net units (see
// net_config.h: mm for the presets); the model converts from metres.
//
// The point operators (FPS, ball query, grouping, 3-NN interpolation) come
// from pprnet/ops/ops.h; `ops::Backend` picks the custom kernels (default)
// or the plain-torch reference versions (`pprnet bench net` compares them).
#pragma once

#include "pprnet/model/net_config.h"
#include "pprnet/ops/ops.h"

#include <torch/torch.h>

#include <string>
#include <utility>
#include <vector>

namespace pprnet::model {

/// Shared MLP: a stack of 1x1 convolutions applied to every element of a
/// [B, C, *] tensor (grouped neighbourhoods [B, C, M, K] or per-point
/// features [B, C, N]). Each layer is conv (no bias) + BN + ReLU, except the
/// last one when `last_linear` (conv with bias, nothing after: head outputs).
///
/// The 1x1 convolutions run as torch::conv1d on [B, C, L] (oneDNN on CPU,
/// cuDNN on CUDA); weights are stored as Conv1d weights [Cout, Cin, 1] under
/// the names convI.weight / bnI.*. In eval mode the BN is folded into the
/// convolution (one pass over the output instead of three).
struct SharedMLPOptions {
  int64_t in_channels = 0;
  std::vector<int64_t> widths;  ///< output width of each layer
  bool last_linear = false;
  double bn_momentum = 0.5;  ///< PyTorch convention
  double bn_eps = 1e-5;
};

/// Every layer's linear map (W [Cout, Cin], bias or undefined).
using LinearMaps = std::vector<std::pair<torch::Tensor, torch::Tensor>>;

class SharedMLPImpl : public torch::nn::Module {
 public:
  explicit SharedMLPImpl(const SharedMLPOptions& o);
  /// x: [B, in_channels, *] → [B, widths.back(), *]. `maps`: linear_maps(),
  /// computed here when empty (a caller running many chunks computes them
  /// once: in eval mode each one folds a BN).
  torch::Tensor forward(const torch::Tensor& x, const LinearMaps& maps = {});
  int64_t out_channels() const { return opts_.widths.back(); }
  const std::vector<int64_t>& widths() const { return opts_.widths; }
  void set_bn_momentum(double m);

  /// Every layer's linear map as forward applies it: in eval mode with the
  /// BN folded in.
  LinearMaps linear_maps() const;
  /// The rest of forward given layer 0's linear output `pre` [B, widths[0],
  /// *] (= conv0(x), with linear_maps()[0]): layer 0's BN (training) and
  /// ReLU, then layers 1…; [B, widths.back(), *]. forward(x) equals
  /// forward_after_first_linear(conv0(x)).
  torch::Tensor forward_after_first_linear(const torch::Tensor& pre, const LinearMaps& maps = {});

 private:
  /// forward's body: x = the MLP's input, or with `after_first_linear`
  /// layer 0's linear output.
  torch::Tensor run(const torch::Tensor& x, bool after_first_linear, const LinearMaps& maps);
  /// Layers from..end on h [B, C, L] (fold: eval-mode BN folded in into
  /// `maps`); layer `from` starts from its input.
  torch::Tensor layers(torch::Tensor h, const LinearMaps& maps, bool fold, size_t from = 0);
  std::pair<torch::Tensor, torch::Tensor> linear_map(size_t i, bool fold) const;
  /// Layer i's BN (unless folded) and ReLU on its linear output (none for a
  /// last linear layer).
  torch::Tensor finish_layer(size_t i, torch::Tensor h, bool fold);

  SharedMLPOptions opts_;
  std::vector<torch::nn::Conv1d> convs_;
  std::vector<torch::nn::BatchNorm1d> bns_;  ///< one per non-linear layer
};
TORCH_MODULE(SharedMLP);

/// Set abstraction (SSG = one scale, MSG = several): `npoint` centres by
/// furthest point sampling; per scale, the first `nsample` points within
/// `radius` of each centre (ball query), their coordinates relative to the
/// centre concatenated before their features, a shared MLP and a max over
/// the neighbourhood; the scales' outputs are concatenated.
///
/// The MLP's first layer is linear in the grouped input, W·[x_j − c; f_j] =
/// W·[x_j; f_j] − W_xyz·c, so it can run before the grouping: once per
/// input point (N) instead of once per neighbour slot (M·K, 2–8× more in the
/// presets), then the grouping gathers its C' outputs and subtracts the
/// centre's term. Exact in arithmetic (coordinates are taken relative to
/// the centres' mean first, so float32 cancellation stays at the size of the
/// neighbourhood, not of the camera distance); the same weights, batch
/// statistics and gradients. `Auto` (the default) projects first where the
/// grouped input is at least as wide as the first layer (C + 3 ≥ C': every
/// level but the first, whose 3 coordinates would become 32+ channels to
/// gather); docs/performance.md, "Project, then gather". Feature
/// propagation does the same with its interpolation (below).
enum class FirstLayerOrder { Auto, GatherFirst, ProjectFirst };

class SetAbstractionImpl : public torch::nn::Module {
 public:
  /// `in_channels`: feature channels of the input points (0 = xyz only).
  SetAbstractionImpl(const SALevel& level, int64_t in_channels, double bn_momentum, double bn_eps);
  struct Output {
    torch::Tensor xyz;       ///< [B, npoint, 3] centres
    torch::Tensor features;  ///< [B, out_channels, npoint]
  };
  /// xyz [B, N, 3] (N ≥ npoint), features [B, in_channels, N] or undefined
  /// when in_channels == 0.
  Output forward(const torch::Tensor& xyz, const torch::Tensor& features);
  int64_t out_channels() const { return level_.out_channels(); }
  void set_backend(ops::Backend b) { backend_ = b; }
  void set_bn_momentum(double m);
  void set_first_layer_order(FirstLayerOrder o) { order_ = o; }
  /// Whether scale k's first layer runs before the grouping (as forward does).
  bool projects_first(size_t k) const;

 private:
  SALevel level_;
  int64_t in_channels_;
  ops::Backend backend_ = ops::Backend::Custom;
  FirstLayerOrder order_ = FirstLayerOrder::Auto;
  std::vector<SharedMLP> mlps_;
};
TORCH_MODULE(SetAbstraction);

/// Feature propagation: features of the `known` points interpolated onto
/// the `unknown` ones (3 nearest known points, inverse-distance weights
/// 1/(d + 1e-8), normalised), concatenated with the unknown points' own
/// (skip) features, then a shared MLP.
///
/// The interpolation is linear too: the first layer's part on the
/// interpolated channels, W_a·Σ w_i f_i = Σ w_i (W_a f_i), runs on the known
/// points (4× fewer in the presets) before the interpolation, its skip part
/// W_b·f on the unknown points, and their sum replaces the concatenation.
/// `Auto` does so where the interpolated features are at least as wide as
/// the first layer (every level of both presets).
class FeaturePropagationImpl : public torch::nn::Module {
 public:
  FeaturePropagationImpl(int64_t in_channels, const std::vector<int64_t>& widths,
                         double bn_momentum, double bn_eps);
  /// unknown [B, n, 3], known [B, m, 3] (m ≥ 3), unknown_features
  /// [B, C1, n] or undefined, known_features [B, C2, m]; C1 + C2 =
  /// in_channels. Returns [B, widths.back(), n].
  torch::Tensor forward(const torch::Tensor& unknown, const torch::Tensor& known,
                        const torch::Tensor& unknown_features, const torch::Tensor& known_features);
  void set_backend(ops::Backend b) { backend_ = b; }
  void set_bn_momentum(double m) { mlp_->set_bn_momentum(m); }
  void set_first_layer_order(FirstLayerOrder o) { order_ = o; }
  /// Whether the first layer runs before the interpolation for known
  /// features of `known_channels` channels (as forward does).
  bool projects_first(int64_t known_channels) const;

 private:
  ops::Backend backend_ = ops::Backend::Custom;
  FirstLayerOrder order_ = FirstLayerOrder::Auto;
  SharedMLP mlp_{nullptr};
};
TORCH_MODULE(FeaturePropagation);

/// The point operators of one backend (what the layers call).
struct PointOps {
  at::Tensor (*furthest_point_sample)(const at::Tensor&, int64_t);
  at::Tensor (*ball_query)(const at::Tensor&, const at::Tensor&, double, int64_t);
  at::Tensor (*group_points)(const at::Tensor&, const at::Tensor&);
  at::Tensor (*gather_points)(const at::Tensor&, const at::Tensor&);
  std::tuple<at::Tensor, at::Tensor> (*three_nn)(const at::Tensor&, const at::Tensor&);
  at::Tensor (*three_interpolate)(const at::Tensor&, const at::Tensor&, const at::Tensor&);
};
const PointOps& point_ops(ops::Backend b);
const char* to_string(ops::Backend b);

}  // namespace pprnet::model
