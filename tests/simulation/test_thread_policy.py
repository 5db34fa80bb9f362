# SPDX-License-Identifier: GPL-3.0-or-later
"""run.threads = 0: the thread count follows the cores that other processes leave free
(simulation/thread_policy.py), and, the results being the same bits on any thread count, a run
whose count changes while it runs equals one on a fixed count."""

from __future__ import annotations

import time

import h5py
import numpy as np
import pytest
from coupled_helpers import toy_case

from powderstream._core import _common
from powderstream.simulation import thread_policy
from powderstream.simulation.run import run_case
from powderstream.simulation.thread_policy import CpuLoad, ThreadPolicy, own_cpu_time


class ScriptedLoad:
    """A CpuLoad whose other processes keep ``others(k)`` cores busy in the k-th window (the
    measurement arithmetic of ThreadPolicy is the real one: busy = own + the others' time)."""

    def __init__(self, others, cores: int = 2) -> None:
        self.cores, self.cpus = cores, list(range(cores))
        self.others = others
        self.k = 0
        self._t = time.perf_counter()
        self._acc = 0.0

    def busy(self) -> float:
        now = time.perf_counter()
        self._acc += self.others(self.k) * (now - self._t)
        self._t = now
        self.k += 1
        return own_cpu_time() + self._acc


@pytest.fixture
def scripted(monkeypatch):
    def install(others, cores=2, window=0.0):
        load = ScriptedLoad(others, cores)
        monkeypatch.setattr(thread_policy, "CpuLoad", lambda cpus: load)
        monkeypatch.setattr(thread_policy, "WINDOW", window)
        return load

    return install


def test_threads_follow_the_free_cores(scripted):
    """Two cores: nobody else busy -> 2 threads; another process on a whole core -> 1; two busy
    cores -> still 1 (never 0); back to 2 when they stop. The count never exceeds the thread count
    the process started with, and the wall time per count adds up."""
    _common.set_threads(2)
    script = [0.0, 1.0, 2.0, 0.0]
    scripted(lambda k: script[min(k - 1, 3)] if k > 0 else 0.0)
    p = ThreadPolicy(0)
    seen = []
    for _ in range(4):
        time.sleep(0.01)
        p.update()
        seen.append(_common.max_threads())
    assert seen == [2, 1, 1, 2]
    rec = p.record()
    assert rec["threads_policy"] == "free cores" and rec["thread_wall_time"]["threads"] == [1, 2]
    p.close()
    assert _common.max_threads() == 2
    _common.set_threads(1)


def test_fixed_threads_never_change(scripted):
    scripted(lambda k: 2.0)
    p = ThreadPolicy(2)
    for _ in range(3):
        p.update()
    assert _common.max_threads() == 2 and p.record()["threads_policy"] == "fixed"
    _common.set_threads(1)


def test_measured_load_counts_own_time():
    """The real statistics: while this process computes, the busy time of its CPUs grows at least
    by a good part of its own CPU time (at the ticks' 10 ms resolution)."""
    load = CpuLoad(thread_policy.usable_cpus())
    b0, o0 = load.busy(), own_cpu_time()
    t = time.perf_counter()
    x = 0.0
    while time.perf_counter() - t < 0.3:
        x += 1.0
    db, do = load.busy() - b0, own_cpu_time() - o0
    assert do > 0.1 and db >= 0.5 * do


def test_changing_thread_count_gives_the_same_bits(scripted, tmp_path):
    """A coupled run on a grid above the OpenMP threshold (0.5 mm spacing, ~62k cells) with its
    own steady gas start: on one fixed thread, and with run.threads = 0 under a load that changes
    at every measurement (1 -> 2 -> 1 ... threads, in the start and in the coupled loop) give the
    same steady gas state and the same crossings, collisions and bookkeeping, bit for bit."""
    case = toy_case(run__end_time=0.6e-3, cfd__steady_max_steps=40)
    d = case.model_dump()
    d["domain"]["grid"].update(spacing=0.5e-3, coarse_spacing=1.5e-3)
    base = type(case).model_validate(d)
    fixed = run_case(base, tmp_path / "fixed", threads=1, progress=False)
    _common.set_threads(2)
    scripted(lambda k: 1.0 if k % 2 else 0.0)
    changing = run_case(base, tmp_path / "changing", threads=0, progress=False)
    _common.set_threads(1)
    assert changing["run"]["threads_policy"] == "free cores"
    assert changing["run"]["thread_wall_time"]["threads"] == [1, 2]
    for k in ("mass_balance", "collisions", "coupling"):
        assert fixed[k] == changing[k], k
    a, b = np.load(tmp_path / "fixed" / "gas_steady.npz"), np.load(tmp_path / "changing" / "gas_steady.npz")
    for k in a.files:
        if a[k].dtype != object and k != "steady_info":
            assert np.array_equal(a[k], b[k]), k
    with h5py.File(tmp_path / "fixed" / "crossings.h5") as fa, h5py.File(tmp_path / "changing" / "crossings.h5") as fb:
        assert len(fa["time"]) > 0
        for name in fa:
            if isinstance(fa[name], h5py.Dataset):
                assert np.array_equal(fa[name][()], fb[name][()]), name
