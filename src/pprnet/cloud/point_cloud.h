// pprnet/cloud/point_cloud.h — from a depth image to the scene's points, and
// the removal of the bin / background.
//
// Frame: points are in the CAMERA frame (metres; OpenCV convention, see
// io/camera_io.h: x right, y down, z along the optical axis). Training labels
// and network predictions are camera-frame too; results are mapped to the
// world with the camera's pose only when written in Siléane's format. The
// camera frame is what a sensor in a robot cell gives without calibration to
// the bin, and the scene-rotation augmentation is a rotation about its z.
//
// Background removal (CropOptions::mode). What a user has decides the crop:
// - ReferenceDepth ("empty-bin", the default of training and inference): an
//   image of the empty bin from the same camera (one capture or several,
//   made into a reference by empty_bin_reference: per-pixel median over the
//   captures, then a median over a small window, which removes most of the
//   sensor noise and fills small holes); a pixel is kept when it is nearer
//   than the reference by at least max(min margin, k · σ̂), σ̂ the sensor
//   noise measured on the empty-bin capture itself (make_empty_bin: a robust
//   spread of capture − reference), k = 2 by default — self-calibrating, no
//   sensor figures needed. The crop is loose on purpose: a few per cent of
//   the floor's noisy pixels get through and thin parts lying flat keep
//   most of their pixels; the network, trained on exactly this crop, rejects
//   the background points that remain (their visibility label is 0;
//   docs/training.md).
// - BinBox ("bin-box"): keep points inside an axis-aligned box given in the
//   WORLD frame (e.g. the tote's inner volume above its floor) — needs the
//   camera pose.
// - None ("none"): every valid pixel; the network must reject bin and floor.
// - Segmentation ("oracle-segmentation"): drop pixels whose instance id is 0
//   in the dataset's ground-truth segmentation. An ORACLE — no user has it;
//   kept for ablations only, and named so everywhere.
#pragma once

#include "pprnet/geometry/types.h"
#include "pprnet/io/camera_io.h"
#include "pprnet/io/png_io.h"

#include <cstdint>
#include <string>
#include <vector>

namespace pprnet::cloud {

/// Points seen by a camera.
struct PointCloud {
  PointSet points;             ///< metres, camera frame
  std::vector<int32_t> pixel; ///< source pixel (y * width + x), or -1 when not from an image

  size_t size() const { return points.size(); }
  bool empty() const { return points.empty(); }
};

struct CropOptions {
  enum class Mode { None, Segmentation, BinBox, ReferenceDepth };
  Mode mode = Mode::None;
  /// BinBox: the kept region, world frame, metres.
  Eigen::AlignedBox3d box_world;
  /// ReferenceDepth: depth of the empty bin (metres, 0 = no depth), same size as the depth image.
  const DepthImage* reference = nullptr;
  /// ReferenceDepth: a pixel is kept when it is nearer than the reference by
  /// at least this (m); empty_bin_crop sets it from the measured noise, with
  /// 2 mm as the least.
  double reference_margin = 0.002;
};

/// The crops a command line or a request names (see the header comment).
enum class CropKind { EmptyBin, BinBox, None, OracleSegmentation };
/// "empty-bin" | "bin-box" | "none" | "oracle-segmentation" ("segmentation"
/// is accepted as the old name of the oracle, with a warning). Throws
/// pprnet::Error naming the text and the choices.
CropKind parse_crop_kind(const std::string& text);
const char* to_string(CropKind kind);

/// A reference depth of the empty bin from one or more captures (metres, 0 =
/// no depth, all of one size): per pixel the median of the captures' valid
/// depths, then the median of the valid values in a (2r+1)² window
/// (`median_radius` r; 0 = none) — a pixel with fewer than a third of its
/// window valid gets no reference (0: such pixels are kept by the crop).
/// Throws pprnet::Error when there is no capture or sizes differ.
DepthImage empty_bin_reference(const std::vector<const DepthImage*>& captures,
                               int median_radius = 2);

/// An empty-bin reference with the sensor noise measured on its captures.
struct EmptyBin {
  DepthImage reference;    ///< empty_bin_reference
  double noise_sigma = 0;  ///< metres: 1.4826 · median |capture − reference| (robust σ)
};
/// empty_bin_reference + the noise estimate (pixels valid in a capture and
/// the reference). Throws as empty_bin_reference, or when no pixel has depth.
EmptyBin make_empty_bin(const std::vector<const DepthImage*>& captures, int median_radius = 2);

/// Crop options for `e` (which must outlive them): ReferenceDepth with
/// margin max(min_margin, sigmas · e.noise_sigma).
CropOptions empty_bin_crop(const EmptyBin& e, double min_margin = CropOptions{}.reference_margin,
                           double sigmas = 2.0);

/// Back-projects every pixel with a valid depth (finite, > 0, within
/// [min_depth, max_depth] when those are > 0). `segmentation` is needed for
/// Mode::Segmentation (same size). Throws pprnet::Error on size mismatches.
PointCloud depth_to_cloud(const DepthImage& depth, const Camera& cam, const CropOptions& crop = {},
                          const Image16* segmentation = nullptr, double min_depth = 0,
                          double max_depth = 0);

/// Points with a coordinate beyond this (metres, camera frame) are treated as
/// invalid: no sensor sees that far, and such values (up to ±3.4e38 from a
/// corrupt file) overflow the network's millimetre arithmetic.
constexpr float kMaxPointCoordinate = 1e4f;

/// Drops non-finite points (NaN/Inf) and points with |coordinate| >
/// kMaxPointCoordinate; returns how many were dropped.
size_t remove_non_finite(PointCloud& cloud);

/// Indices of `n` points chosen from `num` points:
/// - Random: a random subset without repetition when num ≥ n; when num < n all
///   points, then random repeats to fill (the reference "repeats when short"),
///   shuffled (never in input order: see point_cloud.cpp).
/// - FarthestPoint: farthest-point sampling (first index random), repeats when short.
enum class Resample { Random, FarthestPoint };
std::vector<int32_t> resample_indices(const PointSet& points, size_t n, Resample mode,
                                      uint64_t seed);

/// points[indices[k]] for each k (indices checked against the size).
PointSet gather(const PointSet& points, const std::vector<int32_t>& indices);

}  // namespace pprnet::cloud
