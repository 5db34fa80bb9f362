# SPDX-License-Identifier: GPL-3.0-or-later
"""The case specification: what a run needs, validated, SI inside (DESIGN section 2).

>>> from powderstream.case import Case
>>> case = Case.default()
>>> round(case.powder.mass_flow * 60e3, 6)  # [g/min]
20.0
"""

from .model import (
    AzimuthLaw,
    Case,
    CFDSpec,
    CouplingSpec,
    DEMSpec,
    DomainSpec,
    GasSpec,
    GridSpec,
    HeadSpec,
    MaterialSpec,
    NozzleSpec,
    OutletBCSpec,
    OutletFraction,
    OutputsSpec,
    PolarAngleLaw,
    PowderSpec,
    RunSpec,
    SizeDistributionSpec,
    SpeedLaw,
    SubstrateSpec,
    load_outlet_bc,
)
from .units import format_quantity, parse_quantity, ureg

__all__ = [
    "Case",
    "RunSpec",
    "GasSpec",
    "HeadSpec",
    "NozzleSpec",
    "MaterialSpec",
    "SizeDistributionSpec",
    "SpeedLaw",
    "PolarAngleLaw",
    "AzimuthLaw",
    "OutletFraction",
    "OutletBCSpec",
    "PowderSpec",
    "SubstrateSpec",
    "GridSpec",
    "DomainSpec",
    "DEMSpec",
    "CFDSpec",
    "CouplingSpec",
    "OutputsSpec",
    "load_outlet_bc",
    "parse_quantity",
    "format_quantity",
    "ureg",
]
