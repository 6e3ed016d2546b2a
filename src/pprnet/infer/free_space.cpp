#include "pprnet/infer/free_space.h"

#include "pprnet/core/error.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace pprnet::infer {

namespace {
constexpr float kNone = std::numeric_limits<float>::infinity();
}

ObservedDepth::ObservedDepth(const Camera& camera, const PointSet& points) : camera_(camera) {
  PPRNET_CHECK(camera.width > 0 && camera.height > 0, "ObservedDepth: camera is {}x{} pixels",
               camera.width, camera.height);
  const int w = camera.width, h = camera.height;
  std::vector<float> z(size_t(w) * size_t(h), kNone);
  for (const Vec3f& q : points) {
    const Vec3 p = q.cast<double>();
    if (!(p.z() > 0) || !p.allFinite()) continue;
    const Vec2 uv = camera.project(p);
    const long c = std::lround(uv.x()), r = std::lround(uv.y());
    if (c < 0 || r < 0 || c >= w || r >= h) continue;
    float& d = z[size_t(r) * size_t(w) + size_t(c)];
    if (d == kNone) ++observed_;
    d = std::min(d, float(p.z()));
  }
  // Separable 3×3 minimum: rows, then columns.
  std::vector<float> tmp(z.size(), kNone);
  for (int r = 0; r < h; ++r)
    for (int c = 0; c < w; ++c) {
      float m = z[size_t(r) * w + c];
      if (c > 0) m = std::min(m, z[size_t(r) * w + c - 1]);
      if (c + 1 < w) m = std::min(m, z[size_t(r) * w + c + 1]);
      tmp[size_t(r) * w + c] = m;
    }
  zmin_.assign(z.size(), kNone);
  for (int r = 0; r < h; ++r)
    for (int c = 0; c < w; ++c) {
      float m = tmp[size_t(r) * w + c];
      if (r > 0) m = std::min(m, tmp[size_t(r - 1) * w + c]);
      if (r + 1 < h) m = std::min(m, tmp[size_t(r + 1) * w + c]);
      zmin_[size_t(r) * w + c] = m;
    }
}

float ObservedDepth::near_depth(double u, double v) const {
  if (!std::isfinite(u) || !std::isfinite(v)) return kNone;
  const long c = std::lround(u), r = std::lround(v);
  if (c < 0 || r < 0 || c >= camera_.width || r >= camera_.height) return kNone;
  return zmin_[size_t(r) * size_t(camera_.width) + size_t(c)];
}

FreeSpaceCheck free_space_violations(const registration::IcpModel& model, const Pose& T_cam_obj,
                                     const ObservedDepth& observed, double tolerance) {
  PPRNET_CHECK(std::isfinite(tolerance) && tolerance >= 0,
               "free_space_violations: tolerance {} must be finite and >= 0", tolerance);
  FreeSpaceCheck out;
  const auto& pts = model.points();
  const auto& nrm = model.normals();
  for (size_t i = 0; i < pts.size(); ++i) {
    const Vec3 p = T_cam_obj.R * pts[i] + T_cam_obj.t;
    if (!(p.z() > 0)) continue;
    if ((T_cam_obj.R * nrm[i]).dot(-p) <= 0) continue;  // faces away from the camera
    const Vec2 uv = observed.camera().project(p);
    const float z = observed.near_depth(uv.x(), uv.y());
    if (z == kNone) continue;
    ++out.tested;
    if (p.z() < double(z) - tolerance) ++out.violations;
  }
  return out;
}

}  // namespace pprnet::infer
