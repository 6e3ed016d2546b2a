// pprnet/render/renderer.h — depth, segmentation and occlusion rates by ray
// casting (Embree 3).
//
// Usage:
//   pprnet::render::Renderer r;                       // one Embree device
//   const int part = r.add_mesh(part_mesh);          // BVH built once per mesh
//   r.set_bin(tote_mesh, Pose::identity());          // optional, segmentation id 0
//   r.add_instance(part, T_world_obj, /*id=*/1);     // ids 1…65535, unique
//   ...
//   RenderResult out = r.render(camera);             // RenderOptions{} defaults
//   out.depth(x, y)         // metres along the optical axis, 0 = no hit
//   out.segmentation(x, y)  // instance id, 0 = background or bin
//   out.instances[i].occlusion_rate
//   r.clear_instances();                              // next scene, meshes kept
//
// One ray per pixel, through the pixel centre (see pprnet/io/camera_io.h for
// the camera convention). Triangles are hit from both sides (no culling).
// The bin occludes instances but has no occlusion rate of its own.
//
// Occlusion rate of an instance = 1 − visible / silhouette, where visible is
// the number of pixels whose first hit is the instance, and silhouette the
// number of pixels it would cover rendered alone in the same pose by the same
// camera with its image extended beyond the border (see
// RenderOptions::silhouette_outside_image), so that parts cut by the image
// border count as occluded; an instance with no visible pixel gets rate 1.
//
// Thread safety: build the scene (add_*, set_bin, clear_instances) from one
// thread; render() is const and may run concurrently with other render()
// calls on the same Renderer once the scene is built.
#pragma once

#include "pprnet/geometry/mesh.h"
#include "pprnet/geometry/types.h"
#include "pprnet/io/camera_io.h"
#include "pprnet/io/png_io.h"

#include <cstdint>
#include <memory>
#include <vector>

namespace pprnet::render {

/// How instances enter the Embree scene.
enum class InstanceMode {
  kInstancing,  ///< one BVH per mesh, Embree instances (cheap scene rebuilds; default)
  kCopies,      ///< a transformed copy of the mesh per instance (one flat BVH)
};

struct RenderOptions {
  bool compute_occlusion = true;  ///< per-instance silhouette/visible counts and rates
  bool compute_normals = false;   ///< fill RenderResult::normals (needed by the sensor model)
  int num_threads = 0;            ///< 0: OpenMP's default (all cores)
  /// Cast 4×4 pixel packets (rtcIntersect16) rather than single rays
  /// (rtcIntersect1); the images are the same, packets are faster.
  bool ray_packets = true;
  /// Count silhouette pixels beyond the image border too, so that a part
  /// cut by the border is "occluded" by it (Siléane's ground truth does this:
  /// its instances half out of view have rates ≈ 0.5). The silhouette pass
  /// then covers the image grown by the farthest reach of the projected
  /// bounding boxes of the instances that meet the image, up to
  /// max_silhouette_margin_px on each side. false: only image pixels count.
  bool silhouette_outside_image = true;
  /// With compute_occlusion: find first hits and silhouettes in one
  /// traversal per ray (every hit recorded and rejected, the nearest kept)
  /// instead of a first-hit pass plus a silhouette pass. Same images (up to
  /// float rounding of depth); about 30% faster on the benchmark pile.
  bool single_pass_occlusion = true;
  int max_silhouette_margin_px = 512;
};

struct InstanceVisibility {
  int instance_id = 0;            ///< the id given to add_instance
  int64_t visible_pixels = 0;     ///< pixels whose first hit is this instance
  int64_t silhouette_pixels = 0;  ///< pixels it covers when rendered alone
  double occlusion_rate = 1.0;    ///< 1 − visible / silhouette in [0, 1]; 1 when silhouette = 0
};

struct RenderResult {
  DepthImage depth;      ///< [height][width] z in metres (ideal), 0 = no hit
  Image16 segmentation;  ///< [height][width] instance id of the first hit; 0 = none or bin
  /// [height][width][3] unit surface normal of the first hit, camera frame,
  /// oriented towards the camera (n · ray ≤ 0); zeros where no hit. Empty
  /// unless RenderOptions::compute_normals.
  Image<float> normals;
  /// One entry per instance, in add_instance order (visible/silhouette counts
  /// are 0 and rates 1 unless RenderOptions::compute_occlusion; visible
  /// counts are always filled).
  std::vector<InstanceVisibility> instances;
};

class Renderer {
 public:
  explicit Renderer(InstanceMode mode = InstanceMode::kInstancing);
  ~Renderer();
  Renderer(const Renderer&) = delete;
  Renderer& operator=(const Renderer&) = delete;
  Renderer(Renderer&&) noexcept;
  Renderer& operator=(Renderer&&) noexcept;

  /// Registers a mesh (object frame, metres); returns its handle for
  /// add_instance. Throws pprnet::Error on an empty mesh or bad indices.
  int add_mesh(const TriangleMesh& mesh);
  /// Places mesh `mesh_handle` at T_world_obj with segmentation id
  /// `instance_id` (1…65535, unique among the current instances).
  void add_instance(int mesh_handle, const Pose& T_world_obj, int instance_id);
  /// The bin (tote), placed at T_world_bin; segmentation id 0. Replaces any
  /// previous bin. An empty mesh removes the bin.
  void set_bin(const TriangleMesh& bin, const Pose& T_world_bin = Pose::identity());
  /// Removes every instance (meshes and the bin stay).
  void clear_instances();
  size_t num_instances() const;

  /// Renders the scene as seen by `camera` (validated; throws pprnet::Error).
  RenderResult render(const Camera& camera, const RenderOptions& opts = {}) const;

  /// Which pixels of a rendered ideal `depth` ([H][W], metres, 0 = none) see
  /// every emitter: a shadow ray from the pixel's surface point
  /// p = z·((u − cu)/fu, (v − cv)/fv, 1) (camera frame) towards each emitter
  /// position e (camera frame, metres: a projector, a second camera) must
  /// reach e unoccluded (rtcOccluded, every geometry, the bin included).
  /// The ray starts `epsilon_m` off the surface: along `normals` ([H][W][3],
  /// RenderResult::normals, facing the camera) where given and non-zero, and
  /// as tnear. Returns [H][W] 1 = lit by all, 0 = shadowed or no depth.
  /// Throws pprnet::Error when sizes disagree with the camera.
  Image<uint8_t> lit_mask(const Camera& camera, const DepthImage& depth,
                          const Image<float>& normals, const std::vector<Vec3>& emitters_cam,
                          double epsilon_m = 0.0005, int num_threads = 0) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace pprnet::render
