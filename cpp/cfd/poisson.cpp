// SPDX-License-Identifier: GPL-3.0-or-later
// Multigrid-preconditioned conjugate gradients for the pressure equation (see poisson.hpp).
#include "cfd/poisson.hpp"

#include <omp.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace powderstream::cfd {

namespace {

// Rows (j,k) of a level split into equal static blocks, one per thread: the same thread
// count gives the same partition, hence bitwise reproducible sums.
inline bool big(const Level& L) {
  return static_cast<long>(L.nx) * L.ny * L.nz > kOmpMinCells;
}

template <class F>
double reduce_rows(const Level& L, F&& row_sum) {
  const long rows = static_cast<long>(L.ny) * L.nz;
  const int nt = omp_get_max_threads();
  std::vector<double> part(nt, 0.0);
#pragma omp parallel num_threads(nt) if (big(L))
  {
    const int t = omp_get_thread_num();
    const int tn = omp_get_num_threads();
    const long r0 = rows * t / tn, r1 = rows * (t + 1) / tn;
    double s = 0.0;
    for (long r = r0; r < r1; ++r) s += row_sum(static_cast<int>(r % L.ny), static_cast<int>(r / L.ny));
    part[t] = s;
  }
  double s = 0.0;
  for (double v : part) s += v;
  return s;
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
  f.inv_diag.assign(f.size, 0.0);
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
        f.inv_diag[P] = 1.0 / d;
      }
  singular_ = !any_dirichlet;
  f.x.assign(f.size, 0.0);
  f.b.assign(f.size, 0.0);
  f.r.assign(f.size, 0.0);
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
    C.inv_diag.assign(C.size, 1.0);
    for (int K = 0; K < C.nz; ++K)
      for (int J = 0; J < C.ny; ++J)
        for (int I = 0; I < C.nx; ++I) {
          const long P = C.index(I, J, K);
          const double d = C.cx[P] + C.cx[P + 1] + C.cy[P] + C.cy[P + C.sy] + C.cz[P] +
                           C.cz[P + C.sz] + cext[P];
          C.diag[P] = d > 0.0 ? d : 1.0;
          C.inv_diag[P] = 1.0 / C.diag[P];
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
    C.x.assign(C.size, 0.0);
    C.b.assign(C.size, 0.0);
    C.r.assign(C.size, 0.0);
    ext = std::move(cext);
    lv_.push_back(std::move(C));
  }
  // Coarsest level: enough symmetric sweeps to act as an approximate solve.
  const Level& Lc = lv_.back();
  const int nmax = std::max({Lc.nx, Lc.ny, Lc.nz});
  coarse_sweeps_ = std::clamp(nmax * nmax, 4, 64);
  cg_d_.assign(lv_[0].size, 0.0);
  cg_q_.assign(lv_[0].size, 0.0);
}

std::size_t Poisson::bytes() const {
  std::size_t s = 0;
  for (const auto& L : lv_)
    s += sizeof(double) * (L.cx.size() + L.cy.size() + L.cz.size() + L.diag.size() +
                           L.inv_diag.size() + L.x.size() + L.b.size() + L.r.size());
  s += sizeof(double) * (cg_d_.size() + cg_q_.size()) + fluid_.size();
  return s;
}

void Poisson::fill_periodic(int l, std::vector<double>& x) {
  const Level& L = lv_[l];
  double* a = x.data();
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

void Poisson::apply(int l, std::vector<double>& xv, std::vector<double>& yv) {
  fill_periodic(l, xv);
  const Level& L = lv_[l];
  const double* x = xv.data();
  double* y = yv.data();
  const double *cx = L.cx.data(), *cy = L.cy.data(), *cz = L.cz.data(), *dg = L.diag.data();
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

void Poisson::smooth(int l, int colour) {
  Level& L = lv_[l];
  double* x = L.x.data();
  const double* b = L.b.data();
  const double *cx = L.cx.data(), *cy = L.cy.data(), *cz = L.cz.data(), *id = L.inv_diag.data();
  const long sy = L.sy, sz = L.sz;
  const int nx = L.nx;
#pragma omp parallel for collapse(2) schedule(static) if (big(L))
  for (int k = 0; k < L.nz; ++k)
    for (int j = 0; j < L.ny; ++j) {
      const long P0 = L.index(0, j, k);
      const int i0 = (j + k + colour) & 1;
      for (int i = i0; i < nx; i += 2) {
        const long P = P0 + i;
        x[P] = (b[P] + cx[P] * x[P - 1] + cx[P + 1] * x[P + 1] + cy[P] * x[P - sy] +
                cy[P + sy] * x[P + sy] + cz[P] * x[P - sz] + cz[P + sz] * x[P + sz]) *
               id[P];
      }
    }
  fill_periodic(l, L.x);
}

void Poisson::residual(int l) {
  Level& L = lv_[l];
  apply(l, L.x, L.r);
  double* r = L.r.data();
  const double* b = L.b.data();
#pragma omp parallel for collapse(2) schedule(static) if (big(L))
  for (int k = 0; k < L.nz; ++k)
    for (int j = 0; j < L.ny; ++j) {
      const long P0 = L.index(0, j, k);
      for (int i = 0; i < L.nx; ++i) r[P0 + i] = b[P0 + i] - r[P0 + i];
    }
}

void Poisson::vcycle(int l) {
  Level& L = lv_[l];
  std::fill(L.x.begin(), L.x.end(), 0.0);
  const int last = static_cast<int>(lv_.size()) - 1;
  if (l == last) {
    for (int s = 0; s < coarse_sweeps_; ++s) {
      smooth(l, 0);
      smooth(l, 1);
    }
    for (int s = 0; s < coarse_sweeps_; ++s) {
      smooth(l, 1);
      smooth(l, 0);
    }
    return;
  }
  const int nu = 2;  // RB-GS sweeps before and after the coarse correction
  for (int s = 0; s < nu; ++s) {
    smooth(l, 0);
    smooth(l, 1);
  }
  residual(l);
  Level& C = lv_[l + 1];
  const int rx = L.ratio[0], ry = L.ratio[1], rz = L.ratio[2];
  // Restriction = P^T (tensor product of the 1-D inverse tables).
  (void)rx;
  (void)ry;
  (void)rz;
#pragma omp parallel for collapse(2) schedule(static) if (big(C))
  for (int K = 0; K < C.nz; ++K)
    for (int J = 0; J < C.ny; ++J)
      for (int I = 0; I < C.nx; ++I) {
        double s = 0.0;
        for (const auto& [k, wk] : L.rinv[2][K])
          for (const auto& [j, wj] : L.rinv[1][J]) {
            const long P0 = L.index(0, j, k);
            double sj = 0.0;
            for (const auto& [i, wi] : L.rinv[0][I]) sj += wi * L.r[P0 + i];
            s += wk * wj * sj;
          }
        C.b[C.index(I, J, K)] = s;
      }
  vcycle(l + 1);
  // Prolongation: linear interpolation between coarse cell centres (tensor product).
  double* x = L.x.data();
  const double* xc = C.x.data();
  const int* px = L.pidx[0].data();
  const int* py = L.pidx[1].data();
  const int* pz = L.pidx[2].data();
  const double* wx = L.pw[0].data();
  const double* wy = L.pw[1].data();
  const double* wz = L.pw[2].data();
#pragma omp parallel for collapse(2) schedule(static) if (big(L))
  for (int k = 0; k < L.nz; ++k)
    for (int j = 0; j < L.ny; ++j) {
      const long P0 = L.index(0, j, k);
      double wyz[4];
      long cyz[4];
      for (int q = 0; q < 2; ++q)
        for (int r = 0; r < 2; ++r) {
          wyz[2 * q + r] = wz[2 * k + q] * wy[2 * j + r];
          cyz[2 * q + r] = C.index(0, py[2 * j + r], pz[2 * k + q]);
        }
      for (int i = 0; i < L.nx; ++i) {
        const int a0 = px[2 * i], a1 = px[2 * i + 1];
        const double w0 = wx[2 * i], w1 = wx[2 * i + 1];
        double v = 0.0;
        for (int m = 0; m < 4; ++m) v += wyz[m] * (w0 * xc[cyz[m] + a0] + w1 * xc[cyz[m] + a1]);
        x[P0 + i] += v;
      }
    }
  fill_periodic(l, L.x);
  for (int s = 0; s < nu; ++s) {
    smooth(l, 1);
    smooth(l, 0);
  }
}

double Poisson::dot(const std::vector<double>& a, const std::vector<double>& b, int l) {
  const Level& L = lv_[l];
  const double* pa = a.data();
  const double* pb = b.data();
  return reduce_rows(L, [&](int j, int k) {
    const long P0 = L.index(0, j, k);
    double s = 0.0;
    for (int i = 0; i < L.nx; ++i) s += pa[P0 + i] * pb[P0 + i];
    return s;
  });
}

void Poisson::project(std::vector<double>& v) {
  if (!singular_ || nfluid_ == 0) return;
  const Level& L = lv_[0];
  const std::uint8_t* fl = fluid_.data();
  double* pv = v.data();
  const double mean = reduce_rows(L, [&](int j, int k) {
                        const long P0 = L.index(0, j, k);
                        double s = 0.0;
                        for (int i = 0; i < L.nx; ++i)
                          if (fl[P0 + i]) s += pv[P0 + i];
                        return s;
                      }) /
                      static_cast<double>(nfluid_);
#pragma omp parallel for collapse(2) schedule(static) if (big(L))
  for (int k = 0; k < L.nz; ++k)
    for (int j = 0; j < L.ny; ++j) {
      const long P0 = L.index(0, j, k);
      for (int i = 0; i < L.nx; ++i)
        if (fl[P0 + i]) pv[P0 + i] -= mean;
    }
}

SolveStats Poisson::solve(std::vector<double>& x, std::vector<double>& b, double tol,
                          int max_iter, double scale) {
  SolveStats st;
  Level& L = lv_[0];
  project(b);
  std::vector<double>& r = L.b;  // CG residual = right-hand side of the V-cycle
  std::vector<double>& z = L.x;  // preconditioned residual = V-cycle result
  const double bnorm = std::max(std::sqrt(dot(b, b, 0)), scale);
  if (bnorm == 0.0) {
    std::fill(x.begin(), x.end(), 0.0);
    st.converged = true;
    return st;
  }
  apply(0, x, cg_q_);
  const double* pb = b.data();
  const double* pq = cg_q_.data();
  double* pr = r.data();
#pragma omp parallel for collapse(2) schedule(static) if (big(L))
  for (int k = 0; k < L.nz; ++k)
    for (int j = 0; j < L.ny; ++j) {
      const long P0 = L.index(0, j, k);
      for (int i = 0; i < L.nx; ++i) pr[P0 + i] = pb[P0 + i] - pq[P0 + i];
    }
  project(r);
  double rn = std::sqrt(dot(r, r, 0));
  st.initial_residual = rn / bnorm;
  st.final_residual = st.initial_residual;
  if (rn <= tol * bnorm) {
    st.converged = true;
    return st;
  }
  vcycle(0);
  project(z);
  std::copy(z.begin(), z.end(), cg_d_.begin());
  double rz = dot(r, z, 0);
  for (int it = 1; it <= max_iter; ++it) {
    apply(0, cg_d_, cg_q_);
    const double dq = dot(cg_d_, cg_q_, 0);
    if (!(dq > 0.0) || !std::isfinite(dq)) break;  // breakdown: report as not converged
    const double alpha = rz / dq;
    double* px = x.data();
    double* pd = cg_d_.data();
    double* qq = cg_q_.data();
#pragma omp parallel for collapse(2) schedule(static) if (big(L))
    for (int k = 0; k < L.nz; ++k)
      for (int j = 0; j < L.ny; ++j) {
        const long P0 = L.index(0, j, k);
        for (int i = 0; i < L.nx; ++i) {
          px[P0 + i] += alpha * pd[P0 + i];
          pr[P0 + i] -= alpha * qq[P0 + i];
        }
      }
    rn = std::sqrt(dot(r, r, 0));
    st.iterations = it;
    st.final_residual = rn / bnorm;
    if (rn <= tol * bnorm) {
      st.converged = true;
      break;
    }
    vcycle(0);
    project(z);
    const double rz_new = dot(r, z, 0);
    const double beta = rz_new / rz;
    rz = rz_new;
    const double* pz = z.data();
#pragma omp parallel for collapse(2) schedule(static) if (big(L))
    for (int k = 0; k < L.nz; ++k)
      for (int j = 0; j < L.ny; ++j) {
        const long P0 = L.index(0, j, k);
        for (int i = 0; i < L.nx; ++i) pd[P0 + i] = pz[P0 + i] + beta * pd[P0 + i];
      }
  }
  return st;
}

}  // namespace powderstream::cfd
