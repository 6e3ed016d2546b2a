#include "pprnet/cloud/normals.h"

#include "pprnet/core/error.h"

#include <Eigen/Eigenvalues>
#include <nanoflann.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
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

// The normal at p of its neighbours points[idx[0..m)] (see the header).
Vec3f pca_normal(const PointSet& points, const Vec3f& p, const uint32_t* idx, size_t m) {
  // Covariance about the neighbours' mean, from one pass of sums relative
  // to p (millimetre patches at a metre from the camera: the offsets keep
  // their precision; double sums).
  double s[3] = {0, 0, 0}, ss[6] = {0, 0, 0, 0, 0, 0};
  for (size_t j = 0; j < m; ++j) {
    const Vec3f d = points[idx[j]] - p;
    const double x = d.x(), y = d.y(), z = d.z();
    s[0] += x, s[1] += y, s[2] += z;
    ss[0] += x * x, ss[1] += x * y, ss[2] += x * z, ss[3] += y * y, ss[4] += y * z, ss[5] += z * z;
  }
  const double inv = 1.0 / static_cast<double>(std::max<size_t>(m, 1));
  Eigen::Matrix3d cov;
  cov(0, 0) = ss[0] - s[0] * s[0] * inv;
  cov(0, 1) = cov(1, 0) = ss[1] - s[0] * s[1] * inv;
  cov(0, 2) = cov(2, 0) = ss[2] - s[0] * s[2] * inv;
  cov(1, 1) = ss[3] - s[1] * s[1] * inv;
  cov(1, 2) = cov(2, 1) = ss[4] - s[1] * s[2] * inv;
  cov(2, 2) = ss[5] - s[2] * s[2] * inv;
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
  return nrm;
}

void check_input(const PointSet& points, const NormalOptions& opts) {
  PPRNET_CHECK(opts.k >= 3, "normal estimation: k must be at least 3 neighbours, got {}", opts.k);
  PPRNET_CHECK(points.size() < (size_t{1} << 31), "normal estimation: too many points ({})",
               points.size());
  for (size_t i = 0; i < points.size(); ++i)
    PPRNET_CHECK(points[i].allFinite(),
                 "normal estimation: point {} is not finite (remove non-finite points first)", i);
}

// Normals at the query points `at` by the k-d tree over all points.
PointSet tree_normals(const PointSet& points, const std::vector<int32_t>& at, size_t k_wanted) {
  PointSet normals(at.size());
  if (points.size() < 3) {
    for (size_t j = 0; j < at.size(); ++j) normals[j] = towards_camera(points[at[j]]);
    return normals;
  }
  const Adaptor adaptor{points};
  Tree tree(3, adaptor, nanoflann::KDTreeSingleIndexAdaptorParams(10));
  tree.buildIndex();
  const size_t k = std::min(k_wanted, points.size());
  const int64_t n = static_cast<int64_t>(at.size());
#pragma omp parallel
  {
    std::vector<uint32_t> idx(k);
    std::vector<float> d2(k);
#pragma omp for schedule(static, 512)
    for (int64_t j = 0; j < n; ++j) {
      const Vec3f& p = points[static_cast<size_t>(at[static_cast<size_t>(j)])];
      nanoflann::KNNResultSet<float, uint32_t> rs(k);
      rs.init(idx.data(), d2.data());
      tree.findNeighbors(rs, p.data(), nanoflann::SearchParams());
      normals[static_cast<size_t>(j)] = pca_normal(points, p, idx.data(), rs.size());
    }
  }
  return normals;
}

}  // namespace

PointSet estimate_normals(const PointSet& points, const NormalOptions& opts) {
  check_input(points, opts);
  std::vector<int32_t> all(points.size());
  std::iota(all.begin(), all.end(), 0);
  return tree_normals(points, all, opts.k);
}

namespace {

// Each pixel's point index (-1: none), row-major; empty when the cloud does
// not come from `camera`'s image (no pixels, one outside it, or a repeat).
std::vector<int32_t> pixel_grid(const PointCloud& cloud, const Camera& camera) {
  if (cloud.empty() || cloud.pixel.size() != cloud.points.size() || camera.width <= 0 ||
      camera.height <= 0)
    return {};
  const int64_t np = static_cast<int64_t>(camera.width) * camera.height;
  std::vector<int32_t> grid(static_cast<size_t>(np), -1);
  for (size_t i = 0; i < cloud.size(); ++i) {
    const int32_t px = cloud.pixel[i];
    if (px < 0 || px >= np || grid[static_cast<size_t>(px)] >= 0) return {};
    grid[static_cast<size_t>(px)] = static_cast<int32_t>(i);
  }
  return grid;
}

}  // namespace

bool normals_use_pixel_grid(const PointCloud& cloud, const Camera& camera) {
  return !pixel_grid(cloud, camera).empty();
}

PointSet estimate_normals_at(const PointCloud& cloud, const Camera& camera,
                             const std::vector<int32_t>& at, const NormalOptions& opts) {
  const PointSet& points = cloud.points;
  check_input(points, opts);
  for (size_t j = 0; j < at.size(); ++j)
    PPRNET_CHECK(at[j] >= 0 && static_cast<size_t>(at[j]) < points.size(),
                 "normal estimation: index {} (entry {}) is outside the cloud of {} points", at[j],
                 j, points.size());
  const std::vector<int32_t> grid = pixel_grid(cloud, camera);
  if (grid.empty()) return tree_normals(points, at, opts.k);

  const int W = camera.width, H = camera.height;
  const int r = static_cast<int>(std::ceil(0.75 * std::sqrt(static_cast<double>(opts.k))));
  // The inner window (side 2 ri + 1 ≥ √k) first: its k nearest bound the
  // distance of any outer point that can still be among the k nearest, so
  // the outer ring adds only those nearer (the k nearest of the whole
  // window, as a selection over it would give, ties aside).
  const int ri =
      std::min(r, static_cast<int>(std::ceil(0.5 * std::sqrt(static_cast<double>(opts.k)))));
  const size_t k = opts.k;
  const size_t window = static_cast<size_t>(2 * r + 1) * (2 * r + 1);
  // Each pixel's point, row-major (the distance tests read rows of it).
  std::vector<Vec3f> xyz(static_cast<size_t>(W) * H, Vec3f::Zero());
  for (size_t i = 0; i < points.size(); ++i) xyz[static_cast<size_t>(cloud.pixel[i])] = points[i];
  PointSet normals(at.size());
  const int64_t n = static_cast<int64_t>(at.size());
#pragma omp parallel
  {
    std::vector<std::pair<float, uint32_t>> cand;
    cand.reserve(window);
    std::vector<uint32_t> idx;
    idx.reserve(window);
#pragma omp for schedule(static, 256)
    for (int64_t j = 0; j < n; ++j) {
      const size_t i = static_cast<size_t>(at[static_cast<size_t>(j)]);
      const Vec3f& p = points[i];
      const int u = cloud.pixel[i] % W, v = cloud.pixel[i] / W;
      cand.clear();
      // Pixels x0..x1 of row y, nearer than sqrt(limit).
      auto scan = [&](int y, int x0, int x1, float limit) {
        const size_t row = static_cast<size_t>(y) * W;
        for (int x = std::max(0, x0); x <= std::min(W - 1, x1); ++x) {
          const int32_t q = grid[row + x];
          if (q < 0) continue;
          const float d2 = (xyz[row + x] - p).squaredNorm();
          if (d2 < limit) cand.emplace_back(d2, static_cast<uint32_t>(q));
        }
      };
      const float inf = std::numeric_limits<float>::infinity();
      for (int y = std::max(0, v - ri); y <= std::min(H - 1, v + ri); ++y)
        scan(y, u - ri, u + ri, inf);
      float tau = inf;
      if (cand.size() >= k) {
        std::nth_element(cand.begin(), cand.begin() + static_cast<std::ptrdiff_t>(k) - 1,
                         cand.end());
        tau = cand[k - 1].first;
        cand.resize(k);
      }
      for (int y = std::max(0, v - r); y <= std::min(H - 1, v + r); ++y) {
        if (y < v - ri || y > v + ri) {
          scan(y, u - r, u + r, tau);
        } else {
          scan(y, u - r, u - ri - 1, tau);
          scan(y, u + ri + 1, u + r, tau);
        }
      }
      if (cand.size() > k)
        std::nth_element(cand.begin(), cand.begin() + static_cast<std::ptrdiff_t>(k) - 1,
                         cand.end());
      const size_t m = std::min(k, cand.size());
      idx.resize(m);
      for (size_t c = 0; c < m; ++c) idx[c] = cand[c].second;
      normals[static_cast<size_t>(j)] = pca_normal(points, p, idx.data(), m);
    }
  }
  return normals;
}

}  // namespace pprnet::cloud
