// pprnet/data/sensor_fit.h — fit the structured-light sensor model
// (render/sensor_model.h) to a published noisy depth picture of a scene
// whose poses are known (e.g. Siléane's bunny_3_080): which pixels have no
// depth in the reference, which in ours, how well the two masks agree.
//
// Usage:
//   data::SensorFitOptions o;
//   o.gt_file = "gt/bunny_3_080.json";
//   o.objects = {bunny};                       // ObjectSpec, with poseutils
//   o.camera = io::read_camera_params("camera_params.txt");
//   o.reference_png = "bunny_3_080_depth_colored.PNG";
//   data::SensorFitResult r = data::fit_sensor_model(o);
//   r.best.sensor  // the fitted options; r.best.iou, r.best.missing_fraction
//
// Reference pictures: colour-mapped depth (8-bit RGB/RGBA; any colour map
// whose lightness grows with depth, e.g. viridis); a pixel has no depth when
// it is transparent (alpha < 128) or white (R, G and B ≥ 240). The picture
// may be narrower than the camera image (Siléane's are 505 wide for a
// 506-pixel camera): its columns are aligned to ours by the offset (0 …
// camera width − picture width) that best correlates the picture's
// lightness with our ideal depth (on the ideal-depth picture when given).
//
// Search: coordinate search over the grids below, `rounds` times: the
// baseline (length × direction angle in the image plane), then the
// matching window (size × support × tolerance). Each candidate renders the
// noisy depth with seed 0. Score = IoU(our missing mask, theirs) −
// |our missing fraction − theirs| (higher is better).
#pragma once

#include "pprnet/data/object_source.h"
#include "pprnet/data/render_gt.h"
#include "pprnet/io/camera_io.h"
#include "pprnet/render/sensor_model.h"

#include <string>
#include <vector>

namespace pprnet::data {

struct SensorFitOptions {
  std::string gt_file;              ///< Siléane gt JSON (poses)
  std::vector<ObjectSpec> objects;  ///< class id -> object
  Camera camera = default_camera();
  Backdrop backdrop = Backdrop::kFloor;  ///< Siléane's floor is near world z = 0
  std::string reference_png;             ///< the reference noisy depth picture
  std::string reference_gt_png;          ///< its ideal depth picture (alignment); optional
  std::vector<double> baselines_m = {0.05, 0.1, 0.15, 0.175, 0.2, 0.225, 0.25, 0.3, 0.4};
  std::vector<double> angles_deg = {0,   15,  30,  45,  60,  75,  90,  105, 120, 135, 150, 165,
                                    180, 195, 210, 225, 240, 255, 270, 285, 300, 315, 330, 345};
  std::vector<int> windows_px = {1, 3, 5, 7, 9, 11};
  std::vector<double> supports = {0.3, 0.4, 0.5, 0.6, 0.7, 0.8};
  std::vector<double> tolerances_m = {0.002, 0.004, 0.008};
  int rounds = 2;
  /// Starting point and the fields not searched (noise, grazing, ...).
  render::SensorModelOptions base = render::structured_light_sensor();
  std::string picture_png;  ///< optional: masks compared (ours, theirs, both)
  bool progress = true;
};

struct SensorFitCandidate {
  render::SensorModelOptions sensor;
  double baseline_length_m = 0, baseline_angle_deg = 0;  ///< in the image plane
  double missing_fraction = 0;  ///< our pixels without depth (aligned region)
  double iou = 0;               ///< of the missing-pixel masks, [0, 1], higher is better
  double score = -1e9;          ///< iou − |missing − reference missing|
};

struct SensorFitResult {
  int reference_width = 0, reference_height = 0;
  int column_offset = 0;                      ///< reference column c = our column c + column_offset
  std::vector<double> alignment_correlation;  ///< per offset 0…W − w (Pearson)
  std::vector<int> missing_columns;           ///< our columns absent from the reference
  double reference_missing_fraction = 0;
  double ideal_missing_fraction = 0;  ///< our ideal render (no sensor model)
  SensorFitCandidate band;            ///< today's band model (defaults), for comparison
  SensorFitCandidate best;
  std::vector<SensorFitCandidate> candidates;  ///< every one evaluated, in order
};

/// Runs the fit; throws pprnet::Error (unreadable files, a reference taller
/// or wider than the camera image, empty grids).
SensorFitResult fit_sensor_model(const SensorFitOptions& opt);

/// The JSON written by `pprnet sensor fit` (alignment, reference, best, band,
/// candidates).
nlohmann::json sensor_fit_json(const SensorFitResult& r);

}  // namespace pprnet::data
