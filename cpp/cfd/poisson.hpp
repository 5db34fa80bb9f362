// SPDX-License-Identifier: GPL-3.0-or-later
// Pressure Poisson solver: conjugate gradients preconditioned by one geometric multigrid
// V-cycle on the Cartesian hierarchy.
//
// The system is the finite-volume Laplacian in volume-integrated form (symmetric positive
// (semi-)definite):  diag_P x_P - sum_f c_f x_N(f) = b_P,  c_f = A_f / d_f [m] on each open
// face (A_f face area, d_f distance between the two cell centres), diag_P = sum_f c_f + e_P,
// where e_P collects the Dirichlet faces (total-pressure free boundaries, c = A / (h/2)).
// Faces on walls, solid cells and fixed-velocity outlets have c = 0 (zero normal gradient);
// solid cells are decoupled (diag 1, b 0). Without any Dirichlet face the operator is singular
// (constant null space); the right-hand side and the preconditioned residual are then projected
// onto zero mean, which is the standard treatment of a consistent Neumann problem.
//
// Multigrid (cell-centred, e.g. Trottenberg, Oosterlee & Schueller, "Multigrid", 2001, ch. 5):
// each axis with n >= 2 cells is coarsened by 2 (down to <= 2 cells); the coarse face coefficient is the sum of the
// fine face coefficients it covers divided by the coarsening ratio normal to the face (for a
// uniform grid exactly the rediscretised operator A_c/d_c); restriction sums the residuals of
// the children, prolongation injects the coarse correction (P = R^T). Smoother: red-black
// Gauss-Seidel, colours in the order R,B before and B,R after the coarse correction, so the
// V-cycle is a symmetric positive definite operator and may precondition CG. Red-black order
// makes every sweep independent of the thread count, so the whole solve is bitwise
// reproducible; reductions are summed per thread in a fixed order.
#pragma once

#include <cstdint>
#include <utility>
#include <vector>

namespace powderstream::cfd {

// Loops over fewer cells than this run on one thread (an OpenMP region costs more than the
// work on a small grid or a coarse multigrid level, above all on a shared machine). The
// decision depends only on the grid, so a run stays bitwise reproducible per thread count.
constexpr long kOmpMinCells = 32768;

struct Level {
  int nx = 0, ny = 0, nz = 0;
  long sy = 0, sz = 0;
  std::size_t size = 0;
  bool per[3] = {false, false, false};
  int ratio[3] = {1, 1, 1};  // coarsening ratio from this level to the next one
  // Prolongation to this level from the next coarser one, per axis and fine index i: two
  // (coarse index, weight) pairs (linear interpolation between coarse cell centres, 3/4 and
  // 1/4; at a non-periodic end the outer weight folds back onto the own cell). The inverse
  // tables list, per coarse index, the (fine index, weight) pairs: restriction = P^T.
  std::vector<int> pidx[3];
  std::vector<double> pw[3];
  std::vector<std::vector<std::pair<int, double>>> rinv[3];
  // Face coefficients at the west/south/bottom face of each cell (padded layout of grid.hpp).
  std::vector<double> cx, cy, cz, diag, inv_diag;
  std::vector<double> x, b, r;
  long index(int i, int j, int k) const { return (i + 1) + sy * (j + 1) + sz * (k + 1); }
};

struct SolveStats {
  int iterations = 0;
  double initial_residual = 0.0;  // ||b - A x0|| / max(||b||, scale)
  double final_residual = 0.0;    // ||b - A x|| / max(||b||, scale)
  bool converged = false;
};

class Poisson {
 public:
  // Build the fine level from its face coefficients and Dirichlet extras (padded arrays of
  // the fine grid); periodic flags per axis. Builds the whole hierarchy.
  void setup(int nx, int ny, int nz, const bool periodic[3], std::vector<double> cx,
             std::vector<double> cy, std::vector<double> cz, const std::vector<double>& extra,
             const std::vector<std::uint8_t>& solid);
  // Solve A x = b (b padded, fine level); x holds the initial guess and receives the result.
  // Stops at ||r||_2 <= tol max(||b||_2, scale) or after max_iter iterations (converged =
  // false). scale >= 0 is a floor of the normalisation (the gas solver passes 1e-3 of the norm
  // of the cell sums of |face flux|): without it a nearly divergence-free U~ (b -> 0, a
  // developed channel) would demand a residual below round-off.
  SolveStats solve(std::vector<double>& x, std::vector<double>& b, double tol, int max_iter,
                   double scale = 0.0);
  // y = A x on level l (x ghosts filled inside).
  void apply(int l, std::vector<double>& x, std::vector<double>& y);
  bool singular() const { return singular_; }
  int levels() const { return static_cast<int>(lv_.size()); }
  const Level& level(int l) const { return lv_[l]; }
  std::size_t bytes() const;

 private:
  std::vector<Level> lv_;
  std::vector<std::uint8_t> fluid_;  // fine-level cells that carry an unknown (not solid)
  long nfluid_ = 0;
  bool singular_ = false;
  int coarse_sweeps_ = 0;
  std::vector<double> cg_r_, cg_z_, cg_d_, cg_q_;

  void fill_periodic(int l, std::vector<double>& x);
  void smooth(int l, int colour);
  void residual(int l);
  void vcycle(int l);
  void project(std::vector<double>& v);
  double dot(const std::vector<double>& a, const std::vector<double>& b, int l);
};

}  // namespace powderstream::cfd
