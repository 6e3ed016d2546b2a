// pprnet/cloud/sample.h — a scene as the network sees it: a fixed number of
// points with per-point labels (SPEC §2), built from a rendered or recorded
// scene, cached on disk, augmented.
//
// Everything is in the camera frame (see point_cloud.h), metres. Per point:
//   instance  index into `instances`, -1 for background (bin) points
//   class_id  the instance's class (0 when the dataset has one class; 0 for background)
//   centre    the instance's object-frame origin, T_cam_obj.t (our objects
//             have it at the surface centroid; the network regresses
//             centre − point)
//   rotation  T_cam_obj.R, row-major 9 floats
//   visibility  the instance's visibility: the paper's V_i = N_i / N_max
//             (points of the instance over points of the largest instance,
//             counted on the whole cloud before resampling), or
//             1 − occlusion_rate (VisibilityLabel::OcclusionRate). 0 for background.
#pragma once

#include "pprnet/cloud/point_cloud.h"
#include "pprnet/io/scene_io.h"

#include <cstdint>
#include <string>
#include <vector>

namespace pprnet::cloud {

struct InstanceLabel {
  int gt_index = -1;           ///< entry in the scene's gt file
  int segmentation_id = 0;
  int class_id = 0;
  Pose T_cam_obj;
  double occlusion_rate = 0;
  double visibility = 0;       ///< the per-point visibility label of its points
  int64_t num_points = 0;      ///< points of the instance in the full cloud (before resampling)
};

/// Sample::instance of a point that is input only: it is seen by the network
/// but has no loss term (tiled training's margin, train/sample_set.h). Never
/// cached (read_sample accepts −1 … M − 1 only).
constexpr int32_t kIgnoredInstance = -2;

struct Sample {
  PointSet xyz;                   ///< the N points (camera frame, metres)
  std::vector<int32_t> instance;  ///< [N]
  std::vector<int32_t> class_id;  ///< [N]
  std::vector<float> centre;      ///< [N,3]
  std::vector<float> rotation;    ///< [N,9] row-major
  std::vector<float> visibility;  ///< [N]
  /// [N,3] unit surface normals (cloud/normals.h), estimated on the whole
  /// cloud before resampling; empty when not asked for
  /// (SampleOptions::normals).
  std::vector<float> normal;
  std::vector<InstanceLabel> instances;

  size_t num_points() const { return instance.size(); }
};

enum class VisibilityLabel { PointRatio, OcclusionRate };

struct SampleOptions {
  size_t num_points = 16384;                  ///< N (the preset's point count)
  Resample resample = Resample::Random;       ///< how N points are chosen
  VisibilityLabel visibility = VisibilityLabel::PointRatio;
  uint64_t seed = 0;                          ///< resampling seed
  /// > 0: also estimate each point's normal (cloud/normals.h) from this
  /// many neighbours on the whole cloud, before resampling: Sample::normal.
  size_t normal_neighbours = 0;
};

/// Builds a labelled sample from a scene: `cloud` with its source pixels,
/// the segmentation image (instance ids, 0 = background) and the ground truth
/// (object-to-world poses). Pixels whose id is not in `gt` count as background.
/// Throws pprnet::Error when the cloud is empty or sizes disagree.
Sample make_sample(const PointCloud& cloud, const Image16& segmentation,
                   const std::vector<GtInstance>& gt, const Camera& cam,
                   const SampleOptions& opts);

/// Convenience: depth + segmentation + gt → sample, background removed by segmentation.
Sample make_sample_from_scene(const DepthImage& depth, const Image16& segmentation,
                              const std::vector<GtInstance>& gt, const Camera& cam,
                              const SampleOptions& opts);

/// Binary cache file (".pprs"): magic, version, sizes, arrays. Atomic write;
/// the reader checks magic, version and every size against the file length
/// (a truncated file is an error naming it). A sample without normals is
/// written as version 1 (the files of every earlier build), one with
/// normals as version 2; both are read.
void write_sample(const std::string& path, const Sample& s);
Sample read_sample(const std::string& path);

/// Augmentation (training only). Defaults are off except where noted.
struct AugmentOptions {
  /// Rotation of the whole scene about the camera's z axis through the
  /// cloud's centroid, uniform in [−max, max] degrees.
  double rotate_z_max_deg = 180;
  double jitter_sigma = 0.0;        ///< m, Gaussian per-coordinate jitter
  double jitter_clip = 0.005;       ///< m, jitter clipped to ±this
  double dropout_max = 0.0;         ///< drop up to this fraction of points (replaced by copies of kept ones)
  double depth_noise_sigma = 0.0;   ///< m, noise along each point's viewing ray
};

/// Applies the augmentation in place, deterministic given `seed`. Labels move
/// with the points (centres, rotations and normals rotate with the scene; a
/// dropped point's copy takes its normal too; the noise moves points only).
void augment(Sample& s, const AugmentOptions& opts, uint64_t seed);

}  // namespace pprnet::cloud
