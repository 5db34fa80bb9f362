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
// uniform grid exactly the rediscretised operator A_c/d_c); restriction is P^T of the linear
// prolongation (applied axis by axis). Smoother: red-black SOR (Gauss-Seidel over-relaxed by
// Poisson::omega_), colours in the order
// R,B before and B,R after the coarse correction, so the V-cycle is a symmetric positive
// definite operator and may precondition CG. Red-black order makes every sweep independent of
// the thread count, and every reduction is summed per grid row, then over the rows in order, so
// the whole solve gives the same bits on any thread count.
//
// Precision and data movement (performance, benchmarks/cfd/results/icofoam.md): the outer CG
// (its vectors, the operator A and every reduction) is double. The V-cycle is only the
// preconditioner and runs in single precision (a mixed-precision preconditioner, e.g.
// Goeddeke, Strzodka & Turek 2007, Int. J. Parallel Emerg. Distrib. Syst. 22:221): it halves
// the memory traffic of the dominant part of the solve; its rounding (1e-7 relative) makes the
// preconditioner slightly non-linear, so CG uses the flexible beta of Notay (2000, SIAM J. Sci.
// Comput. 22:1444), beta = -(z_new . A d)/(d . A d), equal to the classical one in exact
// arithmetic and robust to a variable preconditioner. Its input is scaled by 1/||r|| so that no
// residual under- or overflows single precision. On levels without a periodic axis, run on one
// thread, the smoothing sweeps of one V-cycle leg (with the residual, or the prolongation) are
// fused into one pass over the z-planes (a wavefront: stage s works on plane t - s at step t,
// so every stage sees exactly the values the separate sweeps would see): the same arithmetic
// as separate sweeps, one trip through memory; so are the CG direction update and q = A d. On
// several threads each thread runs these wavefronts over its own slab of z-planes, waiting for
// its neighbours only at the slab boundaries, once per stage (a barrier per plane would cost a
// time slice whenever a thread of the shared machine is descheduled). The V-cycle and the CG
// reductions give the same bits on any thread count.
#pragma once

#include <cstdint>
#include <ctime>
#include <utility>
#include <vector>

namespace powderstream::cfd {

// Loops over fewer cells than this run on one thread (an OpenMP region costs more than the
// work on a small grid or a coarse multigrid level, above all on a shared machine). The
// decision depends only on the grid, so a run stays bitwise reproducible per thread count.
constexpr long kOmpMinCells = 32768;

// Whether the run has its cores to itself (process-wide, like the thread count; set from
// run.dedicated_cores). Then the multigrid legs are fused into one wavefront over the z-planes
// across the threads (rows split among them, one barrier per plane). Off by default: on shared cores a barrier waits for a descheduled partner thread for
// a time slice, thousands of times per step; the default runs the legs as one wavefront per
// slab of planes (poisson.cpp, wavefront_slabs), which waits only at the slab boundaries. The
// arithmetic is the same either way, so are the results (bit for bit, tests/cfd/test_solver.py).
inline bool& dedicated_cores() {
  static bool on = false;
  return on;
}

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
  std::vector<float> fpw[3];  // the same weights in single precision (the V-cycle's)
  std::vector<std::vector<std::pair<int, double>>> rinv[3];
  // Restriction = P^T as compressed rows per axis: coarse index I takes the fine indices
  // ridx[rptr[I] .. rptr[I+1]) with weights rw.
  std::vector<int> rptr[3], ridx[3];
  std::vector<float> rw[3];
  // Along x, the coarse indices [rx0, rx1) whose rows are the interior pattern: fine 2I-1 .. 2I+2
  // with weights 1/4, 3/4, 3/4, 1/4 in that order (restrict_to runs them as one vectorised
  // stride-2 loop, the others by their compressed rows; the same sums in the same order).
  int rx0 = 0, rx1 = 0;
  // Face coefficients at the west/south/bottom face of each cell (padded layout of grid.hpp),
  // double (the operator of the outer CG; the coarse levels keep them only for the setup).
  std::vector<double> cx, cy, cz, diag;
  // Single-precision copies of the V-cycle (preconditioner) and its work arrays.
  std::vector<float> fcx, fcy, fcz, fdiag, finv;
  std::vector<float> x, b, r;
  std::vector<float> tmp1, tmp2;  // axis-by-axis restriction
  // Extension into dead cells (coarse levels only): a coarse cell all of whose children are
  // solid has no coupling (diag 1) and would hold 0, which the linear prolongation would blend
  // into the fluid cells next to the body (a Dirichlet 0 where the body is a Neumann wall).
  // E sets each dead cell that touches fluid cells to the mean of its fluid neighbours (face
  // neighbours, else the 26 neighbours) before the prolongation, and E^T moves the restricted
  // residual of those dead cells onto the same neighbours: dead cell ext_cell[m] takes
  // ext_src[ext_ptr[m] .. ext_ptr[m+1]) with weight ext_w[m] each.
  std::vector<long> ext_cell, ext_src;
  std::vector<int> ext_ptr;
  std::vector<float> ext_w;
  long index(int i, int j, int k) const { return (i + 1) + sy * (j + 1) + sz * (k + 1); }
};

// CPU time of the calling thread [s]: the profiling clock (on a shared machine a wall clock
// would count the waits for a core).
inline double cpu_now() {
  timespec t;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return static_cast<double>(t.tv_sec) + 1e-9 * static_cast<double>(t.tv_nsec);
}

// Accumulated CPU time of the calling thread in the parts of the solves [s] (profiling).
struct PoissonTimes {
  double cg_apply = 0.0;   // q = A d with d.q (double operator)
  double cg_vector = 0.0;  // vector updates, reductions, precision conversions of CG
  double vcycle = 0.0;     // the whole preconditioner
  double smooth = 0.0;     // fused smoothing passes (incl. the residual / prolongation stages)
  double restrict_ = 0.0;  // restriction
  double coarsest = 0.0;   // sweeps on the coarsest level
  std::vector<double> level;  // inclusive time of the V-cycle from each level down
  long solves = 0, iterations = 0, vcycles = 0;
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
  // Stops at ||r||_2 <= max(tol max(||b||_2, scale), rel_tol ||r_0||_2) or after max_iter
  // iterations (converged = false). rel_tol > 0 is OpenFOAM's "relTol" (stop once the residual
  // fell by that factor from its initial value), for the non-final PISO correctors. scale >= 0 is a floor of the normalisation (the gas solver passes 1e-3 of the norm
  // of the cell sums of |face flux|): without it a nearly divergence-free U~ (b -> 0, a
  // developed channel) would demand a residual below round-off.
  SolveStats solve(std::vector<double>& x, std::vector<double>& b, double tol, int max_iter,
                   double scale = 0.0, double rel_tol = 0.0);
  // y = A x on level l (x ghosts filled inside).
  void apply(int l, std::vector<double>& x, std::vector<double>& y);
  bool singular() const { return singular_; }
  int levels() const { return static_cast<int>(lv_.size()); }
  const Level& level(int l) const { return lv_[l]; }
  std::size_t bytes() const;
  PoissonTimes times;
  void reset_times();

 private:
  std::vector<Level> lv_;
  std::vector<std::uint8_t> fluid_;  // fine-level cells that carry an unknown (not solid)
  std::vector<float> fmask_;         // the same as 1 / 0 (vectorisable masks)
  long nfluid_ = 0;
  bool singular_ = false;
  int coarse_sweeps_ = 0;
  // RB-GS sweeps before and after the coarse correction: 3 and 4 cut the iterations of the
  // default nozzle from 12 to 10 and 9 per step but not the time (measured).
  int nu_ = 2;
  // Over-relaxation of the red-black smoothing sweeps (x <- omega x_GS + (1 - omega) x) on
  // every level but the coarsest. With an omega somewhat above 1 red-black SOR smooths the
  // Laplacian better than plain Gauss-Seidel (the analysis of Yavneh 1996, "On red-black SOR
  // smoothing in multigrid", SIAM J. Sci. Comput. 17:180), at the same cost. Pre-sweeps R,B and post-sweeps
  // B,R with the same omega keep the V-cycle symmetric (the SSOR argument), so it still
  // preconditions CG. Measured (benchmarks/cfd/results/icofoam.md): default nozzle 2.87 -> 2.67
  // CG iterations per solve over 15 steps from rest, flat from 1.2 to 1.3, worse from 1.4 on
  // (1.5: 3.03); the cavities and the 1M-cell reference grid take the same iteration counts.
  float omega_ = 1.2f;
  std::vector<double> cg_r_, cg_d_, cg_q_;

  void fill_periodic(int l, std::vector<double>& x);
  void fill_periodic_f(int l, std::vector<float>& x);
  void restrict_to(int l);
  void vcycle(int l);
};

}  // namespace powderstream::cfd
