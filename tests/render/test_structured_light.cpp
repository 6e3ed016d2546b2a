// The structured-light sensor model: projector shadows by ray casting
// (Renderer::lit_mask), the matching-window rule, determinism, bad options.
#include "pprnet/core/error.h"
#include "pprnet/render/primitives.h"
#include "pprnet/render/renderer.h"
#include "pprnet/render/sensor_model.h"

#include <gtest/gtest.h>
#include <omp.h>

#include <cmath>
#include <string>

using namespace pprnet;
using namespace pprnet::render;

namespace {

// Looks straight down from (0, 0, height): camera x = world x, y = −world y.
Camera down_camera(int w, int h, double f, double height) {
  Camera c;
  c.width = w;
  c.height = h;
  c.fu = c.fv = f;
  c.cu = (w - 1) / 2.0;
  c.cv = (h - 1) / 2.0;
  c.clip_start = 0.3;
  c.clip_end = 2.5;
  c.T_world_cam.R = Quat(0, 1, 0, 0).toRotationMatrix();
  c.T_world_cam.t = Vec3(0, 0, height);
  return c;
}

// A floor at world z = 0 (the bin) and a plate (box) whose top is at z = top.
struct StepScene {
  Renderer r;
  RenderResult rr;
  StepScene(const Camera& cam, double top, double plate_x = 0.1, double plate_y = 0.3,
            const Mat3& R = Mat3::Identity()) {
    r.set_bin(make_quad(4, 4));
    const int box = r.add_mesh(make_box(plate_x, plate_y, top));
    r.add_instance(box, Pose{R, Vec3(0, 0, top / 2)}, 1);
    RenderOptions o;
    o.compute_normals = true;
    o.compute_occlusion = false;
    rr = r.render(cam, o);
  }
};

SensorModelOptions window_only(int window, double support) {
  SensorModelOptions o = structured_light_sensor();
  o.window_px = window;
  o.window_support = support;
  o.window_tol_m = 0.004;
  o.grazing_start_deg = 89.99;
  o.sigma_a_m = o.sigma_b_per_m = 0;
  o.quantize = false;
  return o;
}

}  // namespace

// The projector's shadow of a plate on the floor is f·b·Δz/(z1·z2) pixels
// wide (≈ f·b·Δz/z²): z1, z2 the depths of the plate top and the floor.
TEST(StructuredLight, ShadowWidthOfAStepMatchesTheFormula) {
  const double f = 500, H = 1.0;
  const Camera cam = down_camera(240, 120, f, H);
  for (double dz : {0.05, 0.1, 0.2}) {
    for (double b : {0.05, 0.1, 0.2}) {
      StepScene s(cam, dz);
      const Image<uint8_t> lit = s.r.lit_mask(cam, s.rr.depth, s.rr.normals, {Vec3(b, 0, 0)});
      const int y = cam.height / 2;
      int shadow = 0;
      for (int x = 0; x < cam.width; ++x) {
        const double z = s.rr.depth(x, y);
        ASSERT_GT(z, 0);
        if (std::abs(z - H) < 1e-4 && !lit(x, y)) ++shadow;
        if (std::abs(z - (H - dz)) < 1e-4) {
          EXPECT_TRUE(lit(x, y)) << "plate top shadowed at " << x;
        }
      }
      const double expected = f * b * dz / ((H - dz) * H);
      EXPECT_NEAR(shadow, expected, 1.0) << "dz " << dz << " b " << b;
      EXPECT_GT(shadow, 0);
    }
  }
}

// With the emitter at the camera's own centre every visible point is lit;
// a floor alone is lit everywhere from any projector position above it.
TEST(StructuredLight, LitMaskOnSimpleGeometry) {
  const Camera cam = down_camera(160, 120, 300, 1.0);
  StepScene s(cam, 0.1);
  const Image<uint8_t> at_camera = s.r.lit_mask(cam, s.rr.depth, s.rr.normals, {Vec3(0, 0, 0)});
  for (size_t i = 0; i < at_camera.data.size(); ++i)
    ASSERT_EQ(at_camera.data[i], s.rr.depth.data[i] > 0 ? 1 : 0) << "pixel " << i;

  Renderer floor_only;
  floor_only.set_bin(make_quad(4, 4));
  RenderOptions o;
  o.compute_occlusion = false;
  const RenderResult fr = floor_only.render(cam, o);
  const Image<uint8_t> lit = floor_only.lit_mask(cam, fr.depth, {}, {Vec3(0.3, -0.2, 0.1)});
  int64_t n = 0;
  for (uint8_t v : lit.data) n += v;
  EXPECT_EQ(n, static_cast<int64_t>(cam.width) * cam.height);

  // Two emitters on opposite sides: shadows on both sides of the plate.
  const Image<uint8_t> one = s.r.lit_mask(cam, s.rr.depth, s.rr.normals, {Vec3(0.1, 0, 0)});
  const Image<uint8_t> two =
      s.r.lit_mask(cam, s.rr.depth, s.rr.normals, {Vec3(0.1, 0, 0), Vec3(-0.1, 0, 0)});
  int64_t n1 = 0, n2 = 0;
  for (size_t i = 0; i < one.data.size(); ++i) {
    n1 += !one.data[i];
    n2 += !two.data[i];
    if (two.data[i]) {
      EXPECT_TRUE(one.data[i]);  // lit by both ⊂ lit by one
    }
  }
  EXPECT_GT(n2, n1 + n1 / 2);
}

// The matching window: a strip k pixels wide survives (somewhere) iff
// k·w ≥ support·w² (its best-placed pixel sees k full columns of the
// window); a pixel d columns from a big step keeps min(w, r + 1 + d)
// columns of support.
TEST(StructuredLight, MatchingWindowTearsThinStripsAndErodesEdges) {
  const Camera cam = down_camera(60, 40, 100, 1.0);
  for (int w : {3, 5, 7}) {
    for (double support : {0.4, 0.5, 0.7}) {
      const SensorModelOptions o = window_only(w, support);
      for (int k = 1; k <= 8; ++k) {
        DepthImage ideal(cam.width, cam.height, 1, 1.0f);
        for (int y = 0; y < cam.height; ++y)
          for (int x = 20; x < 20 + k; ++x) ideal(x, y) = 0.95f;
        const DepthImage out = apply_sensor_model(ideal, {}, cam, o);
        const int y = cam.height / 2;
        int kept = 0;
        for (int x = 20; x < 20 + k; ++x) kept += out(x, y) > 0;
        const bool expect_kept = k * w >= support * w * w - 1e-9;
        EXPECT_EQ(kept > 0, expect_kept)
            << "window " << w << " support " << support << " strip " << k;
      }
      // A step at column 30: left half near, right half far.
      DepthImage step(cam.width, cam.height, 1, 1.0f);
      for (int y = 0; y < cam.height; ++y)
        for (int x = 0; x < 30; ++x) step(x, y) = 0.9f;
      const DepthImage out = apply_sensor_model(step, {}, cam, o);
      const int r = w / 2, y = cam.height / 2;
      for (int d = 0; d < 6; ++d) {
        const bool expect_kept = std::min(w, r + 1 + d) * w >= support * w * w - 1e-9;
        EXPECT_EQ(out(29 - d, y) > 0, expect_kept) << "near side, d " << d;
        EXPECT_EQ(out(30 + d, y) > 0, expect_kept) << "far side, d " << d;
      }
    }
  }
}

// Same seed → same output for any thread count; another seed → other noise.
TEST(StructuredLight, DeterministicForAnyThreadCount) {
  const Camera cam = down_camera(200, 150, 300, 1.0);
  const Mat3 tilt = Eigen::AngleAxisd(0.5, Vec3::UnitY()).toRotationMatrix();
  StepScene s(cam, 0.15, 0.3, 0.3, tilt);
  SensorModelOptions o = structured_light_sensor();
  o.grazing_start_deg = 20;  // some random grazing dropout
  o.seed = 7;
  const int saved = omp_get_max_threads();
  omp_set_num_threads(1);
  const Image<uint8_t> lit1 =
      s.r.lit_mask(cam, s.rr.depth, s.rr.normals, sensor_emitters(o), o.shadow_epsilon_m, 1);
  const DepthImage a = apply_sensor_model(s.rr.depth, s.rr.normals, cam, o, lit1);
  omp_set_num_threads(2);
  const Image<uint8_t> lit2 =
      s.r.lit_mask(cam, s.rr.depth, s.rr.normals, sensor_emitters(o), o.shadow_epsilon_m, 2);
  const DepthImage b = apply_sensor_model(s.rr.depth, s.rr.normals, cam, o, lit2);
  omp_set_num_threads(saved);
  EXPECT_EQ(lit1.data, lit2.data);
  EXPECT_EQ(a.data, b.data);
  int64_t dropped = 0, valid = 0;
  for (size_t i = 0; i < a.data.size(); ++i) {
    valid += s.rr.depth.data[i] > 0;
    dropped += s.rr.depth.data[i] > 0 && !(a.data[i] > 0);
  }
  EXPECT_GT(dropped, 0);
  EXPECT_LT(dropped, valid);
  o.seed = 8;
  const DepthImage c = apply_sensor_model(s.rr.depth, s.rr.normals, cam, o, lit1);
  EXPECT_NE(a.data, c.data);
}

// Bad options: a pprnet::Error naming the field.
TEST(StructuredLight, BadOptionsNameTheField) {
  const auto expect_error = [](SensorModelOptions o, const std::string& field) {
    try {
      validate_sensor_options(o);
      ADD_FAILURE() << "no error for " << field;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(field), std::string::npos) << e.what();
    }
  };
  SensorModelOptions o = structured_light_sensor();
  o.window_px = 4;
  expect_error(o, "window_px");
  o = structured_light_sensor();
  o.window_support = 1.5;
  expect_error(o, "window_support");
  o = structured_light_sensor();
  o.window_tol_m = 0;
  expect_error(o, "window_tol_m");
  o = structured_light_sensor();
  o.baseline_m = Vec3::Zero();
  expect_error(o, "baseline_m");
  o = structured_light_sensor();
  o.shadow_epsilon_m = -1;
  expect_error(o, "shadow_epsilon_m");

  const Camera cam = down_camera(20, 10, 50, 1.0);
  const DepthImage ideal(cam.width, cam.height, 1, 1.0f);
  const Image<uint8_t> wrong(5, 5, 1, 1);
  try {
    apply_sensor_model(ideal, {}, cam, structured_light_sensor(), wrong);
    ADD_FAILURE() << "no error for a lit mask of the wrong size";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("lit mask"), std::string::npos) << e.what();
  }
  Renderer r;
  r.set_bin(make_quad(1, 1));
  const DepthImage small(3, 3, 1, 1.0f);
  EXPECT_THROW(r.lit_mask(cam, small, {}, {Vec3(0.1, 0, 0)}), Error);
}
