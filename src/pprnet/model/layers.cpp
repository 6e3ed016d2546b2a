#include "pprnet/model/layers.h"

#include "pprnet/core/error.h"

#include <ATen/Parallel.h>

#include <algorithm>
#include <functional>

namespace pprnet::model {

namespace {

/// Inference chunking (SharedMLP along points, set abstraction along
/// centres): the chunk length whose widest intermediate, `bytes_per_unit`
/// per unit of length, fills about 2 MB of cache; within [min_len, total].
int64_t cache_chunk_length(int64_t bytes_per_unit, int64_t min_len, int64_t total) {
  constexpr int64_t kTargetBytes = int64_t{2} << 20;
  return std::clamp<int64_t>(kTargetBytes / std::max<int64_t>(bytes_per_unit, 1),
                             std::min(min_len, total), total);
}

int64_t widest_of(int64_t in, const std::vector<int64_t>& widths) {
  for (int64_t w : widths) in = std::max(in, w);
  return in;
}

/// fn(start, length) for consecutive chunks of [0, total), chunks in
/// parallel, each worker under the caller's inference mode and no autograd.
template <class Fn>
void for_each_chunk(int64_t total, int64_t len, const Fn& fn) {
  const int64_t chunks = (total + len - 1) / len;
  const bool inference = c10::InferenceMode::is_enabled();
  at::parallel_for(0, chunks, 1, [&](int64_t c0, int64_t c1) {
    c10::InferenceMode inference_guard(inference);
    torch::NoGradGuard no_grad;
    for (int64_t c = c0; c < c1; ++c) {
      const int64_t start = c * len;
      fn(start, std::min(len, total - start));
    }
  });
}

/// h [B, Cin, L] → [B, Cout, L] through the 1x1 convolution W [Cout, Cin]
/// (+ bias [Cout] when defined). torch::conv1d runs on oneDNN on CPU (cuDNN
/// on CUDA), forward and backward: on this machine's 2 cores a fast-preset
/// training step took half the time of the same layers as torch::matmul
/// (W · X folded into one GEMM by transposing copies of X and of the result
/// at every layer, and the BN and ReLU passes then ran on strided tensors);
/// docs/performance.md, "Training step".
torch::Tensor conv1x1(const torch::Tensor& h, const torch::Tensor& W, const torch::Tensor& bias) {
  return torch::conv1d(h, W.unsqueeze(2), bias);
}

/// Inference (no autograd) of one layer: out = W · h (+ bias) (then ReLU)
/// as one GEMM per batch element into a fresh output, then one pass adding
/// the bias and clamping. torch::conv1d on one thread takes LibTorch's
/// slow_conv2d path for a 1x1 kernel, which first copies the bias into the
/// whole output and then runs the GEMM on top of it, and the ReLU is a third
/// pass. Paper preset forward, two threads (oneDNN's conv there): 168 ms
/// with this, 170 ms with conv1d; one thread: level (`pprnet bench net`).
/// On CUDA: conv1d and an in-place ReLU (the loop below is host code).
torch::Tensor linear_inference(const torch::Tensor& h, const torch::Tensor& W,
                               const torch::Tensor& bias, bool relu) {
  if (!h.device().is_cpu()) {  // CUDA: cuDNN's convolution, then the ReLU
    torch::Tensor out = conv1x1(h, W, bias);
    return relu ? out.relu_() : out;
  }
  const int64_t B = h.size(0), L = h.size(2), cout = W.size(0);
  torch::Tensor out = torch::empty({B, cout, L}, h.options());
  const torch::Tensor Wc = W.contiguous();
  for (int64_t b = 0; b < B; ++b) {
    torch::Tensor ob = out[b];
    torch::mm_out(ob, Wc, h[b]);
  }
  if (!bias.defined() && !relu) return out;
  AT_DISPATCH_FLOATING_TYPES(out.scalar_type(), "linear_inference", [&] {
    scalar_t* o = out.data_ptr<scalar_t>();
    const torch::Tensor bc = bias.defined() ? bias.contiguous() : torch::Tensor();
    const scalar_t* bp = bias.defined() ? bc.data_ptr<scalar_t>() : nullptr;
    at::parallel_for(0, B * cout, 16, [&](int64_t r0, int64_t r1) {
      for (int64_t r = r0; r < r1; ++r) {
        scalar_t* row = o + r * L;
        const scalar_t add = bp ? bp[r % cout] : scalar_t(0);
        if (relu) {
          for (int64_t l = 0; l < L; ++l) {
            const scalar_t v = row[l] + add;
            row[l] = v > scalar_t(0) ? v : scalar_t(0);
          }
        } else {
          for (int64_t l = 0; l < L; ++l) row[l] += add;
        }
      }
    });
  });
  return out;
}

/// The first layer's place for an MLP whose gathered input has `channels`.
bool first_layer_before_gather(FirstLayerOrder o, int64_t channels,
                               const std::vector<int64_t>& widths) {
  switch (o) {
    case FirstLayerOrder::GatherFirst: return false;
    case FirstLayerOrder::ProjectFirst: return true;
    case FirstLayerOrder::Auto: break;
  }
  return projects_before_gather(channels, widths);
}

}  // namespace

const PointOps& point_ops(ops::Backend b) {
  static const PointOps custom{
      &ops::furthest_point_sample, &ops::ball_query, &ops::group_points,
      &ops::gather_points,         &ops::three_nn,   &ops::three_interpolate};
  static const PointOps reference{&ops::reference::furthest_point_sample,
                                  &ops::reference::ball_query,
                                  &ops::reference::group_points,
                                  &ops::reference::gather_points,
                                  &ops::reference::three_nn,
                                  &ops::reference::three_interpolate};
  return b == ops::Backend::Custom ? custom : reference;
}

const char* to_string(ops::Backend b) { return b == ops::Backend::Custom ? "custom" : "reference"; }

// ---------------------------------------------------------------------------
SharedMLPImpl::SharedMLPImpl(const SharedMLPOptions& o) : opts_(o) {
  PPRNET_CHECK(o.in_channels > 0, "SharedMLP: in_channels must be > 0 (got {})", o.in_channels);
  PPRNET_CHECK(!o.widths.empty(), "SharedMLP: no layer");
  int64_t cin = o.in_channels;
  for (size_t i = 0; i < o.widths.size(); ++i) {
    const bool linear = o.last_linear && i + 1 == o.widths.size();
    auto conv = torch::nn::Conv1d(torch::nn::Conv1dOptions(cin, o.widths[i], 1).bias(linear));
    convs_.push_back(register_module("conv" + std::to_string(i), conv));
    if (!linear) {
      auto bn = torch::nn::BatchNorm1d(
          torch::nn::BatchNormOptions(o.widths[i]).momentum(o.bn_momentum).eps(o.bn_eps));
      bns_.push_back(register_module("bn" + std::to_string(i), bn));
    }
    cin = o.widths[i];
  }
}

void SharedMLPImpl::set_bn_momentum(double m) {
  for (auto& bn : bns_) bn->options.momentum(m);
}

torch::Tensor SharedMLPImpl::forward(const torch::Tensor& x, const LinearMaps& maps) {
  PPRNET_CHECK(x.dim() >= 3 && x.size(1) == opts_.in_channels,
               "SharedMLP: expected [B, {}, *], got {}", opts_.in_channels, c10::str(x.sizes()));
  return run(x, false, maps);
}

torch::Tensor SharedMLPImpl::forward_after_first_linear(const torch::Tensor& pre,
                                                        const LinearMaps& maps) {
  PPRNET_CHECK(pre.dim() >= 3 && pre.size(1) == opts_.widths.front(),
               "SharedMLP: expected layer 0's output [B, {}, *], got {}", opts_.widths.front(),
               c10::str(pre.sizes()));
  return run(pre, true, maps);
}

torch::Tensor SharedMLPImpl::run(const torch::Tensor& x, bool after_first_linear,
                                 const LinearMaps& given) {
  const int64_t B = x.size(0), C = x.size(1);
  std::vector<int64_t> out_shape = x.sizes().vec();
  out_shape[1] = opts_.widths.back();
  const torch::Tensor h = x.reshape({B, C, -1});
  const bool fold = !is_training();
  const int64_t L = h.size(2);
  const LinearMaps computed = given.empty() ? linear_maps() : LinearMaps{};
  const LinearMaps& maps = given.empty() ? computed : given;
  auto body = [&](torch::Tensor in) {
    return after_first_linear ? layers(finish_layer(0, std::move(in), fold), maps, fold, 1)
                              : layers(std::move(in), maps, fold);
  };
  // Inference without autograd: long inputs (per-point features of 16384
  // points) go through all layers chunk by chunk along L, chunks in
  // parallel, so each chunk's intermediates stay in cache (~2 MB) instead of
  // streaming [B, C, L] through memory once per layer.
  const int64_t len = cache_chunk_length(4 * widest_of(C, opts_.widths) * B, 256, L);
  if (!fold || torch::GradMode::is_enabled() || len >= L) return body(h).view(out_shape);
  torch::Tensor out = torch::empty({B, opts_.widths.back(), L}, h.options());
  for_each_chunk(L, len, [&](int64_t l0, int64_t n) {
    out.narrow(2, l0, n).copy_(body(h.narrow(2, l0, n)));
  });
  return out.view(out_shape);
}

std::pair<torch::Tensor, torch::Tensor> SharedMLPImpl::linear_map(size_t i, bool fold) const {
  const auto& conv = convs_[i];
  const torch::Tensor W =
      conv->weight.view({conv->options.out_channels(), conv->options.in_channels()});
  if (i >= bns_.size()) return {W, conv->bias};  // last, linear layer
  if (!fold) return {W, torch::Tensor()};
  // y = γ (Wx − μ)/σ + β = (s W) x + (β − s μ), s = γ/σ.
  const auto& bn = bns_[i];
  torch::Tensor s = bn->weight / torch::sqrt(bn->running_var + bn->options.eps());
  return {W * s.unsqueeze(1), bn->bias - s * bn->running_mean};
}

LinearMaps SharedMLPImpl::linear_maps() const {
  LinearMaps maps;
  for (size_t i = 0; i < convs_.size(); ++i) maps.push_back(linear_map(i, !is_training()));
  return maps;
}

torch::Tensor SharedMLPImpl::finish_layer(size_t i, torch::Tensor h, bool fold) {
  if (i >= bns_.size()) return h;
  if (!fold) h = bns_[i]->forward(h);
  return h.relu_();
}

torch::Tensor SharedMLPImpl::layers(torch::Tensor h, const LinearMaps& maps, bool fold,
                                    size_t from) {
  const bool inference = fold && !torch::GradMode::is_enabled();
  for (size_t i = from; i < convs_.size(); ++i) {
    const auto& [W, b] = maps[i];
    h = inference ? linear_inference(h, W, b, i < bns_.size())
                  : finish_layer(i, conv1x1(h, W, b), fold);
  }
  return h;
}

// ---------------------------------------------------------------------------
SetAbstractionImpl::SetAbstractionImpl(const SALevel& level, int64_t in_channels,
                                       double bn_momentum, double bn_eps)
    : level_(level), in_channels_(in_channels) {
  for (size_t k = 0; k < level.mlps.size(); ++k) {
    SharedMLPOptions o;
    o.in_channels = in_channels + 3;
    o.widths = level.mlps[k];
    o.bn_momentum = bn_momentum;
    o.bn_eps = bn_eps;
    mlps_.push_back(register_module("mlp" + std::to_string(k), SharedMLP(o)));
  }
}

void SetAbstractionImpl::set_bn_momentum(double m) {
  for (auto& mlp : mlps_) mlp->set_bn_momentum(m);
}

bool SetAbstractionImpl::projects_first(size_t k) const {
  return first_layer_before_gather(order_, in_channels_ + 3, level_.mlps[k]);
}

SetAbstractionImpl::Output SetAbstractionImpl::forward(const torch::Tensor& xyz,
                                                       const torch::Tensor& features) {
  PPRNET_CHECK(xyz.dim() == 3 && xyz.size(2) == 3, "SetAbstraction: xyz must be [B, N, 3], got {}",
               c10::str(xyz.sizes()));
  PPRNET_CHECK(xyz.size(1) >= level_.npoint,
               "SetAbstraction: {} input points, fewer than the {} centres asked for", xyz.size(1),
               level_.npoint);
  if (in_channels_ > 0)
    PPRNET_CHECK(features.defined() && features.dim() == 3 && features.size(1) == in_channels_ &&
                     features.size(2) == xyz.size(1),
                 "SetAbstraction: features must be [B, {}, {}]", in_channels_, xyz.size(1));
  const PointOps& P = point_ops(backend_);
  const torch::Tensor xyz_c = xyz.contiguous();
  const torch::Tensor xyz_t = xyz_c.transpose(1, 2).contiguous();  // [B, 3, N]
  torch::Tensor centre_idx, new_xyz_t;
  {
    torch::NoGradGuard no_grad;                                  // coordinates carry no gradient
    centre_idx = P.furthest_point_sample(xyz_c, level_.npoint);  // [B, M]
    new_xyz_t = P.gather_points(xyz_t, centre_idx);              // [B, 3, M]
  }
  Output out;
  out.xyz = new_xyz_t.transpose(1, 2).contiguous();  // [B, M, 3]
  // Grouped source (group-first scales): relative xyz first, then the
  // features (as the reference). Project-first scales: the points' and the
  // centres' coordinates relative to the centres' mean (a constant shift:
  // W·(x − c) is unchanged).
  torch::Tensor source, shifted_source, shifted_centres;
  const torch::Tensor centre = new_xyz_t.unsqueeze(-1);  // [B, 3, M, 1]
  for (size_t k = 0; k < mlps_.size(); ++k) {
    if (!projects_first(k) && !source.defined()) {
      source = in_channels_ > 0 ? torch::cat({xyz_t, features}, 1) : xyz_t;
    } else if (projects_first(k) && !shifted_source.defined()) {
      const torch::Tensor origin = new_xyz_t.mean(2, /*keepdim=*/true);  // [B, 3, 1]
      shifted_centres = new_xyz_t - origin;                               // [B, 3, M]
      shifted_source =
          in_channels_ > 0 ? torch::cat({xyz_t - origin, features}, 1) : xyz_t - origin;
    }
  }
  std::vector<torch::Tensor> pooled;
  pooled.reserve(mlps_.size());
  // Inference (eval mode, no autograd): centres are processed in chunks
  // small enough for the grouped tensor and the MLP's intermediates to stay
  // in cache (~2 MB), chunks in parallel. Materialising [B, C', M, K] for all
  // centres at once (33.5 MB per layer at the paper's SA1) made the layers
  // memory-bound. Training keeps the one-shot path: autograd needs the
  // intermediates anyway.
  const bool chunked = !is_training() && !torch::GradMode::is_enabled();
  const int64_t B = xyz.size(0), M = level_.npoint;
  for (size_t k = 0; k < mlps_.size(); ++k) {
    torch::Tensor nbr;
    {
      torch::NoGradGuard no_grad;
      nbr = P.ball_query(out.xyz, xyz_c, level_.radius[k], level_.nsample[k]);  // [B, M, K]
    }
    auto& mlp = mlps_[k];
    const int64_t K = nbr.size(2);
    // What is grouped (gathered per neighbour slot), and how a chunk of
    // centres [m0, m0 + n) goes through the MLP from it.
    torch::Tensor grouped_source, centre_term;
    std::function<torch::Tensor(const torch::Tensor&, int64_t, int64_t)> run;
    const LinearMaps maps = mlp->linear_maps();  // once for all chunks
    if (projects_first(k)) {
      const auto& [W, b] = maps[0];                              // [C', 3 + C]
      grouped_source = conv1x1(shifted_source, W, b);            // [B, C', N]
      centre_term = conv1x1(shifted_centres, W.narrow(1, 0, 3), torch::Tensor())
                        .unsqueeze(-1);                           // [B, C', M, 1]
      run = [&](const torch::Tensor& idx, int64_t m0, int64_t n) {
        torch::Tensor pre = P.group_points(grouped_source, idx);  // [B, C', n, K]
        pre.sub_(centre_term.narrow(2, m0, n));
        return mlp->forward_after_first_linear(pre, maps);
      };
    } else {
      grouped_source = source;
      run = [&](const torch::Tensor& idx, int64_t m0, int64_t n) {
        torch::Tensor grouped = P.group_points(source, idx);  // [B, 3 + C, n, K]
        grouped.narrow(1, 0, 3).sub_(centre.narrow(2, m0, n));
        return mlp->forward(grouped, maps);
      };
    }
    const int64_t len = cache_chunk_length(
        4 * K * widest_of(grouped_source.size(1), level_.mlps[k]) * B, 8, M);
    if (!chunked || len >= M) {
      pooled.push_back(std::get<0>(run(nbr, 0, M).max(-1)));  // [B, C', M]
      continue;
    }
    torch::Tensor result = torch::empty({B, mlp->out_channels(), M}, xyz_t.options());
    for_each_chunk(M, len, [&](int64_t m0, int64_t n) {
      // values only: no indices to track
      result.narrow(2, m0, n).copy_(run(nbr.narrow(1, m0, n).contiguous(), m0, n).amax(-1));
    });
    pooled.push_back(result);
  }
  out.features = pooled.size() == 1 ? pooled[0] : torch::cat(pooled, 1);
  return out;
}

// ---------------------------------------------------------------------------
FeaturePropagationImpl::FeaturePropagationImpl(int64_t in_channels,
                                               const std::vector<int64_t>& widths,
                                               double bn_momentum, double bn_eps) {
  SharedMLPOptions o;
  o.in_channels = in_channels;
  o.widths = widths;
  o.bn_momentum = bn_momentum;
  o.bn_eps = bn_eps;
  mlp_ = register_module("mlp", SharedMLP(o));
}

bool FeaturePropagationImpl::projects_first(int64_t known_channels) const {
  return first_layer_before_gather(order_, known_channels, mlp_->widths());
}

torch::Tensor FeaturePropagationImpl::forward(const torch::Tensor& unknown,
                                              const torch::Tensor& known,
                                              const torch::Tensor& unknown_features,
                                              const torch::Tensor& known_features) {
  PPRNET_CHECK(known.size(1) >= 3, "FeaturePropagation: needs at least 3 known points, got {}",
               known.size(1));
  const PointOps& P = point_ops(backend_);
  torch::Tensor idx, weight;
  {
    torch::NoGradGuard no_grad;
    auto [dist2, nn_idx] = P.three_nn(unknown.contiguous(), known.contiguous());
    weight = 1.0 / (torch::sqrt(dist2) + 1e-8);
    weight = weight / weight.sum(2, /*keepdim=*/true);
    idx = nn_idx;
  }
  const int64_t c2 = known_features.size(1);
  if (projects_first(c2)) {
    const LinearMaps maps = mlp_->linear_maps();
    const auto& [W, b] = maps[0];  // [C', C2 + C1]: interpolated channels first
    const torch::Tensor projected = conv1x1(known_features, W.narrow(1, 0, c2), torch::Tensor());
    torch::Tensor pre = P.three_interpolate(projected, idx, weight);  // [B, C', n]
    if (unknown_features.defined()) {
      pre.add_(conv1x1(unknown_features, W.narrow(1, c2, W.size(1) - c2), b));
    } else if (b.defined()) {
      pre.add_(b.view({1, -1, 1}));
    }
    return mlp_->forward_after_first_linear(pre, maps);
  }
  torch::Tensor h = P.three_interpolate(known_features.contiguous(), idx, weight);  // [B, C2, n]
  if (unknown_features.defined()) h = torch::cat({h, unknown_features}, 1);
  return mlp_->forward(h);
}

}  // namespace pprnet::model
