"""Turn coordination: the yaw-rate reference of a banked aircraft.

Owns :class:`Coordination`, the term added online to a yaw-rate channel's
reference so that a roll manoeuvre is flown as a coordinated turn rather than
as a flat, ever-sideslipping one.  In a steady coordinated turn the yaw rate
is ``r = (g/V) sin(phi) cos(theta)`` (the body-axis component of the turn
rate at zero sideslip), so the channel tracks ``r_ref = r_cmd + (g/V)
sin(phi) cos(theta)`` from the measured bank, pitch and true airspeed; on a
linear lateral model it uses the linearized form ``r_ref = r_cmd + c phi``
with ``c = A[beta, phi]`` (the model's own ``g cos(theta_0)/V``).  The
``sideslip`` mode adds a proportional sideslip hold, ``k_beta beta``, to the
same reference (from ``betadot = ... - r + (g/V) sin(phi) cos(theta)``, a
larger ``r`` drives a positive ``beta`` back to zero).  It reads only named
measurements (and, for a linear plant, its ``A`` and state names); it must
not know about control laws or scenario files.
"""
from __future__ import annotations

import math

__all__ = ["COORDINATION_MODES", "G_MPS2", "Coordination", "build"]

#: standard gravity (m/s^2)
G_MPS2 = 9.80665
COORDINATION_MODES = ("none", "turn", "sideslip")


class Coordination:
    """The coordination term of one yaw-rate channel and its time derivative.

    Parameters
    ----------
    index : dict
        Measurement indices: ``phi`` (bank, rad), ``p`` (roll rate, rad/s) and,
        nonlinear form, ``vt`` (true airspeed, m/s), optionally ``theta``
        (rad), ``q``, ``r`` (rad/s); sideslip mode ``beta`` (rad) and
        optionally ``betadot`` (rad/s).
    g_over_v : float or None
        Linearized form: the constant ``c`` of ``c phi`` (1/s); ``None`` for the
        nonlinear form from the measured airspeed.
    phidot_row : sequence of (int, float), optional
        Linearized form: ``phidot = sum(a * y[i])`` over the model's phi row.
    betadot_row : sequence of (int, float), optional
        Linearized form, sideslip mode: ``betadot = sum(a * y[i])`` (the input
        terms of ``B`` are left out).
    k_beta : float
        Sideslip-hold gain (1/s); 0 for pure turn coordination.

    Notes
    -----
    The derivative uses ``d/dt[(g/V) sin(phi) cos(theta)] ~ (g/V) cos(phi)
    cos(theta) phidot`` with ``phidot = p + tan(theta) (q sin(phi) + r
    cos(phi))`` (the Euler kinematics; ``q`` and ``r`` where measured), so the
    slow changes of ``V`` and ``theta`` are neglected.  Without a measured
    ``betadot`` the sideslip term's derivative is left out on nonlinear plants.
    """

    def __init__(self, index, g_over_v=None, phidot_row=(), betadot_row=(), k_beta=0.0):
        self.index = dict(index)
        self.g_over_v = g_over_v
        self.phidot_row = tuple(phidot_row)
        self.betadot_row = tuple(betadot_row)
        self.k_beta = float(k_beta)

    def term(self, y):
        """``(term, d term/dt)`` for the measurement vector ``y`` (rad/s, rad/s^2)."""
        ix = self.index
        phi = y[ix["phi"]]
        if self.g_over_v is not None:
            c = self.g_over_v
            a = c * phi
            b = c * sum(w * y[i] for i, w in self.phidot_row)
        else:
            vt = y[ix["vt"]]
            theta = y[ix["theta"]] if "theta" in ix else 0.0
            c = G_MPS2 / vt if vt > 1.0 else 0.0
            cth = math.cos(theta)
            sphi, cphi = math.sin(phi), math.cos(phi)
            a = c * sphi * cth
            phidot = y[ix["p"]]
            if "theta" in ix:
                q = y[ix["q"]] if "q" in ix else 0.0
                r = y[ix["r"]] if "r" in ix else 0.0
                phidot += math.tan(theta) * (q * sphi + r * cphi)
            b = c * cphi * cth * phidot
        if self.k_beta:
            a += self.k_beta * y[ix["beta"]]
            if self.betadot_row:
                b += self.k_beta * sum(w * y[i] for i, w in self.betadot_row)
            elif "betadot" in ix:
                b += self.k_beta * y[ix["betadot"]]
        return a, b


def _find(names, *candidates):
    for c in candidates:
        if c in names:
            return names.index(c)
    return None


def build(mode, plant, measurement_names, k_beta=1.0):
    """A :class:`Coordination` for ``mode`` on ``plant``, or ``None`` for ``"none"``.

    Parameters
    ----------
    mode : {"none", "turn", "sideslip"}
    plant : flightmfsmc.protocols.Plant
        A linear plant (attributes ``A`` and ``state_names`` with ``beta_rad``
        and ``phi_rad``) gets the linearized form; any other plant the
        nonlinear form from its measured ``phi_rad``, ``p_radps``, ``vt_mps``
        (and ``theta_rad``, ``q_radps``, ``r_radps``, ``betadot_radps`` where
        it has them).
    measurement_names : sequence of str
    k_beta : float
        Sideslip-hold gain (1/s), for ``"sideslip"``.

    Raises
    ------
    ValueError
        The plant lacks a signal the coordination needs (the message names it).
    """
    if mode == "none":
        return None
    if mode not in COORDINATION_MODES:
        raise ValueError(f"coordination must be one of {COORDINATION_MODES}, got {mode!r}")
    names = list(measurement_names)
    need = {"phi": ("phi_rad",), "p": ("p_radps",)}
    if mode == "sideslip":
        need["beta"] = ("beta_rad",)
    A = getattr(plant, "A", None)
    states = list(getattr(plant, "state_names", ()))
    linear = A is not None and "beta_rad" in states and "phi_rad" in states
    if not linear:
        need["vt"] = ("vt_mps",)
    index = {}
    for key, cands in need.items():
        i = _find(names, *cands)
        if i is None:
            raise ValueError(f"turn coordination needs the measurement {cands[0]!r} "
                             f"({'linear' if linear else 'nonlinear'} form); the plant has {names}")
        index[key] = i
    k = float(k_beta) if mode == "sideslip" else 0.0
    if linear:
        ib, iphi = states.index("beta_rad"), states.index("phi_rad")

        def row(i_state):
            out = []
            for j, s in enumerate(states):
                if A[i_state, j] != 0.0:
                    if s not in names:
                        raise ValueError(f"turn coordination (linear form) needs the state {s!r} as a measurement")
                    out.append((names.index(s), float(A[i_state, j])))
            return out

        return Coordination(index, g_over_v=float(A[ib, iphi]), phidot_row=row(iphi),
                            betadot_row=row(ib) if k else (), k_beta=k)
    for key, cand in (("theta", "theta_rad"), ("q", "q_radps"), ("r", "r_radps"), ("betadot", "betadot_radps")):
        i = _find(names, cand)
        if i is not None:
            index[key] = i
    return Coordination(index, k_beta=k)
