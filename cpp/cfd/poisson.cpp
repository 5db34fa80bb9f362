// SPDX-License-Identifier: GPL-3.0-or-later
// Multigrid-preconditioned conjugate gradients for the pressure equation (see poisson.hpp).
#include "cfd/poisson.hpp"
#include "cfd/lanes.hpp"

#include <omp.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <atomic>
#include <stdexcept>
#include <thread>
#include <type_traits>

namespace powderstream::cfd {

namespace {

inline bool big(const Level& L) {
  return static_cast<long>(L.nx) * L.ny * L.nz > kOmpMinCells;
}

// One partial sum per row (j,k) of a level, the rows split among the threads; the row sums are
// then added in row order (sum_in_order, lanes.hpp), so the result does not depend on the
// thread count. The slots are reused between calls (a solve makes several reductions).
inline std::vector<double>& row_slots(std::size_t n) {
  thread_local std::vector<double> slots;
  if (slots.size() < n) slots.resize(n);
  return slots;
}

template <class F>
double reduce_rows(const Level& L, F&& row_sum) {
  const long rows = static_cast<long>(L.ny) * L.nz;
  double* part = row_slots(rows).data();
#pragma omp parallel for schedule(static) if (big(L))
  for (long r = 0; r < rows; ++r) part[r] = row_sum(static_cast<int>(r % L.ny), static_cast<int>(r / L.ny));
  return sum_in_order(part, rows);
}

}  // namespace

void Poisson::setup(int nx, int ny, int nz, const bool periodic[3], std::vector<double> cx,
                    std::vector<double> cy, std::vector<double> cz,
                    const std::vector<double>& extra, const std::vector<std::uint8_t>& solid) {
  lv_.clear();
  Level f;
  f.nx = nx;
  f.ny = ny;
  f.nz = nz;
  f.sy = nx + 2;
  f.sz = static_cast<long>(nx + 2) * (ny + 2);
  f.size = static_cast<std::size_t>(f.sz) * (nz + 2);
  for (int d = 0; d < 3; ++d) f.per[d] = periodic[d];
  f.cx = std::move(cx);
  f.cy = std::move(cy);
  f.cz = std::move(cz);
  if (f.cx.size() != f.size || f.cy.size() != f.size || f.cz.size() != f.size ||
      extra.size() != f.size || solid.size() != f.size)
    throw std::invalid_argument("Poisson::setup: array sizes do not match the grid");
  f.diag.assign(f.size, 0.0);
  fluid_.assign(f.size, 0);
  nfluid_ = 0;
  bool any_dirichlet = false;
  for (int k = 0; k < nz; ++k)
    for (int j = 0; j < ny; ++j)
      for (int i = 0; i < nx; ++i) {
        const long P = f.index(i, j, k);
        double d = f.cx[P] + f.cx[P + 1] + f.cy[P] + f.cy[P + f.sy] + f.cz[P] + f.cz[P + f.sz] +
                   extra[P];
        if (extra[P] > 0.0) any_dirichlet = true;
        if (solid[P] || d == 0.0) {
          d = 1.0;
        } else {
          fluid_[P] = 1;
          ++nfluid_;
        }
        f.diag[P] = d;
      }
  singular_ = !any_dirichlet;
  std::vector<double> ext = extra;
  lv_.push_back(std::move(f));

  // Coarser levels.
  while (true) {
    Level& F = lv_.back();
    const long cells = static_cast<long>(F.nx) * F.ny * F.nz;
    int rat[3] = {F.nx >= 2 ? 2 : 1, F.ny >= 2 ? 2 : 1, F.nz >= 2 ? 2 : 1};
    if (cells <= 2 || (rat[0] == 1 && rat[1] == 1 && rat[2] == 1)) break;
    for (int d = 0; d < 3; ++d) F.ratio[d] = rat[d];
    Level C;
    C.nx = (F.nx + rat[0] - 1) / rat[0];
    C.ny = (F.ny + rat[1] - 1) / rat[1];
    C.nz = (F.nz + rat[2] - 1) / rat[2];
    const int cn[3] = {C.nx, C.ny, C.nz};
    // A periodic axis stays periodic only with an even count (red-black colouring across the
    // seam); otherwise the coarse level drops that coupling, still SPD, only a weaker
    // preconditioner.
    for (int d = 0; d < 3; ++d) C.per[d] = F.per[d] && (cn[d] % 2 == 0) && cn[d] > 1;
    C.sy = C.nx + 2;
    C.sz = static_cast<long>(C.nx + 2) * (C.ny + 2);
    C.size = static_cast<std::size_t>(C.sz) * (C.nz + 2);
    C.cx.assign(C.size, 0.0);
    C.cy.assign(C.size, 0.0);
    C.cz.assign(C.size, 0.0);
    std::vector<double> cext(C.size, 0.0);
    const int maxr = std::max({rat[0], rat[1], rat[2]});
    // Faces including the east/north/top boundary face slot (index n of the coarse level).
    for (int K = 0; K <= C.nz; ++K)
      for (int J = 0; J <= C.ny; ++J)
        for (int I = 0; I <= C.nx; ++I) {
          const long Pc = C.index(I, J, K);
          // x-face at coarse I -> fine face I*rx, summed over the children in y, z.
          if (J < C.ny && K < C.nz) {
            const int i = std::min(I * rat[0], F.nx);
            double s = 0.0;
            for (int k = K * rat[2]; k < std::min((K + 1) * rat[2], F.nz); ++k)
              for (int j = J * rat[1]; j < std::min((J + 1) * rat[1], F.ny); ++j)
                s += F.cx[F.index(i, j, k)];
            C.cx[Pc] = s / rat[0];
          }
          if (I < C.nx && K < C.nz) {
            const int j = std::min(J * rat[1], F.ny);
            double s = 0.0;
            for (int k = K * rat[2]; k < std::min((K + 1) * rat[2], F.nz); ++k)
              for (int i = I * rat[0]; i < std::min((I + 1) * rat[0], F.nx); ++i)
                s += F.cy[F.index(i, j, k)];
            C.cy[Pc] = s / rat[1];
          }
          if (I < C.nx && J < C.ny) {
            const int k = std::min(K * rat[2], F.nz);
            double s = 0.0;
            for (int j = J * rat[1]; j < std::min((J + 1) * rat[1], F.ny); ++j)
              for (int i = I * rat[0]; i < std::min((I + 1) * rat[0], F.nx); ++i)
                s += F.cz[F.index(i, j, k)];
            C.cz[Pc] = s / rat[2];
          }
          if (I < C.nx && J < C.ny && K < C.nz) {
            double s = 0.0;
            for (int k = K * rat[2]; k < std::min((K + 1) * rat[2], F.nz); ++k)
              for (int j = J * rat[1]; j < std::min((J + 1) * rat[1], F.ny); ++j)
                for (int i = I * rat[0]; i < std::min((I + 1) * rat[0], F.nx); ++i)
                  s += ext[F.index(i, j, k)];
            cext[Pc] = s / maxr;
          }
        }
    // Periodic seams that were dropped, and non-periodic boundary faces: no coupling.
    const bool dropx = !C.per[0], dropy = !C.per[1], dropz = !C.per[2];
    for (int K = 0; K < C.nz; ++K)
      for (int J = 0; J < C.ny; ++J) {
        if (dropx) C.cx[C.index(0, J, K)] = C.cx[C.index(C.nx, J, K)] = 0.0;
      }
    for (int K = 0; K < C.nz; ++K)
      for (int I = 0; I < C.nx; ++I) {
        if (dropy) C.cy[C.index(I, 0, K)] = C.cy[C.index(I, C.ny, K)] = 0.0;
      }
    for (int J = 0; J < C.ny; ++J)
      for (int I = 0; I < C.nx; ++I) {
        if (dropz) C.cz[C.index(I, J, 0)] = C.cz[C.index(I, J, C.nz)] = 0.0;
      }
    // An axis of one cell has no coupling along it.
    C.diag.assign(C.size, 1.0);
    std::vector<std::uint8_t> dead(C.size, 1);  // padding counts as dead (never a source)
    for (int K = 0; K < C.nz; ++K)
      for (int J = 0; J < C.ny; ++J)
        for (int I = 0; I < C.nx; ++I) {
          const long P = C.index(I, J, K);
          const double d = C.cx[P] + C.cx[P + 1] + C.cy[P] + C.cy[P + C.sy] + C.cz[P] +
                           C.cz[P + C.sz] + cext[P];
          C.diag[P] = d > 0.0 ? d : 1.0;
          dead[P] = d > 0.0 ? 0 : 1;
        }
    // Extension lists (see Level::ext_cell), in index order (deterministic).
    C.ext_ptr.assign(1, 0);
    for (int K = 0; K < C.nz; ++K)
      for (int J = 0; J < C.ny; ++J)
        for (int I = 0; I < C.nx; ++I) {
          const long P = C.index(I, J, K);
          if (!dead[P]) continue;
          std::vector<long> src;
          for (int pass = 0; pass < 2 && src.empty(); ++pass)
            for (int dk = -1; dk <= 1; ++dk)
              for (int dj = -1; dj <= 1; ++dj)
                for (int di = -1; di <= 1; ++di) {
                  const int m = std::abs(di) + std::abs(dj) + std::abs(dk);
                  if (m == 0 || (pass == 0 && m != 1)) continue;
                  const int a = I + di, bb = J + dj, c = K + dk;
                  if (a < 0 || a >= C.nx || bb < 0 || bb >= C.ny || c < 0 || c >= C.nz) continue;
                  const long Q = C.index(a, bb, c);
                  if (!dead[Q]) src.push_back(Q);
                }
          if (src.empty()) continue;
          C.ext_cell.push_back(P);
          C.ext_w.push_back(1.0f / static_cast<float>(src.size()));
          C.ext_src.insert(C.ext_src.end(), src.begin(), src.end());
          C.ext_ptr.push_back(static_cast<int>(C.ext_src.size()));
        }
    // Interpolation tables of the fine level F from C (see Level::pidx).
    {
      const int fn[3] = {F.nx, F.ny, F.nz};
      for (int d = 0; d < 3; ++d) {
        F.pidx[d].assign(2 * fn[d], 0);
        F.pw[d].assign(2 * fn[d], 0.0);
        F.rinv[d].assign(cn[d], {});
        for (int i = 0; i < fn[d]; ++i) {
          const int I = i / rat[d];
          int In = I;
          double w0 = 1.0, w1 = 0.0;
          if (rat[d] == 2) {
            In = (i % 2 == 0) ? I - 1 : I + 1;
            w0 = 0.75;
            w1 = 0.25;
            if (In < 0 || In >= cn[d]) {
              if (C.per[d]) In = (In + cn[d]) % cn[d];
              else In = I;
            }
            // An odd last coarse cell has a single child: it is the centre, no neighbour.
            if (i == fn[d] - 1 && fn[d] % 2 == 1) {
              In = I;
            }
          }
          F.pidx[d][2 * i] = I;
          F.pidx[d][2 * i + 1] = In;
          F.pw[d][2 * i] = w0;
          F.pw[d][2 * i + 1] = w1;
          F.rinv[d][I].push_back({i, w0});
          if (w1 != 0.0) F.rinv[d][In].push_back({i, w1});
        }
      }
    }
    ext = std::move(cext);
    lv_.push_back(std::move(C));
  }
  // Coarsest level: enough symmetric sweeps to act as an approximate solve.
  const Level& Lc = lv_.back();
  const int nmax = std::max({Lc.nx, Lc.ny, Lc.nz});
  coarse_sweeps_ = std::clamp(nmax * nmax, 4, 64);
  // Compressed restriction rows, single-precision copies and work arrays of every level.
  for (std::size_t l = 0; l < lv_.size(); ++l) {
    Level& L = lv_[l];
    if (l + 1 < lv_.size()) {
      const Level& C = lv_[l + 1];
      const int cn[3] = {C.nx, C.ny, C.nz};
      for (int d = 0; d < 3; ++d) {
        L.rptr[d].assign(1, 0);
        L.ridx[d].clear();
        L.rw[d].clear();
        for (int I = 0; I < cn[d]; ++I) {
          for (const auto& [i, w] : L.rinv[d][I]) {
            L.ridx[d].push_back(i);
            L.rw[d].push_back(static_cast<float>(w));
          }
          L.rptr[d].push_back(static_cast<int>(L.ridx[d].size()));
        }
      }
      {  // the interior run of x-rows of the pattern 2I-1 .. 2I+2, 1/4 3/4 3/4 1/4 (see Level)
        auto regular = [&](int I) {
          const int q0 = L.rptr[0][I];
          if (L.rptr[0][I + 1] - q0 != 4) return false;
          const float w[4] = {0.25f, 0.75f, 0.75f, 0.25f};
          for (int m = 0; m < 4; ++m)
            if (L.ridx[0][q0 + m] != 2 * I - 1 + m || L.rw[0][q0 + m] != w[m]) return false;
          return true;
        };
        L.rx0 = L.rx1 = 0;
        int I = 0;
        while (I < cn[0] && !regular(I)) ++I;
        L.rx0 = I;
        while (I < cn[0] && regular(I)) ++I;
        L.rx1 = I;
      }
      L.tmp1.assign(static_cast<std::size_t>(L.nz) * L.ny * C.nx, 0.0f);
      L.tmp2.assign(static_cast<std::size_t>(L.nz) * C.ny * C.nx, 0.0f);
    }
    for (int d = 0; d < 3; ++d) L.fpw[d].assign(L.pw[d].begin(), L.pw[d].end());
    L.fcx.assign(L.cx.begin(), L.cx.end());
    L.fcy.assign(L.cy.begin(), L.cy.end());
    L.fcz.assign(L.cz.begin(), L.cz.end());
    L.fdiag.assign(L.size, 1.0f);
    L.finv.assign(L.size, 1.0f);
    for (std::size_t P = 0; P < L.size; ++P) {
      L.fdiag[P] = static_cast<float>(L.diag[P]);
      L.finv[P] = static_cast<float>(1.0 / L.diag[P]);
    }
    L.x.assign(L.size, 0.0f);
    L.b.assign(L.size, 0.0f);
    L.r.assign(L.size, 0.0f);
    if (l > 0) {  // the double coefficients of coarse levels were needed only for the setup
      std::vector<double>().swap(L.cx);
      std::vector<double>().swap(L.cy);
      std::vector<double>().swap(L.cz);
      std::vector<double>().swap(L.diag);
    }
  }
  fmask_.assign(fluid_.begin(), fluid_.end());
  cg_r_.assign(lv_[0].size, 0.0);
  cg_d_.assign(lv_[0].size, 0.0);
  cg_q_.assign(lv_[0].size, 0.0);
  // A rebuild (new dt) keeps the accumulated profile; only the per-level slots follow the levels.
  times.level.resize(lv_.size(), 0.0);
}

void Poisson::reset_times() {
  times = PoissonTimes();
  times.level.assign(lv_.size(), 0.0);
}

std::size_t Poisson::bytes() const {
  std::size_t s = 0;
  for (const auto& L : lv_)
    s += sizeof(double) * (L.cx.size() + L.cy.size() + L.cz.size() + L.diag.size()) +
         sizeof(float) * (L.fcx.size() + L.fcy.size() + L.fcz.size() + L.fdiag.size() +
                          L.finv.size() + L.x.size() + L.b.size() + L.r.size() + L.tmp1.size() +
                          L.tmp2.size());
  s += sizeof(double) * (cg_r_.size() + cg_d_.size() + cg_q_.size()) + fluid_.size() +
       sizeof(float) * fmask_.size();
  return s;
}

namespace {
template <class T>
void fill_periodic_impl(const Level& L, T* a) {
  if (L.per[0]) {
#pragma omp parallel for schedule(static) if (big(L))
    for (int k = -1; k <= L.nz; ++k)
      for (int j = -1; j <= L.ny; ++j) {
        a[L.index(-1, j, k)] = a[L.index(L.nx - 1, j, k)];
        a[L.index(L.nx, j, k)] = a[L.index(0, j, k)];
      }
  }
  if (L.per[1]) {
#pragma omp parallel for schedule(static) if (big(L))
    for (int k = -1; k <= L.nz; ++k)
      for (int i = -1; i <= L.nx; ++i) {
        a[L.index(i, -1, k)] = a[L.index(i, L.ny - 1, k)];
        a[L.index(i, L.ny, k)] = a[L.index(i, 0, k)];
      }
  }
  if (L.per[2]) {
#pragma omp parallel for schedule(static) if (big(L))
    for (int j = -1; j <= L.ny; ++j)
      for (int i = -1; i <= L.nx; ++i) {
        a[L.index(i, j, -1)] = a[L.index(i, j, L.nz - 1)];
        a[L.index(i, j, L.nz)] = a[L.index(i, j, 0)];
      }
  }
}

inline double now() { return cpu_now(); }

// One red-black Gauss-Seidel half-sweep of the row starting at padded index P0: the cells with
// (i + par) even are updated; an updated cell reads only cells of the other colour, which this
// half-sweep does not change, so the order within the row is free (the result equals the
// cell-by-cell sweep). MODE 0: Gauss-Seidel (the coarsest level); 1: over-relaxed where the old
// value is 0 (no load of it); 2: over-relaxed (SOR), see Poisson::omega_.
// The Gauss-Seidel value of cell P, (b + sum of the neighbours' couplings) / diag: the one
// expression of both forms of the half-sweep below.
inline __attribute__((always_inline)) float gs_value(
    const float* __restrict x, const float* __restrict b, const float* __restrict cx,
    const float* __restrict cy, const float* __restrict cz, const float* __restrict id, long P,
    long sy, long sz) {
  return (b[P] + cx[P] * x[P - 1] + cx[P + 1] * x[P + 1] + cy[P] * x[P - sy] +
          cy[P + sy] * x[P + sy] + cz[P] * x[P - sz] + cz[P + sz] * x[P + sz]) *
         id[P];
}

template <int MODE>
inline float gs_update(float g, float old, float omega) {
  if constexpr (MODE == 0)
    return g;
  else if constexpr (MODE == 1)
    return omega * g;
  else
    return omega * g + (1.0f - omega) * old;
}

#if defined(__AVX2__) && !defined(__AVX512F__)
// AVX2: every cell of a chunk of the row is computed with contiguous loads into a buffer, then
// the cells of the colour are blended into x: twice the arithmetic, but no de-interleaving and
// no stride-2 store, which AVX2 has only as one extract per element (the V-cycle ran 1.3x as
// fast so: benchmarks/cfd/results/kernels_simd_avx2_halfsweep.md). The buffer is needed:
// blended in place, each vector's load of x[P - 1] would wait for the store before it (a
// store-forwarding stall, 6x slower). The same arithmetic per updated cell, so the same bits.
template <int MODE>
inline void gs_row(float* __restrict x, const float* __restrict b, const float* __restrict cx,
                   const float* __restrict cy, const float* __restrict cz,
                   const float* __restrict id, long P0, int nx, long sy, long sz, int par,
                   float omega) {
  constexpr int kChunk = 512;
  float g[kChunk];
  for (int c0 = 0; c0 < nx; c0 += kChunk) {
    const int n = nx - c0 < kChunk ? nx - c0 : kChunk;
    const long Q = P0 + c0;
#pragma omp simd
    for (int i = 0; i < n; ++i) g[i] = gs_value(x, b, cx, cy, cz, id, Q + i, sy, sz);
    float* __restrict xr = x + Q;
    const int pc = (par + c0) & 1;
#pragma omp simd
    for (int i = 0; i < n; ++i)
      xr[i] = blend((i & 1) == pc, gs_update<MODE>(g[i], xr[i], omega), xr[i]);
  }
}
#else
// The cells i = par, par + 2, ... as a stride-2 loop. On SSE2 it is the faster form (the blends
// there are plain selects); NEON (ld2/st2) and AVX-512 (two-source permutes) de-interleave
// without one extract per element, and the other form was not measured there.
template <int MODE>
inline void gs_row(float* __restrict x, const float* __restrict b, const float* __restrict cx,
                   const float* __restrict cy, const float* __restrict cz,
                   const float* __restrict id, long P0, int nx, long sy, long sz, int par,
                   float omega) {
  const long Q = P0 + par;
  const int m = (nx - par + 1) / 2;
#pragma omp simd
  for (int q = 0; q < m; ++q) {
    const long P = Q + 2 * q;
    x[P] = gs_update<MODE>(gs_value(x, b, cx, cy, cz, id, P, sy, sz), x[P], omega);
  }
}
#endif

// r = b - A x over one row (single precision, the V-cycle's residual).
inline void residual_row(const float* __restrict x, const float* __restrict b,
                         const float* __restrict cx, const float* __restrict cy,
                         const float* __restrict cz, const float* __restrict dg,
                         float* __restrict r, long P0, int nx, long sy, long sz) {
#pragma omp simd
  for (int i = 0; i < nx; ++i) {
    const long P = P0 + i;
    r[P] = b[P] - (dg[P] * x[P] - (cx[P] * x[P - 1] + cx[P + 1] * x[P + 1] + cy[P] * x[P - sy] +
                                   cy[P + sy] * x[P + sy] + cz[P] * x[P - sz] +
                                   cz[P + sz] * x[P + sz]));
  }
}

// A pass over the z-planes of a level applying the stages 0..n-1 as a wavefront: at step t
// stage s works on plane t - s (rows split statically among the threads, the same split on
// every plane, one barrier per step). Stage s on plane k needs stage s-1 finished on planes
// k-1..k+1 (done at earlier steps, or this step on k+1 by the same thread, rows coupled along
// z being the same rows) and stage s+1 not yet started on them (it reaches plane k+1 only at
// a later step); the neighbours in y within the plane were finished at the previous step.
// So the result is exactly that of the stages run one after the other over the whole level.
// A periodic axis (ghost copies between stages): the stages run one after the other.
// Fused over all rows on one thread, and on several only with dedicated_cores(): with several
// threads this wavefront needs a barrier per plane, which on a shared, oversubscribed machine
// costs a scheduler time slice whenever the partner thread is descheduled. Otherwise several
// threads run wavefront_slabs (a wavefront per slab of planes), or, with a periodic axis or too
// few planes, the stages one after the other (one barrier per stage). The same arithmetic in
// each, hence the same bits.
inline bool fuse_planes(const Level& L) {
  return !(L.per[0] || L.per[1] || L.per[2]) &&
         (!big(L) || omp_get_max_threads() == 1 || dedicated_cores());
}

// Wait until a partner thread's published progress reaches s (acquire). Spins briefly, then
// yields the core: on a shared machine the partner may be descheduled.
inline void wait_for(const std::atomic<int>& a, int s) {
  for (int spin = 0; a.load(std::memory_order_acquire) < s; ++spin)
    if (spin > 256) std::this_thread::yield();
}

// The wavefront on several threads without a barrier per plane: the z-planes are split into
// one slab per thread, and each thread runs the wavefront of the stages over its own slab,
// even threads from their lowest plane up, odd threads from their highest plane down. So two
// neighbouring slabs meet at planes that both threads reach at the same time, at the start or
// at the end of their sweeps. Stage s on a slab's boundary plane needs stage s - 1 on the
// partner's facing plane (the only cross-slab dependency of the stages; the anti-dependency,
// stage s + 1 there not yet done, follows from the same rule seen from the partner): each
// thread publishes how many stages it has completed on its two boundary planes and waits for
// the partner's count at most once per stage and boundary, i.e. as often as the stages run
// one after the other would wait at their barriers, but with the fused pass's single trip
// through memory. Every stage sees the values the stages run one after the other would see,
// so the result is the same bits on any thread count.
// Whether a level runs wavefront_slabs: several threads, a level above the threading threshold
// with no periodic axis (ghost copies between stages), and at least two planes per slab.
inline bool slabs(const Level& L) {
  const int nt = omp_get_max_threads();
  return big(L) && nt > 1 && !(L.per[0] || L.per[1] || L.per[2]) && L.nz >= 2 * nt;
}

template <class Stage>
void wavefront_slabs(Level& L, int nstages, Stage&& stage) {
  const int nt = std::min(omp_get_max_threads(), L.nz);
  std::vector<std::atomic<int>> lo(nt), hi(nt);  // stages completed on each slab's low/high plane
  for (int t = 0; t < nt; ++t) {
    lo[t].store(0, std::memory_order_relaxed);
    hi[t].store(0, std::memory_order_relaxed);
  }
#pragma omp parallel num_threads(nt)
  {
    const int t = omp_get_thread_num(), tn = omp_get_num_threads();
    if (tn == nt) {  // always, unless the runtime gave fewer threads (then: one after the other)
      const int k0 = L.nz * t / tn, k1 = L.nz * (t + 1) / tn, m = k1 - k0;
      const bool up = (t & 1) == 0;
      for (int st = 0; st < m + nstages - 1; ++st)
        for (int s = 0; s < nstages; ++s) {
          const int q = st - s;
          if (q < 0 || q >= m) continue;
          const int k = up ? k0 + q : k1 - 1 - q;
          if (k == k0 && t > 0) wait_for(hi[t - 1], s);
          if (k == k1 - 1 && t + 1 < tn) wait_for(lo[t + 1], s);
          stage(s, k, 0, L.ny);
          if (k == k0) lo[t].store(s + 1, std::memory_order_release);
          if (k == k1 - 1) hi[t].store(s + 1, std::memory_order_release);
        }
    } else if (t == 0) {
      for (int s = 0; s < nstages; ++s)
        for (int k = 0; k < L.nz; ++k) stage(s, k, 0, L.ny);
    }
  }
}

template <class Stage>
void wavefront(Level& L, int nstages, bool stage_fill, Stage&& stage,
               void (*fill)(const Level&, float*)) {
  if (slabs(L) && !dedicated_cores()) {
    wavefront_slabs(L, nstages, stage);
    return;
  }
  if (!fuse_planes(L)) {
    for (int s = 0; s < nstages; ++s) {
#pragma omp parallel if (big(L))
      {
        const int t = omp_get_thread_num(), tn = omp_get_num_threads();
        const int j0 = L.ny * t / tn, j1 = L.ny * (t + 1) / tn;
        for (int k = 0; k < L.nz; ++k) stage(s, k, j0, j1);
      }
      if (stage_fill) fill(L, L.x.data());
    }
    return;
  }
  const int steps = L.nz + nstages - 1;
#pragma omp parallel if (big(L))
  {
    const int t = omp_get_thread_num(), tn = omp_get_num_threads();
    const int j0 = L.ny * t / tn, j1 = L.ny * (t + 1) / tn;
    for (int st = 0; st < steps; ++st) {
      for (int s = 0; s < nstages; ++s) {
        const int k = st - s;
        if (k >= 0 && k < L.nz) stage(s, k, j0, j1);
      }
#pragma omp barrier
    }
  }
}

void fill_f(const Level& L, float* a) { fill_periodic_impl(L, a); }

}  // namespace

void Poisson::fill_periodic(int l, std::vector<double>& x) { fill_periodic_impl(lv_[l], x.data()); }
void Poisson::fill_periodic_f(int l, std::vector<float>& x) { fill_periodic_impl(lv_[l], x.data()); }

void Poisson::apply(int l, std::vector<double>& xv, std::vector<double>& yv) {
  fill_periodic(l, xv);
  const Level& L = lv_[l];
  if (L.cx.empty()) throw std::logic_error("Poisson::apply: only the fine level keeps the double operator");
  const double* __restrict x = xv.data();
  double* __restrict y = yv.data();
  const double *__restrict cx = L.cx.data(), *__restrict cy = L.cy.data(),
               *__restrict cz = L.cz.data(), *__restrict dg = L.diag.data();
  const long sy = L.sy, sz = L.sz;
  const int nx = L.nx;
#pragma omp parallel for collapse(2) schedule(static) if (big(L))
  for (int k = 0; k < L.nz; ++k)
    for (int j = 0; j < L.ny; ++j) {
      const long P0 = L.index(0, j, k);
#pragma omp simd
      for (int i = 0; i < nx; ++i) {
        const long P = P0 + i;
        y[P] = dg[P] * x[P] - (cx[P] * x[P - 1] + cx[P + 1] * x[P + 1] + cy[P] * x[P - sy] +
                               cy[P + sy] * x[P + sy] + cz[P] * x[P - sz] + cz[P + sz] * x[P + sz]);
      }
    }
}

// Restriction b_C = P^T r_L, axis by axis (x, then y, then z): each coarse index sums its fine
// indices with the weights of the linear prolongation.
void Poisson::restrict_to(int l) {
  Level& L = lv_[l];
  Level& C = lv_[l + 1];
  const float* r = L.r.data();
  float* t1 = L.tmp1.data();
  float* t2 = L.tmp2.data();
  const int *px = L.rptr[0].data(), *ix = L.ridx[0].data();
  const int *py = L.rptr[1].data(), *iy = L.ridx[1].data();
  const int *pz = L.rptr[2].data(), *iz = L.ridx[2].data();
  const float *wx = L.rw[0].data(), *wy = L.rw[1].data(), *wz = L.rw[2].data();
  const int Cx = C.nx, Cy = C.ny;
  const int rx0 = L.rx0, rx1 = L.rx1;
#pragma omp parallel if (big(L))
  {
#pragma omp for collapse(2) schedule(static)
    for (int k = 0; k < L.nz; ++k)
      for (int j = 0; j < L.ny; ++j) {
        const float* rr = r + L.index(0, j, k);
        float* o = t1 + (static_cast<long>(k) * L.ny + j) * Cx;
        for (int I = 0; I < rx0; ++I) {
          float s = 0.0f;
          for (int q = px[I]; q < px[I + 1]; ++q) s = std::fma(wx[q], rr[ix[q]], s);
          o[I] = s;
        }
        {  // the interior pattern: the same four fused multiply-adds in the same order, vectorised
          // (explicit fma in both loops: the same bits whatever the compiler contracts)
          const float* __restrict ra = rr;
          float* __restrict oa = o;
#pragma omp simd
          for (int I = rx0; I < rx1; ++I) {
            float s = 0.0f;
            s = std::fma(0.25f, ra[2 * I - 1], s);
            s = std::fma(0.75f, ra[2 * I], s);
            s = std::fma(0.75f, ra[2 * I + 1], s);
            s = std::fma(0.25f, ra[2 * I + 2], s);
            oa[I] = s;
          }
        }
        for (int I = std::max(rx0, rx1); I < Cx; ++I) {
          float s = 0.0f;
          for (int q = px[I]; q < px[I + 1]; ++q) s = std::fma(wx[q], rr[ix[q]], s);
          o[I] = s;
        }
      }
#pragma omp for collapse(2) schedule(static)
    for (int k = 0; k < L.nz; ++k)
      for (int J = 0; J < Cy; ++J) {
        float* o = t2 + (static_cast<long>(k) * Cy + J) * Cx;
        for (int I = 0; I < Cx; ++I) o[I] = 0.0f;
        for (int q = py[J]; q < py[J + 1]; ++q) {
          const float w = wy[q];
          const float* a = t1 + (static_cast<long>(k) * L.ny + iy[q]) * Cx;
#pragma omp simd
          for (int I = 0; I < Cx; ++I) o[I] += w * a[I];
        }
      }
#pragma omp for collapse(2) schedule(static)
    for (int K = 0; K < C.nz; ++K)
      for (int J = 0; J < Cy; ++J) {
        float* o = C.b.data() + C.index(0, J, K);
        for (int I = 0; I < Cx; ++I) o[I] = 0.0f;
        for (int q = pz[K]; q < pz[K + 1]; ++q) {
          const float w = wz[q];
          const float* a = t2 + (static_cast<long>(iz[q]) * Cy + J) * Cx;
#pragma omp simd
          for (int I = 0; I < Cx; ++I) o[I] += w * a[I];
        }
      }
  }
}

// V-cycle on level l: x_l = M_l b_l (single precision), x_l starts from zero.
void Poisson::vcycle(int l) {
  const double t_in = now();
  Level& L = lv_[l];
  const int last = static_cast<int>(lv_.size()) - 1;
  float* x = L.x.data();
  const float* b = L.b.data();
  const float *cx = L.fcx.data(), *cy = L.fcy.data(), *cz = L.fcz.data(), *id = L.finv.data(),
              *dg = L.fdiag.data();
  float* r = L.r.data();
  const long sy = L.sy, sz = L.sz;
  const int nx = L.nx;
  // over-relaxed sweeps (Poisson::omega_), plain Gauss-Seidel on the coarsest level (there the
  // sweeps act as the solve)
  const float om = l == last ? 1.0f : omega_;
  auto half = [&](int colour, int k, int j0, int j1, int mode) {
    for (int j = j0; j < j1; ++j) {
      const long P0 = L.index(0, j, k);
      const int par = (j + k + colour) & 1;
      if (mode == 0)
        gs_row<0>(x, b, cx, cy, cz, id, P0, nx, sy, sz, par, om);
      else if (mode == 1)
        gs_row<1>(x, b, cx, cy, cz, id, P0, nx, sy, sz, par, om);
      else
        gs_row<2>(x, b, cx, cy, cz, id, P0, nx, sy, sz, par, om);
    }
  };
  if (l == last) {
    const double t0 = now();
    std::fill(L.x.begin(), L.x.end(), 0.0f);
    auto sweep = [&](int colour) {
      for (int k = 0; k < L.nz; ++k) half(colour, k, 0, L.ny, 0);
      fill_periodic_f(l, L.x);
    };
    for (int s = 0; s < coarse_sweeps_; ++s) {
      sweep(0);
      sweep(1);
    }
    for (int s = 0; s < coarse_sweeps_; ++s) {
      sweep(1);
      sweep(0);
    }
    times.coarsest += now() - t0;
    times.level[l] += now() - t_in;
    return;
  }
  const int nu = nu_;  // RB-GS sweeps before and after the coarse correction
  // Pre-smoothing leg: colours R,B nu times from x = 0, residual. The first red half-sweep
  // from x = 0 is x = omega b / diag on the red cells and 0 on the black ones: one contiguous
  // pass instead of zeroing x and sweeping (the same values: b + sum c 0 = b, (1 - omega) 0 = 0;
  // at most the sign of a zero differs).
  double t0 = now();
  wavefront(L, 1 + 2 * nu, true, [&](int s, int k, int j0, int j1) {
    if (s == 0) {
      for (int j = j0; j < j1; ++j) {
        const long P0 = L.index(0, j, k);
        float* __restrict xr = x + P0;
        const float* __restrict br = b + P0;
        const float* __restrict ir = id + P0;
        const int par = (j + k) & 1;  // the first red cell of the row (gs_row, colour 0)
#pragma omp simd
        for (int i = 0; i < nx; ++i) xr[i] = blend((i & 1) == par, om * (br[i] * ir[i]), 0.0f);
      }
    } else if (s < 2 * nu) {
      // the first black half-sweep starts from x = 0 on black (stage 0): omega g exactly,
      // without loading the old value
      half(s & 1, k, j0, j1, s == 1 ? 1 : 2);
    } else {
      for (int j = j0; j < j1; ++j) residual_row(x, b, cx, cy, cz, dg, r, L.index(0, j, k), nx, sy, sz);
    }
  }, fill_f);
  times.smooth += now() - t0;
  t0 = now();
  restrict_to(l);
  Level& C = lv_[l + 1];
  {  // E^T: the residual restricted into dead cells goes to their fluid neighbours
    float* bc = C.b.data();
    for (std::size_t m = 0; m < C.ext_cell.size(); ++m) {
      const float v = bc[C.ext_cell[m]] * C.ext_w[m];
      for (int q = C.ext_ptr[m]; q < C.ext_ptr[m + 1]; ++q) bc[C.ext_src[q]] += v;
      bc[C.ext_cell[m]] = 0.0f;
    }
  }
  times.restrict_ += now() - t0;
  vcycle(l + 1);
  {  // E: dead cells take the mean of their fluid neighbours before the prolongation
    float* xcv = C.x.data();
    for (std::size_t m = 0; m < C.ext_cell.size(); ++m) {
      float v = 0.0f;
      for (int q = C.ext_ptr[m]; q < C.ext_ptr[m + 1]; ++q) v += xcv[C.ext_src[q]];
      xcv[C.ext_cell[m]] = v * C.ext_w[m];
    }
  }
  // Post-smoothing leg: prolongation (linear interpolation between coarse cell centres, tensor
  // product), then colours B,R nu times.
  t0 = now();
  const float* xc = C.x.data();
  const int* px = L.pidx[0].data();
  const int* py = L.pidx[1].data();
  const int* pz = L.pidx[2].data();
  const double* wy = L.pw[1].data();
  const double* wz = L.pw[2].data();
  wavefront(L, 1 + 2 * nu, true, [&](int s, int k, int j0, int j1) {
    if (s == 0) {
      // Interpolate in z and y onto a coarse row first (contiguous), then along x.
      static thread_local std::vector<float> row;
      if (row.size() < static_cast<std::size_t>(C.nx)) row.resize(C.nx);
      float* __restrict cr = row.data();
      for (int j = j0; j < j1; ++j) {
        const long P0 = L.index(0, j, k);
        float wyz[4];
        long cyz[4];
        for (int q = 0; q < 2; ++q)
          for (int rr = 0; rr < 2; ++rr) {
            wyz[2 * q + rr] = static_cast<float>(wz[2 * k + q] * wy[2 * j + rr]);
            cyz[2 * q + rr] = C.index(0, py[2 * j + rr], pz[2 * k + q]);
          }
        const float *__restrict c0 = xc + cyz[0], *__restrict c1 = xc + cyz[1],
                    *__restrict c2 = xc + cyz[2], *__restrict c3 = xc + cyz[3];
#pragma omp simd
        for (int I = 0; I < C.nx; ++I)
          cr[I] = wyz[0] * c0[I] + wyz[1] * c1[I] + wyz[2] * c2[I] + wyz[3] * c3[I];
        float* __restrict xr = x + P0;
        const float* __restrict wxf = L.fpw[0].data();
        const int* __restrict pxi = px;
        if (l == 0 && nfluid_ < static_cast<long>(L.nx) * L.ny * L.nz) {
          // No correction in the decoupled cells (solid): an over-relaxed sweep would keep
          // (1 - omega) of it there (plain Gauss-Seidel resets them to b = 0), and the
          // preconditioned vector z of the outer CG must be zero in them (else CG diverges:
          // measured on the nozzle). On coarse levels the dead cells are decoupled and those
          // next to fluid cells are overwritten by E before each prolongation.
          const float* __restrict mr = fmask_.data() + P0;
#pragma omp simd
          for (int i = 0; i < nx; ++i)
            xr[i] += mr[i] * (wxf[2 * i] * cr[pxi[2 * i]] + wxf[2 * i + 1] * cr[pxi[2 * i + 1]]);
        } else {
#pragma omp simd
          for (int i = 0; i < nx; ++i)
            xr[i] += wxf[2 * i] * cr[pxi[2 * i]] + wxf[2 * i + 1] * cr[pxi[2 * i + 1]];
        }
      }
    } else {
      half(s & 1, k, j0, j1, 2);
    }
  }, fill_f);
  times.smooth += now() - t0;
  times.level[l] += now() - t_in;
}

namespace {
// N sums over the rows of a level at once: row_sums(j, k, acc) adds the row's terms into
// acc[0..N) (zero on entry); each quantity's row sums are added in row order as in reduce_rows.
template <int N, class F>
std::array<double, N> reduce_rows_n(const Level& L, F&& row_sums) {
  const long rows = static_cast<long>(L.ny) * L.nz;
  double* part = row_slots(static_cast<std::size_t>(N) * rows).data();
#pragma omp parallel for schedule(static) if (big(L))
  for (long q = 0; q < rows; ++q) {
    std::array<double, N> a{};
    row_sums(static_cast<int>(q % L.ny), static_cast<int>(q / L.ny), a);
    for (int m = 0; m < N; ++m) part[m * rows + q] = a[m];
  }
  std::array<double, N> s{};
  for (int m = 0; m < N; ++m) s[m] = sum_in_order(part + m * rows, rows);
  return s;
}
}  // namespace

SolveStats Poisson::solve(std::vector<double>& x, std::vector<double>& b, double tol,
                          int max_iter, double scale, double rel_tol) {
  SolveStats st;
  Level& L = lv_[0];
  ++times.solves;
  // Start in two passes over memory (the start is ~a third of the vector work of a solve of 2-3
  // iterations): (1) r = b - A x with the sums of b, b^2, r and r^2 over the fluid cells; (2) the
  // projection of r onto zero mean (singular operator), r^2 of the projected r, and the V-cycle
  // input r / s. b itself is not modified: A has zero column sums on the fluid cells when it is
  // singular, so the mean of r is that of b, and projecting r is projecting b (||b_p||^2 =
  // sum b^2 - n mean_b^2, only the normalisation of the stopping rule). The input scale s is
  // sqrt(sum r^2) of pass 1, an upper bound of ||r_p|| (no overflow in single precision; the
  // V-cycle is linear, its output is scaled back by s).
  double t0 = now();
  fill_periodic(0, x);
  const bool sing = singular_ && nfluid_ > 0;
  const long sy = L.sy, sz = L.sz;
  const int nx = L.nx;
  const double* pb = b.data();
  double* pq = cg_q_.data();
  double* pr = cg_r_.data();
  double* px = x.data();
  double* pd = cg_d_.data();
  float* fb = L.b.data();
  const float* fx = L.x.data();
  const float* fm = fmask_.data();
  const double *__restrict cx = L.cx.data(), *__restrict cy = L.cy.data(),
               *__restrict cz = L.cz.data(), *__restrict dg = L.diag.data();
  // Row pointers indexed by i, not P0 + i: with the long index GCC vectorises the loop with
  // gathers (the same arithmetic, several times slower).
  const auto s1 = reduce_rows_n<4>(L, [&](int j, int k, std::array<double, 4>& a) {
    const long P0 = L.index(0, j, k);
    const double* __restrict xv = px + P0;
    const double* __restrict bw = pb + P0;
    const float* __restrict mm = fm + P0;
    const double *__restrict xs = xv - sy, *__restrict xn = xv + sy, *__restrict xb = xv - sz,
                 *__restrict xt = xv + sz;
    const double *__restrict ax_ = cx + P0, *__restrict ay_ = cy + P0, *__restrict az_ = cz + P0,
                 *__restrict ad_ = dg + P0, *__restrict ayn = cy + P0 + sy,
                 *__restrict azt = cz + P0 + sz;
    double* __restrict rv = pr + P0;
    LaneSum bb, rr, mb, mr;  // fixed-order sums (lanes.hpp)
    lane_loop(nx, [&](int i, int l) {
      const double ax = ad_[i] * xv[i] - (ax_[i] * xv[i - 1] + ax_[i + 1] * xv[i + 1] +
                                          ay_[i] * xs[i] + ayn[i] * xn[i] + az_[i] * xb[i] +
                                          azt[i] * xt[i]);
      const double bv = bw[i];
      const double r = bv - ax;
      rv[i] = r;
      const double m = mm[i];
      bb.s[l] += bv * bv;
      rr.s[l] += r * r;
      mb.s[l] += m * bv;
      mr.s[l] += m * r;
    });
    a[0] += bb.total();
    a[1] += rr.total();
    a[2] += mb.total();
    a[3] += mr.total();
  });
  times.cg_apply += now() - t0;
  double tv = now();
  const double nf = static_cast<double>(nfluid_);
  const double mean_b = sing ? s1[2] / nf : 0.0;
  const double bnorm = std::max(std::sqrt(std::max(0.0, s1[0] - nf * mean_b * mean_b)), scale);
  if (bnorm == 0.0) {
    std::fill(x.begin(), x.end(), 0.0);
    st.converged = true;
    times.cg_vector += now() - tv;
    return st;
  }
  const double mean_r = sing ? s1[3] / nf : 0.0;
  const double in_scale = std::sqrt(s1[1]);
  double rn = 0.0;
  if (in_scale > 0.0) {
    const double inv = 1.0 / in_scale;
    rn = std::sqrt(reduce_rows(L, [&](int j, int k) {
      const long P0 = L.index(0, j, k);
      double* __restrict rv = pr + P0;
      float* __restrict ff = fb + P0;
      const float* __restrict mm = fm + P0;
      LaneSum s;
      lane_loop(nx, [&](int i, int l) {
        const double r = rv[i] - mm[i] * mean_r;
        rv[i] = r;
        ff[i] = static_cast<float>(r * inv);
        s.s[l] += r * r;
      });
      return s.total();
    }));
  }
  st.initial_residual = rn / bnorm;
  st.final_residual = st.initial_residual;
  // the absolute target, or rel_tol of the initial residual where that is reached first
  const double target = std::max(tol * bnorm, rel_tol * rn);
  if (rn <= tol * bnorm) {
    st.converged = true;
    times.cg_vector += now() - tv;
    return st;
  }
  double rn_in = in_scale;
  times.cg_vector += now() - tv;
  // z = M r; the projection onto zero mean (singular operator) is folded into the
  // reductions: z_p = z - m 1_fluid, r.z_p = r.z - m sum(r), q.z_p = q.z - m sum(q).
  auto precondition = [&](double& rz, double& qz, double& mean) {
    const double t1 = now();
    vcycle(0);
    times.vcycle += now() - t1;
    ++times.vcycles;
    const double t2 = now();
    const double sc = rn_in;
    const auto s = reduce_rows_n<5>(L, [&](int j, int k, std::array<double, 5>& a) {
      const long P0 = L.index(0, j, k);
      const float* __restrict zz = fx + P0;
      const float* __restrict mm = fm + P0;
      const double* __restrict rr = pr + P0;
      const double* __restrict qq = pq + P0;
      LaneSum a0, a1, a2, a3, a4;  // fixed-order sums (lanes.hpp)
      if (sing) {
        lane_loop(nx, [&](int i, int l) {
          const double z = static_cast<double>(zz[i]) * sc;
          const double m = mm[i];
          a0.s[l] += rr[i] * z;
          a1.s[l] += qq[i] * z;
          a2.s[l] += m * z;
          a3.s[l] += m * rr[i];
          a4.s[l] += m * qq[i];
        });
      } else {
        lane_loop(nx, [&](int i, int l) {
          const double z = static_cast<double>(zz[i]) * sc;
          a0.s[l] += rr[i] * z;
          a1.s[l] += qq[i] * z;
        });
      }
      a[0] += a0.total();
      a[1] += a1.total();
      a[2] += a2.total();
      a[3] += a3.total();
      a[4] += a4.total();
    });
    mean = sing ? s[2] / static_cast<double>(nfluid_) : 0.0;
    rz = s[0] - mean * s[3];
    qz = s[1] - mean * s[4];
    times.cg_vector += now() - t2;
  };
  // One pass (a wavefront over the z-planes, as in the V-cycle): on plane t the pending update
  // x += alpha_old d and the new direction d = z_p + beta d; on plane t - 1 q = A d and d.q
  // (one partial sum per row, added in row order as in reduce_rows: the same bits on any
  // thread count).
  // On several threads, one wavefront per slab of planes; with a periodic axis (ghost copies of
  // d between the two), or too few planes, the two stages one after the other.
  auto direction_and_apply = [&](double alpha_old, double beta, double mean) -> double {
    const double sc = rn_in;
    auto stage_d = [&](int k, int j0, int j1) {
      for (int j = j0; j < j1; ++j) {
        const long P0 = L.index(0, j, k);
        double* __restrict xx = px + P0;
        double* __restrict dd = pd + P0;
        const float* __restrict zz = fx + P0;
        const float* __restrict mm = fm + P0;
        if (alpha_old != 0.0) {
#pragma omp simd
          for (int i = 0; i < nx; ++i) xx[i] += alpha_old * dd[i];
        }
        if (sing) {
#pragma omp simd
          for (int i = 0; i < nx; ++i)
            dd[i] = (static_cast<double>(zz[i]) * sc - mm[i] * mean) + beta * dd[i];
        } else {
#pragma omp simd
          for (int i = 0; i < nx; ++i) dd[i] = static_cast<double>(zz[i]) * sc + beta * dd[i];
        }
      }
    };
    double* row_dq = row_slots(static_cast<std::size_t>(L.ny) * L.nz).data();
    auto stage_a = [&](int k, int j0, int j1) {
      for (int j = j0; j < j1; ++j) {
        const long P0 = L.index(0, j, k);
        const double* __restrict d = pd + P0;
        double* __restrict q = pq + P0;
        const double *__restrict ds = d - sy, *__restrict dn = d + sy, *__restrict db = d - sz,
                     *__restrict dt = d + sz;
        const double *__restrict ax_ = cx + P0, *__restrict ay_ = cy + P0,
                     *__restrict az_ = cz + P0, *__restrict ad_ = dg + P0,
                     *__restrict ayn = cy + P0 + sy, *__restrict azt = cz + P0 + sz;
        LaneSum sr;  // fixed-order sum (lanes.hpp)
        lane_loop(nx, [&](int i, int l) {
          const double v = ad_[i] * d[i] - (ax_[i] * d[i - 1] + ax_[i + 1] * d[i + 1] +
                                            ay_[i] * ds[i] + ayn[i] * dn[i] + az_[i] * db[i] +
                                            azt[i] * dt[i]);
          q[i] = v;
          sr.s[l] += d[i] * v;
        });
        row_dq[static_cast<long>(k) * L.ny + j] = sr.total();
      }
    };
    const int nt = omp_get_max_threads();
    if (slabs(L)) {
      // one wavefront per slab of planes (see wavefront_slabs), with dedicated cores too
      wavefront_slabs(L, 2, [&](int s, int k, int j0, int j1) {
        if (s == 0)
          stage_d(k, j0, j1);
        else
          stage_a(k, j0, j1);
      });
    } else if (!fuse_planes(L)) {
#pragma omp parallel num_threads(nt) if (big(L))
      {
        const int t = omp_get_thread_num(), tn = omp_get_num_threads();
        const int j0 = L.ny * t / tn, j1 = L.ny * (t + 1) / tn;
        for (int k = 0; k < L.nz; ++k) stage_d(k, j0, j1);
      }
      fill_periodic(0, cg_d_);
#pragma omp parallel num_threads(nt) if (big(L))
      {
        const int t = omp_get_thread_num(), tn = omp_get_num_threads();
        const int j0 = L.ny * t / tn, j1 = L.ny * (t + 1) / tn;
        for (int k = 0; k < L.nz; ++k) stage_a(k, j0, j1);
      }
    } else {
#pragma omp parallel num_threads(nt) if (big(L))
      {
        const int t = omp_get_thread_num(), tn = omp_get_num_threads();
        const int j0 = L.ny * t / tn, j1 = L.ny * (t + 1) / tn;
        for (int st = 0; st <= L.nz; ++st) {
          if (st < L.nz) stage_d(st, j0, j1);
          if (st >= 1) stage_a(st - 1, j0, j1);
#pragma omp barrier
        }
      }
    }
    return sum_in_order(row_dq, static_cast<long>(L.ny) * L.nz);
  };
  double rz = 0.0, qz = 0.0, mean = 0.0, dq = 0.0, alpha = 0.0;
  precondition(rz, qz, mean);
  double beta = 0.0;
  for (int it = 1; it <= max_iter; ++it) {
    t0 = now();
    const double dq_new = direction_and_apply(alpha, beta, mean);
    times.cg_apply += now() - t0;
    if (!(dq_new > 0.0) || !std::isfinite(dq_new)) break;  // breakdown: report as not converged
    dq = dq_new;
    alpha = rz / dq;
    // r -= alpha q, r.r, and the V-cycle input r / rn (previous norm) in one pass; the update
    // x += alpha d follows in the next direction pass (or below, at convergence).
    tv = now();
    const double inv = 1.0 / rn;
    rn_in = rn;
    const double rr = reduce_rows(L, [&](int j, int k) {
      const long P0 = L.index(0, j, k);
      double* __restrict rrp = pr + P0;
      const double* __restrict qq = pq + P0;
      float* __restrict ff = fb + P0;
      LaneSum s;  // fixed-order sum (lanes.hpp)
      lane_loop(nx, [&](int i, int l) {
        const double rv = rrp[i] - alpha * qq[i];
        rrp[i] = rv;
        ff[i] = static_cast<float>(rv * inv);
        s.s[l] += rv * rv;
      });
      return s.total();
    });
    times.cg_vector += now() - tv;
    rn = std::sqrt(rr);
    st.iterations = it;
    st.final_residual = rn / bnorm;
    ++times.iterations;
    if (rn <= target) {
      st.converged = true;
      break;
    }
    precondition(rz, qz, mean);
    // Flexible beta (Notay 2000): -(z . A d) / (d . A d).
    beta = -qz / dq;
  }
  // The pending update x += alpha d of the last iteration.
  if (alpha != 0.0) {
    tv = now();
#pragma omp parallel for collapse(2) schedule(static) if (big(L))
    for (int k = 0; k < L.nz; ++k)
      for (int j = 0; j < L.ny; ++j) {
        const long P0 = L.index(0, j, k);
#pragma omp simd
        for (int i = 0; i < nx; ++i) px[P0 + i] += alpha * pd[P0 + i];
      }
    times.cg_vector += now() - tv;
  }
  return st;
}

}  // namespace powderstream::cfd
