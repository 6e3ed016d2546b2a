// Normal estimation (cloud/normals.h): planes and spheres by construction,
// orientation towards the camera, rotation equivariance, degenerate and bad
// input.
#include "pprnet/cloud/normals.h"
#include "pprnet/core/error.h"
#include "pprnet/geometry/image.h"

#include <algorithm>
#include <cstdio>

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>

namespace pprnet::cloud {
namespace {

// n points on the plane through `origin` spanned by u, v (a w × w square).
PointSet plane_points(const Vec3f& origin, const Vec3f& u, const Vec3f& v, double w, size_t n,
                      uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<float> uni(-0.5f, 0.5f);
  PointSet p(n);
  for (auto& x : p) x = origin + static_cast<float>(w) * (uni(rng) * u + uni(rng) * v);
  return p;
}

TEST(Normals, APlaneGivesItsNormalTurnedTowardsTheCamera) {
  std::mt19937_64 rng(3);
  std::normal_distribution<float> g;
  for (int trial = 0; trial < 20; ++trial) {
    // A random tilted plane in front of the camera (z > 0), tilt below 70°.
    Vec3f nrm;
    do {
      nrm = Vec3f(g(rng), g(rng), g(rng)).normalized();
    } while (std::abs(nrm.z()) < 0.35f);
    const Vec3f u = nrm.unitOrthogonal(), v = nrm.cross(u);
    const Vec3f origin(0.1f * g(rng), 0.1f * g(rng), 1.0f);
    const PointSet pts = plane_points(origin, u, v, 0.2, 2000, 10 + trial);
    const PointSet n = estimate_normals(pts);
    ASSERT_EQ(n.size(), pts.size());
    const Vec3f expected = nrm.z() < 0 ? nrm : Vec3f(-nrm);  // towards the camera: n · p < 0
    for (size_t i = 0; i < n.size(); ++i) {
      EXPECT_NEAR(n[i].norm(), 1.0f, 1e-5f);
      EXPECT_LT(n[i].dot(pts[i]), 0.0f) << "normal " << i << " faces away from the camera";
      EXPECT_GT(n[i].dot(expected), 0.9999f) << "trial " << trial << " point " << i;
    }
  }
}

TEST(Normals, ASphereFacingTheCameraGivesRadialNormals) {
  // The camera-facing cap of a 5 cm sphere at 0.8 m: normal = (p − c) / r.
  const Vec3f c(0.02f, -0.01f, 0.8f);
  const float r = 0.05f;
  std::mt19937_64 rng(5);
  std::normal_distribution<float> g;
  PointSet pts;
  while (pts.size() < 20000) {
    Vec3f d(g(rng), g(rng), g(rng));
    d.normalize();
    if (d.z() < -0.3f) pts.push_back(c + r * d);  // towards the camera
  }
  const PointSet n = estimate_normals(pts);
  double worst = 1;
  for (size_t i = 0; i < pts.size(); ++i)
    worst = std::min<double>(worst, n[i].dot((pts[i] - c) / r));
  EXPECT_GT(worst, std::cos(3.0 * M_PI / 180));  // within 3° everywhere
}

TEST(Normals, RotatingTheCloudAboutTheCameraRotatesItsNormals) {
  // n(R p) = R n(p) for a rotation about the camera (the orientation rule
  // n · p < 0 is invariant), on a bent surface with varied normals.
  std::mt19937_64 rng(8);
  std::uniform_real_distribution<float> uni(-0.1f, 0.1f);
  PointSet pts(3000);
  for (auto& p : pts) {
    const float x = uni(rng), y = uni(rng);
    p = Vec3f(x, y, 0.9f + 4.0f * x * x - 2.0f * x * y);
  }
  const Eigen::Matrix3f R = Eigen::AngleAxisf(0.4f, Vec3f(1, 2, 0.5f).normalized()).matrix();
  PointSet rotated(pts.size());
  for (size_t i = 0; i < pts.size(); ++i) rotated[i] = R * pts[i];
  const PointSet a = estimate_normals(pts), b = estimate_normals(rotated);
  for (size_t i = 0; i < pts.size(); ++i) EXPECT_GT(b[i].dot(R * a[i]), 0.9999f) << i;
}

// A depth image of a heap-like scene: a tilted floor, a sphere cap resting
// on it and a box 2 cm above it (depth steps at its edges), seen by the
// Siléane camera at ≈ 1.1 m — surfaces tilted up to ≈ 75°, and edges.
DepthImage heap_depth(const Camera& cam) {
  DepthImage d(cam.width, cam.height, 1, 0.f);
  const Vec3 sphere(0.0, 0.0, 1.05);
  const double rs = 0.06;
  for (int y = 0; y < cam.height; ++y)
    for (int x = 0; x < cam.width; ++x) {
      const Vec3 ray = cam.back_project(x, y, 1.0);  // z = 1
      // Floor: the plane 0.3 x + 0.1 y + z = 1.15 (camera frame).
      double z = 1.15 / (0.3 * ray.x() + 0.1 * ray.y() + 1.0);
      // Sphere: nearest intersection of the ray with it.
      const Vec3 dir = ray.normalized();
      const double b = dir.dot(sphere), c = sphere.squaredNorm() - rs * rs, disc = b * b - c;
      if (disc > 0) z = std::min(z, (b - std::sqrt(disc)) * dir.z());
      const Vec3 p = ray * z;
      if (p.x() > 0.08 && p.x() < 0.14 && p.y() > -0.05 && p.y() < 0.05) z -= 0.02;
      d(x, y) = static_cast<float>(z);
    }
  return d;
}

double angle_deg(const Vec3f& a, const Vec3f& b) {
  return std::acos(std::clamp<double>(a.dot(b), -1.0, 1.0)) * 180 / M_PI;
}

TEST(Normals, ThePixelGridAgreesWithTheTreeOnADepthImage) {
  const Camera cam;
  const PointCloud cloud = depth_to_cloud(heap_depth(cam), cam);
  ASSERT_GT(cloud.size(), 100000u);
  ASSERT_TRUE(normals_use_pixel_grid(cloud, cam));
  std::vector<int32_t> at;
  for (size_t i = 0; i < cloud.size(); i += 7) at.push_back(static_cast<int32_t>(i));
  at.push_back(at[5]);  // a repeat
  for (size_t k : {16u, 64u}) {
    NormalOptions o;
    o.k = k;
    const PointSet grid = estimate_normals_at(cloud, cam, at, o);
    const PointSet tree = estimate_normals(cloud.points, o);
    ASSERT_EQ(grid.size(), at.size());
    EXPECT_EQ(grid.back(), grid[5]);
    std::vector<double> err;
    for (size_t j = 0; j < at.size(); ++j) {
      EXPECT_NEAR(grid[j].norm(), 1.0f, 1e-5f);
      EXPECT_LT(grid[j].dot(cloud.points[static_cast<size_t>(at[j])]), 0.f);
      err.push_back(angle_deg(grid[j], tree[static_cast<size_t>(at[j])]));
    }
    std::sort(err.begin(), err.end());
    std::printf("grid against tree, k %zu: median %.3f°, 99th percentile %.3f°, worst %.1f°\n", k,
                err[err.size() / 2], err[err.size() * 99 / 100], err.back());
    EXPECT_LT(err[err.size() / 2], 0.1) << "k " << k << ": median";
    EXPECT_LT(err[err.size() * 99 / 100], 1.0) << "k " << k << ": 99th percentile";
  }
}

TEST(Normals, CloudsWithoutDistinctPixelsUseTheTree) {
  const Camera cam;
  PointCloud cloud = depth_to_cloud(heap_depth(cam), cam);
  std::vector<int32_t> at{0, 1000, 50000, 1000};
  const PointSet tree = estimate_normals(cloud.points);
  auto expect_tree = [&](const PointCloud& c) {
    ASSERT_FALSE(normals_use_pixel_grid(c, cam));
    const PointSet n = estimate_normals_at(c, cam, at);
    for (size_t j = 0; j < at.size(); ++j) EXPECT_EQ(n[j], tree[static_cast<size_t>(at[j])]);
  };
  PointCloud no_pixels = cloud;
  no_pixels.pixel.clear();  // a PLY
  expect_tree(no_pixels);
  PointCloud repeated = cloud;
  repeated.pixel[3] = repeated.pixel[4];
  expect_tree(repeated);
  PointCloud other_camera = cloud;
  Camera small = cam;
  small.width = 100;  // the pixels lie outside its image
  ASSERT_FALSE(normals_use_pixel_grid(other_camera, small));
  EXPECT_THROW(estimate_normals_at(cloud, cam, {static_cast<int32_t>(cloud.size())}), Error);
  EXPECT_THROW(estimate_normals_at(cloud, cam, {-1}), Error);
  cloud.points[9].x() = std::numeric_limits<float>::infinity();
  EXPECT_THROW(estimate_normals_at(cloud, cam, {0}), Error);
}

TEST(Normals, ThePixelGridGivesAPlanesNormal) {
  // A tilted plane filling the image: every grid normal is the plane's.
  const Camera cam;
  DepthImage d(cam.width, cam.height, 1, 0.f);
  const Vec3 nrm = Vec3(0.4, -0.5, -1).normalized();  // towards the camera
  for (int y = 0; y < cam.height; ++y)
    for (int x = 0; x < cam.width; ++x) {
      const Vec3 ray = cam.back_project(x, y, 1.0);
      d(x, y) = static_cast<float>(-1.0 / nrm.dot(ray));  // n · p = −1
    }
  const PointCloud cloud = depth_to_cloud(d, cam);
  std::vector<int32_t> at;
  for (size_t i = 0; i < cloud.size(); i += 97) at.push_back(static_cast<int32_t>(i));
  const PointSet n = estimate_normals_at(cloud, cam, at);
  for (size_t j = 0; j < at.size(); ++j)
    ASSERT_GT(n[j].dot(nrm.cast<float>()), 0.9999f) << "point " << at[j];
}

TEST(Normals, DegenerateCloudsFaceTheCamera) {
  // Fewer than three points, or all neighbours one point: towards the camera.
  EXPECT_TRUE(estimate_normals({}).empty());
  const PointSet two{Vec3f(0, 0, 1), Vec3f(0.3f, 0.4f, 0)};
  const PointSet n2 = estimate_normals(two);
  EXPECT_TRUE(n2[0].isApprox(Vec3f(0, 0, -1)));
  EXPECT_TRUE(n2[1].isApprox(Vec3f(-0.6f, -0.8f, 0)));
  const PointSet same(10, Vec3f(0, 0.6f, 0.8f));
  for (const auto& n : estimate_normals(same)) EXPECT_TRUE(n.isApprox(Vec3f(0, -0.6f, -0.8f)));
  const PointSet at_origin(4, Vec3f::Zero());
  for (const auto& n : estimate_normals(at_origin)) EXPECT_TRUE(n.isApprox(Vec3f(0, 0, -1)));
}

TEST(Normals, BadInputIsNamed) {
  PointSet pts = plane_points(Vec3f(0, 0, 1), Vec3f::UnitX(), Vec3f::UnitY(), 0.1, 50, 1);
  pts[17].y() = std::numeric_limits<float>::quiet_NaN();
  try {
    estimate_normals(pts);
    FAIL() << "a NaN point was accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("point 17 is not finite"), std::string::npos) << e.what();
  }
  NormalOptions o;
  o.k = 2;
  EXPECT_THROW(estimate_normals({Vec3f(0, 0, 1)}, o), Error);
}

}  // namespace
}  // namespace pprnet::cloud
