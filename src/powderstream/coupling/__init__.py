# SPDX-License-Identifier: GPL-3.0-or-later
"""Gas <-> particle coupling (DESIGN section 5): interpolation, drag laws, reaction deposit.

``Coupler`` wraps the compiled kernel ``powderstream._core._coupling``; ``drag`` holds the
drag-law registry and numpy references.
"""

from powderstream.coupling.drag import DRAG_LAWS, drag_force, response_time, schiller_naumann, stokes
from powderstream.coupling.exchange import DEPOSIT_MODES, MODES, Coupler, ExchangeResult

__all__ = [
    "DEPOSIT_MODES",
    "DRAG_LAWS",
    "MODES",
    "Coupler",
    "ExchangeResult",
    "drag_force",
    "response_time",
    "schiller_naumann",
    "stokes",
]
