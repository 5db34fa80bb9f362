# SPDX-License-Identifier: GPL-3.0-or-later
"""The case specification: what a run needs, validated, SI inside (DESIGN section 2).

>>> from powderstream.case import Case
>>> case = Case.default()
>>> round(case.powder.mass_flow * 60e3, 6)  # [g/min]
20.0
"""

from . import model
from .model import *  # noqa: F403 - the sections and Case, listed once in model.__all__
from .model import load_outlet_bc
from .units import format_quantity, parse_quantity, ureg

__all__ = [*model.__all__, "load_outlet_bc", "parse_quantity", "format_quantity", "ureg"]
