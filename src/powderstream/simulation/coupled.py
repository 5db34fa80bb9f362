# SPDX-License-Identifier: GPL-3.0-or-later
"""The coupled gas-powder time loop (DESIGN section 5, paper Fig. 5).

One CFD step of length dt, in the order of DESIGN section 5:

1. **interpolate**: gas velocity at every particle centre (trilinear on the MAC lattices),
   ``Re_p`` and the drag ``F_p`` [N] (:class:`powderstream.coupling.Coupler`);
2. **DEM sub-steps** over dt with ``F_p`` held constant (the explicit exchange of YADE's
   FoamCoupling: the force of the step start acts for the whole step; the error this lag causes
   is first order in dt/tau_p and is bounded in tests/simulation/test_relaxation.py). The DEM is
   multi-rate inside the step (flight step H, contact step h); dt is a whole number of flight
   intervals when the gas step allows one, else a whole number of contact steps, so the two
   clocks stay equal exactly (integer DEM step counter);
3. **reaction**: ``f = -F_p / (V_c rho_f)`` [m/s^2] (paper eq. 4) into the CFD body force,
   averaged over the sub-steps of the step by the trapezoidal rule in position: half at the
   particle's position at the step start, half at its position at the end (a particle that left
   the domain during the step contributes ``F_p (t_out - t0) / dt`` at its start position, so the
   impulse given to the gas equals the impulse the DEM gave the particle exactly);
4. **CFD step** with that body force.

Particles inserted during a step (the DEM inserts each at its exact contact step) feel no drag
until the next exchange, at most one CFD step (~5 us against response times tau_p > 10 ms of
45-106 um powder); they are not in the step's exchange, so the bookkeeping stays exact.

Momentum bookkeeping (a test): ``impulse_particles = sum_steps sum_p F_p tau_p`` (tau_p: the time
the particle felt F_p in the step) and ``impulse_gas = sum_steps dt sum_c f_c V_c rho_f`` are
equal and opposite to round-off.
"""

from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass, field

import numpy as np

from powderstream.coupling import MODES, Coupler, ExchangeResult
from powderstream.errors import CaseError, SimulationError

__all__ = ["CoupledStepper", "StepReport", "Timers"]


@dataclass
class Timers:
    """Time [s] spent per part of the loop: wall clock, and the process CPU time (all threads;
    on a shared machine the CPU time of a one-thread run is the figure that other processes do
    not inflate)."""

    dem: float = 0.0
    cfd: float = 0.0
    coupling: float = 0.0
    output: float = 0.0
    cpu: dict = field(default_factory=lambda: {"dem": 0.0, "cfd": 0.0, "coupling": 0.0, "output": 0.0})

    def as_dict(self) -> dict[str, float]:
        return {"dem": self.dem, "cfd": self.cfd, "coupling": self.coupling, "output": self.output}


@dataclass
class StepReport:
    """What one coupled step did (for the recorders; they only read it)."""

    t0: float  #: [s] step start
    dt: float  #: [s] step length
    ids: np.ndarray  #: (N,) ids of the particles that took part in the exchange
    re: np.ndarray  #: (N,) [-] particle Reynolds numbers of the exchange
    force: np.ndarray  #: (N, 3) [N] drag held over the step
    removals: dict = field(default_factory=dict)  #: the DEM's removal records of the step


class CoupledStepper:
    """Advance a DEM system and a gas solver together, one CFD step at a time.

    Parameters
    ----------
    dem : the compiled DEM system (``powderstream._core._dem.System``: positions(), velocities(),
        radii(), ids(), set_external_force(), advance_steps(), take_removals(), time, h, nflight).
    flow : ``powderstream.cfd.FlowSolver`` (None only in ``ballistic`` mode).
    coupler : ``powderstream.coupling.Coupler`` on the flow's grid (None in ``ballistic`` mode).
    mode : ``four_way`` | ``two_way`` | ``one_way`` | ``ballistic`` (``powderstream.coupling.MODES``).
        ``two_way`` needs a DEM built without particle-particle contacts (the driver does that);
        the stepper itself only switches the reaction (``one_way``: none) and the gas.
    multirate : DEM multi-rate stepping inside each CFD step.
    max_dt : [s] upper bound of the coupled step (None: the gas solver's stable step).
    """

    def __init__(self, dem, flow=None, coupler: Coupler | None = None, *, mode: str = "four_way",
                 multirate: bool = True, max_dt: float | None = None):
        if mode not in MODES:
            raise CaseError("coupling.mode", mode, f"must be one of {list(MODES)}")
        self.mode = mode
        self.switches = MODES[mode]
        if self.switches["gas"] and (flow is None or coupler is None):
            raise CaseError("coupling.mode", mode, "a gas solver and a coupler are needed in this mode")
        self.dem = dem
        self.flow = flow
        self.coupler = coupler
        self.multirate = bool(multirate)
        self.max_dt = max_dt
        self.timers = Timers()
        self.steps = 0
        #: [N s] impulse the drag gave the particles / the reaction gave the gas, and the part
        #: that found no fluid cell (particles inside the staircase body; reported)
        self.impulse_particles = np.zeros(3)
        self.impulse_gas = np.zeros(3)
        self.impulse_unplaced = np.zeros(3)
        self._buf: ExchangeResult | None = None
        self._match = _IdIndex()
        #: True while a step is half done (DEM advanced, gas not yet): no checkpoint then
        self.busy = False

    # ------------------------------------------------------------------------------------
    def dem_steps_for(self, dt_gas: float) -> int:
        """Whole DEM steps in a coupled step no longer than ``dt_gas``: whole flight intervals
        (so insertion/removal, done at interval boundaries, fall on step boundaries) when the gas
        step allows at least one, else whole contact steps."""
        h = self.dem.h
        H = h * self.dem.nflight
        if dt_gas >= H:
            return int(math.floor(dt_gas / H * (1 + 1e-12))) * int(self.dem.nflight)
        return max(1, int(math.floor(dt_gas / h * (1 + 1e-12))))

    def next_dt(self) -> tuple[int, float]:
        """(DEM steps, dt [s]) of the next coupled step."""
        if self.switches["gas"]:
            dt_gas = self.flow.dt
        else:
            dt_gas = self.dem.h * self.dem.nflight
        if self.max_dt is not None:
            dt_gas = min(dt_gas, self.max_dt)
        n = self.dem_steps_for(dt_gas)
        return n, n * self.dem.h

    def step(self, nsteps: int | None = None) -> StepReport:
        """One coupled step (``nsteps`` DEM steps; None: from :meth:`next_dt`)."""
        if nsteps is None:
            nsteps, _ = self.next_dt()
        self.busy = True
        dem = self.dem
        h = dem.h
        dt = nsteps * h
        t0 = dem.time
        k0 = dem.step
        sw = self.switches
        c0 = _time.perf_counter()
        p0 = _time.process_time()
        ids = dem.ids()
        n = len(ids)
        if sw["drag"] and n:
            pos0 = dem.positions()
            buf = self._buffers(n)
            self.coupler.exchange_into(self.flow.u, self.flow.v, self.flow.w, pos0, dem.velocities(),
                                       2.0 * dem.radii(), buf)
            force = buf.force
            re = buf.re
            if self.coupler.last_nonfinite:  # counted by the kernel: no scan of the forces
                bad = int(np.flatnonzero(~np.isfinite(force).all(axis=1))[0])
                raise SimulationError(
                    f"coupling: non-finite drag on particle id {int(ids[bad])} at t = {t0:g} s "
                    f"(position {pos0[bad]}); the gas or the particle state diverged")
            dem.set_external_force(force)
        else:
            pos0 = None
            force = np.zeros((n, 3))
            re = np.zeros(n)
        c1 = _time.perf_counter()
        p1 = _time.process_time()
        dem.advance_steps(int(nsteps), self.multirate)
        c2 = _time.perf_counter()
        p2 = _time.process_time()
        removals = dem.take_removals(True)
        # Time each exchanged particle felt its force: the whole step, or until its removal
        # (removals happen at interval boundaries: the fraction is exact from the step counter).
        felt = np.ones(n)
        if n and len(removals["id"]):
            k = self._match(removals["id"], ids)
            ok = k >= 0
            felt[k[ok]] = np.clip(np.rint((removals["time"][ok] - t0) / h) / nsteps, 0.0, 1.0)
        if n:
            self.impulse_particles += dt * (felt @ force)  # sum_p felt_p F_p (one BLAS call)
        if sw["reaction"]:
            # the previous step's reaction (only the cells it wrote); also when no particle is in
            # flight now, else the reaction of particles that have left would still act on the gas
            self.coupler.clear(self.flow.body_force)
        if sw["reaction"] and n:
            bf = self.flow.body_force
            ids1 = dem.ids()
            pos1 = dem.positions()
            # trapezoid over the step: half at the start position, half at the end position;
            # a removed particle: all of its (shortened) impulse at the start position
            if not len(removals["id"]) and len(ids1) >= n and np.array_equal(ids1[:n], ids):
                # the common step: nobody left and the arrivals were appended, so the exchanged
                # particles are the first n of the end state and each felt the whole step (the
                # same values as the general branch, without the id match and the gathers)
                scale0 = scale1 = np.full(n, 0.5)
                end_pos, end_force = pos1[:n], force
            else:
                j = self._match(ids, ids1)  # index in the end state of each exchanged particle, or -1
                present = j >= 0
                scale0 = np.where(present, 0.5 * felt, felt)
                scale1 = 0.5 * felt[present]
                end_pos, end_force = pos1[j[present]], force[present]
            cnt, lost = self.coupler.deposit(pos0, force, bf, scale=scale0)
            lost_total = np.array(lost, dtype=float)
            added = self.coupler.last_deposited.copy()
            if len(end_pos):
                _, lost1 = self.coupler.deposit(end_pos, end_force, bf, scale=scale1)
                lost_total += lost1
                added += self.coupler.last_deposited
            self.impulse_unplaced += dt * lost_total
            # sum_c f_c V_c rho_f of the added field, accumulated per contribution in the kernel
            # (tests/coupling checks it against the array itself)
            self.impulse_gas += dt * added
        c3 = _time.perf_counter()
        p3 = _time.process_time()
        if sw["gas"]:
            self.flow.step(dt)
        c4 = _time.perf_counter()
        p4 = _time.process_time()
        if dem.step != k0 + nsteps:
            raise SimulationError(f"DEM clock out of step: {dem.step} != {k0 + nsteps}")
        self.timers.coupling += (c1 - c0) + (c3 - c2)
        self.timers.dem += c2 - c1
        self.timers.cfd += c4 - c3
        cpu = self.timers.cpu
        cpu["coupling"] += (p1 - p0) + (p3 - p2)
        cpu["dem"] += p2 - p1
        cpu["cfd"] += p4 - p3
        self.steps += 1
        self.busy = False
        return StepReport(t0=t0, dt=dt, ids=ids, re=np.array(re), force=np.array(force), removals=removals)

    def _buffers(self, n: int) -> ExchangeResult:
        b = self._buf
        if b is None or len(b.re) != n:
            b = ExchangeResult(np.empty((n, 3)), np.empty(n), np.empty((n, 3)), None)
            self._buf = b
        return b


class _IdIndex:
    """Index in an id array of each id of a query, by a lookup table over the span of the ids,
    kept between calls: O(n) per call, no sort (argsort + searchsorted cost ~24 us per call at
    1300 particles, two calls per coupled step). Ids are unique integers."""

    def __init__(self) -> None:
        self._table = np.empty(0, dtype=np.int64)

    def __call__(self, query: np.ndarray, ids: np.ndarray) -> np.ndarray:
        """Index in ``ids`` of each value of ``query``, -1 where absent."""
        query = np.asarray(query, dtype=np.int64)
        if len(ids) == 0 or len(query) == 0:
            return np.full(len(query), -1, dtype=np.int64)
        # over the span of the ids at hand only (the particles in flight: a window of the ids
        # ever given, so the table stays small and in cache)
        lo = int(min(ids.min(), query.min()))
        span = int(max(ids.max(), query.max())) - lo + 1
        if len(self._table) < span:
            self._table = np.full(max(span, 2 * len(self._table)), -1, dtype=np.int64)
        table = self._table
        table[ids - lo] = np.arange(len(ids))
        out = table[query - lo]
        table[ids - lo] = -1  # back to all -1 for the next call
        return out
