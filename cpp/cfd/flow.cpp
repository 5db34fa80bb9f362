// SPDX-License-Identifier: GPL-3.0-or-later
// PISO finite-volume solver on the staggered grid (see flow.hpp for the scheme).
#include "cfd/flow.hpp"
#include "cfd/lanes.hpp"
#include "cfd/van_leer.hpp"

#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <sstream>
#include <type_traits>

// The row kernels vectorise at 256 bits (AVX2) as at 512: their selects are bit blends
// (lanes.hpp: a select of a value computed only for it is otherwise left as a branch, which only
// AVX-512's masked operations could run vectorised), their sums have fixed partial sums
// (lanes.hpp), the second upwind neighbours are loaded unconditionally. On AVX-512 builds these
// functions still prefer 512-bit vectors (the momentum sweep was 9 % faster so on the cavity,
// 2.5 % on the nozzle, measured before the blends). The attribute changes the vector width, not
// the arithmetic (lane-wise, sums in a fixed order): the same bits on every path.
#if defined(__AVX512F__)
#define POWDERSTREAM_FLAG_SELECT_SIMD __attribute__((target("prefer-vector-width=512")))
#else
#define POWDERSTREAM_FLAG_SELECT_SIMD
#endif

namespace powderstream::cfd {

namespace {
constexpr std::uint8_t kNotSolved = kFixed | kFreeBC | kDup;

// The two axes of a plane normal to axis a, the inner loop's first: x whenever it is one of them
// (contiguous rows; with (a + 1) % 3 first, the planes normal to y were walked along z, one
// plane apart per step).
constexpr int inner_axis(int a) { return a == 1 ? 0 : (a + 1) % 3; }
constexpr int outer_axis(int a) { return a == 1 ? 2 : (a + 2) % 3; }

// van_leer(U, D, UU, theta): cfd/van_leer.hpp (shared with the scalar transport).

// The limited value at the interface between a low-side value L and a high-side value H, with
// the second neighbours LL (beyond L) and HH (beyond H): for a transport velocity >= 0 (pos) the
// upwind value is L (second upwind LL, weight theta of H), else H (second upwind HH, weight
// 1 - theta of L).
// (bit blends: lanes.hpp)
inline __attribute__((always_inline)) double upwind_van_leer(bool pos, double L, double H,
                                                             double LL, double HH, double theta) {
  return van_leer(blend(pos, L, H), blend(pos, H, L), blend(pos, LL, HH),
                  blend(pos, theta, 1.0 - theta));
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
// dst = src (same size) in static chunks over the threads when the grid is large.
void copy_parallel(std::vector<double>& dst, const std::vector<double>& src) {
  const long n = static_cast<long>(src.size());
  if (static_cast<long>(dst.size()) != n) dst.resize(n);
  double* __restrict d = dst.data();
  const double* __restrict s = src.data();
#pragma omp parallel for simd schedule(static) if (n > 4 * kOmpMinCells)
  for (long q = 0; q < n; ++q) d[q] = s[q];
}
// older = cur, cur = next in one pass (cur is read once).
void shift_parallel(std::vector<double>& older, std::vector<double>& cur,
                    const std::vector<double>& next) {
  const long n = static_cast<long>(cur.size());
  if (static_cast<long>(older.size()) != n) older.resize(n);
  double* __restrict o = older.data();
  double* __restrict c = cur.data();
  const double* __restrict x = next.data();
#pragma omp parallel for simd schedule(static) if (n > 4 * kOmpMinCells)
  for (long q = 0; q < n; ++q) {
    o[q] = c[q];
    c[q] = x[q];
  }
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
    fwl[a].assign(na + 2, 0.0);
    fwr[a].assign(na + 2, 0.0);
    for (int f = 0; f <= na; ++f) {
      id[a][f + 1] = 1.0 / A.cdist[f];
      tw[a][f + 1] = 0.5 * A.width[f] / A.cdist[f];  // weight of cell f at face f
      // width-weighted mean of the two cells' body force at face f (Flow::face_forces)
      const double hl = A.width[f], hr = A.width[f + 1];
      fwl[a][f + 1] = hl / (hl + hr);
      fwr[a][f + 1] = hr / (hl + hr);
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
  p_prev.assign(N, 0.0);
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
  s += sizeof(double) * (p.size() + p_prev.size() + phi.size() + rhs.size() + pb.size() +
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
    // Runs of solved faces per row of component c (the momentum sweep computes only these).
    const int mx = g.nx + (c == 0), my = g.ny + (c == 1), mz = g.nz + (c == 2);
    solved_ptr[c].assign(1, 0);
    solved_runs[c].clear();
    corr_ptr[c].assign(1, 0);
    corr_runs[c].clear();
    solved_plain[c].clear();
    // The flags hop_face reads for a solved face P (see hop_tangential): its own mirror bits,
    // and per tangential axis the bit toward it of the face behind its N (S) neighbour where
    // that second neighbour lies in the grid (the same conditions as the sweep's row buffers).
    const std::uint8_t kMir = kMirT0Lo | kMirT0Hi | kMirT1Lo | kMirT1Hi;
    auto plain_face = [&](int i, int j, int k) {
      const int ia[3] = {i, j, k};
      const long P = g.index(i, j, k);
      if (flag[c][P] & kMir) return false;
      const int ts[2] = {t0, t1};
      for (int q = 0; q < 2; ++q) {
        const int t = ts[q];
        const long st = stride(t);
        const std::uint8_t mhi = q == 0 ? kMirT0Hi : kMirT1Hi, mlo = q == 0 ? kMirT0Lo : kMirT1Lo;
        if (ia[t] + 2 <= n(t) && (flag[c][P + st] & mhi)) return false;
        if (ia[t] - 2 >= -1 && (flag[c][P - st] & mlo)) return false;
      }
      return true;
    };
    solved_cost[c].assign(1, 0);
    for (int k = 0; k < mz; ++k)
      for (int j = 0; j < my; ++j) {
        const std::uint8_t* f = flag[c].data() + g.index(0, j, k);
        long solved = 0;
        for (int i = 0; i < mx;) {
          if (f[i] & kNotSolved) {
            ++i;
            continue;
          }
          const int a = i;
          bool plain = true;
          while (i < mx && !(f[i] & kNotSolved)) {
            plain = plain && plain_face(i, j, k);
            ++i;
          }
          solved_runs[c].push_back(a);
          solved_runs[c].push_back(i);
          solved_plain[c].push_back(plain ? kRunPlain : 0);
          solved += i - a;
        }
        solved_ptr[c].push_back(static_cast<int>(solved_runs[c].size() / 2));
        // runs of the faces the velocity correction changes (neither fixed nor duplicate)
        for (int i = 0; i < mx;) {
          if (f[i] & (kFixed | kDup)) {
            ++i;
            continue;
          }
          const int a = i;
          while (i < mx && !(f[i] & (kFixed | kDup))) ++i;
          corr_runs[c].push_back(a);
          corr_runs[c].push_back(i);
        }
        corr_ptr[c].push_back(static_cast<int>(corr_runs[c].size() / 2));
        // work of the row in the momentum sweep: a solved face ~16x a copied one (estimate)
        solved_cost[c].push_back(solved_cost[c].back() + 16 * solved + mx);
      }
    // Runs whose faces behind along y (z) are all solved faces of plain runs: those stored their
    // high-side fluxes, which the run may share (hop_face_shared).
    {
      std::vector<std::uint8_t> in_plain(flag[c].size(), 0);
      for (int k = 0; k < mz; ++k)
        for (int j = 0; j < my; ++j) {
          const long r = static_cast<long>(k) * my + j;
          for (int q = solved_ptr[c][r]; q < solved_ptr[c][r + 1]; ++q)
            if (solved_plain[c][q] & kRunPlain)
              for (int i = solved_runs[c][2 * q]; i < solved_runs[c][2 * q + 1]; ++i)
                in_plain[g.index(i, j, k)] = 1;
        }
      for (int k = 0; k < mz; ++k)
        for (int j = 0; j < my; ++j) {
          const long r = static_cast<long>(k) * my + j;
          for (int q = solved_ptr[c][r]; q < solved_ptr[c][r + 1]; ++q) {
            bool by = j >= 1, bz = k >= 1;
            for (int i = solved_runs[c][2 * q]; i < solved_runs[c][2 * q + 1]; ++i) {
              const long P = g.index(i, j, k);
              by = by && in_plain[P - g.sy];
              bz = bz && in_plain[P - g.sz];
            }
            solved_plain[c][q] |= (by ? kRunBackedY : 0) | (bz ? kRunBackedZ : 0);
          }
        }
    }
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

// The ghost values of one row (along x) of component c beyond the two x sides; row points at
// the row's index 0, the ghosts are row[-1] and row[nx] (for u, row[nx] is face n). The rule
// of fill_ghosts for the sides normal to x, also applied row by row in Flow::correct.
inline void Flow::x_side_ghosts(double* row, int c) const {
  const Side lo = static_cast<Side>(sides[0]), hi = static_cast<Side>(sides[1]);
  const int nx = g.nx;
  const double wlo = wall_vel[0][c], whi = wall_vel[1][c];
  if (lo == Side::periodic) {
    row[-1] = row[nx - 1];
    row[nx] = row[0];
  } else if (c == 0) {
    // normal component: faces 0 and n are boundary faces (slot n is face n)
    if (lo == Side::wall) row[0] = wlo;
    if (hi == Side::wall) row[nx] = whi;
    row[-1] = row[0];
  } else {
    row[-1] = lo == Side::wall ? 2.0 * wlo - row[0] : row[0];
    row[nx] = hi == Side::wall ? 2.0 * whi - row[nx - 1] : row[nx - 1];
  }
}

void Flow::fill_ghosts(std::vector<double>* v, bool x_sides) {
  for (int a = x_sides ? 0 : 1; a < 3; ++a) {
    const int na = n(a);
    const int b1 = inner_axis(a), b2 = outer_axis(a);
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
          if (a == 0) {
            I[0] = 0;
            x_side_ghosts(x + g.index(I[0], I[1], I[2]), c);
            continue;
          }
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

POWDERSTREAM_FLAG_SELECT_SIMD void Flow::face_forces(double dt) {
  const double* F = force.data();
  const long cell_sy = g.nx, cell_sz = static_cast<long>(g.nx) * g.ny;
  const double idt = 1.0 / dt;
  // The row (j, k) of the faces of component c. The weights of the cells behind and ahead of
  // face f (index f + 1) average the force of the two cells by their widths,
  // (F_l h_l + F_r h_r) / (h_l + h_r); with them and 1/dt precomputed no division is left.
  auto row = [&](int c, int j, int k) {
    const int nc = n(c);
    const bool per = sides[2 * c] == static_cast<int>(Side::periodic);
    const long cs = c == 0 ? 1 : (c == 1 ? cell_sy : cell_sz);  // cell stride along c
    double* B = base[c].data();
    const double* U = old[c].data();
    const std::uint8_t* fl = flag[c].data();
    const double* wlc = fwl[c].data() + 1;
    const double* wrc = fwr[c].data() + 1;
    const int mx = g.nx + (c == 0);
    // One face, any position (the boundary faces f = 0, n of the axis and the row ends).
    auto face = [&](int i) {
      const long P = g.index(i, j, k);
      B[P] = U[P] * idt;
      if (fl[P] & kNotSolved) return;
      const int ia[3] = {i, j, k};
      const int f = ia[c];
      int lo[3] = {i, j, k};
      lo[c] = f == 0 ? (per ? nc - 1 : 0) : f - 1;
      const std::size_t cR = (static_cast<std::size_t>(k) * g.ny + j) * g.nx + i;
      const std::size_t cL = (static_cast<std::size_t>(lo[2]) * g.ny + lo[1]) * g.nx + lo[0];
      B[P] += F[3 * cL + c] * wlc[f] + F[3 * cR + c] * wrc[f];
    };
    const int fr = c == 1 ? j : (c == 2 ? k : 1);  // the row's face index along c (c > 0)
    if (fr == 0 || fr == nc) {
      for (int i = 0; i < mx; ++i) face(i);
      return;
    }
    // Interior faces (1 <= f <= n-1): both cells exist, no wrap; the same arithmetic as
    // face() as selects, so that the loop vectorises.
    const int i0 = c == 0 ? 1 : 0, i1 = c == 0 ? g.nx : mx;
    for (int i = 0; i < i0; ++i) face(i);
    for (int i = i1; i < mx; ++i) face(i);
    const long P0 = g.index(0, j, k);
    const long C0 = (static_cast<long>(k) * g.ny + j) * g.nx;
    // Everything the loop reads through a local (restrict) pointer or value: the shared
    // variables of the parallel region would be reloaded in the loop (a store through Bp
    // might alias them), and GCC would not vectorise it.
    const double* __restrict FR = F + 3 * C0 + c;         // force of the row's cells
    const double* __restrict FL = F + 3 * (C0 - cs) + c;  // of the cells behind (along c)
    double* __restrict Bp = B + P0;
    const double* __restrict Up = U + P0;
    const std::uint8_t* __restrict fp = fl + P0;
    const double idtl = idt;
    if (c == 0) {
      const double *__restrict wl = wlc, *__restrict wr = wrc;
#pragma omp simd
      for (int i = i0; i < i1; ++i) {
        const double fc = FL[3 * i] * wl[i] + FR[3 * i] * wr[i];
        const double b0 = Up[i] * idtl;
        Bp[i] = blend((fp[i] & kNotSolved) != 0, b0, b0 + fc);
      }
    } else {
      const double wl = wlc[fr], wr = wrc[fr];
#pragma omp simd
      for (int i = i0; i < i1; ++i) {
        const double fc = FL[3 * i] * wl + FR[3 * i] * wr;
        const double b0 = Up[i] * idtl;
        Bp[i] = blend((fp[i] & kNotSolved) != 0, b0, b0 + fc);
      }
    }
  };
  // The three components row by row in one pass: the force array (interleaved, 24 B per cell)
  // is read from memory once instead of once per component (the rows behind are in cache).
#pragma omp parallel for collapse(2) schedule(static) if (parallel())
  for (int k = 0; k <= g.nz; ++k)
    for (int j = 0; j <= g.ny; ++j) {
      if (k < g.nz && j < g.ny) row(0, j, k);
      if (k < g.nz) row(1, j, k);
      if (j < g.ny) row(2, j, k);
    }
}

namespace {
// Everything the momentum sweep of one component reads (see Flow::hop).
struct HopArgs {
  // B[P] * bs is u^n/dt + f at face P: the face-force array with bs = 1, or without a body
  // force (Flow::force_on false) u^n itself with bs = 1/dt (the product face_forces would form)
  const double *U, *V0, *V1, *B, *IA;
  double bs;
  double* O;
  const double *ihc, *idc, *twc;
  const double *iht0, *iht1, *idt0, *idt1, *twt0, *twt1;
  long sc, s0, s1;
  double nu;
};

// The grid coefficients the face kernel of component C reads at x-index i of row (j, k), with
// the tangential axes T0 = (C+1)%3, T1 = (C+2)%3: along C the transport weight tc (twc), 1/width
// idc and the 1/distances ihc_hi, ihc_lo; along T0 and T1 the weights tN, tS (twt), the 1/width
// iht and the 1/distances idN, idS. Those of the two axes other than x are the same along a row:
// the loops over a run (hop_face, x_flux, hop_face_shared) take them from one face_coef per run
// and load only the x entries per face (face_coef_x). Read through the arrays inside the loop,
// they would be loaded and broadcast again for every face: the compiler cannot rule out that the
// loop's stores change them.
struct FaceCoef {
  double tc, idc, ihc_hi, ihc_lo;
  double tN0, tS0, iht0, idN0, idS0;
  double tN1, tS1, iht1, idN1, idS1;
};
template <int C>
inline __attribute__((always_inline)) FaceCoef face_coef(const HopArgs& A, int i, int j, int k) {
  constexpr int T0 = (C + 1) % 3, T1 = (C + 2) % 3;
  const int ic = C == 0 ? i : (C == 1 ? j : k);
  const int j0 = T0 == 0 ? i : (T0 == 1 ? j : k);
  const int j1 = T1 == 0 ? i : (T1 == 1 ? j : k);
  return {A.twc[ic],      A.idc[ic],     A.ihc[ic],      A.ihc[ic - 1],  A.twt0[j0 + 1],
          A.twt0[j0],     A.iht0[j0],    A.idt0[j0 + 1], A.idt0[j0],     A.twt1[j1 + 1],
          A.twt1[j1],     A.iht1[j1],    A.idt1[j1 + 1], A.idt1[j1]};
}
// R (a face_coef of the row) with its x entries those of x-index i: x is the axis C of u, T1 of
// v and T0 of w. Built field by field (aggregate initialisation), not as a modified copy of R:
// GCC's aarch64 vectoriser gives up on a loop holding a whole-struct copy ("more than one data
// ref in stmt"), which left the sweep's loops scalar on NEON.
template <int C>
inline __attribute__((always_inline)) FaceCoef face_coef_x(const HopArgs& A, const FaceCoef& R,
                                                           int i) {
  if constexpr (C == 0)
    return {.tc = A.twc[i], .idc = A.idc[i], .ihc_hi = A.ihc[i], .ihc_lo = A.ihc[i - 1],
            .tN0 = R.tN0, .tS0 = R.tS0, .iht0 = R.iht0, .idN0 = R.idN0, .idS0 = R.idS0,
            .tN1 = R.tN1, .tS1 = R.tS1, .iht1 = R.iht1, .idN1 = R.idN1, .idS1 = R.idS1};
  else if constexpr (C == 1)
    return {.tc = R.tc, .idc = R.idc, .ihc_hi = R.ihc_hi, .ihc_lo = R.ihc_lo,
            .tN0 = R.tN0, .tS0 = R.tS0, .iht0 = R.iht0, .idN0 = R.idN0, .idS0 = R.idS0,
            .tN1 = A.twt1[i + 1], .tS1 = A.twt1[i], .iht1 = A.iht1[i], .idN1 = A.idt1[i + 1],
            .idS1 = A.idt1[i]};
  else
    return {.tc = R.tc, .idc = R.idc, .ihc_hi = R.ihc_hi, .ihc_lo = R.ihc_lo,
            .tN0 = A.twt0[i + 1], .tS0 = A.twt0[i], .iht0 = A.iht0[i], .idN0 = A.idt0[i + 1],
            .idS0 = A.idt0[i], .tN1 = R.tN1, .tS1 = R.tS1, .iht1 = R.iht1, .idN1 = R.idN1,
            .idS1 = R.idS1};
}

// Limited fluxes of face P, each as the product of the transport velocity and the limited value,
// through the interface between P and its neighbour on the high side (..._hi) or on the low side
// (..._lo). The normal ones serve every face (no mirror rule acts along the component's own axis:
// hop_face, hop_face_shared), the tangential ones the plain faces (hop_face_shared; hop_tangential
// adds the mirror rules). Along the component's own axis (normal):
// the transport velocity is the mean of the two faces' velocities; along a tangential axis t
// (stride s): it is interpolated from the t-component (Vt) at the interface.
inline __attribute__((always_inline)) double normal_flux_hi(const double* __restrict U, long P,
                                                            long sc, long oEE) {
  const double uP = U[P], uE = U[P + sc], uW = U[P - sc];
  const double FE = 0.5 * (uP + uE);
  // both second neighbours loaded (oEE stays inside the padded array): no conditional load
  const double uEE = blend(FE < 0.0, U[P + oEE], uE);
  const bool e = FE >= 0.0;
  return FE * upwind_van_leer(e, uP, uE, uW, uEE, 0.5);
}
inline __attribute__((always_inline)) double normal_flux_lo(const double* __restrict U, long P,
                                                            long sc, long oWW) {
  const double uP = U[P], uE = U[P + sc], uW = U[P - sc];
  const double FW = 0.5 * (uW + uP);
  const double uWW = blend(FW >= 0.0, U[P + oWW], uW);
  const bool w = FW >= 0.0;
  return FW * upwind_van_leer(w, uW, uP, uWW, uE, 0.5);
}
// The transport velocity along a tangential axis t (stride s) at the high-side (N) and low-side
// (S) interface of face P: the t-component Vt interpolated between the two faces of the
// component's lattice that bound the interface (weight tc of the face at P).
inline __attribute__((always_inline)) double transport_hi(const double* __restrict Vt, long P, long sc,
                                                          long s, double tc) {
  return (1.0 - tc) * Vt[P - sc + s] + tc * Vt[P + s];
}
inline __attribute__((always_inline)) double transport_lo(const double* __restrict Vt, long P, long sc,
                                                          double tc) {
  return (1.0 - tc) * Vt[P - sc] + tc * Vt[P];
}
inline __attribute__((always_inline)) double tangential_flux_hi(
    const double* __restrict U, const double* __restrict Vt, long P, long sc, long s, long oNN,
    double tc, double tN) {
  const double uP = U[P], uN = U[P + s], uS = U[P - s];
  const double vN = transport_hi(Vt, P, sc, s, tc);
  const bool pN = vN >= 0.0;
  const double uNN = blend(pN, uN, U[P + oNN]);
  return vN * upwind_van_leer(pN, uP, uN, uS, uNN, tN);
}
inline __attribute__((always_inline)) double tangential_flux_lo(
    const double* __restrict U, const double* __restrict Vt, long P, long sc, long s, long oSS,
    double tc, double tS) {
  const double uP = U[P], uN = U[P + s], uS = U[P - s];
  const double vS = transport_lo(Vt, P, sc, tc);
  const bool pS = vS >= 0.0;
  const double uSS = blend(pS, U[P + oSS], uS);
  return vS * upwind_van_leer(pS, uS, uP, uSS, uN, tS);
}

// Tangential part of the face kernel along axis t (stride s, mirror bits mhi/mlo): adds the
// convective flux difference to conv and the viscous off-diagonal part to off. jt: the index
// along t; f: the face's flags; fN/fS: the flags of the faces behind N and S where the second
// neighbour lies inside the grid (else 0); oNN/oSS: offsets of the second upwind neighbours.
template <bool LIM>
inline __attribute__((always_inline)) void hop_tangential(
    const double* __restrict U, const double* __restrict Vt, long P, long sc, long s, long f,
    long fN, long fS, long mhi, long mlo, long oNN, long oSS, double uP, double tc, double tN,
    double tS, double ih_t, double idN, double idS, double& conv, double& off) {
  const bool hi = (f & mhi) != 0, lo = (f & mlo) != 0;
  const double uN0 = U[P + s], uS0 = U[P - s];
  const double uN = blend(hi, 2.0 * uN0 - uP, uN0);
  const double uS = blend(lo, 2.0 * uS0 - uP, uS0);
  const double oN = blend(hi, 2.0 * uN0, uN0);
  const double oS = blend(lo, 2.0 * uS0, uS0);
  const double vN = transport_hi(Vt, P, sc, s, tc);
  const double vS = transport_lo(Vt, P, sc, tc);
  double uNf = (1.0 - tN) * uP + tN * uN;
  double uSf = (1.0 - tS) * uS + tS * uP;
  if (LIM) {
    const bool pN = vN >= 0.0, pS = vS >= 0.0;
    double uNN = blend(pN, uN, U[P + oNN]);
    // (bitwise & of the conditions: a short-circuit && is a branch, which keeps the loop scalar)
    uNN = blend(!pN & ((fN & mhi) != 0), 2.0 * uNN - uN, uNN);
    double uSS = blend(pS, U[P + oSS], uS);
    uSS = blend(pS & ((fS & mlo) != 0), 2.0 * uSS - uS, uSS);
    const double lN = upwind_van_leer(pN, uP, uN, uS, uNN, tN);
    const double lS = upwind_van_leer(pS, uS, uP, uSS, uN, tS);
    uNf = blend(hi, uNf, lN);
    uSf = blend(lo, uSf, lS);
  }
  conv += (vN * uNf - vS * uSf) * ih_t;
  off += (oN * idN + oS * idS) * ih_t;
}

// The face kernel of component C at x-index i of the row (j, k) starting at P0; the second
// upwind offsets oEE/oWW (along C) and oNN0/oSS0, oNN1/oSS1 (along the tangential axes
// T0 = (C+1)%3, T1 = (C+2)%3) are those of this x-index.
// PLAIN: a face of a plain run (Flow::solved_plain): no flag is read (all its mirror
// conditions are false), and the face is solved (no select of the old value); the same values.
template <int C, bool LIM, bool PLAIN>
inline __attribute__((always_inline)) double hop_face(
    const HopArgs& A, const long* __restrict F0, const long* __restrict FN0,
    const long* __restrict FS0, const long* __restrict FN1, const long* __restrict FS1, long P0,
    int i, const FaceCoef& R, long oEE, long oWW, long oNN0, long oSS0, long oNN1, long oSS1) {
  const double* __restrict U = A.U;
  const long P = P0 + i;
  const long f = PLAIN ? 0 : F0[i];
  const FaceCoef c = face_coef_x<C>(A, R, i);
  const long sc = A.sc;
  const double uP = U[P], uE = U[P + sc], uW = U[P - sc];
  const double idc = c.idc;
  double conv;
  if (!LIM) {
    conv = 0.25 * ((uP + uE) * (uP + uE) - (uW + uP) * (uW + uP)) * idc;
  } else {
    conv = (normal_flux_hi(U, P, sc, oEE) - normal_flux_lo(U, P, sc, oWW)) * idc;
  }
  double off = (uE * c.ihc_hi + uW * c.ihc_lo) * idc;
  hop_tangential<LIM>(U, A.V0, P, sc, A.s0, f, PLAIN ? 0 : FN0[i], PLAIN ? 0 : FS0[i], kMirT0Hi,
                      kMirT0Lo, oNN0, oSS0, uP, c.tc, c.tN0, c.tS0, c.iht0, c.idN0, c.idS0, conv,
                      off);
  hop_tangential<LIM>(U, A.V1, P, sc, A.s1, f, PLAIN ? 0 : FN1[i], PLAIN ? 0 : FS1[i], kMirT1Hi,
                      kMirT1Lo, oNN1, oSS1, uP, c.tc, c.tN1, c.tS1, c.iht1, c.idN1, c.idS1, conv,
                      off);
  const double res = (A.B[P] * A.bs + A.nu * off - conv) * A.IA[P];
  if constexpr (PLAIN) return res;
  return blend((f & static_cast<long>(kNotSolved)) != 0, U[P], res);
}

// The flux along x of face i of component C through its high-side (HI) or low-side interface,
// o2 the second upwind offset along x (the row array of hop_face_shared): x is the normal axis
// of u, T1 of v and T0 of w.
template <int C, bool HI>
inline __attribute__((always_inline)) double x_flux(const HopArgs& A, long P0, int i,
                                                    const FaceCoef& R, long o2) {
  const long P = P0 + i;
  if constexpr (C == 0) {
    if constexpr (HI) return normal_flux_hi(A.U, P, A.sc, o2);
    else return normal_flux_lo(A.U, P, A.sc, o2);
  } else {
    const FaceCoef c = face_coef_x<C>(A, R, i);
    const double* Vt = C == 1 ? A.V1 : A.V0;
    const long s = C == 1 ? A.s1 : A.s0;
    const double tN = C == 1 ? c.tN1 : c.tN0, tS = C == 1 ? c.tS1 : c.tS0;
    if constexpr (HI) return tangential_flux_hi(A.U, Vt, P, A.sc, s, o2, c.tc, tN);
    else return tangential_flux_lo(A.U, Vt, P, A.sc, s, o2, c.tc, tS);
  }
}

// hop_face<C, true, true> (limited scheme, plain face) with the fluxes along y and z shared
// between neighbouring faces: the flux through the interface between face P and its y (z)
// neighbour P + s is the same number computed from either face (the same velocities, the same
// upwind choice and second neighbour: fluxes are a property of the interface, the scheme is
// conservative), so a row stores the fluxes through its high-side interfaces in Yb (Zb) and the
// next row along y (the same row of the next plane along z) takes them as its low-side fluxes
// (BY, BZ: take them; else computed). Along x the row's high-side fluxes are computed first into
// an array (BX; neighbouring lanes of one loop cannot pass them on). The sums
// are those of hop_face in its order: the same values (bitwise with FMA contraction off).
template <int C, bool BX, bool BY, bool BZ>
inline __attribute__((always_inline)) double hop_face_shared(
    const HopArgs& A, long P0, int i, const FaceCoef& R, long oEE, long oWW, long oNN0,
    long oSS0, long oNN1, long oSS1, const double* __restrict Xb, double* __restrict Yb,
    double* __restrict Zb) {
  constexpr int T0 = (C + 1) % 3, T1 = (C + 2) % 3;
  const double* __restrict U = A.U;
  const long P = P0 + i;
  const FaceCoef c = face_coef_x<C>(A, R, i);
  const long sc = A.sc, s0 = A.s0, s1 = A.s1;
  const double tc = c.tc;
  // the flux pair (high side, low side) along axis `axis`: along x from the row's flux array
  // where it is shared (BX: Xb[i] the high side of face i, Xb[i - 1] that of face i - 1, i.e. the
  // low side of face i), along y and z the low side from the buffer of that axis where it is
  // shared and the high side stored into it
  auto pair = [&](int axis, auto hi_fn, auto lo_fn, double& hi, double& lo) {
    if (axis == 0) {
      hi = BX ? Xb[i] : hi_fn();
      lo = BX ? Xb[i - 1] : lo_fn();
    } else if (axis == 1) {
      hi = hi_fn();
      lo = BY ? Yb[i] : lo_fn();
      Yb[i] = hi;
    } else {
      hi = hi_fn();
      lo = BZ ? Zb[i] : lo_fn();
      Zb[i] = hi;
    }
  };
  double gN, gS, hN0, hS0, hN1, hS1;
  pair(C, [&] { return normal_flux_hi(U, P, sc, oEE); },
       [&] { return normal_flux_lo(U, P, sc, oWW); }, gN, gS);
  pair(T0, [&] { return tangential_flux_hi(U, A.V0, P, sc, s0, oNN0, tc, c.tN0); },
       [&] { return tangential_flux_lo(U, A.V0, P, sc, s0, oSS0, tc, c.tS0); }, hN0, hS0);
  pair(T1, [&] { return tangential_flux_hi(U, A.V1, P, sc, s1, oNN1, tc, c.tN1); },
       [&] { return tangential_flux_lo(U, A.V1, P, sc, s1, oSS1, tc, c.tS1); }, hN1, hS1);
  const double uE = U[P + sc], uW = U[P - sc];
  const double idc = c.idc;
  double conv = (gN - gS) * idc;
  double off = (uE * c.ihc_hi + uW * c.ihc_lo) * idc;
  conv += (hN0 - hS0) * c.iht0;
  off += (U[P + s0] * c.idN0 + U[P - s0] * c.idS0) * c.iht0;
  conv += (hN1 - hS1) * c.iht1;
  off += (U[P + s1] * c.idN1 + U[P - s1] * c.idS1) * c.iht1;
  return (A.B[P] * A.bs + A.nu * off - conv) * A.IA[P];
}
}  // namespace

// The sweep of component C over all its faces (see Flow::hop).
template <int C, bool LIM>
POWDERSTREAM_FLAG_SELECT_SIMD void Flow::hop_component() {
  constexpr int T0 = (C + 1) % 3, T1 = (C + 2) % 3;
  HopArgs A;
  A.U = vel[C].data();
  A.V0 = vel[T0].data();
  A.V1 = vel[T1].data();
  A.B = force_on ? base[C].data() : old[C].data();
  A.bs = force_on ? 1.0 : hop_idt_;
  A.IA = iap[C].data();
  A.O = til[C].data();
  A.ihc = ih[C].data() + 1;
  A.idc = id[C].data() + 1;
  A.twc = tw[C].data() + 1;
  A.iht0 = ih[T0].data() + 1;
  A.iht1 = ih[T1].data() + 1;
  A.idt0 = id[T0].data() + 1;
  A.idt1 = id[T1].data() + 1;
  A.twt0 = tw[T0].data() + 1;
  A.twt1 = tw[T1].data() + 1;
  A.sc = stride(C);
  A.s0 = stride(T0);
  A.s1 = stride(T1);
  A.nu = prm.nu;
  const std::uint8_t* fl = flag[C].data();
  const int mx = g.nx + (C == 0), my = g.ny + (C == 1);  // row length, rows per plane
  const int nc = n(C), n0 = n(T0), n1 = n(T1);
  const bool perc = sides[2 * C] == static_cast<int>(Side::periodic);
  const bool per0 = sides[2 * T0] == static_cast<int>(Side::periodic);
  const bool per1 = sides[2 * T1] == static_cast<int>(Side::periodic);
  const long sc = A.sc, s0 = A.s0, s1 = A.s1;
  const double* __restrict U = A.U;
  double* __restrict O = A.O;
  // Offset of the second neighbour two cells on along an axis of n cells at index m (stride
  // s, direction +-1), or of the first one where there is none (then the value is the upwind
  // one itself, see van_leer()); periodic axes wrap.
  auto second = [](int m, int n, long s, bool per, int dir) -> long {
    if (dir > 0) return (m + 2 <= n) ? 2 * s : (per ? 2 * s - static_cast<long>(n) * s : s);
    return (m - 2 >= -1) ? -2 * s : (per ? -2 * s + static_cast<long>(n) * s : -s);
  };
  // (each thread's own copy of A: the shared one, reached through a pointer, could be changed
  // by the stores of the loops as far as the compiler knows, so it would reload nu and bs per face)
#pragma omp parallel if (parallel()) firstprivate(A)
  {
    // Row buffers: the face flags of the row and of the faces behind its N/S neighbours, 64-bit
    // (same width as the doubles, so that the selects vectorise).
    std::vector<long> buf(5 * static_cast<std::size_t>(mx + 2), 0);
    // Shared limited fluxes (hop_face_shared): the high-side x fluxes of the row, the high-side
    // y fluxes of the last row, and the high-side z fluxes of each row of the last plane.
    std::vector<double> xbuf(LIM ? mx + 1 : 0), ybuf(LIM ? mx : 0),
        zbuf(LIM ? static_cast<std::size_t>(my) * mx : 0);
    long* __restrict F0 = buf.data();
    long* __restrict FN0 = F0 + (mx + 2);
    long* __restrict FS0 = FN0 + (mx + 2);
    long* __restrict FN1 = FS0 + (mx + 2);
    long* __restrict FS1 = FN1 + (mx + 2);
    // Contiguous blocks of rows of equal work per thread (Flow::solved_cost): with an equal
    // number of rows the thread that holds the body (rows of copied faces) would wait for the
    // other one. Each face's value does not depend on the split.
    const std::vector<long>& cost = solved_cost[C];
    const int t = omp_get_thread_num(), tn = omp_get_num_threads();
    const long total = cost.back();
    const long r0 = std::lower_bound(cost.begin(), cost.end(), total * t / tn) - cost.begin();
    const long r1 = std::lower_bound(cost.begin(), cost.end(), total * (t + 1) / tn) - cost.begin();
    for (long r = r0; r < r1; ++r) {
      const int k = static_cast<int>(r / my), j = static_cast<int>(r % my);
      const long P0 = g.index(0, j, k);
      const int jk[3] = {0, j, k};
      // Runs [a, b) of solved faces of the row (Flow::solved_runs); the other faces keep
      // their value (U~ = u). Faces inside the body (a fifth of the default nozzle's grid)
      // and the boundary faces n of the axis (fixed, free or periodic duplicate) are never
      // solved: not computing them gives the same values.
      const int* run = solved_runs[C].data();
      const int q0 = solved_ptr[C][static_cast<std::size_t>(k) * my + j];
      const int q1 = solved_ptr[C][static_cast<std::size_t>(k) * my + j + 1];
      {
        int prev = 0;
        for (int q = q0; q <= q1; ++q) {
          const int a = q < q1 ? run[2 * q] : mx;
          for (int i = prev; i < a; ++i) O[P0 + i] = U[P0 + i];
          if (q < q1) prev = run[2 * q + 1];
        }
      }
      if (q0 == q1) continue;
      const std::uint8_t* plain = solved_plain[C].data();
      bool any_full = false;
      for (int q = q0; q < q1; ++q) any_full = any_full || !(plain[q] & kRunPlain);
      if (any_full) {
        // (row pointers and selects of loaded values: vectorised; the loads stay inside the
        // padded array, the rows behind the first and the last one being its ghost rows)
        const std::uint8_t* __restrict f0 = fl + P0;
        const std::uint8_t* __restrict fn0 = fl + P0 + s0;
        const std::uint8_t* __restrict fs0 = fl + P0 - s0;
        const std::uint8_t* __restrict fn1 = fl + P0 + s1;
        const std::uint8_t* __restrict fs1 = fl + P0 - s1;
        const int jt0 = jk[T0], jt1 = jk[T1];
#pragma omp simd
        for (int i = 0; i < mx; ++i) {
          const int a0 = T0 == 0 ? i : jt0, a1 = T1 == 0 ? i : jt1;
          const long vn0 = fn0[i], vs0 = fs0[i], vn1 = fn1[i], vs1 = fs1[i];
          F0[i] = f0[i];
          FN0[i] = (a0 + 2 <= n0) ? vn0 : 0;
          FS0[i] = (a0 - 2 >= -1) ? vs0 : 0;
          FN1[i] = (a1 + 2 <= n1) ? vn1 : 0;
          FS1[i] = (a1 - 2 >= -1) ? vs1 : 0;
        }
      }
      auto at = [&](int i) {
        const int ic = C == 0 ? i : jk[C];
        const int a0 = T0 == 0 ? i : jk[T0], a1 = T1 == 0 ? i : jk[T1];
        return std::array<long, 6>{second(ic, nc, sc, perc, 1), second(ic, nc, sc, perc, -1),
                                   second(a0, n0, s0, per0, 1), second(a0, n0, s0, per0, -1),
                                   second(a1, n1, s1, per1, 1), second(a1, n1, s1, per1, -1)};
      };
      // Interior x-range 1 <= i <= nx - 2, where the offsets do not depend on i: vectorised.
      const int i_lo = 1, i_hi = std::min(mx, g.nx - 1);
      const std::array<long, 6> o = at(i_lo);
      const long e0 = o[0], e1 = o[1], e2 = o[2], e3 = o[3], e4 = o[4], e5 = o[5];
      // The faces [a, b) of one run, by the kernel with (PL = false) or without flags.
      auto run_faces = [&](auto plain_kernel, int a, int b) {
        constexpr bool PL = decltype(plain_kernel)::value;
        // (x-index 0: inside the coefficient arrays of any axis; face_coef_x replaces the x entries)
        const FaceCoef R = face_coef<C>(A, 0, j, k);
        const int va = std::max(a, i_lo), vb = std::min(b, i_hi);
        if (va < vb) {
          // (a copy that end_face below does not capture: with R itself, GCC left the runs with
          // mirror flags scalar)
          const FaceCoef Rv = R;
#pragma omp simd
          for (int i = va; i < vb; ++i)
            O[P0 + i] = hop_face<C, LIM, PL>(A, F0, FN0, FS0, FN1, FS1, P0, i, Rv, e0, e1, e2, e3, e4, e5);
        }
        // the row ends, where the second upwind offsets depend on i: [a, va) and [vb, b) (or
        // the whole run where it lies outside the interior range); walked directly, not by a
        // test of every face of the run
        auto end_face = [&](int i) {
          const std::array<long, 6> oe = at(i);
          O[P0 + i] = hop_face<C, LIM, PL>(A, F0, FN0, FS0, FN1, FS1, P0, i, R, oe[0], oe[1], oe[2], oe[3], oe[4], oe[5]);
        };
        if (va < vb) {
          for (int i = a; i < va; ++i) end_face(i);
          for (int i = vb; i < b; ++i) end_face(i);
        } else {
          for (int i = a; i < b; ++i) end_face(i);
        }
      };
      // Plain runs of the limited scheme: the y and z fluxes shared with the row behind along y
      // (the previous row of this thread, in the same plane) and along z (the same row of the
      // previous plane, if this thread swept it), where the faces behind are all solved in plain
      // runs (Flow::solved_plain) and so stored theirs.
      const bool prev_y = j >= 1 && r - 1 >= r0, prev_z = k >= 1 && r - my >= r0;
      double* __restrict yb = ybuf.data();
      double* __restrict zb = LIM ? zbuf.data() + static_cast<std::size_t>(j) * mx : nullptr;
      double* __restrict xb = LIM ? xbuf.data() + 1 : nullptr;  // xb[-1]: face -1's high side
      // the second upwind offsets along x of the interior range: normal for u, T1 for v, T0 for w
      const long ex_hi = C == 0 ? e0 : (C == 1 ? e4 : e2);
      // the second upwind offset along x at x-index i (dir +1: high side, -1: low side): the
      // x entries of at(i), normal for u, T1 for v, T0 for w
      auto x_second = [&](int i, int dir) {
        const std::array<long, 6> oe = at(i);
        const int m = C == 0 ? 0 : (C == 1 ? 4 : 2);
        return dir > 0 ? oe[m] : oe[m + 1];
      };
      auto shared_faces = [&](auto by, auto bz, int a, int b) {
        constexpr bool BY = decltype(by)::value, BZ = decltype(bz)::value;
        const FaceCoef R = face_coef<C>(A, 0, j, k);
        const int va = std::max(a, i_lo), vb = std::min(b, i_hi);
        // the high-side x fluxes of faces a..b-1 (vectorised where the offsets do not depend on
        // i, the row ends with their own), and the low-side one of face a as xb[a - 1] (the same
        // number as the high side of face a - 1); then every face of the run takes its x pair
        // from xb and its y and z offsets, which do not depend on i, from the row: the row ends
        // run in the vectorised loop too (they were scalar face kernels; the same values). A
        // high-side flux needs only the second neighbour on the high side, so face 0 (a run of v
        // or w from the low x wall) joins the vectorised loop where its offset is the interior one.
        const int xa = (a < va && va < vb && x_second(a, 1) == ex_hi) ? a : va;
        if (xa < vb) {
#pragma omp simd
          for (int i = xa; i < vb; ++i) xb[i] = x_flux<C, true>(A, P0, i, R, ex_hi);
        }
        // (the ends walked directly, as in run_faces: no test per face of the run)
        auto end_flux = [&](int i) { xb[i] = x_flux<C, true>(A, P0, i, R, x_second(i, 1)); };
        if (va < vb) {
          for (int i = a; i < xa; ++i) end_flux(i);
          for (int i = vb; i < b; ++i) end_flux(i);
        } else {
          for (int i = a; i < b; ++i) end_flux(i);
        }
        xb[a - 1] = x_flux<C, false>(A, P0, a, R, x_second(a, -1));
#pragma omp simd
        for (int i = a; i < b; ++i)
          O[P0 + i] = hop_face_shared<C, true, BY, BZ>(A, P0, i, R, e0, e1, e2, e3, e4, e5, xb, yb, zb);
      };
      for (int q = q0; q < q1; ++q) {
        const int a = run[2 * q], b = run[2 * q + 1];
        const std::uint8_t pq = plain[q];
        if (!(pq & kRunPlain)) {
          run_faces(std::false_type{}, a, b);
        } else if constexpr (!LIM) {
          run_faces(std::true_type{}, a, b);
        } else {
          const bool by = prev_y && (pq & kRunBackedY), bz = prev_z && (pq & kRunBackedZ);
          if (by && bz) shared_faces(std::true_type{}, std::true_type{}, a, b);
          else if (by) shared_faces(std::true_type{}, std::false_type{}, a, b);
          else if (bz) shared_faces(std::false_type{}, std::true_type{}, a, b);
          else shared_faces(std::false_type{}, std::false_type{}, a, b);
        }
      }
    }
  }
}

template <class F>
void Flow::for_plane(int a, int ia, F&& f) {
  const int b1 = inner_axis(a), b2 = outer_axis(a);
#pragma omp parallel for schedule(static) if (parallel())
  for (int q = 0; q < n(b2); ++q)
    for (int r = 0; r < n(b1); ++r) {
      int I[3];
      I[b1] = r;
      I[b2] = q;
      I[a] = ia;
      f(static_cast<const int*>(I), static_cast<long>(g.index(I[0], I[1], I[2])));
    }
}

template <class F>
void Flow::for_free_side(int a, int side, F&& f) {
  if (sides[2 * a + side] != static_cast<int>(Side::free)) return;
  const long sa = stride(a);
  for_plane(a, side == 0 ? 0 : n(a) - 1, [&](const int* I, long cell) {
    f(I, cell, side == 0 ? cell : cell + sa, side == 0 ? cell - sa : cell + sa);
  });
}

// U~ = (u^n/dt + f + nu (off-diagonal viscous part) - div(u u)) / a_P on the solved faces;
// fixed faces keep their value. The inner loop over x is written without branches (flags and
// upwind choices as selects, the face flags widened to 64-bit per row) so that it vectorises;
// the x-ends of a row, where the second upwind neighbours may fall outside the grid, run the
// same kernel with their own offsets.
void Flow::hop(double dt) {
  hop_idt_ = 1.0 / dt;  // the product of face_forces (u^n * (1/dt)), for force_on false
  const bool lim = prm.convection == kLimited;
  if (lim) {
    hop_component<0, true>();
    hop_component<1, true>();
    hop_component<2, true>();
  } else {
    hop_component<0, false>();
    hop_component<1, false>();
    hop_component<2, false>();
  }
  for (int c = 0; c < 3; ++c) {
    const long sc = stride(c);
    const double* U = vel[c].data();
    double* O = til[c].data();
    const std::uint8_t* fl = flag[c].data();
    const int nc = n(c);
    // Periodic duplicate faces (face n = face 0): the divergence of the last cell uses them.
    if (sides[2 * c] == static_cast<int>(Side::periodic))
      for_plane(c, nc, [&](const int*, long P) { O[P] = O[P - static_cast<long>(nc) * sc]; });
    // Free-boundary normal faces: zero-gradient U~ (copy of the neighbouring face).
    for (int side = 0; side < 2; ++side)
      for_free_side(c, side, [&](const int*, long, long P, long) {
        if (!(fl[P] & kFreeBC)) return;
        const long Q = side == 0 ? P + sc : P - sc;
        O[P] = nc > 1 ? O[Q] : U[P];
      });
  }
}

// Total pressure on free boundaries (paper Fig. 4, kinematic): p0 on outflow, p0 - |u|^2/2 on
// inflow, decided from the face velocity at the start of the step. Stored in the ghost slot.
void Flow::free_bc_pressure() {
  for (int a = 0; a < 3; ++a) {
    const double* Ua = old[a].data();
    for (int side = 0; side < 2; ++side)
      for_free_side(a, side, [&](const int*, long cell, long face, long ghost) {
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
      });
  }
}

POWDERSTREAM_FLAG_SELECT_SIMD double Flow::assemble_rhs(double dt) {
  const double *U = til[0].data(), *V = til[1].data(), *W = til[2].data();
  const double *hx = h[0].data() + 1, *hy = h[1].data() + 1, *hz = h[2].data() + 1;
  double* b = rhs.data();
  const std::uint8_t* so = solid.data();
  const long sy = g.sy, sz = g.sz;
  // Besides b = -V div U~: 1e-3 of the norm of the cell sums of |face flux| (a floor of the
  // pressure residual's normalisation, see Poisson::solve); one partial sum per row, added in row
  // order (sum_in_order): the same bits on any thread count.
  const long rows = static_cast<long>(g.ny) * g.nz;
  std::vector<double> part(rows, 0.0);
#pragma omp parallel if (parallel())
  {
    std::vector<double> frow(g.nx);
#pragma omp for schedule(static)
    for (long r = 0; r < rows; ++r) {
      const int j = static_cast<int>(r % g.ny), k = static_cast<int>(r / g.ny);
      const long P0 = g.index(0, j, k);
      const double ax = hy[j] * hz[k], hzk = hz[k], hyj = hy[j];
      // row pointers (vectorises; see Flow::correct) and selects for the solid cells; the
      // floor's sum runs per row, then over the rows in order
      const double *__restrict Ur = U + P0, *__restrict Vr = V + P0, *__restrict Wr = W + P0;
      const double *__restrict Vn = V + P0 + sy, *__restrict Wn = W + P0 + sz;
      const double* __restrict hxr = hx;
      const std::uint8_t* __restrict sr = so + P0;
      double* __restrict br = b + P0;
      const int nx = g.nx;
      // the floor's terms into the row buffer fr (a one-byte flag cannot be loaded in the
      // 8-lane blocks of lane_loop: no vector of 8 bytes), then summed in fixed order
      double* __restrict fr = frow.data();
#pragma omp simd
      for (int i = 0; i < nx; ++i) {
        const double ay = hxr[i] * hzk, az = hxr[i] * hyj;
        const double bv =
            -((Ur[i + 1] - Ur[i]) * ax + (Vn[i] - Vr[i]) * ay + (Wn[i] - Wr[i]) * az);
        const double F = (std::fabs(Ur[i + 1]) + std::fabs(Ur[i])) * ax +
                         (std::fabs(Vn[i]) + std::fabs(Vr[i])) * ay +
                         (std::fabs(Wn[i]) + std::fabs(Wr[i])) * az;
        const bool s = sr[i] != 0;
        br[i] = blend(s, 0.0, bv);
        fr[i] = blend(s, 0.0, F * F);
      }
      LaneSum row;  // fixed-order sum (lanes.hpp): the same bits at any vector width
      lane_loop(nx, [&](int i, int l) { row.s[l] += fr[i]; });
      part[r] = row.total();
    }
  }
  const double fs = sum_in_order(part.data(), rows);
  // Dirichlet contributions of the free-boundary faces: c_b * (dt p_b).
  for (int a = 0; a < 3; ++a) {
    const int b1 = (a + 1) % 3, b2 = (a + 2) % 3;
    const std::uint8_t* fl = flag[a].data();
    for (int side = 0; side < 2; ++side)
      for_free_side(a, side, [&](const int* I, long cell, long face, long ghost) {
        if (!(fl[face] & kFreeBC)) return;
        const double area = h[b1][I[b1] + 1] * h[b2][I[b2] + 1];
        b[cell] += 2.0 * area * ih[a][I[a] + 1] * iap[a][face] * pb[ghost];
      });
  }
  return 1e-3 * std::sqrt(fs);
}

// u = U~ - grad(p) / a_P on solved and free-boundary faces; p ghosts: periodic copies and, on
// free boundaries, 2 p_b - p_P so that the two-point gradient is (p_b - p_P)/(h/2).
POWDERSTREAM_FLAG_SELECT_SIMD void Flow::correct(const std::vector<double>& ph_in,
                                                 GuardStats* guard) {
  std::vector<double>& ph = const_cast<std::vector<double>&>(ph_in);
  double* x = ph.data();
  for (int a = 0; a < 3; ++a) {
    const int na = n(a);
    const int b1 = inner_axis(a), b2 = outer_axis(a);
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
          x[gl] = sides[2 * a] == static_cast<int>(Side::free) ? 2.0 * pb[gl] - x[c0] : x[c0];
          x[gh] = sides[2 * a + 1] == static_cast<int>(Side::free) ? 2.0 * pb[gh] - x[cl] : x[cl];
        }
      }
  }
  // With guard: the guard's figures in the same pass. Periodic duplicates are left out: they
  // become copies of face 0 (fill_ghosts), which is counted. Wall faces that fill_ghosts sets
  // are fixed faces, which keep their value here. So the figures are those of the final field.
  double vmax = 0.0, dmax = 0.0;
  long nbad = 0;
  for (int c = 0; c < 3; ++c) {
    const long sc = stride(c);
    const double* T = til[c].data();
    double* U = vel[c].data();
    const double* O = old[c].data();
    const std::uint8_t* fl = flag[c].data();
    const double* idc = id[c].data() + 1;
    const double* IA = iap[c].data();
    const int mx = g.nx + (c == 0), my = g.ny + (c == 1), mz = g.nz + (c == 2);
    const bool stats = guard != nullptr;
    // max is order independent and the count exact: the same figures on any thread count
#pragma omp parallel for collapse(2) schedule(static) reduction(max : vmax, dmax) reduction(+ : nbad) if (parallel())
    for (int k = 0; k < mz; ++k)
      for (int j = 0; j < my; ++j) {
        const long P0 = g.index(0, j, k);
        const int jk[3] = {0, j, k};
        // fixed faces and periodic duplicates keep U~ (a select: the loop vectorises). Row
        // pointers declared here: the shared pointers of the parallel region would be reloaded
        // in the loop (a store through U might alias them) and GCC would not vectorise it.
        const double* __restrict Tr = T + P0;
        const double* __restrict xr = x + P0;
        const double* __restrict xw = x + P0 - sc;
        const double* __restrict ir = IA + P0;
        const std::uint8_t* __restrict fr = fl + P0;
        double* __restrict Ur = U + P0;
        const double* __restrict dr = idc;
        const double idr = c == 0 ? 0.0 : idc[jk[c]];
        if (!stats) {
          // only the runs of faces that are neither fixed nor duplicates (Flow::corr_runs): a
          // fixed face keeps U~, which the momentum sweep copied from u (so it holds already),
          // and fill_ghosts sets the duplicates below; the same field as the whole-row loop
          const int* cr = corr_runs[c].data();
          const long row = static_cast<long>(k) * my + j;
          for (int q = corr_ptr[c][row]; q < corr_ptr[c][row + 1]; ++q) {
            const int a = cr[2 * q], b = cr[2 * q + 1];
#pragma omp simd
            for (int i = a; i < b; ++i)
              Ur[i] = Tr[i] - (xr[i] - xw[i]) * (c == 0 ? dr[i] : idr) * ir[i];
          }
        } else {
          const double* __restrict Or = O + P0;
          long bad = 0;  // |u| <= DBL_MAX is false for NaN and inf
          double vm = 0.0, dm = 0.0;
          // the loop once per kind of 1/distance: along x per face (X), else one per row; as one
          // loop with `c == 0 ? dr[i] : idr` GCC keeps the conditional load on NEON, scalar.
          // Inlined: as a function of its own (GCC's choice for avx512) the loop reads the row's
          // pointers through the closure at every face, and stays scalar.
          auto guarded = [&](auto along_x) __attribute__((always_inline)) {
            constexpr bool X = decltype(along_x)::value;
#pragma omp simd reduction(max : vm, dm) reduction(+ : bad)
            for (int i = 0; i < mx; ++i) {
              const double v = Tr[i] - (xr[i] - xw[i]) * (X ? dr[i] : idr) * ir[i];
              const std::uint8_t f = fr[i];
              // (selects as bit blends: with `?:` the loop stays scalar on NEON, common/blend.hpp)
              const double u = blend((f & (kFixed | kDup)) != 0, Tr[i], v);
              Ur[i] = u;
              const bool dup = (f & kDup) != 0;
              const double a = std::fabs(u);
              bad += (!dup & !(a <= 1.7976931348623157e308)) ? 1 : 0;
              vm = std::max(vm, blend(dup, 0.0, a));
              dm = std::max(dm, blend((f & kNotSolved) != 0, 0.0, std::fabs(u - Or[i])));
            }
          };
          if (c == 0) guarded(std::true_type{});
          else guarded(std::false_type{});
          vmax = std::max(vmax, vm);
          dmax = std::max(dmax, dm);
          nbad += bad;
        }
        // The row's ghost values beyond the x sides, as fill_ghosts sets them, while the row is
        // in cache (done from fill_ghosts, the x sides touch two cache lines of every row of the
        // grid: most of its time). The y and z sides follow in fill_ghosts; they overwrite what
        // the x rule would give in their ghost rows, so the field is the same.
        x_side_ghosts(U + P0, c);
      }
  }
  if (guard) {
    guard->vmax = vmax;
    guard->dmax = dmax;
    guard->nbad = nbad;
  }
  const double tg = cpu_now();
  fill_ghosts(vel, false);  // periodic duplicates and ghost layers (the x sides: above)
  times.ghosts += cpu_now() - tg;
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
    // row pointers and a max reduction: vectorised (the same values; max is order independent)
    double m = 0.0;
    const long P0 = g.index(0, j, k);
    const double *__restrict Ur = U + P0, *__restrict Vr = V + P0, *__restrict Vn = V + P0 + sy,
                 *__restrict Wr = W + P0, *__restrict Wn = W + P0 + sz, *__restrict hxr = hx;
    const double hyj = hy[j], hzk = hz[k];
    const int nx = g.nx;
#pragma omp simd reduction(max : m)
    for (int i = 0; i < nx; ++i) {
      const double r = ax * std::max(std::fabs(Ur[i]), std::fabs(Ur[i + 1])) / hxr[i] +
                       ay * std::max(std::fabs(Vr[i]), std::fabs(Vn[i])) / hyj +
                       az * std::max(std::fabs(Wr[i]), std::fabs(Wn[i])) / hzk;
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
  const double c_start = cpu_now();
  const double dt = dt_in > 0.0 ? dt_in : next_dt();
  if (!(dt > 0.0) || !std::isfinite(dt)) throw DivergenceError("time step is not finite");
  info.dt = dt;
  double tp = cpu_now();
  // the velocity for the restore on failure (parallel copies: serial memcpy of ~30 B per cell
  // would be a few % of a two-thread step); p itself is not written before the step succeeds
  // (the solves work in phi)
  copy_parallel(old[0], vel[0]);
  copy_parallel(old[1], vel[1]);
  copy_parallel(old[2], vel[2]);
  times.copy_state += cpu_now() - tp;
  tp = cpu_now();
  free_bc_pressure();
  set_current_dt(dt);
  times.boundary += cpu_now() - tp;
  tp = cpu_now();
  if (force_on) face_forces(dt);
  times.forces += cpu_now() - tp;
  auto restore = [&]() {
    for (int c = 0; c < 3; ++c) vel[c] = old[c];
  };
  // Predictor: U~(u^n) with the old pressure gradient.
  copy_parallel(phi, p);
  auto t0 = clk::now();
  double tm = cpu_now();
  hop(dt);
  times.momentum += cpu_now() - tm;
  info.t_momentum += secs(t0);
  t0 = clk::now();
  tm = cpu_now();
  correct(phi);
  times.correct += cpu_now() - tm;
  info.t_correct += secs(t0);
  // Initial guess of the first pressure solve: p extrapolated linearly in time from the last two
  // steps, p^n + (dt / dt_prev)(p^n - p^(n-1)). Each solve converges to its own stopping rule
  // from any guess; a better one cuts the first corrector's iterations (default nozzle: 2 -> 1
  // per step, the last corrector unchanged). Solid cells hold p = 0 in both (decoupled rows).
  if (dt_prev > 0.0 && p_prev.size() == p.size()) {
    tp = cpu_now();
    const double r = dt / dt_prev;
    double* __restrict ph = phi.data();
    const double* __restrict pn = p.data();
    const double* __restrict pp = p_prev.data();
    // interior cells only: the ghosts of phi keep the values the predictor's correction set
    // (p_prev's ghosts are not part of a saved state)
#pragma omp parallel for collapse(2) schedule(static) if (parallel())
    for (int k = 0; k < g.nz; ++k)
      for (int j = 0; j < g.ny; ++j) {
        const long P0 = g.index(0, j, k);
#pragma omp simd
        for (int i = 0; i < g.nx; ++i) ph[P0 + i] = pn[P0 + i] + r * (pn[P0 + i] - pp[P0 + i]);
      }
    times.copy_state += cpu_now() - tp;
  }
  GuardStats guard;
  for (int corr = 0; corr < prm.correctors; ++corr) {
    t0 = clk::now();
    double tm2 = cpu_now();
    hop(dt);
    times.momentum += cpu_now() - tm2;
    info.t_momentum += secs(t0);
    t0 = clk::now();
    double tc = cpu_now();
    const double scale = assemble_rhs(dt);
    times.rhs += cpu_now() - tc;
    tc = cpu_now();
    const double rel = corr + 1 < prm.correctors ? prm.p_rel_tol : 0.0;
    SolveStats st = poisson.solve(phi, rhs, prm.p_tol, prm.p_max_iter, scale, rel);
    times.pressure += cpu_now() - tc;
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
    tm2 = cpu_now();
    correct(phi, corr + 1 == prm.correctors ? &guard : nullptr);
    times.correct += cpu_now() - tm2;
    info.t_correct += secs(t0);
  }
  // Divergence / blow-up guard: keep the last good state (figures from the last correction).
  tp = cpu_now();
  const double vmax = guard.vmax, dmax = guard.dmax;
  const long nbad = guard.nbad;
  const bool finite = nbad == 0;
  if (!finite || vmax > prm.speed_limit) {
    restore();
    std::ostringstream os;
    os << "the gas flow diverged in step " << steps + 1 << " (t = " << time << " s, dt = " << dt
       << " s): " << (finite ? "max speed " + std::to_string(vmax) + " m/s above the limit " +
                                   std::to_string(prm.speed_limit) + " m/s"
                             : std::string("non-finite velocity"));
    throw DivergenceError(os.str());
  }
  // p^n becomes p_prev, phi the new p (copies, not swaps: Python holds views of the buffers)
  shift_parallel(p_prev, p, phi);
  dt_prev = dt;
  times.guard += cpu_now() - tp;
  info.change = vmax > 0.0 ? dmax / vmax : 0.0;
  info.t_total = secs(t_start);
  times.total += cpu_now() - c_start;
  ++times.steps;
  time += dt;
  ++steps;
  return info;
}

}  // namespace powderstream::cfd
