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

/// The statistic of a set of results (one per class): the mean over
/// classes of each class's mean-curve AP, with each scene weighted by
/// w[index of its name] (classes whose scenes all weigh 0 left out; NaN when
/// every class is).
class Statistic {
 public:
  Statistic(const std::vector<const EvalResult*>& results,
            const std::map<std::string, size_t>& index_of_name) {
    for (const EvalResult* r : results) {
      Class c{detail::curve_steps(r->scenes, r->mean_curve.score), {}};
      for (const auto& s : r->scenes) c.index.push_back(index_of_name.at(s.name));
      classes_.push_back(std::move(c));
    }
  }
  double operator()(const std::vector<double>& weight_of_index) {
    double sum = 0;
    int n = 0;
    for (const auto& c : classes_) {
      w_.resize(c.index.size());
      for (size_t i = 0; i < w_.size(); ++i) w_[i] = weight_of_index[c.index[i]];
      const double ap = steps_ap(c.steps, w_, P_, R_);
      if (std::isnan(ap)) continue;
      sum += ap;
      ++n;
    }
    return n > 0 ? sum / n : std::numeric_limits<double>::quiet_NaN();
  }

 private:
  struct Class {
    CurveSteps steps;
    std::vector<size_t> index;
  };
  std::vector<Class> classes_;
  std::vector<double> P_, R_, w_;
};

/// The percentile interval, mean and standard deviation of bootstrap
/// replicates (sorted here).
struct Spread {
  double low = 0, high = 0, std_error = 0;
};
Spread spread(std::vector<double>& reps, double level) {
  std::sort(reps.begin(), reps.end());
  auto quantile = [&](double q) {
    const double x = q * static_cast<double>(reps.size() - 1);
    const size_t i = static_cast<size_t>(std::floor(x));
    const size_t j = std::min(i + 1, reps.size() - 1);
    return reps[i] + (x - static_cast<double>(i)) * (reps[j] - reps[i]);
  };
  Spread out;
  out.low = quantile((1 - level) / 2);
  out.high = quantile((1 + level) / 2);
  double mean = 0;
  for (double v : reps) mean += v;
  mean /= static_cast<double>(reps.size());
  double var = 0;
  for (double v : reps) var += (v - mean) * (v - mean);
  out.std_error = std::sqrt(var / static_cast<double>(reps.size()));
  return out;
}

void check_options(const IntervalOptions& o, const char* what) {
  PPRNET_CHECK(o.replicates >= 100, "{}: replicates must be >= 100, got {}", what, o.replicates);
  PPRNET_CHECK(o.level > 0 && o.level < 1, "{}: level must be in (0, 1), got {}", what, o.level);
}

/// Every scene name of the results (each class's scenes), sorted, with its
/// unit; the units sorted.
struct Units {
  std::map<std::string, size_t> unit_of_name;  ///< scene name → unit index
  std::vector<std::string> names;              ///< unit names
};
Units units_of(const std::vector<const EvalResult*>& results) {
  Units u;
  std::map<std::string, size_t> index;
  for (const EvalResult* r : results)
    for (const auto& s : r->scenes) index.emplace(scene_unit(s.name), 0);
  for (auto& [name, idx] : index) {
    idx = u.names.size();
    u.names.push_back(name);
  }
  for (const EvalResult* r : results)
    for (const auto& s : r->scenes) u.unit_of_name.emplace(s.name, index.at(scene_unit(s.name)));
  return u;
}

ApInterval interval_of(const std::vector<const EvalResult*>& results, double ap_all,
                       const IntervalOptions& o) {
  check_options(o, "ap_interval");
  ApInterval out;
  out.ap = ap_all;
  out.low = out.high = ap_all;
  out.level = o.level;
  const Units units = units_of(results);
  PPRNET_CHECK(!units.names.empty(), "ap_interval: no scene");
  out.unit_names = units.names;
  const size_t U = out.unit_names.size();
  out.units = static_cast<int>(U);
  out.unit_scenes.assign(U, 0);
  // Scenes per unit: the union over classes (a scene may hold several).
  for (const auto& [name, u] : units.unit_of_name) ++out.unit_scenes[u];
  Statistic statistic(results, units.unit_of_name);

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
  const Spread sp = spread(reps, o.level);
  out.low = sp.low;
  out.high = sp.high;
  out.std_error = sp.std_error;
  out.replicates = static_cast<int>(reps.size());
  return out;
}

/// Instances of every class in each scene.
std::map<std::string, int> scene_sizes(const std::vector<const EvalResult*>& results) {
  std::map<std::string, int> size;
  for (const EvalResult* r : results)
    for (const auto& s : r->scenes) size[s.name] += s.num_gt;
  return size;
}

/// The size bins of `width` (1…width, width+1…2·width, …; a scene with
/// none goes with the first, whose range then starts at 0) that hold a
/// scene, in order, with their scene counts: inclusive instance ranges.
struct SizeRange {
  int lo = 0, hi = 0, scenes = 0;
};
std::vector<SizeRange> size_ranges(const std::map<std::string, int>& size, int width) {
  std::map<int, int> scenes_in;  // bin → scenes
  bool has_empty = false;
  for (const auto& [name, n] : size) {
    ++scenes_in[n <= 0 ? 0 : (n - 1) / width];
    has_empty |= n <= 0;
  }
  std::vector<SizeRange> out;
  for (const auto& [b, count] : scenes_in)
    out.push_back({b == 0 && has_empty ? 0 : b * width + 1, (b + 1) * width, count});
  return out;
}

/// Scene index by name (the order of `size`) for Statistic.
std::map<std::string, size_t> index_of_names(const std::map<std::string, int>& size) {
  std::map<std::string, size_t> index;
  for (const auto& [name, n] : size) index.emplace(name, index.size());
  return index;
}

std::vector<ApDifference> difference_of(const std::vector<const EvalResult*>& a,
                                        const std::vector<const EvalResult*>& b,
                                        const IntervalOptions& o, int width) {
  check_options(o, "ap_difference");
  PPRNET_CHECK(width >= 1, "ap_difference: bin width must be >= 1, got {}", width);
  const auto size = scene_sizes(a);
  PPRNET_CHECK(!size.empty(), "ap_difference: no scene");
  {
    const auto size_b = scene_sizes(b);
    for (const auto& [name, n] : size)
      PPRNET_CHECK(size_b.count(name), "ap_difference: scene {} is in the first results only",
                   name);
    for (const auto& [name, n] : size_b) {
      PPRNET_CHECK(size.count(name), "ap_difference: scene {} is in the second results only",
                   name);
      PPRNET_CHECK(size.at(name) == n,
                   "ap_difference: scene {} holds {} instances in the first results' ground "
                   "truth and {} in the second's: not the same scenes",
                   name, size.at(name), n);
    }
  }
  PPRNET_CHECK(a.size() == b.size(), "ap_difference: {} classes against {}", a.size(), b.size());
  // Weights by scene: index scenes by name (the same for both).
  const auto scene_index = index_of_names(size);
  std::vector<int> scene_size;
  for (const auto& [name, n] : size) scene_size.push_back(n);
  const Units units = units_of(a);
  std::vector<size_t> unit_of_scene(scene_size.size());
  for (const auto& [name, i] : scene_index) unit_of_scene[i] = units.unit_of_name.at(name);
  Statistic stat_a(a, scene_index), stat_b(b, scene_index);

  // The ranges: every scene, then each size bin that holds one.
  std::vector<std::pair<int, int>> ranges;  // inclusive instance counts
  ranges.push_back({0, *std::max_element(scene_size.begin(), scene_size.end())});
  const auto bins = size_ranges(size, width);
  if (bins.size() >= 2)
    for (const auto& r : bins) ranges.push_back({r.lo, r.hi});

  std::mt19937_64 rng(o.seed);
  std::vector<ApDifference> out;
  std::vector<double> w(scene_size.size());
  const size_t U = units.names.size();
  for (const auto& [lo, hi] : ranges) {
    ApDifference d;
    d.lo = lo;
    d.hi = hi;
    d.level = o.level;
    std::vector<char> in(scene_size.size());
    std::vector<char> unit_in(U, 0);
    for (size_t i = 0; i < in.size(); ++i) {
      in[i] = scene_size[i] >= lo && scene_size[i] <= hi;
      d.scenes += in[i];
      if (in[i]) unit_in[unit_of_scene[i]] = 1;
    }
    for (char c : unit_in) d.units += c;
    for (size_t i = 0; i < w.size(); ++i) w[i] = in[i];
    d.a = stat_a(w);
    d.b = stat_b(w);
    d.diff = d.a - d.b;
    d.low = d.high = d.diff;
    if (d.units >= 2) {
      // Draw among the piles that hold a scene of the range.
      std::vector<size_t> pool;
      for (size_t u = 0; u < U; ++u)
        if (unit_in[u]) pool.push_back(u);
      std::uniform_int_distribution<size_t> pick(0, pool.size() - 1);
      std::vector<double> unit_w(U), reps;
      int better = 0;
      for (int r = 0; r < o.replicates; ++r) {
        std::fill(unit_w.begin(), unit_w.end(), 0.0);
        for (size_t k = 0; k < pool.size(); ++k) unit_w[pool[pick(rng)]] += 1.0;
        for (size_t i = 0; i < w.size(); ++i) w[i] = in[i] ? unit_w[unit_of_scene[i]] : 0.0;
        const double x = stat_a(w), y = stat_b(w);
        if (std::isnan(x) || std::isnan(y)) continue;
        reps.push_back(x - y);
        better += x > y;
      }
      if (!reps.empty()) {
        d.replicates = static_cast<int>(reps.size());
        d.share_a_better = static_cast<double>(better) / d.replicates;
        const Spread sp = spread(reps, o.level);
        d.low = sp.low;
        d.high = sp.high;
        d.std_error = sp.std_error;
      }
    }
    out.push_back(d);
  }
  return out;
}

std::vector<SizeBin> by_size(const std::vector<const EvalResult*>& results, int width) {
  PPRNET_CHECK(width >= 1, "ap_by_scene_size: bin width must be >= 1, got {}", width);
  const auto size = scene_sizes(results);
  PPRNET_CHECK(!size.empty(), "ap_by_scene_size: no scene");
  Statistic statistic(results, index_of_names(size));
  std::vector<SizeBin> out;
  std::vector<double> w(size.size());
  for (const auto& r : size_ranges(size, width)) {
    size_t i = 0;
    for (const auto& [name, n] : size) w[i++] = n >= r.lo && n <= r.hi;
    out.push_back({r.lo, r.hi, r.scenes, statistic(w)});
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

std::vector<ApDifference> ap_difference(const EvalResult& a, const EvalResult& b,
                                        const IntervalOptions& o, int width) {
  return difference_of({&a}, {&b}, o, width);
}

std::vector<ApDifference> ap_difference(const MultiClassEvalResult& a,
                                        const MultiClassEvalResult& b, const IntervalOptions& o,
                                        int width) {
  std::vector<const EvalResult*> ra, rb;
  for (const auto& [c, e] : a.per_class) {
    const auto it = b.per_class.find(c);
    PPRNET_CHECK(it != b.per_class.end(), "ap_difference: class {} is in the first results only",
                 c);
    ra.push_back(&e);
    rb.push_back(&it->second);
  }
  PPRNET_CHECK(!ra.empty(), "ap_difference: no class");
  PPRNET_CHECK(a.per_class.size() == b.per_class.size(),
               "ap_difference: the second results hold a class the first do not");
  return difference_of(ra, rb, o, width);
}

}  // namespace pprnet::eval
