"""Batched linear engine: N runs of a linear plant with SISO MFSMC laws advanced in lock-step as numpy arrays.

Owns :func:`simulate_batched` (N runs of a linear state-space plant, first-order actuators with rate and
position limits and one :class:`~flightmfsmc.controllers.mfsmc.SisoMfsmcLaw` per channel, estimator and
online identification off, stepped together with the run axis last), the per-run description
:class:`RunSpec` read from a resolved scenario configuration (:func:`run_spec`), the rule that scales a
plant's input matrix per run (:func:`scale_input_matrices`), the on-the-fly metrics of ``summary.json``
and the test :func:`unsupported` that says which scenarios it cannot reproduce.  It reproduces
:func:`flightmfsmc.simulation.simulate` operation by operation (same discretization, step order,
timing, stop rules and messages), keeps no time histories unless asked, and must not change the
single-run loop, the plants, the controllers or the scenario files it reads.
"""
from __future__ import annotations

import gc
import json
import math
import threading
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import commands
from .actuators import Actuator
from .controllers.mfsmc import SisoMfsmcLaw, law_kwargs
from .discretize import zoh
from .errors import ScenarioError


__all__ = ["ZERO_DIVISION", "AMPLITUDE_FIELDS", "KNOWN_KEYS", "TOP_KEYS", "NEUTRAL",
           "METRICS", "INACTIVE", "unsupported", "scale_input_matrices", "ChannelSpec", "RunSpec", "run_spec",
           "BatchResult", "simulate_batched"]


def _zero_division_reason():
    zero = 0.0
    try:
        1.0 / zero
    except ZeroDivisionError as exc:
        return f"ZeroDivisionError: {exc}"
    return "ZeroDivisionError: float division by zero"  # pragma: no cover


ZERO_DIVISION = _zero_division_reason()

# signal fields that may differ from run to run inside one batch (everything else is lock-step structure)
AMPLITUDE_FIELDS = {"step": "amplitude", "pulse": "amplitude", "doublet": "amplitude", "ramp": "slope_ps",
                    "sine": "amplitude", "chirp": "amplitude"}

def _exact_key(v):
    """``v`` as a hashable key that tells ``0.0`` from ``-0.0`` (equal as floats, not as results: the sign of
    a zero reaches the logs), recursing into dicts, lists and tuples."""
    if isinstance(v, float):
        return (v, math.copysign(1.0, v))
    if isinstance(v, dict):
        return tuple(sorted((k, _exact_key(x)) for k, x in v.items()))
    if isinstance(v, (list, tuple)):
        return tuple(_exact_key(x) for x in v)
    return v


# keys of a resolved scenario whose meaning the batched engine reproduces (anything else: single runs)
KNOWN_KEYS = {
    "meta": None,  # any
    "run": {"dt_s", "t_final_s", "controller_every", "seed", "transient_s", "max_abs_output", "max_abs_command",
            "log_format"},
    "plant": {"type", "aircraft", "x0", "positive_B", "B_scale"},
    "actuator": {"tau_s", "rate_limit_ps", "position_limit", "per_input"},
    "channels": {"input", "y", "ydot", "yddot", "command"},
    # sideslip_gain_ps acts only with a coordination other than "none", which the engine refuses
    "command": {"filter", "gain", "tau_s", "wn_radps", "zeta", "numerator", "magnitude", "signals",
                "sideslip_gain_ps"},
    "law": {"order", "lambda", "eta", "sigma_u", "g_upp", "g_low", "b_upp0", "b_low0", "memory", "boundary_layer",
            "phi_const", "switching", "estimator"},
}
TOP_KEYS = ("meta", "run", "plant", "actuator", "channels", "controller")
NEUTRAL = (None, False, 0, 0.0, "", "none", "off", [], {})

METRICS = ("max_error_pct", "max_abs_error", "rms_error", "command_magnitude", "max_abs_u", "max_abs_u_rate",
           "total_variation_u", "chatter_index", "chatter_index_after_transient", "sliding_condition_pct",
           "sliding_condition_outside_pct", "sliding_condition_inside_pct", "inside_layer_pct", "phi_min",
           "phi_max", "b_hat_final", "b_true_final", "overshoot_pct", "rise_time_s", "settling_time_s",
           "rms_u_rate", "max_abs_u_rate_after_transient", "rate_limited_pct", "position_limited_pct",
           "within_limits", "within_limits_whole_run")
"""Per-channel metrics :func:`simulate_batched` computes on the fly (the names of ``summary.json``)."""


# tables of the degradation models (flightmfsmc.sensors, faults, turbulence) when they change nothing
INACTIVE = {"sensors": lambda v: not v, "faults": lambda v: not v,
            "turbulence": lambda v: not v or v.get("severity", "none") == "none"}


def _neutral(v):
    return any(v is n or (type(v) is type(n) and v == n) for n in NEUTRAL)


def _inactive(top, v):
    test = INACTIVE.get(top)
    return test(v) if test is not None else _neutral(v)


def unsupported(cfg):
    """Why the batched engine cannot run a resolved scenario configuration, or ``None`` when it can.

    Parameters
    ----------
    cfg : dict
        Resolved scenario (:func:`flightmfsmc.scenario.resolve`).

    Returns
    -------
    str or None
        A one-line reason (plant or controller type, the thesis estimator or online identification
        switched on, or a key the engine does not know with a non-neutral value).
    """
    plant, ctrl = cfg.get("plant", {}), cfg.get("controller", {})
    if plant.get("type") != "linear":
        return f"plant type {plant.get('type')!r} (the batched engine runs linear plants)"
    if ctrl.get("type") != "mfsmc_siso":
        return f"controller type {ctrl.get('type')!r} (the batched engine runs mfsmc_siso)"
    if ctrl.get("identification", {}).get("enabled"):
        return "controller.identification.enabled = true (online identification is not batched)"
    if ctrl.get("zero_tuning", {}).get("enabled"):
        return "controller.zero_tuning.enabled = true (zero tuning identifies online, which is not batched)"
    for top, v in cfg.items():
        if top not in TOP_KEYS and not _inactive(top, v):
            return f"scenario table [{top}] with {_short(v)} (the batched engine models no {top})"
    for top in ("run", "plant", "actuator"):
        for k, v in cfg.get(top, {}).items():
            if k not in KNOWN_KEYS[top] and not _neutral(v):
                return f"key {top}.{k} (not known to the batched engine)"
    for name, ch in cfg.get("channels", {}).items():
        for k, v in ch.items():
            if k not in KNOWN_KEYS["channels"] and not _neutral(v):
                return f"key channels.{name}.{k} (not known to the batched engine)"
        for k, v in ch.get("command", {}).items():
            if k not in KNOWN_KEYS["command"] and not _neutral(v):
                return f"key channels.{name}.command.{k} (not known to the batched engine)"
        law = ctrl.get(name, {})
        if law.get("estimator", {}).get("enabled"):
            return f"controller.{name}.estimator.enabled = true (the thesis estimator is not batched)"
        for k, v in law.items():
            if k not in KNOWN_KEYS["law"] and not _neutral(v):
                return f"key controller.{name}.{k} (not known to the batched engine)"
    for k, v in ctrl.items():
        if k not in ("type", "identification", "zero_tuning") and k not in cfg.get("channels", {}) \
                and not _neutral(v):
            return f"key controller.{k} (not known to the batched engine)"
    return None


def _short(v):
    text = json.dumps(v, default=str)
    return text if len(text) <= 60 else text[:57] + "..."


# ---------------------------------------------------------------- plant matrices
def _output_derivative_rows(A, B, C, D, state_names=None, output_names=None):
    """For each output row, the state whose time derivative it is, else -1.

    Output ``Xdot_<unit>`` is the derivative of state ``X_<unit>`` when its ``C`` and ``D`` rows equal
    that state's ``A`` and ``B`` rows (the rule of ``flightmfsmc.plants.linear.derivative_outputs``).
    Without names, the numbers alone decide.
    """
    q = C.shape[0]
    rows = [-1] * q
    if state_names is not None and output_names is not None:
        prefix = [n.split("_", 1)[0] for n in state_names]
        for r, name in enumerate(output_names):
            head = name.split("_", 1)[0]
            if not head.endswith("dot") or head[:-3] not in prefix:
                continue
            i = prefix.index(head[:-3])
            if np.array_equal(C[r], A[i]) and np.array_equal(D[r], B[i]):
                rows[r] = i
        return rows
    for r in range(q):
        if np.any(C[r] != 0.0) or np.any(D[r] != 0.0):
            for i in range(A.shape[0]):
                if np.array_equal(C[r], A[i]) and np.array_equal(D[r], B[i]):
                    rows[r] = i
                    break
    return rows


def scale_input_matrices(A, B, C, D, scale, state_names=None, output_names=None):
    """``B`` and ``D`` of a linear model whose input matrix is scaled elementwise.

    ``B' = B * S`` elementwise, with ``S`` a number, a list of ``m`` numbers (one per input column) or
    an ``n x m`` matrix.  An output that is the derivative of a state (its ``C`` row equals that
    state's ``A`` row and its ``D`` row that state's ``B`` row, as ``pdot_radps2`` in
    ``aircraft/thesis_lateral.toml``, whose name is the state's with ``dot``) takes the scaled ``B``
    row as its ``D`` row, so measured accelerations stay consistent with the dynamics; every other
    ``D`` row is unchanged.

    Parameters
    ----------
    A, B, C, D : array_like
        Continuous model, shapes (n, n), (n, m), (q, n), (q, m).
    scale : float or array_like
        The factor(s) ``S``, dimensionless.
    state_names, output_names : sequence of str, optional
        Names with units; with them an output must also be named ``<state>dot_...`` to follow ``B``.

    Returns
    -------
    B_scaled : ndarray, shape (n, m)
    D_scaled : ndarray, shape (q, m)

    Raises
    ------
    ValueError
        ``scale`` has another shape, or is not finite.
    """
    A, B, C, D = (np.atleast_2d(np.asarray(M, dtype=float)) for M in (A, B, C, D))
    n, m = B.shape
    try:
        S = np.asarray(scale, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"B_scale must be a number, {m} numbers or a {n} x {m} matrix, got {scale!r}") from None
    if S.ndim == 0:
        S = np.full((n, m), float(S))
    elif S.shape == (m,):
        S = np.tile(S, (n, 1))
    elif S.shape != (n, m):
        raise ValueError(f"B_scale must be a number, {m} numbers or a {n} x {m} matrix, got shape {S.shape}")
    if not np.all(np.isfinite(S)):
        raise ValueError(f"B_scale must be finite, got {scale!r}")
    with np.errstate(over="ignore", invalid="ignore"):     # an overflow is refused by the plant, by name
        Bs = B * S
    Ds = D.copy()
    for r, i in enumerate(_output_derivative_rows(A, B, C, D, state_names, output_names)):
        if i >= 0:
            Ds[r] = Bs[i]
    return Bs, Ds


_MODEL_CACHE = {}
_MODEL_LOCK = threading.Lock()


def _load_model(path):
    from .plants.linear import load_linear_model

    key = str(Path(path).resolve())
    st = Path(key).stat()
    stamp = (st.st_mtime_ns, st.st_size)
    with _MODEL_LOCK:
        hit = _MODEL_CACHE.get(key)
        if hit is not None and hit[0] == stamp:
            return hit[1]
    model = load_linear_model(key)
    with _MODEL_LOCK:
        _MODEL_CACHE[key] = (stamp, model)
    return model


# ---------------------------------------------------------------- per-run description
@dataclass
class ChannelSpec:
    """One controlled channel of a run: signal names, command table and law keyword arguments."""

    name: str
    input: str
    y: str
    ydot: str
    yddot: str | None
    command: dict
    law: dict


@dataclass
class RunSpec:
    """Everything the batched engine needs of one run (continuous matrices, actuators, laws, commands).

    Attributes
    ----------
    dt_s, t_final_s : float
        Plant step and final time (s).
    controller_every : int
        Controller step in plant steps.
    transient_s : float
        Window left out of ``max_error_pct`` (s).
    max_abs_output, max_abs_command : float
        Stop bounds.
    state_names, input_names, output_names : tuple of str
    A, B, C, D : ndarray
        Continuous model (B and D already scaled, signs already made positive where asked).
    x0 : ndarray
        Initial state.
    actuators : tuple of (tau_s, rate_limit_ps, position_limit)
        One per plant input.
    channels : tuple of ChannelSpec
    file : Path or None
        Scenario file, for messages.
    """

    dt_s: float
    t_final_s: float
    controller_every: int
    transient_s: float
    max_abs_output: float
    max_abs_command: float
    state_names: tuple
    input_names: tuple
    output_names: tuple
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    x0: np.ndarray
    actuators: tuple
    channels: tuple
    file: Path | None = None
    meta: dict = field(default_factory=dict)

    def with_B(self, B, D=None):
        """A copy with another continuous input matrix ``B`` (and ``D``; by default :func:`scale_input_matrices`'s
        rule: derivative outputs follow ``B``)."""
        B = np.atleast_2d(np.asarray(B, dtype=float))
        if B.shape != self.B.shape:
            raise ValueError(f"B must have shape {self.B.shape}, got {B.shape}")
        if D is None:
            D = self.D.copy()
            for r, i in enumerate(_output_derivative_rows(self.A, self.B, self.C, self.D, self.state_names,
                                                          self.output_names)):
                if i >= 0:
                    D[r] = B[i]
        out = RunSpec(**{k: getattr(self, k) for k in self.__dataclass_fields__})
        out.B, out.D = B, np.atleast_2d(np.asarray(D, dtype=float))
        return out

    def signature(self):
        """What must be equal for runs to advance in lock-step in one batch."""
        chans = []
        for ch in self.channels:
            law = ch.law
            chans.append((ch.name, ch.input, ch.y, ch.ydot, ch.yddot, law["order"], law["memory"],
                          law["boundary_layer"], law["switching"], _command_shape(ch.command)))
        return (self.dt_s, self.t_final_s, self.controller_every, self.transient_s, self.state_names,
                self.input_names, self.output_names, tuple(chans))


def _command_shape(cmd):
    """The command table with its per-run amplitude fields blanked (hashable)."""
    sigs = []
    for s in cmd["signals"]:
        amp = AMPLITUDE_FIELDS.get(s.get("type"))
        sigs.append(tuple(sorted((k, None if k == amp else v) for k, v in s.items())))
    return tuple(sorted((k, None if k == "magnitude" else v) for k, v in cmd.items() if k != "signals")) + \
        (tuple(sigs),)


def run_spec(cfg, file=None, B_scale=None):
    """The :class:`RunSpec` of a resolved scenario configuration.

    Validates what :func:`flightmfsmc.scenario.build` validates for a linear plant and the SISO law,
    in the same order and with the same messages.

    Parameters
    ----------
    cfg : dict
        Resolved scenario (:func:`flightmfsmc.scenario.resolve`).
    file : str or Path, optional
        The scenario file (relative paths and messages).
    B_scale : float or array_like, optional
        Input-matrix factor (:func:`scale_input_matrices`); default ``cfg['plant']['B_scale']`` when the
        plant table has that key.

    Returns
    -------
    RunSpec

    Raises
    ------
    ScenarioError
        Bad input, or a scenario the batched engine cannot run (:func:`unsupported`).
    """
    from .scenario import Context

    why = unsupported(cfg)
    if why:
        raise ScenarioError(file, None, "a scenario the batched engine can run", why)
    run, pcfg = cfg["run"], cfg["plant"]
    dt = run["dt_s"]
    if run["t_final_s"] < dt:
        raise ScenarioError(file, "run.t_final_s", f"at least one step (>= dt_s = {dt:g} s)", run["t_final_s"])
    ctx = Context(file)
    path = ctx.resolve_aircraft(pcfg["aircraft"], "plant.aircraft")
    model = _load_model(path)
    x0 = pcfg["x0"] or None
    if x0 is not None and len(x0) != len(model["states"]):
        raise ScenarioError(file, "plant.x0", f"{len(model['states'])} values for {model['states']}", x0)
    A, B, C, D = model["A"], model["B"], model["C"], model["D"]
    if pcfg["positive_B"]:
        B, D = np.abs(B), np.abs(D)
    scale = B_scale if B_scale is not None else pcfg.get("B_scale")
    if scale is not None and not (isinstance(scale, (list, tuple)) and not scale):
        try:
            B, D = scale_input_matrices(A, B, C, D, scale, model["states"], model["outputs"])
        except ValueError as exc:
            raise ScenarioError(file, "plant.B_scale", str(exc)) from None
    outputs = list(model["outputs"])
    if len(set(outputs)) != len(outputs):
        raise ScenarioError(file, "plant", f"output_names must be unique, got {outputs}")
    inputs = list(model["inputs"])
    act = cfg["actuator"]
    for name in act["per_input"]:
        if name not in inputs:
            raise ScenarioError(file, f"actuator.per_input.{name}", "a plant input: " + ", ".join(inputs))
    acts = []
    for name in inputs:
        a = dict(act, **act["per_input"].get(name, {}))
        Actuator(dt, a["tau_s"], a["rate_limit_ps"], a["position_limit"])  # validation
        acts.append((float(a["tau_s"]), float(a["rate_limit_ps"]), float(a["position_limit"])))
    cdt = dt * run["controller_every"]
    chans, used = [], set()
    for name, ch in cfg["channels"].items():
        key = f"channels.{name}"
        if ch["input"] not in inputs:
            raise ScenarioError(file, f"{key}.input", "a plant input: " + ", ".join(inputs), ch["input"])
        if ch["input"] in used:
            raise ScenarioError(file, f"{key}.input", "an input no other channel drives", ch["input"])
        used.add(ch["input"])
        for sig in ("y", "ydot", "yddot"):
            if ch[sig] and ch[sig] not in outputs:
                raise ScenarioError(file, f"{key}.{sig}", "a plant output: " + ", ".join(outputs), ch[sig])
        _reference(ch["command"], cdt, file, f"{key}.command")  # validation of the filter
        chans.append(ChannelSpec(name, ch["input"], ch["y"], ch["ydot"], ch["yddot"] or None, ch["command"],
                                 law_kwargs(cfg["controller"][name])))
    meas = outputs + inputs
    for ch in chans:
        try:
            law = SisoMfsmcLaw(cdt, **ch.law)
            if law.order == 2 and not ch.yddot:
                raise ValueError(f"channel {ch.name!r}: the second-order law needs a 'yddot' signal")
            for key in ("y", "ydot", "yddot", "input"):
                sig = getattr(ch, key)
                if sig is not None and sig not in meas:
                    raise ValueError(f"channel {ch.name!r}: {key} = {sig!r} is not a measurement; "
                                     f"expected one of {meas}")
        except ValueError as exc:
            raise ScenarioError(file, "controller", str(exc)) from None
    return RunSpec(dt_s=float(dt), t_final_s=float(run["t_final_s"]), controller_every=int(run["controller_every"]),
                   transient_s=float(run["transient_s"]), max_abs_output=float(run["max_abs_output"]),
                   max_abs_command=float(run["max_abs_command"]), state_names=tuple(model["states"]),
                   input_names=tuple(inputs), output_names=tuple(outputs), A=np.array(A, dtype=float),
                   B=np.array(B, dtype=float), C=np.array(C, dtype=float), D=np.array(D, dtype=float),
                   x0=np.array(x0 if x0 is not None else model["x0"], dtype=float), actuators=tuple(acts),
                   channels=tuple(chans), file=Path(file) if file else None)


def _reference(cmd, cdt, file, key):
    from .scenario import build_reference

    return build_reference(cmd, cdt, file, key)


def _zoh_many(As, Bs, dt):
    """:func:`flightmfsmc.discretize.zoh` of many ``(A, B)`` of equal shapes, as a list of ``(Ad, Bd)``.

    One call of ``scipy.linalg.expm`` on the stacked Van Loan matrices.  This relies on scipy
    (>= 1.9) applying its 2-D algorithm to each slice on its own, so that every result is the one
    :func:`zoh` gives (read in scipy's source; the parity tests compare runs with different B
    against single runs bit for bit).  The guard here compares the first pair only: on a
    difference every pair goes through :func:`zoh` itself.
    """
    first = zoh(As[0], Bs[0], dt)
    if len(As) == 1:
        return [first]
    from scipy.linalg import expm

    A = np.array(As, dtype=float)
    B = np.array(Bs, dtype=float)
    k, n, m = A.shape[0], A.shape[1], B.shape[2]
    M = np.zeros((k, n + m, n + m))
    M[:, :n, :n] = A
    M[:, :n, n:] = B
    E = expm(M * dt)
    if not (np.array_equal(E[0, :n, :n], first[0]) and np.array_equal(E[0, :n, n:], first[1])):
        return [first] + [zoh(a, b, dt) for a, b in zip(As[1:], Bs[1:])]  # pragma: no cover
    return [first] + [(E[i, :n, :n], E[i, :n, n:]) for i in range(1, k)]


# ---------------------------------------------------------------- references
class _CommonRef:
    """Every run of the batch has the same command: one trajectory, computed by the single-run code."""

    vector = False

    def __init__(self, cmd, cdt, n_ctrl, n_mag, file, key):
        ref = _reference(cmd, cdt, file, key)
        self.traj = np.array(ref.trajectory(n_ctrl, cdt), dtype=float).reshape(n_ctrl, 3)
        mag = ref.trajectory(n_mag, cdt) if n_mag != n_ctrl else None
        self.auto_magnitude = max(abs(r[0]) for r in mag) if mag is not None else \
            max(abs(float(v)) for v in self.traj[:, 0])

    def at(self, kc):
        return self.traj[kc]

    def compress(self, keep):
        pass


class _VectorRef:
    """Runs differ only in their signals' amplitudes: the single-run signal and filter code on amplitude arrays.

    Signals are evaluated on chunks of controller steps with the amplitudes as arrays (the
    broadcasting does the same float operations as the scalar code); the filter recursion is that of
    :meth:`flightmfsmc.commands.FirstOrderFilter.run` / ``SecondOrderFilter.run`` on arrays.
    """

    vector = True
    CHUNK = 128

    def __init__(self, cmds, cdt, file, key):
        base = cmds[0]
        comps = []
        for p, sig in enumerate(base["signals"]):
            cls = commands.SIGNAL_TYPES[sig["type"]]
            amp = AMPLITUDE_FIELDS[sig["type"]]
            kw = {k: v for k, v in sig.items() if k != "type"}
            kw[amp] = np.array([float(c["signals"][p][amp]) for c in cmds])
            comps.append(cls(**kw))
        self.signal = commands.SignalSum(comps)
        self.filter = _reference(base, cdt, file, key).filter
        self.cdt = cdt
        self.n = len(cmds)
        self.reset()

    def reset(self):
        f = self.filter
        u0 = self.signal.value_before(0.0)
        u0 = np.broadcast_to(np.asarray(u0, dtype=float), (self.n,)).copy()
        if f.order == 1:
            self.y = f.gain * u0
        elif f.order == 2:
            self.y = f.dc_gain * u0
            self.ydot = np.zeros(self.n)
        self._chunk_start, self._u, self._ud, self._udd = 0, None, None, None

    def _load(self, kc):
        k0 = kc
        t = (np.arange(k0, k0 + self.CHUNK) * self.cdt)[:, None]
        shape = (self.CHUNK, self.n)
        s = self.signal
        self._u = np.broadcast_to(s.value(t), shape)
        self._ud = np.broadcast_to(s.d1(t), shape)
        self._udd = np.broadcast_to(s.d2(t), shape) if self.filter.order == 0 else None
        self._chunk_start = k0

    def at(self, kc):
        """Desired value and derivatives at controller step ``kc`` (called with kc = 0, 1, 2, ...)."""
        if self._u is None or kc >= self._chunk_start + self.CHUNK:
            self._load(kc)
        i = kc - self._chunk_start
        uk, udk = self._u[i], self._ud[i]
        f = self.filter
        if f.order == 0:
            return uk, udk, self._udd[i]
        y = self.y
        if f.order == 1:
            g, tau = f.gain, f.tau_s
            ydot = (g * uk - y) / tau
            out = (y, ydot, (g * udk - ydot) / tau)
            self.y = f._a * y + f._b * uk
            return out
        ydot = self.ydot
        w2, c, g = f.wn * f.wn, 2.0 * f.zeta * f.wn, f.dc_gain
        a0, a1, a2, a3 = f._a
        b0, b1 = f._b
        out = (y, ydot, w2 * (g * uk - y) - c * ydot)
        self.y, self.ydot = a0 * y + a1 * ydot + b0 * uk, a2 * y + a3 * ydot + b1 * uk
        return out

    def max_abs_value(self, n):
        """Largest ``|y_d|`` over the first ``n`` controller steps (a fresh pass; the state is restored)."""
        saved = (self.y, getattr(self, "ydot", None), self._chunk_start, self._u, self._ud, self._udd)
        self.reset()
        m = np.zeros(self.n)
        for kc in range(n):
            np.maximum(m, np.abs(self.at(kc)[0]), out=m)
        self.y, ydot, self._chunk_start, self._u, self._ud, self._udd = saved
        if ydot is not None:
            self.ydot = ydot
        return m

    def compress(self, keep):
        self.y = self.y[keep]
        if self.filter.order == 2:
            self.ydot = self.ydot[keep]
        if self._u is not None:
            self._u = self._u[:, keep]
            self._ud = self._ud[:, keep]
            if self._udd is not None:
                self._udd = self._udd[:, keep]
        self.n = int(np.count_nonzero(keep))
        comps = []
        for c in self.signal.components:
            amp = AMPLITUDE_FIELDS[{v: k for k, v in commands.SIGNAL_TYPES.items()}[type(c)]]
            kw = {f: getattr(c, f) for f in c.__dataclass_fields__}
            kw[amp] = kw[amp][keep]
            comps.append(type(c)(**kw))
        self.signal = commands.SignalSum(comps)


# ---------------------------------------------------------------- exact affine maps
def _sel(idx):
    """A slice for consecutive indices (a view, no copy), else the list."""
    idx = list(idx)
    if idx and idx == list(range(idx[0], idx[-1] + 1)):
        return slice(idx[0], idx[-1] + 1)
    return idx


def _terms(M, Nm):
    """Per row of ``[M N]`` (shapes (r, a, R), (r, b, R)), the non-zero terms in the single-run order.

    Each term is ``(source, column, coefficient, zero_runs)`` with source 0 for ``x`` and 1 for ``d``,
    the coefficient a float (equal in every run) or an array over runs, ``None`` for an exact 1.0, and
    ``zero_runs`` the runs whose coefficient is an exact zero (their term is skipped, as the unrolled
    single-run code skips it) or ``None``.
    """
    rows = []
    for i in range(M.shape[0]):
        terms = []
        for src, mat in ((0, M), (1, Nm)):
            for j in range(mat.shape[1]):
                c = mat[i, j]
                zero = c == 0.0
                if zero.all():
                    continue
                z = np.nonzero(zero)[0] if zero.any() else None
                if z is None and np.all(c == c[0]):
                    c0 = float(c[0])
                    coef = None if c0 == 1.0 else c0
                else:
                    coef = np.where(zero, 0.0, c)
                terms.append([src, j, coef, z])
        rows.append(terms)
    return rows


def _affine(rows, x, d, out, tmp):
    """``out[i] = sum_j M_ij x_j + sum_j N_ij d_j`` row by row, left to right, zero terms skipped."""
    for i, terms in enumerate(rows):
        _affine_rows(terms, x, d, out[i], tmp)


def _affine_rows(terms, x, d, o, tmp):
    """One row (``o`` of shape (R,)) or a stack of rows with equal terms (``o`` of shape (r, R))."""
    if not terms:
        o.fill(0.0)
        return
    first = True
    for src, j, coef, z in terms:
        v = x[j] if src == 0 else d[j]
        if first:
            if coef is None:
                np.copyto(o, v)
            else:
                np.multiply(coef, v, out=o)
            if z is not None:
                o[..., z] = 0.0
            first = False
        else:
            t = tmp
            if coef is None:
                t = v
            else:
                np.multiply(coef, v, out=t)
            if z is not None:
                if t is v:
                    t = v.copy()
                t[z] = 0.0
            np.add(o, t, out=o)


def _affine_plan(rows, N):
    """The rows of :func:`_terms` grouped into blocks that :func:`_affine_run` evaluates with fewer numpy calls.

    Consecutive rows whose terms use the same sources and columns in the same order (and no run
    with an exact-zero coefficient) are stacked: each term becomes one product of a (rows, 1)
    column or a (rows, runs) array of coefficients with the shared source row, then one
    accumulation into the (rows, runs) block -- per entry the same products and the same left to
    right sums as the row-by-row code (an exact 1.0 coefficient, skipped there, multiplies
    exactly here).  Consecutive rows that each copy one source row (``y = x`` outputs) become one
    block copy.  Every other row is a block of its own.

    Returns
    -------
    list of tuple
        ``("copy", r0, r1, src, j0)``, ``("stack", r0, r1, terms)`` or ``("row", r0, terms)``.
    """
    plan, i, n = [], 0, len(rows)

    def key(terms):
        if not terms or any(t[3] is not None for t in terms):
            return None
        return tuple((t[0], t[1]) for t in terms)

    def copy_of(terms):
        if len(terms) == 1 and terms[0][2] is None and terms[0][3] is None:
            return terms[0][0], terms[0][1]
        return None

    while i < n:
        c = copy_of(rows[i])
        if c is not None:
            r1 = i + 1
            while r1 < n and copy_of(rows[r1]) == (c[0], c[1] + r1 - i):
                r1 += 1
            if r1 - i > 1:
                plan.append(("copy", i, r1, c[0], c[1]))
                i = r1
                continue
        k = key(rows[i])
        r1 = i + 1
        while k is not None and r1 < n and key(rows[r1]) == k:
            r1 += 1
        if r1 - i == 1:
            plan.append(("row", i, rows[i]))
        else:
            block = rows[i:r1]
            terms = []
            for t, (src, j) in enumerate(k):
                coefs = [terms_[t][2] for terms_ in block]
                if all(c is None for c in coefs):
                    coef = None
                elif any(isinstance(c, np.ndarray) for c in coefs):
                    coef = np.empty((r1 - i, N))
                    for r, c in enumerate(coefs):
                        coef[r] = 1.0 if c is None else c
                else:
                    coef = np.array([[1.0 if c is None else c] for c in coefs])
                terms.append((src, j, coef, None))
            plan.append(("stack", i, r1, terms))
        i = r1
    return plan


def _affine_run(plan, x, d, out, tmp):
    """:func:`_affine` by the blocks of :func:`_affine_plan` (``tmp`` of shape (rows, runs))."""
    for block in plan:
        kind = block[0]
        if kind == "copy":
            _, r0, r1, src, j0 = block
            np.copyto(out[r0:r1], (x if src == 0 else d)[j0:j0 + r1 - r0])
        elif kind == "stack":
            _, r0, r1, terms = block
            _affine_rows(terms, x, d, out[r0:r1], tmp[:r1 - r0])
        else:
            _, r, terms = block
            _affine_rows(terms, x, d, out[r], tmp[0])


def _compress_terms(rows, keep):
    for terms in rows:
        for t in terms:
            if isinstance(t[2], np.ndarray):
                t[2] = t[2][keep]
            if t[3] is not None:
                # indices of zero-coefficient runs among the kept runs
                mask = np.zeros(keep.shape[0], dtype=bool)
                mask[t[3]] = True
                z = np.nonzero(mask[keep])[0]
                t[3] = z if z.size else None


# the ufuncs behind np.clip, ndarray.max and .min, called directly (no Python wrapper: the loop calls them
# every step); same results
_clip = getattr(getattr(np, "_core", getattr(np, "core", None)).umath, "clip", np.clip)
_max, _min = np.maximum.reduce, np.minimum.reduce


def _bit_mask(test, out):
    """``out`` (int64) = all bits set where ``test`` holds, else zero."""
    np.copyto(out, test)
    return np.negative(out, out=out)


def _select(mask, a, b, bits):
    """``b`` overwritten with ``np.where(mask, a, b)`` bit for bit (``mask`` from :func:`_bit_mask`).

    ``b ^ ((a ^ b) & mask)`` on the 64-bit patterns: a choice, no arithmetic, so the values are
    exactly those of ``a`` or ``b`` (``np.where`` itself is several times slower on a mixed mask).
    """
    ai, bi = a.view(np.int64), b.view(np.int64)
    np.bitwise_xor(ai, bi, out=bits)
    bits &= mask
    np.bitwise_xor(bi, bits, out=bi)
    return b


# ---------------------------------------------------------------- the engine
@dataclass
class BatchResult:
    """What :func:`simulate_batched` returns for one run.

    Attributes
    ----------
    summary : dict
        As ``summary.json`` of :func:`flightmfsmc.runner.run_scenario` (``status``, ``reason``,
        ``t_stop_s``, ``t_final_s``, ``channels``); a run that logged no row has every
        channel metric ``None``, as in a single run.
    log : pandas.DataFrame or None
        The full log (the single-run columns) when this run's history was asked for.
    decimated : dict or None
        ``{signal: ndarray}`` sampled every ``history_every`` plant steps (``t_s`` included), NaN
        after the run stopped.
    """

    summary: dict
    log: object = None
    decimated: dict | None = None


def _f(x):
    x = float(x)
    return x if math.isfinite(x) else None


class _Engine:
    """One lock-step batch (runs of equal :meth:`RunSpec.signature`)."""

    def __init__(self, specs, keep=(), history_every=0):
        s0 = specs[0]
        self.specs = specs
        self.N = N = len(specs)
        self.dt = dt = s0.dt_s
        self.every = every = s0.controller_every
        self.cdt = cdt = dt * every
        self.n_steps = int(round(s0.t_final_s / dt))
        self.n_ctrl = self.n_steps // every + 1
        self.n_mag = int(round(s0.t_final_s / cdt)) + 1
        self.transient = s0.transient_s
        self.file = s0.file
        self.in_names, self.out_names = list(s0.input_names), list(s0.output_names)
        n, m, q = len(s0.state_names), len(s0.input_names), len(s0.output_names)
        self.n, self.m, self.q = n, m, q
        chans = s0.channels
        self.C = len(chans)
        self.ids = np.arange(N)
        # plant: exact ZOH per distinct (A, B)
        keys = [(s.A.tobytes(), s.B.tobytes()) for s in specs]
        first = {}
        for r, key in enumerate(keys):
            first.setdefault(key, r)
        cache = dict(zip(first, _zoh_many([specs[r].A for r in first.values()],
                                          [specs[r].B for r in first.values()], dt)))
        Ad = np.empty((n, n, N))
        Bd = np.empty((n, m, N))
        for r, key in enumerate(keys):
            Ad[:, :, r], Bd[:, :, r] = cache[key]
        Cm = np.stack([s.C for s in specs], axis=-1)
        Dm = np.stack([s.D for s in specs], axis=-1)
        self.step_rows = _terms(Ad, Bd)
        self.out_rows = _terms(Cm, Dm)
        self.X = np.stack([s.x0 for s in specs], axis=-1).copy()
        self.Xn = np.empty_like(self.X)
        self.Dp = np.zeros((m, N))
        self.U = np.zeros((m, N))
        self.Y = np.empty((q, N))
        self.tmp = np.empty(N)
        _affine(self.out_rows, self.X, np.zeros((m, N)), self.Y, self.tmp)   # reset(): outputs with zero input
        # actuators
        act = [[Actuator(dt, *s.actuators[j]) for j in range(m)] for s in specs]
        self.alpha = np.array([[a[j].alpha for a in act] for j in range(m)])
        if N > 1 and np.all(self.alpha == self.alpha[:, :1]):
            self.alpha = self.alpha[:, :1].copy()   # equal in every run: one column (the same products)
        self.max_step = np.array([[a[j].max_step for a in act] for j in range(m)])
        self.pos_lim = np.array([[a[j].position_limit for a in act] for j in range(m)])
        self.rate_limited = bool(np.any(np.isfinite(self.max_step)))
        self.pos_limited = bool(np.any(np.isfinite(self.pos_lim)))
        self.max_out = np.array([s.max_abs_output for s in specs])
        self.max_cmd = np.array([s.max_abs_command for s in specs])
        self.common_bounds = bool(np.all(self.max_out == self.max_out[0]) and np.all(self.max_cmd == self.max_cmd[0]))
        # channels
        self.in_idx = [s0.input_names.index(ch.input) for ch in chans]
        self.identity = self.in_idx == list(range(m))
        self.in_sel = _sel(self.in_idx)
        self.iy = [s0.output_names.index(ch.y) for ch in chans]
        self.iyd = [s0.output_names.index(ch.ydot) for ch in chans]
        self.iydd = [s0.output_names.index(ch.yddot) if ch.yddot else self.iyd[c] for c, ch in enumerate(chans)]
        self.iy_sel = _sel(self.iy)
        # b_true: D[ydot or yddot, input] (linear plants: constant)
        deriv = [ch.yddot or ch.ydot for ch in chans]
        self.b_true = np.array([[s.D[s0.output_names.index(o), s0.input_names.index(ch.input)] for s in specs]
                                for o, ch in zip(deriv, chans)])
        self._laws(specs, cdt)
        self._refs(specs, cdt)
        self._metrics_init(specs)
        self.keep = {int(r) for r in keep if 0 <= int(r) < N}
        self.kpos = {r: r for r in self.keep}
        self._last_diag = {}
        self.hist = {r: [] for r in self.keep}
        self.hist_diag = {r: [] for r in self.keep}
        self.history_every = int(history_every)
        if self.history_every > 0:
            ns = self.n_steps // self.history_every + 1
            self.dec_t = np.arange(ns) * self.history_every * dt
            self.dec = {name: np.full((ns, N), np.nan) for name in self._dec_names()}
        self.results = [None] * N
        self._scratch()

    # ------------------------------------------------------------ set-up
    def _scratch(self):
        """(Re)build what the loop writes into for the current runs: work arrays and the affine plans.

        Nothing here carries a value from one step to the next (the state lives in the attributes
        :meth:`_compress` filters), so after a stop these are simply made again for fewer runs.
        """
        N, C, m, n = self.N, self.C, self.m, self.n
        self.step_plan = _affine_plan(self.step_rows, N)
        self.out_plan = _affine_plan(self.out_rows, N)
        # outputs that begin with the states themselves (y = [x; ...], as thesis_lateral.toml): the
        # state lives in those rows of Y (two buffers, swapped each step) instead of being copied there
        self.y_holds_x = bool(self.out_plan) and self.out_plan[0] == ("copy", 0, n, 0, 0)
        if self.y_holds_x:
            self.out_plan = self.out_plan[1:]
            self.Y = np.array(self.Y)
            self.Y[:n] = self.X
            self.Y_next = np.empty_like(self.Y)
            self.X, self.Xn = self.Y[:n], self.Y_next[:n]
        rows = max([1] + [b[2] - b[1] for b in self.step_plan + self.out_plan if b[0] == "stack"])
        self.tmp_rows = np.empty((rows, N))
        for g in self.groups:
            shape = (len(g["idx"]), N)
            w = {k: np.empty(shape) for k in ("e0", "e1", "e2", "le1", "s", "K", "eps", "lp", "z", "p1", "sw",
                                                "phi", "e_int")}
            w["test"] = np.empty(shape, dtype=bool)
            # beta and beta * beta per entry, for the runs redone by index
            g["beta_full"] = np.ascontiguousarray(np.broadcast_to(g["beta"], shape))
            g["bb_full"] = np.ascontiguousarray(np.broadcast_to(g["bb"], shape))
            w["mask"] = np.empty(shape, dtype=np.int64)
            w["bits"] = np.empty(shape, dtype=np.int64)
            g["work"] = w
        self.work = {k: np.empty((C, N)) for k in ("e", "a", "du")}
        self.work["lp"], self.work["lpa"] = np.empty((C, N)), np.empty((C, N))
        self.work["inc"] = np.empty((m, N))
        self.work["okin"] = np.empty((C, N), dtype=bool)
        self._e_ctrl = None

    def _laws(self, specs, cdt):
        chans = specs[0].channels
        C, N = self.C, self.N
        cache, by_id = {}, {}

        def law(kw):
            hit = by_id.get(id(kw))             # runs made by RunSpec.with_B share their channels' dicts
            if hit is not None and hit[0] is kw:
                return hit[1]
            key = tuple(sorted((k, _exact_key(v)) for k, v in kw.items()))
            if key not in cache:
                cache[key] = SisoMfsmcLaw(cdt, **kw)
            by_id[id(kw)] = (kw, cache[key])
            return cache[key]

        laws = [[law(s.channels[c].law) for s in specs] for c in range(C)]
        L0 = [laws[c][0] for c in range(C)]
        self.order1 = np.array([law.order == 1 for law in L0])
        self.use_act = np.array([law.use_actuator for law in L0])
        self.double = np.array([law.double_memory for law in L0])
        self.varying = np.array([law.varying_bl for law in L0])
        self.use_sign = np.array([law.use_sign for law in L0])
        # groups of channels with equal structure, stacked (channels x runs)
        groups = {}
        for c in range(C):
            key = (bool(self.order1[c]), bool(self.use_act[c]), bool(self.double[c]), bool(self.varying[c]),
                   bool(self.use_sign[c]))
            groups.setdefault(key, []).append(c)
        self.groups = []
        for key, idx in groups.items():
            g = {"idx": idx, "order1": key[0], "use_act": key[1], "double": key[2], "varying": key[3],
                 "sign": key[4], "first": True}

            def arr(fn, idx=idx):
                if all(all(w is laws[c][0] for w in laws[c]) for c in idx):     # one law object per channel
                    return np.array([[fn(laws[c][0])] for c in idx])
                a = np.array([[fn(laws[c][r]) for r in range(N)] for c in idx])
                # equal in every run: one column, broadcast (less memory traffic, same products)
                return a[:, :1].copy() if N > 1 and np.all(a == a[:, :1]) else a

            g["lam"] = arr(lambda w: float(w.params[0]))
            g["dt"] = cdt
            g["beta"] = arr(lambda w: float(w.params[2]))
            g["bb"] = g["beta"] * g["beta"]       # the beta * beta of lam phi / (beta * beta)
            g["c_eps"] = arr(lambda w: float(w.params[4]))
            g["c_beta1"] = arr(lambda w: float(w.params[5]))
            g["beta_eta"] = arr(lambda w: float(w.params[6]))
            g["eta"] = arr(lambda w: float(w.params[7]))
            g["b_hat"] = arr(lambda w: w.g_hat * float(w.params[3]))
            g["phi"] = np.array([[laws[c][r].phi for r in range(N)] for c in idx])   # state: one per run
            g["P"] = arr(lambda w: w.P)
            g["lam_f"] = arr(lambda w: w.lambda0 * (1.0 - abs(w.P) / w.k0) if w.bounded_forgetting else w.lambda0)
            shape = (len(idx), N)
            g["e_int"] = np.zeros(shape)
            g["m1"] = np.zeros(shape)
            g["m2"] = np.zeros(shape)
            g["d_prev"] = np.zeros(shape)
            g["iy"] = _sel(self.iy[c] for c in idx)
            g["iyd"] = _sel(self.iyd[c] for c in idx)
            g["iydd"] = _sel(self.iydd[c] for c in idx)
            g["iu"] = _sel(self.in_idx[c] for c in idx)
            g["all"] = idx == list(range(C))
            g["sel"] = _sel(idx)
            g["zeros"] = np.zeros(shape)
            g["okbuf"] = np.zeros(shape, dtype=bool)
            g["inbuf"] = np.zeros(shape, dtype=bool)
            self.groups.append(g)
        self.channel_names = [ch.name for ch in chans]
        # diagnostics of the last controller step, (channels x runs)
        self.diag = {k: np.zeros((C, N)) for k in ("s", "sdot", "phi", "phidot", "K", "Kbar", "eps_hat", "e0")}
        self.ok = np.zeros((C, N), dtype=bool)
        self.inside = np.zeros((C, N), dtype=bool)
        self.u_ch = np.zeros((C, N))

    def _refs(self, specs, cdt):
        self.refs = []
        for c, ch in enumerate(specs[0].channels):
            cmds = [s.channels[c].command for s in specs]
            key = f"channels.{ch.name}.command"
            if all(_exact_key(cmd) == _exact_key(cmds[0]) for cmd in cmds):
                self.refs.append(_CommonRef(cmds[0], cdt, self.n_ctrl, self.n_mag, self.file, key))
            else:
                self.refs.append(_VectorRef(cmds, cdt, self.file, key))
        self.vector_refs = any(r.vector for r in self.refs)
        self.R = np.zeros((3, self.C, self.N)) if self.vector_refs else np.zeros((3, self.C, 1))
        # magnitudes for max_error_pct (scenario._magnitudes)
        auto = np.zeros((self.C, self.N))
        for c, r in enumerate(self.refs):
            auto[c] = r.max_abs_value(self.n_mag) if r.vector else r.auto_magnitude
        largest = auto.max(axis=0)
        given = np.array([[float(s.channels[c].command["magnitude"]) for s in specs] for c in range(self.C)])
        self.magnitude = np.where(given > 0, given, np.where(auto > 0, auto, largest))

    def _dec_names(self):
        out = []
        for ch in self.specs[0].channels:
            out += [ch.y, f"{ch.y}_ref", f"{ch.input}_cmd"]
        return out

    def _metrics_init(self, specs):
        from .metrics import CHATTER_CUTOFF_HZ, single_step
        try:
            from .metrics import LIMIT_RTOL
        except ImportError:  # pragma: no cover  (metrics without limit activity)
            LIMIT_RTOL = 1e-9

        C, N = self.C, self.N
        z = lambda: np.zeros((C, N))  # noqa: E731
        self.m_maxe = z()
        self.m_sum_e2 = z()
        self.m_cnt_e = np.zeros((C, N), dtype=np.int64)
        self.n_cnt_e = 0                        # rows every run counted, not yet in m_cnt_e
        self.m_maxu = z()
        self.m_maxdu = z()                      # largest |du| before the transient (after: m_maxdu_late)
        self.m_tv = z()
        self.m_tv_after = z()
        self.m_uprev = z()
        self.m_lp = z()
        self.m_lp_prev = z()
        self.m_tv_lp = z()
        self.m_lpa = z()
        self.m_lpa_prev = z()
        self.m_tv_lpa = z()
        self.m_ufinite = np.ones((C, N), dtype=bool)
        self.m_ufinite_after = np.ones((C, N), dtype=bool)
        self.m_n_ok = np.zeros((C, N), dtype=np.int64)
        self.m_n_in = np.zeros((C, N), dtype=np.int64)
        self.m_n_ok_in = np.zeros((C, N), dtype=np.int64)
        self.m_phimin = np.full((C, N), np.nan)
        self.m_phimax = np.full((C, N), np.nan)
        self.k_after = next((k for k in range(self.n_steps + 1) if k * self.dt >= self.transient), self.n_steps + 1)
        # rms_u_rate: command increments between controller steps after the transient
        self.m_du2 = z()
        self.m_maxdu_late = z()                 # largest |du| after the transient (before the division by every dt)
        self.m_du_finite = np.ones((C, N), dtype=bool)
        self.m_uctrl_prev = z()
        # limit activity of each channel's actuator (metrics.limit_activity)
        ia = self.in_idx
        self.m_rate_thr = np.array([(np.array([s.actuators[j][1] for s in specs]) * self.dt) * (1.0 - LIMIT_RTOL)
                                    for j in ia])
        self.m_pos_thr = np.array([np.array([s.actuators[j][2] for s in specs]) * (1.0 - LIMIT_RTOL) for j in ia])
        self.m_rate_on = np.isfinite(np.array([[s.actuators[j][1] for s in specs] for j in ia]))
        self.m_pos_on = np.isfinite(np.array([[s.actuators[j][2] for s in specs] for j in ia]))
        self.track_rate, self.track_pos = bool(self.m_rate_on.any()), bool(self.m_pos_on.any())
        self.k_from_lim = next((k for k in range(self.n_steps + 1) if k * self.dt >= self.transient - 1e-12),
                               self.n_steps + 1)
        zi = lambda: np.zeros((C, N), dtype=np.int64)  # noqa: E731
        self.m_rate_hit, self.m_rate_hit_after, self.m_pos_hit, self.m_pos_hit_after = zi(), zi(), zi(), zi()
        self.m_dprev = z()
        self.lp_a = math.exp(-2.0 * math.pi * CHATTER_CUTOFF_HZ * self.dt)
        self.lpa_is_lp = False
        self.lp_b = 1.0 - self.lp_a
        # rows with the sliding condition met / inside the layer / both, counted in uint8 for at most
        # 255 rows, then added to m_n_ok, m_n_in, m_n_ok_in (_flush_counts)
        self.c_ok, self.c_in, self.c_ok_in = (np.zeros((C, N), dtype=np.uint8) for _ in range(3))
        self.cnt_fill = 0
        self.m_bu = z()
        # step figures (control.step_info) per channel whose command is a single held step
        self.steps, self.steps_t0 = {}, {}
        for c, ch in enumerate(specs[0].channels):
            cmds = [s.channels[c].command for s in specs]
            steps = [single_step(cmd["signals"], cmd["filter"], cmd["gain"], cmd["numerator"], cmd["wn_radps"])
                     for cmd in cmds]
            valid = np.array([st is not None for st in steps])
            if not valid.any():
                continue
            self.steps_t0[c] = next(st for st in steps if st is not None)[0]
            yf = np.array([st[1] if st is not None else 0.0 for st in steps])
            self.steps[c] = {"valid": valid, "yf": yf, "sgn": np.sign(yf), "sgn_pos": bool(np.all(yf > 0)),
                             "lo": 0.1 * yf, "hi": 0.9 * yf,
                             "k_lo": np.full(N, -1, dtype=np.int64), "k_hi": np.full(N, -1, dtype=np.int64),
                             "k_first": -1, "k_out": np.full(N, -1, dtype=np.int64),
                             "cnt": np.zeros(N, dtype=np.int64), "any90": np.zeros(N, dtype=bool),
                             "y_os": np.full(N, -np.inf), "done_rise": False, "all90": False,
                             "k_last": np.full(N, -1, dtype=np.int64),
                             # rows counted in every run / the last such row, not yet in cnt / k_last
                             "n_cnt": 0, "k_last_all": -1,
                             "w_ratio": np.empty(N), "w_out": np.empty(N, dtype=bool),
                             "out_prev": np.zeros(N, dtype=bool), "k_prev": -1, "w_back": np.empty(N, dtype=bool),
                             "w_ratio2": np.empty(N), "w_hit": np.empty(N, dtype=bool)}

    # ------------------------------------------------------------ one controller step
    def _control(self, kc):
        """One controller step of every law group: the commands ``u`` and the diagnostics (3.148-3.153, 3.231).

        Per entry the float operations of :meth:`SisoMfsmcLaw.update`, in its order.  The
        intermediate results go into a few work arrays (:meth:`_scratch`), most of them in place
        (few distinct arrays: they stay in cache); a value the law's diagnostics need
        afterwards is copied out only when a run's history is kept.  Where the runs take
        different branches of the varying boundary layer, the branch of most runs is computed
        for all and the few others (at most 1/8) are redone by index, or, when the runs are
        more evenly split, both branches are computed and each run's chosen by a bit mask
        (:func:`_select`).
        """
        Y, Dp = self.Y, self.Dp
        R = self.R
        if self.vector_refs:
            for c, r in enumerate(self.refs):
                v = r.at(kc)
                for i in range(3):
                    R[i, c] = v[i]
        else:
            for c, r in enumerate(self.refs):
                R[:, c, 0] = r.at(kc)
        diag = self.diag
        keep = bool(self.hist)                  # diagnostics are read only for the kept histories
        self._e_ctrl = None
        for g in self.groups:
            w = g["work"]
            sel = g["sel"]
            if g["all"]:
                yd, ydotd, yddotd = R[0], R[1], R[2]
            else:
                yd, ydotd, yddotd = R[0][sel], R[1][sel], R[2][sel]
            y = Y[g["iy"]]
            ydot = Y[g["iyd"]]
            lam = g["lam"]
            dt = g["dt"]
            if g["order1"]:
                e1 = np.subtract(y, yd, out=w["e1"])
                e0 = g["e_int"]
                e2 = np.subtract(ydot, ydotd, out=w["e2"])
                if g["all"]:
                    self._e_ctrl = e1           # y - y_d, the tracking error of this row's metrics
            else:
                e0 = np.subtract(y, yd, out=w["e0"])
                e1 = np.subtract(ydot, ydotd, out=w["e1"])
                e2 = np.subtract(Y[g["iydd"]], yddotd, out=w["e2"])
            if g["use_act"]:
                m2 = Dp[g["iu"]]
                m1 = m2 if g["first"] else g["d_prev"]
                g["d_prev"] = m2
            else:
                m1, m2 = g["m1"], g["m2"]
            g["first"] = False
            s = np.multiply(lam, e0, out=w["s"])
            s += e1                             # e1 + lam e0 (3.237 / 3.101)
            le1 = np.multiply(lam, e1, out=w["le1"])    # lam * e1 of 3.238, 3.149 and 3.148: one product, reused
            K = np.abs(e2, out=w["K"])
            sdot = e2
            sdot += le1                         # e2 + lam e1 (3.238 / 3.102)
            K += np.abs(le1, out=le1)
            K *= g["c_beta1"]
            eps_hat = np.subtract(m2, m1, out=w["eps"])
            eps_hat *= g["b_hat"]               # 3.99
            if keep:
                diag_eps = eps_hat.copy()
            a_eps = np.abs(eps_hat, out=eps_hat)
            a_eps *= g["c_eps"]
            K += a_eps
            K += g["beta_eta"]                  # 3.149
            Kd = a_eps
            Kd += g["beta_eta"]                 # 3.150
            phi = g["phi"]
            beta = g["beta"]
            if g["varying"]:
                lp = np.multiply(lam, phi, out=w["lp"])
                z = np.divide(lp, beta, out=w["z"])
                test = np.greater_equal(Kd, z, out=w["test"])     # the derived branch test (3.139-3.146)
                # branch 1: phidot = beta Kd - lam phi, Kbar = K - phidot / beta;
                # branch 2: phidot = Kd / beta - lam phi / (beta beta), Kbar = K - beta phidot.
                # Z is what Kbar subtracts from K.  The branch most runs take is computed for all; the
                # few others (at most 1/8) are redone by index, else both are computed and selected.
                size = test.size
                n1 = np.count_nonzero(test)
                few = size // 8
                if n1 >= size - few:
                    idx = np.flatnonzero(np.logical_not(test, out=test)) if n1 < size else None
                    if idx is not None:
                        kd_i, lp_i, b_i = Kd.ravel()[idx], lp.ravel()[idx], g["beta_full"].ravel()[idx]
                    phidot = np.multiply(beta, Kd, out=w["p1"])
                    phidot -= lp
                    Z = np.divide(phidot, beta, out=z)
                    if idx is not None:
                        p2_i = kd_i / b_i
                        p2_i -= lp_i / g["bb_full"].ravel()[idx]
                        phidot.ravel()[idx] = p2_i
                        Z.ravel()[idx] = b_i * p2_i
                elif n1 <= few:
                    idx = np.flatnonzero(test) if n1 else None
                    if idx is not None:
                        kd_i, lp_i, b_i = Kd.ravel()[idx], lp.ravel()[idx], g["beta_full"].ravel()[idx]
                    phidot = np.divide(Kd, beta, out=Kd)
                    phidot -= np.divide(lp, g["bb"], out=lp)
                    Z = np.multiply(beta, phidot, out=z)
                    if idx is not None:
                        p1_i = b_i * kd_i
                        p1_i -= lp_i
                        phidot.ravel()[idx] = p1_i
                        Z.ravel()[idx] = p1_i / b_i
                else:
                    p1 = np.multiply(beta, Kd, out=w["p1"])
                    p1 -= lp
                    p2 = np.divide(Kd, beta, out=Kd)
                    p2 -= np.divide(lp, g["bb"], out=lp)
                    mask = _bit_mask(test, w["mask"])
                    Z = _select(mask, np.divide(p1, beta, out=z), np.multiply(beta, p2, out=lp), w["bits"])
                    phidot = _select(mask, p1, p2, w["bits"])
                if keep:
                    diag_K = K.copy()
                Kbar = np.subtract(K, Z, out=K)
            else:
                phidot = g["zeros"]
                Kbar = K
                if keep:
                    diag_K = K
            if g["sign"]:
                sw = (s > 0).astype(float)
                sw -= s < 0
            else:
                sw = np.divide(s, phi, out=w["sw"])
                _clip(sw, -1.0, 1.0, out=sw)
            # 3.148: (-e2 - lam e1 - Kbar sw) / b_hat + memory, with -e2 - lam e1 = -(e2 + lam e1) = -sdot exactly
            # and -sdot - Kbar sw = -(Kbar sw) - sdot
            u = np.multiply(Kbar, sw)           # a new array: the command outlives the step
            np.negative(u, out=u)
            u -= sdot
            u /= g["b_hat"]
            if g["double"]:
                u += 2.0 * m2 - m1
            else:
                u += m2
            abs_s = np.abs(s, out=w["z"])
            margin = np.subtract(phidot, g["eta"], out=sw)
            margin *= abs_s
            if keep:
                diag_sdot = sdot.copy()
            ok = np.less_equal(np.multiply(s, sdot, out=sdot), margin, out=g["okbuf"])      # 3.231
            inside = np.less(abs_s, phi, out=g["inbuf"])
            if keep:
                diag_phidot = phidot.copy()
            # the next boundary layer and integral go into the spare arrays (the current ones are this
            # step's diagnostics phi and e0): swapped, not reallocated
            phi_next = np.add(phi, np.multiply(dt, phidot, out=phidot if g["varying"] else w["z"]), out=w["phi"])
            g["phi"], w["phi"] = phi_next, phi
            # a boundary layer of exactly zero makes the next step divide by zero (_zero_division)
            g["phi_zero"] = g["varying"] and bool(np.equal(phi_next, 0.0, out=w["test"]).any())
            if g["order1"]:
                e_next = np.add(e0, np.multiply(dt, e1, out=le1), out=w["e_int"])   # (e1 itself: the metrics' error)
                g["e_int"], w["e_int"] = e_next, e0
            g["m1"], g["m2"] = m2, u
            if keep:
                vals = {"s": s, "sdot": diag_sdot, "phi": phi, "phidot": diag_phidot, "K": diag_K, "Kbar": Kbar,
                        "eps_hat": diag_eps, "e0": e0}
            else:
                vals = {"phi": phi}             # the one diagnostic the metrics read (phi_min, phi_max)
            if g["all"]:
                self.u_ch = u
                self.ok, self.inside = ok, inside
                diag.update(vals)
            else:
                idx = g["idx"]
                self.u_ch = self.u_ch.copy()
                self.u_ch[idx] = u
                self.ok, self.inside = self.ok.copy(), self.inside.copy()
                self.ok[idx], self.inside[idx] = ok, inside
                for k, v in vals.items():
                    diag[k] = diag[k].copy()
                    diag[k][idx] = v
        if self.identity:
            self.U = self.u_ch
        else:
            self.U = self.U.copy()
            self.U[self.in_idx] = self.u_ch

    def _zero_division(self):
        """Runs whose law divides by a boundary layer of exactly zero this controller step."""
        bad = None
        for g in self.groups:
            if g["sign"] or not g.get("phi_zero", True):    # (set by the previous controller step)
                continue
            zero = np.equal(g["phi"], 0.0, out=g["work"]["test"])
            if not zero.any():
                continue
            z = zero.any(axis=0)
            bad = z if bad is None else bad | z
        return bad

    # ------------------------------------------------------------ metrics of one logged row
    def _row_metrics(self, k, careful, new_ctrl):
        """Accumulate the metrics of the row logged at step ``k`` (``careful``: some value is not finite).

        Per run the same float operations as the row-by-row definitions in :mod:`flightmfsmc.metrics`
        (running maxima, sums and the chatter low-pass filters), into the work arrays of
        :meth:`_scratch`.  Counts equal in every run are kept as one number until
        :meth:`_flush_counts`; the largest command increment after the transient is kept before its
        division by the controller step (:meth:`_summary` divides: the division is monotonic, so
        the maximum of the quotients is the quotient of the maximum).
        """
        u = self.u_ch
        y = self.Y[self.iy_sel]
        w = self.work
        e = self._e_ctrl if new_ctrl else None      # y - y_d as the rate law computed it this step
        if e is None:
            e = np.subtract(y, self.R[0], out=w["e"])
        after = k >= self.k_after
        if careful:
            fin = np.isfinite(e)
            if after:
                np.maximum(self.m_maxe, np.abs(e, out=w["a"]), out=self.m_maxe)
            self.m_sum_e2 += np.where(fin, e * e, 0.0)
            self.m_cnt_e += fin
            ufin = np.isfinite(u)
            self.m_ufinite &= ufin
            if after:
                self.m_ufinite_after &= ufin
        else:
            e = np.abs(e, out=e)                # (|e| |e| = e e exactly)
            if after:
                np.maximum(self.m_maxe, e, out=self.m_maxe)
            e *= e
            self.m_sum_e2 += e
            self.n_cnt_e += 1
        a, b = self.lp_a, self.lp_b
        if new_ctrl:
            np.maximum(self.m_maxu, np.abs(u, out=w["a"]), out=self.m_maxu)
            np.multiply(b, u, out=self.m_bu)    # the low-pass input term, held with u
        if k == 0:
            self.m_uprev = u
            self.m_lp = self.m_bu + a * u       # lfilter with zi = a u[0]
        else:
            if new_ctrl:
                adu = np.subtract(u, self.m_uprev, out=w["du"])
                adu = np.abs(adu, out=adu)
                if after:
                    np.maximum(self.m_maxdu_late, adu, out=self.m_maxdu_late)   # also max_abs_u_rate's
                else:
                    np.maximum(self.m_maxdu, adu, out=self.m_maxdu)
                if after and k > self.k_after:
                    self.m_tv_after += adu
                else:
                    self.m_tv += adu
                if after:
                    # metrics.rms_u_rate: increments of the command between controller steps after the transient
                    # (|du| / (every dt) is |du / (every dt)| exactly)
                    q = np.divide(adu, self.every * self.dt, out=w["a"])
                    if careful:
                        self.m_du_finite &= np.isfinite(q)
                    q *= q
                    self.m_du2 += q
                self.m_uprev = u
            lp = np.multiply(a, self.m_lp, out=w["lp"])
            lp += self.m_bu
            d = np.subtract(lp, self.m_lp, out=self.m_lp)       # (the previous value is not needed again)
            self.m_tv_lp += np.abs(d, out=d)
            w["lp"], self.m_lp = d, lp
        if after:
            if k == self.k_after:
                self.m_lpa = self.m_bu + a * u
            elif self.lpa_is_lp:
                self.m_tv_lpa += d              # the same filter on the same input, now equal bit for bit
            else:
                lpa = np.multiply(a, self.m_lpa, out=w["lpa"])
                lpa += self.m_bu
                d = np.subtract(lpa, self.m_lpa, out=self.m_lpa)
                self.m_tv_lpa += np.abs(d, out=d)
                w["lpa"], self.m_lpa = d, lpa
                # the filter restarted after the transient forgets its start: once both states are
                # equal in every run they stay equal (same recursion, same input), so one suffices
                if k % 64 == 0 and np.array_equal(lpa, self.m_lp):
                    self.lpa_is_lp = True
        ok, inside = self.ok.view(np.uint8), self.inside.view(np.uint8)     # (bool: 0 or 1)
        self.c_ok += ok
        self.c_in += inside
        self.c_ok_in += np.bitwise_and(ok, inside, out=self.work["okin"].view(np.uint8))
        self.cnt_fill += 1
        if self.cnt_fill == 255:
            self._flush_counts()
        if new_ctrl:
            phi = self.diag["phi"]
            np.fmin(self.m_phimin, phi, out=self.m_phimin)
            np.fmax(self.m_phimax, phi, out=self.m_phimax)
        if self.track_rate or self.track_pos:
            d = self.Dp[self.in_sel]
            late = k >= self.k_from_lim
            if self.track_rate and k > 0:
                hit = np.abs(d - self.m_dprev) >= self.m_rate_thr
                self.m_rate_hit += hit
                if late:
                    self.m_rate_hit_after += hit
            if self.track_pos:
                hit = np.abs(d) >= self.m_pos_thr
                self.m_pos_hit += hit
                if late:
                    self.m_pos_hit_after += hit
            self.m_dprev = d
        if self.steps:
            self._step_metrics(k, y, careful)

    def _flush_counts(self):
        """Add the buffered sliding-condition flags and the counts kept as one number to the per-run counts."""
        if self.cnt_fill:
            for acc, c in ((self.m_n_ok, self.c_ok), (self.m_n_in, self.c_in), (self.m_n_ok_in, self.c_ok_in)):
                acc += c
                c.fill(0)
        self.cnt_fill = 0
        if self.n_cnt_e:
            self.m_cnt_e += self.n_cnt_e
            self.n_cnt_e = 0
        for st in self.steps.values():
            if st["n_cnt"]:
                st["cnt"] += st["n_cnt"]
                st["n_cnt"] = 0
            if st["k_last_all"] >= 0:
                st["k_last"].fill(st["k_last_all"])
                st["k_last_all"] = -1
            if st["k_prev"] >= 0:
                st["k_out"][st["out_prev"]] = st["k_prev"]     # runs outside the band at the last row

    def _step_metrics(self, k, y, careful):
        """control.step_info's overshoot, rise and settling samples, accumulated row by row."""
        t = k * self.dt
        for c, st in self.steps.items():
            if t < self.steps_t0[c]:
                continue
            yc = y[c]
            if st["k_first"] < 0:
                st["k_first"] = k
            if careful:
                fin = np.isfinite(yc)
                yc = np.where(fin, yc, np.nan)
                st["cnt"] += fin
                if st["k_last_all"] >= 0:
                    st["k_last"].fill(st["k_last_all"])
                    st["k_last_all"] = -1
                st["k_last"][fin] = k
            else:
                fin = None
                st["n_cnt"] += 1                # every run: one number until _flush_counts
                st["k_last_all"] = k
            ratio = np.divide(yc, st["yf"], out=st["w_ratio"])
            if not st["all90"]:
                st["any90"] |= ratio >= 0.9
                if k % 64 == 0 and st["any90"][st["valid"]].all():
                    st["all90"] = True
            if not st["done_rise"]:
                for name, lim in (("k_lo", st["lo"]), ("k_hi", st["hi"])):
                    kk = st[name]
                    dy = np.subtract(yc, lim, out=st["w_ratio2"])
                    if not st["sgn_pos"]:
                        dy *= st["sgn"]
                    hit = np.greater_equal(dy, 0, out=st["w_hit"])
                    hit &= np.less(kk, 0, out=st["w_back"])
                    np.copyto(kk, k, where=hit)     # -1 -> k at the first hit
                if k % 64 == 0 and (st["k_lo"][st["valid"]] >= 0).all() and (st["k_hi"][st["valid"]] >= 0).all():
                    st["done_rise"] = True
            ratio -= 1
            out = np.greater_equal(np.abs(ratio, out=ratio), 0.02, out=st["w_out"])
            # k_out, the last row outside the 2 % band, is written when a run comes back into the band
            # (and, for the runs still outside, by _flush_counts): the same value as writing it every row
            back = np.greater(st["out_prev"], out, out=st["w_back"])
            if back.any():
                st["k_out"][np.flatnonzero(back)] = st["k_prev"]
            st["w_out"], st["out_prev"], st["k_prev"] = st["out_prev"], out, k
            ys = yc if st["sgn_pos"] else np.multiply(st["sgn"], yc, out=st["w_ratio"])    # (1 y = y exactly)
            if fin is not None:
                np.fmax(st["y_os"], ys, out=st["y_os"])
            else:
                np.maximum(st["y_os"], ys, out=st["y_os"])

    # ------------------------------------------------------------ histories
    def _record(self, k, new_ctrl):
        if self.hist:
            for r, p in self.kpos.items():
                row = [k * self.dt, k] + list(self.Y[:, p]) + list(self.Dp[:, p]) + list(self.U[:, p])
                q = p if self.vector_refs else 0
                for c in range(self.C):
                    row += [self.R[0][c].flat[q], self.R[1][c].flat[q]]
                    if self.specs[0].channels[c].yddot:
                        row.append(self.R[2][c].flat[q])
                self.hist[r].append(row)
                if new_ctrl:
                    d = []
                    for c in range(self.C):
                        g = self._group_of(c)
                        ci = g["idx"].index(c)
                        d += [self.diag["s"][c, p], self.diag["sdot"][c, p], self.diag["phi"][c, p],
                              self.diag["phidot"][c, p], self.diag["K"][c, p], self.diag["Kbar"][c, p],
                              _at(g["b_hat"], ci, p), _at(g["P"], ci, p), _at(g["lam_f"], ci, p),
                              1.0 if self.ok[c, p] else 0.0,
                              self.diag["eps_hat"][c, p], self.diag["e0"][c, p],
                              1.0 if self.inside[c, p] else 0.0]
                    self._last_diag[r] = d
                self.hist_diag[r].append(self._last_diag[r])
        if self.history_every > 0 and k % self.history_every == 0:
            i = k // self.history_every
            ids = self.ids
            for c, ch in enumerate(self.specs[0].channels):
                self.dec[ch.y][i, ids] = self.Y[self.iy[c]]
                self.dec[f"{ch.y}_ref"][i, ids] = self.R[0][c]
                self.dec[f"{ch.input}_cmd"][i, ids] = self.U[self.in_idx[c]]

    def _group_of(self, c):
        for g in self.groups:
            if c in g["idx"]:
                return g
        raise ValueError(f"channel {c} has no law group")  # pragma: no cover

    # ------------------------------------------------------------ stops
    def _bad_runs(self):
        """Runs with a command or an output that is not finite or out of its bound, with the first offender.

        Called inside the loop's ``np.errstate`` (invalid comparisons ignored).
        """
        U, Y = self.U, self.Y
        if self.common_bounds:
            bc, bo = self.max_cmd[0], self.max_out[0]
            if _max(U, None) <= bc and -_min(U, None) <= bc and _max(Y, None) <= bo and -_min(Y, None) <= bo:
                return None
        bad_u = ~(np.abs(U) <= self.max_cmd)
        bad_y = ~(np.abs(Y) <= self.max_out)
        bad = bad_u.any(axis=0) | bad_y.any(axis=0)
        if not bad.any():
            return None
        return bad, bad_u, bad_y

    def _stop(self, mask, k, reasons, rows):
        """Finish the runs of ``mask``: they stopped at step ``k`` with ``reasons``; ``rows`` rows were logged."""
        self._flush_counts()
        v = self._summary_values(False)
        for p in np.nonzero(mask)[0]:
            r = int(self.ids[p])
            self.results[r] = self._summary(p, "stopped", reasons[p], k * self.dt, rows, v)
            self._finish_history(r, p)
        keep = ~mask
        self._compress(keep)

    def _finish_history(self, r, p):
        if r in self.hist:
            import pandas as pd

            cols = ["t_s", "k"] + self.out_names + self.in_names + [f"{nm}_cmd" for nm in self.in_names]
            for ch in self.specs[0].channels:
                cols += [f"{ch.y}_ref", f"{ch.ydot}_ref"] + ([f"{ch.yddot}_ref"] if ch.yddot else [])
            self.kpos.pop(r, None)
            rows = self.hist.pop(r)
            data = np.array(rows, dtype=float).reshape(len(rows), len(cols))
            df = {c: data[:, i] for i, c in enumerate(cols)}
            df["k"] = data[:, 1].astype(np.int64)
            chans = self.specs[0].channels
            gain_cols = [f"{ch.name}_b_true_{_unit(ch.yddot or ch.ydot)}_per_{_unit(ch.input)}" for ch in chans]
            if len(chans) > 1:
                derivs = [ch.yddot or ch.ydot for ch in chans]
                gain_cols += [f"B_true_{o}_by_{ch.input}" for o in derivs for ch in chans]
                spec = self.specs[r]
                gains = [spec.D[spec.output_names.index(o), spec.input_names.index(ch.input)]
                         for o, ch in zip(derivs, chans)]
                gains += [spec.D[spec.output_names.index(o), spec.input_names.index(ch.input)]
                          for o in derivs for ch in chans]
            else:
                spec = self.specs[r]
                gains = [spec.D[spec.output_names.index(chans[0].yddot or chans[0].ydot),
                                spec.input_names.index(chans[0].input)]]
            n = data.shape[0]
            for c, v in zip(gain_cols, gains):
                df[c] = np.full(n, float(v))
            dnames = []
            for ch in chans:
                law = SisoMfsmcLaw(self.cdt, **ch.law)
                dnames += law.diagnostic_names(ch.name, ch.y, ch.ydot, ch.yddot or ch.ydot, ch.input)
            dd = np.array(self.hist_diag.pop(r), dtype=float).reshape(n, len(dnames))
            for i, c in enumerate(dnames):
                df[c] = dd[:, i]
            self.logs = getattr(self, "logs", {})
            self.logs[r] = pd.DataFrame(df)

    def _compress(self, keep):
        if keep.all():
            return
        for name in ("X", "Xn", "Dp", "U", "Y", "alpha", "max_step", "pos_lim", "b_true", "u_ch", "ok", "inside",
                     "magnitude"):
            v = getattr(self, name)
            if v.shape[-1] == keep.shape[0]:    # (one column when equal in every run)
                setattr(self, name, v[..., keep])
        self.tmp = self.tmp[keep]
        self.c_ok, self.c_in, self.c_ok_in = self.c_ok[..., keep], self.c_in[..., keep], self.c_ok_in[..., keep]
        self.max_out, self.max_cmd = self.max_out[keep], self.max_cmd[keep]
        self.ids = self.ids[keep]
        for name in [a for a in vars(self) if a.startswith("m_")]:
            v = getattr(self, name)
            if isinstance(v, np.ndarray):
                setattr(self, name, v[..., keep])
        for k in self.diag:
            self.diag[k] = self.diag[k][..., keep]
        for g in self.groups:
            for k, v in list(g.items()):
                if isinstance(v, np.ndarray) and v.ndim == 2 and v.shape[1] == keep.shape[0]:
                    g[k] = v[:, keep]
        if self.vector_refs:
            self.R = self.R[..., keep]
        for r in self.refs:
            r.compress(keep)
        for st in self.steps.values():
            for k, v in list(st.items()):
                if isinstance(v, np.ndarray) and v.shape[0] == keep.shape[0]:
                    st[k] = v[keep]
        _compress_terms(self.step_rows, keep)
        _compress_terms(self.out_rows, keep)
        self.N = int(np.count_nonzero(keep))
        pos = {int(r): p for p, r in enumerate(self.ids)}
        self.kpos = {r: pos[r] for r in self.kpos if r in pos}
        self._scratch()

    # ------------------------------------------------------------ summaries
    _SUMMARY_ARRAYS = ("magnitude", "m_maxe", "m_tv", "m_tv_after", "m_sum_e2", "m_cnt_e", "m_maxu", "m_tv_lp",
                       "m_tv_lpa", "m_ufinite", "m_ufinite_after", "m_n_ok", "m_n_in", "m_n_ok_in", "m_phimin",
                       "m_phimax", "m_du_finite", "m_du2", "m_maxdu_late", "b_true", "m_rate_on", "m_pos_on",
                       "m_rate_hit", "m_rate_hit_after", "m_pos_hit", "m_pos_hit_after")
    _STEP_ARRAYS = ("valid", "cnt", "yf", "any90", "k_lo", "k_hi", "k_out", "k_last", "y_os")

    def _summary_values(self, as_lists):
        """The per-run values :meth:`_summary` reads, each indexed ``[c][p]`` (steps: ``[c][name][p]``).

        ``as_lists``: converted to python numbers once (``tolist``, exact) for summarizing many runs,
        else the arrays themselves (a few stopped runs).
        """
        conv = (lambda a: a.tolist()) if as_lists else (lambda a: a)
        v = {name: conv(getattr(self, name)) for name in self._SUMMARY_ARRAYS}
        v["max_du"] = conv(np.maximum(self.m_maxdu, self.m_maxdu_late))     # before and after the transient
        b_hat = np.empty((self.C, self.N))
        for c in range(self.C):
            g = self._group_of(c)
            b_hat[c] = g["b_hat"][g["idx"].index(c)]      # (a broadcast column when equal in every run)
        v["b_hat"] = conv(b_hat)
        v["steps"] = {c: {k: conv(st[k]) for k in self._STEP_ARRAYS} for c, st in self.steps.items()}
        return v

    def _summary(self, p, status, reason, t_stop, rows, v=None):
        """The summary dict of the run at position ``p`` with ``rows`` logged rows (``v``: :meth:`_summary_values`)."""
        spec = self.specs[int(self.ids[p])]
        if v is None:
            v = self._summary_values(False)
        if rows == 0:     # as metrics.channel_metrics: nothing to measure
            from .metrics import EMPTY_LOG_METRICS

            chans = {ch.y: {"channel": ch.name, "input": ch.input, **dict.fromkeys(EMPTY_LOG_METRICS),
                            "command_magnitude": _f(float(v["magnitude"][c][p]))}
                     for c, ch in enumerate(spec.channels)}
            return {"status": status, "reason": reason, "t_stop_s": t_stop, "t_final_s": spec.t_final_s,
                    "channels": chans}
        dt = self.dt
        n_after = max(0, rows - self.k_after)
        n_du = self._n_du(rows)
        chans = {}
        for c, ch in enumerate(spec.channels):
            mag = float(v["magnitude"][c][p])
            maxe = v["m_maxe"][c][p]
            tv_after = v["m_tv_after"][c][p]
            tv = float(v["m_tv"][c][p] + tv_after)
            cnt_e = v["m_cnt_e"][c][p]
            out = {
                "max_error_pct": _f(maxe / mag * 100.0) if n_after and mag > 0 else None,
                "max_abs_error": _f(maxe) if n_after else None,
                "rms_error": _f(math.sqrt(v["m_sum_e2"][c][p] / cnt_e)) if cnt_e else None,
                "command_magnitude": _f(mag),
                "max_abs_u": _f(v["m_maxu"][c][p]),
                "max_abs_u_rate": _f(v["max_du"][c][p] / dt) if rows > 1 else None,
                "total_variation_u": _f(tv),
                "chatter_index": _f(_chatter(tv, float(v["m_tv_lp"][c][p]))) if v["m_ufinite"][c][p] else None,
                "chatter_index_after_transient":
                    _f(_chatter(float(tv_after), float(v["m_tv_lpa"][c][p])))
                    if n_after > 1 and v["m_ufinite_after"][c][p] else None,
            }
            n_ok, n_in, n_ok_in = int(v["m_n_ok"][c][p]), int(v["m_n_in"][c][p]), int(v["m_n_ok_in"][c][p])
            out["sliding_condition_pct"] = _f(100.0 * (n_ok / rows))
            out["sliding_condition_outside_pct"] = _f(100.0 * ((n_ok - n_ok_in) / (rows - n_in))) \
                if rows - n_in > 0 else None
            out["sliding_condition_inside_pct"] = _f(100.0 * (n_ok_in / n_in)) if n_in > 0 else None
            out["inside_layer_pct"] = _f(100.0 * (n_in / rows))
            out["phi_min"], out["phi_max"] = _f(v["m_phimin"][c][p]), _f(v["m_phimax"][c][p])
            late_ok = n_du and v["m_du_finite"][c][p]
            out["rms_u_rate"] = _f(math.sqrt(v["m_du2"][c][p] / n_du)) if late_ok else None
            out["max_abs_u_rate_after_transient"] = _f(v["m_maxdu_late"][c][p] / (self.every * self.dt)) \
                if late_ok else None
            out.update(self._limits(c, p, rows, v))
            out["b_hat_final"] = _f(v["b_hat"][c][p])
            out["b_true_final"] = _f(v["b_true"][c][p])
            if c in self.steps and v["steps"][c]["valid"][p]:
                out.update(self._step_figures(c, p, v["steps"][c]))
            chans[ch.y] = {"channel": ch.name, "input": ch.input, **out}
        return {"status": status, "reason": reason, "t_stop_s": t_stop, "t_final_s": spec.t_final_s,
                "channels": chans}

    def _n_du(self, rows):
        """Controller-step increments after the transient within the first ``rows`` rows (metrics.rms_u_rate)."""
        e = self.every
        k1 = -(-max(e, self.k_after) // e) * e
        return 0 if k1 > rows - 1 else (rows - 1 - k1) // e + 1

    def _limits(self, c, p, rows, v):
        n_late = max(0, rows - self.k_from_lim)
        n_late_rate = max(0, rows - max(self.k_from_lim, 1))
        rate_on, pos_on = bool(v["m_rate_on"][c][p]), bool(v["m_pos_on"][c][p])
        rate = _f(100.0 * (int(v["m_rate_hit_after"][c][p]) / n_late_rate)) if rate_on and n_late_rate else None
        pos = _f(100.0 * (int(v["m_pos_hit_after"][c][p]) / n_late)) if pos_on and n_late else None
        rate_all = _f(100.0 * (int(v["m_rate_hit"][c][p]) / (rows - 1))) if rate_on and rows > 1 else None
        pos_all = _f(100.0 * (int(v["m_pos_hit"][c][p]) / rows)) if pos_on and rows else None
        out = {"rate_limited_pct": rate, "position_limited_pct": pos}
        # as metrics.channel_metrics: None when no finite limit or no sample to judge
        out["within_limits"] = None if rate is None and pos is None else not any(v for v in (rate, pos) if v)
        out["within_limits_whole_run"] = (None if rate_all is None and pos_all is None
                                          else not any(v for v in (rate_all, pos_all) if v))
        return out

    def _step_figures(self, c, p, st):
        none = {"overshoot_pct": None, "rise_time_s": None, "settling_time_s": None}
        dt = self.dt
        cnt = int(st["cnt"][p])
        yf = float(st["yf"][p])
        if cnt < 3 or yf == 0 or not st["any90"][p]:
            return none
        k0 = self.steps[c]["k_first"]
        t0 = k0 * dt
        klo, khi = int(st["k_lo"][p]), int(st["k_hi"][p])
        if klo < 0 or khi < 0:
            return none  # pragma: no cover  (control.step_info would raise IndexError)
        rise = (khi * dt - t0) - (klo * dt - t0)
        kout = int(st["k_out"][p])
        klast = int(st["k_last"][p])
        if kout < 0:
            settle = k0 * dt - t0
        elif kout + 1 <= klast:
            settle = (kout + 1) * dt - t0
        else:
            settle = math.nan
        y_os = float(st["y_os"][p])
        dy = abs(y_os) - abs(yf)
        over = abs(100.0 * dy / yf) if dy > 0 else 0.0
        return {"overshoot_pct": _f(over), "rise_time_s": _f(rise), "settling_time_s": _f(settle)}

    # ------------------------------------------------------------ the loop
    def run(self):
        """Advance every run to its end or its stop; the :class:`BatchResult` of each, in the order of the specs.

        The cyclic garbage collector is paused during the loop (it makes no reference cycles, and
        a collection would traverse every object of the batch's set-up).
        """
        gc_was_on = gc.isenabled()
        gc.disable()
        try:
            self._loop()
        finally:
            if gc_was_on:
                gc.enable()
        return self._results()

    def _loop(self):
        every, n_steps = self.every, self.n_steps
        dt = self.dt
        k = 0
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            for k in range(n_steps + 1):
                if self.N == 0:
                    break
                new_ctrl = k % every == 0
                if new_ctrl:
                    z = self._zero_division()
                    if z is not None and z.any():
                        reasons = {int(p): f"{ZERO_DIVISION} at t = {k * dt:.4f} s" for p in np.nonzero(z)[0]}
                        self._stop(z, k, reasons, k)
                        if self.N == 0:
                            break
                    self._control(k // every)
                bad = self._bad_runs()
                self._row_metrics(k, bad is not None, new_ctrl)
                self._record(k, new_ctrl)
                if bad is not None:
                    mask, bad_u, bad_y = bad
                    reasons = {}
                    for p in np.nonzero(mask)[0]:
                        reasons[int(p)] = self._reason(p, bad_u, bad_y, k)
                    self._stop(mask, k, reasons, k + 1)
                    if self.N == 0:
                        break
                if k == n_steps:
                    break
                # actuators: d[k+1] from d[k] and u[k]
                inc = np.subtract(self.U, self.Dp, out=self.work["inc"])
                inc *= self.alpha
                if self.rate_limited:
                    np.minimum(inc, self.max_step, out=inc)
                    np.maximum(inc, -self.max_step, out=inc)
                Dp = self.Dp + inc                  # a new array: the laws' memory holds d[k]
                if self.pos_limited:
                    np.minimum(Dp, self.pos_lim, out=Dp)
                    np.maximum(Dp, -self.pos_lim, out=Dp)
                self.Dp = Dp
                # plant: x[k+1] = Ad x[k] + Bd d[k+1]; y = C x + D d
                _affine_run(self.step_plan, self.X, Dp, self.Xn, self.tmp_rows)
                self.X, self.Xn = self.Xn, self.X
                if self.y_holds_x:
                    self.Y, self.Y_next = self.Y_next, self.Y
                _affine_run(self.out_plan, self.X, Dp, self.Y, self.tmp_rows)

    def _results(self):
        dt, n_steps = self.dt, self.n_steps
        self._flush_counts()
        v = self._summary_values(True) if self.N else None
        for p in range(self.N):
            r = int(self.ids[p])
            self.results[r] = self._summary(p, "ok", None, n_steps * dt, n_steps + 1, v)
            self._finish_history(r, p)
        logs = getattr(self, "logs", {})
        out = []
        for r in range(len(self.specs)):
            dec = None
            if self.history_every > 0:
                dec = {"t_s": self.dec_t, **{k: v[:, r] for k, v in self.dec.items()}}
            out.append(BatchResult(self.results[r], logs.get(r), dec))
        return out

    def _reason(self, p, bad_u, bad_y, k):
        t = k * self.dt
        for names, values, badm, bound, suffix in ((self.in_names, self.U, bad_u, self.max_cmd[p], "_cmd"),
                                                   (self.out_names, self.Y, bad_y, self.max_out[p], "")):
            col = np.nonzero(badm[:, p])[0]
            if col.size:
                i = int(col[0])
                v = float(values[i, p])
                name = f"{names[i]}{suffix}"
                what = "is not finite" if not math.isfinite(v) else f"left the bound |{name}| <= {bound:g}"
                return f"{name} = {v:.6g} {what} at t = {t:.4f} s"
        return None  # pragma: no cover


def _at(a, i, p):
    """Entry ``(i, p)`` of a (channels x runs) array or of its broadcast column."""
    return a[i, p if a.shape[1] > 1 else 0]


def _chatter(tv, tv_lp):
    if tv_lp == 0.0:
        return 1.0 if tv == 0.0 else math.inf
    return tv / tv_lp


def _unit(name):
    return name.split("_", 1)[1] if "_" in name else "nd"


def simulate_batched(specs, keep=(), history_every=0):
    """Run many linear-plant MFSMC runs in lock-step; return one :class:`BatchResult` per run.

    Runs are grouped by :meth:`RunSpec.signature` (same step, final time, names, law structure and
    command shape); each group advances as arrays with the run axis last (states (n, N), i.e. the
    transpose of (N, n)).  Per run the results are those of :func:`flightmfsmc.runner.run_scenario`:
    the same states and commands bit for bit (the same discretization, operation order and step
    timing), the same stop rule and reason, and the metrics of ``summary.json`` accumulated on the
    fly (sums in another order than numpy's pairwise sums: relative differences of order 1e-15).

    Parameters
    ----------
    specs : sequence of RunSpec
    keep : iterable of int
        Positions in ``specs`` whose full log is kept (:attr:`BatchResult.log`).
    history_every : int
        When > 0, every channel's output, reference and command sampled every ``history_every``
        plant steps for every run (:attr:`BatchResult.decimated`).

    Returns
    -------
    list of BatchResult
        In the order of ``specs``.
    """
    specs = list(specs)
    keep = set(int(r) for r in keep)
    groups, sigs = {}, {}
    for i, s in enumerate(specs):
        # specs made by RunSpec.with_B share everything but B and D: one signature for them
        key = (id(s.channels), s.dt_s, s.t_final_s, s.controller_every, s.transient_s, s.state_names,
               s.input_names, s.output_names)
        hit = sigs.get(key)
        if hit is None or hit[0] is not s.channels:
            hit = sigs[key] = (s.channels, s.signature())
        groups.setdefault(hit[1], []).append(i)
    results = [None] * len(specs)
    for idx in groups.values():
        local_keep = [j for j, i in enumerate(idx) if i in keep]
        for i, r in zip(idx, _Engine([specs[i] for i in idx], local_keep, history_every).run()):
            results[i] = r
    return results
