# SPDX-License-Identifier: GPL-3.0-or-later
"""The steady gas start of a coupled run: the gas state without powder that the coupled run
starts from (:func:`powderstream.cfd.steady_start`: two flow-through times on a coarser grid,
mapped and projected onto the case grid, one more there; ``cfd.steady_start_coarsening``).

It is cached in the output folder as ``gas_steady.npz`` with a fingerprint of the case sections it
depends on, so a rerun of the same nozzle and grid (``--force`` keeps the file) loads it; a saved
state can also be given (``powderstream run --steady-state FILE``).
"""

from __future__ import annotations

import hashlib
import json
import logging
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import CaseError

__all__ = ["GAS_CACHE", "gas_fingerprint", "start_gas"]

log = logging.getLogger("powderstream.simulation")

#: file name of the cached steady gas state inside the output folder
GAS_CACHE = "gas_steady.npz"


def gas_fingerprint(case: Any) -> str:
    """Hash of every case section the steady gas state depends on."""
    d = case.model_dump(mode="json")
    keep = {k: d.get(k) for k in ("gas", "nozzle", "domain", "cfd", "head")}
    from ..nozzle.stl import file_hash, without_mesh_fields

    if case.nozzle.kind == "stl":  # the mesh file's content, not only its name
        keep["body_sha256"] = file_hash(case.nozzle.body)
    else:  # the parametric kinds' fingerprints stay those of the earlier versions
        without_mesh_fields(keep["nozzle"])
    return hashlib.sha256(json.dumps(keep, sort_keys=True).encode()).hexdigest()[:16]


def start_gas(sim: Any, steady_state: str | Path | None = None) -> dict[str, Any]:
    """Load or compute the steady gas state of ``sim``'s case into its gas solver and cache it in
    the output folder; returns the record of the start (for ``summary.json``). The coupled clock
    starts at 0 with the powder.

    Ctrl-C or SIGTERM while it is computed stops it after the current PISO step: the state of the
    stage it is in (coarse grid, case grid) is written as the run's checkpoint (stage
    "gas_start") and KeyboardInterrupt raised; ``sim.gas_resume`` (set by the resume of such a
    checkpoint) continues it."""
    case, flow = sim.case, sim.scene.flow
    fp = gas_fingerprint(case)
    cache = sim.output_dir / GAS_CACHE
    resume = getattr(sim, "gas_resume", None)
    if resume is not None:
        info = _compute(sim, cache, fp, resume=resume)
        flow.time = 0.0
        flow.clear_body_force()
        return info
    src = Path(steady_state) if steady_state else (cache if cache.is_file() else None)
    d = None
    if src is not None:
        d = np.load(src, allow_pickle=False)
        if "fingerprint" in d and str(d["fingerprint"]) != fp:
            if steady_state:
                raise CaseError("steady_state", str(src),
                                "was computed for different gas/nozzle/domain/cfd settings than this case")
            log.info("cached steady gas state %s is for other gas settings: recomputing", src)
            d = None
    if d is not None:
        flow.load_fields(d)
        info = {"source": str(src), "steps": int(d["steady_steps"]) if "steady_steps" in d else None,
                "converged": bool(d["steady_converged"]) if "steady_converged" in d else None}
        if "steady_info" in d:  # the record of the start that computed it (grid sequencing, times)
            info["computed"] = json.loads(str(d["steady_info"]))
    else:
        info = _compute(sim, cache, fp)
    flow.time = 0.0
    flow.clear_body_force()
    return info


def _compute(sim: Any, cache: Path, fp: str, resume: tuple[dict, Any] | None = None) -> dict[str, Any]:
    from ..cfd.steady import sequencing_factor, steady_start
    from .signals import DeferredStop

    case, flow, cfd = sim.case, sim.scene.flow, sim.case.cfd
    bound = flow.steady_max_time
    f = sequencing_factor(case, getattr(flow, "nozzle", None))
    log.info("steady gas start: %s; it ends when the change per step falls below cfd.steady_tolerance = "
             "%.3g or at the time bound of %.4g ms of gas (the usual end for a laminar jet, which stays "
             "unsteady), at most %d PISO steps per grid", f"grid sequencing {f:.3g}x, then the case grid "
             f"({flow.grid.cells} cells)" if f > 1.0 else f"on the case grid ({flow.grid.cells} cells)",
             cfd.steady_tolerance, (bound or 0.0) * 1e3, cfd.steady_max_steps)
    bar = [None]
    gas_t = [0.0]
    origin = [0.0]  # [s] the gas time at which the running stage began
    if resume is not None:  # the gas time the stopped start had reached [s]
        gas_t[0] = float(resume[1]["time"])
        log.info("steady gas start: continuing the %s stage at step %d, %.4g ms of gas",
                 resume[0]["stage"], resume[0]["steps"], gas_t[0] * 1e3)
    stages = ["coarse grid", "case grid"] if f > 1.0 else ["case grid"]

    def on_stage(name: str, t_stage: float, cells: int) -> None:
        # one bar per stage: a coarse millisecond is about f^4 cheaper, one ETA would mislead
        first = bar[0] is None
        if bar[0] is not None:
            bar[0].close()
            bar[0] = None
        origin[0] = float(resume[0]["start_time"]) if first and resume is not None else gas_t[0]
        if sim.show_progress and t_stage:
            from tqdm import tqdm

            k = stages.index(name) + 1 if name in stages else 1
            bar[0] = tqdm(total=round(t_stage * 1e3, 4), initial=round(min(gas_t[0] - origin[0], t_stage) * 1e3, 4),
                          unit="ms", desc=f"gas start {k}/{len(stages)}, {name} ({cells:,} cells)",
                          bar_format="{l_bar}{bar}| {n:.3f}/{total:.3f} ms of gas [{elapsed}<{remaining}{postfix}]",
                          dynamic_ncols=True)

    def report(n, step_info):
        gas_t[0] += step_info.dt
        sim.thread_policy.update()
        b = bar[0]
        if b is not None and n % 5 == 0:
            b.n = round(min(gas_t[0] - origin[0], b.total * 1e-3) * 1e3, 4)
            b.set_postfix_str(f"change/step {step_info.change:.1e} (ends below {cfd.steady_tolerance:.0e} "
                              f"or at the bound)", refresh=False)
            b.refresh()
        if n % 100 == 0:
            log.info("steady gas start: step %d, %.4g ms of gas, change %.3g", n, gas_t[0] * 1e3,
                     step_info.change)

    try:
        # the first Ctrl-C / SIGTERM ends the current PISO step (a consistent state to save)
        with DeferredStop() as stop:
            _, res = steady_start(case, None, report, solver=flow, stop=lambda: stop.requested, resume=resume,
                                  on_stage=on_stage)
    finally:
        if bar[0] is not None:
            bar[0].close()
    if res.reason == "stopped":
        partial = flow.steady_partial
        sim.checkpoint_gas_start(partial.meta(), partial.solver.state())
        log.error("steady gas start stopped in its %s stage at step %d (%.4g ms of gas); its state is "
                  "in the checkpoint", partial.stage, partial.steps, partial.solver.time * 1e3)
        raise KeyboardInterrupt
    if not res.converged:  # steady_start has said why (one warning)
        log.info("steady gas start: the coupled run starts from the state after %d steps on the case grid",
                 res.steps)
    info = {"source": "computed", "steps": res.steps, "converged": res.converged,
            "change": res.change, "reason": res.reason, "gas_time": res.time}
    seq = getattr(flow, "steady_sequence", None)
    if seq is not None:
        info["grid_sequencing"] = seq
    np.savez(cache, fingerprint=np.array(fp), steady_steps=np.array(res.steps),
             steady_converged=np.array(res.converged), steady_info=np.array(json.dumps(info)),
             **flow.state())
    return info
