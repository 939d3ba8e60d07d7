"""Unit suffixes of signal names.

Owns the naming rule every signal of the testbed follows: a name is a stem,
an underscore and a unit suffix (``p_radps``, ``da_nd``, ``pdot_radps2``); a
name without an underscore is dimensionless (``nd``).  Column names of logs
and diagnostics are built from these suffixes.  It must hold nothing else.
"""
from __future__ import annotations

__all__ = ["DIMENSIONLESS", "time_derivative", "time_integral", "unit_suffix"]

DIMENSIONLESS = "nd"


def unit_suffix(name):
    """Unit suffix of a signal name.

    Parameters
    ----------
    name : str
        A signal name such as ``'p_radps'``.

    Returns
    -------
    str
        The text after the first underscore (``'radps'``), or :data:`DIMENSIONLESS` for a name without one.

    Examples
    --------
    >>> unit_suffix("pdot_radps2"), unit_suffix("beta_rad"), unit_suffix("k")
    ('radps2', 'rad', 'nd')
    """
    return name.split("_", 1)[1] if "_" in name else DIMENSIONLESS


def time_integral(unit):
    """Unit suffix of the time integral of a signal whose unit suffix is ``unit``.

    One "per second" fewer where the unit has one (``radps`` -> ``rad``, ``radps2`` -> ``radps``,
    ``ps`` -> ``nd``); else the unit times seconds, ``<unit>_s`` (``rad`` -> ``rad_s``, ``nd`` -> ``s``).

    Parameters
    ----------
    unit : str
        A unit suffix such as ``'radps'`` (:func:`unit_suffix`).

    Returns
    -------
    str

    Examples
    --------
    >>> time_integral("radps"), time_integral("mps2"), time_integral("rad"), time_integral("nd")
    ('rad', 'mps', 'rad_s', 's')
    """
    head, sep, power = unit.rpartition("ps")
    if sep and (power == "" or power.isdigit()):
        n = int(power or 1) - 1
        return f"{head}ps{n if n > 1 else ''}" if n else (head or DIMENSIONLESS)
    return "s" if unit == DIMENSIONLESS else f"{unit}_s"


def time_derivative(unit):
    """Unit suffix of the rate of change (per second) of a signal whose unit suffix is ``unit``.

    One "per second" more: ``radps2`` -> ``radps3``, ``radps`` -> ``radps2``, ``rad`` -> ``radps``, ``nd`` ->
    ``ps``, ``s`` -> ``nd``; the inverse of :func:`time_integral` where that one removes a "per second".

    Examples
    --------
    >>> time_derivative("radps2"), time_derivative("mps"), time_derivative("rad"), time_derivative("nd")
    ('radps3', 'mps2', 'radps', 'ps')
    """
    head, sep, power = unit.rpartition("ps")
    if sep and (power == "" or power.isdigit()):
        return f"{head}ps{int(power or 1) + 1}"
    if unit == DIMENSIONLESS:
        return "ps"
    if unit == "s":
        return DIMENSIONLESS
    return f"{unit}ps"
