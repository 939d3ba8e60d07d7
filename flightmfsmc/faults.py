"""Actuator and plant faults that start at a given time: a scenario's ``[[faults]]`` array.

Owns the fault types (loss of effectiveness, stuck and floating surfaces,
reversed sign, rate and position limits changed, extra transport delay on an
input, step changes of entries of ``B`` or ``A`` of a linear plant) and
:class:`FaultSet`, which the simulation loop asks at each plant step what the
plant receives and what the actuator-position sensors read.  Timing: a fault
with ``t_s`` starts at plant step ``k_f = round(t_s / dt)``: it acts on the
input held over ``[t_kf, t_kf+1]``, so the outputs at ``t_kf`` are those of the
healthy plant and the outputs at ``t_kf+1`` are the first ones it changes.  It
must not know about controllers, sensors or scenario files beyond its own
table.

What each input fault does (``d`` is the actuator position, what the position
sensor reads; the plant receives ``d_plant``):

=================== =============================== ===============================
type                plant receives                  position sensor reads
=================== =============================== ===============================
``effectiveness``   ``factor * d``                  ``d``
``reversed``        ``-d``                          ``d``
``floating``        ``0`` (surface floats at trim,  ``d`` (the linkage behind the
                    zero effectiveness)             sensor is broken)
``stuck``           the held value                  the held value
``delay``           ``d`` from ``samples`` steps    ``d``
                    before
``rate_limit``,     ``d`` of the actuator with the  ``d``
``position_limit``  new limit
=================== =============================== ===============================

Faults on one input compose: ``d_plant = gain * delayed(d)`` with ``gain`` the
product of the effectiveness factors (``-1`` reversed, ``0`` floating), unless
stuck.  The per-step path (the transport delay lines, the stuck surfaces, the
gains) and the start of a stuck or delay fault are the compiled functions of
:mod:`flightmfsmc.kernels.faults` over this set's state arrays, the ones the
compiled closed loop runs.
"""
from __future__ import annotations

import numpy as np

from .errors import ScenarioError
from .kernels.faults import OP_DELAY, OP_STUCK_AT, OP_STUCK_HERE, fault_start, fault_transform
from .schema import Field

__all__ = ["INPUT_FAULTS", "MATRIX_FAULTS", "FAULT_TYPES", "fault_schema", "FaultSet"]


INPUT_FAULTS = ("effectiveness", "reversed", "floating", "stuck", "delay", "rate_limit", "position_limit")
MATRIX_FAULTS = ("B_step", "A_step")
FAULT_TYPES = INPUT_FAULTS + MATRIX_FAULTS

_COMMON = {
    "type": Field("str", choices=FAULT_TYPES, doc="the fault"),
    "t_s": Field("float", 0.0, low=0.0, doc="time it starts (s); it acts from plant step round(t_s/dt) on"),
    "doc": Field("str", "", doc="what it represents"),
}
_EXTRA = {
    "effectiveness": {"input": Field("str", doc="plant input"),
                      "factor": Field("float", 0.5, doc="effectiveness factor (0.5: 50 % loss)")},
    "reversed": {"input": Field("str", doc="plant input")},
    "floating": {"input": Field("str", doc="plant input")},
    "stuck": {"input": Field("str", doc="plant input"),
              "value": Field("float", None, doc="position it sticks at (input unit); default: where it is at t_s")},
    "delay": {"input": Field("str", doc="plant input"),
              "samples": Field("int", low=1, doc="extra transport delay (plant steps)")},
    "rate_limit": {"input": Field("str", doc="plant input"),
                   "rate_limit_ps": Field("float", low=0.0, low_open=True, allow_inf=True,
                                          doc="new rate limit (input unit per s)")},
    "position_limit": {"input": Field("str", doc="plant input"),
                       "position_limit": Field("float", low=0.0, low_open=True, allow_inf=True,
                                               doc="new position limit (input unit)")},
    "B_step": {"state": Field("str", doc="row: the state whose equation changes"),
               "input": Field("str", doc="column: the plant input"),
               "value": Field("float", None, doc="new value of B[state, input]"),
               "factor": Field("float", None, doc="or: factor on the nominal value")},
    "A_step": {"state": Field("str", doc="row: the state whose equation changes"),
               "of": Field("str", doc="column: the state it multiplies"),
               "value": Field("float", None, doc="new value of A[state, of]"),
               "factor": Field("float", None, doc="or: factor on the nominal value")},
}


def fault_schema(table, file, key):
    """Schema of one ``[[faults]]`` entry, chosen by its ``type``."""
    kind = table.get("type") if isinstance(table, dict) else None
    if not isinstance(kind, str) or kind not in FAULT_TYPES:
        raise ScenarioError(file, f"{key}.type", "one of " + ", ".join(FAULT_TYPES), kind, has_got=True)
    return dict(_COMMON, **_EXTRA[kind])


class FaultSet:
    """The faults of one run, applied in the plant-input path by the simulation loop.

    Parameters
    ----------
    specs : sequence of dict
        Validated ``[[faults]]`` entries (:func:`fault_schema`).
    plant : object
        The plant (``input_names``, ``state_names``; ``A``, ``B`` and
        ``set_matrices`` for the matrix faults).
    actuators : sequence of flightmfsmc.actuators.Actuator
        One per plant input (the limit faults change them).
    dt : float
        Plant step (s).
    file : str or Path, optional
        For error messages.

    Raises
    ------
    ScenarioError
        Unknown input or state, ``value`` and ``factor`` both or neither given,
        a matrix fault on a plant without ``A``/``B``.
    """

    def __init__(self, specs, plant, actuators, dt, file=None):
        self.dt = float(dt)
        self.plant, self.actuators = plant, list(actuators)
        inputs = list(plant.input_names)
        self.n_in = len(inputs)
        self.specs = []
        self.matrix = False
        for i, f in enumerate(specs):
            key = f"faults[{i}]"
            f = dict(f)
            if "input" in f and f["input"] not in inputs:
                raise ScenarioError(file, f"{key}.input", "a plant input: " + ", ".join(inputs), f["input"])
            if f["type"] in MATRIX_FAULTS:
                if not (hasattr(plant, "A") and hasattr(plant, "B") and callable(getattr(plant, "set_matrices", None))):
                    raise ScenarioError(file, f"{key}.type", f"a linear plant for {f['type']} (this plant has no A, B "
                                        "to change)", f["type"])
                states = list(plant.state_names)
                for k in ("state", "of"):
                    if k in f and f[k] not in states:
                        raise ScenarioError(file, f"{key}.{k}", "a state of the plant: " + ", ".join(states), f[k])
                if (f["value"] is None) == (f["factor"] is None):
                    raise ScenarioError(file, key, "exactly one of value, factor", [f["value"], f["factor"]])
                self.matrix = True
            f["k"] = int(round(f["t_s"] / self.dt))
            f["index"] = inputs.index(f["input"]) if f["type"] in INPUT_FAULTS else None
            self.specs.append(f)
        self.specs.sort(key=lambda f: f["k"])
        self.event_steps = sorted({f["k"] for f in self.specs})
        if self.matrix:
            self.A0 = np.array(plant.A, dtype=float)
            self.B0 = np.array(plant.B, dtype=float)
        self.limits0 = [(a.rate_limit_ps, a.position_limit) for a in self.actuators]
        # a delay line holds at most the input's delay faults' samples, and one more while a step goes through
        self._cap = 1 + max([sum(f["samples"] for f in self.specs if f["type"] == "delay" and f["index"] == i)
                             for i in range(self.n_in)] + [0])
        self.reset()

    @property
    def delay_capacity(self):
        """Length of each input's delay line (samples): the most delay any input's faults add, plus one."""
        return self._cap

    def reset(self):
        """Back to the healthy plant: nominal A, B and actuator limits, no fault active."""
        m = self.n_in
        # the state of flightmfsmc.kernels.faults.fault_transform (one run): actuator positions, what the
        # sensors and the plant get, gains, stuck flags and values, delay lines with their heads and lengths
        self._Da, self._Dp, self._Dpl = np.zeros((1, m)), np.zeros((1, m)), np.zeros((1, m))
        self._gain = np.ones((1, m))
        self._stk, self._stv = np.zeros((1, m), dtype=np.int64), np.zeros((1, m))
        self._dbuf = np.zeros((1, m, self._cap))
        self._dhead, self._dlen = np.zeros((1, m), dtype=np.int64), np.zeros((1, m), dtype=np.int64)
        self.active = False
        self._next = 0
        if self.matrix:
            self.plant.set_matrices(self.A0, self.B0)
            self.A, self.B = self.A0.copy(), self.B0.copy()
        for a, (r, p) in zip(self.actuators, self.limits0):
            _set_limits(a, r, p)
        self.fired = []

    def next_step(self):
        """The plant step of the next event, or ``None``."""
        return self.event_steps[self._next] if self._next < len(self.event_steps) else None

    def fire(self, k):
        """Start the faults of plant step ``k`` (before the actuators and the plant advance from ``k``).

        Returns
        -------
        bool
            ``True`` when ``A`` or ``B`` changed (the true gains must be read again).
        """
        changed = False
        for f in self.specs:
            if f["k"] != k:
                continue
            t, i = f["type"], f["index"]
            self.active = True
            if t == "effectiveness":
                self._gain[0, i] *= f["factor"]
            elif t == "reversed":
                self._gain[0, i] = -self._gain[0, i]
            elif t == "floating":
                self._gain[0, i] = 0.0
            elif t in ("stuck", "delay"):
                # where the surface is now: the actuator's own position
                self._Da[0, i] = self.actuators[i].d
                kind = OP_DELAY if t == "delay" else OP_STUCK_HERE if f["value"] is None else OP_STUCK_AT
                fault_start(kind, i, f.get("samples", 0), 0.0 if f.get("value") is None else float(f["value"]),
                            self._Da, self._stk, self._stv, self._dbuf, self._dhead, self._dlen, 0)
            elif t == "rate_limit":
                a = self.actuators[i]
                _set_limits(a, f["rate_limit_ps"], a.position_limit)
            elif t == "position_limit":
                a = self.actuators[i]
                _set_limits(a, a.rate_limit_ps, f["position_limit"])
            else:
                M = self.B if t == "B_step" else self.A
                r = list(self.plant.state_names).index(f["state"])
                c = (list(self.plant.input_names).index(f["input"]) if t == "B_step"
                     else list(self.plant.state_names).index(f["of"]))
                M[r, c] = f["value"] if f["value"] is not None else M[r, c] * f["factor"]
                changed = True
            self.fired.append((k, t))
        if changed:
            self.plant.set_matrices(self.A, self.B)
        while self._next < len(self.event_steps) and self.event_steps[self._next] <= k:
            self._next += 1
        return changed

    @property
    def gain(self):
        """Each input's effectiveness factor (the product of its factors; 1 when healthy), a list."""
        return self._gain[0].tolist()

    def input_factor(self, name):
        """What the active faults leave of input ``name``'s effectiveness: the gain factor, 0 when stuck.

        A delay fault leaves the gain (it shifts the input in time); the logged
        true gain of a channel is the healthy plant's gain times this factor.
        """
        i = list(self.plant.input_names).index(name)
        return 0.0 if self._stk[0, i] != 0 else float(self._gain[0, i])

    def transform(self, d):
        """``(d_plant, d_sensed)`` for the actuator positions ``d`` of this step
        (:func:`flightmfsmc.kernels.faults.fault_transform`)."""
        if not self.active:
            return d, d
        self._Da[0] = d
        fault_transform(self._Da, self._Dp, self._Dpl, self._gain, self._stk, self._stv, self._dbuf, self._dhead,
                        self._dlen, 0)
        return self._Dpl[0].tolist(), self._Dp[0].tolist()


def _set_limits(a, rate_limit_ps, position_limit):
    """Change an actuator's limits (the same checks as its constructor)."""
    if not (rate_limit_ps > 0 and position_limit > 0):
        raise ValueError(f"actuator limits must be positive, got {rate_limit_ps!r}, {position_limit!r}")
    a.rate_limit_ps, a.position_limit = float(rate_limit_ps), float(position_limit)
    a.max_step = a.rate_limit_ps * a.dt
