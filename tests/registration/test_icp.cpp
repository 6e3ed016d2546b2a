#include "pprnet/core/error.h"
#include "pprnet/geometry/mesh_sampling.h"
#include "pprnet/registration/icp.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

namespace pr = pprnet::registration;
using pprnet::Mat3;
using pprnet::Pose;
using pprnet::Vec3;

namespace {

constexpr double kDeg = M_PI / 180.0;

// An asymmetric closed "blob" (bumpy ellipsoid, 12 x 8 x 6 cm), outward
// counter-clockwise triangles: every pose is observable.
pprnet::TriangleMesh blob_mesh() {
  pprnet::TriangleMesh m;
  const int nu = 48, nv = 24;
  m.vertices.emplace_back(0, 0, 0.03 * 1.0);  // north pole (bump is zero there)
  for (int j = 1; j < nv; ++j) {
    const double th = M_PI * j / nv;
    for (int i = 0; i < nu; ++i) {
      const double ph = 2 * M_PI * i / nu;
      const double r = 1.0 + 0.25 * std::sin(2 * th) * std::cos(3 * ph + 0.4) +
                       0.1 * std::sin(th) * std::sin(ph);
      m.vertices.emplace_back(0.06 * r * std::sin(th) * std::cos(ph),
                              0.04 * r * std::sin(th) * std::sin(ph), 0.03 * r * std::cos(th));
    }
  }
  m.vertices.emplace_back(0, 0, -0.03);
  const int south = static_cast<int>(m.vertices.size()) - 1;
  auto id = [&](int j, int i) { return 1 + (j - 1) * nu + (i % nu); };
  for (int i = 0; i < nu; ++i) m.triangles.emplace_back(0, id(1, i), id(1, i + 1));
  for (int j = 1; j < nv - 1; ++j)
    for (int i = 0; i < nu; ++i) {
      m.triangles.emplace_back(id(j, i), id(j + 1, i), id(j + 1, i + 1));
      m.triangles.emplace_back(id(j, i), id(j + 1, i + 1), id(j, i + 1));
    }
  for (int i = 0; i < nu; ++i) m.triangles.emplace_back(south, id(nv - 1, i + 1), id(nv - 1, i));
  return m;
}

const pprnet::TriangleMesh& mesh() {
  static const pprnet::TriangleMesh m = blob_mesh();
  return m;
}

const pr::IcpModel& model() {
  static const pr::IcpModel m = pr::IcpModel::from_mesh(mesh(), 4000, 1);
  return m;
}

Mat3 random_rotation(std::mt19937_64& rng) {
  std::normal_distribution<double> nd(0.0, 1.0);
  return pprnet::Quat(nd(rng), nd(rng), nd(rng), nd(rng)).normalized().toRotationMatrix();
}

// What a camera at `cam` sees of the object at pose T: surface samples whose
// normal faces the camera, with Gaussian noise.
void add_view(const Pose& T, const Vec3& cam, double noise, uint64_t seed, pprnet::PointSet& out) {
  const auto s = pprnet::sample_surface(mesh(), 1500, seed);
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> nd(0.0, noise);
  for (size_t i = 0; i < s.size(); ++i) {
    const Vec3 p = T * s.points[i];
    if ((T.R * s.normals[i]).dot(cam - p) > 0)
      out.push_back((p + Vec3(nd(rng), nd(rng), nd(rng))).cast<float>());
  }
}

double rot_err(const Mat3& A, const Mat3& B) {
  return 2.0 * std::asin(std::min(1.0, (A - B).norm() / (2.0 * std::sqrt(2.0))));
}

struct Case {
  Pose truth, init;
  pprnet::PointSet scene;  // float, as the pipeline's points
};

// Object at a random orientation 1 m below the camera (camera frame, z
// forward... here the camera sits at the origin looking down -z), a
// neighbouring part 9 cm to the side, 5 % clutter, an initial pose off by
// up to `dt` metres and `da` radians.
Case make_case(uint64_t seed, double dt, double da, bool neighbour = true) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> nd(0.0, 1.0);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  Case c;
  const Vec3 cam = Vec3::Zero();
  c.truth.R = random_rotation(rng);
  c.truth.t = Vec3(0.05 * u(rng), 0.05 * u(rng), -1.0);
  add_view(c.truth, cam, 0.0005, seed * 7 + 1, c.scene);
  if (neighbour) {
    Pose other{random_rotation(rng), c.truth.t + Vec3(0.09, 0.02 * u(rng), -0.01)};
    pprnet::PointSet nb;
    add_view(other, cam, 0.0005, seed * 7 + 2, nb);
    for (const pprnet::Vec3f& p : nb)
      if ((p.cast<double>() - c.truth.t).norm() < 0.08) c.scene.push_back(p);  // the crop around the detection
  }
  const size_t clutter = c.scene.size() / 20;
  for (size_t i = 0; i < clutter; ++i)
    c.scene.push_back((c.truth.t + Vec3(0.08 * u(rng), 0.08 * u(rng), 0.08 * u(rng))).cast<float>());
  const Vec3 axis(nd(rng), nd(rng), nd(rng));
  const Vec3 dir = Vec3(nd(rng), nd(rng), nd(rng)).normalized();
  c.init.R = pprnet::axis_angle(axis, da) * c.truth.R;
  c.init.t = c.truth.t + dt * dir;
  return c;
}

}  // namespace

TEST(Icp, RecoversKnownPerturbationDespiteNeighbourAndClutter) {
  const Case c = make_case(3, 0.004, 4 * kDeg);
  const auto r = pr::refine_pose(model(), c.scene, c.init);
  EXPECT_LT((r.pose.t - c.truth.t).norm(), 0.0007);
  EXPECT_LT(rot_err(r.pose.R, c.truth.R), 0.5 * kDeg);
  EXPECT_TRUE(pprnet::is_rotation(r.pose.R, 1e-9));
  EXPECT_GT(r.fitness, 0.5);  // the neighbour and clutter are outliers
  EXPECT_LT(r.inlier_rmse, 0.0012);
  EXPECT_GT(r.iterations, 1);
  // The initial pose's quality is reported with the same measure: worse here.
  EXPECT_LT(r.initial_num_inliers, r.num_inliers);
  EXPECT_LT(r.initial_fitness, r.fitness);
}

TEST(Icp, StaysPutWhenAlreadyExact) {
  for (uint64_t seed : {1, 2, 3, 4, 5}) {
    const Case c = make_case(seed, 0.0, 0.0);
    const auto r = pr::refine_pose(model(), c.scene, c.truth);
    EXPECT_LT((r.pose.t - c.truth.t).norm(), 0.0003) << "seed " << seed;
    EXPECT_LT(rot_err(r.pose.R, c.truth.R), 0.2 * kDeg) << "seed " << seed;
    EXPECT_TRUE(r.converged) << "seed " << seed;
    EXPECT_NEAR(static_cast<double>(r.initial_num_inliers), static_cast<double>(r.num_inliers),
                0.02 * static_cast<double>(r.num_inliers) + 2)
        << "seed " << seed;
  }
}

// Property test: random orientations and perturbations up to 5 mm / 5°.
// Nearly all must recover to sub-millimetre accuracy; none may end up worse
// than it started.
TEST(Icp, RandomPerturbationsConverge) {
  std::mt19937_64 rng(99);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const int trials = 40;
  int good = 0;
  for (int k = 0; k < trials; ++k) {
    const double dt = 0.005 * u(rng), da = 5 * kDeg * u(rng);
    pr::IcpOptions o;
    o.camera_facing_only = k % 2 == 1;  // both modes
    o.trim_fraction = k % 4 == 3 ? 0.9 : 1.0;
    const Case c = make_case(1000 + k, dt, da, k % 3 != 0);
    const auto r = pr::refine_pose(model(), c.scene, c.init, o);
    const double et = (r.pose.t - c.truth.t).norm(), ea = rot_err(r.pose.R, c.truth.R);
    good += et < 0.001 && ea < 0.75 * kDeg;
    EXPECT_LT(et, dt + 0.001) << "trial " << k;
    EXPECT_LT(ea, da + 0.5 * kDeg) << "trial " << k;
  }
  EXPECT_GE(good, trials - 2) << good << " / " << trials;
}

TEST(Icp, CameraFacingModelPoints) {
  // A thin part seen from one side: with camera_facing_only the back side
  // never attracts the front-side points.
  const Case c = make_case(21, 0.003, 3 * kDeg, false);
  pr::IcpOptions o;
  o.camera_facing_only = true;
  o.camera_position = Vec3::Zero();
  const auto r = pr::refine_pose(model(), c.scene, c.init, o);
  EXPECT_LT((r.pose.t - c.truth.t).norm(), 0.001);
  EXPECT_LT(rot_err(r.pose.R, c.truth.R), 0.75 * kDeg);
}

TEST(Icp, EmptyOrFarSceneKeepsPose) {
  const Case c = make_case(5, 0.003, 2 * kDeg);
  const auto r = pr::refine_pose(model(), {}, c.init);
  EXPECT_FALSE(r.converged);
  EXPECT_EQ(r.fitness, 0);
  EXPECT_LT((r.pose.t - c.init.t).norm(), 1e-12);
  // All points 1 m away: no pair within the gate.
  pprnet::PointSet far;
  for (const pprnet::Vec3f& p : c.scene) far.push_back(p + pprnet::Vec3f(1, 0, 0));
  const auto f = pr::refine_pose(model(), far, c.init);
  EXPECT_EQ(f.iterations, 0);
  EXPECT_LT((f.pose.t - c.init.t).norm(), 1e-12);
}

TEST(Icp, ModelAndOptionValidation) {
  EXPECT_THROW(pr::IcpModel({}, {}), pprnet::Error);
  EXPECT_THROW(pr::IcpModel({Vec3::Zero()}, {Vec3(0, 0, 2)}), pprnet::Error);
  EXPECT_THROW(pr::IcpModel({Vec3::Zero(), Vec3::Ones()}, {Vec3::UnitZ()}), pprnet::Error);
  EXPECT_NEAR(model().radius(), 0.06 * 1.35, 0.02);
  const Case c = make_case(6, 0.0, 0.0);
  pr::IcpOptions o;
  o.trim_fraction = 0;
  EXPECT_THROW(pr::refine_pose(model(), c.scene, c.truth, o), pprnet::Error);
  o = {};
  o.min_correspondence_distance = 1.0;
  EXPECT_THROW(pr::refine_pose(model(), c.scene, c.truth, o), pprnet::Error);
  auto bad = c.scene;
  bad[7].x() = std::nan("");
  try {
    pr::refine_pose(model(), bad, c.truth);
    FAIL() << "no throw";
  } catch (const pprnet::Error& e) {
    EXPECT_NE(std::string(e.what()).find("scene point 7"), std::string::npos) << e.what();
  }
  Pose notrigid = c.truth;
  notrigid.R *= 2.0;
  EXPECT_THROW(pr::refine_pose(model(), c.scene, notrigid), pprnet::Error);
}

TEST(Icp, CropSphere) {
  const pprnet::PointSet xyz{{0, 0, 0}, {0.1f, 0, 0}, {0.3f, 0, 0}, {NAN, 0, 0}};
  const auto s = pr::crop_sphere(xyz, Vec3::Zero(), 0.2);
  ASSERT_EQ(s.size(), 2u);
  EXPECT_EQ(s[1], xyz[1]);
  EXPECT_THROW(pr::crop_sphere(xyz, Vec3::Zero(), -1), pprnet::Error);
}

TEST(Icp, RefinePosesOnOneCloud) {
  // Two instances in one cloud, each refined against its own neighbourhood.
  const Case a = make_case(31, 0.003, 3 * kDeg, false);
  Case b = make_case(32, 0.003, 3 * kDeg, false);
  const Vec3 shift(0.3, 0, 0);
  b.truth.t += shift;
  b.init.t += shift;
  pprnet::PointSet xyz;
  for (const Case* c : std::vector<const Case*>{&a, &b})
    for (const pprnet::Vec3f& p : c->scene)
      xyz.push_back(c == &b ? pprnet::Vec3f(p + shift.cast<float>()) : p);
  const auto r = pr::refine_poses(model(), xyz, {a.init, b.init});
  ASSERT_EQ(r.size(), 2u);
  EXPECT_LT((r[0].pose.t - a.truth.t).norm(), 0.001);
  EXPECT_LT((r[1].pose.t - b.truth.t).norm(), 0.001);
  EXPECT_LT(rot_err(r[1].pose.R, b.truth.R), 0.75 * kDeg);
  Pose bad = a.init;
  bad.R *= 3.0;
  EXPECT_THROW(pr::refine_poses(model(), xyz, {bad}), pprnet::Error);

  // Thinned neighbourhoods (max_points): fewer scene points, same pose.
  pr::IcpOptions thin;
  thin.max_points = 150;
  ASSERT_GT(a.scene.size(), 3 * static_cast<size_t>(thin.max_points));
  const auto t = pr::refine_poses(model(), xyz, {a.init, b.init}, thin);
  EXPECT_LT((t[0].pose.t - a.truth.t).norm(), 0.001);
  EXPECT_LT((t[1].pose.t - b.truth.t).norm(), 0.001);
  EXPECT_LE(t[0].num_inliers, thin.max_points);
  EXPECT_GT(r[0].num_inliers, thin.max_points);
  thin.max_points = -1;
  EXPECT_THROW(pr::refine_poses(model(), xyz, {a.init}, thin), pprnet::Error);
}

// The truncated cost ranks two poses that the inlier count cannot tell
// apart: a small offset keeps every point within the inlier distance.
TEST(Icp, TruncatedCostRanksPosesTheInlierCountTies) {
  const Case c = make_case(41, 0.0, 0.0, false);
  pr::IcpOptions o;
  o.max_iterations = 0;       // measure the given pose only
  o.inlier_distance = 0.005;  // generous: a 1 mm shift stays inside it
  Pose off = c.truth;
  off.t += Vec3(0.0007, -0.0007, 0.0);
  const auto exact = pr::refine_pose(model(), c.scene, c.truth, o);
  const auto shifted = pr::refine_pose(model(), c.scene, off, o);
  EXPECT_NEAR(static_cast<double>(exact.num_inliers), static_cast<double>(shifted.num_inliers),
              0.01 * static_cast<double>(exact.num_inliers));
  EXPECT_LT(exact.cost, shifted.cost);
  for (const auto& r : {exact, shifted}) {
    EXPECT_GE(r.cost, 0.0);
    EXPECT_LE(r.cost, 1.0);
    EXPECT_DOUBLE_EQ(r.cost, r.initial_cost);  // no iteration: the same pose measured twice
  }
  // No pairs at all (the pose 1 m away): every point costs 1.
  Pose far = c.truth;
  far.t += Vec3(1.0, 0, 0);
  EXPECT_DOUBLE_EQ(pr::refine_pose(model(), c.scene, far, o).initial_cost, 1.0);
}

// A pose tipped by a quarter turn is beyond one ICP's reach; the turned
// starts put one start near the truth, and the lowest-cost result wins.
TEST(Icp, MultistartRecoversAQuarterTurn) {
  int one_good = 0, multi_good = 0;
  const int trials = 6;
  for (int k = 0; k < trials; ++k) {
    Case c = make_case(200 + k, 0.002, 3 * kDeg, false);
    const Mat3 turn = pr::icp_start_turns()[static_cast<size_t>(k % 4)];  // ±90° about x or y
    Pose start = c.init;
    start.R = c.init.R * turn.transpose();  // undone by start k % 4 + 1
    const auto one = pr::refine_poses_multistart(model(), c.scene, {start}, pr::IcpOptions{}, 1);
    const auto all = pr::refine_poses_multistart(model(), c.scene, {start}, pr::IcpOptions{},
                                                 pr::kMaxIcpStarts);
    ASSERT_EQ(all.size(), 1u);
    one_good += rot_err(one[0].pose.R, c.truth.R) < 2 * kDeg;
    multi_good += rot_err(all[0].pose.R, c.truth.R) < 1 * kDeg &&
                  (all[0].pose.t - c.truth.t).norm() < 0.001;
    EXPECT_LE(all[0].cost, one[0].cost + 1e-12) << "trial " << k;
    // initial_* describe the given pose, not the winning start.
    EXPECT_DOUBLE_EQ(all[0].initial_cost, one[0].initial_cost);
    EXPECT_EQ(all[0].initial_num_inliers, one[0].initial_num_inliers);
  }
  EXPECT_EQ(multi_good, trials);
  EXPECT_LE(one_good, 1);
  const Case c = make_case(1, 0, 0, false);
  EXPECT_THROW(pr::refine_poses_multistart(model(), c.scene, {c.truth}, {}, 0), pprnet::Error);
  EXPECT_THROW(pr::refine_poses_multistart(model(), c.scene, {c.truth}, {}, 8), pprnet::Error);
  EXPECT_EQ(pr::icp_start_turns().size() + 1, static_cast<size_t>(pr::kMaxIcpStarts));
}

// refine_poses_on_crops is refine_poses_multistart with the caller's crops:
// given the same sphere crops, the very same results; a crop per pose.
TEST(Icp, OnCropsMatchesTheSphereCrops) {
  const Case c = make_case(77, 0.003, 4 * kDeg, true);
  const double radius = 1.2 * model().radius();
  for (int starts : {1, 3}) {
    const auto a = pr::refine_poses_multistart(model(), c.scene, {c.init}, pr::IcpOptions{}, starts);
    const pprnet::PointSet crop = pr::crop_sphere(c.scene, c.init.t, radius);
    const auto b = pr::refine_poses_on_crops(model(), {crop}, {c.init}, pr::IcpOptions{}, starts);
    ASSERT_EQ(b.size(), 1u);
    EXPECT_EQ(a[0].num_inliers, b[0].num_inliers);
    EXPECT_LT((a[0].pose.t - b[0].pose.t).norm(), 1e-12);
    EXPECT_LT((a[0].pose.R - b[0].pose.R).norm(), 1e-12);
    EXPECT_LT((b[0].pose.t - c.truth.t).norm(), 0.001);
  }
  EXPECT_THROW(pr::refine_poses_on_crops(model(), {}, {c.init}, pr::IcpOptions{}), pprnet::Error);
  EXPECT_THROW(pr::refine_poses_on_crops(model(), {c.scene}, {c.init}, pr::IcpOptions{}, 0),
               pprnet::Error);
}
