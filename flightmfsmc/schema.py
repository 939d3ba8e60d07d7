"""Declarative validation of nested TOML tables.

Owns :class:`Field` and :class:`MapOf` and :func:`validate`, which checks a
table against a schema, fills defaults, and raises
:class:`~flightmfsmc.errors.ScenarioError` naming the file, the dotted key and
what was expected (unknown keys are errors that list the valid keys).  It must
not know what any key means: schemas live beside the code they configure.
"""
from __future__ import annotations

import difflib
import math
from dataclasses import dataclass

from .errors import ScenarioError

__all__ = ["REQUIRED", "Field", "MapOf", "ListOf", "validate", "one_or_m"]


REQUIRED = object()


@dataclass(frozen=True)
class Field:
    """One scalar or list value.

    Parameters
    ----------
    kind : {"float", "int", "str", "bool", "floats", "strs", "matrix", "any"}
        ``"floats"`` is a list of numbers, ``"matrix"`` a list of equal-length lists.
    default : object
        Value when absent; ``REQUIRED`` makes the key mandatory.
    doc : str
        What the value is, with its unit.
    choices : tuple, optional
        Allowed values.
    low, high : float, optional
        Inclusive bounds for numbers (``low_open``/``high_open`` make them strict).
    allow_inf : bool
        Accept ``inf`` for a float (limits).
    """

    kind: str
    default: object = REQUIRED
    doc: str = ""
    choices: tuple | None = None
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    allow_inf: bool = False

    def expected(self):
        base = {"float": "a number", "int": "an integer", "str": "a string", "bool": "true or false",
                "floats": "a list of numbers", "strs": "a list of strings",
                "matrix": "a matrix (list of equal-length lists of numbers)", "any": "a value"}[self.kind]
        if self.choices:
            base = "one of " + ", ".join(repr(c) for c in self.choices)
        if self.low is not None:
            base += f" {'>' if self.low_open else '>='} {self.low:g}"
        if self.high is not None:
            base += f" <= {self.high:g}"
        if self.doc:
            base += f" ({self.doc})"
        return base

    def check(self, value, file, key):
        bad = ScenarioError(file, key, self.expected(), value, has_got=True)
        k = self.kind
        if k == "float":
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise bad
            value = float(value)
            if math.isnan(value) or (math.isinf(value) and not self.allow_inf):
                raise bad
        elif k == "int":
            if isinstance(value, bool) or not isinstance(value, int):
                raise bad
        elif k == "str":
            if not isinstance(value, str):
                raise bad
        elif k == "bool":
            if not isinstance(value, bool):
                raise bad
        elif k == "floats":
            if not (isinstance(value, list) and all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                                     and math.isfinite(v) for v in value)):
                raise bad
            value = [float(v) for v in value]
        elif k == "strs":
            if not (isinstance(value, list) and all(isinstance(v, str) for v in value)):
                raise bad
        elif k == "matrix":
            if not (isinstance(value, list) and value and all(isinstance(r, list) for r in value)
                    and len({len(r) for r in value}) == 1
                    and all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                            for r in value for v in r)):
                raise bad
            value = [[float(v) for v in r] for r in value]
        if self.choices is not None and value not in self.choices:
            raise bad
        if k in ("float", "int"):
            if self.low is not None and (value < self.low or (self.low_open and value == self.low)):
                raise bad
            if self.high is not None and value > self.high:
                raise bad
        return value


@dataclass(frozen=True)
class MapOf:
    """A table of user-named sub-tables, each validated by ``schema``."""

    schema: dict
    doc: str = ""


@dataclass(frozen=True)
class ListOf:
    """An array of tables, each validated by ``schema`` (a dict or a callable returning one)."""

    schema: object
    doc: str = ""


def validate(table, schema, file=None, prefix=""):
    """Check ``table`` against ``schema``; return a new dict with defaults filled.

    Parameters
    ----------
    table : dict
        Parsed TOML table.
    schema : dict
        Key -> :class:`Field`, nested schema dict, :class:`MapOf` or :class:`ListOf`.
    file : str or Path, optional
        For error messages.
    prefix : str
        Dotted path of ``table`` itself, for error messages.
    """
    if not isinstance(table, dict):
        raise ScenarioError(file, prefix or None, "a table", table, has_got=True)
    out = {}
    unknown = [k for k in table if k not in schema]
    if unknown:
        key = f"{prefix}.{unknown[0]}" if prefix else unknown[0]
        near = difflib.get_close_matches(str(unknown[0]), [str(k) for k in schema], n=1)
        raise ScenarioError(file, key, "one of the valid keys: " + ", ".join(sorted(schema)),
                            f"unknown key {unknown[0]!r}" + (f" (did you mean {near[0]!r}?)" if near else ""),
                            has_got=True)
    for name, spec in schema.items():
        key = f"{prefix}.{name}" if prefix else name
        if isinstance(spec, Field):
            if name in table:
                out[name] = spec.check(table[name], file, key)
            elif spec.default is REQUIRED:
                raise ScenarioError(file, key, spec.expected() + " (required)")
            else:
                out[name] = spec.default
        elif isinstance(spec, MapOf):
            sub = table.get(name, {})
            if not isinstance(sub, dict):
                raise ScenarioError(file, key, "a table of named tables", sub, has_got=True)
            out[name] = {n: validate(v, spec.schema, file, f"{key}.{n}") for n, v in sub.items()}
        elif isinstance(spec, ListOf):
            sub = table.get(name, [])
            if not isinstance(sub, list):
                raise ScenarioError(file, key, "an array of tables ([[...]])", sub, has_got=True)
            items = []
            for i, v in enumerate(sub):
                sch = spec.schema(v, file, f"{key}[{i}]") if callable(spec.schema) else spec.schema
                items.append(validate(v, sch, file, f"{key}[{i}]"))
            out[name] = items
        else:
            out[name] = validate(table.get(name, {}), spec, file, key)
    return out


def one_or_m(vals, m, file, key):
    """A validated list of one value or ``m`` values (one per channel), as ``m`` values.

    Parameters
    ----------
    vals : list
        The value of ``key``.
    m : int
        Number of channels.
    file : str or Path or None
        The file named in the error.
    key : str
        The dotted key named in the error.

    Returns
    -------
    list
        ``vals`` repeated ``m`` times when it holds one value, else ``vals``.

    Raises
    ------
    flightmfsmc.errors.ScenarioError
        ``vals`` holds neither one nor ``m`` values.
    """
    if len(vals) == 1:
        return vals * m
    if len(vals) != m:
        raise ScenarioError(file, key, f"one value or {m} (one per channel)", vals)
    return vals
