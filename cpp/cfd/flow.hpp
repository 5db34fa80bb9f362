// SPDX-License-Identifier: GPL-3.0-or-later
// Incompressible laminar Navier-Stokes on the staggered grid of grid.hpp, PISO coupling.
//
// Equations (paper eqs. 1-2, DESIGN section 4), kinematic pressure p [m^2/s^2]:
//   div u = 0,   du/dt + div(u u) = -grad p + nu lap u + f.
// Space: finite volumes on the MAC grid, second order, conservative form, graded-grid weights:
// two-point gradients for the viscous fluxes; for the convective flux F phi through each face of
// a velocity control volume, the advecting velocity F is the linear interpolant of the normal
// velocities (as before, consistent with the discrete continuity) and the transported component
// phi is, by FlowParams::convection,
//   kLinear:  the linear interpolant (central differences, "Gauss linear" in OpenFOAM terms):
//             second order but unbounded; at cell Reynolds numbers |u| h / nu >> 2 (the nozzle
//             jets: 12.6 m/s x 0.25 mm / 1.34e-5 m^2/s = 235) it produces wiggles that the
//             explicit convection amplifies nonlinearly (the default nozzle blew up at 1 ms);
//   kLimited: van Leer's TVD limited value (van Leer 1974; Sweby 1984, flow.cpp van_leer()),
//             phi_U + psi(r) (phi_lin - phi_U) from the upwind side of F: the linear value where
//             the profile is smooth (second order), first-order upwind at extrema, never outside
//             its two neighbours. Default for nozzle flows (cfd.convection = "limited").
// Second upwind neighbours beyond the padded range wrap on periodic axes and are the upwind
// value itself (upwind face) elsewhere; a face on a solid (mirror) keeps the linear value, i.e.
// the wall velocity.
// Time (PISO, Issa 1986, as icoFoam): the momentum equation of a face, implicit Euler,
//   a_P u = u^n/dt + f + nu sum_nb w_nb u_nb - div(u u) - grad p = H(u) - grad p,
// a_P = 1/dt + nu sum_nb w_nb (the viscous diagonal; a neighbour inside a solid counts twice,
// the no-slip mirror). The predictor evaluates U~ = H(u^n)/a_P with the old pressure; each of
// the correctors (default 2) re-evaluates U~ = H(u)/a_P with the latest velocity (PISO's H
// step, convection explicit with the latest field), solves
//   div(grad p / a_P) = div U~   (zero normal gradient on walls/outlets, Dirichlet total
// pressure on free boundaries; the multigrid hierarchy is rebuilt only when dt changes), and
// corrects u = U~ - grad p / a_P, divergence free to the solver tolerance (the non-final
// correctors may stop earlier, at FlowParams::p_rel_tol of their initial residual, as icoFoam's
// relTol: their pressure only feeds the next corrector's H). The first solve starts from p
// extrapolated in time, p^n + (dt/dt_prev)(p^n - p^(n-1)). Converged, this is
// implicit Euler; with m correctors each Fourier mode is amplified by
//   G = (1/A) sum_{j<=m} J^j + J^(m+1),  A = dt a_P,  J = dt (viscous off-diagonal - convection)/A,
// which is stable at any diffusion number for Courant numbers (sum over axes of |u| dt / h)
// up to 1 for m = 1..3 and 0.8 beyond with linear convection, and up to 0.5 for every m with
// first-order upwind convection (J = -C (1 - e^{-i theta}) ...), which the limited scheme becomes
// at extrema: its bound is 0.5 (the Python layer enforces both; tests/cfd/test_solver.py
// checks them over the 3-D mode space). First order in time (as icoFoam's Euler), second order
// in space. A transient dominated by viscosity (nu dt sum 4/h^2 >> 1) is damped more slowly than
// by a converged implicit solve; the steady state does not depend on dt.
#pragma once

#include <array>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include "cfd/grid.hpp"
#include "cfd/poisson.hpp"

namespace powderstream::cfd {

// Errors the Python layer turns into powderstream.errors.SimulationError.
struct PressureError : std::runtime_error {
  using std::runtime_error::runtime_error;
};
struct DivergenceError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// Face flags (one byte per face per component, padded layout).
enum FaceFlag : std::uint8_t {
  kFixed = 1,    // velocity prescribed (wall, outlet, solid): never updated
  kFreeBC = 2,   // normal face on a free boundary (Dirichlet total pressure)
  kDup = 4,      // face n of a periodic axis, copy of face 0
  kInside = 8,   // both neighbouring cells solid: holds the wall velocity for mirroring
  // Tangential neighbour inside the solid: use the mirror value 2 u_wall - u_P (no-slip at the
  // solid face). Tangential axes of component c: t0 = (c+1)%3, t1 = (c+2)%3.
  kMirT0Lo = 16,
  kMirT0Hi = 32,
  kMirT1Lo = 64,
  kMirT1Hi = 128,
};

// Convection schemes (FlowParams::convection).
enum Convection : int {
  kLinear = 0,   // central ("Gauss linear"): second order, unbounded (verification cases)
  kLimited = 1,  // van Leer TVD (nozzle flows): second order where smooth, bounded at jumps
};

struct FlowParams {
  double nu = 1.343e-5;        // [m^2/s] kinematic viscosity
  double courant = 0.5;        // [-] max sum_d |u_d| dt / h_d
  double diffusion = 0.5;      // [-] unused (kept for the binding; the viscous term is implicit)
  double max_dt = 1e-5;        // [s] upper bound of the time step
  int correctors = 2;          // PISO correctors (>= 1; 2 as icoFoam and the paper)
  double p_tol = 1e-6;         // relative residual of the pressure solve
  // [-] OpenFOAM's relTol for the non-final correctors: their solve also stops once the residual
  // fell by this factor (0 = every corrector to p_tol). The last corrector, whose pressure
  // makes the step's velocity divergence free, always solves to p_tol.
  double p_rel_tol = 0.0;
  int p_max_iter = 500;        // CG iterations per solve
  // [m^2/s^2] kinematic total pressure p0 of each free side (x-, x+, y-, y+, z-, z+)
  std::array<double, 6> p0 = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
  double speed_limit = 1e30;   // [m/s] a speed above this counts as divergence
  int convection = 1;          // kLinear (0) or kLimited (1, van Leer TVD), see the notes above
};

struct StepInfo {
  double dt = 0.0;
  double change = 0.0;  // max |u^{n+1} - u^n| / max |u^{n+1}| over the unknown faces
  std::vector<int> iterations;
  std::vector<double> residuals;
  // Wall time [s] of the parts of the step (diagnostics for the benchmarks).
  double t_momentum = 0.0, t_pressure = 0.0, t_correct = 0.0, t_total = 0.0;
};

// Accumulated CPU time (calling thread) of the phases of step() [s] (profiling; reset_times()).
struct FlowTimes {
  double copy_state = 0.0;   // u^n, p^n saved for the restore on failure
  double boundary = 0.0;     // free-boundary total pressure, a_P / matrix rebuild when dt changes
  double forces = 0.0;       // u^n/dt + f at the faces
  double momentum = 0.0;     // H(u)/a_P (convection + viscous off-diagonal), all evaluations
  double rhs = 0.0;          // pressure right-hand side -V div U~
  double pressure = 0.0;     // MG-PCG solves
  double correct = 0.0;      // u = U~ - grad p / a_P
  double ghosts = 0.0;       // ghost layers / periodic copies after each correction
  double guard = 0.0;        // divergence / blow-up check
  double total = 0.0;
  long steps = 0;
};

class Flow {
 public:
  // side kinds in order x-, x+, y-, y+, z-, z+ (Side), wall velocities [m/s] per side;
  // solid: (nz, ny, nx) contiguous, nonzero = solid.
  Flow(Grid g, FlowParams prm, std::array<int, 6> sides,
       std::array<std::array<double, 3>, 6> wall_velocity, const std::vector<std::uint8_t>& solid);

  StepInfo step(double dt);   // dt <= 0: from the Courant / upper-bound rule (see flow.cpp)
  double stable_dt() const;   // the rule at the current velocity
  double next_dt() const;     // the step that step(0) takes (stable_dt with hysteresis)
  double current_dt() const { return coef_dt_; }  // dt of the current pressure matrix
  void set_current_dt(double dt);  // rebuild a_P and the pressure matrix for dt (restarts)
  void set_wall_velocity(int side, std::array<double, 3> v);
  void finalize_fixed();      // after the fixed face values were written from outside
  std::vector<double> divergence() const;  // (nz,ny,nx) [1/s]

  Grid g;
  FlowParams prm;
  std::array<int, 6> sides;
  std::array<std::array<double, 3>, 6> wall_vel;
  std::vector<double> vel[3];   // u, v, w (padded)
  std::vector<double> old[3];   // state at the start of the step (restored on failure)
  std::vector<double> base[3];  // u^n + dt f at the faces
  std::vector<double> til[3];   // U~
  std::vector<double> p, phi, rhs, pb, extra;
  // Pressure of the step before the last one and the step that led from it [s]: the first
  // pressure solve starts from p^n + (dt / dt_prev)(p^n - p_prev) (dt_prev = 0: from p^n).
  std::vector<double> p_prev;
  double dt_prev = 0.0;
  std::vector<double> force;    // (nz, ny, nx, 3) cell-centred body force [m/s^2]
  // Whether `force` is applied. Off, the step skips the face-force pass (u^n/dt + f at every
  // face: 3-4 % of a gas-only step) and the momentum sweep takes u^n/dt from u^n itself. The
  // Python FlowSolver turns it off for a new solver and on as soon as the force array is handed
  // out for writing (FlowSolver.body_force); on by default here.
  bool force_on = true;
  std::vector<std::uint8_t> solid;  // padded
  std::vector<std::uint8_t> flag[3];
  Poisson poisson;
  double time = 0.0;
  long steps = 0;
  std::size_t bytes() const;
  FlowTimes times;
  void reset_times() {
    times = FlowTimes();
    poisson.reset_times();
  }
  double* iap_view(int c) { return iap[c].data(); }  // 1/a_P [s] (diagnostics)

 private:
  std::vector<double> h[3], ih[3], id[3], tw[3];  // per axis, index i+1 (i = -1..n)
  std::vector<double> fwl[3], fwr[3];  // per axis, face f (index f+1): h_l/(h_l+h_r), h_r/(h_l+h_r)
  std::vector<double> iap[3];  // 1 / a_P of each face [s]
  // Per component, the runs [a, b) of solved faces of each row (j, k) of its faces (x-indices,
  // pairs in solved_runs), those of row r = k * my + j from solved_ptr[r] to solved_ptr[r + 1]
  // (build_flags).
  std::vector<int> solved_runs[3], solved_ptr[3];
  // The same for the faces the velocity correction changes (neither kFixed nor kDup).
  std::vector<int> corr_runs[3], corr_ptr[3];
  // Per run: 1 when no mirror rule applies to any of its faces (none of the run's faces has a
  // mirror bit, nor do the faces behind its tangential neighbours toward them): the sweep then
  // takes the kernel without flags (hop_face<.., PLAIN>), which gives the same values.
  // Bits: kRunPlain; kRunBackedY / kRunBackedZ: the faces behind the run along y / z are all
  // solved faces of plain runs (the limited sweep shares their fluxes, hop_face_shared).
  std::vector<std::uint8_t> solved_plain[3];
  static constexpr std::uint8_t kRunPlain = 1, kRunBackedY = 2, kRunBackedZ = 4;
  std::vector<long> solved_cost[3];  // prefix sums of the rows' estimated sweep work
  double coef_dt_ = -1.0;      // dt of the current a_P and pressure coefficients
  double hop_idt_ = 0.0;       // [1/s] 1/dt of the momentum sweep under way
  void build_ap(double dt);
  bool active[3];  // axis with more than one cell or not periodic
  void build_flags();
  void build_poisson();
  // Ghost layers and periodic duplicates of the velocity; x_sides = false leaves the x sides
  // out (Flow::correct sets them row by row).
  void fill_ghosts(std::vector<double>* v, bool x_sides = true);
  void x_side_ghosts(double* row, int c) const;
  void face_forces(double dt);
  void hop(double dt);
  template <int C, bool LIM>
  void hop_component();
  void free_bc_pressure();
  // f(I, cell, face, ghost) for every boundary cell of the free side (axis a, side 0 = low,
  // 1 = high), in parallel over its rows: I the cell's (i, j, k), cell and ghost the padded
  // indices of the cell and of the ghost beyond the side, face that of the boundary face (in the
  // layout of component a). Defined in flow.cpp.
  template <class F>
  void for_free_side(int a, int side, F&& f);
  // f(I, P) for every index of the plane I[a] = ia (the other two axes over their cells), in
  // parallel over its rows; P the padded index of I. Defined in flow.cpp.
  template <class F>
  void for_plane(int a, int ia, F&& f);
  double assemble_rhs(double dt);  // returns the residual-normalisation floor
  // The blow-up guard's figures of the corrected velocity, gathered in the last correction's
  // pass (Flow::step): max |u| and max |u - u^n| over the faces, non-finite faces counted.
  struct GuardStats {
    double vmax = 0.0, dmax = 0.0;
    long nbad = 0;
  };
  void correct(const std::vector<double>& ph, GuardStats* guard = nullptr);
  int n(int a) const { return a == 0 ? g.nx : (a == 1 ? g.ny : g.nz); }
  bool parallel() const { return static_cast<long>(g.cells()) > kOmpMinCells; }
  long stride(int a) const { return a == 0 ? 1 : (a == 1 ? g.sy : g.sz); }
};

}  // namespace powderstream::cfd
