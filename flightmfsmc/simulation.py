"""The one simulation loop.

Owns :func:`simulate`: a fixed-step loop with an integer step counter that
clocks the plant and actuators every step and the references and controller
every ``controller_every`` steps, checks every output and command for
non-finite values and configured bounds, and logs every signal (units in the
column names) to a pandas DataFrame.  With sensors or faults (an
:class:`Instrumentation`, given or carried by the plant as its
``instrumentation`` attribute) a second loop variant, chosen once at set-up,
puts the fault path between actuators and plant and the sensor chain between
plant and controller; without them the loop is the plain one and pays nothing.
It must not know which plant, controller or filter it drives, nor read files.
"""
from __future__ import annotations

import gc
import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from .interrupts import take_interrupt


__all__ = ["Channel", "Instrumentation", "RunResult", "simulate"]


def _unit(name):
    return name.split("_", 1)[1] if "_" in name else "nd"


def _first_bad(in_names, u, bound_u, out_names, y, bound_y):
    """The first command or output that is not finite or out of its bound, or ``None``."""
    for names, values, bound in ((in_names, u, bound_u), (out_names, y, bound_y)):
        for name, v in zip(names, values):
            if not abs(v) <= bound:
                return (f"{name}_cmd" if values is u else name), v, bound
    return None  # the sum exceeded a bound but no single value does


@dataclass
class Channel:
    """A controlled channel: its name, reference and the plant input it drives.

    Attributes
    ----------
    name : str
    reference : flightmfsmc.commands.Reference
    input : str
        Plant input name.
    y, ydot, yddot : str or None
        Measured signals of the channel (for logging the references and the true gain).
    """

    name: str
    reference: object
    input: str
    y: str
    ydot: str
    yddot: str | None = None
    coordination: object = None  # flightmfsmc.coordination.Coordination added to the reference online, or None
    magnitude: float = 0.0       # command magnitude (for gains that scale with it and for max_error_pct)


def _stop_reason(exc, t):
    """``(status, reason, t_stop)`` of a run ended at plant time ``t`` by ``exc``.

    An interrupt (Ctrl-C, or SIGTERM turned into one by the command line) is
    ``"interrupted"``; anything else the loop catches is ``"stopped"``.
    """
    if isinstance(exc, KeyboardInterrupt):
        return "interrupted", f"interrupted by the user (SIGINT or SIGTERM) at t = {t:.4f} s", t
    return "stopped", f"{type(exc).__name__}: {exc} at t = {t:.4f} s", t


def _coordinated(channels, per_ref):
    """The channels whose reference is coordinated online; their sampled references become writable lists."""
    coord = [(i, ch.coordination) for i, ch in enumerate(channels) if getattr(ch, "coordination", None) is not None]
    for i, _ in coord:
        per_ref[i] = [tuple(r) for r in per_ref[i]]
    return coord


def _reference_now(refs_at, j, coord, per_ref, meas):
    """The references of controller step ``j``, with the coordination terms of ``meas`` added (and logged)."""
    rk = refs_at[j]
    if not coord:
        return rk
    rk = list(rk)
    for i, c in coord:
        a, b = c.term(meas)
        y0, y1, y2 = rk[i]
        rk[i] = per_ref[i][j] = (y0 + a, y1 + b, y2)
    return rk


@dataclass
class Instrumentation:
    """What lies between plant and controller besides the actuators.

    Attributes
    ----------
    sensors : flightmfsmc.sensors.SensorSuite or None
        Maps the true measurement vector to the measured one every plant step.
    faults : flightmfsmc.faults.FaultSet or None
        Changes what the plant receives (and what the position sensors read) from given steps on.
    """

    sensors: object = None
    faults: object = None


@dataclass
class RunResult:
    """What :func:`simulate` returns."""

    log: pd.DataFrame
    status: str                  # "ok", "stopped" or "interrupted"
    reason: str | None
    t_stop_s: float
    meta: dict = field(default_factory=dict)


def simulate(plant, actuators, controller, channels, t_final_s, controller_every=1,
             max_abs_output=math.inf, max_abs_command=math.inf, seed=None, instrumentation=None):
    """Run one closed-loop simulation.

    Parameters
    ----------
    plant : flightmfsmc.protocols.Plant
    actuators : sequence of flightmfsmc.actuators.Actuator
        One per plant input, clocked at ``plant.dt``.
    controller : flightmfsmc.protocols.Controller
        Sees ``plant.output_names + input_names`` (applied positions) as measurements.
    channels : sequence of Channel
        In the controller's channel order.
    t_final_s : float
        Final time (s); the log holds ``round(t_final_s/dt) + 1`` rows when the run completes.
    controller_every : int
        Controller step in plant steps (controller dt = ``controller_every * plant.dt``).
    max_abs_output, max_abs_command : float
        The run stops when any plant output or command leaves ``[-bound, bound]``
        or is not finite.
    seed : int or None
        Passed to every ``reset`` (sensors included).
    instrumentation : Instrumentation, optional
        Sensors and faults; default: the plant's ``instrumentation`` attribute if it has one.

    Returns
    -------
    RunResult
        ``log`` has column ``t_s``, the step counter ``k``, every measurement, every
        command (``<input>_cmd``), the references (``<y>_ref``, ``<ydot>_ref``, and
        ``<yddot>_ref`` where the channel has one), the true gain of each channel
        (``<channel>_b_true_...``) and the controller diagnostics.  The measurement
        columns hold the true values; with sensors, what the controller measured is in
        ``<signal>_meas`` for every signal the sensors change; with faults, what the
        plant received is in ``<input>_plant``.
    """
    inst = instrumentation if instrumentation is not None else getattr(plant, "instrumentation", None)
    if inst is not None and (inst.sensors is not None or inst.faults is not None):
        return _simulate_instrumented(plant, actuators, controller, channels, t_final_s, controller_every,
                                      max_abs_output, max_abs_command, seed, inst)
    dt = plant.dt
    if not (isinstance(controller_every, int) and controller_every >= 1):
        raise ValueError(f"controller_every must be an integer >= 1, got {controller_every!r}")
    n_in = len(plant.input_names)
    if len(actuators) != n_in:
        raise ValueError(f"need one actuator per plant input {list(plant.input_names)}, got {len(actuators)}")
    in_idx = [plant.input_names.index(ch.input) for ch in channels]
    n_steps = int(round(t_final_s / dt))

    y = plant.reset(seed)
    for a in actuators:
        a.reset()
    controller.reset(seed)
    refs = [ch.reference for ch in channels]
    d = [a.d for a in actuators]
    y = list(y)
    meas = y + d
    u = [0.0] * n_in
    derivs = [ch.yddot or ch.ydot for ch in channels]
    gains = [(o, ch.input) for o, ch in zip(derivs, channels)]
    if len(channels) > 1:  # the whole matrix, for the B_hat figures
        gains += [(o, ch.input) for o in derivs for ch in channels]
    varying_gain = getattr(plant, "gains_time_varying", True)
    b_true = [plant.input_gain(o, i, 0.0) for o, i in gains]

    out_names = list(plant.output_names)
    # references do not depend on the plant: sample them once, at every controller step
    every = controller_every
    n_ctrl = n_steps // every + 1
    per_ref = [ref.trajectory(n_ctrl, every * dt) for ref in refs]
    refs_at = list(zip(*per_ref)) if refs else [()] * n_ctrl
    coord = _coordinated(channels, per_ref)
    identity = in_idx == list(range(n_in))
    # one list per step and per group: appending a reference is cheaper than copying the values
    log_meas, log_u, log_gain, log_diag = [], [], [], []
    status, reason, t_stop = "ok", None, n_steps * dt
    diag = []
    k = 0
    # the log keeps one small list per step; the cyclic garbage collector would traverse them all
    # again and again (about 30 % of the loop's time), and the loop creates no reference cycles
    gc_was_enabled = gc.isenabled()
    gc.disable()
    try:
        for k in range(n_steps + 1):
            if not k & 1023 and take_interrupt():     # a deferred Ctrl-C / SIGTERM, polled every 1024 steps
                raise KeyboardInterrupt
            if k % every == 0:
                uc = controller.update(meas, _reference_now(refs_at, k // every, coord, per_ref, meas))
                if identity:
                    u = uc if type(uc) is list else list(uc)
                else:
                    u = list(u)
                    for j, v in zip(in_idx, uc):
                        u[j] = v
                diag = controller.diagnostics()
                if varying_gain:
                    b_true = [plant.input_gain(o, i, k * dt) for o, i in gains]
            log_meas.append(meas)
            log_u.append(u)
            log_gain.append(b_true)
            log_diag.append(diag)
            # fast path: the sum of |v| is finite and within the bound iff no term breaks it
            if not (sum(map(abs, u)) <= max_abs_command and sum(map(abs, y)) <= max_abs_output):
                bad = _first_bad(plant.input_names, u, max_abs_command, out_names, y, max_abs_output)
                if bad is not None:
                    name, v, bound = bad
                    what = "is not finite" if not math.isfinite(v) else f"left the bound |{name}| <= {bound:g}"
                    status, reason, t_stop = "stopped", f"{name} = {v:.6g} {what} at t = {k * dt:.4f} s", k * dt
                    break
            if k == n_steps:
                break
            d = [a.step(v) for a, v in zip(actuators, u)]
            y = plant.step(d)
            meas = y + d
    except (ArithmeticError, ValueError, KeyboardInterrupt) as exc:  # e.g. a division by a b_hat that reached zero
        t = k * dt
        status, reason, t_stop = _stop_reason(exc, t)
        # rows are appended together, so every logged row is complete: a controller that raised at
        # step k left no row k; a plant that raised while advancing from k kept row k
        n_ok = min(map(len, (log_meas, log_u, log_gain, log_diag)))
        del log_meas[n_ok:], log_u[n_ok:], log_gain[n_ok:], log_diag[n_ok:]
    finally:
        if gc_was_enabled:
            gc.enable()

    log = _log_frame(plant, controller, channels, dt, every, per_ref, derivs, log_meas, log_u, log_gain, log_diag)
    return RunResult(log=log, status=status, reason=reason, t_stop_s=t_stop)


def _log_frame(plant, controller, channels, dt, every, per_ref, derivs, log_meas, log_u, log_gain, log_diag,
               extra=()):
    """The log DataFrame from the per-step lists (``extra``: more ``(names, rows)`` groups)."""
    n = len(log_meas)
    kk = np.arange(n, dtype=np.int64)
    cols = {"t_s": kk * dt, "k": kk}
    groups = [(list(plant.output_names) + list(plant.input_names), log_meas),
              ([f"{name}_cmd" for name in plant.input_names], log_u)] + list(extra)
    for names, rows in groups:
        data = np.array(rows, dtype=float).reshape(n, len(names))
        cols.update({c: data[:, i] for i, c in enumerate(names)})
    held = kk // every
    for ch, samples in zip(channels, per_ref):
        traj = np.array(samples, dtype=float).reshape(-1, 3)[held]
        cols[f"{ch.y}_ref"] = traj[:, 0]
        cols[f"{ch.ydot}_ref"] = traj[:, 1]
        if ch.yddot:
            cols[f"{ch.yddot}_ref"] = traj[:, 2]
    gain_cols = [f"{ch.name}_b_true_{_unit(ch.yddot or ch.ydot)}_per_{_unit(ch.input)}" for ch in channels]
    if len(channels) > 1:
        gain_cols += [f"B_true_{o}_by_{ch.input}" for o in derivs for ch in channels]
    for names, rows in ((gain_cols, log_gain), (list(controller.diagnostic_names), log_diag)):
        data = np.array(rows, dtype=float).reshape(n, len(names))
        cols.update({c: data[:, i] for i, c in enumerate(names)})
    return pd.DataFrame(cols)


def _simulate_instrumented(plant, actuators, controller, channels, t_final_s, controller_every, max_abs_output,
                           max_abs_command, seed, inst):
    """:func:`simulate` with faults in the input path and sensors in the measurement path.

    Per plant step ``k``: the controller (every ``controller_every`` steps) sees
    the measured vector; faults starting at ``k`` fire; the actuators advance;
    the fault path gives the plant its input and the position sensors their
    reading; the plant advances; the sensors measure the new true vector.
    """
    dt = plant.dt
    if not (isinstance(controller_every, int) and controller_every >= 1):
        raise ValueError(f"controller_every must be an integer >= 1, got {controller_every!r}")
    n_in = len(plant.input_names)
    if len(actuators) != n_in:
        raise ValueError(f"need one actuator per plant input {list(plant.input_names)}, got {len(actuators)}")
    sensors, faults = inst.sensors, inst.faults
    in_idx = [plant.input_names.index(ch.input) for ch in channels]
    n_steps = int(round(t_final_s / dt))

    if faults is not None:
        faults.reset()        # restores a faulted plant's matrices before its reset computes y(0)
    y = plant.reset(seed)
    for a in actuators:
        a.reset()
    if sensors is not None:
        sensors.reset(seed)
    controller.reset(seed)
    refs = [ch.reference for ch in channels]
    d = [a.d for a in actuators]
    y = list(y)
    true = y + d
    meas = sensors.measure(true) if sensors is not None else true
    u = [0.0] * n_in
    derivs = [ch.yddot or ch.ydot for ch in channels]
    gains = [(o, ch.input) for o, ch in zip(derivs, channels)]
    if len(channels) > 1:
        gains += [(o, ch.input) for o in derivs for ch in channels]
    varying_gain = getattr(plant, "gains_time_varying", True)

    def true_gains(t):
        # the plant's gain times what an input fault leaves of the input (0 for a stuck surface)
        if faults is None:
            return [plant.input_gain(o, i, t) for o, i in gains]
        return [plant.input_gain(o, i, t) * faults.input_factor(i) for o, i in gains]

    b_true = true_gains(0.0)
    out_names = list(plant.output_names)
    every = controller_every
    n_ctrl = n_steps // every + 1
    per_ref = [ref.trajectory(n_ctrl, every * dt) for ref in refs]
    refs_at = list(zip(*per_ref)) if refs else [()] * n_ctrl
    coord = _coordinated(channels, per_ref)
    identity = in_idx == list(range(n_in))
    log_meas, log_u, log_gain, log_diag, log_sens, log_plant = [], [], [], [], [], []
    pick = sensors.picked if sensors is not None else None
    next_fault = faults.next_step() if faults is not None else None
    d_plant = d
    status, reason, t_stop = "ok", None, n_steps * dt
    diag = []
    k = 0
    gc_was_enabled = gc.isenabled()
    gc.disable()
    try:
        for k in range(n_steps + 1):
            if not k & 1023 and take_interrupt():     # a deferred Ctrl-C / SIGTERM, polled every 1024 steps
                raise KeyboardInterrupt
            if k % every == 0:
                uc = controller.update(meas, _reference_now(refs_at, k // every, coord, per_ref, meas))
                if identity:
                    u = uc if type(uc) is list else list(uc)
                else:
                    u = list(u)
                    for j, v in zip(in_idx, uc):
                        u[j] = v
                diag = controller.diagnostics()
                if varying_gain:
                    b_true = true_gains(k * dt)
            log_meas.append(true)
            log_u.append(u)
            log_gain.append(b_true)
            log_diag.append(diag)
            if pick is not None:
                log_sens.append(pick(meas))
            if faults is not None:
                log_plant.append(d_plant)
            if not (sum(map(abs, u)) <= max_abs_command and sum(map(abs, y)) <= max_abs_output):
                bad = _first_bad(plant.input_names, u, max_abs_command, out_names, y, max_abs_output)
                if bad is not None:
                    name, v, bound = bad
                    what = "is not finite" if not math.isfinite(v) else f"left the bound |{name}| <= {bound:g}"
                    status, reason, t_stop = "stopped", f"{name} = {v:.6g} {what} at t = {k * dt:.4f} s", k * dt
                    break
            if k == n_steps:
                break
            if k == next_fault:
                faults.fire(k)
                b_true = true_gains(k * dt)   # matrix faults change the plant, input faults its inputs
                next_fault = faults.next_step()
            d = [a.step(v) for a, v in zip(actuators, u)]
            if faults is not None:
                d_plant, d = faults.transform(d)
            else:
                d_plant = d
            y = plant.step(d_plant)
            true = y + d
            meas = sensors.measure(true) if sensors is not None else true
    except (ArithmeticError, ValueError, KeyboardInterrupt) as exc:
        t = k * dt
        status, reason, t_stop = _stop_reason(exc, t)
        groups = [log_meas, log_u, log_gain, log_diag] + ([log_sens] if pick is not None else []) \
            + ([log_plant] if faults is not None else [])
        n_ok = min(map(len, groups))
        for g in groups:
            del g[n_ok:]
    finally:
        if gc_was_enabled:
            gc.enable()

    extra = []
    if sensors is not None:
        extra.append(([f"{n}_meas" for n in sensors.measured_names], log_sens))
    if faults is not None:
        extra.append(([f"{n}_plant" for n in plant.input_names], log_plant))
    log = _log_frame(plant, controller, channels, dt, every, per_ref, derivs, log_meas, log_u, log_gain, log_diag,
                     extra)
    meta = {}
    if faults is not None:
        meta["faults_fired"] = [(int(kf), t) for kf, t in faults.fired]
    return RunResult(log=log, status=status, reason=reason, t_stop_s=t_stop, meta=meta)
