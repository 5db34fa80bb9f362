# SPDX-License-Identifier: GPL-3.0-or-later
"""The OpenMP thread count of a run.

``run.threads = N`` fixes N threads. ``run.threads = 0`` (the default) gives the run the cores
that other processes leave free: over every window of at least :data:`WINDOW` seconds of wall
time it measures how much CPU time the process's cores gave to other processes, and sets the
thread count to the number of free cores, rounded (at least 1, at most the OpenMP thread count
the process started with: ``OMP_NUM_THREADS``, else the cores it may run on).

Why: every parallel loop of the solvers waits for its slowest thread, and a thread that shares
its core with a busy process is descheduled for a time slice at a time, so the whole team waits.
Beside two busy processes on two cores one thread runs the main job faster than two
(``benchmarks/coupling/results/main_job_under_load.md``). The thread count changes the
speed only: every reduction of the compiled core is summed in an order fixed by the grid rows
and the pair lists, not by the threads, so the results are the same bits on any count.
"""

from __future__ import annotations

import logging
import os
import time

from ..outputs.summary import quantity

log = logging.getLogger(__name__)

WINDOW = 1.0  #: [s] the shortest wall-time window over which the free cores are measured


def usable_cpus() -> list[int] | None:
    """The CPUs this process may run on (None where the platform does not say)."""
    try:
        return sorted(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return None


def own_cpu_time() -> float:
    """[s] the CPU time of this process, all its threads."""
    return time.process_time()


class CpuLoad:
    """The CPU time [s] the given CPUs spent busy, all processes together: the others' share of a
    window is its growth less own_cpu_time's."""

    def __init__(self, cpus: list[int] | None) -> None:
        import psutil

        self._psutil = psutil
        self.cpus = cpus
        self.cores = len(cpus) if cpus else (psutil.cpu_count() or 1)

    def busy(self) -> float:
        per = self._psutil.cpu_times(percpu=True)
        sel = [per[c] for c in self.cpus if c < len(per)] if self.cpus else per
        total = 0.0
        for t in sel:
            d = t._asdict()
            # guest time is counted in user time too (Linux); idle and iowait leave the core free
            idle = d.get("idle", 0.0) + d.get("iowait", 0.0)
            total += sum(d.values()) - idle - d.get("guest", 0.0) - d.get("guest_nice", 0.0)
        return total


class ThreadPolicy:
    """Sets and, for ``requested = 0``, adapts the process's OpenMP thread count.

    ``update()`` is called between solver steps; it measures at most once per window.
    ``seconds`` holds the wall time [s] spent at each thread count (summary.json:
    ``run.thread_wall_time``, the counts and the wall time at each)."""

    def __init__(self, requested: int) -> None:
        from .._core import _common

        self._common = _common
        self.requested = int(requested)
        self.start_threads = int(_common.max_threads())
        self.seconds: dict[int, float] = {}
        self._load: CpuLoad | None = None
        self.cap = self.requested if self.requested > 0 else self.start_threads
        if self.requested == 0:
            try:
                self._load = CpuLoad(usable_cpus())
            except (ImportError, OSError, RuntimeError) as exc:  # no CPU statistics: all threads
                log.info("run.threads = 0: no CPU statistics on this platform (%s); %d threads throughout",
                         exc, self.cap)
            else:
                self.cap = max(1, min(self.cap, self._load.cores)) if self._load.cpus else self.cap
        self.threads = self.cap
        _common.set_threads(self.threads)
        self._t0 = time.perf_counter()
        self._busy0 = self._load.busy() if self._load is not None else 0.0
        self._own0 = own_cpu_time()

    @property
    def adaptive(self) -> bool:
        return self.requested == 0 and self._load is not None

    def update(self) -> None:
        now = time.perf_counter()
        dt = now - self._t0
        if not self.adaptive or dt < WINDOW:
            return
        busy, own = self._load.busy(), own_cpu_time()
        others = max(0.0, (busy - self._busy0) - (own - self._own0)) / dt
        free = self._load.cores - others
        self._busy0, self._own0 = busy, own
        self.seconds[self.threads] = self.seconds.get(self.threads, 0.0) + dt
        self._t0 = now
        n = max(1, min(self.cap, int(free + 0.5)))
        if n != self.threads:
            log.info("threads: %d -> %d (%.2g of %d cores free)", self.threads, n, free, self._load.cores)
            self.threads = n
            self._common.set_threads(n)

    def record(self) -> dict:
        """The policy and the wall time [s] at each thread count so far (summary.json's run block)."""
        now = time.perf_counter()
        self.seconds[self.threads] = self.seconds.get(self.threads, 0.0) + (now - self._t0)
        self._t0 = now
        counts = sorted(self.seconds)
        return {"threads_policy": "free cores" if self.adaptive else "fixed",
                "thread_wall_time": {"threads": counts,
                                     "wall_time": quantity([self.seconds[k] for k in counts], "s")}}

    def close(self) -> None:
        """Ends an adaptive policy: the thread count the process started with is set again."""
        if self.requested == 0:
            self._common.set_threads(self.start_threads)
