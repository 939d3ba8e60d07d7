"""Command signals and handling-quality command filters.

Owns what turns a pilot-like input (steps, doublets, pulses, ramps, sines,
log frequency sweeps and their sums) into the desired output and its
derivatives that a control law tracks: the first-order roll filter
``K/(tau s + 1)`` and the second-order yaw filter ``G w_n^2/(s^2 + 2 zeta w_n
s + w_n^2)`` (thesis 3.3.3 and 3.3.4), both discretized exactly for an input
held over each step and started at steady state.  It must not know about
plants, controllers or scenario files.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .discretize import zoh
from .kernels.filters import first_order_run, first_order_step, second_order_run, second_order_step


# --------------------------------------------------------------------------
# signals: value(t), d1(t), d2(t) on scalars or arrays of times (numpy), and the
# value just before a time (for starting filters at steady state)
# --------------------------------------------------------------------------
__all__ = ["Step", "Pulse", "Doublet", "Ramp", "Sine", "Chirp", "SignalSum", "SIGNAL_TYPES", "NoFilter",
           "FirstOrderFilter", "SecondOrderFilter", "Reference"]


def _on(t, t0, t1=math.inf):
    t = np.asarray(t, dtype=float)
    return (t >= t0) & (t < t1)


@dataclass(frozen=True)
class Step:
    """``amplitude`` from ``t_start_s`` on (on at ``t >= t_start_s``)."""

    amplitude: float
    t_start_s: float = 0.0

    def value(self, t):
        return np.where(_on(t, self.t_start_s), self.amplitude, 0.0)

    def value_before(self, t):
        return self.amplitude if t > self.t_start_s else 0.0

    def d1(self, t):
        return np.zeros_like(np.asarray(t, dtype=float))

    d2 = d1


@dataclass(frozen=True)
class Pulse:
    """``amplitude`` on ``[t_start_s, t_start_s + width_s)``."""

    amplitude: float
    t_start_s: float
    width_s: float

    def value(self, t):
        return np.where(_on(t, self.t_start_s, self.t_start_s + self.width_s), self.amplitude, 0.0)

    def value_before(self, t):
        return self.amplitude if self.t_start_s < t <= self.t_start_s + self.width_s else 0.0

    d1 = Step.d1
    d2 = Step.d1


@dataclass(frozen=True)
class Doublet:
    """``+amplitude`` for ``width_s`` from ``t_start_s``, then ``-amplitude`` for ``width_s``."""

    amplitude: float
    t_start_s: float
    width_s: float

    def value(self, t):
        t0, w = self.t_start_s, self.width_s
        return self.amplitude * (np.where(_on(t, t0, t0 + w), 1.0, 0.0) - np.where(_on(t, t0 + w, t0 + 2 * w), 1.0, 0.0))

    def value_before(self, t):
        t0, w = self.t_start_s, self.width_s
        if t0 < t <= t0 + w:
            return self.amplitude
        if t0 + w < t <= t0 + 2 * w:
            return -self.amplitude
        return 0.0

    d1 = Step.d1
    d2 = Step.d1


@dataclass(frozen=True)
class Ramp:
    """Slope ``slope_ps`` (units/s) from ``t_start_s`` to ``t_end_s``, then held."""

    slope_ps: float
    t_start_s: float = 0.0
    t_end_s: float = math.inf

    def value(self, t):
        t = np.asarray(t, dtype=float)
        return self.slope_ps * (np.clip(t, self.t_start_s, self.t_end_s) - self.t_start_s)

    def value_before(self, t):
        v = self.value(t)
        return float(v) if np.ndim(v) == 0 else v   # an array of slopes (batched runs): one value per run

    def d1(self, t):
        return np.where(_on(t, self.t_start_s, self.t_end_s), self.slope_ps, 0.0)

    d2 = Step.d1


@dataclass(frozen=True)
class Sine:
    """``amplitude sin(frequency_radps (t - t_start_s) + phase_rad)`` for ``t >= t_start_s``."""

    amplitude: float
    frequency_radps: float
    phase_rad: float = 0.0
    t_start_s: float = 0.0

    def _arg(self, t):
        return self.frequency_radps * (np.asarray(t, dtype=float) - self.t_start_s) + self.phase_rad

    def value(self, t):
        return np.where(_on(t, self.t_start_s), self.amplitude * np.sin(self._arg(t)), 0.0)

    def value_before(self, t):
        return self.amplitude * math.sin(float(self._arg(t))) if t > self.t_start_s else 0.0

    def d1(self, t):
        w = self.frequency_radps
        return np.where(_on(t, self.t_start_s), self.amplitude * w * np.cos(self._arg(t)), 0.0)

    def d2(self, t):
        w = self.frequency_radps
        return np.where(_on(t, self.t_start_s), -self.amplitude * w * w * np.sin(self._arg(t)), 0.0)


@dataclass(frozen=True)
class Chirp:
    """Exponential (logarithmic) frequency sweep, for frequency-response identification.

    ``amplitude sin(theta(tau))`` on ``[t_start_s, t_start_s + duration_s)``, zero
    elsewhere, with ``tau = t - t_start_s``, instantaneous frequency
    ``w(tau) = w_start_radps exp(k tau)`` (rad/s), ``k = ln(w_end_radps /
    w_start_radps) / duration_s`` and ``theta = w_start_radps (exp(k tau) - 1) / k``
    (``w_start_radps tau`` when both frequencies are equal).  A log sweep spends
    the same time in every decade.  It starts at zero value and stops abruptly
    at ``t_start_s + duration_s``.
    """

    amplitude: float
    w_start_radps: float
    w_end_radps: float
    duration_s: float
    t_start_s: float = 0.0

    def __post_init__(self):
        for name in ("w_start_radps", "w_end_radps", "duration_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"chirp {name} must be a positive finite number, got {v!r}")

    def _k(self):
        return math.log(self.w_end_radps / self.w_start_radps) / self.duration_s

    def _theta_w(self, t):
        tau = np.asarray(t, dtype=float) - self.t_start_s
        k, w0 = self._k(), self.w_start_radps
        if k == 0.0:
            return w0 * tau, np.full_like(tau, w0), k
        e = np.exp(k * tau)
        return w0 * (e - 1.0) / k, w0 * e, k

    def _on(self, t):
        return _on(t, self.t_start_s, self.t_start_s + self.duration_s)

    def value(self, t):
        th, _, _ = self._theta_w(t)
        return np.where(self._on(t), self.amplitude * np.sin(th), 0.0)

    def value_before(self, t):
        if not self.t_start_s < t <= self.t_start_s + self.duration_s:
            return 0.0
        th, _, _ = self._theta_w(t)
        return self.amplitude * math.sin(float(th))

    def d1(self, t):
        th, w, _ = self._theta_w(t)
        return np.where(self._on(t), self.amplitude * w * np.cos(th), 0.0)

    def d2(self, t):
        th, w, k = self._theta_w(t)
        return np.where(self._on(t), self.amplitude * (k * w * np.cos(th) - w * w * np.sin(th)), 0.0)


class SignalSum:
    """Sum of signal components; an empty sum is zero."""

    def __init__(self, components):
        self.components = tuple(components)

    def _sum(self, method, t):
        out = np.zeros_like(np.asarray(t, dtype=float))
        for c in self.components:
            out = out + getattr(c, method)(t)
        return out

    def value(self, t):
        return self._sum("value", t)

    def d1(self, t):
        return self._sum("d1", t)

    def d2(self, t):
        return self._sum("d2", t)

    def value_before(self, t):
        return sum(c.value_before(t) for c in self.components)


SIGNAL_TYPES = {"step": Step, "pulse": Pulse, "doublet": Doublet, "ramp": Ramp, "sine": Sine, "chirp": Chirp}


# --------------------------------------------------------------------------
# filters: reset(u0) to steady state, step(u, udot) -> (y, ydot, yddot), then advance
# --------------------------------------------------------------------------
class NoFilter:
    """Pass the signal through: desired value and derivatives are the signal's own."""

    order = 0

    def __init__(self, dt):
        self.dt = dt


class FirstOrderFilter:
    """``y/u = gain/(tau_s s + 1)``, exact ZOH discretization (thesis 3.3.3 roll filter).

    Parameters
    ----------
    gain : float
        DC gain ``K``.
    tau_s : float
        Time constant (s), positive.
    dt : float
        Step (s).
    """

    order = 1

    def __init__(self, gain, tau_s, dt):
        if not tau_s > 0:
            raise ValueError(f"tau_s must be positive, got {tau_s!r}")
        self.gain, self.tau_s, self.dt = float(gain), float(tau_s), float(dt)
        Ad, Bd = zoh([[-1.0 / tau_s]], [[gain / tau_s]], dt)
        self._a, self._b = float(Ad[0, 0]), float(Bd[0, 0])
        self.reset(0.0)

    def reset(self, u0):
        """Start at the steady state for the constant input ``u0``."""
        self.y = self.gain * u0

    def run(self, u, udot):
        """Desired value and its derivatives at each step of the inputs ``u``, ``udot`` (sequences).

        Returns a list of ``(y, ydot, yddot)``; the filter state advances by ``len(u)`` steps
        (:func:`flightmfsmc.kernels.filters.first_order_run`).
        """
        return list(zip(*self.run_array(u, udot).T.tolist()))

    def run_array(self, u, udot):
        """As :meth:`run`, as an array of shape ``(len(u), 3)``."""
        u = np.asarray(u, dtype=float).reshape(-1)
        out = np.empty((u.shape[0], 3))
        self.y = float(first_order_run(self.y, u, np.asarray(udot, dtype=float).reshape(-1), self.gain, self.tau_s,
                                       self._a, self._b, out))
        return out

    def step(self, u, udot=0.0):
        """Desired value, its first and second derivative now; then advance one step."""
        y, ydot, yddot, self.y = first_order_step(self.y, u, udot, self.gain, self.tau_s, self._a, self._b)
        return y, ydot, yddot


class SecondOrderFilter:
    """``y/u = dc_gain w_n^2/(s^2 + 2 zeta w_n s + w_n^2)``, exact ZOH (thesis 3.3.4 yaw filter).

    The thesis prints the numerator ``w_n`` (DC gain ``1/w_n``); ``numerator =
    "printed"`` reproduces that, the default ``"unity"`` gives DC gain ``gain``.

    Parameters
    ----------
    wn_radps : float
        Natural frequency (rad/s), positive.
    zeta : float
        Damping ratio, non-negative.
    gain : float
        Gain ``K``; the DC gain is ``K`` (unity numerator) or ``K/w_n`` (printed).
    numerator : {"unity", "printed"}
    dt : float
        Step (s).
    """

    order = 2

    def __init__(self, wn_radps, zeta, gain, numerator, dt):
        if not wn_radps > 0:
            raise ValueError(f"wn_radps must be positive, got {wn_radps!r}")
        if not zeta >= 0:
            raise ValueError(f"zeta must be non-negative, got {zeta!r}")
        if numerator not in ("unity", "printed"):
            raise ValueError(f"numerator must be 'unity' or 'printed', got {numerator!r}")
        self.wn, self.zeta, self.dt = float(wn_radps), float(zeta), float(dt)
        self.dc_gain = float(gain) if numerator == "unity" else float(gain) / self.wn
        wn = self.wn
        A = [[0.0, 1.0], [-wn * wn, -2.0 * zeta * wn]]
        B = [[0.0], [self.dc_gain * wn * wn]]
        Ad, Bd = zoh(A, B, dt)
        self._a = tuple(float(v) for v in Ad.ravel())
        self._b = (float(Bd[0, 0]), float(Bd[1, 0]))
        self.reset(0.0)

    def reset(self, u0):
        """Start at the steady state for the constant input ``u0``."""
        self.y = self.dc_gain * u0
        self.ydot = 0.0

    def coefficients(self):
        """``(w_n^2, 2 zeta w_n, dc_gain, a0, a1, a2, a3, b0, b1)``: the constants of the compiled step."""
        return (self.wn * self.wn, 2.0 * self.zeta * self.wn, self.dc_gain) + self._a + self._b

    def run(self, u, udot):
        """As :meth:`FirstOrderFilter.run`; ``udot`` is not needed (the numerator is a constant)
        (:func:`flightmfsmc.kernels.filters.second_order_run`)."""
        return list(zip(*self.run_array(u, udot).T.tolist()))

    def run_array(self, u, udot):
        """As :meth:`run`, as an array of shape ``(len(u), 3)``."""
        u = np.asarray(u, dtype=float).reshape(-1)
        out = np.empty((u.shape[0], 3))
        y, ydot = second_order_run(self.y, self.ydot, u, *self.coefficients(), out)
        self.y, self.ydot = float(y), float(ydot)
        return out

    def step(self, u, udot=0.0):
        """Desired value, its first and second derivative now; then advance one step."""
        y, ydot, yddot, self.y, self.ydot = second_order_step(self.y, self.ydot, u, *self.coefficients())
        return y, ydot, yddot


class Reference:
    """A command signal fed through a filter: the desired trajectory of one channel."""

    def __init__(self, signal, filt):
        self.signal = signal
        self.filter = filt
        self._cached = None     # (n, dt, trajectory): the scenario's magnitudes and the run sample the same grid

    def trajectory(self, n, dt):
        """``[(y_d, ydot_d, yddot_d)]`` at ``t = 0, dt, ..., (n-1) dt``, the filter started at steady state.

        The signal is held over each step (ZOH), so a step on the grid is exact.
        The last trajectory is kept: a second call with the same ``n`` and
        ``dt`` returns a new list of the same samples without recomputing them.
        """
        if self._cached is not None and self._cached[0] == n and self._cached[1] == dt:
            return list(self._cached[2])
        out = list(zip(*self.trajectory_array(n, dt).T.tolist()))
        self._cached = (n, dt, out)
        return list(out)

    def trajectory_array(self, n, dt):
        """:meth:`trajectory` as an array of shape ``(n, 3)`` (the same samples; not cached)."""
        parts = list(self.chunk_arrays(n, dt, max(n, 1)))
        return parts[0] if parts else np.zeros((0, 3))

    def chunk_arrays(self, n, dt, size):
        """The samples of :meth:`trajectory` as consecutive arrays of shape ``(at most size, 3)``.

        The filter is reset at the start and carries its state from one array
        to the next, so the concatenated arrays equal ``trajectory_array(n, dt)``
        sample for sample (the same float operations in the same order); at
        most ``size`` samples exist at a time.  Nothing is cached.

        Parameters
        ----------
        n : int
            Samples in all, at ``t = 0, dt, ..., (n-1) dt`` (s).
        dt : float
            Step (s).
        size : int
            Samples per array (>= 1).

        Yields
        ------
        ndarray of shape (m, 3)
            ``y_d, ydot_d, yddot_d`` per sample.
        """
        s = self.signal
        if self.filter.order != 0:
            self.filter.reset(s.value_before(0.0))
        for k0 in range(0, n, size):
            t = np.arange(k0, min(n, k0 + size)) * dt
            if self.filter.order == 0:
                yield np.stack([np.broadcast_to(np.asarray(f(t), dtype=float), t.shape) for f in (s.value, s.d1, s.d2)],
                               axis=1)
            else:
                yield self.filter.run_array(s.value(t), s.d1(t))

    def chunks(self, n, dt, size):
        """The samples of :meth:`trajectory` in consecutive lists of at most ``size`` samples.

        :meth:`chunk_arrays` as lists of tuples (what the per-step loop reads).

        Parameters
        ----------
        n : int
            Samples in all, at ``t = 0, dt, ..., (n-1) dt`` (s).
        dt : float
            Step (s).
        size : int
            Samples per list (>= 1).

        Yields
        ------
        list of (y_d, ydot_d, yddot_d)
        """
        for a in self.chunk_arrays(n, dt, size):
            yield list(zip(*a.T.tolist()))
