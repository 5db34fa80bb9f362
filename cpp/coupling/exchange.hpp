// SPDX-License-Identifier: GPL-3.0-or-later
// Gas <-> particle exchange of the Lagrangian point-force coupling (DESIGN section 5, paper
// section "The Numerical Coupling Scheme", eqs. (3)-(4)).
//
// What this layer does, per exchange (once per CFD step):
//   1. locate the cell of each particle centre by index arithmetic on the graded axes
//      (a uniform lookup table per axis: O(1), no mesh search);
//   2. interpolate the staggered gas velocity u, v, w at the centre, each component from its
//      own MAC lattice (contract "CFD data layout": u is trilinear between the x-faces in x and
//      the cell centres in y and z, likewise v and w), and the velocity-gradient tensor as the
//      exact derivative of the same trilinear interpolants;
//   3. Re_p = rho_f |u_f - u_p| d / mu, once per particle, handed to the drag law;
//   4. the drag force F by a named law (drag_laws.hpp: the list of the compiled laws);
//   5. the reaction on the gas, f = -F / (V_c rho_f) [m/s^2] (paper eq. 4), added into the
//      cell-centred body-force array in the host cell ("cell", the paper's) or spread with the
//      trilinear weights over the 8 nearest cell centres ("trilinear").
//
// Frame and signs: F is the force of the gas ON the particle [N]; the gas receives -F. The
// body force f is per unit mass of gas, so sum_c f_c V_c rho_f = -sum_p F_p (a test).
//
// Boundaries of the interpolation stencil (tangential lattice directions run between cell
// centres, so a point in the half cell next to a box side needs a value beyond the last centre):
//   * wall (no-slip, at rest): the ghost value is the mirror -a[0], placed at the mirrored
//     centre, so the interpolant is exactly 0 on the wall face;
//   * free (zero-gradient): the ghost value is a copy of a[0] (constant extrapolation);
//   * periodic: the value of the opposite side.
// Next to the nozzle body (solid cells): the stored face values inside and on the body are
// the wall velocities (0), and the stencil uses them as they are. The interpolant therefore
// falls linearly to 0 toward the body; for tangential components that puts the no-slip point
// at the centre of the first solid cell instead of on its face (an error of at most half a
// cell in the wall position, the same order as the staircase body itself). A particle whose
// centre lies inside a solid cell (possible only where the staircase body and the exact SDF
// wall of the DEM disagree, within one cell) gets the same treatment: its velocity comes from
// the zero wall values and the nearest fluid values. Its reaction is never put into a solid
// cell (the solver ignores body forces there, so momentum would be lost): deposit weights on
// solid cells are dropped and the rest renormalised (if only zero-weight fluid neighbours are
// left, the first of them takes it all); if all 8 neighbours are solid the force is counted in `DepositStats::solid_impulse` and not deposited (reported, never silent).
// A centre outside the box (a particle that left during a step; the DEM removes it at the next
// flight-interval boundary) is clamped: it samples and feeds the boundary cell.
//
// Cost (benchmarks/coupling/bench_exchange.py, results/exchange.md): the exchange runs in blocks
// of kBlock particles, in short loops with independent iterations, which the compiler vectorises
// and the out-of-order core overlaps. On a uniform grid (the default) one loop per block does the
// stencils, the corner loads and the interpolants (nested lerps) in registers
// (exchange_uniform_range); on graded axes and for the gradient it goes in passes over
// structure-of-arrays scratch: per axis the cell and the 1-D stencils (lookup table and one face
// comparison; ghost rules as selects), then per velocity component the 8 corner loads and the
// weighted sum (the same interpolant to round-off). Then Re_p, the drag law and the force in three
// short loops without calls (drag_rows; the powers by `pow_positive`, drag_laws.hpp: glibc's
// scalar pow() does not vectorise). The velocity gradient is a separate instantiation (no drag
// law uses it). No allocation per exchange; the deposit keeps its scratch between calls and
// prefetches the cells it will add into. Every particle's arithmetic is the same whatever its
// block, lane or thread, so the results are bit-identical for any thread count.
#pragma once

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <numbers>
#include <stdexcept>
#include <string>
#include <vector>

#ifdef _OPENMP
#include <omp.h>
#endif

#include "cfd/grid.hpp"
#include "coupling/drag_laws.hpp"

namespace powderstream::coupling {

using cfd::Side;

// ---------------------------------------------------------------------------------------------
// Cell location along one graded axis in O(1): a uniform table of bins narrower than the
// smallest cell holds, for each bin, the lowest cell a point of the bin can be in (the cell of
// the bin's lower end, taken a rounding margin lower); a point is then in that cell or the next
// (bin width < min cell width), decided by one comparison with a face. On a uniform axis the
// table is the identity, i.e. plain index arithmetic floor((x - x0)/h) plus that comparison.
struct AxisLocator {
  std::vector<double> xf;      // [m] n+1 face coordinates
  std::vector<double> xc;      // [m] n+2 centres incl. the two ghost centres (index c+1)
  std::vector<int> table;      // bin -> first candidate cell
  std::vector<double> w;       // [m] n: width of cell i
  std::vector<double> inv_w;   // [1/m] n: 1 / width of cell i (face-lattice spacing)
  std::vector<double> inv_cd;  // [1/m] n+1: 1 / (xc[i0+1] - xc[i0]) for i0 = -1..n-1 (index i0+1)
  double x0 = 0.0, inv_bin = 0.0, smax = 0.0;
  int n = 0;
  Side lo = Side::free, hi = Side::free;
  // Ghost centre-lattice nodes -1 and n as (interior index, factor): wall -> mirror of the
  // boundary cell (factor -1), free -> copy (+1), periodic -> the opposite cell (+1).
  int lo_idx = 0, hi_idx = 0;
  double lo_g = 1.0, hi_g = 1.0;
  // True when every bin's points lie in table[b] or table[b] + 1 (checked at construction;
  // false only if the table cap below was hit): the one-comparison path is then exact.
  bool exact1 = true;
  // True when the faces are x0 + i h to 1e-12 h: the exchange then locates by arithmetic.
  bool uniform = false;
  double inv_h = 0.0;  // [1/m] 1/h of a uniform axis

  AxisLocator() = default;
  AxisLocator(const cfd::Axis& a, Side lo_, Side hi_) : xf(a.faces), xc(a.centre), n(a.n),
                                                        lo(lo_), hi(hi_) {
    double hmin = a.width[1];
    for (int i = 1; i <= n; ++i) hmin = std::min(hmin, a.width[i]);
    const double len = xf[n] - xf[0];
    // Bins narrower than the finest cell (one bin more than cells fit); capped so a
    // pathological grading cannot blow memory (beyond the cap, see exact1).
    const std::size_t nbins = std::min<std::size_t>(
        static_cast<std::size_t>(std::ceil(len / hmin)) + 1, 1u << 20);
    w.resize(n);
    inv_w.resize(n);
    for (int i = 0; i < n; ++i) {
      w[i] = a.width[i + 1];
      inv_w[i] = 1.0 / a.width[i + 1];
    }
    inv_cd.resize(n + 1);
    for (int i = 0; i <= n; ++i) inv_cd[i] = 1.0 / (xc[i + 1] - xc[i]);
    x0 = xf[0];
    inv_bin = static_cast<double>(nbins) / len;
    table.resize(nbins + 1);
    smax = static_cast<double>(nbins);
    // [m] bound of the rounding of the bin index s = (x - x0) inv_bin, in x units (a few ulp of
    // the coordinates), so that every point the kernel maps to bin b lies in
    // [x_b - margin, x_{b+1} + margin].
    const double margin = 32.0 * std::numeric_limits<double>::epsilon() *
                          (std::fabs(xf[0]) + std::fabs(xf[n]) + len);
    auto bin_lo = [&](std::size_t b) { return x0 + static_cast<double>(b) / inv_bin; };
    for (std::size_t b = 0; b <= nbins; ++b) table[b] = cell_search(bin_lo(b) - margin);
    for (std::size_t b = 0; b < nbins; ++b)
      exact1 = exact1 && cell_search(bin_lo(b + 1) + margin) <= table[b] + 1;
    {
      const double h = len / n;
      double dev = 0.0;
      for (int i = 0; i <= n; ++i) dev = std::max(dev, std::fabs(xf[i] - (x0 + i * h)));
      uniform = dev <= 1e-12 * h;
      inv_h = 1.0 / h;
    }
    lo_idx = lo == Side::periodic ? n - 1 : 0;
    hi_idx = hi == Side::periodic ? 0 : n - 1;
    lo_g = lo == Side::wall ? -1.0 : 1.0;
    hi_g = hi == Side::wall ? -1.0 : 1.0;
  }

  // Cell by binary search (construction and reference): xf[i] <= x < xf[i+1], clamped.
  int cell_search(double x) const {
    const int c = static_cast<int>(std::upper_bound(xf.begin(), xf.end(), x) - xf.begin()) - 1;
    return std::clamp(c, 0, n - 1);
  }

  // The bin of x (clamped; NaN -> 0).
  int bin(double x) const {
    double s = (x - x0) * inv_bin;
    s = s > 0.0 ? s : 0.0;  // also maps NaN to 0
    s = s < smax ? s : smax;
    return static_cast<int>(s);
  }

  // Cell i with xf[i] <= x < xf[i+1], clamped to [0, n-1] for points outside the axis.
  // Branch-free: the bin gives the cell or the one below it, and a comparison adds 0 or 1 (a
  // data-dependent branch here would be mispredicted half the time for a random stream).
  int cell_fast(double x) const {
    int c = table[bin(x)];
    c += static_cast<int>(x >= xf[c + 1]) & static_cast<int>(c < n - 1);
    return c;
  }

  int cell(double x) const {
    if (exact1) [[likely]] return cell_fast(x);
    int c = table[bin(x)];  // beyond the table cap: walk (still exact)
    while (c < n - 1 && x >= xf[c + 1]) ++c;
    while (c > 0 && x < xf[c]) --c;
    return c;
  }
};

// One-dimensional linear stencil: value = (1 - t) a[i0] + t a[i0 + 1], derivative
// (a[i0 + 1] - a[i0]) * dinv. Indices may be -1 or n (ghosts) for centre lattices; the caller
// resolves them with `resolve_centre` below.
struct Stencil1 {
  int i0 = 0;
  double t = 0.0;     // [-] weight of the upper node
  double dinv = 0.0;  // [1/m] 1 / node spacing (0 where clamped: zero derivative)
};

// A value the optimiser cannot see through (a volatile round trip; call it outside loops). Clamp
// bounds go through it: with a literal bound GCC 12 threads the clamped constant through the
// int conversion that follows, the loop body is left with a branch, and it does not vectorise
// ("control flow in loop"; the loops below then run scalar, 2-4x slower).
inline double unfolded(double v) {
  volatile double w = v;
  return w;
}

// Clamp of a stencil coordinate to the node interval [0, 1] (a point beyond the last node takes
// the end value: constant extrapolation, zero derivative); selects, no branches.
// `zero` and `one` are 0 and 1; the vectorised loops pass them through unfolded(): with literal
// bounds GCC 12 threads the two clamps into a three-way join that it if-converts only with
// AVX-512 masks (the loop then runs scalar on SSE2 and AVX2).
POWDERSTREAM_LANE void clamp_unit(double& t, double& dinv, double zero = 0.0, double one = 1.0) {
  const double tc0 = t < zero ? zero : t;
  const double tc = tc0 > one ? one : tc0;
  dinv = (t < zero) | (t > one) ? zero : dinv;
  t = tc;
}

// Centre lattice (nodes at the centres, ghost centres beyond the first and last).
inline Stencil1 centre_stencil(const AxisLocator& A, int cell, double x) {
  Stencil1 s;
  // Lower node: the centre below x (xc[c+1] is the centre of cell c); branch-free.
  const int i0 = cell - static_cast<int>(x < A.xc[cell + 1]);
  s.dinv = A.inv_cd[i0 + 1];
  s.t = (x - A.xc[i0 + 1]) * s.dinv;
  clamp_unit(s.t, s.dinv);
  s.i0 = i0;
  return s;
}

// A centre-lattice node index in [-1, n] mapped to an interior index and a factor
// (ghost value = factor * interior value): wall -> mirror (-1), free -> copy (+1),
// periodic -> the opposite side (+1). Selects, no branches.
inline int resolve_centre(const AxisLocator& A, int i, double& factor) {
  const bool below = i < 0, above = i >= A.n;
  factor = below ? A.lo_g : (above ? A.hi_g : 1.0);
  return below ? A.lo_idx : (above ? A.hi_idx : i);
}

// A strided read-only 3-D view [k][j][i] (numpy strides in elements).
struct View3 {
  const double* data = nullptr;
  std::ptrdiff_t sk = 0, sj = 0, si = 0;
  int nk = 0, nj = 0, ni = 0;
  double at(int k, int j, int i) const { return data[k * sk + j * sj + i * si]; }
};

// The geometry the exchange needs: the three axis locators and the solid mask.
class Mesh {
 public:
  AxisLocator ax[3];
  int nx = 0, ny = 0, nz = 0;
  std::vector<std::uint8_t> solid;  // (nz, ny, nx), C order, 1 = solid

  Mesh(const cfd::Axis& x, const cfd::Axis& y, const cfd::Axis& z, const int sides[6],
       const std::uint8_t* solid_mask) {
    for (int s = 0; s < 6; ++s)
      if (sides[s] < 0 || sides[s] > 2) throw std::invalid_argument("side kind must be 0, 1 or 2");
    for (int a = 0; a < 3; ++a) {
      const bool p_lo = sides[2 * a] == 2, p_hi = sides[2 * a + 1] == 2;
      if (p_lo != p_hi) throw std::invalid_argument("a periodic axis needs both sides periodic");
    }
    ax[0] = AxisLocator(x, Side(sides[0]), Side(sides[1]));
    ax[1] = AxisLocator(y, Side(sides[2]), Side(sides[3]));
    ax[2] = AxisLocator(z, Side(sides[4]), Side(sides[5]));
    nx = x.n;
    ny = y.n;
    nz = z.n;
    const std::size_t nc = static_cast<std::size_t>(nx) * ny * nz;
    if (nc >= (std::size_t(1) << 32)) throw std::invalid_argument("grid too large (>= 2^32 cells)");
    solid.assign(nc, 0);
    if (solid_mask) std::copy(solid_mask, solid_mask + nc, solid.begin());
  }

  std::size_t lin(int i, int j, int k) const {
    return static_cast<std::size_t>(i) + static_cast<std::size_t>(nx) *
                                             (static_cast<std::size_t>(j) +
                                              static_cast<std::size_t>(ny) * k);
  }

  // [m^3] volume of cell (i, j, k) from the axis widths (no (nz, ny, nx) array: one cache line
  // fewer per deposit target on a large grid).
  double volume(int i, int j, int k) const { return ax[0].w[i] * ax[1].w[j] * ax[2].w[k]; }

  void locate(const double* p, int c[3]) const {
    c[0] = ax[0].cell(p[0]);
    c[1] = ax[1].cell(p[1]);
    c[2] = ax[2].cell(p[2]);
  }

  // Deposit targets of one particle: up to 8 (cell index, weight) pairs over fluid cells, the
  // weights to be divided by wsum (so that they sum to 1; the division is left to the caller,
  // one per target: a separate normalisation loop here is vectorised into a wide store that the
  // next loads cannot forward from), and the target cells' volumes [m^3]. Returns the number of
  // targets (0: every candidate cell is solid).
  int targets(const double* p, bool trilinear, std::size_t cells[8], double wts[8],
              double vols[8], double& wsum) const {
    wsum = 1.0;
    int c[3];
    locate(p, c);
    if (!trilinear) {
      const std::size_t h = lin(c[0], c[1], c[2]);
      if (!solid[h]) [[likely]] {
        cells[0] = h;
        wts[0] = 1.0;
        vols[0] = volume(c[0], c[1], c[2]);
        return 1;
      }
      // Host cell solid: fall through to the fluid cells among the 8 nearest centres.
    }
    Stencil1 s[3];
    int idx[3][2];
    for (int a = 0; a < 3; ++a) {
      s[a] = centre_stencil(ax[a], c[a], p[a]);
      for (int q = 0; q < 2; ++q) {
        double f;
        // Ghost centres fold back onto the boundary cell (wall/free) or wrap (periodic): the
        // force stays inside the domain, so momentum is conserved.
        idx[a][q] = resolve_centre(ax[a], s[a].i0 + q, f);
      }
    }
    int m = 0;
    double sum = 0.0;
    std::size_t first_fluid = SIZE_MAX;  // a zero-weight fluid neighbour, in the fixed loop order
    double first_vol = 0.0;
    for (int qz = 0; qz < 2; ++qz)
      for (int qy = 0; qy < 2; ++qy)
        for (int qx = 0; qx < 2; ++qx) {
          const double wgt = (qx ? s[0].t : 1.0 - s[0].t) * (qy ? s[1].t : 1.0 - s[1].t) *
                             (qz ? s[2].t : 1.0 - s[2].t);
          const std::size_t h = lin(idx[0][qx], idx[1][qy], idx[2][qz]);
          if (solid[h]) continue;
          const double vol = volume(idx[0][qx], idx[1][qy], idx[2][qz]);
          if (first_fluid == SIZE_MAX) {
            first_fluid = h;
            first_vol = vol;
          }
          if (wgt == 0.0) continue;
          cells[m] = h;
          wts[m] = wgt;
          vols[m] = vol;
          sum += wgt;
          ++m;
        }
    if (m == 0 && first_fluid != SIZE_MAX) {
      // every weighted neighbour is solid (a centre deep in a staircase corner): the whole
      // reaction goes to the first fluid cell among the 8 nearest centres
      cells[0] = first_fluid;
      wts[0] = 1.0;
      vols[0] = first_vol;
      return 1;
    }
    wsum = sum;
    return m;
  }
};

// Below this many particles the exchange runs on one thread: the work (< ~30 us) is then of the
// order of waking a team (the crossover measured in benchmarks/coupling/results/exchange.md).
// Results do not depend on it (particles are independent). The deposit always runs on one
// thread (see there).
inline constexpr std::size_t kParallelMin = 2048;
// Particles per block of the exchange: the block's stencil arrays (~15 kB) stay in L1.
inline constexpr std::size_t kBlock = 64;

// Particle-side results of one exchange.
struct ExchangeOut {
  double* force = nullptr;     // (N,3) [N] drag on the particle
  double* re = nullptr;        // (N,)  [-] particle Reynolds number
  double* fluid_u = nullptr;   // (N,3) [m/s] gas velocity at the centre (may be null)
  double* grad = nullptr;      // (N,3,3) [1/s] velocity gradient (may be null)
};

// The 1-D stencils of one axis for the particles of a block (structure of arrays, so that each
// pass below is a short loop of independent iterations: the out-of-order core overlaps the
// dependent loads table -> faces -> centres of many particles, and the compiler can vectorise).
// Face lattice: nodes fi, fi + 1 with weights fw0, fw1, derivative weights -fd, +fd. Centre
// lattice: nodes ci0, ci1 already resolved to interior indices, the ghost factor (wall mirror
// -1) folded into the weights cw0, cw1 and derivative weights cd0, cd1.
struct AxisBlock {
  alignas(64) int fi[kBlock];
  alignas(64) int ci0[kBlock];
  alignas(64) int ci1[kBlock];
  alignas(64) double fw0[kBlock];
  alignas(64) double fw1[kBlock];
  alignas(64) double fd[kBlock];
  alignas(64) double cw0[kBlock];
  alignas(64) double cw1[kBlock];
  alignas(64) double cd0[kBlock];
  alignas(64) double cd1[kBlock];
};

// The centre-lattice stencil of particle b of a block from its lower node i0 (-1..n-1), weight
// tc of the upper node and node spacing inverse invc: the ghost nodes resolved to interior
// indices with their factors folded into the weights (wall mirror -1), as resolve_centre.
// Bit selects (select_bits, select_int): conditionals sharing one test are threaded into joins
// that GCC 12 if-converts only with AVX-512 masks.
POWDERSTREAM_LANE int select_int(bool c, int a, int b) {
  const int m = -static_cast<int>(c);
  return (a & m) | (b & ~m);
}

template <bool grad>
POWDERSTREAM_LANE void store_centre(AxisBlock& B, std::size_t b, int i0, double tc, double invc, int n,
                         int lo_idx, int hi_idx, double lo_g, double hi_g) {
  const int i1 = i0 + 1;
  const bool below = i0 < 0, above = i1 >= n;
  const double g0 = select_bits(below, lo_g, 1.0), g1 = select_bits(above, hi_g, 1.0);
  B.ci0[b] = select_int(below, lo_idx, i0);
  B.ci1[b] = select_int(above, hi_idx, i1);
  B.cw0[b] = g0 * (1.0 - tc);
  B.cw1[b] = g1 * tc;
  if constexpr (grad) {  // derivative weights: only for the gradient
    B.cd0[b] = -g0 * invc;
    B.cd1[b] = g1 * invc;
  }
}

// Stencils of axis `a` for nb particles at pos (stride 3): the face lattice (nodes c, c + 1 of
// the host cell c) and the centre lattice (same arithmetic as centre_stencil / resolve_centre,
// which the deposit uses), in selects. `exact`: the table needs
// one comparison only (AxisLocator::exact1; the loop then vectorises).
template <bool exact, bool grad>
inline void axis_block_t(const AxisLocator& A, const double* pos, std::size_t nb, AxisBlock& B) {
  const double* xf = A.xf.data();
  const double* xc = A.xc.data();
  const double* inv_w = A.inv_w.data();
  const double* inv_cd = A.inv_cd.data();
  const int* table = A.table.data();
  const double x0 = A.x0, inv_bin = A.inv_bin, smax = A.smax;
  const int nm1 = A.n - 1, n = A.n;
  const int lo_idx = A.lo_idx, hi_idx = A.hi_idx;
  const double lo_g = A.lo_g, hi_g = A.hi_g;
  const double zero = unfolded(0.0), one = unfolded(1.0);  // clamp bounds (clamp_unit)
  for (std::size_t b = 0; b < nb; ++b) {
    const double x = pos[3 * b];
    int c;
    if constexpr (exact) {  // AxisLocator::cell_fast, spelled out on local copies
      double sb = (x - x0) * inv_bin;
      sb = sb > 0.0 ? sb : 0.0;
      sb = sb < smax ? sb : smax;
      c = table[static_cast<int>(sb)];
      c += static_cast<int>(x >= xf[c + 1]) & static_cast<int>(c < nm1);
    } else {
      c = A.cell(x);
    }
    // face lattice
    double inv = inv_w[c];
    double t = (x - xf[c]) * inv;
    clamp_unit(t, inv, zero, one);
    B.fi[b] = c;
    B.fw0[b] = 1.0 - t;
    B.fw1[b] = t;
    if constexpr (grad) B.fd[b] = inv;
    // centre lattice: the centre below x (xc[c+1] is the centre of cell c)
    const int i0 = c - static_cast<int>(x < xc[c + 1]);
    double invc = inv_cd[i0 + 1];
    double tc = (x - xc[i0 + 1]) * invc;
    clamp_unit(tc, invc, zero, one);
    store_centre<grad>(B, b, i0, tc, invc, n, lo_idx, hi_idx, lo_g, hi_g);
  }
}

// The same stencils on a uniform axis (AxisLocator::uniform): the cell and the weights by
// arithmetic on s = (x - x0)/h alone, no table and no face loads. Points within round-off of a
// face may get the neighbouring cell; the interpolant is continuous there, so the value differs
// by round-off only (the deposit and locate() keep the exact face test).
template <bool grad>
inline void axis_block_uniform(const AxisLocator& A, const double* pos, std::size_t nb,
                               AxisBlock& B) {
  const double x0 = A.x0, ih = A.inv_h, sn = static_cast<double>(A.n);
  const int nm1 = A.n - 1, n = A.n;
  const int lo_idx = A.lo_idx, hi_idx = A.hi_idx;
  const double lo_g = A.lo_g, hi_g = A.hi_g;
  const double zero = unfolded(0.0), one = unfolded(1.0);  // clamp bounds (see clamp_unit)
  for (std::size_t b = 0; b < nb; ++b) {
    const double x = pos[3 * b];
    // s clamped to [-1, n + 1]: beyond that every weight is clamped anyway, and s + 1 >= 0 makes
    // the truncating int conversion a floor (std::floor would stop the vectoriser). NaN -> -1.
    double s = (x - x0) * ih;
    s = s > -1.0 ? s : -1.0;
    s = s < sn + 1.0 ? s : sn + 1.0;
    int c = static_cast<int>(s + 1.0) - 1;
    c = c < 0 ? 0 : c;
    c = c > nm1 ? nm1 : c;
    // the weight is clamped to [0, 1] (round-off at a face, or a point outside the box); the
    // derivative is 0 only outside the face lattice [0, n]
    double t = s - static_cast<double>(c);
    t = t < zero ? zero : t;
    t = t > one ? one : t;
    const double inv = (s < zero) | (s > sn) ? zero : ih;
    B.fi[b] = c;
    B.fw0[b] = 1.0 - t;
    B.fw1[b] = t;
    if constexpr (grad) B.fd[b] = inv;
    const double sc = s - 0.5;  // centre-lattice coordinate: node i at s = i + 1/2
    int i0 = static_cast<int>(sc + 1.0) - 1;
    i0 = i0 < -1 ? -1 : i0;
    i0 = i0 > nm1 ? nm1 : i0;
    double tc = sc - static_cast<double>(i0);
    tc = tc < zero ? zero : tc;
    tc = tc > one ? one : tc;
    const double invc = (sc < -1.0) | (sc > sn) ? zero : ih;
    store_centre<grad>(B, b, i0, tc, invc, n, lo_idx, hi_idx, lo_g, hi_g);
  }
}

template <bool grad>
inline void axis_block(const AxisLocator& A, const double* pos, std::size_t nb, AxisBlock& B) {
  if (A.uniform) axis_block_uniform<grad>(A, pos, nb, B);
  else if (A.exact1) axis_block_t<true, grad>(A, pos, nb, B);
  else axis_block_t<false, grad>(A, pos, nb, B);
}

// Trilinear value (and, if grad, the three derivatives: exact derivatives of the same
// interpolant) of the staggered component `comp` (0 = u on x-faces, 1 = v, 2 = w) for the nb
// particles of a block. The summation order is fixed (z outer, y inner), so every particle gets
// the same bits whatever the block, thread or vector lane.
// The trilinear blend of the 8 corner values a[qz][qy][qx]: linear in x along each row, then the
// rows weighted in y and z, in this fixed order (interp_block's derivatives reuse the same row
// values): every path gives the same bits.
POWDERSTREAM_LANE double trilinear_blend(double a000, double a001, double a010, double a011, double a100,
                              double a101, double a110, double a111, double wx0, double wx1,
                              double wy0, double wy1, double wz0, double wz1) {
  const double l00 = wx0 * a000 + wx1 * a001, l01 = wx0 * a010 + wx1 * a011;
  const double l10 = wx0 * a100 + wx1 * a101, l11 = wx0 * a110 + wx1 * a111;
  double v = wy0 * wz0 * l00;
  v += wy1 * wz0 * l01;
  v += wy0 * wz1 * l10;
  v += wy1 * wz1 * l11;
  return v;
}

template <int comp, bool grad>
inline void interp_block(const View3& f, const AxisBlock S[3], std::size_t nb, double* val,
                         double* g /* (nb, 3, 3) rows of this component, or unused */) {
  const double* data = f.data;
  const std::ptrdiff_t sk = f.sk, sj = f.sj, si = f.si;
  const AxisBlock& X = S[0];
  const AxisBlock& Y = S[1];
  const AxisBlock& Z = S[2];
  for (std::size_t b = 0; b < nb; ++b) {
    // nodes, weights and derivative weights per axis: face lattice along comp, centres across
    std::ptrdiff_t ix0, ix1, iy0, iy1, iz0, iz1;
    double wx0, wx1, wy0, wy1, wz0, wz1, dx0, dx1, dy0, dy1, dz0, dz1;
    if constexpr (comp == 0) {
      ix0 = X.fi[b]; ix1 = ix0 + 1; wx0 = X.fw0[b]; wx1 = X.fw1[b]; dx0 = -X.fd[b]; dx1 = X.fd[b];
    } else {
      ix0 = X.ci0[b]; ix1 = X.ci1[b]; wx0 = X.cw0[b]; wx1 = X.cw1[b]; dx0 = X.cd0[b]; dx1 = X.cd1[b];
    }
    if constexpr (comp == 1) {
      iy0 = Y.fi[b]; iy1 = iy0 + 1; wy0 = Y.fw0[b]; wy1 = Y.fw1[b]; dy0 = -Y.fd[b]; dy1 = Y.fd[b];
    } else {
      iy0 = Y.ci0[b]; iy1 = Y.ci1[b]; wy0 = Y.cw0[b]; wy1 = Y.cw1[b]; dy0 = Y.cd0[b]; dy1 = Y.cd1[b];
    }
    if constexpr (comp == 2) {
      iz0 = Z.fi[b]; iz1 = iz0 + 1; wz0 = Z.fw0[b]; wz1 = Z.fw1[b]; dz0 = -Z.fd[b]; dz1 = Z.fd[b];
    } else {
      iz0 = Z.ci0[b]; iz1 = Z.ci1[b]; wz0 = Z.cw0[b]; wz1 = Z.cw1[b]; dz0 = Z.cd0[b]; dz1 = Z.cd1[b];
    }
    const std::ptrdiff_t o0 = ix0 * si, o1 = ix1 * si;
    const double* r00 = data + iz0 * sk + iy0 * sj;  // rows (qz, qy)
    const double* r01 = data + iz0 * sk + iy1 * sj;
    const double* r10 = data + iz1 * sk + iy0 * sj;
    const double* r11 = data + iz1 * sk + iy1 * sj;
    const double a000 = r00[o0], a001 = r00[o1], a010 = r01[o0], a011 = r01[o1];
    const double a100 = r10[o0], a101 = r10[o1], a110 = r11[o0], a111 = r11[o1];
    val[b] = trilinear_blend(a000, a001, a010, a011, a100, a101, a110, a111, wx0, wx1, wy0, wy1,
                             wz0, wz1);
    if constexpr (grad) {
      // the blend's rows, linear in x (the same expressions: the compiler shares them)
      const double l00 = wx0 * a000 + wx1 * a001, l01 = wx0 * a010 + wx1 * a011;
      const double l10 = wx0 * a100 + wx1 * a101, l11 = wx0 * a110 + wx1 * a111;
      double gx = wy0 * wz0 * (dx0 * a000 + dx1 * a001);
      gx += wy1 * wz0 * (dx0 * a010 + dx1 * a011);
      gx += wy0 * wz1 * (dx0 * a100 + dx1 * a101);
      gx += wy1 * wz1 * (dx0 * a110 + dx1 * a111);
      double gy = dy0 * wz0 * l00;
      gy += dy1 * wz0 * l01;
      gy += dy0 * wz1 * l10;
      gy += dy1 * wz1 * l11;
      double gz = wy0 * dz0 * l00;
      gz += wy1 * dz0 * l01;
      gz += wy0 * dz1 * l10;
      gz += wy1 * dz1 * l11;
      g[9 * b + 3 * comp] = gx;
      g[9 * b + 3 * comp + 1] = gy;
      g[9 * b + 3 * comp + 2] = gz;
    }
  }
}

// Re_p, the drag law and the force for nb <= kBlock particles of a block, from the gas velocity
// at their centres (uf0, uf1, uf2), their velocities vp (stride 3) and diameters d; loops without
// calls or branches (vectorised). Returns the number of particles with a non-finite force.
template <DragLaw law>
inline std::size_t drag_rows(const double* __restrict uf0, const double* __restrict uf1,
                             const double* __restrict uf2, const double* __restrict vp,
                             const double* __restrict d, double rho_f, double mu, std::size_t nb,
                             double* __restrict f, double* __restrict reo) {
  const double kmu = 3.0 * std::numbers::pi * mu;
  const double rho_mu = rho_f / mu;  // [s/m^2] one division per call, not one per particle
  std::size_t bad = 0;
  // Re_p, then the law, then the forces: three short loops. The law's dependency chain (a
  // division and two polynomials of Schiller-Naumann's power) is long; in one loop with the rest
  // too few particles' chains were in flight at once to hide it (the same arithmetic either way).
  alignas(64) double rel[3][kBlock];  // [m/s] u_f - u_p
  for (std::size_t b = 0; b < nb; ++b) {
    const double rx = uf0[b] - vp[3 * b], ry = uf1[b] - vp[3 * b + 1], rz = uf2[b] - vp[3 * b + 2];
    rel[0][b] = rx;
    rel[1][b] = ry;
    rel[2][b] = rz;
    // Re_p = rho_f |u_f - u_p| d / mu (DESIGN section 5), computed once, used by the law.
    reo[b] = rho_mu * std::sqrt(rx * rx + ry * ry + rz * rz) * d[b];
  }
  alignas(64) double fac[kBlock];  // [-] f(Re_p)
  for (std::size_t b = 0; b < nb; ++b) fac[b] = drag_factor_t<law>(reo[b]);
  for (std::size_t b = 0; b < nb; ++b) {
    const double rx = rel[0][b], ry = rel[1][b], rz = rel[2][b];
    // F = 3 pi mu d (u_f - u_p) f(Re_p) (paper eq. 3 times the law's correction).
    const double k = kmu * d[b] * fac[b];
    const double fx = k * rx, fy = k * ry, fz = k * rz;
    f[3 * b] = fx;
    f[3 * b + 1] = fy;
    f[3 * b + 2] = fz;
    constexpr double big = 1.7976931348623157e308;  // |x| <= DBL_MAX is false for NaN and inf
    bad += static_cast<std::size_t>(!(std::fabs(fx) <= big) | !(std::fabs(fy) <= big) |
                                    !(std::fabs(fz) <= big));
  }
  return bad;
}

// One block [q0, q1) of the exchange: stencils per axis, the three components, then Re_p, the
// drag law and the force (drag_rows). Returns the number of particles with a non-finite force.
template <DragLaw law, bool grad>
inline std::size_t exchange_block(const Mesh& mesh, const View3& u, const View3& v,
                                  const View3& w, std::size_t q0, std::size_t q1,
                                  const double* pos, const double* vel, const double* diam,
                                  double rho_f, double mu, const ExchangeOut& out) {
  AxisBlock S[3];
  alignas(64) double uf[3][kBlock];
  const std::size_t nb = q1 - q0;
  for (int a = 0; a < 3; ++a) axis_block<grad>(mesh.ax[a], pos + 3 * q0 + a, nb, S[a]);
  double* g = grad ? out.grad + 9 * q0 : nullptr;
  interp_block<0, grad>(u, S, nb, uf[0], g);
  interp_block<1, grad>(v, S, nb, uf[1], g);
  interp_block<2, grad>(w, S, nb, uf[2], g);
  const double* vp = vel + 3 * q0;
  const double* d = diam + q0;
  double* f = out.force + 3 * q0;
  double* reo = out.re + q0;
  // uf[c][0..nb) were written by interp_block above; GCC cannot see that through the inlined
  // restrict arguments and warns (a false positive)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
  std::size_t bad = drag_rows<law>(uf[0], uf[1], uf[2], vp, d, rho_f, mu, nb, f, reo);
#pragma GCC diagnostic pop
  if (out.fluid_u) {
    double* o = out.fluid_u + 3 * q0;
    for (std::size_t b = 0; b < nb; ++b) {
      o[3 * b] = uf[0][b];
      o[3 * b + 1] = uf[1][b];
      o[3 * b + 2] = uf[2][b];
    }
  }
  return bad;
}

// ---------------------------------------------------------------------------------------------
// Fused exchange on a grid whose three axes are uniform (AxisLocator::uniform; the default and
// the reference cases), without the gradient. Per block of kBlock particles two loops: (1) per
// particle the stencils of the three axes in registers (the face and the centre lattice of an
// axis both from one s = (x - x0)/h: they differ by half a cell), the 24 corner loads (vector
// gathers) and the three interpolants; (2) Re_p, the drag law and the force (drag_rows, shared
// with the block path). A block whose particles all lie at least one cell inside the box
// (checked first, one short vectorised loop; the rule for a stream) takes loop (1) without the
// boundary rules (interior_point below); any other block takes it with every rule
// (uniform_point). The two give the same bits for a point inside: every operation of
// uniform_point that interior_point leaves out is a no-op there (shown at each). Splitting the
// drag off into loop (2) keeps loop (1) within the 32 vector registers.
//
// Interpolant (the contract's trilinear interpolation on each component's own lattice): nested
// linear interpolation a + t (b - a), along x on the four rows of the 8 corners, then y, then z:
// 7 lerps of 2 operations, and only the upper weight t of each axis. The same interpolant as the
// block path's weighted sum sum_q w_q a_q (interp_block, kept for graded axes and the gradient,
// whose derivatives need the weights), with rounding differences of a few ulp. Measured: 284
// instructions per 8 particles in loop (1) with the weights, the clamps of s + 1 and the int
// conversions of the block path's stencils.

// The constants of one uniform axis, copied out of the AxisLocator so the loop reads locals.
// Node indices are held as doubles (exact integers): the loops then need no integer <-> double
// conversion of 64-bit lanes, which has vector instructions only from AVX-512 on (with one in the
// loop GCC vectorises nothing on SSE2/AVX2).
using I64 = std::int64_t;
struct UniformAxis {
  double x0 = 0.0, ih = 0.0, sn = 0.0;  // [m], [1/m], [-] origin, 1/h, number of cells
  double nm1 = 0.0, lo_idx = 0.0, hi_idx = 0.0;  // [-] n - 1 and the ghost nodes' interior nodes
  double lo_g = 1.0, hi_g = 1.0;
  double minus1 = -1.0, zero = 0.0, one = 1.0;  // [-] clamp bounds, through unfolded()
  explicit UniformAxis(const AxisLocator& A)
      : x0(A.x0), ih(A.inv_h), sn(static_cast<double>(A.n)), nm1(A.n - 1.0), lo_idx(A.lo_idx),
        hi_idx(A.hi_idx), lo_g(A.lo_g), hi_g(A.hi_g), minus1(unfolded(-1.0)), zero(unfolded(0.0)),
        one(unfolded(1.0)) {}
};

// s = (x - x0)/h. The "+ 0.0" (exact; the compiler keeps it because signed zeros are honoured)
// fixes the rounding of s in both paths: without it GCC may fuse the product into a later
// subtraction in one path and not in the other.
POWDERSTREAM_LANE double axis_coordinate(double x0, double ih, double x) { return (x - x0) * ih + 0.0; }

// 1.5 * 2^52. For |v| < 2^51, v + kRound lies in [2^52, 2^53), where the spacing of doubles is 1:
// the sum is v rounded to the nearest integer (the IEEE default rounding), plus kRound, exactly,
// and its low mantissa bits hold that integer (two's complement, relative to kRound's bits).
inline constexpr double kRound = 6755399441055744.0;

// floor for |s| < 2^51 in plain IEEE operations (std::floor does not vectorise without
// -fno-trapping-math, and the int64 conversion has no vector instruction before AVX-512): s
// rounded to the nearest integer r = (s + kRound) - kRound (exact), one less where r is above s.
// The same value as std::floor for every such s, so the same bits on every instruction set.
POWDERSTREAM_LANE double floor_of(double s) {
  const double r = (s + kRound) - kRound;
  // a bit select (drag_laws.hpp): GCC sinks the r - 1 of a conditional into its arm, which then
  // is if-converted only with AVX-512 masks
  return select_bits(r > s, r - 1.0, r);
}

// The int64 value of v, an exact integer with |v| < 2^51 (an array offset formed in doubles),
// from the low bits of v + kRound: 64-bit integer lanes only (AVX2 has them; the double -> int64
// conversion it lacks).
POWDERSTREAM_LANE I64 index_of(double v) {
  return std::bit_cast<I64>(v + kRound) - std::bit_cast<I64>(kRound);
}

// Linear interpolation between a (t = 0) and b (t = 1).
POWDERSTREAM_LANE double lerp(double a, double b, double t) { return a + t * (b - a); }

// The interpolant from the 8 corner values a[qz][qy][qx]: along x on each row, then y, then z.
POWDERSTREAM_LANE double trilerp(double a000, double a001, double a010, double a011, double a100,
                      double a101, double a110, double a111, double tx, double ty, double tz) {
  const double l00 = lerp(a000, a001, tx), l01 = lerp(a010, a011, tx);
  const double l10 = lerp(a100, a101, tx), l11 = lerp(a110, a111, tx);
  return lerp(lerp(l00, l01, ty), lerp(l10, l11, ty), tz);
}

// Stencils of one point on a uniform axis, with every boundary rule. Face lattice: nodes f, f + 1
// at s = f, f + 1, upper weight t. Centre lattice: nodes at s = i + 1/2; lower node c0, upper c1
// resolved to interior indices with the ghost factors g0, g1 (wall -1, free and periodic +1),
// upper weight tc. s is clamped to [-1, n + 1] (beyond, every weight is clamped anyway; also NaN
// -> -1), nodes to the lattice, weights to [0, 1] (a point beyond the last node takes its value).
struct AxisPoint {
  double f, c0, c1;  // [-] nodes (exact integers)
  double t, tc, g0, g1;
};

POWDERSTREAM_LANE AxisPoint uniform_point(const UniformAxis& A, double x) {
  AxisPoint P;
  double s = axis_coordinate(A.x0, A.ih, x);
  s = s > A.minus1 ? s : A.minus1;
  s = s < A.sn + 1.0 ? s : A.sn + 1.0;
  double f = floor_of(s);
  f = f < A.zero ? A.zero : f;
  f = f > A.nm1 ? A.nm1 : f;
  double t = s - f;
  t = t < A.zero ? A.zero : t;  // bounds through unfolded(): literal ones are threaded into a
  t = t > A.one ? A.one : t;    // three-way join that GCC 12 if-converts only with AVX-512 masks
  const double sc = s - 0.5;
  double c = floor_of(sc);
  c = c < A.minus1 ? A.minus1 : c;
  c = c > A.nm1 ? A.nm1 : c;
  double tc = sc - c;
  tc = tc < A.zero ? A.zero : tc;
  tc = tc > A.one ? A.one : tc;
  const double c0 = c, c1 = c + 1.0;
  const bool below = c0 < 0.0, above = c1 > A.nm1;
  P.f = f;
  P.t = t;
  // bit selects: conditionals sharing one test are threaded into joins that GCC 12 if-converts
  // only with AVX-512 masks
  P.c0 = select_bits(below, A.lo_idx, c0);
  P.c1 = select_bits(above, A.hi_idx, c1);
  P.g0 = select_bits(below, A.lo_g, 1.0);
  P.g1 = select_bits(above, A.hi_g, 1.0);
  P.tc = tc;
  return P;
}

// The interpolant of one component with every rule: nodes (x0, x1), (y0, y1), (z0, z1) and their
// ghost factors (1 on the component's own face lattice). The factors are +-1, so each product
// g a is exact, and is the stored value itself where no ghost is involved. Nodes and strides
// come as doubles and the offsets are formed in doubles (exact integers below 2^51; AVX2 has no
// 64-bit integer multiply), then turned into indices by index_of.
POWDERSTREAM_LANE double trilerp_general(const double* __restrict d, double sk, double sj, double si,
                              double x0, double x1, double gx0, double gx1, double tx, double y0,
                              double y1, double gy0, double gy1, double ty, double z0, double z1,
                              double gz0, double gz1, double tz) {
  const double r00 = z0 * sk + y0 * sj, r01 = z0 * sk + y1 * sj;
  const double r10 = z1 * sk + y0 * sj, r11 = z1 * sk + y1 * sj;
  const double o0 = x0 * si, o1 = x1 * si;
  const double g00 = gz0 * gy0, g01 = gz0 * gy1, g10 = gz1 * gy0, g11 = gz1 * gy1;
  return trilerp(g00 * gx0 * d[index_of(r00 + o0)], g00 * gx1 * d[index_of(r00 + o1)],
                 g01 * gx0 * d[index_of(r01 + o0)], g01 * gx1 * d[index_of(r01 + o1)],
                 g10 * gx0 * d[index_of(r10 + o0)], g10 * gx1 * d[index_of(r10 + o1)],
                 g11 * gx0 * d[index_of(r11 + o0)], g11 * gx1 * d[index_of(r11 + o1)], tx, ty, tz);
}

// The stencils of a point at least one cell inside the box on this axis, 1 <= s <= n - 1: then
// the clamps of uniform_point are no-ops (f = floor(s) in [1, n - 1], c = floor(s - 1/2) in
// [0, n - 2], no ghost node), t = s - f and tc = (s - 1/2) - c are exact and in [0, 1), and the
// truncation is the floor (s > 0). The same bits as uniform_point in half the operations. The
// nodes come back as doubles (exact integers) for the offsets below. The truncation goes through
// 32-bit integers (s < n < 2^31): double <-> int32 has vector instructions on SSE2 and AVX2,
// double <-> int64 only on AVX-512.
struct InteriorPoint {
  double f, c0;  // [-] face and centre lower node
  double t, tc;  // [-] upper weights
};

POWDERSTREAM_LANE InteriorPoint interior_point(double x0, double ih, double x) {
  const double s = axis_coordinate(x0, ih, x);
  const double f = static_cast<double>(static_cast<std::int32_t>(s));
  const double sc = s - 0.5;
  const double c = static_cast<double>(static_cast<std::int32_t>(sc));
  return {f, c, s - f, sc - c};
}

// The 8 corners of a cell of one field at fixed offsets {0, si} + {0, sj} + {0, sk} from the
// lower corner: 8 base pointers shifted by those offsets, so the 8 loads (vector gathers) share
// one index vector, the lower corner's offset i si + j sj + k sk, formed in doubles (exact
// integers below 2^51; the vector unit has no cheap 64-bit multiply) and turned into an int64 by
// index_of (AVX2 has no double -> int64 conversion).
struct Corners {
  const double* d[8];
  double sk, sj, si;
  explicit Corners(const double* data, I64 k, I64 j, I64 i)
      : sk(static_cast<double>(k)), sj(static_cast<double>(j)), si(static_cast<double>(i)) {
    for (int q = 0; q < 8; ++q) d[q] = data + ((q & 4) ? k : 0) + ((q & 2) ? j : 0) + ((q & 1) ? i : 0);
  }
  POWDERSTREAM_LANE double value(double ix, double iy, double iz, double tx, double ty,
                                 double tz) const {
    const I64 o = index_of(iz * sk + (iy * sj + ix * si));
    return trilerp(d[0][o], d[1][o], d[2][o], d[3][o], d[4][o], d[5][o], d[6][o], d[7][o], tx, ty, tz);
  }
};

// Particles [q0, q1) on a uniform grid, no gradient. `with_u`: write the fluid velocity. The
// arrays come in as restrict parameters: the outputs never alias the fields or the inputs (the
// binding allocates or checks them), and without that promise the compiler cannot vectorise the
// corner gathers next to the force stores. Returns the number of non-finite forces.
template <DragLaw law, bool with_u>
inline std::size_t exchange_uniform_range(
    const Mesh& mesh, const View3& u, const View3& v, const View3& w, const double* __restrict ud,
    const double* __restrict vd, const double* __restrict wd, std::size_t q0, std::size_t q1,
    const double* __restrict pos, const double* __restrict vel, const double* __restrict diam,
    double rho_f, double mu, double* __restrict f, double* __restrict reo,
    double* __restrict uo) {
  const UniformAxis AX(mesh.ax[0]), AY(mesh.ax[1]), AZ(mesh.ax[2]);
  const I64 usk = u.sk, usj = u.sj, usi = u.si, vsk = v.sk, vsj = v.sj, vsi = v.si,
            wsk = w.sk, wsj = w.sj, wsi = w.si;
  const Corners U(ud, usk, usj, usi), V(vd, vsk, vsj, vsi), W(wd, wsk, wsj, wsi);
  const double dusk = U.sk, dusj = U.sj, dusi = U.si, dvsk = V.sk, dvsj = V.sj, dvsi = V.si,
               dwsk = W.sk, dwsj = W.sj, dwsi = W.si;  // the strides as doubles (general path)
  std::size_t bad = 0;
  alignas(64) double ufb[3][kBlock];
  for (std::size_t b0 = q0; b0 < q1; b0 += kBlock) {
    const std::size_t nb = std::min(kBlock, q1 - b0);
    const double* __restrict p = pos + 3 * b0;
    // pass 1: stencils and the three interpolants, in registers
    I64 outside = 0;  // 64-bit like the coordinates: one vector width in this loop
    for (std::size_t b = 0; b < nb; ++b) {
      const double sx = axis_coordinate(AX.x0, AX.ih, p[3 * b]),
                   sy = axis_coordinate(AY.x0, AY.ih, p[3 * b + 1]),
                   sz = axis_coordinate(AZ.x0, AZ.ih, p[3 * b + 2]);
      const bool in = (sx >= 1.0) & (sx <= AX.sn - 1.0) & (sy >= 1.0) & (sy <= AY.sn - 1.0) &
                      (sz >= 1.0) & (sz <= AZ.sn - 1.0);  // false for NaN
      outside |= in ? 0 : 1;
    }
    if (outside == 0) {
      // u on the x-faces (centres across), v on the y-faces, w on the z-faces
      for (std::size_t b = 0; b < nb; ++b) {
        const InteriorPoint X = interior_point(AX.x0, AX.ih, p[3 * b]);
        const InteriorPoint Y = interior_point(AY.x0, AY.ih, p[3 * b + 1]);
        const InteriorPoint Z = interior_point(AZ.x0, AZ.ih, p[3 * b + 2]);
        ufb[0][b] = U.value(X.f, Y.c0, Z.c0, X.t, Y.tc, Z.tc);
        ufb[1][b] = V.value(X.c0, Y.f, Z.c0, X.tc, Y.t, Z.tc);
        ufb[2][b] = W.value(X.c0, Y.c0, Z.f, X.tc, Y.tc, Z.t);
      }
    } else {
      for (std::size_t b = 0; b < nb; ++b) {
        const AxisPoint X = uniform_point(AX, p[3 * b]);
        const AxisPoint Y = uniform_point(AY, p[3 * b + 1]);
        const AxisPoint Z = uniform_point(AZ, p[3 * b + 2]);
        ufb[0][b] = trilerp_general(ud, dusk, dusj, dusi, X.f, X.f + 1.0, 1.0, 1.0, X.t, Y.c0, Y.c1,
                                    Y.g0, Y.g1, Y.tc, Z.c0, Z.c1, Z.g0, Z.g1, Z.tc);
        ufb[1][b] = trilerp_general(vd, dvsk, dvsj, dvsi, X.c0, X.c1, X.g0, X.g1, X.tc, Y.f, Y.f + 1.0,
                                    1.0, 1.0, Y.t, Z.c0, Z.c1, Z.g0, Z.g1, Z.tc);
        ufb[2][b] = trilerp_general(wd, dwsk, dwsj, dwsi, X.c0, X.c1, X.g0, X.g1, X.tc, Y.c0, Y.c1,
                                    Y.g0, Y.g1, Y.tc, Z.f, Z.f + 1.0, 1.0, 1.0, Z.t);
      }
    }
    // pass 2: Re_p, the drag law and the force (exchange_block's loop)
    const double* __restrict vp = vel + 3 * b0;
    const double* __restrict d = diam + b0;
    double* __restrict fo = f + 3 * b0;
    double* __restrict ro = reo + b0;
    bad += drag_rows<law>(ufb[0], ufb[1], ufb[2], vp, d, rho_f, mu, nb, fo, ro);
    if constexpr (with_u) {
      double* __restrict o = uo + 3 * b0;
      for (std::size_t b = 0; b < nb; ++b) {
        o[3 * b] = ufb[0][b];
        o[3 * b + 1] = ufb[1][b];
        o[3 * b + 2] = ufb[2][b];
      }
    }
  }
  return bad;
}

template <DragLaw law, bool grad>
inline std::size_t exchange_t(const Mesh& mesh, const View3& u, const View3& v, const View3& w,
                              std::size_t n, const double* pos, const double* vel,
                              const double* diam, double rho_f, double mu, const ExchangeOut& out) {
  const std::ptrdiff_t nblocks = static_cast<std::ptrdiff_t>((n + kBlock - 1) / kBlock);
  const bool uniform = mesh.ax[0].uniform && mesh.ax[1].uniform && mesh.ax[2].uniform;
  std::size_t bad = 0;
#pragma omp parallel for schedule(static) reduction(+ : bad) if (n >= kParallelMin)
  for (std::ptrdiff_t ib = 0; ib < nblocks; ++ib) {
    const std::size_t q0 = static_cast<std::size_t>(ib) * kBlock;
    const std::size_t q1 = std::min(n, q0 + kBlock);
    if constexpr (!grad) {
      if (uniform) {
        bad += out.fluid_u
                   ? exchange_uniform_range<law, true>(mesh, u, v, w, u.data, v.data, w.data, q0, q1, pos,
                                                       vel, diam, rho_f, mu, out.force, out.re, out.fluid_u)
                   : exchange_uniform_range<law, false>(mesh, u, v, w, u.data, v.data, w.data, q0, q1, pos,
                                                        vel, diam, rho_f, mu, out.force, out.re, nullptr);
        continue;
      }
    }
    bad += exchange_block<law, grad>(mesh, u, v, w, q0, q1, pos, vel, diam, rho_f, mu, out);
  }
  return bad;
}

// Interpolate and evaluate the drag law for N particles (OpenMP, static schedule over blocks:
// each particle is independent, so the result does not depend on the thread count). Returns the
// number of particles whose force is not finite (the driver stops the run on any).
inline std::size_t exchange(const Mesh& mesh, const View3& u, const View3& v, const View3& w,
                            std::size_t n, const double* pos, const double* vel, const double* diam,
                            double rho_f, double mu, DragLaw law, ExchangeOut out) {
  const bool grad = out.grad != nullptr;
  // one instantiation of the loops per law of the list (the law is a compile-time constant there)
  switch (law) {
#define POWDERSTREAM_DRAG_EXCHANGE(name, id)                                                          \
  case DragLaw::name:                                                                                 \
    return grad ? exchange_t<DragLaw::name, true>(mesh, u, v, w, n, pos, vel, diam, rho_f, mu, out)  \
                : exchange_t<DragLaw::name, false>(mesh, u, v, w, n, pos, vel, diam, rho_f, mu, out);
    POWDERSTREAM_DRAG_LAWS(POWDERSTREAM_DRAG_EXCHANGE)
#undef POWDERSTREAM_DRAG_EXCHANGE
  }
  throw std::invalid_argument("exchange: unknown drag law id " + std::to_string(static_cast<int>(law)) +
                              " (compiled laws: " + drag_law_list() + ")");
}

// Result of a deposit: what could not be put into a fluid cell (never silent).
struct DepositStats {
  double solid_impulse[3] = {0.0, 0.0, 0.0};  // [N] sum of forces with no fluid target
  std::size_t solid_count = 0;                // particles with no fluid target
  // [N] sum over the added contributions of f V_c rho_f, i.e. the force the added body force
  // exerts on the gas (summed per particle, then over particles in index order: deterministic)
  double deposited[3] = {0.0, 0.0, 0.0};
};

// Scratch memory of the deposit, kept between exchanges (no allocation per step once grown);
// per particle of one block of kBlock particles.
struct DepositScratch {
  std::vector<std::uint32_t> cells;  // 8 per particle: target cell (C-order linear index)
  std::vector<double> coef;          // 8 per particle: -s w / (V_c rho_f) [1/kg] of the target
  std::vector<std::uint8_t> cnt;     // number of targets per particle (0: all solid)
  std::vector<double> dep;           // 3 per particle: f V_c rho_f added for it [N]
  std::vector<std::uint32_t> touched;  // cells written since the last clear (with repeats)
  void reserve(std::size_t n) {
    if (cnt.size() < n) {
      cells.resize(8 * n);
      coef.resize(8 * n);
      cnt.resize(n);
      dep.resize(3 * n);
    }
  }
};

// Zero the body force in the cells written by the deposits since the last clear (the rest of the
// array is zero already): O(particles) instead of O(cells) per exchange.
inline void clear_touched(double* bf, DepositScratch& scr) {
  for (const std::uint32_t h : scr.touched) {
    bf[3 * static_cast<std::size_t>(h)] = 0.0;
    bf[3 * static_cast<std::size_t>(h) + 1] = 0.0;
    bf[3 * static_cast<std::size_t>(h) + 2] = 0.0;
  }
  scr.touched.clear();
}

// Targets of particle q and its contribution: writes cells/coef (the factor c = -s w/(V rho_f)
// of paper eq. 4 per target) and returns the count; d[3] = sum_m (c_m F) V_m rho_f, the force the
// added body force exerts on the gas, evaluated exactly as it is added.
inline int deposit_one(const Mesh& mesh, const double* p, const double* F, double sc, double rho_f,
                       bool trilinear, std::uint32_t* cells, double* coef, double d[3]) {
  const double inv_rho = 1.0 / rho_f;
  if (!trilinear) {  // the paper's deposit, host cell fluid: the common case, inline
    const int i = mesh.ax[0].cell(p[0]), j = mesh.ax[1].cell(p[1]), k = mesh.ax[2].cell(p[2]);
    const std::size_t h = mesh.lin(i, j, k);
    if (!mesh.solid[h]) [[likely]] {
      const double vol = mesh.volume(i, j, k);
      const double c = -sc * 1.0 * inv_rho / vol;  // weight 1, as in the general path below
      cells[0] = static_cast<std::uint32_t>(h);
      coef[0] = c;
      for (int a = 0; a < 3; ++a) d[a] = 0.0 + (c * F[a]) * vol * rho_f;
      return 1;
    }
  }
  std::size_t c8[8];
  double w8[8], v8[8], wsum;
  const int m = mesh.targets(p, trilinear, c8, w8, v8, wsum);
  d[0] = d[1] = d[2] = 0.0;
  for (int r = 0; r < m; ++r) {
    cells[r] = static_cast<std::uint32_t>(c8[r]);
    // f = -F w / (V_c rho_f) (paper eq. 4, with the deposit weight w and the time fraction s).
    const double c = -sc * (w8[r] / wsum) * inv_rho / v8[r];
    coef[r] = c;
    for (int a = 0; a < 3; ++a) d[a] += (c * F[a]) * v8[r] * rho_f;
  }
  return m;
}

// AxisLocator::cell_fast on plain values (no object, no closure: the loop below then reads locals
// only, which the vectoriser needs to see that the stores cannot change them).
POWDERSTREAM_LANE int cell_of(double x, double x0, double inv_bin, double smax, int nm1, const int* table,
                   const double* xf) {
  double s = (x - x0) * inv_bin;
  s = s > 0.0 ? s : 0.0;
  s = s < smax ? s : smax;
  int c = table[static_cast<int>(s)];
  c += static_cast<int>(x >= xf[c + 1]) & static_cast<int>(c < nm1);
  return c;
}

// The host cell on a uniform axis by arithmetic, i = floor((x - x0)/h), and the fraction t = s -
// i of s = (x - x0)/h folded into the running min and max (tmin, tmax) of the point's three axes
// (t = 0 outside the axis and for NaN). Where 1e-9 < t < 1 - 1e-9 that is the cell of the exact
// face test: the faces lie within 1e-12 h of x0 + i h (AxisLocator::uniform) and s carries a few
// ulp of rounding (< 1e-12 for n < 10^3 cells), so such a point is on the same side of the stored
// face as of x0 + i h. (Min and max, not min(t, 1 - t): arithmetic on t here, next to the 32-bit
// cells, stopped GCC 12's vectoriser.)
POWDERSTREAM_LANE int cell_of_uniform(double x, double x0, double ih, double sn, double zero, double& tmin,
                           double& tmax) {
  double s = (x - x0) * ih;
  s = s > zero ? s : zero;  // also NaN -> 0, t = 0 (zero = 0 through unfolded())
  s = s < sn ? s : sn;
  const int c = static_cast<int>(s);
  const double t = s - static_cast<double>(c);
  tmin = tmin < t ? tmin : t;
  tmax = tmax > t ? tmax : t;
  return c;
}

// Host cells of nb particles for the "cell" deposit (every axis exact1): linear cell index h,
// coefficient c = -s 1 / (V_c rho_f) and the force on the gas (c F) V_c rho_f [N], as
// deposit_one's inline case computes them (the caller checks the solid mask: a byte gather would
// stop the vectoriser). One loop without calls: vectorised. `uniform`: three uniform axes, the
// cells by arithmetic (cell_of_uniform; 3.2 against 5.4 ns per particle for a stream on the
// default grid); it returns false if a point lies within 1e-9 of a cell from a face (or outside
// the box), and the caller then redoes the block with uniform = false (the table and the face
// test), which gives the same cells, and so the same bits, for every other point. With
// uniform = false it returns true.
template <bool scaled, bool uniform>
inline bool cell_block_t(const Mesh& mesh, const double* __restrict pos,
                         const double* __restrict scale, const double* __restrict force,
                         std::size_t nb, double rho_f, std::uint32_t* __restrict hb,
                         double* __restrict cb, double* __restrict db) {
  const double inv_rho = 1.0 / rho_f;
  const AxisLocator &X = mesh.ax[0], &Y = mesh.ax[1], &Z = mesh.ax[2];
  const double* __restrict xf = X.xf.data();
  const double* __restrict yf = Y.xf.data();
  const double* __restrict zf = Z.xf.data();
  const double* __restrict wx = X.w.data();
  const double* __restrict wy = Y.w.data();
  const double* __restrict wz = Z.w.data();
  const int* __restrict tx = X.table.data();
  const int* __restrict ty = Y.table.data();
  const int* __restrict tz = Z.table.data();
  const std::uint32_t nx = static_cast<std::uint32_t>(mesh.nx), ny = static_cast<std::uint32_t>(mesh.ny);
  const double x0x = X.x0, x0y = Y.x0, x0z = Z.x0;
  const double ibx = X.inv_bin, iby = Y.inv_bin, ibz = Z.inv_bin;
  const double smx = X.smax, smy = Y.smax, smz = Z.smax;
  const int nmx = X.n - 1, nmy = Y.n - 1, nmz = Z.n - 1;
  const double ihx = X.inv_h, ihy = Y.inv_h, ihz = Z.inv_h;
  // clamp bounds through unfolded(): (int)(double)n = n would be threaded like a literal
  double snx = 0.0, sny = 0.0, snz = 0.0, zero = 0.0;
  if constexpr (uniform) {
    snx = unfolded(X.n);
    sny = unfolded(Y.n);
    snz = unfolded(Z.n);
    zero = unfolded(0.0);
  }
  // the fractions go to arrays and are tested after the loop: a reduction or a comparison
  // result beside the 32-bit cells inside it stopped GCC 12's vectoriser
  alignas(64) double tminb[kBlock], tmaxb[kBlock];
  for (std::size_t b = 0; b < nb; ++b) {
    int i, j, k;
    if constexpr (uniform) {
      double tmin = 1.0, tmax = 0.0;
      i = cell_of_uniform(pos[3 * b], x0x, ihx, snx, zero, tmin, tmax);
      j = cell_of_uniform(pos[3 * b + 1], x0y, ihy, sny, zero, tmin, tmax);
      k = cell_of_uniform(pos[3 * b + 2], x0z, ihz, snz, zero, tmin, tmax);
      tminb[b] = tmin;
      tmaxb[b] = tmax;
    } else {
      i = cell_of(pos[3 * b], x0x, ibx, smx, nmx, tx, xf);
      j = cell_of(pos[3 * b + 1], x0y, iby, smy, nmy, ty, yf);
      k = cell_of(pos[3 * b + 2], x0z, ibz, smz, nmz, tz, zf);
    }
    const std::uint32_t h = static_cast<std::uint32_t>(i) +
                            nx * (static_cast<std::uint32_t>(j) + ny * static_cast<std::uint32_t>(k));
    const double vol = wx[i] * wy[j] * wz[k];
    double sc = 1.0;
    if constexpr (scaled) sc = scale[b];
    const double c = -sc * 1.0 * inv_rho / vol;
    hb[b] = h;
    cb[b] = c;
    for (int a = 0; a < 3; ++a) db[3 * b + a] = 0.0 + (c * force[3 * b + a]) * vol * rho_f;
  }
  if constexpr (!uniform) return true;
  double lo = 1.0, hi = 0.0;
  for (std::size_t b = 0; b < nb; ++b) {
    lo = lo < tminb[b] ? lo : tminb[b];
    hi = hi > tmaxb[b] ? hi : tmaxb[b];
  }
  return (lo > 1e-9) & (hi < 1.0 - 1e-9);
}

// Host cells, coefficients and deposited forces of nb particles (every axis exact1).
inline void cell_block(const Mesh& mesh, bool uniform, const double* pos, const double* scale,
                       const double* force, std::size_t nb, double rho_f, std::uint32_t* hb,
                       double* cb, double* db) {
  if (scale) {
    if (!uniform || !cell_block_t<true, true>(mesh, pos, scale, force, nb, rho_f, hb, cb, db))
      cell_block_t<true, false>(mesh, pos, scale, force, nb, rho_f, hb, cb, db);
  } else {
    if (!uniform || !cell_block_t<false, true>(mesh, pos, scale, force, nb, rho_f, hb, cb, db))
      cell_block_t<false, false>(mesh, pos, scale, force, nb, rho_f, hb, cb, db);
  }
}

// Add the reaction -F_p * scale_p / (V_c rho_f) [m/s^2] of N particles into the cell-centred
// body-force array bf (nz, ny, nx, 3), C-contiguous. scale_p [-] is the fraction of the CFD
// step over which the force acted (1 for a particle present for the whole step; null = 1).
//
// One thread, in blocks of kBlock particles: first the targets of the block (the "cell" deposit's
// host cells in one vectorised pass, by arithmetic on uniform axes), prefetching the body-force
// entries they will update so that the cache misses of a scattered stream overlap, then the
// additions in particle-index order. Every cell therefore receives its contributions in index
// order: the same bits for any thread count. (Threaded versions cost more than they saved:
// benchmarks/coupling/results/exchange.md.)
inline DepositStats deposit(const Mesh& mesh, std::size_t n, const double* pos, const double* force,
                            const double* scale, double rho_f, bool trilinear, double* bf,
                            DepositScratch& scr) {
  DepositStats st;
  scr.reserve(kBlock);
  std::uint32_t* cells = scr.cells.data();
  double* coef = scr.coef.data();
  std::uint8_t* cnt = scr.cnt.data();
  double* dep = scr.dep.data();
  scr.touched.reserve(scr.touched.size() + (trilinear ? 8 : 1) * n);
  const bool fast_cell = !trilinear && mesh.ax[0].exact1 && mesh.ax[1].exact1 && mesh.ax[2].exact1;
  const bool uniform = mesh.ax[0].uniform && mesh.ax[1].uniform && mesh.ax[2].uniform;
  const std::uint8_t* solid = mesh.solid.data();
  for (std::size_t q0 = 0; q0 < n; q0 += kBlock) {
    const std::size_t q1 = std::min(n, q0 + kBlock);
    if (fast_cell) {
      // host cells, coefficients and deposited forces in one vectorised pass (deposit_one's
      // inline arithmetic, so the same bits), then the solid check and the prefetch of the
      // body-force entries; a block whose host cells are all fluid (the rule) is added in one
      // short loop, a block with a solid host cell goes through the general path below
      alignas(64) std::uint32_t hb[kBlock];
      alignas(64) double cb[kBlock], db[3 * kBlock];
      const std::size_t nb = q1 - q0;
      cell_block(mesh, uniform, pos + 3 * q0, scale ? scale + q0 : nullptr, force + 3 * q0, nb, rho_f, hb,
                 cb, db);
      bool any_solid = false;
      for (std::size_t b = 0; b < nb; ++b) {
        any_solid |= solid[hb[b]] != 0;
        __builtin_prefetch(bf + 3 * static_cast<std::size_t>(hb[b]), 1);
      }
      if (!any_solid) [[likely]] {
        const std::size_t t0 = scr.touched.size();
        scr.touched.resize(t0 + nb);
        std::uint32_t* tch = scr.touched.data() + t0;
        const double* F = force + 3 * q0;
        for (std::size_t b = 0; b < nb; ++b) {
          const std::size_t h = hb[b];
          const double c = cb[b];
          bf[3 * h] += c * F[3 * b];
          bf[3 * h + 1] += c * F[3 * b + 1];
          bf[3 * h + 2] += c * F[3 * b + 2];
          tch[b] = hb[b];
          for (int a = 0; a < 3; ++a) st.deposited[a] += db[3 * b + a];
        }
        continue;
      }
      for (std::size_t q = q0; q < q1; ++q) {
        const std::size_t b = q - q0;
        if (solid[hb[b]]) [[unlikely]] {
          const double sc = scale ? scale[q] : 1.0;
          cnt[b] = static_cast<std::uint8_t>(deposit_one(mesh, pos + 3 * q, force + 3 * q, sc, rho_f,
                                                         false, cells + 8 * b, coef + 8 * b, dep + 3 * b));
        } else {
          cells[8 * b] = hb[b];
          coef[8 * b] = cb[b];
          for (int a = 0; a < 3; ++a) dep[3 * b + a] = db[3 * b + a];
          cnt[b] = 1;
        }
      }
    } else {
      for (std::size_t q = q0; q < q1; ++q) {
        const double sc = scale ? scale[q] : 1.0;
        const std::size_t b = q - q0;
        cnt[b] = static_cast<std::uint8_t>(deposit_one(mesh, pos + 3 * q, force + 3 * q, sc, rho_f,
                                                       trilinear, cells + 8 * b, coef + 8 * b, dep + 3 * b));
        for (int r = 0; r < cnt[b]; ++r)
          __builtin_prefetch(bf + 3 * static_cast<std::size_t>(cells[8 * b + r]), 1);
      }
    }
    for (std::size_t q = q0; q < q1; ++q) {
      const std::size_t b = q - q0;
      for (int r = 0; r < cnt[b]; ++r) {
        const std::size_t h = cells[8 * b + r];
        const double c = coef[8 * b + r];
        bf[3 * h] += c * force[3 * q];
        bf[3 * h + 1] += c * force[3 * q + 1];
        bf[3 * h + 2] += c * force[3 * q + 2];
        scr.touched.push_back(cells[8 * b + r]);
      }
      for (int a = 0; a < 3; ++a) st.deposited[a] += dep[3 * b + a];
      if (cnt[b] == 0) {
        const double sc = scale ? scale[q] : 1.0;
        ++st.solid_count;
        for (int a = 0; a < 3; ++a) st.solid_impulse[a] += sc * force[3 * q + a];
      }
    }
  }
  return st;
}

}  // namespace powderstream::coupling
