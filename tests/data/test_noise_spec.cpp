// data::parse_noise_spec: the sensor models and their keys (CLI --noise).
#include "pprnet/core/error.h"
#include "pprnet/data/generate.h"

#include <gtest/gtest.h>

#include <cmath>
#include <string>

using namespace pprnet;
using pprnet::render::SensorKind;

namespace {
std::string error_of(const std::string& spec) {
  bool noise = false;
  render::SensorModelOptions s;
  try {
    data::parse_noise_spec(spec, noise, s);
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}
}  // namespace

TEST(NoiseSpec, DefaultIsTheFittedStructuredLightModel) {
  bool noise = false;
  render::SensorModelOptions s;
  data::parse_noise_spec("default", noise, s);
  EXPECT_TRUE(noise);
  const render::SensorModelOptions fitted = render::structured_light_sensor();
  EXPECT_EQ(s.model, SensorKind::kStructuredLight);
  EXPECT_EQ(s.baseline_m, fitted.baseline_m);
  EXPECT_EQ(s.window_px, fitted.window_px);
  data::parse_noise_spec("none", noise, s);
  EXPECT_FALSE(noise);
  // Generation defaults to it too.
  EXPECT_EQ(data::GenerateOptions{}.sensor.model, SensorKind::kStructuredLight);
  EXPECT_EQ(data::SceneRenderOptions{}.sensor.model, SensorKind::kStructuredLight);
}

TEST(NoiseSpec, StructuredLightKeys) {
  bool noise = false;
  render::SensorModelOptions s;
  data::parse_noise_spec(
      "model=structured-light,baseline=0.2,baseline_angle=90,baseline_z=0.01,window=7,support=0.6,"
      "window_tol=0.003,second_camera=1,second_x=-0.1,shadow_eps=0.001,sigma_a=0.0005",
      noise, s);
  EXPECT_EQ(s.model, SensorKind::kStructuredLight);
  EXPECT_NEAR(s.baseline_m.x(), 0.0, 1e-12);
  EXPECT_NEAR(s.baseline_m.y(), 0.2, 1e-12);
  EXPECT_DOUBLE_EQ(s.baseline_m.z(), 0.01);
  EXPECT_EQ(s.window_px, 7);
  EXPECT_DOUBLE_EQ(s.window_support, 0.6);
  EXPECT_DOUBLE_EQ(s.window_tol_m, 0.003);
  EXPECT_TRUE(s.use_second_camera);
  EXPECT_DOUBLE_EQ(s.second_camera_m.x(), -0.1);
  EXPECT_DOUBLE_EQ(s.shadow_epsilon_m, 0.001);
  EXPECT_DOUBLE_EQ(s.sigma_a_m, 0.0005);
  data::parse_noise_spec("baseline_x=0.05,baseline_y=-0.02", noise, s);
  EXPECT_EQ(s.model, SensorKind::kStructuredLight);
  EXPECT_DOUBLE_EQ(s.baseline_m.x(), 0.05);
  EXPECT_DOUBLE_EQ(s.baseline_m.y(), -0.02);
}

// Specs written before the structured-light model still mean the band model.
TEST(NoiseSpec, BandModelStaysBackwardCompatible) {
  bool noise = false;
  render::SensorModelOptions s;
  data::parse_noise_spec("edge_band=3,edge_dropout=1", noise, s);
  EXPECT_EQ(s.model, SensorKind::kBand);
  EXPECT_EQ(s.edge_band_px, 3);
  EXPECT_DOUBLE_EQ(s.edge_dropout_prob, 1.0);
  data::parse_noise_spec("model=band", noise, s);
  EXPECT_EQ(s.model, SensorKind::kBand);
  EXPECT_EQ(s.edge_band_px, render::SensorModelOptions{}.edge_band_px);
}

TEST(NoiseSpec, BadSpecsNameTheKey) {
  EXPECT_NE(error_of("model=laser").find("model"), std::string::npos);
  EXPECT_NE(error_of("window=4").find("window"), std::string::npos);
  EXPECT_NE(error_of("support=1.5").find("support"), std::string::npos);
  EXPECT_NE(error_of("baseline=-1").find("baseline"), std::string::npos);
  EXPECT_NE(error_of("model=band,window=5").find("window"), std::string::npos);
  EXPECT_NE(error_of("model=structured-light,edge_band=2").find("edge_band"), std::string::npos);
  EXPECT_NE(error_of("baseline_x=0,baseline_y=0").find("baseline_m"), std::string::npos);
  EXPECT_NE(error_of("bogus=1").find("bogus"), std::string::npos);
  EXPECT_NE(error_of("window").find("key=value"), std::string::npos);
}
