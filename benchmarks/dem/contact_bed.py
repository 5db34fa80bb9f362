# SPDX-License-Identifier: GPL-3.0-or-later
"""Contact-rich DEM throughput against LAMMPS: a dense bed of steel spheres.

The dilute peer scenario (peers_throughput.py) has no contact at all; this one is a dense bed
(solid fraction 0.55, about 2.5 contacts per particle throughout) in which every step evaluates
the Hertz-Mindlin law with Coulomb friction and normal damping for every contact.

Bed: N spheres of one diameter (default 50,000 x 75 um, 7800 kg/m^3, E = 200 GPa, nu = 0.3,
friction 0.4, restitution 0.5), packed once (random positions in a cube, overlaps relaxed by
Jacobi projection until the largest is < 1 % of r), the radii changed by the factor (1 + eps)
that leaves 3.7 contacts per particle, then settled in our code for SETTLE steps from rest in
the open box (floor and four side walls, the cube's faces) under a load GRAVITY = 1e5 m/s^2
(1e4 g: with real stiffness a bed under 1 g needs milliseconds, 1e6 steps, to settle; under
this load it compacts within microseconds and keeps its contacts). Packing and settled state
are cached under --work. A free block without walls was tried first: below jamming nothing
holds its contacts, and it fell apart into a granular gas (0.1 contacts per particle).
Both codes then run the same number of steps of the same step from the same state, 1 and 2
threads (LAMMPS: 1 and 2 MPI ranks), and the end states are compared: kinetic energy
(translation + rotation), mean overlap and contacts per particle, computed by the same function
from both codes' final positions. The contact history (tangential springs) starts empty in both.

Damping mapped to the same force: ours f_d = gamma sqrt(m* S_n) v_n with S_n = 2 E* a,
a = sqrt(R* delta) and gamma(e) from our restitution integral (cpp/dem/contact_laws.hpp);
LAMMPS `damping tsuji` is f_d = alpha sqrt(m* k_n) v_n with k_n = 4/3 E* a and alpha(e') its
Tsuji polynomial of the given e'. The same force needs alpha = gamma sqrt(3/2), so the deck is
given the e' whose polynomial value is that alpha (bisection). Tangential: LAMMPS
`mindlin/force` (the incremental spring on the force, k_t = 8 G* a, as ours) with zero tangential
damping (ours has none); `limit_damping` (no attraction, as ours). Walls: see E_WALL.

    .venv/bin/python benchmarks/dem/contact_bed.py [--n 50000] [--steps 2000]
        [--baseline-python PATH]   # also time another build's interpreter (same sitting)
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from _common import HERE, git_rev, write

PEERS = HERE.parent / "peers"
DECK = PEERS / "lammps_contact_bed.in"
RHO, E, NU, MU, REST = 7800.0, 200e9, 0.3, 0.4, 0.5
PHI = 0.55  # solid fraction of the packing (the projection stalls above ~0.57)
DT = 2e-9  # [s] 0.27 of the P-wave estimate r sqrt(rho/E) for r = 37.5 um
SKIN = 3.75e-6  # [m] neighbour skin, both codes (5 % of the diameter)
FLIGHT = 1e-6  # [s] our global mode's interval (500 steps)
GRAVITY = 1e5  # [m/s^2] the bed's load (1e4 g: it settles within microseconds, see bed)
SETTLE = 10000  # steps of settling in our code before the benchmark state is taken
# LAMMPS's fix wall/gran turns E, nu into the Hertz modulus E/(2(1-nu)), ours into
# 1/((1-nu^2)/E + (1-nu_w^2)/E_w): a wall of nu_w = nu and E_w = E(1+nu)/(1-nu) gives the same
# normal force (checked on a single impact: both rebound at 0.5001 of 1 m/s). The walls are
# frictionless in both codes: their tangential stiffnesses (ours from E_w) could not match too.
E_WALL = E * (1 + NU) / (1 - NU)


def pack(n: int, r: float, phi: float, seed: int, tol: float = 1e-2, iters: int = 3000) -> np.ndarray:
    """Random packing of n spheres of radius r at solid fraction phi in a cube: random centres,
    then Jacobi projection (every overlapping pair pushed apart by 0.45 of its overlap at each
    end, the cube walls as hard limits) with the radius grown from 0.7 r to r over the first 50
    sweeps, until the largest overlap is below tol r. Near jamming the projection converges
    slowly; the residual overlaps are the bed's initial contacts (see bed)."""
    from scipy.spatial import cKDTree

    L = (n * 4.0 / 3.0 * math.pi * r**3 / phi) ** (1.0 / 3.0)
    rng = np.random.default_rng(seed)
    x = rng.uniform(r, L - r, (n, 3))
    for it in range(iters):
        rc = r * min(1.0, 0.7 + 0.3 * it / 50)
        pairs = cKDTree(x).query_pairs(2.0 * rc, output_type="ndarray")
        i, j = pairs[:, 0], pairs[:, 1]
        d = x[j] - x[i]
        dist = np.sqrt(np.einsum("ij,ij->i", d, d))
        ov = 2.0 * rc - dist
        if rc == r and ov.max() < tol * r:
            break
        u = (0.45 * ov / dist)[:, None] * d
        for c in range(3):
            x[:, c] += np.bincount(j, u[:, c], n) - np.bincount(i, u[:, c], n)
        np.clip(x, r, L - r, out=x)
    return x


def bed(n: int, d: float, seed: int, work: Path, contacts: float) -> dict:
    r = 0.5 * d
    cache = work / f"contact_bed_pack_{n}_{seed}.npy"
    if cache.exists():
        x = np.load(cache)
    else:
        t = time.perf_counter()
        x = pack(n, r, PHI, seed)
        print(f"packed {n} spheres in {time.perf_counter() - t:.0f} s", flush=True)
        work.mkdir(parents=True, exist_ok=True)
        np.save(cache, x)
    from scipy.spatial import cKDTree

    # the radius change (1 + eps) that leaves `contacts` contacts per particle at the start
    pairs = cKDTree(x).query_pairs(2.2 * r, output_type="ndarray")
    dist = np.sort(np.linalg.norm(x[pairs[:, 1]] - x[pairs[:, 0]], axis=1))
    k = min(len(dist) - 1, int(contacts * n / 2))
    eps = dist[k] / (2 * r) - 1.0
    rr = np.full(n, r * (1 + eps))
    L = float(x.max() + r)  # [m] side of the box (the packing's cube)
    settled = work / f"contact_bed_settled_{n}_{seed}_{SETTLE}.npz"
    if not settled.exists():
        # Settle in our code: the packing (at rest) falls into the open box under GRAVITY; after
        # SETTLE steps it is a compacting bed (about three contacts per particle, every particle
        # moving) - the state both codes start from.
        t = time.perf_counter()
        s = make_system(x, np.zeros_like(x), np.zeros_like(x), rr, L)
        s.advance_steps(SETTLE, multirate=False)
        order = np.argsort(s.ids())
        np.savez(settled, x=s.positions()[order], v=s.velocities()[order], w=s.angular_velocities()[order])
        print(f"settled {n} spheres over {SETTLE} steps in {time.perf_counter() - t:.0f} s", flush=True)
    st = np.load(settled)
    return {"x": st["x"], "v": st["v"], "w": st["w"], "r": rr, "eps": eps, "L": L}


def make_system(x, v, w, r, L):
    """Our system of the benchmark: the bed, gravity, the floor and four side walls."""
    from powderstream.dem import Material, System, WallMaterial

    s = System("hertz_mindlin", gravity=(0, 0, -GRAVITY), dt=DT, flight_step=FLIGHT, skin=SKIN)
    s.add_material(Material(RHO, E, NU, MU, REST))
    s.add_spheres(x, radii=r, velocities=v, angular_velocities=w)
    wm = WallMaterial(youngs_modulus=E_WALL, poisson_ratio=NU, friction=0.0, restitution=REST)
    for name, p, nrm in [("floor", (0, 0, 0), (0, 0, 1)), ("x0", (0, 0, 0), (1, 0, 0)),
                         ("x1", (L, 0, 0), (-1, 0, 0)), ("y0", (0, 0, 0), (0, 1, 0)),
                         ("y1", (0, L, 0), (0, -1, 0))]:
        s.add_plane(p, nrm, name=name, material=wm)
    return s




def end_state(x: np.ndarray, v: np.ndarray, w: np.ndarray, r: np.ndarray) -> dict:
    from scipy.spatial import cKDTree

    m = RHO * 4.0 / 3.0 * math.pi * r**3
    ke = 0.5 * float(np.sum(m * np.einsum("ij,ij->i", v, v)))
    ke += 0.5 * float(np.sum(0.4 * m * r**2 * np.einsum("ij,ij->i", w, w)))
    pairs = cKDTree(x).query_pairs(2.0 * r.max(), output_type="ndarray")
    dist = np.linalg.norm(x[pairs[:, 1]] - x[pairs[:, 0]], axis=1)
    ov = r[pairs[:, 0]] + r[pairs[:, 1]] - dist
    ov = ov[ov > 0]
    return {"kinetic_energy_J": ke, "mean_overlap_m": float(ov.mean()) if len(ov) else 0.0,
            "contacts_per_particle": 2.0 * len(ov) / len(x)}


# --- ours -------------------------------------------------------------------------------------

def worker(args) -> None:
    """One timed run of powderstream in this interpreter (its build), printed as JSON."""
    from powderstream._core import _common as core_common

    st = np.load(args.state)
    core_common.set_threads(args.threads)
    s = make_system(st["x"], st["v"], st["w"], st["r"], float(st["L"]))
    # the first step carries the set-up (material tables: the damping of each restitution by
    # bisection over an integrated impact; the first list): untimed, as LAMMPS's set-up
    s.advance_steps(1, multirate=False)
    c0, t0 = time.process_time(), time.perf_counter()
    s.advance_steps(args.steps - 1, multirate=False)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    order = np.argsort(s.ids())
    out = Path(args.state).with_name(f"ours_end_{args.tag}_{args.threads}.npz")
    np.savez(out, x=s.positions()[order], v=s.velocities()[order], w=s.angular_velocities()[order],
             r=s.radii()[order])
    st_ = s.stats()
    print(json.dumps({"particle_steps_per_s": s.n * (args.steps - 1) / wall, "wall_s": wall, "cpu_s": cpu,
                      "threads": args.threads, "rebuilds": st_["rebuilds"], "end": str(out)}))


def ours(state: Path, steps: int, threads: int, tag: str, python: str | None, spin: int = 0,
         env_extra: dict | None = None) -> dict:
    env = {**os.environ, **(env_extra or {})}
    if spin:  # a user's spin count instead of the package's default
        env.pop("OMP_WAIT_POLICY", None)
        env["GOMP_SPINCOUNT"] = str(spin)
    cmd = [python or sys.executable, str(Path(__file__).resolve()), "--worker", "--state", str(state),
           "--steps", str(steps), "--threads", str(threads), "--tag", tag]
    out = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=1800, cwd=HERE)
    if out.returncode:
        return {"error": out.stderr[-1500:]}
    res = json.loads(out.stdout.strip().splitlines()[-1])
    e = np.load(res["end"])
    res["end_state"] = end_state(e["x"], e["v"], e["w"], e["r"])
    return res


# --- LAMMPS -----------------------------------------------------------------------------------

def tsuji_alpha(e: float) -> float:
    """LAMMPS's `damping tsuji` coefficient of a restitution e (its documented polynomial)."""
    c = [1.2728, -4.2783, 11.087, -22.348, 27.467, -18.022, 4.8218]
    return sum(ck * e**k for k, ck in enumerate(c))


def lammps_restitution() -> tuple[float, float, float]:
    """(gamma ours, alpha needed, e' for the deck): the e' that gives LAMMPS our damping force."""
    from powderstream._core import _dem

    gamma = _dem.hertz_damping_for_restitution(REST)
    alpha = gamma * math.sqrt(1.5)
    lo, hi = 0.0, 1.0  # alpha(e') decreases from 1.27 at 0 to ~0 at 1
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if tsuji_alpha(mid) > alpha else (lo, mid)
    return gamma, alpha, 0.5 * (lo + hi)


def write_data(path: Path, b: dict) -> None:
    x, v, w, r = b["x"], b["v"], b["w"], b["r"]
    lo, hi = (x.min(axis=0) - 0.5e-3).tolist(), (x.max(axis=0) + 0.5e-3).tolist()
    x, v, w, r = x.tolist(), v.tolist(), w.tolist(), r.tolist()  # Python floats: repr is the shortest exact form
    with open(path, "w") as f:
        f.write(f"contact bed\n\n{len(x)} atoms\n1 atom types\n\n")
        for c, ax in enumerate("xyz"):
            f.write(f"{lo[c]!r} {hi[c]!r} {ax}lo {ax}hi\n")
        f.write("\nAtoms # sphere\n\n")
        for k in range(len(x)):
            f.write(f"{k + 1} 1 {2 * r[k]!r} {RHO!r} {x[k][0]!r} {x[k][1]!r} {x[k][2]!r}\n")
        f.write("\nVelocities\n\n")
        for k in range(len(x)):
            f.write(f"{k + 1} {v[k][0]!r} {v[k][1]!r} {v[k][2]!r} {w[k][0]!r} {w[k][1]!r} {w[k][2]!r}\n")


def lammps(data: Path, steps: int, ranks: int, e_deck: float, L: float) -> dict | None:
    exe = shutil.which("lmp")
    if not exe:
        return None
    dump = data.with_name(f"lammps_end_{ranks}.dump")
    cmd = [exe, "-in", str(DECK), "-var", "nsteps", str(steps), "-var", "data", str(data),
           "-var", "out", str(dump), "-var", "edamp", repr(e_deck), "-var", "skin", repr(SKIN),
           "-var", "dt", repr(DT), "-var", "side", repr(L), "-var", "g", repr(GRAVITY), "-log", "none"]
    if ranks > 1:
        cmd = ["mpirun", "--allow-run-as-root", "--oversubscribe", "-np", str(ranks)] + cmd
    c0 = os.times()
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=3600, cwd=data.parent)
    c1 = os.times()
    m = re.search(r"Loop time of ([\d.e+-]+) on (\d+) procs for (\d+) steps with (\d+) atoms", out.stdout)
    if not m:
        return {"error": out.stdout[-1500:] + out.stderr[-1500:]}
    t, nat = float(m.group(1)), int(m.group(4))
    res = {"particle_steps_per_s": nat * steps / t, "wall_s": t, "ranks": ranks,
           "cpu_s_whole_process": (c1.children_user + c1.children_system) - (c0.children_user + c0.children_system)}
    pct = re.search(r"([\d.]+)% CPU use with", out.stdout)  # loop CPU over loop wall, per rank
    if pct:
        res["cpu_s"] = t * ranks * float(pct.group(1)) / 100.0
    nb = re.search(r"Neighbor list builds = (\d+)", out.stdout)
    res["neighbour_builds"] = int(nb.group(1)) if nb else None
    a = np.loadtxt(dump, skiprows=9)
    a = a[np.argsort(a[:, 0])]
    res["end_state"] = end_state(a[:, 2:5], a[:, 5:8], a[:, 8:11], a[:, 1])
    return res


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=50000)
    ap.add_argument("--d", type=float, default=75e-6)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--contacts", type=float, default=3.7, help="contacts per particle at the start")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--work", type=Path, default=Path("/tmp/powderstream_contact_bed"))
    ap.add_argument("--baseline-python", default=None,
                    help="interpreter of another powderstream build, timed in the same sitting")
    ap.add_argument("--no-lammps", action="store_true")
    ap.add_argument("--tag", default="")
    ap.add_argument("--rounds", type=int, default=3,
                    help="rounds of every run, interleaved (ours, baseline, LAMMPS on 1 thread, then on 2); "
                         "each run's best round counts (a shared machine only ever slows a run down)")
    ap.add_argument("--spin", type=int, default=0,
                    help="also time our build on 2 threads with GOMP_SPINCOUNT=SPIN (run ours_spin_2)")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--state", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--threads", type=int, default=1, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        worker(args)
        return
    import powderstream._core  # noqa: F401  (sets this build's OpenMP wait default: every worker inherits it)

    args.work.mkdir(parents=True, exist_ok=True)
    b = bed(args.n, args.d, args.seed, args.work, args.contacts)
    state = args.work / "contact_bed_state.npz"
    np.savez(state, x=b["x"], v=b["v"], w=b["w"], r=b["r"], L=b["L"])
    start = end_state(b["x"], b["v"], b["w"], b["r"])
    gamma, alpha, e_deck = lammps_restitution()
    res: dict = {"setup": {"n": args.n, "d_m": args.d, "steps": args.steps, "dt_s": DT, "skin_m": SKIN,
                           "radius_enlargement_eps": b["eps"], "gravity_m_s2": GRAVITY, "settle_steps": SETTLE,
                           "box_side_m": b["L"], "wall_youngs_ours_Pa": E_WALL, "solid_fraction": PHI,
                           "gamma_ours": gamma, "tsuji_alpha": alpha, "lammps_restitution_input": e_deck,
                           "start": start, "omp_wait": {k: os.environ.get(k, "(not set)")
                                                        for k in ("OMP_WAIT_POLICY", "GOMP_SPINCOUNT")}}}
    runs = [("ours", None)] + ([("baseline", args.baseline_python)] if args.baseline_python else [])
    data = args.work / "contact_bed.data"
    if not args.no_lammps:
        write_data(data, b)
    rounds: dict = {}
    for rnd in range(args.rounds):
        for th in (1, 2):
            for tag, pp in runs:
                rounds.setdefault(f"{tag}_{th}", []).append(ours(state, args.steps, th, tag, pp))
                print(rnd, tag, th, rounds[f"{tag}_{th}"][-1], flush=True)
            if th == 2 and args.spin:
                rounds.setdefault("ours_spin_2", []).append(ours(state, args.steps, th, "spin", None, args.spin))
                print(rnd, "ours spin", th, rounds["ours_spin_2"][-1], flush=True)
            if not args.no_lammps:
                rounds.setdefault(f"lammps_{th}", []).append(lammps(data, args.steps, th, e_deck, b["L"]))
                print(rnd, "lammps", th, rounds[f"lammps_{th}"][-1], flush=True)
    for k, rs in rounds.items():
        ok = [r for r in rs if isinstance(r, dict)]
        res[k] = max(ok, key=lambda r: r["particle_steps_per_s"]) if ok else None
    res["rounds"] = {k: [r.get("particle_steps_per_s") if isinstance(r, dict) else None for r in rs]
                     for k, rs in rounds.items()}

    def rate(k):
        v = res.get(k)
        return v.get("particle_steps_per_s") if isinstance(v, dict) else None

    def cpu_rate(k):  # particle-steps per CPU second (all threads / ranks together)
        v = res.get(k)
        if isinstance(v, dict) and v.get("cpu_s"):
            return v["particle_steps_per_s"] * v["wall_s"] / v["cpu_s"]
        return None

    def round_ratio(a, bb):  # the median over the rounds of a round's a / b (the drift of the
        # shared host's speed between rounds cancels)
        rr = [x / y for x, y in zip(res["rounds"].get(a) or [], res["rounds"].get(bb) or []) if x and y]
        return statistics.median(rr) if rr else None

    ratios, round_ratios = {}, {}
    for a, bb in [("ours_1", "lammps_1"), ("ours_2", "lammps_2"), ("ours_2", "ours_1"),
                  ("lammps_2", "lammps_1"), ("ours_1", "baseline_1"), ("ours_2", "baseline_2"),
                  ("baseline_2", "baseline_1"), ("baseline_1", "lammps_1"), ("ours_spin_2", "ours_1"),
                  ("ours_spin_2", "ours_2")]:
        if rate(a) and rate(bb):
            ratios[f"{a}/{bb}"] = rate(a) / rate(bb)
            round_ratios[f"{a}/{bb}"] = round_ratio(a, bb)
    res["round_ratios"] = round_ratios
    cpu_ratios = {}
    for a, bb in [("ours_1", "lammps_1"), ("ours_1", "baseline_1"), ("baseline_1", "lammps_1")]:
        if cpu_rate(a) and cpu_rate(bb):
            cpu_ratios[f"{a}/{bb}"] = cpu_rate(a) / cpu_rate(bb)
    res["cpu_ratios"] = cpu_ratios
    agree = {}
    for a, bb in [("ours_1", "lammps_1"), ("ours_2", "lammps_2"), ("ours_2", "ours_1"), ("ours_spin_2", "ours_1")]:
        ea, eb = (res.get(a) or {}).get("end_state"), (res.get(bb) or {}).get("end_state")
        if ea and eb:
            agree[f"{a} vs {bb}"] = {q: ea[q] / eb[q] - 1.0 for q in ("kinetic_energy_J", "mean_overlap_m",
                                                                       "contacts_per_particle")}
    res["ratios"], res["end_state_relative_difference"] = ratios, agree
    from powderstream.simulation.provenance import cpu_simd_flags

    simd = " ".join(cpu_simd_flags()) or "?"
    from powderstream._core import _common as core_common
    build = f"{core_common.compiler()}, git {git_rev()}"
    lines = [f"Bed: {args.n} spheres of {args.d * 1e6:.0f} um, solid fraction {PHI}, radius x (1 + {b['eps']:.3g}), "
             f"{args.steps} steps of {DT:g} s, skin {SKIN:g} m; at the start {start['contacts_per_particle']:.2f} "
             f"contacts per particle, mean overlap {start['mean_overlap_m']:.3g} m. "
             + ", ".join(f"{k}={v}" for k, v in res["setup"]["omp_wait"].items())
             + f". LAMMPS restitution input {e_deck:.4f} (alpha {alpha:.4f} = "
             f"gamma {gamma:.4f} x sqrt(3/2)).", "",
             f"Build: {build}; CPU SIMD flags: {simd}.", "",
             "| run | particle-steps/s (wall) | per CPU second | wall [s] | CPU [s] | KE end [J] | mean overlap end [m] | contacts/particle end |",
             "|---|---|---|---|---|---|---|---|"]
    for k, v in res.items():
        if k in ("setup", "ratios", "round_ratios", "cpu_ratios", "end_state_relative_difference", "rounds") \
                or not isinstance(v, dict):
            continue
        if "error" in v:
            lines.append(f"| {k} | error | | | | | | |")
            continue
        es = v["end_state"]
        cpu = v.get("cpu_s", v.get("cpu_s_whole_process"))
        lines.append(f"| {k} | {v['particle_steps_per_s']:.3g} | {cpu_rate(k) or 0:.3g} | {v['wall_s']:.2f} | {cpu:.2f} | "
                     f"{es['kinetic_energy_J']:.5g} | {es['mean_overlap_m']:.5g} | {es['contacts_per_particle']:.3f} |")
    lines += ["", f"Each run's best of {args.rounds} interleaved rounds (particle-steps/s of every round: "
              + "; ".join(f"{k} " + ", ".join(f"{x:.3g}" if x else "-" for x in xs) for k, xs in res["rounds"].items())
              + f"). Load average at the end: {tuple(round(x, 2) for x in os.getloadavg())}."]
    lines += ["", "| ratio (particle-steps/s) | best / best | median of the rounds' ratios |", "|---|---|---|"]
    lines += [f"| {k} | {v:.2f} | {round_ratios[k]:.2f} |" for k, v in ratios.items()]
    lines += ["", "| ratio (particle-steps per CPU second, one thread) | value |", "|---|---|"]
    lines += [f"| {k} | {v:.2f} |" for k, v in cpu_ratios.items()]
    lines += ["", "| end state, relative difference | kinetic energy | mean overlap | contacts/particle |",
              "|---|---|---|---|"]
    lines += [f"| {k} | {v['kinetic_energy_J']:+.2%} | {v['mean_overlap_m']:+.2%} | {v['contacts_per_particle']:+.2%} |"
              for k, v in agree.items()]
    lines += ["", "Goals: ours_1/lammps_1 >= 3, ours_2/ours_1 >= 1.8, end states within 2 %. "
              "Our CPU time is the worker's process time of the timed advance; LAMMPS's is its loop time "
              "times its reported CPU use. On a loaded machine (load average above > cores) the wall "
              "rates and the thread speed-ups say little; the per-CPU-second rates of one thread are the "
              "figures to compare there."]
    write("contact_bed" + (f"_{args.tag}" if args.tag else ""), res, "\n".join(lines))


if __name__ == "__main__":
    main()
