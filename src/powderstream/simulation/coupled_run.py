# SPDX-License-Identifier: GPL-3.0-or-later
"""A coupled case end to end: ``four_way``, ``two_way`` and ``one_way`` (DESIGN sections 5 and 7).

:func:`run_coupled` is what :func:`powderstream.simulation.run_case` calls for the coupled modes
(``ballistic`` stays with the DEM-only driver of :mod:`.run`). The loop, per chunk of simulated
time (a whole number of DEM flight intervals)::

    engines:   Injection  (the injector's events of the chunk -> DEM insertion queue)
               Coupled    (CoupledStepper.step until the chunk end: interpolate -> DEM sub-steps
                           with the drag held -> reaction -> CFD step; see .coupled)
    recorders: plane crossings, collision events, removals (per boundary), Re_p histogram,
               particle snapshots (.vtp + .pvd) every outputs.snapshot_interval, gas field
               (.vtr + .pvd) every outputs.field_interval; recorders only read the state
    checkpoint every outputs.checkpoint_interval (and the last good one is kept on failure)

The gas starts from its steady state without powder (:func:`powderstream.cfd.steady_start`: two
flow-through times on a coarser grid, mapped and projected onto the case grid, one more there;
``cfd.steady_start_coarsening``), cached in the output folder as ``gas_steady.npz`` together
with a fingerprint of the case sections it depends on; ``steady_state=`` loads one computed
before (e.g. the ``gas_steady.npz`` of an earlier run of the same nozzle and grid).

Output folder: ``summary.json``, ``crossings.h5``, ``collisions.npz``, ``removals.npz``,
``run.log``, ``particles/`` (.vtp series + particles.pvd), ``gas/`` (.vtr series + gas.pvd),
``checkpoint.npz`` (:mod:`.checkpoint`), figures (PNG) from :mod:`powderstream.post`.
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import os
import shutil
import time as _time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import CaseError, PowderstreamError, SimulationError
from .checkpoint import CHECKPOINT, DeferredInterrupt, flatten, has_checkpoint, read_checkpoint, unflatten
from .checkpoint import write_checkpoint as _write_checkpoint_file
from .coupled import CoupledStepper, StepReport

__all__ = ["CoupledSimulation", "run_coupled", "prepare_output", "RE_BINS"]

log = logging.getLogger("powderstream.simulation")

#: simulated time per pass of the loop [s] (rounded up to whole DEM flight intervals): insertion
#: events are fetched and the DEM event buffers read this often; the physics does not depend on it
CHUNK = 1e-4
#: log-spaced bin edges of the Re_p histogram (1e-3 .. 1e4, 100 bins per decade: percentiles to 2.3 %)
RE_BINS = np.logspace(-3, 4, 701)
#: free disk space asked for at start [bytes] (figures, plane data, a few snapshots)
MIN_FREE_BYTES = 200 * 1024**2


# ------------------------------------------------------------------------------------------
def prepare_output(output_dir: Path, *, force: bool, resume: bool) -> None:
    """Create/validate the output folder: refuse to overwrite without ``force``, report an
    unwritable folder or a full disk at start (DESIGN section 2: never fail late on I/O)."""
    output_dir = Path(output_dir)
    if resume:
        if not has_checkpoint(output_dir):
            raise CaseError("resume", str(output_dir), f"no {CHECKPOINT} in this folder: nothing to resume")
    elif output_dir.exists() and any(output_dir.iterdir()):
        if not force:
            raise CaseError("output", str(output_dir),
                            "the results folder exists and is not empty; pass force=True (CLI --force) "
                            "to overwrite it")
        # keep the cached steady gas state (it carries its own case fingerprint): recomputing it
        # is the most expensive part of a rerun
        cache = output_dir / "gas_steady.npz"
        kept = None
        if cache.is_file():
            kept = output_dir.parent / f".{output_dir.name}.gas_steady.npz"
            os.replace(cache, kept)
        shutil.rmtree(output_dir)
        if kept is not None:
            output_dir.mkdir(parents=True)
            os.replace(kept, cache)
    try:
        output_dir.mkdir(parents=True, exist_ok=True)
        probe = output_dir / ".write_test"
        probe.write_bytes(b"0" * 4096)
        probe.unlink()
    except OSError as exc:
        raise CaseError("output", str(output_dir), f"the results folder is not writable ({exc.strerror})") from None
    free = shutil.disk_usage(output_dir).free
    if free < MIN_FREE_BYTES:
        raise CaseError("output", str(output_dir),
                        f"only {free / 1024**2:.0f} MiB free on its disk; at least "
                        f"{MIN_FREE_BYTES / 1024**2:.0f} MiB are needed")


def _gas_fingerprint(case) -> str:
    """Hash of every case section the steady gas state depends on."""
    d = case.model_dump(mode="json")
    keep = {k: d.get(k) for k in ("gas", "nozzle", "domain", "cfd", "head")}
    return hashlib.sha256(json.dumps(keep, sort_keys=True).encode()).hexdigest()[:16]


# ------------------------------------------------------------------------------------------
@dataclass
class Recorders:
    """Read-only recorders (STYLE habit 9). Everything is kept in memory as lists of arrays and
    written at the end (and into checkpoints)."""

    crossings: list = field(default_factory=list)
    collisions: list = field(default_factory=list)
    wall_events: list = field(default_factory=list)
    removals: list = field(default_factory=list)
    re_hist: np.ndarray = field(default_factory=lambda: np.zeros(len(RE_BINS) + 1, np.int64))
    re_max: float = 0.0
    exchanges: int = 0
    fraction_of_id: list = field(default_factory=list)
    dropped: int = 0
    snapshots: list = field(default_factory=list)  # (time, file)
    fields: list = field(default_factory=list)
    collisions_so_far: int = 0

    def read_step(self, rep: StepReport) -> None:
        if len(rep.removals["id"]):
            self.removals.append(rep.removals)
        if len(rep.re):
            # bin 0: Re < 1e-3, last bin: Re >= 1e4 (np.digitize convention)
            self.re_hist += np.bincount(np.digitize(rep.re, RE_BINS), minlength=len(RE_BINS) + 1)
            self.re_max = max(self.re_max, float(rep.re.max()))
            self.exchanges += len(rep.re)

    def read_dem(self, system) -> None:
        c = system.crossings(clear=True)
        if len(c["time"]):
            self.crossings.append(c)
        pp = system.collisions(clear=True)
        if len(pp["time"]):
            self.collisions.append(pp)
            self.collisions_so_far += len(pp["time"])
        pw = system.wall_collisions(clear=True)
        if len(pw["time"]):
            self.wall_events.append(pw)

    def re_percentiles(self, q=(5, 25, 50, 75, 95, 99)) -> dict[str, float | None]:
        """Percentiles of Re_p over all particle exchanges, from the histogram (bin geometric
        centre; resolution one bin = 2.3 %)."""
        n = self.re_hist.sum()
        if n == 0:
            return {f"p{p}": None for p in q}
        cdf = np.cumsum(self.re_hist) / n
        centres = np.concatenate([[RE_BINS[0]], np.sqrt(RE_BINS[1:] * RE_BINS[:-1]), [RE_BINS[-1]]])
        return {f"p{p}": float(centres[int(np.searchsorted(cdf, p / 100.0))]) for p in q}


def _merge(parts: list[dict], keys) -> dict[str, np.ndarray]:
    from .run import _merge as merge

    return merge(parts, tuple(keys))


# ------------------------------------------------------------------------------------------
class CoupledSimulation:
    """A coupled run of a case into an output folder (see the module docstring).

    ``steady_state``: path of a saved steady gas state to start from (else computed and cached).
    ``progress``: show a progress bar (tqdm) on stderr.
    """

    def __init__(self, case, output_dir, *, threads: int | None = None, steady_state=None,
                 progress: bool = True):
        from .._core import _common
        from ..coupling import MODES, Coupler
        from ..dem import System
        from ..nozzle import Nozzle
        from ..powder import Injector
        from ..cfd import FlowSolver

        self.case = case
        self.output_dir = Path(output_dir)
        self.mode = case.coupling.mode
        if self.mode not in MODES or self.mode == "ballistic":
            raise CaseError("coupling.mode", self.mode, "run_coupled drives four_way, two_way and one_way")
        self.threads = case.run.threads if threads is None else int(threads)
        if self.threads < 0:
            raise CaseError("run.threads", self.threads, "accepted range: 0 <= value (0 = all cores)")
        if self.threads > 0:
            _common.set_threads(self.threads)
        from .._core import _cfd

        _cfd.set_dedicated_cores(bool(case.run.dedicated_cores))  # process-wide, like the threads
        self.show_progress = progress
        self.timers_setup = {}
        t = _time.perf_counter()
        self.nozzle = Nozzle.from_case(case)
        self.injector = Injector.from_case(case, self.nozzle)
        # two_way: drag and reaction, no particle-particle contacts (walls still act)
        self.system = System.from_case(case, self.nozzle, particle_contacts=self.mode != "two_way")
        self.core = self.system.core  # prepares the stepping (h, nflight fixed here)
        self.timers_setup["dem"] = _time.perf_counter() - t
        t = _time.perf_counter()
        self.flow = FlowSolver.from_case(case, self.nozzle)
        self.timers_setup["cfd_build"] = _time.perf_counter() - t
        self.coupler = Coupler.from_solver(self.flow, density=case.gas.density, viscosity=case.gas.viscosity,
                                           drag=case.coupling.drag, deposit=case.coupling.deposit)
        self.stepper = CoupledStepper(self.core, self.flow, self.coupler, mode=self.mode,
                                      multirate=bool(case.dem.multirate))
        self.rec = Recorders()
        H = self.core.h * self.core.nflight
        self.chunk_steps = int(math.ceil(CHUNK / H * (1 - 1e-12))) * int(self.core.nflight)
        self.steady_info: dict[str, Any] = {}
        self._steady_source = steady_state
        self.next_snapshot = 0.0
        self.next_field = 0.0
        self.next_checkpoint = float(case.outputs.checkpoint_interval)
        self.checkpoints_written = 0

    # -------------------------------------------------------------------- gas steady start
    def start_gas(self) -> None:
        """Load or compute the steady gas state (no powder) and cache it in the output folder."""
        t = _time.perf_counter()
        fp = _gas_fingerprint(self.case)
        cache = self.output_dir / "gas_steady.npz"
        src = Path(self._steady_source) if self._steady_source else (cache if cache.is_file() else None)
        d = None
        if src is not None:
            d = np.load(src, allow_pickle=False)
            if "fingerprint" in d and str(d["fingerprint"]) != fp:
                if self._steady_source:
                    raise CaseError("steady_state", str(src),
                                    "was computed for different gas/nozzle/domain/cfd settings than this case")
                log.info("cached steady gas state %s is for other gas settings: recomputing", src)
                d = None
        if d is not None:
            self.flow.load_fields(d)
            self.steady_info = {"source": str(src), "steps": int(d["steady_steps"]) if "steady_steps" in d else None,
                                "converged": bool(d["steady_converged"]) if "steady_converged" in d else None}
            if "steady_info" in d:  # the record of the start that computed it (grid sequencing, times)
                self.steady_info["computed"] = json.loads(str(d["steady_info"]))
        else:
            cfd = self.case.cfd
            from ..cfd.steady import sequencing_factor, steady_start

            bound = self.flow.steady_max_time
            log.info("steady gas start: up to %d PISO steps per grid to a change per step < %.3g, at most "
                     "%.4g ms of gas (%d cells, grid sequencing %.3gx)", cfd.steady_max_steps,
                     cfd.steady_tolerance, (bound or 0.0) * 1e3, self.flow.grid.cells, sequencing_factor(self.case))

            bar = None
            if self.show_progress and bound:
                from tqdm import tqdm

                bar = tqdm(total=round(bound * 1e3, 4), unit="ms", desc="steady gas start (gas alone)",
                           bar_format="{l_bar}{bar}| {n:.3f}/{total:.3f} ms [{elapsed}<{remaining}{postfix}]",
                           dynamic_ncols=True)
            gas_t = [0.0]

            def report(n, info):
                gas_t[0] += info.dt
                if bar is not None and n % 5 == 0:
                    bar.n = round(min(gas_t[0], bound) * 1e3, 4)
                    bar.set_postfix(change=f"{info.change:.2e}", target=f"{cfd.steady_tolerance:.0e}", refresh=False)
                    bar.refresh()
                if n % 100 == 0:
                    log.info("steady gas start: step %d, %.4g ms of gas, change %.3g", n, gas_t[0] * 1e3,
                             info.change)

            try:
                _, res = steady_start(self.case, None, report, solver=self.flow)
            finally:
                if bar is not None:
                    bar.close()
            if not res.converged:
                log.warning("steady gas start: not converged after %d steps (change %.3g > %.3g, %s); "
                            "the coupled run starts from the last state", res.steps, res.change,
                            cfd.steady_tolerance, res.reason)
            self.steady_info = {"source": "computed", "steps": res.steps, "converged": res.converged,
                                "change": res.change, "reason": res.reason, "gas_time": res.time}
            seq = getattr(self.flow, "steady_sequence", None)
            if seq is not None:
                self.steady_info["grid_sequencing"] = seq
            state = self.flow.state()
            np.savez(cache, fingerprint=np.array(fp), steady_steps=np.array(res.steps),
                     steady_converged=np.array(res.converged), steady_info=np.array(json.dumps(self.steady_info)),
                     **state)
        # the coupled clock starts at 0 with the powder
        self.flow.time = 0.0
        self.flow.clear_body_force()
        self.timers_setup["gas_steady"] = _time.perf_counter() - t

    # -------------------------------------------------------------------- loop
    @property
    def time(self) -> float:
        return self.core.time

    def run(self, t_end: float) -> None:
        """Advance to ``t_end`` [s] (rounded to whole DEM steps)."""
        h = self.core.h
        k_end = int(round(t_end / h))
        k_grid_end = (k_end // self.chunk_steps) * self.chunk_steps  # last chunk end <= the end
        bar = self._progress_bar(t_end)
        wall0 = _time.perf_counter()
        stop = DeferredInterrupt()
        try:
            stop.__enter__()
            while self.core.step < k_end:
                k0 = self.core.step
                k1 = min(k0 + self.chunk_steps - (k0 % self.chunk_steps), k_end)
                t0, t1 = k0 * h, k1 * h
                self._inject(t0, t1)
                while self.core.step < k1:
                    n, _ = self.stepper.next_dt()
                    n = min(n, k1 - self.core.step)
                    rep = self.stepper.step(n)
                    o = _time.perf_counter()
                    po = _time.process_time()
                    self.rec.read_step(rep)
                    self.stepper.timers.output += _time.perf_counter() - o
                    self.stepper.timers.cpu["output"] += _time.process_time() - po
                o = _time.perf_counter()
                po = _time.process_time()
                self.rec.read_dem(self.system)
                self._write_series(force=False)
                self.stepper.timers.output += _time.perf_counter() - o
                self.stepper.timers.cpu["output"] += _time.process_time() - po
                if bar is not None:
                    bar.n = round(self.time * 1e3, 6)
                    bar.set_postfix(particles=self.core.n, collisions=self.rec.collisions_so_far, refresh=False)
                    bar.refresh()
                else:
                    log.debug("t = %.4g ms, %d particles, %d collisions", self.time * 1e3, self.core.n,
                              self.rec.collisions_so_far)
                # Checkpoints lie on the chunk grid only: a chunk cut short by the end time ends
                # with a cut coupled step that a longer run does not take, so a state there cannot
                # be continued to a later end time as that run would be. The last grid point at or
                # before the end always gets one: a finished run can be continued (--resume with a
                # later --end-time) bit for bit, replaying at most the cut chunk.
                on_grid = self.core.step % self.chunk_steps == 0
                wrote = False
                if on_grid and self.time >= self.next_checkpoint * (1 - 1e-12):
                    while self.next_checkpoint <= self.time * (1 + 1e-12):
                        self.next_checkpoint += self.case.outputs.checkpoint_interval
                    self.write_checkpoint()
                    wrote = True
                if on_grid and not wrote and self.core.step == k_grid_end:
                    self.write_checkpoint()
                    wrote = True
                if stop.requested:  # Ctrl-C: stop here, at a consistent state, with a checkpoint
                    if on_grid and not wrote:
                        self.write_checkpoint()
                    self.interrupt_checkpointed = on_grid
                    raise KeyboardInterrupt
        finally:
            stop.__exit__()
            self.run_wall = getattr(self, "run_wall", 0.0) + (_time.perf_counter() - wall0)
            if bar is not None:
                bar.close()

    def _inject(self, t0: float, t1: float) -> None:
        ev = self.injector.events(t0, t1)
        self.rec.dropped += int(getattr(ev, "dropped", 0))
        if len(ev):
            self.system.schedule_insertions(ev.time, ev.position, ev.velocity, ev.radius)
            self.rec.fraction_of_id.extend(int(f) for f in ev.fraction)

    def _progress_bar(self, t_end: float):
        if not self.show_progress:
            return None
        try:
            from tqdm import tqdm
        except ImportError:  # pragma: no cover - tqdm is a dependency
            return None
        return tqdm(total=round(t_end * 1e3, 6), initial=round(self.time * 1e3, 6), unit="ms",
                    desc=f"{self.mode} (simulated)", bar_format="{l_bar}{bar}| {n:.3f}/{total:.3f} ms "
                    "[{elapsed}<{remaining}{postfix}]", dynamic_ncols=True)

    # -------------------------------------------------------------------- VTK series
    def _write_series(self, force: bool) -> None:
        out = self.case.outputs
        t = self.time
        if out.snapshot_interval and (force or t >= self.next_snapshot * (1 - 1e-12)):
            self._snapshot()
            while self.next_snapshot <= t * (1 + 1e-12):
                self.next_snapshot += out.snapshot_interval
        if out.field_interval and (force or t >= self.next_field * (1 - 1e-12)):
            self._gas_field()
            while self.next_field <= t * (1 + 1e-12):
                self.next_field += out.field_interval

    def _snapshot(self) -> None:
        d = self.output_dir / "particles"
        d.mkdir(exist_ok=True)
        k = len(self.rec.snapshots)
        pos = self.core.positions()
        data = {"velocity": self.core.velocities(), "diameter": 2.0 * self.core.radii(),
                "id": self.core.ids().astype(np.int64), "collisions": self.core.collision_counts().astype(np.int32)}
        try:
            from ..outputs import vtk

            name = f"particles_{k:05d}.vtp"
            vtk.write_vtp(d / name, pos, point_data=data)
        except (ImportError, AttributeError, TypeError) as exc:
            self._warn_vtk(exc)
            name = f"particles_{k:05d}.npz"
            np.savez(d / name, position=pos, **data)
        self.rec.snapshots.append((self.time, f"particles/{name}"))

    def _gas_field(self) -> None:
        d = self.output_dir / "gas"
        d.mkdir(exist_ok=True)
        k = len(self.rec.fields)
        g = self.flow.grid
        cell = {"velocity": self.flow.cell_velocity(), "p": np.array(self.flow.p),
                "body_force": np.array(self.flow.body_force_view), "solid": self.flow.solid.astype(np.uint8)}
        try:
            from ..outputs import vtk

            name = f"gas_{k:05d}.vtr"
            vtk.write_vtr(d / name, g.x_faces, g.y_faces, g.z_faces, cell_data=cell)
        except (ImportError, AttributeError, TypeError) as exc:
            self._warn_vtk(exc)
            name = f"gas_{k:05d}.npz"
            np.savez(d / name, x_faces=g.x_faces, y_faces=g.y_faces, z_faces=g.z_faces, **cell)
        self.rec.fields.append((self.time, f"gas/{name}"))

    def _warn_vtk(self, exc) -> None:
        if not getattr(self, "_warned_vtk", False):
            log.warning("VTK writer unavailable (%s): snapshots are written as .npz instead", exc)
            self._warned_vtk = True

    def _write_pvd(self) -> None:
        try:
            from ..outputs import vtk
        except ImportError:
            return
        for series, name in ((self.rec.snapshots, "particles.pvd"), (self.rec.fields, "gas.pvd")):
            if series and all(f.endswith((".vtp", ".vtr")) for _, f in series):
                try:
                    vtk.write_pvd(self.output_dir / name, [(t, f) for t, f in series])
                except (AttributeError, TypeError) as exc:  # writer API mismatch: report, do not fail
                    log.warning("could not write %s: %s", name, exc)

    # -------------------------------------------------------------------- checkpoints
    def checkpoints_supported(self) -> bool:
        """Whether checkpoints can be written (the DEM has a full state API)."""
        return hasattr(self.system, "state") and hasattr(self.system, "restore")

    def write_checkpoint(self) -> Path:
        """Everything needed to continue bit for bit, in one ``checkpoint.npz`` written atomically
        (:mod:`.checkpoint`): DEM state (incl. contact history and the insertion queue), gas fields
        (``FlowSolver.state()``, incl. the time-step hysteresis), injector state, recorder data
        so far, the stepper's impulse bookkeeping and the output schedule. Called at chunk
        boundaries only (every DEM event of the chunk has been read)."""
        t = _time.perf_counter()
        rec = self.rec
        rec_arrays = {"re_hist": rec.re_hist, "fraction_of_id": np.asarray(rec.fraction_of_id, np.int64),
                      **_flatten("crossings", rec.crossings), **_flatten("collisions", rec.collisions),
                      **_flatten("wall_events", rec.wall_events), **_flatten("removals", rec.removals)}
        st = self.stepper
        self.checkpoints_written += 1
        meta = {
            "driver": "coupled", "time": self.time, "dem_step": int(self.core.step), "mode": self.mode,
            "threads": self.threads, "fingerprint": _gas_fingerprint(self.case),
            "case_fingerprint": _case_fingerprint(self.case),
            "impulse_particles": st.impulse_particles.tolist(), "impulse_gas": st.impulse_gas.tolist(),
            "impulse_unplaced": st.impulse_unplaced.tolist(), "steps": st.steps,
            "timers": st.timers.as_dict(), "cpu_timers": st.timers.cpu, "re_max": rec.re_max, "exchanges": rec.exchanges,
            "dropped": rec.dropped, "snapshots": rec.snapshots, "fields": rec.fields,
            "collisions_so_far": rec.collisions_so_far, "next_snapshot": self.next_snapshot,
            "next_field": self.next_field, "next_checkpoint": self.next_checkpoint,
            "steady_info": self.steady_info, "setup": self.timers_setup,
            "run_wall": getattr(self, "run_wall", 0.0), "checkpoints_written": self.checkpoints_written,
        }
        path = _write_checkpoint_file(self.output_dir, {"dem": self.system.state(), "gas": self.flow.state(),
                                                        "injector": self.injector.state(), "rec": rec_arrays}, meta)
        self.stepper.timers.output += _time.perf_counter() - t
        return path

    def restore_checkpoint(self) -> None:
        """Continue from ``output_dir/checkpoint.npz`` (written by the same case and thread count)."""
        from ..powder import Injector

        parts, meta = read_checkpoint(self.output_dir)
        if (meta.get("driver") != "coupled" or meta["fingerprint"] != _gas_fingerprint(self.case)
                or meta["mode"] != self.mode or meta.get("case_fingerprint") != _case_fingerprint(self.case)):
            raise CaseError("resume", str(self.output_dir), "the checkpoint belongs to a different case "
                            "(only run.end_time and run.threads may change on resume)")
        if meta["threads"] != self.threads:
            log.warning("resuming with %d threads, the checkpoint was written with %d: results are "
                        "reproducible bit for bit only for the same thread count", self.threads, meta["threads"])
        self.system.restore(parts["dem"])
        self.core = self.system.core
        self.stepper.dem = self.core
        self.flow.load_fields(parts["gas"])
        # the saved body force is the reaction of the last completed step; the next step deposits
        # its own after clearing (the coupler's list of written cells is empty after a restart)
        self.flow.body_force[...] = 0.0
        self.injector = Injector.from_state(parts["injector"], self.case, nozzle=self.nozzle)
        r = parts["rec"]
        rec = self.rec
        rec.re_hist = np.array(r["re_hist"])
        rec.fraction_of_id = [int(x) for x in r["fraction_of_id"]]
        rec.crossings = _unflatten("crossings", r)
        rec.collisions = _unflatten("collisions", r)
        rec.wall_events = _unflatten("wall_events", r)
        rec.removals = _unflatten("removals", r)
        self.checkpoints_written = int(meta.get("checkpoints_written", 0))
        rec.re_max, rec.exchanges, rec.dropped = meta["re_max"], meta["exchanges"], meta["dropped"]
        rec.snapshots = [tuple(x) for x in meta["snapshots"]]
        rec.fields = [tuple(x) for x in meta["fields"]]
        rec.collisions_so_far = meta["collisions_so_far"]
        st = self.stepper
        st.impulse_particles = np.array(meta["impulse_particles"])
        st.impulse_gas = np.array(meta["impulse_gas"])
        st.impulse_unplaced = np.array(meta["impulse_unplaced"])
        st.steps = meta["steps"]
        for k, v in meta["timers"].items():
            setattr(st.timers, k, v)
        st.timers.cpu = dict(meta["cpu_timers"])
        self.next_snapshot, self.next_field = meta["next_snapshot"], meta["next_field"]
        self.next_checkpoint = meta["next_checkpoint"]
        self.steady_info = meta["steady_info"]
        self.timers_setup = meta["setup"]
        self.run_wall = meta["run_wall"]

    # -------------------------------------------------------------------- results
    def write_results(self, *, status: str, message: str | None = None) -> dict:
        from ..outputs.summary import collision_statistics, quantity, write_summary

        case, rec, st, core = self.case, self.rec, self.stepper, self.core
        out = self.output_dir
        rho = float(case.powder.material.density)
        frac_of_id = np.asarray(rec.fraction_of_id, dtype=np.int64)
        c = _merge(rec.crossings, ("plane", "time", "position", "velocity", "radius", "collisions", "id"))
        planes = np.asarray(case.plane_positions, dtype=float)
        cols = dict(plane=c["plane"].astype(np.int32), x=c["position"][:, 0], y=c["position"][:, 1],
                    vx=c["velocity"][:, 0], vy=c["velocity"][:, 1], vz=c["velocity"][:, 2],
                    diameter=2 * c["radius"], time=c["time"], particle_id=c["id"].astype(np.int64),
                    fraction=(frac_of_id[c["id"]] if len(c["id"]) else c["id"]).astype(np.int32),
                    collided=c["collisions"] > 0)
        from ..outputs.planes import PlaneCrossings

        pc = PlaneCrossings.from_arrays(planes, meta={"t_start": 0.0, "t_end": float(self.time),
                                                      "particle_density": rho, "mode": self.mode}, **cols)
        pc.save(out / "crossings.h5")
        pp = _merge(rec.collisions, ("time", "position", "normal_speed", "id1", "id2"))
        pw = _merge(rec.wall_events, ("time", "position", "normal_speed", "id", "wall"))
        names = self.system.boundary_names()
        np.savez(out / "collisions.npz", **{f"pp_{k}": v for k, v in pp.items()},
                 **{f"pw_{k}": v for k, v in pw.items()}, wall_names=np.array(names[6:]))
        rm = _merge(rec.removals, ("time", "boundary", "id", "position", "velocity", "radius", "collisions"))
        np.savez(out / "removals.npz", boundary_names=np.array(names), **rm)
        self._write_pvd()

        # collisions per particle over every inserted particle (removed + in flight)
        n_inj = len(frac_of_id)
        ncoll = np.zeros(n_inj, np.int64)
        inserted = np.zeros(n_inj, bool)
        if len(rm["id"]):
            ncoll[rm["id"]] = rm["collisions"]
            inserted[rm["id"]] = True
        ids_now = core.ids()
        if len(ids_now):
            ncoll[ids_now] = core.collision_counts()
            inserted[ids_now] = True
        coll_stats = collision_statistics(case.powder.outlet_bc.fractions, frac_of_id, ncoll, inserted)
        mb = self.system.mass_balance()
        removed_mass = {}
        for b, name in enumerate(names):
            sel = rm["boundary"] == b
            removed_mass[name] = quantity(float(rho * 4 / 3 * math.pi * (rm["radius"][sel] ** 3).sum()), "mg")
        tm = st.timers.as_dict()
        wall = getattr(self, "run_wall", 0.0)
        sim_ms = self.time * 1e3
        summary: dict[str, Any] = {
            "mode": self.mode, "status": status, "message": message,
            "end_time": quantity(float(self.time), "ms"),
            "coupling": {"drag": case.coupling.drag, "deposit": case.coupling.deposit,
                         "exchange": "explicit: drag of the step start held over the CFD step (as YADE FoamCoupling)",
                         "re_p_percentiles": {k: quantity(v, "1") for k, v in rec.re_percentiles().items()},
                         "re_p_max": quantity(rec.re_max, "1"), "particle_exchanges": rec.exchanges,
                         "momentum": {"drag_impulse_on_particles": quantity(st.impulse_particles, "N*s"),
                                      "reaction_impulse_on_gas": quantity(st.impulse_gas, "N*s"),
                                      "not_placed_in_fluid": quantity(st.impulse_unplaced, "N*s")}},
            "mass_balance": {"injected": mb["injected"], "in_flight": mb["in_flight"], "removed": mb["removed"],
                             "not_yet_inserted": mb["pending"], "dropped_by_injector": rec.dropped,
                             "exact": mb["exact"], "removed_mass": removed_mass},
            "collisions": {"particle_particle_events": int(len(pp["time"])),
                           "particle_wall_events": int(len(pw["time"])),
                           **coll_stats},
            "gas": {"steady_start": self.steady_info, "cells": int(self.flow.grid.cells)},
            "dem": {"contact_law": case.dem.contact_law, "contact_step": quantity(core.h, "s"),
                    "flight_step": quantity(core.h * core.nflight, "s"), "multirate": bool(case.dem.multirate),
                    **{k: int(v) for k, v in self.system.stats().items()}},
            "run": {"threads": self.threads, "coupled_steps": st.steps,
                    "wall_time": quantity(wall, "s"),
                    "wall_time_split": {k: quantity(v, "s") for k, v in tm.items()},
                    "cpu_time_split": {k: quantity(v, "s") for k, v in st.timers.cpu.items()},
                    "setup_time": {k: quantity(v, "s") for k, v in self.timers_setup.items()},
                    "wall_s_per_simulated_ms": (wall / sim_ms) if sim_ms > 0 else None,
                    "checkpoints_written": self.checkpoints_written},
            "files": {"crossings": "crossings.h5", "collisions": "collisions.npz", "removals": "removals.npz",
                      "log": "run.log", "particles": [f for _, f in rec.snapshots], "gas": [f for _, f in rec.fields]},
        }
        from ..post import add_stream_results

        add_stream_results(summary, out, pc, case, float(self.time), log=log)
        write_summary(out / "summary.json", summary)
        return json.loads((out / "summary.json").read_text())


def _case_fingerprint(case) -> str:
    """Hash of the whole case except the run section (end time and threads may change on resume)."""
    d = case.model_dump(mode="json")
    d.pop("run", None)
    return hashlib.sha256(json.dumps(d, sort_keys=True, default=str).encode()).hexdigest()[:16]


_flatten, _unflatten = flatten, unflatten


# ------------------------------------------------------------------------------------------
def run_coupled(case, output_dir, *, end_time: float | None = None, threads: int | None = None,
                resume: bool = False, force: bool = False, steady_state=None, progress: bool = True) -> dict:
    """Run a coupled case (``four_way`` | ``two_way`` | ``one_way``) into ``output_dir``; returns the
    summary dict. ``resume=True`` continues from ``output_dir/checkpoint``. A diverging run stops
    with :class:`SimulationError` after writing everything recorded so far (status "failed"); the
    last good checkpoint is kept."""
    t_end = float(case.run.end_time if end_time is None else end_time)
    if not (t_end > 0 and math.isfinite(t_end)):
        raise CaseError("run.end_time", t_end, "accepted range: 0 < value [s]")
    output_dir = Path(output_dir)
    prepare_output(output_dir, force=force, resume=resume)
    handler = logging.FileHandler(output_dir / "run.log", mode="a" if resume else "w")
    handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s"))
    root = logging.getLogger("powderstream")
    root.addHandler(handler)
    if root.level == logging.NOTSET or root.level > logging.INFO:
        root.setLevel(logging.INFO)
    try:
        sim = CoupledSimulation(case, output_dir, threads=threads, steady_state=steady_state, progress=progress)
        log.info("coupled run: mode %s, drag %s, deposit %s, grid %s cells, end time %.4g ms, threads %d",
                 sim.mode, case.coupling.drag, case.coupling.deposit, sim.flow.grid.cells, t_end * 1e3, sim.threads)
        if resume:
            sim.restore_checkpoint()
            log.info("resumed from the checkpoint at t = %.6g ms", sim.time * 1e3)
        else:
            sim.start_gas()
            log.info("steady gas start: %s", sim.steady_info)
        try:
            sim.run(t_end)
        except SimulationError as exc:
            log.error("run stopped at t = %.6g ms: %s", sim.time * 1e3, exc)
            sim.rec.read_dem(sim.system)
            sim.write_results(status="failed", message=str(exc))
            raise SimulationError(
                f"{exc}\nThe run stopped at t = {sim.time * 1e3:.4g} ms; everything recorded so far is in "
                f"{output_dir} (summary status 'failed'); the last good checkpoint, if any, is in "
                f"{output_dir / CHECKPOINT} (powderstream run CASE --resume {output_dir})") from None
        except KeyboardInterrupt:
            # Ctrl-C: the loop stopped at a chunk boundary and wrote a checkpoint (a second Ctrl-C
            # stops at once and keeps the last periodic one); keep the results so far
            log.error("run interrupted at t = %.6g ms%s", sim.time * 1e3,
                      "; checkpoint written" if getattr(sim, "interrupt_checkpointed", False) else "")
            sim.rec.read_dem(sim.system)
            sim.write_results(status="interrupted", message="interrupted by the user")
            raise
        summary = sim.write_results(status="completed")
        log.info("done: %d coupled steps, %.4g s wall", sim.stepper.steps, getattr(sim, "run_wall", 0.0))
        return summary
    finally:
        root.removeHandler(handler)
        handler.close()
