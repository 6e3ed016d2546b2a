#include "pprnet/model/pprnet_net.h"

#include "pprnet/core/error.h"
#include "pprnet/model/profile.h"

#include <ATen/record_function.h>

namespace pprnet::model {

namespace {
SharedMLP make_head(int64_t in, const std::vector<int64_t>& hidden, int64_t out,
                    const NetConfig& c) {
  SharedMLPOptions o;
  o.in_channels = in;
  o.widths = hidden;
  o.widths.push_back(out);
  o.last_linear = true;
  o.bn_momentum = c.bn_momentum;
  o.bn_eps = c.bn_eps;
  return SharedMLP(o);
}
}  // namespace

PPRNetImpl::PPRNetImpl(const NetConfig& config) : config_(config) {
  config_.validate();
  std::vector<int64_t> channels{config_.input_feature_dims};
  for (size_t l = 0; l < config_.sa.size(); ++l) {
    sa_.push_back(register_module(
        "sa" + std::to_string(l),
        SetAbstraction(config_.sa[l], channels.back(), config_.bn_momentum, config_.bn_eps)));
    channels.push_back(config_.sa[l].out_channels());
  }
  fp_.resize(config_.sa.size(), nullptr);
  int64_t coarse = channels.back();
  for (int l = int(config_.sa.size()) - 1; l >= 0; --l) {
    fp_[l] = register_module("fp" + std::to_string(l),
                             FeaturePropagation(coarse + channels[l], config_.fp[l],
                                                config_.bn_momentum, config_.bn_eps));
    coarse = config_.fp[l].back();
  }
  int64_t f = config_.feature_dim();
  if (config_.num_classes > 1) {
    semantic_ = register_module("semantic_head",
                                make_head(f, config_.semantic_head, config_.num_classes, config_));
    f += config_.num_classes;
  }
  translation_ =
      register_module("translation_head", make_head(f, config_.translation_head, 3, config_));
  rotation_ = register_module("rotation_head", make_head(f, config_.rotation_head,
                                                         config_.rotation_output_dims(), config_));
  visibility_ =
      register_module("visibility_head", make_head(f, config_.visibility_head, 1, config_));
  if (config_.has_confidence_head())
    confidence_ = register_module(
        "confidence_head",
        make_head(f + confidence_extra_inputs(config_), config_.confidence_head, 1, config_));
}

void PPRNetImpl::set_backend(ops::Backend b) {
  backend_ = b;
  for (auto& s : sa_) s->set_backend(b);
  for (auto& f : fp_) f->set_backend(b);
}

void PPRNetImpl::set_first_layer_order(FirstLayerOrder o) {
  for (auto& s : sa_) s->set_first_layer_order(o);
  for (auto& f : fp_) f->set_first_layer_order(o);
}

void PPRNetImpl::set_bn_momentum(double m) {
  PPRNET_CHECK(m > 0 && m <= 1, "BN momentum must be in (0, 1] (got {})", m);
  for (auto& s : sa_) s->set_bn_momentum(m);
  for (auto& f : fp_) f->set_bn_momentum(m);
  for (auto* h : {&semantic_, &translation_, &rotation_, &visibility_, &confidence_})
    if (!h->is_empty()) (*h)->set_bn_momentum(m);
}

int64_t PPRNetImpl::num_parameters() const {
  int64_t n = 0;
  for (const auto& p : parameters()) n += p.numel();
  return n;
}

NetOutput PPRNetImpl::forward(const torch::Tensor& xyz, const torch::Tensor& features) {
  PPRNET_CHECK(xyz.defined() && xyz.dim() == 3 && xyz.size(2) == 3,
               "PPRNet: xyz must be [B, N, 3], got {}",
               xyz.defined() ? c10::str(xyz.sizes()) : std::string("undefined"));
  PPRNET_CHECK(xyz.scalar_type() == torch::kFloat || xyz.scalar_type() == torch::kDouble,
               "PPRNet: xyz must be float32 or float64, got {}", c10::toString(xyz.scalar_type()));
  const int64_t B = xyz.size(0), N = xyz.size(1);
  PPRNET_CHECK(N >= config_.sa.front().npoint,
               "PPRNet: {} points per cloud, fewer than the first level's {} centres (preset "
               "'{}' expects {})",
               N, config_.sa.front().npoint, config_.preset, config_.npoints);
  PPRNET_CHECK(!is_training() || B >= 2, "PPRNet: training needs a batch of >= 2 (got {})", B);
  if (config_.input_feature_dims > 0) {
    PPRNET_CHECK(features.defined() && features.dim() == 3 && features.size(0) == B &&
                     features.size(1) == config_.input_feature_dims && features.size(2) == N,
                 "PPRNet: features must be [{}, {}, {}]", B, config_.input_feature_dims, N);
  }
  const double scale = config_.input_scale;
  // Backbone, in net units.
  std::vector<torch::Tensor> lxyz{xyz * scale};
  std::vector<torch::Tensor> lfeat{config_.input_feature_dims > 0 ? features : torch::Tensor()};
  // Each layer is a profiler scope ("layer:sa1", …; profile.h): free when
  // no profiler is recording.
  for (size_t l = 0; l < sa_.size(); ++l) {
    RECORD_USER_SCOPE(std::string(kLayerScopePrefix) + "sa" + std::to_string(l + 1));
    auto o = sa_[l]->forward(lxyz.back(), lfeat.back());
    lxyz.push_back(o.xyz);
    lfeat.push_back(o.features);
  }
  torch::Tensor f = lfeat.back();
  for (int l = int(sa_.size()) - 1; l >= 0; --l) {
    RECORD_USER_SCOPE(std::string(kLayerScopePrefix) + "fp" + std::to_string(l));
    f = fp_[l]->forward(lxyz[l], lxyz[l + 1], lfeat[l], f);  // [B, F_l, N_l]
  }
  RECORD_USER_SCOPE(std::string(kLayerScopePrefix) + "heads");

  NetOutput out;
  out.features = f;
  torch::Tensor head_in = f;
  if (!semantic_.is_empty()) {
    torch::Tensor logits = semantic_->forward(f);  // [B, Nc, N]
    head_in = torch::cat({f, logits.detach()}, 1);
    out.logits = logits.transpose(1, 2);
  }
  out.offsets = translation_->forward(head_in).transpose(1, 2) / scale;  // [B, N, 3] m
  out.centres = xyz + out.offsets;
  out.rotation_params = rotation_->forward(head_in).transpose(1, 2);  // [B, N, 3|6|4]
  out.rotations = rotation_from_params(out.rotation_params, config_.rotation_output);
  out.visibility = visibility_->forward(head_in).squeeze(1);  // [B, N]
  if (!confidence_.is_empty()) {
    // The other heads' outputs as inputs, detached (their own losses train
    // them), the offset in net units like the backbone's coordinates.
    const torch::Tensor conf_in =
        torch::cat({head_in, (out.offsets * scale).detach().transpose(1, 2),
                    out.rotation_params.detach().transpose(1, 2),
                    out.visibility.detach().unsqueeze(1)},
                   1);
    out.confidence = confidence_->forward(conf_in).squeeze(1);  // [B, N]
  }
  return out;
}

NetOutput NetOutput::sample(int64_t i) const {
  auto n = [&](const torch::Tensor& t) { return t.defined() ? t.narrow(0, i, 1) : t; };
  NetOutput s;
  s.centres = n(centres);
  s.offsets = n(offsets);
  s.rotation_params = n(rotation_params);
  s.rotations = n(rotations);
  s.visibility = n(visibility);
  s.logits = n(logits);
  s.confidence = n(confidence);
  s.features = n(features);
  return s;
}

torch::Tensor euler_to_matrix(const torch::Tensor& angles) {
  PPRNET_CHECK(angles.dim() >= 1 && angles.size(-1) == 3,
               "euler_to_matrix: angles must be [..., 3], got {}", c10::str(angles.sizes()));
  const torch::Tensor c = torch::cos(angles), s = torch::sin(angles);
  const torch::Tensor ca = c.select(-1, 0), cb = c.select(-1, 1), cg = c.select(-1, 2);
  const torch::Tensor sa = s.select(-1, 0), sb = s.select(-1, 1), sg = s.select(-1, 2);
  const torch::Tensor sbsa = sb * sa, sbca = sb * ca;
  // Row-major entries of Rz(γ)·Ry(β)·Rx(α) (euler.h).
  std::vector<torch::Tensor> e{cg * cb,
                               cg * sbsa - sg * ca,
                               cg * sbca + sg * sa,
                               sg * cb,
                               sg * sbsa + cg * ca,
                               sg * sbca - cg * sa,
                               -sb,
                               cb * sa,
                               cb * ca};
  std::vector<int64_t> shape = angles.sizes().vec();
  shape.back() = 3;
  shape.push_back(3);
  return torch::stack(e, -1).view(shape);
}

namespace {
torch::Tensor normalised(const torch::Tensor& v) {
  return v / v.norm(2, -1, /*keepdim=*/true).clamp_min(1e-8);
}
}  // namespace

torch::Tensor sixd_to_matrix(const torch::Tensor& p) {
  PPRNET_CHECK(p.dim() >= 1 && p.size(-1) == 6, "sixd_to_matrix: input must be [..., 6], got {}",
               c10::str(p.sizes()));
  const auto opts = p.options();
  const torch::Tensor a = p.narrow(-1, 0, 3) + torch::tensor({1.0, 0.0, 0.0}, opts);
  const torch::Tensor b = p.narrow(-1, 3, 3) + torch::tensor({0.0, 1.0, 0.0}, opts);
  const torch::Tensor c1 = normalised(a);
  const torch::Tensor c2 = normalised(b - (c1 * b).sum(-1, true) * c1);
  const torch::Tensor c3 = torch::cross(c1, c2, -1);
  return torch::stack({c1, c2, c3}, -1);  // [..., 3, 3], columns c1 c2 c3
}

torch::Tensor quaternion_to_matrix(const torch::Tensor& p) {
  PPRNET_CHECK(p.dim() >= 1 && p.size(-1) == 4,
               "quaternion_to_matrix: input must be [..., 4], got {}", c10::str(p.sizes()));
  const torch::Tensor q = normalised(p + torch::tensor({1.0, 0.0, 0.0, 0.0}, p.options()));
  const torch::Tensor w = q.select(-1, 0), x = q.select(-1, 1), y = q.select(-1, 2),
                      z = q.select(-1, 3);
  std::vector<torch::Tensor> e{1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
                               2 * (x * y + w * z),     1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
                               2 * (x * z - w * y),     2 * (y * z + w * x), 1 - 2 * (x * x + y * y)};
  std::vector<int64_t> shape = p.sizes().vec();
  shape.back() = 3;
  shape.push_back(3);
  return torch::stack(e, -1).view(shape);
}

torch::Tensor rotation_from_params(const torch::Tensor& p, const std::string& kind) {
  if (kind == "euler") return euler_to_matrix(p);
  if (kind == "6d") return sixd_to_matrix(p);
  if (kind == "quat") return quaternion_to_matrix(p);
  fail("rotation_from_params: unknown rotation output \"{}\" (euler, 6d or quat)", kind);
}

}  // namespace pprnet::model
