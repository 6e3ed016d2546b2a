#include "pprnet/cloud/point_cloud.h"

#include "pprnet/core/error.h"
#include "pprnet/core/log.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <random>

namespace pprnet::cloud {

PointCloud depth_to_cloud(const DepthImage& depth, const Camera& cam, const CropOptions& crop,
                          const Image16* segmentation, double min_depth, double max_depth) {
  PPRNET_CHECK(depth.channels == 1, "depth image must have one channel, has {}", depth.channels);
  PPRNET_CHECK(depth.width == cam.width && depth.height == cam.height,
               "depth image is {}x{} but the camera is {}x{}", depth.width, depth.height,
               cam.width, cam.height);
  using Mode = CropOptions::Mode;
  if (crop.mode == Mode::Segmentation) {
    PPRNET_CHECK(segmentation != nullptr, "crop by segmentation needs a segmentation image");
    PPRNET_CHECK(segmentation->width == depth.width && segmentation->height == depth.height,
                 "segmentation is {}x{} but depth is {}x{}", segmentation->width,
                 segmentation->height, depth.width, depth.height);
  }
  if (crop.mode == Mode::ReferenceDepth) {
    PPRNET_CHECK(crop.reference != nullptr, "crop by reference depth needs the empty-bin depth");
    PPRNET_CHECK(crop.reference->width == depth.width && crop.reference->height == depth.height,
                 "reference depth is {}x{} but depth is {}x{}", crop.reference->width,
                 crop.reference->height, depth.width, depth.height);
  }
  if (crop.mode == Mode::BinBox)
    PPRNET_CHECK(!crop.box_world.isEmpty(), "crop by bin box needs a non-empty box");

  PointCloud out;
  out.points.reserve(depth.num_pixels() / 2);
  out.pixel.reserve(depth.num_pixels() / 2);
  const Pose& T = cam.T_world_cam;
  for (int y = 0; y < depth.height; ++y) {
    for (int x = 0; x < depth.width; ++x) {
      const double z = depth(x, y);
      if (!(z > 0) || !std::isfinite(z)) continue;
      if (min_depth > 0 && z < min_depth) continue;
      if (max_depth > 0 && z > max_depth) continue;
      if (crop.mode == Mode::Segmentation && (*segmentation)(x, y) == 0) continue;
      if (crop.mode == Mode::ReferenceDepth) {
        const double zr = (*crop.reference)(x, y);
        // No reference depth (a hole in the empty-bin image): keep the point.
        if (zr > 0 && std::isfinite(zr) && z > zr - crop.reference_margin) continue;
      }
      const Vec3 p = cam.back_project(x, y, z);
      if (crop.mode == Mode::BinBox && !crop.box_world.contains(T * p)) continue;
      out.points.push_back(p.cast<float>());
      out.pixel.push_back(y * depth.width + x);
    }
  }
  return out;
}

CropKind parse_crop_kind(const std::string& text) {
  if (text == "empty-bin") return CropKind::EmptyBin;
  if (text == "bin-box") return CropKind::BinBox;
  if (text == "none") return CropKind::None;
  if (text == "oracle-segmentation") return CropKind::OracleSegmentation;
  if (text == "segmentation") {
    log::warn("crop 'segmentation' is the ground-truth mask, an oracle no user has; "
              "say 'oracle-segmentation' (ablations only)");
    return CropKind::OracleSegmentation;
  }
  fail("crop '{}': expected empty-bin, bin-box, none or oracle-segmentation", text);
}

const char* to_string(CropKind kind) {
  switch (kind) {
    case CropKind::EmptyBin: return "empty-bin";
    case CropKind::BinBox: return "bin-box";
    case CropKind::None: return "none";
    case CropKind::OracleSegmentation: return "oracle-segmentation";
  }
  return "?";
}

DepthImage empty_bin_reference(const std::vector<const DepthImage*>& captures,
                               int median_radius) {
  PPRNET_CHECK(!captures.empty() && captures[0] != nullptr,
               "empty-bin reference: no capture of the empty bin given");
  PPRNET_CHECK(median_radius >= 0 && median_radius <= 16,
               "empty-bin reference: median radius {} outside [0, 16]", median_radius);
  const int W = captures[0]->width, H = captures[0]->height;
  for (const DepthImage* c : captures) {
    PPRNET_CHECK(c != nullptr && c->channels == 1 && c->width == W && c->height == H,
                 "empty-bin reference: captures differ in size ({}x{} expected)", W, H);
  }
  auto valid = [](float z) { return z > 0 && std::isfinite(z); };
  // 1. median over the captures
  DepthImage m(W, H, 1, 0.0f);
  std::vector<float> v;
  for (size_t p = 0; p < m.data.size(); ++p) {
    v.clear();
    for (const DepthImage* c : captures)
      if (valid(c->data[p])) v.push_back(c->data[p]);
    if (v.empty()) continue;
    std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
    m.data[p] = v[v.size() / 2];
  }
  if (median_radius == 0) return m;
  // 2. median over the window's valid values
  const int r = median_radius;
  DepthImage out(W, H, 1, 0.0f);
#pragma omp parallel for schedule(static)
  for (int y = 0; y < H; ++y) {
    std::vector<float> w;
    w.reserve(static_cast<size_t>((2 * r + 1) * (2 * r + 1)));
    for (int x = 0; x < W; ++x) {
      w.clear();
      const int y0 = std::max(0, y - r), y1 = std::min(H - 1, y + r);
      const int x0 = std::max(0, x - r), x1 = std::min(W - 1, x + r);
      for (int yy = y0; yy <= y1; ++yy)
        for (int xx = x0; xx <= x1; ++xx) {
          const float z = m(xx, yy);
          if (valid(z)) w.push_back(z);
        }
      // At least a third of the window's pixels inside the image.
      if (3 * w.size() < static_cast<size_t>((y1 - y0 + 1) * (x1 - x0 + 1))) continue;
      std::nth_element(w.begin(), w.begin() + w.size() / 2, w.end());
      out.data[static_cast<size_t>(y) * W + x] = w[w.size() / 2];
    }
  }
  return out;
}

EmptyBin make_empty_bin(const std::vector<const DepthImage*>& captures, int median_radius) {
  EmptyBin e;
  e.reference = empty_bin_reference(captures, median_radius);
  std::vector<float> d;
  d.reserve(e.reference.data.size());
  for (const DepthImage* c : captures)
    for (size_t p = 0; p < c->data.size(); ++p) {
      const float z = c->data[p], r = e.reference.data[p];
      if (z > 0 && r > 0 && std::isfinite(z)) d.push_back(std::abs(z - r));
    }
  PPRNET_CHECK(!d.empty(), "empty-bin reference: the captures hold no depth");
  std::nth_element(d.begin(), d.begin() + d.size() / 2, d.end());
  e.noise_sigma = 1.4826 * d[d.size() / 2];
  return e;
}

CropOptions empty_bin_crop(const EmptyBin& e, double min_margin, double sigmas) {
  PPRNET_CHECK(min_margin >= 0 && min_margin < 0.1 && sigmas >= 0 && sigmas <= 10,
               "empty-bin crop: margin {} m / {} sigmas out of range", min_margin, sigmas);
  CropOptions c;
  c.mode = CropOptions::Mode::ReferenceDepth;
  c.reference = &e.reference;
  c.reference_margin = std::max(min_margin, sigmas * e.noise_sigma);
  return c;
}

size_t remove_non_finite(PointCloud& cloud) {
  size_t w = 0;
  const bool has_pixels = cloud.pixel.size() == cloud.points.size();
  for (size_t i = 0; i < cloud.points.size(); ++i) {
    const Vec3f& p = cloud.points[i];
    if (!p.allFinite() || p.cwiseAbs().maxCoeff() > kMaxPointCoordinate) continue;
    cloud.points[w] = cloud.points[i];
    if (has_pixels) cloud.pixel[w] = cloud.pixel[i];
    ++w;
  }
  const size_t dropped = cloud.points.size() - w;
  cloud.points.resize(w);
  if (has_pixels) cloud.pixel.resize(w);
  return dropped;
}

namespace {

std::vector<int32_t> farthest_point(const std::vector<Vec3f>& pts, size_t n, std::mt19937_64& rng) {
  const size_t N = pts.size();
  std::vector<int32_t> out;
  out.reserve(n);
  std::vector<float> d2(N, std::numeric_limits<float>::max());
  size_t cur = std::uniform_int_distribution<size_t>(0, N - 1)(rng);
  for (size_t k = 0; k < n; ++k) {
    out.push_back(static_cast<int32_t>(cur));
    const Vec3f c = pts[cur];
    float best = -1;
    size_t best_i = 0;
    for (size_t i = 0; i < N; ++i) {
      const float d = (pts[i] - c).squaredNorm();
      if (d < d2[i]) d2[i] = d;
      if (d2[i] > best) {
        best = d2[i];
        best_i = i;
      }
    }
    cur = best_i;
  }
  return out;
}

}  // namespace

std::vector<int32_t> resample_indices(const PointSet& points, size_t n, Resample mode,
                                      uint64_t seed) {
  const size_t N = points.size();
  PPRNET_CHECK(N > 0, "cannot resample an empty point cloud to {} points", n);
  std::mt19937_64 rng(seed);
  std::vector<int32_t> out;
  if (N >= n) {
    if (mode == Resample::FarthestPoint) return farthest_point(points, n, rng);
    std::vector<int32_t> all(N);
    std::iota(all.begin(), all.end(), 0);
    // Partial Fisher–Yates: the first n are a uniform random subset.
    for (size_t i = 0; i < n; ++i) {
      const size_t j = std::uniform_int_distribution<size_t>(i, N - 1)(rng);
      std::swap(all[i], all[j]);
    }
    all.resize(n);
    return all;
  }
  out.resize(N);
  std::iota(out.begin(), out.end(), 0);
  std::uniform_int_distribution<int32_t> pick(0, static_cast<int32_t>(N) - 1);
  while (out.size() < n) out.push_back(pick(rng));
  // Shuffled: the points arrive in image (row-major) order, and the network's
  // ball query takes the *first* K points of a ball — in index order that
  // would be a one-sided strip of the neighbourhood. Training draws random-
  // order subsets of its cache, so inference on sparse scenes (fewer points
  // than the network's count) must not differ from it.
  std::shuffle(out.begin(), out.end(), rng);
  return out;
}

PointSet gather(const PointSet& points, const std::vector<int32_t>& indices) {
  PointSet out;
  out.reserve(indices.size());
  for (const int32_t i : indices) {
    PPRNET_CHECK(i >= 0 && static_cast<size_t>(i) < points.size(),
                 "gather: index {} outside a set of {} points", i, points.size());
    out.push_back(points[static_cast<size_t>(i)]);
  }
  return out;
}

}  // namespace pprnet::cloud
