# SPDX-License-Identifier: GPL-3.0-or-later
"""The default generic three-jet nozzle: run it and print the figures a DED engineer looks at first.

    python examples/default_three_jet/run.py [--smoke] [--output DIR] [--mode four_way]

``--smoke`` (or ``POWDERSTREAM_SMOKE=1``) runs a tiny end time without the steady gas start: it
checks that everything runs, the figures are then mostly empty (no particle has reached the planes).
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

import powderstream as ps
from powderstream.simulation import run_case

HERE = Path(__file__).resolve().parent


def smoke_settings(case: ps.Case) -> None:
    """A few gas steps instead of the full run (used by CI, tests/test_examples.py)."""
    case.run.end_time = "0.05 ms"
    case.cfd.steady_max_steps = 0  # no steady gas start: the gas starts from rest
    case.outputs.figures = False
    case.run.threads = 1  # CI machines are small and shared: one thread avoids OpenMP oversubscription


def value(q) -> str:
    """'12.3 mm' from a summary quantity {"value": v, "unit": u} (v may be null)."""
    v = q["value"]
    return "not measured" if v is None else f"{v:.4g} {q['unit']}"


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--smoke", action="store_true", default=os.environ.get("POWDERSTREAM_SMOKE") == "1",
                    help="tiny end time (CI smoke run)")
    ap.add_argument("--output", type=Path, default=HERE / "out", help="results folder")
    ap.add_argument("--mode", choices=["ballistic", "one_way", "two_way", "four_way"], default=None,
                    help="override coupling.mode of case.toml (ballistic there; see README.md)")
    args = ap.parse_args(argv)

    case = ps.Case.load(HERE / "case.toml")
    if args.mode is not None:
        case.coupling.mode = args.mode
    if args.smoke:
        smoke_settings(case)
    print(ps.regime(case))  # the regime analysis of `powderstream check`
    s = run_case(case, args.output, force=True)

    print(f"\nresults in {args.output}")
    mb = s["mass_balance"]
    print(f"particles injected {mb['injected']}, in flight {mb['in_flight']}, "
          f"left {sum(mb['removed'].values())} (balance exact: {mb['exact']})")
    print(f"collision fraction {s['collisions']['collision_fraction']}")
    if "coupling" in s:
        print(f"median particle Reynolds number {value(s['coupling']['re_p_percentiles']['p50'])}")
    if "stream" in s:
        f = s["stream"]["focus"]["d4sigma"]
        m = s["stream"]["analytical_model"]["focus"]
        print(f"focus (D4sigma): standoff {value(f['standoff'])}, diameter {value(f['diameter'])}")
        print(f"Gaussian model:  standoff {value(m['standoff'])}, diameter {value(m['diameter'])}")
    (args.output / "example.json").write_text(json.dumps({"smoke": args.smoke}))
    return s


if __name__ == "__main__":
    main()
