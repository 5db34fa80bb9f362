// SPDX-License-Identifier: GPL-3.0-or-later
// Transport of a passive scalar by the gas flow (scheme and boundaries: scalar_transport.hpp).
#include "cfd/scalar_transport.hpp"

#include <omp.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <type_traits>

#include "cfd/van_leer.hpp"

namespace powderstream::cfd {

namespace {
// Face kinds (ScalarTransport::mask_).
constexpr std::uint8_t kAdv = 1;     // an advective flux: not both cells solid
constexpr std::uint8_t kDiff = 2;    // a diffusive flux: both cells fluid
constexpr std::uint8_t kLimPos = 4;  // limited for F >= 0: the second upwind cell (LL) is fluid
constexpr std::uint8_t kLimNeg = 8;  // limited for F < 0: HH is fluid
}  // namespace

ScalarTransport::ScalarTransport(const Flow& flow, double D, double inlet, double outside)
    : diffusivity(D), inlet_value(inlet), outside_value(outside), f_(flow), g_(flow.g) {
  if (!(D >= 0.0) || !std::isfinite(D)) throw std::invalid_argument("diffusivity must be finite and >= 0");
  const Axis* ax[3] = {&g_.ax, &g_.ay, &g_.az};
  theta_max_ = 0.5;
  for (int a = 0; a < 3; ++a) {
    const Axis& A = *ax[a];
    h_[a].assign(A.n + 2, 0.0);
    for (int i = -1; i <= A.n; ++i) h_[a][i + 1] = A.width[i + 1];
    id_[a].assign(A.n + 2, 0.0);
    wl_[a].assign(A.n + 2, 0.5);
    for (int fc = 0; fc <= A.n; ++fc) {
      id_[a][fc + 1] = 1.0 / A.cdist[fc];
      // linear interpolation to the face between the centres of cells fc-1 (L) and fc (H):
      // weight of L = (x_H - x_f) / (x_H - x_L) = (h_H / 2) / d
      const double wl = 0.5 * A.width[fc + 1] / A.cdist[fc];
      wl_[a][fc + 1] = wl;
      if (fc > 0 && fc < A.n) theta_max_ = std::max(theta_max_, std::max(wl, 1.0 - wl));
    }
  }
  const std::size_t N = g_.size;
  c.assign(N, 0.0);
  vol_.assign(N, 0.0);
  for (int a = 0; a < 3; ++a) {
    mask_[a].assign(N, 0);
    flux_[a].assign(N, 0.0);
  }
  const std::vector<std::uint8_t>& S = f_.solid;
  for (int k = 0; k < g_.nz; ++k)
    for (int j = 0; j < g_.ny; ++j)
      for (int i = 0; i < g_.nx; ++i) {
        const long P = g_.index(i, j, k);
        if (S[P]) c[P] = inlet_value;
        else vol_[P] = 1.0 / (h_[0][i + 1] * h_[1][j + 1] * h_[2][k + 1]);
      }
  for (int a = 0; a < 3; ++a) {
    const long s = stride(a);
    const int na = n(a);
    const bool per = f_.sides[2 * a] == static_cast<int>(Side::periodic);
    for (int k = 0; k < g_.nz + (a == 2); ++k)
      for (int j = 0; j < g_.ny + (a == 1); ++j)
        for (int i = 0; i < g_.nx + (a == 0); ++i) {
          const int I[3] = {i, j, k};
          const int fc = I[a];
          const long P = g_.index(i, j, k);
          if (fc == na) continue;  // the high boundary face: free / wall rule, or the seam copy
          if (fc == 0 && !per) continue;  // low boundary face of a free / wall side
          // the seam face (fc == 0, periodic): L is the ghost copy of cell na - 1, first order
          const bool sL = S[P - s] != 0, sH = S[P] != 0;
          std::uint8_t m = 0;
          if (!(sL && sH)) m |= kAdv;
          if (!sL && !sH) {
            m |= kDiff;
            if (fc >= 1 && (fc >= 2 || per) && !S[P - 2 * s]) m |= kLimPos;
            if (fc >= 1 && (fc + 1 <= na - 1 || per) && !S[P + s]) m |= kLimNeg;
          }
          mask_[a][P] = m;
          if (sL != sH) {
            inlet_face_[a].push_back(P);
            inlet_sign_[a].push_back(sL ? 1.0 : -1.0);
          }
        }
  }
  periodic_ghosts();
}

void ScalarTransport::periodic_ghosts() {
  for (int a = 0; a < 3; ++a) {
    if (f_.sides[2 * a] != static_cast<int>(Side::periodic)) continue;
    const int b1 = (a + 1) % 3, b2 = (a + 2) % 3;
    for (int q = 0; q < n(b2); ++q)
      for (int r = 0; r < n(b1); ++r) {
        int I[3];
        I[b1] = r;
        I[b2] = q;
        I[a] = -1;
        const long gl = g_.index(I[0], I[1], I[2]);
        I[a] = 0;
        const long c0 = g_.index(I[0], I[1], I[2]);
        I[a] = n(a) - 1;
        const long cl = g_.index(I[0], I[1], I[2]);
        I[a] = n(a);
        const long gh = g_.index(I[0], I[1], I[2]);
        c[gl] = c[cl];
        c[gh] = c[c0];
      }
  }
}

void ScalarTransport::refresh() {
  for (int k = 0; k < g_.nz; ++k)
    for (int j = 0; j < g_.ny; ++j)
      for (int i = 0; i < g_.nx; ++i) {
        const long P = g_.index(i, j, k);
        if (f_.solid[P]) c[P] = inlet_value;
      }
  periodic_ghosts();
}

// Fluxes through the faces of axis a that have cells on both sides in the grid (faces 1 .. n-1:
// their second neighbours lie in the padded range): in parallel over rows, the inner loop along
// x without branches.
void ScalarTransport::fluxes_interior(int a) {
  const long s = stride(a);
  const int na = n(a);
  const int f0 = 1;
  const double* V = f_.vel[a].data();
  const double* C = c.data();
  const std::uint8_t* M = mask_[a].data();
  double* FL = flux_[a].data();
  const double Dm = diffusivity;
  const double *hx = h_[0].data() + 1, *hy = h_[1].data() + 1, *hz = h_[2].data() + 1;
  const double* ida = id_[a].data() + 1;
  const double* wla = wl_[a].data() + 1;
  // rows (j, k) of faces; along a the faces f0 .. na-1 (x: along the row)
  const int jlo = a == 1 ? f0 : 0, jhi = a == 1 ? na : g_.ny;
  const int klo = a == 2 ? f0 : 0, khi = a == 2 ? na : g_.nz;
  const int ilo = a == 0 ? f0 : 0, ihi = a == 0 ? na : g_.nx;
#pragma omp parallel for collapse(2) schedule(static) if (parallel())
  for (int k = klo; k < khi; ++k)
    for (int j = jlo; j < jhi; ++j) {
      const long P0 = g_.index(0, j, k);
      const double* __restrict Vr = V + P0;
      const double* __restrict Cr = C + P0;
      const std::uint8_t* __restrict Mr = M + P0;
      double* __restrict Fr = FL + P0;
      const double* __restrict hxr = hx;
      const double* __restrict idx = ida;
      const double* __restrict wlx = wla;
      // per row: the area factor and the axis weights that do not vary along x
      const double area_row = a == 0 ? hy[j] * hz[k] : (a == 1 ? hz[k] : hy[j]);
      const int fa = a == 1 ? j : k;  // the face index along a for a = 1, 2
      const double id_row = a == 0 ? 0.0 : ida[fa];
      const double wl_row = a == 0 ? 0.0 : wla[fa];
      // the loop once per kind of axis (along x the area and the weights vary per face): as one
      // loop with `a == 0 ? ... : ...` GCC keeps conditional loads on NEON, scalar
      auto row = [&](auto along_x) {
        constexpr bool X = decltype(along_x)::value;
#pragma omp simd
        for (int i = ilo; i < ihi; ++i) {
          const double area = X ? area_row : area_row * hxr[i];
          const double idd = X ? idx[i] : id_row;
          const double wl = X ? wlx[i] : wl_row;
          const double F = Vr[i] * area;
          const std::uint8_t m = Mr[i];
          const double cL = Cr[i - s], cH = Cr[i];
          // both second neighbours loaded (in the padded range for these faces) and every select
          // a bit blend (lanes.hpp): no branch, so the loop vectorises without 512-bit masks
          const double cLL = blend((m & kLimPos) != 0, Cr[i - 2 * s], cL);
          const double cHH = blend((m & kLimNeg) != 0, Cr[i + s], cH);
          const bool pos = F >= 0.0;
          // van Leer from the upwind side of F; theta = weight of the downwind cell
          const double cf = van_leer(blend(pos, cL, cH), blend(pos, cH, cL), blend(pos, cLL, cHH),
                                     blend(pos, 1.0 - wl, wl));
          const double adv = blend((m & kAdv) != 0, F * cf, 0.0);
          const double dif = blend((m & kDiff) != 0, Dm * area * idd * (cH - cL), 0.0);
          Fr[i] = adv - dif;
        }
      };
      if (a == 0) row(std::true_type{});
      else row(std::false_type{});
    }
  (void)s;
}

// The boundary faces of axis a: the seam copy (periodic), the free-side rule, or no flux.
// Adds what enters and leaves through free sides to *in / *out [m^3/s] (serial: a fixed order).
void ScalarTransport::fluxes_boundary(int a, double* in, double* out) {
  const long s = stride(a);
  const int na = n(a);
  const int b1 = (a + 1) % 3, b2 = (a + 2) % 3;
  const double* V = f_.vel[a].data();
  double* FL = flux_[a].data();
  const std::uint8_t* S = f_.solid.data();
  const Side lo = static_cast<Side>(f_.sides[2 * a]), hi = static_cast<Side>(f_.sides[2 * a + 1]);
  const double outside = outside_value;
  double sin_ = 0.0, sout = 0.0;
  for (int q = 0; q < n(b2); ++q)
    for (int r = 0; r < n(b1); ++r) {
      int I[3];
      I[b1] = r;
      I[b2] = q;
      const double area = h_[b1][r + 1] * h_[b2][q + 1];
      I[a] = 0;
      const long p0 = g_.index(I[0], I[1], I[2]);
      const long pn = p0 + static_cast<long>(na) * s;  // face na: the high boundary face
      if (lo == Side::periodic) {
        // the seam: L is the ghost copy of cell na - 1; first-order upwind (the second upwind
        // cells lie outside the padded range), the same flux for face 0 and its duplicate na
        const std::uint8_t m = mask_[a][p0];
        const double F = V[p0] * area;
        const double cL = c[p0 - s], cH = c[p0];
        const double adv = (m & kAdv) ? F * (F >= 0.0 ? cL : cH) : 0.0;
        const double dif = (m & kDiff) ? diffusivity * area * id_[a][1] * (cH - cL) : 0.0;
        FL[p0] = adv - dif;
        FL[pn] = FL[p0];
        continue;
      }
      // low side: the boundary cell is cell 0 (padded index p0), inflow along +axis
      double fl0 = 0.0;
      if (lo == Side::free && !S[p0]) {
        const double F = V[p0] * area;
        fl0 = F >= 0.0 ? F * outside : F * c[p0];
        sin_ += F >= 0.0 ? F * outside : 0.0;
        sout += F >= 0.0 ? 0.0 : -F * c[p0];
      }
      FL[p0] = fl0;
      double fln = 0.0;
      const long cn = pn - s;  // cell na - 1
      if (hi == Side::free && !S[cn]) {
        const double F = V[pn] * area;
        fln = F >= 0.0 ? F * c[cn] : F * outside;
        sout += F >= 0.0 ? F * c[cn] : 0.0;
        sin_ += F >= 0.0 ? 0.0 : -F * outside;
      }
      FL[pn] = fln;
    }
  *in += sin_;
  *out += sout;
}

void ScalarTransport::update(double dts) {
  const double *FX = flux_[0].data(), *FY = flux_[1].data(), *FZ = flux_[2].data();
  const double* IV = vol_.data();
  double* C = c.data();
  const long sy = g_.sy, sz = g_.sz;
  const int nx = g_.nx;
#pragma omp parallel for collapse(2) schedule(static) if (parallel())
  for (int k = 0; k < g_.nz; ++k)
    for (int j = 0; j < g_.ny; ++j) {
      const long P0 = g_.index(0, j, k);
      const double *__restrict fx = FX + P0, *__restrict fy = FY + P0, *__restrict fyn = FY + P0 + sy,
                   *__restrict fz = FZ + P0, *__restrict fzn = FZ + P0 + sz, *__restrict iv = IV + P0;
      double* __restrict cr = C + P0;
      // solid cells have 1/V = 0: unchanged (their faces carry finite fluxes)
#pragma omp simd
      for (int i = 0; i < nx; ++i)
        cr[i] += dts * iv[i] * ((fx[i] - fx[i + 1]) + (fy[i] - fyn[i]) + (fz[i] - fzn[i]));
    }
}

double ScalarTransport::stable_dt() const {
  const double *U = f_.vel[0].data(), *Vv = f_.vel[1].data(), *W = f_.vel[2].data();
  const double *hx = h_[0].data() + 1, *hy = h_[1].data() + 1, *hz = h_[2].data() + 1;
  const double *idx = id_[0].data() + 1, *idy = id_[1].data() + 1, *idz = id_[2].data() + 1;
  const double* IV = vol_.data();
  const long sy = g_.sy, sz = g_.sz;
  const int nx = g_.nx;
  const double cadv = theta_max_ + 0.5, Dm = diffusivity;
  double rate = 0.0;
#pragma omp parallel for collapse(2) schedule(static) reduction(max : rate) if (parallel())
  for (int k = 0; k < g_.nz; ++k)
    for (int j = 0; j < g_.ny; ++j) {
      const long P0 = g_.index(0, j, k);
      const double *__restrict Ur = U + P0, *__restrict Vr = Vv + P0, *__restrict Vn = Vv + P0 + sy,
                   *__restrict Wr = W + P0, *__restrict Wn = W + P0 + sz, *__restrict iv = IV + P0,
                   *__restrict hxr = hx, *__restrict idr = idx;
      const double hyj = hy[j], hzk = hz[k];
      const double dy = idy[j] + idy[j + 1], dz = idz[k] + idz[k + 1];
      double m = 0.0;
#pragma omp simd reduction(max : m)
      for (int i = 0; i < nx; ++i) {
        const double ax = hyj * hzk, ay = hxr[i] * hzk, az = hxr[i] * hyj;
        const double q = (std::fabs(Ur[i]) + std::fabs(Ur[i + 1])) * ax +
                         (std::fabs(Vr[i]) + std::fabs(Vn[i])) * ay +
                         (std::fabs(Wr[i]) + std::fabs(Wn[i])) * az;
        const double d = (idr[i] + idr[i + 1]) * ax + dy * ay + dz * az;
        m = std::max(m, iv[i] * (cadv * q + Dm * d));  // iv = 0 in solid cells
      }
      rate = std::max(rate, m);
    }
  return rate > 0.0 ? 1.0 / rate : 1e300;
}

ScalarStepInfo ScalarTransport::step(double dt) {
  const double c0 = cpu_now();
  ScalarStepInfo info;
  info.dt = dt;
  if (!(dt > 0.0) || !std::isfinite(dt)) throw std::invalid_argument("scalar step: dt must be > 0");
  // sub-steps: the stability rule (header) with a 2 % margin for round-off in the bound
  const double ds = stable_dt();
  const int ns = std::max(1, static_cast<int>(std::ceil(dt / (0.98 * ds))));
  const double dts = dt / ns;
  double in = 0.0, out = 0.0, inl = 0.0;
  for (int sstep = 0; sstep < ns; ++sstep) {
    periodic_ghosts();
    double si = 0.0, so = 0.0;
    for (int a = 0; a < 3; ++a) {
      fluxes_interior(a);
      fluxes_boundary(a, &si, &so);
    }
    double sl = 0.0;
    for (int a = 0; a < 3; ++a) {
      const double* FL = flux_[a].data();
      const std::vector<long>& L = inlet_face_[a];
      const std::vector<double>& sg = inlet_sign_[a];
      for (std::size_t q = 0; q < L.size(); ++q) sl += sg[q] * FL[L[q]];
    }
    update(dts);
    in += dts * si;
    out += dts * so;
    inl += dts * sl;
  }
  periodic_ghosts();
  info.substeps = ns;
  info.inlet = inl;
  info.free_in = in;
  info.free_out = out;
  sum_inlet += inl;
  sum_free_in += in;
  sum_free_out += out;
  // bounds over the fluid cells
  double mn = 1e300, mx = -1e300;
  const double* C = c.data();
  const double* IV = vol_.data();
  const int nx = g_.nx;
#pragma omp parallel for collapse(2) schedule(static) reduction(min : mn) reduction(max : mx) if (parallel())
  for (int k = 0; k < g_.nz; ++k)
    for (int j = 0; j < g_.ny; ++j) {
      const long P0 = g_.index(0, j, k);
      for (int i = 0; i < nx; ++i) {
        const bool fluid = IV[P0 + i] > 0.0;
        mn = std::min(mn, fluid ? C[P0 + i] : 1e300);
        mx = std::max(mx, fluid ? C[P0 + i] : -1e300);
      }
    }
  info.min = mn;
  info.max = mx;
  ++steps;
  cpu_time += cpu_now() - c0;
  return info;
}

double ScalarTransport::total() const {
  // per row, then over the rows in order: the same sum on any thread count
  const long rows = static_cast<long>(g_.ny) * g_.nz;
  std::vector<double> part(rows, 0.0);
  const double* C = c.data();
  const double* IV = vol_.data();
#pragma omp parallel for schedule(static) if (parallel())
  for (long r = 0; r < rows; ++r) {
    const int j = static_cast<int>(r % g_.ny), k = static_cast<int>(r / g_.ny);
    const long P0 = g_.index(0, j, k);
    double acc = 0.0;
    for (int i = 0; i < g_.nx; ++i) {
      const double iv = IV[P0 + i];
      acc += iv > 0.0 ? C[P0 + i] / iv : 0.0;
    }
    part[r] = acc;
  }
  double s = 0.0;
  for (double v : part) s += v;
  return s;
}

}  // namespace powderstream::cfd
