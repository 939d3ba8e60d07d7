"""Handling-quality scoring against the MIL-F-8785C lateral-directional criteria.

Owns the Level tables of MIL-F-8785C (roll-mode time
constant, Dutch roll minimums with the ``w_nd^2 |phi/beta|_d > 20`` raise,
spiral time to double, time to bank, equivalent time delay) and the functions
that put numbers through them: the open-loop modes of a lateral linear model
(:func:`open_loop_hq`, modes from :func:`flightmfsmc.linearize.open_loop_modes`),
low-order equivalent system (LOES) fits of closed-loop frequency responses
(:func:`fit_roll_loes`, :func:`fit_second_order_loes`), frequency responses
from a state-space model or from a sweep run's time history, closed-loop
scoring of any scenario by a frequency-sweep run on one channel
(:func:`closed_loop_hq_from_run`), time to bank (:func:`time_to_bank`) and the
table written by ``flightmfsmc hq`` (:func:`hq_report`).

Levels are integers: 1, 2, 3, or 4 for "worse than Level 3".  A value exactly
on a table boundary meets that Level (maximums are ``<=``, minimums ``>=``).
Class is one of ``"I", "II", "II-C", "II-L", "III", "IV"`` and the flight-phase
category one of ``"A", "B", "C"``.  Where the tables split Class II into II-C
(carrier) and II-L (land), plain ``"II"`` is read as II-L (land-based business
jets, the aircraft of this testbed).

It must not import matplotlib (figures are drawn by
:mod:`flightmfsmc.plotting` from the arrays returned here) nor jsbsim (JSBSim
runs go through :func:`flightmfsmc.runner.run_scenario`), nor parse command
lines.
"""
from __future__ import annotations

import csv
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .linearize import open_loop_modes

__all__ = ["CLASSES", "CATEGORIES", "LEVEL_WORSE_THAN_3", "ROLL_TAU_MAX_S", "DUTCH_ROLL_MIN_L1",
           "DUTCH_ROLL_MIN_L2", "DUTCH_ROLL_MIN_L3", "DUTCH_ROLL_RAISE", "DUTCH_ROLL_RAISE_THRESHOLD",
           "SPIRAL_T2_MIN_S", "TIME_TO_BANK", "TIME_DELAY_MAX_S", "PHASE_WEIGHT", "LOES_BAND_RADPS",
           "LOES_COST_GOOD", "LOES_COST_ACCEPTABLE", "SPEC", "roll_mode_limits", "roll_mode_level",
           "dutch_roll_limits", "dutch_roll_criteria", "dutch_roll_level", "spiral_level",
           "time_to_bank_requirement", "time_to_bank_level", "time_delay_level", "dutch_roll_phi_beta",
           "open_loop_hq", "frequency_response_from_ss", "frequency_response_from_log", "fit_roll_loes",
           "fit_second_order_loes", "time_to_bank", "closed_loop_hq_from_run", "closed_loop_time_to_bank",
           "HQReport", "ROW_KEYS", "write_hq_files", "hq_report"]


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

# LOES cost: J = sum (gain error dB)^2 + PHASE_WEIGHT sum (phase error deg)^2, reported as 20 J / n
PHASE_WEIGHT = 0.0175
LOES_BAND_RADPS = (0.1, 10.0)
LOES_COST_GOOD, LOES_COST_ACCEPTABLE = 10.0, 100.0

SPEC = "MIL-F-8785C (Flying qualities of piloted airplanes), sections 3.3.1 and 3.3.4"


# --------------------------------------------------------------------------------------------
# argument checks
# --------------------------------------------------------------------------------------------
def _class(cls):
    c = cls.strip().upper() if isinstance(cls, str) else cls
    if c not in CLASSES:
        raise ValueError(f"aircraft class must be one of {', '.join(repr(s) for s in CLASSES)}, got {cls!r}")
    return "II-L" if c == "II" else c


def _category(category):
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
    return ROLL_TAU_MAX_S[(_category(category), _class(cls))]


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
    c, cat = _class(cls), _category(category)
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
    limits = SPIRAL_T2_MIN_S[_category(category)]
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
    c, cat = _class(cls), _category(category)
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


# --------------------------------------------------------------------------------------------
# open loop
# --------------------------------------------------------------------------------------------
def _state_index(states, prefix):
    for i, s in enumerate(states):
        if s == prefix or s.startswith(prefix + "_"):
            return i
    return None


def dutch_roll_phi_beta(A, states=("beta_rad", "p_radps", "r_radps", "phi_rad")):
    """``|phi/beta|_d``: bank-to-sideslip amplitude ratio in the Dutch roll eigenvector (rad/rad).

    Parameters
    ----------
    A : array_like
        4 x 4 lateral state matrix (1/s).
    states : sequence of str
        State names; ``beta...`` and ``phi...`` are looked up by prefix.

    Returns
    -------
    float or None
        ``None`` when ``A`` has no complex pair or the states lack beta or phi.
    """
    A = np.asarray(A, dtype=float)
    ib, ip = _state_index(states, "beta"), _state_index(states, "phi")
    if ib is None or ip is None:
        return None
    ev, vecs = np.linalg.eig(A)
    cplx = [i for i, v in enumerate(ev) if v.imag > 1e-9]
    if not cplx:
        return None
    v = vecs[:, cplx[0]]
    if abs(v[ib]) == 0:
        return math.inf
    return float(abs(v[ip]) / abs(v[ib]))


def open_loop_hq(model, cls="II", category="A"):
    """Open-loop lateral-directional modes of a linear model and their Levels.

    Parameters
    ----------
    model : dict or str or Path
        A model from :func:`flightmfsmc.plants.linear.load_linear_model` (``A``
        4 x 4 for x = beta, p, r, phi, and ``states``), or the path of such a
        file.
    cls : {"I", "II", "II-C", "II-L", "III", "IV"}
    category : {"A", "B", "C"}

    Returns
    -------
    dict
        ``modes`` (:func:`flightmfsmc.linearize.open_loop_modes`),
        ``phi_beta_ratio`` (``|phi/beta|_d``, rad/rad), ``levels`` (``roll``,
        ``dutch_roll``, ``spiral``; ``None`` where the model has no such mode),
        ``dutch_roll`` (:func:`dutch_roll_criteria`), ``level`` (the worst),
        ``cls``, ``category``.
    """
    if isinstance(model, (str, Path)):
        from .plants.linear import load_linear_model

        model = load_linear_model(model)
    c, cat = _class(cls), _category(category)
    A = np.asarray(model["A"], dtype=float)
    states = list(model.get("states", ("beta_rad", "p_radps", "r_radps", "phi_rad")))
    modes = open_loop_modes(A)
    ratio = dutch_roll_phi_beta(A, states)
    levels = {"roll": None, "dutch_roll": None, "spiral": None}
    dr = None
    if modes["roll_tau_s"] is not None:
        levels["roll"] = roll_mode_level(modes["roll_tau_s"], c, cat)
    if modes["dutch_roll_wn_radps"] is not None:
        dr = dutch_roll_criteria(modes["dutch_roll_zeta"], modes["dutch_roll_wn_radps"], c, cat, ratio)
        levels["dutch_roll"] = dr["level"]
    if modes["spiral_eigenvalue_ps"] is not None:
        levels["spiral"] = spiral_level(modes["spiral_time_to_double_s"], cat)
    known = [v for v in levels.values() if v is not None]
    return {"modes": modes, "phi_beta_ratio": ratio, "levels": levels, "dutch_roll": dr,
            "level": max(known) if known else None, "cls": cls, "category": cat}


# --------------------------------------------------------------------------------------------
# frequency responses
# --------------------------------------------------------------------------------------------
def frequency_response_from_ss(A, B, C, D, w, input=None, output=None):
    """``H(jw) = C (jw I - A)^-1 B + D`` of a continuous state-space model.

    Parameters
    ----------
    A, B, C, D : array_like
        Continuous-time matrices (n x n, n x m, q x n, q x m), e.g. a closed loop.
    w : array_like
        Frequencies (rad/s).
    input, output : int, optional
        Column of ``B`` and row of ``C``; when both are given the result is the
        single transfer function.

    Returns
    -------
    ndarray of complex
        Shape ``(q, m, len(w))``, or ``(len(w),)`` for one input and output.
    """
    A = np.atleast_2d(np.asarray(A, dtype=float))
    B = np.atleast_2d(np.asarray(B, dtype=float))
    C = np.atleast_2d(np.asarray(C, dtype=float))
    D = np.atleast_2d(np.asarray(D, dtype=float))
    w = np.atleast_1d(np.asarray(w, dtype=float))
    if input is not None:
        B, D = B[:, [input]], D[:, [input]]
    if output is not None:
        C, D = C[[output], :], D[[output], :]
    n = A.shape[0]
    H = np.empty((C.shape[0], B.shape[1], w.size), dtype=complex)
    eye = np.eye(n)
    for i, wi in enumerate(w):
        H[:, :, i] = C @ np.linalg.solve(1j * wi * eye - A, B) + D
    if input is not None and output is not None:
        return H[0, 0]
    return H


def frequency_response_from_log(t, u, y, w, detrend="initial"):
    """Frequency response ``H(jw) = Y(jw) / U(jw)`` from a sweep's time history.

    ``U`` and ``Y`` are the Fourier transforms of the whole records evaluated
    at each requested frequency by a direct sum (no FFT grid, no window):
    ``X(jw) = sum_k x_k exp(-j w t_k) dt_k``.  For a linear system at rest at
    both ends of the record (a sweep followed by a quiet tail long enough for
    the response to settle) the ratio is the system's response at ``w`` up to
    sampling effects, however short the record is against ``1/w``.

    Parameters
    ----------
    t : array_like
        Sample times (s), increasing.
    u : array_like
        Input (e.g. the pilot command), same length.
    y : array_like
        Output (e.g. the roll rate), same length.
    w : array_like
        Frequencies (rad/s) at which to estimate ``H``.
    detrend : {"initial", None}
        ``"initial"`` subtracts the first sample of ``u`` and of ``y`` (a record
        starting at a trim point); ``None`` uses the signals as they are.

    Returns
    -------
    ndarray of complex
        ``H`` at each ``w`` (output unit per input unit).

    Raises
    ------
    ValueError
        Mismatched lengths, fewer than 3 samples, non-finite samples, or an
        unknown ``detrend``.
    """
    t = np.asarray(t, dtype=float).ravel()
    u = np.asarray(u, dtype=float).ravel()
    y = np.asarray(y, dtype=float).ravel()
    w = np.atleast_1d(np.asarray(w, dtype=float))
    if not (t.size == u.size == y.size) or t.size < 3:
        raise ValueError(f"t, u and y must have the same length (>= 3), got {t.size}, {u.size}, {y.size}")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(u)) and np.all(np.isfinite(y))):
        raise ValueError("t, u and y must be finite")
    if detrend == "initial":
        u, y = u - u[0], y - y[0]
    elif detrend is not None:
        raise ValueError(f"detrend must be 'initial' or None, got {detrend!r}")
    dt = np.diff(t)
    weights = np.gradient(t) if np.ptp(dt) > 1e-9 * abs(dt.mean()) else np.ones_like(t)
    uw, yw = u * weights, y * weights
    H = np.empty(w.size, dtype=complex)
    for i, wi in enumerate(w):
        e = np.exp(-1j * wi * t)
        H[i] = (e @ yw) / (e @ uw)
    return H


# --------------------------------------------------------------------------------------------
# LOES fits
# --------------------------------------------------------------------------------------------
def _first_order(x, w):
    """Gain (dB) and phase (deg) of ``K e^(-tau s)/(s + 1/T)``, x = (ln K, ln T, tau)."""
    lnK, lnT, tau = x
    a = math.exp(-lnT)
    gain = 20.0 * lnK / math.log(10.0) - 10.0 * np.log10(w * w + a * a)
    phase = np.degrees(-np.arctan2(w, a) - tau * w)
    return gain, phase


def _second_order(x, w):
    """Gain (dB) and phase (deg) of ``K wn^2 e^(-tau s)/(s^2 + 2 zeta wn s + wn^2)``, x = (ln K, ln wn, zeta, tau)."""
    lnK, lnwn, zeta, tau = x
    wn = math.exp(lnwn)
    re, im = wn * wn - w * w, 2.0 * zeta * wn * w
    gain = 20.0 * lnK / math.log(10.0) + 20.0 * np.log10(wn * wn) - 10.0 * np.log10(re * re + im * im)
    phase = np.degrees(-np.arctan2(im, re) - tau * w)
    return gain, phase


def _prepare(w, H, band):
    w = np.atleast_1d(np.asarray(w, dtype=float))
    H = np.atleast_1d(np.asarray(H, dtype=complex))
    if w.shape != H.shape:
        raise ValueError(f"w and H must have the same shape, got {w.shape} and {H.shape}")
    if band is not None:
        lo, hi = band
        keep = (w >= lo * (1 - 1e-12)) & (w <= hi * (1 + 1e-12))
        w, H = w[keep], H[keep]
    order = np.argsort(w)
    w, H = w[order], H[order]
    if w.size < 4:
        raise ValueError(f"need at least 4 frequency samples in the band {band} rad/s, got {w.size}")
    if not (np.all(np.isfinite(H)) and np.all(H != 0) and np.all(w > 0)):
        raise ValueError("H must be finite and non-zero at positive frequencies")
    # sign from the lowest frequency (a LOES has a positive gain K): a reversed channel is flipped
    sign = -1.0 if H[0].real < 0 else 1.0
    Hs = sign * H
    phase = np.degrees(np.unwrap(np.angle(Hs)))
    phase -= 360.0 * np.round(phase[0] / 360.0)
    return w, H, sign, 20.0 * np.log10(np.abs(Hs)), phase


def _fit(model, starts, lower, upper, w, gain_db, phase_deg, n_refine):
    from scipy.optimize import least_squares

    sw = math.sqrt(PHASE_WEIGHT)

    def resid(x):
        g, p = model(x, w)
        return np.concatenate([g - gain_db, sw * (p - phase_deg)])

    lower, upper = np.asarray(lower, float), np.asarray(upper, float)
    scored = []
    for x0 in starts:
        x0 = np.clip(np.asarray(x0, dtype=float), lower, upper)
        # the gain offset is linear in ln K: start at its optimum
        g, _ = model(x0, w)
        x0[0] += float(np.mean(gain_db - g)) * math.log(10.0) / 20.0
        x0 = np.clip(x0, lower, upper)
        scored.append((float(np.sum(resid(x0) ** 2)), x0))
    scored.sort(key=lambda s: s[0])
    best = None
    for _, x0 in scored[:n_refine]:
        r = least_squares(resid, x0, bounds=(lower, upper), method="trf", x_scale="jac",
                          xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=4000)
        if best is None or r.cost < best.cost:
            best = r
    g, p = model(best.x, w)
    return best, g - gain_db, p - phase_deg


def _result(form, params, w, H, sign, gain_err, phase_err, best, H_fit):
    J = float(np.sum(gain_err ** 2) + PHASE_WEIGHT * np.sum(phase_err ** 2))
    n = int(w.size)
    out = {"form": form, **params, "cost": 20.0 * J / n, "J": J, "n": n,
           "w_radps": w, "H": H, "H_fit": H_fit, "gain_error_db": gain_err, "phase_error_deg": phase_err,
           "success": bool(best.success), "nfev": int(best.nfev)}
    out["sign"] = sign
    return out


def fit_roll_loes(w_radps, H, band=LOES_BAND_RADPS, tau_bounds_s=(0.0, 1.0), n_refine=6):
    """Fit the roll LOES ``K e^(-tau s) / (s + 1/T_R)`` to frequency-response samples.

    Minimizes the spec's cost ``J = sum (gain error dB)^2 + 0.0175 sum (phase
    error deg)^2`` (section "Low-order equivalent systems (LOES)") with
    ``scipy.optimize.least_squares`` from the best few of a grid of starting
    values (``T_R`` 0.03-10 s, ``tau`` 0-0.3 s, ``K`` at its optimum for each).
    The data phase is unwrapped and taken within +-180 deg at the lowest
    frequency; a response whose real part is negative there is fitted with
    its sign reversed and reported with a negative ``K``.

    Parameters
    ----------
    w_radps : array_like
        Frequencies (rad/s).
    H : array_like of complex
        Response samples at ``w_radps`` (e.g. p/p_cmd, (rad/s)/(rad/s)).
    band : tuple of float or None
        Frequencies used (rad/s), the spec's 0.1-10 by default; ``None`` for all.
    tau_bounds_s : tuple of float
        Bounds of the equivalent delay (s).
    n_refine : int
        Number of starting points refined by least squares.

    Returns
    -------
    dict
        ``K`` (numerator gain, unit of ``H`` times rad/s), ``T_R_s`` (s),
        ``tau_s`` (s), ``dc_gain`` (``K T_R``), ``cost`` (``20 J / n``; below
        about 10 very good, below about 100 acceptable), ``J``, ``n``,
        ``w_radps``, ``H`` (the samples fitted), ``H_fit`` (the LOES at those
        frequencies), ``gain_error_db``, ``phase_error_deg`` (fit minus data),
        ``success``, ``nfev``, ``form`` (``"first_order"``).
    """
    w, Hb, sign, gain_db, phase_deg = _prepare(w_radps, H, band)
    lo_tau, hi_tau = tau_bounds_s
    starts = [(0.0, math.log(T), tau) for T in (0.03, 0.1, 0.3, 1.0, 3.0, 10.0)
              for tau in (lo_tau, 0.03, 0.1, 0.3)]
    lower = (-np.inf, math.log(1e-4), lo_tau)
    upper = (np.inf, math.log(1e4), hi_tau)
    best, ge, pe = _fit(_first_order, starts, lower, upper, w, gain_db, phase_deg, n_refine)
    lnK, lnT, tau = best.x
    K, T = sign * math.exp(lnK), math.exp(lnT)
    H_fit = K * np.exp(-1j * w * tau) / (1j * w + 1.0 / T)
    return _result("first_order", {"K": K, "T_R_s": T, "tau_s": float(tau), "dc_gain": K * T},
                   w, Hb, sign, ge, pe, best, H_fit)


def fit_second_order_loes(w_radps, H, band=LOES_BAND_RADPS, tau_bounds_s=(0.0, 1.0), zeta_bounds=(0.0, 20.0),
                          n_refine=8):
    """Fit ``K wn^2 e^(-tau s) / (s^2 + 2 zeta wn s + wn^2)`` to frequency-response samples.

    The equivalent Dutch roll (``zeta``, ``wn``) and delay of a yaw-rate
    response r/r_cmd.  Same cost, phase handling and optimizer as
    :func:`fit_roll_loes`; starting values on a grid of ``wn`` (0.2-20 rad/s),
    ``zeta`` (0.05-2) and ``tau`` (0-0.3 s).

    Parameters
    ----------
    w_radps : array_like
        Frequencies (rad/s).
    H : array_like of complex
        Response samples.
    band : tuple of float or None
        Frequencies used (rad/s), default 0.1-10.
    tau_bounds_s : tuple of float
        Bounds of the delay (s).
    zeta_bounds : tuple of float
        Bounds of the damping ratio.
    n_refine : int
        Number of starting points refined by least squares.

    Returns
    -------
    dict
        ``K`` (DC gain, unit of ``H``), ``zeta``, ``wn_radps``, ``tau_s``,
        ``cost`` (``20 J / n``), ``J``, ``n``, ``w_radps``, ``H``, ``H_fit``,
        ``gain_error_db``, ``phase_error_deg``, ``success``, ``nfev``, ``form``
        (``"second_order"``).
    """
    w, Hb, sign, gain_db, phase_deg = _prepare(w_radps, H, band)
    lo_tau, hi_tau = tau_bounds_s
    starts = [(0.0, math.log(wn), z, tau) for wn in np.geomspace(0.2, 20.0, 9)
              for z in (0.05, 0.2, 0.5, 0.9, 2.0) for tau in (lo_tau, 0.05, 0.2)]
    lower = (-np.inf, math.log(1e-3), zeta_bounds[0], lo_tau)
    upper = (np.inf, math.log(1e3), zeta_bounds[1], hi_tau)
    best, ge, pe = _fit(_second_order, starts, lower, upper, w, gain_db, phase_deg, n_refine)
    lnK, lnwn, zeta, tau = best.x
    K, wn = sign * math.exp(lnK), math.exp(lnwn)
    s = 1j * w
    H_fit = K * wn * wn * np.exp(-s * tau) / (s * s + 2.0 * zeta * wn * s + wn * wn)
    return _result("second_order", {"K": K, "zeta": float(zeta), "wn_radps": wn, "tau_s": float(tau)},
                   w, Hb, sign, ge, pe, best, H_fit)


# --------------------------------------------------------------------------------------------
# time to bank
# --------------------------------------------------------------------------------------------
def time_to_bank(t, phi_rad, target_rad):
    """First time at which the bank-angle change ``|phi - phi(0)|`` reaches ``target_rad``.

    Linear interpolation between the two samples that bracket the crossing.

    Parameters
    ----------
    t : array_like
        Times (s), increasing; the answer is on this clock (subtract the
        command's start time for a time from the command).
    phi_rad : array_like
        Bank angle (rad); ``phi(0)`` is its first sample.
    target_rad : float
        Bank-angle change (rad), positive.

    Returns
    -------
    float
        Time (s), NaN if the change is never reached.

    Raises
    ------
    ValueError
        Mismatched lengths, or a target that is not positive and finite.
    """
    t = np.asarray(t, dtype=float).ravel()
    phi = np.asarray(phi_rad, dtype=float).ravel()
    target = float(target_rad)
    if t.size != phi.size:
        raise ValueError(f"t and phi_rad must have the same length, got {t.size} and {phi.size}")
    if not (math.isfinite(target) and target > 0):
        raise ValueError(f"target_rad must be positive and finite (rad), got {target_rad!r}")
    if t.size == 0:
        return math.nan
    d = np.abs(phi - phi[0])
    hit = np.flatnonzero(d >= target)
    if hit.size == 0:
        return math.nan
    k = int(hit[0])
    if k == 0 or d[k] == target:
        return float(t[k])
    d0, d1 = d[k - 1], d[k]
    return float(t[k - 1] + (target - d0) / (d1 - d0) * (t[k] - t[k - 1]))


# --------------------------------------------------------------------------------------------
# closed loop from runs
# --------------------------------------------------------------------------------------------
def _axis(y_name):
    """``"roll"`` for a roll-rate output (p...), ``"yaw"`` for a yaw-rate output (r...), else ``None``."""
    if y_name == "p" or y_name.startswith("p_"):
        return "roll"
    if y_name == "r" or y_name.startswith("r_"):
        return "yaw"
    return None


def _load_config(scenario, overrides, source=None):
    """``(resolved config, path)`` of a scenario file, or of a parsed document from ``source``."""
    from . import scenario as scn

    if isinstance(scenario, dict):
        path = Path(source) if source else None
        return scn.resolve(scn.apply_overrides(scenario, overrides, path), path), path
    cfg, path = scn.load(scenario, overrides)
    return cfg, path


def _channel_name(cfg, channel, file):
    chans = cfg["channels"]
    if channel in chans:
        return channel
    by_y = [n for n, c in chans.items() if c["y"] == channel]
    if by_y:
        return by_y[0]
    raise ValueError(f"{file}: channel must be one of the scenario's channels ({', '.join(chans)}) or their "
                     f"outputs ({', '.join(c['y'] for c in chans.values())}), got {channel!r}")


def _toml_value(v):
    if isinstance(v, str):
        return '"' + v + '"'
    return repr(float(v))


def _signals_override(name, signals):
    items = ["{" + ", ".join(f"{k} = {_toml_value(v)}" for k, v in s.items()) + "}" for s in signals]
    return f"channels.{name}.command.signals=[" + ", ".join(items) + "]"


def _filter_dc_gain(cmd):
    if cmd["filter"] == "second_order" and cmd["numerator"] == "printed":
        return cmd["gain"] / cmd["wn_radps"]
    return cmd["gain"] if cmd["filter"] != "none" else 1.0


def _command_magnitude(cfg, name):
    """Largest |amplitude| of a channel's step/pulse/doublet/sine/chirp signals; of all channels if it has none."""
    def mag(ch):
        return max([abs(s.get("amplitude", 0.0)) for s in ch["command"]["signals"]] + [0.0])

    own = mag(cfg["channels"][name]) * abs(_filter_dc_gain(cfg["channels"][name]["command"]))
    if own > 0:
        return own
    return max(mag(c) * abs(_filter_dc_gain(c["command"])) for c in cfg["channels"].values())


def closed_loop_hq_from_run(scenario, channel, overrides=(), *, source=None, form=None, amplitude=None,
                            amplitude_fraction=0.2, w_band_radps=LOES_BAND_RADPS, sweep_margin=1.25,
                            duration_s=120.0, lead_s=1.0, tail_s=10.0, reference="pilot", n_freq=30,
                            cls="II", category="A", tau_bounds_s=(0.0, 1.0), max_halvings=4):
    """Closed-loop LOES of one channel from a frequency-sweep run of a scenario.

    The scenario is run (any plant, JSBSim included, through
    :func:`flightmfsmc.runner.run_scenario`) with that channel's command
    replaced by a log sweep (:class:`flightmfsmc.commands.Chirp`) from
    ``w_band[0] / sweep_margin`` to ``w_band[1] * sweep_margin`` rad/s over
    ``duration_s``, started after ``lead_s`` and followed by a quiet
    ``tail_s``; every other channel is commanded to zero.  The frequency
    response ``H = y / y_cmd`` is estimated with
    :func:`frequency_response_from_log` at ``n_freq`` log-spaced frequencies of
    the band and fitted with :func:`fit_roll_loes` (roll-rate channels, p...)
    or :func:`fit_second_order_loes` (yaw-rate channels, r...).  The fit is
    about the linear response: when any actuator reaches its position or rate
    limit during the sweep, the amplitude is halved and the run repeated (at
    most ``max_halvings`` times).

    ``y_cmd`` is, by default (``reference="pilot"``), the pilot command: the
    sweep itself, before the scenario's command filter.  The filter is part of
    the flight-control system the pilot flies (thesis 3.3.3-3.3.4: it sets
    the desired handling), so the fit scores aircraft + control law + filter,
    and a law that tracks its filter perfectly shows the filter's own
    ``T_R`` (or ``zeta``, ``wn``) and a near-zero delay.  ``reference=
    "desired"`` uses the filtered desired output (``<y>_ref``) and scores the
    tracking loop alone (near unity gain for a law that tracks well, which a
    first-order LOES does not describe: its ``T_R`` then runs to the lower
    bound, 1e-4 s).

    Parameters
    ----------
    scenario : str, Path or dict
        Scenario file, or a parsed scenario document (paths in it absolute or
        relative to ``source``).
    channel : str
        Channel name (e.g. ``"aileron"``) or its controlled output (``"p_radps"``).
    overrides : sequence of str
        ``key.path=value`` overrides applied before the sweep's own.
    source : str or Path, optional
        The file a parsed document came from (for messages and relative paths).
    form : {"first_order", "second_order"}, optional
        LOES form; default from the output (p: first order, r: second order).
    amplitude : float, optional
        Sweep amplitude (pilot-command unit); default ``amplitude_fraction``
        times the scenario's command magnitude for the channel (its largest
        signal amplitude times the filter's DC gain; for a channel commanded to
        zero, that of the other channels).
    amplitude_fraction : float
        See ``amplitude``.
    w_band_radps : tuple of float
        Fit band (rad/s), the spec's 0.1-10.
    sweep_margin : float
        The sweep extends this factor beyond each end of the band.
    duration_s, lead_s, tail_s : float
        Sweep length, quiet time before and after (s).
    reference : {"pilot", "desired"}
        The ``y_cmd`` of ``H = y / y_cmd`` (see above).
    n_freq : int
        Number of log-spaced frequencies of the fit.
    cls, category : str
        Class and category for the Levels.
    tau_bounds_s : tuple of float
        Bounds of the fitted delay (s).
    max_halvings : int
        Largest number of amplitude halvings against actuator saturation.

    Returns
    -------
    dict
        ``scenario``, ``channel``, ``y``, ``axis`` (``"roll"``/``"yaw"``),
        ``form``, ``reference``, ``amplitude`` (the one used),
        ``amplitude_halvings``, ``saturated`` (text naming the actuator limits
        still reached at the last amplitude, else ``None``), ``sweep`` (the chirp's fields),
        ``fit`` (the fit dict, with the data and fit arrays ``w_radps``, ``H``,
        ``H_fit`` for a Bode overlay), ``levels`` (``roll_mode`` or
        ``dutch_roll``, ``time_delay``), ``level`` (worst), ``wall_s`` (wall
        time of the sweep runs, s), ``status``.

    Raises
    ------
    flightmfsmc.errors.ScenarioError
        Bad scenario or overrides.
    ValueError
        Unknown channel, form or reference.
    RuntimeError
        The sweep run stopped early (the reason is in the message).
    """
    from .runner import run_scenario

    if reference not in ("pilot", "desired"):
        raise ValueError(f"reference must be 'pilot' or 'desired', got {reference!r}")
    c, cat = _class(cls), _category(category)
    cfg, path = _load_config(scenario, overrides, source)
    name = _channel_name(cfg, channel, path)
    y_name = cfg["channels"][name]["y"]
    axis = _axis(y_name)
    if form is None:
        form = {"roll": "first_order", "yaw": "second_order"}.get(axis)
        if form is None:
            raise ValueError(f"form must be given ('first_order' or 'second_order') for output {y_name!r} "
                             "(roll-rate outputs p... and yaw-rate outputs r... choose it themselves)")
    if form not in ("first_order", "second_order"):
        raise ValueError(f"form must be 'first_order' or 'second_order', got {form!r}")
    if amplitude is None:
        amplitude = amplitude_fraction * _command_magnitude(cfg, name)
        if not amplitude > 0:
            raise ValueError(f"{path}: no command magnitude to scale the sweep from; give amplitude")
    lo, hi = w_band_radps
    halvings, wall = 0, 0.0
    while True:
        sweep = {"type": "chirp", "amplitude": float(amplitude), "w_start_radps": lo / sweep_margin,
                 "w_end_radps": hi * sweep_margin, "duration_s": float(duration_s), "t_start_s": float(lead_s)}
        ovr = list(overrides) + [_signals_override(name, [sweep])]
        ovr += [_signals_override(other, []) for other in cfg["channels"] if other != name]
        ovr.append(f"run.t_final_s={lead_s + duration_s + tail_s!r}")
        t0 = time.perf_counter()
        out = run_scenario(scenario if isinstance(scenario, dict) else path, ovr, figures=False, source=path)
        wall += time.perf_counter() - t0
        saturated = _saturation(out) if out.summary["status"] == "ok" else None
        if (out.summary["status"] == "ok" and saturated is None) or halvings >= max_halvings:
            break
        amplitude, halvings = amplitude / 2.0, halvings + 1
    if out.summary["status"] != "ok":
        raise RuntimeError(f"{path}: the sweep run on channel {name!r} (amplitude {amplitude:.4g}) stopped: "
                           f"{out.summary['reason']}")
    log = out.log
    t = log["t_s"].to_numpy()
    y = log[y_name].to_numpy()
    if reference == "pilot":
        ch = next(ch for ch in out.setup.channels if ch.name == name)
        every = out.setup.config["run"]["controller_every"]
        t_held = (log["k"].to_numpy() // every) * every * out.setup.plant.dt
        u = ch.reference.signal.value(t_held)
    else:
        u = log[f"{y_name}_ref"].to_numpy()
    w = np.geomspace(lo, hi, n_freq)
    H = frequency_response_from_log(t, u, y, w)
    if form == "first_order":
        fit = fit_roll_loes(w, H, w_band_radps, tau_bounds_s)
        levels = {"roll_mode": roll_mode_level(fit["T_R_s"], c, cat), "time_delay": time_delay_level(fit["tau_s"])}
    else:
        fit = fit_second_order_loes(w, H, w_band_radps, tau_bounds_s)
        levels = {"dutch_roll": dutch_roll_level(fit["zeta"], fit["wn_radps"], c, cat),
                  "time_delay": time_delay_level(fit["tau_s"])}
    return {"scenario": str(path), "channel": name, "y": y_name, "axis": axis, "form": form,
            "reference": reference, "amplitude": float(amplitude), "amplitude_halvings": halvings,
            "saturated": saturated, "sweep": sweep, "fit": fit, "levels": levels,
            "level": max(levels.values()), "wall_s": wall, "status": out.summary["status"]}


def _saturation(out):
    """Which actuator of a run reached its position or rate limit, as text; ``None`` if none did."""
    hits = []
    dt = out.setup.plant.dt
    for name, act in zip(out.setup.plant.input_names, out.setup.actuators):
        d = out.log[name].to_numpy()
        if math.isfinite(act.position_limit) and np.any(np.abs(d) >= act.position_limit * (1 - 1e-9)):
            hits.append(f"{name} at its position limit {act.position_limit:g}")
        if math.isfinite(act.rate_limit_ps) and d.size > 1 and \
                np.any(np.abs(np.diff(d)) >= act.rate_limit_ps * dt * (1 - 1e-9)):
            hits.append(f"{name} at its rate limit {act.rate_limit_ps:g}/s")
    return "; ".join(hits) or None


def closed_loop_time_to_bank(scenario, overrides=(), *, cls="II", category="A", rate_cmd_radps=None,
                             lead_s=0.5):
    """Time to bank through the roll-performance table's angle, from a roll-rate step run.

    The scenario's roll-rate channel (output p...) is commanded a step of
    ``rate_cmd_radps`` at ``lead_s`` (every other channel zero) on a plant that
    integrates the bank angle (an output named phi...); the time is counted
    from the step.  The default step is twice the average roll rate the
    Level 1 time needs (Class II-L Category A: 2 x 45 deg / 1.4 s = 1.12
    rad/s), large enough for a law that tracks its command filter to meet
    Level 1 and to reach a plant's control-authority limit where it has one;
    the run lasts twice the Level 3 time.  A run that stops after the angle
    is reached (e.g. at a plant's bank limit) still counts.

    Parameters
    ----------
    scenario : str or Path
        Scenario file.
    overrides : sequence of str
        Applied before the step's own.
    cls : {"I", "II", "II-L"}
    category : {"A", "B", "C"}
    rate_cmd_radps : float, optional
        Step of the roll-rate command (pilot command, rad/s).
    lead_s : float
        Time of the step (s).

    Returns
    -------
    dict
        ``bank_deg`` (the table's angle), ``limits_s`` (Levels 1-3), ``time_s``
        (NaN if never reached), ``level``, ``rate_cmd_radps``, ``channel``,
        ``phi`` (output name), ``status``, ``reason``, ``wall_s``, ``t_s`` and
        ``phi_rad`` (the run's arrays, for a figure).

    Raises
    ------
    ValueError
        No roll-rate channel, no bank-angle output, or a class the table does
        not cover.
    """
    from . import scenario as scn
    from .runner import run_scenario

    bank_deg, limits = time_to_bank_requirement(cls, category)
    cfg, path = _load_config(scenario, overrides)
    roll = [n for n, c in cfg["channels"].items() if _axis(c["y"]) == "roll"]
    if not roll:
        raise ValueError(f"{path}: no roll-rate channel (an output p...) to command")
    name = roll[0]
    setup = scn.build(cfg, path)
    phis = [o for o in setup.plant.output_names if o == "phi" or o.startswith("phi_")]
    if not phis:
        raise ValueError(f"{path}: the plant has no bank-angle output (phi...)")
    if rate_cmd_radps is None:
        rate_cmd_radps = 2.0 * math.radians(bank_deg) / limits[0]
    dc = _filter_dc_gain(cfg["channels"][name]["command"])
    step = {"type": "step", "amplitude": float(rate_cmd_radps) / dc, "t_start_s": float(lead_s)}
    ovr = list(overrides) + [_signals_override(name, [step])]
    ovr += [_signals_override(other, []) for other in cfg["channels"] if other != name]
    ovr.append(f"run.t_final_s={lead_s + 2.0 * limits[2]!r}")
    t0 = time.perf_counter()
    out = run_scenario(path, ovr, figures=False)
    wall = time.perf_counter() - t0
    t = out.log["t_s"].to_numpy()
    phi = out.log[phis[0]].to_numpy()
    after = t >= lead_s - 1e-12
    tb = time_to_bank(t[after] - lead_s, phi[after], math.radians(bank_deg))
    return {"bank_deg": bank_deg, "limits_s": limits, "time_s": tb,
            "level": time_to_bank_level(tb, cls, category), "rate_cmd_radps": float(rate_cmd_radps),
            "channel": name, "phi": phis[0], "status": out.summary["status"], "reason": out.summary["reason"],
            "wall_s": wall, "t_s": t, "phi_rad": phi}


# --------------------------------------------------------------------------------------------
# report
# --------------------------------------------------------------------------------------------
@dataclass
class HQReport:
    """What :func:`hq_report` returns.

    Attributes
    ----------
    target : str
        The file scored.
    kind : str
        ``"linear_model"``, ``"jsbsim_aircraft"`` or ``"scenario"``.
    cls, category : str
    rows : list of dict
        The table (keys :data:`ROW_KEYS`), as written to ``hq.csv``.
    level : int or None
        Worst Level over the rows; for a scenario, over the closed-loop and
        time-to-bank rows (its plant's open-loop rows are for reference).
    open_loop : dict or None
        :func:`open_loop_hq` of the model (of a scenario's linear plant too).
    closed_loop : dict
        Channel name -> :func:`closed_loop_hq_from_run` result (with the Bode
        arrays ``fit["w_radps"]``, ``fit["H"]``, ``fit["H_fit"]``).
    time_to_bank : dict or None
        :func:`closed_loop_time_to_bank` result.
    files : dict
        ``"md"`` and ``"csv"`` paths when written.
    wall_s : float
        Wall time of the whole report (s).
    """

    target: str
    kind: str
    cls: str
    category: str
    rows: list
    level: int | None
    open_loop: dict | None = None
    closed_loop: dict = field(default_factory=dict)
    time_to_bank: dict | None = None
    files: dict = field(default_factory=dict)
    wall_s: float = 0.0


ROW_KEYS = ("section", "quantity", "value", "unit", "requirement", "level", "fit_cost", "note")


def _row(section, quantity, value, unit="", requirement="", level=None, fit_cost=None, note=""):
    return {"section": section, "quantity": quantity, "value": value, "unit": unit, "requirement": requirement,
            "level": level, "fit_cost": fit_cost, "note": note}


def _lims(limits, op):
    return f"{op} " + " / ".join(f"{v:g}" for v in limits) + " (L1/L2/L3)"


def _open_loop_rows(hq, section):
    m, c, cat = hq["modes"], hq["cls"], hq["category"]
    rows = []
    if m["roll_tau_s"] is not None:
        rows.append(_row(section, "roll-mode time constant tau_R", m["roll_tau_s"], "s",
                         _lims(roll_mode_limits(c, cat), "<="), hq["levels"]["roll"],
                         note="table: roll-mode time constant"))
    if hq["dutch_roll"] is not None:
        dr = hq["dutch_roll"]
        mins = dr["minimums"]
        rows.append(_row(section, "Dutch roll damping zeta_d", m["dutch_roll_zeta"], "",
                         _lims([r[0] for r in mins], ">="), dr["zeta_level"], note="table: Dutch roll minimums"))
        rows.append(_row(section, "Dutch roll frequency w_nd", m["dutch_roll_wn_radps"], "rad/s",
                         _lims([r[2] for r in mins], ">="), dr["wn_level"], note="table: Dutch roll minimums"))
        x = dr["x_radps2"]
        raise_note = (f"w_nd^2 |phi/beta|_d = {x:.3g} (rad/s)^2" + (" > 20: minimums raised" if x > 20 else " <= 20")
                      if x is not None else "no |phi/beta|_d: no raise")
        rows.append(_row(section, "Dutch roll zeta_d w_nd", dr["zeta_wn_radps"], "rad/s",
                         _lims([r[1] for r in mins], ">="), dr["zeta_wn_level"], note=raise_note))
        if hq["phi_beta_ratio"] is not None:
            rows.append(_row(section, "Dutch roll |phi/beta|_d", hq["phi_beta_ratio"], "rad/rad",
                             note="eigenvector of the Dutch roll"))
        rows.append(_row(section, "Dutch roll (all minimums)", None, "", "", dr["level"]))
    if m["spiral_eigenvalue_ps"] is not None:
        t2 = m["spiral_time_to_double_s"]
        lims = SPIRAL_T2_MIN_S[cat]
        note = (f"unstable, lambda = {m['spiral_eigenvalue_ps']:.5g} 1/s" if t2 is not None
                else f"stable, lambda = {m['spiral_eigenvalue_ps']:.5g} 1/s (Level 1)")
        rows.append(_row(section, "spiral time to double", t2 if t2 is not None else math.inf, "s",
                         _lims(lims, ">="), hq["levels"]["spiral"], note=note))
    rows.append(_row(section, "open-loop overall", None, "", "", hq["level"], note="worst of the modes"))
    return rows


def _closed_loop_rows(res, c, cat):
    fit = res["fit"]
    section = f"closed loop {res['y']}/cmd ({res['channel']})"
    ref = "pilot command (before the command filter)" if res["reference"] == "pilot" else "filtered desired rate"
    note = f"LOES fit 0.1-10 rad/s, y_cmd = {ref}, sweep amplitude {res['amplitude']:.4g}"
    if res["amplitude_halvings"]:
        note += f" (halved {res['amplitude_halvings']} x against actuator saturation)"
    if res["saturated"]:
        note += f"; still saturated: {res['saturated']}"
    rows = []
    if res["form"] == "first_order":
        rows.append(_row(section, "equivalent roll-mode time constant T_R", fit["T_R_s"], "s",
                         _lims(roll_mode_limits(c, cat), "<="), res["levels"]["roll_mode"], fit["cost"], note))
        rows.append(_row(section, "LOES gain K (K e^-tau s/(s + 1/T_R))", fit["K"], "1/s", fit_cost=fit["cost"],
                         note=f"DC gain K T_R = {fit['dc_gain']:.4g}"))
    else:
        lv = dutch_roll_criteria(fit["zeta"], fit["wn_radps"], c, cat)
        mins = lv["minimums"]
        rows.append(_row(section, "equivalent damping zeta", fit["zeta"], "", _lims([r[0] for r in mins], ">="),
                         lv["zeta_level"], fit["cost"], note))
        rows.append(_row(section, "equivalent frequency w_n", fit["wn_radps"], "rad/s",
                         _lims([r[2] for r in mins], ">="), lv["wn_level"], fit["cost"]))
        rows.append(_row(section, "equivalent zeta w_n", lv["zeta_wn_radps"], "rad/s",
                         _lims([r[1] for r in mins], ">="), lv["zeta_wn_level"], fit["cost"],
                         "Dutch roll minimums without the |phi/beta| raise"))
        rows.append(_row(section, "LOES DC gain K", fit["K"], "", fit_cost=fit["cost"]))
    rows.append(_row(section, "equivalent time delay tau", fit["tau_s"], "s", _lims(TIME_DELAY_MAX_S, "<="),
                     res["levels"]["time_delay"], fit["cost"],
                     "spec: equivalent time delay (roll)" + ("" if res["form"] == "first_order"
                                                              else ", applied to yaw")))
    quality = ("very good" if fit["cost"] < LOES_COST_GOOD else "acceptable" if fit["cost"] < LOES_COST_ACCEPTABLE
               else "poor: the Levels are doubtful")
    rows.append(_row(section, "LOES fit cost 20 J/n", fit["cost"], "", "< 10 very good, < 100 acceptable", None,
                     fit["cost"], quality))
    rows.append(_row(section, "closed-loop overall", None, "", "", res["level"], fit["cost"],
                     f"sweep run {res['wall_s']:.2f} s wall"))
    return rows


def _classify_target(path):
    from .errors import ScenarioError
    from .scenario import read_toml

    if not Path(path).is_file():
        raise ScenarioError(path, None, "an existing linear aircraft, JSBSim aircraft or scenario file")
    doc = read_toml(path)
    if "model" in doc:
        return "linear_model"
    if "jsbsim" in doc:
        return "jsbsim_aircraft"
    if "plant" in doc or "extends" in doc:
        return "scenario"
    raise ScenarioError(path, None, "a linear aircraft file ([model]), a JSBSim aircraft file ([jsbsim]) or a "
                        "scenario file ([plant], [channels], [controller])", sorted(doc))


def _fmt(v):
    if v is None:
        return ""
    if isinstance(v, float):
        if math.isnan(v):
            return "NaN"
        if math.isinf(v):
            return "inf"
        return f"{v:.4g}"
    return str(v)


def write_hq_files(report, out_dir):
    """Write ``hq.md`` and ``hq.csv`` of an :class:`HQReport` into ``out_dir``; return their paths."""
    d = Path(out_dir)
    d.mkdir(parents=True, exist_ok=True)
    csv_path, md_path = d / "hq.csv", d / "hq.md"
    with csv_path.open("w", newline="") as f:
        wr = csv.DictWriter(f, fieldnames=ROW_KEYS)
        wr.writeheader()
        for r in report.rows:
            wr.writerow({k: ("" if r[k] is None else repr(r[k]) if isinstance(r[k], float) else r[k])
                         for k in ROW_KEYS})
    lines = [f"# Handling qualities: {Path(report.target).name}", "",
             f"Target: `{report.target}` ({report.kind.replace('_', ' ')}); Class {report.cls}, "
             f"Category {report.category}; criteria: {SPEC}.", "",
             f"Overall Level: **{report.level if report.level is not None else '-'}** "
             "(4 means worse than Level 3"
             + ("; closed loop and time to bank, the plant's open-loop rows are for reference" if
                report.kind == "scenario" else "") + ").", "",
             "| " + " | ".join(ROW_KEYS) + " |", "|" + "---|" * len(ROW_KEYS)]
    for r in report.rows:
        lines.append("| " + " | ".join(_fmt(r[k]).replace("|", "\\|") for k in ROW_KEYS) + " |")
    lines += ["", "Levels: a value exactly on a boundary meets that Level. Class II reads as II-L where the "
              "tables split it.", ]
    if report.closed_loop:
        lines.append("Closed loop: H = y / y_cmd from a log frequency sweep run on one channel (the others "
                     "commanded to zero), y_cmd the pilot command before the scenario's command filter, fitted "
                     "with the LOES of the spec (J = sum dB^2 + 0.0175 sum deg^2, reported as 20 J/n).")
    lines.append("")
    md_path.write_text("\n".join(lines))
    return {"md": md_path, "csv": csv_path}


def hq_report(target, cls="II", category="A", out_dir=None, *, overrides=(), duration_s=120.0, n_freq=30,
              bank=True):
    """Handling-quality table of a linear aircraft, a JSBSim aircraft or a scenario.

    * Linear aircraft file (``[model]``, e.g. ``aircraft/thesis_lateral.toml``):
      the open-loop modes and Levels (:func:`open_loop_hq`).
    * JSBSim aircraft file (``[jsbsim]``): linearized at its trim point with
      :func:`flightmfsmc.linearize.linearize`, then as a linear model.
    * Scenario file: the closed-loop LOES of every roll-rate (p...) and
      yaw-rate (r...) channel from a sweep run each
      (:func:`closed_loop_hq_from_run`, y_cmd the pilot command before the
      command filter), the time to bank through the table's angle (0 to 45 deg
      for Class II) when the plant has a bank-angle output and the class is
      covered by the table (:func:`closed_loop_time_to_bank`), and the
      open-loop modes of the plant when it is a 4-state lateral linear model.
      A run that stops early gives a row with the reason instead of numbers.

    Parameters
    ----------
    target : str or Path
        The file.
    cls : {"I", "II", "II-C", "II-L", "III", "IV"}
        Aircraft class (default II: business jets).
    category : {"A", "B", "C"}
        Flight-phase category (default A).
    out_dir : str or Path, optional
        When given, ``hq.md`` and ``hq.csv`` are written there (created if needed).
    overrides : sequence of str
        Scenario overrides (``key.path=value``) for every run.
    duration_s : float
        Sweep length (s).
    n_freq : int
        Frequencies of the LOES fits.
    bank : bool
        Run the time-to-bank step (scenarios).

    Returns
    -------
    HQReport
        ``rows`` (the table), ``level`` (worst; for a scenario, of the closed
        loop and time to bank), the results behind them and the files written.

    Raises
    ------
    flightmfsmc.errors.ScenarioError
        Missing or unreadable file, a file of another kind, bad overrides.
    ValueError
        Unknown class or category.
    """
    t0 = time.perf_counter()
    c, cat = _class(cls), _category(category)
    path = Path(target)
    kind = _classify_target(path)
    rows, open_hq, closed, bank_res = [], None, {}, None
    if kind in ("linear_model", "jsbsim_aircraft"):
        if kind == "linear_model":
            from .plants.linear import load_linear_model

            model = load_linear_model(path)
        else:
            from .linearize import linearize

            model = linearize(path)
        open_hq = open_loop_hq(model, cls, cat)
        rows += _open_loop_rows(open_hq, "open loop")
    else:
        from . import scenario as scn

        cfg, spath = _load_config(path, overrides)
        setup = scn.build(cfg, spath)
        plant = setup.plant
        A = getattr(plant, "A", None)
        states = list(getattr(plant, "state_names", ()))
        if A is not None and np.shape(A) == (4, 4) and _state_index(states, "beta") is not None \
                and _state_index(states, "phi") is not None:
            open_hq = open_loop_hq({"A": A, "states": states}, cls, cat)
            rows += _open_loop_rows(open_hq, f"open loop (plant {getattr(plant, 'name', '')})")
        for name, ch in cfg["channels"].items():
            if _axis(ch["y"]) is None:
                continue
            section = f"closed loop {ch['y']}/cmd ({name})"
            try:
                res = closed_loop_hq_from_run(path, name, overrides, duration_s=duration_s, n_freq=n_freq,
                                              cls=cls, category=cat)
            except RuntimeError as exc:
                rows.append(_row(section, "sweep run", None, note=str(exc)))
                continue
            closed[name] = res
            rows += _closed_loop_rows(res, c, cat)
        phis = [o for o in plant.output_names if o == "phi" or o.startswith("phi_")]
        has_roll = any(_axis(ch["y"]) == "roll" for ch in cfg["channels"].values())
        if bank and phis and has_roll:
            try:
                time_to_bank_requirement(cls, cat)
            except ValueError as exc:
                rows.append(_row("time to bank", "time to bank", None, note=str(exc)))
            else:
                bank_res = closed_loop_time_to_bank(path, overrides, cls=cls, category=cat)
                note = (f"roll-rate command step {bank_res['rate_cmd_radps']:.3g} rad/s "
                        f"({math.degrees(bank_res['rate_cmd_radps']):.3g} deg/s), run {bank_res['status']}")
                if bank_res["reason"]:
                    note += f" ({bank_res['reason']})"
                rows.append(_row("time to bank", f"time to bank 0 -> {bank_res['bank_deg']:g} deg",
                                 bank_res["time_s"], "s", _lims(bank_res["limits_s"], "<="), bank_res["level"],
                                 note=note))
    # a scenario is scored on its closed loop; the open-loop rows of its plant are for reference
    scored = [r for r in rows if kind != "scenario" or not r["section"].startswith("open loop")]
    levels = [r["level"] for r in scored if r["level"] is not None]
    report = HQReport(str(path), kind, cls, cat, rows, max(levels) if levels else None, open_hq, closed, bank_res)
    if out_dir is not None:
        report.files = write_hq_files(report, out_dir)
    report.wall_s = time.perf_counter() - t0
    return report
