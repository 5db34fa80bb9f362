# SPDX-License-Identifier: GPL-3.0-or-later
"""``Simulation(case, scene, engines, writers)``: the one time loop of every mode.

It owns the clock, the chunk grid and the checkpoints on it, Ctrl-C / SIGTERM, failure handling,
progress and timing; the engines (:mod:`.engines`) hold the algorithm, the writers
(:mod:`powderstream.writers`) the outputs. The loop::

    for each chunk (a whole number of DEM flight intervals, >= CHUNK of simulated time):
        for each step of the chunk (as long as every engine allows: one CFD step when the gas is on):
            engine.advance(sim, step) for each engine in order
            writer.write(sim, step) for each writer due after a step (Re_p, removals, probes)
        writer.write(sim) for each writer due at the chunk end (crossings, collisions, VTK)
        checkpoint when due (on the grid), at the last grid point before the end, or on a stop

The chunk only sets how often the injector is asked for insertions and the DEM's event buffers are
read (memory stays bounded); the physics does not depend on it. Time is kept on the DEM's integer
step counter, so a resumed run cuts the same chunks and gives the same result bit for bit (on any
thread count: the thread policy, thread_policy.py, may change the count between chunks).
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import time as _time
from pathlib import Path
from typing import Any

from ..errors import CaseError, PowderstreamError, RunInterrupted, SimulationError
from ..outputs.checkpoint import CHECKPOINT, has_checkpoint, read_checkpoint
from ..outputs.summary import quantity
from .engines import Step
from ..writers import WriterError
from .signals import DeferredStop, TermAsInterrupt
from .thread_policy import ThreadPolicy

__all__ = ["CHUNK", "Simulation", "case_fingerprint"]

log = logging.getLogger("powderstream.simulation")

#: simulated time per pass of the outer loop [s] (rounded up to whole DEM flight intervals)
CHUNK = 1e-4


def case_fingerprint(case: Any) -> str:
    """Hash of the whole case except the run section (end time and threads may change on resume)."""
    d = case.model_dump(mode="json")
    d.pop("run", None)
    from ..nozzle.stl import file_hash, without_mesh_fields

    if case.nozzle.kind == "stl":  # the mesh file's content, not only its name
        d["body_sha256"] = file_hash(case.nozzle.body)
    else:  # the parametric kinds' fingerprints stay those of the earlier versions
        without_mesh_fields(d["nozzle"])
    return hashlib.sha256(json.dumps(d, sort_keys=True, default=str).encode()).hexdigest()[:16]


def _simd_path() -> str | None:
    """The compiled core's SIMD path of this process (None before any solver module is loaded)."""
    from .. import _core

    return _core._path


class Simulation:
    """A run of ``case`` on ``scene`` with ``engines`` and ``writers`` into ``output_dir``.

    ``threads``: OpenMP threads (0 = the cores that other processes leave free, measured during
    the run: thread_policy.py; the results are the same bits on any thread count).
    ``thread_policy``: the policy already set up for ``threads`` (from_case), else one is made.
    ``progress``: a progress bar on stderr.
    """

    def __init__(self, case: Any, scene: Any, engines: list, writers: list, *, output_dir: str | Path,
                 threads: int = 0, thread_policy: ThreadPolicy | None = None, progress: bool = True):
        self.case = case
        self.mode = case.coupling.mode
        self.scene = scene
        self.engines = list(engines)
        self.writers = list(writers)
        self.output_dir = Path(output_dir)
        self.threads = int(threads)
        self.thread_policy = thread_policy if thread_policy is not None else ThreadPolicy(self.threads)
        self.show_progress = progress
        self._engines = {e.name: e for e in self.engines}
        self._writers = {w.name: w for w in self.writers}
        self.checkpoints = self._writers.get("checkpoints")
        self._step_writers = [w for w in self.writers if w.schedule.at == "step"]
        self._chunk_writers = [w for w in self.writers if w.schedule.at == "chunk" and w is not self.checkpoints]
        self._proposers = [e for e in self.engines if hasattr(e, "propose")]
        core = scene.core
        self.chunk_steps = int(math.ceil(CHUNK / (core.h * core.nflight) * (1 - 1e-12))) * int(core.nflight)
        self.steps = 0  #: passes of the engine list (coupled steps in the coupled modes)
        self.wall: dict[str, float] = {}  #: [s] wall time per engine and "writers"
        self.cpu: dict[str, float] = {}  #: [s] process CPU time (all threads) per engine and "writers"
        self.run_wall = 0.0  #: [s] wall time of the loop, over every resumed part
        self.setup_time: dict[str, float] = dict(scene.setup_time)
        self.interrupt_checkpointed = False
        self._wall0: float | None = None  # start of the running loop call (perf_counter)
        self.gas_resume: tuple[dict, dict] | None = None  # a stopped steady gas start to continue
        self._start0: float | None = None  # start of the running engine start (perf_counter)

    @classmethod
    def from_case(cls, case: Any, output_dir: str | Path, *, threads: int | None = None,
                  steady_state: Any = None, progress: bool = True) -> Simulation:
        """The scene, engines and writers of ``case`` (``threads`` None: ``case.run.threads``)."""
        from .._core import _cfd
        from ..writers import build_writers
        from .engines import build_engines
        from .scene import Scene

        threads = case.run.threads if threads is None else int(threads)
        if threads < 0:
            raise CaseError("run.threads", threads, "accepted range: 0 <= value (0 = the free cores)")
        policy = ThreadPolicy(threads)  # before the scene: its set-up runs on the threads too
        _cfd.set_dedicated_cores(bool(case.run.dedicated_cores))  # process-wide, like the threads
        from ..nozzle.stl import CACHE_FOLDER

        scene = Scene.from_case(case, cache_dir=Path(output_dir) / CACHE_FOLDER if case.nozzle.kind == "stl" else None)
        return cls(case, scene, build_engines(case, steady_state=steady_state),
                   build_writers(case), output_dir=output_dir, threads=threads, thread_policy=policy,
                   progress=progress)

    # ------------------------------------------------------------------------------ access
    @property
    def time(self) -> float:
        """[s] simulated time (the DEM clock)."""
        return self.scene.core.time

    def engine(self, name: str) -> Any:
        return self._engines[name]

    def writer(self, name: str) -> Any:
        return self._writers[name]

    def add_time(self, key: str, wall: float, cpu: float = 0.0) -> None:
        self.wall[key] = self.wall.get(key, 0.0) + wall
        self.cpu[key] = self.cpu.get(key, 0.0) + cpu

    def time_split(self, *, cpu: bool = False) -> dict[str, float]:
        """[s] wall (or process CPU) time per engine category (cfd, dem, coupling) and "output"."""
        category = {e.name: e.category for e in self.engines}
        split: dict[str, float] = {}
        for k, v in sorted((self.cpu if cpu else self.wall).items()):
            c = category.get(k, "output")
            split[c] = split.get(c, 0.0) + v
        return split

    # ------------------------------------------------------------------------------ loop
    def start(self) -> None:
        """What the engines do before the loop (the steady gas start)."""
        for e in self.engines:
            if hasattr(e, "start"):
                label = getattr(e, "start_label", f"{e.name}_start")
                # a continued start adds to the part before its interruption
                before = self.setup_time.get(label, 0.0) if self.gas_resume is not None else 0.0
                t = self._start0 = _time.perf_counter()
                try:
                    e.start(self)
                finally:
                    self._start0 = None
                self.setup_time[label] = before + _time.perf_counter() - t
        self.gas_resume = None

    def run(self, t_end: float) -> None:
        """Advance to ``t_end`` [s] (rounded to whole DEM contact steps)."""
        h = self.scene.core.h
        k_end = int(round(t_end / h))
        k_grid_end = (k_end // self.chunk_steps) * self.chunk_steps  # the last chunk end <= the end
        bar = self._progress_bar(t_end)
        wall0 = self._wall0 = _time.perf_counter()
        try:
            with DeferredStop() as stop:
                while self.scene.core.step < k_end:
                    self._chunk(min(self._next_chunk_end(), k_end), h)
                    self._show(bar)
                    on_grid = self.scene.core.step % self.chunk_steps == 0
                    wrote = False
                    if self.checkpoints is not None and on_grid:
                        if self.checkpoints.schedule.due(self.time) or self.scene.core.step == k_grid_end:
                            self._write(self.checkpoints, None)
                            wrote = True
                    if stop.requested:  # a consistent state: stop here with a checkpoint
                        if on_grid and not wrote and self.checkpoints is not None:
                            self._write(self.checkpoints, None)
                        self.interrupt_checkpointed = on_grid
                        raise KeyboardInterrupt
        finally:
            self.run_wall += _time.perf_counter() - wall0
            self._wall0 = None
            if bar is not None:
                bar.close()

    def _next_chunk_end(self) -> int:
        k0 = self.scene.core.step
        return k0 + self.chunk_steps - (k0 % self.chunk_steps)

    def _chunk(self, k1: int, h: float) -> None:
        core = self.scene.core
        chunk = (core.step * h, k1 * h)
        first = True
        clock, cpu = _time.perf_counter, _time.process_time
        self.thread_policy.update()
        while core.step < k1:
            n = k1 - core.step
            for e in self._proposers:
                n = min(n, e.propose(self))
            step = Step(core.step, n, h, chunk, first)
            first = False
            for e in self.engines:
                c0, p0 = clock(), cpu()
                e.advance(self, step)
                self.add_time(e.name, clock() - c0, cpu() - p0)
            self.steps += 1
            if self._step_writers:
                c0, p0 = clock(), cpu()
                for w in self._step_writers:
                    if w.schedule.due(self.time):
                        self._write(w, step)
                self.add_time("writers", clock() - c0, cpu() - p0)
        c0, p0 = clock(), cpu()
        for w in self._chunk_writers:
            if w.schedule.due(self.time):
                self._write(w, None)
        self.add_time("writers", clock() - c0, cpu() - p0)

    def _write(self, w: Any, step: Any) -> None:
        try:
            w.write(self, step)
        except OSError as exc:  # a full disk, a vanished folder: the writer's error, with its name
            raise WriterError(_writer_message(w, exc, self.output_dir)) from None

    def _progress_bar(self, t_end: float):
        if not self.show_progress:
            return None
        from tqdm import tqdm

        return tqdm(total=round(t_end * 1e3, 6), initial=round(self.time * 1e3, 6), unit="ms",
                    desc=f"{self.mode} (simulated)", bar_format="{l_bar}{bar}| {n:.3f}/{total:.3f} ms "
                    "[{elapsed}<{remaining}{postfix}]", dynamic_ncols=True)

    def _show(self, bar) -> None:
        n = self.scene.core.n
        coll = self._writers["collisions"].count if "collisions" in self._writers else 0
        if bar is not None:
            bar.n = min(round(self.time * 1e3, 6), bar.total)  # the last step may end past t_end by rounding
            bar.set_postfix(particles=n, collisions=coll, refresh=False)
            bar.refresh()
        else:
            log.debug("t = %.4g ms, %d particles, %d collisions", self.time * 1e3, n, coll)

    # ------------------------------------------------------------------------------ checkpoints
    def checkpoint_parts(self) -> tuple[dict[str, dict], dict[str, Any]]:
        """The parts and meta of a checkpoint (:class:`powderstream.writers.checkpoints.Checkpoints`)."""
        s = self.scene
        parts: dict[str, dict] = {"dem": s.system.state(), "injector": s.injector.state()}
        if s.flow is not None:
            parts["gas"] = s.flow.state()
        meta: dict[str, Any] = {
            "driver": "powderstream", "mode": self.mode, "time": self.time, "dem_step": int(s.core.step),
            "threads": self.threads, "case_fingerprint": case_fingerprint(self.case), "steps": self.steps,
            "wall": self.wall, "cpu": self.cpu, "setup": self.setup_time,
            # the loop's wall time so far, this call's part included, as the timers above are
            "run_wall": self.run_wall + (_time.perf_counter() - self._wall0 if self._wall0 is not None else 0.0),
            "engines": {}, "writers": {},
        }
        for kind, items in (("engine", self.engines), ("writer", self.writers)):
            for x in items:
                arrays, m = x.state()
                if arrays:
                    parts[f"{kind}.{x.name}"] = arrays
                meta[f"{kind}s"][x.name] = m
        return parts, meta

    def checkpoint_gas_start(self, start: dict, gas: dict) -> None:
        """The checkpoint of a steady gas start stopped by Ctrl-C / SIGTERM: its stage record
        ``start`` (:class:`powderstream.cfd.steady.PartialStart`) and the stage solver's state ``gas``;
        ``--resume`` continues the start from it (stage "gas_start" of the checkpoint)."""
        from ..outputs.checkpoint import write_checkpoint

        setup = dict(self.setup_time)
        label = next((getattr(e, "start_label", f"{e.name}_start") for e in self.engines if hasattr(e, "start")), None)
        if label is not None and self._start0 is not None:
            before = setup.get(label, 0.0) if self.gas_resume is not None else 0.0
            setup[label] = before + _time.perf_counter() - self._start0
        meta = {"driver": "powderstream", "mode": self.mode, "stage": "gas_start", "time": 0.0, "dem_step": 0,
                "threads": self.threads, "case_fingerprint": case_fingerprint(self.case), "setup": setup,
                "gas_start": start}
        write_checkpoint(self.output_dir, {"gas_start": gas}, meta)
        self.interrupt_checkpointed = True

    def restore_checkpoint(self) -> str:
        """Continue from ``output_dir/checkpoint.npz`` (written by the same case); returns its
        stage: "loop" (the time loop), or "gas_start" (a stopped steady gas start, continued by
        :meth:`start`)."""
        from ..powder import Injector

        parts, meta = read_checkpoint(self.output_dir)
        if (meta.get("driver") != "powderstream" or meta.get("mode") != self.mode
                or meta.get("case_fingerprint") != case_fingerprint(self.case)):
            raise CaseError("resume", str(self.output_dir), "the checkpoint belongs to a different case "
                            "(only run.end_time and run.threads may change on resume)")
        if meta.get("stage") == "gas_start":
            self.gas_resume = (meta["gas_start"], parts["gas_start"])
            self.setup_time = dict(meta["setup"])
            return "gas_start"
        s = self.scene
        s.system.restore(parts["dem"])
        if s.flow is not None:
            s.flow.load_fields(parts["gas"])
        s.injector = Injector.from_state(parts["injector"], self.case, nozzle=s.nozzle)
        for e in self.engines:
            e.restore(parts.get(f"engine.{e.name}", {}), meta["engines"][e.name], self)
        for w in self.writers:
            w.restore(parts.get(f"writer.{w.name}", {}), meta["writers"][w.name])
        self.steps = int(meta["steps"])
        self.wall, self.cpu = dict(meta["wall"]), dict(meta["cpu"])
        self.setup_time = dict(meta["setup"])
        self.run_wall = float(meta["run_wall"])
        return "loop"

    # ------------------------------------------------------------------------------ results
    def flush(self) -> None:
        """Read what the DEM buffered since the last chunk end (a run that stopped early)."""
        for w in self.writers:
            w.flush(self)

    def results(self, *, status: str, message: str | None = None) -> dict:
        """Write every writer's files and ``summary.json``; returns the summary."""
        from ..writers.summary import assemble

        failed = []
        for w in self.writers:  # every writer gets its turn, whatever another one did
            try:
                w.finish(self)
            except (WriterError, OSError) as exc:
                failed.append(_writer_message(w, exc, self.output_dir))
        if failed:
            status = "failed"
            message = "; ".join(([message] if message else []) + failed)
        cat_wall, cat_cpu = self.time_split(), self.time_split(cpu=True)
        sim_ms = self.time * 1e3
        run = {"threads": self.threads, "steps": self.steps, "wall_time": quantity(self.run_wall, "s"),
               "wall_time_split": {k: quantity(v, "s") for k, v in cat_wall.items()},
               "cpu_time_split": {k: quantity(v, "s") for k, v in cat_cpu.items()},
               "engine_wall_time": {k: quantity(v, "s") for k, v in self.wall.items()},
               "engine_cpu_time": {k: quantity(v, "s") for k, v in self.cpu.items()},
               "setup_time": {k: quantity(v, "s") for k, v in self.setup_time.items()},
               "wall_s_per_simulated_ms": (self.run_wall / sim_ms) if sim_ms > 0 else None,
               "simd_path": _simd_path(), **self.thread_policy.record()}
        files = {"files": {k: f for k, f in (("log", "run.log"), ("case", "case.toml"), ("provenance", "run.json"))
                           if k == "log" or (self.output_dir / f).is_file()}}  # the last two: run_case's
        head = {"mode": self.mode, "status": status, "message": message,
                "end_time": quantity(float(self.time), "ms")}
        summary = assemble(head, [*self.engines, *self.writers, _Block(files)], self, run,
                           self.output_dir / "summary.json")
        if failed:
            raise WriterError("; ".join(failed))
        return summary

    def execute(self, t_end: float, *, resume: bool = False) -> dict:
        """Start (or resume) and run to ``t_end`` [s], then write the results; returns the summary.
        A run that fails (divergence, a writer that cannot write) or is interrupted keeps every
        record so far (summary status "failed" / "interrupted") and its last good checkpoint."""
        from ..writers import writer_table
        from .engines import engine_table

        log.info("run: mode %s, end time %.4g ms, threads %d\n%s\n%s", self.mode, t_end * 1e3, self.threads,
                 engine_table(self.engines), writer_table(self.writers))
        stage = None
        if resume:
            stage = self.restore_checkpoint()
            log.info("resumed from the checkpoint at t = %.6g ms%s", self.time * 1e3,
                     " (in the steady gas start)" if stage == "gas_start" else "")
        with TermAsInterrupt():
            return self._execute(t_end, started=stage == "loop")

    def _execute(self, t_end: float, *, started: bool) -> dict:
        try:
            return self._execute_loop(t_end, started=started)
        finally:
            self.thread_policy.close()

    def _execute_loop(self, t_end: float, *, started: bool) -> dict:
        try:
            if not started:
                self.start()
            self.run(t_end)
        except PowderstreamError as exc:
            log.error("run stopped at t = %.6g ms: %s", self.time * 1e3, exc)
            self.flush()
            try:
                self.results(status="failed", message=str(exc))
            except WriterError as more:
                exc = f"{exc}; {more}"
            raise self._stopped(exc) from None
        except KeyboardInterrupt:
            if self.interrupt_checkpointed:
                how = f"checkpoint written; continue with: powderstream run --resume {self.output_dir}"
            elif has_checkpoint(self.output_dir):
                how = f"the last checkpoint is kept; continue with: powderstream run --resume {self.output_dir}"
            else:
                how = "no checkpoint yet: rerun the case"
            log.error("run interrupted at t = %.6g ms; %s", self.time * 1e3, how)
            self.flush()
            try:
                self.results(status="interrupted", message=f"interrupted by the user; {how}")
            except WriterError as exc:
                log.error("results not written: %s", exc)
            raise RunInterrupted(f"at t = {self.time * 1e3:.4g} ms; {how}") from None
        try:
            summary = self.results(status="completed")
        except WriterError as exc:
            log.error("results not written: %s", exc)
            raise self._stopped(exc) from None
        log.info("done: %d steps, %.4g s wall", self.steps, self.run_wall)
        return summary

    def _stopped(self, why: Any) -> SimulationError:
        return SimulationError(
            f"{why}\nThe run stopped at t = {self.time * 1e3:.4g} ms; everything recorded so far is in "
            f"{self.output_dir} (summary status 'failed'); the last good checkpoint, if any, is "
            f"{self.output_dir / CHECKPOINT} (powderstream run --resume {self.output_dir})")

    def __repr__(self) -> str:
        from ..writers import writer_table
        from .engines import engine_table

        return (f"Simulation({self.mode}, t = {self.time * 1e3:.4g} ms, {self.scene.core.n} particles)\n"
                f"{engine_table(self.engines)}\n{writer_table(self.writers)}")


def _writer_message(w: Any, exc: Exception, output_dir: Path) -> str:
    if isinstance(exc, WriterError):
        return str(exc)
    return f"writer {w.name}: cannot write {getattr(w, 'file', 'its files')} in {output_dir}: {exc}"


class _Block:
    """A fixed summary block (the files the simulation itself writes)."""

    def __init__(self, block: dict) -> None:
        self.block = block

    def summary(self, sim: Any) -> dict:
        return self.block
