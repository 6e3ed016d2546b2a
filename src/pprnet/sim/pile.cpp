#include "pprnet/sim/pile.h"

#include "pprnet/core/error.h"
#include "pprnet/core/stopwatch.h"
#include "pprnet/core/log.h"
#include "pprnet/sim/mesh_query.h"
#include "pprnet/sim/random.h"

#include <BulletCollision/CollisionShapes/btConvexHullShape.h>
#include <HACD/hacdHACD.h>
#include <LinearMath/btConvexHullComputer.h>
#include <btBulletDynamicsCommon.h>

#include <Eigen/Eigenvalues>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <map>
#include <mutex>

static_assert(sizeof(btScalar) == sizeof(double),
              "pprnet_sim needs Bullet's double-precision build (BT_USE_DOUBLE_PRECISION)");

namespace pprnet::sim {
namespace {

btVector3 bt(const Vec3& v) { return {v.x(), v.y(), v.z()}; }
Vec3 eig(const btVector3& v) { return {v.x(), v.y(), v.z()}; }
btTransform bt(const Pose& T) {
  btMatrix3x3 R(T.R(0, 0), T.R(0, 1), T.R(0, 2), T.R(1, 0), T.R(1, 1), T.R(1, 2), T.R(2, 0),
                T.R(2, 1), T.R(2, 2));
  return btTransform(R, bt(T.t));
}
Pose eig(const btTransform& T) {
  Pose P;
  const btMatrix3x3& R = T.getBasis();
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) P.R(r, c) = R[r][c];
  P.t = eig(T.getOrigin());
  return P;
}

TriangleMesh box_mesh(const Vec3& lo, const Vec3& hi) {
  TriangleMesh m;
  for (int i = 0; i < 8; ++i)
    m.vertices.emplace_back((i & 1) ? hi.x() : lo.x(), (i & 2) ? hi.y() : lo.y(),
                            (i & 4) ? hi.z() : lo.z());
  const int q[6][4] = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4},
                       {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
  for (const auto& f : q) {
    m.triangles.emplace_back(f[0], f[1], f[2]);
    m.triangles.emplace_back(f[0], f[2], f[3]);
  }
  return m;
}

/// The tote's slabs as (lo, hi) boxes; `floor_depth` below z = 0.
std::vector<std::pair<Vec3, Vec3>> tote_boxes(const ToteOptions& t, double floor_depth) {
  const double hx = t.length / 2, hy = t.width / 2, w = t.wall;
  return {
      {{-hx - w, -hy - w, -floor_depth}, {hx + w, hy + w, 0}},  // floor
      {{-hx - w, -hy - w, 0}, {-hx, hy + w, t.height}},         // −x wall
      {{hx, -hy - w, 0}, {hx + w, hy + w, t.height}},           // +x wall
      {{-hx, -hy - w, 0}, {hx, -hy, t.height}},                 // −y wall
      {{-hx, hy, 0}, {hx, hy + w, t.height}},                   // +y wall
  };
}

void check_tote(const ToteOptions& t) {
  PPRNET_CHECK(t.length > 0 && t.width > 0 && t.height > 0 && t.wall > 0,
               "tote: length {}, width {}, height {}, wall {} must all be positive (m)", t.length,
               t.width, t.height, t.wall);
}

// FNV-1a over raw bytes: the cache key of a mesh + decomposition options.
struct Hasher {
  uint64_t h = 1469598103934665603ull;
  void bytes(const void* p, size_t n) {
    const auto* c = static_cast<const unsigned char*>(p);
    for (size_t i = 0; i < n; ++i) h = (h ^ c[i]) * 1099511628211ull;
  }
  template <typename T>
  void value(const T& v) {
    bytes(&v, sizeof v);
  }
};

uint64_t decomposition_key(const TriangleMesh& m, const DecompositionOptions& o) {
  Hasher h;
  for (const auto& v : m.vertices) h.value(v);
  for (const auto& f : m.triangles) h.value(f);
  h.value(o.min_clusters);
  h.value(o.concavity);
  h.value(o.max_hull_vertices);
  h.value(o.add_extra_dist_points);
  h.value(o.add_faces_points);
  h.value(o.min_triangles);
  return h.h;
}

/// Midpoint subdivision (each triangle into 4), keeping the mesh closed.
TriangleMesh subdivide(const TriangleMesh& m) {
  TriangleMesh out;
  out.vertices = m.vertices;
  std::map<std::pair<int, int>, int> mid;
  auto midpoint = [&](int a, int b) {
    const auto key = std::minmax(a, b);
    auto it = mid.find(key);
    if (it != mid.end()) return it->second;
    out.vertices.push_back(0.5 * (m.vertices[a] + m.vertices[b]));
    const int id = static_cast<int>(out.vertices.size()) - 1;
    mid.emplace(key, id);
    return id;
  };
  for (const auto& f : m.triangles) {
    const int ab = midpoint(f[0], f[1]), bc = midpoint(f[1], f[2]), ca = midpoint(f[2], f[0]);
    out.triangles.emplace_back(f[0], ab, ca);
    out.triangles.emplace_back(ab, f[1], bc);
    out.triangles.emplace_back(ca, bc, f[2]);
    out.triangles.emplace_back(ab, bc, ca);
  }
  return out;
}

/// Vertices of the convex hull of `pts`, shrunk by `shrink` (metres, clamped
/// to a quarter of the hull's inner radius). Also returns the hull volume of
/// the unshrunk points when `volume` is given.
std::vector<Vec3> hull_vertices(const std::vector<Vec3>& pts, double shrink,
                                double* volume = nullptr) {
  btConvexHullComputer hc;
  hc.compute(reinterpret_cast<const double*>(pts.data()), sizeof(Vec3),
             static_cast<int>(pts.size()), shrink, shrink > 0 ? 0.25 : 0.0);
  std::vector<Vec3> out;
  for (int i = 0; i < hc.vertices.size(); ++i) out.push_back(eig(hc.vertices[i]));
  if (volume) {
    double v = 0;
    for (int f = 0; f < hc.faces.size(); ++f) {
      const btConvexHullComputer::Edge* e0 = &hc.edges[hc.faces[f]];
      const btVector3& a = hc.vertices[e0->getSourceVertex()];
      const btConvexHullComputer::Edge* e = e0->getNextEdgeOfFace();
      while (e->getTargetVertex() != e0->getSourceVertex()) {
        const btVector3& b = hc.vertices[e->getSourceVertex()];
        const btVector3& c = hc.vertices[e->getTargetVertex()];
        v += a.dot(b.cross(c)) / 6.0;
        e = e->getNextEdgeOfFace();
      }
    }
    *volume = std::abs(v);
  }
  return out;
}

/// Volume, centre of mass and inertia tensor (unit density) of a closed mesh.
struct MassProps {
  double volume = 0;
  Vec3 com = Vec3::Zero();
  Mat3 inertia = Mat3::Zero();  ///< about the COM, object axes
};

MassProps mass_props(const TriangleMesh& m) {
  // Tetrahedra (0, a, b, c): ∫ x xᵀ dV = det/120 (a aᵀ + b bᵀ + c cᵀ + s sᵀ), s = a + b + c.
  double V = 0;
  Vec3 first = Vec3::Zero();
  Mat3 second = Mat3::Zero();
  for (const auto& f : m.triangles) {
    const Vec3 &a = m.vertices[f[0]], &b = m.vertices[f[1]], &c = m.vertices[f[2]];
    const double det = a.dot(b.cross(c));
    const Vec3 s = a + b + c;
    V += det / 6;
    first += det / 24 * s;
    second +=
        det / 120 * (a * a.transpose() + b * b.transpose() + c * c.transpose() + s * s.transpose());
  }
  MassProps p;
  p.volume = V;
  p.com = first / V;
  const Mat3 C = second - V * p.com * p.com.transpose();
  p.inertia = C.trace() * Mat3::Identity() - C;
  return p;
}

/// Collision shape of one part type, shared by all its bodies.
struct PartShape {
  std::unique_ptr<btCollisionShape> shape;
  std::vector<std::unique_ptr<btConvexHullShape>> children;
  Pose T_body_obj;             ///< object frame -> body (principal, COM) frame
  double mass = 0;             ///< kg
  btVector3 local_inertia;     ///< kg m², principal
  double radius = 0;           ///< metres: bounding sphere about the object origin
  double min_half_extent = 0;  ///< metres: smallest half-extent of the body-frame AABB
  int pieces = 1;
  Vec3 lo, hi;  ///< object-frame AABB of the mesh
};

std::mutex g_cache_mutex;
std::map<uint64_t, std::shared_ptr<const std::vector<ConvexPiece>>> g_cache;

std::shared_ptr<const std::vector<ConvexPiece>> cached_decomposition(
    const TriangleMesh& mesh, const DecompositionOptions& opt) {
  const uint64_t key = decomposition_key(mesh, opt);
  {
    std::lock_guard<std::mutex> lock(g_cache_mutex);
    auto it = g_cache.find(key);
    if (it != g_cache.end()) return it->second;
  }
  auto pieces = std::make_shared<const std::vector<ConvexPiece>>(convex_decomposition(mesh, opt));
  std::lock_guard<std::mutex> lock(g_cache_mutex);
  return g_cache.emplace(key, pieces).first->second;
}

void check_options(const PileOptions& o, size_t num_parts) {
  check_tote(o.tote);
  PPRNET_CHECK(o.max_instances >= 1, "pile: max_instances = {} must be ≥ 1", o.max_instances);
  PPRNET_CHECK(o.drop_batch >= 1, "pile: drop_batch = {} must be ≥ 1", o.drop_batch);
  PPRNET_CHECK(o.drop_height_min >= 0 && o.drop_height_max >= o.drop_height_min,
               "pile: need 0 ≤ drop_height_min ({}) ≤ drop_height_max ({})", o.drop_height_min,
               o.drop_height_max);
  PPRNET_CHECK(o.drop_area > 0 && o.drop_area <= 1, "pile: drop_area = {} must be in (0, 1]",
               o.drop_area);
  PPRNET_CHECK(o.time_step > 0 && o.time_step <= 0.05,
               "pile: time_step = {} s must be in (0, 0.05]", o.time_step);
  PPRNET_CHECK(o.max_steps_per_drop >= 1, "pile: max_steps_per_drop = {} must be ≥ 1",
               o.max_steps_per_drop);
  PPRNET_CHECK(o.rest_steps >= 1, "pile: rest_steps = {} must be ≥ 1", o.rest_steps);
  PPRNET_CHECK(o.freeze_buried_depth >= 0 && std::isfinite(o.freeze_buried_depth),
               "pile: freeze_buried_depth = {} m must be ≥ 0", o.freeze_buried_depth);
  PPRNET_CHECK(o.lin_vel_threshold > 0 && o.ang_vel_threshold > 0,
               "pile: lin_vel_threshold ({}) and ang_vel_threshold ({}) must be positive",
               o.lin_vel_threshold, o.ang_vel_threshold);
  PPRNET_CHECK(o.margin > 0 && o.margin < 0.01, "pile: margin = {} m must be in (0, 0.01)",
               o.margin);
  PPRNET_CHECK(o.density > 0, "pile: density = {} must be positive", o.density);
  PPRNET_CHECK(o.solver_iterations >= 1, "pile: solver_iterations = {} must be ≥ 1",
               o.solver_iterations);
  if (!o.class_weights.empty()) {
    PPRNET_CHECK(o.class_weights.size() == num_parts,
                 "pile: class_weights has {} entries for {} parts", o.class_weights.size(),
                 num_parts);
    double total = 0;
    for (size_t i = 0; i < o.class_weights.size(); ++i) {
      PPRNET_CHECK(o.class_weights[i] >= 0 && std::isfinite(o.class_weights[i]),
                   "pile: class_weights[{}] = {} must be ≥ 0", i, o.class_weights[i]);
      total += o.class_weights[i];
    }
    PPRNET_CHECK(total > 0, "pile: class_weights sum to 0");
  }
}

}  // namespace

// ---------------------------------------------------------------------------
TriangleMesh tote_mesh(const ToteOptions& tote) {
  check_tote(tote);
  TriangleMesh m;
  for (const auto& [lo, hi] : tote_boxes(tote, tote.wall)) m.append(box_mesh(lo, hi));
  return m;
}

double convex_hull_volume(const std::vector<Vec3>& points) {
  if (points.size() < 4) return 0;
  double v = 0;
  hull_vertices(points, 0, &v);
  return v;
}

bool is_convex(const TriangleMesh& mesh, double ratio) {
  PPRNET_CHECK(!mesh.empty(), "is_convex: empty mesh");
  double hull_volume = 0;
  hull_vertices(mesh.vertices, 0, &hull_volume);
  return signed_volume(mesh) >= ratio * hull_volume;
}

std::vector<ConvexPiece> convex_decomposition(const TriangleMesh& mesh_in,
                                              const DecompositionOptions& opt) {
  PPRNET_CHECK(!mesh_in.empty(), "convex_decomposition: empty mesh");
  PPRNET_CHECK(opt.min_clusters >= 1, "convex_decomposition: min_clusters = {} must be ≥ 1",
               opt.min_clusters);
  PPRNET_CHECK(opt.concavity > 0, "convex_decomposition: concavity = {} m must be positive",
               opt.concavity);
  PPRNET_CHECK(opt.max_hull_vertices >= 4,
               "convex_decomposition: max_hull_vertices = {} must be ≥ 4", opt.max_hull_vertices);
  TriangleMesh mesh = mesh_in;
  while (static_cast<int>(mesh.triangles.size()) < opt.min_triangles) mesh = subdivide(mesh);
  Vec3 lo, hi;
  mesh.bounds(lo, hi);
  const double diag = (hi - lo).norm();
  std::vector<HACD::Vec3<HACD::Real>> pts;
  for (const auto& v : mesh.vertices) pts.emplace_back(v.x(), v.y(), v.z());
  std::vector<HACD::Vec3<long>> tris;
  for (const auto& f : mesh.triangles) tris.emplace_back(f[0], f[1], f[2]);
  HACD::HACD h;
  h.SetPoints(pts.data());
  h.SetNPoints(pts.size());
  h.SetTriangles(tris.data());
  h.SetNTriangles(tris.size());
  h.SetCompacityWeight(0.1);
  h.SetVolumeWeight(0.0);
  h.SetNClusters(static_cast<size_t>(opt.min_clusters));
  h.SetNVerticesPerCH(static_cast<size_t>(opt.max_hull_vertices));
  // HACD rescales the mesh so that its bounding-box diagonal is 2 × scale.
  h.SetConcavity(opt.concavity * 2 * h.GetScaleFactor() / diag);
  h.SetAddExtraDistPoints(opt.add_extra_dist_points);
  h.SetAddNeighboursDistPoints(false);
  h.SetAddFacesPoints(opt.add_faces_points);
  h.SetConnectDist(30);
  if (!h.Compute())
    fail("convex_decomposition: HACD failed on a mesh of {} triangles", tris.size());
  std::vector<ConvexPiece> out;
  for (size_t c = 0; c < h.GetNClusters(); ++c) {
    const size_t np = h.GetNPointsCH(c), nt = h.GetNTrianglesCH(c);
    if (np < 4) continue;
    std::vector<HACD::Vec3<HACD::Real>> cp(np);
    std::vector<HACD::Vec3<long>> ct(nt);
    h.GetCH(c, cp.data(), ct.data());
    ConvexPiece piece;
    for (const auto& p : cp) piece.points.emplace_back(p.X(), p.Y(), p.Z());
    out.push_back(std::move(piece));
  }
  PPRNET_CHECK(!out.empty(), "convex_decomposition: HACD returned no hull");
  return out;
}

// ---------------------------------------------------------------------------
struct PileSimulator::Impl {
  std::vector<Part> parts;
  PileOptions opt;
  std::vector<PartShape> shapes;
  std::vector<std::unique_ptr<btBoxShape>> tote_shapes;

  // The world of the current cycle (rebuilt by reset for reproducibility).
  std::unique_ptr<btDefaultCollisionConfiguration> config;
  std::unique_ptr<btCollisionDispatcher> dispatcher;
  std::unique_ptr<btDbvtBroadphase> broadphase;
  std::unique_ptr<btSequentialImpulseConstraintSolver> solver;
  std::unique_ptr<btDiscreteDynamicsWorld> world;
  std::vector<std::unique_ptr<btRigidBody>> tote_bodies;

  struct Body {
    std::unique_ptr<btRigidBody> rb;
    int part_index;
    int instance_id;
    bool frozen = false;  ///< temporarily a static object (far from the drop)
  };
  std::vector<Body> bodies;  // in drop order
  std::unique_ptr<Rng> rng;
  int dropped = 0, removed = 0, consecutive_losses = 0;
  bool full = false;
  PileState last;

  void build_shapes();
  void build_world();
  void clear_world();
  Pose pose_of(const Body& b) const {
    return eig(b.rb->getWorldTransform()) * shapes[b.part_index].T_body_obj;
  }
  bool outside(const Body& b) const {
    const Vec3 t = pose_of(b).t;
    const ToteOptions& T = opt.tote;
    return std::abs(t.x()) > T.length / 2 || std::abs(t.y()) > T.width / 2 || t.z() < 0 ||
           t.z() > T.height + opt.overflow_margin;
  }
  void remove_body(size_t i) {
    world->removeRigidBody(bodies[i].rb.get());
    bodies.erase(bodies.begin() + static_cast<long>(i));
    ++removed;
  }
  double pile_top() const {
    double top = 0;
    for (const auto& b : bodies) {
      btVector3 lo, hi;
      b.rb->getAabb(lo, hi);
      top = std::max(top, hi.z());
    }
    return top;
  }
  std::vector<PileObject> objects() const {
    std::vector<PileObject> out;
    for (const auto& b : bodies) out.push_back({b.part_index, b.instance_id, pose_of(b)});
    return out;
  }
  bool drop_next();
  void set_frozen(Body& b, bool frozen) {
    if (b.frozen == frozen) return;
    btRigidBody& rb = *b.rb;
    const PartShape& s = shapes[b.part_index];
    world->removeRigidBody(&rb);
    rb.setLinearVelocity(btVector3(0, 0, 0));
    rb.setAngularVelocity(btVector3(0, 0, 0));
    if (frozen) {
      rb.setMassProps(0, btVector3(0, 0, 0));
      rb.setCollisionFlags(rb.getCollisionFlags() | btCollisionObject::CF_STATIC_OBJECT);
    } else {
      rb.setMassProps(s.mass, s.local_inertia);
      rb.setCollisionFlags(rb.getCollisionFlags() & ~btCollisionObject::CF_STATIC_OBJECT);
    }
    rb.updateInertiaTensor();
    world->addRigidBody(&rb);
    rb.setActivationState(ISLAND_SLEEPING);  // dynamic again: woken by contact
    b.frozen = frozen;
  }
};

void PileSimulator::Impl::build_shapes() {
  for (size_t i = 0; i < parts.size(); ++i) {
    const Part& p = parts[i];
    PPRNET_CHECK(!p.mesh.empty(), "pile: part {} ('{}') has an empty mesh", i, p.name);
    const MassProps mp = mass_props(p.mesh);
    PPRNET_CHECK(mp.volume > 0,
                 "pile: part {} ('{}') encloses volume {} m³: not a closed outward mesh", i, p.name,
                 mp.volume);
    Eigen::SelfAdjointEigenSolver<Mat3> es(mp.inertia);
    Mat3 Rb = es.eigenvectors();  // columns: principal axes in object coordinates
    if (Rb.determinant() < 0) Rb.col(2) = -Rb.col(2);
    PartShape s;
    s.T_body_obj = Pose{Rb, mp.com}.inverse();
    s.mass = opt.density * mp.volume;
    s.local_inertia = bt(Vec3(opt.density * es.eigenvalues()));
    for (const auto& v : p.mesh.vertices) s.radius = std::max(s.radius, v.norm());
    p.mesh.bounds(s.lo, s.hi);
    auto body_points = [&](const std::vector<Vec3>& pts) {
      std::vector<Vec3> out;
      for (const auto& q : pts) out.push_back(s.T_body_obj * q);
      return out;
    };
    auto make_hull = [&](const std::vector<Vec3>& pts_body) {
      const auto hv = hull_vertices(pts_body, opt.margin);
      auto h = std::make_unique<btConvexHullShape>();
      for (const auto& v : hv) h->addPoint(bt(v), false);
      h->recalcLocalAabb();
      h->setMargin(opt.margin);
      if (opt.use_sat) h->initializePolyhedralFeatures();
      return h;
    };
    const TriangleMesh& cm = p.collision_mesh.empty() ? p.mesh : p.collision_mesh;
    if (is_convex(cm)) {
      s.shape = make_hull(body_points(cm.vertices));
    } else {
      const auto pieces = cached_decomposition(cm, opt.decomposition);
      auto compound = std::make_unique<btCompoundShape>(true, static_cast<int>(pieces->size()));
      for (const auto& piece : *pieces) {
        s.children.push_back(make_hull(body_points(piece.points)));
        btTransform I;
        I.setIdentity();
        compound->addChildShape(I, s.children.back().get());
      }
      s.pieces = static_cast<int>(pieces->size());
      s.shape = std::move(compound);
    }
    btTransform I;
    I.setIdentity();
    btVector3 lo, hi;
    s.shape->getAabb(I, lo, hi);
    s.min_half_extent = 0.5 * std::min({hi.x() - lo.x(), hi.y() - lo.y(), hi.z() - lo.z()});
    shapes.push_back(std::move(s));
  }
  // Tote slabs: the floor deep below z = 0 so that nothing tunnels through it.
  for (const auto& [lo, hi] : tote_boxes(opt.tote, std::max(opt.tote.wall, 0.1))) {
    auto b = std::make_unique<btBoxShape>(bt(0.5 * (hi - lo)));
    b->setMargin(std::min(opt.margin, 0.25 * opt.tote.wall));
    tote_shapes.push_back(std::move(b));
  }
}

void PileSimulator::Impl::clear_world() {
  if (world) {
    for (auto& b : bodies) world->removeRigidBody(b.rb.get());
    for (auto& b : tote_bodies) world->removeRigidBody(b.get());
  }
  bodies.clear();
  tote_bodies.clear();
  world.reset();
  solver.reset();
  broadphase.reset();
  dispatcher.reset();
  config.reset();
}

void PileSimulator::Impl::build_world() {
  clear_world();
  config = std::make_unique<btDefaultCollisionConfiguration>();
  dispatcher = std::make_unique<btCollisionDispatcher>(config.get());
  broadphase = std::make_unique<btDbvtBroadphase>();
  solver = std::make_unique<btSequentialImpulseConstraintSolver>();
  world = std::make_unique<btDiscreteDynamicsWorld>(dispatcher.get(), broadphase.get(),
                                                    solver.get(), config.get());
  world->setGravity(btVector3(0, 0, -opt.gravity));
  world->getSolverInfo().m_numIterations = opt.solver_iterations;
  if (opt.use_sat) world->getDispatchInfo().m_enableSatConvex = true;
  const auto boxes = tote_boxes(opt.tote, std::max(opt.tote.wall, 0.1));
  for (size_t i = 0; i < boxes.size(); ++i) {
    btTransform T;
    T.setIdentity();
    T.setOrigin(bt(0.5 * (boxes[i].first + boxes[i].second)));
    btRigidBody::btRigidBodyConstructionInfo info(0, nullptr, tote_shapes[i].get());
    info.m_startWorldTransform = T;
    info.m_friction = opt.friction;
    info.m_restitution = opt.restitution;
    tote_bodies.push_back(std::make_unique<btRigidBody>(info));
    world->addRigidBody(tote_bodies.back().get());
  }
}

bool PileSimulator::Impl::drop_next() {
  if (dropped >= opt.max_instances || full) return false;
  const Stopwatch t0;
  const int batch = std::min(opt.drop_batch, opt.max_instances - dropped);
  const double rim = opt.tote.height;
  const double top = pile_top();
  std::vector<std::pair<Vec3, double>> placed;  // origin, radius of this batch
  std::vector<std::pair<Vec2, double>> drop_xy;
  const size_t before = bodies.size();
  for (int n = 0; n < batch; ++n) {
    const int pi = opt.class_weights.empty() ? static_cast<int>(rng->uniform() * parts.size()) %
                                                   static_cast<int>(parts.size())
                                             : rng->weighted_index(opt.class_weights);
    const PartShape& s = shapes[pi];
    const double hx = std::max(0.0, opt.tote.length / 2 - s.radius) * opt.drop_area;
    const double hy = std::max(0.0, opt.tote.width / 2 - s.radius) * opt.drop_area;
    Pose T;
    T.R = rng->rotation();
    T.t = Vec3(rng->uniform(-hx, hx), rng->uniform(-hy, hy),
               rim + rng->uniform(opt.drop_height_min, opt.drop_height_max));
    T.t.z() = std::max(T.t.z(), top + s.radius + 0.005);
    for (bool moved = true; moved;) {  // clear of this batch's earlier instances
      moved = false;
      for (const auto& [c, r] : placed) {
        if ((T.t - c).norm() < r + s.radius + 0.002) {
          T.t.z() = c.z() + r + s.radius + 0.002;
          moved = true;
        }
      }
    }
    placed.emplace_back(T.t, s.radius);
    drop_xy.emplace_back(T.t.head<2>(), s.radius);
    btRigidBody::btRigidBodyConstructionInfo info(s.mass, nullptr, s.shape.get(), s.local_inertia);
    info.m_startWorldTransform = bt(T * s.T_body_obj.inverse());
    info.m_friction = opt.friction;
    info.m_restitution = opt.restitution;
    info.m_linearDamping = opt.linear_damping;
    info.m_angularDamping = opt.angular_damping;
    auto rb = std::make_unique<btRigidBody>(info);
    rb->setSleepingThresholds(opt.lin_vel_threshold, opt.ang_vel_threshold);
    if (opt.ccd) {
      rb->setCcdMotionThreshold(s.min_half_extent);
      rb->setCcdSweptSphereRadius(0.8 * s.min_half_extent);
    }
    world->addRigidBody(rb.get());
    ++dropped;
    bodies.push_back({std::move(rb), pi, dropped});
  }
  // The resting pile stays asleep until the new instances touch it (Bullet
  // wakes the islands they join), so a fall costs one body's stepping.
  // With freeze_distant, instances away from every drop position become
  // static for this batch, so that settling costs the neighbourhood only.
  std::vector<char> near_drop(before, 0);
  std::vector<double> top_z(before, 0.0);
  double local_top = -1e9;
  for (size_t i = 0; i < before; ++i) {
    bool near = !opt.freeze_distant;
    const Vec2 xy = pose_of(bodies[i]).t.head<2>();
    const double rb = shapes[bodies[i].part_index].radius;
    for (const auto& [c, r] : drop_xy) near = near || (xy - c).norm() < r + rb + opt.wake_distance;
    btVector3 lo, hi;
    bodies[i].rb->getAabb(lo, hi);
    top_z[i] = hi.z();
    near_drop[i] = near;
    if (near) local_top = std::max(local_top, top_z[i]);
  }
  for (size_t i = 0; i < before; ++i) {
    const bool buried = opt.freeze_distant && opt.freeze_buried_depth > 0 &&
                        top_z[i] < local_top - opt.freeze_buried_depth;
    set_frozen(bodies[i], !near_drop[i] || buried);
  }

  // Settle.
  const double lin2 = opt.lin_vel_threshold * opt.lin_vel_threshold;
  const double ang2 = opt.ang_vel_threshold * opt.ang_vel_threshold;
  int quiet = 0, steps = 0;
  bool settled = false;
  const int removed_before = removed;
  while (steps < opt.max_steps_per_drop) {
    world->stepSimulation(opt.time_step, 0, opt.time_step);
    ++steps;
    bool still = true;
    for (size_t i = 0; i < bodies.size();) {
      const btRigidBody& rb = *bodies[i].rb;
      if (rb.getWorldTransform().getOrigin().z() < -opt.tote.wall - 0.05) {
        remove_body(i);  // fell out of the tote
        continue;
      }
      if (rb.isActive() &&
          (rb.getLinearVelocity().length2() > lin2 || rb.getAngularVelocity().length2() > ang2))
        still = false;
      ++i;
    }
    quiet = still ? quiet + 1 : 0;
    if (quiet >= opt.rest_steps) {
      settled = true;
      break;
    }
  }
  for (size_t i = 0; i < bodies.size();) {
    if (outside(bodies[i])) {
      remove_body(i);
      continue;
    }
    ++i;
  }
  if (settled) {
    for (auto& b : bodies) {  // rest: the next drop wakes what it touches
      b.rb->setLinearVelocity(btVector3(0, 0, 0));
      b.rb->setAngularVelocity(btVector3(0, 0, 0));
      b.rb->setActivationState(ISLAND_SLEEPING);
    }
  }
  // Losses of this batch: its instances no longer in the pile.
  int survivors = 0;
  for (const auto& b : bodies) survivors += b.instance_id > dropped - batch;
  consecutive_losses = survivors == 0 ? consecutive_losses + 1 : 0;
  if (consecutive_losses >= opt.max_consecutive_losses) {
    full = true;
    log::warn(
        "pile: the tote holds no more: the last {} batches all fell out; stopping at {} "
        "instances in the tote after {} dropped",
        consecutive_losses, bodies.size(), dropped);
  }
  last = PileState{};
  last.k = dropped;
  last.objects = objects();
  last.removed = removed;
  last.settled = settled;
  last.full = full;
  last.steps = steps;
  last.physics_seconds =
      t0.s();
  (void)removed_before;
  return true;
}

PileSimulator::PileSimulator(std::vector<Part> parts, PileOptions options)
    : impl_(std::make_unique<Impl>()) {
  PPRNET_CHECK(!parts.empty(), "pile: no parts given");
  check_options(options, parts.size());
  impl_->parts = std::move(parts);
  impl_->opt = std::move(options);
  impl_->build_shapes();
  reset(impl_->opt.seed);
}

PileSimulator::~PileSimulator() {
  if (impl_) impl_->clear_world();
}

void PileSimulator::reset(uint64_t seed) {
  impl_->opt.seed = seed;
  impl_->build_world();
  impl_->rng = std::make_unique<Rng>(seed);
  impl_->dropped = impl_->removed = impl_->consecutive_losses = 0;
  impl_->full = false;
  impl_->last = PileState{};
}

bool PileSimulator::drop_next() { return impl_->drop_next(); }
std::vector<PileObject> PileSimulator::state() const { return impl_->objects(); }
const PileState& PileSimulator::last_state() const { return impl_->last; }
const std::vector<Part>& PileSimulator::parts() const { return impl_->parts; }
const PileOptions& PileSimulator::options() const { return impl_->opt; }
int PileSimulator::num_collision_pieces(int i) const {
  PPRNET_CHECK(i >= 0 && i < static_cast<int>(impl_->shapes.size()),
               "pile: part index {} out of range [0, {})", i, impl_->shapes.size());
  return impl_->shapes[i].pieces;
}

std::vector<PileState> simulate_cycle(const std::vector<Part>& parts, const PileOptions& options,
                                      const std::function<void(const PileState&)>& on_state) {
  PileSimulator sim(parts, options);
  std::vector<PileState> states;
  while (sim.drop_next()) {
    states.push_back(sim.last_state());
    if (on_state) on_state(states.back());
  }
  return states;
}

// ---------------------------------------------------------------------------
PenetrationReport measure_penetration(const std::vector<Part>& parts,
                                      const std::vector<PileObject>& objects,
                                      int samples_per_instance) {
  PPRNET_CHECK(samples_per_instance > 0, "measure_penetration: samples_per_instance = {} ≤ 0",
               samples_per_instance);
  std::vector<std::vector<Vec3>> samples(parts.size());
  std::vector<double> radius(parts.size(), 0);
  std::vector<std::pair<Vec3, Vec3>> box(parts.size());
  for (size_t i = 0; i < parts.size(); ++i) {
    samples[i] = sample_surface(parts[i].mesh, samples_per_instance, 11);
    for (const auto& v : parts[i].mesh.vertices) radius[i] = std::max(radius[i], v.norm());
    parts[i].mesh.bounds(box[i].first, box[i].second);
  }
  PenetrationReport rep;
  for (size_t a = 0; a < objects.size(); ++a) {
    PPRNET_CHECK(
        objects[a].part_index >= 0 && objects[a].part_index < static_cast<int>(parts.size()),
        "measure_penetration: object {} has part_index {} (have {} parts)", a,
        objects[a].part_index, parts.size());
  }
  for (size_t a = 0; a < objects.size(); ++a) {
    for (size_t b = a + 1; b < objects.size(); ++b) {
      const int pa = objects[a].part_index, pb = objects[b].part_index;
      if ((objects[a].T_world_obj.t - objects[b].T_world_obj.t).norm() > radius[pa] + radius[pb])
        continue;
      ++rep.pairs_checked;
      for (int dir = 0; dir < 2; ++dir) {
        const PileObject& A = dir == 0 ? objects[a] : objects[b];
        const PileObject& B = dir == 0 ? objects[b] : objects[a];
        const Pose T_b_a = B.T_world_obj.inverse() * A.T_world_obj;
        const auto& [lo, hi] = box[B.part_index];
        for (const auto& p : samples[A.part_index]) {
          const Vec3 q = T_b_a * p;
          if ((q.array() < lo.array()).any() || (q.array() > hi.array()).any()) continue;
          const TriangleMesh& mb = parts[B.part_index].mesh;
          if (winding_number(mb, q) < 0.5) continue;
          const double d = distance_to_surface(mb, q);
          if (d > rep.max_depth) {
            rep.max_depth = d;
            rep.worst_a = A.instance_id;
            rep.worst_b = B.instance_id;
          }
        }
      }
    }
  }
  return rep;
}

}  // namespace pprnet::sim
