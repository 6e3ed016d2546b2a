// pprnet/model/pprnet_net.h — the PPR-Net network (SPEC §2.2–2.3).
//
//   auto cfg = pprnet::model::preset_by_name("fast", /*num_classes=*/1);
//   pprnet::model::PPRNet net(cfg);            // random weights
//   net->eval();
//   torch::NoGradGuard ng;
//   auto out = net->forward(xyz);              // xyz [B, N, 3] float32, metres
//   out.centres[b][i] ...                      // [B, N, 3] metres
//
// Backbone: PointNet++ (SA levels then FP levels, config in net_config.h) →
// a per-point feature [B, F, N]. Heads (shared MLPs, last layer linear):
//   semantic    F → … → Nc logits      (only when Nc > 1; its logits,
//                                       detached, are concatenated to the
//                                       features feeding the other heads)
//   translation → 3: offset to the object centre (net units, returned in m)
//   rotation    → 3, 6 or 4 parameters (NetConfig::rotation_output), mapped
//                 to a matrix by rotation_from_params: Euler angles (α, β, γ),
//                 R = Rz(γ)·Ry(β)·Rx(α) (euler.h, the paper's); the 6D one
//                 (Zhou et al. 2019); or a quaternion. Each map sends the zero
//                 output to the identity (6D and quaternion add it).
//   visibility  → 1: the visibility of the point's instance (no squashing)
//   confidence  → 1 logit (only with NetConfig::confidence_head, PPR-Net++):
//                 whether the point's own pose vote is among the good ones;
//                 input: the heads' input + the detached offset (net units),
//                 rotation parameters and visibility
// Units: inputs and outputs in metres; internally xyz × input_scale (mm).
#pragma once

#include "pprnet/model/layers.h"
#include "pprnet/model/net_config.h"

#include <torch/torch.h>

namespace pprnet::model {

/// What forward returns. B = batch, N = points, Nc = classes.
struct NetOutput {
  torch::Tensor centres;     ///< [B, N, 3] metres: point + offset (input frame)
  torch::Tensor offsets;     ///< [B, N, 3] metres
  /// [B, N, k] the rotation head's output: k = 3 Euler angles (radians),
  /// 6 (6D) or 4 (quaternion), per NetConfig::rotation_output.
  torch::Tensor rotation_params;
  torch::Tensor rotations;   ///< [B, N, 3, 3] = rotation_from_params(rotation_params)
  torch::Tensor visibility;  ///< [B, N]
  torch::Tensor logits;      ///< [B, N, Nc]; undefined when Nc == 1
  /// [B, N] confidence logits (sigmoid = probability that the point's vote
  /// is good); undefined without a confidence head.
  torch::Tensor confidence;
  torch::Tensor features;    ///< [B, F, N] backbone features
  /// Cloud i alone (every defined field narrowed to batch 1; views).
  NetOutput sample(int64_t i) const;
};

class PPRNetImpl : public torch::nn::Module {
 public:
  /// Builds the layers of `config` (validated; throws pprnet::Error).
  explicit PPRNetImpl(const NetConfig& config);

  /// xyz [B, N, 3] metres (float32 or float64), N ≥ sa[0].npoint (usually
  /// N = config.npoints); features [B, input_feature_dims, N] or undefined
  /// when input_feature_dims == 0. Train mode needs B ≥ 2 (batch norm).
  NetOutput forward(const torch::Tensor& xyz, const torch::Tensor& features = {});

  const NetConfig& config() const { return config_; }
  /// Point operators used by every layer (default ops::Backend::Custom).
  void set_backend(ops::Backend b);
  ops::Backend backend() const { return backend_; }
  /// Where every set abstraction runs its MLPs' first layer (default Auto;
  /// the same outputs either way: layers.h, FirstLayerOrder).
  void set_first_layer_order(FirstLayerOrder o);
  /// Sets every BN layer's momentum (PyTorch convention; the reference
  /// schedule: 0.5 × 0.5^⌊epoch/80⌋, floor 0.001).
  void set_bn_momentum(double m);
  /// Number of trainable scalars.
  int64_t num_parameters() const;

 private:
  NetConfig config_;
  ops::Backend backend_ = ops::Backend::Custom;
  std::vector<SetAbstraction> sa_;
  std::vector<FeaturePropagation> fp_;  ///< fp_[l] propagates level l+1 onto level l
  SharedMLP semantic_{nullptr}, translation_{nullptr}, rotation_{nullptr}, visibility_{nullptr},
      confidence_{nullptr};
};
TORCH_MODULE(PPRNet);

/// Differentiable euler_to_matrix (euler.h): angles [..., 3] → [..., 3, 3].
torch::Tensor euler_to_matrix(const torch::Tensor& angles);
/// 6D → rotation (Zhou et al., CVPR 2019): [..., 6] = (a, b), the matrix's
/// columns are c1 = â, c2 = the unit part of b orthogonal to c1, c3 = c1 × c2,
/// with a = p[0:3] + e_x and b = p[3:6] + e_y (so p = 0 is the identity).
torch::Tensor sixd_to_matrix(const torch::Tensor& p);
/// Quaternion (w, x, y, z) + (1, 0, 0, 0), normalised → rotation [..., 3, 3].
torch::Tensor quaternion_to_matrix(const torch::Tensor& p);
/// Dispatch on NetConfig::rotation_output ("euler" | "6d" | "quat").
torch::Tensor rotation_from_params(const torch::Tensor& p, const std::string& kind);

}  // namespace pprnet::model
