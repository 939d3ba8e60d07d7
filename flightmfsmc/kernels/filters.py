"""The command-filter steps: first- and second-order handling-quality filters (plain functions, compiled).

First order (thesis 3.3.3, the roll filter): ``y/u = K/(tau s + 1)``; second order (thesis 3.3.4,
the yaw filter): ``y/u = G w_n^2/(s^2 + 2 zeta w_n s + w_n^2)``.  Both are discretized exactly
for an input held over each step (the ZOH coefficients ``a, b`` / ``Ad, Bd`` are computed once,
outside, by ``flightmfsmc.discretize.zoh``).  A step returns the desired value and its first and
second derivatives *now* (from the continuous equations at the current state and input), then
advances the state.  Also :func:`lowpass_run`, the first-order low-pass of the chatter metric.
Units: the command's (rad/s for a rate command), seconds.  Imports nothing of the package.
"""
from __future__ import annotations

from .jit import inline_kernel, kernel

__all__ = ["first_order_step", "second_order_step", "first_order_run", "second_order_run", "lowpass_run"]


@inline_kernel
def first_order_step(y, u, udot, gain, tau, a, b):
    """One step of ``tau ydot = K u - y``.

    Parameters
    ----------
    y : float
        Filter state (the desired value) now.
    u, udot : float
        Command signal and its derivative now (held over the step).
    gain, tau : float
        DC gain ``K`` and time constant ``tau`` (s).
    a, b : float
        ZOH coefficients: ``y[k+1] = a y[k] + b u[k]``.

    Returns
    -------
    tuple of float
        ``(y_d, ydot_d, yddot_d, y_next)``: ``ydot_d = (K u - y)/tau``, ``yddot_d = (K udot - ydot_d)/tau``.
    """
    ydot = (gain * u - y) / tau
    yddot = (gain * udot - ydot) / tau
    return y, ydot, yddot, a * y + b * u


@inline_kernel
def second_order_step(y, ydot, u, w2, c, g, a0, a1, a2, a3, b0, b1):
    """One step of ``yddot = w_n^2 (g u - y) - 2 zeta w_n ydot``.

    Parameters
    ----------
    y, ydot : float
        Filter state now (desired value and its derivative).
    u : float
        Command signal now (held over the step); its derivative is not needed (constant numerator).
    w2, c, g : float
        ``w_n^2`` (rad^2/s^2), ``2 zeta w_n`` (rad/s) and the DC gain.
    a0, a1, a2, a3, b0, b1 : float
        ZOH coefficients, ``Ad`` row-major and ``Bd``.

    Returns
    -------
    tuple of float
        ``(y_d, ydot_d, yddot_d, y_next, ydot_next)``.
    """
    yddot = w2 * (g * u - y) - c * ydot
    return y, ydot, yddot, a0 * y + a1 * ydot + b0 * u, a2 * y + a3 * ydot + b1 * u


@kernel
def first_order_run(y, u, udot, gain, tau, a, b, out):
    """:func:`first_order_step` over the samples of ``u``, ``udot``; ``out[k] = (y_d, ydot_d, yddot_d)``.

    Returns the state after the last step.
    """
    for k in range(u.shape[0]):
        r0, r1, r2, y = first_order_step(y, u[k], udot[k], gain, tau, a, b)
        out[k, 0] = r0
        out[k, 1] = r1
        out[k, 2] = r2
    return y


@kernel
def second_order_run(y, ydot, u, w2, c, g, a0, a1, a2, a3, b0, b1, out):
    """:func:`second_order_step` over the samples of ``u``; ``out[k] = (y_d, ydot_d, yddot_d)``.

    Returns the state ``(y, ydot)`` after the last step.
    """
    for k in range(u.shape[0]):
        r0, r1, r2, y, ydot = second_order_step(y, ydot, u[k], w2, c, g, a0, a1, a2, a3, b0, b1)
        out[k, 0] = r0
        out[k, 1] = r1
        out[k, 2] = r2
    return y, ydot


@kernel
def lowpass_run(a, b, z, u, out):
    """The first-order low-pass ``y[k] = a y[k-1] + b u[k]`` over the samples of ``u``, resumable.

    The recursion of ``scipy.signal.lfilter([b], [1, -a], u, zi=[z])`` (direct form II transposed,
    the same float operations in the same order, so the outputs are equal bit for bit): ``y[k] =
    z + b u[k]``, then ``z = 0 u[k] + a y[k]``.  Kept here because importing ``scipy.signal`` costs
    about a second per process, a fifth of a short command-line run.

    Parameters
    ----------
    a, b : float
        Pole and input coefficient.
    z : float
        The filter's state (``lfilter``'s ``zi``/``zf``): ``a y[-1]``.
    u : (n,) float
        Input samples.
    out : (n,) float
        Outputs (written).

    Returns
    -------
    float
        The state after the last sample.
    """
    for k in range(u.shape[0]):
        x = u[k]
        y = z + b * x
        out[k] = y
        z = 0.0 * x + a * y
    return z
