"""The verdict of a run: ``"clean"`` or ``"warnings"``, with a sentence per warning.

Owns the rules that say a run that completed still flew badly, so that an
``ok`` status never hides it: a chattering command (chatter index after the
transient window above :data:`CHATTER_MAX`), a surface at its position or
rate limit for more than :data:`LIMIT_PCT_MAX` percent of the run, a
sideslip above :data:`BETA_MAX_DEG` on a coordinated manoeuvre, a channel's
error above the scenario's ``run.target_max_error_pct``, a run that
stopped early, a transient window as long as the run (nothing measured) and a
fault that starts after the run's end, and MFSMC bounds given the wrong way
round (lower above upper, as the 3.3.3 appendix has them).  Its :func:`notes` name what a run did that is
not judged but that a reader of its numbers must know: a large sideslip on an uncoordinated manoeuvre
(commanded by the scenario, as the thesis's r = 0 during a roll) and a command in radians beyond any
surface's travel where no position limit stops it.  It reads only a summary dictionary
(:mod:`flightmfsmc.metrics`) and the resolved scenario; it must not compute metrics or run anything.
"""
from __future__ import annotations

import math

__all__ = ["BETA_MAX_DEG", "CHATTER_MAX", "LIMIT_PCT_MAX", "TRAVEL_MAX_RAD", "notes", "verdict"]

CHATTER_MAX = 1.5
LIMIT_PCT_MAX = 5.0
BETA_MAX_DEG = 5.0
#: a surface command above this (rad, 90 deg) is beyond any control surface's travel
TRAVEL_MAX_RAD = math.pi / 2


def verdict(summary, cfg):
    """``(verdict, warnings)`` of a run.

    Parameters
    ----------
    summary : dict
        The ``summary.json`` dictionary (``status``, ``reason``, ``channels``, ``beta_max_deg``).
    cfg : dict
        The resolved scenario (for the target and which channels are coordinated).

    Returns
    -------
    (str, list of str)
        ``"clean"`` and ``[]``, or ``"warnings"`` and one sentence per finding.
    """
    out = []
    if summary["status"] != "ok":
        out.append(f"the run did not complete: {summary['reason']}")
    target = cfg["run"].get("target_max_error_pct", 0.0)
    for y, m in summary["channels"].items():
        ci, when = m.get("chatter_index_after_transient"), "after the transient window"
        if ci is None:      # nothing after the window (a run that stopped in it, or shorter): the whole run's
            ci, when = m.get("chatter_index"), "over the whole run, which ended within the transient window"
        if ci is not None and ci > CHATTER_MAX:
            out.append(f"{y}: the command {m['input']}_cmd chatters (chatter index {ci:.2f} > {CHATTER_MAX:g} "
                       f"{when})")
        for kind in ("position", "rate"):
            pct = m.get(f"{kind}_limited_pct_whole_run")
            if pct is not None and pct > LIMIT_PCT_MAX:
                out.append(f"{m['input']} is at its {kind} limit {pct:.1f} % of the run (> {LIMIT_PCT_MAX:g} %)")
        err = m.get("max_error_pct")
        if target > 0 and err is not None and err > target:
            out.append(f"{y}: max error {err:.2f} % of the command above the target {target:g} %")
    run = cfg["run"]
    if run["transient_s"] >= run["t_final_s"]:
        out.append(f"nothing was measured: the transient window run.transient_s = {run['transient_s']:g} s is not "
                   f"shorter than the run ({run['t_final_s']:g} s), so no max error exists")
    for i, f in enumerate(cfg.get("faults", ())):
        if f["t_s"] > run["t_final_s"]:
            out.append(f"faults.{i} ({f['type']}) starts at t = {f['t_s']:g} s, after the end of the run "
                       f"({run['t_final_s']:g} s): it never acted")
    out += _swapped_bounds(cfg.get("controller", {}))
    coordinated = any(ch["command"].get("coordination", "none") != "none" for ch in cfg["channels"].values())
    beta = summary.get("beta_max_deg")
    if coordinated and beta is not None and beta > BETA_MAX_DEG:
        out.append(f"sideslip reached {beta:.1f} deg on a coordinated manoeuvre (> {BETA_MAX_DEG:g} deg)")
    return ("warnings" if out else "clean"), out


def notes(summary, cfg):
    """Sentences on what the run did that the verdict does not judge but its numbers depend on.

    Parameters
    ----------
    summary, cfg
        As for :func:`verdict`.

    Returns
    -------
    list of str
        A sideslip above :data:`BETA_MAX_DEG` on a manoeuvre with no coordination (the scenario commands
        it), and each channel whose command in radians exceeded :data:`TRAVEL_MAX_RAD` with no position
        limit on its input.
    """
    out = []
    coordinated = any(ch["command"].get("coordination", "none") != "none" for ch in cfg["channels"].values())
    beta = summary.get("beta_max_deg")
    if not coordinated and beta is not None and beta > BETA_MAX_DEG:
        out.append(f"sideslip reached {beta:.1f} deg (> {BETA_MAX_DEG:g} deg) on an uncoordinated manoeuvre: not "
                   "judged, the scenario commands the yaw rate without the coordinated-turn term")
    act = cfg.get("actuator", {})
    for y, m in summary["channels"].items():
        name, u = m.get("input", ""), m.get("max_abs_u")
        limit = act.get("per_input", {}).get(name, {}).get("position_limit", act.get("position_limit", math.inf))
        if name.endswith("_rad") and u is not None and u > TRAVEL_MAX_RAD and not limit < math.inf:
            out.append(f"{name}_cmd reached {u:.3g} rad ({math.degrees(u):.0f} deg) with no position limit: beyond "
                       "any control surface's travel (actuator.position_limit sets one)")
    return out


def _swapped_bounds(ctrl):
    """Sentences for MFSMC bounds whose lower one exceeds the upper one (beta < 1, as the 3.3.3 appendix has)."""
    out = []
    if ctrl.get("zero_tuning", {}).get("enabled"):
        return out
    if ctrl.get("type") == "mfsmc_siso":
        for name, c in ctrl.items():
            if isinstance(c, dict) and isinstance(c.get("b_upp0"), (int, float)) and isinstance(c.get("b_low0"), (int, float)) \
                    and abs(c["b_low0"]) > abs(c["b_upp0"]):
                out.append(f"controller.{name}: b_low0 = {c['b_low0']:g} exceeds b_upp0 = {c['b_upp0']:g} (beta(0) = "
                           f"{(abs(c['b_upp0']) / abs(c['b_low0'])) ** 0.5:.3g} < 1: the bounds are swapped)")
    elif ctrl.get("type") == "mfsmc_mimo" and ctrl.get("B_upp") is not None and ctrl.get("B_low") is not None:
        try:
            pairs = [(i, j, u, lo) for i, (ru, rl) in enumerate(zip(ctrl["B_upp"], ctrl["B_low"]))
                     for j, (u, lo) in enumerate(zip(ru, rl)) if abs(lo) > abs(u)]
        except TypeError:
            pairs = []
        if pairs:
            i, j, u, lo = pairs[0]
            out.append(f"controller.B_low exceeds B_upp in magnitude at {len(pairs)} entries, first [{i}][{j}]: "
                       f"{lo:g} against {u:g} (beta < 1 there: the bounds are swapped)")
    return out
