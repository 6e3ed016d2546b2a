// pprnet/infer/detector.h — the short way to use a trained model as a
// library: load it once, give it a depth image (and, when you have one, a
// capture of the empty bin from the same camera), get detections. A thin
// facade over infer::Predictor (predictor.h) with the crop `pprnet predict
// --depth ... --empty-bin ...` applies; torch-free.
//
//   #include "pprnet/infer/detector.h"
//   pprnet::infer::Detector detector("models/washer/model.ckpt");
//   pprnet::infer::PredictResult r =
//       detector.detect_files("scene.PNG", "camera_params.txt", "empty.PNG");
//   for (const auto& d : r.detections)   // decreasing score
//     std::cout << d.class_name << " " << d.score << " " << d.T_world_obj.t.transpose() << "\n";
//
// Files: depth PNGs in the Siléane encoding (16-bit, decoded with the
// camera's clip range, io::decode_depth_image), camera_params.txt in the
// Siléane format (io/camera_io.h). Without an empty-bin capture nothing is
// cropped: the bin's walls and floor reach the network (lower AP, see the
// README's table). Poses: T_world_obj maps object to world coordinates
// (docs/conventions.md), T_cam_obj object to camera; metres.
//
// Thread safety: as Predictor (detect may be called from several threads).
#pragma once

#include "pprnet/data/scene_crop.h"
#include "pprnet/infer/detect.h"
#include "pprnet/infer/predictor.h"
#include "pprnet/io/camera_io.h"
#include "pprnet/io/png_io.h"

#include <set>
#include <string>
#include <vector>

namespace pprnet::infer {

struct DetectorOptions {
  /// Meshes for ICP and the pick order (predictor.h), Torch threads.
  PredictorSetup setup;
  /// Thresholds, ICP, pick order (detect.h); the defaults are those of
  /// `pprnet predict`.
  PredictOptions predict;
  /// Apply the model's own settings (MODEL_DIR/inference.json beside the
  /// checkpoint, chosen by `pprnet fit` on validation; settings_json.h)
  /// over `predict`, except the keys named in `own_settings` ("min_members",
  /// "min_bin_freq", ...: settings_keys()) — as `pprnet predict` lets
  /// options given on its command line win. false: exactly `predict`.
  /// options() shows the result.
  bool model_settings = true;
  std::set<std::string> own_settings;
  /// Empty-bin crop (data/scene_crop.h, the CLI's --empty-bin-* options):
  /// a pixel is kept when nearer than the empty bin by max(margin,
  /// sigmas × the capture's measured noise); median filter of the capture.
  double empty_bin_margin = data::CropSpec{}.reference_margin;
  double empty_bin_sigmas = data::CropSpec{}.reference_sigmas;
  int empty_bin_median_radius = data::CropSpec{}.reference_median_radius;
};

class Detector {
 public:
  /// Loads the checkpoint (and its inference.json, see model_settings);
  /// throws pprnet::Error naming the file when it is missing or not a
  /// pprnet model, when its inference.json is bad, or when the options are
  /// invalid.
  explicit Detector(const std::string& model_path, DetectorOptions options = {});

  /// `depth` in metres (0 = no depth), of the camera's size; `empty_bin`:
  /// the empty bin seen by the same camera (metres), or null for no crop.
  /// Throws pprnet::Error when sizes differ or the empty bin holds no depth.
  PredictResult detect(const DepthImage& depth, const Camera& camera,
                       const DepthImage* empty_bin = nullptr) const;

  /// The same from files (see the header comment); `empty_bin_png` "" = no
  /// crop. Throws pprnet::Error naming an unreadable or mismatched file.
  PredictResult detect_files(const std::string& depth_png, const std::string& camera_file,
                             const std::string& empty_bin_png = "") const;

  /// The model's classes (name, symmetry, diameter, mesh when found).
  const std::vector<ClassInfo>& classes() const { return predictor_.classes(); }
  const Predictor& predictor() const { return predictor_; }
  const DetectorOptions& options() const { return options_; }

 private:
  DetectorOptions options_;
  Predictor predictor_;
};

}  // namespace pprnet::infer
