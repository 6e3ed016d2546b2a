#include "infer/infer_test_util.h"
#include "model/model_test_util.h"
#include "pprnet/cloud/normals.h"
#include "pprnet/cloud/sample.h"
#include "pprnet/cluster/instances.h"
#include "pprnet/core/error.h"
#include "pprnet/eval/evaluation.h"
#include "pprnet/infer/dataset_predict.h"
#include "pprnet/infer/detect.h"
#include "pprnet/infer/overlay.h"
#include "pprnet/infer/point_file.h"
#include "pprnet/infer/predictor.h"
#include "pprnet/io/mesh_io.h"
#include "pprnet/io/scene_io.h"
#include "pprnet/model/checkpoint.h"
#include "pprnet/render/scene_view.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>
#include <numeric>
#include <random>
#include <set>
#include <tuple>

namespace pprnet::infer {
namespace {

namespace fs = std::filesystem;
using testing::temp_root;

/// Saves an untrained tiny network with meta.classes from `dataset_dir`.
void make_tiny_checkpoint(const std::string& path, const std::string& dataset_dir,
                          int64_t npoints = 64) {
  const data::SileaneDataset ds(dataset_dir);
  torch::manual_seed(3);
  model::PPRNet net(model::testing::tiny_config(ds.num_classes(), npoints));
  nlohmann::json classes = nlohmann::json::array();
  for (int c = 0; c < ds.num_classes(); ++c)
    classes.push_back(
        {{"name", ds.class_names()[c]}, {"poseutils", io::poseutils_to_json(ds.poseutils(c))}});
  model::save_checkpoint(path, net, nullptr, 0, {{"classes", classes}});
}

class InferTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    root_ = temp_root("infer");
    data_ = (root_ / "data").string();
    testing::make_tiny_dataset(data_);
    model_ = (root_ / "tiny.ckpt").string();
    make_tiny_checkpoint(model_, data_);
  }
  static void TearDownTestSuite() { fs::remove_all(root_); }

  /// The dataset's classes, with their meshes (ICP, pick shapes) or without.
  static std::vector<ClassInfo> dataset_classes(bool with_meshes = true) {
    const data::SileaneDataset ds(data_);
    std::vector<ClassInfo> out;
    for (int c = 0; c < ds.num_classes(); ++c)
      out.push_back(ClassInfo::make(ds.class_names()[c], ds.poseutils(c),
                                    with_meshes ? io::load_mesh(ds.mesh_path(c)) : TriangleMesh{}));
    return out;
  }

  // Options that let an untrained network's output reach every stage.
  static PredictOptions permissive() {
    PredictOptions o;
    o.visibility_threshold = -1e9f;
    o.min_bin_freq = 1;
    o.min_members = 1;
    o.bandwidth = 0.05;
    return o;
  }

  // Options for perfect (or slightly noisy) votes: they coincide, and no two
  // part centres are 5 mm apart.
  static PredictOptions perfect_votes() {
    PredictOptions o;
    o.bandwidth = 0.005;
    o.min_bin_freq = 5;
    o.min_members = 5;
    return o;
  }

  static fs::path root_;
  static std::string data_, model_;
};
fs::path InferTest::root_;
std::string InferTest::data_, InferTest::model_;

// "Perfect" per-point predictions of a scene: the labels of every foreground
// point (visibility = 1 − occlusion rate, so instances to be found pass 0.45).
struct PerfectScene {
  cloud::Sample sample;
  std::vector<float> visibility;
  cluster::PointPredictions view() const {
    cluster::PointPredictions p;
    p.num_points = static_cast<int64_t>(sample.num_points());
    p.points = &sample.xyz;
    p.centres = sample.centre.data();
    p.rotations = sample.rotation.data();
    p.visibility = visibility.data();
    return p;
  }
};

PerfectScene perfect_scene(const data::SileaneDataset& ds, const std::string& name) {
  const auto depth = ds.read_depth_gt(name);
  const auto seg = ds.read_segmentation(name);
  const auto gt = ds.read_ground_truth(name);
  cloud::CropOptions crop;
  crop.mode = cloud::CropOptions::Mode::Segmentation;
  const auto pc = cloud::depth_to_cloud(depth, ds.camera(), crop, &seg);
  cloud::SampleOptions so;
  so.num_points = pc.size();  // every point, no repeats
  so.visibility = cloud::VisibilityLabel::OcclusionRate;
  PerfectScene s;
  s.sample = cloud::make_sample(pc, seg, gt, ds.camera(), so);
  s.visibility = s.sample.visibility;
  return s;
}

/// Every vote's rotation turned by `turn` in the object frame (R → R·turn).
void turn_votes(PerfectScene& s, const Mat3& turn) {
  for (size_t p = 0; p < s.sample.num_points(); ++p) {
    float* r = s.sample.rotation.data() + 9 * p;  // row-major R, object -> camera
    Mat3 R;
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) R(i, j) = r[3 * i + j];
    const Mat3 T = R * turn;
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) r[3 * i + j] = static_cast<float>(T(i, j));
  }
}


TEST_F(InferTest, PerfectPredictionsGiveTheGroundTruthAndApOne) {
  const data::SileaneDataset ds(data_);
  const auto classes = dataset_classes();
  const PredictOptions o = perfect_votes();
  const fs::path results = root_ / "perfect_results";
  fs::create_directories(results);
  int found = 0;
  for (const auto& name : ds.scene_names()) {
    const PerfectScene s = perfect_scene(ds, name);
    const PredictResult r = detect_instances(s.view(), classes, ds.camera(), o);
    const auto gt = ds.read_ground_truth(name);
    for (const auto& d : r.detections) {
      // Each detection is one ground-truth instance, exactly.
      double best = 1e9, best_rot = 1e9;
      for (const auto& g : gt) {
        const double dt = (g.T_world_obj.t - d.T_world_obj.t).norm();
        if (dt < best) {
          best = dt;
          best_rot = (g.T_world_obj.R - d.T_world_obj.R).cwiseAbs().maxCoeff();
        }
      }
      EXPECT_LT(best, 1e-5) << name;
      EXPECT_LT(best_rot, 1e-4) << name;
      EXPECT_TRUE(is_rotation(d.T_world_obj.R, 1e-6));
      EXPECT_NEAR((ds.camera().T_world_cam * d.T_cam_obj).t.x(), d.T_world_obj.t.x(), 1e-12);
      ++found;
    }
    io::write_results((results / (name + ".json")).string(), to_result_entries(r));
  }
  EXPECT_GT(found, 0);
  const auto scenes = eval::load_scenes(data_ + "/gt", results.string());
  const auto e = eval::evaluate(scenes, ds.poseutils(0));
  EXPECT_GT(e.num_to_find, 0);
  EXPECT_DOUBLE_EQ(e.ap, 1.0);
  EXPECT_DOUBLE_EQ(e.map, 1.0);
}

// make() builds each class's ICP model and pick shape once; a ClassInfo
// filled by hand (no cached ones) must give the very same refined poses and
// pick order, built per call from the mesh.
TEST_F(InferTest, CachedIcpModelAndPickShapeGiveTheSameDetections) {
  const data::SileaneDataset ds(data_);
  const auto cached = dataset_classes();
  ASSERT_TRUE(cached[0].icp_model);
  ASSERT_TRUE(cached[0].pick_shape);
  EXPECT_EQ(cached[0].icp_model->points().size(), 4000u);
  auto by_hand = cached;
  for (auto& c : by_hand) {
    c.icp_model.reset();
    c.pick_shape.reset();
  }
  PredictOptions o = perfect_votes();
  o.icp = true;
  o.pick_order = true;
  const std::string name = ds.scene_names().front();
  PerfectScene s = perfect_scene(ds, name);
  // Noisy votes, so that ICP has something to correct.
  std::mt19937 rng(4);
  std::normal_distribution<float> noise(0.f, 0.002f);
  for (auto& v : s.sample.centre) v += noise(rng);
  const PredictResult a = detect_instances(s.view(), cached, ds.camera(), o);
  const PredictResult b = detect_instances(s.view(), by_hand, ds.camera(), o);
  ASSERT_GT(a.detections.size(), 0u);
  ASSERT_EQ(a.detections.size(), b.detections.size());
  int refined = 0;
  for (size_t k = 0; k < a.detections.size(); ++k) {
    const Detection& x = a.detections[k];
    const Detection& y = b.detections[k];
    EXPECT_EQ(x.refined, y.refined);
    EXPECT_DOUBLE_EQ(x.icp_fitness, y.icp_fitness);
    EXPECT_LT((x.T_cam_obj.t - y.T_cam_obj.t).norm(), 1e-12);
    EXPECT_LT((x.T_cam_obj.R - y.T_cam_obj.R).norm(), 1e-12);
    EXPECT_EQ(x.pick_rank, y.pick_rank);
    EXPECT_EQ(x.pick_feasible, y.pick_feasible);
    refined += x.refined ? 1 : 0;
  }
  EXPECT_GT(refined, 0) << "ICP never ran to acceptance: the comparison would be empty";
}

// Every vote's rotation tipped by a quarter turn about the object's x axis
// (the place right, the part on its side): one ICP start cannot undo it,
// seven starts with the cost rule do. Scored by the Siléane protocol.
TEST_F(InferTest, IcpStartsUndoAQuarterTurn) {
  const data::SileaneDataset ds(data_);
  const auto classes = dataset_classes();
  const Mat3 turn = axis_angle(Vec3::UnitX(), 0.5 * M_PI);
  int refined = 0;  // by the last ap_with
  auto ap_with = [&](int starts, IcpAccept accept) {
    PredictOptions o = perfect_votes();
    o.icp = true;
    o.icp_starts = starts;
    o.icp_accept = accept;
    const fs::path results = root_ / ("tipped_" + std::to_string(starts));
    fs::create_directories(results);
    refined = 0;
    for (const auto& name : ds.scene_names()) {
      PerfectScene s = perfect_scene(ds, name);
      turn_votes(s, turn);
      const PredictResult res = detect_instances(s.view(), classes, ds.camera(), o);
      for (const auto& d : res.detections) refined += d.refined ? 1 : 0;
      io::write_results((results / (name + ".json")).string(), to_result_entries(res));
    }
    return eval::evaluate(eval::load_scenes(data_ + "/gt", results.string()), ds.poseutils(0)).ap;
  };
  const double one = ap_with(1, IcpAccept::kInliers);
  const double seven = ap_with(7, IcpAccept::kCost);
  EXPECT_LT(one, 0.5) << "the tipped poses should fail the protocol (else the test tests nothing)";
  EXPECT_GT(seven, 0.9);
  EXPECT_GT(refined, 0);
  PredictOptions bad;
  bad.icp_starts = 8;
  EXPECT_THROW(bad.validate(), Error);
  bad.icp_starts = 0;
  EXPECT_THROW(bad.validate(), Error);
  bad = PredictOptions();
  bad.icp_start_margin = -0.1;
  EXPECT_THROW(bad.validate(), Error);
}

// ICP fits each detection to its members' points (icp_crop members, the
// default) or to the observed points around it (sphere). With the observed
// points moved half a metre away, sphere crops hold nothing and no pose is
// refined; the members' own points still bring every tipped pose back.
TEST_F(InferTest, IcpFitsTheMembersPointsOrTheSphere) {
  const data::SileaneDataset ds(data_);
  const auto classes = dataset_classes();
  const Mat3 tip = axis_angle(Vec3(1, 1, 0).normalized(), 8.0 * M_PI / 180.0);
  const std::string name = ds.scene_names().front();
  PerfectScene s = perfect_scene(ds, name);
  turn_votes(s, tip);
  PointSet away = s.sample.xyz;
  for (auto& q : away) q.x() += 0.5f;
  auto run = [&](IcpCrop crop) {
    PredictOptions o = perfect_votes();
    o.icp = true;
    o.icp_crop = crop;
    return detect_instances(s.view(), classes, ds.camera(), o, &away);
  };
  const PredictResult sphere = run(IcpCrop::kSphere);
  const PredictResult members = run(IcpCrop::kMembers);
  ASSERT_GT(members.detections.size(), 0u);
  ASSERT_EQ(sphere.detections.size(), members.detections.size());
  int refined = 0;
  for (size_t k = 0; k < members.detections.size(); ++k) {
    EXPECT_FALSE(sphere.detections[k].refined);
    const Detection& d = members.detections[k];
    if (!d.refined) continue;
    ++refined;
    // Refined towards the untipped pose: the clustered one is `tip` off it.
    const Mat3 clustered = sphere.detections[k].T_cam_obj.R;
    const Mat3 truth = clustered * tip.transpose();
    EXPECT_LT(Eigen::AngleAxisd(truth.transpose() * d.T_cam_obj.R).angle(),
              0.5 * Eigen::AngleAxisd(tip).angle());
  }
  EXPECT_GE(refined, static_cast<int>(members.detections.size()) / 2);
  // Predictions without their points: the members crop says what is missing.
  cluster::PointPredictions bare = s.view();
  bare.points = nullptr;
  PredictOptions o = perfect_votes();
  o.icp = true;
  EXPECT_THROW(detect_instances(bare, classes, ds.camera(), o, &away), Error);
  o.icp_crop = IcpCrop::kSphere;
  EXPECT_NO_THROW(detect_instances(bare, classes, ds.camera(), o, &away));
  EXPECT_EQ(to_string(IcpCrop::kMembers), std::string("members"));
  EXPECT_EQ(find_icp_crop("sphere"), IcpCrop::kSphere);
  EXPECT_FALSE(find_icp_crop("box"));
}

// detect_instances splits cluster::cluster_instances in two timed halves:
// both must give the same instances, on noisy votes of several instances.
TEST_F(InferTest, SameInstancesAsClusterInstances) {
  const data::SileaneDataset ds(data_);
  const auto classes = dataset_classes();
  std::mt19937_64 rng(7);
  std::normal_distribution<float> noise(0.f, 0.004f);
  for (const auto& name : ds.scene_names()) {
    PerfectScene s = perfect_scene(ds, name);
    for (auto& c : s.sample.centre) c += noise(rng);
    PredictOptions o;
    o.bandwidth = 0.02;
    o.min_bin_freq = 5;
    o.min_members = 3;
    o.pick_order = false;
    o.rotation_trim = 1.0;  // cluster_instances averages all members
    const PredictResult r = detect_instances(s.view(), classes, ds.camera(), o);
    cluster::ClusterOptions co;
    co.visibility_threshold = o.visibility_threshold;
    co.mean_shift.bandwidth = o.bandwidth;
    co.mean_shift.min_bin_freq = o.min_bin_freq;
    co.min_members = o.min_members;
    cluster::ClassSymmetry cs = classes[0].symmetry;
    cs.diameter = classes[0].diameter;  // the agreement score's length scale, as detect sets it
    const auto ref = cluster::cluster_instances(s.view(), co, {cs});
    ASSERT_EQ(r.detections.size(), ref.size()) << name;
    for (size_t k = 0; k < ref.size(); ++k) {
      EXPECT_EQ(r.detections[k].members, ref[k].members);
      EXPECT_LT((r.detections[k].T_cam_obj.t - ref[k].pose.t).norm(), 1e-12);
      EXPECT_LT((r.detections[k].T_cam_obj.R - ref[k].pose.R).cwiseAbs().maxCoeff(), 1e-12);
      EXPECT_DOUBLE_EQ(r.detections[k].score, ref[k].score);
    }
  }
}

TEST_F(InferTest, PredictorRunsEveryStageAndWritesReadableResults) {
  PredictorSetup setup;
  setup.objects_dir = data_;
  const Predictor p(model_, setup);
  ASSERT_EQ(p.classes().size(), 1u);
  EXPECT_EQ(p.classes()[0].name, "brick");
  EXPECT_TRUE(p.classes()[0].has_mesh());
  const data::SileaneDataset ds(data_);
  const std::string scene = ds.scene_names().back();
  PredictOptions o = permissive();
  o.icp = true;
  const auto depth = ds.read_depth(scene);
  const PredictResult r = p.predict_depth(depth, ds.camera(), o);
  EXPECT_EQ(r.points.size(), static_cast<size_t>(o.network_passes * p.config().npoints));
  EXPECT_EQ(r.point_detection.size(), r.points.size());
  EXPECT_GT(r.cloud_points, 0);
  ASSERT_FALSE(r.detections.empty());
  std::set<int> ranks;
  int64_t members = 0;
  for (size_t k = 0; k < r.detections.size(); ++k) {
    const auto& d = r.detections[k];
    if (k > 0) {
      EXPECT_LE(d.score, r.detections[k - 1].score);
    }
    ranks.insert(d.pick_rank);
    members += d.num_points;
    EXPECT_EQ(static_cast<int64_t>(d.members.size()), d.num_points);
    for (int64_t i : d.members) EXPECT_EQ(r.point_detection[i], static_cast<int32_t>(k));
    const Pose w = ds.camera().T_world_cam * d.T_cam_obj;
    EXPECT_LT((w.t - d.T_world_obj.t).norm(), 1e-12);
    EXPECT_TRUE(is_rotation(d.T_world_obj.R, 1e-6));
    EXPECT_GT(d.icp_fitness + (d.refined ? 1 : 0), -1);  // ran (fitness in [0, 1])
    EXPECT_GE(d.icp_fitness, 0);
    EXPECT_LE(d.icp_fitness, 1);
  }
  EXPECT_EQ(ranks.size(), r.detections.size());
  EXPECT_EQ(*ranks.begin(), 0);
  EXPECT_EQ(*ranks.rbegin(), static_cast<int>(r.detections.size()) - 1);
  EXPECT_LE(members, static_cast<int64_t>(r.points.size()));
  EXPECT_GE(r.timings.network_ms, 0);
  EXPECT_GE(r.timings.end_to_end_ms, r.timings.network_ms);
  EXPECT_GT(r.timings.refine_ms, 0);

  // The result file, read back by the evaluation's reader.
  const std::string path = (root_ / "one.json").string();
  io::write_results(path, to_result_entries(r));
  const auto back = io::read_results(path);
  ASSERT_EQ(back.size(), r.detections.size());
  for (size_t k = 0; k < back.size(); ++k) {
    EXPECT_LT((back[k].T_world_obj.t - r.detections[k].T_world_obj.t).norm(), 1e-12);
    EXPECT_DOUBLE_EQ(back[k].score, r.detections[k].score);
    EXPECT_EQ(back[k].class_id, 0);
    EXPECT_EQ(back[k].extra.at("class_name"), "brick");
    EXPECT_EQ(back[k].extra.at("num_points"), r.detections[k].num_points);
    EXPECT_EQ(back[k].extra.at("pick_rank"), r.detections[k].pick_rank);
  }
  const auto j = result_to_json(r);
  EXPECT_TRUE(j.at("timings_ms").contains("cluster_ms"));
  EXPECT_EQ(j.at("detections").size(), r.detections.size());

  // Overlay: the camera's size times the scale, with instance colours in it.
  const ImageRGB8 img = draw_overlay(r, p.classes(), &depth);
  const std::string png = (root_ / "overlay.png").string();
  io::write_png_rgb(png, img);
  const ImageRGB8 in = io::read_png_rgb(png);
  EXPECT_EQ(in.width, 2 * ds.camera().width);
  EXPECT_EQ(in.height, 2 * ds.camera().height);
  // Some detection's colour is in the picture (labels and axes drawn later
  // may cover a given instance's few dots).
  bool has_colour = false;
  for (size_t k = 0; k < r.detections.size() && !has_colour; ++k) {
    const auto c = draw::instance_colour(static_cast<int>(k));
    for (size_t i = 0; i + 2 < in.data.size() && !has_colour; i += 3)
      has_colour = in.data[i] == c[0] && in.data[i + 1] == c[1] && in.data[i + 2] == c[2];
  }
  EXPECT_TRUE(has_colour);
}

TEST_F(InferTest, SameSeedSameResult) {
  const Predictor p(model_);
  const data::SileaneDataset ds(data_);
  const auto depth = ds.read_depth(ds.scene_names()[1]);
  const auto a = p.predict_depth(depth, ds.camera(), permissive());
  const auto b = p.predict_depth(depth, ds.camera(), permissive());
  ASSERT_EQ(a.detections.size(), b.detections.size());
  for (size_t k = 0; k < a.detections.size(); ++k)
    EXPECT_EQ(a.detections[k].T_cam_obj.t, b.detections[k].T_cam_obj.t);
}

// Test-time sampling: K samples run as one batch give each sample's own
// outputs; predict_cloud votes with K × N points, sample k drawn with seed + k.
TEST_F(InferTest, NetworkPassesBatchSamplesAndEveryPassVotes) {
  const Predictor p(model_);
  const data::SileaneDataset ds(data_);
  const auto depth = ds.read_depth(ds.scene_names()[1]);
  PredictOptions one = permissive();
  one.network_passes = 1;
  const auto a = p.predict_depth(depth, ds.camera(), one);
  PredictOptions three = permissive();
  three.network_passes = 3;
  const auto b = p.predict_depth(depth, ds.camera(), three);
  ASSERT_EQ(b.points.size(), 3 * a.points.size());
  for (size_t i = 0; i < a.points.size(); ++i) ASSERT_EQ(b.points[i], a.points[i]);  // pass 0 = seed
  one.seed = 2;
  const auto c = p.predict_depth(depth, ds.camera(), one);
  for (size_t i = 0; i < c.points.size(); ++i)
    ASSERT_EQ(b.points[2 * a.points.size() + i], c.points[i]);  // pass 2 = seed + 2
  EXPECT_FALSE(b.detections.empty());

  // One batch of three copies = the sample alone, three times.
  PointSet x(a.points.begin(), a.points.end()), xxx;
  for (int k = 0; k < 3; ++k) xxx.insert(xxx.end(), x.begin(), x.end());
  const NetworkPredictions single = p.run_network(x), batch = p.run_network(xxx, 3);
  ASSERT_EQ(batch.centres.size(), 3 * single.centres.size());
  for (size_t k = 0; k < 3; ++k)
    for (size_t i = 0; i < single.centres.size(); ++i)
      ASSERT_NEAR(batch.centres[k * single.centres.size() + i], single.centres[i], 1e-5);
  EXPECT_THROW(p.run_network(x, 7), Error);  // 64 points do not split into 7
  PredictOptions bad = permissive();
  bad.network_passes = 0;
  EXPECT_THROW(p.predict_depth(depth, ds.camera(), bad), Error);
}

// Tiled sampling: each point votes only from its own tile's core. With
// windows smaller than the network's 64 points every window point is drawn
// (and some again), so the votes cover every cloud point; a margin that
// makes every window the whole cloud keeps a core's share of each sample.
TEST_F(InferTest, TilesVoteOncePerCorePoint) {
  const Predictor p(model_);
  const data::SileaneDataset ds(data_);
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> ux(-0.1f, 0.1f), uy(-0.075f, 0.075f);
  cloud::PointCloud pc;
  for (int i = 0; i < 100; ++i) pc.points.emplace_back(ux(rng), uy(rng), 0.7f);
  PredictOptions o = permissive();
  o.network_passes = 1;
  o.tiles = 2;
  o.tile_margin = 0.01;
  const auto r = p.predict_cloud(pc, ds.camera(), o);
  auto less = [](const Vec3f& a, const Vec3f& b) {
    return std::tie(a.x(), a.y(), a.z()) < std::tie(b.x(), b.y(), b.z());
  };
  std::vector<Vec3f> kept(r.points.begin(), r.points.end()), all(pc.points.begin(), pc.points.end());
  std::sort(kept.begin(), kept.end(), less);
  kept.erase(std::unique(kept.begin(), kept.end()), kept.end());
  std::sort(all.begin(), all.end(), less);
  EXPECT_EQ(kept, all);
  EXPECT_GE(r.points.size(), pc.size());
  EXPECT_LE(r.points.size(), 4 * 64u);
  // Windows of the whole cloud: 4 samples of 64, each keeping its core's
  // points only — far fewer votes than the 256 drawn.
  o.tile_margin = 1.0;
  const auto w = p.predict_cloud(pc, ds.camera(), o);
  EXPECT_GT(w.points.size(), 64u / 2);
  EXPECT_LT(w.points.size(), 2 * 64u);
  PredictOptions bad = o;
  bad.tiles = 9;
  EXPECT_THROW(p.predict_cloud(pc, ds.camera(), bad), Error);
  bad = o;
  bad.tile_margin = -1;
  EXPECT_THROW(p.predict_cloud(pc, ds.camera(), bad), Error);
  bad = o;
  bad.tiles = 8;
  bad.network_passes = 5;  // 320 samples of the network in one batch
  EXPECT_THROW(p.predict_cloud(pc, ds.camera(), bad), Error);
}

TEST_F(InferTest, ConfidenceHeadGivesProbabilitiesThatSelectionUses) {
  const data::SileaneDataset ds(data_);
  const std::vector<ClassInfo> classes = dataset_classes(/*with_meshes=*/false);
  model::NetConfig cfg = model::testing::tiny_config(ds.num_classes());
  const Predictor plain(cfg, classes, 3);
  cfg.confidence_head = {8};
  const Predictor conf(cfg, classes, 3);
  const auto depth = ds.read_depth(ds.scene_names()[1]);
  const auto r = conf.predict_depth(depth, ds.camera(), permissive());
  PointSet x(r.points.begin(), r.points.end());
  EXPECT_TRUE(plain.run_network(x).confidence.empty());
  const NetworkPredictions np = conf.run_network(x);
  ASSERT_EQ(np.confidence.size(), x.size());
  for (float c : np.confidence) {
    EXPECT_GE(c, 0.f);
    EXPECT_LE(c, 1.f);
  }
  EXPECT_EQ(np.view().confidence, np.confidence.data());
  // Selection changes the poses, not the instances found.
  PredictOptions some = permissive();
  some.confidence_fraction = 0.3;
  const auto s = conf.predict_depth(depth, ds.camera(), some);
  ASSERT_EQ(s.detections.size(), r.detections.size());
  ASSERT_FALSE(r.detections.empty());
  PredictOptions bad = permissive();
  bad.confidence_fraction = 0;
  EXPECT_THROW(conf.predict_depth(depth, ds.camera(), bad), Error);
}

// A network reading normals gets each drawn point's normal from the whole
// cropped cloud (cloud/normals.h), untiled and tiled; run_network wants them
// exactly when the network reads them.
TEST_F(InferTest, NormalsNetworkGetsTheWholeCloudsNormalOfEachDrawnPoint) {
  const data::SileaneDataset ds(data_);
  const std::vector<ClassInfo> classes = dataset_classes(/*with_meshes=*/false);
  model::NetConfig cfg = model::testing::tiny_config(ds.num_classes());
  const Predictor plain(cfg, classes, 3);
  cfg.point_features = "normals";
  cfg.input_feature_dims = 3;
  cfg.normal_neighbours = 12;
  const Predictor with(cfg, classes, 3);
  const auto depth = ds.read_depth(ds.scene_names()[1]);
  PredictOptions o = permissive();
  o.network_passes = 2;
  o.keep_votes = true;
  const auto r = with.predict_depth(depth, ds.camera(), o);
  ASSERT_EQ(r.points.size(), 2 * 64u);
  ASSERT_EQ(r.votes.centres.size(), 3 * r.points.size());
  cloud::PointCloud pc = cloud::depth_to_cloud(depth, ds.camera(), cloud::CropOptions{});
  cloud::remove_non_finite(pc);
  cloud::NormalOptions no;
  no.k = 12;  // the network's
  std::vector<int32_t> every(pc.size());
  std::iota(every.begin(), every.end(), 0);
  const PointSet whole = cloud::estimate_normals_at(pc, ds.camera(), every, no);
  PointSet x(r.points.begin(), r.points.end()), n;
  for (const Vec3f& q : x) {
    size_t i = 0;
    while (i < pc.size() && pc.points[i] != q) ++i;
    ASSERT_LT(i, pc.size());
    n.push_back(whole[i]);
  }
  const NetworkPredictions np = with.run_network(x, 2, &n);
  ASSERT_EQ(np.centres.size(), r.votes.centres.size());
  for (size_t k = 0; k < np.centres.size(); ++k)
    ASSERT_NEAR(np.centres[k], r.votes.centres[k], 1e-5) << k;
  // Other normals, other votes: the network reads them.
  PointSet up(n.size(), Vec3f(0, 0, -1));
  const NetworkPredictions other = with.run_network(x, 2, &up);
  double moved = 0;
  for (size_t k = 0; k < np.centres.size(); ++k)
    moved += std::abs(other.centres[k] - np.centres[k]);
  EXPECT_GT(moved, 0);
  EXPECT_THROW(with.run_network(x, 2), Error);  // none given
  PointSet short_n(n.begin(), n.end() - 1);
  EXPECT_THROW(with.run_network(x, 2, &short_n), Error);  // one short
  EXPECT_THROW(plain.run_network(x, 1, &n), Error);       // a network without them
  PredictOptions tiled = permissive();
  tiled.tiles = 2;
  EXPECT_FALSE(with.predict_depth(depth, ds.camera(), tiled).points.empty());
}

TEST_F(InferTest, DatasetPredictionWritesOneFilePerScene) {
  const Predictor p(model_);
  DatasetPredictOptions o;
  o.dataset_dir = data_;
  o.out_dir = (root_ / "batch").string();
  o.predict = permissive();
  o.progress = false;
  o.overlays = true;
  o.point_labels = true;
  const auto rep = predict_dataset(p, o);
  const data::SileaneDataset ds(data_);
  EXPECT_EQ(rep.scenes, static_cast<int64_t>(ds.num_scenes()));
  int64_t labelled = 0;
  for (const auto& n : ds.scene_names()) {
    EXPECT_TRUE(fs::exists(fs::path(o.out_dir) / (n + ".json"))) << n;
    EXPECT_TRUE(fs::exists(fs::path(o.out_dir) / (n + ".png"))) << n;
    // The network's points, each with the detection it joined: every
    // detection of NAME.json has points, no label points past the list.
    const std::string ply = (fs::path(o.out_dir) / (n + ".points.ply")).string();
    const auto pts = read_ply_points(ply);
    ASSERT_FALSE(pts.empty()) << n;
    EXPECT_EQ(pts.size() % static_cast<size_t>(p.config().npoints), 0u) << n;
    std::ifstream in(ply, std::ios::binary);
    const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    const size_t head = bytes.find("end_header\n") + 11;
    ASSERT_EQ(bytes.size(), head + 16 * pts.size()) << n;
    std::ifstream js(fs::path(o.out_dir) / (n + ".json"));
    const auto dets = nlohmann::json::parse(js);
    std::vector<int64_t> per(dets.size(), 0);
    for (size_t i = 0; i < pts.size(); ++i) {
      int32_t l;
      std::memcpy(&l, bytes.data() + head + 16 * i + 12, 4);
      ASSERT_GE(l, -1) << n;
      ASSERT_LT(l, static_cast<int32_t>(dets.size())) << n;
      if (l >= 0) ++per[static_cast<size_t>(l)], ++labelled;
    }
    for (size_t k = 0; k < per.size(); ++k) EXPECT_GT(per[k], 0) << n << " detection " << k;
  }
  EXPECT_GT(labelled, 0);
  const auto scenes = eval::load_scenes(data_ + "/gt", o.out_dir, eval::MissingResults::Error);
  EXPECT_EQ(scenes.size(), ds.num_scenes());
  EXPECT_NO_THROW(eval::evaluate(scenes, ds.poseutils(0)));
}

// --point-votes: the same points and labels as --point-labels, and each
// point's vote as the clustering saw it — a detection's centre is its
// members' mean vote (every member counts: no confidence head, no ICP), and
// every vote's rotation is a rotation.
TEST_F(InferTest, DatasetPredictionWritesEachPointsVote) {
  const Predictor p(model_);
  DatasetPredictOptions o;
  o.dataset_dir = data_;
  o.predict = permissive();
  o.progress = false;
  o.max_scenes = 1;
  o.point_labels = true;
  o.out_dir = (root_ / "labels_only").string();
  predict_dataset(p, o);
  o.point_votes = true;
  o.out_dir = (root_ / "votes").string();
  predict_dataset(p, o);
  const std::string name = data::SileaneDataset(data_).scene_names().front();
  auto read = [&](const std::string& dir) {
    std::ifstream in(fs::path(dir) / (name + ".points.ply"), std::ios::binary);
    return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  };
  const std::string lab = read((root_ / "labels_only").string());
  const std::string vot = read(o.out_dir);
  const std::string columns =
      "property int detection\nproperty float cx\nproperty float cy\nproperty float cz\n"
      "property float r00\n";
  ASSERT_NE(vot.find(columns), std::string::npos);
  ASSERT_NE(vot.find("property float visibility\nend_header\n"), std::string::npos)
      << "one class, no confidence head: no class or confidence column";
  const size_t hl = lab.find("end_header\n") + 11, hv = vot.find("end_header\n") + 11;
  const size_t n = (lab.size() - hl) / 16;
  ASSERT_GT(n, 0u);
  constexpr size_t kStride = 4 * (3 + 1 + 3 + 9 + 1);
  ASSERT_EQ(vot.size(), hv + kStride * n);
  auto f = [&](size_t i, size_t k) {
    float v;
    std::memcpy(&v, vot.data() + hv + kStride * i + 4 * k, 4);
    return v;
  };
  std::ifstream js(fs::path(o.out_dir) / (name + ".json"));
  const auto dets = nlohmann::json::parse(js);
  ASSERT_FALSE(dets.empty());
  std::vector<Vec3> sum(dets.size(), Vec3::Zero());
  std::vector<int64_t> count(dets.size(), 0);
  for (size_t i = 0; i < n; ++i) {
    EXPECT_EQ(std::memcmp(lab.data() + hl + 16 * i, vot.data() + hv + kStride * i, 16), 0) << i;
    int32_t l;
    std::memcpy(&l, vot.data() + hv + kStride * i + 12, 4);
    Mat3 R;
    for (int k = 0; k < 9; ++k) R(k / 3, k % 3) = f(i, 7 + static_cast<size_t>(k));
    EXPECT_NEAR((R * R.transpose() - Mat3::Identity()).norm(), 0, 1e-4) << i;
    EXPECT_NEAR(R.determinant(), 1, 1e-4) << i;
    const float v = f(i, 16);
    EXPECT_TRUE(std::isfinite(v)) << i;
    if (l < 0) continue;
    sum[static_cast<size_t>(l)] += Vec3(f(i, 4), f(i, 5), f(i, 6));
    ++count[static_cast<size_t>(l)];
  }
  for (size_t k = 0; k < dets.size(); ++k) {
    ASSERT_GT(count[k], 0) << k;
    const auto& t = dets[k].at("t_cam");
    const Vec3 mean = sum[k] / static_cast<double>(count[k]);
    for (int a = 0; a < 3; ++a)
      EXPECT_NEAR(mean[a], t[static_cast<size_t>(a)].get<double>(), 1e-4) << k << " axis " << a;
  }
  DatasetPredictOptions bad = o;
  bad.point_labels = false;
  bad.out_dir = (root_ / "votes_alone").string();
  EXPECT_THROW(predict_dataset(p, bad), Error);
}

// A crop a user has, without the ground truth: a box that holds no point
// gives zero detections (counted and warned), never an error or a fall-back.
TEST_F(InferTest, DatasetPredictionWithAnEmptyCropGivesNoDetections) {
  const Predictor p(model_);
  DatasetPredictOptions o;
  o.dataset_dir = data_;
  o.out_dir = (root_ / "batch_empty").string();
  o.predict = permissive();
  o.progress = false;
  o.crop.kind = cloud::CropKind::BinBox;
  o.crop.box_world = Eigen::AlignedBox3d(Vec3(10, 10, 10), Vec3(11, 11, 11));
  o.point_labels = o.point_votes = true;  // no point: files of zero vertices, no error
  const auto rep = predict_dataset(p, o);
  EXPECT_EQ(rep.empty_clouds, rep.scenes);
  EXPECT_EQ(rep.detections, 0);
  const data::SileaneDataset ds(data_);
  for (const auto& n : ds.scene_names())
    EXPECT_TRUE(read_ply_points((fs::path(o.out_dir) / (n + ".points.ply")).string()).empty()) << n;
  // The default crop is the dataset's empty-bin capture; without one: an error.
  DatasetPredictOptions e = o;
  e.crop = data::CropSpec{};
  e.out_dir = (root_ / "batch_empty_bin").string();
  const auto rep2 = predict_dataset(p, e);
  EXPECT_EQ(rep2.empty_clouds, 0);
  const fs::path copy = root_ / "no_empty_bin";
  fs::copy(data_, copy, fs::copy_options::recursive);
  fs::remove_all(copy / "empty");
  e.dataset_dir = copy.string();
  EXPECT_THROW(predict_dataset(p, e), Error);
}

TEST_F(InferTest, MissingOrTruncatedModelFilesAreErrors) {
  const std::string missing = (root_ / "nope.ckpt").string();
  try {
    Predictor p(missing);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(missing), std::string::npos) << e.what();
  }
  std::ifstream in(model_, std::ios::binary);
  std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const std::string cut = (root_ / "cut.ckpt").string();
  std::ofstream(cut, std::ios::binary).write(bytes.data(), bytes.size() / 2);
  try {
    Predictor p(cut);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(cut), std::string::npos) << e.what();
  }
  // A checkpoint without classes in its meta.
  const std::string bare = (root_ / "bare.ckpt").string();
  model::PPRNet net(model::testing::tiny_config());
  model::save_checkpoint(bare, net);
  EXPECT_THROW(Predictor{bare}, Error);
}

TEST_F(InferTest, BadInputsAreErrorsOrEmptyResults) {
  const Predictor p(model_);
  const data::SileaneDataset ds(data_);
  // Depth of another size than the camera.
  DepthImage small(ds.camera().width / 2, ds.camera().height, 1, 1.2f);
  EXPECT_THROW(p.predict_depth(small, ds.camera(), {}), Error);
  // An empty scene: no depth anywhere → no detections, no crash.
  DepthImage none(ds.camera().width, ds.camera().height, 1, 0.f);
  const auto r = p.predict_depth(none, ds.camera(), permissive());
  EXPECT_TRUE(r.detections.empty());
  EXPECT_EQ(r.cloud_points, 0);
  // NaN points in a cloud are dropped and counted.
  cloud::PointCloud pc;
  std::mt19937 rng(1);
  std::uniform_real_distribution<float> u(-0.1f, 0.1f);
  for (int i = 0; i < 200; ++i) pc.points.emplace_back(u(rng), u(rng), 1.2f + u(rng));
  pc.points[3].x() = std::nanf("");
  pc.points[7].z() = INFINITY;
  const auto rc = p.predict_cloud(pc, ds.camera(), permissive());
  EXPECT_EQ(rc.dropped_non_finite, 2);
  EXPECT_EQ(rc.cloud_points, 198);
  for (const auto& q : rc.points) EXPECT_TRUE(q.allFinite());
  // Invalid options name the field.
  PredictOptions bad;
  bad.min_members = 0;
  try {
    p.predict_cloud(pc, ds.camera(), bad);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("min_members"), std::string::npos);
  }
  // ICP without meshes.
  PredictOptions icp = permissive();
  icp.icp = true;
  EXPECT_THROW(p.predict_cloud(pc, ds.camera(), icp), Error);
}

// Hostile-input audit (issue 12 §1): one point at x = -1.7e38 m (a finite
// float) ended in a stack trace from three_interpolate; such points are
// dropped and counted with the non-finite ones.
TEST_F(InferTest, FarPointsAreDroppedNotFedToTheNetwork) {
  const Predictor p(model_);
  const data::SileaneDataset ds(data_);
  cloud::PointCloud pc;
  std::mt19937 rng(2);
  std::uniform_real_distribution<float> u(-0.1f, 0.1f);
  for (int i = 0; i < 200; ++i) pc.points.emplace_back(u(rng), u(rng), 1.2f + u(rng));
  pc.points[5].x() = -1.7e38f;
  pc.points[9].z() = 2e4f;
  const auto r = p.predict_cloud(pc, ds.camera(), permissive());
  EXPECT_EQ(r.dropped_non_finite, 2);
  EXPECT_EQ(r.cloud_points, 198);
  for (const auto& q : r.points) EXPECT_LE(q.cwiseAbs().maxCoeff(), cloud::kMaxPointCoordinate);
}

}  // namespace
}  // namespace pprnet::infer
