// pprnet/ops/cpu/search_kernels.cpp — CPU kernels of the neighbour-search
// ops: furthest_point_sample, ball_query, three_nn.
//
// Semantics follow the PointNet++ reference CUDA kernels (see docs/ops.md);
// the speed comes from a uniform grid over the searched points (ball_query,
// three_nn) and a SIMD-friendly structure-of-arrays loop (FPS). All loops use
// 64-bit indices and at::parallel_for.
#include <ATen/ATen.h>
#include <ATen/Parallel.h>
#include <torch/library.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <type_traits>
#include <utility>
#include <vector>

#include "pprnet/ops/checks.h"
#include "pprnet/ops/cpu/spatial_grid.h"

namespace pprnet::ops::cpu {
namespace {

// ---------------------------------------------------------------------------
// furthest_point_sample
// ---------------------------------------------------------------------------

// The points are put in Morton (Z-curve) order and cut into blocks of
// kFpsBlock consecutive points, each block then listed in index order, with
// its bounding box. A step updates the min-distance buffer block by block
// (vectorised) and keeps each block's maximum; a block whose box is no
// nearer to the new pick than its maximum cannot change, and is skipped —
// late in the sampling almost every block is. The pick is the largest
// maximum, ties to the lowest index (each block lists its points in index
// order: its first point at the maximum is its lowest). The distances are
// computed exactly as a plain scan computes them, so the picks are the
// same (tested against the plain-torch reference, ties included).
// 256: the paper's SA1 FPS (16384 → 4096 points, one thread) took 3.5 ms
// (4.7 at 128 points per block, 3.7 at 512; 11.1 ms as one plain scan per
// step); about 7 of its 64 blocks change per step.
constexpr int64_t kFpsBlock = 256;

template <typename T>
struct FpsWork {
  std::vector<T> x, y, z, dist, box_lo, box_hi, block_max;
  std::vector<int64_t> index;                        // sorted position → point index
  std::vector<int64_t> live;                         // blocks a step updates
  std::vector<int64_t> count;                        // counting sort: bucket starts
  std::vector<uint32_t> bucket;                      // each point's Morton bucket
};

template <typename T>
FpsWork<T>& fps_work() {
  thread_local FpsWork<T> w;
  return w;
}

// Spreads the low 21 bits of v to every third bit.
inline uint64_t spread_bits(uint64_t v) {
  v &= 0x1fffff;
  v = (v | v << 32) & 0x1f00000000ffffULL;
  v = (v | v << 16) & 0x1f0000ff0000ffULL;
  v = (v | v << 8) & 0x100f00f00f00f00fULL;
  v = (v | v << 4) & 0x10c30c30c30c30c3ULL;
  v = (v | v << 2) & 0x1249249249249249ULL;
  return v;
}

#if defined(__GNUC__)
#define PPRNET_ALWAYS_INLINE __attribute__((always_inline))
#else
#define PPRNET_ALWAYS_INLINE
#endif

// Morton order, blocks in index order, SoA copies, boxes.
template <typename T>
void fps_prepare(const T* xyz, int64_t n, FpsWork<T>& w) {
  double lo[3], hi[3];
  for (int d = 0; d < 3; ++d) lo[d] = std::numeric_limits<double>::infinity(), hi[d] = -lo[d];
  for (int64_t i = 0; i < n; ++i) {
    for (int d = 0; d < 3; ++d) {
      const double v = xyz[3 * i + d];
      if (std::isfinite(v)) lo[d] = std::min(lo[d], v), hi[d] = std::max(hi[d], v);
    }
  }
  double scale[3];
  for (int d = 0; d < 3; ++d) scale[d] = hi[d] > lo[d] ? 1023.0 / (hi[d] - lo[d]) : 0.0;
  // Counting sort by the top 12 bits of the 30-bit Morton code: a coarse
  // Z-curve order in O(n) (a comparison sort took 1.7 ms of the paper's SA1
  // FPS); blocks are re-sorted by index below anyway.
  constexpr int kBucketShift = 18;
  w.count.assign((size_t{1} << (30 - kBucketShift)) + 1, 0);
  w.bucket.resize(n);
  for (int64_t i = 0; i < n; ++i) {
    uint64_t code = 0;
    for (int d = 0; d < 3; ++d) {
      const double q = (static_cast<double>(xyz[3 * i + d]) - lo[d]) * scale[d];
      const uint64_t c = q >= 0 ? static_cast<uint64_t>(std::min(q, 1023.0)) : 0;  // NaN → 0
      code |= spread_bits(c) << d;
    }
    w.bucket[i] = static_cast<uint32_t>(code >> kBucketShift);
    ++w.count[w.bucket[i] + 1];
  }
  for (size_t k = 1; k < w.count.size(); ++k) w.count[k] += w.count[k - 1];
  w.index.resize(n);
  for (int64_t i = 0; i < n; ++i) w.index[w.count[w.bucket[i]]++] = i;
  const int64_t nblocks = (n + kFpsBlock - 1) / kFpsBlock;
  w.x.resize(n), w.y.resize(n), w.z.resize(n), w.dist.resize(n);
  w.box_lo.resize(3 * nblocks), w.box_hi.resize(3 * nblocks), w.block_max.resize(nblocks);
  for (int64_t b = 0; b < nblocks; ++b) {
    const int64_t i0 = b * kFpsBlock, i1 = std::min(n, i0 + kFpsBlock);
    std::sort(w.index.begin() + i0, w.index.begin() + i1);
    T blo[3], bhi[3];
    for (int d = 0; d < 3; ++d) blo[d] = std::numeric_limits<T>::infinity(), bhi[d] = -blo[d];
    for (int64_t s = i0; s < i1; ++s) {
      const T* p = xyz + 3 * w.index[s];
      w.x[s] = p[0], w.y[s] = p[1], w.z[s] = p[2];
      w.dist[s] = std::numeric_limits<T>::max();
      for (int d = 0; d < 3; ++d) blo[d] = std::min(blo[d], p[d]), bhi[d] = std::max(bhi[d], p[d]);
    }
    bool finite = true;
    for (int d = 0; d < 3; ++d) finite = finite && std::isfinite(blo[d]) && std::isfinite(bhi[d]);
    for (int d = 0; d < 3; ++d) {
      // A block with a non-finite coordinate is never skipped (its box is everything).
      w.box_lo[d * nblocks + b] = finite ? blo[d] : -std::numeric_limits<T>::infinity();
      w.box_hi[d * nblocks + b] = finite ? bhi[d] : std::numeric_limits<T>::infinity();
    }
    w.block_max[b] = std::numeric_limits<T>::max();
  }
}

template <typename T>
PPRNET_ALWAYS_INLINE inline void fps_batch_impl(const T* xyz, int64_t n, int64_t npoint,
                                                int64_t* out) {
  FpsWork<T>& w = fps_work<T>();
  fps_prepare(xyz, n, w);
  const int64_t nblocks = (n + kFpsBlock - 1) / kFpsBlock;
  const T* __restrict x = w.x.data();
  const T* __restrict y = w.y.data();
  const T* __restrict z = w.z.data();
  T* __restrict dist = w.dist.data();
  T* __restrict bmax = w.block_max.data();
  const T* __restrict lox = w.box_lo.data();
  const T* __restrict loy = lox + nblocks;
  const T* __restrict loz = loy + nblocks;
  const T* __restrict hix = w.box_hi.data();
  const T* __restrict hiy = hix + nblocks;
  const T* __restrict hiz = hiy + nblocks;
  w.live.resize(nblocks);
  int64_t* __restrict live = w.live.data();
  const int64_t* __restrict index = w.index.data();
  // Skip test margin: the box distance is a lower bound of every point's
  // distance in exact arithmetic; the factor covers rounding (and FMA).
  const T keep = std::is_same<T, float>::value ? T(1 - 1e-5) : T(1 - 1e-12);
  // Point 0 is the first pick: its position in the sorted arrays.
  int64_t last = 0;
  while (index[last] != 0) ++last;
  out[0] = 0;
  for (int64_t s = 1; s < npoint; ++s) {
    const T px = x[last], py = y[last], pz = z[last];
    // Which blocks can change: box distances, vectorised over the blocks.
    int64_t nlive = 0;
    for (int64_t b = 0; b < nblocks; ++b) {
      const T gx = std::max(std::max(lox[b] - px, px - hix[b]), T(0));
      const T gy = std::max(std::max(loy[b] - py, py - hiy[b]), T(0));
      const T gz = std::max(std::max(loz[b] - pz, pz - hiz[b]), T(0));
      live[nlive] = b;
      nlive += (gx * gx + gy * gy + gz * gz) * keep < bmax[b] ? 1 : 0;
    }
    for (int64_t k = 0; k < nlive; ++k) {
      const int64_t b = live[k];
      const int64_t i0 = b * kFpsBlock;
      const int64_t i1 = std::min(n, i0 + kFpsBlock);
      T best = -1;
#pragma omp simd reduction(max : best)
      for (int64_t i = i0; i < i1; ++i) {
        const T dx = x[i] - px, dy = y[i] - py, dz = z[i] - pz;
        const T d = dx * dx + dy * dy + dz * dz;
        const T m = d < dist[i] ? d : dist[i];
        dist[i] = m;
        best = m > best ? m : best;
      }
      bmax[b] = best;
    }
    int64_t bb = 0;
    bool tie = false;
    for (int64_t b = 1; b < nblocks; ++b) {
      if (bmax[b] > bmax[bb]) {
        bb = b;
        tie = false;
      } else if (bmax[b] == bmax[bb]) {
        tie = true;
      }
    }
    const T target = bmax[bb];
    // The first position at the maximum in block b (its lowest index).
    auto first_at_max = [&](int64_t b) {
      const int64_t i1 = std::min(n, (b + 1) * kFpsBlock);
      for (int64_t i = b * kFpsBlock; i < i1; ++i) {
        if (dist[i] == target) return i;
      }
      return b * kFpsBlock;  // unreachable: the block's maximum is one of its values
    };
    int64_t pick = first_at_max(bb);
    if (tie) {  // equal maxima in several blocks: the lowest index of all
      for (int64_t b = bb + 1; b < nblocks; ++b) {
        if (bmax[b] != target) continue;
        const int64_t p = first_at_max(b);
        if (index[p] < index[pick]) pick = p;
      }
    }
    last = pick;
    out[s] = index[pick];
  }
}

// One batch element, compiled for AVX2 and for the baseline ISA; the loader
// picks the best one the CPU supports.
#if defined(__GNUC__) && defined(__x86_64__) && !defined(__clang__)
#define PPRNET_TARGET_CLONES __attribute__((target_clones("avx2", "default")))
#else
#define PPRNET_TARGET_CLONES
#endif

PPRNET_TARGET_CLONES void fps_batch(const float* xyz, int64_t n, int64_t npoint, int64_t* out) {
  fps_batch_impl(xyz, n, npoint, out);
}
PPRNET_TARGET_CLONES void fps_batch(const double* xyz, int64_t n, int64_t npoint, int64_t* out) {
  fps_batch_impl(xyz, n, npoint, out);
}

at::Tensor furthest_point_sample_cpu(const at::Tensor& xyz_in, int64_t npoint) {
  detail::check_furthest_point_sample(xyz_in, npoint);
  detail::check_device("furthest_point_sample", at::kCPU, {{"xyz", &xyz_in}});
  const int64_t B = xyz_in.size(0), N = xyz_in.size(1);
  at::Tensor out = at::empty({B, npoint}, xyz_in.options().dtype(at::kLong));
  if (B == 0 || npoint == 0) return out;
  const at::Tensor xyz = xyz_in.contiguous();
  AT_DISPATCH_FLOATING_TYPES(xyz.scalar_type(), "furthest_point_sample_cpu", [&] {
    const scalar_t* p = xyz.data_ptr<scalar_t>();
    int64_t* o = out.data_ptr<int64_t>();
    // Steps are sequential; batch elements run in parallel.
    at::parallel_for(0, B, 1, [&](int64_t b0, int64_t b1) {
      for (int64_t b = b0; b < b1; ++b) fps_batch(p + b * N * 3, N, npoint, o + b * npoint);
    });
  });
  return out;
}

// ---------------------------------------------------------------------------
// ball_query
// ---------------------------------------------------------------------------

// Below these sizes the grid costs more than it saves: scan the points in
// index order and stop at `nsample` (the reference algorithm).
constexpr int64_t kBallGridMinPoints = 512;
constexpr int64_t kBallGridMinCentres = 16;
// Grid cell edge over the radius. Larger cells mean fewer cell cursors per
// query and more candidates per index window; on a 2.5D scene surface
// (`pprnet bench net`, SA1's r = 30 mm over 16384 points, one thread) the
// query took 12.5 ms at 0.5, 8.5 at 1.0, 7.9 at 1.5 and 2.0, 8.5 at 3.0.
constexpr double kBallCellPerRadius = 1.5;

// Squared radius in the op's precision, as the reference kernel computes it.
template <typename T>
T squared_radius(double radius) {
  const T r = static_cast<T>(radius);
  return r * r;
}

// Writes the first `nsample` hits of `found` (count `cnt`) padded as the
// reference does: slots past the count repeat the first hit, or hold 0.
inline void pad_ball(int64_t* out, int64_t cnt, int64_t nsample) {
  const int64_t fill = cnt > 0 ? out[0] : 0;
  for (int64_t k = cnt; k < nsample; ++k) out[k] = fill;
}

template <typename T>
void ball_query_brute(const T* c, const T* xyz, int64_t N, T r2, int64_t nsample, int64_t* out) {
  int64_t cnt = 0;
  for (int64_t j = 0; j < N && cnt < nsample; ++j) {
    const T dx = c[0] - xyz[3 * j], dy = c[1] - xyz[3 * j + 1], dz = c[2] - xyz[3 * j + 2];
    if (dx * dx + dy * dy + dz * dz < r2) out[cnt++] = j;
  }
  pad_ball(out, cnt, nsample);
}

// Grid search that still returns the first `nsample` hits in index order.
// The cells overlapping the ball's bounding cube (cell edge >= 1.5 radius:
// at most 3 x 3 x 3; those whose box lies entirely outside the ball are
// skipped) are walked with one cursor each — each cell lists its points in
// index order — in growing index windows starting at the smallest pending
// index; the hits of a window are sorted, and the walk stops once `nsample`
// hits are found. Only candidates up to the last hit's window are tested.
template <typename T>
void ball_query_grid(const T* c, const SpatialGrid<T>& g, double radius, T r2, int64_t nsample,
                     std::vector<int64_t>& hits, int64_t* out) {
  int64_t cnt = 0;
  constexpr int kMaxCells = 64;  // cell edge >= 1.5 radius: at most 3 x 3 x 3 cells
  int64_t cur[kMaxCells], end[kMaxCells];
  int ncur = 0;
  int64_t lo[3] = {0, 0, 0}, hi[3] = {0, 0, 0};
  const double h = g.cell_size();
  const double margin = 1e-6 * h;
  bool empty = false;
  for (int d = 0; d < 3 && !g.single_cell(); ++d) {
    const double a = g.raw_coord(static_cast<double>(c[d]) - radius - margin, d);
    const double b = g.raw_coord(static_cast<double>(c[d]) + radius + margin, d);
    if (b < 0 || a >= static_cast<double>(g.dim(d))) empty = true;
    lo[d] = a < 0 ? 0 : static_cast<int64_t>(a);
    hi[d] = b >= static_cast<double>(g.dim(d)) ? g.dim(d) - 1 : static_cast<int64_t>(b);
  }
  if (!empty) {
    const double rr = (radius + margin) * (radius + margin);
    // Squared distance from the centre to the slab of cell i along axis d.
    auto gap2 = [&](int d, int64_t i) {
      if (g.single_cell()) return 0.0;
      const double v = static_cast<double>(c[d]);
      const double s0 = g.lo(d) + static_cast<double>(i) * h, s1 = s0 + h;
      const double e = v < s0 ? s0 - v : (v > s1 ? v - s1 : 0.0);
      return e * e;
    };
    for (int64_t ix = lo[0]; ix <= hi[0]; ++ix) {
      const double ex = gap2(0, ix);
      for (int64_t iy = lo[1]; iy <= hi[1]; ++iy) {
        const double exy = ex + gap2(1, iy);
        if (exy > rr) continue;
        for (int64_t iz = lo[2]; iz <= hi[2]; ++iz) {
          if (exy + gap2(2, iz) > rr) continue;
          const int64_t cell = g.cell_id(ix, iy, iz);
          const int64_t b = g.cell_begin(cell), e = g.cell_end(cell);
          if (b < e && ncur < kMaxCells) {
            cur[ncur] = b;
            end[ncur] = e;
            ++ncur;
          }
        }
      }
    }
  }
  const T cx = c[0], cy = c[1], cz = c[2];
  const T* __restrict gx = g.x();
  const T* __restrict gy = g.y();
  const T* __restrict gz = g.z();
  const int64_t* __restrict gi = g.index();
  int64_t window = std::max<int64_t>(8 * nsample, 256);
  while (ncur > 0 && cnt < nsample) {
    int64_t first = std::numeric_limits<int64_t>::max();
    for (int k = 0; k < ncur; ++k) first = std::min(first, gi[cur[k]]);
    const int64_t bound = first + window;
    window *= 2;
    hits.clear();
    for (int k = 0; k < ncur; ++k) {
      int64_t s = cur[k];
      const int64_t e = end[k];
      for (; s < e && gi[s] < bound; ++s) {
        const T dx = cx - gx[s], dy = cy - gy[s], dz = cz - gz[s];
        if (dx * dx + dy * dy + dz * dz < r2) hits.push_back(gi[s]);
      }
      cur[k] = s;
    }
    for (int k = 0; k < ncur;) {  // drop exhausted cells
      if (cur[k] == end[k]) {
        --ncur;
        cur[k] = cur[ncur];
        end[k] = end[ncur];
      } else {
        ++k;
      }
    }
    const int64_t need = nsample - cnt;
    const int64_t take = std::min<int64_t>(need, hits.size());
    if (static_cast<int64_t>(hits.size()) > take) {
      std::nth_element(hits.begin(), hits.begin() + take, hits.end());
    }
    std::sort(hits.begin(), hits.begin() + take);
    for (int64_t k = 0; k < take; ++k) out[cnt++] = hits[k];
  }
  pad_ball(out, cnt, nsample);
}

at::Tensor ball_query_cpu(const at::Tensor& new_xyz_in, const at::Tensor& xyz_in, double radius,
                          int64_t nsample) {
  detail::check_ball_query(new_xyz_in, xyz_in, radius, nsample);
  detail::check_device("ball_query", at::kCPU, {{"new_xyz", &new_xyz_in}, {"xyz", &xyz_in}});
  const int64_t B = xyz_in.size(0), N = xyz_in.size(1), M = new_xyz_in.size(1);
  at::Tensor out = at::empty({B, M, nsample}, xyz_in.options().dtype(at::kLong));
  if (out.numel() == 0) return out;
  if (N == 0) return out.zero_();
  const at::Tensor xyz = xyz_in.contiguous();
  const at::Tensor new_xyz = new_xyz_in.contiguous();
  AT_DISPATCH_FLOATING_TYPES(xyz.scalar_type(), "ball_query_cpu", [&] {
    const scalar_t* p = xyz.data_ptr<scalar_t>();
    const scalar_t* q = new_xyz.data_ptr<scalar_t>();
    int64_t* o = out.data_ptr<int64_t>();
    const scalar_t r2 = squared_radius<scalar_t>(radius);
    const bool use_grid = N >= kBallGridMinPoints && M >= kBallGridMinCentres;
    thread_local SpatialGrid<scalar_t> grid;
    for (int64_t b = 0; b < B; ++b) {
      const scalar_t* pb = p + b * N * 3;
      const scalar_t* qb = q + b * M * 3;
      int64_t* ob = o + b * M * nsample;
      if (use_grid) {
        // Cell edge >= kBallCellPerRadius · radius, at most ~4 cells per point.
        grid.build(pb, N, kBallCellPerRadius * static_cast<double>(static_cast<scalar_t>(radius)), 4 * N + 64);
      }
      const SpatialGrid<scalar_t>& g = grid;
      at::parallel_for(0, M, 16, [&](int64_t m0, int64_t m1) {
        thread_local std::vector<int64_t> hits;
        for (int64_t m = m0; m < m1; ++m) {
          if (use_grid) {
            ball_query_grid(qb + 3 * m, g, static_cast<double>(static_cast<scalar_t>(radius)), r2,
                            nsample, hits, ob + m * nsample);
          } else {
            ball_query_brute(qb + 3 * m, pb, N, r2, nsample, ob + m * nsample);
          }
        }
      });
    }
  });
  return out;
}

// ---------------------------------------------------------------------------
// three_nn
// ---------------------------------------------------------------------------

constexpr int64_t kNnGridMinKnown = 128;

// The three best (distance, index) pairs, ordered lexicographically, so that
// equal distances keep the lower index — as a scan in index order with strict
// '<' does (the reference kernel).
template <typename T>
struct Best3 {
  T d[3] = {std::numeric_limits<T>::infinity(), std::numeric_limits<T>::infinity(),
            std::numeric_limits<T>::infinity()};
  int64_t i[3] = {std::numeric_limits<int64_t>::max(), std::numeric_limits<int64_t>::max(),
                  std::numeric_limits<int64_t>::max()};
  static bool less(T da, int64_t ia, T db, int64_t ib) { return da < db || (da == db && ia < ib); }
  void offer(T dv, int64_t iv) {
    if (!less(dv, iv, d[2], i[2])) return;
    if (less(dv, iv, d[1], i[1])) {
      d[2] = d[1], i[2] = i[1];
      if (less(dv, iv, d[0], i[0])) {
        d[1] = d[0], i[1] = i[0];
        d[0] = dv, i[0] = iv;
      } else {
        d[1] = dv, i[1] = iv;
      }
    } else {
      d[2] = dv, i[2] = iv;
    }
  }
};

template <typename T>
void three_nn_brute(const T* u, const T* known, int64_t m, Best3<T>& best) {
  for (int64_t j = 0; j < m; ++j) {
    const T dx = u[0] - known[3 * j], dy = u[1] - known[3 * j + 1], dz = u[2] - known[3 * j + 2];
    best.offer(dx * dx + dy * dy + dz * dz, j);
  }
}

// Ring search on the grid: visit the cells at Chebyshev distance 0, 1, 2, ...
// from the query's cell until the third-best distance is below the distance
// to any cell not yet visited.
template <typename T>
void three_nn_grid(const T* u, const SpatialGrid<T>& g, Best3<T>& best) {
  const T ux = u[0], uy = u[1], uz = u[2];
  const T* __restrict gx = g.x();
  const T* __restrict gy = g.y();
  const T* __restrict gz = g.z();
  const int64_t* __restrict gi = g.index();
  int64_t c[3];
  for (int d = 0; d < 3; ++d) c[d] = g.coord(static_cast<double>(u[d]), d);
  const double h = g.cell_size();
  // Relative slack on the stopping test, for rounding of the T distances.
  const double slack = std::is_same<T, float>::value ? 1e-5 : 1e-12;
  auto scan = [&](int64_t b, int64_t e) {
    for (int64_t s = b; s < e; ++s) {
      const T dx = ux - gx[s], dy = uy - gy[s], dz = uz - gz[s];
      best.offer(dx * dx + dy * dy + dz * dz, gi[s]);
    }
  };
  for (int64_t k = 0;; ++k) {
    int64_t lo[3], hi[3];
    bool covers_all = true;
    double bound = std::numeric_limits<double>::infinity();
    for (int d = 0; d < 3; ++d) {
      lo[d] = std::max<int64_t>(0, c[d] - k);
      hi[d] = std::min<int64_t>(g.dim(d) - 1, c[d] + k);
      if (c[d] - k > 0) {
        covers_all = false;
        bound = std::min(bound, static_cast<double>(u[d]) - (g.lo(d) + (c[d] - k) * h));
      }
      if (c[d] + k < g.dim(d) - 1) {
        covers_all = false;
        bound = std::min(bound, (g.lo(d) + (c[d] + k + 1) * h) - static_cast<double>(u[d]));
      }
    }
    // Cells of ring k: those with max(|ix-cx|, |iy-cy|, |iz-cz|) == k.
    for (int64_t ix = lo[0]; ix <= hi[0]; ++ix) {
      const bool xedge = std::abs(ix - c[0]) == k;
      for (int64_t iy = lo[1]; iy <= hi[1]; ++iy) {
        const bool edge = xedge || std::abs(iy - c[1]) == k;
        if (edge) {
          scan(g.span_begin(ix, iy, lo[2]), g.span_end(ix, iy, hi[2]));
        } else {
          if (c[2] - k >= 0) scan(g.span_begin(ix, iy, c[2] - k), g.span_end(ix, iy, c[2] - k));
          if (k > 0 && c[2] + k < g.dim(2)) {
            scan(g.span_begin(ix, iy, c[2] + k), g.span_end(ix, iy, c[2] + k));
          }
        }
      }
    }
    if (covers_all) break;
    if (best.i[2] != std::numeric_limits<int64_t>::max() && bound > 0 &&
        static_cast<double>(best.d[2]) < bound * bound * (1 - slack)) {
      break;
    }
  }
}

std::tuple<at::Tensor, at::Tensor> three_nn_cpu(const at::Tensor& unknown_in,
                                                const at::Tensor& known_in) {
  detail::check_three_nn(unknown_in, known_in);
  detail::check_device("three_nn", at::kCPU, {{"unknown", &unknown_in}, {"known", &known_in}});
  const int64_t B = unknown_in.size(0), n = unknown_in.size(1), m = known_in.size(1);
  at::Tensor dist = at::empty({B, n, 3}, unknown_in.options());
  at::Tensor idx = at::empty({B, n, 3}, unknown_in.options().dtype(at::kLong));
  if (dist.numel() == 0) return {dist, idx};
  const at::Tensor unknown = unknown_in.contiguous();
  const at::Tensor known = known_in.contiguous();
  AT_DISPATCH_FLOATING_TYPES(unknown.scalar_type(), "three_nn_cpu", [&] {
    const scalar_t* u = unknown.data_ptr<scalar_t>();
    const scalar_t* k = known.data_ptr<scalar_t>();
    scalar_t* od = dist.data_ptr<scalar_t>();
    int64_t* oi = idx.data_ptr<int64_t>();
    const bool use_grid = m >= kNnGridMinKnown && n >= 64;
    thread_local SpatialGrid<scalar_t> grid;
    for (int64_t b = 0; b < B; ++b) {
      const scalar_t* kb = k + b * m * 3;
      const scalar_t* ub = u + b * n * 3;
      if (use_grid) {
        // About one cell per known point over the bounding box.
        double lo[3] = {1e300, 1e300, 1e300}, hi[3] = {-1e300, -1e300, -1e300};
        for (int64_t j = 0; j < m; ++j) {
          for (int d = 0; d < 3; ++d) {
            lo[d] = std::min(lo[d], static_cast<double>(kb[3 * j + d]));
            hi[d] = std::max(hi[d], static_cast<double>(kb[3 * j + d]));
          }
        }
        const double ext = std::max({hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2], 1e-30});
        double vol = 1;
        for (int d = 0; d < 3; ++d) vol *= std::max(hi[d] - lo[d], ext * 1e-3);
        const double cell = std::isfinite(vol) ? std::cbrt(vol / static_cast<double>(m)) : 1.0;
        grid.build(kb, m, cell, 2 * m + 64);
      }
      const SpatialGrid<scalar_t>& g = grid;
      at::parallel_for(0, n, 64, [&](int64_t i0, int64_t i1) {
        for (int64_t i = i0; i < i1; ++i) {
          Best3<scalar_t> best;
          if (use_grid && !g.single_cell()) {
            three_nn_grid(ub + 3 * i, g, best);
          } else {
            three_nn_brute(ub + 3 * i, kb, m, best);
          }
          for (int t = 0; t < 3; ++t) {
            od[(b * n + i) * 3 + t] = best.d[t];
            oi[(b * n + i) * 3 + t] = best.i[t];
          }
        }
      });
    }
  });
  return {dist, idx};
}

}  // namespace

TORCH_LIBRARY_IMPL(pprnet, CPU, m) {
  m.impl("furthest_point_sample", TORCH_FN(furthest_point_sample_cpu));
  m.impl("ball_query", TORCH_FN(ball_query_cpu));
  m.impl("three_nn", TORCH_FN(three_nn_cpu));
}

}  // namespace pprnet::ops::cpu
