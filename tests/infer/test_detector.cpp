// infer::Detector (the library's short entry point) against the Predictor it
// wraps: the same detections from files as from the decoded images and the
// CLI's empty-bin crop; errors name the file. Uses the shipped washer model
// on a tiny generated dataset (torch-free test file).
#include "infer/infer_test_util.h"
#include "pprnet/cloud/point_cloud.h"
#include "pprnet/core/error.h"
#include "pprnet/data/scene_crop.h"
#include "pprnet/infer/detector.h"
#include "pprnet/infer/settings_json.h"
#include "pprnet/io/camera_io.h"
#include "pprnet/io/png_io.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <string>

namespace pprnet::infer {
namespace {

namespace fs = std::filesystem;

const std::string kModel = std::string(PPRNET_SOURCE_DIR) + "/models/washer/model.ckpt";

// Thresholds that let detections through on parts the model was not trained on.
DetectorOptions permissive() {
  DetectorOptions o;
  o.setup.threads = 1;
  o.model_settings = false;  // these, not the washer model's inference.json
  o.predict.visibility_threshold = -1e9f;
  o.predict.min_bin_freq = 1;
  o.predict.min_members = 1;
  o.predict.bandwidth = 0.05;
  return o;
}

void expect_same(const PredictResult& a, const PredictResult& b) {
  EXPECT_EQ(a.cloud_points, b.cloud_points);
  ASSERT_EQ(a.detections.size(), b.detections.size());
  for (size_t k = 0; k < a.detections.size(); ++k) {
    EXPECT_EQ(a.detections[k].T_world_obj.t, b.detections[k].T_world_obj.t) << k;
    EXPECT_EQ(a.detections[k].T_world_obj.R, b.detections[k].T_world_obj.R) << k;
    EXPECT_EQ(a.detections[k].score, b.detections[k].score) << k;
    EXPECT_EQ(a.detections[k].class_name, b.detections[k].class_name) << k;
  }
}

TEST(Detector, TheModelsOwnSettingsApplyUnlessOwnOrOff) {
  // models/washer/inference.json sets (among others) min_bin_freq and the
  // visibility threshold; a Detector uses them as `pprnet predict` does.
  if (!fs::exists(kModel)) GTEST_SKIP() << "no " << kModel;
  const auto s = load_model_settings(kModel);
  ASSERT_TRUE(s.has_value());
  ASSERT_TRUE(s->values.contains("min_bin_freq") && s->values.contains("visibility_threshold"));
  const int file_freq = s->values["min_bin_freq"].get<int>();
  const float file_vis = s->values["visibility_threshold"].get<float>();
  DetectorOptions o;
  o.setup.threads = 1;
  o.predict.min_bin_freq = file_freq + 7;
  o.predict.visibility_threshold = file_vis + 0.25f;
  {
    const Detector d(kModel, o);
    EXPECT_EQ(d.options().predict.min_bin_freq, file_freq);
    EXPECT_EQ(d.options().predict.visibility_threshold, file_vis);
  }
  o.own_settings = {"min_bin_freq"};
  {
    const Detector d(kModel, o);
    EXPECT_EQ(d.options().predict.min_bin_freq, file_freq + 7);
    EXPECT_EQ(d.options().predict.visibility_threshold, file_vis);
  }
  o.model_settings = false;
  {
    const Detector d(kModel, o);
    EXPECT_EQ(d.options().predict.min_bin_freq, file_freq + 7);
    EXPECT_EQ(d.options().predict.visibility_threshold, file_vis + 0.25f);
  }
}

TEST(Detector, FilesImagesAndThePredictorAgree) {
  if (!fs::exists(kModel)) GTEST_SKIP() << "no " << kModel;
  const fs::path root = testing::temp_root("detector");
  const std::string dir = (root / "data").string();
  testing::make_tiny_dataset(dir, 3, 3);
  const data::SileaneDataset ds(dir);
  const std::string scene = ds.scene_names().back();
  const std::string depth_png = ds.depth_path(scene);
  const std::string camera_file = (fs::path(dir) / "camera_params.txt").string();
  const std::string empty_png = ds.empty_depth_path(scene);
  ASSERT_FALSE(empty_png.empty());

  const DetectorOptions o = permissive();
  const Detector detector(kModel, o);
  ASSERT_EQ(detector.classes().size(), 1u);
  EXPECT_EQ(detector.classes()[0].name, "washer");

  // From files, with the empty-bin crop.
  const PredictResult from_files = detector.detect_files(depth_png, camera_file, empty_png);
  EXPECT_FALSE(from_files.detections.empty());
  // The same from decoded images.
  const Camera cam = io::read_camera_params(camera_file);
  const DepthImage depth = ds.read_depth(scene);
  const DepthImage empty = *ds.read_empty_depth(scene);
  expect_same(detector.detect(depth, cam, &empty), from_files);
  // The same as the Predictor with the crop `pprnet predict --empty-bin` builds.
  const cloud::EmptyBin reference = data::read_empty_bin(empty_png, cam);
  const cloud::CropOptions crop = cloud::empty_bin_crop(reference);
  expect_same(detector.predictor().predict_depth(depth, cam, o.predict, crop), from_files);

  // No empty bin: no crop, the bin's points reach the network.
  const PredictResult uncropped = detector.detect_files(depth_png, camera_file);
  expect_same(detector.detect(depth, cam), uncropped);
  EXPECT_GT(uncropped.cloud_points, from_files.cloud_points);

  // Errors name what is wrong.
  try {
    detector.detect_files(depth_png, (root / "nowhere.txt").string());
    FAIL() << "a missing camera file was accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("nowhere.txt"), std::string::npos) << e.what();
  }
  const DepthImage small(cam.width / 2, cam.height / 2);
  EXPECT_THROW(detector.detect(depth, cam, &small), Error);
  try {
    const Detector missing((root / "missing.ckpt").string());
    FAIL() << "a missing model was accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("missing.ckpt"), std::string::npos) << e.what();
  }
  fs::remove_all(root);
}

}  // namespace
}  // namespace pprnet::infer
