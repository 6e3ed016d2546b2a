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
#include <limits>
#include <vector>

#include "pprnet/ops/checks.h"
#include "pprnet/ops/cpu/spatial_grid.h"

namespace pprnet::ops::cpu {
namespace {

// ---------------------------------------------------------------------------
// furthest_point_sample
// ---------------------------------------------------------------------------

// Points per block of the running argmax: each step updates the min-distance
// buffer block by block (vectorised), keeps each block's maximum, and only
// rescans the winning block to find its first index.
constexpr int64_t kFpsBlock = 256;

struct FpsBuffers {
  std::vector<float> xf, yf, zf, df;
  std::vector<double> xd, yd, zd, dd;
  std::vector<double> block_max;
  std::vector<float> block_maxf;
  void get(std::vector<float>*& x, std::vector<float>*& y, std::vector<float>*& z,
           std::vector<float>*& d, std::vector<float>*& bm) {
    x = &xf, y = &yf, z = &zf, d = &df, bm = &block_maxf;
  }
  void get(std::vector<double>*& x, std::vector<double>*& y, std::vector<double>*& z,
           std::vector<double>*& d, std::vector<double>*& bm) {
    x = &xd, y = &yd, z = &zd, d = &dd, bm = &block_max;
  }
};

#if defined(__GNUC__)
#define PPRNET_ALWAYS_INLINE __attribute__((always_inline))
#else
#define PPRNET_ALWAYS_INLINE
#endif

template <typename T>
PPRNET_ALWAYS_INLINE inline void fps_batch_impl(const T* xyz, int64_t n, int64_t npoint,
                                                int64_t* out) {
  thread_local FpsBuffers buffers;
  std::vector<T>*xv, *yv, *zv, *dv, *bv;
  buffers.get(xv, yv, zv, dv, bv);
  xv->resize(n), yv->resize(n), zv->resize(n), dv->resize(n);
  const int64_t nblocks = (n + kFpsBlock - 1) / kFpsBlock;
  bv->resize(nblocks);
  T* __restrict x = xv->data();
  T* __restrict y = yv->data();
  T* __restrict z = zv->data();
  T* __restrict dist = dv->data();
  T* __restrict bmax = bv->data();
  for (int64_t i = 0; i < n; ++i) {
    x[i] = xyz[3 * i];
    y[i] = xyz[3 * i + 1];
    z[i] = xyz[3 * i + 2];
    dist[i] = std::numeric_limits<T>::max();
  }
  int64_t last = 0;
  out[0] = 0;
  for (int64_t s = 1; s < npoint; ++s) {
    const T px = x[last], py = y[last], pz = z[last];
    for (int64_t b = 0; b < nblocks; ++b) {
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
    for (int64_t b = 1; b < nblocks; ++b) {
      if (bmax[b] > bmax[bb]) bb = b;
    }
    const T target = bmax[bb];
    int64_t pick = bb * kFpsBlock;
    const int64_t i1 = std::min(n, pick + kFpsBlock);
    for (int64_t i = pick; i < i1; ++i) {
      if (dist[i] == target) {
        pick = i;
        break;
      }
    }
    last = pick;
    out[s] = pick;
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
