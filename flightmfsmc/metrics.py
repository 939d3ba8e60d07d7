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

from .kernels.filters import lowpass_run
from .verdict import notes, verdict

__all__ = ["CHATTER_CUTOFF_HZ", "EMPTY_LOG_METRICS", "lowpass_first_order", "total_variation", "chatter_index",
           "step_figures", "LIMIT_RTOL", "limit_activity", "ChannelStats", "channel_metrics", "RunStats", "GivenStats",
           "single_step", "summarize"]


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
    u = np.ascontiguousarray(u, dtype=float)
    if u.size == 0:
        return u
    a = math.exp(-2.0 * math.pi * cutoff_hz * dt)
    y = np.empty_like(u)
    lowpass_run(a, 1.0 - a, a * u[0], u, y)      # scipy.signal.lfilter([1 - a], [1, -a], u, zi=[a u0])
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


class _Running:
    """A running max (nan propagates, like ``np.max``), a running sum and a count."""

    __slots__ = ("max", "sum", "n")

    def __init__(self):
        self.max, self.sum, self.n = -math.inf, 0.0, 0

    def add_max(self, x):
        if x.size:
            self.max = float(np.max([self.max, np.max(x)]))


class ChannelStats:
    """The metrics of one channel, accumulated a chunk of log rows at a time (memory independent of the run's length).

    Feeding the whole log as one chunk or as any split into consecutive chunks
    gives the same numbers, up to the order of floating-point sums (a relative
    1e-13 or so); :func:`channel_metrics` is this class fed one chunk.

    Parameters
    ----------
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
    """

    def __init__(self, ch, magnitude, transient_s, dt, step=None, every=1, limits=None):
        self.ch, self.magnitude, self.transient_s, self.dt = ch, magnitude, transient_s, dt
        self.step, self.every, self.limits = step, every, limits
        self.rows = 0
        self._cols = None
        self.e_after = _Running()          # |e| after the transient window
        self.e2 = _Running()               # e^2 over finite e
        self.u_abs = _Running()
        self.du_abs = _Running()
        self.u_last = None
        self.tv_u = 0.0
        self.finite_u = True
        self.lp = None                     # (zi, last output, tv) of the whole run's low-pass
        self.lp_after = None               # the same from the first row after the transient window
        self.tv_after = 0.0
        self.u_after_last = None
        self.n_after = 0
        self.finite_after = True
        self.uc_last = None                # the command at the last controller step seen
        self.du_c = _Running()             # |du| of the controller-step commands after the window
        self.du_c_finite = True
        self.n_late = 0
        self.lim = {}                      # limit counts: (which, t_from) -> [hits, count]
        self.d_last = None
        self.flags = None                  # sliding counts
        self.phi = [math.inf, -math.inf]
        self.b_hat_final = None
        self.b_true_final = None
        self.si = None                     # step_info state

    def _columns(self, log):
        ch = self.ch
        ok = _col(log, f"{ch.name}_sliding_ok_flag")
        return {"ok": ok, "inside": _col(log, f"{ch.name}_inside_layer_flag") if ok else None,
                "phi": _col(log, f"{ch.name}_phi_") if ok else None, "b_hat": _col(log, f"{ch.name}_b_hat_"),
                "b_true": _col(log, f"{ch.name}_b_true_"),
                "d": ch.input if self.limits is not None and ch.input in log else None}

    def feed(self, log):
        """Add the next consecutive rows of the log (a DataFrame with the log's columns)."""
        if self._cols is None:
            self._cols = self._columns(log)
        cols, ch, dt = self._cols, self.ch, self.dt
        t = log["t_s"].to_numpy()
        n = t.size
        if n == 0:
            return
        k0 = self.rows
        self.rows += n
        y = log[ch.y].to_numpy()
        e = y - log[f"{ch.y}_ref"].to_numpy()
        u = log[f"{ch.input}_cmd"].to_numpy()
        after = t >= self.transient_s
        self.e_after.add_max(np.abs(e[after]))
        self.e_after.n += int(after.sum())
        fin = np.isfinite(e)
        with np.errstate(over="ignore"):       # a finite error beyond 1e154 squares to inf: the rms is then inf
            self.e2.sum += float(np.sum(e[fin] ** 2))
        self.e2.n += int(fin.sum())
        self.u_abs.add_max(np.abs(u))
        uu = u if self.u_last is None else np.concatenate(([self.u_last], u))
        if uu.size > 1:
            du = np.abs(np.diff(uu))
            self.du_abs.add_max(du)
            self.tv_u += float(np.sum(du))
        self.u_last = u[-1]
        self.finite_u = self.finite_u and bool(np.all(np.isfinite(u)))
        if self.finite_u:
            self.lp = self._lowpass(self.lp, u)
        ua = u[after]
        if ua.size:
            self.n_after += ua.size
            self.finite_after = self.finite_after and bool(np.all(np.isfinite(ua)))
            va = ua if self.u_after_last is None else np.concatenate(([self.u_after_last], ua))
            self.tv_after += float(np.sum(np.abs(np.diff(va)))) if va.size > 1 else 0.0
            self.u_after_last = ua[-1]
            if self.finite_after:
                self.lp_after = self._lowpass(self.lp_after, ua)
        # the commands at the controller steps (rows k with k % every == 0)
        every = self.every
        first = (-k0) % every
        uc, tc = u[first::every], t[first::every]
        if uc.size:
            if self.uc_last is None:
                vc, tl = uc, tc[1:]
            else:
                vc, tl = np.concatenate(([self.uc_last], uc)), tc
            duc = np.diff(vc) / (every * dt)
            late = tl >= self.transient_s
            if late.any():
                self.n_late += int(late.sum())
                x = duc[late]
                self.du_c_finite = self.du_c_finite and bool(np.all(np.isfinite(x)))
                self.du_c.sum += float(np.sum(x ** 2))
                self.du_c.add_max(np.abs(x))
            self.uc_last = uc[-1]
        if cols["d"] is not None:
            self._limits_feed(t, log[cols["d"]].to_numpy(), k0)
        if cols["ok"]:
            flag = log[cols["ok"]].to_numpy()
            inside = log[cols["inside"]].to_numpy() > 0.5
            f = self.flags or [0.0, 0, 0.0, 0, 0.0, 0]
            f[0] += float(flag.sum())
            f[1] += flag.size
            f[2] += float(flag[~inside].sum())
            f[3] += int((~inside).sum())
            f[4] += float(flag[inside].sum())
            f[5] += int(inside.sum())
            self.flags = f
            phi = log[cols["phi"]].to_numpy()
            phi = phi[~np.isnan(phi)]
            if phi.size:
                self.phi = [min(self.phi[0], float(phi.min())), max(self.phi[1], float(phi.max()))]
        if cols["b_hat"]:
            self.b_hat_final = log[cols["b_hat"]].iloc[-1]
        self.b_true_final = log[cols["b_true"]].iloc[-1]
        if self.step is not None:
            self._step_feed(t, y)

    def _lowpass(self, state, u):
        """Advance the chatter low-pass (:func:`lowpass_first_order`) over ``u``; its output's total variation."""
        a = math.exp(-2.0 * math.pi * CHATTER_CUTOFF_HZ * self.dt)
        u = np.ascontiguousarray(u, dtype=float)
        if state is None:
            zi, last, tv = a * u[0], None, 0.0
        else:
            zi, last, tv = state
        yl = np.empty_like(u)
        zf = lowpass_run(a, 1.0 - a, zi, u, yl)      # scipy.signal.lfilter([1 - a], [1, -a], u, zi=[zi])
        v = yl if last is None else np.concatenate(([last], yl))
        tv += float(np.sum(np.abs(np.diff(v)))) if v.size > 1 else 0.0
        return zf, yl[-1], tv

    def _limits_feed(self, t, d, k0):
        lim = self.limits
        n = d.size
        kk = np.arange(k0, k0 + n)
        rate = np.full(n, float(lim["rate_limit_ps"]))
        pos = np.full(n, float(lim["position_limit"]))
        for t_s, kind, value in sorted(lim.get("changes", ())):
            k_f = int(round(t_s / self.dt))
            (rate if kind == "rate_limit" else pos)[kk >= k_f + 1] = value
        self.lim.setdefault("rate_inf", True)
        self.lim.setdefault("pos_inf", True)
        self.lim["rate_inf"] = self.lim["rate_inf"] and bool(np.all(np.isinf(rate)))
        self.lim["pos_inf"] = self.lim["pos_inf"] and bool(np.all(np.isinf(pos)))
        if self.d_last is None:      # row k >= 1 checks the step ending at k against the limit of row k
            step, rr, tt = np.abs(np.diff(d)), rate[1:], t[1:]
        else:
            step, rr, tt = np.abs(np.diff(np.concatenate(([self.d_last], d)))), rate, t
        hit_r = step >= rr * self.dt * (1.0 - LIMIT_RTOL)
        hit_p = np.abs(d) >= pos * (1.0 - LIMIT_RTOL)
        for name, t_from in (("after", self.transient_s), ("all", 0.0)):
            m_r = tt >= t_from - 1e-12
            m_p = t >= t_from - 1e-12
            c = self.lim.setdefault(name, [0, 0, 0, 0])
            c[0] += int(hit_r[m_r].sum())
            c[1] += int(m_r.sum())
            c[2] += int(hit_p[m_p].sum())
            c[3] += int(m_p.sum())
        self.d_last = d[-1]

    def _step_feed(self, t, y):
        """Running state of ``control.step_info`` over the finite samples from the step's start on."""
        t_start, y_final = self.step
        m = (t >= t_start) & np.isfinite(y)
        if not m.any():
            return
        tt, yy = t[m], y[m]
        s = self.si or {"t0": tt[0], "n": 0, "reach90": False, "tr_lo": None, "tr_hi": None,
                        "t_settle": tt[0], "pending": False, "max_sy": -math.inf}
        if s["pending"]:              # the sample after the last one outside the band is this chunk's first
            s["t_settle"], s["pending"] = tt[0], False
        if y_final != 0:
            sgn = np.sign(y_final)
            s["reach90"] = s["reach90"] or bool(np.any(yy / y_final >= 0.9))
            for key, frac in (("tr_lo", 0.1), ("tr_hi", 0.9)):
                if s[key] is None:
                    idx = np.nonzero(sgn * (yy - frac * y_final) >= 0)[0]
                    if idx.size:
                        s[key] = tt[idx[0]]
            out = np.nonzero(np.abs(yy / y_final - 1) >= 0.02)[0]
            if out.size:
                i = int(out[-1]) + 1
                s["t_settle"], s["pending"] = (tt[i], False) if i < yy.size else (None, True)
            s["max_sy"] = max(s["max_sy"], float(np.max(sgn * yy)))
        s["n"] += yy.size
        self.si = s

    def _step_result(self):
        none = {"overshoot_pct": None, "rise_time_s": None, "settling_time_s": None}
        s = self.si
        y_final = self.step[1]
        # step_info needs the response to reach 90 % of the target
        if s is None or s["n"] < 3 or y_final == 0 or not s["reach90"]:
            return none
        rise = s["tr_hi"] - s["tr_lo"]
        settling = math.nan if s["pending"] else s["t_settle"] - s["t0"]
        dy = abs(s["max_sy"]) - abs(y_final)
        overshoot = abs(100.0 * dy / y_final) if dy > 0 else 0.0
        return {"overshoot_pct": _f(overshoot), "rise_time_s": _f(rise), "settling_time_s": _f(settling)}

    def result(self):
        """The metrics dictionary (the keys of :func:`channel_metrics`)."""
        if self.rows == 0:      # a run stopped (or interrupted) before its first row: nothing to measure
            return {**dict.fromkeys(EMPTY_LOG_METRICS), "command_magnitude": _f(self.magnitude)}
        mag, cols = self.magnitude, self._cols
        out = {
            "max_error_pct": _f(self.e_after.max / mag * 100.0) if self.e_after.n and mag > 0 else None,
            "max_abs_error": _f(self.e_after.max) if self.e_after.n else None,
            "rms_error": _f(math.sqrt(self.e2.sum / self.e2.n)) if self.e2.n else None,
            "command_magnitude": _f(mag),
            "max_abs_u": _f(self.u_abs.max),
            "max_abs_u_rate": _f(self.du_abs.max / self.dt) if self.rows > 1 else None,
            "total_variation_u": _f(self.tv_u),
            "chatter_index": _f(self._chatter(self.tv_u, self.lp)) if self.finite_u else None,
            "chatter_index_after_transient": _f(self._chatter(self.tv_after, self.lp_after))
            if self.n_after > 1 and self.finite_after else None,
        }
        fin = self.n_late > 0 and self.du_c_finite
        out["rms_u_rate"] = _f(math.sqrt(self.du_c.sum / self.n_late)) if fin else None
        out["max_abs_u_rate_after_transient"] = _f(self.du_c.max) if fin else None
        if cols["d"] is not None:
            L = self.lim

            def pct(which):
                c = L[which]
                rate = None if L["rate_inf"] else (_f(100.0 * (c[0] / c[1])) if c[1] else None)
                pos = None if L["pos_inf"] else (_f(100.0 * (c[2] / c[3])) if c[3] else None)
                return rate, pos

            rate_pct, pos_pct = pct("after")
            rate_all, pos_all = pct("all")
            out["rate_limited_pct"], out["position_limited_pct"] = rate_pct, pos_pct
            # None: no finite limit, or no sample to judge (e.g. a run that stopped inside the transient window)
            out["within_limits"] = (None if rate_pct is None and pos_pct is None
                                    else not any(v for v in (rate_pct, pos_pct) if v is not None))
            out["rate_limited_pct_whole_run"], out["position_limited_pct_whole_run"] = rate_all, pos_all
            out["within_limits_whole_run"] = (None if rate_all is None and pos_all is None
                                              else not any(v for v in (rate_all, pos_all) if v is not None))
        if cols["ok"]:
            f = self.flags
            out["sliding_condition_pct"] = _f(100.0 * (f[0] / f[1]))
            out["sliding_condition_outside_pct"] = _f(100.0 * (f[2] / f[3])) if f[3] else None
            out["sliding_condition_inside_pct"] = _f(100.0 * (f[4] / f[5])) if f[5] else None
            out["inside_layer_pct"] = _f(100.0 * (f[5] / f[1]))
            lo, hi = self.phi
            out["phi_min"], out["phi_max"] = (_f(lo), _f(hi)) if lo <= hi else (None, None)
        if cols["b_hat"]:
            out["b_hat_final"] = _f(self.b_hat_final)
        out["b_true_final"] = _f(self.b_true_final)
        if self.step is not None:
            out.update(self._step_result())
        return out

    @staticmethod
    def _chatter(tv, lp):
        tv_lp = lp[2] if lp is not None else 0.0
        if tv_lp == 0.0:
            return 1.0 if tv == 0.0 else math.inf
        return tv / tv_lp


def channel_metrics(log, ch, magnitude, transient_s, dt, step=None, every=1, limits=None):
    """Metrics of one channel from its whole log (:class:`ChannelStats` fed one chunk).

    Parameters
    ----------
    log : pandas.DataFrame
    ch, magnitude, transient_s, dt, step, every, limits
        As for :class:`ChannelStats`.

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
    Overshoot, rise and settling time follow ``control.step_info``'s
    definitions (10-90 % rise, 2 % settling band) over the finite samples from
    the step's start on.
    """
    acc = ChannelStats(ch, magnitude, transient_s, dt, step, every, limits)
    acc.feed(log)
    return acc.result()


def single_step(signal_cfgs, filt, gain, numerator, wn):
    """``(t_start, final value)`` when the command is one held step, else ``None``."""
    if len(signal_cfgs) != 1 or signal_cfgs[0]["type"] != "step" or signal_cfgs[0]["amplitude"] == 0:
        return None
    a = signal_cfgs[0]["amplitude"]
    dc = 1.0 if filt == "none" else gain / (wn if (filt == "second_order" and numerator == "printed") else 1.0)
    return signal_cfgs[0]["t_start_s"], a * dc


def _limits(cfg, input_name, limits0=None):
    """The actuator limits of one plant input (faults that change them included).

    At ``t = 0`` from the built actuator's ``limits0`` (rate, position) when given (its position limit may
    come from the plant's travel), else from the resolved configuration.
    """
    act = cfg.get("actuator")
    if not act:
        return None
    a = dict(act, **act.get("per_input", {}).get(input_name, {}))
    if limits0 is not None:
        a["rate_limit_ps"], a["position_limit"] = limits0
    changes = [(f["t_s"], f["type"], f["rate_limit_ps" if f["type"] == "rate_limit" else "position_limit"])
               for f in cfg.get("faults", ()) if f["type"] in ("rate_limit", "position_limit")
               and f["input"] == input_name]
    return {"rate_limit_ps": a["rate_limit_ps"], "position_limit": a["position_limit"], "changes": changes}


def _limits0_of(setup, input_name):
    """The built actuator's (rate, position) limits at ``t = 0``, or ``None``: the healthy ones a fault set
    kept (its faults change the actuators' limits as they fire and restore them only at its reset, so after
    a run the actuator holds the last fault's), else the actuator's own."""
    acts = getattr(setup, "actuators", None)
    names = list(getattr(setup.plant, "input_names", ()))
    if not acts or input_name not in names:
        return None
    i = names.index(input_name)
    fset = getattr(setup, "faults", None)
    if fset is not None:
        return fset.limits0[i]
    return acts[i].rate_limit_ps, acts[i].position_limit


class RunStats:
    """The summary metrics of a run, accumulated a chunk of log rows at a time.

    Give it as the sink of :func:`flightmfsmc.simulation.simulate` (or call
    :meth:`feed` with each chunk) and pass it to :func:`summarize`; memory does
    not grow with the run's length.

    Parameters
    ----------
    setup : flightmfsmc.scenario.Setup
        The built scenario (channels, magnitudes, configuration, actuators).
    """

    def __init__(self, setup):
        cfg = setup.config
        self.channels = []
        for ch in setup.channels:
            cmd = cfg["channels"][ch.name]["command"]
            step = single_step(cmd["signals"], cmd["filter"], cmd["gain"], cmd["numerator"], cmd["wn_radps"])
            self.channels.append((ch, ChannelStats(ch, setup.magnitudes[ch.name], cfg["run"]["transient_s"],
                                                   setup.plant.dt, step, cfg["run"]["controller_every"],
                                                   _limits(cfg, ch.input, _limits0_of(setup, ch.input)))))
        self.beta_max = None     # |beta| max (rad), when the log has beta_rad
        self.has_beta = False

    def feed(self, log):
        """Add the next consecutive rows of the log."""
        for _, acc in self.channels:
            acc.feed(log)
        self._feed_beta(log)

    def _feed_beta(self, log):
        if "beta_rad" in log:
            self.has_beta = True
            beta = log["beta_rad"].to_numpy()
            if beta.size:
                m = float(np.max(np.abs(beta)))
                self.beta_max = m if self.beta_max is None else float(np.max([self.beta_max, m]))

    __call__ = feed


class _Given:
    """A channel's metrics computed elsewhere, in the place of a :class:`ChannelStats`."""

    def __init__(self, metrics):
        self.metrics = dict(metrics)

    def result(self):
        return dict(self.metrics)


class GivenStats(RunStats):
    """:class:`RunStats` for a run whose channel metrics were accumulated elsewhere: the compiled closed loop's
    on-the-fly sums (``flightmfsmc.batched``, the same metrics, tested against :class:`ChannelStats` to
    1e-12 relative).  :meth:`feed` streams only ``|beta|`` max from the log's chunks; :meth:`use` takes the
    channels' metrics (a summary's ``channels``, keyed by output) before :func:`summarize` reads them."""

    def __init__(self, setup):
        self._setup_channels = list(setup.channels)
        self.channels = []
        self.beta_max = None
        self.has_beta = False

    def feed(self, log):
        """Add the next consecutive rows of the log (``|beta|`` max only)."""
        self._feed_beta(log)

    __call__ = feed

    def use(self, channels):
        """The channels' metrics: ``channels[ch.y]`` a dict with ``channel``, ``input`` and the metrics."""
        self.channels = [(ch, _Given({k: v for k, v in channels[ch.y].items() if k not in ("channel", "input")}))
                         for ch in self._setup_channels]


def summarize(result, setup, stats=None):
    """The ``summary.json`` dictionary of a run.

    Parameters
    ----------
    result : flightmfsmc.simulation.RunResult
    setup : flightmfsmc.scenario.Setup
    stats : RunStats, optional
        The metrics accumulated while the log streamed (then ``result.log`` is
        not read); default: computed from ``result.log``.
    """
    cfg = setup.config
    if stats is None:
        stats = RunStats(setup)
        stats.feed(result.log)
    chans = {}
    for ch, acc in stats.channels:
        chans[ch.y] = {"channel": ch.name, "input": ch.input, **acc.result()}
    out = {"status": result.status, "reason": result.reason, "t_stop_s": result.t_stop_s,
           "t_final_s": cfg["run"]["t_final_s"], "channels": chans}
    if stats.has_beta:
        out["beta_max_deg"] = _f(math.degrees(stats.beta_max)) if stats.beta_max is not None else None
    out["verdict"], out["warnings"] = verdict(out, cfg)
    out["notes"] = notes(out, cfg)
    record = getattr(setup.controller, "zero_tuning_record", None)
    if record is not None or getattr(setup.controller, "zt", None) is not None:
        out["zero_tuning"] = record   # None: the run stopped before the law was engaged
    return out
