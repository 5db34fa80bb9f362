# SPDX-License-Identifier: GPL-3.0-or-later
"""``run_case``: a case end to end (DESIGN sections 1 and 7); today the ``ballistic`` mode.

The driver is an ordered list of *engines* that act on the state (the time-step algorithm,
readable as YADE's engine list) and *recorders* that only read it (STYLE habit 9: diagnostics
never change the simulation). One pass of the loop covers a chunk of simulated time::

    engines:   Injection (Injector events of the chunk -> DEM insertion queue)
               DEM       (System.advance over the chunk, multi-rate by default)
    recorders: Crossings (plane crossings), Collisions (contact events), Removals (particles that
               left, per boundary)

``ballistic`` (``coupling.mode``) ignores the gas: particles fly under gravity, collide with each
other and the nozzle body, leave through the domain box or deposit on the substrate (an
absorbing plane). The coupled modes extend this list with the gas solver and the exchange
(:mod:`powderstream.simulation.coupled`, :mod:`powderstream.simulation.coupled_run`).

Output folder: ``crossings.h5`` (:class:`powderstream.outputs.planes.PlaneCrossings`),
``collisions.npz`` (particle-particle and particle-wall events), ``removals.npz``,
``summary.json`` (mass balance per boundary, collision statistics by size fraction, run time and
step counts), ``checkpoint.npz`` every ``outputs.checkpoint_interval`` and on Ctrl-C
(:mod:`.checkpoint`; ``run_case(..., resume=True)`` / ``powderstream run CASE --resume DIR``
continues from it bit for bit, same thread count).
"""

from __future__ import annotations

import json
import logging
import math
import shutil
import time as _time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from ..errors import CaseError, SimulationError

__all__ = ["run_case", "Simulation", "Engine", "Recorder", "InjectionEngine", "DEMEngine",
           "CrossingRecorder", "CollisionRecorder", "RemovalRecorder"]

log = logging.getLogger(__name__)

#: simulated time per pass of the loop [s]: insertion events are fetched and results read
#: this often (memory stays bounded; the physics does not depend on it, the DEM time is kept
#: on its integer step grid)
CHUNK = 1e-4


class Engine(Protocol):
    def run(self, sim: Simulation, t0: float, t1: float) -> None: ...


class Recorder(Protocol):
    def read(self, sim: Simulation) -> None: ...


@dataclass
class InjectionEngine:
    """Fetches the injector's events of [t0, t1) and queues them in the DEM system."""

    injector: Any
    fraction_of_id: list = field(default_factory=list)  # size-fraction index per particle id
    dropped: int = 0

    def run(self, sim: Simulation, t0: float, t1: float) -> None:
        ev = self.injector.events(t0, t1)
        self.dropped += int(getattr(ev, "dropped", 0))
        if len(ev) == 0:
            return
        sim.system.schedule_insertions(ev.time, ev.position, ev.velocity, ev.radius)
        # ids are given in insertion order, which is time order (stable), like these events
        self.fraction_of_id.extend(int(f) for f in ev.fraction)


@dataclass
class DEMEngine:
    """Advances the DEM system to t1."""

    multirate: bool = True

    def run(self, sim: Simulation, t0: float, t1: float) -> None:
        sim.system.advance_to(t1, multirate=self.multirate)


@dataclass
class CrossingRecorder:
    parts: list = field(default_factory=list)

    def read(self, sim: Simulation) -> None:
        c = sim.system.crossings(clear=True)
        if len(c["time"]):
            self.parts.append(c)

    def merged(self) -> dict[str, np.ndarray]:
        return _merge(self.parts, ("plane", "time", "position", "velocity", "radius", "collisions", "id"))


@dataclass
class CollisionRecorder:
    pp: list = field(default_factory=list)
    pw: list = field(default_factory=list)

    def read(self, sim: Simulation) -> None:
        c = sim.system.collisions(clear=True)
        if len(c["time"]):
            self.pp.append(c)
        w = sim.system.wall_collisions(clear=True)
        if len(w["time"]):
            self.pw.append(w)


@dataclass
class RemovalRecorder:
    parts: list = field(default_factory=list)

    def read(self, sim: Simulation) -> None:
        r = sim.system.removals(clear=True)
        if len(r["time"]):
            self.parts.append(r)

    def merged(self) -> dict[str, np.ndarray]:
        return _merge(self.parts, ("time", "boundary", "id", "position", "velocity", "radius", "collisions"))


def _merge(parts: list[dict], keys: tuple[str, ...]) -> dict[str, np.ndarray]:
    if not parts:
        shapes = {"position": (0, 3), "velocity": (0, 3)}
        ints = {"plane", "collisions", "id", "boundary", "id1", "id2", "wall"}
        return {k: np.empty(shapes.get(k, (0,)), dtype=np.int64 if k in ints else float) for k in keys}
    return {k: np.concatenate([p[k] for p in parts]) for k in keys}


@dataclass
class Simulation:
    """An ordered engine list and read-only recorders over a DEM system (see module doc)."""

    system: Any
    engines: list
    recorders: list
    chunk: float = CHUNK
    progress: Any = None  # callable(t, t_end, n_in_flight) or None
    timers: dict = field(default_factory=dict)  # wall time [s] per engine / recorder class
    #: loop clock [s]: the end of the last chunk (kept exactly in checkpoints, so a resumed run
    #: cuts the same chunks and asks the injector for the same windows)
    t: float | None = None
    checkpoint: Any = None  # callable(sim) writing a checkpoint, or None
    checkpoint_interval: float = math.inf  # [s]
    next_checkpoint: float = math.inf  # [s]
    interrupt_checkpointed: bool = False

    def run_until(self, t_end: float) -> None:
        """Advance chunk by chunk to ``t_end`` [s]; checkpoints at chunk ends every
        ``checkpoint_interval``; Ctrl-C stops at the next chunk end with a checkpoint (a second
        Ctrl-C at once)."""
        from .checkpoint import DeferredInterrupt

        with DeferredInterrupt() as stop:
            self._run_until(t_end, stop)

    def _run_until(self, t_end: float, stop) -> None:
        if self.t is None:
            self.t = self.system.time
        t = self.t
        clock = _time.perf_counter
        while t < t_end * (1 - 1e-12):
            t1 = min(t + self.chunk, t_end)
            for e in self.engines:
                c0 = clock()
                e.run(self, t, t1)
                k = type(e).__name__
                self.timers[k] = self.timers.get(k, 0.0) + clock() - c0
            c0 = clock()
            for r in self.recorders:
                r.read(self)
            self.timers["recorders"] = self.timers.get("recorders", 0.0) + clock() - c0
            if self.progress is not None:
                self.progress(t1, t_end, self.system.n)
            # a whole chunk: on the grid t0 + n chunk that a longer run cuts too (a chunk cut by
            # the end time is not: checkpoints lie on the grid, see coupled_run.run)
            whole = t1 == t + self.chunk
            t = t1
            self.t = t
            if self.checkpoint is not None:
                wrote = False
                if whole and t >= self.next_checkpoint * (1 - 1e-12):
                    while self.next_checkpoint <= t * (1 + 1e-12):
                        self.next_checkpoint += self.checkpoint_interval
                    self.checkpoint(self)
                    wrote = True
                if whole and not wrote and t + self.chunk > t_end:
                    # the last grid point at or before the end: a finished run can be continued
                    # to a later end time bit for bit (replaying at most the cut chunk)
                    self.checkpoint(self)
                    wrote = True
                if stop.requested:
                    if whole and not wrote:
                        self.checkpoint(self)
                    self.interrupt_checkpointed = whole
                    raise KeyboardInterrupt


# ------------------------------------------------------------------------------------------
def _prepare_output(output_dir: Path, force: bool) -> None:
    if output_dir.exists() and any(output_dir.iterdir()):
        if not force:
            raise CaseError(
                "output", str(output_dir),
                "the results folder exists and is not empty; pass force=True (CLI --force) to "
                "overwrite it",
            )
        shutil.rmtree(output_dir)
    output_dir.mkdir(parents=True, exist_ok=True)


def run_case(case: Any, output_dir: str | Path, *, end_time: float | None = None,
             threads: int | None = None, resume: bool = False, force: bool = False,
             steady_state: str | Path | None = None, **backend_options: int) -> dict:
    """Run ``case`` and write its results into ``output_dir``; returns the summary dict.

    ``case.run.backend = "yade-openfoam"`` hands the case to
    :func:`powderstream.backends.yade_openfoam.run` (``backend_options``: ``fluid_ranks``,
    ``dem_ranks``, ``dem_threads``).

    ``coupling.mode = "ballistic"`` (no gas) runs here; the coupled modes are handed to
    :func:`powderstream.simulation.coupled_run.run_coupled` (``steady_state``: a saved steady gas
    state to start from). ``resume=True`` continues from ``output_dir/checkpoint.npz``: the result
    equals the uninterrupted run's bit for bit (same thread count) when the checkpoint was written
    during that run (periodic, Ctrl-C, or the last one before a kill). Continuing a *finished*
    run to a later ``end_time`` starts from its last checkpoint, which lies on the chunk grid of
    the loop (0.1 ms chunks from the start): every run writes one at the last grid point at or
    before its end time, so the continuation replays the chunk that the end time cut and equals
    the longer uninterrupted run bit for bit (same thread count).
    """
    if case.run.backend == "yade-openfoam":
        # the paper's own stack over MPI (issue 7); its own launcher, same Case, same summary form
        from ..backends.yade_openfoam import run as run_yade_openfoam

        if resume or steady_state is not None:
            raise CaseError("run.backend", "yade-openfoam",
                            "resume and --steady-state exist on the native backend only")
        return run_yade_openfoam(case, output_dir, fluid_ranks=backend_options.get("fluid_ranks", 1),
                                 dem_ranks=backend_options.get("dem_ranks", 1),
                                 dem_threads=backend_options.get("dem_threads", 1),
                                 end_time=end_time, force=force)
    mode = case.coupling.mode
    if mode != "ballistic":
        # four_way / two_way / one_way: the coupled driver (coupling engineer, issue 5)
        from .coupled_run import run_coupled

        return run_coupled(case, output_dir, end_time=end_time, threads=threads, resume=resume,
                           force=force, steady_state=steady_state)
    t_end = float(case.run.end_time if end_time is None else end_time)
    if not (t_end > 0 and math.isfinite(t_end)):
        raise CaseError("run.end_time", t_end, "accepted range: 0 < value [s]")
    nthreads = case.run.threads if threads is None else int(threads)
    if nthreads < 0:
        raise CaseError("run.threads", nthreads, "accepted range: 0 <= value (0 = all cores)")
    output_dir = Path(output_dir)
    from .checkpoint import has_checkpoint

    if resume:
        if not has_checkpoint(output_dir):
            raise CaseError("resume", str(output_dir), "no checkpoint.npz in this folder: nothing to resume")
    else:
        _prepare_output(output_dir, force)

    from .._core import _common
    from ..dem import System
    from ..nozzle import Nozzle
    from ..powder import Injector

    if nthreads > 0:
        _common.set_threads(nthreads)
    wall0 = _time.perf_counter()
    nozzle = Nozzle.from_case(case)
    injector = Injector.from_case(case, nozzle)
    system = System.from_case(case, nozzle)
    inj = InjectionEngine(injector)
    crossings, collisions, removals = CrossingRecorder(), CollisionRecorder(), RemovalRecorder()
    sim = Simulation(system, [inj, DEMEngine(case.dem.multirate)], [crossings, collisions, removals])
    interval = float(case.outputs.checkpoint_interval)
    sim.checkpoint = lambda s: _checkpoint(case, output_dir, s, nthreads)
    sim.checkpoint_interval = interval
    sim.next_checkpoint = interval if interval > 0 else math.inf
    setup_s = _time.perf_counter() - wall0
    run_before = 0.0
    if resume:
        setup_s, run_before = _restore(case, output_dir, sim, nthreads)
        log.info("resumed from the checkpoint at t = %.6g ms", sim.t * 1e3)
    sim.setup_s = setup_s

    def progress(t: float, t_end: float, n: int) -> None:
        log.info("t = %.4g ms of %.4g ms, %d particles in flight", t * 1e3, t_end * 1e3, n)

    sim.progress = progress
    wall1 = _time.perf_counter()
    sim.run_wall_before = run_before
    sim.wall_start = wall1
    try:
        sim.run_until(t_end)
    except (SimulationError, KeyboardInterrupt) as exc:
        # keep what was recorded so far (DESIGN section 2), then report the failure; the last
        # good checkpoint stays (a diverged state is not checkpointed; Ctrl-C wrote one at the
        # chunk end where the loop stopped)
        for r in sim.recorders:
            r.read(sim)
        _write_results(case, output_dir, system, inj, crossings, collisions, removals, t_end,
                       setup_s, run_before + _time.perf_counter() - wall1, nthreads, sim.timers,
                       failed=True, status="failed" if isinstance(exc, SimulationError) else "interrupted")
        if isinstance(exc, SimulationError):
            raise SimulationError(
                f"{exc}\nThe run stopped at t = {system.time * 1e3:.4g} ms; everything recorded so far is in "
                f"{output_dir} (summary status 'failed'); the last good checkpoint, if any, is "
                f"{output_dir / 'checkpoint.npz'} (powderstream run CASE --resume {output_dir})") from None
        raise
    run_s = run_before + _time.perf_counter() - wall1
    return _write_results(case, output_dir, system, inj, crossings, collisions, removals, t_end,
                          setup_s, run_s, nthreads, sim.timers, failed=False)


def _checkpoint(case, output_dir: Path, sim: Simulation, nthreads: int) -> Path:
    """Write ``output_dir/checkpoint.npz`` (DEM state, injector state, recorder data, loop clock)."""
    from .checkpoint import flatten, write_checkpoint
    from .coupled_run import _case_fingerprint

    t = _time.perf_counter()
    inj, crossings, collisions, removals = sim.engines[0], *sim.recorders
    rec = {"fraction_of_id": np.asarray(inj.fraction_of_id, np.int64), **flatten("crossings", crossings.parts),
           **flatten("pp", collisions.pp), **flatten("pw", collisions.pw), **flatten("removals", removals.parts)}
    meta = {"driver": "ballistic", "case_fingerprint": _case_fingerprint(case), "threads": nthreads,
            "loop_time": sim.t, "next_checkpoint": sim.next_checkpoint, "dropped": inj.dropped,
            "timers": sim.timers, "setup": getattr(sim, "setup_s", 0.0),
            "run_wall": getattr(sim, "run_wall_before", 0.0) + _time.perf_counter() - sim.wall_start,
            "dem_step": int(sim.system.core.step)}
    path = write_checkpoint(output_dir, {"dem": sim.system.state(), "injector": inj.injector.state(), "rec": rec},
                            meta)
    sim.timers["checkpoint"] = sim.timers.get("checkpoint", 0.0) + _time.perf_counter() - t
    return path


def _restore(case, output_dir: Path, sim: Simulation, nthreads: int) -> tuple[float, float]:
    """Load ``output_dir/checkpoint.npz`` into ``sim``; returns (setup, run wall time before) [s]."""
    from .checkpoint import read_checkpoint, unflatten
    from .coupled_run import _case_fingerprint

    parts, meta = read_checkpoint(output_dir)
    if meta.get("driver") != "ballistic" or meta["case_fingerprint"] != _case_fingerprint(case):
        raise CaseError("resume", str(output_dir), "the checkpoint belongs to a different case or mode "
                        "(only run.end_time and run.threads may change on resume)")
    if meta["threads"] != nthreads:
        log.warning("resuming with %d threads, the checkpoint was written with %d: results are "
                    "reproducible bit for bit only for the same thread count", nthreads, meta["threads"])
    sim.system.restore(parts["dem"])
    inj, crossings, collisions, removals = sim.engines[0], *sim.recorders
    inj.injector.restore(parts["injector"])
    r = parts["rec"]
    inj.fraction_of_id = [int(x) for x in r["fraction_of_id"]]
    inj.dropped = int(meta["dropped"])
    crossings.parts = unflatten("crossings", r)
    collisions.pp = unflatten("pp", r)
    collisions.pw = unflatten("pw", r)
    removals.parts = unflatten("removals", r)
    sim.t = float(meta["loop_time"])
    sim.next_checkpoint = float(meta["next_checkpoint"])
    sim.timers = dict(meta["timers"])
    return float(meta["setup"]), float(meta["run_wall"])


def _write_results(case, output_dir: Path, system, inj: InjectionEngine, crossings: CrossingRecorder,
                   collisions: CollisionRecorder, removals: RemovalRecorder, t_end: float,
                   setup_s: float, run_s: float, nthreads: int, timers: dict, failed: bool,
                   status: str | None = None) -> dict:
    from ..outputs.summary import collision_statistics, quantity, write_summary

    rho = case.powder.material.density
    frac_of_id = np.asarray(inj.fraction_of_id, dtype=np.int64)
    # --- plane crossings
    c = crossings.merged()
    planes = np.asarray(case.plane_positions, dtype=float)
    cols = dict(
        plane=c["plane"], x=c["position"][:, 0], y=c["position"][:, 1], vx=c["velocity"][:, 0],
        vy=c["velocity"][:, 1], vz=c["velocity"][:, 2], diameter=2 * c["radius"], time=c["time"],
        particle_id=c["id"], fraction=frac_of_id[c["id"]] if len(c["id"]) else c["id"],
        collided=c["collisions"] > 0,
    )
    from ..outputs.planes import PlaneCrossings

    pc = PlaneCrossings.from_arrays(
        planes, meta={"t_start": 0.0, "t_end": float(system.time), "particle_density": rho,
                      "mode": "ballistic"}, **cols,
    )
    pc.save(output_dir / "crossings.h5")
    crossings_file = "crossings.h5"
    # --- collision events
    pp = _merge(collisions.pp, ("time", "position", "normal_speed", "id1", "id2"))
    pw = _merge(collisions.pw, ("time", "position", "normal_speed", "id", "wall"))
    np.savez(output_dir / "collisions.npz",
             **{f"pp_{k}": v for k, v in pp.items()}, **{f"pw_{k}": v for k, v in pw.items()},
             wall_names=np.array(system.boundary_names()[6:]))
    rm = removals.merged()
    np.savez(output_dir / "removals.npz", boundary_names=np.array(system.boundary_names()), **rm)

    # --- collisions per particle, by size fraction (every injected particle: removed + in flight)
    n_inj = len(frac_of_id)
    ncoll = np.zeros(n_inj, dtype=np.int64)
    if len(rm["id"]):
        ncoll[rm["id"]] = rm["collisions"]
    ids_now = system.ids()
    if len(ids_now):
        ncoll[ids_now] = system.collision_counts()
    inserted = np.zeros(n_inj, dtype=bool)
    inserted[rm["id"]] = True
    inserted[ids_now] = True
    coll_stats = collision_statistics(case.powder.outlet_bc.fractions, frac_of_id, ncoll, inserted)
    mb = system.mass_balance()
    removed_mass = {}
    names = system.boundary_names()
    for b, name in enumerate(names):
        sel = rm["boundary"] == b
        removed_mass[name] = quantity(float(rho * 4 / 3 * math.pi * (rm["radius"][sel] ** 3).sum()), "mg")
    st = system.stats()
    summary = {
        "mode": "ballistic",
        "status": status or ("failed" if failed else "completed"),
        "end_time": quantity(float(system.time), "ms"),
        "mass_balance": {
            "injected": mb["injected"], "in_flight": mb["in_flight"], "removed": mb["removed"],
            "not_yet_inserted": mb["pending"], "dropped_by_injector": inj.dropped,
            "exact": mb["exact"], "removed_mass": removed_mass,
        },
        "collisions": {
            "particle_particle_events": int(len(pp["time"])),
            "particle_wall_events": int(len(pw["time"])),
            **coll_stats,
        },
        "dem": {
            "contact_law": case.dem.contact_law,
            "contact_step": quantity(system.dt, "s"),
            "flight_step": quantity(system.flight_step, "s"),
            "multirate": bool(case.dem.multirate),
            **{k: int(v) for k, v in st.items()},
        },
        "run": {
            "setup_time": quantity(setup_s, "s"), "wall_time": quantity(run_s, "s"),
            "threads": nthreads,
            "timers": {k: quantity(v, "s") for k, v in timers.items()},
            "simulated_ms_per_wall_s": (system.time * 1e3 / run_s) if run_s > 0 else None,
        },
        "files": {"crossings": crossings_file, "collisions": "collisions.npz", "removals": "removals.npz"},
    }
    from ..post import add_stream_results

    add_stream_results(summary, output_dir, pc, case, float(system.time), log=log)
    write_summary(output_dir / "summary.json", summary)
    return json.loads((output_dir / "summary.json").read_text())
