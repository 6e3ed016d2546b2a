#include "pprnet/cluster/instances.h"
#include "pprnet/cluster/synthetic.h"
#include "pprnet/core/error.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

namespace pc = pprnet::cluster;
using pprnet::Mat3;
using pprnet::Symmetry;
using pprnet::Vec3;

namespace {

constexpr double kDeg = M_PI / 180.0;

double angle_mod(const Mat3& A, const Mat3& B, const std::vector<Mat3>& G) {
  double best = 1e9;
  for (const Mat3& g : G)
    best =
        std::min(best, 2.0 * std::asin(std::min(1.0, (A * g - B).norm() / (2.0 * std::sqrt(2.0)))));
  return best;
}

// Per-point predictions of a synthetic pile: each point of object k votes
// its centre (noise), a rotation R_k·g (random g ∈ G, 2° noise), visibility
// 0.6–0.9; outliers vote random rotations with visibility 0.1–0.3.
struct Scene {
  pc::SyntheticVotes votes;
  std::vector<Mat3> truth_R;
  std::vector<float> rot, vis;
  std::vector<int64_t> cls;
  pc::PointPredictions view() const {
    pc::PointPredictions p;
    p.num_points = votes.centres.rows();
    p.centres = votes.centres.data();
    p.rotations = rot.data();
    p.visibility = vis.data();
    p.classes = cls.empty() ? nullptr : cls.data();
    return p;
  }
};

Scene make_scene(uint64_t seed, const Symmetry& sym, int objects, int64_t n) {
  pc::SyntheticVotesOptions so;
  so.seed = seed;
  so.num_objects = objects;
  so.num_points = n;
  Scene s;
  s.votes = pc::make_synthetic_votes(so);
  std::mt19937_64 rng(seed * 31 + 1);
  std::normal_distribution<double> nd(0.0, 1.0);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  auto rand_rot = [&]() {
    return pprnet::Quat(nd(rng), nd(rng), nd(rng), nd(rng)).normalized().toRotationMatrix();
  };
  for (int k = 0; k < objects; ++k) s.truth_R.push_back(rand_rot());
  s.rot.resize(static_cast<size_t>(9 * n));
  s.vis.resize(static_cast<size_t>(n));
  for (int64_t i = 0; i < n; ++i) {
    const int k = s.votes.truth[i];
    Mat3 R;
    if (k < 0) {
      R = rand_rot();
      s.vis[i] = static_cast<float>(0.1 + 0.2 * u(rng));
    } else {
      const Vec3 w(nd(rng), nd(rng), nd(rng));
      R = pprnet::axis_angle(w, 2 * kDeg * nd(rng)) * s.truth_R[k] *
          sym.group[rng() % sym.group.size()];
      s.vis[i] = static_cast<float>(0.6 + 0.3 * u(rng));
    }
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) s.rot[9 * i + 3 * r + c] = static_cast<float>(R(r, c));
  }
  return s;
}

// Index of the true object nearest to t.
int nearest_object(const pc::SyntheticVotes& v, const Vec3& t) {
  int best = -1;
  double bd = 1e9;
  for (size_t k = 0; k < v.object_centres.size(); ++k) {
    const double d = (v.object_centres[k] - t).norm();
    if (d < bd) {
      bd = d;
      best = static_cast<int>(k);
    }
  }
  return best;
}

}  // namespace

TEST(ClusterInstances, RecoversPosesOfSymmetricPile) {
  for (uint64_t seed : {1, 2, 3, 4}) {
    const Symmetry sym = seed % 2 ? Symmetry::cyclic(4) : Symmetry::dihedral(2);
    const Scene s = make_scene(seed, sym, 20, 12000);
    std::vector<pc::ClassSymmetry> classes(1);
    classes[0].symmetry = sym;
    const auto inst = pc::cluster_instances(s.view(), {}, classes);
    ASSERT_EQ(inst.size(), 20u) << "seed " << seed;
    std::vector<int> seen(20, 0);
    for (size_t j = 0; j < inst.size(); ++j) {
      const auto& in = inst[j];
      const int k = nearest_object(s.votes, in.pose.t);
      ++seen[k];
      EXPECT_LT((in.pose.t - s.votes.object_centres[k]).norm(), 0.002) << "seed " << seed;
      EXPECT_LT(angle_mod(in.pose.R, s.truth_R[k], sym.group), 1.0 * kDeg) << "seed " << seed;
      EXPECT_TRUE(pprnet::is_rotation(in.pose.R, 1e-9));
      // Mean visibility of the members; members pass the filter; the
      // (agreement) score is at most the mean visibility.
      double v = 0;
      for (int64_t i : in.members) {
        EXPECT_GE(s.vis[i], pc::ClusterOptions().visibility_threshold);
        v += s.vis[i];
      }
      EXPECT_NEAR(in.mean_visibility, v / in.members.size(), 1e-9);
      EXPECT_GT(in.score, 0.0);
      EXPECT_LE(in.score, in.mean_visibility);
      EXPECT_EQ(in.num_members, static_cast<int64_t>(in.members.size()));
      EXPECT_TRUE(std::is_sorted(in.members.begin(), in.members.end()));
      if (j > 0) {
        EXPECT_GE(inst[j - 1].score, in.score);
      }
    }
    for (int c : seen) EXPECT_EQ(c, 1) << "seed " << seed;
  }
}

// Revolution parts (with flip): votes carry random free angles and flips;
// each instance's axis must match, over several random piles.
TEST(ClusterInstances, RevolutionPartsGetTheirAxis) {
  for (uint64_t seed : {11, 12, 13}) {
    const Symmetry sym = Symmetry::revolution(Vec3::UnitZ(), true);
    // Votes: R_k · Rz(random) · (flip or not), built through a large
    // cyclic group standing in for the continuous symmetry.
    Symmetry votes_group = Symmetry::dihedral(36);
    const Scene s = make_scene(seed, votes_group, 12, 8000);
    std::vector<pc::ClassSymmetry> classes(1);
    classes[0].symmetry = sym;
    const auto inst = pc::cluster_instances(s.view(), {}, classes);
    ASSERT_EQ(inst.size(), 12u) << "seed " << seed;
    for (const auto& in : inst) {
      const int k = nearest_object(s.votes, in.pose.t);
      const double c = std::abs((in.pose.R * Vec3::UnitZ()).dot(s.truth_R[k] * Vec3::UnitZ()));
      EXPECT_LT(std::acos(std::min(1.0, c)), 1.0 * kDeg) << "seed " << seed;
      EXPECT_TRUE(pprnet::is_rotation(in.pose.R, 1e-9));
    }
  }
}

TEST(ClusterInstances, ReferenceQuaternionAverageIsWorseOnSymmetricParts) {
  const Symmetry sym = Symmetry::cyclic(4);
  const Scene s = make_scene(5, sym, 15, 9000);
  std::vector<pc::ClassSymmetry> classes(1);
  classes[0].symmetry = sym;
  pc::ClusterOptions naive;
  naive.symmetry_aware = false;
  const auto a = pc::cluster_instances(s.view(), {}, classes);
  const auto b = pc::cluster_instances(s.view(), naive, classes);
  ASSERT_EQ(a.size(), b.size());
  int bad_a = 0, bad_b = 0;
  for (size_t j = 0; j < a.size(); ++j) {
    bad_a += angle_mod(a[j].pose.R, s.truth_R[nearest_object(s.votes, a[j].pose.t)], sym.group) >
             3 * kDeg;
    bad_b += angle_mod(b[j].pose.R, s.truth_R[nearest_object(s.votes, b[j].pose.t)], sym.group) >
             3 * kDeg;
  }
  EXPECT_EQ(bad_a, 0);
  EXPECT_GT(bad_b, static_cast<int>(a.size()) / 2);
}

// Two classes voting the same centres are clustered separately.
TEST(ClusterInstances, ClassesAreClusteredSeparately) {
  Scene s = make_scene(6, Symmetry::none(), 8, 6000);
  s.cls.resize(s.vis.size());
  for (size_t i = 0; i < s.cls.size(); ++i) s.cls[i] = static_cast<int64_t>(i % 2);
  std::vector<pc::ClassSymmetry> classes(2);
  const auto inst = pc::cluster_instances(s.view(), {}, classes);
  ASSERT_EQ(inst.size(), 16u);
  int per_class[2] = {0, 0};
  for (const auto& in : inst) {
    ++per_class[in.class_id];
    for (int64_t i : in.members) EXPECT_EQ(s.cls[i], in.class_id);
  }
  EXPECT_EQ(per_class[0], 8);
  EXPECT_EQ(per_class[1], 8);
  // A class-specific bandwidth is used: a huge one merges everything.
  classes[1].bandwidth = 5.0;
  const auto merged = pc::cluster_instances(s.view(), {}, classes);
  int c1 = 0;
  for (const auto& in : merged) c1 += in.class_id == 1;
  EXPECT_EQ(c1, 1);
}

TEST(ClusterInstances, VisibilityThresholdAndMinMembers) {
  const Scene s = make_scene(8, Symmetry::none(), 10, 6000);
  std::vector<pc::ClassSymmetry> classes(1);
  pc::ClusterOptions o;
  o.visibility_threshold = 0.95f;  // nothing passes
  EXPECT_TRUE(pc::cluster_instances(s.view(), o, classes).empty());
  o = {};
  o.min_members = 1000000;
  EXPECT_TRUE(pc::cluster_instances(s.view(), o, classes).empty());
  pc::PointPredictions none;
  EXPECT_TRUE(pc::cluster_instances(none, {}, classes).empty());
}

TEST(ClusterInstances, BadInputThrows) {
  Scene s = make_scene(9, Symmetry::none(), 4, 1000);
  std::vector<pc::ClassSymmetry> classes(1);
  EXPECT_THROW(pc::cluster_instances(s.view(), {}, {}), pprnet::Error);
  s.cls.assign(s.vis.size(), 0);
  s.cls[17] = 3;
  try {
    pc::cluster_instances(s.view(), {}, classes);
    FAIL() << "no throw";
  } catch (const pprnet::Error& e) {
    EXPECT_NE(std::string(e.what()).find("point 17"), std::string::npos) << e.what();
  }
  s.cls.clear();
  auto v = s.view();
  v.rotations = nullptr;
  EXPECT_THROW(pc::cluster_instances(v, {}, classes), pprnet::Error);
  // A non-finite rotation inside a cluster surfaces as an Error, not a crash.
  for (size_t i = 0; i < s.vis.size(); ++i)
    if (s.votes.truth[i] == 0) s.rot[9 * i] = std::nanf("");
  EXPECT_THROW(pc::cluster_instances(s.view(), {}, classes), pprnet::Error);
}

// The agreement score (InstanceScore::Agreement): with perfectly agreeing
// votes it is v̄·sqrt(n/N); spread centres or rotations lower it; the
// reference's score is the mean visibility whatever the spread.
TEST(ClusterInstances, AgreementScoreRewardsCompactVotesAndMoreVoters) {
  const int64_t N = 400;
  std::vector<float> centres(3 * N), rot(9 * N), vis(N, 0.8f);
  std::mt19937 rng(5);
  std::normal_distribution<double> nd(0.0, 1.0);
  // Points 0..99: one mode, votes exactly (0,0,1), identity. 100..199: a
  // second, centres spread 4 mm, rotations ±10° about random axes.
  // 200..399: a third like the first, twice the voters.
  for (int64_t i = 0; i < N; ++i) {
    const bool spread = i >= 100 && i < 200;
    const Vec3 base = i < 100 ? Vec3(0, 0, 1) : i < 200 ? Vec3(0.2, 0, 1) : Vec3(-0.2, 0, 1);
    const Vec3 c = spread ? Vec3(base + Vec3(nd(rng), nd(rng), nd(rng)) * 0.004) : base;
    Mat3 R = Mat3::Identity();
    if (spread)
      R = pprnet::axis_angle(Vec3(nd(rng), nd(rng), nd(rng)).normalized(), 10 * kDeg * nd(rng));
    for (int a = 0; a < 3; ++a) centres[3 * i + a] = static_cast<float>(c[a]);
    for (int r = 0; r < 3; ++r)
      for (int k = 0; k < 3; ++k) rot[9 * i + 3 * r + k] = static_cast<float>(R(r, k));
  }
  pc::PointPredictions p;
  p.num_points = N;
  p.centres = centres.data();
  p.rotations = rot.data();
  p.visibility = vis.data();
  pc::ClassSymmetry cls;
  cls.bandwidth = 0.02;
  cls.diameter = 0.1;
  auto mode_of = [](int64_t from, int64_t to) {
    pc::Mode m;
    for (int64_t i = from; i < to; ++i) m.members.push_back(i);
    return m;
  };
  pc::ClusterOptions agree;
  ASSERT_EQ(agree.score, pc::InstanceScore::Agreement);  // the default
  pc::ClusterOptions plain;
  plain.score = pc::InstanceScore::Visibility;
  const auto tight = pc::average_mode(p, mode_of(0, 100), cls, agree);
  const auto loose = pc::average_mode(p, mode_of(100, 200), cls, agree);
  const auto big = pc::average_mode(p, mode_of(200, 400), cls, agree);
  EXPECT_NEAR(tight.centre_spread, 0.0, 1e-6);
  EXPECT_NEAR(tight.rotation_spread, 0.0, 1e-5);
  EXPECT_NEAR(tight.score, 0.8 * std::sqrt(100.0 / 400.0), 1e-5);
  EXPECT_NEAR(big.score, 0.8 * std::sqrt(200.0 / 400.0), 1e-5);
  EXPECT_GT(loose.centre_spread, 0.004);
  EXPECT_GT(loose.rotation_spread, 0.05);
  EXPECT_LT(loose.score, 0.5 * tight.score);
  EXPECT_GT(loose.score, 0.0);
  // Without a diameter the length scale is the one the bandwidth rule
  // implies: bandwidth 0.17 × 0.1 m scores as diameter 0.1 m.
  pc::ClassSymmetry from_bw;
  from_bw.bandwidth = pc::kBandwidthPerDiameter * 0.1;
  EXPECT_NEAR(pc::average_mode(p, mode_of(100, 200), from_bw, agree).score, loose.score, 1e-12);
  // The reference's score ignores both.
  EXPECT_NEAR(pc::average_mode(p, mode_of(100, 200), cls, plain).score, 0.8, 1e-6);
  EXPECT_NEAR(pc::average_mode(p, mode_of(200, 400), cls, plain).score, 0.8, 1e-6);
  // Names.
  EXPECT_EQ(pc::parse_instance_score("visibility"), pc::InstanceScore::Visibility);
  EXPECT_STREQ(pc::to_string(pc::parse_instance_score("agreement")), "agreement");
  const auto names = pc::instance_score_names();
  ASSERT_EQ(names.size(), 3u);
  EXPECT_EQ(pc::parse_instance_score(names.front()), pc::ClusterOptions().score);  // default first
  for (const auto& n : names) EXPECT_EQ(pc::to_string(pc::parse_instance_score(n)), n);
  try {
    pc::parse_instance_score("best");
    FAIL() << "no throw";
  } catch (const pprnet::Error& e) {
    EXPECT_NE(std::string(e.what()).find("'best': expected agreement or visibility or confidence"),
              std::string::npos)
        << e.what();
  }
}

// PPR-Net++ pose selection: half of each object's votes are biased (centre
// 6 mm off along x, rotation 12° off) and marked unconfident. Selecting the
// confident half recovers the pose; every member still belongs to it.
TEST(ClusterInstances, ConfidenceSelectionPosesFromTheConfidentVotes) {
  const Symmetry sym = Symmetry::cyclic(2);
  Scene s = make_scene(21, sym, 12, 8000);
  const int64_t n = s.votes.centres.rows();
  std::vector<float> conf(static_cast<size_t>(n), 0.5f);
  for (int64_t i = 0; i < n; ++i) {
    if (s.votes.truth[i] < 0) continue;
    if (i % 2 == 0) {
      conf[i] = 0.9f;
      continue;
    }
    conf[i] = 0.1f;
    s.votes.centres(i, 0) += 0.006f;
    Mat3 R;
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) R(r, c) = s.rot[9 * i + 3 * r + c];
    R = pprnet::axis_angle(Vec3(0.3, -0.5, 0.8), 12 * kDeg) * R;
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) s.rot[9 * i + 3 * r + c] = static_cast<float>(R(r, c));
  }
  std::vector<pc::ClassSymmetry> classes(1);
  classes[0].symmetry = sym;
  pc::PointPredictions p = s.view();
  p.confidence = conf.data();
  pc::ClusterOptions all, half;
  half.confidence_fraction = 0.5;
  const auto a = pc::cluster_instances(p, all, classes);
  const auto h = pc::cluster_instances(p, half, classes);
  // Without confidences the fraction does nothing.
  pc::PointPredictions q = s.view();
  const auto none = pc::cluster_instances(q, half, classes);
  ASSERT_EQ(a.size(), 12u);
  ASSERT_EQ(h.size(), 12u);
  ASSERT_EQ(none.size(), 12u);
  // Matched by their true object (the order is the score's, which the
  // vote spreads around the pose change).
  auto by_object = [&](const std::vector<pc::Instance>& v) {
    std::vector<const pc::Instance*> m(12, nullptr);
    for (const auto& in : v) m[size_t(nearest_object(s.votes, in.mode))] = &in;
    for (const auto* x : m) EXPECT_NE(x, nullptr);
    return m;
  };
  const auto ma = by_object(a), mh = by_object(h), mn = by_object(none);
  // The biased half drags the plain mean by about 3 mm along x; the
  // selected poses are unbiased (means over the 12 objects).
  double bias_all = 0, bias_half = 0, angle_all = 0, angle_half = 0;
  int matched = 0;
  for (size_t k = 0; k < 12; ++k) {
    if (!ma[k] || !mh[k] || !mn[k]) continue;
    ++matched;
    bias_all += ma[k]->pose.t.x() - s.votes.object_centres[k].x();
    bias_half += mh[k]->pose.t.x() - s.votes.object_centres[k].x();
    angle_all += angle_mod(ma[k]->pose.R, s.truth_R[k], sym.group);
    angle_half += angle_mod(mh[k]->pose.R, s.truth_R[k], sym.group);
    EXPECT_EQ(ma[k]->members, mh[k]->members);
    EXPECT_DOUBLE_EQ(ma[k]->mean_visibility, mh[k]->mean_visibility);
    EXPECT_EQ(mn[k]->pose.t, ma[k]->pose.t);
  }
  ASSERT_EQ(matched, 12);
  EXPECT_GT(bias_all / 12, 0.002);
  EXPECT_LT(std::abs(bias_half / 12), 0.001);
  EXPECT_LT(angle_half / 12, 1.5 * kDeg);
  EXPECT_LT(angle_half, angle_all);
  // The confidence score: the agreement score × the members' mean confidence.
  pc::ClusterOptions by_conf = half;
  by_conf.score = pc::InstanceScore::Confidence;
  for (const auto& in : h) {
    pc::Mode m;
    m.members = in.members;
    m.centre = in.mode;
    double c = 0;
    for (int64_t i : in.members) c += conf[i];
    c /= double(in.members.size());
    const pc::Instance ci = pc::average_mode(p, m, classes[0], by_conf);
    EXPECT_NEAR(ci.mean_confidence, c, 1e-6);
    EXPECT_NEAR(ci.score, in.score * c, 1e-9);
    EXPECT_NEAR(pc::average_mode(q, m, classes[0], by_conf).score,
                pc::average_mode(q, m, classes[0], half).score, 1e-12);  // none: agreement
  }
  // Dropping unconfident points before the mean shift: only the confident
  // votes are members.
  pc::ClusterOptions strict;
  strict.min_confidence = 0.6f;
  const auto st = pc::cluster_instances(p, strict, classes);
  EXPECT_EQ(st.size(), 12u);
  for (const auto& in : st)
    for (int64_t i : in.members) EXPECT_GE(conf[i], 0.6f) << i;
  pc::ClusterOptions bad;
  bad.min_confidence = 1.5f;
  EXPECT_THROW(pc::cluster_instances(p, bad, classes), pprnet::Error);
  bad = pc::ClusterOptions();
  bad.confidence_fraction = 0;
  EXPECT_THROW(pc::cluster_instances(p, bad, classes), pprnet::Error);
}
