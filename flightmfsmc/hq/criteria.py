"""The MIL-F-8785C lateral-directional Level tables and the lookups that put numbers through them.

Owns the aircraft classes and flight-phase categories, the tables of Levels 1 / 2 / 3 (roll-mode
time constant, Dutch roll minimums with the ``w_nd^2 |phi/beta|_d > 20`` raise, spiral time to
double, time to bank, equivalent time delay), the checks of class and category arguments
(:func:`check_class`, :func:`check_category`) and one function per table returning a Level.  It is
the lowest module of :mod:`flightmfsmc.hq`: it works on numbers only and must not import the other
``flightmfsmc.hq`` modules, any model, run or file, nor matplotlib or jsbsim.
"""
from __future__ import annotations

import math

__all__ = ["CLASSES", "CATEGORIES", "LEVEL_WORSE_THAN_3", "ROLL_TAU_MAX_S", "DUTCH_ROLL_MIN_L1",
           "DUTCH_ROLL_MIN_L2", "DUTCH_ROLL_MIN_L3", "DUTCH_ROLL_RAISE", "DUTCH_ROLL_RAISE_THRESHOLD",
           "SPIRAL_T2_MIN_S", "TIME_TO_BANK", "TIME_DELAY_MAX_S", "SPEC", "check_class", "check_category",
           "roll_mode_limits", "roll_mode_level", "dutch_roll_limits", "dutch_roll_criteria", "dutch_roll_level",
           "spiral_level", "time_to_bank_requirement", "time_to_bank_level", "time_delay_level"]


CLASSES = ("I", "II", "II-C", "II-L", "III", "IV")
CATEGORIES = ("A", "B", "C")
LEVEL_WORSE_THAN_3 = 4

# --------------------------------------------------------------------------------------------
# The tables of MIL-F-8785C, Levels 1 / 2 / 3
# --------------------------------------------------------------------------------------------
# Roll-mode time constant tau_R, maximum (s)
ROLL_TAU_MAX_S = {
    ("A", "I"): (1.0, 1.4, 10.0), ("A", "IV"): (1.0, 1.4, 10.0),
    ("A", "II-C"): (1.4, 3.0, 10.0), ("A", "II-L"): (1.4, 3.0, 10.0), ("A", "III"): (1.4, 3.0, 10.0),
    ("B", "I"): (1.4, 3.0, 10.0), ("B", "II-C"): (1.4, 3.0, 10.0), ("B", "II-L"): (1.4, 3.0, 10.0),
    ("B", "III"): (1.4, 3.0, 10.0), ("B", "IV"): (1.4, 3.0, 10.0),
    ("C", "I"): (1.0, 1.4, 10.0), ("C", "II-C"): (1.0, 1.4, 10.0), ("C", "IV"): (1.0, 1.4, 10.0),
    ("C", "II-L"): (1.4, 3.0, 10.0), ("C", "III"): (1.4, 3.0, 10.0),
}

# Dutch roll minimums at Level 1: (zeta_d, zeta_d w_nd (rad/s), w_nd (rad/s))
DUTCH_ROLL_MIN_L1 = {
    ("A", "I"): (0.19, 0.35, 1.0), ("A", "IV"): (0.19, 0.35, 1.0),
    ("A", "II-C"): (0.19, 0.35, 0.4), ("A", "II-L"): (0.19, 0.35, 0.4), ("A", "III"): (0.19, 0.35, 0.4),
    ("B", "I"): (0.08, 0.15, 0.4), ("B", "II-C"): (0.08, 0.15, 0.4), ("B", "II-L"): (0.08, 0.15, 0.4),
    ("B", "III"): (0.08, 0.15, 0.4), ("B", "IV"): (0.08, 0.15, 0.4),
    ("C", "I"): (0.08, 0.15, 1.0), ("C", "II-C"): (0.08, 0.15, 1.0), ("C", "IV"): (0.08, 0.15, 1.0),
    ("C", "II-L"): (0.08, 0.10, 0.4), ("C", "III"): (0.08, 0.10, 0.4),
}
# Levels 2 and 3, all categories and classes; Level 3 has no zeta_d w_nd minimum ("-"), read as 0
DUTCH_ROLL_MIN_L2 = (0.02, 0.05, 0.4)
DUTCH_ROLL_MIN_L3 = (0.0, 0.0, 0.4)
# zeta_d w_nd minimum raise per (rad/s)^2 of w_nd^2 |phi/beta|_d above the threshold, Levels 1 / 2 / 3
DUTCH_ROLL_RAISE = (0.014, 0.009, 0.005)
DUTCH_ROLL_RAISE_THRESHOLD = 20.0

# Spiral stability: minimum time to double amplitude (s)
SPIRAL_T2_MIN_S = {"A": (12.0, 8.0, 4.0), "B": (20.0, 8.0, 4.0), "C": (12.0, 8.0, 4.0)}

# Roll performance: (bank-angle change (deg), maximum times (s) for Levels 1 / 2 / 3)
TIME_TO_BANK = {
    ("I", "A"): (60.0, (1.3, 1.7, 2.6)), ("I", "B"): (60.0, (1.7, 2.5, 3.4)), ("I", "C"): (30.0, (1.3, 1.8, 2.6)),
    ("II-L", "A"): (45.0, (1.4, 1.9, 2.8)), ("II-L", "B"): (45.0, (1.9, 2.8, 3.8)),
    ("II-L", "C"): (30.0, (1.8, 2.5, 3.6)),
}

# Equivalent time delay (roll), maximum (s)
TIME_DELAY_MAX_S = (0.10, 0.20, 0.25)

SPEC = "MIL-F-8785C (Flying qualities of piloted airplanes), sections 3.3.1 and 3.3.4"


# --------------------------------------------------------------------------------------------
# argument checks
# --------------------------------------------------------------------------------------------
def check_class(cls):
    """The aircraft class as the tables spell it (``"II"`` reads as ``"II-L"``); ValueError if unknown."""
    c = cls.strip().upper() if isinstance(cls, str) else cls
    if c not in CLASSES:
        raise ValueError(f"aircraft class must be one of {', '.join(repr(s) for s in CLASSES)}, got {cls!r}")
    return "II-L" if c == "II" else c


def check_category(category):
    """The flight-phase category, upper case; ValueError if not one of ``"A", "B", "C"``."""
    c = category.strip().upper() if isinstance(category, str) else category
    if c not in CATEGORIES:
        raise ValueError(f"flight-phase category must be one of 'A', 'B', 'C', got {category!r}")
    return c


def _number(x, name, unit):
    try:
        v = float(x)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number ({unit}), got {x!r}") from None
    if math.isnan(v):
        raise ValueError(f"{name} must be a number ({unit}), got NaN")
    return v


def _level_max(value, limits):
    """Best Level whose maximum ``value`` does not exceed; 4 if none."""
    for level, lim in enumerate(limits, start=1):
        if value <= lim:
            return level
    return LEVEL_WORSE_THAN_3


def _level_min(value, limits):
    """Best Level whose minimum ``value`` reaches; 4 if none."""
    for level, lim in enumerate(limits, start=1):
        if value >= lim:
            return level
    return LEVEL_WORSE_THAN_3


# --------------------------------------------------------------------------------------------
# Level classification
# --------------------------------------------------------------------------------------------
def roll_mode_limits(cls, category):
    """Maximum roll-mode time constant (s) for Levels 1, 2, 3.

    Table "Roll-mode time constant tau_R, maximum" of the spec.

    Parameters
    ----------
    cls : {"I", "II", "II-C", "II-L", "III", "IV"}
    category : {"A", "B", "C"}

    Returns
    -------
    tuple of float
        ``(tau_L1, tau_L2, tau_L3)`` in s.
    """
    return ROLL_TAU_MAX_S[(check_category(category), check_class(cls))]


def roll_mode_level(tau_R_s, cls, category):
    """Level of a roll-mode time constant.

    Table "Roll-mode time constant tau_R, maximum": Category A Class I/IV
    1.0 / 1.4 / 10 s, Class II/III 1.4 / 3.0 / 10 s; Category B 1.4 / 3.0 / 10 s;
    Category C Class I/II-C/IV 1.0 / 1.4 / 10 s, Class II-L/III 1.4 / 3.0 / 10 s.

    Parameters
    ----------
    tau_R_s : float
        Roll-mode time constant (s).  Negative (unstable roll mode) or infinite
        gives Level 4.
    cls : {"I", "II", "II-C", "II-L", "III", "IV"}
        Aircraft class ("II" reads as II-L).
    category : {"A", "B", "C"}
        Flight-phase category.

    Returns
    -------
    int
        1, 2, 3, or 4 (worse than Level 3).

    Raises
    ------
    ValueError
        Unknown class or category, or ``tau_R_s`` not a number.
    """
    limits = roll_mode_limits(cls, category)
    tau = _number(tau_R_s, "tau_R_s", "s")
    if tau < 0:
        return LEVEL_WORSE_THAN_3
    return _level_max(tau, limits)


def dutch_roll_limits(cls, category, class_iii_wn_exempt=False):
    """Dutch roll minimums for Levels 1, 2, 3.

    Table "Dutch roll minimums" of the spec, with the raise of the ``zeta_d
    w_nd`` minimum by ``0.014 / 0.009 / 0.005 (w_nd^2 |phi/beta|_d - 20)`` at
    Levels 1 / 2 / 3 when ``w_nd^2 |phi/beta|_d > 20``.  Level 3 has no ``zeta_d
    w_nd`` minimum in the table (read as 0 before the raise).  The raise
    depends on ``w_nd`` and ``|phi/beta|_d``, so :func:`dutch_roll_criteria`
    applies it; the values here are before the raise.

    Parameters
    ----------
    cls : {"I", "II", "II-C", "II-L", "III", "IV"}
    category : {"A", "B", "C"}
    class_iii_wn_exempt : bool
        Take the table's permission to except Class III from the ``w_nd``
        minimum (default: the minimum applies).

    Returns
    -------
    list of tuple
        ``[(zeta_min, zeta_wn_min_radps, wn_min_radps)]`` for Levels 1, 2, 3.
    """
    c, cat = check_class(cls), check_category(category)
    rows = [DUTCH_ROLL_MIN_L1[(cat, c)], DUTCH_ROLL_MIN_L2, DUTCH_ROLL_MIN_L3]
    if class_iii_wn_exempt and c == "III":
        rows = [(z, zw, 0.0) for z, zw, _ in rows]
    return rows


def dutch_roll_criteria(zeta, wn_radps, cls, category, phi_beta_ratio=None, class_iii_wn_exempt=False):
    """Level of each Dutch roll minimum (zeta_d, zeta_d w_nd, w_nd) and their worst.

    Parameters
    ----------
    zeta : float
        Dutch roll damping ratio ``zeta_d`` (-); negative is unstable.
    wn_radps : float
        Dutch roll undamped natural frequency ``w_nd`` (rad/s), non-negative.
    cls : {"I", "II", "II-C", "II-L", "III", "IV"}
    category : {"A", "B", "C"}
    phi_beta_ratio : float, optional
        ``|phi/beta|_d``, the bank-to-sideslip amplitude ratio of the Dutch roll
        (rad/rad).  When ``w_nd^2 |phi/beta|_d > 20 (rad/s)^2`` the ``zeta_d
        w_nd`` minimums rise by ``0.014 / 0.009 / 0.005 (w_nd^2 |phi/beta|_d -
        20)`` (Levels 1 / 2 / 3).  ``None``: no raise.
    class_iii_wn_exempt : bool
        Except Class III from the ``w_nd`` minimum.

    Returns
    -------
    dict
        ``level`` (int, the worst of the three), ``zeta_level``,
        ``zeta_wn_level``, ``wn_level``, ``zeta_wn_radps`` (the product),
        ``x_radps2`` (``w_nd^2 |phi/beta|_d`` or ``None``), ``minimums``
        (``[(zeta, zeta_wn, wn)]`` per Level after the raise).

    Raises
    ------
    ValueError
        Unknown class or category, a value that is not a number, negative
        ``wn_radps`` or ``phi_beta_ratio``.
    """
    rows = dutch_roll_limits(cls, category, class_iii_wn_exempt=class_iii_wn_exempt)
    z = _number(zeta, "zeta", "-")
    wn = _number(wn_radps, "wn_radps", "rad/s")
    if wn < 0:
        raise ValueError(f"wn_radps must be non-negative (rad/s), got {wn_radps!r}")
    x = None
    if phi_beta_ratio is not None:
        r = _number(phi_beta_ratio, "phi_beta_ratio", "rad/rad")
        if r < 0:
            raise ValueError(f"phi_beta_ratio must be non-negative (|phi/beta|_d, rad/rad), got {phi_beta_ratio!r}")
        x = wn * wn * r
    if x is not None and x > DUTCH_ROLL_RAISE_THRESHOLD:
        rows = [(zm, zwm + k * (x - DUTCH_ROLL_RAISE_THRESHOLD), wm)
                for (zm, zwm, wm), k in zip(rows, DUTCH_ROLL_RAISE)]
    zw = z * wn
    out = {"zeta_level": _level_min(z, [r[0] for r in rows]),
           "zeta_wn_level": _level_min(zw, [r[1] for r in rows]),
           "wn_level": _level_min(wn, [r[2] for r in rows]),
           "zeta_wn_radps": zw, "x_radps2": x, "minimums": rows}
    out["level"] = max(out["zeta_level"], out["zeta_wn_level"], out["wn_level"])
    return out


def dutch_roll_level(zeta, wn_radps, cls, category, phi_beta_ratio=None, class_iii_wn_exempt=False):
    """Level of the Dutch roll: the best Level whose three minimums are all met.

    Table "Dutch roll minimums" (see :func:`dutch_roll_criteria`): Level 1
    Category A Class I/IV ``zeta_d >= 0.19``, ``zeta_d w_nd >= 0.35 rad/s``,
    ``w_nd >= 1.0 rad/s``; Class II/III the same with ``w_nd >= 0.4``;
    Category B 0.08 / 0.15 / 0.4; Category C Class I/II-C/IV 0.08 / 0.15 / 1.0,
    Class II-L/III 0.08 / 0.10 / 0.4.  Level 2: 0.02 / 0.05 / 0.4.  Level 3:
    ``zeta_d >= 0``, ``w_nd >= 0.4``.  The ``zeta_d w_nd`` minimum rises when
    ``w_nd^2 |phi/beta|_d > 20``.

    Parameters
    ----------
    zeta : float
        Damping ratio (-).
    wn_radps : float
        Natural frequency (rad/s).
    cls : {"I", "II", "II-C", "II-L", "III", "IV"}
    category : {"A", "B", "C"}
    phi_beta_ratio : float, optional
        ``|phi/beta|_d`` (rad/rad); ``None`` for no raise.
    class_iii_wn_exempt : bool
        Except Class III from the ``w_nd`` minimum (default False).

    Returns
    -------
    int
        1, 2, 3, or 4 (worse than Level 3).
    """
    return dutch_roll_criteria(zeta, wn_radps, cls, category, phi_beta_ratio, class_iii_wn_exempt)["level"]


def spiral_level(time_to_double_s, category):
    """Level of the spiral mode from its time to double amplitude.

    Table "Spiral stability: minimum time to double amplitude": Categories A
    and C 12 / 8 / 4 s, Category B 20 / 8 / 4 s.  A stable (or neutral)
    spiral is Level 1.

    Parameters
    ----------
    time_to_double_s : float or None
        ``ln 2 / lambda_s`` (s) of an unstable spiral; ``None`` or ``inf`` for
        a stable or neutral spiral.
    category : {"A", "B", "C"}

    Returns
    -------
    int
        1, 2, 3, or 4 (worse than Level 3).

    Raises
    ------
    ValueError
        Unknown category, or a time to double that is not a positive number.
    """
    limits = SPIRAL_T2_MIN_S[check_category(category)]
    if time_to_double_s is None:
        return 1
    t2 = _number(time_to_double_s, "time_to_double_s", "s")
    if not t2 > 0:
        raise ValueError("time_to_double_s must be positive (s), or None for a stable spiral, "
                         f"got {time_to_double_s!r}")
    return _level_min(t2, limits)


def time_to_bank_requirement(cls, category):
    """Bank-angle change and maximum times of the roll-performance table.

    Table "Roll performance: time to reach a bank-angle change": Class I
    60 deg in 1.3 / 1.7 / 2.6 s (A), 60 deg in 1.7 / 2.5 / 3.4 s (B), 30 deg in
    1.3 / 1.8 / 2.6 s (C); Class II-L 45 deg in 1.4 / 1.9 / 2.8 s (A), 45 deg
    in 1.9 / 2.8 / 3.8 s (B), 30 deg in 1.8 / 2.5 / 3.6 s (C).

    Parameters
    ----------
    cls : {"I", "II", "II-L"}
        The spec's table covers Class I and II-L ("II" reads as II-L).
    category : {"A", "B", "C"}

    Returns
    -------
    tuple
        ``(bank_deg, (t_L1_s, t_L2_s, t_L3_s))``.

    Raises
    ------
    ValueError
        Unknown class or category, or a class the table does not cover
        (II-C, III, IV).
    """
    c, cat = check_class(cls), check_category(category)
    if (c, cat) not in TIME_TO_BANK:
        raise ValueError(f"the roll-performance table of the spec covers classes 'I' and 'II-L' ('II' reads as "
                         f"II-L), got class {cls!r}")
    return TIME_TO_BANK[(c, cat)]


def time_to_bank_level(t_s, cls, category):
    """Level of a time to bank through the table's bank-angle change.

    See :func:`time_to_bank_requirement` for the angle and times (Class II-L,
    Category A: 45 deg in 1.4 / 1.9 / 2.8 s).

    Parameters
    ----------
    t_s : float
        Time to reach the bank-angle change of the table (s); NaN or inf
        (never reached) gives Level 4.
    cls : {"I", "II", "II-L"}
    category : {"A", "B", "C"}

    Returns
    -------
    int
        1, 2, 3, or 4 (worse than Level 3).

    Raises
    ------
    ValueError
        Unknown or uncovered class, unknown category, negative or non-numeric time.
    """
    _, limits = time_to_bank_requirement(cls, category)
    try:
        t = float(t_s)
    except (TypeError, ValueError):
        raise ValueError(f"t_s must be a number (s), got {t_s!r}") from None
    if math.isnan(t):
        return LEVEL_WORSE_THAN_3
    if t < 0:
        raise ValueError(f"t_s must be non-negative (s), got {t_s!r}")
    return _level_max(t, limits)


def time_delay_level(tau_s):
    """Level of an equivalent time delay.

    Spec: "Equivalent time delay (roll): at most 0.10 / 0.20 / 0.25 s for Levels
    1 / 2 / 3".

    Parameters
    ----------
    tau_s : float
        Equivalent time delay (s), non-negative.

    Returns
    -------
    int
        1, 2, 3, or 4 (worse than Level 3).

    Raises
    ------
    ValueError
        Negative or non-numeric delay.
    """
    tau = _number(tau_s, "tau_s", "s")
    if tau < 0:
        raise ValueError(f"tau_s must be non-negative (s), got {tau_s!r}")
    return _level_max(tau, TIME_DELAY_MAX_S)
