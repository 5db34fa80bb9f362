# SPDX-License-Identifier: GPL-3.0-or-later
"""Shared fixtures of the coupling tests: graded grids and staggered fields made by hand."""

from __future__ import annotations

import numpy as np
import pytest


def graded_faces(lo: float, hi: float, n: int, ratio: float) -> np.ndarray:
    """n cells between lo and hi, widths growing geometrically by `ratio` (ratio 1 = uniform)."""
    w = ratio ** np.arange(n)
    f = np.concatenate([[0.0], np.cumsum(w)])
    return lo + (hi - lo) * f / f[-1]


@pytest.fixture
def graded_grid():
    """A small graded grid (nx, ny, nz) = (7, 6, 5), grading up to 1.3 per cell, in metres."""
    return (graded_faces(-1e-3, 2e-3, 7, 1.15), graded_faces(0.0, 1.5e-3, 6, 0.8),
            graded_faces(-0.5e-3, 3e-3, 5, 1.3))


@pytest.fixture(autouse=True)
def _one_thread():
    """Small hand-made systems run on one OpenMP thread: on a shared 2-core machine a team of two
    spends far longer in barriers than in the work (tests that compare thread counts set them)."""
    from powderstream._core import _common

    before = _common.max_threads()
    _common.set_threads(1)
    yield
    _common.set_threads(before)
