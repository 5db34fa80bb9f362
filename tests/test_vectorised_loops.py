# SPDX-License-Identifier: GPL-3.0-or-later
"""Every loop of the gas solver and of the DEM's time integration that the sources mark
`#pragma omp simd` (with the fixed-order sums of cpp/cfd/lanes.hpp, in every source that inlines
them), the DEM's batched contact pass and the coupling's drag, exchange and deposit passes is
vectorised on the avx2 and avx512 paths and on aarch64 (NEON), in every compiled
version of it, by GCC's vectoriser dump (benchmarks/build/vector_loops.py: cpp/cfd/flow.cpp,
poisson.cpp, scalar_transport.cpp, cpp/dem/stepping.cpp, multirate.cpp, forces.cpp and
cpp/coupling/exchange.hpp compiled with the product's flags per target), but the loops the
script lists as known to stay scalar on a path (KNOWN_SCALAR, with the reason). A loop that falls
back to scalar code gives the same bits, so the bit-identity tests cannot see it; this one fails
instead, naming the loop and the path. aarch64 needs the cross compiler (aarch64-linux-gnu-g++,
which .ci/run installs) and is skipped without it; the x86 targets need an x86-64 g++. The x86
baseline path (SSE2) keeps plain selects by design and is not asserted (the record shows it:
benchmarks/build/results/vector_loops.md)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("vector_loops", ROOT / "benchmarks/build/vector_loops.py")
vector_loops = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(vector_loops)

ASSERTED = ["avx2", "avx512", "aarch64"]


@pytest.fixture(scope="module")
def widths():
    targets = [t for t in ASSERTED if vector_loops.available(t)]
    return targets, vector_loops.loop_widths(targets)


@pytest.mark.parametrize("target", ASSERTED)
def test_every_marked_loop_is_vectorised(target, widths):
    targets, rows = widths
    if target not in targets:
        pytest.skip(f"no compiler for {target} here ({vector_loops.TARGETS[target][0]})")
    # the loops were found: 30 in the gas solver's sources (two of them on avx2 only, one on the other
    # paths only) and 1 in its lanes.hpp, 5 in the DEM, 7 in the coupling
    assert len(rows) >= 41
    # (a loop that an `#if` on the instruction set leaves out of this path is not there to check)
    scalar = [f"{Path(r['source']).name}:{r['line']} ({r['function']}: {r['loop']})"
              for r in rows if r["bytes"][target] == 0 and target not in r["known_scalar"]
              and target in r["compiled_on"]]
    assert not scalar, f"scalar on {target}: " + "; ".join(scalar)
    # and a loop listed as compiled on other paths only (PATH_ONLY) is indeed absent from this one
    stale = [f"{Path(r['source']).name}:{r['line']} ({r['function']})"
             for r in rows if target not in r["compiled_on"] and r["reported"][target]]
    assert not stale, f"compiled on {target}, though PATH_ONLY leaves it out: " + "; ".join(stale)
    # and every compiled version of it (a template, a generic lambda, a clone GCC made)
    partly = [f"{Path(r['source']).name}:{r['line']} ({r['function']}): {r['scalar_version'][target]}"
              for r in rows if r["scalar_version"][target]]
    assert not partly, f"a version scalar on {target}: " + "; ".join(partly)
    # the vector width is the path's: 32 bytes on avx2, 64 on avx512 (GCC may prefer 32 for a few
    # loops there), 16 on NEON
    widest = max(r["bytes"][target] for r in rows)
    assert widest == {"avx2": 32, "avx512": 64, "aarch64": 16}[target]


def test_a_scalar_loop_is_reported(tmp_path, monkeypatch):
    """The check itself: a marked loop with a branch on a value computed only for it (the form that
    kept the momentum sweep scalar at 256 bits) is reported scalar on avx2, with and without a
    reduction (whose lowering adds small vectorised loops over its per-lane values at the loop's
    own line: they must not count as the loop); the clean loops beside them are vectorised."""
    if not vector_loops.available("avx2"):
        pytest.skip("no x86-64 g++ here")
    src = tmp_path / "cpp" / "probe.cpp"
    src.parent.mkdir()
    src.write_text(
        "#include <cmath>\n"
        "double probe(double* __restrict y, const double* __restrict x, int n) {\n"
        "#pragma omp simd\n"
        "  for (int i = 0; i < n; ++i) {\n"
        "    const double q = std::sqrt(x[i]) / x[i];\n"
        "    if (x[i] > 0.0) y[i] = q; else y[i] = 0.0;\n"
        "  }\n"
        "#pragma omp simd\n"
        "  for (int i = 0; i < n; ++i) y[i] += 2.0 * x[i];\n"
        "  double s = 0.0, m = 0.0;\n"
        "#pragma omp simd reduction(+ : s) reduction(max : m)\n"
        "  for (int i = 0; i < n; ++i) {\n"
        "    const double q = std::sqrt(x[i]) / x[i];\n"
        "    if (x[i] > 0.0) { y[i] = q; s += q; } else { y[i] = 0.0; }\n"
        "    m = std::fmax(m, y[i]);\n"
        "  }\n"
        "#pragma omp simd reduction(+ : s)\n"
        "  for (int i = 0; i < n; ++i) s += x[i] * y[i];\n"
        "  return s + m;\n"
        "}\n")
    monkeypatch.setattr(vector_loops, "ROOT", tmp_path)
    monkeypatch.setattr(vector_loops, "SOURCES", {"cpp/probe.cpp": []})
    monkeypatch.setattr(vector_loops, "INLINED_INTO", {})
    monkeypatch.setattr(vector_loops, "FLAGS", [f for f in vector_loops.FLAGS if f != "-fno-trapping-math"])
    rows = vector_loops.loop_widths(["avx2"], jobs=1)
    assert [r["bytes"]["avx2"] for r in rows] == [0, 32, 0, 32]
