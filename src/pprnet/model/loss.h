// pprnet/model/loss.h — the PPR-Net training loss (SPEC §2.5).
//
//   L = L_trans + L_rot + α·L_vis + β·L_sem
//   L_trans = w_t · Σ v_i |c_i − ĉ_i|₁ / Σ v_i        (metres; c = predicted centre)
//   L_rot   = w_r · Σ v_i d(R_i, R̂_i; class_i) / Σ v_i
//   L_vis   = w_v · mean_i |v_i − v̂_i|                (all points, background too)
//   L_sem   = w_s · Σ u_i CE(logits_i, k_i) / Σ u_i    (u_i = v_i, or 1 when not weighted)
//   L_conf  = w_c · mean_{i: v̂_i > 0} BCE(conf_i, y_i)  (only with a confidence head)
// where y_i = 1 when the point's own vote is good (PPR-Net++, Zeng et al.
// 2021, as its public code does it): its centre error e_t (the L1 distance
// above) is below max(τ_t, ē_t / 2) and its rotation distance e_R below
// max(τ_R, ē_R / 2), ē the means over the sample's visible points; τ_t =
// 5 mm, τ_R = 0.005 (the reference's). A relative threshold: about the
// better half of the votes on each count, whatever the training stage.
// with v̂ the ground-truth visibility (the pose weights) and d the
// symmetry-aware rotation distance of the point's class:
//   Finite G:   min_{g∈G} ‖R·Λ − R̂·g·Λ‖
//   Revolution: λ·‖R·e_z − R̂·e_z‖, and min with λ·‖R·e_z + R̂·e_z‖ when flip
// where ‖·‖ is the entry-wise L1 norm (the reference: sum of absolute
// differences) or, as an option, the Frobenius/Euclidean norm.
// Reference weights (reference code, mm converted to m): w_t = 200, w_r = 200,
// w_v = 50. The semantic weight is not published: default w_s = 1, the
// cross-entropy weighted by visibility like the reference's classification
// loss.
#pragma once

#include "pprnet/model/class_symmetry.h"
#include "pprnet/model/pprnet_net.h"

#include <torch/torch.h>

#include <vector>

namespace pprnet::model {

enum class RotationNorm {
  L1,        ///< Σ |entries| (reference)
  Frobenius  ///< sqrt(Σ entries² + eps)
};

/// LossOptions::visibility_power < 0: labels below this are raised to it
/// first (a point's weight is at most this^γ; 20 at γ = −1).
inline constexpr double kNegativePowerFloor = 0.05;

struct LossOptions {
  double translation_weight = 200.0;  ///< on metres (reference: 200/1000 on mm)
  double rotation_weight = 200.0;
  double visibility_weight = 50.0;
  double semantic_weight = 1.0;              ///< β; not published, our choice
  bool semantic_visibility_weighted = true;  ///< CE weighted by v̂ (reference); else uniform
  /// Class balance α ∈ [0, 1] (our addition; 0 = the paper): each point's
  /// weight in every term is multiplied by (n̄ / n_k)^α, where n_k is the
  /// number of valid points of its class in the batch and n̄ their mean over
  /// the classes present, then renormalised so that the valid points' mean
  /// multiplier is 1 (the terms keep their scale). In a mixed bin the parts'
  /// share of the points follows their visible area, not their count: in the
  /// three-part bin (hex nut, brick, washer) a nut is 2 % of the points, a
  /// brick 86 %, so with α = 0 the nut barely enters the loss. α = 1 weighs
  /// every class present equally; α = 0.5 halves the imbalance in log terms.
  /// Without effect for one class. Measured on that bin, equal time from
  /// the same start: no gain (validation AP 0.337 at α = 0, 0.328 at α = 1;
  /// docs/training.md), hence the default 0.
  double class_balance = 0.0;
  /// Size normalisation β ∈ [0, 1] (our addition; 0 = the paper): each
  /// point's weight in the pose terms (translation, rotation) is multiplied
  /// by (s̄ / s_k)^β, s_k its class's size (`class_sizes`: the protocol's pass
  /// threshold, 0.1 × diameter) and s̄ the geometric mean of the sizes,
  /// scaled so that the pose weights keep their sum (the terms keep their
  /// scale; the semantic and confidence terms are unchanged). Both
  /// pose terms are metres (the rotation term through Λ), while the
  /// protocol's threshold is relative to each class's diameter: in the
  /// three-part bin a 3 mm centre error passes for the brick (9.9 mm) and
  /// fails for the hex nut (2.4 mm). β = 1 weighs each class's errors in
  /// units of its own threshold. Without effect for one class.
  double size_norm = 0.0;
  /// Visibility power γ ∈ [−1, 2] (our addition; 1 = the paper): the pose
  /// and semantic terms weigh a point by v̂^γ instead of v̂. With γ = 1 an
  /// instance enters the pose terms as n_i·v̂_i ∝ n_i² (v̂ = n_i / n_max): a
  /// part half hidden counts a quarter of a whole one. γ = 0 weighs every
  /// part point alike (an instance ∝ n_i); γ < 0 weighs a hidden part's
  /// points above a whole one's, by max(v̂, kNegativePowerFloor)^γ.
  /// Session 19 measured, on the L-bracket, that the parts the model misses
  /// are the partly hidden ones (docs/evaluation.md): this knob trains on
  /// them harder.
  double visibility_power = 1.0;
  /// Per class, metres (> 0); needed when size_norm > 0 and there are
  /// several classes.
  std::vector<double> class_sizes;
  RotationNorm rotation_norm = RotationNorm::L1;
  /// The confidence term (used only when the network has a confidence head):
  /// its weight and the floors τ_t (metres) and τ_R of its labels. The
  /// reference's weight is not published; 1 (a cross-entropy, ≈ 0.69 at
  /// chance, beside pose terms of ≈ 10) lets it shape the shared features
  /// little.
  double confidence_weight = 1.0;
  double confidence_min_translation = 0.005;
  double confidence_min_rotation = 0.005;
  double frobenius_eps = 1e-12;  ///< inside the sqrt (finite gradient at 0)
};

/// Ground truth per point. Shapes as NetOutput: B clouds of N points.
struct LossTargets {
  torch::Tensor centres;    ///< [B, N, 3] metres: centre of the point's instance
  torch::Tensor rotations;  ///< [B, N, 3, 3] rotation of the point's instance (object→input frame)
  torch::Tensor visibility;  ///< [B, N] visibility of the point's instance, 0 for background
  /// [B, N] int64 class in [0, Nc), or −1 for background/ignored points
  /// (excluded from the pose and semantic terms). May be undefined when
  /// there is one class (every point class 0).
  torch::Tensor class_ids;
  /// Optional [B, N] per-point weight of the visibility term (its mean is
  /// then Σ weight·|Δ| / Σ weight); 0 marks an input-only point, which must
  /// also have class −1 (no pose, semantic or confidence term). Undefined:
  /// every point weighs 1.
  torch::Tensor point_weights;
};

/// Weighted terms (each already multiplied by its weight); total = their sum.
struct LossTerms {
  torch::Tensor total, translation, rotation, visibility;
  torch::Tensor semantic;  ///< undefined when the network has one class
  torch::Tensor confidence;  ///< undefined without a confidence head
};

/// The confidence labels (float 0/1, [M]) from per-point centre errors and
/// rotation distances [M] over the points where `foreground` [M] is true
/// (others get 0): see L_conf above. Detached.
torch::Tensor confidence_targets(const torch::Tensor& centre_error,
                                 const torch::Tensor& rotation_error,
                                 const torch::Tensor& foreground, const LossOptions& opts = {});

/// `classes[k]` describes class k; its size must be the network's Nc (1 when
/// there are no logits). Throws pprnet::Error on shape/class-id mismatch.
LossTerms compute_loss(const NetOutput& pred, const LossTargets& target,
                       const std::vector<ClassSymmetry>& classes, const LossOptions& opts = {});

/// Per-point symmetry-aware rotation distance: pred, gt [M, 3, 3] → [M]
/// (metres: entries scale with Λ/λ).
torch::Tensor rotation_distance(const torch::Tensor& pred, const torch::Tensor& gt,
                                const ClassSymmetry& sym, RotationNorm norm = RotationNorm::L1,
                                double frobenius_eps = 1e-12);

}  // namespace pprnet::model
