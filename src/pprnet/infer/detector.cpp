#include "pprnet/infer/detector.h"

#include "pprnet/cloud/point_cloud.h"
#include "pprnet/core/error.h"
#include "pprnet/infer/settings_json.h"

namespace pprnet::infer {

Detector::Detector(const std::string& model_path, DetectorOptions options)
    : options_(std::move(options)), predictor_(model_path, options_.setup) {
  if (options_.model_settings)
    if (const auto s = load_model_settings(model_path))
      options_.predict = apply_model_settings(*s, options_.predict, options_.own_settings);
  options_.predict.validate();
  PPRNET_CHECK(options_.empty_bin_margin >= 0 && options_.empty_bin_sigmas >= 0 &&
                   options_.empty_bin_median_radius >= 0,
               "Detector: the empty-bin margin, sigmas and median radius must be >= 0");
}

PredictResult Detector::detect(const DepthImage& depth, const Camera& camera,
                               const DepthImage* empty_bin) const {
  if (empty_bin == nullptr) return predictor_.predict_depth(depth, camera, options_.predict);
  PPRNET_CHECK(empty_bin->width == depth.width && empty_bin->height == depth.height,
               "Detector: the empty bin is {}x{}, the depth image {}x{}", empty_bin->width,
               empty_bin->height, depth.width, depth.height);
  // The reference must outlive the crop options that point to it.
  const cloud::EmptyBin reference =
      cloud::make_empty_bin({empty_bin}, options_.empty_bin_median_radius);
  const cloud::CropOptions crop =
      cloud::empty_bin_crop(reference, options_.empty_bin_margin, options_.empty_bin_sigmas);
  return predictor_.predict_depth(depth, camera, options_.predict, crop);
}

PredictResult Detector::detect_files(const std::string& depth_png, const std::string& camera_file,
                                     const std::string& empty_bin_png) const {
  const Camera camera = io::read_camera_params(camera_file);
  const Image16 raw = io::read_png16(depth_png);
  PPRNET_CHECK(raw.width == camera.width && raw.height == camera.height,
               "{}: {}x{} pixels, the camera ({}) is {}x{}", depth_png, raw.width, raw.height,
               camera_file, camera.width, camera.height);
  const DepthImage depth = io::decode_depth_image(raw, camera.clip_start, camera.clip_end);
  if (empty_bin_png.empty()) return predictor_.predict_depth(depth, camera, options_.predict);
  const cloud::EmptyBin reference =
      data::read_empty_bin(empty_bin_png, camera, options_.empty_bin_median_radius);
  const cloud::CropOptions crop =
      cloud::empty_bin_crop(reference, options_.empty_bin_margin, options_.empty_bin_sigmas);
  return predictor_.predict_depth(depth, camera, options_.predict, crop);
}

}  // namespace pprnet::infer
