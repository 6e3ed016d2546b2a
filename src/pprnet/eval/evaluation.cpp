#include "pprnet/eval/evaluation.h"
#include "pprnet/eval/mean_curve.h"

#include "pprnet/core/error.h"

#include <omp.h>

#include <algorithm>
#include <climits>
#include <cmath>
#include <exception>
#include <filesystem>
#include <functional>
#include <numeric>
#include <set>

namespace pprnet::eval {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

double precision_of(const Counts& c) {
  const int r = c.tp + c.fp;
  return r == 0 ? 1.0 : static_cast<double>(c.tp) / r;
}

double recall_of(const Counts& c, int max_results) {
  if (max_results <= 0) {
    const int t = c.tp + c.fn;
    return t == 0 ? 1.0 : static_cast<double>(c.tp) / t;
  }
  // Official compute_recall_with_a_limited_number_of_retrieval.
  const int t = std::min(max_results, c.tp + c.fn);
  return t == 0 ? 1.0 : static_cast<double>(c.tp) / t;
}

/// Squared distance from `q` to the nearest of the `reps` rows of `pts` (dim each).
double min_sq_distance(const double* q, const double* pts, int reps, int dim) {
  double best = kInf;
  for (int k = 0; k < reps; ++k) {
    double s = 0;
    for (int d = 0; d < dim; ++d) {
      const double e = q[d] - pts[k * dim + d];
      s += e * e;
    }
    best = std::min(best, s);
  }
  return best;
}

/// One scene, its own PR curve (see evaluation.h for the rules).
SceneEval evaluate_scene(const SceneInput& in, const PoseUtils& pu, double thr,
                         const EvalOptions& opt) {
  SceneEval out;
  out.name = in.name;
  const int m = static_cast<int>(in.gt.size());
  const int n = static_cast<int>(in.results.size());
  const int dim = representative_dim(pu), reps = representatives_per_pose(pu);
  out.num_gt = m;
  out.num_results = n;

  std::vector<char> to_find(m, 0);
  for (int t = 0; t < m; ++t) {
    const double o = in.gt[t].occlusion_rate;
    to_find[t] = opt.min_occlusion <= o && o <= opt.max_occlusion;
    out.num_to_find += to_find[t];
  }

  // Representatives of every result (row-major, reps rows of dim each per result).
  std::vector<Pose> res_poses(n);
  for (int j = 0; j < n; ++j) res_poses[j] = in.results[j].T_world_obj;
  std::vector<double> res_reps;
  res_reps.reserve(static_cast<size_t>(n) * reps * dim);
  for (const Pose& p : res_poses) append_representatives(pu, p, res_reps);

  // Nearest truth of each result, from its first representative.
  std::vector<int> near_truth(n, -1);
  std::vector<double> near_dist(n, kInf);
  std::vector<std::vector<double>> truth_q(m);  // first representative of each truth
  if (m > 0) {
    std::vector<Pose> gt_poses(m);
    for (int t = 0; t < m; ++t) gt_poses[t] = in.gt[t].T_world_obj;
    const RepresentativeIndex truths(pu, gt_poses);
    for (int j = 0; j < n; ++j) {
      const auto match = truths.nearest(&res_reps[static_cast<size_t>(j) * reps * dim]);
      near_truth[j] = static_cast<int>(match.index);
      near_dist[j] = match.distance;
    }
    std::vector<double> tmp;
    for (int t = 0; t < m; ++t) {
      tmp.clear();
      append_representatives(pu, gt_poses[t], tmp);
      truth_q[t].assign(tmp.begin(), tmp.begin() + dim);
    }
  }

  // Ranked order: score decreasing, ties in file order (the official stable sort).
  std::vector<int> order(n);
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(),
                   [&](int a, int b) { return in.results[a].score > in.results[b].score; });

  // Candidates: C_t = results whose nearest truth is t within the threshold.
  std::vector<std::vector<int>> cand(m);
  for (int j = 0; j < n; ++j)
    if (near_truth[j] >= 0 && near_dist[j] <= thr) cand[near_truth[j]].push_back(j);

  // For each truth with candidates, every result that can be its nearest
  // positive while a candidate is positive, sorted by (distance, index):
  // the results within the farthest candidate's distance.
  struct Member {
    int truth;
    int pos;
  };
  std::vector<std::vector<Member>> members(n);     // result -> (truth, position in L_t)
  std::vector<std::vector<char>> list_is_cand(m);  // per L_t position: is it in C_t
  bool any_cand = false;
  for (int t = 0; t < m; ++t) any_cand |= !cand[t].empty();
  if (any_cand) {
    const RepresentativeIndex results_index(pu, res_poses);
    std::vector<std::pair<double, int>> list;
    for (int t = 0; t < m; ++t) {
      if (cand[t].empty()) continue;
      const double* q = truth_q[t].data();
      auto dist_to = [&](int j) {
        return std::sqrt(
            min_sq_distance(q, &res_reps[static_cast<size_t>(j) * reps * dim], reps, dim));
      };
      double radius = 0;
      for (int j : cand[t]) radius = std::max(radius, dist_to(j));
      list.clear();
      std::vector<char> seen_cand(cand[t].size(), 0);
      for (const auto& hit : results_index.within(q, radius * (1 + 1e-9) + 1e-12))
        list.emplace_back(dist_to(static_cast<int>(hit.index)), static_cast<int>(hit.index));
      for (int j : cand[t]) list.emplace_back(dist_to(j), j);  // guard against rounding
      std::sort(list.begin(), list.end());
      list.erase(std::unique(list.begin(), list.end(),
                             [](const auto& a, const auto& b) { return a.second == b.second; }),
                 list.end());
      list_is_cand[t].resize(list.size());
      for (size_t pos = 0; pos < list.size(); ++pos) {
        const int j = list[pos].second;
        list_is_cand[t][pos] = near_truth[j] == t && near_dist[j] <= thr;
        members[j].push_back({t, static_cast<int>(pos)});
      }
    }
  }

  // Sweep the thresholds, adding positives in ranked order.
  std::vector<int> cur(m, INT_MAX);  // position in L_t of t's nearest positive
  std::vector<char> matched(m, 0);   // t's nearest positive is one of its candidates
  int m_find = 0, m_ign = 0;
  auto add_positive = [&](int j) {
    for (const Member& mb : members[j]) {
      if (mb.pos >= cur[mb.truth]) continue;
      cur[mb.truth] = mb.pos;
      const char now = list_is_cand[mb.truth][mb.pos];
      if (now == matched[mb.truth]) continue;
      const int delta = now ? 1 : -1;
      (to_find[mb.truth] ? m_find : m_ign) += delta;
      matched[mb.truth] = now;
    }
  };
  auto counts_at = [&](int k) {
    Counts c;
    c.tp = m_find;
    c.ignored = m_ign;
    c.fp = k - m_find - m_ign;
    c.fn = out.num_to_find - m_find;
    return c;
  };
  auto push_point = [&](double score, const Counts& c) {
    out.curve.score.push_back(score);
    out.curve.precision.push_back(precision_of(c));
    out.curve.recall.push_back(recall_of(c, opt.max_results));
    out.counts.push_back(c);
  };
  push_point(kInf, counts_at(0));
  int k = 0;
  for (int i = 0; i < n;) {
    const double s = in.results[order[i]].score;
    int K = i;  // number of results with score ≥ s
    while (K < n && in.results[order[K]].score == s) ++K;
    const int limit = opt.max_results >= 0 ? std::min(opt.max_results, K) : K;
    for (; k < limit; ++k) add_positive(order[k]);
    push_point(s, counts_at(k));
    i = K;
  }
  out.ap = average_precision(out.curve.precision, out.curve.recall);
  out.best_f1 = std::max(0.0, best_f1(out.curve.precision, out.curve.recall));
  return out;
}

}  // namespace

double average_precision(const std::vector<double>& precision, const std::vector<double>& recall) {
  PPRNET_CHECK(precision.size() == recall.size(), "average_precision: {} precisions, {} recalls",
               precision.size(), recall.size());
  double integral = 0, last_r = 0;
  for (size_t i = 0; i < precision.size(); ++i) {
    integral += precision[i] * (recall[i] - last_r);
    last_r = recall[i];
  }
  return integral;
}

double best_f1(const std::vector<double>& precision, const std::vector<double>& recall,
               int* index) {
  PPRNET_CHECK(precision.size() == recall.size(), "best_f1: {} precisions, {} recalls",
               precision.size(), recall.size());
  double best = -1;
  int best_i = -1;
  for (size_t i = 0; i < precision.size(); ++i) {
    const double s = precision[i] + recall[i];
    if (!(s > 0)) continue;  // the official tool gets NaN here, never a maximum
    const double f1 = 2 * precision[i] * recall[i] / s;
    if (f1 > best) {
      best = f1;
      best_i = static_cast<int>(i);
    }
  }
  if (index) *index = best_i;
  return best;
}

double recall_at_precision(const std::vector<double>& precision, const std::vector<double>& recall,
                           double level) {
  PPRNET_CHECK(precision.size() == recall.size() && !precision.empty(),
               "recall_at_precision: needs a non-empty curve");
  double result = -1, last_p = 1.0, last_r = 0.0;
  for (size_t i = 0; i < precision.size(); ++i) {
    if (precision[i] < level && last_p >= level) result = std::max(result, last_r);
    last_p = precision[i];
    last_r = recall[i];
  }
  return result >= 0 ? result : recall.back();
}

namespace detail {

CurveSteps curve_steps(const std::vector<SceneEval>& scenes, const std::vector<double>& score) {
  CurveSteps c;
  c.thresholds = score.empty() ? 0 : score.size() - 1;
  c.p0.reserve(scenes.size());
  c.r0.reserve(scenes.size());
  c.steps.resize(scenes.size());
  for (size_t i = 0; i < scenes.size(); ++i) {
    const PrCurve& s = scenes[i].curve;
    c.p0.push_back(s.precision.at(0));
    c.r0.push_back(s.recall.at(0));
    for (size_t k = 1; k < s.size(); ++k) {
      const auto it =
          std::lower_bound(score.begin() + 1, score.end(), s.score[k], std::greater<>());
      PPRNET_CHECK(it != score.end() && *it == s.score[k],
                   "mean curve: scene {}'s score {} is not among the dataset's thresholds",
                   scenes[i].name, s.score[k]);
      c.steps[i].push_back({static_cast<size_t>(it - score.begin()),
                            static_cast<long double>(s.precision[k]) - s.precision[k - 1],
                            static_cast<long double>(s.recall[k]) - s.recall[k - 1]});
    }
  }
  return c;
}

bool mean_curve(const CurveSteps& c, const std::vector<double>* weights, std::vector<double>& P,
                std::vector<double>& R) {
  std::vector<long double> dp(c.thresholds + 1, 0.0L), dr(c.thresholds + 1, 0.0L);
  long double total = 0;
  for (size_t i = 0; i < c.steps.size(); ++i) {
    const long double w = weights ? (*weights)[i] : 1.0L;
    if (w == 0) continue;
    total += w;
    dp[0] += w * c.p0[i];
    dr[0] += w * c.r0[i];
    for (const auto& s : c.steps[i]) {
      dp[s.g] += w * s.dp;
      dr[s.g] += w * s.dr;
    }
  }
  if (total == 0) return false;
  P.resize(c.thresholds + 1);
  R.resize(c.thresholds + 1);
  long double sp = 0, sr = 0;
  for (size_t g = 0; g <= c.thresholds; ++g) {
    sp += dp[g];
    sr += dr[g];
    P[g] = static_cast<double>(sp / total);
    R[g] = static_cast<double>(sr / total);
  }
  return true;
}

}  // namespace detail

EvalResult evaluate(const std::vector<SceneInput>& scenes, const PoseUtils& pu,
                    const EvalOptions& opt) {
  validate_poseutils(pu);
  PPRNET_CHECK(!scenes.empty(), "evaluate: no scene to evaluate");
  PPRNET_CHECK(std::isfinite(opt.max_occlusion) && std::isfinite(opt.min_occlusion),
               "evaluate: occlusion limits must be finite");
  EvalResult res;
  res.options = opt;
  res.distance_threshold =
      opt.distance_threshold > 0 ? opt.distance_threshold : pu.distance_threshold;
  for (const auto& s : scenes)
    for (size_t j = 0; j < s.results.size(); ++j)
      PPRNET_CHECK(std::isfinite(s.results[j].score), "scene {}: result {}: non-finite score",
                   s.name, j);

  // Scenes, in parallel.
  const int S = static_cast<int>(scenes.size());
  res.scenes.resize(S);
  std::exception_ptr error;
  const int threads = opt.num_threads > 0 ? opt.num_threads : omp_get_max_threads();
#pragma omp parallel for schedule(dynamic, 4) num_threads(threads) if (threads > 1 && S >= 16)
  for (int i = 0; i < S; ++i) {
    try {
      res.scenes[i] = evaluate_scene(scenes[i], pu, res.distance_threshold, opt);
    } catch (...) {
#pragma omp critical(pprnet_eval_error)
      if (!error) error = std::current_exception();
    }
  }
  if (error) std::rethrow_exception(error);

  // Dataset thresholds: +inf, then all distinct scores, decreasing.
  std::vector<double> all;
  for (const auto& s : res.scenes)
    all.insert(all.end(), s.curve.score.begin() + 1, s.curve.score.end());
  std::sort(all.begin(), all.end(), std::greater<>());
  all.erase(std::unique(all.begin(), all.end()), all.end());
  const size_t U = all.size();

  // Mean curve: each scene's curve is a step function of the threshold index;
  // sum its steps (long double) and take prefix sums (mean_curve.h).
  res.mean_curve.score.resize(U + 1);
  res.mean_curve.score[0] = kInf;
  std::copy(all.begin(), all.end(), res.mean_curve.score.begin() + 1);
  detail::mean_curve(detail::curve_steps(res.scenes, res.mean_curve.score), nullptr,
                     res.mean_curve.precision, res.mean_curve.recall);

  const auto& P = res.mean_curve.precision;
  const auto& R = res.mean_curve.recall;
  res.ap = average_precision(P, R);
  double sum_ap = 0;
  for (const auto& s : res.scenes) sum_ap += s.ap;
  res.map = sum_ap / S;
  int fi = -1;
  res.f1 = std::max(0.0, best_f1(P, R, &fi));
  if (fi >= 0) {
    res.f1_precision = P[fi];
    res.f1_recall = R[fi];
    res.f1_score_threshold = res.mean_curve.score[fi];
  }
  res.r99 = recall_at_precision(P, R, 0.99);
  res.r50 = recall_at_precision(P, R, 0.5);

  // Per-scene counts at the best-F1 threshold.
  for (auto& s : res.scenes) {
    // Own point: the number of own scores ≥ threshold.
    const auto first = s.curve.score.begin() + 1;
    const size_t c = static_cast<size_t>(
        std::upper_bound(first, s.curve.score.end(), res.f1_score_threshold, std::greater<>()) -
        first);
    s.at_best_f1 = s.counts[c];
    res.total_at_best_f1.tp += s.at_best_f1.tp;
    res.total_at_best_f1.fp += s.at_best_f1.fp;
    res.total_at_best_f1.fn += s.at_best_f1.fn;
    res.total_at_best_f1.ignored += s.at_best_f1.ignored;
    res.num_gt += s.num_gt;
    res.num_to_find += s.num_to_find;
    res.num_results += s.num_results;
  }
  return res;
}

std::vector<SceneInput> scenes_of_class(const std::vector<SceneInput>& scenes, int class_id) {
  std::vector<SceneInput> sub;
  for (const auto& s : scenes) {
    SceneInput x;
    x.name = s.name;
    for (const auto& g : s.gt)
      if (g.class_id == class_id) x.gt.push_back(g);
    for (const auto& r : s.results)
      if (r.class_id == class_id) x.results.push_back(r);
    if (!x.gt.empty() || !x.results.empty()) sub.push_back(std::move(x));
  }
  return sub;
}

MultiClassEvalResult evaluate_multiclass(const std::vector<SceneInput>& scenes,
                                         const std::map<int, PoseUtils>& poseutils,
                                         const EvalOptions& opt) {
  PPRNET_CHECK(!poseutils.empty(), "evaluate_multiclass: no class (empty poseutils map)");
  PPRNET_CHECK(!scenes.empty(), "evaluate_multiclass: no scene to evaluate");
  for (const auto& [c, pu] : poseutils)
    validate_poseutils(pu, fmt::format("poseutils of class {}", c));
  for (const auto& s : scenes) {
    for (size_t k = 0; k < s.gt.size(); ++k)
      PPRNET_CHECK(poseutils.count(s.gt[k].class_id),
                   "scene {}: ground-truth entry {}: class {} has no poseutils{}", s.name, k,
                   s.gt[k].class_id, s.gt[k].class_id < 0 ? " (no \"class\" field)" : "");
    for (size_t k = 0; k < s.results.size(); ++k)
      PPRNET_CHECK(poseutils.count(s.results[k].class_id),
                   "scene {}: result entry {}: class {} has no poseutils{}", s.name, k,
                   s.results[k].class_id, s.results[k].class_id < 0 ? " (no \"class\" field)" : "");
  }
  MultiClassEvalResult out;
  for (const auto& [c, pu] : poseutils) {
    const std::vector<SceneInput> sub = scenes_of_class(scenes, c);
    if (sub.empty()) continue;  // class absent from the whole dataset
    out.per_class.emplace(c, evaluate(sub, pu, opt));
  }
  PPRNET_CHECK(!out.per_class.empty(),
               "evaluate_multiclass: no scene holds an instance or result of any class");
  for (const auto& [c, r] : out.per_class) {
    out.ap += r.ap;
    out.map += r.map;
    out.f1 += r.f1;
    out.r99 += r.r99;
    out.r50 += r.r50;
  }
  const double nc = static_cast<double>(out.per_class.size());
  out.ap /= nc;
  out.map /= nc;
  out.f1 /= nc;
  out.r99 /= nc;
  out.r50 /= nc;
  return out;
}

std::vector<SceneInput> load_scenes(const std::string& gt_dir, const std::string& results_dir,
                                    MissingResults missing) {
  namespace fs = std::filesystem;
  auto list_json = [](const std::string& dir, const char* what) {
    std::error_code ec;
    PPRNET_CHECK(fs::is_directory(dir, ec), "{} folder {} does not exist or is not a folder", what,
                 dir);
    std::set<std::string> names;
    for (const auto& e : fs::directory_iterator(dir, ec)) {
      if (!e.is_regular_file()) continue;
      const fs::path p = e.path();
      if (p.extension() == ".json") names.insert(p.stem().string());
    }
    PPRNET_CHECK(!ec, "{}: cannot list the folder ({})", dir, ec.message());
    return names;
  };
  const std::set<std::string> gt = list_json(gt_dir, "ground-truth");
  const std::set<std::string> res = list_json(results_dir, "results");
  for (const auto& r : res)
    PPRNET_CHECK(gt.count(r), "{}: results file has no ground-truth file {}",
                 (fs::path(results_dir) / (r + ".json")).string(),
                 (fs::path(gt_dir) / (r + ".json")).string());
  PPRNET_CHECK(!gt.empty(), "no ground-truth file (*.json) in {}", gt_dir);
  std::vector<std::string> names;
  for (const auto& name : gt) {
    if (!res.count(name)) {
      if (missing == MissingResults::Skip) continue;
      PPRNET_CHECK(missing != MissingResults::Error, "{}: no results file for ground truth {}",
                   (fs::path(results_dir) / (name + ".json")).string(),
                   (fs::path(gt_dir) / (name + ".json")).string());
    }
    names.push_back(name);
  }
  // Files are read in parallel; the first error in name order is reported.
  std::vector<SceneInput> scenes(names.size());
  std::vector<std::exception_ptr> errors(names.size());
  const int n = static_cast<int>(names.size());
#pragma omp parallel for schedule(dynamic, 8) if (n >= 32)
  for (int i = 0; i < n; ++i) {
    try {
      SceneInput& s = scenes[i];
      s.name = names[i];
      s.gt = io::read_ground_truth((fs::path(gt_dir) / (names[i] + ".json")).string());
      if (res.count(names[i]))
        s.results = io::read_results((fs::path(results_dir) / (names[i] + ".json")).string());
    } catch (...) {
      errors[i] = std::current_exception();
    }
  }
  for (const auto& e : errors)
    if (e) std::rethrow_exception(e);
  PPRNET_CHECK(!scenes.empty(), "no scene with both ground truth ({}) and results ({})", gt_dir,
               results_dir);
  return scenes;
}

}  // namespace pprnet::eval
