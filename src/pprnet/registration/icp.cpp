#include "pprnet/registration/icp.h"

#include "pprnet/core/error.h"
#include "pprnet/core/parallel.h"
#include "pprnet/geometry/mesh_sampling.h"

#include <nanoflann.hpp>

#include <Eigen/Cholesky>

#include <algorithm>
#include <cmath>
#include <string>

namespace pprnet::registration {

struct IcpModel::Impl {
  std::vector<Vec3> points, normals;
  double radius = 0;
  double spacing = 0;
  // nanoflann dataset adaptor interface.
  size_t kdtree_get_point_count() const { return points.size(); }
  double kdtree_get_pt(size_t i, size_t d) const { return points[i][static_cast<int>(d)]; }
  template <class BBox>
  bool kdtree_get_bbox(BBox&) const {
    return false;
  }
  using Tree = nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<double, Impl>, Impl,
                                                   3, uint32_t>;
  std::unique_ptr<Tree> tree;
};

IcpModel::IcpModel(std::vector<Vec3> points, std::vector<Vec3> normals)
    : impl_(std::make_unique<Impl>()) {
  PPRNET_CHECK(!points.empty(), "IcpModel: no model points");
  PPRNET_CHECK(points.size() == normals.size(), "IcpModel: {} points but {} normals", points.size(),
               normals.size());
  PPRNET_CHECK(points.size() < (size_t{1} << 31), "IcpModel: too many points ({})", points.size());
  for (size_t i = 0; i < points.size(); ++i) {
    PPRNET_CHECK(points[i].allFinite(), "IcpModel: point {} is not finite", i);
    PPRNET_CHECK(normals[i].allFinite() && std::abs(normals[i].norm() - 1.0) < 1e-3,
                 "IcpModel: normal {} is not a unit vector (norm {})", i, normals[i].norm());
    impl_->radius = std::max(impl_->radius, points[i].norm());
  }
  impl_->points = std::move(points);
  impl_->normals = std::move(normals);
  impl_->tree =
      std::make_unique<Impl::Tree>(3, *impl_, nanoflann::KDTreeSingleIndexAdaptorParams(10));
  impl_->tree->buildIndex();
  // Sample spacing: mean distance of a sample to its nearest other sample.
  if (impl_->points.size() > 1) {
    double sum = 0;
    for (const Vec3& p : impl_->points) {
      uint32_t idx[2];
      double d2[2];
      const size_t k = nearest(p, 2, idx, d2);
      sum += k > 1 ? std::sqrt(d2[1]) : 0.0;
    }
    impl_->spacing = sum / static_cast<double>(impl_->points.size());
  }
}

IcpModel IcpModel::from_mesh(const TriangleMesh& mesh, size_t num_samples, uint64_t seed) {
  PPRNET_CHECK(num_samples > 0, "IcpModel::from_mesh: num_samples must be > 0");
  SurfaceSamples s = sample_surface(mesh, num_samples, seed);
  return IcpModel(std::move(s.points), std::move(s.normals));
}

IcpModel::IcpModel(IcpModel&&) noexcept = default;
IcpModel& IcpModel::operator=(IcpModel&&) noexcept = default;
IcpModel::~IcpModel() = default;

const std::vector<Vec3>& IcpModel::points() const { return impl_->points; }
const std::vector<Vec3>& IcpModel::normals() const { return impl_->normals; }
double IcpModel::radius() const { return impl_->radius; }
double IcpModel::spacing() const { return impl_->spacing; }

size_t IcpModel::nearest(const Vec3& q, size_t k, uint32_t* idx, double* d2) const {
  nanoflann::KNNResultSet<double, uint32_t> rs(k);
  rs.init(idx, d2);
  const double qq[3] = {q.x(), q.y(), q.z()};
  impl_->tree->findNeighbors(rs, qq, nanoflann::SearchParams());
  return rs.size();
}

namespace {

void check_options(const IcpOptions& o) {
  PPRNET_CHECK(o.max_iterations >= 0, "IcpOptions.max_iterations must be >= 0, got {}",
               o.max_iterations);
  PPRNET_CHECK(o.max_correspondence_distance > 0,
               "IcpOptions.max_correspondence_distance must be > 0 m, got {}",
               o.max_correspondence_distance);
  PPRNET_CHECK(o.min_correspondence_distance > 0 &&
                   o.min_correspondence_distance <= o.max_correspondence_distance,
               "IcpOptions.min_correspondence_distance must be in (0, max_correspondence_distance "
               "= {}], got {}",
               o.max_correspondence_distance, o.min_correspondence_distance);
  PPRNET_CHECK(o.gate_rmse_factor > 0, "IcpOptions.gate_rmse_factor must be > 0, got {}",
               o.gate_rmse_factor);
  PPRNET_CHECK(o.trim_fraction > 0 && o.trim_fraction <= 1,
               "IcpOptions.trim_fraction must be in (0, 1], got {}", o.trim_fraction);
  PPRNET_CHECK(o.inlier_distance > 0, "IcpOptions.inlier_distance must be > 0 m, got {}",
               o.inlier_distance);
  PPRNET_CHECK(o.min_correspondences >= 6, "IcpOptions.min_correspondences must be >= 6, got {}",
               o.min_correspondences);
  PPRNET_CHECK(o.max_points >= 0, "IcpOptions.max_points must be >= 0, got {}", o.max_points);
  PPRNET_CHECK(o.camera_position.allFinite(), "IcpOptions.camera_position is not finite");
}

struct Pair {
  Vec3 q, m, n;  // scene point in object frame, model point, model normal
  double d = 0;  // |q − m|
  double r = 0;  // n·(q − m), point-to-plane residual
};

// Nearest admissible model sample of q; false when none.
bool correspond(const IcpModel& model, const Vec3& q, bool facing, const Vec3& cam_obj, Pair& p) {
  uint32_t idx[4];
  double d2[4];
  const size_t k = model.nearest(q, facing ? 4 : 1, idx, d2);
  for (size_t j = 0; j < k; ++j) {
    const Vec3& m = model.points()[idx[j]];
    const Vec3& n = model.normals()[idx[j]];
    if (facing && n.dot(cam_obj - m) <= 0) continue;
    p.q = q;
    p.m = m;
    p.n = n;
    p.d = std::sqrt(d2[j]);
    p.r = n.dot(q - m);
    return true;
  }
  return false;
}

// All pairs within `gate` (scene points mapped by U = T⁻¹): point-to-plane
// residual |r| <= gate and distance d <= gate + `slack` (the nearest sample
// may lie up to about one sample spacing beside the true closest point).
void collect(const IcpModel& model, const PointSet& scene, const Pose& U, double gate,
             double slack, const IcpOptions& o, std::vector<Pair>& pairs) {
  const int64_t n = static_cast<int64_t>(scene.size());
  std::vector<Pair> all(scene.size());
  std::vector<char> ok(scene.size(), 0);
  const Vec3 cam = U * o.camera_position;
  // Serial on purpose: one instance is ~1e3 points (too little work to
  // share); callers refine several instances in parallel.
  for (int64_t i = 0; i < n; ++i) {
    Pair p;
    if (correspond(model, U * scene[i].cast<double>(), o.camera_facing_only, cam, p) && std::abs(p.r) <= gate &&
        p.d <= gate + slack) {
      all[i] = p;
      ok[i] = 1;
    }
  }
  pairs.clear();
  for (int64_t i = 0; i < n; ++i)
    if (ok[i]) pairs.push_back(all[i]);
}

// Mean over the scene points of min(r², τ²) / τ²: an inlier costs its
// squared residual in units of τ, any other point 1.
double truncated_cost(const std::vector<Pair>& pairs, size_t n, double tau) {
  if (n == 0) return 0.0;
  double s = static_cast<double>(n - pairs.size());
  for (const Pair& p : pairs) s += std::min(1.0, (p.r * p.r) / (tau * tau));
  return s / static_cast<double>(n);
}

}  // namespace

IcpResult refine_pose(const IcpModel& model, const PointSet& scene, const Pose& T0,
                      const IcpOptions& o) {
  check_options(o);
  PPRNET_CHECK(is_rotation(T0.R, 1e-4) && T0.t.allFinite(),
               "refine_pose: the initial pose is not a rigid transform");
  for (size_t i = 0; i < scene.size(); ++i)
    PPRNET_CHECK(scene[i].allFinite(), "refine_pose: scene point {} is not finite", i);
  IcpResult res;
  res.pose = T0;
  Pose U = T0.inverse();  // scene -> object
  double gate = o.max_correspondence_distance;
  const double slack = 1.5 * model.spacing();
  std::vector<Pair> pairs;
  if (!scene.empty()) {  // the initial pose's quality, for callers that compare
    collect(model, scene, U, o.inlier_distance, slack, o, pairs);
    res.initial_num_inliers = static_cast<int64_t>(pairs.size());
    res.initial_fitness = static_cast<double>(pairs.size()) / static_cast<double>(scene.size());
    res.initial_cost = truncated_cost(pairs, scene.size(), o.inlier_distance);
  }
  for (int it = 0; it < o.max_iterations && !scene.empty(); ++it) {
    collect(model, scene, U, gate, slack, o, pairs);
    if (o.trim_fraction < 1 && !pairs.empty()) {
      const size_t keep = std::max<size_t>(
          1, static_cast<size_t>(std::ceil(o.trim_fraction * static_cast<double>(pairs.size()))));
      std::nth_element(pairs.begin(), pairs.begin() + static_cast<std::ptrdiff_t>(keep - 1),
                       pairs.end(),
                       [](const Pair& a, const Pair& b) { return std::abs(a.r) < std::abs(b.r); });
      pairs.resize(keep);
    }
    if (static_cast<int>(pairs.size()) < o.min_correspondences) break;
    Eigen::Matrix<double, 6, 6> H = Eigen::Matrix<double, 6, 6>::Zero();
    Eigen::Matrix<double, 6, 1> b = Eigen::Matrix<double, 6, 1>::Zero();
    double sum_r2 = 0;
    for (const Pair& p : pairs) {
      const double r = p.r;
      const double u = r / gate;
      const double w = std::abs(u) < 1 ? (1 - u * u) * (1 - u * u) : 0.0;  // Tukey biweight
      sum_r2 += r * r;
      if (w <= 0) continue;
      Eigen::Matrix<double, 6, 1> J;
      J.head<3>() = p.q.cross(p.n);
      J.tail<3>() = p.n;
      H.noalias() += w * J * J.transpose();
      b.noalias() -= w * r * J;
    }
    // Light Levenberg damping keeps weakly constrained directions (a flat
    // patch seen alone) from jumping.
    H.diagonal().array() += 1e-9 + 1e-6 * H.trace() / 6.0;
    const Eigen::Matrix<double, 6, 1> xi = H.ldlt().solve(b);
    if (!xi.allFinite()) break;
    const Vec3 w = xi.head<3>(), v = xi.tail<3>();
    const double ang = w.norm();
    const Mat3 dR = ang > 0 ? axis_angle(w / ang, ang) : Mat3::Identity();
    U = Pose{dR, v} * U;
    U.R = project_to_rotation(U.R);
    res.iterations = it + 1;
    const double rmse = std::sqrt(sum_r2 / static_cast<double>(pairs.size()));
    gate = std::clamp(o.gate_rmse_factor * rmse, o.min_correspondence_distance, gate);
    if (v.norm() < o.translation_tolerance && ang < o.rotation_tolerance) {
      res.converged = true;
      break;
    }
  }
  res.pose = U.inverse();
  res.final_gate = gate;
  // Quality at the fixed inlier distance.
  if (!scene.empty()) {
    collect(model, scene, U, o.inlier_distance, slack, o, pairs);
    double s = 0;
    for (const Pair& p : pairs) s += p.r * p.r;
    res.num_inliers = static_cast<int64_t>(pairs.size());
    res.fitness = static_cast<double>(pairs.size()) / static_cast<double>(scene.size());
    res.inlier_rmse = pairs.empty() ? 0.0 : std::sqrt(s / static_cast<double>(pairs.size()));
    res.cost = truncated_cost(pairs, scene.size(), o.inlier_distance);
  }
  return res;
}

namespace {

void check_poses(const std::vector<Pose>& poses, const char* where) {
  for (size_t k = 0; k < poses.size(); ++k)
    PPRNET_CHECK(is_rotation(poses[k].R, 1e-4) && poses[k].t.allFinite(),
                 "{}: initial pose {} is not a rigid transform", where, k);
}

// At most `max_points` of `scene` (every k-th, deterministic; 0 = all).
PointSet thin_evenly(const PointSet& scene, int64_t max_points) {
  if (max_points <= 0 || static_cast<int64_t>(scene.size()) <= max_points) return scene;
  const double step = static_cast<double>(scene.size()) / static_cast<double>(max_points);
  PointSet thin;
  thin.reserve(static_cast<size_t>(max_points));
  for (int64_t i = 0; i < max_points; ++i)
    thin.push_back(scene[static_cast<size_t>(static_cast<double>(i) * step)]);
  return thin;
}

// An instance's neighbourhood: the points within `radius` of `centre`,
// thinned to at most `max_points`.
PointSet instance_crop(const PointSet& all, const Vec3& centre, double radius, int64_t max_points) {
  return thin_evenly(crop_sphere(all, centre, radius), max_points);
}

}  // namespace

std::vector<IcpResult> refine_poses(const IcpModel& model, const PointSet& all,
                                    const std::vector<Pose>& poses, const IcpOptions& o,
                                    double crop_radius) {
  check_options(o);
  check_poses(poses, "refine_poses");
  const double radius = crop_radius > 0 ? crop_radius : 1.2 * model.radius();
  std::vector<IcpResult> out(poses.size());
  parallel_for(
      static_cast<int64_t>(poses.size()),
      [&](int64_t k) {
        out[k] = refine_pose(model, instance_crop(all, poses[k].t, radius, o.max_points), poses[k], o);
      },
      "refine_poses: instance");
  return out;
}

const std::vector<Mat3>& icp_start_turns() {
  static const std::vector<Mat3> t = {
      axis_angle(Vec3::UnitX(), 0.5 * M_PI), axis_angle(Vec3::UnitX(), -0.5 * M_PI),
      axis_angle(Vec3::UnitY(), 0.5 * M_PI), axis_angle(Vec3::UnitY(), -0.5 * M_PI),
      axis_angle(Vec3::UnitX(), M_PI),       axis_angle(Vec3::UnitY(), M_PI)};
  return t;
}

namespace {

// The lowest-cost refinement of `pose` and its `starts` − 1 turned copies
// on one crop (refine_poses_multistart).
IcpResult refine_from_starts(const IcpModel& model, const PointSet& scene, const Pose& pose,
                             const IcpOptions& o, int starts, double margin) {
  const auto& turns = icp_start_turns();
  IcpResult best = refine_pose(model, scene, pose, o);
  const IcpResult own = best;
  for (int j = 0; j + 1 < starts; ++j) {
    IcpResult r = refine_pose(model, scene, Pose{pose.R * turns[static_cast<size_t>(j)], pose.t}, o);
    if (r.cost < own.cost - margin && r.cost < best.cost) {
      r.initial_fitness = own.initial_fitness;  // the given pose's, for the caller's rule
      r.initial_num_inliers = own.initial_num_inliers;
      r.initial_cost = own.initial_cost;
      best = r;
    }
  }
  return best;
}

void check_starts(int starts, double margin, const char* what) {
  PPRNET_CHECK(starts >= 1 && starts <= kMaxIcpStarts, "{}: starts must be in [1, {}], got {}", what,
               kMaxIcpStarts, starts);
  PPRNET_CHECK(margin >= 0 && margin <= 1, "{}: margin must be in [0, 1], got {}", what, margin);
}

}  // namespace

std::vector<IcpResult> refine_poses_multistart(const IcpModel& model, const PointSet& all,
                                               const std::vector<Pose>& poses, const IcpOptions& o,
                                               int starts, double margin, double crop_radius) {
  check_starts(starts, margin, "refine_poses_multistart");
  if (starts == 1) return refine_poses(model, all, poses, o, crop_radius);
  check_options(o);
  check_poses(poses, "refine_poses_multistart");
  const double radius = crop_radius > 0 ? crop_radius : 1.2 * model.radius();
  std::vector<IcpResult> out(poses.size());
  parallel_for(
      static_cast<int64_t>(poses.size()),
      [&](int64_t k) {
        // One crop for every start: all share the given pose's centre.
        out[k] = refine_from_starts(model, instance_crop(all, poses[k].t, radius, o.max_points),
                                    poses[k], o, starts, margin);
      },
      "refine_poses_multistart: instance");
  return out;
}

std::vector<IcpResult> refine_poses_on_crops(const IcpModel& model,
                                             const std::vector<PointSet>& crops,
                                             const std::vector<Pose>& poses, const IcpOptions& o,
                                             int starts, double margin) {
  check_starts(starts, margin, "refine_poses_on_crops");
  check_options(o);
  check_poses(poses, "refine_poses_on_crops");
  PPRNET_CHECK(crops.size() == poses.size(), "refine_poses_on_crops: {} crops for {} poses",
               crops.size(), poses.size());
  std::vector<IcpResult> out(poses.size());
  parallel_for(
      static_cast<int64_t>(poses.size()),
      [&](int64_t k) {
        const PointSet& c = crops[static_cast<size_t>(k)];
        out[k] = refine_from_starts(model, thin_evenly(c, o.max_points), poses[k], o, starts, margin);
      },
      "refine_poses_on_crops: instance");
  return out;
}

PointSet crop_sphere(const PointSet& scene, const Vec3& centre, double radius) {
  PPRNET_CHECK(radius > 0 && centre.allFinite(), "crop_sphere: radius must be > 0 m, got {}",
               radius);
  PointSet out;
  const double r2 = radius * radius;
  for (const Vec3f& q : scene) {
    const Vec3 p = q.cast<double>();
    if (p.allFinite() && (p - centre).squaredNorm() <= r2) out.push_back(q);
  }
  return out;
}

}  // namespace pprnet::registration
