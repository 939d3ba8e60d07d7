"""The thesis's MIMO example system with a coupled input matrix (section 3.3.5).

Owns :class:`Example335`, two coupled second-order systems
``xddot1 + a1(t) xdot1^2 cos(3 x1) x2 = b11(t) u1 + b12(t) u2`` and
``xddot2 + a2(t) xdot2^2 x2 xdot1 = b21(t) u1 + b22(t) u2`` with
``a_i(t) = (a_upp - a_low)/2 sin(t) + (a_upp + a_low)/2`` and every entry of
``B`` varied by ``+ sin(3 t)`` (appendix 6.5, ``const_parm_sw = 0``,
``constant_b = 1``), integrated with RK4 with the input held over each step (the compiled
equations and step of ``flightmfsmc.kernels.examples``, as the other examples).
It must not know about controllers or scenario files beyond its own
parameters.  Names carry ``_nd`` (non-dimensional), ``ps``/``ps2`` per second.
"""
from __future__ import annotations

import math

import numpy as np

from ..errors import ScenarioError
from ..kernels.examples import EXAMPLE_335
from ..schema import Field
from .examples import ExamplePlant, InputGain


__all__ = ["MatrixEntry", "Example335", "SCHEMA", "from_config"]


class MatrixEntry(InputGain):
    """``b0 + amplitude sin(w t)``, one entry of a varying input matrix."""

    def __init__(self, b0, amplitude, frequency_radps):
        super().__init__(value=b0)
        self.amp, self.mid, self.w = float(amplitude), float(b0), float(frequency_radps)
        self.varying = amplitude != 0.0
        self._par = np.array([1.0, self.amp, self.w, self.mid])   # the sine even of amplitude 0, as before


class Example335(ExamplePlant):
    """Thesis 3.3.5: coupled second-order systems, coupled time-varying ``B``.

    Parameters
    ----------
    dt : float
        Plant step (s).
    gains : sequence of InputGain
        ``b11, b12, b21, b22`` (row-major).
    x0 : sequence of float
        ``x1, x1dot, x2, x2dot``.
    a1, a2 : InputGain
        The varying coefficients ``a1(t)``, ``a2(t)``.
    substeps : int
        RK4 steps per plant step.
    """

    state_names = ("x1_nd", "x1dot_ndps", "x2_nd", "x2dot_ndps")
    input_names = ("u1_nd", "u2_nd")
    output_names = ("x1_nd", "x1dot_ndps", "x1ddot_ndps2", "x2_nd", "x2dot_ndps", "x2ddot_ndps2")
    gain_map = {("x1ddot_ndps2", "u1_nd"): 0, ("x1ddot_ndps2", "u2_nd"): 1,
                ("x2ddot_ndps2", "u1_nd"): 2, ("x2ddot_ndps2", "u2_nd"): 3}
    n_gains = 4
    kind = EXAMPLE_335

    def __init__(self, dt, gains, x0, a1, a2, substeps=1):
        self.a1, self.a2 = a1, a2
        super().__init__(dt, gains, x0, substeps)

    def coefficients(self):
        """``b11, b12, b21, b22, a1, a2``: the order of :data:`flightmfsmc.kernels.examples.EXAMPLE_335`'s ``par``."""
        return tuple(self.gains) + (self.a1, self.a2)


SCHEMA = {
    "type": Field("str", doc="'example_3_3_5'"),
    "B": Field("matrix", [[6.0, 4.0], [2.0, 3.0]], doc="nominal input matrix (2 x 2)"),
    "B_variation_amplitude": Field("float", 1.0, low=0.0, doc="amplitude of the sin(w t) added to every B entry"),
    "B_variation_frequency_radps": Field("float", 3.0, low=0.0, doc="its frequency (rad/s)"),
    "a1": Field("floats", [1.0, 2.0], doc="[low, high] of a1(t), or [value] for a constant"),
    "a2": Field("floats", [4.0, 6.0], doc="[low, high] of a2(t), or [value] for a constant"),
    "a_frequency_radps": Field("float", 1.0, low=0.0, doc="frequency of the a_i(t) variation (rad/s)"),
    "x0": Field("floats", [0.0, math.pi / 2, 1.0, 0.0], doc="x1, x1dot, x2, x2dot at t = 0"),
    "substeps": Field("int", 1, low=1, doc="RK4 steps per plant step"),
}


def _coefficient(vals, w, file, key):
    if len(vals) == 1:
        return InputGain(value=vals[0])
    if len(vals) == 2:
        return InputGain(low=vals[0], high=vals[1], frequency_radps=w)
    raise ScenarioError(file, key, "[value] or [low, high]", vals)


def from_config(cfg, dt, ctx):
    """Build :class:`Example335` from a validated ``[plant]`` table."""
    B = cfg["B"]
    if len(B) != 2 or len(B[0]) != 2:
        raise ScenarioError(ctx.file, "plant.B", "a 2 x 2 matrix", B)
    amp, w = cfg["B_variation_amplitude"], cfg["B_variation_frequency_radps"]
    gains = [MatrixEntry(b, amp, w) for row in B for b in row]
    if len(cfg["x0"]) != 4:
        raise ScenarioError(ctx.file, "plant.x0", "4 values (x1, x1dot, x2, x2dot)", cfg["x0"])
    a1 = _coefficient(cfg["a1"], cfg["a_frequency_radps"], ctx.file, "plant.a1")
    a2 = _coefficient(cfg["a2"], cfg["a_frequency_radps"], ctx.file, "plant.a2")
    plant = Example335(dt, gains, cfg["x0"], a1, a2, substeps=cfg["substeps"])
    plant.gains_time_varying = amp != 0.0
    return plant
