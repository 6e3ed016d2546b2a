// pprnet/eval/evaluation.h — the Siléane / Brégier evaluation protocol
// (SPEC §4), reproducing the official tool rbregier/pose_recovery_evaluation
// (evaluation_tools.py) exactly, including its edge cases.
//
// Usage:
//   auto scenes = pprnet::eval::load_scenes("dataset/gt", "run/results");
//   auto pu = pprnet::io::read_poseutils("dataset/poseutils.json");
//   pprnet::eval::EvalResult r = pprnet::eval::evaluate(scenes, pu, {});
//   // r.ap, r.map, r.f1, r.r99, r.r50, r.mean_curve, r.scenes[...]
//
// The protocol, per scene (see docs/evaluation.md for the derivation):
// - Each result's nearest truth: the truth with a representative nearest to
//   the result's first representative (RepresentativeIndex), and its
//   distance d (metres).
// - Truths to be found: min_occlusion ≤ occlusion_rate ≤ max_occlusion.
// - At a score threshold s the positives are the results with score ≥ s; with
//   a result limit N ≥ 0 only the N best-scored of them (ties: file order).
// - Each truth's nearest positive: the positive with a representative nearest
//   to the truth's first representative (ties: lowest result index).
// - A positive p with nearest truth t is: FP when d > distance_threshold;
//   otherwise FP when it is not t's nearest positive (a duplicate — also when t
//   is not to be found); otherwise TP when t is to be found, else ignored
//   (neither TP nor FP). A truth to be found is FN unless it is TP.
// - No positives: every truth to be found is FN. No truth: every positive FP.
// - precision = TP/(TP+FP), 1 when there is no TP nor FP; recall =
//   TP/(TP+FN), 1 when nothing is to be found; with a limit N > 0, recall =
//   TP / min(N, TP+FN) (official "limited number of retrieval").
// - A scene's own PR curve: thresholds +inf (no positives) then its own
//   distinct scores, decreasing; its AP = Σ p_k (r_k − r_{k−1}), r_{−1} = 0.
// Dataset:
// - Thresholds: +inf then every distinct score of the dataset, decreasing.
//   At each, every scene's precision and recall (its value at the smallest of
//   its own thresholds ≥ s), averaged over scenes (macro): the mean curve.
// - AP: Σ p_k (r_k − r_{k−1}) on the mean curve, no interpolation.
//   MAP: mean over scenes of their own APs. F1: best 2pr/(p+r) on the mean
//   curve (points with p + r = 0 skipped). R99 / R50: recall at precision
//   0.99 / 0.5 on the mean curve, official definition: the largest recall of
//   a point followed by a point whose precision falls below the level (step
//   curve, no interpolation); when it never falls below, the last recall.
//
// Poses are object-to-world, metres; scores are any finite numbers (higher =
// more confident).
#pragma once

#include "pprnet/eval/pose_distance.h"
#include "pprnet/geometry/pose_utils.h"
#include "pprnet/io/scene_io.h"

#include <limits>
#include <map>
#include <string>
#include <vector>

namespace pprnet::eval {

struct EvalOptions {
  /// Instances with min_occlusion ≤ occlusion_rate ≤ max_occlusion are to be
  /// found; the others are ignored (matching them is neither TP nor FP).
  double max_occlusion = 0.5;
  /// The official default (-0.1): no lower bound in practice.
  double min_occlusion = -0.1;
  /// Keep only the N best-scored results per scene (official max_nb_results);
  /// < 0: no limit.
  int max_results = -1;
  /// Metres; ≤ 0: the poseutils' distance_threshold.
  double distance_threshold = -1;
  /// Threads over scenes (OpenMP); ≤ 0: OpenMP's default.
  int num_threads = 0;
};

/// One scene: its ground truth and results (class fields are ignored by
/// evaluate(); evaluate_multiclass() uses them).
struct SceneInput {
  std::string name;
  std::vector<GtInstance> gt;
  std::vector<ScoredPose> results;
};

/// Classification counts at one threshold.
struct Counts {
  int tp = 0;
  int fp = 0;
  int fn = 0;
  int ignored = 0;  ///< positives matched to a truth not to be found
};

/// A precision-recall curve indexed by decreasing score threshold; point 0 is
/// the threshold +inf (no positives).
struct PrCurve {
  std::vector<double> score;
  std::vector<double> precision;
  std::vector<double> recall;
  size_t size() const { return score.size(); }
};

struct SceneEval {
  std::string name;
  int num_gt = 0;
  int num_to_find = 0;
  int num_results = 0;
  double ap = 0;               ///< AP of its own curve
  double best_f1 = 0;          ///< best F1 on its own curve
  PrCurve curve;               ///< its own curve (thresholds: +inf, then its own scores)
  std::vector<Counts> counts;  ///< per point of `curve`
  Counts at_best_f1;  ///< at the dataset's best-F1 threshold (EvalResult::f1_score_threshold)
};

struct EvalResult {
  double ap = 0;                           ///< AP of the mean PR curve
  double map = 0;                          ///< mean of the scenes' APs
  double f1 = 0;                           ///< best F1 on the mean curve
  double r99 = 0;                          ///< recall at precision 0.99 on the mean curve
  double r50 = 0;                          ///< recall at precision 0.5 on the mean curve
  double f1_precision = 0, f1_recall = 0;  ///< the mean-curve point of the best F1
  /// Score threshold of the best F1 (+inf: no positives).
  double f1_score_threshold = std::numeric_limits<double>::infinity();
  PrCurve mean_curve;
  std::vector<SceneEval> scenes;
  Counts total_at_best_f1;  ///< summed over scenes
  int num_gt = 0, num_to_find = 0, num_results = 0;
  double distance_threshold = 0;  ///< metres, as used
  EvalOptions options;
};

/// Evaluates `scenes` (at least one) for one object. Throws pprnet::Error on
/// an invalid poseutils or empty scene list.
EvalResult evaluate(const std::vector<SceneInput>& scenes, const PoseUtils& pu,
                    const EvalOptions& options = {});

/// Per-class evaluation: each class id present in `poseutils` is evaluated
/// with its own PoseUtils on the scenes where that class appears (in the
/// ground truth or in the results); the means over classes are reported.
/// Every instance and result must carry a class id present in `poseutils`
/// (an error names the scene, the entry and the class otherwise).
struct MultiClassEvalResult {
  std::map<int, EvalResult> per_class;
  double ap = 0, map = 0, f1 = 0, r99 = 0, r50 = 0;  ///< means over classes
};
/// The scenes holding an instance or a result of `class_id`, with only
/// those (what evaluate_multiclass evaluates for that class).
std::vector<SceneInput> scenes_of_class(const std::vector<SceneInput>& scenes, int class_id);
MultiClassEvalResult evaluate_multiclass(const std::vector<SceneInput>& scenes,
                                         const std::map<int, PoseUtils>& poseutils,
                                         const EvalOptions& options = {});

// Metrics of a PR curve (indexed by decreasing score), as the official tool.
/// Σ p_k (r_k − r_{k−1}), r_{−1} = 0; no interpolation.
double average_precision(const std::vector<double>& precision, const std::vector<double>& recall);
/// Best 2pr/(p+r) (points with p + r = 0 skipped); `index` gets its point
/// (−1 when none). Returns −1 when no point qualifies.
double best_f1(const std::vector<double>& precision, const std::vector<double>& recall,
               int* index = nullptr);
/// Recall at precision `level` (official get_recall_at_precision, no
/// interpolation).
double recall_at_precision(const std::vector<double>& precision, const std::vector<double>& recall,
                           double level);

/// What load_scenes does with a ground-truth file that has no results file.
enum class MissingResults {
  EmptyScene,  ///< a scene with no results (default: a missing file costs recall)
  Skip,        ///< leave the scene out — what the official tool does (it lists results/)
  Error,
};

/// Pairs gt_dir/*.json with results_dir/*.json by file name, sorted by name.
/// Throws pprnet::Error when a results file has no ground-truth file (naming
/// it), when a folder is missing, or when there is no scene at all.
std::vector<SceneInput> load_scenes(const std::string& gt_dir, const std::string& results_dir,
                                    MissingResults missing = MissingResults::EmptyScene);

}  // namespace pprnet::eval
