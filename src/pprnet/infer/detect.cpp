#include "pprnet/infer/detect.h"

#include "pprnet/cluster/mean_shift.h"
#include "pprnet/core/error.h"
#include "pprnet/core/stopwatch.h"
#include "pprnet/geometry/mesh_properties.h"
#include "pprnet/infer/free_space.h"
#include "pprnet/io/json_io.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <optional>

namespace pprnet::infer {

cluster::ClassSymmetry class_symmetry_from_poseutils(const PoseUtils& pu) {
  cluster::ClassSymmetry s;
  if (pu.type == PoseUtils::Type::Revolution) {
    s.symmetry = Symmetry::revolution(Vec3::UnitZ(), pu.rotoreflection);
    s.Lambda = Mat3::Identity();
  } else {
    PPRNET_CHECK(!pu.G.empty(), "poseutils: the symmetry group G is empty");
    s.symmetry = pu.G.size() == 1 ? Symmetry::none() : Symmetry::from_list(pu.G, 1e-4);
    s.Lambda = pu.Lambda;
  }
  return s;
}

ClassInfo ClassInfo::make(std::string name, const PoseUtils& pu, TriangleMesh mesh) {
  ClassInfo c;
  c.name = std::move(name);
  c.poseutils = pu;
  try {
    c.symmetry = class_symmetry_from_poseutils(pu);
  } catch (const Error& e) {
    fail("class '{}': {}", c.name, e.what());
  }
  c.mesh = std::move(mesh);
  if (c.has_mesh()) {
    c.diameter = compute_surface_properties(c.mesh).diameter;
    c.icp_model = std::make_shared<const registration::IcpModel>(
        registration::IcpModel::from_mesh(c.mesh));
    c.pick_shape = std::make_shared<const grasp::PartShape>(grasp::PartShape::from_mesh(c.mesh));
  } else {
    PPRNET_CHECK(pu.distance_threshold > 0 && std::isfinite(pu.distance_threshold),
                 "class '{}': no mesh and poseutils distance_threshold {} is not > 0: cannot "
                 "derive the object's diameter",
                 c.name, pu.distance_threshold);
    c.diameter = 10.0 * pu.distance_threshold;
  }
  return c;
}

const char* to_string(IcpAccept a) { return a == IcpAccept::kCost ? "cost" : "inliers"; }
const char* to_string(IcpCrop c) { return c == IcpCrop::kSphere ? "sphere" : "members"; }

namespace {

constexpr std::array kIcpAccepts{IcpAccept::kInliers, IcpAccept::kCost};
constexpr std::array kIcpCrops{IcpCrop::kMembers, IcpCrop::kSphere};

template <class E, size_t N>
std::vector<std::string> names_of(const std::array<E, N>& all) {
  std::vector<std::string> n;
  for (E e : all) n.emplace_back(to_string(e));
  return n;
}

template <class E, size_t N>
std::optional<E> find_named(const std::array<E, N>& all, const std::string& name) {
  for (E e : all)
    if (name == to_string(e)) return e;
  return std::nullopt;
}

}  // namespace

const std::vector<std::string>& icp_accept_names() {
  static const std::vector<std::string> n = names_of(kIcpAccepts);
  return n;
}

std::optional<IcpAccept> find_icp_accept(const std::string& name) {
  return find_named(kIcpAccepts, name);
}

const std::vector<std::string>& icp_crop_names() {
  static const std::vector<std::string> n = names_of(kIcpCrops);
  return n;
}

std::optional<IcpCrop> find_icp_crop(const std::string& name) { return find_named(kIcpCrops, name); }

/// A detection's own points for ICP: its members' points, each distinct
/// point once (test-time passes draw a point more than once).
PointSet member_points(const Detection& d, const PointSet& points) {
  PointSet seg;
  seg.reserve(d.members.size());
  for (int64_t i : d.members) seg.push_back(points[static_cast<size_t>(i)]);
  auto less = [](const Vec3f& a, const Vec3f& b) {
    return a.x() != b.x() ? a.x() < b.x() : a.y() != b.y() ? a.y() < b.y() : a.z() < b.z();
  };
  std::sort(seg.begin(), seg.end(), less);
  seg.erase(std::unique(seg.begin(), seg.end()), seg.end());
  return seg;
}

void PredictOptions::validate() const {
  PPRNET_CHECK(std::isfinite(visibility_threshold),
               "PredictOptions.visibility_threshold {} is not finite", visibility_threshold);
  PPRNET_CHECK(bandwidth >= 0 && std::isfinite(bandwidth),
               "PredictOptions.bandwidth must be >= 0 metres (0 = from the diameter), got {}",
               bandwidth);
  PPRNET_CHECK(bandwidth_factor > 0 && std::isfinite(bandwidth_factor),
               "PredictOptions.bandwidth_factor must be > 0, got {}", bandwidth_factor);
  PPRNET_CHECK(min_bin_freq >= 1, "PredictOptions.min_bin_freq must be >= 1, got {}", min_bin_freq);
  PPRNET_CHECK(min_members >= 1, "PredictOptions.min_members must be >= 1, got {}", min_members);
  PPRNET_CHECK(num_points >= 0, "PredictOptions.num_points must be >= 0, got {}", num_points);
  PPRNET_CHECK(network_passes >= 1 && network_passes <= 64,
               "PredictOptions.network_passes must be in [1, 64], got {}", network_passes);
  PPRNET_CHECK(tiles >= 1 && tiles <= 8, "PredictOptions.tiles must be in [1, 8], got {}", tiles);
  PPRNET_CHECK(network_passes * tiles * tiles <= kMaxNetworkSamples,
               "PredictOptions: {} passes x {} x {} tiles = {} network samples per scene; at most "
               "{} (fewer passes or tiles)",
               network_passes, tiles, tiles, network_passes * tiles * tiles, kMaxNetworkSamples);
  PPRNET_CHECK(std::isfinite(tile_margin) && tile_margin >= 0,
               "PredictOptions.tile_margin must be >= 0 metres (0 = half the diameter), got {}",
               tile_margin);
  PPRNET_CHECK(icp_starts >= 1 && icp_starts <= kMaxIcpStarts,
               "PredictOptions.icp_starts must be in [1, {}], got {}", kMaxIcpStarts, icp_starts);
  PPRNET_CHECK(icp_options.inlier_distance > 0 && icp_options.min_correspondence_distance > 0 &&
                   icp_options.min_correspondence_distance <= icp_options.max_correspondence_distance,
               "PredictOptions.icp_options: need inlier distance > 0 and 0 < minimum gate <= "
               "maximum gate, got {} / {} / {} m",
               icp_options.inlier_distance, icp_options.min_correspondence_distance,
               icp_options.max_correspondence_distance);
  PPRNET_CHECK(icp_start_margin >= 0 && icp_start_margin <= 1,
               "PredictOptions.icp_start_margin must be in [0, 1], got {}", icp_start_margin);
  PPRNET_CHECK(icp_min_fitness >= 0 && icp_min_fitness <= 1,
               "PredictOptions.icp_min_fitness must be in [0, 1], got {}", icp_min_fitness);
  PPRNET_CHECK(rotation_trim > 0 && rotation_trim <= 1,
               "PredictOptions.rotation_trim must be in (0, 1], got {}", rotation_trim);
  PPRNET_CHECK(std::isfinite(min_confidence) && min_confidence >= 0 && min_confidence <= 1,
               "PredictOptions.min_confidence must be in [0, 1], got {}", min_confidence);
  PPRNET_CHECK(confidence_fraction > 0 && confidence_fraction <= 1,
               "PredictOptions.confidence_fraction must be in (0, 1], got {}",
               confidence_fraction);
  PPRNET_CHECK(std::isfinite(icp_free_space_tolerance) && icp_free_space_tolerance >= 0,
               "PredictOptions.icp_free_space_tolerance must be finite and >= 0, got {}",
               icp_free_space_tolerance);
  PPRNET_CHECK(std::isfinite(icp_max_free_space_increase) && icp_max_free_space_increase >= 0,
               "PredictOptions.icp_max_free_space_increase must be finite and >= 0, got {}",
               icp_max_free_space_increase);
}

nlohmann::json PredictTimings::to_json() const {
  return {{"preprocess_ms", preprocess_ms}, {"network_ms", network_ms}, {"cluster_ms", cluster_ms},
          {"averaging_ms", averaging_ms},   {"refine_ms", refine_ms},   {"pick_ms", pick_ms},
          {"end_to_end_ms", end_to_end_ms}};
}

cluster::ClusterOptions PredictOptions::cluster_options() const {
  cluster::ClusterOptions c;
  c.visibility_threshold = visibility_threshold;
  c.mean_shift.min_bin_freq = min_bin_freq;
  c.min_members = min_members;
  c.weight_by_visibility = rotation_visibility_weights;
  c.rotation.trim_fraction = rotation_trim;
  c.confidence_fraction = confidence_fraction;
  c.min_confidence = min_confidence;
  c.score = score;
  return c;
}

namespace {

// --- the stages of detect_instances (detect.h), one options struct each ---

/// The classes as the instance stage sees them, with the mean-shift
/// bandwidth per class: options.bandwidth, or from the class diameter.
std::vector<cluster::ClassSymmetry> cluster_classes(const std::vector<ClassInfo>& classes,
                                                    const PredictOptions& o) {
  std::vector<cluster::ClassSymmetry> out;
  for (const auto& c : classes) {
    cluster::ClassSymmetry s = c.symmetry;
    s.bandwidth = o.bandwidth > 0 ? o.bandwidth
                                  : cluster::bandwidth_for_diameter(c.diameter, o.bandwidth_factor);
    s.diameter = c.diameter;
    out.push_back(s);
  }
  return out;
}

std::vector<Detection> to_detections(const std::vector<cluster::Instance>& instances,
                                     const std::vector<ClassInfo>& classes) {
  std::vector<Detection> dets(instances.size());
  for (size_t k = 0; k < instances.size(); ++k) {
    const cluster::Instance& in = instances[k];
    Detection& d = dets[k];
    d.class_id = in.class_id;
    d.class_name = classes[static_cast<size_t>(in.class_id)].name;
    d.members = in.members;
    d.num_points = in.num_members;
    d.centre_spread = in.centre_spread;
    d.rotation_spread = in.rotation_spread;
    d.T_cam_obj = in.pose;
    d.visibility = in.mean_visibility;
    d.score = in.score;
  }
  return dets;
}

/// ICP of every detection against its members' points (`members_points`:
/// the network's points) or the observed points around it (`scene`; camera
/// frame), per class; a refined pose replaces the clustered one only when it fits
/// (fitness, inliers) and passes the free-space check.
void refine_detections(std::vector<Detection>& dets, const std::vector<ClassInfo>& classes,
                       const Camera& camera, const PredictOptions& o, const PointSet& scene,
                       const PointSet* members_points) {
  std::optional<ObservedDepth> observed;
  if (o.icp_free_space_check) observed.emplace(camera, scene);
  for (size_t c = 0; c < classes.size(); ++c) {
    std::vector<size_t> which;
    std::vector<Pose> init;
    for (size_t k = 0; k < dets.size(); ++k)
      if (dets[k].class_id == static_cast<int>(c)) {
        which.push_back(k);
        init.push_back(dets[k].T_cam_obj);
      }
    if (which.empty()) continue;
    std::optional<registration::IcpModel> built;
    if (!classes[c].icp_model) built.emplace(registration::IcpModel::from_mesh(classes[c].mesh));
    const registration::IcpModel& model = built ? *built : *classes[c].icp_model;
    registration::IcpOptions io = o.icp_options;
    io.camera_position = Vec3::Zero();  // camera frame
    std::vector<registration::IcpResult> rs;
    if (o.icp_crop == IcpCrop::kMembers) {
      PPRNET_CHECK(members_points != nullptr,
                   "ICP on the members' points (icp_crop members) needs the network's points: "
                   "set PointPredictions::points, or use icp_crop sphere");
      std::vector<PointSet> crops;
      crops.reserve(which.size());
      for (size_t k : which) crops.push_back(member_points(dets[k], *members_points));
      rs = registration::refine_poses_on_crops(model, crops, init, io, o.icp_starts,
                                               o.icp_start_margin);
    } else {
      rs = registration::refine_poses_multistart(model, scene, init, io, o.icp_starts,
                                                 o.icp_start_margin);
    }
    for (size_t k = 0; k < which.size(); ++k) {
      Detection& d = dets[which[k]];
      d.icp_fitness = rs[k].fitness;
      d.icp_rmse = rs[k].inlier_rmse;
      // Kept only when it fits at all and at least as well as the network's
      // pose: on thin stacked parts (washers) ICP can slide onto the
      // neighbour below, which fits worse than where it started ...
      bool keep = rs[k].fitness >= o.icp_min_fitness &&
                  (o.icp_accept == IcpAccept::kCost
                       ? rs[k].cost <= rs[k].initial_cost
                       : rs[k].num_inliers >= rs[k].initial_num_inliers);
      // ... or onto a coplanar neighbour, which fits as well; then part of
      // the moved part hangs where the camera saw through (its hole, past
      // its rim).
      if (keep && observed) {
        d.free_space_initial =
            free_space_violations(model, d.T_cam_obj, *observed, o.icp_free_space_tolerance)
                .fraction();
        d.free_space_refined =
            free_space_violations(model, rs[k].pose, *observed, o.icp_free_space_tolerance)
                .fraction();
        keep = d.free_space_refined <= d.free_space_initial + o.icp_max_free_space_increase;
      }
      if (keep) {
        d.T_cam_obj = rs[k].pose;
        d.refined = true;
      }
    }
  }
}

/// The pick order in the world frame (grasp/pick_order.h).
void plan_picks(std::vector<Detection>& dets, const std::vector<ClassInfo>& classes,
                const Camera& camera, const PredictOptions& o) {
  std::vector<grasp::PartShape> shapes;
  for (const auto& c : classes) {
    if (c.pick_shape) {
      shapes.push_back(*c.pick_shape);
    } else if (c.has_mesh()) {
      shapes.push_back(grasp::PartShape::from_mesh(c.mesh));
    } else {
      grasp::PartShape s;
      s.radius = 0.5 * c.diameter;
      shapes.push_back(s);
    }
  }
  std::vector<grasp::PickDetection> pd(dets.size());
  for (size_t k = 0; k < dets.size(); ++k) {
    pd[k].T_world_obj = dets[k].T_world_obj;
    pd[k].class_id = dets[k].class_id;
    pd[k].visibility = std::clamp(dets[k].visibility, 0.0, 1.0);
  }
  grasp::PickOptions po = o.pick;
  if (o.approach_along_view) po.approach_direction = camera.T_world_cam.R * Vec3::UnitZ();
  const auto plan = grasp::plan_pick_order(pd, shapes, o.use_tote ? &o.tote : nullptr, po);
  for (const auto& dec : plan) {
    Detection& d = dets[dec.detection];
    d.pick_rank = dec.rank;
    d.pick_score = dec.score;
    d.pick_feasible = dec.feasible;
    d.pick_reason = dec.reason;
  }
}

}  // namespace

PredictResult detect_instances(const cluster::PointPredictions& p,
                               const std::vector<ClassInfo>& classes, const Camera& camera,
                               const PredictOptions& o, const PointSet* icp_scene) {
  const Stopwatch all;
  o.validate();
  PPRNET_CHECK(!classes.empty(), "detect_instances: no classes given");
  const int64_t n = p.num_points;
  PPRNET_CHECK(n >= 0, "detect_instances: negative num_points {}", n);
  if (o.icp)
    for (const auto& c : classes)
      PPRNET_CHECK(c.has_mesh(), "ICP refinement needs the mesh of class '{}' (none loaded)",
                   c.name);
  PredictResult res;
  res.camera = camera;
  if (p.points) {
    PPRNET_CHECK(static_cast<int64_t>(p.points->size()) == n,
                 "detect_instances: {} points for {} predictions", p.points->size(), n);
    res.points = *p.points;
  }
  if (o.keep_votes && n > 0) {
    PPRNET_CHECK(p.centres && p.rotations && p.visibility,
                 "detect_instances: keep_votes needs the centres, rotations and visibilities");
    const auto un = static_cast<size_t>(n);
    res.votes.centres.assign(p.centres, p.centres + 3 * un);
    res.votes.rotations.assign(p.rotations, p.rotations + 9 * un);
    res.votes.visibility.assign(p.visibility, p.visibility + un);
    if (p.classes) {
      res.votes.classes.resize(un);
      for (size_t i = 0; i < un; ++i) res.votes.classes[i] = static_cast<int32_t>(p.classes[i]);
    }
    if (p.confidence) res.votes.confidence.assign(p.confidence, p.confidence + un);
  }
  const cluster::ClusterOptions co = o.cluster_options();
  const std::vector<cluster::ClassSymmetry> syms = cluster_classes(classes, o);

  // modes → averaging (and order) → refinement → world poses → pick order
  const auto modes =
      timed_ms(res.timings.cluster_ms, [&] { return cluster::find_modes(p, co, syms); });
  std::vector<Detection> dets = timed_ms(res.timings.averaging_ms, [&] {
    return to_detections(cluster::average_modes(p, modes, syms, co), classes);
  });
  if (o.icp && !dets.empty()) {
    const PointSet* scene = icp_scene ? icp_scene : p.points;
    PPRNET_CHECK(scene != nullptr, "ICP refinement needs the observed points");
    timed_ms(res.timings.refine_ms, [&] { refine_detections(dets, classes, camera, o, *scene, p.points); });
  }
  for (auto& d : dets) d.T_world_obj = camera.T_world_cam * d.T_cam_obj;
  if (o.pick_order && !dets.empty())
    timed_ms(res.timings.pick_ms, [&] { plan_picks(dets, classes, camera, o); });

  res.point_detection.assign(static_cast<size_t>(n), -1);
  for (size_t k = 0; k < dets.size(); ++k)
    for (int64_t i : dets[k].members) res.point_detection[i] = static_cast<int32_t>(k);
  res.detections = std::move(dets);
  res.timings.end_to_end_ms = all.ms();
  return res;
}

std::vector<ScoredPose> to_result_entries(const PredictResult& r) {
  std::vector<ScoredPose> out;
  out.reserve(r.detections.size());
  for (const auto& d : r.detections) {
    ScoredPose e;
    e.T_world_obj = d.T_world_obj;
    e.score = d.score;
    e.class_id = d.class_id;
    e.extra["class_name"] = d.class_name;
    e.extra["num_points"] = d.num_points;
    e.extra["visibility"] = d.visibility;
    e.extra["centre_spread"] = d.centre_spread;
    e.extra["rotation_spread"] = d.rotation_spread;
    e.extra["R_cam"] = io::to_json(d.T_cam_obj.R);
    e.extra["t_cam"] = io::to_json(d.T_cam_obj.t);
    e.extra["pick_rank"] = d.pick_rank;
    if (d.pick_rank >= 0) {
      e.extra["pick_score"] = d.pick_score;
      e.extra["pick_feasible"] = d.pick_feasible;
      e.extra["pick_reason"] = d.pick_reason;
    }
    e.extra["refined"] = d.refined;
    if (d.icp_fitness > 0 || d.refined) {
      e.extra["icp_fitness"] = d.icp_fitness;
      e.extra["icp_rmse"] = d.icp_rmse;
    }
    if (d.free_space_initial >= 0) {
      e.extra["free_space_initial"] = d.free_space_initial;
      e.extra["free_space_refined"] = d.free_space_refined;
    }
    out.push_back(std::move(e));
  }
  return out;
}

nlohmann::json result_to_json(const PredictResult& r) {
  return {{"detections", io::results_to_json(to_result_entries(r))},
          {"timings_ms", r.timings.to_json()},
          {"num_points", static_cast<int64_t>(r.points.size())},
          {"cloud_points", r.cloud_points},
          {"dropped_non_finite", r.dropped_non_finite},
          {"frame", "R, t: object to world; R_cam, t_cam: object to camera; metres"}};
}

}  // namespace pprnet::infer
