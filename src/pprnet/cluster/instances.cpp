#include "pprnet/cluster/instances.h"

#include "pprnet/core/error.h"
#include "pprnet/core/parallel.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <string>

namespace pprnet::cluster {

void ClusterOptions::validate() const {
  PPRNET_CHECK(min_members >= 1, "ClusterOptions.min_members must be >= 1, got {}", min_members);
  PPRNET_CHECK(std::isfinite(visibility_threshold),
               "ClusterOptions.visibility_threshold is not finite");
  PPRNET_CHECK(mean_shift.min_bin_freq >= 1, "ClusterOptions.mean_shift.min_bin_freq must be >= 1, got {}",
               mean_shift.min_bin_freq);
  PPRNET_CHECK(rotation.trim_fraction > 0 && rotation.trim_fraction <= 1,
               "ClusterOptions.rotation.trim_fraction must be in (0, 1], got {}",
               rotation.trim_fraction);
  PPRNET_CHECK(std::isfinite(min_confidence) && min_confidence >= 0 && min_confidence <= 1,
               "ClusterOptions.min_confidence must be in [0, 1], got {}", min_confidence);
  PPRNET_CHECK(confidence_fraction > 0 && confidence_fraction <= 1,
               "ClusterOptions.confidence_fraction must be in (0, 1], got {}", confidence_fraction);
}

const char* to_string(InstanceScore s) {
  switch (s) {
    case InstanceScore::Visibility: return "visibility";
    case InstanceScore::Agreement: return "agreement";
    case InstanceScore::Confidence: return "confidence";
  }
  return "?";
}

std::optional<InstanceScore> find_instance_score(const std::string& name) {
  for (InstanceScore s :
       {InstanceScore::Agreement, InstanceScore::Visibility, InstanceScore::Confidence})
    if (name == to_string(s)) return s;
  return std::nullopt;
}

InstanceScore parse_instance_score(const std::string& name) {
  if (const auto s = find_instance_score(name)) return *s;
  fail("instance score '{}': expected {}", name, fmt::join(instance_score_names(), " or "));
}

std::vector<std::string> instance_score_names() {
  return {to_string(InstanceScore::Agreement), to_string(InstanceScore::Visibility),
          to_string(InstanceScore::Confidence)};
}

namespace {

void check_predictions(const PointPredictions& p, const char* who) {
  PPRNET_CHECK(p.num_points >= 0, "{}: negative num_points {}", who, p.num_points);
  if (p.num_points > 0)
    PPRNET_CHECK(p.centres && p.rotations && p.visibility, "{}: PointPredictions.{} is null", who,
                 !p.centres     ? "centres"
                 : !p.rotations ? "rotations"
                                : "visibility");
}

}  // namespace

std::vector<Mode> find_modes(const PointPredictions& p, const ClusterOptions& o,
                             const std::vector<ClassSymmetry>& classes) {
  o.validate();
  check_predictions(p, "find_modes");
  PPRNET_CHECK(!classes.empty(), "find_modes: no class descriptions given");
  const int64_t n = p.num_points, nc = static_cast<int64_t>(classes.size());
  // Per class: indices of the points passing the visibility filter.
  std::vector<std::vector<int64_t>> kept(classes.size());
  for (int64_t i = 0; i < n; ++i) {
    const int64_t c = p.classes ? p.classes[i] : 0;
    PPRNET_CHECK(c >= 0 && c < nc, "find_modes: point {} has class {} (have {} classes)", i, c,
                 nc);
    const float v = p.visibility[i];
    PPRNET_CHECK(std::isfinite(v), "find_modes: point {} visibility is not finite", i);
    if (v >= o.visibility_threshold && (!p.confidence || p.confidence[i] >= o.min_confidence))
      kept[c].push_back(i);
  }
  std::vector<Mode> modes;
  for (int64_t c = 0; c < nc; ++c) {
    const auto& idx = kept[c];
    if (idx.empty()) continue;
    Points3f X(static_cast<Eigen::Index>(idx.size()), 3);
    for (size_t k = 0; k < idx.size(); ++k)
      for (int a = 0; a < 3; ++a) X(static_cast<Eigen::Index>(k), a) = p.centres[3 * idx[k] + a];
    MeanShiftOptions ms = o.mean_shift;
    if (classes[c].bandwidth > 0) ms.bandwidth = classes[c].bandwidth;
    const MeanShiftResult r = mean_shift(X, ms);
    std::vector<Mode> cm(r.modes.size());
    for (size_t m = 0; m < r.modes.size(); ++m) {
      cm[m].class_id = static_cast<int>(c);
      cm[m].centre = r.modes[m];
      cm[m].support = r.support[m];
    }
    for (size_t k = 0; k < idx.size(); ++k)  // ascending: idx is
      if (r.labels[k] >= 0) cm[r.labels[k]].members.push_back(idx[k]);
    for (auto& m : cm)
      if (static_cast<int64_t>(m.members.size()) >= o.min_members) modes.push_back(std::move(m));
  }
  return modes;
}

Instance average_mode(const PointPredictions& p, const Mode& mode, const ClassSymmetry& cls,
                      const ClusterOptions& o) {
  PPRNET_CHECK(!mode.members.empty(), "average_mode: a mode without members");
  Instance inst;
  inst.class_id = mode.class_id;
  inst.members = mode.members;
  inst.num_members = static_cast<int64_t>(mode.members.size());
  inst.mode = mode.centre;
  inst.support = mode.support;
  double vis = 0;
  std::vector<Mat3> Rs(mode.members.size());
  for (size_t k = 0; k < mode.members.size(); ++k) {
    const int64_t i = mode.members[k];
    PPRNET_CHECK(i >= 0 && i < p.num_points, "average_mode: member {} outside the {} points", i,
                 p.num_points);
    vis += p.visibility[i];
    if (p.confidence) inst.mean_confidence += p.confidence[i];
    const float* q = p.rotations + 9 * i;
    Rs[k] << q[0], q[1], q[2], q[3], q[4], q[5], q[6], q[7], q[8];
  }
  // The members whose votes make the pose: all, or the most confident
  // fraction (PPR-Net++; ties keep the lower index).
  std::vector<size_t> voters(mode.members.size());
  for (size_t k = 0; k < voters.size(); ++k) voters[k] = k;
  if (p.confidence && o.confidence_fraction < 1) {
    const size_t keep = std::max<size_t>(
        1, static_cast<size_t>(std::ceil(o.confidence_fraction * double(voters.size()))));
    std::stable_sort(voters.begin(), voters.end(), [&](size_t a, size_t b) {
      return p.confidence[mode.members[a]] > p.confidence[mode.members[b]];
    });
    voters.resize(keep);
    std::sort(voters.begin(), voters.end());
  }
  const bool selected = voters.size() < mode.members.size();
  Vec3 t = Vec3::Zero();
  std::vector<Mat3> Rv;  // the voters' rotations when they are not all members
  if (selected) Rv.resize(voters.size());
  std::vector<double> w;
  if (o.weight_by_visibility) w.resize(voters.size());
  for (size_t k = 0; k < voters.size(); ++k) {
    const int64_t i = mode.members[voters[k]];
    t += Vec3(p.centres[3 * i], p.centres[3 * i + 1], p.centres[3 * i + 2]);
    if (selected) Rv[k] = Rs[voters[k]];
    if (!w.empty()) w[k] = std::clamp(static_cast<double>(p.visibility[i]), 1e-3, 1.0);
  }
  const std::vector<Mat3>& R_votes = selected ? Rv : Rs;
  const double cnt = static_cast<double>(mode.members.size());
  inst.pose.t = t / static_cast<double>(voters.size());
  inst.pose.R = o.symmetry_aware
                    ? average_rotations(R_votes, cls.symmetry, cls.Lambda, w, o.rotation)
                    : quaternion_average(R_votes, w);
  inst.mean_visibility = vis / cnt;
  inst.mean_confidence /= cnt;
  // How tightly the votes agree (instances.h): RMS centre distance, median
  // rotation distance (finite groups in units of ‖Λ‖_F: about radians).
  double ss = 0;
  std::vector<double> rd(mode.members.size());
  const double lambda_norm = cls.symmetry.is_revolution() ? 1.0 : cls.Lambda.norm();
  for (size_t k = 0; k < mode.members.size(); ++k) {
    const int64_t i = mode.members[k];
    ss += (Vec3(p.centres[3 * i], p.centres[3 * i + 1], p.centres[3 * i + 2]) - inst.pose.t)
              .squaredNorm();
    rd[k] = symmetric_rotation_distance(Rs[k], inst.pose.R, cls.symmetry, cls.Lambda) / lambda_norm;
  }
  inst.centre_spread = std::sqrt(ss / cnt);
  std::nth_element(rd.begin(), rd.begin() + static_cast<std::ptrdiff_t>(rd.size() / 2), rd.end());
  inst.rotation_spread = rd[rd.size() / 2];
  inst.score = inst.mean_visibility;
  if (o.score == InstanceScore::Agreement || o.score == InstanceScore::Confidence) {
    const double bw = cls.bandwidth > 0 ? cls.bandwidth : o.mean_shift.bandwidth;
    const double d = cls.diameter > 0 ? cls.diameter : bw / kBandwidthPerDiameter;
    PPRNET_CHECK(d > 0 && std::isfinite(d), "average_mode: no length scale for the agreement score");
    inst.score *= std::sqrt(cnt / static_cast<double>(std::max<int64_t>(p.num_points, 1))) *
                  std::exp(-inst.centre_spread / (kAgreementCentreScale * d) -
                           inst.rotation_spread / kAgreementRotationScale);
    if (o.score == InstanceScore::Confidence && p.confidence) inst.score *= inst.mean_confidence;
  }
  return inst;
}

std::vector<Instance> average_modes(const PointPredictions& p, const std::vector<Mode>& modes,
                                    const std::vector<ClassSymmetry>& classes,
                                    const ClusterOptions& o) {
  check_predictions(p, "average_modes");
  for (const auto& m : modes)
    PPRNET_CHECK(m.class_id >= 0 && m.class_id < static_cast<int>(classes.size()),
                 "average_modes: a mode of class {} (have {} classes)", m.class_id, classes.size());
  std::vector<Instance> out(modes.size());
  parallel_for(
      static_cast<int64_t>(modes.size()),
      [&](int64_t m) { out[m] = average_mode(p, modes[m], classes[modes[m].class_id], o); },
      "average_modes: mode");
  std::stable_sort(out.begin(), out.end(), [](const Instance& a, const Instance& b) {
    if (a.score != b.score) return a.score > b.score;
    if (a.class_id != b.class_id) return a.class_id < b.class_id;
    return a.support > b.support;
  });
  return out;
}

std::vector<Instance> cluster_instances(const PointPredictions& p, const ClusterOptions& o,
                                        const std::vector<ClassSymmetry>& classes) {
  return average_modes(p, find_modes(p, o, classes), classes, o);
}

}  // namespace pprnet::cluster
