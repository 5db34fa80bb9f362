# SPDX-License-Identifier: GPL-3.0-or-later
"""Errors of the measurement pipeline: each names the file, the key and the rule broken.

They derive from :class:`powderstream.errors.CaseError` (itself a ``PowderstreamError``), so the
CLI prints the message and exits with status 2 instead of showing a traceback.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from powderstream.errors import CaseError

__all__ = ["AcquisitionError", "ImageSetError"]


class AcquisitionError(CaseError):
    """A missing, unreadable or inconsistent ``acquisition.toml`` value.

    ``key`` is written as ``<file>: <key>`` so the message says where to look.
    """

    def __init__(self, path: Path | str, key: str, value: Any, rule: str):
        self.path = Path(path)
        super().__init__(f"{self.path}: {key}", value, rule)


class ImageSetError(CaseError):
    """An image folder that cannot be processed (no image pair, sizes that differ in a pair,
    dash period below what the pixels resolve, ...). ``key`` names the file or folder."""

    def __init__(self, path: Path | str, value: Any, rule: str):
        self.path = Path(path)
        super().__init__(str(self.path), value, rule)
