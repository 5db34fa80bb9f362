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
//   4. the drag force F by a named law (small inline functions below);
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
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <numbers>
#include <stdexcept>
#include <string>
#include <vector>

#ifdef _OPENMP
#include <omp.h>
#endif

#include "cfd/grid.hpp"

namespace powderstream::coupling {

using cfd::Side;

// ---------------------------------------------------------------------------------------------
// Drag laws. Each is a pure function of what the coupling computed once per particle:
// the relative velocity magnitude is carried in Re_p. They return the factor f(Re_p) by which
// the drag exceeds Stokes drag, F = 3 pi mu d (u_f - u_p) * f(Re_p).

enum class DragLaw : int { stokes = 0, schiller_naumann = 1 };

// Stokes drag (paper eq. 3): F = 3 pi mu d (u_f - u_p), f = 1. Exact for Re_p -> 0
// (Stokes 1851); low by 1.4-7x at the Re_p = 4-200 of a DED stream (DESIGN section 5).
inline double stokes_factor(double /*re*/) { return 1.0; }

// Schiller & Naumann (1933), Z. Ver. Dtsch. Ing. 77:318: C_D = 24/Re (1 + 0.15 Re^0.687) for
// Re_p < 1000, i.e. F = Stokes x (1 + 0.15 Re_p^0.687). Beyond Re_p = 1000 the Newton regime
// C_D = 0.44 is used (Clift, Grace & Weber 1978, "Bubbles, drops and particles", table 5.2), i.e.
// F / F_Stokes = C_D Re / 24 = 0.44 Re / 24; the two meet within 0.4% at Re = 1000.
inline double schiller_naumann_factor(double re) {
  if (re < 1000.0) return 1.0 + 0.15 * std::pow(re, 0.687);
  return 0.44 * re / 24.0;
}

inline double drag_factor(DragLaw law, double re) {
  return law == DragLaw::stokes ? stokes_factor(re) : schiller_naumann_factor(re);
}

inline DragLaw drag_law_from_name(const std::string& name) {
  if (name == "stokes") return DragLaw::stokes;
  if (name == "schiller_naumann") return DragLaw::schiller_naumann;
  throw std::invalid_argument("unknown drag law '" + name + "' (stokes, schiller_naumann)");
}

// ---------------------------------------------------------------------------------------------
// Cell location along one graded axis in O(1): a uniform table of bins no wider than the
// smallest cell holds, for each bin, the cell that contains the bin's lower end; a point is
// then at most one cell further (bin width <= min cell width).
struct AxisLocator {
  std::vector<double> xf;      // [m] n+1 face coordinates
  std::vector<double> xc;      // [m] n+2 centres incl. the two ghost centres (index c+1)
  std::vector<int> table;      // bin -> first candidate cell
  std::vector<double> inv_w;   // [1/m] n: 1 / width of cell i (face-lattice spacing)
  std::vector<double> inv_cd;  // [1/m] n+1: 1 / (xc[i0+1] - xc[i0]) for i0 = -1..n-1 (index i0+1)
  double x0 = 0.0, inv_bin = 0.0;
  int n = 0;
  Side lo = Side::free, hi = Side::free;

  AxisLocator() = default;
  AxisLocator(const cfd::Axis& a, Side lo_, Side hi_) : xf(a.faces), xc(a.centre), n(a.n),
                                                        lo(lo_), hi(hi_) {
    double hmin = a.width[1];
    for (int i = 1; i <= n; ++i) hmin = std::min(hmin, a.width[i]);
    const double len = xf[n] - xf[0];
    // Bins no wider than the finest cell; capped so a pathological grading cannot blow memory
    // (beyond the cap the forward walk below takes a few more steps, still exact).
    const std::size_t nbins = std::min<std::size_t>(
        std::max<std::size_t>(1, static_cast<std::size_t>(std::ceil(len / hmin))), 1u << 20);
    inv_w.resize(n);
    for (int i = 0; i < n; ++i) inv_w[i] = 1.0 / a.width[i + 1];
    inv_cd.resize(n + 1);
    for (int i = 0; i <= n; ++i) inv_cd[i] = 1.0 / (xc[i + 1] - xc[i]);
    x0 = xf[0];
    inv_bin = static_cast<double>(nbins) / len;
    table.resize(nbins + 1);
    int c = 0;
    for (std::size_t b = 0; b <= nbins; ++b) {
      const double xb = x0 + static_cast<double>(b) / inv_bin;
      while (c < n - 1 && xb >= xf[c + 1]) ++c;
      table[b] = c;
    }
  }

  // Cell i with xf[i] <= x < xf[i+1], clamped to [0, n-1] for points outside the axis.
  // Branch-free in the common case: the bin gives the cell or the one below it (bin width <=
  // finest cell), and a comparison adds 0 or 1 (a data-dependent branch here would be
  // mispredicted half the time for a random stream).
  int cell(double x) const {
    double s = (x - x0) * inv_bin;
    s = s > 0.0 ? s : 0.0;  // also maps NaN to 0
    const double smax = static_cast<double>(table.size() - 1);
    s = s < smax ? s : smax;
    int c = table[static_cast<std::size_t>(s)];
    c += static_cast<int>(x >= xf[c + 1]) & static_cast<int>(c < n - 1);
    if (c < n - 1 && x >= xf[c + 1]) [[unlikely]] {  // only after the table cap (extreme grading)
      while (c < n - 1 && x >= xf[c + 1]) ++c;
    }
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

// Face lattice (nodes at xf[0..n]); cell = the host cell of x.
inline Stencil1 face_stencil(const AxisLocator& A, int cell, double x) {
  Stencil1 s;
  s.i0 = cell;
  s.dinv = A.inv_w[cell];
  double t = (x - A.xf[cell]) * s.dinv;
  if (t < 0.0) { t = 0.0; s.dinv = 0.0; }
  if (t > 1.0) { t = 1.0; s.dinv = 0.0; }
  s.t = t;
  return s;
}

// Centre lattice (nodes at the centres, ghost centres beyond the first and last).
inline Stencil1 centre_stencil(const AxisLocator& A, int cell, double x) {
  Stencil1 s;
  // Lower node: the centre below x (xc[c+1] is the centre of cell c); branch-free.
  const int i0 = cell - static_cast<int>(x < A.xc[cell + 1]);
  s.dinv = A.inv_cd[i0 + 1];
  double t = (x - A.xc[i0 + 1]) * s.dinv;
  if (t < 0.0) { t = 0.0; s.dinv = 0.0; }
  if (t > 1.0) { t = 1.0; s.dinv = 0.0; }
  s.i0 = i0;
  s.t = t;
  return s;
}

// A centre-lattice node index in [-1, n] mapped to an interior index and a factor
// (ghost value = factor * interior value): wall -> mirror (-1), free -> copy (+1),
// periodic -> the opposite side (+1).
inline int resolve_centre(const AxisLocator& A, int i, double& factor) {
  factor = 1.0;
  if (i < 0) {
    if (A.lo == Side::periodic) return A.n - 1;
    if (A.lo == Side::wall) factor = -1.0;
    return 0;
  }
  if (i >= A.n) {
    if (A.hi == Side::periodic) return 0;
    if (A.hi == Side::wall) factor = -1.0;
    return A.n - 1;
  }
  return i;
}

// A strided read-only 3-D view [k][j][i] (numpy strides in elements).
struct View3 {
  const double* data = nullptr;
  std::ptrdiff_t sk = 0, sj = 0, si = 0;
  int nk = 0, nj = 0, ni = 0;
  double at(int k, int j, int i) const { return data[k * sk + j * sj + i * si]; }
};

// Per-particle result of the interpolation.
struct Sample {
  double u[3];     // [m/s] gas velocity at the centre
  double g[3][3];  // [1/s] velocity gradient, g[a][b] = d u_a / d x_b
};

// The geometry the exchange needs: the three axis locators and the solid mask.
class Mesh {
 public:
  AxisLocator ax[3];
  int nx = 0, ny = 0, nz = 0;
  std::vector<std::uint8_t> solid;  // (nz, ny, nx), C order, 1 = solid
  std::vector<double> vol;          // (nz, ny, nx) [m^3] cell volumes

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
    solid.assign(nc, 0);
    if (solid_mask) std::copy(solid_mask, solid_mask + nc, solid.begin());
    if (nc >= (std::size_t(1) << 32)) throw std::invalid_argument("grid too large (>= 2^32 cells)");
    vol.resize(nc);
    for (int k = 0; k < nz; ++k)
      for (int j = 0; j < ny; ++j)
        for (int i = 0; i < nx; ++i)
          vol[lin(i, j, k)] = x.dx(i) * y.dx(j) * z.dx(k);
  }

  std::size_t lin(int i, int j, int k) const {
    return static_cast<std::size_t>(i) + static_cast<std::size_t>(nx) *
                                             (static_cast<std::size_t>(j) +
                                              static_cast<std::size_t>(ny) * k);
  }

  void locate(const double* p, int c[3]) const {
    c[0] = ax[0].cell(p[0]);
    c[1] = ax[1].cell(p[1]);
    c[2] = ax[2].cell(p[2]);
  }

  // Both 1-D stencils of one axis (face lattice and centre lattice), resolved to storage
  // indices; the ghost factors of the centre lattice (wall mirror -1) are folded into its
  // weights. Computed once per particle and shared by the three components.
  struct AxisStencils {
    int fi[2], ci[2];      // face-lattice and centre-lattice node indices (interior)
    double fw[2], cw[2];   // linear weights (centre: times the ghost factor)
    double fd[2], cd[2];   // derivative weights [1/m] (centre: times the ghost factor)
  };

  void axis_stencils(int a, int cell, double x, AxisStencils& S) const {
    const AxisLocator& A = ax[a];
    const Stencil1 f = face_stencil(A, cell, x);
    S.fi[0] = f.i0;
    S.fi[1] = f.i0 + 1;
    S.fw[0] = 1.0 - f.t;
    S.fw[1] = f.t;
    S.fd[0] = -f.dinv;
    S.fd[1] = f.dinv;
    const Stencil1 c = centre_stencil(A, cell, x);
    double g0, g1;
    S.ci[0] = resolve_centre(A, c.i0, g0);
    S.ci[1] = resolve_centre(A, c.i0 + 1, g1);
    S.cw[0] = g0 * (1.0 - c.t);
    S.cw[1] = g1 * c.t;
    S.cd[0] = -g0 * c.dinv;
    S.cd[1] = g1 * c.dinv;
  }

  // Trilinear value of one staggered component `comp` (0 = u on x-faces, ...) and, if grad, its
  // three derivatives (exact derivatives of the same trilinear interpolant). comp and grad are
  // compile-time so the lattice choice and the gradient vanish from the loop.
  template <int comp, bool grad>
  static void interp_component(const View3& f, const AxisStencils S[3], double& val, double* d) {
    const int* ix = comp == 0 ? S[0].fi : S[0].ci;
    const int* iy = comp == 1 ? S[1].fi : S[1].ci;
    const int* iz = comp == 2 ? S[2].fi : S[2].ci;
    const double* wx = comp == 0 ? S[0].fw : S[0].cw;
    const double* wy = comp == 1 ? S[1].fw : S[1].cw;
    const double* wz = comp == 2 ? S[2].fw : S[2].cw;
    const double* dx = comp == 0 ? S[0].fd : S[0].cd;
    const double* dy = comp == 1 ? S[1].fd : S[1].cd;
    const double* dz = comp == 2 ? S[2].fd : S[2].cd;
    const std::ptrdiff_t o0 = ix[0] * f.si, o1 = ix[1] * f.si;
    double v = 0.0, gx = 0.0, gy = 0.0, gz = 0.0;
    for (int qz = 0; qz < 2; ++qz)
      for (int qy = 0; qy < 2; ++qy) {
        const double* row = f.data + iz[qz] * f.sk + iy[qy] * f.sj;
        const double a0 = row[o0], a1 = row[o1];
        const double lx = wx[0] * a0 + wx[1] * a1;  // linear in x along this row
        v += wy[qy] * wz[qz] * lx;
        if constexpr (grad) {
          gx += wy[qy] * wz[qz] * (dx[0] * a0 + dx[1] * a1);
          gy += dy[qy] * wz[qz] * lx;
          gz += wy[qy] * dz[qz] * lx;
        }
      }
    val = v;
    if constexpr (grad) {
      d[0] = gx;
      d[1] = gy;
      d[2] = gz;
    }
  }

  void sample(const View3& u, const View3& v, const View3& w, const double* p, bool grad,
              Sample& out) const {
    int c[3];
    locate(p, c);
    AxisStencils S[3];
    for (int a = 0; a < 3; ++a) axis_stencils(a, c[a], p[a], S[a]);
    if (grad) {
      interp_component<0, true>(u, S, out.u[0], out.g[0]);
      interp_component<1, true>(v, S, out.u[1], out.g[1]);
      interp_component<2, true>(w, S, out.u[2], out.g[2]);
    } else {
      interp_component<0, false>(u, S, out.u[0], nullptr);
      interp_component<1, false>(v, S, out.u[1], nullptr);
      interp_component<2, false>(w, S, out.u[2], nullptr);
    }
  }

  // Deposit targets of one particle: up to 8 (cell index, weight) pairs, weights summing to 1
  // over fluid cells. Returns the number of targets (0: every candidate cell is solid).
  int targets(const double* p, bool trilinear, std::size_t cells[8], double wts[8]) const {
    int c[3];
    locate(p, c);
    if (!trilinear) {
      const std::size_t h = lin(c[0], c[1], c[2]);
      if (!solid[h]) {
        cells[0] = h;
        wts[0] = 1.0;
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
    for (int qz = 0; qz < 2; ++qz)
      for (int qy = 0; qy < 2; ++qy)
        for (int qx = 0; qx < 2; ++qx) {
          const double wgt = (qx ? s[0].t : 1.0 - s[0].t) * (qy ? s[1].t : 1.0 - s[1].t) *
                             (qz ? s[2].t : 1.0 - s[2].t);
          const std::size_t h = lin(idx[0][qx], idx[1][qy], idx[2][qz]);
          if (solid[h]) continue;
          if (first_fluid == SIZE_MAX) first_fluid = h;
          if (wgt == 0.0) continue;
          cells[m] = h;
          wts[m] = wgt;
          sum += wgt;
          ++m;
        }
    if (m == 0 && first_fluid != SIZE_MAX) {
      // every weighted neighbour is solid (a centre deep in a staircase corner): the whole
      // reaction goes to the first fluid cell among the 8 nearest centres
      cells[0] = first_fluid;
      wts[0] = 1.0;
      return 1;
    }
    for (int q = 0; q < m; ++q) wts[q] /= sum;
    return m;
  }
};

// Below this many particles the kernels run on one thread: the work (< ~0.1 ms) is smaller than
// the cost of waking a team on a loaded machine. Results do not depend on it (see deposit).
inline constexpr std::size_t kParallelMin = 8192;

// Particle-side results of one exchange.
struct ExchangeOut {
  double* force = nullptr;     // (N,3) [N] drag on the particle
  double* re = nullptr;        // (N,)  [-] particle Reynolds number
  double* fluid_u = nullptr;   // (N,3) [m/s] gas velocity at the centre (may be null)
  double* grad = nullptr;      // (N,3,3) [1/s] velocity gradient (may be null)
};

// Interpolate and evaluate the drag law for N particles (OpenMP, static schedule: each
// particle is independent, so the result does not depend on the thread count).
inline void exchange(const Mesh& mesh, const View3& u, const View3& v, const View3& w,
                     std::size_t n, const double* pos, const double* vel, const double* diam,
                     double rho_f, double mu, DragLaw law, ExchangeOut out) {
  const bool grad = out.grad != nullptr;
#pragma omp parallel for schedule(static) if (n >= kParallelMin)
  for (std::ptrdiff_t q = 0; q < static_cast<std::ptrdiff_t>(n); ++q) {
    Sample s{};
    mesh.sample(u, v, w, pos + 3 * q, grad, s);
    const double rx = s.u[0] - vel[3 * q], ry = s.u[1] - vel[3 * q + 1],
                 rz = s.u[2] - vel[3 * q + 2];
    const double d = diam[q];
    // Re_p = rho_f |u_f - u_p| d / mu (DESIGN section 5), computed once, used by the law.
    const double re = rho_f * std::sqrt(rx * rx + ry * ry + rz * rz) * d / mu;
    // F = 3 pi mu d (u_f - u_p) f(Re_p) (paper eq. 3 times the law's correction).
    const double k = 3.0 * std::numbers::pi * mu * d * drag_factor(law, re);
    out.force[3 * q] = k * rx;
    out.force[3 * q + 1] = k * ry;
    out.force[3 * q + 2] = k * rz;
    out.re[q] = re;
    if (out.fluid_u)
      for (int a = 0; a < 3; ++a) out.fluid_u[3 * q + a] = s.u[a];
    if (grad)
      for (int a = 0; a < 3; ++a)
        for (int b = 0; b < 3; ++b) out.grad[9 * q + 3 * a + b] = s.g[a][b];
  }
}

// Result of a deposit: what could not be put into a fluid cell (never silent).
struct DepositStats {
  double solid_impulse[3] = {0.0, 0.0, 0.0};  // [N] sum of forces with no fluid target
  std::size_t solid_count = 0;                // particles with no fluid target
  // [N] sum over the added contributions of f V_c rho_f, i.e. the force the added body force
  // exerts on the gas (summed per particle, then over particles in index order: deterministic)
  double deposited[3] = {0.0, 0.0, 0.0};
};

// Scratch memory of the deposit, kept between exchanges (no allocation per step once grown).
struct DepositScratch {
  std::vector<std::uint32_t> cells;  // 8 per particle: target cell (C-order linear index)
  std::vector<double> wts;           // 8 per particle: weight, summing to 1 over the targets
  std::vector<std::uint8_t> cnt;     // number of targets per particle (0: all solid)
  std::vector<double> dep;           // 3 per particle: f V_c rho_f added for it [N]
  std::vector<std::uint32_t> touched;  // cells written since the last clear (with repeats)
  void reserve(std::size_t n) {
    if (cnt.size() < n) {
      cells.resize(8 * n);
      wts.resize(8 * n);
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

// Add the reaction -F_p * scale_p / (V_c rho_f) [m/s^2] of N particles into the cell-centred
// body-force array bf (nz, ny, nx, 3), C-contiguous. scale_p [-] is the fraction of the CFD
// step over which the force acted (1 for a particle present for the whole step; null = 1).
//
// Determinism: the array is split into slabs of z-planes, one per thread; every thread scans
// all particles in their index order and adds only into its own slab, so each cell receives
// its contributions in particle order whatever the thread count (bit-identical results).
inline DepositStats deposit(const Mesh& mesh, std::size_t n, const double* pos, const double* force,
                            const double* scale, double rho_f, bool trilinear, double* bf,
                            DepositScratch& scr) {
  DepositStats st;
  scr.reserve(n);
  std::uint32_t* cells = scr.cells.data();
  double* wts = scr.wts.data();
  std::uint8_t* cnt = scr.cnt.data();
  // Targets once per particle (parallel, independent), and what each particle adds:
  // sum_m (-s w_m F / (V_m rho_f)) V_m rho_f, evaluated as the kernel below adds it.
  double* dep = scr.dep.data();
  const double inv_rho0 = 1.0 / rho_f;
  const double* vol0 = mesh.vol.data();
#pragma omp parallel for schedule(static) if (n >= kParallelMin)
  for (std::ptrdiff_t q = 0; q < static_cast<std::ptrdiff_t>(n); ++q) {
    std::size_t c8[8];
    const int m = mesh.targets(pos + 3 * q, trilinear, c8, &wts[8 * q]);
    const double sc = scale ? scale[q] : 1.0;
    double d[3] = {0.0, 0.0, 0.0};
    for (int r = 0; r < m; ++r) {
      cells[8 * q + r] = static_cast<std::uint32_t>(c8[r]);
      const double c = -sc * wts[8 * q + r] * inv_rho0 / vol0[c8[r]];
      for (int a = 0; a < 3; ++a) d[a] += (c * force[3 * q + a]) * vol0[c8[r]] * rho_f;
    }
    for (int a = 0; a < 3; ++a) dep[3 * q + a] = d[a];
    cnt[q] = static_cast<std::uint8_t>(m);
  }
  for (std::size_t q = 0; q < n; ++q) {
    for (int a = 0; a < 3; ++a) st.deposited[a] += dep[3 * q + a];
    for (int r = 0; r < cnt[q]; ++r) scr.touched.push_back(cells[8 * q + r]);
  }
  const std::size_t plane = static_cast<std::size_t>(mesh.nx) * mesh.ny;
  const double inv_rho = 1.0 / rho_f;
  const double* vol = mesh.vol.data();
#pragma omp parallel if (n >= kParallelMin)
  {
#ifdef _OPENMP
    const int nt = omp_get_num_threads(), tid = omp_get_thread_num();
#else
    const int nt = 1, tid = 0;
#endif
    const std::size_t k0 = static_cast<std::size_t>(mesh.nz) * tid / nt,
                      k1 = static_cast<std::size_t>(mesh.nz) * (tid + 1) / nt;
    const std::size_t lo = k0 * plane, hi = k1 * plane;
    for (std::size_t q = 0; q < n; ++q) {
      const double sc = scale ? scale[q] : 1.0;
      for (int m = 0; m < cnt[q]; ++m) {
        const std::size_t h = cells[8 * q + m];
        if (h < lo || h >= hi) continue;
        // f = -F w / (V_c rho_f) (paper eq. 4, with the deposit weight w).
        const double c = -sc * wts[8 * q + m] * inv_rho / vol[h];
        bf[3 * h] += c * force[3 * q];
        bf[3 * h + 1] += c * force[3 * q + 1];
        bf[3 * h + 2] += c * force[3 * q + 2];
      }
    }
  }
  for (std::size_t q = 0; q < n; ++q)
    if (cnt[q] == 0) {
      const double sc = scale ? scale[q] : 1.0;
      ++st.solid_count;
      for (int a = 0; a < 3; ++a) st.solid_impulse[a] += sc * force[3 * q + a];
    }
  return st;
}

}  // namespace powderstream::coupling
