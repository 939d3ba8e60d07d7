"""Figures of a run: the only module that imports matplotlib.

Owns the per-run PNG set (tracking of the rate and its derivative, control
inputs, s against +-phi and the sliding condition, b_hat against the true b
with the estimator's gain and forgetting factor) and the overlay figure of
the report.  It reads a log DataFrame by the column naming convention of
:mod:`flightmfsmc.simulation` and must not run simulations.
"""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

plt.rcParams.update({"figure.dpi": 110, "axes.grid": True, "grid.alpha": 0.3, "font.size": 9,
                     "legend.fontsize": 8, "axes.titlesize": 10})


__all__ = ["FIGURE_FORMATS", "UNITS", "unit_text", "split_name", "tracking_figure", "control_figure", "sliding_figure", "estimator_figure", "bmatrix_figure",
           "write_run_figures", "overlay_figure", "bode_fit_figure", "sweep_histogram_figure",
           "sweep_envelope_figure"]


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


UNITS = {"radps2": "rad/s²", "radps": "rad/s", "radpss": "rad/s·s", "rad": "rad", "degps": "deg/s", "deg": "deg",
         "nd": "-", "ps": "1/s", "mps": "m/s", "mps2": "m/s²", "m": "m", "s": "s", "pct": "%", "kg": "kg",
         "N": "N", "ndps": "1/s", "ndps2": "1/s²"}


NAME_SUFFIXES = {"cmd": "command", "ref": "reference", "meas": "measured", "plant": "at the plant"}


def unit_text(tokens):
    """A unit for people from the tokens of a signal name's unit (``["radps2", "per", "rad"]`` -> ``(rad/s²)/rad``).

    ``None`` when the tokens are not a unit (so the name has none).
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
    if any(len(p) != 1 for p in parts):
        return None
    txt = [UNITS[p[0]] for p in parts]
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


def _label(name):
    base, unit = split_name(name)
    return f"{base} [{unit}]" if unit else base


def tracking_figure(log, channels, summary=None, title=""):
    n = len(channels)
    fig, axes = plt.subplots(2, n, figsize=(5.2 * n, 5.5), squeeze=False, sharex=True)
    t = log["t_s"]
    for j, ch in enumerate(channels):
        for i, sig in enumerate((ch["y"], ch["ydot"])):
            ax = axes[i, j]
            ax.plot(t, log[f"{sig}_ref"], "k--", lw=1.2, label="desired")
            ax.plot(t, log[sig], color="tab:blue", lw=1.0, label="actual")
            ax.set_ylabel(_label(sig))
            _mark_stop(ax, summary)
            _mark_excitation(ax, log)
            if i == 0:
                ax.set_title(f"{ch['name']}: {ch['y']}")
                ax.legend(loc="best")
        axes[1, j].set_xlabel("t [s]")
    fig.suptitle(title or "Tracking of the desired output and its derivative")
    fig.tight_layout()
    return fig


def control_figure(log, inputs, summary=None):
    fig, axes = plt.subplots(len(inputs), 1, figsize=(7, 2.4 * len(inputs)), squeeze=False, sharex=True)
    for ax, name in zip(axes[:, 0], inputs):
        ax.plot(log["t_s"], log[f"{name}_cmd"], color="tab:orange", lw=1.0, label="command u")
        ax.plot(log["t_s"], log[name], color="tab:blue", lw=1.0, label="applied position d")
        ax.set_ylabel(_label(name))
        _mark_stop(ax, summary)
        _mark_excitation(ax, log)
        ax.legend(loc="best")
    axes[-1, 0].set_xlabel("t [s]")
    fig.suptitle("Control inputs")
    fig.tight_layout()
    return fig


def sliding_figure(log, channels, summary=None):
    n = len(channels)
    fig, axes = plt.subplots(2, n, figsize=(5.2 * n, 5.5), squeeze=False, sharex=True)
    t = log["t_s"]
    for j, ch in enumerate(channels):
        name = ch["name"]
        s_col, phi_col = _col(log, f"{name}_s_"), _col(log, f"{name}_phi_")
        if s_col is None:
            continue
        ax = axes[0, j]
        ax.fill_between(t, -log[phi_col], log[phi_col], color="tab:green", alpha=0.2, label="+-phi")
        ax.plot(t, log[s_col], color="tab:blue", lw=1.0, label="s")
        ax.set_ylabel(_label(s_col[len(name) + 1:]))
        ax.set_title(f"{name}: s against the boundary layer")
        ax.legend(loc="best")
        _mark_stop(ax, summary)
        ax = axes[1, j]
        ok = log[_col(log, f"{name}_sliding_ok_flag")]
        k = np.arange(1, len(ok) + 1)
        ax.plot(t, 100.0 * np.cumsum(ok) / k, color="tab:purple", lw=1.0, label="share met so far")
        ax.plot(t, 100.0 * ok.rolling(100, min_periods=1).mean(), color="tab:gray", lw=0.8,
                label="share met, 100-sample window")
        ax.set_ylim(-5, 105)
        ax.set_ylabel("sliding condition met [%]")
        ax.set_xlabel("t [s]")
        ax.legend(loc="best")
    fig.suptitle("Sliding condition s sdot <= (phidot - eta)|s| (3.231)")
    fig.tight_layout()
    return fig


def estimator_figure(log, channels, summary=None):
    n = len(channels)
    fig, axes = plt.subplots(3, n, figsize=(5.2 * n, 7), squeeze=False, sharex=True)
    t = log["t_s"]
    for j, ch in enumerate(channels):
        name = ch["name"]
        bh, bt = _col(log, f"{name}_b_hat_"), _col(log, f"{name}_b_true_")
        if bh is None:
            continue
        ax = axes[0, j]
        ax.plot(t, log[bt], "k--", lw=1.2, label="true b")
        ax.plot(t, log[bh], color="tab:blue", lw=1.0, label="b_hat")
        ax.set_ylabel(_label(bh[len(name) + 1:]).replace("b hat", "b, estimate and true"))
        ax.set_title(f"{name}: input-influence gain")
        ax.legend(loc="best")
        _mark_stop(ax, summary)
        lf, pc = _col(log, f"{name}_lambda_f_"), _col(log, f"{name}_P_")
        if lf is not None:  # the thesis estimator's state (SISO law only)
            axes[1, j].plot(t, log[lf], color="tab:orange", lw=1.0)
            axes[1, j].set_ylabel("forgetting factor lambda_f [1/s]")
        if pc is not None:
            axes[2, j].plot(t, log[pc], color="tab:green", lw=1.0)
            axes[2, j].set_ylabel("estimator gain P [-]")
        axes[2, j].set_xlabel("t [s]")
    fig.suptitle("b_hat against the true b (thesis estimator 3.228-3.236: lambda_f and P)")
    fig.tight_layout()
    return fig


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
        ax.set_title(entry.replace("_by_", " / "), fontsize=9)
        ax.legend(loc="best", fontsize=8)
        _mark_stop(ax, summary)
    if ident:
        ax = axes[m, 0]
        ax.semilogy(t, log[ident], color="tab:green", lw=1.0)
        ax.set_ylabel("trace P [-]")
        ax.set_xlabel("t [s]")
        ax = axes[m, min(1, m - 1)]
        for c in (c for c in log.columns if c.startswith("id_pred_err_")):
            ax.plot(t, log[c], lw=0.8, label=c[len("id_pred_err_"):])
        ax.set_ylabel("prediction error")
        ax.set_xlabel("t [s]")
        ax.legend(loc="best", fontsize=8)
    fig.suptitle("Input-influence matrix: B_hat against the true B" + (" (online RLS)" if ident else ""))
    fig.tight_layout()
    return fig


FIGURE_FORMATS = ("png", "svg", "pdf")


def write_run_figures(log, channels, inputs, out_dir, summary=None, title="", formats=("png",), dpi=None):
    """Write ``tracking``, ``control``, ``sliding``, ``estimator`` and, with a ``B_hat`` matrix in the
    log, ``bmatrix`` figures in each of ``formats``; return their paths.

    Parameters
    ----------
    channels : list of dict
        Each with ``name``, ``y``, ``ydot``.
    inputs : list of str
        Plant input names.
    formats : sequence of {"png", "svg", "pdf"}
        File formats (vector formats for print).
    dpi : int, optional
        Resolution of raster formats (default 110).
    """
    bad = [f for f in formats if f not in FIGURE_FORMATS]
    if bad or not formats:
        raise ValueError(f"figure formats must be some of {', '.join(FIGURE_FORMATS)}, got {list(formats)}")
    out_dir = Path(out_dir)
    paths = []
    for fname, fig in (("tracking.png", tracking_figure(log, channels, summary, title)),
                       ("control.png", control_figure(log, inputs, summary)),
                       ("sliding.png", sliding_figure(log, channels, summary)),
                       ("estimator.png", estimator_figure(log, channels, summary)),
                       ("bmatrix.png", bmatrix_figure(log, summary))):
        if fig is None:
            continue
        for fmt in formats:
            p = out_dir / f"{Path(fname).stem}.{fmt}"
            fig.savefig(p, dpi=dpi)
            paths.append(p)
        plt.close(fig)
    return paths


def overlay_figure(runs, signal, path, title=""):
    """Overlay ``signal`` and its reference from several runs (``{label: log}``) into one PNG."""
    fig, ax = plt.subplots(figsize=(7, 3.5))
    ref_drawn = False
    for label, log in runs.items():
        if not ref_drawn and f"{signal}_ref" in log:
            ax.plot(log["t_s"], log[f"{signal}_ref"], "k--", lw=1.2, label="desired")
            ref_drawn = True
        ax.plot(log["t_s"], log[signal], lw=1.0, label=label)
    ax.set_xlabel("t [s]")
    ax.set_ylabel(_label(signal))
    ax.set_title(title)
    ax.legend(loc="best")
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
def sweep_histogram_figure(hist, metric, path, title=""):
    """Histogram of one sweep metric from its bins (rows of ``histograms.csv``: bin_low, bin_high, count) as a PNG."""
    fig, ax = plt.subplots(figsize=(6, 3.5))
    lo, hi, n = (np.asarray(hist[c], dtype=float) for c in ("bin_low", "bin_high", "count"))
    ax.bar(lo, n, width=hi - lo, align="edge", color="tab:blue", edgecolor="white")
    ax.set_xlabel(metric)
    ax.set_ylabel("runs")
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
