"""PI/PID rate loops, one per channel, with a documented tuning rule and clamping anti-windup.

Owns :func:`tuning_rule`, :class:`PidLaw` (one channel, a thin wrapper over the compiled step
:func:`flightmfsmc.kernels.pid.pid_step`) and
:class:`PidController` (one law per channel, no cross-coupling).  It reads the
plant only for a channel's effectiveness ``b`` when the scenario gives none
and the actuators only for their position limits; it must not step or change
either.

Tuning rule (per channel): the rate loop is approximated as ``y/u = b / s``
(the effectiveness ``b = dydot/du``, times ``model_scale``).  For a chosen
crossover ``w_c`` (rad/s)::

    K_p = w_c / b             (|K_p b / (j w_c)| = 1)
    K_i = K_p w_c / N_i       (the PI zero a factor N_i below the crossover)
    K_d = K_p T_d             (T_d = 0: a PI loop)

Any of ``K_p``, ``K_i``, ``K_d`` given explicitly overrides the rule.  The law
(``e = y_d - y``, backward differences at the controller step ``dt``)::

    u = K_p e + I + D + u_ff
    D_k = (T_f D_{k-1} - K_d (y_k - y_{k-1})) / (T_f + dt)     (derivative on the measurement, filtered)
    I_{k+1} = I_k + K_i dt e_k                                 (not when clamped)
    u_ff = ydot_d / b                                          (optional rate-derivative feedforward)

Clamping anti-windup: when the actuator has a finite position limit, ``u`` is
clipped to it, and the integrator holds while the unclipped output is beyond
the limit and ``e`` would drive it further.
"""
from __future__ import annotations

import math

import numpy as np

from ..errors import ScenarioError
from ..kernels.pid import N_DIAG, N_PARAMS, N_STATE, S_D, S_HAS_Y_PREV, S_I, S_Y_PREV, pid_parameters, pid_step
from ..schema import Field
from .indi import plant_effectiveness
from ..units import unit_suffix


__all__ = ["tuning_rule", "PidLaw", "PidController", "CHANNEL_SCHEMA", "SCHEMA", "diagnostic_names", "from_config",
           "law_from_config"]


def tuning_rule(b, w_c, N_i=5.0, T_d=0.0):
    """Gains ``(K_p, K_i, K_d)`` of the documented rule for a rate loop ``b / s``.

    Parameters
    ----------
    b : float
        Effectiveness (units of ydot per input unit), non-zero; its sign sets the gains' sign.
    w_c : float
        Crossover frequency (rad/s), positive.
    N_i : float
        Ratio of the crossover to the PI zero, positive (``K_i = K_p w_c / N_i``).
    T_d : float
        Derivative time (s), ``K_d = K_p T_d``.

    Returns
    -------
    tuple of float
        ``K_p`` (input unit per unit of y), ``K_i`` (per unit of y per s), ``K_d`` (per unit of y per 1/s).
    """
    if not (b != 0 and math.isfinite(b)):
        raise ValueError(f"the effectiveness b must be finite and non-zero, got {b!r}")
    if not w_c > 0:
        raise ValueError(f"the crossover w_c must be positive, got {w_c!r}")
    if not N_i > 0:
        raise ValueError(f"N_i must be positive, got {N_i!r}")
    K_p = w_c / b
    return K_p, K_p * w_c / N_i, K_p * T_d


class PidLaw:
    """One channel's PID rate loop.

    Parameters
    ----------
    dt : float
        Controller step (s).
    K_p, K_i, K_d : float
        Gains (see the module docstring).
    T_f : float
        Derivative filter time constant (s), ``> 0`` (used when ``K_d != 0``).
    b : float
        Effectiveness for the feedforward ``ydot_d / b``.
    feedforward : bool
    limit : float
        Actuator position limit (input unit), ``inf`` for none.
    anti_windup : bool
        Clamp the integrator at the limit.
    """

    def __init__(self, dt, K_p, K_i, K_d=0.0, T_f=0.01, b=1.0, feedforward=False, limit=math.inf, anti_windup=True):
        if not T_f > 0:
            raise ValueError(f"the derivative filter T_f must be positive, got {T_f!r}")
        if not limit > 0:
            raise ValueError(f"the position limit must be positive, got {limit!r}")
        if feedforward and not (b != 0 and math.isfinite(b)):
            raise ValueError(f"the feedforward ydot_d / b needs a finite, non-zero b, got {b!r}")
        for name, v in (("K_p", K_p), ("K_i", K_i), ("K_d", K_d)):
            if not math.isfinite(v):
                raise ValueError(f"{name} must be finite, got {v!r}")
        self.dt, self.K_p, self.K_i, self.K_d, self.T_f = float(dt), float(K_p), float(K_i), float(K_d), float(T_f)
        self.b, self.feedforward = float(b), bool(feedforward)
        self.limit, self.anti_windup = float(limit), bool(anti_windup)
        # the one-law arrays of the compiled step (flightmfsmc.kernels.pid)
        self._p = pid_parameters(self.dt, self.K_p, self.K_i, self.K_d, self.T_f, self.b, self.feedforward,
                                 self.limit, self.anti_windup).reshape(1, N_PARAMS)
        self._diag = np.zeros((1, N_DIAG))
        self.reset()

    def reset(self):
        """Recreate all state: integrator, derivative filter, previous output."""
        self._st = np.zeros((1, N_STATE))
        self._diag[:] = 0.0

    # the state, by name (views of the arrays the compiled step advances)
    I = property(lambda self: float(self._st[0, S_I]), lambda self, v: self._st.__setitem__((0, S_I), v),  # noqa: E741
                 doc="integrator (input unit)")
    D = property(lambda self: float(self._st[0, S_D]), doc="filtered derivative term (input unit)")

    @property
    def y_prev(self):
        """The output of the previous step, ``None`` before the first."""
        return float(self._st[0, S_Y_PREV]) if self._st[0, S_HAS_Y_PREV] != 0.0 else None

    @property
    def diag(self):
        """Diagnostics of the last :meth:`update`: ``-e, I, P, D, u_ff, clamped`` (a new list)."""
        return self._diag[0].tolist()

    def update(self, y, yd, ydotd):
        """One step (:func:`flightmfsmc.kernels.pid.pid_step`): measured ``y``, desired ``y_d`` and
        ``ydot_d``; returns the command."""
        return pid_step(self._p, self._st, self._diag, 0, y, yd, ydotd)


def diagnostic_names(name, y, ydot, input):
    """The log columns of one channel's PID diagnostics, in the order of :meth:`PidController.diagnostics`:
    ``-e``, ``I``, ``P``, ``D``, ``u_ff``, the clamping flag and the effectiveness ``b`` the law uses
    (named ``b_hat``, as every controller's model of the channel's gain)."""
    yu, iu = unit_suffix(y), unit_suffix(input)
    return [f"{name}_e_{yu}", f"{name}_I_{iu}", f"{name}_P_{iu}", f"{name}_D_{iu}", f"{name}_u_ff_{iu}",
            f"{name}_clamped_flag", f"{name}_b_hat_{unit_suffix(ydot)}_per_{iu}"]


class PidController:
    """One :class:`PidLaw` per channel.

    Parameters
    ----------
    dt : float
        Controller step (s).
    channels : sequence of dict
        Each with ``name``, ``y``, ``ydot``, ``input`` and ``law`` (a :class:`PidLaw`).
    measurement_names : sequence of str
    """

    def __init__(self, dt, channels, measurement_names):
        names = list(measurement_names)
        self.dt = float(dt)
        self.channel_names = tuple(ch["name"] for ch in channels)
        self.laws, self.iy, diag = [], [], []
        for ch in channels:
            if ch["y"] not in names:
                raise ValueError(f"channel {ch['name']!r}: y = {ch['y']!r} is not a measurement; expected one of "
                                 f"{names}")
            self.laws.append(ch["law"])
            self.iy.append(names.index(ch["y"]))
            diag += diagnostic_names(ch["name"], ch["y"], ch["ydot"], ch["input"])
        self.gains = {ch["name"]: dict(K_p=ch["law"].K_p, K_i=ch["law"].K_i, K_d=ch["law"].K_d, b=ch["law"].b)
                      for ch in channels}
        self.diagnostic_names = tuple(diag)
        self.reset()

    def reset(self, seed=None):
        for law in self.laws:
            law.reset()

    def update(self, y, r):
        return [law.update(y[i], c[0], c[1]) for law, i, c in zip(self.laws, self.iy, r)]

    def diagnostics(self):
        out = []
        for law in self.laws:
            out += law.diag + [law.b]
        return out


# ---------------------------------------------------------------- scenario hook
CHANNEL_SCHEMA = {
    "b": Field("float", 0.0, doc="effectiveness dydot/du of the channel (units of ydot per input unit) for the "
                                 "rule and the feedforward; 0 takes the plant's own input gain at t = 0"),
    "crossover_radps": Field("float", 5.0, low=0.0, low_open=True, doc="crossover w_c of the rule (rad/s)"),
    "N_i": Field("float", 5.0, low=0.0, low_open=True, doc="crossover over PI zero: K_i = K_p w_c / N_i"),
    "T_d_s": Field("float", 0.0, low=0.0, doc="derivative time: K_d = K_p T_d (s); 0 for a PI loop"),
    "K_p": Field("float", None, doc="explicit proportional gain (input unit per unit of y), overrides the rule"),
    "K_i": Field("float", None, doc="explicit integral gain (input unit per unit of y per s), overrides the rule"),
    "K_d": Field("float", None, doc="explicit derivative gain (input unit per unit of ydot), overrides the rule"),
    "derivative_filter_s": Field("float", 0.01, low=0.0, low_open=True, doc="derivative filter time constant (s)"),
    "feedforward": Field("bool", False, doc="add ydot_d / b (rate-derivative feedforward)"),
    "anti_windup": Field("str", "clamping", choices=("clamping", "none"),
                         doc="integrator clamping at the actuator position limit"),
}
SCHEMA = {
    "model_scale": Field("float", 1.0, low=0.0, low_open=True,
                         doc="factor on every channel's b in the rule and the feedforward: 1 exact, 0.5 or 2 "
                             "deliberately wrong"),
}


def from_config(cfg, channels, measurement_names, dt, file=None, plant=None, actuators=None):
    """Build :class:`PidController` from the validated ``[controller]`` table."""
    specs = []
    for ch in channels:
        c = cfg[ch.name]
        key = f"controller.{ch.name}"
        b = c["b"] if c["b"] != 0 else float(plant_effectiveness(plant, [ch.ydot], [ch.input], file, f"{key}.b")[0, 0])
        limit = math.inf
        if actuators is not None and plant is not None and ch.input in plant.input_names:
            limit = actuators[list(plant.input_names).index(ch.input)].position_limit
        law = law_from_config(c, cfg["model_scale"], b, limit, dt, file, key)
        specs.append(dict(name=ch.name, y=ch.y, ydot=ch.ydot, input=ch.input, law=law))
    try:
        return PidController(dt, specs, measurement_names)
    except ValueError as exc:
        raise ScenarioError(file, "controller", str(exc)) from None


def law_from_config(c, model_scale, b, limit, dt, file=None, key="controller"):
    """One channel's :class:`PidLaw` from its validated table ``c``.

    Parameters
    ----------
    c : dict
        The channel's ``[controller.<channel>]`` table.
    model_scale : float
        ``controller.model_scale``, the factor on ``b``.
    b : float
        The channel's effectiveness before the factor: ``c["b"]``, or the plant's own where that is 0.
    limit : float
        The actuator's position limit (input unit), ``inf`` for none.
    dt : float
        Controller step (s).
    file, key
        For the error message.

    Raises
    ------
    ScenarioError
        Gains the rule cannot give or the law refuses (``key`` named).
    """
    b = b * model_scale
    try:
        K_p, K_i, K_d = tuning_rule(b, c["crossover_radps"], c["N_i"], c["T_d_s"])
        K_p = K_p if c["K_p"] is None else c["K_p"]
        K_i = K_i if c["K_i"] is None else c["K_i"]
        K_d = K_d if c["K_d"] is None else c["K_d"]
        return PidLaw(dt, K_p, K_i, K_d, c["derivative_filter_s"], b, c["feedforward"], limit,
                      c["anti_windup"] == "clamping")
    except ValueError as exc:
        raise ScenarioError(file, key, str(exc)) from None
