// pprnet/baseline/ppf.h — the classic point-pair-feature method (Drost et
// al., CVPR 2010) as the baseline PPR-Net is measured against, through
// OpenCV contrib's surface_matching module (cv::ppf_match_3d).
//
// Model: points + normals sampled uniformly on the object's mesh (object
// frame). Scene: the camera-frame point cloud of one depth image (background
// removed or not), normals estimated from k nearest neighbours and oriented
// towards the camera. Each of OpenCV's clustered pose hypotheses becomes a
// detection, score = its number of votes; hypotheses whose centres lie within
// `nms_radius_rel` × the object's diameter of a better one are dropped; the
// best `max_results` remain. Poses come out object-to-world (T_world_cam ·
// T_cam_obj).
//
// With `icp`, the best `hypotheses` (after the same suppression) are each
// refined by pprnet's robust point-to-plane ICP (registration/icp.h: camera-
// facing model samples, trimmed pairs, gate from 0.25 × diameter down), then
// re-scored by their ICP inliers (scene points within 3 mm of the refined
// surface) and suppressed again — refined hypotheses of one part converge
// onto each other. OpenCV's own ICP was used first; it diverged by metres on
// some scenes and its residual does not rank hypotheses across parts.
#pragma once

#include "pprnet/cloud/point_cloud.h"
#include "pprnet/geometry/mesh.h"
#include "pprnet/io/camera_io.h"
#include "pprnet/io/scene_io.h"

#include <memory>
#include <vector>

namespace pprnet::baseline {

struct PpfOptions {
  /// Model sampling step relative to the model's diameter (OpenCV default 0.05).
  double relative_sampling_step = 0.05;
  /// Distance quantisation step relative to the diameter (OpenCV default 0.05).
  double relative_distance_step = 0.05;
  /// Angle quantisation bins (OpenCV default 30).
  int num_angles = 30;
  /// Fraction of scene points used as reference points (OpenCV 1/5).
  double relative_scene_sample_step = 1.0 / 5.0;
  /// Scene subsampling distance relative to the diameter (OpenCV 0.03).
  double relative_scene_distance = 0.03;
  size_t model_points = 600;       ///< surface samples for the model
  size_t max_scene_points = 20000; ///< random subset of the scene before normals
  int normal_neighbours = 10;      ///< k for scene normals
  double nms_radius_rel = 0.3;     ///< non-maximum suppression radius / diameter
  int max_results = 40;            ///< detections kept per scene
  bool icp = false;                ///< refine hypotheses with ICP, re-score by inliers
  int hypotheses = 120;            ///< hypotheses refined with `icp` (>= max_results)
  double icp_gate_rel = 0.25;      ///< ICP's initial gate / diameter
  uint64_t seed = 0;
};

class PpfDetector {
 public:
  /// Trains the model table (seconds for a few thousand points).
  PpfDetector(const TriangleMesh& mesh_obj, const PpfOptions& opts = {});
  ~PpfDetector();
  PpfDetector(const PpfDetector&) = delete;
  PpfDetector& operator=(const PpfDetector&) = delete;

  /// Detections in one scene (`scene` in the camera frame of `cam`).
  std::vector<ScoredPose> detect(const cloud::PointCloud& scene, const Camera& cam) const;
  double diameter() const { return diameter_; }

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  PpfOptions opts_;
  double diameter_ = 0;
};

}  // namespace pprnet::baseline
