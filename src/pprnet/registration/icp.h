// pprnet/registration/icp.h — refining one detected pose against the
// object's surface: robust point-to-plane ICP.
//
// Usage:
//   auto model = pprnet::registration::IcpModel::from_mesh(mesh);      // once per object
//   auto scene = pprnet::registration::crop_sphere(cloud, n, inst.pose.t, 1.2 * model.radius());
//   auto r = pprnet::registration::refine_pose(model, scene, inst.pose);  // T_cam_obj in, out
//   if (r.fitness > 0.5) inst.pose = r.pose;
//
// Frames: the model lives in the object frame; scene points in the frame of
// the pose (camera or world), metres; the pose maps object to scene frame
// (x_scene = R x_obj + t).
//
// Method (each iteration):
//  1. Every scene point s is mapped into the object frame (q = T⁻¹ s) and
//     paired with its nearest model sample m (k-d tree, nanoflann, built
//     once); with `camera_facing_only`, the nearest of the 4 nearest whose
//     normal faces the camera (n·(c − m) > 0, c = camera in object frame).
//  2. A pair is kept when its point-to-plane residual r = n·(q − m) is
//     within the gate and its distance |q − m| within the gate plus 1.5 ×
//     the model's sample spacing (the nearest sample may sit beside the true
//     closest surface point); optionally only the `trim_fraction` pairs of
//     smallest |r| are kept. Each pair gets the Tukey biweight of r with
//     scale = the gate.
//  3. One Gauss–Newton step of Σ w (n·(q − m))² over a small twist applied
//     to the scene side (q → q + ω×q + v), solved as 6×6 normal equations.
//  4. The gate shrinks: gate ← clamp(gate_rmse_factor × RMSE of the pairs'
//     residuals, min_correspondence_distance, gate). It starts at
//     max_correspondence_distance, so neighbouring parts and background
//     beyond it never pull the pose.
//  Stops when the step is below both tolerances (converged) or after
//  max_iterations. Quality is then measured at the fixed `inlier_distance`.
#pragma once

#include "pprnet/geometry/mesh.h"
#include "pprnet/geometry/types.h"

#include <cstdint>
#include <memory>
#include <vector>

namespace pprnet::registration {

/// The object's surface for ICP: samples with unit outward normals (object
/// frame, metres) and a k-d tree over them. Build once per object type;
/// thread-safe to query concurrently.
class IcpModel {
 public:
  /// Throws pprnet::Error when the sizes differ, there are no points, or a
  /// point/normal is not finite or a normal is not unit length (±1e-3).
  IcpModel(std::vector<Vec3> points, std::vector<Vec3> normals);
  /// `num_samples` area-uniform samples of the mesh surface
  /// (geometry/mesh_sampling.h), normals from the triangle winding.
  static IcpModel from_mesh(const TriangleMesh& mesh, size_t num_samples = 4000, uint64_t seed = 0);

  IcpModel(IcpModel&&) noexcept;
  IcpModel& operator=(IcpModel&&) noexcept;
  ~IcpModel();

  const std::vector<Vec3>& points() const;
  const std::vector<Vec3>& normals() const;
  /// Largest distance of a sample from the object-frame origin, metres.
  double radius() const;
  /// Mean distance of a sample to its nearest other sample, metres.
  double spacing() const;

  /// The k nearest samples to q (object frame); fills idx/d2 (squared
  /// metres) in increasing distance, returns how many (<= k).
  size_t nearest(const Vec3& q, size_t k, uint32_t* idx, double* d2) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

struct IcpOptions {
  int max_iterations = 30;
  /// Initial correspondence gate, metres: pairs farther apart are ignored.
  /// Should exceed the expected initial error at the object's extremities.
  double max_correspondence_distance = 0.015;
  /// The gate never shrinks below this, metres (about 2–4 × sensor noise).
  double min_correspondence_distance = 0.002;
  /// gate ← clamp(factor × pair RMSE, min, gate) after every iteration.
  double gate_rmse_factor = 3.0;
  /// Keep only this fraction of the closest pairs (1 = no trimming), (0, 1].
  double trim_fraction = 1.0;
  /// Use only model samples facing the camera (needs camera_position).
  bool camera_facing_only = false;
  /// Camera centre in the scene frame, metres (camera frame: the origin).
  Vec3 camera_position = Vec3::Zero();
  /// Convergence: step translation below this, metres ...
  double translation_tolerance = 1e-5;
  /// ... and step rotation below this, radians.
  double rotation_tolerance = 1e-4;
  /// Scene points within this of the model surface (point-to-plane, pair
  /// admitted as in step 2) are inliers for fitness / RMSE, metres.
  double inlier_distance = 0.003;
  /// Fewer pairs than this stops the refinement (pose kept), >= 6.
  int min_correspondences = 12;
  /// refine_poses: an instance's cropped neighbourhood is thinned to at most
  /// this many points (every k-th, deterministic); 0 = all. A full-resolution
  /// depth crop of a 10 cm part holds thousands of points; 600 fix the pose
  /// as well at a fraction of the cost.
  int64_t max_points = 600;
};

struct IcpResult {
  Pose pose;                ///< refined object -> scene pose
  double fitness = 0;       ///< inliers / scene points, in [0, 1]; higher is better
  double inlier_rmse = 0;   ///< RMSE of inliers' point-to-plane distances, metres; lower is better
  int64_t num_inliers = 0;  ///< scene points within inlier_distance of the model
  int iterations = 0;       ///< Gauss–Newton steps taken
  bool converged = false;   ///< the last step was below both tolerances
  double final_gate = 0;    ///< gate at the end, metres
  double initial_fitness = 0;       ///< fitness of the initial pose (same measure)
  int64_t initial_num_inliers = 0;  ///< inliers of the initial pose
  /// Truncated least-squares cost at inlier_distance τ: the mean over the
  /// scene points of min(r², τ²) / τ² (r the point-to-plane residual of an
  /// admitted pair; a point with no pair costs 1), in [0, 1]; lower is
  /// better. Unlike the inlier count it still ranks two poses that both
  /// keep every point within τ (a small part a millimetre or two off).
  double cost = 0;
  double initial_cost = 0;  ///< the same for the initial pose
};

/// Refines `T_scene_obj` so the model fits `scene` (points, scene frame,
/// metres). Empty scene or too few pairs: the initial pose is returned with
/// converged = false. Throws pprnet::Error on invalid options (naming the
/// field), a non-finite scene point (naming its index) or a non-rotation R.
IcpResult refine_pose(const IcpModel& model, const PointSet& scene,
                      const Pose& T_scene_obj, const IcpOptions& options = {});

/// Refines several poses of one object type against one scene cloud
/// (metres), each against the points within
/// `crop_radius` of its translation (default when <= 0: 1.2 × model.radius()).
/// Instances run in parallel (OpenMP); result k belongs to initial_poses[k].
/// Throws like refine_pose (before any work starts).
std::vector<IcpResult> refine_poses(const IcpModel& model, const PointSet& scene,
                                    const std::vector<Pose>& initial_poses,
                                    const IcpOptions& options = {}, double crop_radius = 0);

/// The largest `starts` refine_poses_multistart takes.
inline constexpr int kMaxIcpStarts = 7;

/// Rotations (object frame) of the extra starts, in order: +90° and −90°
/// about x, +90° and −90° about y, 180° about x, 180° about y.
const std::vector<Mat3>& icp_start_turns();

/// refine_poses from each initial pose and from `starts` − 1 copies of it
/// turned about its own axes (T.R · icp_start_turns()[j], same translation,
/// so every start refines on the same crop); per pose the result of lowest
/// `cost`, with `initial_*` of the given pose (what an acceptance rule
/// compares with). For a network that has the place right and a flat part
/// tipped on its side. A turned start replaces the given pose's own result
/// only when its cost is lower by more than `margin` (cost units, [0, 1]):
/// a face seen alone fits a part turned on it about as well. starts = 1:
/// refine_poses. Throws pprnet::Error for starts outside [1,
/// kMaxIcpStarts], a margin outside [0, 1], or as refine_poses does.
std::vector<IcpResult> refine_poses_multistart(const IcpModel& model, const PointSet& scene,
                                               const std::vector<Pose>& initial_poses,
                                               const IcpOptions& options, int starts,
                                               double margin = 0, double crop_radius = 0);

/// refine_poses_multistart on neighbourhoods the caller chose: crops[k] is
/// pose k's (thinned to options.max_points), e.g. the points a detection's
/// own members are (PredictOptions::icp_crop). Throws pprnet::Error when
/// the sizes differ, or as refine_poses_multistart does.
std::vector<IcpResult> refine_poses_on_crops(const IcpModel& model,
                                             const std::vector<PointSet>& crops,
                                             const std::vector<Pose>& initial_poses,
                                             const IcpOptions& options, int starts = 1,
                                             double margin = 0);

/// The points of `scene` within `radius` of `centre` (non-finite ones
/// skipped): the neighbourhood an instance is refined against.
PointSet crop_sphere(const PointSet& scene, const Vec3& centre, double radius);

}  // namespace pprnet::registration
