# SPDX-License-Identifier: GPL-3.0-or-later
"""Property test of bad input: mutated valid case files either load or raise the
project's own CaseError, never anything else (no traceback can reach the user)."""

from __future__ import annotations

import datetime
import tomllib

import tomli_w
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from powderstream.case import Case
from powderstream.errors import CaseError

BASE = tomllib.loads(Case.default().to_toml())


def _paths(node, prefix=()):
    """Every key path (tables, lists and leaves) of the TOML document."""
    out = []
    if isinstance(node, dict):
        for k, v in node.items():
            out.append(prefix + (k,))
            out += _paths(v, prefix + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            out.append(prefix + (i,))
            out += _paths(v, prefix + (i,))
    return out


PATHS = _paths(BASE)


def _get(doc, path):
    for p in path:
        doc = doc[p]
    return doc


TABLES = [()] + [p for p in PATHS if isinstance(_get(BASE, p), dict)]

UNITS = ["", "m", "mm", "um", "g/min", "kg/s", "L/min", "m^3/s", "deg", "rad", "GPa", "Pa", "s", "ms",
         "us", "K", "degC", "m/s", "%", "furlong", "1/s", "kg/m^3", "Pa*s", "m/s^2", "dimensionless", "µm", "/"]

numbers = st.one_of(
    st.integers(min_value=-(2**70), max_value=2**70),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0, 1, -1, 0.0, 1e-300, 1e300, 3, 0.5, 12345]),
)
quantity_strings = st.builds(
    lambda x, u, sep: f"{x}{sep}{u}", st.one_of(st.floats(allow_nan=True), st.integers(-1000, 1000)),
    st.sampled_from(UNITS), st.sampled_from([" ", "", "  "]),
)
scalars = st.one_of(
    numbers,
    quantity_strings,
    st.text(max_size=12),
    st.booleans(),
    st.sampled_from(["auto", "table", "lognormal", "discrete", "annular", "normal", "uniform", "von_mises"]),
    st.just(datetime.date(2024, 9, 23)),
    st.just(datetime.time(12, 0)),
)
values = st.recursive(
    scalars,
    lambda inner: st.one_of(st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=6), inner, max_size=3)),
    max_leaves=6,
)


def _mutate(doc, op, path, value, junk_key):
    parent = _get(doc, path[:-1]) if path else doc
    key = path[-1] if path else None
    if isinstance(parent, dict) and key is not None and not isinstance(key, str):
        # a list index into what an earlier mutation made a table: a TOML table has only string
        # keys, so there is no such file to write
        raise KeyError(key)
    if op == "drop" and path:
        del parent[key]
    elif op == "replace" and path:
        parent[key] = value
    elif op == "junk":
        table = _get(doc, path)
        if isinstance(table, dict):
            table[junk_key] = value
    elif op == "retype" and path:
        old = parent[key]
        parent[key] = str(old) if not isinstance(old, str) else [old]


mutation = st.tuples(
    st.sampled_from(["drop", "replace", "junk", "retype"]),
    st.sampled_from(PATHS),
    values,
    st.text(min_size=1, max_size=8),
)


@settings(max_examples=int(__import__("os").environ.get("PS_FUZZ_EXAMPLES", "250")), deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(mutations=st.lists(mutation, min_size=1, max_size=4), junk_table=st.sampled_from(TABLES))
def test_mutated_case_loads_or_raises_case_error(tmp_path, mutations, junk_table):
    import copy

    doc = copy.deepcopy(BASE)
    for op, path, value, junk in mutations:
        target = junk_table if op == "junk" else path
        try:
            _mutate(doc, op, target, value, junk)
        except (KeyError, IndexError, TypeError):
            continue  # an earlier mutation removed or retyped this path
    path = tmp_path / "case.toml"
    path.write_text(tomli_w.dumps(doc), encoding="utf-8")
    try:
        Case.load(path)
    except CaseError as exc:
        assert exc.key and exc.rule and str(exc)


@settings(max_examples=int(__import__("os").environ.get("PS_FUZZ_EXAMPLES", "100")) // 2, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(cut=st.integers(min_value=0, max_value=8000), insert=st.text(max_size=6))
def test_mangled_text_loads_or_raises_case_error(tmp_path, cut, insert):
    """Text-level damage (truncation, inserted characters) gives a TOML or value CaseError."""
    text = Case.default().to_toml()
    cut %= len(text)
    path = tmp_path / "case.toml"
    path.write_text(text[:cut] + insert + text[cut + len(insert):], encoding="utf-8", errors="surrogatepass")
    try:
        Case.load(path)
    except CaseError as exc:
        assert str(exc)


py_values = st.recursive(
    st.one_of(scalars, st.none(), st.tuples(st.floats(), st.text(max_size=3)), st.just(object())),
    lambda inner: st.one_of(st.lists(inner, max_size=3), st.dictionaries(st.text(max_size=6), inner, max_size=3)),
    max_leaves=5,
)


@settings(max_examples=int(__import__("os").environ.get("PS_FUZZ_EXAMPLES", "100")) // 2, deadline=None)
@given(path=st.sampled_from(PATHS), value=py_values)
def test_model_validate_of_python_values_raises_case_error(path, value):
    """Case.model_validate(dict) (the contract's in-code entry) with any Python value at any
    key: success or CaseError (None, tuples and arbitrary objects included)."""
    import copy

    doc = copy.deepcopy(BASE)
    _mutate(doc, "replace", path, value, "")
    try:
        Case.model_validate(doc)
    except CaseError as exc:
        assert str(exc)
