"""Which runs the compiled closed loop can fly, and the description of one run it reads.

Owns the tests :func:`unsupported` (a scenario of a linear plant the batched engine reproduces) and
:func:`unsupported_external` (a single run of any other built plant, stepped through Python), the keys
each accepts (:data:`KNOWN_KEYS`) and the per-run description :class:`RunSpec` / :class:`ChannelSpec`
read from a resolved scenario configuration (:func:`run_spec`, or :func:`external_spec` from what
``scenario.build`` made), the PID baseline's gains from a run's own effectiveness (:func:`pid_law`)
and the laws over all channels built per run by the single-run builder (:func:`whole_controller`).
It reads configurations and builds descriptions only: it must not run a loop (:mod:`.engine` does)
nor change the scenario files it reads.
"""
from __future__ import annotations

import json
import math
import threading
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..actuators import Actuator
from ..controllers.mfsmc import SisoMfsmcLaw, check_layer_start, law_kwargs
from ..controllers import (indi as indi_controller, lqr as lqr_controller, mfsmc_mimo, pid as pid_controller,
                          smc as smc_controller)
from ..errors import ScenarioError
from ..faults import FaultSet
from ..sensors import build_suite
from ..scenario import build_reference
from ..plants.linear import LinearPlant, load_linear_model, output_derivative_rows, scale_input_matrices
from ..kernels.closed_loop import (LAW_INDI, LAW_LQR, LAW_MFSMC, LAW_MIMO, LAW_PID, LAW_SMC)

__all__ = ["ZERO_DIVISION", "AMPLITUDE_FIELDS", "KNOWN_KEYS", "LAW_KINDS", "LAW_OF_TYPE", "WHOLE_CONTROLLERS",
           "TOP_KEYS", "NEUTRAL", "METRICS", "INACTIVE", "exact_key", "unsupported", "unsupported_external",
           "ChannelSpec", "RunSpec", "run_spec", "external_spec", "pid_law", "whole_controller"]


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

def exact_key(v):
    """``v`` as a hashable key that tells ``0.0`` from ``-0.0`` (equal as floats, not as results: the sign of
    a zero reaches the logs), recursing into dicts, lists and tuples."""
    if isinstance(v, float):
        return (v, math.copysign(1.0, v))
    if isinstance(v, dict):
        return tuple(sorted((k, exact_key(x)) for k, x in v.items()))
    if isinstance(v, (list, tuple)):
        return tuple(exact_key(x) for x in v)
    return v


# keys of a resolved scenario whose meaning the batched engine reproduces (anything else: single runs)
KNOWN_KEYS = {
    "meta": None,  # any
    # target_max_error_pct: the verdict's, judged from the summary after the run
    "run": {"dt_s", "t_final_s", "controller_every", "seed", "transient_s", "max_abs_output", "max_abs_command",
            "log_format", "engine", "target_max_error_pct"},
    "plant": {"type", "aircraft", "x0", "positive_B", "B_scale"},
    "actuator": {"tau_s", "rate_limit_ps", "position_limit", "per_input"},
    "channels": {"input", "y", "ydot", "yddot", "command"},
    # sideslip_gain_ps acts only with a coordination other than "none", which the engine refuses
    "command": {"filter", "gain", "tau_s", "wn_radps", "zeta", "numerator", "magnitude", "signals",
                "sideslip_gain_ps"},
    "law": {"order", "lambda", "eta", "sigma_u", "g_upp", "g_low", "b_upp0", "b_low0", "memory", "boundary_layer",
            "phi_const", "switching", "estimator"},
    # the other controllers' keys, listed here rather than read from their schemas: a key added to a
    # controller must be decided on here (tests/test_engines.py compares these with the schemas), since the
    # engine reproduces only what the step functions and the arrays it reads from the built controller do
    # the PID baseline (flightmfsmc.controllers.pid): its channel and controller tables
    "pid_law": {"b", "crossover_radps", "N_i", "T_d_s", "K_p", "K_i", "K_d", "derivative_filter_s", "feedforward",
                "anti_windup"},
    "pid": {"model_scale"},
    # the coupled-B MIMO law (flightmfsmc.controllers.mfsmc_mimo): its controller table, online
    # identification and zero tuning off (refused above when switched on)
    "mimo": {"order", "lambda", "eta", "sigma_u", "B_upp", "B_low", "sign_preserving", "beta_mode", "memory",
             "boundary_layer", "phi_const", "switching", "cond_max"},
    # the LQR servo and INDI baselines (flightmfsmc.controllers.lqr, .indi), INDI with a constant B_hat
    # (controller.adaptive = "none")
    "lqr": {"model", "states", "Q_states", "Q_actuators", "Q_integrators", "R", "feedforward", "model_scale"},
    "indi": {"B_hat", "K_p", "K_i", "model_scale", "cond_max", "adaptive"},
    # the model-based SMC baseline (flightmfsmc.controllers.smc): its controller and channel tables
    "smc": {"model", "model_scale", "coupling", "cond_max"},
    "smc_law": {"lambda", "eta", "F", "b_uncertainty", "phi", "switching"},
}
# controller types the engine flies, and the law of each in the compiled loop
LAW_KINDS = {"mfsmc_siso": LAW_MFSMC, "pid": LAW_PID, "mfsmc_mimo": LAW_MIMO, "lqr": LAW_LQR, "indi": LAW_INDI,
             "smc": LAW_SMC}
# the controller types whose law spans every channel (the SMC's channels are coupled through its model's
# B), and the name their channels' law carries
WHOLE_CONTROLLERS = {"mfsmc_mimo": "mimo", "lqr": "lqr", "indi": "indi", "smc": "smc"}
# the kernel's law of a ChannelSpec.law "type" (a SISO MFSMC law has none)
LAW_OF_TYPE = {WHOLE_CONTROLLERS.get(t, t): k for t, k in LAW_KINDS.items() if t != "mfsmc_siso"}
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


def _identification_unsupported(cfg):
    """Why the linear loop cannot fly a scenario's online identification, or ``None``: it flies the coupled MIMO
    law's (``MfsmcMimo``: B identified, ``B_hat`` and its inverse replaced every step) and INDI's (``adaptive =
    "rls"``, the same) of 1 or 2 channels with fewer than 8 regressors, with or without a dither; the SISO laws'
    identification flies on the loop of a plant stepped in Python (:func:`unsupported_external`), which reads
    its state from the built controller."""
    ctrl = cfg.get("controller", {})
    idc = ctrl.get("identification", {})
    if ctrl.get("type") not in ("mfsmc_mimo", "indi"):
        return ("controller.identification.enabled = true with controller type "
                f"{ctrl.get('type')!r} (its online identification is not batched)")
    if ctrl.get("zero_tuning", {}).get("enabled"):
        return "controller.zero_tuning.enabled = true (zero tuning identifies online, which is not batched)"
    m = len(cfg.get("channels", {}))
    if m > 2:
        return f"online identification of {m} channels (the compiled loop's condition check has 1 or 2)"
    n_par = m + len(idc.get("states", ()))
    if n_par >= 8:
        return (f"online identification with {n_par} regressors (its logged tr P is summed pairwise by numpy "
                "from 8 on, in another order than the compiled loop's)")
    return None


def unsupported(cfg):
    """Why the batched engine cannot run a resolved scenario configuration, or ``None`` when it can.

    Parameters
    ----------
    cfg : dict
        Resolved scenario (:func:`flightmfsmc.scenario.resolve`).

    Returns
    -------
    str or None
        A one-line reason (plant or controller type, online identification or zero tuning
        switched on, or a key the engine does not know with a non-neutral value).
    """
    plant, ctrl = cfg.get("plant", {}), cfg.get("controller", {})
    if plant.get("type") != "linear":
        return f"plant type {plant.get('type')!r} (the batched engine runs linear plants)"
    if ctrl.get("type") not in LAW_KINDS:
        return f"controller type {ctrl.get('type')!r} (the batched engine runs {' and '.join(LAW_KINDS)})"
    if cfg.get("run", {}).get("engine", "auto") == "python":
        return "run.engine = 'python' (the per-step loop asked for)"
    if ctrl.get("identification", {}).get("enabled") or ctrl.get("adaptive", "none") != "none":
        why = _identification_unsupported(cfg)
        if why:
            return why
    if ctrl.get("zero_tuning", {}).get("enabled"):
        return "controller.zero_tuning.enabled = true (zero tuning identifies online, which is not batched)"
    return _unknown_key(cfg, ("run", "plant", "actuator"), TOP_KEYS + ("faults", "sensors", "turbulence"))


def unsupported_external(cfg, plant, controller=None):
    """Why the compiled loop cannot fly a resolved scenario on its built plant ``plant`` stepped through
    Python (:func:`external_spec`: any plant object, a JSBSim aircraft for one), or ``None``.

    It flies the SISO MFSMC laws (estimator on or off, or online identification of their b_hat, or
    zero tuning; with or without the identification's dither), the coupled MIMO MFSMC law with its built
    constants, with B identified online or with zero tuning, INDI with its built constants or with B
    identified online (a dither in either identification), and the PID, LQR and SMC controllers with their
    built constants, turn coordination included, on a plant whose input gains do not vary in time (or a
    compiled example system whose gains do), with the scenario's sensors and faults (an A_step or
    B_step through the plant's own ``set_matrices``, called back at the fault's step) and no other
    instrumentation between it and the laws (turbulence a plant models inside its own step, as JSBSim does, is the plant's).  Any
    plant object qualifies, a linear one too (what the linear loop of :func:`unsupported` refuses, zero
    tuning for one, it flies this way).

    Parameters
    ----------
    cfg : dict
        Resolved scenario (:func:`flightmfsmc.scenario.resolve`).
    plant : flightmfsmc.protocols.Plant
        The plant :func:`flightmfsmc.scenario.build` made of it.
    controller : object, optional
        The controller it built: with online identification or zero tuning, what the compiled step
        reproduces is read from it (1 or 2 channels, fewer than 8 regressors).

    Returns
    -------
    str or None
    """
    ctrl = cfg.get("controller", {})
    if cfg.get("run", {}).get("engine", "auto") == "python":
        return "run.engine = 'python' (the per-step loop asked for)"
    if ctrl.get("type") not in LAW_KINDS:
        return f"controller type {ctrl.get('type')!r} (the compiled loop flies {' and '.join(LAW_KINDS)})"
    online = ctrl.get("identification", {}).get("enabled") or ctrl.get("zero_tuning", {}).get("enabled")
    whole_online = ((ctrl.get("type") == "mfsmc_mimo" and online)
                    or (ctrl.get("type") == "indi" and ctrl.get("adaptive", "none") == "rls"))
    if ctrl.get("type") != "mfsmc_siso":
        # the laws over all channels and the PID baseline fly with the constants they were built with (the
        # coupled MIMO law: or with its online identification of B, or zero tuning; INDI: or with B identified)
        if online and not whole_online:
            return (f"controller.identification or zero_tuning enabled with controller type {ctrl.get('type')!r} "
                    "(online identification of that law is not compiled)")
        if getattr(controller, "diagnostic_names", None) is None:
            return "the built controller is needed (its constants are read from it)"
    if online or whole_online:
        idt = getattr(controller, "identifier", None)
        if idt is None:
            return "online identification or zero tuning without the built controller (its state is read from it)"
        if idt.square and idt.m > 2:
            return f"online identification of {idt.m} channels (the compiled loop's condition check has 1 or 2)"
        if idt.n_par >= 8:
            return (f"online identification with {idt.n_par} regressors (its logged tr P is summed pairwise by "
                    "numpy from 8 on, in another order than the compiled loop's)")
    inst = getattr(plant, "instrumentation", None)
    # the scenario's own [sensors] and [[faults]] tables fly compiled (the loop builds them again from the
    # tables); instrumentation the plant carries by itself does not
    if inst is not None and ((inst.sensors is not None and not cfg.get("sensors"))
                             or (inst.faults is not None and not cfg.get("faults"))):
        return "sensors or faults between the plant and the laws that no [sensors] or [[faults]] table made"
    if getattr(plant, "gains_time_varying", True):
        # the compiled example systems log their varying gains in the loop (flightmfsmc.kernels.examples), times
        # what an input fault leaves of their input
        if not callable(getattr(plant, "compiled_form", None)) or plant.compiled_form() is None:
            return "a plant whose input gains vary in time (their log column is read at every step)"
    dt = cfg.get("run", {}).get("dt_s")
    if getattr(plant, "dt", None) != dt:
        return (f"a plant whose step dt = {getattr(plant, 'dt', None)!r} s is not run.dt_s = {dt!r} s (its actuators, "
                "filters and laws were built at run.dt_s)")
    return _unknown_key(cfg, ("run",), TOP_KEYS + ("turbulence", "faults", "sensors"), external=True)


def _unknown_key(cfg, tables, top_keys, external=False):
    """The first table or key of ``cfg`` the compiled loop does not reproduce, as a reason, or ``None``.

    ``tables``: the tables whose every key is checked (the plant's and actuators' are read from the built
    objects for a plant stepped through Python, ``external``, which also takes turn coordination)."""
    who = "the compiled loop" if external else "the batched engine"
    for top, v in cfg.items():
        if top not in top_keys and not _inactive(top, v):
            return f"scenario table [{top}] with {_short(v)} ({who} models no {top})"
    for top in tables:
        for k, v in cfg.get(top, {}).items():
            if k not in KNOWN_KEYS[top] and not _neutral(v):
                return f"key {top}.{k} (not known to {who})"
    ctrl = cfg.get("controller", {})
    pid = ctrl.get("type") == "pid"
    command_keys = KNOWN_KEYS["command"] | ({"coordination"} if external else set())
    for name, ch in cfg.get("channels", {}).items():
        for k, v in ch.items():
            if k not in KNOWN_KEYS["channels"] and not _neutral(v):
                return f"key channels.{name}.{k} (not known to {who})"
        for k, v in ch.get("command", {}).items():
            if k not in command_keys and not _neutral(v):
                return f"key channels.{name}.command.{k} (not known to {who})"
        law = ctrl.get(name, {})
        for k, v in law.items():
            known = KNOWN_KEYS["pid_law" if pid else "smc_law" if ctrl.get("type") == "smc" else "law"]
            if k not in known and not _neutral(v):
                return f"key controller.{name}.{k} (not known to {who})"
    whole = WHOLE_CONTROLLERS.get(ctrl.get("type"))
    own = KNOWN_KEYS["pid"] if pid else KNOWN_KEYS[whole] if whole else ()
    for k, v in ctrl.items():
        if k not in ("type", "identification", "zero_tuning") and k not in own and k not in cfg.get("channels", {}) \
                and not _neutral(v):
            return f"key controller.{k} (not known to {who})"
    return None


def _short(v):
    text = json.dumps(v, default=str)
    return text if len(text) <= 60 else text[:57] + "..."


# ---------------------------------------------------------------- plant matrices
_MODEL_CACHE = {}
_MODEL_LOCK = threading.Lock()


def _load_model(path):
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
    """One controlled channel of a run: signal names, command table and law.

    ``law`` is the SISO MFSMC law's keyword arguments (:func:`~flightmfsmc.controllers.mfsmc.law_kwargs`),
    for the PID baseline ``{"type": "pid", "table": <its channel table>, "model_scale": <factor>}`` (its
    gains follow from each run's own effectiveness, :func:`pid_law`), and for a law over all channels
    ``{"type": "mimo" | "lqr" | "indi" | "smc", "table": <the controller table>}``, one dict shared by
    the run's channels (built on each run's own plant, :func:`whole_controller`).
    """

    name: str
    input: str
    y: str
    ydot: str
    yddot: str | None
    command: dict
    law: dict
    coordination: object = None     # flightmfsmc.coordination.Coordination of the channel's reference, or None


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
    plant : object or None
        A plant the compiled loop steps through Python (:func:`external_spec`: a JSBSim aircraft, any
        plant that is not linear); the matrices are then empty (no state) and unused, its effectiveness
        is its ``input_gain``.
    seed : int or None
        Passed to that plant's ``reset``.
    controller : object or None
        For a plant stepped through Python (:func:`external_spec`): the built SISO MFSMC controller of a
        run with online identification or zero tuning (the loop starts from its reset state and calls
        its ``engage`` when the excitation ends), or the built PID, MIMO MFSMC, LQR, INDI or SMC
        controller, whose constants the loop reads (designed on the plant's own model).
    faults : tuple of dict
        The run's validated ``[[faults]]`` entries (:class:`flightmfsmc.faults.FaultSet`), empty for none.
    sensors : dict
        The run's validated ``[sensors.<signal>]`` tables (:func:`flightmfsmc.sensors.build_suite`, noise
        seeded by ``seed``), empty for none.
    gust : tuple of ndarray or None
        The Dryden turbulence of a linear plant (:class:`flightmfsmc.turbulence.TurbulentLinearPlant`):
        its gust columns ``E`` (n, 2) of the state equation and ``F`` (q, 2) of the outputs (zero rows for
        the two gust outputs, the last two of ``output_names``), and the filters' constants
        (:meth:`flightmfsmc.turbulence.DrydenGust.parameters`), and ``(gust, beta_state, p_state)``: the
        :class:`~flightmfsmc.turbulence.DrydenGust` and the states it enters by, from which an A_step or
        B_step fault's new gust columns are made; the gusts are drawn from the run's ``(seed, "turbulence")``
        Generator.  ``None``: calm air.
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
    plant: object = None
    seed: int | None = None
    controller: object = None
    faults: tuple = ()
    sensors: dict = field(default_factory=dict)
    gust: tuple = None

    def with_B(self, B, D=None):
        """A copy with another continuous input matrix ``B`` (and ``D``; by default :func:`scale_input_matrices`'s
        rule: derivative outputs follow ``B``)."""
        B = np.atleast_2d(np.asarray(B, dtype=float))
        if B.shape != self.B.shape:
            raise ValueError(f"B must have shape {self.B.shape}, got {B.shape}")
        if D is None:
            D = self.D.copy()
            for r, i in enumerate(output_derivative_rows(self.A, self.B, self.C, self.D, self.state_names,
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
            if law.get("type") == "pid":
                shape = ("pid",)
            elif law.get("type") == "mimo":
                t = law["table"]
                shape = ("mimo", t["order"], t["memory"], t["boundary_layer"], t["switching"])
            elif law.get("type") == "lqr":
                # the fed-back states: the design states and the inputs with a lag (the gains' shapes)
                shape = ("lqr", tuple(law["table"]["states"]), tuple(a[0] > 0 for a in self.actuators))
            elif law.get("type") in ("indi", "smc"):
                shape = (law["type"], law["table"].get("coupling"))
            else:
                shape = (law["order"], law["memory"], law["boundary_layer"], law["switching"])
            coord = None if ch.coordination is None else id(ch.coordination)
            chans.append((ch.name, ch.input, ch.y, ch.ydot, ch.yddot) + shape + (_command_shape(ch.command), coord))
        return (self.dt_s, self.t_final_s, self.controller_every, self.transient_s, self.state_names,
                self.input_names, self.output_names, tuple(chans), self.plant is not None, bool(self.faults),
                _sensor_shape(self.sensors), self.gust is not None)


# the sensor keys whose values each run of a batch may have its own (the stages' float parameters)
_SENSOR_VALUES = {"noise_density", "bias", "bias_walk_density", "quantum", "cutoff_hz", "zeta", "lipschitz"}


def _sensor_shape(tables):
    """The sensors' structure, in table order (the order of the stages): sources, rates, delays, filters."""
    return tuple((name, tuple(sorted((k, exact_key(v)) for k, v in t.items() if k not in _SENSOR_VALUES)))
                 for name, t in tables.items())


def _command_shape(cmd):
    """The command table with its per-run amplitude fields blanked (hashable; :func:`exact_key` values, so
    that commands differing in the sign of a zero -- a filter ``gain`` of ``-0.0`` -- are not one batch's)."""
    sigs = []
    for s in cmd["signals"]:
        amp = AMPLITUDE_FIELDS.get(s.get("type"))
        sigs.append(tuple(sorted((k, None if k == amp else exact_key(v)) for k, v in s.items())))
    return tuple(sorted((k, None if k == "magnitude" else exact_key(v)) for k, v in cmd.items()
                        if k != "signals")) + (tuple(sigs),)


def run_spec(cfg, file=None, B_scale=None, controller=None):
    """The :class:`RunSpec` of a resolved scenario configuration.

    Validates what :func:`flightmfsmc.scenario.build` validates for a linear plant and its controller,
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
    controller : object, optional
        The controller :func:`flightmfsmc.scenario.build` made of this configuration (``B_scale`` not
        given), for a law over all channels: used, unstepped, instead of building it again (a single
        run's LQR is then designed once).

    Returns
    -------
    RunSpec

    Raises
    ------
    ScenarioError
        Bad input, or a scenario the batched engine cannot run (:func:`unsupported`).
    """
    from ..scenario import Context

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
    gust = None
    if not _inactive("turbulence", cfg.get("turbulence")):
        # the Dryden gust as scenario.build applies it (its checks and messages): the turbulent plant's gust
        # columns E of the state equation and F of the outputs, the gust outputs appended (C, D rows of zero)
        from ..turbulence import apply as apply_turbulence

        tp = apply_turbulence(LinearPlant(A, B, C, D, dt, model["states"], inputs, outputs,
                                          x0=x0 if x0 is not None else model["x0"]), cfg["turbulence"], dt, file)
        F = np.vstack([np.asarray(tp.aug.D, dtype=float)[:, len(inputs):], np.zeros((len(tp.GUST_OUTPUTS), 2))])
        # (the gust itself and the states it enters by, for an A_step or B_step fault: the gust columns follow
        # the changed model, flightmfsmc.turbulence.TurbulentLinearPlant.set_matrices)
        gust = (np.array(tp.E, dtype=float), F, np.array(tp.gust.parameters(), dtype=float),
                (tp.gust, tp.state_names[tp.ib], tp.state_names[tp.ip]))
        C, D, outputs = tp.C, tp.D, list(tp.output_names)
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
    whole = {"type": WHOLE_CONTROLLERS.get(cfg["controller"]["type"]), "table": cfg["controller"]}
    for name, ch in cfg["channels"].items():
        key = f"channels.{name}"
        if ch["input"] not in inputs:
            raise ScenarioError(file, f"{key}.input", "a plant input: " + ", ".join(inputs), ch["input"])
        if ch["input"] in used:
            raise ScenarioError(file, f"{key}.input", "an input no other channel drives", ch["input"])
        used.add(ch["input"])
        for sig in ("y", "ydot", "yddot"):      # as scenario.build: y and ydot required; yddot "" means none
            if (ch[sig] or sig != "yddot") and ch[sig] not in outputs:
                raise ScenarioError(file, f"{key}.{sig}", "a plant output: " + ", ".join(outputs), ch[sig])
        build_reference(ch["command"], cdt, file, f"{key}.command")  # validation of the filter
        law = cfg["controller"].get(name)
        if cfg["controller"]["type"] == "pid":
            kw = {"type": "pid", "table": law, "model_scale": cfg["controller"]["model_scale"]}
        elif cfg["controller"]["type"] in WHOLE_CONTROLLERS:
            kw = whole      # one law over all channels, the same table on every channel
        else:
            check_layer_start(law["eta"], law["boundary_layer"], law["switching"], file, f"controller.{name}.eta")
            kw = law_kwargs(law)
        chans.append(ChannelSpec(name, ch["input"], ch["y"], ch["ydot"], ch["yddot"] or None, ch["command"], kw))
    meas = outputs + inputs
    if cfg["controller"]["type"] == "pid":
        for ch in chans:        # the single-run order: each law, then the controller's measurement check
            pid_law(ch, np.asarray(D, dtype=float), outputs, inputs, acts, cdt, file)
        for ch in chans:
            if ch.y not in meas:
                raise ScenarioError(file, "controller", f"channel {ch.name!r}: y = {ch.y!r} is not a measurement; "
                                    f"expected one of {meas}")
    for ch in (c for c in chans if "type" not in c.law):       # the SISO MFSMC laws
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
    spec = RunSpec(dt_s=float(dt), t_final_s=float(run["t_final_s"]), controller_every=int(run["controller_every"]),
                   transient_s=float(run["transient_s"]), max_abs_output=float(run["max_abs_output"]),
                   max_abs_command=float(run["max_abs_command"]), state_names=tuple(model["states"]),
                   input_names=tuple(inputs), output_names=tuple(outputs), A=np.array(A, dtype=float),
                   B=np.array(B, dtype=float), C=np.array(C, dtype=float), D=np.array(D, dtype=float),
                   x0=np.array(x0 if x0 is not None else model["x0"], dtype=float), actuators=tuple(acts),
                   channels=tuple(chans), file=Path(file) if file else None, gust=gust)
    if cfg["controller"]["type"] in WHOLE_CONTROLLERS:
        if controller is not None and B_scale is None:
            spec.meta["whole_controller"] = (_whole_key(spec, cdt), spec.channels[0].law["table"], controller)
        whole_controller(spec, cdt)     # the single-run builder's checks and messages
    spec.seed = run["seed"]
    if cfg.get("sensors"):
        # after the controller, as scenario.build: the sensor suite's checks and messages
        spec.sensors = {k: dict(v) for k, v in cfg["sensors"].items()}
        build_suite(spec.sensors, list(spec.output_names) + list(spec.input_names), spec.channels, spec.dt_s,
                    None, file)
    if cfg.get("faults"):
        # then the fault set's checks and messages, on the run's own plant
        spec.faults = tuple(dict(f) for f in cfg["faults"])
        plant = LinearPlant(spec.A, spec.B, spec.C, spec.D, spec.dt_s, spec.state_names, spec.input_names,
                            spec.output_names, x0=spec.x0)
        FaultSet(spec.faults, plant, [Actuator(spec.dt_s, *a) for a in spec.actuators], spec.dt_s, file)
    return spec


def external_spec(cfg, setup, file=None):
    """The :class:`RunSpec` of a built scenario whose plant the compiled loop steps through Python.

    For a scenario :func:`unsupported_external` accepts: the plant, actuators, channels (their command
    tables and turn coordination) and the SISO laws' parameters are those :func:`flightmfsmc.scenario.build`
    made (``setup``), so their validation and messages are the single run's.

    Parameters
    ----------
    cfg : dict
        Resolved scenario.
    setup : flightmfsmc.scenario.Setup
        What :func:`flightmfsmc.scenario.build` made of it.
    file : str or Path, optional
        The scenario file, for messages.

    Returns
    -------
    RunSpec
        With ``plant`` set, no state and empty matrices.

    Raises
    ------
    ScenarioError
        A scenario the compiled loop cannot fly on this plant (:func:`unsupported_external`).
    """
    plant = setup.plant
    why = unsupported_external(cfg, plant, setup.controller)
    if why:
        raise ScenarioError(file, None, "a scenario the compiled loop can fly", why)
    run = cfg["run"]
    outputs, inputs = tuple(plant.output_names), tuple(plant.input_names)
    q, m = len(outputs), len(inputs)
    kind = cfg["controller"]["type"]
    if kind == "mfsmc_siso":
        laws = [dict(params) for params in setup.controller.params]
    elif kind == "pid":         # the built laws' constants (b from the plant's own input gain) are read from them
        laws = [{"type": "pid", "table": cfg["controller"].get(ch.name)} for ch in setup.channels]
    else:
        laws = [{"type": WHOLE_CONTROLLERS[kind], "table": cfg["controller"]}] * len(setup.channels)
    chans = tuple(ChannelSpec(ch.name, ch.input, ch.y, ch.ydot, ch.yddot, cfg["channels"][ch.name]["command"],
                              law, ch.coordination)
                  for ch, law in zip(setup.channels, laws))
    acts = tuple((a.tau_s, a.rate_limit_ps, a.position_limit) for a in setup.actuators)
    return RunSpec(dt_s=float(plant.dt), t_final_s=float(run["t_final_s"]),
                   controller_every=int(run["controller_every"]), transient_s=float(run["transient_s"]),
                   max_abs_output=float(run["max_abs_output"]), max_abs_command=float(run["max_abs_command"]),
                   state_names=(), input_names=inputs, output_names=outputs, A=np.zeros((0, 0)),
                   B=np.zeros((0, m)), C=np.zeros((q, 0)), D=np.zeros((q, m)), x0=np.zeros(0), actuators=acts,
                   channels=chans, file=Path(file) if file else None, plant=plant, seed=run["seed"],
                   controller=setup.controller if kind != "mfsmc_siso"
                   or getattr(setup.controller, "identifier", None) is not None else None,
                   faults=tuple(dict(f) for f in cfg.get("faults") or ()),
                   sensors={k: dict(v) for k, v in (cfg.get("sensors") or {}).items()})


def pid_law(ch, D, output_names, input_names, actuators, cdt, file=None):
    """The PID baseline's law of channel ``ch`` in a run whose direct-feedthrough matrix is ``D``.

    As :func:`flightmfsmc.controllers.pid.from_config` builds it for a linear plant: ``b`` from the
    table, or where it is 0 the plant's own ``D[ydot, input]`` (its ``input_gain``), times
    ``model_scale``; the position limit of the channel's actuator.

    Parameters
    ----------
    ch : ChannelSpec
        A channel whose ``law`` is the PID form.
    D : ndarray
        The run's continuous ``D`` (rows ``output_names``, columns ``input_names``).
    actuators : sequence of (tau_s, rate_limit_ps, position_limit)
    cdt : float
        Controller step (s).

    Returns
    -------
    flightmfsmc.controllers.pid.PidLaw

    Raises
    ------
    ScenarioError
        The law's own refusal (``controller.<channel>``), as in a single run.
    """
    c = ch.law["table"]
    j = list(input_names).index(ch.input)
    b = c["b"] if c["b"] != 0 else float(D[list(output_names).index(ch.ydot), j])
    if not (math.isfinite(b)):
        raise ScenarioError(file, f"controller.{ch.name}.b", "an effectiveness: the plant's input gains are not "
                            "all finite", [[b]])
    return pid_controller.law_from_config(c, ch.law["model_scale"], b, float(actuators[j][2]), cdt, file,
                                          f"controller.{ch.name}")


def whole_controller(spec, cdt):
    """The controller of a run whose law spans every channel -- the coupled-B MIMO MFSMC law, the LQR servo,
    INDI or the model-based SMC (its channels coupled by the model's B) -- built by the single-run builder
    (the module's ``from_config``, with the same checks and messages) on the run's own plant: a
    :class:`~flightmfsmc.plants.linear.LinearPlant` of its matrices and its actuators (the LQR design,
    INDI's B_hat and the SMC's model read them).

    Parameters
    ----------
    spec : RunSpec
        A run whose channels' ``law`` is ``{"type": "mimo" | "lqr" | "indi" | "smc", "table": <controller
        table>}``.
    cdt : float
        Controller step (s).
    """
    law = spec.channels[0].law
    # the last one built is kept in the spec's meta (run_spec validates with it, the engine then reads its
    # arrays: an LQR design costs tens of ms), keyed by what it reads; RunSpec.with_B copies share the meta
    # and replace the entry, so it holds one controller, whatever the number of runs
    key = _whole_key(spec, cdt)
    hit = spec.meta.get("whole_controller")
    if hit is not None and hit[0] == key and hit[1] is law["table"]:
        return hit[2]
    meas = list(spec.output_names) + list(spec.input_names)
    if law["type"] == "mimo":
        ctrl = mfsmc_mimo.from_config(law["table"], spec.channels, meas, cdt, spec.file)
    else:
        plant = LinearPlant(spec.A, spec.B, spec.C, spec.D, spec.dt_s, spec.state_names, spec.input_names,
                            spec.output_names, x0=spec.x0)
        acts = [Actuator(spec.dt_s, *a) for a in spec.actuators]
        module = {"lqr": lqr_controller, "indi": indi_controller, "smc": smc_controller}[law["type"]]
        ctrl = module.from_config(law["table"], spec.channels, meas, cdt, spec.file, plant, acts)
    spec.meta["whole_controller"] = (key, law["table"], ctrl)
    return ctrl


def _whole_key(spec, cdt):
    """What :func:`whole_controller` reads of a run: its table, the controller step and (but for the MIMO
    law, which reads no plant) the plant's matrices and actuators."""
    law = spec.channels[0].law
    return (id(law["table"]), cdt) + (() if law["type"] == "mimo" else (
        spec.A.tobytes(), spec.B.tobytes(), spec.C.tobytes(), spec.D.tobytes(), spec.actuators))
