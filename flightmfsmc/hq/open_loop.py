"""Open-loop lateral-directional modes of a linear model and their MIL-F-8785C Levels.

Owns :func:`open_loop_hq` (modes from :func:`flightmfsmc.linearize.open_loop_modes`, Levels from
:mod:`flightmfsmc.hq.criteria`), the Dutch roll bank-to-sideslip ratio of the eigenvector
(:func:`dutch_roll_phi_beta`) and the lookup of a state by its name prefix (:func:`state_index`).
It reads a model, it does not run one: it must not import the run, report or fit modules of
:mod:`flightmfsmc.hq`, nor matplotlib or jsbsim, nor parse command lines.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..linearize import open_loop_modes
from .criteria import check_category, check_class, dutch_roll_criteria, roll_mode_level, spiral_level

__all__ = ["state_index", "dutch_roll_phi_beta", "open_loop_hq"]


def state_index(states, prefix):
    """Index of the first state named ``prefix`` or ``prefix_...`` (e.g. ``beta_rad``), else ``None``."""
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
    ib, ip = state_index(states, "beta"), state_index(states, "phi")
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
        from ..plants.linear import load_linear_model

        model = load_linear_model(model)
    c, cat = check_class(cls), check_category(category)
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
