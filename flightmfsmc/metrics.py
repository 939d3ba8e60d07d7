"""Run metrics computed from a run's log.

Owns the per-channel numbers of ``summary.json``: tracking errors, control
effort, noise-driven control activity (RMS of the command rate), whether the
actuator's rate and position limits acted, the chattering index, the share of samples meeting the sliding
condition, the boundary-layer range, b_hat against the true b, and the step
response figures.  It reads only the log's columns (by the naming convention
of :mod:`flightmfsmc.simulation`) and must not run anything.
"""
from __future__ import annotations

import math

import numpy as np

from .verdict import verdict

__all__ = ["CHATTER_CUTOFF_HZ", "EMPTY_LOG_METRICS", "lowpass_first_order", "total_variation", "chatter_index",
           "step_figures", "LIMIT_RTOL", "limit_activity", "channel_metrics", "single_step", "summarize"]


CHATTER_CUTOFF_HZ = 5.0
# the channel metrics of a run that logged no row (a law that divided by zero at k = 0): all None
EMPTY_LOG_METRICS = ("max_error_pct", "max_abs_error", "rms_error", "max_abs_u", "max_abs_u_rate",
                     "total_variation_u", "chatter_index", "chatter_index_after_transient", "rms_u_rate",
                     "max_abs_u_rate_after_transient", "b_true_final")


def lowpass_first_order(u, dt, cutoff_hz=CHATTER_CUTOFF_HZ):
    """First-order low-pass ``y[k] = a y[k-1] + (1-a) u[k]``, ``y[0] = u[0]``, ``a = exp(-2 pi f dt)``.

    With ``0 < a < 1`` each output is a convex combination of the previous
    output and the new input, so the total variation never grows.
    """
    u = np.asarray(u, dtype=float)
    if u.size == 0:
        return u
    from scipy.signal import lfilter

    a = math.exp(-2.0 * math.pi * cutoff_hz * dt)
    y, _ = lfilter([1.0 - a], [1.0, -a], u, zi=[a * u[0]])
    return y


def total_variation(u):
    """Sum of ``|u[k+1] - u[k]|``."""
    u = np.asarray(u, dtype=float)
    return float(np.sum(np.abs(np.diff(u)))) if u.size > 1 else 0.0


def chatter_index(u, dt, cutoff_hz=CHATTER_CUTOFF_HZ):
    """Total variation of ``u`` over that of ``u`` low-passed at ``cutoff_hz``.

    1 for a signal the low-pass does not smooth; large when ``u`` switches
    faster than the cut-off.  ``nan`` for a constant signal.
    """
    tv_lp = total_variation(lowpass_first_order(u, dt, cutoff_hz))
    tv = total_variation(u)
    if tv_lp == 0.0:
        return 1.0 if tv == 0.0 else math.inf
    return tv / tv_lp


def _f(x):
    x = float(x)
    return x if math.isfinite(x) else None


def _col(log, prefix):
    for c in log.columns:
        if c.startswith(prefix):
            return c
    return None


def step_figures(t, y, y_final, t_start=0.0):
    """Overshoot (%), 10-90 % rise time (s) and 2 % settling time (s) of a step response.

    Computed with ``control.step_info`` on the samples from ``t_start`` on,
    with the final value of the command as the target.
    """
    import control

    none = {"overshoot_pct": None, "rise_time_s": None, "settling_time_s": None}
    m = (t >= t_start) & np.isfinite(y)
    yy = np.asarray(y[m])
    # step_info needs the response to reach 90 % of the target
    if m.sum() < 3 or y_final == 0 or not np.any(yy / y_final >= 0.9):
        return none
    info = control.step_info(yy, T=np.asarray(t[m]) - t[m][0], yfinal=y_final)
    return {"overshoot_pct": _f(info["Overshoot"]), "rise_time_s": _f(info["RiseTime"]),
            "settling_time_s": _f(info["SettlingTime"])}


LIMIT_RTOL = 1e-9


def limit_activity(t, d, dt, rate_limit_ps, position_limit, changes=(), t_from=0.0):
    """Shares of the samples at which an actuator's rate and position limits acted.

    Parameters
    ----------
    t : ndarray
        Log times (s).
    d : ndarray
        Applied actuator position (input unit), one per log row (row ``k``:
        the position held over the step ending at ``t_k``).
    dt : float
        Log step (s).
    rate_limit_ps, position_limit : float
        Limits at ``t = 0`` (``inf`` for none).
    changes : sequence of (t_s, kind, value)
        Limit changes (``kind`` ``"rate_limit"`` or ``"position_limit"``) from
        faults; a change at ``t_s`` holds for the rows after ``t_s``.
    t_from : float
        Only rows at ``t >= t_from`` count (s).

    Returns
    -------
    (rate_pct, position_pct) : tuple of float or None
        Percent of the counted steps at which ``|d[k] - d[k-1]| >= rate dt (1 - 1e-9)``
        and at which ``|d[k]| >= limit (1 - 1e-9)``; ``None`` for a limit that is
        infinite throughout.
    """
    n = d.size
    rate = np.full(n, float(rate_limit_ps))
    pos = np.full(n, float(position_limit))
    for t_s, kind, value in sorted(changes):
        k_f = int(round(t_s / dt))
        (rate if kind == "rate_limit" else pos)[k_f + 1:] = value
    m = t >= t_from - 1e-12
    out = []
    if np.all(np.isinf(rate)):
        out.append(None)
    else:
        step = np.abs(np.diff(d))
        hit = step >= rate[1:] * dt * (1.0 - LIMIT_RTOL)
        mm = m[1:]
        out.append(_f(100.0 * hit[mm].mean()) if mm.any() else None)
    if np.all(np.isinf(pos)):
        out.append(None)
    else:
        hit = np.abs(d) >= pos * (1.0 - LIMIT_RTOL)
        out.append(_f(100.0 * hit[m].mean()) if m.any() else None)
    return tuple(out)


def channel_metrics(log, ch, magnitude, transient_s, dt, step=None, every=1, limits=None):
    """Metrics of one channel.

    Parameters
    ----------
    log : pandas.DataFrame
    ch : flightmfsmc.simulation.Channel
    magnitude : float
        Command magnitude for ``max_error_pct``.
    transient_s : float
        Initial window left out of ``max_error_pct`` (s).
    dt : float
        Log step (s).
    step : tuple (t_start_s, final value), optional
        When the command is a single held step, for overshoot, rise and settling time.
    every : int
        Controller step in log steps (the command changes only then).
    limits : dict, optional
        ``rate_limit_ps``, ``position_limit`` and ``changes`` of the channel's
        actuator (:func:`limit_activity`), for ``within_limits``.

    Notes
    -----
    ``rms_u_rate`` is the RMS of ``(u[j+1] - u[j]) / (every dt)`` over the
    controller steps after the transient window (input unit per s): the
    control activity that noise drives; ``max_abs_u_rate_after_transient`` its
    largest magnitude (the surface rate the commands ask for).  ``within_limits`` is ``True`` when
    neither the rate nor the position limit of the channel's actuator acted
    after the transient window (``within_limits_whole_run`` counts the whole
    run), ``None`` when it has no finite limit; ``rate_limited_pct`` and
    ``position_limited_pct`` are the shares of those samples at a limit.
    """
    t = log["t_s"].to_numpy()
    if t.size == 0:      # a run stopped (or interrupted) before its first row: nothing to measure
        return {**dict.fromkeys(EMPTY_LOG_METRICS), "command_magnitude": _f(magnitude)}
    y = log[ch.y].to_numpy()
    e = y - log[f"{ch.y}_ref"].to_numpy()
    u = log[f"{ch.input}_cmd"].to_numpy()
    after = t >= transient_s
    finite = np.isfinite(e)
    out = {
        "max_error_pct": _f(np.max(np.abs(e[after])) / magnitude * 100.0) if after.any() and magnitude > 0 else None,
        "max_abs_error": _f(np.max(np.abs(e[after]))) if after.any() else None,
        "rms_error": _f(np.sqrt(np.mean(e[finite] ** 2))) if finite.any() else None,
        "command_magnitude": _f(magnitude),
        "max_abs_u": _f(np.max(np.abs(u))),
        "max_abs_u_rate": _f(np.max(np.abs(np.diff(u))) / dt) if u.size > 1 else None,
        "total_variation_u": _f(total_variation(u)),
        "chatter_index": _f(chatter_index(u, dt)) if np.all(np.isfinite(u)) else None,
        "chatter_index_after_transient": _f(chatter_index(u[after], dt))
        if after.sum() > 1 and np.all(np.isfinite(u[after])) else None,
    }
    uc, tc = u[::every], t[::every]
    du = np.diff(uc) / (every * dt)
    late = tc[1:] >= transient_s
    fin = late.any() and np.all(np.isfinite(du[late]))
    out["rms_u_rate"] = _f(np.sqrt(np.mean(du[late] ** 2))) if fin else None
    out["max_abs_u_rate_after_transient"] = _f(np.max(np.abs(du[late]))) if fin else None
    if limits is not None and ch.input in log:
        d = log[ch.input].to_numpy()
        args = (t, d, dt, limits["rate_limit_ps"], limits["position_limit"], limits.get("changes", ()))
        rate_pct, pos_pct = limit_activity(*args, t_from=transient_s)
        rate_all, pos_all = limit_activity(*args)
        out["rate_limited_pct"], out["position_limited_pct"] = rate_pct, pos_pct
        # None: no finite limit, or no sample to judge (e.g. a run that stopped inside the transient window)
        out["within_limits"] = (None if rate_pct is None and pos_pct is None
                                else not any(v for v in (rate_pct, pos_pct) if v is not None))
        out["rate_limited_pct_whole_run"], out["position_limited_pct_whole_run"] = rate_all, pos_all
        out["within_limits_whole_run"] = (None if rate_all is None and pos_all is None
                                          else not any(v for v in (rate_all, pos_all) if v is not None))
    ok = _col(log, f"{ch.name}_sliding_ok_flag")
    if ok:
        flag = log[ok].to_numpy()
        inside = log[_col(log, f"{ch.name}_inside_layer_flag")].to_numpy() > 0.5
        out["sliding_condition_pct"] = _f(100.0 * flag.mean())
        out["sliding_condition_outside_pct"] = _f(100.0 * flag[~inside].mean()) if (~inside).any() else None
        out["sliding_condition_inside_pct"] = _f(100.0 * flag[inside].mean()) if inside.any() else None
        out["inside_layer_pct"] = _f(100.0 * inside.mean())
        phi = log[_col(log, f"{ch.name}_phi_")].to_numpy()
        out["phi_min"], out["phi_max"] = _f(np.nanmin(phi)), _f(np.nanmax(phi))
    bh = _col(log, f"{ch.name}_b_hat_")
    if bh:
        out["b_hat_final"] = _f(log[bh].iloc[-1])
    out["b_true_final"] = _f(log[_col(log, f"{ch.name}_b_true_")].iloc[-1])
    if step is not None:
        out.update(step_figures(t, y, step[1], step[0]))
    return out


def single_step(signal_cfgs, filt, gain, numerator, wn):
    """``(t_start, final value)`` when the command is one held step, else ``None``."""
    if len(signal_cfgs) != 1 or signal_cfgs[0]["type"] != "step" or signal_cfgs[0]["amplitude"] == 0:
        return None
    a = signal_cfgs[0]["amplitude"]
    dc = 1.0 if filt == "none" else gain / (wn if (filt == "second_order" and numerator == "printed") else 1.0)
    return signal_cfgs[0]["t_start_s"], a * dc


def _limits(cfg, input_name, actuator=None):
    """The actuator limits of one plant input (faults that change them included).

    From the built ``actuator`` when given (its position limit may come from
    the plant's travel), else from the resolved configuration.
    """
    act = cfg.get("actuator")
    if not act:
        return None
    a = dict(act, **act.get("per_input", {}).get(input_name, {}))
    if actuator is not None:
        a["rate_limit_ps"], a["position_limit"] = actuator.rate_limit_ps, actuator.position_limit
    changes = [(f["t_s"], f["type"], f["rate_limit_ps" if f["type"] == "rate_limit" else "position_limit"])
               for f in cfg.get("faults", ()) if f["type"] in ("rate_limit", "position_limit")
               and f["input"] == input_name]
    return {"rate_limit_ps": a["rate_limit_ps"], "position_limit": a["position_limit"], "changes": changes}


def _actuator_of(setup, input_name):
    acts = getattr(setup, "actuators", None)
    names = list(getattr(setup.plant, "input_names", ()))
    return acts[names.index(input_name)] if acts and input_name in names else None


def summarize(result, setup):
    """The ``summary.json`` dictionary of a run."""
    cfg = setup.config
    dt = setup.plant.dt
    chans = {}
    for ch in setup.channels:
        cmd = cfg["channels"][ch.name]["command"]
        step = single_step(cmd["signals"], cmd["filter"], cmd["gain"], cmd["numerator"], cmd["wn_radps"])
        chans[ch.y] = {"channel": ch.name, "input": ch.input,
                       **channel_metrics(result.log, ch, setup.magnitudes[ch.name], cfg["run"]["transient_s"],
                                         dt, step, cfg["run"]["controller_every"],
                                         _limits(cfg, ch.input, _actuator_of(setup, ch.input)))}
    out = {"status": result.status, "reason": result.reason, "t_stop_s": result.t_stop_s,
           "t_final_s": cfg["run"]["t_final_s"], "channels": chans}
    if "beta_rad" in result.log:
        beta = result.log["beta_rad"].to_numpy()
        out["beta_max_deg"] = _f(np.degrees(np.max(np.abs(beta)))) if beta.size else None
    out["verdict"], out["warnings"] = verdict(out, cfg)
    record = getattr(setup.controller, "zero_tuning_record", None)
    if record is not None or getattr(setup.controller, "zt", None) is not None:
        out["zero_tuning"] = record   # None: the run stopped before the law was engaged
    return out
