// The free-space check: a pose that puts the part where the camera saw
// through to a farther surface is flagged; a correct pose, a pose hidden
// behind the data and unobserved pixels are not.
#include "pprnet/core/error.h"
#include "pprnet/infer/free_space.h"
#include "pprnet/render/primitives.h"

#include <gtest/gtest.h>

#include <random>

namespace pprnet::infer {
namespace {

// A 60 × 40 × 6 mm plate lying 1.0 m in front of the camera (its top face
// towards the camera), on a floor 30 mm behind it; the observed cloud is the
// first surface along each pixel's ray (plate top, else floor).
struct PlateScene {
  Camera camera;
  Pose plate;  // object → camera
  PointSet xyz;
  registration::IcpModel model = registration::IcpModel::from_mesh(render::make_box(0.06, 0.04, 0.006));

  explicit PlateScene(bool with_floor = true) {
    camera.width = 160;
    camera.height = 120;
    camera.fu = camera.fv = 800;
    camera.cu = 80;
    camera.cv = 60;
    // Object z towards the camera: R maps object +z to camera -z.
    plate.R = axis_angle(Vec3::UnitX(), M_PI);
    plate.t = Vec3(0.0, 0.0, 1.0);
    const double top = 1.0 - 0.003, floor = 1.0 + 0.003 + 0.030;
    for (int r = 0; r < camera.height; ++r)
      for (int c = 0; c < camera.width; ++c) {
        const Vec3 on_top = camera.back_project(c, r, top);
        double z = 0;
        if (std::abs(on_top.x()) < 0.03 && std::abs(on_top.y()) < 0.02)
          z = top;
        else if (with_floor)
          z = floor;
        else
          continue;
        const Vec3 p = camera.back_project(c, r, z);
        xyz.push_back(p.cast<float>());
      }
  }
  ObservedDepth observed() const { return ObservedDepth(camera, xyz); }
  Pose moved(const Vec3& d) const { return Pose{plate.R, plate.t + d}; }
};

TEST(FreeSpace, TheTruePoseDoesNotViolate) {
  const PlateScene s;
  const auto obs = s.observed();
  EXPECT_EQ(obs.observed_pixels(), s.camera.width * s.camera.height);
  const auto c = free_space_violations(s.model, s.plate, obs, 0.004);
  EXPECT_GT(c.tested, 500);  // about the top face's share of 4000 samples
  EXPECT_LT(c.fraction(), 0.01);
}

TEST(FreeSpace, APartSlidOverTheFloorViolatesInProportionToTheOverhang) {
  const PlateScene s;
  const auto obs = s.observed();
  double previous = -1;
  for (double shift : {0.005, 0.015, 0.030}) {
    const auto c = free_space_violations(s.model, s.moved(Vec3(shift, 0, 0)), obs, 0.004);
    // The slid top face hangs over the floor on a strip of width `shift`.
    const double overhang = shift / 0.06;
    EXPECT_NEAR(c.fraction(), overhang, 0.05) << "shift " << shift;
    EXPECT_GT(c.fraction(), previous);
    previous = c.fraction();
  }
}

TEST(FreeSpace, HiddenPosesAndUnobservedPixelsAreNoEvidence) {
  const PlateScene s;
  const auto obs = s.observed();
  // Behind the observed surface: hidden, consistent.
  EXPECT_EQ(free_space_violations(s.model, s.moved(Vec3(0, 0, 0.02)), obs, 0.004).violations, 0);
  // Without the floor nothing was observed around the plate: a slide has no
  // evidence against it (and the samples off the data are not tested).
  const PlateScene bare(false);
  const auto bare_obs = bare.observed();
  const auto c = free_space_violations(bare.model, bare.moved(Vec3(0.015, 0, 0)), bare_obs, 0.004);
  EXPECT_GT(c.tested, 0);
  EXPECT_LT(c.fraction(), 0.01);
  // No points at all: nothing tested.
  const ObservedDepth empty(s.camera, PointSet{});
  EXPECT_EQ(free_space_violations(s.model, s.plate, empty, 0.004).tested, 0);
  EXPECT_EQ(empty.near_depth(-5, 3), std::numeric_limits<float>::infinity());
}

TEST(FreeSpace, TheToleranceSeparatesNoiseFromViolation) {
  const PlateScene s;
  const auto obs = s.observed();
  const Pose nearer = s.moved(Vec3(0, 0, -0.002));  // 2 mm towards the camera
  EXPECT_LT(free_space_violations(s.model, nearer, obs, 0.004).fraction(), 0.01);
  EXPECT_GT(free_space_violations(s.model, nearer, obs, 0.001).fraction(), 0.9);
}

TEST(FreeSpace, BadArgumentsThrow) {
  const PlateScene s;
  const auto obs = s.observed();
  EXPECT_THROW(free_space_violations(s.model, s.plate, obs, -1.0), Error);
  EXPECT_THROW(free_space_violations(s.model, s.plate, obs, std::nan("")), Error);
  Camera none = s.camera;
  none.width = 0;
  EXPECT_THROW(ObservedDepth(none, s.xyz), Error);
}

}  // namespace
}  // namespace pprnet::infer
