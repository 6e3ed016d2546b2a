// The empty-bin reference and crop kinds (cloud/point_cloud.h).
#include "pprnet/cloud/point_cloud.h"
#include "pprnet/core/error.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

namespace pprnet::cloud {
namespace {

Camera flat_camera(int w = 80, int h = 60) {
  Camera c;
  c.width = w;
  c.height = h;
  c.fu = c.fv = 100;
  c.cu = (w - 1) / 2.0;
  c.cv = (h - 1) / 2.0;
  c.clip_start = 0.5;
  c.clip_end = 2.0;
  c.T_world_cam.R = Eigen::Vector3d(1, -1, -1).asDiagonal();
  c.T_world_cam.t = Vec3(0, 0, 1.3);
  return c;
}

// A floor 1.3 m away, with Gaussian noise σ and a fraction of holes.
DepthImage noisy_floor(const Camera& c, double sigma, double holes, uint64_t seed) {
  DepthImage d(c.width, c.height, 1, 0.0f);
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> n(0, sigma);
  std::uniform_real_distribution<double> u(0, 1);
  for (auto& z : d.data) z = u(rng) < holes ? 0.0f : static_cast<float>(1.3 + n(rng));
  return d;
}

TEST(CropKind, ParsesEveryNameAndRefusesOthers) {
  for (CropKind k : {CropKind::EmptyBin, CropKind::BinBox, CropKind::None,
                     CropKind::OracleSegmentation})
    EXPECT_EQ(parse_crop_kind(to_string(k)), k);
  EXPECT_EQ(parse_crop_kind("segmentation"), CropKind::OracleSegmentation);  // old name
  try {
    parse_crop_kind("mask");
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("'mask'"), std::string::npos) << e.what();
  }
}

TEST(EmptyBinReference, MedianOfCapturesAndWindowRemovesNoiseAndFillsHoles) {
  const Camera c = flat_camera();
  const double sigma = 0.0017;  // the sensor model's σ at 1.3 m
  const DepthImage a = noisy_floor(c, sigma, 0.05, 1);
  const DepthImage ref = empty_bin_reference({&a}, 2);
  double s2 = 0;
  size_t n = 0, holes = 0;
  for (size_t p = 0; p < ref.data.size(); ++p) {
    if (ref.data[p] == 0) {
      ++holes;
      continue;
    }
    s2 += (ref.data[p] - 1.3) * (ref.data[p] - 1.3);
    ++n;
  }
  EXPECT_EQ(holes, 0u);  // 5 % holes are all filled by the window
  // A 5×5 median of Gaussian noise: σ / 5 · sqrt(π/2) ≈ 0.25 σ; allow 0.4 σ.
  EXPECT_LT(std::sqrt(s2 / n), 0.4 * sigma);

  // Several captures: the per-pixel median, then the window.
  const DepthImage b = noisy_floor(c, sigma, 0.05, 2), d = noisy_floor(c, sigma, 0.05, 3);
  const DepthImage r0 = empty_bin_reference({&a, &b, &d}, 0);
  EXPECT_EQ(r0.width, c.width);
  for (size_t p = 0; p < r0.data.size(); ++p) {
    std::vector<float> v;
    for (const DepthImage* x : {&a, &b, &d})
      if (x->data[p] > 0) v.push_back(x->data[p]);
    if (v.empty()) {
      EXPECT_EQ(r0.data[p], 0.0f);
      continue;
    }
    std::sort(v.begin(), v.end());
    EXPECT_EQ(r0.data[p], v[v.size() / 2]);
  }
}

TEST(EmptyBinReference, LargeHolesStayWithoutReference) {
  const Camera c = flat_camera();
  DepthImage a(c.width, c.height, 1, 1.3f);
  for (int y = 10; y < 30; ++y)
    for (int x = 10; x < 30; ++x) a(x, y) = 0;  // a 20×20 shadow
  const DepthImage ref = empty_bin_reference({&a}, 2);
  EXPECT_EQ(ref(20, 20), 0.0f);  // no valid neighbour in its window
  EXPECT_EQ(ref(9, 20), 1.3f);   // the border: enough valid neighbours
}

TEST(EmptyBinReference, RefusesBadInput) {
  const Camera c = flat_camera();
  const DepthImage a(c.width, c.height, 1, 1.3f), b(10, 10, 1, 1.3f);
  EXPECT_THROW(empty_bin_reference({}, 2), Error);
  EXPECT_THROW(empty_bin_reference({&a, &b}, 2), Error);
  EXPECT_THROW(empty_bin_reference({&a}, -1), Error);
}

// The empty-bin crop on a noisy scene with a noisy empty capture: a 6 mm
// plate on the floor keeps nearly all of its pixels, and only a small share
// of the floor's noise gets through (the network is trained to reject what
// does).
TEST(EmptyBinCrop, ThinPartKeptFloorNoiseMostlyRemoved) {
  const Camera c = flat_camera(120, 90);
  const double sigma = 0.0017;
  const DepthImage empty = noisy_floor(c, sigma, 0.0, 11);
  DepthImage scene = noisy_floor(c, sigma, 0.0, 12);
  std::mt19937_64 rng(13);
  std::normal_distribution<double> n(0, sigma);
  size_t plate = 0;
  for (int y = 30; y < 60; ++y)
    for (int x = 40; x < 80; ++x) {
      scene(x, y) = static_cast<float>(1.3 - 0.006 + n(rng));  // a 6 mm thick plate
      ++plate;
    }
  const EmptyBin eb = make_empty_bin({&empty}, 2);
  // The noise measured on the capture: within 15 % of the truth.
  EXPECT_NEAR(eb.noise_sigma, sigma, 0.15 * sigma);
  const CropOptions crop = empty_bin_crop(eb);  // margin max(2 mm, 2σ̂) ≈ 3.4 mm
  EXPECT_NEAR(crop.reference_margin, 2 * eb.noise_sigma, 1e-12);
  const PointCloud pc = depth_to_cloud(scene, c, crop);
  size_t kept_plate = 0, kept_floor = 0;
  for (int32_t p : pc.pixel) {
    const int x = p % c.width, y = p / c.width;
    (x >= 40 && x < 80 && y >= 30 && y < 60 ? kept_plate : kept_floor)++;
  }
  const size_t floor = scene.num_pixels() - plate;
  EXPECT_GT(kept_plate, 0.9 * plate);    // P(noise > 3.4 − 6 mm) ≈ 94 %
  EXPECT_LT(kept_floor, 0.06 * floor);   // P(noise < −3.4 mm) ≈ 2–3 %
  // A fixed 4 mm margin on the raw capture (the old rule) loses more of the plate.
  CropOptions old = crop;
  old.reference = &empty;  // the raw capture: its noise adds to the scene's
  old.reference_margin = 0.004;
  size_t old_plate = 0;
  for (int32_t p : depth_to_cloud(scene, c, old).pixel) {
    const int x = p % c.width, y = p / c.width;
    old_plate += x >= 40 && x < 80 && y >= 30 && y < 60;
  }
  EXPECT_LT(old_plate, kept_plate);
}

}  // namespace
}  // namespace pprnet::cloud
