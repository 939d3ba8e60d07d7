"""Actuator models between the controller's command and the plant's input.

Owns the first-order-lag actuator with position and rate limits, clocked at
the plant step: ``d[k+1]`` is computed from ``d[k]`` and the command ``u[k]``,
and the plant holds ``d[k+1]`` over ``[t_k, t_{k+1}]`` (so with no lag
``d[k+1] = u[k]``, the convention of the MFSMC memory term).  The applied
position is what the controller may measure.  It must not know about plants or
control laws.
"""
from __future__ import annotations

import math

from .kernels.actuator import actuator_alpha, actuator_step

__all__ = ["Actuator"]


class Actuator:
    """First-order lag ``tau_s d' = u - d`` with rate and position limits.

    The lag is discretized exactly for ``u`` held over a step:
    ``d[k+1] = d[k] + (1 - exp(-dt/tau_s)) (u[k] - d[k])``; the increment is
    then clipped to ``rate_limit_ps * dt`` and the position to
    ``[-position_limit, position_limit]``.  ``tau_s = 0`` means no lag.

    Parameters
    ----------
    dt : float
        Plant step (s).
    tau_s : float
        Lag time constant (s), ``>= 0``.
    rate_limit_ps : float
        Largest ``|d'|`` (input unit per second), positive; ``inf`` for none.
    position_limit : float
        Largest ``|d|`` (input unit), positive; ``inf`` for none.
    d0 : float
        Initial position (input unit).
    """

    def __init__(self, dt, tau_s=0.0, rate_limit_ps=math.inf, position_limit=math.inf, d0=0.0):
        if not tau_s >= 0:
            raise ValueError(f"actuator tau_s must be >= 0 s, got {tau_s!r}")
        if not rate_limit_ps > 0:
            raise ValueError(f"actuator rate_limit_ps must be positive, got {rate_limit_ps!r}")
        if not position_limit > 0:
            raise ValueError(f"actuator position_limit must be positive, got {position_limit!r}")
        self.dt, self.tau_s = float(dt), float(tau_s)
        self.rate_limit_ps, self.position_limit = float(rate_limit_ps), float(position_limit)
        self.alpha = actuator_alpha(self.dt, self.tau_s)
        self.max_step = self.rate_limit_ps * dt
        self.d0 = float(d0)
        self.reset()

    def reset(self):
        self.d = self.d0

    def step(self, u):
        """Advance one plant step under command ``u``; return the new position ``d[k+1]``
        (:func:`flightmfsmc.kernels.actuator.actuator_step`)."""
        self.d = d = actuator_step(self.d, u, self.alpha, self.max_step, self.position_limit)
        return d
