"""The thesis's example nonlinear systems (sections 3.3.1, 3.3.2, 3.3.3, 3.3.5), one RK4 plant step, compiled.

Owns the right-hand sides of the four example systems, their time-varying coefficients
``c(t) = amp sin(w t) + mid`` (a constant: ``mid``), the classical RK4 step with the input held over
it, and the outputs (the states and the derivatives a law reads).  The plant classes of
``flightmfsmc.plants.examples`` and ``flightmfsmc.plants.example_mimo`` are thin wrappers over these
functions, and the closed loop (:mod:`.closed_loop`) steps them in place of a linear plant, so the
per-step loop and the compiled loop do the same float operations.  Every expression keeps the order
of the thesis's equations as the Python classes wrote them (``x ** 3`` as ``math.pow(x, 3.0)``, the
C ``pow`` Python's float power calls), so the logs are those of the classes before they were
compiled, bit for bit.  Dimensionless (``_nd``), seconds.  Imports nothing of the package.

Systems (``kind``):

- ``EXAMPLE_331``: ``xddot + 3 x xdot + 5 x^2 = b(t) u`` (states ``x, xdot``);
- ``EXAMPLE_332``: ``xddot1 + x1 x2 - 3 xdot1 + 4 x2^3 = b1(t) u1``,
  ``xddot2 + 4 xdot2 x1 + x1^2 + 7 x2 = b2(t) u2`` (states ``x1, xdot1, x2, xdot2``);
- ``EXAMPLE_333``: ``xdot + 7 x + 5 x^3 = b(t) u`` (state ``x``);
- ``EXAMPLE_335``: ``xddot1 + a1(t) xdot1^2 cos(3 x1) x2 = b11(t) u1 + b12(t) u2``,
  ``xddot2 + a2(t) xdot2^2 x2 xdot1 = b21(t) u1 + b22(t) u2`` (states as 3.3.2; coefficients
  ``b11, b12, b21, b22, a1, a2``).

The coefficients of a plant are one float array ``par`` of ``N_COEF`` values per coefficient
(:data:`C_VARYING` 1.0 or 0.0, :data:`C_AMP`, :data:`C_W` rad/s, :data:`C_MID`), in the order above.
"""
from __future__ import annotations

import math

from .jit import inline_kernel, kernel

__all__ = ["EXAMPLE_331", "EXAMPLE_332", "EXAMPLE_333", "EXAMPLE_335", "N_STATES", "N_OUTPUTS", "N_COEFS",
           "N_COEF", "C_VARYING", "C_AMP", "C_W", "C_MID", "WORK", "coefficient", "example_deriv",
           "example_outputs", "example_step", "coefficient_call"]

EXAMPLE_331, EXAMPLE_332, EXAMPLE_333, EXAMPLE_335 = 1, 2, 3, 4
#: states, outputs and coefficients of each kind (index: the kind)
N_STATES = (0, 2, 4, 1, 4)
N_OUTPUTS = (0, 3, 6, 2, 6)
N_COEFS = (0, 1, 2, 1, 6)
#: the values of one coefficient in ``par`` and their places
N_COEF = 4
C_VARYING, C_AMP, C_W, C_MID = 0, 1, 2, 3
#: the scratch an RK4 step needs, in multiples of the state count (k1 .. k4, the stage state, f)
WORK = 6


@inline_kernel
def coefficient(par, i, t):
    """Coefficient ``i`` of ``par`` at time ``t`` (s): ``amp sin(w t) + mid`` if it varies, else ``mid``."""
    o = N_COEF * i
    if par[o + C_VARYING] != 0.0:
        return par[o + C_AMP] * math.sin(par[o + C_W] * t) + par[o + C_MID]
    return par[o + C_MID]


@kernel
def example_deriv(kind, par, t, x, d, f):
    """``f = xdot(t, x, d)`` of system ``kind`` (the thesis's equations, solved for the highest derivative).

    Parameters
    ----------
    kind : int
        ``EXAMPLE_*``.
    par : (N_COEF n_coef,) float array
        The coefficients.
    t : float
        Time (s), where the coefficients are read.
    x, d : float arrays
        State and input held over the step.
    f : float array
        Written: the state derivative (first ``N_STATES[kind]`` entries).
    """
    if kind == EXAMPLE_331:
        p = x[0]
        v = x[1]
        f[0] = v
        f[1] = -3.0 * p * v - 5.0 * p * p + coefficient(par, 0, t) * d[0]
    elif kind == EXAMPLE_332:
        x1 = x[0]
        v1 = x[1]
        x2 = x[2]
        v2 = x[3]
        f[0] = v1
        f[1] = -x1 * x2 + 3.0 * v1 - 4.0 * math.pow(x2, 3.0) + coefficient(par, 0, t) * d[0]
        f[2] = v2
        f[3] = -4.0 * v2 * x1 - x1 * x1 - 7.0 * x2 + coefficient(par, 1, t) * d[1]
    elif kind == EXAMPLE_333:
        p = x[0]
        f[0] = -7.0 * p - 5.0 * math.pow(p, 3.0) + coefficient(par, 0, t) * d[0]
    else:
        x1 = x[0]
        v1 = x[1]
        x2 = x[2]
        v2 = x[3]
        u1 = d[0]
        u2 = d[1]
        f[0] = v1
        f[1] = (-coefficient(par, 4, t) * v1 * v1 * math.cos(3.0 * x1) * x2 + coefficient(par, 0, t) * u1
                + coefficient(par, 1, t) * u2)
        f[2] = v2
        f[3] = -coefficient(par, 5, t) * v2 * v2 * x2 * v1 + coefficient(par, 2, t) * u1 + coefficient(par, 3, t) * u2


@kernel
def example_outputs(kind, par, t, x, d, y, f):
    """The outputs at ``(t, x)`` under input ``d``: each position and rate, then the derivative a law reads
    (3.3.1: ``x, xdot, xddot``; 3.3.2 and 3.3.5: ``x1, xdot1, xddot1, x2, xdot2, xddot2``; 3.3.3:
    ``x, xdot``).  ``f`` (state-sized) is scratch."""
    example_deriv(kind, par, t, x, d, f)
    if kind == EXAMPLE_331:
        y[0] = x[0]
        y[1] = x[1]
        y[2] = f[1]
    elif kind == EXAMPLE_333:
        y[0] = x[0]
        y[1] = f[0]
    else:
        y[0] = x[0]
        y[1] = x[1]
        y[2] = f[1]
        y[3] = x[2]
        y[4] = x[3]
        y[5] = f[3]


@kernel
def example_step(kind, par, dt, substeps, k, x, d, y, work):
    """Advance ``x`` from ``t_k = k dt`` to ``t_k+1`` by ``substeps`` classical RK4 steps with ``d`` held; write
    the outputs at ``t_k+1 = (k + 1) dt`` to ``y``.

    Parameters
    ----------
    kind, par : int, float array
        The system and its coefficients (:func:`example_deriv`).
    dt : float
        Plant step (s).
    substeps : int
        RK4 steps per plant step (>= 1), each of ``h = dt / substeps``.
    k : int
        The plant step taken (its start ``k dt``; the end ``(k + 1) dt``, as the classes count time).
    x : float array
        State, updated in place.
    d, y : float arrays
        Input held over the step; the outputs written.
    work : float array
        Scratch of at least ``WORK * n`` values (``n`` states).
    """
    n = N_STATES[kind]
    h = dt / substeps
    t = k * dt
    k1 = work[0:n]
    k2 = work[n:2 * n]
    k3 = work[2 * n:3 * n]
    k4 = work[3 * n:4 * n]
    xs = work[4 * n:5 * n]
    f = work[5 * n:6 * n]
    for _ in range(substeps):
        example_deriv(kind, par, t, x, d, k1)
        for i in range(n):
            xs[i] = x[i] + 0.5 * h * k1[i]
        example_deriv(kind, par, t + 0.5 * h, xs, d, k2)
        for i in range(n):
            xs[i] = x[i] + 0.5 * h * k2[i]
        example_deriv(kind, par, t + 0.5 * h, xs, d, k3)
        for i in range(n):
            xs[i] = x[i] + h * k3[i]
        example_deriv(kind, par, t + h, xs, d, k4)
        for i in range(n):
            x[i] = x[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
        t += h
    example_outputs(kind, par, (k + 1) * dt, x, d, y, f)


@kernel
def coefficient_call(par, i, t):
    """:func:`coefficient` compiled on its own (the classes' ``input_gain``)."""
    return coefficient(par, i, t)
