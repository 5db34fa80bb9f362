# SPDX-License-Identifier: GPL-3.0-or-later
"""The contact pass on several threads: a dense bed, deterministic for a thread count and
agreeing between one and two threads (the forces are summed in the order of the pair lists,
which the thread count does not change: the same bits with the project's flags), and the contact history kept inline in the Verlet
list across intervals equal to one written back to the id-keyed maps at every interval."""

from __future__ import annotations

import numpy as np
import pytest

from powderstream._core import _common as core_common
from powderstream.dem import Material, System
from powderstream.errors import SimulationError

DEFAULT_THREADS = core_common.max_threads()
STEEL = Material(density=7800.0, youngs_modulus=200e9, poisson_ratio=0.3, friction=0.4, restitution=0.5)


def dense_bed(n: int = 1500, phi: float = 0.5, seed: int = 3, r: float = 37.5e-6):
    """n spheres of radius r at solid fraction phi in a cube, overlaps relaxed by Jacobi
    projection to below 1 % of r: about four contacts per particle."""
    from scipy.spatial import cKDTree

    L = (n * 4.0 / 3.0 * np.pi * r**3 / phi) ** (1.0 / 3.0)
    rng = np.random.default_rng(seed)
    x = rng.uniform(r, L - r, (n, 3))
    for it in range(2000):
        rc = r * min(1.0, 0.7 + 0.3 * it / 50)
        p = cKDTree(x).query_pairs(2.0 * rc, output_type="ndarray")
        d = x[p[:, 1]] - x[p[:, 0]]
        dist = np.linalg.norm(d, axis=1)
        ov = 2.0 * rc - dist
        if rc == r and ov.max() < 1e-2 * r:
            break
        u = (0.45 * ov / dist)[:, None] * d
        for c in range(3):
            x[:, c] += np.bincount(p[:, 1], u[:, c], n) - np.bincount(p[:, 0], u[:, c], n)
        np.clip(x, r, L - r, out=x)
    v = rng.normal(0.0, 0.2, (n, 3))
    return x, np.full(n, r * 1.002), v, L  # radii 0.2 % up: overlaps that push the bed apart


def bed_system(threads: int) -> System:
    core_common.set_threads(threads)
    x, r, v, L = dense_bed()
    # a large skin: > 4096 listed pairs (the parallel pass) from 1500 particles
    s = System("hertz_mindlin", gravity=(0, 0, -2e4), dt=2e-9, flight_step=2e-7, skin=30e-6)
    s.add_material(STEEL)
    s.add_spheres(x, radii=r, velocities=v)
    s.add_plane((0, 0, 0), (0, 0, 1), name="floor")
    s.add_plane((0, 0, 0), (1, 0, 0), name="side")
    return s


def run(threads: int, steps: int = 600, split: bool = False):
    s = bed_system(threads)
    if split:  # read the history maps (checkpoint state, energy) at every interval boundary
        for _ in range(steps // 100):
            s.advance_steps(100, multirate=False)
            s.state()
            s.contact_energy()
    else:
        s.advance_steps(steps, multirate=False)
    out = {"x": s.positions(), "v": s.velocities(), "w": s.angular_velocities(),
           "coll": s.collisions()["time"], "wall": s.wall_collisions()["time"],
           "energy": np.array([s.contact_energy()]), "state": s.state()}
    core_common.set_threads(DEFAULT_THREADS)
    return s, out


@pytest.fixture(scope="module")
def two_threads():
    return run(2)


def test_dense_bed_is_contact_rich(two_threads):
    s, out = two_threads
    st = s.stats()
    n_listed = len(out["state"]["i32__verlet_pairs"]) // 2
    # many contacts made and broken, walls touched, and the parallel pass taken (> 4096 listed)
    assert st["contacts_pp"] > 2 * s.n and st["contacts_pw"] > 0
    assert len(out["state"]["i64__hist_pp_key"]) > 0.05 * s.n
    assert n_listed > 4096


def test_same_bits_run_to_run_on_two_threads(two_threads):
    _, a = two_threads
    _, b = run(2)
    for k in ("x", "v", "w", "coll", "wall", "energy"):
        assert np.array_equal(a[k], b[k]), k


def test_one_and_two_threads_agree(two_threads):
    """Each particle's contact sum runs in the order of the pair lists on any number of threads
    and the other loops are lane-wise over static blocks: with the project's build flags
    (-ffp-contract=off) the bits are the same. A build that contracts may fuse the one-thread
    pass's product and sum into one rounding: round-off, grown over 600 steps of a dense bed,
    stays below 1e-9 of each quantity's scale (the tolerance), far above 1 ulp and far below
    any physical difference (a contact missed or doubled moves a particle by ~1e-3 of r)."""
    _, a = two_threads
    _, b = run(1)
    for k in ("x", "v", "w", "energy"):
        scale = np.max(np.abs(a[k])) if k != "x" else np.ptp(a[k])
        np.testing.assert_allclose(b[k], a[k], rtol=0, atol=1e-9 * scale, err_msg=k)
    assert len(a["coll"]) == len(b["coll"]) and len(a["wall"]) == len(b["wall"])


def test_history_inline_equals_written_back(two_threads):
    """Reading the history (checkpoint state, stored energy) between intervals changes nothing."""
    _, a = two_threads
    _, b = run(2, split=True)
    for k in ("x", "v", "w", "coll", "wall", "energy"):
        assert np.array_equal(a[k], b[k]), k


def test_overlap_limit_reported_on_two_threads():
    """The run stops at the first pair over the overlap limit in list order, as a serial pass."""
    msgs = []
    for th in (1, 2):
        s = bed_system(th)
        s.add_spheres(s.positions()[:1] + [1e-6, 0, 0], radii=[37.5e-6])  # 97 % overlap
        with pytest.raises(SimulationError) as ei:
            s.advance_steps(5, multirate=False)
        msgs.append(str(ei.value))
        core_common.set_threads(DEFAULT_THREADS)
    assert msgs[0] == msgs[1] and "overlap with particle" in msgs[0]


def lattice_bed(threads: int, m: int = 22, skin: float = 5e-6):
    """m^3 spheres (10,648 for m = 22: above the 8192 from which the global mode renumbers the
    particles in cell order) on a cubic lattice of spacing 2 r (1 - 0.002), in a shuffled order of
    insertion (so the renumbering moves every particle), with random velocities: six contacts per
    particle pushing the bed apart, a floor and a side wall."""
    core_common.set_threads(threads)
    r = 37.5e-6
    rng = np.random.default_rng(5)
    g = np.arange(m) * 2.0 * r * (1.0 - 0.002) + r
    x = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
    x = x[rng.permutation(len(x))] + rng.normal(0.0, 1e-3 * r, x.shape)
    s = System("hertz_mindlin", gravity=(0, 0, -2e4), dt=2e-9, flight_step=2e-7, skin=skin)
    s.add_material(STEEL)
    s.add_spheres(x, radii=np.full(len(x), r), velocities=rng.normal(0.0, 0.2, x.shape))
    s.add_plane((0, 0, 0), (0, 0, 1), name="floor")
    s.add_plane((0, 0, 0), (1, 0, 0), name="side")
    return s


def by_id(s):
    o = np.argsort(s.ids())
    return {"x": s.positions()[o], "v": s.velocities()[o], "w": s.angular_velocities()[o],
            "coll": np.sort(s.collisions()["time"]), "wall": np.sort(s.wall_collisions()["time"]),
            "energy": np.array([s.contact_energy()])}


def test_renumbered_bed_same_bits_on_one_two_three_threads():
    """The global mode renumbers a large bed in cell order (the ids are no longer in index order
    after the first list) and splits the pass into blocks of particles (slabs) with shared
    particles at their faces: 1, 2 and 3 threads give the same bits per particle id, the
    collision events included, and so do an advance read back (checkpoint state, energy)
    between its parts and one restored from a checkpoint halfway (their stored energy to
    round-off: see below)."""
    out = {}
    for threads in (1, 2, 3):
        s = lattice_bed(threads)
        s.advance_steps(300, multirate=False)
        assert not np.array_equal(s.ids(), np.sort(s.ids()))  # renumbered (the insertion was shuffled)
        assert s.stats()["contacts_pp"] > 2 * s.n
        out[threads] = by_id(s)
    s = lattice_bed(2)
    for _ in range(3):
        s.advance_steps(100, multirate=False)
        s.state()
        s.contact_energy()
    out["split"] = by_id(s)
    s = lattice_bed(2)
    s.advance_steps(150, multirate=False)
    state = s.state()
    s = lattice_bed(1).restore(state)  # a checkpoint of the renumbered bed, continued on one thread
    s.advance_steps(150, multirate=False)
    out["restored"] = by_id(s)
    core_common.set_threads(DEFAULT_THREADS)
    for key in (2, 3, "split", "restored"):
        for k, a in out[1].items():
            if key in ("split", "restored") and k == "energy":
                # summed over the history map in its iteration order, which depends on when
                # its entries were written: the same to round-off
                np.testing.assert_allclose(out[key][k], a, rtol=1e-12)
            else:
                assert np.array_equal(a, out[key][k]), (key, k)


def test_rebuilds_within_the_team_same_bits_on_one_two_three_threads():
    """On several threads a large bed runs its steps in one team of threads for as long as the
    Verlet list stands; a list rebuild stops the team after that step's drift, carries the
    open contacts to the new list through the renumbering, and the team resumes. With a skin
    of 0.2 um the lattice bed rebuilds every few tens of steps: 1, 2 and 3 threads give the same
    bits per particle id (collision events and stored energy included), and so does a run whose
    history is read back (written to the maps) between its parts."""
    out = {}
    for threads in (1, 2, 3):
        s = lattice_bed(threads, skin=2e-7)
        s.advance_steps(240, multirate=False)
        assert s.stats()["rebuilds"] >= 4
        out[threads] = by_id(s)
    s = lattice_bed(2, skin=2e-7)
    for _ in range(4):
        s.advance_steps(60, multirate=False)
        s.contact_energy()
    out["split"] = by_id(s)
    core_common.set_threads(DEFAULT_THREADS)
    for key in (2, 3, "split"):
        for k, a in out[1].items():
            if key == "split" and k == "energy":  # (the map's iteration order: see above)
                np.testing.assert_allclose(out[key][k], a, rtol=1e-12)
            else:
                assert np.array_equal(a, out[key][k]), (key, k)


def test_overlap_limit_reported_within_the_team():
    """A pair over the overlap limit found by the team's force pass stops the run with the
    message of the one-thread pass, the state left as that pass leaves it."""
    msgs, states = [], []
    for th in (1, 2):
        s = lattice_bed(th)
        s.advance_steps(20, multirate=False)
        s.add_spheres(s.positions()[:1] + [1e-6, 0, 0], radii=[37.5e-6])  # 97 % overlap
        with pytest.raises(SimulationError) as ei:
            s.advance_steps(5, multirate=False)
        msgs.append(str(ei.value))
        states.append(by_id(s)["x"])
        core_common.set_threads(DEFAULT_THREADS)
    assert msgs[0] == msgs[1] and "overlap with particle" in msgs[0]
    assert np.array_equal(states[0], states[1])


def test_recording_planes_within_the_team_same_bits_on_one_two_three_threads():
    """With recording planes the team's kick and the next drift are two passes (the crossing
    test reads the velocity between them), each thread on its own share of the particles, cut
    apart from its block of the force pass: 1, 2 and 3 threads give the same bits per particle
    id and the same crossings in the same order, through list rebuilds (a plane through three
    lattice layers, which their particles cross back and forth)."""
    r = 37.5e-6
    layers = (np.array([5, 11, 16]) * 2.0 * r * (1.0 - 0.002) + r).tolist()
    out, cross = {}, {}
    for threads in (1, 2, 3):
        s = lattice_bed(threads, skin=2e-7)
        s.set_planes(layers)
        s.advance_steps(240, multirate=False)
        assert s.stats()["rebuilds"] >= 4
        out[threads] = by_id(s)
        cross[threads] = s.crossings()
    core_common.set_threads(DEFAULT_THREADS)
    assert len(cross[1]["time"]) > 100
    for key in (2, 3):
        for k, a in out[1].items():
            assert np.array_equal(a, out[key][k]), (key, k)
        for k, a in cross[1].items():
            assert np.array_equal(a, cross[key][k]), (key, k)
