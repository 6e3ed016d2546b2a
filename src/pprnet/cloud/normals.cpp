#include "pprnet/cloud/normals.h"

#include "pprnet/core/error.h"

#include <Eigen/Eigenvalues>
#include <nanoflann.hpp>

#include <algorithm>
#include <cmath>
#include <vector>

namespace pprnet::cloud {

namespace {

// nanoflann's dataset interface over the packed points.
struct Adaptor {
  const PointSet& pts;
  size_t kdtree_get_point_count() const { return pts.size(); }
  float kdtree_get_pt(size_t i, size_t d) const { return pts[i][static_cast<int>(d)]; }
  template <class BBox>
  bool kdtree_get_bbox(BBox&) const {
    return false;
  }
};
using Tree = nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<float, Adaptor>,
                                                 Adaptor, 3, uint32_t>;

Vec3f towards_camera(const Vec3f& p) {
  const float n = p.norm();
  return n > 0 ? Vec3f(-p / n) : Vec3f(0, 0, -1);
}

}  // namespace

PointSet estimate_normals(const PointSet& points, const NormalOptions& opts) {
  PPRNET_CHECK(opts.k >= 3, "normal estimation: k must be at least 3 neighbours, got {}", opts.k);
  PPRNET_CHECK(points.size() < (size_t{1} << 31), "normal estimation: too many points ({})",
               points.size());
  for (size_t i = 0; i < points.size(); ++i)
    PPRNET_CHECK(points[i].allFinite(),
                 "normal estimation: point {} is not finite (remove non-finite points first)", i);
  PointSet normals(points.size());
  if (points.size() < 3) {
    for (size_t i = 0; i < points.size(); ++i) normals[i] = towards_camera(points[i]);
    return normals;
  }
  const Adaptor adaptor{points};
  Tree tree(3, adaptor, nanoflann::KDTreeSingleIndexAdaptorParams(10));
  tree.buildIndex();
  const size_t k = std::min(opts.k, points.size());
  const int64_t n = static_cast<int64_t>(points.size());
#pragma omp parallel
  {
    std::vector<uint32_t> idx(k);
    std::vector<float> d2(k);
#pragma omp for schedule(static, 512)
    for (int64_t i = 0; i < n; ++i) {
      const Vec3f& p = points[static_cast<size_t>(i)];
      nanoflann::KNNResultSet<float, uint32_t> rs(k);
      rs.init(idx.data(), d2.data());
      tree.findNeighbors(rs, p.data(), nanoflann::SearchParams());
      const size_t m = rs.size();
      // Covariance about the neighbours' mean, relative to p (precision:
      // millimetre patches at a metre from the camera).
      Eigen::Vector3d mean = Eigen::Vector3d::Zero();
      for (size_t j = 0; j < m; ++j) mean += (points[idx[j]] - p).cast<double>();
      mean /= static_cast<double>(m);
      Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
      for (size_t j = 0; j < m; ++j) {
        const Eigen::Vector3d d = (points[idx[j]] - p).cast<double>() - mean;
        cov += d * d.transpose();
      }
      Vec3f nrm = towards_camera(p);
      if (m >= 3 && cov.trace() > 0) {
        Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es;
        es.computeDirect(cov);
        const Eigen::Vector3d e = es.eigenvectors().col(0);  // smallest eigenvalue
        if (e.allFinite() && e.norm() > 0) {
          Vec3f v = e.normalized().cast<float>();
          if (v.dot(p) > 0) v = -v;
          nrm = v;
        }
      }
      normals[static_cast<size_t>(i)] = nrm;
    }
  }
  return normals;
}

}  // namespace pprnet::cloud
