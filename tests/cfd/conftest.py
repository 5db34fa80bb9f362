# SPDX-License-Identifier: GPL-3.0-or-later
"""CFD tests run on one OpenMP thread (the machine is shared; results are bitwise reproducible
for a fixed thread count, and test_determinism checks two threads explicitly)."""

import pytest

from powderstream._core import _common


@pytest.fixture(autouse=True)
def one_thread():
    n = _common.max_threads()
    _common.set_threads(1)
    yield
    _common.set_threads(n)
