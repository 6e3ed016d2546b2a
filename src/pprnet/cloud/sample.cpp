#include "pprnet/cloud/sample.h"

#include "pprnet/cloud/normals.h"
#include "pprnet/core/error.h"
#include "pprnet/io/json_io.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>
#include <random>
#include <sstream>
#include <unordered_map>

namespace pprnet::cloud {

Sample make_sample(const PointCloud& cloud, const Image16& segmentation,
                   const std::vector<GtInstance>& gt, const Camera& cam,
                   const SampleOptions& opts) {
  PPRNET_CHECK(!cloud.empty(), "the scene has no points (after background removal)");
  PPRNET_CHECK(cloud.pixel.size() == cloud.points.size(),
               "the point cloud has no source pixels: labels need them");
  PPRNET_CHECK(segmentation.width == cam.width && segmentation.height == cam.height,
               "segmentation is {}x{} but the camera is {}x{}", segmentation.width,
               segmentation.height, cam.width, cam.height);
  PPRNET_CHECK(opts.num_points > 0, "num_points must be positive");

  Sample s;
  const Pose T_cam_world = cam.T_world_cam.inverse();
  std::unordered_map<int, int> by_seg;  // segmentation id -> instance label index
  for (size_t i = 0; i < gt.size(); ++i) {
    if (gt[i].segmentation_id == 0) continue;
    InstanceLabel lab;
    lab.gt_index = static_cast<int>(i);
    lab.segmentation_id = gt[i].segmentation_id;
    lab.class_id = std::max(0, gt[i].class_id);
    lab.T_cam_obj = T_cam_world * gt[i].T_world_obj;
    lab.occlusion_rate = gt[i].occlusion_rate;
    PPRNET_CHECK(by_seg.emplace(lab.segmentation_id, static_cast<int>(s.instances.size())).second,
                 "ground truth entries {} and {} share segmentation_id {}",
                 s.instances[by_seg[lab.segmentation_id]].gt_index, i, lab.segmentation_id);
    s.instances.push_back(lab);
  }

  // Instance of each point of the full cloud, and counts.
  std::vector<int32_t> inst_of(cloud.size(), -1);
  for (size_t i = 0; i < cloud.size(); ++i) {
    const int32_t px = cloud.pixel[i];
    if (px < 0 || static_cast<size_t>(px) >= segmentation.num_pixels()) continue;
    const auto it = by_seg.find(segmentation.data[px]);
    if (it == by_seg.end()) continue;
    inst_of[i] = it->second;
    ++s.instances[it->second].num_points;
  }
  int64_t nmax = 0;
  for (const auto& lab : s.instances) nmax = std::max(nmax, lab.num_points);
  for (auto& lab : s.instances) {
    lab.visibility = opts.visibility == VisibilityLabel::PointRatio
                         ? (nmax > 0 ? static_cast<double>(lab.num_points) / nmax : 0.0)
                         : std::clamp(1.0 - lab.occlusion_rate, 0.0, 1.0);
  }

  const auto idx = resample_indices(cloud.points, opts.num_points, opts.resample, opts.seed);
  const size_t N = idx.size();
  if (opts.normal_neighbours > 0) {
    NormalOptions no;
    no.k = opts.normal_neighbours;
    // Estimated among the whole cloud's points, only at the drawn ones.
    const PointSet normals = estimate_normals_at(cloud, cam, idx, no);
    s.normal.resize(N * 3);
    for (size_t k = 0; k < N; ++k) std::copy_n(normals[k].data(), 3, &s.normal[k * 3]);
  }
  s.xyz.resize(N);
  s.instance.resize(N);
  s.class_id.resize(N);
  s.centre.assign(N * 3, 0.f);
  s.rotation.assign(N * 9, 0.f);
  s.visibility.assign(N, 0.f);
  for (size_t k = 0; k < N; ++k) {
    const size_t i = static_cast<size_t>(idx[k]);
    const Vec3f& p = cloud.points[i];
    s.xyz[k] = p;
    const int32_t inst = inst_of[i];
    s.instance[k] = inst;
    if (inst < 0) {
      s.class_id[k] = 0;
      for (int c = 0; c < 3; ++c) s.centre[k * 3 + c] = p[c];
      for (int c = 0; c < 3; ++c) s.rotation[k * 9 + c * 4] = 1.f;  // identity
      continue;
    }
    const auto& lab = s.instances[inst];
    s.class_id[k] = lab.class_id;
    for (int c = 0; c < 3; ++c) s.centre[k * 3 + c] = static_cast<float>(lab.T_cam_obj.t[c]);
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c)
        s.rotation[k * 9 + r * 3 + c] = static_cast<float>(lab.T_cam_obj.R(r, c));
    s.visibility[k] = static_cast<float>(lab.visibility);
  }
  return s;
}

Sample make_sample_from_scene(const DepthImage& depth, const Image16& segmentation,
                              const std::vector<GtInstance>& gt, const Camera& cam,
                              const SampleOptions& opts) {
  CropOptions crop;
  crop.mode = CropOptions::Mode::Segmentation;
  PointCloud cloud = depth_to_cloud(depth, cam, crop, &segmentation);
  return make_sample(cloud, segmentation, gt, cam, opts);
}

// ---------------------------------------------------------------------------
// Cache file. Layout (little-endian):
//   "PPRS" u32 version u64 N u64 M
//   f32 xyz[N*3] i32 instance[N] i32 class[N] f32 centre[N*3] f32 rot[N*9] f32 vis[N]
//   [version 2 only: f32 normal[N*3]]
//   per instance: i32 gt_index, i32 segmentation_id, i32 class_id, f64 R[9], f64 t[3],
//                 f64 occlusion_rate, f64 visibility, i64 num_points
// Version 1: no normals (every file before they existed); version 2: normals.
// ---------------------------------------------------------------------------
namespace {

constexpr char kMagic[4] = {'P', 'P', 'R', 'S'};
constexpr uint32_t kVersionPlain = 1, kVersionNormals = 2;
constexpr size_t kInstanceBytes = 3 * 4 + 9 * 8 + 3 * 8 + 8 + 8 + 8;

template <typename T>
void put(std::string& out, const T& v) {
  out.append(reinterpret_cast<const char*>(&v), sizeof(T));
}
template <typename T>
void put_vec(std::string& out, const std::vector<T>& v) {
  out.append(reinterpret_cast<const char*>(v.data()), v.size() * sizeof(T));
}

struct Reader {
  const std::string& buf;
  const std::string& path;
  size_t pos = 0;
  template <typename T>
  T get() {
    PPRNET_CHECK(pos + sizeof(T) <= buf.size(), "{}: truncated sample file (at byte {})", path,
                 pos);
    T v;
    std::memcpy(&v, buf.data() + pos, sizeof(T));
    pos += sizeof(T);
    return v;
  }
  template <typename T>
  void get_vec(std::vector<T>& v, size_t n) {
    PPRNET_CHECK(pos + n * sizeof(T) <= buf.size(), "{}: truncated sample file (at byte {})",
                 path, pos);
    v.resize(n);
    std::memcpy(static_cast<void*>(v.data()), buf.data() + pos, n * sizeof(T));
    pos += n * sizeof(T);
  }
};

}  // namespace

void write_sample(const std::string& path, const Sample& s) {
  const uint64_t N = s.num_points(), M = s.instances.size();
  PPRNET_CHECK(s.xyz.size() == N && s.class_id.size() == N && s.centre.size() == 3 * N &&
                   s.rotation.size() == 9 * N && s.visibility.size() == N &&
                   (s.normal.empty() || s.normal.size() == 3 * N),
               "{}: inconsistent sample arrays", path);
  const bool normals = !s.normal.empty() && N > 0;
  std::string out;
  out.reserve(16 + N * 4 * 19 + M * kInstanceBytes + 8);
  out.append(kMagic, 4);
  put(out, normals ? kVersionNormals : kVersionPlain);
  put(out, N);
  put(out, M);
  put_vec(out, s.xyz);
  put_vec(out, s.instance);
  put_vec(out, s.class_id);
  put_vec(out, s.centre);
  put_vec(out, s.rotation);
  put_vec(out, s.visibility);
  if (normals) put_vec(out, s.normal);
  for (const auto& lab : s.instances) {
    put(out, static_cast<int32_t>(lab.gt_index));
    put(out, static_cast<int32_t>(lab.segmentation_id));
    put(out, static_cast<int32_t>(lab.class_id));
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) put(out, lab.T_cam_obj.R(r, c));
    for (int c = 0; c < 3; ++c) put(out, lab.T_cam_obj.t[c]);
    put(out, lab.occlusion_rate);
    put(out, lab.visibility);
    put(out, static_cast<int64_t>(lab.num_points));
  }
  io::write_file_atomic(path, out);
}

Sample read_sample(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  PPRNET_CHECK(in.good(), "{}: cannot open sample file", path);
  std::stringstream ss;
  ss << in.rdbuf();
  const std::string buf = ss.str();
  PPRNET_CHECK(buf.size() >= 4 && std::memcmp(buf.data(), kMagic, 4) == 0,
               "{}: not a pprnet sample file (bad magic)", path);
  Reader r{buf, path, 4};
  const auto version = r.get<uint32_t>();
  PPRNET_CHECK(version == kVersionPlain || version == kVersionNormals,
               "{}: sample file version {} (this build reads {} and {})", path, version,
               kVersionPlain, kVersionNormals);
  const bool normals = version == kVersionNormals;
  const auto N = r.get<uint64_t>();
  const auto M = r.get<uint64_t>();
  const uint64_t expected =
      4 + 4 + 8 + 8 + N * 4 * (3 + 1 + 1 + 3 + 9 + 1 + (normals ? 3 : 0)) + M * kInstanceBytes;
  PPRNET_CHECK(buf.size() == expected, "{}: sample file is {} bytes, expected {} ({})", path,
               buf.size(), expected, buf.size() < expected ? "truncated" : "trailing data");
  Sample s;
  r.get_vec(s.xyz, N);
  r.get_vec(s.instance, N);
  r.get_vec(s.class_id, N);
  r.get_vec(s.centre, N * 3);
  r.get_vec(s.rotation, N * 9);
  r.get_vec(s.visibility, N);
  if (normals) r.get_vec(s.normal, N * 3);
  s.instances.resize(M);
  for (auto& lab : s.instances) {
    lab.gt_index = r.get<int32_t>();
    lab.segmentation_id = r.get<int32_t>();
    lab.class_id = r.get<int32_t>();
    for (int i = 0; i < 3; ++i)
      for (int c = 0; c < 3; ++c) lab.T_cam_obj.R(i, c) = r.get<double>();
    for (int c = 0; c < 3; ++c) lab.T_cam_obj.t[c] = r.get<double>();
    lab.occlusion_rate = r.get<double>();
    lab.visibility = r.get<double>();
    lab.num_points = r.get<int64_t>();
  }
  for (size_t k = 0; k < N; ++k)
    PPRNET_CHECK(s.instance[k] >= -1 && s.instance[k] < static_cast<int64_t>(M),
                 "{}: point {} refers to instance {} of {}", path, k, s.instance[k], M);
  return s;
}

// ---------------------------------------------------------------------------
// Augmentation
// ---------------------------------------------------------------------------
void augment(Sample& s, const AugmentOptions& opts, uint64_t seed) {
  const size_t N = s.num_points();
  if (N == 0) return;
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> uni(0.0, 1.0);

  if (opts.rotate_z_max_deg > 0) {
    const double a = (2 * uni(rng) - 1) * opts.rotate_z_max_deg * M_PI / 180.0;
    const Mat3 Rz = axis_angle(Vec3::UnitZ(), a);
    Vec3 c = Vec3::Zero();
    for (size_t k = 0; k < N; ++k) c += s.xyz[k].cast<double>();
    c /= static_cast<double>(N);
    c.z() = 0;  // the axis is parallel to the camera's z, through the centroid
    auto rot_point = [&](float* p) {
      const Vec3 q = Rz * (Vec3(p[0], p[1], p[2]) - c) + c;
      for (int i = 0; i < 3; ++i) p[i] = static_cast<float>(q[i]);
    };
    for (size_t k = 0; k < N; ++k) {
      rot_point(s.xyz[k].data());
      rot_point(&s.centre[3 * k]);
      Eigen::Map<Eigen::Matrix<float, 3, 3, Eigen::RowMajor>> R(&s.rotation[9 * k]);
      R = (Rz.cast<float>() * R).eval();
      if (!s.normal.empty()) {
        Eigen::Map<Vec3f> nrm(&s.normal[3 * k]);
        nrm = (Rz.cast<float>() * nrm).eval();
      }
    }
    for (auto& lab : s.instances) {
      lab.T_cam_obj.R = Rz * lab.T_cam_obj.R;
      lab.T_cam_obj.t = Rz * (lab.T_cam_obj.t - c) + c;
    }
  }
  if (opts.depth_noise_sigma > 0) {
    std::normal_distribution<double> g(0.0, opts.depth_noise_sigma);
    for (size_t k = 0; k < N; ++k) {
      Vec3 p = s.xyz[k].cast<double>();
      const double n = p.norm();
      if (n <= 0) continue;
      p += (g(rng) / n) * p;  // along the viewing ray
      s.xyz[k] = p.cast<float>();
    }
  }
  if (opts.jitter_sigma > 0) {
    std::normal_distribution<double> g(0.0, opts.jitter_sigma);
    float* xyz = s.xyz.data()->data();  // [N, 3] packed
    for (size_t k = 0; k < 3 * N; ++k)
      xyz[k] += static_cast<float>(std::clamp(g(rng), -opts.jitter_clip, opts.jitter_clip));
  }
  if (opts.dropout_max > 0) {
    const double frac = uni(rng) * std::min(opts.dropout_max, 0.95);
    std::vector<size_t> kept, dropped;
    for (size_t k = 0; k < N; ++k) (uni(rng) < frac ? dropped : kept).push_back(k);
    if (!kept.empty()) {
      std::uniform_int_distribution<size_t> pick(0, kept.size() - 1);
      for (size_t d : dropped) {
        const size_t src = kept[pick(rng)];
        s.xyz[d] = s.xyz[src];
        std::copy_n(&s.centre[3 * src], 3, &s.centre[3 * d]);
        std::copy_n(&s.rotation[9 * src], 9, &s.rotation[9 * d]);
        s.instance[d] = s.instance[src];
        s.class_id[d] = s.class_id[src];
        s.visibility[d] = s.visibility[src];
        if (!s.normal.empty()) std::copy_n(&s.normal[3 * src], 3, &s.normal[3 * d]);
      }
    }
  }
}

}  // namespace pprnet::cloud
