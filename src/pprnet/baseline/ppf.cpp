#include "pprnet/baseline/ppf.h"

#include "pprnet/core/error.h"
#include "pprnet/geometry/mesh_properties.h"
#include "pprnet/geometry/mesh_sampling.h"
#include "pprnet/registration/icp.h"

#include <opencv2/core.hpp>
#include <opencv2/surface_matching.hpp>
#include <opencv2/surface_matching/ppf_helpers.hpp>

#include <algorithm>
#include <random>

namespace pprnet::baseline {

namespace ppf = cv::ppf_match_3d;

struct PpfDetector::Impl {
  std::unique_ptr<ppf::PPF3DDetector> detector;
  cv::Mat model;  // Nx6 float: x y z nx ny nz (object frame)
  std::unique_ptr<registration::IcpModel> icp_model;
};

PpfDetector::PpfDetector(const TriangleMesh& mesh, const PpfOptions& opts)
    : impl_(std::make_unique<Impl>()), opts_(opts) {
  PPRNET_CHECK(opts.model_points >= 100, "PPF: model_points must be at least 100");
  PPRNET_CHECK(opts.num_angles >= 4, "PPF: num_angles must be at least 4");
  diameter_ = compute_surface_properties(mesh).diameter;
  const SurfaceSamples s = sample_surface(mesh, opts.model_points, opts.seed);
  impl_->model = cv::Mat(static_cast<int>(s.size()), 6, CV_32F);
  for (size_t i = 0; i < s.size(); ++i) {
    float* row = impl_->model.ptr<float>(static_cast<int>(i));
    for (int c = 0; c < 3; ++c) {
      row[c] = static_cast<float>(s.points[i][c]);
      row[3 + c] = static_cast<float>(s.normals[i][c]);
    }
  }
  impl_->detector = std::make_unique<ppf::PPF3DDetector>(
      opts.relative_sampling_step, opts.relative_distance_step, opts.num_angles);
  impl_->detector->trainModel(impl_->model);
  if (opts.icp) {
    PPRNET_CHECK(opts.hypotheses >= opts.max_results,
                 "PPF: hypotheses ({}) must be at least max_results ({})", opts.hypotheses,
                 opts.max_results);
    impl_->icp_model = std::make_unique<registration::IcpModel>(
        registration::IcpModel::from_mesh(mesh, 3000, opts.seed + 7));
  }
}

PpfDetector::~PpfDetector() = default;

std::vector<ScoredPose> PpfDetector::detect(const cloud::PointCloud& scene,
                                               const Camera& cam) const {
  std::vector<ScoredPose> out;
  if (scene.size() < 10) return out;
  // Random subset, then normals oriented towards the camera (origin).
  std::vector<size_t> idx(scene.size());
  for (size_t i = 0; i < idx.size(); ++i) idx[i] = i;
  if (idx.size() > opts_.max_scene_points) {
    std::mt19937_64 rng(opts_.seed + 1);
    std::shuffle(idx.begin(), idx.end(), rng);
    idx.resize(opts_.max_scene_points);
    std::sort(idx.begin(), idx.end());
  }
  cv::Mat pc(static_cast<int>(idx.size()), 3, CV_32F);
  for (size_t i = 0; i < idx.size(); ++i) {
    const Vec3f& p = scene.points[idx[i]];
    PPRNET_CHECK(p.allFinite(), "PPF: scene point {} is not finite", idx[i]);
    float* row = pc.ptr<float>(static_cast<int>(i));
    row[0] = p.x();
    row[1] = p.y();
    row[2] = p.z();
  }
  cv::Mat pcn;
  ppf::computeNormalsPC3d(pc, pcn, opts_.normal_neighbours, true, cv::Vec3f(0, 0, 0));

  std::vector<ppf::Pose3DPtr> poses;
  impl_->detector->match(pcn, poses, opts_.relative_scene_sample_step,
                         opts_.relative_scene_distance);
  std::sort(poses.begin(), poses.end(),
            [](const ppf::Pose3DPtr& a, const ppf::Pose3DPtr& b) { return a->numVotes > b->numVotes; });

  struct Hypothesis {
    Pose T_cam_obj;
    double score;
    double residual = -1;
  };
  std::vector<Hypothesis> hyps;
  for (const auto& p : poses) {
    Hypothesis h;
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) h.T_cam_obj.R(r, c) = p->pose(r, c);
      h.T_cam_obj.t[r] = p->pose(r, 3);
    }
    h.T_cam_obj.R = project_to_rotation(h.T_cam_obj.R);
    h.score = static_cast<double>(p->numVotes);
    hyps.push_back(h);
  }
  // Best first; a hypothesis whose centre is near a better one's is dropped.
  const double r2 = std::pow(opts_.nms_radius_rel * diameter_, 2);
  auto suppress = [&](std::vector<Hypothesis> in, int limit) {
    std::stable_sort(in.begin(), in.end(),
                     [](const Hypothesis& a, const Hypothesis& b) { return a.score > b.score; });
    std::vector<Hypothesis> kept;
    for (const auto& h : in) {
      if (static_cast<int>(kept.size()) >= limit) break;
      bool dup = false;
      for (const auto& k : kept)
        if ((h.T_cam_obj.t - k.T_cam_obj.t).squaredNorm() < r2) {
          dup = true;
          break;
        }
      if (!dup) kept.push_back(h);
    }
    return kept;
  };
  std::vector<Hypothesis> kept = suppress(hyps, opts_.icp ? opts_.hypotheses : opts_.max_results);
  if (opts_.icp && !kept.empty()) {
    registration::IcpOptions io;
    io.max_correspondence_distance = opts_.icp_gate_rel * diameter_;
    io.camera_facing_only = true;
    io.trim_fraction = 0.9;
    std::vector<Pose> init;
    for (const auto& h : kept) init.push_back(h.T_cam_obj);
    const auto refined = registration::refine_poses(*impl_->icp_model, scene.points, init, io);
    for (size_t k = 0; k < kept.size(); ++k) {
      kept[k].T_cam_obj = refined[k].pose;
      kept[k].score = static_cast<double>(refined[k].num_inliers);
      kept[k].residual = refined[k].inlier_rmse;
    }
    kept = suppress(std::move(kept), opts_.max_results);
  }
  for (const auto& h : kept) {
    ScoredPose d;
    d.T_world_obj = cam.T_world_cam * h.T_cam_obj;
    d.score = h.score;
    d.extra["method"] = "ppf";
    if (opts_.icp) d.extra["icp_rmse"] = h.residual;
    out.push_back(d);
  }
  return out;
}

}  // namespace pprnet::baseline
