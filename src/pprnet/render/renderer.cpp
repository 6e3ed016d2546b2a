#include "pprnet/render/renderer.h"

#include "pprnet/core/error.h"

#include <embree3/rtcore.h>
#include <omp.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <mutex>
#include <unordered_set>

namespace pprnet::render {
namespace {

// Geometry masks: the first-hit pass sees everything, the silhouette pass
// only the instances (the bin is no part of any silhouette).
constexpr unsigned kMaskBin = 1u;
constexpr unsigned kMaskInstance = 2u;
constexpr unsigned kMaskAll = 0xFFFFFFFFu;  // Debian's Embree filters rays by mask
constexpr int kMaxCrossed = 64;             // instances recorded per ray (more are ignored)

// Extended intersect context (Embree 3 idiom): the filter function finds the
// per-ray state behind the RTCIntersectContext it is given.
struct RayContext {
  RTCIntersectContext ctx;
  bool collect = false;                   // silhouette pass: record and reject every hit
  const int* geom_to_instance = nullptr;  // top-level geomID -> instance index
  unsigned num_geoms = 0;
  bool instancing = false;
  bool track_nearest = false;  // single-pass mode: also keep the nearest hit
  // Per lane (ray id 0…15 in a packet; 0 for single rays).
  int num_crossed[16];
  int crossed[16][kMaxCrossed];
  float near_t[16];
  unsigned near_geom[16], near_inst[16];
  float near_ng[16][3];
};

void collect_filter(const RTCFilterFunctionNArguments* args) {
  auto* rc = reinterpret_cast<RayContext*>(args->context);
  if (!rc->collect) return;
  for (unsigned i = 0; i < args->N; ++i) {
    if (args->valid[i] != -1) continue;
    args->valid[i] = 0;  // reject: traversal continues behind this surface
    const unsigned lane = RTCRayN_id(args->ray, args->N, i) & 15u;
    const unsigned inst_id = RTCHitN_instID(args->hit, args->N, i, 0);
    const unsigned geom_id = RTCHitN_geomID(args->hit, args->N, i);
    if (rc->track_nearest) {
      // Before the filter runs, the ray's tfar holds this hit's distance.
      const float t = RTCRayN_tfar(args->ray, args->N, i);
      if (t < rc->near_t[lane]) {
        rc->near_t[lane] = t;
        rc->near_geom[lane] = geom_id;
        rc->near_inst[lane] = inst_id;
        rc->near_ng[lane][0] = RTCHitN_Ng_x(args->hit, args->N, i);
        rc->near_ng[lane][1] = RTCHitN_Ng_y(args->hit, args->N, i);
        rc->near_ng[lane][2] = RTCHitN_Ng_z(args->hit, args->N, i);
      }
    }
    const unsigned top = inst_id != RTC_INVALID_GEOMETRY_ID ? inst_id : geom_id;
    if (top >= rc->num_geoms) continue;
    const int inst = rc->geom_to_instance[top];
    if (inst < 0) continue;
    int* crossed = rc->crossed[lane];
    int& n = rc->num_crossed[lane];
    bool seen = false;
    for (int k = 0; k < n; ++k) {
      if (crossed[k] == inst) {
        seen = true;
        break;
      }
    }
    if (!seen && n < kMaxCrossed) crossed[n++] = inst;
  }
}

void set_triangles(RTCGeometry g, const TriangleMesh& mesh, const Pose* T) {
  auto* v = static_cast<float*>(rtcSetNewGeometryBuffer(
      g, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, 3 * sizeof(float), mesh.vertices.size()));
  for (size_t i = 0; i < mesh.vertices.size(); ++i) {
    const Vec3 p = T ? (*T) * mesh.vertices[i] : mesh.vertices[i];
    v[3 * i + 0] = static_cast<float>(p.x());
    v[3 * i + 1] = static_cast<float>(p.y());
    v[3 * i + 2] = static_cast<float>(p.z());
  }
  auto* idx = static_cast<unsigned*>(rtcSetNewGeometryBuffer(
      g, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, 3 * sizeof(unsigned), mesh.triangles.size()));
  for (size_t i = 0; i < mesh.triangles.size(); ++i) {
    for (int k = 0; k < 3; ++k) idx[3 * i + k] = static_cast<unsigned>(mesh.triangles[i][k]);
  }
}

void check_mesh(const TriangleMesh& mesh, const char* what) {
  PPRNET_CHECK(!mesh.triangles.empty(), "Renderer: {} mesh has no triangles", what);
  const int n = static_cast<int>(mesh.vertices.size());
  for (size_t i = 0; i < mesh.triangles.size(); ++i) {
    const Vec3i& t = mesh.triangles[i];
    PPRNET_CHECK(t.minCoeff() >= 0 && t.maxCoeff() < n,
                 "Renderer: {} mesh triangle {} has a vertex index outside [0, {})", what, i, n);
  }
  for (size_t i = 0; i < mesh.vertices.size(); ++i) {
    PPRNET_CHECK(mesh.vertices[i].allFinite(), "Renderer: {} mesh vertex {} is not finite", what,
                 i);
  }
}

}  // namespace

struct Renderer::Impl {
  struct Proto {
    TriangleMesh mesh;
    Vec3 lo, hi;               // object-frame bounding box
    RTCScene scene = nullptr;  // instancing mode: the mesh's own BVH
  };
  struct Instance {
    int mesh = 0;
    Pose T_world_obj;
    int id = 0;
    unsigned geom_id = RTC_INVALID_GEOMETRY_ID;
  };

  InstanceMode mode;
  RTCDevice device = nullptr;
  RTCScene top = nullptr;
  std::vector<Proto> protos;
  std::vector<Instance> instances;
  std::unordered_set<int> ids;
  RTCGeometry bin = nullptr;  // retained
  unsigned bin_geom_id = RTC_INVALID_GEOMETRY_ID;
  std::vector<int> geom_to_instance;  // -1: the bin
  mutable std::mutex commit_mutex;
  mutable bool dirty = true;

  explicit Impl(InstanceMode m) : mode(m) {
    device = rtcNewDevice(nullptr);
    PPRNET_CHECK(device != nullptr, "Renderer: cannot create an Embree device (error {})",
                 static_cast<int>(rtcGetDeviceError(nullptr)));
    new_top();
  }
  ~Impl() {
    if (top) rtcReleaseScene(top);
    if (bin) rtcReleaseGeometry(bin);
    for (auto& p : protos) {
      if (p.scene) rtcReleaseScene(p.scene);
    }
    if (device) rtcReleaseDevice(device);
  }

  void new_top() {
    if (top) rtcReleaseScene(top);
    top = rtcNewScene(device);
    rtcSetSceneBuildQuality(
        top, mode == InstanceMode::kInstancing ? RTC_BUILD_QUALITY_LOW : RTC_BUILD_QUALITY_MEDIUM);
    geom_to_instance.clear();
    bin_geom_id = RTC_INVALID_GEOMETRY_ID;
    if (bin) {
      bin_geom_id = rtcAttachGeometry(top, bin);
      map_geom(bin_geom_id, -1);
    }
    dirty = true;
  }

  void map_geom(unsigned gid, int inst) {
    if (geom_to_instance.size() <= gid) geom_to_instance.resize(gid + 1, -1);
    geom_to_instance[gid] = inst;
  }

  void check_device(const char* what) const {
    const RTCError e = rtcGetDeviceError(device);
    PPRNET_CHECK(e == RTC_ERROR_NONE, "Renderer: Embree error {} in {}", static_cast<int>(e), what);
  }

  void commit() const {
    std::lock_guard<std::mutex> lock(commit_mutex);
    if (!dirty) return;
    rtcCommitScene(top);
    check_device("rtcCommitScene");
    dirty = false;
  }
};

Renderer::Renderer(InstanceMode mode) : impl_(std::make_unique<Impl>(mode)) {}
Renderer::~Renderer() = default;
Renderer::Renderer(Renderer&&) noexcept = default;
Renderer& Renderer::operator=(Renderer&&) noexcept = default;

int Renderer::add_mesh(const TriangleMesh& mesh) {
  check_mesh(mesh, "part");
  Impl::Proto p;
  p.mesh = mesh;
  mesh.bounds(p.lo, p.hi);
  if (impl_->mode == InstanceMode::kInstancing) {
    p.scene = rtcNewScene(impl_->device);
    rtcSetSceneBuildQuality(p.scene, RTC_BUILD_QUALITY_HIGH);
    RTCGeometry g = rtcNewGeometry(impl_->device, RTC_GEOMETRY_TYPE_TRIANGLE);
    set_triangles(g, mesh, nullptr);
    rtcSetGeometryIntersectFilterFunction(g, collect_filter);
    rtcCommitGeometry(g);
    rtcAttachGeometry(p.scene, g);
    rtcReleaseGeometry(g);
    rtcCommitScene(p.scene);
    impl_->check_device("add_mesh");
  }
  impl_->protos.push_back(std::move(p));
  return static_cast<int>(impl_->protos.size()) - 1;
}

void Renderer::add_instance(int mesh_handle, const Pose& T, int instance_id) {
  PPRNET_CHECK(mesh_handle >= 0 && mesh_handle < static_cast<int>(impl_->protos.size()),
               "Renderer::add_instance: unknown mesh handle {}", mesh_handle);
  PPRNET_CHECK(instance_id >= 1 && instance_id <= 65535,
               "Renderer::add_instance: instance id {} outside 1…65535", instance_id);
  PPRNET_CHECK(!impl_->ids.count(instance_id), "Renderer::add_instance: instance id {} used twice",
               instance_id);
  PPRNET_CHECK(T.R.allFinite() && T.t.allFinite(),
               "Renderer::add_instance: pose of instance {} is not finite", instance_id);
  Impl::Instance inst;
  inst.mesh = mesh_handle;
  inst.T_world_obj = T;
  inst.id = instance_id;
  RTCGeometry g;
  if (impl_->mode == InstanceMode::kInstancing) {
    g = rtcNewGeometry(impl_->device, RTC_GEOMETRY_TYPE_INSTANCE);
    rtcSetGeometryInstancedScene(g, impl_->protos[mesh_handle].scene);
    rtcSetGeometryTimeStepCount(g, 1);
    float xfm[12];  // 3x4 column-major
    for (int c = 0; c < 3; ++c) {
      for (int r = 0; r < 3; ++r) xfm[3 * c + r] = static_cast<float>(T.R(r, c));
    }
    for (int r = 0; r < 3; ++r) xfm[9 + r] = static_cast<float>(T.t(r));
    rtcSetGeometryTransform(g, 0, RTC_FORMAT_FLOAT3X4_COLUMN_MAJOR, xfm);
  } else {
    g = rtcNewGeometry(impl_->device, RTC_GEOMETRY_TYPE_TRIANGLE);
    set_triangles(g, impl_->protos[mesh_handle].mesh, &T);
    rtcSetGeometryIntersectFilterFunction(g, collect_filter);
  }
  rtcSetGeometryMask(g, kMaskInstance);
  rtcCommitGeometry(g);
  inst.geom_id = rtcAttachGeometry(impl_->top, g);
  rtcReleaseGeometry(g);
  impl_->check_device("add_instance");
  impl_->map_geom(inst.geom_id, static_cast<int>(impl_->instances.size()));
  impl_->instances.push_back(inst);
  impl_->ids.insert(instance_id);
  impl_->dirty = true;
}

void Renderer::set_bin(const TriangleMesh& bin, const Pose& T_world_bin) {
  if (impl_->bin) {
    rtcDetachGeometry(impl_->top, impl_->bin_geom_id);
    impl_->map_geom(impl_->bin_geom_id, -1);
    rtcReleaseGeometry(impl_->bin);
    impl_->bin = nullptr;
    impl_->bin_geom_id = RTC_INVALID_GEOMETRY_ID;
    impl_->dirty = true;
  }
  if (bin.empty()) return;
  check_mesh(bin, "bin");
  RTCGeometry g = rtcNewGeometry(impl_->device, RTC_GEOMETRY_TYPE_TRIANGLE);
  set_triangles(g, bin, &T_world_bin);
  rtcSetGeometryIntersectFilterFunction(g, collect_filter);  // single-pass mode sees the bin
  rtcSetGeometryMask(g, kMaskBin);
  rtcCommitGeometry(g);
  impl_->bin = g;
  impl_->bin_geom_id = rtcAttachGeometry(impl_->top, g);
  impl_->map_geom(impl_->bin_geom_id, -1);
  impl_->check_device("set_bin");
  impl_->dirty = true;
}

void Renderer::clear_instances() {
  impl_->instances.clear();
  impl_->ids.clear();
  impl_->new_top();
}

size_t Renderer::num_instances() const { return impl_->instances.size(); }

RenderResult Renderer::render(const Camera& cam, const RenderOptions& opts) const {
  cam.validate("Renderer::render camera");
  impl_->commit();
  const Impl& im = *impl_;
  const int W = cam.width, H = cam.height;
  const size_t n_inst = im.instances.size();
  const bool instancing = im.mode == InstanceMode::kInstancing;

  RenderResult out;
  out.depth = DepthImage(W, H, 1, 0.0f);
  out.segmentation = Image16(W, H, 1, 0);
  if (opts.compute_normals) out.normals = Image<float>(W, H, 3, 0.0f);

  // Camera-to-world rotation in float for ray directions; world-to-camera
  // rotation for normals.
  const Mat3& Rwc = cam.T_world_cam.R;
  const Mat3 Rcw = Rwc.transpose();
  const Vec3& o = cam.T_world_cam.t;
  const float ox = static_cast<float>(o.x()), oy = static_cast<float>(o.y()),
              oz = static_cast<float>(o.z());

  const int nthreads = opts.num_threads > 0 ? opts.num_threads : omp_get_max_threads();
  std::vector<std::vector<int64_t>> vis(nthreads, std::vector<int64_t>(n_inst, 0));
  std::vector<std::vector<int64_t>> sil(nthreads, std::vector<int64_t>(n_inst, 0));

  // Records the first hit of pixel (x, y); returns nothing.
  auto record_hit = [&](int x, int y, float t, unsigned geom, unsigned inst_geom, float ngx,
                        float ngy, float ngz, std::vector<int64_t>& my_vis) {
    if (geom == RTC_INVALID_GEOMETRY_ID) return;
    const size_t pix = static_cast<size_t>(y) * W + x;
    out.depth.data[pix] = t;
    const unsigned topg = instancing && inst_geom != RTC_INVALID_GEOMETRY_ID ? inst_geom : geom;
    const int inst = topg < im.geom_to_instance.size() ? im.geom_to_instance[topg] : -1;
    if (inst >= 0) {
      out.segmentation.data[pix] = static_cast<uint16_t>(im.instances[inst].id);
      ++my_vis[inst];
    }
    if (opts.compute_normals) {
      Vec3 n(ngx, ngy, ngz);
      // With instancing Embree reports Ng in the instance's object frame.
      if (instancing && inst >= 0) n = im.instances[inst].T_world_obj.R * n;
      n = Rcw * n;
      const double len = n.norm();
      if (len > 0) {
        n /= len;
        if (n.dot(cam.ray_direction(x, y)) > 0) n = -n;
        float* np = &out.normals.data[pix * 3];
        np[0] = static_cast<float>(n.x());
        np[1] = static_cast<float>(n.y());
        np[2] = static_cast<float>(n.z());
      }
    }
  };
  const bool occl = opts.compute_occlusion && n_inst > 0;
  // Margin: how far the projected bounding boxes of the instances that
  // touch the image reach beyond it (0 when out-of-view parts do not count).
  auto silhouette_margin = [&](const Camera& c, const RenderOptions& o) {
    if (!o.silhouette_outside_image) return 0;
    const Pose T_cw = c.T_world_cam.inverse();
    double reach = 0;
    for (const auto& inst : im.instances) {
      const Impl::Proto& proto = im.protos[inst.mesh];
      double u0 = 1e30, u1 = -1e30, v0 = 1e30, v1 = -1e30;
      bool behind = false;
      for (int k = 0; k < 8; ++k) {
        const Vec3 corner((k & 1) ? proto.hi.x() : proto.lo.x(),
                          (k & 2) ? proto.hi.y() : proto.lo.y(),
                          (k & 4) ? proto.hi.z() : proto.lo.z());
        const Vec3 p = T_cw * (inst.T_world_obj * corner);
        if (p.z() <= 1e-6) {
          behind = true;
          break;
        }
        const Vec2 uv = c.project(p);
        u0 = std::min(u0, uv.x());
        u1 = std::max(u1, uv.x());
        v0 = std::min(v0, uv.y());
        v1 = std::max(v1, uv.y());
      }
      if (behind) {
        reach = o.max_silhouette_margin_px;
        break;
      }
      // Only instances whose box meets the image can have visible pixels.
      if (u1 < -0.5 || v1 < -0.5 || u0 > c.width - 0.5 || v0 > c.height - 0.5) continue;
      reach = std::max({reach, -0.5 - u0, -0.5 - v0, u1 - (c.width - 0.5), v1 - (c.height - 0.5)});
    }
    return std::min(o.max_silhouette_margin_px, static_cast<int>(std::ceil(reach)) + 1);
  };
  // Ray direction (world) through pixel (x, y), scaled so that its
  // camera-frame z is 1: the hit distance t is then the depth z.
  auto direction = [&](int x, int y) { return Vec3(Rwc * cam.ray_direction(x, y)); };

  // Silhouettes are counted over the image grown by `margin` pixels on each
  // side (rays outside the image take part in the silhouette pass only).
  const int M = occl ? silhouette_margin(cam, opts) : 0;
  const bool single_pass = opts.single_pass_occlusion;
  const int X0 = -M, Y0 = -M, XW = W + 2 * M, YH = H + 2 * M;
  auto inside = [&](int x, int y) { return x >= 0 && y >= 0 && x < W && y < H; };

  if (opts.ray_packets) {
    const int tiles_x = (XW + 3) / 4, tiles_y = (YH + 3) / 4;
#pragma omp parallel num_threads(nthreads)
    {
      const int tid = omp_get_thread_num();
      std::vector<int64_t>& my_vis = vis[tid];
      std::vector<int64_t>& my_sil = sil[tid];
      RayContext rc;
      rtcInitIntersectContext(&rc.ctx);
      rc.ctx.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
      rc.geom_to_instance = im.geom_to_instance.data();
      rc.num_geoms = static_cast<unsigned>(im.geom_to_instance.size());
      rc.instancing = instancing;
      alignas(64) RTCRayHit16 rh;
      alignas(64) int valid_in[16];   // lanes inside the image
      alignas(64) int valid_all[16];  // lanes inside the grown grid
#pragma omp for schedule(dynamic, 8)
      for (int tile = 0; tile < tiles_x * tiles_y; ++tile) {
        const int x0 = X0 + (tile % tiles_x) * 4, y0 = Y0 + (tile / tiles_x) * 4;
        bool any_in = false;
        for (int l = 0; l < 16; ++l) {
          const int x = x0 + (l & 3), y = y0 + (l >> 2);
          valid_all[l] = (x < X0 + XW && y < Y0 + YH) ? -1 : 0;
          valid_in[l] = inside(x, y) ? -1 : 0;
          any_in |= valid_in[l] != 0;
        }
        auto reset = [&](unsigned mask) {
          for (int l = 0; l < 16; ++l) {
            const Vec3 d = direction(x0 + (l & 3), y0 + (l >> 2));
            rh.ray.org_x[l] = ox;
            rh.ray.org_y[l] = oy;
            rh.ray.org_z[l] = oz;
            rh.ray.dir_x[l] = static_cast<float>(d.x());
            rh.ray.dir_y[l] = static_cast<float>(d.y());
            rh.ray.dir_z[l] = static_cast<float>(d.z());
            rh.ray.tnear[l] = 0.0f;
            rh.ray.tfar[l] = std::numeric_limits<float>::infinity();
            rh.ray.time[l] = 0.0f;
            rh.ray.mask[l] = mask;
            rh.ray.id[l] = static_cast<unsigned>(l);
            rh.ray.flags[l] = 0;
            rh.hit.geomID[l] = RTC_INVALID_GEOMETRY_ID;
            rh.hit.instID[0][l] = RTC_INVALID_GEOMETRY_ID;
            rc.num_crossed[l] = 0;
            rc.near_t[l] = std::numeric_limits<float>::infinity();
            rc.near_geom[l] = RTC_INVALID_GEOMETRY_ID;
            rc.near_inst[l] = RTC_INVALID_GEOMETRY_ID;
          }
        };
        if (occl && single_pass) {
          // One traversal: every hit recorded and rejected, nearest kept.
          reset(kMaskAll);
          rc.collect = true;
          rc.track_nearest = true;
          rtcIntersect16(valid_all, im.top, &rc.ctx, &rh);
          for (int l = 0; l < 16; ++l) {
            if (!valid_all[l]) continue;
            for (int k = 0; k < rc.num_crossed[l]; ++k) ++my_sil[rc.crossed[l][k]];
            if (!valid_in[l]) continue;
            record_hit(x0 + (l & 3), y0 + (l >> 2), rc.near_t[l], rc.near_geom[l], rc.near_inst[l],
                       rc.near_ng[l][0], rc.near_ng[l][1], rc.near_ng[l][2], my_vis);
          }
          continue;
        }
        rc.track_nearest = false;
        if (any_in) {
          reset(kMaskAll);
          rc.collect = false;
          rtcIntersect16(valid_in, im.top, &rc.ctx, &rh);
          for (int l = 0; l < 16; ++l) {
            if (!valid_in[l]) continue;
            record_hit(x0 + (l & 3), y0 + (l >> 2), rh.ray.tfar[l], rh.hit.geomID[l],
                       rh.hit.instID[0][l], rh.hit.Ng_x[l], rh.hit.Ng_y[l], rh.hit.Ng_z[l], my_vis);
          }
        }
        if (occl) {
          reset(kMaskInstance);
          rc.collect = true;
          rtcIntersect16(valid_all, im.top, &rc.ctx, &rh);
          for (int l = 0; l < 16; ++l) {
            if (!valid_all[l]) continue;
            for (int k = 0; k < rc.num_crossed[l]; ++k) ++my_sil[rc.crossed[l][k]];
          }
        }
      }
    }
  } else {
#pragma omp parallel num_threads(nthreads)
    {
      const int tid = omp_get_thread_num();
      std::vector<int64_t>& my_vis = vis[tid];
      std::vector<int64_t>& my_sil = sil[tid];
      RayContext rc;
      rtcInitIntersectContext(&rc.ctx);
      rc.geom_to_instance = im.geom_to_instance.data();
      rc.num_geoms = static_cast<unsigned>(im.geom_to_instance.size());
      rc.instancing = instancing;
      RTCRayHit rh;
      auto reset = [&](int x, int y, unsigned mask) {
        const Vec3 d = direction(x, y);
        rh.ray.org_x = ox;
        rh.ray.org_y = oy;
        rh.ray.org_z = oz;
        rh.ray.dir_x = static_cast<float>(d.x());
        rh.ray.dir_y = static_cast<float>(d.y());
        rh.ray.dir_z = static_cast<float>(d.z());
        rh.ray.tnear = 0.0f;
        rh.ray.tfar = std::numeric_limits<float>::infinity();
        rh.ray.time = 0.0f;
        rh.ray.mask = mask;
        rh.ray.id = 0;
        rh.ray.flags = 0;
        rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
        rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
        rc.num_crossed[0] = 0;
        rc.near_t[0] = std::numeric_limits<float>::infinity();
        rc.near_geom[0] = RTC_INVALID_GEOMETRY_ID;
        rc.near_inst[0] = RTC_INVALID_GEOMETRY_ID;
      };
#pragma omp for schedule(dynamic, 4)
      for (int y = Y0; y < Y0 + YH; ++y) {
        for (int x = X0; x < X0 + XW; ++x) {
          if (occl && single_pass) {
            reset(x, y, kMaskAll);
            rc.collect = true;
            rc.track_nearest = true;
            rtcIntersect1(im.top, &rc.ctx, &rh);
            for (int k = 0; k < rc.num_crossed[0]; ++k) ++my_sil[rc.crossed[0][k]];
            if (inside(x, y)) {
              record_hit(x, y, rc.near_t[0], rc.near_geom[0], rc.near_inst[0], rc.near_ng[0][0],
                         rc.near_ng[0][1], rc.near_ng[0][2], my_vis);
            }
            continue;
          }
          rc.track_nearest = false;
          if (inside(x, y)) {
            reset(x, y, kMaskAll);
            rc.collect = false;
            rtcIntersect1(im.top, &rc.ctx, &rh);
            record_hit(x, y, rh.ray.tfar, rh.hit.geomID, rh.hit.instID[0], rh.hit.Ng_x, rh.hit.Ng_y,
                       rh.hit.Ng_z, my_vis);
          }
          if (occl) {
            reset(x, y, kMaskInstance);
            rc.collect = true;
            rtcIntersect1(im.top, &rc.ctx, &rh);
            for (int k = 0; k < rc.num_crossed[0]; ++k) ++my_sil[rc.crossed[0][k]];
          }
        }
      }
    }
  }
  im.check_device("rtcIntersect");

  out.instances.resize(n_inst);
  for (size_t i = 0; i < n_inst; ++i) {
    InstanceVisibility& v = out.instances[i];
    v.instance_id = im.instances[i].id;
    for (int t = 0; t < nthreads; ++t) {
      v.visible_pixels += vis[t][i];
      v.silhouette_pixels += sil[t][i];
    }
    if (opts.compute_occlusion && v.silhouette_pixels > 0) {
      v.occlusion_rate = std::clamp(
          1.0 - static_cast<double>(v.visible_pixels) / static_cast<double>(v.silhouette_pixels),
          0.0, 1.0);
    } else {
      v.occlusion_rate = 1.0;
    }
  }
  return out;
}

Image<uint8_t> Renderer::lit_mask(const Camera& cam, const DepthImage& depth,
                                  const Image<float>& normals, const std::vector<Vec3>& emitters,
                                  double eps, int num_threads) const {
  cam.validate("Renderer::lit_mask camera");
  const int W = cam.width, H = cam.height;
  PPRNET_CHECK(depth.width == W && depth.height == H && depth.channels == 1,
               "Renderer::lit_mask: depth image {}x{}x{} does not match the camera's {}x{}",
               depth.width, depth.height, depth.channels, W, H);
  const bool have_normals = !normals.empty();
  PPRNET_CHECK(
      !have_normals || (normals.width == W && normals.height == H && normals.channels == 3),
      "Renderer::lit_mask: normal image {}x{}x{} does not match the camera's {}x{}x3",
      normals.width, normals.height, normals.channels, W, H);
  PPRNET_CHECK(eps >= 0 && std::isfinite(eps), "Renderer::lit_mask: epsilon_m {} must be ≥ 0", eps);
  for (const Vec3& e : emitters)
    PPRNET_CHECK(e.allFinite(), "Renderer::lit_mask: an emitter position is not finite");
  impl_->commit();
  const Impl& im = *impl_;
  Image<uint8_t> lit(W, H, 1, 0);
  const Mat3& Rwc = cam.T_world_cam.R;
  const Vec3& twc = cam.T_world_cam.t;
  const int nthreads = num_threads > 0 ? num_threads : omp_get_max_threads();
  const int tiles_x = (W + 3) / 4, tiles_y = (H + 3) / 4;
#pragma omp parallel num_threads(nthreads)
  {
    RayContext rc;  // the filter functions expect it; collect = false: plain rays
    rtcInitIntersectContext(&rc.ctx);
    rc.geom_to_instance = im.geom_to_instance.data();
    rc.num_geoms = static_cast<unsigned>(im.geom_to_instance.size());
    rc.instancing = im.mode == InstanceMode::kInstancing;
    alignas(64) RTCRay16 ray;
    alignas(64) int valid[16];
#pragma omp for schedule(dynamic, 8)
    for (int tile = 0; tile < tiles_x * tiles_y; ++tile) {
      const int x0 = (tile % tiles_x) * 4, y0 = (tile / tiles_x) * 4;
      uint8_t all_lit[16];
      for (int l = 0; l < 16; ++l) all_lit[l] = 1;
      for (const Vec3& e : emitters) {
        bool any = false;
        for (int l = 0; l < 16; ++l) {
          const int x = x0 + (l & 3), y = y0 + (l >> 2);
          valid[l] = 0;
          if (x >= W || y >= H || !all_lit[l]) continue;
          const size_t pix = static_cast<size_t>(y) * W + x;
          const double z = depth.data[pix];
          if (!(z > 0)) {
            all_lit[l] = 0;
            continue;
          }
          Vec3 p = cam.ray_direction(x, y) * z;
          if (have_normals) {
            const float* n = &normals.data[pix * 3];
            p += eps * Vec3(n[0], n[1], n[2]);  // unit or zero
          }
          Vec3 d = e - p;
          const double len = d.norm();
          if (!(len > 2 * eps)) continue;  // at the emitter: lit
          d /= len;
          const Vec3 pw = Rwc * p + twc, dw = Rwc * d;
          ray.org_x[l] = static_cast<float>(pw.x());
          ray.org_y[l] = static_cast<float>(pw.y());
          ray.org_z[l] = static_cast<float>(pw.z());
          ray.dir_x[l] = static_cast<float>(dw.x());
          ray.dir_y[l] = static_cast<float>(dw.y());
          ray.dir_z[l] = static_cast<float>(dw.z());
          ray.tnear[l] = static_cast<float>(eps);
          ray.tfar[l] = static_cast<float>(len - eps);
          ray.time[l] = 0.0f;
          ray.mask[l] = kMaskAll;  // Debian's Embree filters masked rays
          ray.id[l] = static_cast<unsigned>(l);
          ray.flags[l] = 0;
          valid[l] = -1;
          any = true;
        }
        if (!any) continue;
        rtcOccluded16(valid, im.top, &rc.ctx, &ray);
        for (int l = 0; l < 16; ++l) {
          // An occluded ray comes back with tfar = −inf.
          if (valid[l] && !(ray.tfar[l] >= 0)) all_lit[l] = 0;
        }
      }
      for (int l = 0; l < 16; ++l) {
        const int x = x0 + (l & 3), y = y0 + (l >> 2);
        if (x >= W || y >= H) continue;
        const size_t pix = static_cast<size_t>(y) * W + x;
        lit.data[pix] = all_lit[l] && depth.data[pix] > 0 ? 1 : 0;
      }
    }
  }
  im.check_device("rtcOccluded");
  return lit;
}

}  // namespace pprnet::render
