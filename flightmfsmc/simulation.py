"""The one simulation loop.

Owns :func:`simulate`: a fixed-step loop with an integer step counter that
clocks the plant and actuators every step and the references and controller
every ``controller_every`` steps, checks every output and command for
non-finite values and configured bounds, and logs every signal (units in the
column names) in chunks of :data:`CHUNK_STEPS` controller steps, each handed
as a pandas DataFrame to a sink as soon as it is complete (so a run's memory
does not grow with its length) or joined into one DataFrame.  It also owns
the one definition of the log's columns (:func:`log_columns`).  Sensors and
faults (an :class:`Instrumentation`, given or carried by the plant as its
``instrumentation`` attribute) are a stage of the same loop between
actuators, plant and controller; absent, the stage is a test of ``None``.
It must not know which plant, controller or filter it drives, nor read files.
"""
from __future__ import annotations

import gc
import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from .interrupts import take_interrupt
from .units import unit_suffix


__all__ = ["CHUNK_STEPS", "Channel", "Instrumentation", "RunResult", "code_error", "column_names", "gain_columns",
           "gain_pairs", "log_columns", "not_outputs", "simulate", "stop_reason"]


# controller steps per log chunk: the rows of a chunk (times controller_every) are the most the loop holds
CHUNK_STEPS = 16384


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


def stop_reason(exc, t):
    """``(status, reason, t_stop)`` of a run ended at plant time ``t`` by ``exc``.

    An interrupt (Ctrl-C, or SIGTERM turned into one by the command line) is
    ``"interrupted"``; anything else the loop catches is ``"stopped"``.
    """
    if isinstance(exc, KeyboardInterrupt):
        return "interrupted", f"interrupted by the user (SIGINT or SIGTERM) at t = {t:.4f} s", t
    if code_error(exc):
        return "stopped", (f"{type(exc).__name__}: {exc} at t = {t:.4f} s (raised by the code of the plant or "
                           "controller, not a result of the flight)"), t
    return "stopped", f"{type(exc).__name__}: {exc} at t = {t:.4f} s", t


def code_error(exc):
    """Whether ``exc``, raised during a run, is an error of the code (a broken plant or controller: a
    ``TypeError``, ``KeyError``, ...) rather than of the flight (an ``ArithmeticError`` or ``ValueError`` such as
    a division by a zero ``b_hat``, or an interrupt).  Either stops the run, its log kept; a code error's
    exception is kept on the result (:attr:`RunResult.error`) with its traceback."""
    return not isinstance(exc, (ArithmeticError, ValueError, KeyboardInterrupt))


def not_outputs(y, q, plant, method):
    """The TypeError of a plant whose ``method`` returned ``y``, which is not its ``q`` outputs as numbers."""
    return TypeError(f"{type(plant).__name__}.{method} returned {type(y).__name__} {str(y)[:60]}, expected its "
                     f"{q} outputs")


def _coordinated(channels):
    """``(index, coordination)`` of the channels whose reference is coordinated online.

    Their sampled references are written in place as the terms are added
    (:func:`_reference_now`): :meth:`flightmfsmc.commands.Reference.chunks`
    yields writable lists, one per chunk.
    """
    return [(i, ch.coordination) for i, ch in enumerate(channels) if getattr(ch, "coordination", None) is not None]


def _reference_now(refs_at, j, coord, per_ref, meas):
    """The references of controller step ``j`` of the chunk, with the coordination terms of ``meas`` added
    (and logged)."""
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

    log: pd.DataFrame | None     # None when the chunks went to a sink
    status: str                  # "ok", "stopped" or "interrupted"
    reason: str | None
    t_stop_s: float
    meta: dict = field(default_factory=dict)
    error: BaseException | None = None   # what the plant's or controller's code raised (code_error), if anything


def log_columns(plant, controller, channels, instrumentation=None):
    """The columns of a run's log, in order: the one definition, which the loop's chunks follow.

    Parameters
    ----------
    plant, controller, channels, instrumentation
        As for :func:`simulate` (``instrumentation``: the one the run uses).

    Returns
    -------
    list of str
        :func:`column_names` of the run's plant, controller and instrumentation.
    """
    inst = instrumentation
    measured = inst.sensors.measured_names if inst is not None and inst.sensors is not None else ()
    faults = inst is not None and inst.faults is not None
    return column_names(plant.output_names, plant.input_names, channels, controller.diagnostic_names,
                        measured, faults)


def column_names(output_names, input_names, channels, diagnostic_names, measured_names=(), faults=False):
    """The log's columns from the names they are made of (:func:`log_columns`; the compiled loop's frames).

    Parameters
    ----------
    output_names, input_names : sequence of str
        The plant's outputs and inputs.
    channels : sequence of Channel
    diagnostic_names : sequence of str
        The controller's diagnostics, in its order.
    measured_names : sequence of str
        With sensors: the measured signals.
    faults : bool
        With faults: the ``<input>_plant`` columns.

    Returns
    -------
    list of str
        ``t_s``, ``k``, the outputs and applied inputs, the commands ``<input>_cmd``, the
        ``<signal>_meas`` columns, the ``<input>_plant`` columns, the references
        (``y_ref``, ``ydot_ref`` and, for a second-order channel, ``yddot_ref``), the true gains
        (:func:`gain_columns`) and the diagnostics.
    """
    cols = ["t_s", "k"] + list(output_names) + list(input_names)
    cols += [f"{name}_cmd" for name in input_names]
    cols += [f"{n}_meas" for n in measured_names]
    if faults:
        cols += [f"{n}_plant" for n in input_names]
    for ch in channels:
        cols += [f"{ch.y}_ref", f"{ch.ydot}_ref"] + ([f"{ch.yddot}_ref"] if ch.yddot else [])
    cols += gain_columns(channels)
    return cols + list(diagnostic_names)


def gain_pairs(channels):
    """The ``(derivative, input)`` pairs of the true-gain columns (:func:`gain_columns`), in their order:
    per channel its ``yddot`` (or ``ydot``) and input; with more than one channel then every derivative
    by every input, row-major (the whole matrix, for the B_hat figures)."""
    derivs = [ch.yddot or ch.ydot for ch in channels]
    pairs = [(o, ch.input) for o, ch in zip(derivs, channels)]
    if len(channels) > 1:
        pairs += [(o, ch.input) for o in derivs for ch in channels]
    return pairs


def gain_columns(channels):
    """The names of the true-gain columns of :func:`gain_pairs`: per channel
    ``<name>_b_true_<unit of the derivative>_per_<unit of the input>``, then ``B_true_<derivative>_by_<input>``."""
    pairs = gain_pairs(channels)
    cols = [f"{ch.name}_b_true_{unit_suffix(o)}_per_{unit_suffix(i)}" for ch, (o, i) in zip(channels, pairs)]
    return cols + [f"B_true_{o}_by_{i}" for o, i in pairs[len(channels):]]


class _SinkError(Exception):
    """An exception of the sink, carried past the loop's own stop rules (a full disk is not a diverged run)."""


def simulate(plant, actuators, controller, channels, t_final_s, controller_every=1,
             max_abs_output=math.inf, max_abs_command=math.inf, seed=None, instrumentation=None, sink=None):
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
    sink : callable, optional
        Called with each chunk of the log (a DataFrame of the columns of
        :func:`log_columns`, at most ``CHUNK_STEPS * controller_every`` rows)
        as soon as it is complete, at least once (a run that logged no row
        gives one empty chunk); the result's ``log`` is then ``None``.
        Default: the chunks are joined into the result's ``log``.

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

    Notes
    -----
    Per plant step ``k``: the controller (every ``controller_every`` steps) sees
    the measured vector; faults starting at ``k`` fire; the actuators advance;
    the fault path gives the plant its input and the position sensors their
    reading; the plant advances; the sensors measure the new true vector.
    """
    inst = instrumentation if instrumentation is not None else getattr(plant, "instrumentation", None)
    if inst is not None and inst.sensors is None and inst.faults is None:
        inst = None
    sensors = inst.sensors if inst is not None else None
    faults = inst.faults if inst is not None else None
    dt = plant.dt
    if not (isinstance(controller_every, int) and controller_every >= 1):
        raise ValueError(f"controller_every must be an integer >= 1, got {controller_every!r}")
    n_in = len(plant.input_names)
    if len(actuators) != n_in:
        raise ValueError(f"need one actuator per plant input {list(plant.input_names)}, got {len(actuators)}")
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
    d = [a.d for a in actuators]
    y = _outputs_list(y, len(plant.output_names), plant, "reset")
    true = y + d
    meas = sensors.measure(true) if sensors is not None else true
    u = [0.0] * n_in
    gains = gain_pairs(channels)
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
    # references do not depend on the plant: sampled a chunk of controller steps at a time
    ref_chunks = [ch.reference.chunks(n_ctrl, every * dt, CHUNK_STEPS) for ch in channels]
    columns = log_columns(plant, controller, channels, inst)
    identity = in_idx == list(range(n_in))
    pick = sensors.picked if sensors is not None else None
    next_fault = faults.next_step() if faults is not None else None
    d_plant = d
    chunks = []
    emit = sink if sink is not None else chunks.append

    # one list per step and per group: appending a reference is cheaper than copying the values
    groups = [[], [], [], []] + ([[]] if pick is not None else []) + ([[]] if faults is not None else [])
    log_meas, log_u, log_gain, log_diag = groups[:4]
    log_sens = groups[4] if pick is not None else None
    log_plant = groups[-1] if faults is not None else None

    def next_refs():
        per_ref = [next(c) for c in ref_chunks]
        return per_ref, (list(zip(*per_ref)) if per_ref else [()] * CHUNK_STEPS)

    def flush(k0, per_ref):
        """Hand rows ``k0 ..`` to the sink; return the first row of the next chunk."""
        try:
            n = min(map(len, groups))   # every logged row is complete
            for g in groups:
                del g[n:]
            frame = _chunk_frame(columns, dt, every, k0, channels, per_ref, groups)
            for g in groups:
                g.clear()
            emit(frame)
        except Exception as exc:
            raise _SinkError(exc) from exc
        return k0 + n

    k0 = 0
    per_ref, refs_at = next_refs()
    coord = _coordinated(channels)
    chunk_rows = CHUNK_STEPS * every
    k_flush = chunk_rows
    status, reason, t_stop = "ok", None, n_steps * dt
    error = None
    n_cmd, q_out = len(channels), len(plant.output_names)
    diag = []
    k = 0
    # the log keeps one small list per step; the cyclic garbage collector would traverse them all
    # again and again (about 30 % of the loop's time), and the loop creates no reference cycles
    gc_was_enabled = gc.isenabled()
    gc.disable()
    try:
        try:
            for k in range(n_steps + 1):
                if not k & 1023 and take_interrupt():     # a deferred Ctrl-C / SIGTERM, polled every 1024 steps
                    raise KeyboardInterrupt
                if k == k_flush:
                    k0 = flush(k0, per_ref)
                    per_ref, refs_at = next_refs()
                    k_flush += chunk_rows
                if k % every == 0:
                    uc = controller.update(meas, _reference_now(refs_at, (k - k0) // every, coord, per_ref, meas))
                    if len(uc) != n_cmd:
                        raise TypeError(f"{type(controller).__name__}.update returned {len(uc)} commands, expected "
                                        f"{n_cmd} (one per channel)")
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
                if type(y) is not list or len(y) != q_out:
                    y = _outputs_list(y, q_out, plant, "step")
                true = y + d
                meas = sensors.measure(true) if sensors is not None else true
        except _SinkError:
            raise
        except Exception as exc:  # e.g. a division by a b_hat at zero; or a broken plant or controller
            # rows are appended together, so every logged row is complete: a controller that raised at
            # step k left no row k; a plant that raised while advancing from k kept row k (flush trims)
            status, reason, t_stop = stop_reason(exc, k * dt)
            if code_error(exc):
                error = exc
        except KeyboardInterrupt as exc:
            status, reason, t_stop = stop_reason(exc, k * dt)
        flush(k0, per_ref)
    except _SinkError as exc:
        raise exc.__cause__ from None
    finally:
        if gc_was_enabled:
            gc.enable()

    log = None
    if sink is None:
        log = chunks[0] if len(chunks) == 1 else pd.concat(chunks, ignore_index=True)
    meta = {}
    if faults is not None:
        meta["faults_fired"] = [(int(kf), t) for kf, t in faults.fired]
    return RunResult(log=log, status=status, reason=reason, t_stop_s=t_stop, meta=meta, error=error)


def _outputs_list(y, q, plant, method):
    """``y``, what the plant's ``method`` returned, as the list of its ``q`` outputs (from a list, tuple or array of
    them), or the TypeError of :func:`not_outputs` for anything else (a wrong count, not a sequence)."""
    try:
        y = list(y)
    except TypeError:
        raise not_outputs(y, q, plant, method) from None
    if len(y) != q:
        raise not_outputs(y, q, plant, method)
    return y


def _chunk_frame(columns, dt, every, k0, channels, per_ref, groups):
    """One chunk of the log: rows ``k0 ..`` from the per-step lists of ``groups``, in the order of ``columns``.

    ``per_ref`` holds the chunk's reference samples (controller steps from ``k0 // every`` on).
    """
    n = len(groups[0])
    kk = np.arange(k0, k0 + n, dtype=np.int64)
    if n == 0:
        frame = pd.DataFrame(np.zeros((0, len(columns))), columns=columns)
        frame["k"] = kk
        return frame
    blocks = [(kk * dt)[:, None], kk[:, None].astype(float)]
    meas, u, gain, diag = groups[:4]
    extra = groups[4:]
    for rows in [meas, u] + list(extra):
        blocks.append(np.array(rows, dtype=float).reshape(n, -1))
    held = kk // every - k0 // every
    for ch, samples in zip(channels, per_ref):
        traj = np.array(samples, dtype=float).reshape(-1, 3)[held]
        blocks.append(traj if ch.yddot else traj[:, :2])
    for rows in (gain, diag):
        blocks.append(np.array(rows, dtype=float).reshape(n, -1))
    data = np.concatenate(blocks, axis=1)
    if data.shape[1] != len(columns):
        raise ValueError(f"the log chunk has {data.shape[1]} columns, log_columns names {len(columns)}")
    frame = pd.DataFrame(data, columns=columns)
    frame["k"] = kk
    return frame
