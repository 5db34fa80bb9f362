# SPDX-License-Identifier: GPL-3.0-or-later
"""Fixtures of the simulation tests (helpers: coupled_helpers.py)."""

from __future__ import annotations

import pytest


@pytest.fixture(autouse=True)
def _one_thread():
    """Small hand-made systems run on one OpenMP thread: on a shared 2-core machine a team of two
    spends far longer in barriers than in the work (tests that compare thread counts set them)."""
    from powderstream._core import _common

    before = _common.max_threads()
    _common.set_threads(1)
    yield
    _common.set_threads(before)
