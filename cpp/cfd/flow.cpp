// SPDX-License-Identifier: GPL-3.0-or-later
// PISO finite-volume solver on the staggered grid (see flow.hpp for the scheme).
#include "cfd/flow.hpp"

#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <sstream>

namespace powderstream::cfd {

namespace {
constexpr std::uint8_t kNotSolved = kFixed | kFreeBC | kDup;

// Limited value at a control-volume face, upwind U, downwind D, second upwind UU; theta is the
// weight of D in the linear interpolant (1/2 on a uniform grid). Van Leer's limiter (van Leer
// 1974, J. Comput. Phys. 14:361, the "harmonic" limiter; the limiter psi(r) = (r + |r|)/(1 + |r|)
// of Sweby 1984, SIAM J. Numer. Anal. 21:995) in the form
//   phi_f = phi_U + psi(r) (phi_lin - phi_U),   r = (phi_U - phi_UU) / (phi_D - phi_U),
// i.e. phi_f = phi_U + theta 2ab/(a+b) for ab > 0 (else phi_U), a = U - UU, b = D - U: the linear
// interpolant where the profile is smooth (psi(1) = 1, second order), first-order upwind at an
// extremum (r <= 0), and always between U and D (|increment| <= |b|, clipped for theta > 1/2 on
// graded grids), so a face value never creates a new extremum.
inline double van_leer(double U, double D, double UU, double theta) {
  const double a = U - UU, b = D - U;
  if (!(a * b > 0.0)) return U;
  double inc = theta * 2.0 * a * b / (a + b);
  if (std::fabs(inc) > std::fabs(b)) inc = b;
  return U + inc;
}

// Deterministic max over a per-thread static split of the (j,k) rows.
template <class F>
double max_rows(int ny, int nz, bool par, F&& row_max) {
  const long rows = static_cast<long>(ny) * nz;
  const int nt = omp_get_max_threads();
  std::vector<double> part(nt, 0.0);
#pragma omp parallel num_threads(nt) if (par)
  {
    const int t = omp_get_thread_num(), tn = omp_get_num_threads();
    double m = 0.0;
    for (long r = rows * t / tn; r < rows * (t + 1) / tn; ++r)
      m = std::max(m, row_max(static_cast<int>(r % ny), static_cast<int>(r / ny)));
    part[t] = m;
  }
  double m = 0.0;
  for (double v : part) m = std::max(m, v);  // max is order independent; NaN is caught below
  return m;
}
}  // namespace

Flow::Flow(Grid grid, FlowParams p_, std::array<int, 6> sides_,
           std::array<std::array<double, 3>, 6> wv, const std::vector<std::uint8_t>& solid_in)
    : g(std::move(grid)), prm(p_), sides(sides_), wall_vel(wv) {
  if (prm.correctors < 1) throw std::invalid_argument("PISO needs at least 1 corrector");
  for (int a = 0; a < 3; ++a) {
    const bool plo = sides[2 * a] == static_cast<int>(Side::periodic);
    const bool phi_ = sides[2 * a + 1] == static_cast<int>(Side::periodic);
    if (plo != phi_) throw std::invalid_argument("periodic must be set on both sides of an axis");
  }
  const Axis* ax[3] = {&g.ax, &g.ay, &g.az};
  for (int a = 0; a < 3; ++a) {
    const Axis& A = *ax[a];
    const int na = A.n;
    h[a].assign(na + 2, 0.0);
    ih[a].assign(na + 2, 0.0);
    id[a].assign(na + 2, 0.0);
    tw[a].assign(na + 2, 0.0);
    for (int i = -1; i <= na; ++i) {
      h[a][i + 1] = A.width[i + 1];
      ih[a][i + 1] = 1.0 / A.width[i + 1];
    }
    for (int f = 0; f <= na; ++f) {
      id[a][f + 1] = 1.0 / A.cdist[f];
      tw[a][f + 1] = 0.5 * A.width[f] / A.cdist[f];  // weight of cell f at face f
    }
    active[a] = !(A.periodic && na == 1);
    if (A.periodic && na > 1 && na % 2 != 0)
      throw std::invalid_argument("a periodic axis needs an even number of cells (red-black "
                                  "pressure smoother across the seam)");
  }
  const std::size_t N = g.size;
  for (int c = 0; c < 3; ++c) {
    vel[c].assign(N, 0.0);
    old[c].assign(N, 0.0);
    base[c].assign(N, 0.0);
    til[c].assign(N, 0.0);
    flag[c].assign(N, 0);
  }
  p.assign(N, 0.0);
  p_old.assign(N, 0.0);
  phi.assign(N, 0.0);
  rhs.assign(N, 0.0);
  pb.assign(N, 0.0);
  extra.assign(N, 0.0);
  force.assign(g.cells() * 3, 0.0);
  solid.assign(N, 0);
  if (solid_in.size() != g.cells()) throw std::invalid_argument("solid mask size != cells");
  for (int k = 0; k < g.nz; ++k)
    for (int j = 0; j < g.ny; ++j)
      for (int i = 0; i < g.nx; ++i)
        solid[g.index(i, j, k)] = solid_in[(static_cast<std::size_t>(k) * g.ny + j) * g.nx + i] ? 1 : 0;
  // Periodic ghost copies of the solid mask (so seam faces see their true neighbours).
  for (int a = 0; a < 3; ++a) {
    if (sides[2 * a] != static_cast<int>(Side::periodic)) continue;
    for (int q = -1; q <= n((a + 2) % 3); ++q)
      for (int r = -1; r <= n((a + 1) % 3); ++r) {
        int lo[3], hi[3], in0[3], inn[3];
        lo[a] = -1; hi[a] = n(a); in0[a] = 0; inn[a] = n(a) - 1;
        lo[(a + 1) % 3] = hi[(a + 1) % 3] = in0[(a + 1) % 3] = inn[(a + 1) % 3] = r;
        lo[(a + 2) % 3] = hi[(a + 2) % 3] = in0[(a + 2) % 3] = inn[(a + 2) % 3] = q;
        solid[g.index(lo[0], lo[1], lo[2])] = solid[g.index(inn[0], inn[1], inn[2])];
        solid[g.index(hi[0], hi[1], hi[2])] = solid[g.index(in0[0], in0[1], in0[2])];
      }
  }
  build_flags();
  for (int c = 0; c < 3; ++c) iap[c].assign(N, 0.0);
  build_ap(prm.max_dt);
  build_poisson();
  coef_dt_ = prm.max_dt;
  fill_ghosts(vel);
}

// a_P of each face: 1/dt plus nu times the diagonal of the viscous stencil (two-point fluxes
// through the six faces of the face's control volume; a mirrored neighbour inside the solid
// counts twice). Free-boundary faces take the a_P of their interior neighbour face.
void Flow::build_ap(double dt) {
  const double nu = prm.nu;
  for (int c = 0; c < 3; ++c) {
    const int t[2] = {(c + 1) % 3, (c + 2) % 3};
    const long sc = stride(c);
    double* IA = iap[c].data();
    const std::uint8_t* fl = flag[c].data();
    const int mx = g.nx + (c == 0), my = g.ny + (c == 1), mz = g.nz + (c == 2);
    for (int k = 0; k < mz; ++k)
      for (int j = 0; j < my; ++j)
        for (int i = 0; i < mx; ++i) {
          const int ia[3] = {i, j, k};
          const long P = g.index(i, j, k);
          const std::uint8_t f = fl[P];
          if (f & (kFixed | kDup | kFreeBC)) {
            IA[P] = dt;
            continue;
          }
          const int ic = ia[c];
          double d = (ih[c][ic + 1] + ih[c][ic]) * id[c][ic + 1];
          for (int q = 0; q < 2; ++q) {
            const int jt = ia[t[q]];
            const double wN = id[t[q]][jt + 2] * ih[t[q]][jt + 1];
            const double wS = id[t[q]][jt + 1] * ih[t[q]][jt + 1];
            d += wN * ((f & (q == 0 ? kMirT0Hi : kMirT1Hi)) ? 2.0 : 1.0);
            d += wS * ((f & (q == 0 ? kMirT0Lo : kMirT1Lo)) ? 2.0 : 1.0);
          }
          IA[P] = 1.0 / (1.0 / dt + nu * d);
        }
    // Periodic duplicates: the a_P of face 0. Free-boundary faces: that of the neighbouring
    // interior face.
    for (int k = 0; k < mz; ++k)
      for (int j = 0; j < my; ++j)
        for (int i = 0; i < mx; ++i) {
          const long P = g.index(i, j, k);
          if (fl[P] & kDup) IA[P] = IA[P - static_cast<long>(n(c)) * sc];
        }
    for (int k = 0; k < mz; ++k)
      for (int j = 0; j < my; ++j)
        for (int i = 0; i < mx; ++i) {
          const int ia[3] = {i, j, k};
          const long P = g.index(i, j, k);
          if (!(fl[P] & kFreeBC) || n(c) < 2) continue;
          const long Q = ia[c] == 0 ? P + sc : P - sc;
          if (!(fl[Q] & kNotSolved)) IA[P] = IA[Q];
        }
  }
}

std::size_t Flow::bytes() const {
  std::size_t s = 0;
  for (int c = 0; c < 3; ++c)
    s += sizeof(double) * (vel[c].size() + old[c].size() + base[c].size() + til[c].size() +
                           iap[c].size()) +
         flag[c].size();
  s += sizeof(double) * (p.size() + p_old.size() + phi.size() + rhs.size() + pb.size() +
                         extra.size() + force.size()) +
       solid.size();
  return s + poisson.bytes();
}

void Flow::build_flags() {
  for (int c = 0; c < 3; ++c) {
    std::fill(flag[c].begin(), flag[c].end(), 0);
    const long sc = stride(c);
    const int t0 = (c + 1) % 3, t1 = (c + 2) % 3;
    const Side lo = static_cast<Side>(sides[2 * c]), hi = static_cast<Side>(sides[2 * c + 1]);
    // First pass: fixed / free / dup / inside.
    for (int k = 0; k < g.nz + (c == 2); ++k)
      for (int j = 0; j < g.ny + (c == 1); ++j)
        for (int i = 0; i < g.nx + (c == 0); ++i) {
          const int ia[3] = {i, j, k};
          const long P = g.index(i, j, k);
          const int f = ia[c];
          std::uint8_t fl = 0;
          const bool sL = solid[P - sc] != 0, sR = solid[P] != 0;
          if (f == 0 || f == n(c)) {
            const Side s = f == 0 ? lo : hi;
            if (s == Side::periodic) {
              if (f == n(c)) fl |= kDup;
              if (sL || sR) fl |= kFixed;
            } else if (s == Side::wall) {
              fl |= kFixed;
            } else {  // free
              const bool sin = f == 0 ? sR : sL;
              fl |= sin ? kFixed : kFreeBC;
            }
          } else if (sL || sR) {
            fl |= kFixed;
            if (sL && sR) fl |= kInside;
          }
          flag[c][P] = fl;
        }
    // Second pass: mirror bits of solved faces whose tangential neighbour lies inside the solid.
    for (int k = 0; k < g.nz + (c == 2); ++k)
      for (int j = 0; j < g.ny + (c == 1); ++j)
        for (int i = 0; i < g.nx + (c == 0); ++i) {
          const int ia[3] = {i, j, k};
          const long P = g.index(i, j, k);
          if (flag[c][P] & kNotSolved) continue;
          const int ts[2] = {t0, t1};
          for (int q = 0; q < 2; ++q) {
            const int t = ts[q];
            const long st = stride(t);
            if (ia[t] > 0 && (flag[c][P - st] & kInside)) flag[c][P] |= (q == 0 ? kMirT0Lo : kMirT1Lo);
            if (ia[t] < n(t) - 1 && (flag[c][P + st] & kInside))
              flag[c][P] |= (q == 0 ? kMirT0Hi : kMirT1Hi);
          }
        }
    (void)sc;
  }
}

void Flow::build_poisson() {
  const std::size_t N = g.size;
  std::vector<double> cf[3];
  for (int c = 0; c < 3; ++c) cf[c].assign(N, 0.0);
  std::fill(extra.begin(), extra.end(), 0.0);
  for (int c = 0; c < 3; ++c) {
    const int t0 = (c + 1) % 3, t1 = (c + 2) % 3;
    const long sc = stride(c);
    for (int k = 0; k < g.nz + (c == 2); ++k)
      for (int j = 0; j < g.ny + (c == 1); ++j)
        for (int i = 0; i < g.nx + (c == 0); ++i) {
          const int ia[3] = {i, j, k};
          const long P = g.index(i, j, k);
          const std::uint8_t fl = flag[c][P];
          const double area = h[t0][ia[t0] + 1] * h[t1][ia[t1] + 1];
          if (fl & kFreeBC) {
            // Dirichlet total pressure at the boundary face, half a cell from the centre.
            const long cell = ia[c] == 0 ? P : P - sc;
            const int ic = ia[c] == 0 ? 0 : n(c) - 1;
            extra[cell] += 2.0 * area * ih[c][ic + 1] * iap[c][P];
            continue;
          }
          if (fl & kFixed) continue;
          if (!active[c]) continue;
          if (fl & kDup) {
            long P0 = P - static_cast<long>(n(c)) * sc;
            if (flag[c][P0] & kFixed) continue;
          }
          cf[c][P] = area * id[c][ia[c] + 1] * iap[c][P];
        }
  }
  const bool per[3] = {sides[0] == static_cast<int>(Side::periodic) && active[0],
                       sides[2] == static_cast<int>(Side::periodic) && active[1],
                       sides[4] == static_cast<int>(Side::periodic) && active[2]};
  poisson.setup(g.nx, g.ny, g.nz, per, cf[0], cf[1], cf[2], extra, solid);
}

void Flow::set_wall_velocity(int side, std::array<double, 3> v) {
  wall_vel.at(side) = v;
  fill_ghosts(vel);
}

void Flow::finalize_fixed() { fill_ghosts(vel); }

void Flow::fill_ghosts(std::vector<double>* v) {
  for (int a = 0; a < 3; ++a) {
    const int na = n(a);
    const int b1 = (a + 1) % 3, b2 = (a + 2) % 3;
    const Side slo = static_cast<Side>(sides[2 * a]), shi = static_cast<Side>(sides[2 * a + 1]);
    for (int c = 0; c < 3; ++c) {
      double* x = v[c].data();
      const double wlo = wall_vel[2 * a][c], whi = wall_vel[2 * a + 1][c];
#pragma omp parallel for schedule(static) if (parallel())
      for (int q = -1; q <= n(b2); ++q)
        for (int r = -1; r <= n(b1); ++r) {
          int I[3];
          I[b1] = r;
          I[b2] = q;
          auto at = [&](int ia) {
            I[a] = ia;
            return g.index(I[0], I[1], I[2]);
          };
          const long gl = at(-1), f0 = at(0), fl = at(na - 1), gh = at(na);
          if (slo == Side::periodic) {
            x[gl] = x[fl];
            x[gh] = x[f0];
            continue;
          }
          if (c == a) {
            // Normal component: faces 0 and n are boundary faces (slot n is face n).
            if (slo == Side::wall) x[f0] = wlo;
            if (shi == Side::wall) x[gh] = whi;
            x[gl] = x[f0];
          } else {
            x[gl] = slo == Side::wall ? 2.0 * wlo - x[f0] : x[f0];
            x[gh] = shi == Side::wall ? 2.0 * whi - x[fl] : x[fl];
          }
        }
    }
  }
}

void Flow::face_forces(double dt) {
  const double* F = force.data();
  for (int c = 0; c < 3; ++c) {
    const long sc = stride(c);
    const int nc = n(c);
    const bool per = sides[2 * c] == static_cast<int>(Side::periodic);
    double* B = base[c].data();
    const double* U = old[c].data();
    const std::uint8_t* fl = flag[c].data();
    const double* hc = h[c].data() + 1;
    const int mx = g.nx + (c == 0), my = g.ny + (c == 1), mz = g.nz + (c == 2);
#pragma omp parallel for collapse(2) schedule(static) if (parallel())
    for (int k = 0; k < mz; ++k)
      for (int j = 0; j < my; ++j)
        for (int i = 0; i < mx; ++i) {
          const long P = g.index(i, j, k);
          B[P] = U[P] / dt;
          if (fl[P] & kNotSolved) continue;
          int ia[3] = {i, j, k};
          const int f = ia[c];
          int lo[3] = {i, j, k};
          lo[c] = f == 0 ? (per ? nc - 1 : 0) : f - 1;
          const std::size_t cR = (static_cast<std::size_t>(k) * g.ny + j) * g.nx + i;
          const std::size_t cL = (static_cast<std::size_t>(lo[2]) * g.ny + lo[1]) * g.nx + lo[0];
          const double hl = hc[f - 1], hr = hc[f];
          const double fc = (F[3 * cL + c] * hl + F[3 * cR + c] * hr) / (hl + hr);
          B[P] += fc;
          (void)sc;
        }
  }
}

// U~ = (u^n/dt + f + nu (off-diagonal viscous part) - div(u u)) / a_P on the solved faces;
// fixed faces keep their value.
void Flow::hop(double dt) {
  (void)dt;
  const double nu = prm.nu;
  const bool lim = prm.convection == kLimited;
  const bool par = parallel();
  for (int c = 0; c < 3; ++c) {
    const int t[2] = {(c + 1) % 3, (c + 2) % 3};
    const long sc = stride(c);
    const long st[2] = {stride(t[0]), stride(t[1])};
    const double* U = vel[c].data();
    const double* V[2] = {vel[t[0]].data(), vel[t[1]].data()};
    const double* B = base[c].data();
    double* O = til[c].data();
    const double* IA = iap[c].data();
    const std::uint8_t* fl = flag[c].data();
    const double* ihc = ih[c].data() + 1;
    const double* idc = id[c].data() + 1;
    const double* twc = tw[c].data() + 1;
    const double* iht[2] = {ih[t[0]].data() + 1, ih[t[1]].data() + 1};
    const double* idt[2] = {id[t[0]].data() + 1, id[t[1]].data() + 1};
    const double* twt[2] = {tw[t[0]].data() + 1, tw[t[1]].data() + 1};
    const int mx = g.nx + (c == 0), my = g.ny + (c == 1), mz = g.nz + (c == 2);
    const int nc = n(c);
    const bool perc = sides[2 * c] == static_cast<int>(Side::periodic);
    const int ntt[2] = {n(t[0]), n(t[1])};
    const bool pert[2] = {sides[2 * t[0]] == static_cast<int>(Side::periodic),
                          sides[2 * t[1]] == static_cast<int>(Side::periodic)};
#pragma omp parallel for collapse(2) schedule(static) if (par)
    for (int k = 0; k < mz; ++k)
      for (int j = 0; j < my; ++j) {
        const long P0 = g.index(0, j, k);
        const int jk[3] = {0, j, k};
        for (int i = 0; i < mx; ++i) {
          const long P = P0 + i;
          const std::uint8_t f = fl[P];
          if (f & kNotSolved) {
            O[P] = U[P];
            continue;
          }
          const int ic = c == 0 ? i : jk[c];
          const double uP = U[P], uE = U[P + sc], uW = U[P - sc];
          // Along the component's own axis: control volume between the two cell centres, whose
          // faces (the cell centres ic - 1, ic) are midway between the velocity faces.
          double conv;
          if (!lim) {
            conv = 0.25 * ((uP + uE) * (uP + uE) - (uW + uP) * (uW + uP)) * idc[ic];
          } else {
            const double FE = 0.5 * (uP + uE), FW = 0.5 * (uW + uP);  // advecting [m/s]
            // Second upwind neighbours (faces ic + 2, ic - 2): periodic wrap, or none beyond
            // the padded range (then the face is first-order upwind, see van_leer()).
            double uEE = uE, uWW = uW;
            if (FE < 0.0) {
              if (ic + 2 <= nc) uEE = U[P + 2 * sc];
              else if (perc) uEE = U[P + 2 * sc - static_cast<long>(nc) * sc];
            }
            if (FW >= 0.0) {
              if (ic - 2 >= -1) uWW = U[P - 2 * sc];
              else if (perc) uWW = U[P - 2 * sc + static_cast<long>(nc) * sc];
            }
            const double pE = FE >= 0.0 ? van_leer(uP, uE, uW, 0.5) : van_leer(uE, uP, uEE, 0.5);
            const double pW = FW >= 0.0 ? van_leer(uW, uP, uWW, 0.5) : van_leer(uP, uW, uE, 0.5);
            conv = (FE * pE - FW * pW) * idc[ic];
          }
          // Off-diagonal part of the viscous term (its diagonal is in a_P).
          double off = (uE * ihc[ic] + uW * ihc[ic - 1]) * idc[ic];
          const double tc = twc[ic];
          for (int q = 0; q < 2; ++q) {
            const int ta = t[q];
            const int jt = ta == 0 ? i : jk[ta];
            const long s = st[q];
            double uN = U[P + s], uS = U[P - s];
            // Mirror at a solid face (no-slip with the stored wall velocity u_w): the ghost
            // 2 u_w - u_P contributes 2 u_w off the diagonal and its -u_P to a_P.
            double oN = uN, oS = uS;
            if (f) {
              if (f & (q == 0 ? kMirT0Hi : kMirT1Hi)) {
                uN = 2.0 * uN - uP;
                oN = 2.0 * U[P + s];
              }
              if (f & (q == 0 ? kMirT0Lo : kMirT1Lo)) {
                uS = 2.0 * uS - uP;
                oS = 2.0 * U[P - s];
              }
            }
            const double* Vt = V[q];
            const double vN = (1.0 - tc) * Vt[P - sc + s] + tc * Vt[P + s];
            const double vS = (1.0 - tc) * Vt[P - sc] + tc * Vt[P];
            const double tN = twt[q][jt + 1], tS = twt[q][jt];
            double uNf = (1.0 - tN) * uP + tN * uN;
            double uSf = (1.0 - tS) * uS + tS * uP;
            if (lim) {
              // Limited values at the faces N, S of the control volume; a face on the solid
              // (mirror) keeps the linear value, which is the wall velocity there.
              const std::uint8_t mHi = q == 0 ? kMirT0Hi : kMirT1Hi, mLo = q == 0 ? kMirT0Lo : kMirT1Lo;
              const int ntq = ntt[q];
              if (!(f & mHi)) {
                if (vN >= 0.0) {
                  uNf = van_leer(uP, uN, uS, tN);
                } else {
                  double uNN = uN;  // second upwind neighbour (cell jt + 2)
                  if (jt + 2 <= ntq) {
                    uNN = U[P + 2 * s];
                    if (fl[P + s] & mHi) uNN = 2.0 * uNN - uN;  // mirror behind N
                  } else if (pert[q]) {
                    uNN = U[P + 2 * s - static_cast<long>(ntq) * s];
                  }
                  uNf = van_leer(uN, uP, uNN, 1.0 - tN);
                }
              }
              if (!(f & mLo)) {
                if (vS >= 0.0) {
                  double uSS = uS;  // second upwind neighbour (cell jt - 2)
                  if (jt - 2 >= -1) {
                    uSS = U[P - 2 * s];
                    if (fl[P - s] & mLo) uSS = 2.0 * uSS - uS;
                  } else if (pert[q]) {
                    uSS = U[P - 2 * s + static_cast<long>(ntq) * s];
                  }
                  uSf = van_leer(uS, uP, uSS, tS);
                } else {
                  uSf = van_leer(uP, uS, uN, 1.0 - tS);
                }
              }
            }
            conv += (vN * uNf - vS * uSf) * iht[q][jt];
            off += (oN * idt[q][jt + 1] + oS * idt[q][jt]) * iht[q][jt];
          }
          O[P] = (B[P] + nu * off - conv) * IA[P];
        }
      }
    const int b1 = (c + 1) % 3, b2 = (c + 2) % 3;
    // Periodic duplicate faces (face n = face 0): the divergence of the last cell uses them.
    if (sides[2 * c] == static_cast<int>(Side::periodic)) {
#pragma omp parallel for schedule(static) if (parallel())
      for (int q = 0; q < n(b2); ++q)
        for (int r = 0; r < n(b1); ++r) {
          int I[3];
          I[b1] = r;
          I[b2] = q;
          I[c] = nc;
          const long P = g.index(I[0], I[1], I[2]);
          O[P] = O[P - static_cast<long>(nc) * sc];
        }
    }
    // Free-boundary normal faces: zero-gradient U~ (copy of the neighbouring face).
    for (int side = 0; side < 2; ++side) {
      if (sides[2 * c + side] != static_cast<int>(Side::free)) continue;
#pragma omp parallel for schedule(static) if (parallel())
      for (int q = 0; q < n(b2); ++q)
        for (int r = 0; r < n(b1); ++r) {
          int I[3];
          I[b1] = r;
          I[b2] = q;
          I[c] = side == 0 ? 0 : nc;
          const long P = g.index(I[0], I[1], I[2]);
          if (!(fl[P] & kFreeBC)) continue;
          const long Q = side == 0 ? P + sc : P - sc;
          O[P] = nc > 1 ? O[Q] : U[P];
        }
    }
  }
}

// Total pressure on free boundaries (paper Fig. 4, kinematic): p0 on outflow, p0 - |u|^2/2 on
// inflow, decided from the face velocity at the start of the step. Stored in the ghost slot.
void Flow::free_bc_pressure() {
  for (int a = 0; a < 3; ++a) {
    const int b1 = (a + 1) % 3, b2 = (a + 2) % 3;
    for (int side = 0; side < 2; ++side) {
      if (sides[2 * a + side] != static_cast<int>(Side::free)) continue;
      const double* Ua = old[a].data();
#pragma omp parallel for schedule(static) if (parallel())
      for (int q = 0; q < n(b2); ++q)
        for (int r = 0; r < n(b1); ++r) {
          int I[3];
          I[b1] = r;
          I[b2] = q;
          I[a] = side == 0 ? 0 : n(a) - 1;
          const long cell = g.index(I[0], I[1], I[2]);
          const long ghost = side == 0 ? cell - stride(a) : cell + stride(a);
          const long face = side == 0 ? cell : cell + stride(a);
          const double un = side == 0 ? -Ua[face] : Ua[face];  // outward normal velocity
          const double p0 = prm.p0[2 * a + side];
          double pv = p0;
          if (un < 0.0) {
            double q2 = 0.0;
            for (int c = 0; c < 3; ++c) {
              const double uc = 0.5 * (old[c][cell] + old[c][cell + stride(c)]);
              q2 += uc * uc;
            }
            pv = p0 - 0.5 * q2;
          }
          pb[ghost] = pv;
        }
    }
  }
}

double Flow::assemble_rhs(double dt) {
  const double *U = til[0].data(), *V = til[1].data(), *W = til[2].data();
  const double *hx = h[0].data() + 1, *hy = h[1].data() + 1, *hz = h[2].data() + 1;
  double* b = rhs.data();
  const std::uint8_t* so = solid.data();
  const long sy = g.sy, sz = g.sz;
  // Besides b = -V div U~: 1e-3 of the norm of the cell sums of |face flux| (a floor of the
  // pressure residual's normalisation, see Poisson::solve); summed per thread in fixed order.
  const long rows = static_cast<long>(g.ny) * g.nz;
  const int nt = omp_get_max_threads();
  std::vector<double> part(nt, 0.0);
#pragma omp parallel num_threads(nt) if (parallel())
  {
    const int t = omp_get_thread_num(), tn = omp_get_num_threads();
    double acc = 0.0;
    for (long r = rows * t / tn; r < rows * (t + 1) / tn; ++r) {
      const int j = static_cast<int>(r % g.ny), k = static_cast<int>(r / g.ny);
      const long P0 = g.index(0, j, k);
      const double ax = hy[j] * hz[k];
      for (int i = 0; i < g.nx; ++i) {
        const long P = P0 + i;
        if (so[P]) {
          b[P] = 0.0;
          continue;
        }
        const double ay = hx[i] * hz[k], az = hx[i] * hy[j];
        b[P] = -((U[P + 1] - U[P]) * ax + (V[P + sy] - V[P]) * ay + (W[P + sz] - W[P]) * az);
        const double F = (std::fabs(U[P + 1]) + std::fabs(U[P])) * ax +
                         (std::fabs(V[P + sy]) + std::fabs(V[P])) * ay +
                         (std::fabs(W[P + sz]) + std::fabs(W[P])) * az;
        acc += F * F;
      }
    }
    part[t] = acc;
  }
  double fs = 0.0;
  for (double v : part) fs += v;
  // Dirichlet contributions of the free-boundary faces: c_b * (dt p_b).
  for (int a = 0; a < 3; ++a) {
    const int b1 = (a + 1) % 3, b2 = (a + 2) % 3;
    for (int side = 0; side < 2; ++side) {
      if (sides[2 * a + side] != static_cast<int>(Side::free)) continue;
      const std::uint8_t* fl = flag[a].data();
#pragma omp parallel for schedule(static) if (parallel())
      for (int q = 0; q < n(b2); ++q)
        for (int r = 0; r < n(b1); ++r) {
          int I[3];
          I[b1] = r;
          I[b2] = q;
          I[a] = side == 0 ? 0 : n(a) - 1;
          const long cell = g.index(I[0], I[1], I[2]);
          const long face = side == 0 ? cell : cell + stride(a);
          if (!(fl[face] & kFreeBC)) continue;
          const long ghost = side == 0 ? cell - stride(a) : cell + stride(a);
          const double area = h[b1][I[b1] + 1] * h[b2][I[b2] + 1];
          b[cell] += 2.0 * area * ih[a][I[a] + 1] * iap[a][face] * pb[ghost];
        }
    }
  }
  return 1e-3 * std::sqrt(fs);
}

// u = U~ - grad(p) / a_P on solved and free-boundary faces; p ghosts: periodic copies and, on
// free boundaries, 2 p_b - p_P so that the two-point gradient is (p_b - p_P)/(h/2).
void Flow::correct(const std::vector<double>& ph_in) {
  std::vector<double>& ph = const_cast<std::vector<double>&>(ph_in);
  double* x = ph.data();
  for (int a = 0; a < 3; ++a) {
    const int na = n(a);
    const int b1 = (a + 1) % 3, b2 = (a + 2) % 3;
    const bool per = sides[2 * a] == static_cast<int>(Side::periodic);
#pragma omp parallel for schedule(static) if (parallel())
    for (int q = -1; q <= n(b2); ++q)
      for (int r = -1; r <= n(b1); ++r) {
        int I[3];
        I[b1] = r;
        I[b2] = q;
        I[a] = -1;
        const long gl = g.index(I[0], I[1], I[2]);
        I[a] = 0;
        const long c0 = g.index(I[0], I[1], I[2]);
        I[a] = na - 1;
        const long cl = g.index(I[0], I[1], I[2]);
        I[a] = na;
        const long gh = g.index(I[0], I[1], I[2]);
        if (per) {
          x[gl] = x[cl];
          x[gh] = x[c0];
        } else {
          x[gl] = sides[2 * a] == static_cast<int>(Side::free) ? 2.0 * phib_[gl] - x[c0] : x[c0];
          x[gh] = sides[2 * a + 1] == static_cast<int>(Side::free) ? 2.0 * phib_[gh] - x[cl] : x[cl];
        }
      }
  }
  for (int c = 0; c < 3; ++c) {
    const long sc = stride(c);
    const double* T = til[c].data();
    double* U = vel[c].data();
    const std::uint8_t* fl = flag[c].data();
    const double* idc = id[c].data() + 1;
    const double* IA = iap[c].data();
    const int mx = g.nx + (c == 0), my = g.ny + (c == 1), mz = g.nz + (c == 2);
#pragma omp parallel for collapse(2) schedule(static) if (parallel())
    for (int k = 0; k < mz; ++k)
      for (int j = 0; j < my; ++j) {
        const long P0 = g.index(0, j, k);
        const int jk[3] = {0, j, k};
        for (int i = 0; i < mx; ++i) {
          const long P = P0 + i;
          const std::uint8_t f = fl[P];
          if (f & (kFixed | kDup)) {
            U[P] = T[P];
            continue;
          }
          const int ic = c == 0 ? i : jk[c];
          U[P] = T[P] - (x[P] - x[P - sc]) * idc[ic] * IA[P];
        }
      }
  }
  fill_ghosts(vel);  // periodic duplicates and ghost layers
}

// The stable step, but the previous one is kept while it lies within 80-100 % of it: the
// pressure matrix depends on dt through a_P and is rebuilt only when dt changes.
void Flow::set_current_dt(double dt) {
  if (!(dt > 0.0) || dt == coef_dt_) return;
  build_ap(dt);
  build_poisson();
  coef_dt_ = dt;
}

double Flow::next_dt() const {
  const double ds = stable_dt();
  return (coef_dt_ > 0.0 && coef_dt_ <= ds && coef_dt_ >= 0.8 * ds) ? coef_dt_ : ds;
}

double Flow::stable_dt() const {
  const double *hx = h[0].data() + 1, *hy = h[1].data() + 1, *hz = h[2].data() + 1;
  const double *U = vel[0].data(), *V = vel[1].data(), *W = vel[2].data();
  const long sy = g.sy, sz = g.sz;
  const double ax = active[0], ay = active[1], az = active[2];
  const double rate = max_rows(g.ny, g.nz, parallel(), [&](int j, int k) {
    double m = 0.0;
    const long P0 = g.index(0, j, k);
    for (int i = 0; i < g.nx; ++i) {
      const long P = P0 + i;
      const double r = ax * std::max(std::fabs(U[P]), std::fabs(U[P + 1])) / hx[i] +
                       ay * std::max(std::fabs(V[P]), std::fabs(V[P + sy])) / hy[j] +
                       az * std::max(std::fabs(W[P]), std::fabs(W[P + sz])) / hz[k];
      m = std::max(m, r);
    }
    return m;
  });
  double dt = prm.max_dt;
  if (rate > 0.0) dt = std::min(dt, prm.courant / rate);
  // No viscous limit: the viscous diagonal is implicit in a_P (flow.hpp).
  return dt;
}

std::vector<double> Flow::divergence() const {
  std::vector<double> d(g.cells(), 0.0);
  const double *hx = h[0].data() + 1, *hy = h[1].data() + 1, *hz = h[2].data() + 1;
  const double *U = vel[0].data(), *V = vel[1].data(), *W = vel[2].data();
  for (int k = 0; k < g.nz; ++k)
    for (int j = 0; j < g.ny; ++j)
      for (int i = 0; i < g.nx; ++i) {
        const long P = g.index(i, j, k);
        if (solid[P]) continue;
        d[(static_cast<std::size_t>(k) * g.ny + j) * g.nx + i] =
            (U[P + 1] - U[P]) / hx[i] + (V[P + g.sy] - V[P]) / hy[j] + (W[P + g.sz] - W[P]) / hz[k];
      }
  return d;
}

StepInfo Flow::step(double dt_in) {
  StepInfo info;
  using clk = std::chrono::steady_clock;
  auto secs = [](clk::time_point a) { return std::chrono::duration<double>(clk::now() - a).count(); };
  const auto t_start = clk::now();
  const double dt = dt_in > 0.0 ? dt_in : next_dt();
  if (!(dt > 0.0) || !std::isfinite(dt)) throw DivergenceError("time step is not finite");
  info.dt = dt;
  for (int c = 0; c < 3; ++c) old[c] = vel[c];
  p_old = p;
  free_bc_pressure();
  phib_ = pb;
  set_current_dt(dt);
  face_forces(dt);
  auto restore = [&]() {
    for (int c = 0; c < 3; ++c) vel[c] = old[c];
    p = p_old;
  };
  // Predictor: U~(u^n) with the old pressure gradient.
  phi = p;
  auto t0 = clk::now();
  hop(dt);
  info.t_momentum += secs(t0);
  t0 = clk::now();
  correct(phi);
  info.t_correct += secs(t0);
  for (int corr = 0; corr < prm.correctors; ++corr) {
    t0 = clk::now();
    hop(dt);
    info.t_momentum += secs(t0);
    t0 = clk::now();
    const double scale = assemble_rhs(dt);
    SolveStats st = poisson.solve(phi, rhs, prm.p_tol, prm.p_max_iter, scale);
    info.t_pressure += secs(t0);
    info.iterations.push_back(st.iterations);
    info.residuals.push_back(st.final_residual);
    if (!st.converged || !std::isfinite(st.final_residual)) {
      restore();
      std::ostringstream os;
      os << "pressure solve did not converge in corrector " << corr + 1 << " of step "
         << steps + 1 << " (t = " << time << " s): relative residual " << st.final_residual
         << " after " << st.iterations << " iterations, tolerance " << prm.p_tol;
      throw PressureError(os.str());
    }
    t0 = clk::now();
    correct(phi);
    info.t_correct += secs(t0);
  }
  // Divergence / blow-up guard: keep the last good state.
  double vmax = 0.0, dmax = 0.0;
  bool finite = true;
  for (int c = 0; c < 3; ++c) {
    const double* U = vel[c].data();
    const double* O = old[c].data();
    const std::uint8_t* fl = flag[c].data();
    const int mx = g.nx + (c == 0), my = g.ny + (c == 1), mz = g.nz + (c == 2);
    for (int k = 0; k < mz; ++k)
      for (int j = 0; j < my; ++j) {
        const long P0 = g.index(0, j, k);
        for (int i = 0; i < mx; ++i) {
          const double u = U[P0 + i];
          if (!std::isfinite(u)) finite = false;
          vmax = std::max(vmax, std::fabs(u));
          if (!(fl[P0 + i] & kNotSolved)) dmax = std::max(dmax, std::fabs(u - O[P0 + i]));
        }
      }
  }
  if (!finite || vmax > prm.speed_limit) {
    restore();
    std::ostringstream os;
    os << "the gas flow diverged in step " << steps + 1 << " (t = " << time << " s, dt = " << dt
       << " s): " << (finite ? "max speed " + std::to_string(vmax) + " m/s above the limit " +
                                   std::to_string(prm.speed_limit) + " m/s"
                             : std::string("non-finite velocity"));
    throw DivergenceError(os.str());
  }
  p = phi;
  info.change = vmax > 0.0 ? dmax / vmax : 0.0;
  info.t_total = secs(t_start);
  time += dt;
  ++steps;
  return info;
}

}  // namespace powderstream::cfd
