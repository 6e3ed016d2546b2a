// pprnet/eval/breakdown.h — where the AP is lost: every false positive and
// every missed part of an evaluation, sorted by cause (`pprnet eval
// --breakdown`). A diagnostic beside the protocol (evaluation.h), not part
// of it: the AP stays evaluate()'s.
//
// Usage:
//   auto r = pprnet::eval::evaluate(scenes, pu);
//   auto b = pprnet::eval::error_breakdown(scenes, pu, {}, r.f1_score_threshold);
//   // b.fp_orientation, b.fn_missed, b.tp_angle_deg_median, ...
//
// At one score threshold s the positives are the results with score ≥ s
// (s = −inf: every result). Each positive is TP / FP / ignored exactly as
// the protocol classifies it (evaluation.h: nearest truth by pose distance,
// duplicates are FP). Then, with thr the distance threshold, "centre" the
// object frame's origin (the translation part of the pose distance is the
// distance of the origins) and "near" = within 5·thr (half a diameter with
// the protocol's threshold of 0.1 × diameter):
//   false positives
//     duplicate    within thr of its nearest truth, but another positive
//                  is that truth's nearest (the protocol's duplicate);
//     orientation  a truth's centre within thr: the part is there, its
//                  orientation is off (hidden: that truth is not to be
//                  found, occlusion > max — counted apart);
//     position     no truth centre within thr, one within 5·thr;
//     background   no truth centre within 5·thr (bin, floor, or a centre
//                  between parts);
//   missed truths (to be found, not TP)
//     orientation  a positive's centre within thr (found, pose off);
//     position     none within thr, one of its own within 5·thr (a
//                  positive is a truth's own when that truth's centre is
//                  the nearest to it): its detection, the centre off;
//     only neighbours  positives within 5·thr, none of them its own: they
//                  are other parts' (in a heap every part has neighbours
//                  that near) — the part has no detection of its own;
//     missed       no positive's centre within 5·thr: no instance at all;
//                  split by occlusion (≤ 0.25 and above).
// Confusions: the poses a model mistakes a part for. For every false
// positive with a truth's centre within 5·thr (orientation and position
// FPs, hidden truths included), the truth's pose in the positive's object
// frame, the offset X = (R_dᵀ·R_t·g, R_dᵀ·(t_t − t_d)) (g ∈ G, and the
// positive's own representative R_d·g', chosen so that X turns least);
// offsets within 20° and thr of each other are grouped, largest group
// first (greedy), each reported by its mean. A model that mistakes a part
// seen by one face for the same part turned the wrong way round shows one
// large group. Finite G only (a revolution's offset is not unique).
// Angles: the symmetry-aware rotation error, degrees: finite G, the
// smallest geodesic angle between R_a and R_b·g over g ∈ G (in the inertial
// frame, as the distance); revolution, the angle between the axes (with the
// flip, the smaller of it and 180° minus it).
#pragma once

#include "pprnet/eval/evaluation.h"

#include <nlohmann/json.hpp>

#include <array>
#include <limits>
#include <string>
#include <vector>

namespace pprnet::eval {

/// Symmetry-aware rotation error of two poses (object to world), degrees,
/// in [0, 180]: see the header comment. Invariant under R_b → R_b·g.
double symmetric_angle_deg(const PoseUtils& pu, const Mat3& R_a, const Mat3& R_b);

/// One group of ErrorBreakdown::confusions.
struct Confusion {
  int count = 0;  ///< false positives in the group
  Pose offset;    ///< mean offset, positive's object frame (truth = positive ∘ offset)
  /// Rotation angle of offset.R, degrees.
  double angle_deg() const;
  /// Its axis (unit; z for no rotation).
  Vec3 axis() const;
};

struct ErrorBreakdown {
  double score_threshold = -std::numeric_limits<double>::infinity();
  double distance_threshold = 0;  ///< metres, as used
  int num_scenes = 0, num_to_find = 0, num_positives = 0;
  int tp = 0, fp = 0, fn = 0, ignored = 0;  ///< the protocol's counts at score_threshold
  // False positives by cause (they sum to fp).
  int fp_duplicate = 0, fp_orientation = 0, fp_orientation_hidden = 0, fp_position = 0,
      fp_background = 0;
  // Missed truths by cause (they sum to fn).
  int fn_orientation = 0, fn_position = 0, fn_neighbour = 0, fn_missed_visible = 0,
      fn_missed_occluded = 0;
  /// Orientation false positives (hidden ones included) by angle error:
  /// [0,10), [10,20), [20,45), [45,90), [90,135), [135,180] degrees.
  std::array<int, 6> fp_orientation_angles{};
  static constexpr std::array<double, 7> kAngleEdges{0, 10, 20, 45, 90, 135, 180.0001};
  /// Recall by occlusion: the truths to be found and those found (TP) per
  /// occlusion bin of width kOcclusionBin — bin k holds occlusion rates in
  /// (0.1 k, 0.1 (k + 1)], bin 0 also 0 (and below). Where a model loses
  /// its parts: on the L-bracket, the partly hidden ones.
  static constexpr int kOcclusionBins = 10;
  static constexpr double kOcclusionBin = 0.1;
  std::array<int, kOcclusionBins> to_find_by_occlusion{}, found_by_occlusion{};
  /// The bin of an occlusion rate (clamped into [0, kOcclusionBins)).
  static int occlusion_bin(double occlusion_rate);
  /// Medians over the true positives (NaN when there is none): the centre
  /// error, as a fraction of the distance threshold, and the angle error.
  double tp_centre_error_median = std::numeric_limits<double>::quiet_NaN();
  double tp_angle_deg_median = std::numeric_limits<double>::quiet_NaN();
  /// The largest groups of near false positives' offsets (header comment),
  /// at most kMaxConfusions, groups of one left out; `confusion_pool` is how
  /// many offsets were grouped (0 for a revolution's symmetry).
  std::vector<Confusion> confusions;
  int confusion_pool = 0;
  static constexpr int kMaxConfusions = 5;
  static constexpr double kConfusionAngleDeg = 20;
};

/// The breakdown at `score_threshold` (−inf: every result; +inf: none).
/// Throws pprnet::Error on an invalid poseutils or an empty scene list.
ErrorBreakdown error_breakdown(const std::vector<SceneInput>& scenes, const PoseUtils& pu,
                               const EvalOptions& options = {},
                               double score_threshold = -std::numeric_limits<double>::infinity());

/// {"score_threshold" (null for ±inf), "tp", "fp", "fn", "ignored",
/// "false_positives": {"duplicate", "orientation", "orientation_hidden",
/// "position", "background"}, "missed": {"orientation", "position",
/// "only_neighbours", "no_instance_occlusion_le_0.25", "no_instance_occlusion_gt_0.25"},
/// "orientation_fp_angles_deg": {"0-10": n, ...}, "recall_by_occlusion":
/// [{"occlusion": [lo, hi], "to_find", "found", "recall"}] (bins with
/// truths to find only), "tp_centre_error_median"
/// (× threshold), "tp_angle_deg_median", "confusion_pool", "confusions":
/// [{"n", "angle_deg", "axis", "R", "t" (metres, object frame)}]}.
nlohmann::json to_json(const ErrorBreakdown& b);
/// A few lines for the terminal, `title` first.
std::string format_breakdown(const ErrorBreakdown& b, const std::string& title);

}  // namespace pprnet::eval
