"""The Dryden gust filters' step, as plain functions over state arrays (compiled).

What :class:`flightmfsmc.turbulence.DrydenGust` does at each step and at its reset, for it and for the
compiled closed loop: run ``r`` holds the lateral filter's two states and the roll filter's state
(``gs[r]``, :data:`GS_XV0` ...), its constants (``gp[r]``, the ``GP_*`` places: the output row
``C_v``, the exact discretization ``Phi_v`` and the Cholesky factors of the step's noise covariance
``chol(Qd)`` and of the stationary one ``chol(P)``, the same of the first-order roll filter, and
whether there is a roll gust), and a buffer of standard normal draws ``nb[r]`` read from ``ni[r]``
(its caller refills it from the run's Generator: three draws per step at most).  The float
operations are those of the Python filters, in their order.  Units: m/s and rad/s.  Imports nothing
of the package.
"""
from __future__ import annotations

from .jit import inline_kernel, kernel

__all__ = ["GS_XV0", "GS_XV1", "GS_XP", "N_GS", "GP_CV0", "GP_CV1", "GP_P00", "GP_P01", "GP_P10", "GP_P11",
           "GP_Q00", "GP_Q10", "GP_Q11", "GP_S00", "GP_S10", "GP_S11", "GP_PHI_P", "GP_Q_P", "GP_S_P", "GP_ROLL",
           "N_GP", "DRAWS_PER_STEP", "dryden_reset", "dryden_next", "dryden_next_call"]

GS_XV0, GS_XV1, GS_XP = 0, 1, 2
N_GS = 3
(GP_CV0, GP_CV1, GP_P00, GP_P01, GP_P10, GP_P11, GP_Q00, GP_Q10, GP_Q11, GP_S00, GP_S10, GP_S11, GP_PHI_P, GP_Q_P,
 GP_S_P, GP_ROLL) = range(16)
N_GP = 16
#: standard normal draws a step (or a reset) reads at most
DRAWS_PER_STEP = 3


@inline_kernel
def dryden_reset(gs, gp, nb, ni, r):
    """Run ``r``'s filters drawn from their stationary distribution (``x = chol(P) n``)."""
    i = ni[r]
    n0 = nb[r, i]
    n1 = nb[r, i + 1]
    gs[r, GS_XV0] = gp[r, GP_S00] * n0
    gs[r, GS_XV1] = gp[r, GP_S10] * n0 + gp[r, GP_S11] * n1
    i += 2
    if gp[r, GP_ROLL] != 0.0:
        gs[r, GS_XP] = gp[r, GP_S_P] * nb[r, i]
        i += 1
    else:
        gs[r, GS_XP] = 0.0
    ni[r] = i


@inline_kernel
def dryden_next(gs, gp, nb, ni, r):
    """``(v_g, p_g)`` of run ``r`` for this step (m/s, rad/s), then its filters advanced:
    ``x[k+1] = Phi x[k] + chol(Qd) n[k]``."""
    x0 = gs[r, GS_XV0]
    x1 = gs[r, GS_XV1]
    vg = gp[r, GP_CV0] * x0 + gp[r, GP_CV1] * x1
    i = ni[r]
    n0 = nb[r, i]
    n1 = nb[r, i + 1]
    gs[r, GS_XV0] = gp[r, GP_P00] * x0 + gp[r, GP_P01] * x1 + gp[r, GP_Q00] * n0
    gs[r, GS_XV1] = gp[r, GP_P10] * x0 + gp[r, GP_P11] * x1 + gp[r, GP_Q10] * n0 + gp[r, GP_Q11] * n1
    i += 2
    pg = 0.0
    if gp[r, GP_ROLL] != 0.0:
        pg = gs[r, GS_XP]
        gs[r, GS_XP] = gp[r, GP_PHI_P] * pg + gp[r, GP_Q_P] * nb[r, i]
        i += 1
    ni[r] = i
    return vg, pg


@kernel
def dryden_next_call(gs, gp, nb, ni):
    """:func:`dryden_next` of run 0, for the filters of one run stepped from Python."""
    return dryden_next(gs, gp, nb, ni, 0)
