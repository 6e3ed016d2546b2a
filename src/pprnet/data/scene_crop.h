// pprnet/data/scene_crop.h — the bin removal of a dataset's scenes, as a
// user would do it, shared by prediction, the PPF baseline and benchmarks
// (training uses the same cloud:: functions; see train/sample_set.h).
//
// CropSpec names what the user has (cloud::CropKind):
//   empty-bin            the empty bin's depth: `empty_bin_file` when given
//                        (one capture for every scene: a real cell), else the
//                        dataset's per-cycle capture (DIR/empty/, written by
//                        pprnet generate). A scene with neither is an error —
//                        never a silent fall-back to another crop.
//   bin-box              `box_world` (world frame, metres).
//   none                 every valid pixel.
//   oracle-segmentation  the ground-truth segmentation (ablations only).
//
// Usage:
//   data::SceneCropper cropper(ds, spec);
//   const data::SceneCrop& c = cropper.for_scene(name);   // valid until the next call
//   predictor.predict_depth(depth, ds.camera(), opt, c.options, c.segmentation());
#pragma once

#include "pprnet/cloud/point_cloud.h"
#include "pprnet/data/dataset.h"

#include <memory>
#include <string>

namespace pprnet::data {

struct CropSpec {
  cloud::CropKind kind = cloud::CropKind::EmptyBin;
  Eigen::AlignedBox3d box_world;  ///< bin-box
  std::string empty_bin_file;     ///< empty-bin: one capture for all scenes ("" = the dataset's)
  double reference_margin = cloud::CropOptions{}.reference_margin;  ///< least margin, metres
  double reference_sigmas = 2.0;    ///< margin = max(least, this × measured noise)
  int reference_median_radius = 2;  ///< cloud::empty_bin_reference
};

/// One scene's crop: the options for cloud::depth_to_cloud / predict_depth
/// and what they point to.
struct SceneCrop {
  cloud::CropOptions options;
  Image16 seg;  ///< oracle-segmentation only
  const Image16* segmentation() const { return seg.empty() ? nullptr : &seg; }
};

class SceneCropper {
 public:
  /// Checks the spec (a bin-box crop needs a non-empty box; an empty-bin
  /// file must exist, have the camera's size and hold depth). Throws
  /// pprnet::Error naming what is wrong.
  SceneCropper(const SileaneDataset& ds, CropSpec spec);
  /// The crop of `scene` (reads its empty-bin capture or segmentation as
  /// needed; a reference image is built once per capture file).
  const SceneCrop& for_scene(const std::string& scene);
  const CropSpec& spec() const { return spec_; }

 private:
  const SileaneDataset& ds_;
  CropSpec spec_;
  SceneCrop crop_;
  std::string reference_path_;  ///< capture the current reference came from
  cloud::EmptyBin reference_;
};

/// Parses "x0,y0,z0,x1,y1,z1" (metres) into a box; throws naming the text
/// (a token that is not wholly a number, a count other than 6, min ≥ max).
Eigen::AlignedBox3d parse_box(const std::string& text);

/// The reference and noise (cloud::make_empty_bin) of an empty-bin depth
/// PNG in the camera's encoding. Throws naming the file when it is
/// unreadable, of another size than the camera, or holds no depth.
cloud::EmptyBin read_empty_bin(const std::string& path, const Camera& camera,
                               int median_radius = 2);

}  // namespace pprnet::data
