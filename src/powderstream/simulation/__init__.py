# SPDX-License-Identifier: GPL-3.0-or-later
"""Run a case end to end: the time loop as an ordered engine list with read-only recorders
(:mod:`.run`); the coupled gas-powder stepping (:mod:`.coupled`) and the coupled case driver
(:mod:`.coupled_run`, which ``run_case`` calls for four_way / two_way / one_way)."""

from .coupled import CoupledStepper
from .coupled_run import CoupledSimulation, run_coupled
from .run import Simulation, run_case

__all__ = ["run_case", "Simulation", "CoupledSimulation", "CoupledStepper", "run_coupled"]
