#include "pprnet/eval/breakdown.h"

#include "pprnet/core/error.h"
#include "pprnet/eval/pose_distance.h"

#include <Eigen/Geometry>
#include <Eigen/SVD>
#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <numeric>

namespace pprnet::eval {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kNearFactor = 5.0;  // "near": half a diameter at the protocol's threshold

double geodesic_deg(const Mat3& A, const Mat3& B) {
  const double c = std::clamp(((A.transpose() * B).trace() - 1.0) / 2.0, -1.0, 1.0);
  return std::acos(c) * 180.0 / M_PI;
}

double median(std::vector<double> v) {
  if (v.empty()) return std::numeric_limits<double>::quiet_NaN();
  const size_t h = v.size() / 2;
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(h), v.end());
  const double hi = v[h];
  if (v.size() % 2 == 1) return hi;
  return 0.5 * (hi + *std::max_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(h)));
}

int angle_bin(double deg) {
  const auto& e = ErrorBreakdown::kAngleEdges;
  for (size_t k = 0; k + 1 < e.size(); ++k)
    if (deg < e[k + 1]) return static_cast<int>(k);
  return static_cast<int>(e.size()) - 2;
}


/// The offset X = (R_dᵀ·R_t, R_dᵀ·(t_t − t_d)) over the representatives
/// R_d·g', R_t·g (g, g' ∈ G) that turns least: a canonical form, so that
/// two positives making the same mistake give close offsets. Conjugate
/// representatives (g' = g) turn exactly alike; of those, the one whose
/// shift reaches farthest along a fixed direction.
Pose canonical_offset(const std::vector<Mat3>& G, const Pose& det, const Pose& truth) {
  const Vec3 dir = Vec3(0.58, 0.37, 0.72).normalized();
  Pose best;
  double best_deg = kInf, best_reach = -kInf;
  for (const Mat3& gl : G)
    for (const Mat3& gr : G) {
      const Mat3 Rd = det.R * gl;
      const Mat3 R = Rd.transpose() * truth.R * gr;
      const Vec3 t = Rd.transpose() * (truth.t - det.t);
      const double deg = geodesic_deg(Mat3::Identity(), R);
      const bool tie = std::abs(deg - best_deg) < 1e-6;
      if ((!tie && deg < best_deg) || (tie && t.dot(dir) > best_reach)) {
        best_deg = std::min(deg, best_deg);
        best_reach = t.dot(dir);
        best = Pose{R, t};
      }
    }
  return best;
}

/// Greedy grouping of offsets: the offset with the most others within
/// `deg` and `dist` seeds a group of those; repeat on the rest.
std::vector<Confusion> group_offsets(const std::vector<Pose>& xs, double deg, double dist,
                                     int max_groups) {
  const size_t n = xs.size();
  std::vector<char> used(n, 0);
  auto close = [&](size_t a, size_t b) {
    return (xs[a].t - xs[b].t).norm() <= dist && geodesic_deg(xs[a].R, xs[b].R) <= deg;
  };
  std::vector<Confusion> out;
  while (static_cast<int>(out.size()) < max_groups) {
    size_t seed = n;
    int best = 1;  // a group needs two members
    for (size_t a = 0; a < n; ++a) {
      if (used[a]) continue;
      int c = 0;
      for (size_t b = 0; b < n; ++b) c += !used[b] && close(a, b);
      if (c > best) best = c, seed = a;
    }
    if (seed == n) break;
    Mat3 sum = Mat3::Zero();
    Vec3 tsum = Vec3::Zero();
    std::vector<size_t> members;
    for (size_t b = 0; b < n; ++b)
      if (!used[b] && close(seed, b)) members.push_back(b);
    for (size_t b : members) {
      used[b] = 1;
      sum += xs[b].R;
      tsum += xs[b].t;
    }
    // Chordal mean: the rotation nearest the members' sum.
    Eigen::JacobiSVD<Mat3> svd(sum, Eigen::ComputeFullU | Eigen::ComputeFullV);
    Mat3 D = Mat3::Identity();
    D(2, 2) = (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0 ? -1 : 1;
    Confusion c;
    c.count = static_cast<int>(members.size());
    c.offset = Pose{svd.matrixU() * D * svd.matrixV().transpose(),
                    tsum / static_cast<double>(members.size())};
    out.push_back(c);
  }
  return out;
}

}  // namespace

double Confusion::angle_deg() const { return Eigen::AngleAxisd(offset.R).angle() * 180.0 / M_PI; }

Vec3 Confusion::axis() const {
  const Eigen::AngleAxisd aa(offset.R);
  return aa.angle() > 1e-12 ? Vec3(aa.axis()) : Vec3::UnitZ();
}

double symmetric_angle_deg(const PoseUtils& pu, const Mat3& R_a, const Mat3& R_b) {
  const Mat3 A = pu.Rref2i * R_a, B = pu.Rref2i * R_b;
  if (pu.type == PoseUtils::Type::Revolution) {
    const double c = std::clamp(A.col(2).dot(B.col(2)), -1.0, 1.0);
    const double deg = std::acos(c) * 180.0 / M_PI;
    return pu.rotoreflection ? std::min(deg, 180.0 - deg) : deg;
  }
  double best = kInf;
  for (const Mat3& g : pu.G) best = std::min(best, geodesic_deg(A, B * g));
  return best;
}

ErrorBreakdown error_breakdown(const std::vector<SceneInput>& scenes, const PoseUtils& pu,
                               const EvalOptions& opt, double s) {
  validate_poseutils(pu);
  PPRNET_CHECK(!scenes.empty(), "error_breakdown: no scene to evaluate");
  ErrorBreakdown b;
  b.score_threshold = s;
  const double thr = opt.distance_threshold > 0 ? opt.distance_threshold : pu.distance_threshold;
  b.distance_threshold = thr;
  b.num_scenes = static_cast<int>(scenes.size());
  std::vector<double> tp_centre, tp_angle;
  std::vector<Pose> offsets;  // near false positives' (confusions)
  const bool finite_group = pu.type != PoseUtils::Type::Revolution;

  for (const SceneInput& in : scenes) {
    const int m = static_cast<int>(in.gt.size());
    std::vector<char> to_find(m, 0);
    for (int t = 0; t < m; ++t) {
      const double o = in.gt[t].occlusion_rate;
      to_find[t] = opt.min_occlusion <= o && o <= opt.max_occlusion;
      b.num_to_find += to_find[t];
      if (to_find[t])
        ++b.to_find_by_occlusion[static_cast<size_t>(ErrorBreakdown::occlusion_bin(o))];
    }
    // The positives: score ≥ s, best first (ties in file order), at most N.
    std::vector<int> pos;
    for (int j = 0; j < static_cast<int>(in.results.size()); ++j)
      if (in.results[j].score >= s) pos.push_back(j);
    std::stable_sort(pos.begin(), pos.end(), [&](int a, int c) {
      return in.results[a].score > in.results[c].score;
    });
    if (opt.max_results >= 0 && static_cast<int>(pos.size()) > opt.max_results)
      pos.resize(static_cast<size_t>(opt.max_results));
    std::sort(pos.begin(), pos.end());  // index order: the protocol's tie rule below
    const int n = static_cast<int>(pos.size());
    b.num_positives += n;

    // Each positive's nearest truth (from its first representative) ...
    std::vector<int> near_truth(n, -1);
    std::vector<double> near_dist(n, kInf);
    for (int k = 0; k < n; ++k)
      for (int t = 0; t < m; ++t) {
        const double d =
            pose_distance_directed(pu, in.results[pos[k]].T_world_obj, in.gt[t].T_world_obj);
        if (d < near_dist[k]) near_dist[k] = d, near_truth[k] = t;
      }
    // ... and each truth's nearest positive (ties: the lowest result index).
    std::vector<int> near_pos(m, -1);
    for (int t = 0; t < m; ++t) {
      double best = kInf;
      for (int k = 0; k < n; ++k) {
        const double d =
            pose_distance_directed(pu, in.gt[t].T_world_obj, in.results[pos[k]].T_world_obj);
        if (d < best) best = d, near_pos[t] = k;
      }
    }
    auto centre_dist = [&](int k, int t) {
      return (in.results[pos[k]].T_world_obj.t - in.gt[t].T_world_obj.t).norm();
    };

    // Each positive's part: the truth whose centre is nearest (ties: the
    // lowest index), hidden truths included.
    std::vector<int> owner(n, -1);
    for (int k = 0; k < n; ++k) {
      double best = kInf;
      for (int u = 0; u < m; ++u)
        if (const double d = centre_dist(k, u); d < best) best = d, owner[k] = u;
    }
    std::vector<char> found(m, 0);
    for (int k = 0; k < n; ++k) {
      const int t = near_truth[k];
      const bool within = t >= 0 && near_dist[k] <= thr;
      if (within && near_pos[t] == k) {
        if (to_find[t]) {
          ++b.tp;
          found[t] = 1;
          ++b.found_by_occlusion[static_cast<size_t>(
              ErrorBreakdown::occlusion_bin(in.gt[t].occlusion_rate))];
          tp_centre.push_back(centre_dist(k, t) / thr);
          tp_angle.push_back(symmetric_angle_deg(pu, in.results[pos[k]].T_world_obj.R,
                                                 in.gt[t].T_world_obj.R));
        } else {
          ++b.ignored;
        }
        continue;
      }
      ++b.fp;
      if (within) {
        ++b.fp_duplicate;
        continue;
      }
      const int c = owner[k];
      const double dc = c >= 0 ? centre_dist(k, c) : kInf;
      if (finite_group && c >= 0 && dc <= kNearFactor * thr)
        offsets.push_back(canonical_offset(pu.G, in.results[pos[k]].T_world_obj, in.gt[c].T_world_obj));
      if (c >= 0 && dc <= thr) {
        ++(to_find[c] ? b.fp_orientation : b.fp_orientation_hidden);
        const double deg = symmetric_angle_deg(pu, in.results[pos[k]].T_world_obj.R,
                                               in.gt[c].T_world_obj.R);
        ++b.fp_orientation_angles[static_cast<size_t>(angle_bin(deg))];
      } else if (c >= 0 && dc <= kNearFactor * thr) {
        ++b.fp_position;
      } else {
        ++b.fp_background;
      }
    }
    for (int t = 0; t < m; ++t) {
      if (!to_find[t] || found[t]) continue;
      ++b.fn;
      double dc = kInf, own = kInf;  // nearest positive; nearest of its own
      for (int k = 0; k < n; ++k) {
        const double d = centre_dist(k, t);
        dc = std::min(dc, d);
        if (owner[k] == t) own = std::min(own, d);
      }
      if (dc <= thr) ++b.fn_orientation;
      else if (own <= kNearFactor * thr) ++b.fn_position;
      else if (dc <= kNearFactor * thr) ++b.fn_neighbour;
      else if (in.gt[t].occlusion_rate <= 0.25) ++b.fn_missed_visible;
      else ++b.fn_missed_occluded;
    }
  }
  b.tp_centre_error_median = median(tp_centre);
  b.tp_angle_deg_median = median(tp_angle);
  b.confusion_pool = static_cast<int>(offsets.size());
  b.confusions = group_offsets(offsets, ErrorBreakdown::kConfusionAngleDeg, thr,
                               ErrorBreakdown::kMaxConfusions);
  return b;
}

int ErrorBreakdown::occlusion_bin(double occlusion_rate) {
  if (!(occlusion_rate > 0)) return 0;  // 0, below, NaN
  const double k = std::ceil(occlusion_rate / kOcclusionBin - 1e-9) - 1;
  return static_cast<int>(std::clamp(k, 0.0, static_cast<double>(kOcclusionBins - 1)));
}

namespace {

// The occlusion bins that hold parts to find, in order (to_json and
// format_breakdown list these).
struct RecallBin {
  double lo, hi;
  int to_find, found;
};
std::vector<RecallBin> recall_bins(const ErrorBreakdown& b) {
  std::vector<RecallBin> out;
  for (size_t k = 0; k < b.to_find_by_occlusion.size(); ++k)
    if (b.to_find_by_occlusion[k] > 0)
      out.push_back({static_cast<double>(k) * ErrorBreakdown::kOcclusionBin,
                     static_cast<double>(k + 1) * ErrorBreakdown::kOcclusionBin,
                     b.to_find_by_occlusion[k], b.found_by_occlusion[k]});
  return out;
}

}  // namespace

nlohmann::json to_json(const ErrorBreakdown& b) {
  using nlohmann::json;
  auto num = [](double x) { return std::isfinite(x) ? json(x) : json(nullptr); };
  json angles = json::object();
  const auto& e = ErrorBreakdown::kAngleEdges;
  for (size_t k = 0; k < b.fp_orientation_angles.size(); ++k)
    angles[fmt::format("{:g}-{:g}", e[k], std::round(e[k + 1]))] = b.fp_orientation_angles[k];
  json recall = json::array();
  for (const RecallBin& r : recall_bins(b))
    recall.push_back({{"occlusion", {r.lo, r.hi}},
                      {"to_find", r.to_find},
                      {"found", r.found},
                      {"recall", static_cast<double>(r.found) / r.to_find}});
  json conf = json::array();
  for (const Confusion& c : b.confusions) {
    json R = json::array();
    for (int i = 0; i < 3; ++i) R.push_back({c.offset.R(i, 0), c.offset.R(i, 1), c.offset.R(i, 2)});
    const Vec3 axis = c.axis();
    conf.push_back({{"n", c.count},
                    {"angle_deg", c.angle_deg()},
                    {"axis", {axis.x(), axis.y(), axis.z()}},
                    {"R", R},
                    {"t", {c.offset.t.x(), c.offset.t.y(), c.offset.t.z()}}});
  }
  return {{"score_threshold", num(b.score_threshold)},
          {"distance_threshold", b.distance_threshold},
          {"num_scenes", b.num_scenes},
          {"num_to_find", b.num_to_find},
          {"num_positives", b.num_positives},
          {"tp", b.tp},
          {"fp", b.fp},
          {"fn", b.fn},
          {"ignored", b.ignored},
          {"false_positives",
           {{"duplicate", b.fp_duplicate},
            {"orientation", b.fp_orientation},
            {"orientation_hidden", b.fp_orientation_hidden},
            {"position", b.fp_position},
            {"background", b.fp_background}}},
          {"missed",
           {{"orientation", b.fn_orientation},
            {"position", b.fn_position},
            {"only_neighbours", b.fn_neighbour},
            {"no_instance_occlusion_le_0.25", b.fn_missed_visible},
            {"no_instance_occlusion_gt_0.25", b.fn_missed_occluded}}},
          {"orientation_fp_angles_deg", angles},
          {"recall_by_occlusion", recall},
          {"tp_centre_error_median", num(b.tp_centre_error_median)},
          {"tp_angle_deg_median", num(b.tp_angle_deg_median)},
          {"confusion_pool", b.confusion_pool},
          {"confusions", conf}};
}

std::string format_breakdown(const ErrorBreakdown& b, const std::string& title) {
  auto pct = [](int x, int of) { return of > 0 ? 100.0 * x / of : 0.0; };
  std::string s = fmt::format("{}\n", title);
  s += fmt::format("  positives {} (score >= {}): TP {}, FP {}, ignored {}; to find {}, missed {}\n",
                   b.num_positives,
                   std::isfinite(b.score_threshold) ? fmt::format("{:.4g}", b.score_threshold)
                   : b.score_threshold < 0          ? std::string("-inf")
                                                    : std::string("+inf"),
                   b.tp, b.fp, b.ignored, b.num_to_find, b.fn);
  s += fmt::format(
      "  false positives: orientation {} ({:.0f} %), on hidden parts {} ({:.0f} %), duplicate {} "
      "({:.0f} %), position {} ({:.0f} %), background {} ({:.0f} %)\n",
      b.fp_orientation, pct(b.fp_orientation, b.fp), b.fp_orientation_hidden,
      pct(b.fp_orientation_hidden, b.fp), b.fp_duplicate, pct(b.fp_duplicate, b.fp),
      b.fp_position, pct(b.fp_position, b.fp), b.fp_background, pct(b.fp_background, b.fp));
  std::string hist;
  const auto& e = ErrorBreakdown::kAngleEdges;
  for (size_t k = 0; k < b.fp_orientation_angles.size(); ++k)
    hist += fmt::format("{}{:g}-{:g}°: {}", k ? ", " : "", e[k], std::round(e[k + 1]),
                        b.fp_orientation_angles[k]);
  s += fmt::format("  orientation false positives by angle error: {}\n", hist);
  s += fmt::format(
      "  missed: pose off at the right place {} ({:.0f} %), position off {} ({:.0f} %), only "
      "other parts' positives near {} ({:.0f} %), no instance {} with occlusion <= 0.25 + {} "
      "above ({:.0f} %)\n",
      b.fn_orientation, pct(b.fn_orientation, b.fn), b.fn_position, pct(b.fn_position, b.fn),
      b.fn_neighbour, pct(b.fn_neighbour, b.fn), b.fn_missed_visible, b.fn_missed_occluded,
      pct(b.fn_missed_visible + b.fn_missed_occluded, b.fn));
  std::string rec;
  for (const RecallBin& r : recall_bins(b))
    rec += fmt::format("{}{:.1f}-{:.1f}: {}/{} ({:.0f} %)", rec.empty() ? "" : ", ", r.lo, r.hi,
                       r.found, r.to_find, pct(r.found, r.to_find));
  if (!rec.empty()) s += fmt::format("  found by occlusion: {}\n", rec);
  s += fmt::format("  true positives: median centre error {:.2f} x threshold, median angle {:.1f}°\n",
                   b.tp_centre_error_median, b.tp_angle_deg_median);
  if (!b.confusions.empty()) {
    s += fmt::format("  confusions (the truth in the positive's frame; of {} near false positives):\n",
                     b.confusion_pool);
    for (const Confusion& c : b.confusions) {
      const Vec3 axis = c.axis();
      s += fmt::format("    {} ({:.0f} %): turned {:.1f}° about ({:.2f}, {:.2f}, {:.2f}), moved ({:.1f}, "
                       "{:.1f}, {:.1f}) mm\n",
                       c.count, pct(c.count, b.confusion_pool), c.angle_deg(), axis.x(), axis.y(),
                       axis.z(), 1e3 * c.offset.t.x(), 1e3 * c.offset.t.y(), 1e3 * c.offset.t.z());
    }
  }
  return s;
}

}  // namespace pprnet::eval
