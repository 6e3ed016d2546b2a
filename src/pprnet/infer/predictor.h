// pprnet/infer/predictor.h — PPR-Net inference on one scene: a depth image
// (or a camera-frame point cloud) in, detections out. Torch stays in the .cpp.
//
//   infer::PredictorSetup setup;
//   setup.objects_dir = "bins/nuts";           // optional: meshes for ICP / overlay
//   infer::Predictor pred("runs/nuts/best.ckpt", setup);   // loaded once
//   infer::PredictOptions opt;                 // detect.h: thresholds, ICP, pick order
//   cloud::CropOptions crop;                   // how the bin is removed
//   infer::PredictResult r = pred.predict_depth(depth, camera, opt, crop);
//   io::write_results("out/scene.json", infer::to_result_entries(r));
//
// Model file: a checkpoint from the trainer (model/checkpoint.h). Its
// meta["classes"] = [{name, poseutils}] gives each class's symmetry, Λ and
// diameter (10 × distance_threshold). The checkpoint holds no meshes: ICP,
// the pick order's collision shapes and the overlay's axis length use the
// meshes found in `objects_dir` (a dataset folder: objects/<name>/mesh.ply,
// or DIR/mesh.ply for one class; or a folder with <name>/mesh.ply). Without
// a mesh a class's part is a sphere of its diameter for the pick order.
//
// Preprocessing (cloud/point_cloud.h, the trainer's): depth → camera-frame
// points, background removed per CropOptions, non-finite points dropped
// (counted), with a point-features network each point's normal estimated on
// that whole cloud (cloud/normals.h, as the training samples), then
// `num_points` (the network's npoints) points drawn at random (repeating
// when short) — the same Resample::Random the training samples use. An
// empty cloud gives zero detections (no error).
//
// Thread safety: predict_* may be called from several threads; the network
// forward pass is serialised by an internal mutex, the rest runs
// concurrently.
#pragma once

#include "pprnet/cloud/point_cloud.h"
#include "pprnet/infer/detect.h"
#include "pprnet/model/net_config.h"

#include <memory>
#include <string>
#include <vector>

namespace pprnet::infer {

struct PredictorSetup {
  /// Where to find class meshes (see header comment); "" = none.
  std::string objects_dir;
  /// Torch intra-op threads (0: LibTorch's default).
  int threads = 0;
};

/// Per-point network outputs for N points (camera frame, metres), owned.
struct NetworkPredictions {
  PointSet points;                ///< the N input points
  std::vector<float> centres;     ///< [N,3]
  std::vector<float> rotations;   ///< [N,9] row-major
  std::vector<float> visibility;  ///< [N]
  std::vector<int64_t> classes;   ///< [N] argmax (empty: one class)
  /// [N] sigmoid of the confidence head (empty: the network has none).
  std::vector<float> confidence;
  int64_t size() const { return static_cast<int64_t>(visibility.size()); }
  /// A non-owning view for cluster/detect.
  cluster::PointPredictions view() const;
};

class Predictor {
 public:
  /// Loads a checkpoint. Throws pprnet::Error naming the file when it is
  /// missing, truncated or not a pprnet checkpoint, when its meta has no
  /// "classes" (or their count differs from the network's), or when a mesh
  /// in objects_dir cannot be read.
  Predictor(const std::string& model_path, const PredictorSetup& setup = {});
  /// A network with random weights (benchmarks, tests): `config` and one
  /// ClassInfo per config.num_classes.
  Predictor(const model::NetConfig& config, std::vector<ClassInfo> classes, uint64_t seed = 0,
            int threads = 0);
  ~Predictor();
  Predictor(Predictor&&) noexcept;
  Predictor& operator=(Predictor&&) noexcept;

  const model::NetConfig& config() const;
  const std::vector<ClassInfo>& classes() const;
  /// The model file ("" for a random network).
  const std::string& model_path() const;

  /// A Siléane-encoded depth image is decoded by the caller
  /// (io::decode_depth_image with the camera's clip range). `depth` in
  /// metres (0 = none), the camera's size; `segmentation` is needed for
  /// CropOptions::Mode::Segmentation. Throws pprnet::Error when sizes differ.
  PredictResult predict_depth(const DepthImage& depth, const Camera& camera,
                              const PredictOptions& options, const cloud::CropOptions& crop = {},
                              const Image16* segmentation = nullptr) const;
  /// A camera-frame point cloud (metres). Non-finite points and points
  /// beyond cloud::kMaxPointCoordinate are dropped and counted (PredictResult::dropped_non_finite, and a warning). `camera`
  /// gives T_world_cam (identity: world = camera frame) and the overlay's
  /// projection.
  PredictResult predict_cloud(cloud::PointCloud cloud, const Camera& camera,
                              const PredictOptions& options) const;

  /// The network alone on the given points (camera frame), N ≥ 1
  /// (resampled beforehand to the network's npoints). With passes > 1 the
  /// points are `passes` samples of N / passes points each, run as one batch
  /// (PredictOptions::network_passes); the outputs keep the input's order.
  /// A network with point features (config().point_features "normals")
  /// needs `normals`, one per point, estimated on the whole cloud the points
  /// were drawn from (cloud/normals.h, as predict_cloud does); otherwise it
  /// must be null.
  NetworkPredictions run_network(const PointSet& points, int64_t passes = 1,
                                 const PointSet* normals = nullptr) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// The classes stored in a checkpoint's meta (meta["classes"]) with meshes
/// from `objects_dir` when given. `where` names the checkpoint in errors.
std::vector<ClassInfo> classes_from_meta(const nlohmann::json& meta, const std::string& where,
                                         const std::string& objects_dir);

/// Finds the mesh of class `name` in `dir` (see header comment); "" when none.
std::string find_class_mesh(const std::string& dir, const std::string& name, int num_classes);

}  // namespace pprnet::infer
