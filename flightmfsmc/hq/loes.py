"""Low-order equivalent system (LOES) fits of frequency-response samples.

Owns the spec's LOES cost (``J = sum (gain error dB)^2 + PHASE_WEIGHT sum (phase error deg)^2``,
reported as ``20 J / n``, with its fit band and quality thresholds) and the two fits:
:func:`fit_roll_loes` (``K e^(-tau s) / (s + 1/T_R)``) and :func:`fit_second_order_loes` (``K wn^2
e^(-tau s) / (s^2 + 2 zeta wn s + wn^2)``), by ``scipy.optimize.least_squares``.  It fits arrays
and must not import the other :mod:`flightmfsmc.hq` modules (Levels are looked up by the callers),
a scenario or a run.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["PHASE_WEIGHT", "LOES_BAND_RADPS", "LOES_COST_GOOD", "LOES_COST_ACCEPTABLE", "fit_roll_loes",
           "fit_second_order_loes"]

# LOES cost: J = sum (gain error dB)^2 + PHASE_WEIGHT sum (phase error deg)^2, reported as 20 J / n
PHASE_WEIGHT = 0.0175
LOES_BAND_RADPS = (0.1, 10.0)
LOES_COST_GOOD, LOES_COST_ACCEPTABLE = 10.0, 100.0


def _first_order(x, w):
    """Gain (dB) and phase (deg) of ``K e^(-tau s)/(s + 1/T)``, x = (ln K, ln T, tau)."""
    lnK, lnT, tau = x
    a = math.exp(-lnT)
    gain = 20.0 * lnK / math.log(10.0) - 10.0 * np.log10(w * w + a * a)
    phase = np.degrees(-np.arctan2(w, a) - tau * w)
    return gain, phase


def _second_order(x, w):
    """Gain (dB) and phase (deg) of ``K wn^2 e^(-tau s)/(s^2 + 2 zeta wn s + wn^2)``, x = (ln K, ln wn, zeta, tau)."""
    lnK, lnwn, zeta, tau = x
    wn = math.exp(lnwn)
    re, im = wn * wn - w * w, 2.0 * zeta * wn * w
    gain = 20.0 * lnK / math.log(10.0) + 20.0 * np.log10(wn * wn) - 10.0 * np.log10(re * re + im * im)
    phase = np.degrees(-np.arctan2(im, re) - tau * w)
    return gain, phase


def _prepare(w, H, band):
    w = np.atleast_1d(np.asarray(w, dtype=float))
    H = np.atleast_1d(np.asarray(H, dtype=complex))
    if w.shape != H.shape:
        raise ValueError(f"w and H must have the same shape, got {w.shape} and {H.shape}")
    if band is not None:
        lo, hi = band
        keep = (w >= lo * (1 - 1e-12)) & (w <= hi * (1 + 1e-12))
        w, H = w[keep], H[keep]
    order = np.argsort(w)
    w, H = w[order], H[order]
    if w.size < 4:
        raise ValueError(f"need at least 4 frequency samples in the band {band} rad/s, got {w.size}")
    if not (np.all(np.isfinite(H)) and np.all(H != 0) and np.all(w > 0)):
        raise ValueError("H must be finite and non-zero at positive frequencies")
    # sign from the lowest frequency (a LOES has a positive gain K): a reversed channel is flipped
    sign = -1.0 if H[0].real < 0 else 1.0
    Hs = sign * H
    phase = np.degrees(np.unwrap(np.angle(Hs)))
    phase -= 360.0 * np.round(phase[0] / 360.0)
    return w, H, sign, 20.0 * np.log10(np.abs(Hs)), phase


def _fit(model, starts, lower, upper, w, gain_db, phase_deg, n_refine):
    from scipy.optimize import least_squares

    sw = math.sqrt(PHASE_WEIGHT)

    def resid(x):
        g, p = model(x, w)
        return np.concatenate([g - gain_db, sw * (p - phase_deg)])

    lower, upper = np.asarray(lower, float), np.asarray(upper, float)
    scored = []
    for x0 in starts:
        x0 = np.clip(np.asarray(x0, dtype=float), lower, upper)
        # the gain offset is linear in ln K: start at its optimum
        g, _ = model(x0, w)
        x0[0] += float(np.mean(gain_db - g)) * math.log(10.0) / 20.0
        x0 = np.clip(x0, lower, upper)
        scored.append((float(np.sum(resid(x0) ** 2)), x0))
    scored.sort(key=lambda s: s[0])
    best = None
    for _, x0 in scored[:n_refine]:
        r = least_squares(resid, x0, bounds=(lower, upper), method="trf", x_scale="jac",
                          xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=4000)
        if best is None or r.cost < best.cost:
            best = r
    g, p = model(best.x, w)
    return best, g - gain_db, p - phase_deg


def _result(form, params, w, H, sign, gain_err, phase_err, best, H_fit):
    J = float(np.sum(gain_err ** 2) + PHASE_WEIGHT * np.sum(phase_err ** 2))
    n = int(w.size)
    out = {"form": form, **params, "cost": 20.0 * J / n, "J": J, "n": n,
           "w_radps": w, "H": H, "H_fit": H_fit, "gain_error_db": gain_err, "phase_error_deg": phase_err,
           "success": bool(best.success), "nfev": int(best.nfev)}
    out["sign"] = sign
    return out


def fit_roll_loes(w_radps, H, band=LOES_BAND_RADPS, tau_bounds_s=(0.0, 1.0), n_refine=6):
    """Fit the roll LOES ``K e^(-tau s) / (s + 1/T_R)`` to frequency-response samples.

    Minimizes the spec's cost ``J = sum (gain error dB)^2 + 0.0175 sum (phase
    error deg)^2`` (section "Low-order equivalent systems (LOES)") with
    ``scipy.optimize.least_squares`` from the best few of a grid of starting
    values (``T_R`` 0.03-10 s, ``tau`` 0-0.3 s, ``K`` at its optimum for each).
    The data phase is unwrapped and taken within +-180 deg at the lowest
    frequency; a response whose real part is negative there is fitted with
    its sign reversed and reported with a negative ``K``.

    Parameters
    ----------
    w_radps : array_like
        Frequencies (rad/s).
    H : array_like of complex
        Response samples at ``w_radps`` (e.g. p/p_cmd, (rad/s)/(rad/s)).
    band : tuple of float or None
        Frequencies used (rad/s), the spec's 0.1-10 by default; ``None`` for all.
    tau_bounds_s : tuple of float
        Bounds of the equivalent delay (s).
    n_refine : int
        Number of starting points refined by least squares.

    Returns
    -------
    dict
        ``K`` (numerator gain, unit of ``H`` times rad/s), ``T_R_s`` (s),
        ``tau_s`` (s), ``dc_gain`` (``K T_R``), ``cost`` (``20 J / n``; below
        about 10 very good, below about 100 acceptable), ``J``, ``n``,
        ``w_radps``, ``H`` (the samples fitted), ``H_fit`` (the LOES at those
        frequencies), ``gain_error_db``, ``phase_error_deg`` (fit minus data),
        ``success``, ``nfev``, ``form`` (``"first_order"``).
    """
    w, Hb, sign, gain_db, phase_deg = _prepare(w_radps, H, band)
    lo_tau, hi_tau = tau_bounds_s
    starts = [(0.0, math.log(T), tau) for T in (0.03, 0.1, 0.3, 1.0, 3.0, 10.0)
              for tau in (lo_tau, 0.03, 0.1, 0.3)]
    lower = (-np.inf, math.log(1e-4), lo_tau)
    upper = (np.inf, math.log(1e4), hi_tau)
    best, ge, pe = _fit(_first_order, starts, lower, upper, w, gain_db, phase_deg, n_refine)
    lnK, lnT, tau = best.x
    K, T = sign * math.exp(lnK), math.exp(lnT)
    H_fit = K * np.exp(-1j * w * tau) / (1j * w + 1.0 / T)
    return _result("first_order", {"K": K, "T_R_s": T, "tau_s": float(tau), "dc_gain": K * T},
                   w, Hb, sign, ge, pe, best, H_fit)


def fit_second_order_loes(w_radps, H, band=LOES_BAND_RADPS, tau_bounds_s=(0.0, 1.0), zeta_bounds=(0.0, 20.0),
                          n_refine=8):
    """Fit ``K wn^2 e^(-tau s) / (s^2 + 2 zeta wn s + wn^2)`` to frequency-response samples.

    The equivalent Dutch roll (``zeta``, ``wn``) and delay of a yaw-rate
    response r/r_cmd.  Same cost, phase handling and optimizer as
    :func:`fit_roll_loes`; starting values on a grid of ``wn`` (0.2-20 rad/s),
    ``zeta`` (0.05-2) and ``tau`` (0-0.3 s).

    Parameters
    ----------
    w_radps : array_like
        Frequencies (rad/s).
    H : array_like of complex
        Response samples.
    band : tuple of float or None
        Frequencies used (rad/s), default 0.1-10.
    tau_bounds_s : tuple of float
        Bounds of the delay (s).
    zeta_bounds : tuple of float
        Bounds of the damping ratio.
    n_refine : int
        Number of starting points refined by least squares.

    Returns
    -------
    dict
        ``K`` (DC gain, unit of ``H``), ``zeta``, ``wn_radps``, ``tau_s``,
        ``cost`` (``20 J / n``), ``J``, ``n``, ``w_radps``, ``H``, ``H_fit``,
        ``gain_error_db``, ``phase_error_deg``, ``success``, ``nfev``, ``form``
        (``"second_order"``).
    """
    w, Hb, sign, gain_db, phase_deg = _prepare(w_radps, H, band)
    lo_tau, hi_tau = tau_bounds_s
    starts = [(0.0, math.log(wn), z, tau) for wn in np.geomspace(0.2, 20.0, 9)
              for z in (0.05, 0.2, 0.5, 0.9, 2.0) for tau in (lo_tau, 0.05, 0.2)]
    lower = (-np.inf, math.log(1e-3), zeta_bounds[0], lo_tau)
    upper = (np.inf, math.log(1e3), zeta_bounds[1], hi_tau)
    best, ge, pe = _fit(_second_order, starts, lower, upper, w, gain_db, phase_deg, n_refine)
    lnK, lnwn, zeta, tau = best.x
    K, wn = sign * math.exp(lnK), math.exp(lnwn)
    s = 1j * w
    H_fit = K * wn * wn * np.exp(-s * tau) / (s * s + 2.0 * zeta * wn * s + wn * wn)
    return _result("second_order", {"K": K, "zeta": float(zeta), "wn_radps": wn, "tau_s": float(tau)},
                   w, Hb, sign, ge, pe, best, H_fit)
