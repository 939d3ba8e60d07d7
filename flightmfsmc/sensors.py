"""Sensor models between the plant and the controller, and the angular-acceleration sources.

Owns the per-signal sensor chain of a scenario's ``[sensors.<signal>]`` tables
(white noise given as a noise density, constant bias, bias random walk,
quantization, sample-and-hold at an integer divisor of the plant rate and a
pure delay in samples), the angular-acceleration sources a rate-derivative
signal can be measured by (``exact``: the plant's own derivative through the
chain; ``difference``: backward difference of the measured rate;
``filtered``: that difference low-passed; ``levant``: Levant's robust exact
differentiator; ``jsbsim``: JSBSim's own ``pdot``/``rdot`` through the chain),
the synchronising filter that gives the actuator-position measurement the same
delay, and :class:`SensorSuite`, which maps the true measurement vector (plant
outputs then applied actuator positions) to the measured one once per plant
step.  Randomness comes only from numpy Generators seeded by the run's seed and
the signal name (:func:`signal_rng`).  It must not know about controllers,
plants or scenario files beyond the signal names it is given.

Noise convention (tested in ``tests/test_sensors.py``): ``noise_density`` ``N``
is the square root of the one-sided power spectral density of continuous white
noise (signal unit per sqrt(Hz)); sampled at ``f_s`` with no filter but the
Nyquist band ``[0, f_s/2]``, each sample gets an independent normal error of
standard deviation ``sigma = N sqrt(f_s / 2)``.  Bias random walk:
``bias_walk_density`` ``K`` (signal unit per sqrt(s)) adds a normal increment
of standard deviation ``K sqrt(T_s)`` to the bias at every sample.

Default gyro (:data:`TACTICAL_GYRO`), applied to signals in rad/s whose table
does not set ``noise_density`` / ``bias_walk_density``: a tactical-grade MEMS
gyro, Analog Devices ADIS16488A (data sheet, gyroscope specifications: angle
random walk 0.26 deg/sqrt(h), in-run bias stability 5.1 deg/h).  The angle
random walk is the Allan deviation of the rate at tau = 1 s (IEEE Std 952),
which for white noise of per-sample deviation ``sigma`` at ``f_s`` is
``sigma / sqrt(f_s)``; with the one-sided convention above
(``sigma = N sqrt(f_s/2)``) that is ``N / sqrt(2)``, so
``N = sqrt(2) ARW = sqrt(2) 0.26/60 deg/s/sqrt(Hz) = 1.07e-4 rad/s/sqrt(Hz)``
(2.39e-3 rad/s per sample at 1 kHz, 1.07e-3 rad/s at 200 Hz).  The bias random walk is set so that the bias wanders by the in-run
bias stability over 100 s: ``K = 5.1 deg/h / sqrt(100 s) = 2.47e-6 rad/s/sqrt(s)``
(the data sheet's bias instability is flicker noise; a random walk is the
simplest model with that size over a run).  The turn-on bias is 0 (calibrated
before flight) unless ``bias`` is given.
"""
from __future__ import annotations

import math
import zlib

import numpy as np

from .kernels.sensors import (FP_A00, FP_A01, FP_A10, FP_A11, FP_B0, FP_B1, FP_C0, FP_C1, FP_QUANTUM, FP_SIGMA,
                              FP_TS, FP_WALK, FS_B, FS_HELD, N_FP, N_IS, N_FS, SENSOR_FLOOR_INF, ST_CHAIN, ST_DIFF, ST_FDIFF,
                              ST_LEVANT, ST_SYNC, measure_call, stage_call)
from .units import unit_suffix

__all__ = ["Normals", "refill_normals", "DEG", "TACTICAL_GYRO", "SOURCES", "LEVANT_LAMBDA1", "LEVANT_LAMBDA0", "LEVANT_BOUND_FACTOR",
           "signal_rng", "Sensor", "Difference", "LowPass", "FilteredDifference", "LevantDifferentiator",
           "Synchronizer", "SensorSuite", "SENSOR_SCHEMA", "build_suite", "floor_error"]


DEG = math.pi / 180.0

#: The default rate gyro: ADIS16488A (tactical-grade MEMS), see the module docstring.
TACTICAL_GYRO = {
    "name": "tactical-grade MEMS gyro (Analog Devices ADIS16488A data sheet)",
    "angle_random_walk_deg_per_rth": 0.26,
    "bias_instability_deg_per_h": 5.1,
    # one-sided density N = sqrt(2) ARW (ARW = Allan deviation at 1 s = N/sqrt(2)), deg/s/sqrt(Hz) -> rad/s/sqrt(Hz)
    "noise_density_radps_per_rthz": math.sqrt(2.0) * 0.26 / 60.0 * DEG,
    # K = bias instability / sqrt(100 s), rad/s per sqrt(s)
    "bias_walk_radps_per_rts": 5.1 / 3600.0 * DEG / math.sqrt(100.0),
}

SOURCES = ("exact", "difference", "filtered", "levant", "jsbsim")

#: Levant's first-order differentiator parameters (Levant 2003, lambda_1 = 1.5, lambda_0 = 1.1).
LEVANT_LAMBDA1 = 1.5
LEVANT_LAMBDA0 = 1.1
#: The bound stated for :class:`LevantDifferentiator` after convergence on noise-free samples:
#: ``|z1 - f'| <= LEVANT_BOUND_FACTOR * L * T_s`` (see its docstring).
LEVANT_BOUND_FACTOR = 3.0

_BLOCK = 4096


def signal_rng(seed, name):
    """The numpy Generator of signal ``name`` in a run with ``seed``.

    Seeded with ``SeedSequence([seed, crc32(name)])``: the same seed and name
    give the same stream in every run and process, different names independent
    streams.  ``seed = None`` is taken as 0 (runs are reproducible).
    """
    s = 0 if seed is None else int(seed)
    if s < 0:
        raise ValueError(f"seed must be >= 0, got {seed!r}")
    return np.random.default_rng(np.random.SeedSequence([s, zlib.crc32(name.encode("utf-8"))]))


class Normals:
    """Standard normal draws of one Generator, drawn in blocks (a scalar draw costs ~1 us)."""

    def __init__(self, rng):
        self.rng = rng
        self.buf, self.i = [], 0

    def __call__(self):
        i = self.i
        if i >= len(self.buf):
            self.buf, i = self.rng.standard_normal(_BLOCK).tolist(), 0
        self.i = i + 1
        return self.buf[i]


def floor_error(code):
    """The exception Python's ``math.floor`` raises on the quantized value a sensor step reported
    (:data:`flightmfsmc.kernels.sensors.SENSOR_FLOOR_INF` or ``SENSOR_FLOOR_NAN``)."""
    if code == SENSOR_FLOOR_INF:
        return OverflowError("cannot convert float infinity to integer")
    return ValueError("cannot convert float NaN to integer")


def refill_normals(buf, i, fill, rng):
    """One noisy stage's buffer of standard normal draws refilled from its Generator: the draws not used yet
    (``buf[i:fill]``) moved to the front, the rest drawn after them, so the stream is the Generator's own
    whatever the buffer's size.  ``buf`` is a 1-d view written in place; returns the new fill
    (``buf.size``), the next draw being then at 0."""
    left = buf[i:fill].copy()
    buf[:left.size] = left
    buf[left.size:] = rng.standard_normal(buf.size - left.size)
    return buf.size


class _Stage:
    """One stage of :mod:`flightmfsmc.kernels.sensors` with its own state arrays (a run, a stage): what each
    sensor class's call runs.  A subclass sets :attr:`kind`, :attr:`every` and its parameters
    (:meth:`stage_ints`, :meth:`stage_floats`); a noisy one also :attr:`noise_name`."""

    kind = None
    noise_name = None        # the signal whose Generator draws the stage's noise (signal_rng), or None

    def stage_ints(self):
        """``(every, delay samples, low-pass order)`` of the stage."""
        return (self.every, 0, 0)

    def stage_floats(self):
        """The stage's ``FP_*`` parameters (:data:`flightmfsmc.kernels.sensors.N_FP` floats)."""
        return [0.0] * N_FP

    def _new_state(self, seed=None):
        every, delay, _ = self.stage_ints()
        self._ip = np.array([self.stage_ints()], dtype=np.int64)
        self._fp = np.array([[self.stage_floats()]], dtype=float)
        self._ist = np.zeros((1, 1, N_IS), dtype=np.int64)
        self._fst = np.zeros((1, 1, N_FS))
        self._line = np.zeros((1, 1, delay + 1))
        self._win = np.zeros((1, 1, max(1, every)))
        self._nb = np.zeros((1, 1, _BLOCK + 2))
        self._ni = np.zeros((1, 1), dtype=np.int64)
        self._fill = 0 if self.noise_name is not None else _BLOCK + 2
        self._rng = signal_rng(seed, self.noise_name) if self.noise_name is not None else None

    @property
    def held(self):
        """The output held since the last sample instant."""
        return float(self._fst[0, 0, FS_HELD])

    def __call__(self, v):
        if self._fill - self._ni[0, 0] < 2:         # two draws at most per call: top the buffer up
            self._fill = refill_normals(self._nb[0, 0], int(self._ni[0, 0]), self._fill, self._rng)
            self._ni[0, 0] = 0
        x, code = stage_call(self.kind, v, self._ip, self._fp, self._ist, self._fst, self._line, self._win,
                             self._nb, self._ni)
        if code:
            raise floor_error(code)
        return x


class Sensor(_Stage):
    """The sensor chain of one signal: bias and noise, quantization, sample-and-hold, delay.

    Called once per plant step with the true value; at every ``every``-th call
    (a sample instant, the first call included) it forms
    ``q(v + b + sigma n)`` (``q`` rounding half up to a multiple of
    ``quantum``, ``n`` standard normal), advances the bias ``b`` by
    ``sigma_walk n'``, pushes the sample into a delay line of
    ``delay_samples`` samples and returns the sample that comes out; between
    sample instants it returns the held output.  Before ``delay_samples``
    samples exist the line holds the first sample.

    Parameters
    ----------
    name : str
        Signal name with its unit (seeds the noise with :func:`signal_rng`).
    dt : float
        Plant step (s).
    noise_density : float
        White-noise density (signal unit per sqrt(Hz)), ``>= 0``; ``sigma = noise_density sqrt(f_s/2)``.
    bias : float
        Constant bias at ``t = 0`` (signal unit).
    bias_walk_density : float
        Bias random walk (signal unit per sqrt(s)), ``>= 0``.
    quantum : float
        Quantization step (signal unit), ``0`` for none.
    every : int
        Sample period in plant steps (``f_s = 1 / (every dt)``).
    delay_samples : int
        Pure delay in samples (of this sensor), ``>= 0``.
    """

    def __init__(self, name, dt, noise_density=0.0, bias=0.0, bias_walk_density=0.0, quantum=0.0, every=1,
                 delay_samples=0):
        if not (isinstance(every, int) and every >= 1):
            raise ValueError(f"sensor {name}: every must be an integer >= 1, got {every!r}")
        if not (isinstance(delay_samples, int) and delay_samples >= 0):
            raise ValueError(f"sensor {name}: delay_samples must be an integer >= 0, got {delay_samples!r}")
        for label, v in (("noise_density", noise_density), ("bias_walk_density", bias_walk_density),
                         ("quantum", quantum)):
            if not (v >= 0 and math.isfinite(v)):
                raise ValueError(f"sensor {name}: {label} must be finite and >= 0, got {v!r}")
        if not math.isfinite(bias):
            raise ValueError(f"sensor {name}: bias must be finite, got {bias!r}")
        self.name = name
        self.dt = float(dt)
        self.every = every
        self.Ts = every * self.dt
        self.fs_hz = 1.0 / self.Ts
        self.noise_density = float(noise_density)
        self.sigma = self.noise_density * math.sqrt(self.fs_hz / 2.0)
        self.bias0 = float(bias)
        self.sigma_walk = float(bias_walk_density) * math.sqrt(self.Ts)
        self.quantum = float(quantum)
        self.delay_samples = delay_samples
        self.kind, self.noise_name = ST_CHAIN, name
        self.reset(0)

    def stage_ints(self):
        return (self.every, self.delay_samples, 0)

    def stage_floats(self):
        f = [0.0] * N_FP
        f[FP_SIGMA], f[FP_WALK], f[FP_QUANTUM], f[FP_TS] = self.sigma, self.sigma_walk, self.quantum, self.Ts
        return f

    @property
    def b(self):
        """The bias now (signal unit)."""
        return float(self._fst[0, 0, FS_B])

    def reset(self, seed=None):
        """Restart: bias back to ``bias``, empty delay line, noise stream of ``(seed, name)``."""
        self._new_state(seed)
        self._fst[0, 0, FS_B] = self.bias0


class _Sampled(_Stage):
    """Base of the sources that run at the sample instants of their rate signal (every ``every`` plant steps)."""

    def __init__(self, dt, every):
        self.every = every
        self.Ts = every * float(dt)

    def stage_floats(self):
        f = [0.0] * N_FP
        f[FP_TS] = self.Ts
        return f


class Difference(_Sampled):
    """Backward difference ``(r[k] - r[k-1]) / T_s`` of a measured rate; 0 at the first sample.

    It is the mean derivative over the last sample period (the derivative at
    ``t_k - T_s/2`` to second order): for an input held over the period, its
    input term is exact and its state terms lag by half a sample.
    """

    kind = ST_DIFF

    def __init__(self, dt, every):
        super().__init__(dt, every)
        self.reset()

    def reset(self, seed=None):
        self._new_state(seed)


class LowPass:
    """Unity-gain low-pass of order 1 or 2, discretized exactly (zero-order hold) at ``T_s``.

    ``order = 1``: ``w_c / (s + w_c)``; ``order = 2``: ``w_c^2 / (s^2 + 2 zeta w_c s + w_c^2)``,
    ``w_c = 2 pi cutoff_hz``.  Each sample ``x[k]`` is held over the next
    interval; the state is advanced with it and the output read after the
    update (``y[k] = C (Phi s[k-1] + Gamma x[k])``), so a first-order filter is
    ``y[k] = a y[k-1] + (1 - a) x[k]`` with ``a = exp(-w_c T_s)``.  Starts at
    rest (``y = 0``).

    Parameters
    ----------
    order : {1, 2}
    cutoff_hz : float
        Cut-off (natural) frequency (Hz), below the Nyquist frequency.
    zeta : float
        Damping ratio of the second-order filter.
    Ts : float
        Sample period (s).
    """

    def __init__(self, order, cutoff_hz, zeta, Ts):
        from .discretize import zoh

        if order not in (1, 2):
            raise ValueError(f"filter order must be 1 or 2, got {order!r}")
        if not (cutoff_hz > 0 and cutoff_hz < 0.5 / Ts):
            raise ValueError(f"cutoff_hz must be in (0, {0.5 / Ts:g}) Hz (the Nyquist frequency), got {cutoff_hz!r}")
        if order == 2 and not zeta > 0:
            raise ValueError(f"zeta must be positive, got {zeta!r}")
        w = 2.0 * math.pi * cutoff_hz
        self.order, self.cutoff_hz, self.zeta, self.Ts = order, float(cutoff_hz), float(zeta), float(Ts)
        if order == 1:
            A, B = np.array([[-w]]), np.array([[w]])
        else:
            A, B = np.array([[0.0, 1.0], [-w * w, -2.0 * zeta * w]]), np.array([[0.0], [w * w]])
        Ad, Bd = zoh(A, B, Ts)
        self._Ad = Ad.tolist()
        self._Bd = Bd[:, 0].tolist()
        # a filter alone is a synchroniser's stage of one plant step per sample, no window, no delay: the
        # filter's own step (flightmfsmc.kernels.sensors), started at rest
        self._sync = None
        self.reset()

    def coefficients(self):
        """Its ``FP_A00 .. FP_B1`` entries: ``Ad`` row-major (zero-padded to 2 x 2) and ``Bd``."""
        f = [0.0] * N_FP
        Ad, Bd = self._Ad, self._Bd
        f[FP_A00], f[FP_B0] = Ad[0][0], Bd[0]
        if self.order == 2:
            f[FP_A01], f[FP_A10], f[FP_A11], f[FP_B1] = Ad[0][1], Ad[1][0], Ad[1][1], Bd[1]
        return f

    def reset(self, seed=None):
        self._state = np.zeros((1, 1, N_FS))

    @property
    def s(self):
        """The filter's state (a list of ``order`` floats)."""
        return self._state[0, 0, 3:3 + self.order].tolist()

    def __call__(self, x):
        # the synchroniser's stage with every = 1 and no delay passes x through; its k > 0 skips the start
        if self._sync is None:
            self._sync = _Filter(self)
        return self._sync.step(self._state, x)


class _Filter(_Stage):
    """A :class:`LowPass` run as the filter of a synchronising stage of one sample (no window, no delay)."""

    kind = ST_SYNC

    def __init__(self, lp):
        self.every, self.order = 1, lp.order
        self._floats = lp.coefficients()
        self._new_state()
        self._ist[0, 0, 0] = 1           # past the first call: no steady-state start

    def stage_ints(self):
        return (1, 0, self.order)

    def stage_floats(self):
        return self._floats

    def step(self, state, x):
        self._fst = state
        self._ist[0, 0, 0] = 1
        y, _ = stage_call(self.kind, x, self._ip, self._fp, self._ist, self._fst, self._line, self._win, self._nb,
                          self._ni)
        return y


class FilteredDifference(Difference):
    """:class:`Difference` followed by a :class:`LowPass` at the same sample period."""

    kind = ST_FDIFF

    def __init__(self, dt, every, order, cutoff_hz, zeta):
        self.filter = LowPass(order, cutoff_hz, zeta, every * float(dt))
        super().__init__(dt, every)

    def stage_ints(self):
        return (self.every, 0, self.filter.order)

    def stage_floats(self):
        f = self.filter.coefficients()
        f[FP_TS] = self.Ts
        return f


class LevantDifferentiator(_Sampled):
    """Levant's first-order robust exact differentiator, explicit-Euler discretized.

    Continuous form (Levant, "Robust exact differentiation via sliding mode
    technique", Automatica 34(3), 1998; parameters of Levant, "Higher-order
    sliding modes, differentiation and output-feedback control", Int. J.
    Control 76(9-10), 2003)::

        z0' = -lambda1 L^(1/2) |z0 - f|^(1/2) sign(z0 - f) + z1
        z1' = -lambda0 L sign(z0 - f),      lambda1 = 1.5, lambda0 = 1.1

    with ``L`` an upper bound of ``|f''|`` (the Lipschitz constant of the
    derivative ``f'``).  Discretized at the rate signal's sample period ``T_s``
    with explicit Euler; the output is ``z1``.  Starts with ``z0 = f(0)``,
    ``z1 = 0``.

    Stated bound (what ``tests/test_sensors.py`` checks): on noise-free samples
    of a signal with ``|f''| <= L``, after the finite convergence time
    (Levant 1998: it depends on the initial error; for ``|f'(0)| <= L t_c``
    under ``t_c``), ``|z1 - f'| <= 3 L T_s``.  Levant's sampled-data accuracy
    is ``O(L T_s)`` with constants the theory does not give in closed form;
    each step moves ``z1`` by ``lambda0 L T_s = 1.1 L T_s``; measured on sines
    of 0.5 to 20 rad/s at ``T_s`` = 1 and 5 ms with ``L`` = 1 to 5 times
    ``max |f''|``, the largest error after convergence was 2.7 ``L T_s``, so
    the stated factor 3 is a measured bound, not a theorem.  With noise of
    magnitude ``eps`` the accuracy is of order ``sqrt(L eps)`` (Levant 1998).

    Parameters
    ----------
    dt : float
        Plant step (s).
    every : int
        Sample period in plant steps.
    lipschitz : float
        ``L`` (units of the signal per s^2), positive.
    """

    def __init__(self, dt, every, lipschitz):
        if not (lipschitz > 0 and math.isfinite(lipschitz)):
            raise ValueError(f"lipschitz must be positive and finite, got {lipschitz!r}")
        super().__init__(dt, every)
        self.L = float(lipschitz)
        self._c1 = LEVANT_LAMBDA1 * math.sqrt(self.L)
        self._c0 = LEVANT_LAMBDA0 * self.L
        self.reset()

    kind = ST_LEVANT

    def stage_floats(self):
        f = super().stage_floats()
        f[FP_C0], f[FP_C1] = self._c0, self._c1
        return f

    @property
    def bound(self):
        """The stated post-convergence bound on ``|z1 - f'|`` (units of the derivative)."""
        return LEVANT_BOUND_FACTOR * self.L * self.Ts

    def reset(self, seed=None):
        self._new_state(seed)


class Synchronizer(_Stage):
    """The delay of an acceleration source, applied to an actuator-position measurement.

    The backward difference of a rate sampled every ``n`` plant steps is the
    mean derivative over the last sample period; for a plant whose input is
    held over each step (``p[k] = p[k-1] + dt (f(x) + b d[k])`` up to the
    state terms) that is ``b`` times the mean of the last ``n`` positions.  So
    the synchronised position is: at each of the rate sensor's sample
    instants, the mean of the last ``n`` positions, passed through the rate
    sensor's delay (``delay_samples``) and then, for a ``filtered`` source, the
    same :class:`LowPass`; held between instants.  Then ``b`` times it has
    exactly the lag of the acceleration the controller sees (as INDI
    implementations synchronise), which ``tests/test_sensors.py`` checks on a
    pure integrator.

    Parameters
    ----------
    name : str
        The position signal (for errors).
    dt : float
        Plant step (s).
    every, delay_samples : int
        Of the rate signal's sensor.
    lowpass : LowPass or None
        A fresh copy of the source's filter, or ``None`` for a difference.
    """

    kind = ST_SYNC

    def __init__(self, name, dt, every, delay_samples, lowpass=None):
        self.name = name
        self.every, self.delay_samples = every, delay_samples
        self.lowpass = lowpass
        self.reset()

    def stage_ints(self):
        return (self.every, self.delay_samples, self.lowpass.order if self.lowpass is not None else 0)

    def stage_floats(self):
        return self.lowpass.coefficients() if self.lowpass is not None else [0.0] * N_FP

    def reset(self, seed=None):
        self._new_state(seed)


class SensorSuite:
    """Maps the true measurement vector to the measured one, once per plant step.

    Parameters
    ----------
    names : sequence of str
        The measurement vector's names (plant outputs, then plant inputs).
    direct : dict
        Signal name -> :class:`Sensor` (the ``exact`` and ``jsbsim`` sources included).
    derived : dict
        Signal name -> ``(source, rate signal name)``: a :class:`Difference`,
        :class:`FilteredDifference` or :class:`LevantDifferentiator` fed with
        the measured rate.
    sync : dict
        Position signal name -> :class:`Synchronizer`.
    describe : dict, optional
        Signal name -> description for the run's metadata.

    Attributes
    ----------
    measured_names : list of str
        The signals the suite changes, in measurement order; the log holds them as ``<name>_meas``.
    """

    def __init__(self, names, direct=None, derived=None, sync=None, describe=None):
        names = list(names)
        self.names = names
        direct, derived, sync = dict(direct or {}), dict(derived or {}), dict(sync or {})
        for group in (direct, derived, sync):
            for n in group:
                if n not in names:
                    raise ValueError(f"sensor signal {n!r} is not a measurement; expected one of {names}")
        both = (set(direct) & set(derived)) | (set(sync) & set(derived))
        if both:
            raise ValueError(f"signal {sorted(both)[0]!r} has two sources")
        for n, (src, rate) in derived.items():
            if rate not in names:
                raise ValueError(f"{n}: rate signal {rate!r} is not a measurement; expected one of {names}")
            if rate in derived:
                raise ValueError(f"{n}: rate signal {rate!r} is itself derived")
        self._direct = [(names.index(n), s) for n, s in direct.items()]
        self._derived = [(names.index(n), s, names.index(r)) for n, (s, r) in derived.items()]
        self._sync = [(names.index(n), s) for n, s in sync.items()]
        changed = set(direct) | set(derived) | set(sync)
        self.measured_names = [n for n in names if n in changed]
        self._idx = [names.index(n) for n in self.measured_names]
        self.objects = [s for _, s in self._direct] + [s for _, s, _ in self._derived] + [s for _, s in self._sync]
        self.describe = dict(describe or {})
        # the stages of flightmfsmc.kernels.sensors in measurement order: the direct chains, the derived
        # sources, the synchronisers; what each writes and (a derived one) reads
        self.stage_kinds = np.array([o.kind for o in self.objects], dtype=np.int64)
        self.stage_targets = np.array([i for i, _ in self._direct] + [i for i, _, _ in self._derived]
                                      + [i for i, _ in self._sync], dtype=np.int64)
        self.stage_sources = np.array([i for i, _ in self._direct] + [j for _, _, j in self._derived]
                                      + [i for i, _ in self._sync], dtype=np.int64)
        self.stage_ints = np.array([o.stage_ints() for o in self.objects], dtype=np.int64).reshape(-1, 3)
        self.noise_names = [o.noise_name for o in self.objects]
        self._n_out = None
        self.reset()

    def stage_floats(self):
        """The stages' ``FP_*`` parameters, shape (stages, N_FP)."""
        return np.array([o.stage_floats() for o in self.objects], dtype=float).reshape(-1, N_FP)

    def new_state(self, seed=None, runs=1, buffer=_BLOCK + 2):
        """Fresh state arrays for ``runs`` runs of this suite (:func:`flightmfsmc.kernels.sensors.sensors_measure`):
        ``(ist, fst, line, win, nb, ni)``, the chains' biases at their ``bias``, and the stages' noise
        Generators of ``seed`` (``None`` for a stage that draws nothing: no noise, no bias walk)."""
        S = len(self.objects)
        ist = np.zeros((runs, S, N_IS), dtype=np.int64)
        fst = np.zeros((runs, S, N_FS))
        for s, o in enumerate(self.objects):
            if o.kind == ST_CHAIN:
                fst[:, s, FS_B] = o.bias0
        line = np.zeros((runs, S, 1 + int(self.stage_ints[:, 1].max(initial=0))))
        win = np.zeros((runs, S, max(1, int(self.stage_ints[:, 0].max(initial=1)))))
        nb = np.zeros((runs, S, buffer))
        ni = np.zeros((runs, S), dtype=np.int64)
        # a Generator for each stage that draws (noise or a bias walk): the others read no draws
        rngs = [signal_rng(seed, n) if n is not None and (o.sigma or o.sigma_walk) else None
                for n, o in zip(self.noise_names, self.objects)]
        return (ist, fst, line, win, nb, ni), rngs

    def reset(self, seed=None):
        for obj in self.objects:
            obj.reset(seed)
        (self._ist, self._fst, self._line, self._win, self._nb, self._ni), self._rngs = self.new_state(seed)
        self._fp = self.stage_floats()[None]
        self._fill = np.where([r is None for r in self._rngs], self._nb.shape[2], 0).astype(np.int64)
        self._calls_left = 0

    def _top_up(self):
        """Every noisy stage's buffer refilled from its Generator (the same stream whatever the block size)."""
        for s, rng in enumerate(self._rngs):
            if rng is None:
                continue
            self._fill[s] = refill_normals(self._nb[0, s], int(self._ni[0, s]), int(self._fill[s]), rng)
            self._ni[0, s] = 0
        self._calls_left = int((self._fill - self._ni[0]).min(initial=self._nb.shape[2])) // 2

    def measure(self, true):
        """The measured vector (a new list) for the true vector ``true`` of this plant step
        (:func:`flightmfsmc.kernels.sensors.sensors_measure`)."""
        if self._calls_left <= 0:
            self._top_up()
        self._calls_left -= 1
        n = len(true)
        if self._n_out is None or self._n_out[0].shape[1] != n:
            self._n_out = (np.zeros((1, n)), np.zeros((1, 0)), np.zeros((1, n)), np.zeros((1, 0)))
        Y, Dp, Ym, Dm = self._n_out
        Y[0] = true
        code = measure_call(Y, Dp, Ym, Dm, self.stage_kinds, self.stage_targets, self.stage_sources,
                            self.stage_ints, self._fp, self._ist, self._fst, self._line, self._win, self._nb,
                            self._ni, 0)
        if code:
            raise floor_error(code)
        return Ym[0].tolist()

    def picked(self, measured):
        """The values of :attr:`measured_names` in ``measured``."""
        return [measured[i] for i in self._idx]


# ---------------------------------------------------------------- scenario hook
from .errors import ScenarioError  # noqa: E402
from .schema import Field  # noqa: E402

SENSOR_SCHEMA = {
    "source": Field("str", "exact", choices=SOURCES,
                    doc="how the signal is measured: 'exact' (the plant's signal through this chain) for any "
                        "signal; for a channel's rate derivative also 'difference', 'filtered', 'levant' (from the "
                        "measured rate) or 'jsbsim' (JSBSim's own pdot/rdot through this chain, JSBSim plants only)"),
    "noise_density": Field("float", None, low=0.0,
                           doc="white-noise density (signal unit per sqrt(Hz)), sigma = density sqrt(rate/2); "
                               "default: the tactical-grade gyro's 1.07e-4 rad/s/sqrt(Hz) for a signal in rad/s, "
                               "0 otherwise"),
    "bias": Field("float", 0.0, doc="constant bias (signal unit)"),
    "bias_walk_density": Field("float", None, low=0.0,
                               doc="bias random walk (signal unit per sqrt(s)); default: the gyro's 2.47e-6 "
                                   "rad/s/sqrt(s) for a signal in rad/s, 0 otherwise"),
    "quantum": Field("float", 0.0, low=0.0, doc="quantization step (signal unit), 0 for none"),
    "rate_hz": Field("float", 0.0, low=0.0,
                     doc="sample rate (Hz), an integer divisor of the plant rate; 0: every plant step"),
    "delay_samples": Field("int", 0, low=0, doc="pure delay (samples of this sensor)"),
    "rate_signal": Field("str", "", doc="derived sources: the rate they differentiate (default: the y of the "
                                        "channel whose ydot this signal is)"),
    "filter_order": Field("int", 2, choices=(1, 2), doc="'filtered': low-pass order"),
    "cutoff_hz": Field("float", 20.0, low=0.0, low_open=True, doc="'filtered': low-pass cut-off (Hz)"),
    "zeta": Field("float", 0.7071, low=0.0, low_open=True, doc="'filtered', order 2: damping ratio"),
    "lipschitz": Field("float", 0.0, low=0.0,
                       doc="'levant': Lipschitz constant L of the derivative, a bound of |d^2 rate/dt^2| "
                           "(signal unit per s)"),
    "synchronize": Field("bool", False,
                         doc="'difference'/'filtered': give the channel's applied-actuator-position measurement the "
                             "same delay (the mean over the rate sensor's sample period, its delay, the filter)"),
}

_CHAIN_KEYS = ("noise_density", "bias", "bias_walk_density", "quantum", "rate_hz", "delay_samples")
_DERIVED_KEYS = ("rate_signal", "filter_order", "cutoff_hz", "zeta", "lipschitz", "synchronize")


def _every(rate_hz, dt, file, key):
    if rate_hz == 0:
        return 1
    n = 1.0 / (rate_hz * dt)
    every = int(round(n))
    if every < 1 or abs(n - every) > 1e-9 * max(1.0, n):
        raise ScenarioError(file, key, f"a sample rate that divides the plant rate {1.0 / dt:g} Hz by an integer",
                            rate_hz)
    return every


def _gyro_default(value, name, what):
    if value is not None:
        return value
    if unit_suffix(name) == "radps":
        return TACTICAL_GYRO["noise_density_radps_per_rthz" if what == "noise" else "bias_walk_radps_per_rts"]
    return 0.0


def build_suite(tables, names, channels, dt, plant=None, file=None):
    """A :class:`SensorSuite` from validated ``[sensors.<signal>]`` tables, or ``None`` when there are none.

    Parameters
    ----------
    tables : dict
        Signal name -> table validated by :data:`SENSOR_SCHEMA`.
    names : sequence of str
        Measurement names (plant outputs, then plant inputs).
    channels : sequence of flightmfsmc.simulation.Channel
    dt : float
        Plant step (s).
    plant : object, optional
        For the ``jsbsim`` source (a JSBSim plant only).
    file : str or Path, optional
        For error messages.

    Raises
    ------
    ScenarioError
        Unknown signal, a derived source on a signal that is no channel's
        ``ydot``, chain keys on a derived source, bad sample rate, a
        ``levant`` source without ``lipschitz``, ``synchronize`` on a source
        that has no linear delay, a ``jsbsim`` source on another plant.
    """
    if not tables:
        return None
    names = list(names)
    ydot_of = {ch.ydot: ch for ch in channels}
    direct, derived, sync, describe = {}, {}, {}, {}
    rate_every, rate_delay = {}, {}
    for name, t in tables.items():
        if name not in names:
            raise ScenarioError(file, f"sensors.{name}", "a measured signal (a plant output or input): "
                                + ", ".join(names))
    # the direct sensors first (rate signals need their sampling)
    for name, t in tables.items():
        key = f"sensors.{name}"
        src = t["source"]
        if src in ("difference", "filtered", "levant"):
            continue
        if src == "jsbsim":
            from .plants.jsbsim_plant import JSBSimPlant

            if not isinstance(plant, JSBSimPlant):
                raise ScenarioError(file, f"{key}.source", "a JSBSim plant for source 'jsbsim' (JSBSim's own "
                                    "pdot/rdot); on other plants use 'exact'", src)
            if name not in ydot_of:
                raise ScenarioError(file, f"{key}.source", "'jsbsim' on a channel's rate derivative (ydot)", name)
        for k in _DERIVED_KEYS:
            if t[k] != SENSOR_SCHEMA[k].default:
                raise ScenarioError(file, f"{key}.{k}", f"no {k} for source {src!r} (it is for the derived "
                                    "sources difference, filtered, levant)", t[k])
        every = _every(t["rate_hz"], dt, file, f"{key}.rate_hz")
        noise = _gyro_default(t["noise_density"], name, "noise")
        walk = _gyro_default(t["bias_walk_density"], name, "walk")
        try:
            direct[name] = Sensor(name, dt, noise, t["bias"], walk, t["quantum"], every, t["delay_samples"])
        except ValueError as exc:
            raise ScenarioError(file, key, str(exc)) from None
        rate_every[name], rate_delay[name] = every, t["delay_samples"]
        s = direct[name]
        describe[name] = (f"{src}: noise {noise:.3g} {unit_suffix(name)}/sqrt(Hz) (sigma {s.sigma:.3g} at {s.fs_hz:g} Hz), "
                          f"bias {t['bias']:g}, bias walk {walk:.3g}/sqrt(s), quantum {t['quantum']:g}, "
                          f"delay {t['delay_samples']} samples")
    for name, t in tables.items():
        key = f"sensors.{name}"
        src = t["source"]
        if src not in ("difference", "filtered", "levant"):
            continue
        ch = ydot_of.get(name)
        if ch is None:
            raise ScenarioError(file, f"{key}.source", f"source {src!r} on a channel's rate derivative (the ydot of "
                                "a [channels.<name>] table): " + ", ".join(ydot_of), name)
        for k in _CHAIN_KEYS:
            if t[k] not in (None, SENSOR_SCHEMA[k].default):
                raise ScenarioError(file, f"{key}.{k}", f"no {k} for the derived source {src!r} (its noise, "
                                    "sampling and delay are those of the rate signal's sensor)", t[k])
        rate = t["rate_signal"] or ch.y
        if rate not in names:
            raise ScenarioError(file, f"{key}.rate_signal", "a measured signal: " + ", ".join(names), rate)
        if rate in tables and tables[rate]["source"] != "exact":
            raise ScenarioError(file, f"{key}.rate_signal", "a rate measured directly (source 'exact')", rate)
        every, delay = rate_every.get(rate, 1), rate_delay.get(rate, 0)
        try:
            if src == "difference":
                obj = Difference(dt, every)
                obj.reset()
            elif src == "filtered":
                obj = FilteredDifference(dt, every, t["filter_order"], t["cutoff_hz"], t["zeta"])
            else:
                if t["lipschitz"] <= 0:
                    raise ScenarioError(file, f"{key}.lipschitz", "a positive Lipschitz constant L for source "
                                        "'levant' (a bound of the second derivative of the rate)", t["lipschitz"])
                obj = LevantDifferentiator(dt, every, t["lipschitz"])
        except ScenarioError:
            raise
        except ValueError as exc:
            raise ScenarioError(file, key, str(exc)) from None
        derived[name] = (obj, rate)
        describe[name] = f"{src} of {rate}" + (f" (order {t['filter_order']}, {t['cutoff_hz']:g} Hz)"
                                               if src == "filtered" else "") \
            + (f" (L = {t['lipschitz']:g})" if src == "levant" else "")
        if t["synchronize"]:
            if src == "levant":
                raise ScenarioError(file, f"{key}.synchronize", "false for source 'levant' (a nonlinear "
                                    "differentiator has no delay to copy)", True)
            pos = ch.input
            if pos in sync:
                raise ScenarioError(file, f"{key}.synchronize", f"one synchronised source per input ({pos})", True)
            lp = None if src == "difference" else LowPass(t["filter_order"], t["cutoff_hz"], t["zeta"], obj.Ts)
            inner = direct.pop(pos, None)
            if inner is not None:
                raise ScenarioError(file, f"{key}.synchronize", f"no sensor table on the synchronised position "
                                    f"{pos} (give its noise here or drop synchronize)", True)
            sync[pos] = Synchronizer(pos, dt, every, delay, lp)
            describe[pos] = f"synchronised with {name} ({src})"
    try:
        return SensorSuite(names, direct, derived, sync, describe)
    except ValueError as exc:
        raise ScenarioError(file, "sensors", str(exc)) from None
