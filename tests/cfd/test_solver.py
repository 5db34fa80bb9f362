# SPDX-License-Identifier: GPL-3.0-or-later
"""Unit tests of the gas solver: pressure solver, stability claim, conservation, persistence,
determinism and bad input."""

import numpy as np
import pytest

from powderstream._core import _cfd, _common
from powderstream.cfd import FlowSolver, Grid, graded_faces
from powderstream.cfd.solver import max_stable_courant
from powderstream.errors import CaseError, SimulationError


def _poisson(grid: Grid, sides, b, solid=None, tol=1e-10):
    solid = np.zeros(grid.shape, np.uint8) if solid is None else solid.astype(np.uint8)
    return _cfd.poisson_test(grid.x_faces, grid.y_faces, grid.z_faces, sides, solid, tol, 200,
                             np.ascontiguousarray(b, dtype=float))


@pytest.mark.parametrize("sides", [[0, 0, 0, 0, 0, 0], [1, 1, 0, 0, 0, 0], [2, 2, 2, 2, 0, 1]])
def test_multigrid_pcg_converges_grid_independently(sides):
    """MG-preconditioned CG for pure Neumann (walls), mixed Dirichlet/Neumann (free sides) and
    periodic/mixed boundaries.

    Uniform grids 16^3 and 32^3: the true residual ||b - A x|| reaches the requested 1e-10
    relative, and the iteration count does not grow with the grid (at most +2; measured 9-11
    up to 64^3, a multigrid property: plain CG would double). Graded grid (aspect ratio up to
    5) with a solid block: converges to 1e-10 within 40 iterations (point smoothing degrades
    with anisotropy, measured 17-26 on 18^3-30^3). Tolerance: the solver's own stopping
    rule, checked on the recomputed residual."""
    its = []
    rng = np.random.default_rng(1)
    for n in (16, 32):
        g = Grid.uniform((0, 0, 0), (1, 1, 1), (n, n, n))
        b = rng.standard_normal(g.shape)
        if sides == [0, 0, 0, 0, 0, 0]:
            b -= b.mean()  # compatible right-hand side of the Neumann problem
        x, res, it, rel, conv, levels = _poisson(g, sides, b)
        assert conv and levels >= 3
        assert np.linalg.norm(res) <= 1.01e-10 * np.linalg.norm(b)
        its.append(it)
    assert its[1] <= its[0] + 2, its
    n = 16
    f = graded_faces(0.0, 1.0, 0.3, 0.7, 0.4 / n * 2, 2.0 / n * 2, 1.15)
    g = Grid(f, f, f)
    b = rng.standard_normal(g.shape)
    solid = np.zeros(g.shape, bool)
    solid[: g.nz // 3, g.ny // 3 : g.ny // 2, g.nx // 3 : g.nx // 2] = True
    b[solid] = 0.0
    if sides == [0, 0, 0, 0, 0, 0]:
        b[~solid] -= b[~solid].mean()
    x, res, it, rel, conv, levels = _poisson(g, sides, b, solid)
    assert conv and it <= 40
    assert np.linalg.norm(res) <= 1.01e-10 * np.linalg.norm(b)


def test_multigrid_nozzle_body_converges_like_open_box():
    """The nozzle body must not slow the multigrid down: the default nozzle's pressure system on
    a 0.37 mm grid (49 x 49 x 71, the body's thin cone walls make whole coarse cells solid),
    a smooth right-hand side, to 1e-6: at most one iteration more than the same grid without the
    body. Measured 9 with the body and 9 without (10 and 10 with plain Gauss-Seidel smoothing);
    without the extension of the coarse correction into the solid coarse cells
    (cpp/cfd/poisson.hpp, Level::ext_cell) it took 13: the prolongation blended the zero of the
    dead coarse cells into the fluid next to the body, as if the wall held p = 0 instead of a
    zero gradient. With the over-relaxed smoother, a coarse correction prolongated into the
    solid fine cells made CG diverge (no convergence in 200 iterations; Poisson::vcycle masks it)."""
    from powderstream.case import Case

    case = Case.default()
    grid_spec = case.domain.grid.model_copy(update={"spacing": 0.37e-3})
    case = case.model_copy(update={"domain": case.domain.model_copy(update={"grid": grid_spec})})
    s = FlowSolver.from_case(case)
    g = s.grid
    sides = [{"wall": 0, "free": 1, "periodic": 2}[s.boundaries[k]] for k in ("x-", "x+", "y-", "y+", "z-", "z+")]
    zz, yy, xx = np.meshgrid(*[np.linspace(0, 1, n) for n in g.shape], indexing="ij")
    b = np.sin(3 * xx) * np.cos(2 * yy) * np.sin(4 * zz)
    its = {}
    for label, solid in (("body", s._solid), ("open", np.zeros(g.shape, bool))):
        rhs = np.where(solid, 0.0, b)
        x, res, it, rel, conv, levels = _poisson(g, sides, rhs, solid, tol=1e-6)
        assert conv and rel <= 1e-6
        its[label] = it
    assert its["body"] <= its["open"] + 1, its


def test_relative_tolerance_only_loosens_non_final_correctors():
    """pressure_relative_tolerance (OpenFOAM's relTol, 0.05 as icoFoam's tutorials): the first
    of two correctors stops once its residual fell 20x, the last still solves to the tolerance,
    so every step stays divergence free to it (the bound of
    test_divergence_after_each_step_below_tolerance) and needs fewer iterations in all. The flow
    differs from the all-tight run only through the intermediate pressure: after 20 steps of the
    16^3 cavity from rest by < 1e-3 of the lid speed (measured 1.0e-5; first-corrector
    iterations 40 against 84, last-corrector 72 in both)."""
    out = {}
    for rel in (0.0, 0.05):
        s = _cavity(16, pressure_relative_tolerance=rel)
        vol = s.grid.cell_volumes()
        its = [0, 0]
        for _ in range(20):
            info = s.step()
            its = [its[0] + info.iterations[0], its[1] + info.iterations[1]]
            assert info.residuals[-1] <= 1e-6
            fx, fy, fz = s.face_fluxes()
            mag = (np.abs(fx[:, :, 1:]) + np.abs(fx[:, :, :-1]) + np.abs(fy[:, 1:]) + np.abs(fy[:, :-1])
                   + np.abs(fz[1:]) + np.abs(fz[:-1]))
            assert np.linalg.norm(s.divergence() * vol) <= 2e-6 * np.linalg.norm(mag)
        out[rel] = (its, np.array(s.u))
    assert out[0.05][0][0] < out[0.0][0][0]
    assert np.abs(out[0.05][1] - out[0.0][1]).max() < 1e-3


def test_pressure_extrapolation_halves_first_corrector_iterations():
    """The first pressure solve of a step starts from p extrapolated linearly in time from the
    last two steps (cpp/cfd/flow.cpp). On the default nozzle's flow (0.37 mm grid, after 30 steps
    from rest) that halves the first corrector's iterations (measured 10 against 20 over 10
    steps; the last corrector 50 in both), against the same state stepped with the history
    dropped (dt_prev = 0: start from p^n) before each step. Both stay divergence free to the
    tolerance; the flows differ only through the non-final corrector's relTol stop: < 1e-3 of
    the jet speed (measured 2.4e-4 m/s of 12.6 m/s)."""
    from powderstream.case import Case

    case = Case.default()
    grid_spec = case.domain.grid.model_copy(update={"spacing": 0.37e-3})
    case = case.model_copy(update={"domain": case.domain.model_copy(update={"grid": grid_spec})})
    a = FlowSolver.from_case(case)
    for _ in range(30):
        a.step()
    b = FlowSolver.from_case(case)
    b.load_fields(a.state())
    first = {"extrapolated": 0, "from p": 0}
    for _ in range(10):
        ia = a.step()
        b._flow.dt_prev = 0.0
        ib = b.step()
        first["extrapolated"] += ia.iterations[0]
        first["from p"] += ib.iterations[0]
        assert ia.residuals[-1] <= 1e-6 and ib.residuals[-1] <= 1e-6
    assert first["extrapolated"] <= 0.75 * first["from p"], first
    assert np.abs(np.array(a.u) - np.array(b.u)).max() < 1e-3 * 12.6


def test_relative_tolerance_out_of_range_refused():
    g = Grid.uniform((0, 0, 0), (1, 1, 1), (4, 4, 4))
    with pytest.raises(CaseError, match="cfd.pressure_relative_tolerance"):
        FlowSolver(g, 0.01, pressure_relative_tolerance=1.0)


@pytest.mark.parametrize("correctors", [1, 2, 3, 4, 6, 8, 10])
def test_piso_stability_region(correctors):
    """The claim of cpp/cfd/flow.hpp: predictor + m correctors amplify a Fourier mode by
    G = (1/A) sum_{j<=m} J^j + J^(m+1), A = 1 + D0 (D0 = nu dt sum 2/h^2, the implicit viscous
    diagonal), J = (D0 cos-part - i Courant sin-part)/A, and |G| <= 1 (to 1e-12) for every 3-D
    mode with Courant sum <= max_stable_courant(m), for diffusion numbers from 0 to 1000 (the
    viscous term has no time-step limit). At m = 4 and Courant 1 a mode grows, hence the 0.8."""
    xi = np.linspace(0, np.pi, 21)
    X, Y, Z = np.meshgrid(xi, xi, xi, indexing="ij")

    def gmax(C, D0, m):
        off = sum((D0 / 3) * np.cos(q) - 1j * (C / 3) * np.sin(q) for q in (X, Y, Z))
        A = 1 + D0
        J = off / A
        return np.abs(sum(J**j for j in range(m + 1)) / A + J ** (m + 1)).max()

    c_max = max_stable_courant(correctors)
    for C in (c_max, 0.5 * c_max, 0.1):
        for D0 in (0.0, 0.1, 1.0, 10.0, 1000.0):
            assert gmax(C, D0, correctors) <= 1 + 1e-12, (C, D0)
    if correctors == 4:
        assert gmax(1.0, 0.0, 4) > 1


def test_courant_above_stability_limit_refused():
    g = Grid.uniform((0, 0, 0), (1, 1, 1), (4, 4, 4))
    with pytest.raises(CaseError, match="cfd.courant"):
        FlowSolver(g, 0.01, correctors=4, courant=0.9)


def _cavity(n=16, **kw):
    g = Grid.uniform((0, 0, 0), (1, 1, 1), (n, n, n))
    return FlowSolver(g, 0.01, wall_velocity={"y+": (1.0, 0.0, 0.0)}, max_timestep=1.0, **kw)


def test_divergence_after_each_step_below_tolerance():
    """3-D cavity from rest, 20 steps: after every step the discrete mass imbalance of the
    cells, ||V div u||_2, is below 2x the pressure tolerance (1e-6) times the norm of the cell
    sums of |face flux|, a bound of the solver's residual normalisation max(||b||, 1e-3 F)
    since |b| <= F cell by cell (the factor 2 allows for F being taken on U~ inside the solver
    and on u here)."""
    s = _cavity(16)
    vol = s.grid.cell_volumes()
    for _ in range(20):
        s.step()
        fx, fy, fz = s.face_fluxes()
        mag = (np.abs(fx[:, :, 1:]) + np.abs(fx[:, :, :-1]) + np.abs(fy[:, 1:]) + np.abs(fy[:, :-1])
               + np.abs(fz[1:]) + np.abs(fz[:-1]))
        assert np.linalg.norm(s.divergence() * vol) <= 2e-6 * np.linalg.norm(mag)


def test_body_force_off_until_taken_and_same_flow():
    """A new solver applies no body force (the step skips the face-force pass and the momentum
    sweep forms u^n/dt itself); taking ``body_force`` turns it on, ``clear_body_force`` off. With
    a zero force both give the same flow: the same sums, so equal to round-off (the product
    u^n (1/dt) may be fused with the next addition in one path and not in the other; 1e-12
    of the largest speed over 10 steps of a 3-D cavity; measured 5e-14)."""
    off, on = _cavity(12), _cavity(12)
    assert not off._flow.force_on
    on.body_force[...] = 0.0
    assert on._flow.force_on
    for _ in range(10):
        off.step(2e-3)
        on.step(2e-3)
    scale = max(np.abs(on.u).max(), np.abs(on.v).max(), np.abs(on.w).max())
    for a, b in ((off.u, on.u), (off.v, on.v), (off.w, on.w)):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12 * scale)
    on.clear_body_force()
    assert not on.body_force_view.any() and not on._flow.force_on  # reading the view keeps it off
    # a force taken and set acts: a rotational x-force (10 (y - 1/2) m/s^2, not balanced by a
    # pressure gradient) changes the flow by about f t = 0.1 m/s over the 0.02 s
    pushed = _cavity(12)
    pushed.body_force[..., 0] = 10.0 * (pushed.grid.centres(1)[None, :, None] - 0.5)
    for _ in range(10):
        pushed.step(2e-3)
    assert np.abs(pushed.u - off.u).max() > 0.02


def test_same_bits_on_any_thread_count():
    """Determinism (DESIGN 2): 1, 2 and 3 threads give the same bits (every sweep is independent
    of the thread count and every reduction, the CG dot products included, is summed per row and
    then over the rows in order), and so do two runs on the same count."""
    out = []
    for threads in (2, 2, 1, 3):
        _common.set_threads(threads)
        s = _cavity(12, pressure_tolerance=1e-10)
        for _ in range(10):
            s.step()
        out.append(np.array(s.u))
    _common.set_threads(1)
    for o in out[1:]:
        assert np.array_equal(out[0], o)


def test_threaded_paths_same_bits_on_any_thread_count():
    """The same on a grid above the OpenMP threshold (kOmpMinCells = 32768, so the threaded code
    runs: the multigrid smoother and the CG direction pass as one wavefront per slab of planes,
    the momentum rows split among the threads, the threaded reductions): a box of 40 x 32 x 32
    cells with a solid block, free sides in x and limited convection. 1, 2 and 3 threads (3: an
    odd split of the planes and rows) and two runs on 2 threads give the same bits, also with
    run.dedicated_cores (a barrier per plane)."""
    g = Grid.uniform((0, 0, 0), (1.25, 1, 1), (40, 32, 32))
    solid = np.zeros(g.shape, bool)
    solid[10:20, 12:20, 14:22] = True
    out = []
    for threads, dedicated in ((2, False), (2, False), (1, False), (3, False), (2, True)):
        _common.set_threads(threads)
        _cfd.set_dedicated_cores(dedicated)
        s = FlowSolver(g, 0.01, wall_velocity={"y+": (1.0, 0.0, 0.0)}, solid=solid,
                       boundaries={"x-": "free", "x+": "free"}, max_timestep=0.05,
                       pressure_tolerance=1e-10)
        for _ in range(4):
            s.step()
        out.append((np.array(s.u), np.array(s.v), np.array(s.w), np.array(s.p)))
    _common.set_threads(1)
    _cfd.set_dedicated_cores(False)
    for o in out[1:]:
        for a, b in zip(out[0], o):
            assert np.array_equal(a, b)


def test_profile_accounts_for_the_step():
    """The profiling timers behind the breakdown in benchmarks/cfd/results/icofoam.md (CPU time
    of the calling thread): the phases of step() are disjoint, so they sum to at most the step
    time and (the rest is bookkeeping between the timers) to at least 70 % of it; the parts of
    the pressure solve sum to at most its time; the iteration count equals the StepInfo sums;
    reset_profile() zeroes everything."""
    s = _cavity(16)
    s.step()
    f = s._flow
    f.reset_profile()
    its = 0
    for _ in range(3):
        its += sum(s.step().iterations)
    p = f.profile()
    assert p["steps"] == 3 and p["pressure_iterations"] == its and p["pressure_solves"] == 6
    phases = ["copy_state", "boundary", "forces", "momentum", "rhs", "pressure", "correct", "guard"]
    assert all(p[k] >= 0.0 for k in phases + ["ghosts"])
    total = sum(p[k] for k in phases)
    assert 0.7 * p["total"] <= total <= p["total"] * (1 + 1e-9)
    assert p["ghosts"] <= p["correct"]
    assert p["pressure_vcycle"] + p["pressure_cg_apply"] + p["pressure_cg_vector"] <= p["pressure"]
    assert p["pressure_smooth"] + p["pressure_restrict"] + p["pressure_coarsest"] <= p["pressure_vcycle"]
    assert len(p["pressure_levels"]) == f.pressure_levels()
    f.reset_profile()
    assert f.profile()["total"] == 0.0 and f.profile()["steps"] == 0


def test_save_load_continues_identically(tmp_path):
    """A saved and reloaded state continues bit for bit like the uninterrupted run (with the
    automatic step, whose hysteresis state is part of the saved state, and the pressure history
    of the extrapolated initial guess)."""
    a = _cavity(8)
    for _ in range(5):
        a.step()
    path = a.save(tmp_path / "gas.npz")
    for _ in range(5):
        a.step()
    b = FlowSolver.load(path)
    assert b.steps == 5
    for _ in range(5):
        b.step()
    for name in ("u", "v", "w", "p"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert a.time == b.time


def test_steady_start_reaches_criterion():
    """run_steady stops when the relative change per step is below the tolerance (which must
    lie above the pressure tolerance: the solve's residual leaves noise of that size per step)."""
    g = Grid.uniform((0, 0, 0), (1, 1, 1 / 16), (16, 16, 1), periodic=(False, False, True))
    s = FlowSolver(g, 0.05, wall_velocity={"y+": (1.0, 0.0, 0.0)}, max_timestep=1.0,
                   pressure_tolerance=1e-9)
    r = s.run_steady(tolerance=1e-6, max_steps=5000)
    assert r.converged and r.change < 1e-6 and r.steps < 5000


@pytest.mark.parametrize("value", [0.0, 1.5, -0.1, float("nan")])
def test_bad_courant(value):
    g = Grid.uniform((0, 0, 0), (1, 1, 1), (4, 4, 4))
    with pytest.raises(CaseError, match="cfd.courant"):
        FlowSolver(g, 0.01, courant=value)


@pytest.mark.parametrize("value", [0, 11, 2.5])
def test_bad_corrector_count(value):
    g = Grid.uniform((0, 0, 0), (1, 1, 1), (4, 4, 4))
    with pytest.raises(CaseError, match="cfd.piso_correctors"):
        FlowSolver(g, 0.01, correctors=value)


def test_odd_periodic_axis_refused():
    g = Grid.uniform((0, 0, 0), (1, 1, 1), (5, 4, 4), periodic=(True, False, False))
    with pytest.raises(CaseError, match="even number"):
        FlowSolver(g, 0.01)


def test_unconverged_pressure_keeps_state():
    """A pressure solve that cannot reach its tolerance raises SimulationError naming the case
    keys, and the fields stay those of the last good step."""
    s = _cavity(8, pressure_tolerance=1e-14, pressure_max_iterations=1)
    u0 = np.array(s.u)
    with pytest.raises(SimulationError, match="cfd.pressure_max_iterations"):
        s.step()
    assert np.array_equal(np.array(s.u), u0) and s.steps == 0


def test_diverging_run_stops_and_keeps_last_good_state():
    """A time step far beyond the stability limit blows up; the solver stops with a message
    naming cfd.courant / cfd.max_timestep and keeps the state of the last good step."""
    g = Grid.uniform((0, 0, 0), (1, 1, 1), (8, 8, 8))
    s = FlowSolver(g, 1e-5, wall_velocity={"y+": (1.0, 0.0, 0.0)}, max_timestep=1.0, speed_limit=10.0)
    s.step()
    good = np.array(s.u), s.time
    with pytest.raises(SimulationError, match="cfd.courant"):
        for _ in range(50):
            s.step(5.0)
            good = np.array(s.u), s.time
    assert np.array_equal(np.array(s.u), good[0]) and s.time == good[1]
    assert np.all(np.isfinite(s.u))


def test_graded_faces_growth_and_bounds():
    f = graded_faces(-9e-3, 9e-3, -7e-3, 7e-3, 0.25e-3, 0.75e-3, 1.1)
    w = np.diff(f)
    assert f[0] == -9e-3 and f[-1] == 9e-3
    assert np.all(w > 0)
    q = w[1:] / w[:-1]
    assert np.max(np.maximum(q, 1 / q)) <= 1.1 + 1e-9
    assert w.max() <= 0.75e-3 + 1e-12
    assert np.isclose(w.min(), 0.25e-3)


def test_bad_grid_faces():
    with pytest.raises(CaseError, match="grid.x_faces"):
        Grid(np.array([0.0, 1.0, 0.5]), np.linspace(0, 1, 3), np.linspace(0, 1, 3))


@pytest.mark.parametrize("threads", [2, 3])
def test_dedicated_cores_fused_wavefront_same_bits(threads):
    """run.dedicated_cores fuses the multigrid legs and the CG direction pass across the threads
    (one barrier per plane, cpp/cfd/poisson.hpp); without it the legs run as one wavefront per
    slab of z-planes, neighbouring slabs waiting for each other only at their boundary planes.
    Both do the arithmetic of the stage-by-stage passes, so a 40^3 cavity (64 000 cells: above
    the threading threshold) gives the same bits with it on and off. Three threads: a middle
    slab meets one partner at the start of its sweep and the other at its end."""
    out = []
    _common.set_threads(threads)
    try:
        for on in (False, True):
            _cfd.set_dedicated_cores(on)
            s = _cavity(40)
            for _ in range(4):
                s.step()
            out.append((np.array(s.u), np.array(s.p)))
    finally:
        _cfd.set_dedicated_cores(False)
        _common.set_threads(1)
    assert np.array_equal(out[0][0], out[1][0]) and np.array_equal(out[0][1], out[1][1])


def test_advance_by_whole_steps_takes_no_round_off_step():
    """advance(k dt) takes k steps: the round-off left after k additions of dt is not stepped (a
    ~1e-16 s step would scale the next pressure guess by the step ratio and wreck the flow)."""
    g = Grid.uniform((0, 0, 0), (1, 1, 1), (8, 8, 8))
    dt = 1.0e-3  # far below the Courant limit of the 0.125 cells at |u| <= 1: every step is dt
    s = FlowSolver(g, 0.01, wall_velocity={"y+": (1.0, 0.0, 0.0)}, max_timestep=dt)
    for _ in range(3):  # 7 steps and the round-off of their sum (2e-16 s), as an end time has
        assert s.advance(7 * dt + 2e-16) == 7
    assert abs(s.time - 21 * dt) <= 1e-6 * dt
    assert np.all(np.isfinite(s.u)) and float(np.abs(s.u).max()) <= 1.0 + 1e-9
