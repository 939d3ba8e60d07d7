"""The thesis's example nonlinear systems (sections 3.3.1, 3.3.2, 3.3.3).

Owns the three example plants and their input-influence gain ``b`` (constant,
or ``b(t) = (b_high - b_low)/2 sin(w t) + (b_high + b_low)/2`` as in 3.3.1),
integrated with classical RK4 with the input held over each step.  The
equations, the RK4 step and the coefficients are the compiled functions of
``flightmfsmc.kernels.examples``; these classes hold a plant's constants and
state for them, and hand the closed loop the same arrays
(:meth:`ExamplePlant.compiled_form`), so the per-step loop and the compiled
loop step the plant with one implementation.  It must not know about
controllers or scenario files beyond its own parameters.

- ``example_3_3_1``: ``xddot + 3 x xdot + 5 x^2 = b u``
- ``example_3_3_2``: ``xddot1 + x1 x2 - 3 xdot1 + 4 x2^3 = b1 u1``,
  ``xddot2 + 4 xdot2 x1 + x1^2 + 7 x2 = b2 u2``
- ``example_3_3_3``: ``xdot + 7 x + 5 x^3 = b u``

The systems are dimensionless: names carry ``_nd`` (non-dimensional) with
``ps``/``ps2`` for per second and per second squared.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..kernels.examples import (C_VARYING, EXAMPLE_331, EXAMPLE_332, EXAMPLE_333, EXAMPLE_335, N_COEF, WORK,
                                coefficient_call, example_deriv, example_outputs, example_step)


__all__ = ["InputGain", "CompiledExample", "ExamplePlant", "Example331", "Example332", "Example333", "SCHEMA",
           "CLASSES", "from_config"]


class InputGain:
    """Constant or sinusoidally varying input-influence gain ``b(t)``.

    Parameters
    ----------
    value : float, optional
        Constant gain (used when ``low``/``high`` are not given).
    low, high : float, optional
        Bounds of the varying gain ``(high-low)/2 sin(w t) + (high+low)/2``.
    frequency_radps : float
        ``w`` (rad/s), 1 in the thesis.
    """

    def __init__(self, value=None, low=None, high=None, frequency_radps=1.0):
        if (low is None) != (high is None):
            raise ValueError("give both b_low and b_high, or neither")
        if low is None and value is None:
            raise ValueError("give b or b_low and b_high")
        self.varying = low is not None
        self.value, self.low, self.high, self.w = value, low, high, float(frequency_radps)
        if self.varying:
            self.amp = (high - low) / 2.0
            self.mid = (high + low) / 2.0
            self._par = np.array([1.0, self.amp, self.w, self.mid])
        else:
            self._par = np.array([0.0, 0.0, self.w, float(value)])

    def kernel_params(self):
        """The ``N_COEF`` values of this coefficient in a plant's ``par`` (:mod:`flightmfsmc.kernels.examples`)."""
        return self._par.tolist()

    def __call__(self, t):
        return coefficient_call(self._par, 0, float(t))


class CompiledExample(NamedTuple):
    """What the compiled closed loop needs to step an example plant (:meth:`ExamplePlant.compiled_form`)."""

    kind: int                #: ``flightmfsmc.kernels.examples.EXAMPLE_*``
    substeps: int            #: RK4 steps per plant step
    par: np.ndarray          #: the coefficients, ``N_COEF`` values each
    x: np.ndarray            #: a copy of the state now
    gain_of: dict            #: ``(output, input) -> coefficient index`` of :meth:`ExamplePlant.input_gain`
    varying: bool            #: whether a logged gain depends on time


class ExamplePlant:
    """RK4 integration of ``xdot = f(t, x, d)`` with ``d`` held over each step.

    Subclasses give ``kind`` (the system of :mod:`flightmfsmc.kernels.examples`),
    ``state_names, input_names, output_names`` and ``gain_map``.

    Parameters
    ----------
    dt : float
        Plant step (s).
    gains : sequence of InputGain
        One gain per input.
    x0 : sequence of float
        Initial state.
    substeps : int
        RK4 steps per plant step (>= 1).
    """

    kind: int = 0
    state_names: tuple = ()
    input_names: tuple = ()
    output_names: tuple = ()
    # (output name, input name) -> index of the gain that maps them
    gain_map: dict = {}
    n_gains: int | None = None   # default: one gain per input

    def __init__(self, dt, gains, x0, substeps=1):
        n_gains = len(self.input_names) if self.n_gains is None else self.n_gains
        if len(gains) != n_gains:
            raise ValueError(f"{type(self).__name__} needs {n_gains} gains, got {len(gains)}")
        if len(x0) != len(self.state_names):
            raise ValueError(f"x0 must have {len(self.state_names)} values {list(self.state_names)}, got {list(x0)}")
        if self.kind not in (EXAMPLE_331, EXAMPLE_332, EXAMPLE_333, EXAMPLE_335):
            raise TypeError(f"{type(self).__name__}.kind must be one of the compiled example systems "
                            f"(flightmfsmc.kernels.examples.EXAMPLE_*), got {self.kind!r}; another system is a "
                            "plant of its own (flightmfsmc.protocols.Plant)")
        if not (isinstance(substeps, int) and substeps >= 1):
            raise ValueError(f"substeps must be an integer >= 1, got {substeps!r}")
        self.dt = float(dt)
        self.gains = tuple(gains)
        self.x0 = [float(v) for v in x0]
        self.substeps = substeps
        self.name = type(self).__name__
        n = len(self.state_names)
        self._par = np.array([v for c in self.coefficients() for v in c.kernel_params()], dtype=float)
        self._x = np.zeros(n)
        self._d = np.zeros(len(self.input_names))
        self._y = np.zeros(len(self.output_names))
        self._work = np.zeros(WORK * n)
        self.reset()

    def coefficients(self):
        """The plant's coefficients in the order of its ``par`` (the input gains first)."""
        return self.gains

    @property
    def x(self):
        """The state now, a list."""
        return self._x.tolist()

    def reset(self, seed=None):
        self._x[:] = self.x0
        self.k = 0
        self.t = 0.0
        return self.outputs(0.0, self.x0, [0.0] * len(self.input_names))

    def step(self, d):
        self._d[:] = d
        example_step(self.kind, self._par, self.dt, self.substeps, self.k, self._x, self._d, self._y, self._work)
        self.k += 1
        self.t = self.k * self.dt
        return self._y.tolist()

    def deriv(self, t, x, d):
        """``xdot`` at ``(t, x)`` under input ``d`` (lists), a list."""
        f = np.empty(len(self.state_names))
        example_deriv(self.kind, self._par, float(t), np.array(x, dtype=float), np.array(d, dtype=float), f)
        return f.tolist()

    def outputs(self, t, x, d):
        """The outputs at ``(t, x)`` under input ``d`` (lists), a list."""
        y = np.empty(len(self.output_names))
        example_outputs(self.kind, self._par, float(t), np.array(x, dtype=float), np.array(d, dtype=float), y,
                             np.empty(len(self.state_names)))
        return y.tolist()

    def input_gain(self, output, input, t):
        idx = self.gain_map.get((output, input))
        return 0.0 if idx is None else coefficient_call(self._par, idx, float(t))

    def compiled_form(self):
        """The constants and a copy of the state the compiled closed loop steps this plant with
        (:class:`CompiledExample`); ``None`` when :meth:`step` is not this class's (replaced on the instance or
        in a subclass: the loop then calls that step back through Python)."""
        if "step" in vars(self) or type(self).step is not ExamplePlant.step:
            return None
        varying = any(self._par[N_COEF * i + C_VARYING] != 0.0 for i in set(self.gain_map.values()))
        return CompiledExample(self.kind, self.substeps, self._par.copy(), self._x.copy(), dict(self.gain_map),
                               varying)


class Example331(ExamplePlant):
    """Thesis 3.3.1: ``xddot + 3 x xdot + 5 x^2 = b u``."""

    kind = EXAMPLE_331
    state_names = ("x_nd", "xdot_ndps")
    input_names = ("u_nd",)
    output_names = ("x_nd", "xdot_ndps", "xddot_ndps2")
    gain_map = {("xddot_ndps2", "u_nd"): 0}


class Example332(ExamplePlant):
    """Thesis 3.3.2: two coupled second-order systems with gains ``b1``, ``b2``."""

    kind = EXAMPLE_332
    state_names = ("x1_nd", "x1dot_ndps", "x2_nd", "x2dot_ndps")
    input_names = ("u1_nd", "u2_nd")
    output_names = ("x1_nd", "x1dot_ndps", "x1ddot_ndps2", "x2_nd", "x2dot_ndps", "x2ddot_ndps2")
    gain_map = {("x1ddot_ndps2", "u1_nd"): 0, ("x2ddot_ndps2", "u2_nd"): 1}


class Example333(ExamplePlant):
    """Thesis 3.3.3: ``xdot + 7 x + 5 x^3 = b u`` (the roll-rate analogue)."""

    kind = EXAMPLE_333
    state_names = ("x_ndps",)
    input_names = ("u_nd",)
    output_names = ("x_ndps", "xdot_ndps2")
    gain_map = {("xdot_ndps2", "u_nd"): 0}


# ---------------------------------------------------------------- scenario hook
from ..errors import ScenarioError  # noqa: E402
from ..schema import Field  # noqa: E402

SCHEMA = {
    "type": Field("str", doc="'example_3_3_1', 'example_3_3_2' or 'example_3_3_3'"),
    "b": Field("floats", [], doc="constant input gains, one per input"),
    "b_low": Field("floats", [], doc="lower bounds of the sinusoidally varying gains"),
    "b_high": Field("floats", [], doc="upper bounds of the sinusoidally varying gains"),
    "b_frequency_radps": Field("float", 1.0, doc="frequency of the gain variation (rad/s)", low=0.0),
    "x0": Field("floats", [], doc="initial state (default zeros)"),
    "substeps": Field("int", 1, doc="RK4 steps per plant step", low=1, high=10000),
}

CLASSES = {"example_3_3_1": Example331, "example_3_3_2": Example332, "example_3_3_3": Example333}


def from_config(cfg, dt, ctx):
    """Build an example plant from a validated ``[plant]`` table."""
    cls = CLASSES[cfg["type"]]
    m = len(cls.input_names)
    if cfg["b_low"] or cfg["b_high"]:
        if cfg["b"]:
            raise ScenarioError(ctx.file, "plant.b", "either b (constant) or b_low/b_high (varying), not both")
        for key in ("b_low", "b_high"):
            if len(cfg[key]) != m:
                raise ScenarioError(ctx.file, f"plant.{key}", f"{m} values (one per input {list(cls.input_names)})",
                                    cfg[key])
        gains = [InputGain(low=lo, high=hi, frequency_radps=cfg["b_frequency_radps"])
                 for lo, hi in zip(cfg["b_low"], cfg["b_high"])]
    else:
        if len(cfg["b"]) != m:
            raise ScenarioError(ctx.file, "plant.b", f"{m} values (one per input {list(cls.input_names)})", cfg["b"])
        gains = [InputGain(value=v) for v in cfg["b"]]
    x0 = cfg["x0"] or [0.0] * len(cls.state_names)
    if len(x0) != len(cls.state_names):
        raise ScenarioError(ctx.file, "plant.x0", f"{len(cls.state_names)} values for {list(cls.state_names)}", x0)
    plant = cls(dt, gains, x0, substeps=cfg["substeps"])
    plant.gains_time_varying = any(g.varying for g in gains)
    return plant
