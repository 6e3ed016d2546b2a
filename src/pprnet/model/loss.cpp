#include "pprnet/model/loss.h"

#include "pprnet/core/error.h"

#include <algorithm>
#include <cmath>

namespace pprnet::model {

namespace {
torch::Tensor mat3_tensor(const Mat3& m, const torch::TensorOptions& opts) {
  auto t = torch::empty({3, 3}, torch::TensorOptions().dtype(torch::kDouble));
  auto a = t.accessor<double, 2>();
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) a[r][c] = m(r, c);
  return t.to(opts);
}

torch::Tensor reduce_norm(const torch::Tensor& d, std::vector<int64_t> dims, RotationNorm norm,
                          double eps) {
  if (norm == RotationNorm::L1) return d.abs().sum(dims);
  return torch::sqrt(d.square().sum(dims) + eps);
}

std::string shape_of(const torch::Tensor& t) {
  return t.defined() ? c10::str(t.sizes()) : std::string("undefined");
}
}  // namespace

torch::Tensor rotation_distance(const torch::Tensor& pred, const torch::Tensor& gt,
                                const ClassSymmetry& sym, RotationNorm norm, double eps) {
  PPRNET_CHECK(
      pred.dim() == 3 && pred.size(1) == 3 && pred.size(2) == 3 && gt.sizes() == pred.sizes(),
      "rotation_distance: expected two [M, 3, 3] tensors, got {} and {}", shape_of(pred),
      shape_of(gt));
  const auto opts = pred.options().requires_grad(false);
  const torch::Tensor gt_c = gt.to(pred.scalar_type());
  if (sym.kind == ClassSymmetry::Kind::Revolution) {
    const torch::Tensor a = pred.select(2, 2);  // R·e_z  [M, 3]
    const torch::Tensor b = gt_c.select(2, 2);
    torch::Tensor d = reduce_norm(a - b, {1}, norm, eps);
    if (sym.flip) d = torch::minimum(d, reduce_norm(a + b, {1}, norm, eps));
    return d * sym.lambda;
  }
  std::vector<torch::Tensor> gl;
  gl.reserve(sym.G.size());
  for (const Mat3& g : sym.G) gl.push_back(mat3_tensor(g * sym.Lambda, opts));
  const torch::Tensor GL = torch::stack(gl, 0);                                // [K, 3, 3]
  const torch::Tensor P = torch::matmul(pred, mat3_tensor(sym.Lambda, opts));  // [M, 3, 3]
  const torch::Tensor Q = torch::matmul(gt_c.unsqueeze(1), GL.unsqueeze(0));   // [M, K, 3, 3]
  const torch::Tensor d = reduce_norm(P.unsqueeze(1) - Q, {2, 3}, norm, eps);  // [M, K]
  return sym.G.size() == 1 ? d.squeeze(1) : std::get<0>(d.min(1));
}

torch::Tensor confidence_targets(const torch::Tensor& et, const torch::Tensor& er,
                                 const torch::Tensor& fg, const LossOptions& o) {
  PPRNET_CHECK(et.dim() == 1 && er.sizes() == et.sizes() && fg.sizes() == et.sizes(),
               "confidence_targets: expected three [M] tensors, got {}, {} and {}", shape_of(et),
               shape_of(er), shape_of(fg));
  torch::NoGradGuard ng;
  const torch::Tensor f = fg.to(torch::kBool);
  const int64_t n = f.sum().item<int64_t>();
  if (n == 0) return torch::zeros(et.sizes(), et.options().requires_grad(false));
  const double mt = et.detach().masked_select(f).mean().item<double>();
  const double mr = er.detach().masked_select(f).mean().item<double>();
  const double tt = std::max(o.confidence_min_translation, mt / 2);
  const double tr = std::max(o.confidence_min_rotation, mr / 2);
  return (f & (et.detach() < tt) & (er.detach() < tr)).to(et.scalar_type());
}

LossTerms compute_loss(const NetOutput& pred, const LossTargets& target,
                       const std::vector<ClassSymmetry>& classes, const LossOptions& o) {
  PPRNET_CHECK(pred.centres.defined() && pred.centres.dim() == 3,
               "loss: prediction centres must be [B, N, 3], got {}", shape_of(pred.centres));
  const int64_t B = pred.centres.size(0), N = pred.centres.size(1), M = B * N;
  const int64_t nc = pred.logits.defined() ? pred.logits.size(2) : 1;
  PPRNET_CHECK(int64_t(classes.size()) == nc,
               "loss: {} class symmetries given for a network with {} classes", classes.size(), nc);
  auto check = [&](const torch::Tensor& t, std::vector<int64_t> shape, const char* name) {
    PPRNET_CHECK(t.defined() && t.sizes() == c10::IntArrayRef(shape),
                 "loss: target {} must be {}, got {}", name, c10::str(c10::IntArrayRef(shape)),
                 shape_of(t));
  };
  check(target.centres, {B, N, 3}, "centres");
  check(target.rotations, {B, N, 3, 3}, "rotations");
  check(target.visibility, {B, N}, "visibility");
  const auto dtype = pred.centres.scalar_type();
  const torch::Tensor vis = target.visibility.reshape({M}).to(dtype);

  torch::Tensor cls;
  if (target.class_ids.defined()) {
    check(target.class_ids, {B, N}, "class_ids");
    cls = target.class_ids.reshape({M}).to(pred.centres.device(), torch::kLong);
    const int64_t hi = cls.max().item<int64_t>();
    PPRNET_CHECK(hi < nc, "loss: class id {} out of range for {} classes", hi, nc);
  } else {
    PPRNET_CHECK(nc == 1, "loss: class_ids are required for a network with {} classes", nc);
    cls = torch::zeros({M}, pred.centres.options().dtype(torch::kLong));
  }
  PPRNET_CHECK(std::isfinite(o.class_balance) && o.class_balance >= 0 && o.class_balance <= 1,
               "loss: class balance must be in [0, 1], got {}", o.class_balance);
  torch::Tensor valid = (cls >= 0).to(dtype);
  if (nc > 1 && o.class_balance > 0) {
    // Per-class point counts in the batch (background excluded), the
    // multiplier (n̄ / n_k)^α per point, normalised to a valid-point mean of 1.
    const torch::Tensor counts =
        torch::bincount(cls.clamp_min(0), valid, nc).to(dtype).detach();  // [nc]
    const torch::Tensor present = counts > 0;
    const int64_t np = present.sum().item<int64_t>();
    if (np > 1) {
      const torch::Tensor mean = counts.sum() / double(np);
      const torch::Tensor mult =
          torch::where(present, torch::pow(mean / counts.clamp_min(1), o.class_balance),
                       torch::zeros_like(counts));
      torch::Tensor per_point = mult.index_select(0, cls.clamp_min(0)) * valid;
      per_point = per_point * (valid.sum() / per_point.sum().clamp_min(1e-12));
      valid = per_point;
    }
  }
  PPRNET_CHECK(
      std::isfinite(o.visibility_power) && o.visibility_power >= -1 && o.visibility_power <= 2,
      "loss: the visibility power must be in [-1, 2], got {}", o.visibility_power);
  // γ < 0 weighs hidden parts' points up: the label is floored first (the
  // background's 0 would be infinite; a part of a few points must not
  // outweigh the scene).
  const torch::Tensor w =
      (o.visibility_power == 1.0 ? vis
       : o.visibility_power >= 0 ? vis.clamp_min(0).pow(o.visibility_power)
                                 : vis.clamp_min(kNegativePowerFloor).pow(o.visibility_power)) *
      valid;
  const torch::Tensor wsum = w.sum().clamp_min(1e-12);
  // The pose terms' weights: w, or w × (s̄ / s_k)^β (size normalisation,
  // LossOptions::size_norm) scaled so that their sum stays Σ w.
  torch::Tensor wp = w;
  PPRNET_CHECK(std::isfinite(o.size_norm) && o.size_norm >= 0 && o.size_norm <= 1,
               "loss: size normalisation must be in [0, 1], got {}", o.size_norm);
  if (nc > 1 && o.size_norm > 0) {
    PPRNET_CHECK(o.class_sizes.size() == static_cast<size_t>(nc),
                 "loss: size normalisation needs {} class sizes, got {}", nc,
                 o.class_sizes.size());
    double log_mean = 0;
    for (size_t k = 0; k < o.class_sizes.size(); ++k) {
      PPRNET_CHECK(std::isfinite(o.class_sizes[k]) && o.class_sizes[k] > 0,
                   "loss: the size of class {} must be > 0 metres, got {}", k, o.class_sizes[k]);
      log_mean += std::log(o.class_sizes[k]) / double(nc);
    }
    std::vector<double> m(o.class_sizes.size());
    for (size_t k = 0; k < m.size(); ++k)
      m[k] = std::pow(std::exp(log_mean) / o.class_sizes[k], o.size_norm);
    const torch::Tensor mult = torch::tensor(m, torch::TensorOptions().dtype(torch::kDouble))
                                   .to(pred.centres.device(), dtype);
    wp = w * mult.index_select(0, cls.clamp_min(0));
    wp = wp * (wsum / wp.sum().clamp_min(1e-12));
  }

  LossTerms L;
  const torch::Tensor tdist =
      (pred.centres - target.centres.to(dtype)).abs().sum(-1).reshape({M});  // metres
  L.translation = (tdist * wp).sum() / wsum * o.translation_weight;

  const torch::Tensor Rp = pred.rotations.reshape({M, 3, 3});
  const torch::Tensor Rg = target.rotations.reshape({M, 3, 3});
  torch::Tensor rot_sum = torch::zeros({}, pred.centres.options());
  const bool conf = pred.confidence.defined();
  // Per-point rotation distances for the confidence labels.
  torch::Tensor rdist = conf ? torch::zeros({M}, pred.centres.options().requires_grad(false))
                             : torch::Tensor();
  for (int64_t k = 0; k < nc; ++k) {
    torch::Tensor idx = nc == 1 ? torch::Tensor() : torch::nonzero(cls == k).view(-1);
    if (idx.defined() && idx.numel() == 0) continue;
    const torch::Tensor rp = idx.defined() ? Rp.index_select(0, idx) : Rp;
    const torch::Tensor rg = idx.defined() ? Rg.index_select(0, idx) : Rg;
    const torch::Tensor wk = idx.defined() ? wp.index_select(0, idx) : wp;
    const torch::Tensor d =
        rotation_distance(rp, rg, classes[size_t(k)], o.rotation_norm, o.frobenius_eps);
    rot_sum = rot_sum + (d * wk).sum();
    if (conf) {
      if (idx.defined())
        rdist.index_copy_(0, idx, d.detach());
      else
        rdist = d.detach();
    }
  }
  L.rotation = rot_sum / wsum * o.rotation_weight;

  const torch::Tensor vis_err = (pred.visibility.reshape({M}) - vis).abs();
  if (target.point_weights.defined()) {
    check(target.point_weights, {B, N}, "point_weights");
    const torch::Tensor pw = target.point_weights.reshape({M}).to(pred.centres.device(), dtype);
    L.visibility = (vis_err * pw).sum() / pw.sum().clamp_min(1e-12) * o.visibility_weight;
  } else {
    L.visibility = vis_err.mean() * o.visibility_weight;
  }
  L.total = L.translation + L.rotation + L.visibility;

  if (nc > 1) {
    const torch::Tensor logits = pred.logits.reshape({M, nc});
    const torch::Tensor ce = torch::nn::functional::cross_entropy(
        logits, cls.clamp_min(0),
        torch::nn::functional::CrossEntropyFuncOptions().reduction(torch::kNone));
    const torch::Tensor u = o.semantic_visibility_weighted ? w : valid;
    L.semantic = (ce * u).sum() / u.sum().clamp_min(1e-12) * o.semantic_weight;
    L.total = L.total + L.semantic;
  }
  if (conf) {
    PPRNET_CHECK(pred.confidence.numel() == M, "loss: confidence must be [B, N], got {}",
                 shape_of(pred.confidence));
    const torch::Tensor fg = w > 0;
    const torch::Tensor y = confidence_targets(tdist.detach(), rdist, fg, o);
    const torch::Tensor bce = torch::nn::functional::binary_cross_entropy_with_logits(
        pred.confidence.reshape({M}), y,
        torch::nn::functional::BinaryCrossEntropyWithLogitsFuncOptions().reduction(torch::kNone));
    const torch::Tensor fgf = fg.to(dtype);
    L.confidence = (bce * fgf).sum() / fgf.sum().clamp_min(1) * o.confidence_weight;
    L.total = L.total + L.confidence;
  }
  return L;
}

}  // namespace pprnet::model
