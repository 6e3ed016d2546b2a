// pprnet/sim/pile.h — physics piles of parts in a tote (Bullet, double precision).
//
// Usage (one Fraunhofer-IPA-style cycle: drop k = 1…N instances, one state each):
//   std::vector<pprnet::sim::Part> parts{pprnet::sim::make_part("t_pipe")};
//   pprnet::sim::PileOptions opt;
//   opt.max_instances = 30;
//   opt.seed = 42;
//   pprnet::sim::PileSimulator sim(parts, opt);
//   while (sim.drop_next()) {
//     const pprnet::sim::PileState& s = sim.last_state();
//     // s.objects[i].T_world_obj, s.objects[i].part_index, s.objects[i].instance_id
//   }
//   // or: auto states = pprnet::sim::simulate_cycle(parts, opt);
//
// World frame: metres, z up, gravity −z. The tote's inner floor is the plane
// z = 0, its inner box is centred on x = y = 0: x ∈ [−length/2, length/2],
// y ∈ [−width/2, width/2], z ∈ [0, height]. Poses are T_world_obj: they map
// the part's canonical frame (sim/parts.h) to the world.
//
// Collision shapes (built from Part::collision_mesh when it is given, else
// from Part::mesh): a part whose mesh is convex (volume ≥ 0.98 × its hull's)
// collides as its convex hull; any other part as a compound of convex hulls
// from an approximate convex decomposition (HACD), never as its single hull.
// Hulls are shrunk by the collision margin so that hull + margin ≈ the exact
// surface. Decompositions are computed once per distinct mesh and options and
// cached for the process (thread-safe).
//
// Settling: after each batch is dropped the world is stepped with a fixed
// time step until every body has |v| < lin_vel_threshold and |ω| <
// ang_vel_threshold for `rest_steps` consecutive steps, or until
// max_steps_per_drop steps. Then instances whose origin left the tote's inner
// box (fell out, or lie above the rim by more than `overflow_margin`) are
// removed and counted in PileState::removed; a state whose bodies did not
// all come to rest has settled = false (its bodies stay in the pile).
//
// Determinism: single-threaded Bullet, a seeded std::mt19937_64 with the
// library's own uniform draws (no std:: distributions, whose output differs
// between standard libraries), no wall clock, no iteration over
// address-ordered containers: the same parts, options and seed give
// bit-identical poses run to run on one build.
#pragma once

#include "pprnet/geometry/types.h"
#include "pprnet/sim/parts.h"

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

namespace pprnet::sim {

/// The tote (bin): an open box of 5 slabs. Inner dimensions in metres.
struct ToteOptions {
  double length = 0.6;  ///< inner size along x
  double width = 0.4;   ///< inner size along y
  double height = 0.2;  ///< inner height of the walls above the floor (z = 0)
  double wall = 0.01;   ///< wall and floor thickness
};

/// The tote as a closed triangle mesh in the world frame (5 boxes, each
/// closed; for rendering the bin).
TriangleMesh tote_mesh(const ToteOptions& tote);

/// HACD convex decomposition settings (see HACD::HACD).
struct DecompositionOptions {
  int min_clusters = 2;        ///< HACD nClusters: stop merging at this many hulls
  double concavity = 0.002;    ///< metres: largest accepted concavity of a cluster
  int max_hull_vertices = 64;  ///< vertices per hull
  bool add_extra_dist_points = true;
  bool add_faces_points = true;
  /// A mesh with fewer triangles than this is subdivided first (HACD works on
  /// triangles; a coarse mesh gives it too little to cluster).
  int min_triangles = 400;
};

/// One convex piece of a decomposition: its points in the part's frame (metres).
struct ConvexPiece {
  std::vector<Vec3> points;
};

/// Convex decomposition of a closed mesh (HACD). Deterministic. Throws
/// pprnet::Error when HACD fails or returns no hull.
std::vector<ConvexPiece> convex_decomposition(const TriangleMesh& mesh,
                                              const DecompositionOptions& opt = {});

/// Volume (m³) of the convex hull of `points` (0 when they span no volume).
double convex_hull_volume(const std::vector<Vec3>& points);

/// True when the mesh is convex: its volume is at least `ratio` × the volume
/// of its convex hull.
bool is_convex(const TriangleMesh& mesh, double ratio = 0.98);

struct PileOptions {
  ToteOptions tote;
  int max_instances = 30;  ///< N: instances dropped in one cycle (≥ 1)
  int drop_batch = 1;      ///< instances dropped together per state (≥ 1)
  /// Relative draw frequency of each part (index = part_index); empty = uniform.
  std::vector<double> class_weights;
  /// Drop height of an instance's origin above the tote's rim (metres),
  /// uniform in [min, max]; raised where needed so the instance starts
  /// above the pile and the other instances of its batch.
  double drop_height_min = 0.05;
  double drop_height_max = 0.25;
  /// Fraction of the tote's inner length/width over which drop positions are
  /// drawn (centred), after keeping the part's bounding radius from the walls.
  double drop_area = 0.8;
  double lin_vel_threshold = 0.02;  ///< m/s: at rest below this
  double ang_vel_threshold = 0.2;   ///< rad/s: at rest below this
  int rest_steps = 10;              ///< consecutive steps below both thresholds
  int max_steps_per_drop = 2400;    ///< cap (10 s at 240 Hz); settled = false past it
  double time_step = 1.0 / 240.0;   ///< seconds, fixed
  int solver_iterations = 10;
  double gravity = 9.81;  ///< m/s², along −z
  double friction = 0.6;  ///< parts and tote
  double restitution = 0.1;
  double density = 7800;         ///< kg/m³ (steel); mass = density × mesh volume
  double linear_damping = 0.05;  ///< Bullet damping (fraction of velocity lost per second)
  double angular_damping = 0.1;
  /// Continuous collision detection for fast bodies (swept sphere of 0.8 ×
  /// the body's smallest half-extent): keeps thin parts from tunnelling.
  bool ccd = true;
  /// Bullet's SAT for convex–convex contacts (m_enableSatConvex and the
  /// hulls' polyhedral features). Slower; SPEC §7 found it removes the hidden
  /// interpenetrations of single-precision builds, which double precision
  /// already avoids.
  bool use_sat = false;
  /// Speed-up: while a batch falls and settles, instances whose horizontal
  /// distance to every drop position exceeds the sum of both bounding radii
  /// plus `wake_distance` are static (they can be hit but not moved). Off:
  /// every instance can move (the whole pile is woken by each drop: slower,
  /// growing with the pile).
  bool freeze_distant = true;
  double wake_distance = 0.03;    ///< metres
  /// With freeze_distant: instances near a drop position whose top (AABB)
  /// lies more than this below the highest top among those near instances
  /// are static too — buried under the heap's surface, a drop cannot move
  /// them, but in a bulk heap every instance is "near" and waking them all
  /// made settling cost grow with the heap (metres; 0 = off).
  double freeze_buried_depth = 0.0;
  double margin = 0.0005;         ///< metres: Bullet collision margin
  double overflow_margin = 0.05;  ///< metres above the rim still counted as in the tote
  /// Stop the cycle early (drop_next returns false, PileState::full = true)
  /// after this many consecutive batches that lost all their instances.
  int max_consecutive_losses = 3;
  DecompositionOptions decomposition;
  uint64_t seed = 0;
};

/// One instance in the pile.
struct PileObject {
  int part_index = 0;   ///< index into the simulator's parts
  int instance_id = 0;  ///< 1-based drop order within the cycle, never reused
  Pose T_world_obj;     ///< canonical part frame -> world
};

/// The pile after one batch was dropped and settled.
struct PileState {
  int k = 0;                        ///< instances dropped so far in this cycle (incl. removed)
  std::vector<PileObject> objects;  ///< instances in the tote, by instance_id
  int removed = 0;                  ///< instances removed so far in this cycle (out of the tote)
  bool settled = true;              ///< every body came to rest within max_steps_per_drop
  bool full = false;                ///< the cycle stopped: the tote holds no more
  int steps = 0;                    ///< physics steps taken for this batch
  double physics_seconds = 0;       ///< wall time of the stepping (informational, not in poses)
};

class PileSimulator {
 public:
  /// `parts` become the classes (part_index = position). Builds (or takes
  /// from the cache) every part's collision shape. Throws pprnet::Error on
  /// empty parts, a bad mesh, or an option out of range (named).
  PileSimulator(std::vector<Part> parts, PileOptions options);
  ~PileSimulator();
  PileSimulator(const PileSimulator&) = delete;
  PileSimulator& operator=(const PileSimulator&) = delete;

  /// Empties the tote and starts a new cycle with `seed` (shapes are kept).
  void reset(uint64_t seed);
  /// Drops the next batch (min(drop_batch, remaining) instances), settles,
  /// removes what left the tote and records the state. Returns false, doing
  /// nothing, once max_instances were dropped or the tote is full.
  bool drop_next();
  /// Instances currently in the tote (poses as of now).
  std::vector<PileObject> state() const;
  /// The state recorded by the last drop_next (empty before the first).
  const PileState& last_state() const;

  const std::vector<Part>& parts() const;
  const PileOptions& options() const;
  /// Number of convex pieces of part `i`'s collision shape (1 = its hull).
  int num_collision_pieces(int part_index) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// One cycle: states for k = batch, 2·batch, … up to max_instances (fewer
/// when the tote fills up). `on_state`, when given, is called with each state
/// as it is produced (the returned list holds them too).
std::vector<PileState> simulate_cycle(const std::vector<Part>& parts, const PileOptions& options,
                                      const std::function<void(const PileState&)>& on_state = {});

/// Interpenetration of the instances of a pile, measured on the exact
/// meshes (not Bullet's contacts).
struct PenetrationReport {
  double max_depth = 0;   ///< metres: deepest sample of one instance inside another
  int worst_a = -1;       ///< instance_id of the sampled instance at max_depth (−1: none)
  int worst_b = -1;       ///< instance_id of the instance it is inside
  int pairs_checked = 0;  ///< pairs whose bounding spheres overlap
};

/// For each pair of instances with overlapping bounding spheres, samples
/// `samples_per_instance` points on each surface (deterministic, area-
/// uniform), tests them against the other closed mesh (generalised winding
/// number) and takes, for points inside, their distance to that surface.
PenetrationReport measure_penetration(const std::vector<Part>& parts,
                                      const std::vector<PileObject>& objects,
                                      int samples_per_instance = 400);

}  // namespace pprnet::sim
