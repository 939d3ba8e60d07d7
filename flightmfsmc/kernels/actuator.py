"""The actuator step: first-order lag with rate and position limits (plain function, compiled).

``d[k+1] = d[k] + alpha (u[k] - d[k])`` with ``alpha = 1 - exp(-dt/tau_s)`` (``1`` without lag,
the exact discretization for ``u`` held over the step), the increment clipped to
``+-max_step = +-rate_limit_ps dt`` and the position to ``+-position_limit``.  Units: those of the
input (rad for a control surface), seconds.  Imports nothing of the package.
"""
from __future__ import annotations

import math

from .jit import inline_kernel

__all__ = ["actuator_alpha", "actuator_step"]


def actuator_alpha(dt, tau_s):
    """The lag's step factor ``1 - exp(-dt/tau_s)`` (``1.0`` for ``tau_s = 0``), dimensionless."""
    return 1.0 if tau_s == 0 else -math.expm1(-dt / tau_s)


@inline_kernel
def actuator_step(d, u, alpha, max_step, position_limit):
    """The position after one plant step under command ``u``.

    Parameters
    ----------
    d : float
        Position now, ``d[k]`` (input unit, e.g. rad).
    u : float
        Command held over the step (input unit).
    alpha : float
        :func:`actuator_alpha` of the plant step and the lag.
    max_step : float
        Largest increment per step, ``rate_limit_ps * dt`` (input unit; ``inf`` for none).
    position_limit : float
        Largest ``|d|`` (input unit; ``inf`` for none).

    Returns
    -------
    float
        ``d[k+1]``.
    """
    inc = alpha * (u - d)
    if inc > max_step:
        inc = max_step
    elif inc < -max_step:
        inc = -max_step
    d += inc
    if d > position_limit:
        d = position_limit
    elif d < -position_limit:
        d = -position_limit
    return d
