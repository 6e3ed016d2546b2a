#include "pprnet/eval/interval.h"

#include "pprnet/core/error.h"
#include "pprnet/eval/mean_curve.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <limits>
#include <map>
#include <random>

namespace pprnet::eval {

namespace {

bool all_digits(const std::string& s) {
  return !s.empty() &&
         std::all_of(s.begin(), s.end(), [](unsigned char c) { return std::isdigit(c) != 0; });
}

using detail::CurveSteps;

/// evaluate()'s mean-curve AP with scene i counted weights[i] times (NaN
/// when they sum to 0). P and R are reused buffers.
double steps_ap(const CurveSteps& c, const std::vector<double>& weights, std::vector<double>& P,
                std::vector<double>& R) {
  if (!detail::mean_curve(c, &weights, P, R)) return std::numeric_limits<double>::quiet_NaN();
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
    ClassSteps c{detail::curve_steps(r->scenes, r->mean_curve.score), {}};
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

  std::vector<double> P, R, w;
  // The statistic for unit weights: the mean over classes with a scene drawn.
  auto statistic = [&](const std::vector<double>& unit_w) {
    double sum = 0;
    int n = 0;
    for (const auto& c : classes) {
      w.resize(c.unit_of_scene.size());
      for (size_t i = 0; i < w.size(); ++i) w[i] = unit_w[c.unit_of_scene[i]];
      const double ap = steps_ap(c.steps, w, P, R);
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

std::vector<SizeBin> by_size(const std::vector<const EvalResult*>& results, int width) {
  PPRNET_CHECK(width >= 1, "ap_by_scene_size: bin width must be >= 1, got {}", width);
  std::map<std::string, int> size;  // instances of every class in each scene
  for (const EvalResult* r : results)
    for (const auto& s : r->scenes) size[s.name] += s.num_gt;
  PPRNET_CHECK(!size.empty(), "ap_by_scene_size: no scene");
  auto bin_of = [&](int n) { return n <= 0 ? 0 : (n - 1) / width; };
  std::map<int, int> scenes_in;  // bin → scenes
  bool has_empty = false;
  for (const auto& [name, n] : size) {
    ++scenes_in[bin_of(n)];
    has_empty |= n <= 0;
  }
  // Per class: its curve steps and each scene's bin (the same for every bin).
  std::vector<CurveSteps> steps;
  std::vector<std::vector<int>> bins;
  for (const EvalResult* r : results) {
    steps.push_back(detail::curve_steps(r->scenes, r->mean_curve.score));
    bins.emplace_back();
    for (const auto& s : r->scenes) bins.back().push_back(bin_of(size.at(s.name)));
  }
  std::vector<SizeBin> out;
  std::vector<double> P, R, w;
  for (const auto& [b, count] : scenes_in) {
    double sum = 0;
    int classes = 0;
    for (size_t c = 0; c < results.size(); ++c) {
      w.assign(bins[c].size(), 0.0);
      for (size_t i = 0; i < w.size(); ++i) w[i] = bins[c][i] == b;
      const double ap = steps_ap(steps[c], w, P, R);
      if (std::isnan(ap)) continue;
      sum += ap;
      ++classes;
    }
    SizeBin sb;
    sb.lo = b == 0 && has_empty ? 0 : b * width + 1;
    sb.hi = (b + 1) * width;
    sb.scenes = count;
    sb.ap = classes > 0 ? sum / classes : std::numeric_limits<double>::quiet_NaN();
    out.push_back(sb);
  }
  return out;
}

}  // namespace

std::vector<SizeBin> ap_by_scene_size(const EvalResult& r, int width) {
  return by_size({&r}, width);
}

std::vector<SizeBin> ap_by_scene_size(const MultiClassEvalResult& r, int width) {
  std::vector<const EvalResult*> results;
  for (const auto& [c, e] : r.per_class) results.push_back(&e);
  PPRNET_CHECK(!results.empty(), "ap_by_scene_size: no class");
  return by_size(results, width);
}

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
  std::vector<double> P, R;
  return steps_ap(detail::curve_steps(r.scenes, r.mean_curve.score), weights, P, R);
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
