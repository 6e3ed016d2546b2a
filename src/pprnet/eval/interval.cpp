#include "pprnet/eval/interval.h"

#include "pprnet/core/error.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <functional>
#include <limits>
#include <map>
#include <random>

namespace pprnet::eval {

namespace {

bool all_digits(const std::string& s) {
  return !s.empty() &&
         std::all_of(s.begin(), s.end(), [](unsigned char c) { return std::isdigit(c) != 0; });
}

/// One result's mean curve as steps: each scene's precision and recall at
/// +inf, then its changes at the dataset threshold indices where they happen
/// (what evaluate() sums, here with a weight per scene).
struct CurveSteps {
  size_t thresholds = 0;  ///< U: the dataset's distinct scores
  struct Step {
    size_t g;
    double dp, dr;
  };
  std::vector<double> p0, r0;
  std::vector<std::vector<Step>> steps;  ///< per scene
};

CurveSteps curve_steps(const EvalResult& r) {
  CurveSteps c;
  const auto& score = r.mean_curve.score;  // +inf, then the distinct scores, decreasing
  c.thresholds = score.empty() ? 0 : score.size() - 1;
  c.p0.reserve(r.scenes.size());
  c.r0.reserve(r.scenes.size());
  c.steps.resize(r.scenes.size());
  for (size_t i = 0; i < r.scenes.size(); ++i) {
    const PrCurve& s = r.scenes[i].curve;
    c.p0.push_back(s.precision.at(0));
    c.r0.push_back(s.recall.at(0));
    for (size_t k = 1; k < s.size(); ++k) {
      const auto it =
          std::lower_bound(score.begin() + 1, score.end(), s.score[k], std::greater<>());
      PPRNET_CHECK(it != score.end() && *it == s.score[k],
                   "ap_interval: scene {}'s score {} is not among the dataset's thresholds",
                   r.scenes[i].name, s.score[k]);
      c.steps[i].push_back({static_cast<size_t>(it - score.begin()),
                            s.precision[k] - s.precision[k - 1], s.recall[k] - s.recall[k - 1]});
    }
  }
  return c;
}

/// evaluate()'s mean-curve AP with scene i counted weights[i] times.
double steps_ap(const CurveSteps& c, const std::vector<double>& weights,
                std::vector<long double>& dp, std::vector<long double>& dr) {
  dp.assign(c.thresholds + 1, 0.0L);
  dr.assign(c.thresholds + 1, 0.0L);
  long double total = 0;
  for (size_t i = 0; i < c.steps.size(); ++i) {
    const long double w = weights[i];
    if (w == 0) continue;
    total += w;
    dp[0] += w * c.p0[i];
    dr[0] += w * c.r0[i];
    for (const auto& s : c.steps[i]) {
      dp[s.g] += w * s.dp;
      dr[s.g] += w * s.dr;
    }
  }
  if (total == 0) return std::numeric_limits<double>::quiet_NaN();
  std::vector<double> P(c.thresholds + 1), R(c.thresholds + 1);
  long double sp = 0, sr = 0;
  for (size_t g = 0; g <= c.thresholds; ++g) {
    sp += dp[g];
    sr += dr[g];
    P[g] = static_cast<double>(sp / total);
    R[g] = static_cast<double>(sr / total);
  }
  return average_precision(P, R);
}

/// Per class: its curve steps and the unit index of each of its scenes.
struct ClassSteps {
  CurveSteps steps;
  std::vector<size_t> unit_of_scene;
};

ApInterval interval_of(const std::vector<const EvalResult*>& results, double ap_all,
                       const IntervalOptions& o) {
  PPRNET_CHECK(o.replicates >= 100, "ap_interval: replicates must be >= 100, got {}",
               o.replicates);
  PPRNET_CHECK(o.level > 0 && o.level < 1, "ap_interval: level must be in (0, 1), got {}",
               o.level);
  ApInterval out;
  out.ap = ap_all;
  out.low = out.high = ap_all;
  out.level = o.level;
  std::map<std::string, size_t> unit_index;
  for (const EvalResult* r : results)
    for (const auto& s : r->scenes) unit_index.emplace(scene_unit(s.name), 0);
  PPRNET_CHECK(!unit_index.empty(), "ap_interval: no scene");
  for (auto& [name, idx] : unit_index) {
    idx = out.unit_names.size();
    out.unit_names.push_back(name);
  }
  const size_t U = out.unit_names.size();
  out.units = static_cast<int>(U);
  out.unit_scenes.assign(U, 0);
  std::vector<ClassSteps> classes;
  for (const EvalResult* r : results) {
    ClassSteps c{curve_steps(*r), {}};
    for (const auto& s : r->scenes) c.unit_of_scene.push_back(unit_index.at(scene_unit(s.name)));
    classes.push_back(std::move(c));
  }
  // Scenes per unit: the union over classes (a scene may hold several).
  {
    std::map<std::string, size_t> scene_unit_of;
    for (const EvalResult* r : results)
      for (const auto& s : r->scenes) scene_unit_of.emplace(s.name, unit_index.at(scene_unit(s.name)));
    for (const auto& [name, u] : scene_unit_of) ++out.unit_scenes[u];
  }

  std::vector<long double> dp, dr;
  std::vector<double> w;
  // The statistic for unit weights: the mean over classes with a scene drawn.
  auto statistic = [&](const std::vector<double>& unit_w) {
    double sum = 0;
    int n = 0;
    for (const auto& c : classes) {
      w.resize(c.unit_of_scene.size());
      for (size_t i = 0; i < w.size(); ++i) w[i] = unit_w[c.unit_of_scene[i]];
      const double ap = steps_ap(c.steps, w, dp, dr);
      if (std::isnan(ap)) continue;
      sum += ap;
      ++n;
    }
    return n > 0 ? sum / n : std::numeric_limits<double>::quiet_NaN();
  };

  std::vector<double> unit_w(U, 0.0);
  for (size_t u = 0; u < U; ++u) {
    std::fill(unit_w.begin(), unit_w.end(), 0.0);
    unit_w[u] = 1.0;
    out.unit_ap.push_back(statistic(unit_w));
  }
  if (U < 2) return out;

  std::mt19937_64 rng(o.seed);
  std::uniform_int_distribution<size_t> pick(0, U - 1);
  std::vector<double> reps;
  reps.reserve(o.replicates);
  for (int b = 0; b < o.replicates; ++b) {
    std::fill(unit_w.begin(), unit_w.end(), 0.0);
    for (size_t k = 0; k < U; ++k) unit_w[pick(rng)] += 1.0;
    const double s = statistic(unit_w);
    if (!std::isnan(s)) reps.push_back(s);
  }
  PPRNET_CHECK(!reps.empty(), "ap_interval: no replicate had a scene");
  std::sort(reps.begin(), reps.end());
  auto quantile = [&](double q) {
    const double x = q * static_cast<double>(reps.size() - 1);
    const size_t i = static_cast<size_t>(std::floor(x));
    const size_t j = std::min(i + 1, reps.size() - 1);
    return reps[i] + (x - static_cast<double>(i)) * (reps[j] - reps[i]);
  };
  out.low = quantile((1 - o.level) / 2);
  out.high = quantile((1 + o.level) / 2);
  double mean = 0;
  for (double v : reps) mean += v;
  mean /= static_cast<double>(reps.size());
  double var = 0;
  for (double v : reps) var += (v - mean) * (v - mean);
  out.std_error = std::sqrt(var / static_cast<double>(reps.size()));
  out.replicates = static_cast<int>(reps.size());
  return out;
}

}  // namespace

std::string scene_unit(const std::string& name) {
  const auto last = name.rfind('_');
  if (last == std::string::npos || last == 0) return name;
  const auto prev = name.rfind('_', last - 1);
  const std::string k = name.substr(last + 1);
  const std::string c = name.substr(prev == std::string::npos ? 0 : prev + 1,
                                    last - (prev == std::string::npos ? 0 : prev + 1));
  return all_digits(k) && all_digits(c) ? name.substr(0, last) : name;
}

double weighted_ap(const EvalResult& r, const std::vector<double>& weights) {
  PPRNET_CHECK(weights.size() == r.scenes.size(), "weighted_ap: {} weights for {} scenes",
               weights.size(), r.scenes.size());
  for (double x : weights)
    PPRNET_CHECK(x >= 0 && std::isfinite(x), "weighted_ap: weight {} is not finite and >= 0", x);
  std::vector<long double> dp, dr;
  return steps_ap(curve_steps(r), weights, dp, dr);
}

ApInterval ap_interval(const EvalResult& r, const IntervalOptions& o) {
  return interval_of({&r}, r.ap, o);
}

ApInterval ap_interval(const MultiClassEvalResult& r, const IntervalOptions& o) {
  std::vector<const EvalResult*> results;
  for (const auto& [c, e] : r.per_class) results.push_back(&e);
  PPRNET_CHECK(!results.empty(), "ap_interval: no class");
  return interval_of(results, r.ap, o);
}

}  // namespace pprnet::eval
