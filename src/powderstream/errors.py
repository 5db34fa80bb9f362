"""Errors that the user should see as a message, never as a traceback.

Every error raised for bad input derives from :class:`PowderstreamError`; the CLI catches it,
prints its message and exits with status 2 (DESIGN section 2).
"""

from __future__ import annotations

from typing import Any


class PowderstreamError(Exception):
    """Base class of the errors shown to the user as one clear message (CLI exit status 2)."""

    exit_status = 2


class CaseError(PowderstreamError):
    """A case value that breaks a rule: names the key path, the value and the rule."""

    def __init__(self, key: str, value: Any, rule: str):
        self.key = key
        self.value = value
        self.rule = rule
        super().__init__(f"{key} = {value!r}: {rule}")


class SimulationError(PowderstreamError):
    """A run that cannot go on (NaN, blow-up, unconverged solve); what was recorded is kept."""
