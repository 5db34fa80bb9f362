# SPDX-License-Identifier: GPL-3.0-or-later
"""The published JSON schema is generated from the models and must not be stale."""

from __future__ import annotations

import json
from pathlib import Path

from powderstream.case.schema import case_schema, schema_text

DOC = Path(__file__).resolve().parents[2] / "docs" / "reference" / "case.schema.json"


def test_committed_schema_is_current():
    """Regenerate with: PYTHONPATH=src python -m powderstream schema > docs/reference/case.schema.json"""
    assert DOC.read_text(encoding="utf-8") == schema_text(), (
        "docs/reference/case.schema.json is stale; regenerate it with "
        "`PYTHONPATH=src python -m powderstream schema > docs/reference/case.schema.json`"
    )


def test_schema_declares_units_ranges_and_help():
    s = case_schema()
    mass_flow = s["$defs"]["PowderSpec"]["properties"]["mass_flow"]
    assert mass_flow["x-unit"] == "kg/s" and mass_flow["x-display-unit"] == "g/min"
    assert mass_flow["anyOf"][0]["exclusiveMinimum"] == 0
    assert mass_flow["default"] == "20 g/min" and "[kg/s]" in mass_flow["description"]
    assert s["$defs"]["NozzleSpec"]["additionalProperties"] is False
    bc = s["$defs"]["PowderSpec"]["properties"]["outlet_bc"]
    assert {"type": "string", "description": "outlet BC file (TOML)"} in bc["anyOf"]
    # every leaf field carries a help text
    for name, d in s["$defs"].items():
        for key, prop in d["properties"].items():
            assert prop.get("description"), f"{name}.{key} has no help text"
    json.dumps(s)


def test_committed_field_reference_is_current():
    """docs/reference/case-fields.md is generated from the declarations (regenerate with the
    command in its header)."""
    from powderstream.case.reference import field_rows, fields_markdown

    doc = DOC.parent / "case-fields.md"
    assert doc.read_text(encoding="utf-8") == fields_markdown(), "docs/reference/case-fields.md is stale"
    rows = {r["path"]: r for r in field_rows()}
    assert rows["powder.mass_flow"]["default"] == '"20 g/min"' and rows["powder.mass_flow"]["unit"] == "kg/s"
    assert rows["nozzle.jet_angle"]["range"].startswith("0 < value < pi/2")
    assert len(rows) >= 84  # every leaf field of the contract (section 1) and the additions
