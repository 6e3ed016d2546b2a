#include "pprnet/sim/bulk.h"

#include "pprnet/core/error.h"

#include <algorithm>
#include <array>
#include <cmath>

namespace pprnet::sim {

PartSize part_size(const Part& part) {
  PPRNET_CHECK(!part.mesh.empty(), "bulk: part \"{}\" has an empty mesh", part.name);
  Vec3 lo = Vec3::Constant(1e300), hi = Vec3::Constant(-1e300);
  double r = 0;
  for (const auto& v : part.mesh.vertices) {
    lo = lo.cwiseMin(v);
    hi = hi.cwiseMax(v);
    r = std::max(r, v.norm());
  }
  std::array<double, 3> e{hi.x() - lo.x(), hi.y() - lo.y(), hi.z() - lo.z()};
  std::sort(e.begin(), e.end(), [](double a, double b) { return a > b; });
  return {e[0], e[1], e[2], 2 * r};
}

namespace {
std::vector<double> normalised_weights(const std::vector<Part>& parts,
                                       const std::vector<double>& weights) {
  PPRNET_CHECK(!parts.empty(), "bulk: no parts given");
  if (weights.empty()) return std::vector<double>(parts.size(), 1.0 / parts.size());
  PPRNET_CHECK(weights.size() == parts.size(), "bulk: {} weights for {} parts", weights.size(),
               parts.size());
  double total = 0;
  for (double w : weights) {
    PPRNET_CHECK(w >= 0 && std::isfinite(w), "bulk: weight {} must be ≥ 0", w);
    total += w;
  }
  PPRNET_CHECK(total > 0, "bulk: weights sum to 0");
  std::vector<double> out;
  for (double w : weights) out.push_back(w / total);
  return out;
}
}  // namespace

ToteOptions bulk_tote(const std::vector<Part>& parts, const std::vector<double>& weights,
                      int instances, const BulkSizingOptions& opt) {
  PPRNET_CHECK(instances >= 1, "bulk: instances = {} must be ≥ 1", instances);
  PPRNET_CHECK(opt.layers > 0 && std::isfinite(opt.layers), "bulk: layers = {} must be > 0",
               opt.layers);
  PPRNET_CHECK(opt.aspect > 0 && std::isfinite(opt.aspect), "bulk: aspect = {} must be > 0",
               opt.aspect);
  PPRNET_CHECK(opt.wall > 0, "bulk: wall = {} m must be > 0", opt.wall);
  const std::vector<double> w = normalised_weights(parts, weights);
  double footprint = 0, e1 = 0, e2 = 0, dmax = 0;
  for (size_t i = 0; i < parts.size(); ++i) {
    const PartSize s = part_size(parts[i]);
    footprint += w[i] * s.e0 * s.e1;
    e1 += w[i] * s.e1;
    e2 += w[i] * s.e2;
    if (w[i] > 0) dmax = std::max(dmax, s.diameter);
  }
  const double area = instances * footprint / opt.layers;
  ToteOptions t;
  t.length = std::max(std::sqrt(area * opt.aspect), 1.5 * dmax);
  t.width = std::max(std::sqrt(area / opt.aspect), 1.5 * dmax);
  t.height = std::max(dmax, opt.layers * e2 + e1 / 2);
  t.wall = opt.wall;
  return t;
}

PileOptions bulk_pile_options(const std::vector<Part>& parts, const std::vector<double>& weights,
                              int instances, const BulkSizingOptions& opt, PileOptions base) {
  base.tote = bulk_tote(parts, weights, instances, opt);
  const std::vector<double> w = normalised_weights(parts, weights);
  double d = 0;
  for (size_t i = 0; i < parts.size(); ++i) d += w[i] * part_size(parts[i]).diameter;
  base.max_instances = instances;
  base.drop_batch = 1;
  base.drop_area = 1.0;
  base.drop_height_min = 0.0;
  base.drop_height_max = d / 2;
  base.freeze_distant = true;
  base.freeze_buried_depth = d / 2;  // only the heap's top layer near the drop can move
  return base;
}

double image_aspect(const Camera& c) { return (c.width / c.fu) / (c.height / c.fv); }

Camera frame_tote(const ToteOptions& tote, const Camera& intrinsics, double margin,
                  double headroom) {
  PPRNET_CHECK(margin >= 1 && std::isfinite(margin), "frame_tote: margin = {} must be ≥ 1", margin);
  PPRNET_CHECK(headroom >= 0, "frame_tote: headroom = {} m must be ≥ 0", headroom);
  Camera c = intrinsics;
  c.cu = (c.width - 1) / 2.0;
  c.cv = (c.height - 1) / 2.0;
  // Half the image, in normalised image coordinates, less half a pixel (the
  // last pixel centre): a point at (x, y) of the rim plane is in view when
  // |x| / dz ≤ cu / fu and |y| / dz ≤ cv / fv.
  const double dz = margin * std::max(tote.length / 2 * c.fu / c.cu, tote.width / 2 * c.fv / c.cv);
  const double zc = tote.height + dz;
  c.T_world_cam.R = Quat(0, 1, 0, 0).toRotationMatrix();  // down, columns along +x
  c.T_world_cam.t = Vec3(0, 0, zc);
  c.clip_start = std::max(0.01, dz - headroom);
  c.clip_end = zc + 0.1;
  return c;
}

}  // namespace pprnet::sim
