// pprnet/infer/detect.h — the post-network half of prediction, torch-free:
// per-point predictions → instances (mean shift, symmetry-aware rotation
// average) → optional ICP → world poses → pick order.
//
//   infer::PredictOptions opt;                     // defaults documented below
//   std::vector<infer::ClassInfo> classes = ...;   // symmetry, Λ, diameter (+ mesh) per class
//   infer::PredictResult r = infer::detect_instances(pred, classes, camera, opt);
//   for (const auto& d : r.detections) d.T_world_obj ...;
//
// The network half (infer/predictor.h) calls this with the network's
// outputs; tests call it with synthetic ("perfect") predictions.
//
// Frames: predictions are in the CAMERA frame (what the network sees);
// detections carry T_cam_obj and T_world_obj = camera.T_world_cam · T_cam_obj
// (Siléane's result files store the latter). Metres throughout.
//
// Stages (each a function, each timed in PredictTimings, one options struct):
//  cluster    cluster::find_modes: per class, keep the points whose predicted
//             visibility is ≥ visibility_threshold and run mean shift on
//             their predicted centres (bandwidth per class: options.bandwidth,
//             or bandwidth_for_diameter(class diameter, bandwidth_factor));
//             modes with ≥ min_members members;
//  averaging  cluster::average_modes: t = mean member centre, R =
//             symmetry-aware average of the member rotations
//             (cluster/rotation_average.h) recomputed from the closest
//             rotation_trim (half) of the members, score = mean predicted
//             visibility of the members (the reference's score; in [0, 1]
//             for a trained network, whose visibility head is not squashed);
//             ordered by score — cluster::cluster_instances with
//             options.cluster_options(), timed in two halves (a test checks
//             both give the same instances);
//  refine     (options.icp) point-to-plane ICP of every instance against its
//             own points (icp_crop: the network points of its members, or
//             the observed points within 1.2 × the object radius); the refined
//             pose is kept when its fitness ≥ icp_min_fitness, it has at
//             least as many inliers as the clustered pose and it passes the
//             free-space check (infer/free_space.h);
//  pick       (options.pick_order) grasp::plan_pick_order in the world frame,
//             approach along the camera's viewing direction by default.
// Detections come ordered by decreasing score; pick_rank gives the order.
#pragma once

#include "pprnet/cluster/instances.h"
#include "pprnet/geometry/mesh.h"
#include "pprnet/geometry/pose_utils.h"
#include "pprnet/grasp/pick_order.h"
#include "pprnet/io/camera_io.h"
#include "pprnet/io/scene_io.h"
#include "pprnet/registration/icp.h"

#include <nlohmann/json_fwd.hpp>

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace pprnet::infer {

/// What inference knows about one object class.
struct ClassInfo {
  std::string name;
  PoseUtils poseutils;              ///< Λ / λ, symmetry (SPEC §3)
  cluster::ClassSymmetry symmetry;  ///< from poseutils (bandwidth filled per options)
  /// Bounding diameter, metres: from the mesh when there is one, else
  /// 10 × poseutils.distance_threshold (the threshold is 0.1 × diameter).
  double diameter = 0;
  /// Optional mesh (object frame = the frame of the poses, metres): ICP,
  /// pick-order collision shapes, overlay axis length. Empty when absent.
  TriangleMesh mesh;
  bool has_mesh() const { return !mesh.vertices.empty(); }
  /// Built once from `mesh` by make() (ICP model: 4000 surface samples and
  /// their k-d tree; pick-order collision shape), shared by copies, so a
  /// service does not rebuild them per request. Null when there is no mesh,
  /// or when the ClassInfo was filled by hand: detect_instances then builds
  /// them from `mesh` per call. Replace `mesh` only through make().
  std::shared_ptr<const registration::IcpModel> icp_model;
  std::shared_ptr<const grasp::PartShape> pick_shape;

  /// A class from its poseutils (and mesh, may be empty). Throws
  /// pprnet::Error naming the class when the poseutils is invalid.
  static ClassInfo make(std::string name, const PoseUtils& pu, TriangleMesh mesh = {});
};

/// Symmetry of a poseutils: Affine → the finite group G (none when G = {I}),
/// Revolution → revolution about z (flip = rotoreflection). Λ for the
/// finite-group average (identity for a revolution).
cluster::ClassSymmetry class_symmetry_from_poseutils(const PoseUtils& pu);

/// PredictOptions::icp_accept.
enum class IcpAccept { kInliers, kCost };
const char* to_string(IcpAccept a);
/// "inliers" / "cost"; nullopt for another name.
std::optional<IcpAccept> find_icp_accept(const std::string& name);
/// Every IcpAccept's name, in the enum's order.
const std::vector<std::string>& icp_accept_names();
/// PredictOptions::icp_crop: which observed points an instance is refined
/// against.
enum class IcpCrop { kMembers, kSphere };
const char* to_string(IcpCrop c);
/// The IcpCrop named `name` ("members", "sphere"), or nullopt.
std::optional<IcpCrop> find_icp_crop(const std::string& name);
/// Every IcpCrop's name, in the enum's order.
const std::vector<std::string>& icp_crop_names();
/// PredictOptions::icp_starts' largest value.
using registration::kMaxIcpStarts;

struct PredictOptions {
  /// The instance stage's settings; the defaults are cluster::ClusterOptions'
  /// (one set for every caller, chosen on the shipped models' validation
  /// heaps; the reference's values and the measurements are there).
  /// Points whose predicted visibility is below this are ignored.
  float visibility_threshold = cluster::ClusterOptions().visibility_threshold;
  /// Mean-shift bandwidth, metres; 0: bandwidth_for_diameter(class diameter,
  /// bandwidth_factor) per class (0.040 m for the Siléane bunny).
  double bandwidth = 0;
  double bandwidth_factor = cluster::kBandwidthPerDiameter;
  /// Mean-shift seeding: a bin needs this many points.
  int min_bin_freq = cluster::ClusterOptions().mean_shift.min_bin_freq;
  /// Rotation average per instance (cluster/rotation_average.h): weight
  /// each member by its predicted visibility, and keep the closest
  /// `rotation_trim` fraction of the members for the final average (votes
  /// from a neighbouring part at an instance's boundary drag the plain
  /// mean).
  bool rotation_visibility_weights = cluster::ClusterOptions().weight_by_visibility;
  double rotation_trim = cluster::ClusterOptions().rotation.trim_fraction;
  /// PPR-Net++ pose selection (cluster::ClusterOptions::confidence_fraction):
  /// with a confidence head, each pose from its most confident members, this
  /// fraction of them; 1 = all.
  double confidence_fraction = cluster::ClusterOptions().confidence_fraction;
  /// With a confidence head: points below this confidence do not vote
  /// (cluster::ClusterOptions::min_confidence; 0 = all do).
  float min_confidence = cluster::ClusterOptions().min_confidence;
  /// Modes with fewer members are dropped (≥ 1).
  int64_t min_members = cluster::ClusterOptions().min_members;
  /// How detections are scored and ranked (cluster::InstanceScore).
  cluster::InstanceScore score = cluster::ClusterOptions().score;
  /// ICP refinement (needs each class's mesh).
  bool icp = false;
  /// Defaults: registration's, but only camera-facing model samples pair
  /// (a part is seen from one side; back faces would pull concave parts
  /// into their neighbours) and the worst 10 % of pairs are trimmed.
  registration::IcpOptions icp_options = [] {
    registration::IcpOptions io;
    io.camera_facing_only = true;
    io.trim_fraction = 0.9;
    return io;
  }();
  /// The points each instance is refined against: `members` (default since
  /// session 17) — the network's points that voted for it (each distinct
  /// point once; the detection's own segment), `sphere` — every observed
  /// point within 1.2 × the object radius of its centre (neighbours
  /// included: in a crowded heap they make most of the crop, so fitness and
  /// inlier counts say little about the instance and ICP can slide onto
  /// them). L-bracket / T-pipe / mixed-bin validation with ICP: sphere
  /// 0.581 / 0.823 / 0.558, members 0.624 / 0.852 / 0.600
  /// (docs/inference.md, "The members crop").
  IcpCrop icp_crop = IcpCrop::kMembers;
  /// A refined pose replaces the clustered one when its fitness reaches this.
  double icp_min_fitness = 0.3;
  /// How a refined pose must compare with the clustered one on the same
  /// cropped points (registration::IcpResult): `inliers` — at least as many
  /// inliers; `cost` — a truncated least-squares cost no higher (it also
  /// ranks poses whose points all lie within the inlier distance, which a
  /// small part a few millimetres off still does).
  IcpAccept icp_accept = IcpAccept::kInliers;
  /// ICP starts per detection, 1..kMaxIcpStarts: 1 = the clustered pose;
  /// more = also the clustered pose turned about its own axes
  /// (registration::refine_poses_multistart: for a network that has the
  /// place right but tips a flat part on its side). The lowest-cost result
  /// is the candidate the acceptance rule compares with the clustered pose.
  /// Costs about `icp_starts` × the ICP time.
  int icp_starts = 1;
  /// A turned start wins only with a cost lower than the clustered pose's
  /// own refinement by more than this (registration::refine_poses_multistart).
  double icp_start_margin = 0.0;
  /// Free-space check of refined poses (infer/free_space.h): a refined pose
  /// is also rejected when the fraction of its camera-facing samples that
  /// float more than `icp_free_space_tolerance` metres in front of the
  /// observed surface exceeds the clustered pose's fraction by more than
  /// `icp_max_free_space_increase`. It stops ICP sliding a part onto a
  /// neighbour (which ICP's own inlier count rewards): on the washer
  /// validation set see docs/inference.md.
  bool icp_free_space_check = true;
  double icp_free_space_tolerance = 0.004;
  double icp_max_free_space_increase = 0.0;
  /// Plan the pick order (grasp/pick_order.h).
  bool pick_order = true;
  grasp::PickOptions pick;
  /// true: the approach direction is the camera's viewing direction
  /// (T_world_cam.R · e_z), overriding pick.approach_direction.
  bool approach_along_view = true;
  /// Optional tote for the pick-order wall check (world frame).
  bool use_tote = false;
  grasp::Tote tote;
  /// Network points; 0: the network's npoints (predictor.h only).
  int64_t num_points = 0;
  /// Seed of the random resampling to num_points (predictor.h only).
  uint64_t seed = 0;
  /// Test-time sampling (predictor.h only): the network runs on this many
  /// independent samples of num_points points (seeds seed, seed + 1, ...;
  /// one batch) and every sample's points vote; min_members and
  /// min_bin_freq are per pass (scaled by it). Default 4, chosen on the
  /// validation heaps (docs/inference.md, "Test-time sampling"): T-pipe AP
  /// 0.741 / 0.771 / 0.785 / 0.796 / 0.799 and mixed bin 0.391 / 0.404 /
  /// 0.408 / 0.415 / 0.416 for 1 / 2 / 3 / 4 / 6 passes, at 1 / 2 / 3 / 4 / 6
  /// × the network time.
  int64_t network_passes = 4;
  /// Tiled sampling (predictor.h only; cloud/tiles.h): each pass cuts the
  /// cloud's x–y extent into tiles × tiles cores, runs the network on
  /// num_points points drawn from each core grown by `tile_margin`, and lets
  /// only the core's points vote — a denser view of the bin at tiles² × the
  /// network time. 1 = the whole cloud per sample (the default).
  int tiles = 1;
  /// network_passes × tiles² may not exceed this (one batch of that many
  /// samples of num_points points).
  static constexpr int64_t kMaxNetworkSamples = 256;
  /// Metres each core is grown by; 0 = half the largest class diameter (a
  /// part whose points lie in the core is then seen whole).
  double tile_margin = 0;
  /// Keep every point's vote in PredictResult::votes (`predict
  /// --point-votes`: what the network said where an instance was missed).
  bool keep_votes = false;

  /// Throws pprnet::Error naming the first invalid field.
  void validate() const;
  /// The instance stage's options (bandwidth aside: it is per class).
  cluster::ClusterOptions cluster_options() const;
};

/// Wall-clock milliseconds per step (0 for steps not run).
struct PredictTimings {
  double preprocess_ms = 0;  ///< depth → cloud, crop, resampling (predictor.h)
  double network_ms = 0;     ///< forward pass (predictor.h)
  double cluster_ms = 0;     ///< visibility filter + mean shift
  double averaging_ms = 0;   ///< per-instance centre / rotation averages
  double refine_ms = 0;      ///< ICP
  double pick_ms = 0;        ///< pick-order planning
  double end_to_end_ms = 0;  ///< the whole call

  nlohmann::json to_json() const;
};

struct Detection {
  int class_id = 0;
  std::string class_name;
  Pose T_cam_obj;                ///< object → camera
  Pose T_world_obj;              ///< object → world (= T_world_cam · T_cam_obj)
  double score = 0;              ///< PredictOptions::score (default: visibility × agreement)
  double visibility = 0;         ///< mean predicted visibility of the members
  int64_t num_points = 0;        ///< member points (of the network's N points)
  double centre_spread = 0;      ///< metres: cluster::Instance::centre_spread
  double rotation_spread = 0;    ///< cluster::Instance::rotation_spread
  std::vector<int64_t> members;  ///< indices into PredictResult::points, ascending
  bool refined = false;          ///< ICP ran and its pose was kept
  double icp_fitness = 0;        ///< when ICP ran
  double icp_rmse = 0;           ///< metres, when ICP ran
  /// Free-space violation fractions of the clustered and the ICP pose
  /// (-1: not checked).
  double free_space_initial = -1;
  double free_space_refined = -1;
  int pick_rank = -1;            ///< 0 = pick first; -1: no pick order planned
  double pick_score = 0;
  bool pick_feasible = false;
  std::string pick_reason;
};

/// The network's per-point votes, as clustering saw them (PredictOptions::
/// keep_votes; empty otherwise), one entry per PredictResult::points.
struct PointVotes {
  std::vector<float> centres;     ///< [N,3] the predicted object centre, camera frame, metres
  std::vector<float> rotations;   ///< [N,9] row-major object → camera rotation
  std::vector<float> visibility;  ///< [N]
  std::vector<int32_t> classes;   ///< [N] argmax class (empty: one class)
  std::vector<float> confidence;  ///< [N] confidence head (empty: none)
};

struct PredictResult {
  std::vector<Detection> detections;  ///< decreasing score
  /// The network's N input points (camera frame, metres) and, per point, the
  /// detection it belongs to (-1: none) — the overlay colours these.
  std::vector<Vec3f> points;
  std::vector<int32_t> point_detection;
  PointVotes votes;                ///< with PredictOptions::keep_votes
  int64_t cloud_points = 0;        ///< points after cropping, before resampling
  int64_t dropped_non_finite = 0;  ///< NaN/Inf (or beyond cloud::kMaxPointCoordinate) points dropped
  Camera camera;                   ///< the camera of the scene
  PredictTimings timings;
};

/// Per-point predictions → detections (see header comment). `pred.points`
/// (the N input points) is needed for ICP and copied into the result;
/// `icp_scene` (optional, camera frame) are the points ICP fits to instead
/// of pred.points (e.g. the full cloud), read in place. Throws pprnet::Error on
/// invalid options, empty `classes`, a class index outside them, non-finite
/// values, or ICP requested for a class without a mesh.
PredictResult detect_instances(const cluster::PointPredictions& pred,
                               const std::vector<ClassInfo>& classes, const Camera& camera,
                               const PredictOptions& options,
                               const PointSet* icp_scene = nullptr);

/// Detections as Siléane result entries: R, t (object → world), score,
/// class, and extra fields class_name, num_points, visibility, R_cam, t_cam
/// (object → camera), pick_rank, pick_score, pick_feasible, pick_reason,
/// refined, icp_fitness, icp_rmse. io::write_results writes them; `pprnet
/// eval` reads them.
std::vector<ScoredPose> to_result_entries(const PredictResult& r);

/// {"detections": to_result_entries as JSON, "timings_ms": {...},
///  "num_points": N, "cloud_points": M, "dropped_non_finite": K}
nlohmann::json result_to_json(const PredictResult& r);

}  // namespace pprnet::infer
