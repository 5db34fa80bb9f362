# SPDX-License-Identifier: GPL-3.0-or-later
"""The published JSON schema of a case file (``powderstream schema``,
``docs/reference/case.schema.json``)."""

from __future__ import annotations

import json
from typing import Any

from .model import Case

__all__ = ["case_schema", "schema_text"]

SCHEMA_ID = "https://powderstream.invalid/schema/case.schema.json"


def case_schema() -> dict[str, Any]:
    """JSON schema (draft 2020-12) of the TOML case file, from the pydantic models.

    Quantity fields accept a number (SI, bounds as JSON-schema keywords) or a string with a unit;
    their SI unit is ``x-unit`` and the unit a written file uses ``x-display-unit``.
    """
    s = Case.model_json_schema(mode="validation")
    s = {"$schema": "https://json-schema.org/draft/2020-12/schema", "$id": SCHEMA_ID, **s}
    s["title"] = "powderstream case"
    # outlet_bc may also be a file name (relative to the case file).
    powder = s["$defs"]["PowderSpec"]["properties"]["outlet_bc"]
    ref = powder.pop("$ref")
    powder["anyOf"] = [{"$ref": ref}, {"type": "string", "description": "outlet BC file (TOML)"}]
    return s


def schema_text() -> str:
    """The schema as the text committed in ``docs/reference/case.schema.json``."""
    return json.dumps(case_schema(), indent=2, sort_keys=False) + "\n"
