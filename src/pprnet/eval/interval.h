// pprnet/eval/interval.h — how much an AP would move on other piles of the
// same kind: the AP of each pile (drop cycle) alone and a bootstrap interval
// over the piles.
//
// Why piles, not scenes: a generated data set's scenes are the states of a
// few drop cycles (docs/datasets.md: scene PREFIX_CCCC_KKK is state KKK of
// cycle CCCC, one pile filled one part at a time), so the 60 scenes of one
// cycle are 60 looks at one pile, not 60 independent draws. Resampling
// scenes would make a one-pile AP look precise; resampling cycles measures
// what a user's next bin would give. A scene whose name has no cycle part
// (Siléane's numbered scenes, a hand-made data set) is a unit of its own.
//
// The interval: B replicates, each drawing as many units as there are, with
// replacement; each replicate's AP is the official mean-curve AP (SPEC §4,
// evaluation.h) of the drawn scenes, a unit drawn twice counting twice; the
// interval is the replicates' (1 − level)/2 and (1 + level)/2 quantiles (the
// percentile bootstrap), the standard error their standard deviation. With
// one unit there is no interval (low = high = the AP, `units` says 1): one
// pile cannot tell how piles vary. For several classes the statistic is the
// mean over classes of the per-class AP, each class on the drawn scenes that
// hold it (a class the draw left without a scene is left out of that mean).
//
//   auto r = pprnet::eval::evaluate(scenes, pu);
//   auto iv = pprnet::eval::ap_interval(r);  // iv.low, iv.high, iv.unit_ap
#pragma once

#include "pprnet/eval/evaluation.h"

#include <cstdint>
#include <string>
#include <vector>

namespace pprnet::eval {

/// The unit a scene belongs to: "val_0002" for "val_0002_017" (the name
/// without its last "_" part, when that part and the one before it are
/// digits); otherwise the whole name.
std::string scene_unit(const std::string& scene_name);

struct IntervalOptions {
  int replicates = 2000;  ///< bootstrap draws (≥ 100)
  double level = 0.95;    ///< in (0, 1)
  uint64_t seed = 1;      ///< the draws are deterministic
};

struct ApInterval {
  double ap = 0;    ///< the statistic on every scene (= EvalResult::ap, or the class mean)
  double low = 0;   ///< interval bounds (= ap when units < 2)
  double high = 0;
  double std_error = 0;  ///< the replicates' standard deviation (0 when units < 2)
  double level = 0.95;
  int replicates = 0;  ///< 0 when units < 2
  int units = 0;
  std::vector<std::string> unit_names;  ///< sorted
  std::vector<double> unit_ap;          ///< the statistic on each unit's scenes alone
  std::vector<int> unit_scenes;         ///< scenes per unit
};

/// One class (evaluate()'s result; its scenes' names give the units).
ApInterval ap_interval(const EvalResult& r, const IntervalOptions& options = {});
/// Mean per-class AP (evaluate_multiclass()'s result).
ApInterval ap_interval(const MultiClassEvalResult& r, const IntervalOptions& options = {});

/// The AP of the scenes of one size: how the figure falls as the bin fills.
struct SizeBin {
  int lo = 0, hi = 0;  ///< instances in the scene (ground truth, every class), inclusive
  int scenes = 0;
  double ap = 0;  ///< the mean-curve AP of these scenes alone (the class mean for several)
};

/// The scenes grouped by their ground-truth instance count in bins of
/// `width` (1…width, width+1…2·width, …; a scene with none goes with the
/// first), each bin's AP on its scenes alone — the same statistic as
/// ap_interval's per-pile AP. Only bins that hold a scene, in order.
/// A generated cycle's states fill one pile a part at a time, so on a data
/// set of full cycles the last bin is the full bins a user picks from.
std::vector<SizeBin> ap_by_scene_size(const EvalResult& r, int width = 10);
std::vector<SizeBin> ap_by_scene_size(const MultiClassEvalResult& r, int width = 10);

/// Two sets of results on the same scenes (two models, two settings): how
/// much better A is than B on other piles of the same kind. The paired
/// bootstrap: each replicate draws the piles once and scores both on the
/// drawn scenes, so what the piles share (an easy pile is easy for both)
/// cancels in the difference — far tighter than comparing two intervals.
struct ApDifference {
  int lo = 0, hi = 0;    ///< the scenes' instance counts (inclusive; 0…max: all)
  int scenes = 0;        ///< scenes in that range
  double a = 0, b = 0;   ///< each one's statistic on those scenes
  double diff = 0;       ///< a − b
  double low = 0, high = 0;  ///< interval of a − b (= diff when units < 2)
  double std_error = 0;
  double share_a_better = 0;  ///< replicates with a − b > 0 (0 when units < 2)
  double level = 0.95;
  int replicates = 0;
  int units = 0;  ///< piles with a scene in the range
};

/// A − B on every scene (lo = 0, hi = the largest count) and on each size
/// bin of `width` (as ap_by_scene_size), each with its paired interval.
/// Both must be of the same scenes (names; the ground truth is the
/// caller's to share) — else pprnet::Error names a scene that differs.
std::vector<ApDifference> ap_difference(const EvalResult& a, const EvalResult& b,
                                        const IntervalOptions& options = {}, int width = 10);
std::vector<ApDifference> ap_difference(const MultiClassEvalResult& a,
                                        const MultiClassEvalResult& b,
                                        const IntervalOptions& options = {}, int width = 10);

/// The mean-curve AP of r's scenes weighted by `weights` (one per scene, ≥ 0;
/// a scene of weight 2 counts as two copies; all-ones gives r.ap). Returns
/// NaN when every weight is 0.
double weighted_ap(const EvalResult& r, const std::vector<double>& weights);

}  // namespace pprnet::eval
