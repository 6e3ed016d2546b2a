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
// One loader for a scene as the pipeline takes it (SceneInput: camera, depth
// in metres, crop), whatever it comes from:
//   files (predict --depth --camera [--seg])   load_scene_input(depth, camera, spec, seg)
//   bytes (a serve request)                    scene_input_from_memory(png, camera, spec, empty_bin_png)
//   a dataset's scene (predict --dataset, baseline ppf, benchmarks)
//     data::SceneCropper cropper(ds, spec);
//     const data::SceneInput in = cropper.load(name);
//   then predictor.predict_depth(in.depth, in.camera, opt, in.crop.options, in.crop.segmentation())
// or cloud::depth_to_cloud(in.depth, in.camera, in.crop.options, in.crop.segmentation()).
#pragma once

#include "pprnet/cloud/point_cloud.h"
#include "pprnet/data/dataset.h"

#include <memory>
#include <string>
#include <string_view>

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
/// and what they point to. Self-contained: a copy or a move keeps
/// `options.reference` valid (the empty-bin reference is shared, not copied).
struct SceneCrop {
  cloud::CropOptions options;
  Image16 seg;  ///< oracle-segmentation only
  std::shared_ptr<const cloud::EmptyBin> reference;  ///< empty-bin only
  const Image16* segmentation() const { return seg.empty() ? nullptr : &seg; }
};

/// The crop `spec` names, made from what it needs: `reference` for
/// empty-bin, `seg` for oracle-segmentation, spec.box_world for bin-box.
/// Throws pprnet::Error naming what is missing (`missing_hint(kind)` says
/// how the caller's user gives it, e.g. "--empty-bin PNG"), or a margin
/// outside [0, 0.1) m.
SceneCrop make_scene_crop(const CropSpec& spec, std::shared_ptr<const cloud::EmptyBin> reference,
                          Image16 seg, const std::string& missing_hint = "");

/// One scene as the pipeline takes it.
struct SceneInput {
  Camera camera;
  DepthImage depth;  ///< metres along the optical axis, 0 = no depth
  SceneCrop crop;
};

/// From files: camera_params.txt, the depth PNG (of the camera's size,
/// checked from its header before decoding), spec.empty_bin_file for an
/// empty-bin crop, `seg_png` for the oracle. A segmentation given with any
/// other crop is an error (it is the ground truth).
SceneInput load_scene_input(const std::string& depth_png, const std::string& camera_params,
                            const CropSpec& spec, const std::string& seg_png = "");

/// From memory (a request's bytes): the depth PNG's bytes and the camera;
/// `empty_bin_png` (bytes) for an empty-bin crop. Errors name the images as
/// "the depth PNG" and "the empty-bin PNG".
SceneInput scene_input_from_memory(std::string_view depth_png, const Camera& camera,
                                   const CropSpec& spec, std::string_view empty_bin_png = {});
/// The same with the empty-bin reference already made (a service's start-up
/// capture, made once per camera: serve::EmptyBinCache).
SceneInput scene_input_from_memory(std::string_view depth_png, const Camera& camera,
                                   const CropSpec& spec,
                                   std::shared_ptr<const cloud::EmptyBin> reference);

class SceneCropper {
 public:
  /// Checks the spec (a bin-box crop needs a non-empty box; an empty-bin
  /// file must exist, have the camera's size and hold depth). Throws
  /// pprnet::Error naming what is wrong.
  SceneCropper(const SileaneDataset& ds, CropSpec spec);
  /// The crop of `scene` (reads its empty-bin capture or segmentation as
  /// needed; a reference image is built once per capture file).
  SceneCrop for_scene(const std::string& scene);
  /// The scene's camera, depth (noisy, or the ideal depth_gt) and crop.
  SceneInput load(const std::string& scene, bool ideal_depth = false);
  const CropSpec& spec() const { return spec_; }

 private:
  const SileaneDataset& ds_;
  CropSpec spec_;
  std::string reference_path_;  ///< capture the current reference came from
  std::shared_ptr<const cloud::EmptyBin> reference_;
};

/// Parses "x0,y0,z0,x1,y1,z1" (metres) into a box; throws naming the text
/// (a token that is not wholly a number, a count other than 6, min ≥ max).
Eigen::AlignedBox3d parse_box(const std::string& text);

/// The reference and noise (cloud::make_empty_bin) of an empty-bin depth
/// PNG in the camera's encoding. Throws naming the file when it is
/// unreadable, of another size than the camera, or holds no depth.
cloud::EmptyBin read_empty_bin(const std::string& path, const Camera& camera,
                               int median_radius = 2);
/// The same from the PNG's bytes; `where` names it in errors.
cloud::EmptyBin empty_bin_from_png(std::string_view bytes, const std::string& where,
                                   const Camera& camera, int median_radius = 2);

}  // namespace pprnet::data
