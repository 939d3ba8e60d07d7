"""Figures of a run: the only module that imports matplotlib.

Owns the per-run PNG set (tracking of the rate and its derivative, control
inputs, s against +-phi and the sliding condition, b_hat against the true b
with the estimator's gain and forgetting factor) and the overlay figure of
the report, and :class:`FigureData`: the series the run figures draw,
derived and decimated for display (first, min, max and last of each bin of
rows, so a long run draws as fast as a short one, and a log streamed a chunk
at a time is drawn without ever being held whole).  It reads a log DataFrame
by the column naming convention of :mod:`flightmfsmc.simulation` and must
not run simulations.
"""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402
import pandas as pd  # noqa: E402

plt.rcParams.update({"figure.dpi": 110, "axes.grid": True, "grid.alpha": 0.3, "font.size": 9,
                     "legend.fontsize": 8, "axes.titlesize": 10})


__all__ = ["FIGURE_BINS", "SLIDING_WINDOW", "FigureData", "metric_label", "attitude_figure", "FIGURE_FORMATS", "UNITS", "unit_text",
           "split_name",
           "tracking_figure", "control_figure", "sliding_figure", "estimator_figure", "bmatrix_figure",
           "write_run_figures", "overlay_figure", "bode_fit_figure", "sweep_histogram_figure",
           "sweep_envelope_figure"]


FIGURE_BINS = 2000        # bins of rows across a figure's width: more than the pixel columns of a panel at 300 dpi
SLIDING_WINDOW = 100      # samples of the sliding figure's moving share


class FigureData:
    """The series of the run figures, derived from the log and decimated for display, a chunk at a time.

    Derived (at full rate, before decimation, so that they are exact):
    ``<y>_error`` (output minus reference) per channel, and for a law that
    logs its sliding condition ``<name>_sliding_share_pct`` (share met so
    far) and ``<name>_sliding_window_pct`` (share met over the last
    :data:`SLIDING_WINDOW` samples).  A log of at most ``4 * bins`` rows is kept
    whole; a longer one is cut into bins of ``ceil(n_rows / bins)`` rows, each
    drawn as four rows (its first, minimum, maximum and last value per column,
    the two extremes at the bin's middle time), so every excursion stays
    visible at the figure's resolution and the memory held is that of about
    ``4 * bins`` rows.

    Parameters
    ----------
    channels : list of dict
        Each with ``name``, ``y``, ``ydot``.
    n_rows : int
        Rows the log will have at most (a run's ``round(t_final_s / dt_s) + 1``).
    bins : int
        Bins across the run.
    """

    def __init__(self, channels, n_rows, bins=FIGURE_BINS):
        self.channels = list(channels)
        self.per_bin = 1 if n_rows <= 4 * bins else -(-int(n_rows) // int(bins))
        self._parts = []          # decimated (or whole) frames
        self._rest = None         # rows of a bin not yet complete
        self._share = {}          # channel name -> (flags met so far, rows so far, last window flags)

    def _derive(self, log):
        extra = {}
        for ch in self.channels:
            y = ch["y"]
            if y in log and f"{y}_ref" in log:
                extra[f"{y}_error"] = log[y].to_numpy() - log[f"{y}_ref"].to_numpy()
            ok = _col(log, f"{ch['name']}_sliding_ok_flag")
            if ok is not None:
                flag = log[ok].to_numpy(dtype=float)
                met, seen, tail = self._share.get(ch["name"], (0.0, 0, np.zeros(0)))
                cum = met + np.cumsum(flag)
                k = seen + np.arange(1, flag.size + 1)
                extra[f"{ch['name']}_sliding_share_pct"] = 100.0 * cum / k
                w = np.concatenate((tail, flag))
                c = np.concatenate(([0.0], np.cumsum(w)))
                hi = np.arange(tail.size + 1, w.size + 1)
                lo = np.maximum(hi - SLIDING_WINDOW, 0)
                extra[f"{ch['name']}_sliding_window_pct"] = 100.0 * (c[hi] - c[lo]) / (hi - lo)
                self._share[ch["name"]] = (float(cum[-1]) if cum.size else met, seen + flag.size,
                                           w[-(SLIDING_WINDOW - 1):] if SLIDING_WINDOW > 1 else np.zeros(0))
        if not extra:
            return log
        return pd.concat([log.reset_index(drop=True), pd.DataFrame(extra)], axis=1)

    def feed(self, log):
        """Add the next consecutive rows of the log (a DataFrame with the log's columns)."""
        log = self._derive(log)
        if self.per_bin == 1:
            self._parts.append(log)
            return
        if self._rest is not None and len(self._rest):
            log = pd.concat([self._rest, log], ignore_index=True)
        full = len(log) // self.per_bin * self.per_bin
        if full:
            self._parts.append(self._bins(log.iloc[:full]))
        self._rest = log.iloc[full:]

    def _bins(self, log):
        """Four rows per bin of ``per_bin`` rows: first, min, max, last of every column (min and max at mid-bin)."""
        m = self.per_bin
        cols = list(log.columns)
        v = log.to_numpy(dtype=float)
        nb = -(-len(v) // m)
        pad = nb * m - len(v)
        if pad:     # a last, shorter bin: repeat its last row (min, max and last are unchanged)
            v = np.concatenate([v, np.repeat(v[-1:], pad, axis=0)])
        b = v.reshape(nb, m, len(cols))
        first, last = b[:, 0, :], b[:, -1, :]
        lo, hi = np.fmin.reduce(b, axis=1), np.fmax.reduce(b, axis=1)
        out = np.stack([first, lo, hi, last], axis=1).reshape(4 * nb, len(cols))
        it = cols.index("t_s")
        t_mid = 0.5 * (first[:, it] + last[:, it])
        out[:, it] = np.stack([first[:, it], t_mid, t_mid, last[:, it]], axis=1).ravel()
        return pd.DataFrame(out, columns=cols)

    def frame(self):
        """The series to draw (a DataFrame with the log's columns and the derived ones)."""
        parts = list(self._parts)
        if self._rest is not None and len(self._rest):
            parts.append(self._bins(self._rest) if self.per_bin > 1 else self._rest)
        if not parts:        # no row at all: the (empty) columns of what was fed
            return self._rest if self._rest is not None else pd.DataFrame()
        return parts[0] if len(parts) == 1 else pd.concat(parts, ignore_index=True)


def _col(log, prefix):
    return next((c for c in log.columns if c.startswith(prefix)), None)


def _mark_stop(ax, summary):
    if summary and summary.get("status") in ("stopped", "interrupted"):
        ax.axvline(summary["t_stop_s"], color="tab:red", ls=":", lw=1,
                   label=f"{summary['status']} ({summary['t_stop_s']:.3f} s)")


def _mark_excitation(ax, log):
    """Shade the zero-tuning identification excitation (the law not yet engaged)."""
    if "zt_excitation_flag" not in log:
        return
    on = log["t_s"][log["zt_excitation_flag"] > 0.5]
    if len(on):
        ax.axvspan(0.0, float(on.iloc[-1]) + float(log["t_s"].iloc[1] - log["t_s"].iloc[0]) if len(log) > 1 else 0.0,
                   color="tab:olive", alpha=0.15, lw=0, label="identification excitation")


UNITS = {"radps2": "rad/s²", "radps": "rad/s", "rad": "rad", "degps": "deg/s", "deg": "deg",
         "nd": "-", "ps": "1/s", "mps": "m/s", "mps2": "m/s²", "m": "m", "s": "s", "pct": "%", "kg": "kg",
         "N": "N", "ndps": "1/s", "ndps2": "1/s²", "radps3": "rad/s³", "mps3": "m/s³", "ndps3": "1/s³",
         "degps2": "deg/s²", "degps3": "deg/s³"}


NAME_SUFFIXES = {"cmd": "command", "ref": "reference", "meas": "measured", "plant": "at the plant"}


def unit_text(tokens):
    """A unit for people from the tokens of a signal name's unit (``["radps2", "per", "rad"]`` -> ``(rad/s²)/rad``).

    A unit followed by ``s`` is that unit times seconds (``["rad", "s"]`` -> ``rad·s``, the time integral of a
    unit with no "per second" to remove: :func:`flightmfsmc.units.time_integral`).  ``None`` when the tokens are
    not a unit (so the name has none).
    """
    if not tokens or tokens[0] == "per" or tokens[-1] == "per":
        return None
    parts, cur = [], []
    for t in tokens:
        if t == "per":
            parts.append(cur)
            cur = []
        elif t in UNITS:
            cur.append(t)
        else:
            return None
    parts.append(cur)
    if any(not (len(p) == 1 or (len(p) == 2 and p[1] == "s")) for p in parts):
        return None
    txt = [UNITS[p[0]] + ("·s" if len(p) == 2 else "") for p in parts]
    return txt[0] if len(txt) == 1 else "/".join(f"({t})" if "/" in t else t for t in txt)


def split_name(name):
    """``(quantity, unit for people)`` of a signal name whose unit is its last tokens (``p_radps`` -> ``("p", "rad/s")``)."""
    head, _, last = name.rpartition("_")
    if last in NAME_SUFFIXES and head:    # p_radps_ref: the reference of p
        q, u = split_name(head)
        return f"{q} {NAME_SUFFIXES[last]}", u
    if "_by_" in name:        # an entry of a matrix: d <left> / d <right>
        left, right = name.split("_by_", 1)
        (lq, lu), (rq, ru) = split_name(left), split_name(right)
        unit = None if lu is None or ru is None else "/".join(f"({u})" if "/" in u else u for u in (lu, ru))
        return f"{lq} / {rq}", unit
    tokens = name.split("_")
    for i in range(1, len(tokens)):
        u = unit_text(tokens[i:])
        if u is not None:
            return " ".join(tokens[:i]), u
    return name.replace("_", " "), None


def _label(name, deg=False, what=""):
    """``"p [rad/s]"`` for ``p_radps`` (``deg``: in degrees; ``what``: after the quantity, e.g. ``"error"``)."""
    base, unit = split_name(name)
    if what:
        base = f"{base} {what}"
    if deg and unit:
        unit = unit.replace("rad", "deg")
    return f"{base} [{unit}]" if unit else base


def _shown(values, name, deg):
    """``values`` of signal ``name`` as drawn: radians to degrees when ``deg`` and the unit is in radians."""
    unit = split_name(name)[1] or ""
    return np.degrees(values) if deg and unit.startswith(("rad", "(rad")) else values


def tracking_figure(log, channels, summary=None, title="", deg=False):
    """Per channel: the output and its reference, the tracking error, and the derivative and its reference."""
    n = len(channels)
    fig, axes = plt.subplots(3, n, figsize=(5.2 * n, 7.0), squeeze=False, sharex=True)
    t = log["t_s"]
    for j, ch in enumerate(channels):
        y, yd = ch["y"], ch["ydot"]
        rows = ((0, y, "desired", "actual"), (2, yd, "desired", "actual"))
        for i, sig, lref, lsig in rows:
            ax = axes[i, j]
            ax.plot(t, _shown(log[f"{sig}_ref"], sig, deg), "k--", lw=1.2, label=lref)
            ax.plot(t, _shown(log[sig], sig, deg), color="tab:blue", lw=1.0, label=lsig)
            ax.set_ylabel(_label(sig, deg))
            _mark_stop(ax, summary)
            _mark_excitation(ax, log)
        ax = axes[1, j]
        err = log[f"{y}_error"] if f"{y}_error" in log else log[y] - log[f"{y}_ref"]
        ax.plot(t, _shown(err, y, deg), color="tab:red", lw=1.0, label="error (actual - desired)")
        ax.axhline(0.0, color="k", lw=0.5)
        ax.set_ylabel(_label(y, deg, "error"))
        _mark_stop(ax, summary)
        _mark_excitation(ax, log)
        axes[0, j].set_title(f"{ch['name']} channel: {split_name(y)[0]}")
        for i in range(3):
            axes[i, j].legend(loc="best", fontsize=8)
        axes[2, j].set_xlabel("t [s]")
    fig.suptitle(title or "Tracking of the desired output and its derivative")
    fig.tight_layout()
    return fig


def attitude_figure(log, summary=None):
    """Bank angle phi and sideslip beta in degrees (lateral-directional runs), or ``None`` without them."""
    have = [c for c in ("phi_rad", "beta_rad") if c in log]
    if not have:
        return None
    fig, axes = plt.subplots(len(have), 1, figsize=(7, 2.4 * len(have)), squeeze=False, sharex=True)
    names = {"phi_rad": "bank angle phi [deg]", "beta_rad": "sideslip beta [deg]"}
    for ax, c in zip(axes[:, 0], have):
        ax.plot(log["t_s"], np.degrees(log[c]), color="tab:blue", lw=1.0)
        ax.axhline(0.0, color="k", lw=0.5)
        ax.set_ylabel(names[c])
        _mark_stop(ax, summary)
        _mark_excitation(ax, log)
    axes[-1, 0].set_xlabel("t [s]")
    fig.suptitle("Attitude: bank and sideslip")
    fig.tight_layout()
    return fig


def control_figure(log, inputs, summary=None, deg=False):
    fig, axes = plt.subplots(len(inputs), 1, figsize=(7, 2.4 * len(inputs)), squeeze=False, sharex=True)
    for ax, name in zip(axes[:, 0], inputs):
        ax.plot(log["t_s"], _shown(log[f"{name}_cmd"], name, deg), color="tab:orange", lw=1.0, label="command u")
        ax.plot(log["t_s"], _shown(log[name], name, deg), color="tab:blue", lw=1.0, label="applied position d")
        ax.set_ylabel(_label(name, deg))
        _mark_stop(ax, summary)
        _mark_excitation(ax, log)
        ax.legend(loc="best")
    axes[-1, 0].set_xlabel("t [s]")
    fig.suptitle("Control inputs")
    fig.tight_layout()
    return fig


def sliding_figure(log, channels, summary=None, deg=False):
    """s against its boundary layer and the share of samples meeting the sliding condition, per channel whose
    law is a sliding-mode one (it logs ``s``); ``None`` when none is (PID, LQR, INDI: no such figure).  ``deg``:
    s and phi in degrees when their unit is in radians."""
    channels = [ch for ch in channels if _col(log, f"{ch['name']}_s_") is not None]
    if not channels:
        return None
    n = len(channels)
    fig, axes = plt.subplots(2, n, figsize=(5.2 * n, 5.5), squeeze=False, sharex=True)
    t = log["t_s"]
    for j, ch in enumerate(channels):
        name = ch["name"]
        s_col, phi_col = _col(log, f"{name}_s_"), _col(log, f"{name}_phi_")
        ax = axes[0, j]
        s_name, phi_name = s_col[len(name) + 1:], phi_col[len(name) + 1:]
        phi = _shown(log[phi_col], phi_name, deg)
        ax.fill_between(t, -phi, phi, color="tab:green", alpha=0.2, label="+-phi")
        ax.plot(t, _shown(log[s_col], s_name, deg), color="tab:blue", lw=1.0, label="s")
        ax.set_ylabel(_label(s_name, deg))
        ax.set_title(f"{name}: s against the boundary layer")
        ax.legend(loc="best")
        _mark_stop(ax, summary)
        ax = axes[1, j]
        if f"{name}_sliding_share_pct" in log:
            share, window = log[f"{name}_sliding_share_pct"], log[f"{name}_sliding_window_pct"]
        else:
            ok = log[_col(log, f"{name}_sliding_ok_flag")]
            share = 100.0 * np.cumsum(ok) / np.arange(1, len(ok) + 1)
            window = 100.0 * ok.rolling(SLIDING_WINDOW, min_periods=1).mean()
        ax.plot(t, share, color="tab:purple", lw=1.0, label="share met so far")
        ax.plot(t, window, color="tab:gray", lw=0.8, label=f"share met, {SLIDING_WINDOW}-sample window")
        ax.set_ylim(-5, 105)
        ax.set_ylabel("sliding condition met [%]")
        ax.set_xlabel("t [s]")
        ax.legend(loc="best")
    fig.suptitle("Sliding variable s and its boundary layer;\nthe sliding condition s sdot <= (phidot - eta)|s|",
                 fontsize=10)
    fig.tight_layout()
    return fig


def estimator_figure(log, channels, summary=None):
    """b_hat against the true b per channel, with the thesis estimator's lambda_f and P when it ran.

    ``None`` when no channel's b_hat moved (estimator off: a figure of flat lines says nothing) or the
    law has no per-channel b_hat (the MIMO law: see :func:`bmatrix_figure`).
    """
    moving = []
    for ch in channels:
        bh = _col(log, f"{ch['name']}_b_hat_")
        if bh is not None and len(log) and np.nanmax(log[bh]) != np.nanmin(log[bh]):
            moving.append(ch)
    if not moving:
        return None
    # the thesis estimator's state, when it ran (a channel says so; else when the law logs it)
    ran = [ch for ch in moving if ch.get("estimator", True)]
    has_lf = any(_col(log, f"{ch['name']}_lambda_f_") for ch in ran)
    has_p = any(_col(log, f"{ch['name']}_P_") for ch in ran)
    nrows = 1 + has_lf + has_p
    channels = moving
    n = len(channels)
    fig, axes = plt.subplots(nrows, n, figsize=(5.2 * n, 2.5 + 2.2 * nrows), squeeze=False, sharex=True)
    t = log["t_s"]
    for j, ch in enumerate(channels):
        name = ch["name"]
        bh, bt = _col(log, f"{name}_b_hat_"), _col(log, f"{name}_b_true_")
        ax = axes[0, j]
        ax.plot(t, log[bt], "k--", lw=1.2, label="true b")
        ax.plot(t, log[bh], color="tab:blue", lw=1.0, label="b_hat")
        ax.set_ylabel(_label(bh[len(name) + 1:]).replace("b hat", "b, estimate and true"))
        ax.set_title(f"{name}: input-influence gain")
        ax.legend(loc="best")
        _mark_stop(ax, summary)
        lf, pc = ((_col(log, f"{name}_lambda_f_"), _col(log, f"{name}_P_")) if ch.get("estimator", True)
                  else (None, None))
        row = 1
        if has_lf:  # the thesis estimator's state (SISO law only)
            if lf is not None:
                axes[row, j].plot(t, log[lf], color="tab:orange", lw=1.0)
            axes[row, j].set_ylabel("forgetting factor lambda_f [1/s]")
            row += 1
        if has_p:
            if pc is not None:
                axes[row, j].plot(t, log[pc], color="tab:green", lw=1.0)
            axes[row, j].set_ylabel("estimator gain P [-]")
        axes[nrows - 1, j].set_xlabel("t [s]")
    fig.suptitle("Estimated input gain b_hat against the true b" + (" (thesis estimator: lambda_f and P)"
                                                                     if has_lf or has_p else ""))
    fig.tight_layout()
    return fig


def _limits_after_start(ax, t, series, frac=0.02):
    """y limits from the samples after the first ``frac`` of the run, so a start-up value (an initial guess,
    a placeholder before the identification speaks) does not squash the rest; the start is still drawn."""
    t = np.asarray(t, dtype=float)
    if t.size < 10:
        return
    late = t >= t[0] + frac * (t[-1] - t[0])
    vals = np.concatenate([np.asarray(s, dtype=float)[late] for s in series])
    vals = vals[np.isfinite(vals)]
    if vals.size == 0:
        return
    lo, hi = float(vals.min()), float(vals.max())
    pad = 0.1 * (hi - lo) if hi > lo else max(abs(hi), 1e-12) * 0.1
    ax.set_ylim(lo - pad, hi + pad)


def bmatrix_figure(log, summary=None):
    """Every ``B_hat`` entry against the true ``B`` and, when identified online, the RLS state.

    Returns ``None`` when the log has no ``B_hat`` matrix (a single channel).
    """
    hat = [c for c in log.columns if c.startswith(("B_hat_", "id_B_hat_"))]
    pref = "B_hat_" if any(c.startswith("B_hat_") for c in hat) else "id_B_hat_"
    hat = [c for c in hat if c.startswith(pref)]
    if len(hat) < 2:
        return None
    m = int(round(len(hat) ** 0.5))
    ident = _col(log, "id_P_trace")
    rows = m + (1 if ident else 0)
    fig, axes = plt.subplots(rows, m, figsize=(5.2 * m, 2.6 * rows), squeeze=False, sharex=True)
    t = log["t_s"]
    for k, c in enumerate(hat):
        i, j = divmod(k, m)
        ax = axes[i, j]
        entry = c[len(pref):]
        true = f"B_true_{entry}"
        if true in log:
            ax.plot(t, log[true], "k--", lw=1.2, label="true")
        ax.plot(t, log[c], color="tab:blue", lw=1.0, label="B_hat")
        _limits_after_start(ax, t, [log[c]] + ([log[true]] if true in log else []))
        q, u = split_name(entry)
        ax.set_title(f"{q}" + (f" [{u}]" if u else ""), fontsize=9)
        ax.legend(loc="best", fontsize=8)
        _mark_stop(ax, summary)
    if ident:
        ax = axes[m, 0]
        ax.semilogy(t, log[ident], color="tab:green", lw=1.0)
        ax.set_ylabel("trace P [-]")
        ax.set_xlabel("t [s]")
        ax = axes[m, min(1, m - 1)]
        errs = [c for c in log.columns if c.startswith("id_pred_err_")]
        for c in errs:
            q, u = split_name(c[len("id_pred_err_"):])
            ax.plot(t, log[c], lw=0.8, label=f"{q}" + (f" [{u}]" if u else ""))
        _limits_after_start(ax, t, [log[c] for c in errs])
        ax.set_ylabel("prediction error of the increment")
        ax.set_xlabel("t [s]")
        ax.legend(loc="best", fontsize=8)
    fig.suptitle("Input-influence matrix: B_hat against the true B" + (" (online RLS)" if ident else ""))
    fig.tight_layout()
    return fig


FIGURE_FORMATS = ("png", "svg", "pdf")


def write_run_figures(log, channels, inputs, out_dir, summary=None, title="", formats=("png",), dpi=None, deg=False):
    """Write ``tracking``, ``control``, ``sliding``, ``estimator`` and, with a ``B_hat`` matrix in the
    log, ``bmatrix`` figures in each of ``formats``; return their paths.

    Parameters
    ----------
    log : pandas.DataFrame or FigureData
        The run's log (decimated here when long), or the series already
        gathered while the log streamed.
    channels : list of dict
        Each with ``name``, ``y``, ``ydot`` and optionally ``estimator`` (whether the thesis estimator ran on it,
        :func:`flightmfsmc.runner.figure_channels`; absent: when its ``lambda_f`` and ``P`` are logged).
    inputs : list of str
        Plant input names.
    formats : sequence of {"png", "svg", "pdf"}
        File formats (vector formats for print).
    dpi : int, optional
        Resolution of raster formats (default 110).
    deg : bool
        Draw angles and rates in degrees (deg, deg/s) instead of radians.
    """
    bad = [f for f in formats if f not in FIGURE_FORMATS]
    if bad or not formats:
        raise ValueError(f"figure formats must be some of {', '.join(FIGURE_FORMATS)}, got {list(formats)}")
    if not isinstance(log, FigureData):
        data = FigureData(channels, len(log))
        data.feed(log)
        log = data
    log = log.frame()
    out_dir = Path(out_dir)
    paths = []
    for fname, make in (("tracking.png", lambda: tracking_figure(log, channels, summary, title, deg)),
                        ("control.png", lambda: control_figure(log, inputs, summary, deg)),
                        ("attitude.png", lambda: attitude_figure(log, summary)),
                        ("sliding.png", lambda: sliding_figure(log, channels, summary, deg)),
                        ("estimator.png", lambda: estimator_figure(log, channels, summary)),
                        ("bmatrix.png", lambda: bmatrix_figure(log, summary))):
        fig = make()
        if fig is None:
            continue
        if title and fname != "tracking.png":     # every figure names its run (the tracking figure's title is it)
            fig.suptitle(f"{fig.get_suptitle()}\n{title}", fontsize=9)
            fig.tight_layout()
        for fmt in formats:
            p = out_dir / f"{Path(fname).stem}.{fmt}"
            fig.savefig(p, dpi=dpi)
            paths.append(p)
        plt.close(fig)
    return paths


def overlay_figure(runs, signal, path, title=""):
    """Overlay ``signal`` and its reference from several runs (``{label: log}``) into one PNG, with a panel
    of each run's error against its own reference when the signal has one (curves that lie on top of each
    other above are told apart there)."""
    with_ref = [lb for lb, log in runs.items() if f"{signal}_ref" in log and signal in log]
    fig, axes = plt.subplots(2 if with_ref else 1, 1, figsize=(7, 5.2 if with_ref else 3.5), squeeze=False,
                             sharex=True)
    ax = axes[0, 0]
    ref_drawn = False
    for label, log in runs.items():
        if signal not in log:
            continue
        if not ref_drawn and f"{signal}_ref" in log:
            ax.plot(log["t_s"], log[f"{signal}_ref"], "k--", lw=1.2, label="desired")
            ref_drawn = True
        ax.plot(log["t_s"], log[signal], lw=1.0, label=label)
    ax.set_ylabel(_label(signal))
    ax.set_title(title)
    ax.legend(loc="best", fontsize=8)
    if with_ref:
        ea = axes[1, 0]
        for label in with_ref:
            log = runs[label]
            ea.plot(log["t_s"], log[signal] - log[f"{signal}_ref"], lw=1.0, label=label)
        ea.axhline(0.0, color="k", lw=0.5)
        ea.set_ylabel(_label(signal, what="error"))
    axes[-1, 0].set_xlabel("t [s]")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return Path(path)


def bode_fit_figure(w_radps, H, H_fit, path, title=""):
    """Gain and phase of a measured frequency response against its low-order equivalent fit, as a PNG."""
    import numpy as np

    w = np.asarray(w_radps, dtype=float)
    H, H_fit = np.asarray(H), np.asarray(H_fit)
    fig, (ag, ap) = plt.subplots(2, 1, figsize=(6.5, 5), sharex=True)
    ag.semilogx(w, 20 * np.log10(np.abs(H)), "o", ms=4, label="measured")
    ag.semilogx(w, 20 * np.log10(np.abs(H_fit)), "-", lw=1.2, label="LOES fit")
    ag.set_ylabel("gain [dB]")
    ag.legend(loc="best")
    ap.semilogx(w, np.degrees(np.unwrap(np.angle(H))), "o", ms=4)
    ap.semilogx(w, np.degrees(np.unwrap(np.angle(H_fit))), "-", lw=1.2)
    ap.set_ylabel("phase [deg]")
    ap.set_xlabel("frequency [rad/s]")
    ag.set_title(title)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return Path(path)


# ---------------------------------------------------------------- sweeps (flightmfsmc.sweep)
def metric_label(metric):
    """A sweep column such as ``p_radps.max_error_pct`` for people: ``p: max error [%]``."""
    signal, _, m = metric.partition(".")
    if not m:
        return metric.replace("_", " ")
    for suffix, unit in (("_pct", "%"), ("_s", "s")):
        if m.endswith(suffix):
            return f"{split_name(signal)[0]}: {m[:-len(suffix)].replace('_', ' ')} [{unit}]"
    return f"{split_name(signal)[0]}: {m.replace('_', ' ')}"


def sweep_histogram_figure(hist, metric, path, title=""):
    """Histogram of one sweep metric from its bins (rows of ``histograms.csv``: bin_low, bin_high, count) as a PNG."""
    fig, ax = plt.subplots(figsize=(6, 3.5))
    lo, hi, n = (np.asarray(hist[c], dtype=float) for c in ("bin_low", "bin_high", "count"))
    ax.bar(lo, n, width=hi - lo, align="edge", color="tab:blue", edgecolor="white")
    ax.set_xlabel(metric_label(metric))
    ax.set_ylabel("runs")
    ax.yaxis.set_major_locator(MaxNLocator(integer=True))   # counts: whole runs on the axis
    ax.set_title(title or f"{metric} over the sweep")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return Path(path)


def sweep_envelope_figure(env, signal, path, title=""):
    """Median and 5-95 % band of a signal over a sweep's runs (columns ``<signal>_p5/_p50/_p95`` of ``envelopes.csv``)."""
    fig, ax = plt.subplots(figsize=(7, 3.5))
    t = env["t_s"]
    ax.fill_between(t, env[f"{signal}_p5"], env[f"{signal}_p95"], color="tab:blue", alpha=0.25, label="5-95 %")
    ax.plot(t, env[f"{signal}_p50"], color="tab:blue", lw=1.2, label="median")
    ref = f"{signal}_ref_p50"
    if ref in env:
        ax.plot(t, env[ref], "k--", lw=1.0, label="desired (median)")
    ax.set_xlabel("t [s]")
    ax.set_ylabel(_label(signal))
    ax.set_title(title or f"{signal} over the sweep")
    ax.legend(loc="best")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return Path(path)
