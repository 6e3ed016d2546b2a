// pprnet/cluster/instances.h — from per-point network predictions to object
// instances (PPR-Net inference, SPEC §2.6), torch-free.
//
// Usage (inside the inference pipeline, tensors already on the CPU):
//   pprnet::cluster::PointPredictions pred;
//   pred.num_points = n;
//   pred.points     = points.data_ptr<float>();       // [N, 3] observed points
//   pred.centres    = centres.data_ptr<float>();      // [N, 3] point + predicted offset
//   pred.rotations  = rot.data_ptr<float>();          // [N, 3, 3] row-major per point
//   pred.visibility = vis.data_ptr<float>();          // [N]
//   pred.classes    = cls.data_ptr<int64_t>();        // [N] argmax, or nullptr (one class)
//   std::vector<pprnet::cluster::ClassSymmetry> sym(num_classes);  // symmetry (+Λ) per class
//   auto inst = pprnet::cluster::cluster_instances(pred, {}, sym);
//
// Steps (find_modes → average_modes): per class, keep the points whose
// predicted visibility is >= visibility_threshold; mean shift on their
// predicted centres (mean_shift.h); every mode with at least min_members
// assigned points becomes an instance:
//   t     = mean of the members' predicted centres (metres, same frame as the input),
//   R     = symmetry-aware average of the members' rotations (rotation_average.h),
//           or the reference's quaternion average when symmetry_aware = false,
//   score = mean predicted visibility of the members (the reference's score).
// All positions in one frame (the camera or world frame the points are in);
// poses map object to that frame.
#pragma once

#include "pprnet/cluster/mean_shift.h"
#include "pprnet/cluster/rotation_average.h"
#include "pprnet/geometry/symmetry.h"
#include "pprnet/geometry/types.h"

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace pprnet::cluster {

/// A non-owning view of the network's per-point outputs (float32, C order).
/// The arrays must stay alive during the call. Rotations should be proper
/// rotations (the network's Euler output is); they are not re-projected.
struct PointPredictions {
  int64_t num_points = 0;             ///< N
  const PointSet* points = nullptr;   ///< the N observed points (may be null; unused here)
  const float* centres = nullptr;     ///< [N, 3] predicted object centres, metres
  const float* rotations = nullptr;   ///< [N, 3, 3]: R(r, c) = rotations[9 i + 3 r + c]
  const float* visibility = nullptr;  ///< [N] predicted visibility in [0, 1]
  const int64_t* classes = nullptr;   ///< [N] class index, or null = every point class 0
  /// [N] the confidence head's probability that the point's vote is good
  /// (PPR-Net++), or null (no confidence head): ClusterOptions::
  /// confidence_fraction uses it.
  const float* confidence = nullptr;
};

/// What clustering needs to know about one class (object type).
struct ClassSymmetry {
  Symmetry symmetry;               ///< default: none (G = {I})
  Mat3 Lambda = Mat3::Identity();  ///< Λ (SPEC §3), weights the finite-group average
  /// Mean-shift bandwidth for this class, metres; 0 = ClusterOptions's.
  /// See bandwidth_for_diameter() for the rule the reference's 40 mm follows.
  double bandwidth = 0;
  /// The part's diameter, metres: the length scale of the agreement score
  /// (InstanceScore::Agreement); 0 = the bandwidth used / kBandwidthPerDiameter
  /// (the diameter the default bandwidth rule implies).
  double diameter = 0;
};

/// The agreement score's scales (InstanceScore::Agreement): centre spread
/// per diameter (the protocol's threshold, 0.1 d) and rotation spread.
inline constexpr double kAgreementCentreScale = 0.1;
inline constexpr double kAgreementRotationScale = 0.2;

/// How an instance is scored (the order detections are ranked in, which
/// the AP measures).
enum class InstanceScore {
  /// The reference's: mean predicted visibility of the members.
  Visibility,
  /// pprnet's default: visibility × how many points voted × how well their
  /// votes agree (the PPR-Net++ idea of trusting compact votes, as a score):
  ///   score = v̄ · sqrt(n / N) · exp(−σ_t / (0.1 d) − σ_R / 0.2)
  /// with v̄ the mean member visibility, n the members of N network points,
  /// σ_t the members' RMS centre distance from t (metres), d the class
  /// diameter, σ_R the median rotation distance of their votes from R
  /// (Instance::rotation_spread, about radians). In [0, 1]. On validation
  /// heaps (docs/inference.md, "Scoring"): T-pipe AP 0.710 → 0.741, mixed
  /// bin mean per class 0.347 → 0.391; the constants sit on a plateau
  /// (±0.003 AP for each halved or doubled).
  Agreement,
  /// The agreement score × the members' mean confidence (PPR-Net++'s
  /// confidence head: how many of the instance's votes the network itself
  /// trusts). Without confidences it is the agreement score.
  Confidence,
};
/// "visibility" | "agreement" | "confidence"; parse throws pprnet::Error
/// naming the choices.
const char* to_string(InstanceScore s);
InstanceScore parse_instance_score(const std::string& name);
/// The score of that name, or none (for callers that name the source in
/// their own error).
std::optional<InstanceScore> find_instance_score(const std::string& name);
/// Every score's name, the default (Agreement) first: the one list that the
/// CLI's choices, inference.json's check and fit's tuning grid use.
std::vector<std::string> instance_score_names();

/// The instance stage's settings. The defaults are pprnet's, chosen on the
/// shipped models' validation heaps (fast preset, 4096 points); the
/// reference's values are given beside each. infer::PredictOptions takes its
/// defaults from here (one set of defaults for every caller).
struct ClusterOptions {
  /// Points with predicted visibility below this are dropped first. The
  /// reference uses 0.45; 0.2 scored higher on the validation sets (AP 0.42
  /// vs 0.34 for l_bracket, equal for washer: at 4096 points a half-occluded
  /// part's points often predict < 0.45).
  float visibility_threshold = 0.2f;
  /// Mean shift settings (reference: bandwidth 40 mm, min_bin_freq 40,
  /// cluster_all false). min_bin_freq 20 for 4096 points (AP +0.005
  /// l_bracket, +0.015 washer); the bandwidth per class comes from
  /// ClassSymmetry::bandwidth when set.
  MeanShiftOptions mean_shift = [] {
    MeanShiftOptions m;
    m.min_bin_freq = 20;
    return m;
  }();
  /// Modes with fewer assigned points are not reported (>= 1; reference: 1).
  int64_t min_members = 20;
  /// The instances' score (reference: Visibility).
  InstanceScore score = InstanceScore::Agreement;
  /// false: the reference's symmetry-ignoring quaternion average.
  bool symmetry_aware = true;
  /// Weight member rotations by their predicted visibility, clamped to
  /// [1e-3, 1] (false = uniform, as the reference; +0.004 AP alone, −0.001
  /// with trimming on the validation sets).
  bool weight_by_visibility = false;
  /// Rotation average; trim_fraction 0.5 keeps the closest half of the
  /// members' votes for the final average (reference: no trimming; l_bracket
  /// validation AP 0.796 → 0.814, washer unchanged).
  RotationAverageOptions rotation = [] {
    RotationAverageOptions r;
    r.trim_fraction = 0.5;
    return r;
  }();
  /// PPR-Net++'s per-point pose selection: with confidences (a network with
  /// a confidence head), an instance's pose — the centre mean and the
  /// rotation average — uses only its most confident members, this fraction
  /// of them (at least one); 1 = every member (the PPR-Net way). Membership,
  /// the visibility and the vote spreads of the score still count every
  /// member. Without confidences it has no effect.
  double confidence_fraction = 1.0;
  /// With confidences: points below this confidence are dropped before the
  /// mean shift, like the visibility filter (0 = keep all).
  float min_confidence = 0.0f;

  /// Throws pprnet::Error naming the first invalid field.
  void validate() const;
};

struct Instance {
  int class_id = 0;
  std::vector<int64_t> members;  ///< indices into the predictions (ascending)
  Pose pose;                     ///< object -> input frame: t = mean member centre, R = average
  Vec3 mode = Vec3::Zero();      ///< the mean-shift mode, metres
  double score = 0;              ///< ClusterOptions::score (later stages may re-score)
  double mean_visibility = 0;    ///< mean predicted visibility of the members
  /// Mean confidence of the members (PointPredictions::confidence); 0 without.
  double mean_confidence = 0;
  int64_t num_members = 0;       ///< members.size()
  int64_t support = 0;           ///< the mode's mean-shift support (ties in the order)
  /// Agreement of the votes: RMS distance of the member centres from t
  /// (metres), and the median symmetry-aware distance of the member
  /// rotations from R (symmetric_rotation_distance; finite groups divided
  /// by ‖Λ‖_F, so both kinds are about radians for small errors).
  double centre_spread = 0;
  double rotation_spread = 0;
};

/// A mean-shift mode of one class and the points assigned to it.
struct Mode {
  int class_id = 0;
  std::vector<int64_t> members;  ///< indices into the predictions (ascending)
  Vec3 centre = Vec3::Zero();    ///< the mode, metres
  int64_t support = 0;
};

// The instance stage is three steps, each a function (cluster_instances runs
// them in order; infer::detect_instances times each):

/// 1. Modes: per class, the points with visibility ≥ visibility_threshold
///    (and confidence ≥ min_confidence when there are confidences),
///    mean shift on their predicted centres, modes with ≥ min_members
///    members. Throws pprnet::Error for a point's class outside
///    [0, classes.size()), null arrays, non-finite visibilities or empty
///    `classes`.
std::vector<Mode> find_modes(const PointPredictions& predictions, const ClusterOptions& options,
                             const std::vector<ClassSymmetry>& classes);

/// 2. One mode's instance: t = mean member centre, R = (symmetry-aware)
///    average of the member rotations (both over the most confident
///    members with confidence_fraction < 1), score = mean member
///    visibility.
Instance average_mode(const PointPredictions& predictions, const Mode& mode,
                      const ClassSymmetry& cls, const ClusterOptions& options);

/// 2 for every mode (in parallel), then 3. the order: decreasing score,
/// ties by class, then by mode support.
std::vector<Instance> average_modes(const PointPredictions& predictions,
                                    const std::vector<Mode>& modes,
                                    const std::vector<ClassSymmetry>& classes,
                                    const ClusterOptions& options);

/// find_modes then average_modes: instances of every class, ordered by
/// decreasing score.
std::vector<Instance> cluster_instances(const PointPredictions& predictions,
                                        const ClusterOptions& options,
                                        const std::vector<ClassSymmetry>& classes);

}  // namespace pprnet::cluster
