"""The simulated manoeuvres that measure handling qualities, and their scoring.

Owns the closed-loop LOES of one channel from a frequency-sweep run of a scenario
(:func:`closed_loop_hq_from_run`), the time to bank from a roll-rate step run
(:func:`closed_loop_time_to_bank`, crossing time :func:`time_to_bank`), and the helpers that
rewrite a scenario's commands for them (:func:`load_config`, :func:`rate_axis`).  Runs go through
:func:`flightmfsmc.runner.run_scenario`; responses, fits and Levels come from the lower
:mod:`flightmfsmc.hq` modules.  It must not import :mod:`flightmfsmc.hq.report` (which builds on
it), matplotlib or jsbsim, nor parse command lines.
"""
from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from .criteria import (check_category, check_class, dutch_roll_level, roll_mode_level, time_delay_level,
                       time_to_bank_level, time_to_bank_requirement)
from .frequency_response import frequency_response_from_log
from .loes import LOES_BAND_RADPS, fit_roll_loes, fit_second_order_loes

__all__ = ["time_to_bank", "rate_axis", "load_config", "closed_loop_hq_from_run", "closed_loop_time_to_bank"]


def time_to_bank(t, phi_rad, target_rad):
    """First time at which the bank-angle change ``|phi - phi(0)|`` reaches ``target_rad``.

    Linear interpolation between the two samples that bracket the crossing.

    Parameters
    ----------
    t : array_like
        Times (s), increasing; the answer is on this clock (subtract the
        command's start time for a time from the command).
    phi_rad : array_like
        Bank angle (rad); ``phi(0)`` is its first sample.
    target_rad : float
        Bank-angle change (rad), positive.

    Returns
    -------
    float
        Time (s), NaN if the change is never reached.

    Raises
    ------
    ValueError
        Mismatched lengths, or a target that is not positive and finite.
    """
    t = np.asarray(t, dtype=float).ravel()
    phi = np.asarray(phi_rad, dtype=float).ravel()
    target = float(target_rad)
    if t.size != phi.size:
        raise ValueError(f"t and phi_rad must have the same length, got {t.size} and {phi.size}")
    if not (math.isfinite(target) and target > 0):
        raise ValueError(f"target_rad must be positive and finite (rad), got {target_rad!r}")
    if t.size == 0:
        return math.nan
    d = np.abs(phi - phi[0])
    hit = np.flatnonzero(d >= target)
    if hit.size == 0:
        return math.nan
    k = int(hit[0])
    if k == 0 or d[k] == target:
        return float(t[k])
    d0, d1 = d[k - 1], d[k]
    return float(t[k - 1] + (target - d0) / (d1 - d0) * (t[k] - t[k - 1]))


def rate_axis(y_name):
    """``"roll"`` for a roll-rate output (p...), ``"yaw"`` for a yaw-rate output (r...), else ``None``."""
    if y_name == "p" or y_name.startswith("p_"):
        return "roll"
    if y_name == "r" or y_name.startswith("r_"):
        return "yaw"
    return None


def load_config(scenario, overrides, source=None):
    """``(resolved config, path)`` of a scenario file, or of a parsed document from ``source``."""
    from .. import scenario as scn

    if isinstance(scenario, dict):
        path = Path(source) if source else None
        return scn.resolve(scn.apply_overrides(scenario, overrides, path), path), path
    cfg, path = scn.load(scenario, overrides)
    return cfg, path


def _channel_name(cfg, channel, file):
    chans = cfg["channels"]
    if channel in chans:
        return channel
    by_y = [n for n, c in chans.items() if c["y"] == channel]
    if by_y:
        return by_y[0]
    raise ValueError(f"{file}: channel must be one of the scenario's channels ({', '.join(chans)}) or their "
                     f"outputs ({', '.join(c['y'] for c in chans.values())}), got {channel!r}")


def _toml_value(v):
    if isinstance(v, str):
        return '"' + v + '"'
    return repr(float(v))


def _signals_override(name, signals):
    items = ["{" + ", ".join(f"{k} = {_toml_value(v)}" for k, v in s.items()) + "}" for s in signals]
    return f"channels.{name}.command.signals=[" + ", ".join(items) + "]"


def _filter_dc_gain(cmd):
    if cmd["filter"] == "second_order" and cmd["numerator"] == "printed":
        return cmd["gain"] / cmd["wn_radps"]
    return cmd["gain"] if cmd["filter"] != "none" else 1.0


def _command_magnitude(cfg, name):
    """Largest |amplitude| of a channel's step/pulse/doublet/sine/chirp signals; of all channels if it has none."""
    def mag(ch):
        return max([abs(s.get("amplitude", 0.0)) for s in ch["command"]["signals"]] + [0.0])

    own = mag(cfg["channels"][name]) * abs(_filter_dc_gain(cfg["channels"][name]["command"]))
    if own > 0:
        return own
    return max(mag(c) * abs(_filter_dc_gain(c["command"])) for c in cfg["channels"].values())


def closed_loop_hq_from_run(scenario, channel, overrides=(), *, source=None, form=None, amplitude=None,
                            amplitude_fraction=0.2, w_band_radps=LOES_BAND_RADPS, sweep_margin=1.25,
                            duration_s=120.0, lead_s=1.0, tail_s=10.0, reference="pilot", n_freq=30,
                            cls="II", category="A", tau_bounds_s=(0.0, 1.0), max_halvings=4):
    """Closed-loop LOES of one channel from a frequency-sweep run of a scenario.

    The scenario is run (any plant, JSBSim included, through
    :func:`flightmfsmc.runner.run_scenario`) with that channel's command
    replaced by a log sweep (:class:`flightmfsmc.commands.Chirp`) from
    ``w_band[0] / sweep_margin`` to ``w_band[1] * sweep_margin`` rad/s over
    ``duration_s``, started after ``lead_s`` and followed by a quiet
    ``tail_s``; every other channel is commanded to zero.  The frequency
    response ``H = y / y_cmd`` is estimated with
    :func:`frequency_response_from_log` at ``n_freq`` log-spaced frequencies of
    the band and fitted with :func:`fit_roll_loes` (roll-rate channels, p...)
    or :func:`fit_second_order_loes` (yaw-rate channels, r...).  The fit is
    about the linear response: when any actuator reaches its position or rate
    limit during the sweep, the amplitude is halved and the run repeated (at
    most ``max_halvings`` times).

    ``y_cmd`` is, by default (``reference="pilot"``), the pilot command: the
    sweep itself, before the scenario's command filter.  The filter is part of
    the flight-control system the pilot flies (thesis 3.3.3-3.3.4: it sets
    the desired handling), so the fit scores aircraft + control law + filter,
    and a law that tracks its filter perfectly shows the filter's own
    ``T_R`` (or ``zeta``, ``wn``) and a near-zero delay.  ``reference=
    "desired"`` uses the filtered desired output (``<y>_ref``) and scores the
    tracking loop alone (near unity gain for a law that tracks well, which a
    first-order LOES does not describe: its ``T_R`` then runs to the lower
    bound, 1e-4 s).

    Parameters
    ----------
    scenario : str, Path or dict
        Scenario file, or a parsed scenario document (paths in it absolute or
        relative to ``source``).
    channel : str
        Channel name (e.g. ``"aileron"``) or its controlled output (``"p_radps"``).
    overrides : sequence of str
        ``key.path=value`` overrides applied before the sweep's own.
    source : str or Path, optional
        The file a parsed document came from (for messages and relative paths).
    form : {"first_order", "second_order"}, optional
        LOES form; default from the output (p: first order, r: second order).
    amplitude : float, optional
        Sweep amplitude (pilot-command unit); default ``amplitude_fraction``
        times the scenario's command magnitude for the channel (its largest
        signal amplitude times the filter's DC gain; for a channel commanded to
        zero, that of the other channels).
    amplitude_fraction : float
        See ``amplitude``.
    w_band_radps : tuple of float
        Fit band (rad/s), the spec's 0.1-10.
    sweep_margin : float
        The sweep extends this factor beyond each end of the band.
    duration_s, lead_s, tail_s : float
        Sweep length, quiet time before and after (s).
    reference : {"pilot", "desired"}
        The ``y_cmd`` of ``H = y / y_cmd`` (see above).
    n_freq : int
        Number of log-spaced frequencies of the fit.
    cls, category : str
        Class and category for the Levels.
    tau_bounds_s : tuple of float
        Bounds of the fitted delay (s).
    max_halvings : int
        Largest number of amplitude halvings against actuator saturation.

    Returns
    -------
    dict
        ``scenario``, ``channel``, ``y``, ``axis`` (``"roll"``/``"yaw"``),
        ``form``, ``reference``, ``amplitude`` (the one used),
        ``amplitude_halvings``, ``saturated`` (text naming the actuator limits
        still reached at the last amplitude, else ``None``), ``sweep`` (the chirp's fields),
        ``fit`` (the fit dict, with the data and fit arrays ``w_radps``, ``H``,
        ``H_fit`` for a Bode overlay), ``levels`` (``roll_mode`` or
        ``dutch_roll``, ``time_delay``), ``level`` (worst), ``wall_s`` (wall
        time of the sweep runs, s), ``status``.

    Raises
    ------
    flightmfsmc.errors.ScenarioError
        Bad scenario or overrides.
    ValueError
        Unknown channel, form or reference.
    RuntimeError
        The sweep run stopped early (the reason is in the message).
    """
    from ..runner import run_scenario

    if reference not in ("pilot", "desired"):
        raise ValueError(f"reference must be 'pilot' or 'desired', got {reference!r}")
    c, cat = check_class(cls), check_category(category)
    cfg, path = load_config(scenario, overrides, source)
    name = _channel_name(cfg, channel, path)
    y_name = cfg["channels"][name]["y"]
    axis = rate_axis(y_name)
    if form is None:
        form = {"roll": "first_order", "yaw": "second_order"}.get(axis)
        if form is None:
            raise ValueError(f"form must be given ('first_order' or 'second_order') for output {y_name!r} "
                             "(roll-rate outputs p... and yaw-rate outputs r... choose it themselves)")
    if form not in ("first_order", "second_order"):
        raise ValueError(f"form must be 'first_order' or 'second_order', got {form!r}")
    if amplitude is None:
        amplitude = amplitude_fraction * _command_magnitude(cfg, name)
        if not amplitude > 0:
            raise ValueError(f"{path}: no command magnitude to scale the sweep from; give amplitude")
    lo, hi = w_band_radps
    halvings, wall = 0, 0.0
    while True:
        sweep = {"type": "chirp", "amplitude": float(amplitude), "w_start_radps": lo / sweep_margin,
                 "w_end_radps": hi * sweep_margin, "duration_s": float(duration_s), "t_start_s": float(lead_s)}
        ovr = list(overrides) + [_signals_override(name, [sweep])]
        ovr += [_signals_override(other, []) for other in cfg["channels"] if other != name]
        ovr.append(f"run.t_final_s={lead_s + duration_s + tail_s!r}")
        t0 = time.perf_counter()
        out = run_scenario(scenario if isinstance(scenario, dict) else path, ovr, figures=False, source=path)
        wall += time.perf_counter() - t0
        saturated = _saturation(out) if out.summary["status"] == "ok" else None
        if (out.summary["status"] == "ok" and saturated is None) or halvings >= max_halvings:
            break
        amplitude, halvings = amplitude / 2.0, halvings + 1
    if out.summary["status"] != "ok":
        raise RuntimeError(f"{path}: the sweep run on channel {name!r} (amplitude {amplitude:.4g}) stopped: "
                           f"{out.summary['reason']}")
    log = out.log
    t = log["t_s"].to_numpy()
    y = log[y_name].to_numpy()
    if reference == "pilot":
        ch = next(ch for ch in out.setup.channels if ch.name == name)
        every = out.setup.config["run"]["controller_every"]
        t_held = (log["k"].to_numpy() // every) * every * out.setup.plant.dt
        u = ch.reference.signal.value(t_held)
    else:
        u = log[f"{y_name}_ref"].to_numpy()
    w = np.geomspace(lo, hi, n_freq)
    H = frequency_response_from_log(t, u, y, w)
    if form == "first_order":
        fit = fit_roll_loes(w, H, w_band_radps, tau_bounds_s)
        levels = {"roll_mode": roll_mode_level(fit["T_R_s"], c, cat), "time_delay": time_delay_level(fit["tau_s"])}
    else:
        fit = fit_second_order_loes(w, H, w_band_radps, tau_bounds_s)
        levels = {"dutch_roll": dutch_roll_level(fit["zeta"], fit["wn_radps"], c, cat),
                  "time_delay": time_delay_level(fit["tau_s"])}
    return {"scenario": str(path), "channel": name, "y": y_name, "axis": axis, "form": form,
            "reference": reference, "amplitude": float(amplitude), "amplitude_halvings": halvings,
            "saturated": saturated, "sweep": sweep, "fit": fit, "levels": levels,
            "level": max(levels.values()), "wall_s": wall, "status": out.summary["status"]}


def _saturation(out):
    """Which actuator of a run reached its position or rate limit, as text; ``None`` if none did."""
    hits = []
    dt = out.setup.plant.dt
    for name, act in zip(out.setup.plant.input_names, out.setup.actuators):
        d = out.log[name].to_numpy()
        if math.isfinite(act.position_limit) and np.any(np.abs(d) >= act.position_limit * (1 - 1e-9)):
            hits.append(f"{name} at its position limit {act.position_limit:g}")
        if math.isfinite(act.rate_limit_ps) and d.size > 1 and \
                np.any(np.abs(np.diff(d)) >= act.rate_limit_ps * dt * (1 - 1e-9)):
            hits.append(f"{name} at its rate limit {act.rate_limit_ps:g}/s")
    return "; ".join(hits) or None


def closed_loop_time_to_bank(scenario, overrides=(), *, cls="II", category="A", rate_cmd_radps=None,
                             lead_s=0.5):
    """Time to bank through the roll-performance table's angle, from a roll-rate step run.

    The scenario's roll-rate channel (output p...) is commanded a step of
    ``rate_cmd_radps`` at ``lead_s`` (every other channel zero) on a plant that
    integrates the bank angle (an output named phi...); the time is counted
    from the step.  The default step is twice the average roll rate the
    Level 1 time needs (Class II-L Category A: 2 x 45 deg / 1.4 s = 1.12
    rad/s), large enough for a law that tracks its command filter to meet
    Level 1 and to reach a plant's control-authority limit where it has one;
    the run lasts twice the Level 3 time.  A run that stops after the angle
    is reached (e.g. at a plant's bank limit) still counts.

    Parameters
    ----------
    scenario : str or Path
        Scenario file.
    overrides : sequence of str
        Applied before the step's own.
    cls : {"I", "II", "II-L"}
    category : {"A", "B", "C"}
    rate_cmd_radps : float, optional
        Step of the roll-rate command (pilot command, rad/s).
    lead_s : float
        Time of the step (s).

    Returns
    -------
    dict
        ``bank_deg`` (the table's angle), ``limits_s`` (Levels 1-3), ``time_s``
        (NaN if never reached), ``level``, ``rate_cmd_radps``, ``channel``,
        ``phi`` (output name), ``status``, ``reason``, ``wall_s``, ``t_s`` and
        ``phi_rad`` (the run's arrays, for a figure).

    Raises
    ------
    ValueError
        No roll-rate channel, no bank-angle output, or a class the table does
        not cover.
    """
    from .. import scenario as scn
    from ..runner import run_scenario

    bank_deg, limits = time_to_bank_requirement(cls, category)
    cfg, path = load_config(scenario, overrides)
    roll = [n for n, c in cfg["channels"].items() if rate_axis(c["y"]) == "roll"]
    if not roll:
        raise ValueError(f"{path}: no roll-rate channel (an output p...) to command")
    name = roll[0]
    setup = scn.build(cfg, path)
    phis = [o for o in setup.plant.output_names if o == "phi" or o.startswith("phi_")]
    if not phis:
        raise ValueError(f"{path}: the plant has no bank-angle output (phi...)")
    if rate_cmd_radps is None:
        rate_cmd_radps = 2.0 * math.radians(bank_deg) / limits[0]
    dc = _filter_dc_gain(cfg["channels"][name]["command"])
    step = {"type": "step", "amplitude": float(rate_cmd_radps) / dc, "t_start_s": float(lead_s)}
    ovr = list(overrides) + [_signals_override(name, [step])]
    ovr += [_signals_override(other, []) for other in cfg["channels"] if other != name]
    ovr.append(f"run.t_final_s={lead_s + 2.0 * limits[2]!r}")
    t0 = time.perf_counter()
    out = run_scenario(path, ovr, figures=False)
    wall = time.perf_counter() - t0
    t = out.log["t_s"].to_numpy()
    phi = out.log[phis[0]].to_numpy()
    after = t >= lead_s - 1e-12
    tb = time_to_bank(t[after] - lead_s, phi[after], math.radians(bank_deg))
    return {"bank_deg": bank_deg, "limits_s": limits, "time_s": tb,
            "level": time_to_bank_level(tb, cls, category), "rate_cmd_radps": float(rate_cmd_radps),
            "channel": name, "phi": phis[0], "status": out.summary["status"], "reason": out.summary["reason"],
            "wall_s": wall, "t_s": t, "phi_rad": phi}
