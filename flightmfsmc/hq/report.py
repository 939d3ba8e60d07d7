"""The handling-quality table of ``flightmfsmc hq``: rows, overall Level and the files ``hq.md``, ``hq.csv``.

Owns :class:`HQReport`, the table's columns (:data:`ROW_KEYS`), the rows of the open-loop modes and
of the closed-loop fits, the choice of what a target file is (linear aircraft, JSBSim aircraft or
scenario), :func:`write_hq_files` and :func:`hq_report`, which puts the other :mod:`flightmfsmc.hq`
modules together.  It is the top of the package: nothing in :mod:`flightmfsmc.hq` imports it.  It
must not import matplotlib (the Bode figures are drawn by :mod:`flightmfsmc.plotting` from the
arrays it returns) nor jsbsim, nor parse command lines.
"""
from __future__ import annotations

import csv
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .criteria import (SPEC, SPIRAL_T2_MIN_S, TIME_DELAY_MAX_S, check_category, check_class, dutch_roll_criteria,
                       roll_mode_limits, time_to_bank_requirement)
from .experiments import closed_loop_hq_from_run, closed_loop_time_to_bank, load_config, rate_axis
from .loes import LOES_COST_ACCEPTABLE, LOES_COST_GOOD
from .open_loop import open_loop_hq, state_index

__all__ = ["HQReport", "ROW_KEYS", "write_hq_files", "hq_report"]


@dataclass
class HQReport:
    """What :func:`hq_report` returns.

    Attributes
    ----------
    target : str
        The file scored.
    kind : str
        ``"linear_model"``, ``"jsbsim_aircraft"`` or ``"scenario"``.
    cls, category : str
    rows : list of dict
        The table (keys :data:`ROW_KEYS`), as written to ``hq.csv``.
    level : int or None
        Worst Level over the rows; for a scenario, over the closed-loop and
        time-to-bank rows (its plant's open-loop rows are for reference).
    open_loop : dict or None
        :func:`open_loop_hq` of the model (of a scenario's linear plant too).
    closed_loop : dict
        Channel name -> :func:`closed_loop_hq_from_run` result (with the Bode
        arrays ``fit["w_radps"]``, ``fit["H"]``, ``fit["H_fit"]``).
    time_to_bank : dict or None
        :func:`closed_loop_time_to_bank` result.
    files : dict
        ``"md"`` and ``"csv"`` paths when written.
    wall_s : float
        Wall time of the whole report (s).
    """

    target: str
    kind: str
    cls: str
    category: str
    rows: list
    level: int | None
    open_loop: dict | None = None
    closed_loop: dict = field(default_factory=dict)
    time_to_bank: dict | None = None
    files: dict = field(default_factory=dict)
    wall_s: float = 0.0


ROW_KEYS = ("section", "quantity", "value", "unit", "requirement", "level", "fit_cost", "note")


def _row(section, quantity, value, unit="", requirement="", level=None, fit_cost=None, note=""):
    return {"section": section, "quantity": quantity, "value": value, "unit": unit, "requirement": requirement,
            "level": level, "fit_cost": fit_cost, "note": note}


def _lims(limits, op):
    return f"{op} " + " / ".join(f"{v:g}" for v in limits) + " (L1/L2/L3)"


def _open_loop_rows(hq, section):
    m, c, cat = hq["modes"], hq["cls"], hq["category"]
    rows = []
    if m["roll_tau_s"] is not None:
        rows.append(_row(section, "roll-mode time constant tau_R", m["roll_tau_s"], "s",
                         _lims(roll_mode_limits(c, cat), "<="), hq["levels"]["roll"],
                         note="table: roll-mode time constant"))
    if hq["dutch_roll"] is not None:
        dr = hq["dutch_roll"]
        mins = dr["minimums"]
        rows.append(_row(section, "Dutch roll damping zeta_d", m["dutch_roll_zeta"], "",
                         _lims([r[0] for r in mins], ">="), dr["zeta_level"], note="table: Dutch roll minimums"))
        rows.append(_row(section, "Dutch roll frequency w_nd", m["dutch_roll_wn_radps"], "rad/s",
                         _lims([r[2] for r in mins], ">="), dr["wn_level"], note="table: Dutch roll minimums"))
        x = dr["x_radps2"]
        raise_note = (f"w_nd^2 |phi/beta|_d = {x:.3g} (rad/s)^2" + (" > 20: minimums raised" if x > 20 else " <= 20")
                      if x is not None else "no |phi/beta|_d: no raise")
        rows.append(_row(section, "Dutch roll zeta_d w_nd", dr["zeta_wn_radps"], "rad/s",
                         _lims([r[1] for r in mins], ">="), dr["zeta_wn_level"], note=raise_note))
        if hq["phi_beta_ratio"] is not None:
            rows.append(_row(section, "Dutch roll |phi/beta|_d", hq["phi_beta_ratio"], "rad/rad",
                             note="eigenvector of the Dutch roll"))
        rows.append(_row(section, "Dutch roll (all minimums)", None, "", "", dr["level"]))
    if m["spiral_eigenvalue_ps"] is not None:
        t2 = m["spiral_time_to_double_s"]
        lims = SPIRAL_T2_MIN_S[cat]
        note = (f"unstable, lambda = {m['spiral_eigenvalue_ps']:.5g} 1/s" if t2 is not None
                else f"stable, lambda = {m['spiral_eigenvalue_ps']:.5g} 1/s (Level 1)")
        rows.append(_row(section, "spiral time to double", t2 if t2 is not None else math.inf, "s",
                         _lims(lims, ">="), hq["levels"]["spiral"], note=note))
    rows.append(_row(section, "open-loop overall", None, "", "", hq["level"], note="worst of the modes"))
    return rows


def _closed_loop_rows(res, c, cat):
    fit = res["fit"]
    section = f"closed loop {res['y']}/cmd ({res['channel']})"
    ref = "pilot command (before the command filter)" if res["reference"] == "pilot" else "filtered desired rate"
    note = f"LOES fit 0.1-10 rad/s, y_cmd = {ref}, sweep amplitude {res['amplitude']:.4g}"
    if res["amplitude_halvings"]:
        note += f" (halved {res['amplitude_halvings']} x against actuator saturation)"
    if res["saturated"]:
        note += f"; still saturated: {res['saturated']}"
    rows = []
    if res["form"] == "first_order":
        rows.append(_row(section, "equivalent roll-mode time constant T_R", fit["T_R_s"], "s",
                         _lims(roll_mode_limits(c, cat), "<="), res["levels"]["roll_mode"], fit["cost"], note))
        rows.append(_row(section, "LOES gain K (K e^-tau s/(s + 1/T_R))", fit["K"], "1/s", fit_cost=fit["cost"],
                         note=f"DC gain K T_R = {fit['dc_gain']:.4g}"))
    else:
        lv = dutch_roll_criteria(fit["zeta"], fit["wn_radps"], c, cat)
        mins = lv["minimums"]
        rows.append(_row(section, "equivalent damping zeta", fit["zeta"], "", _lims([r[0] for r in mins], ">="),
                         lv["zeta_level"], fit["cost"], note))
        rows.append(_row(section, "equivalent frequency w_n", fit["wn_radps"], "rad/s",
                         _lims([r[2] for r in mins], ">="), lv["wn_level"], fit["cost"]))
        rows.append(_row(section, "equivalent zeta w_n", lv["zeta_wn_radps"], "rad/s",
                         _lims([r[1] for r in mins], ">="), lv["zeta_wn_level"], fit["cost"],
                         "Dutch roll minimums without the |phi/beta| raise"))
        rows.append(_row(section, "LOES DC gain K", fit["K"], "", fit_cost=fit["cost"]))
    rows.append(_row(section, "equivalent time delay tau", fit["tau_s"], "s", _lims(TIME_DELAY_MAX_S, "<="),
                     res["levels"]["time_delay"], fit["cost"],
                     "spec: equivalent time delay (roll)" + ("" if res["form"] == "first_order"
                                                              else ", applied to yaw")))
    quality = ("very good" if fit["cost"] < LOES_COST_GOOD else "acceptable" if fit["cost"] < LOES_COST_ACCEPTABLE
               else "poor: the Levels are doubtful")
    rows.append(_row(section, "LOES fit cost 20 J/n", fit["cost"], "", "< 10 very good, < 100 acceptable", None,
                     fit["cost"], quality))
    rows.append(_row(section, "closed-loop overall", None, "", "", res["level"], fit["cost"],
                     f"sweep run {res['wall_s']:.2f} s wall"))
    return rows


def _classify_target(path):
    from ..errors import ScenarioError
    from ..scenario import read_toml

    if not Path(path).is_file():
        raise ScenarioError(path, None, "an existing linear aircraft, JSBSim aircraft or scenario file")
    doc = read_toml(path)
    if "model" in doc:
        return "linear_model"
    if "jsbsim" in doc:
        return "jsbsim_aircraft"
    if "plant" in doc or "extends" in doc:
        return "scenario"
    raise ScenarioError(path, None, "a linear aircraft file ([model]), a JSBSim aircraft file ([jsbsim]) or a "
                        "scenario file ([plant], [channels], [controller])", sorted(doc))


def _fmt(v):
    if v is None:
        return ""
    if isinstance(v, float):
        if math.isnan(v):
            return "NaN"
        if math.isinf(v):
            return "inf"
        return f"{v:.4g}"
    return str(v)


def write_hq_files(report, out_dir):
    """Write ``hq.md`` and ``hq.csv`` of an :class:`HQReport` into ``out_dir``; return their paths."""
    d = Path(out_dir)
    d.mkdir(parents=True, exist_ok=True)
    csv_path, md_path = d / "hq.csv", d / "hq.md"
    with csv_path.open("w", newline="") as f:
        wr = csv.DictWriter(f, fieldnames=ROW_KEYS)
        wr.writeheader()
        for r in report.rows:
            wr.writerow({k: ("" if r[k] is None else repr(r[k]) if isinstance(r[k], float) else r[k])
                         for k in ROW_KEYS})
    lines = [f"# Handling qualities: {Path(report.target).name}", "",
             f"Target: `{report.target}` ({report.kind.replace('_', ' ')}); Class {report.cls}, "
             f"Category {report.category}; criteria: {SPEC}.", "",
             f"Overall Level: **{report.level if report.level is not None else '-'}** "
             "(4 means worse than Level 3"
             + ("; closed loop and time to bank, the plant's open-loop rows are for reference" if
                report.kind == "scenario" else "") + ").", "",
             "| " + " | ".join(ROW_KEYS) + " |", "|" + "---|" * len(ROW_KEYS)]
    for r in report.rows:
        lines.append("| " + " | ".join(_fmt(r[k]).replace("|", "\\|") for k in ROW_KEYS) + " |")
    lines += ["", "Levels: a value exactly on a boundary meets that Level. Class II reads as II-L where the "
              "tables split it.", ]
    if report.closed_loop:
        lines.append("Closed loop: H = y / y_cmd from a log frequency sweep run on one channel (the others "
                     "commanded to zero), y_cmd the pilot command before the scenario's command filter, fitted "
                     "with the LOES of the spec (J = sum dB^2 + 0.0175 sum deg^2, reported as 20 J/n).")
    lines.append("")
    md_path.write_text("\n".join(lines))
    return {"md": md_path, "csv": csv_path}


def hq_report(target, cls="II", category="A", out_dir=None, *, overrides=(), duration_s=120.0, n_freq=30,
              bank=True):
    """Handling-quality table of a linear aircraft, a JSBSim aircraft or a scenario.

    * Linear aircraft file (``[model]``, e.g. ``aircraft/thesis_lateral.toml``):
      the open-loop modes and Levels (:func:`open_loop_hq`).
    * JSBSim aircraft file (``[jsbsim]``): linearized at its trim point with
      :func:`flightmfsmc.linearize.linearize`, then as a linear model.
    * Scenario file: the closed-loop LOES of every roll-rate (p...) and
      yaw-rate (r...) channel from a sweep run each
      (:func:`closed_loop_hq_from_run`, y_cmd the pilot command before the
      command filter), the time to bank through the table's angle (0 to 45 deg
      for Class II) when the plant has a bank-angle output and the class is
      covered by the table (:func:`closed_loop_time_to_bank`), and the
      open-loop modes of the plant when it is a 4-state lateral linear model.
      A run that stops early gives a row with the reason instead of numbers.

    Parameters
    ----------
    target : str or Path
        The file.
    cls : {"I", "II", "II-C", "II-L", "III", "IV"}
        Aircraft class (default II: business jets).
    category : {"A", "B", "C"}
        Flight-phase category (default A).
    out_dir : str or Path, optional
        When given, ``hq.md`` and ``hq.csv`` are written there (created if needed).
    overrides : sequence of str
        Scenario overrides (``key.path=value``) for every run.
    duration_s : float
        Sweep length (s).
    n_freq : int
        Frequencies of the LOES fits.
    bank : bool
        Run the time-to-bank step (scenarios).

    Returns
    -------
    HQReport
        ``rows`` (the table), ``level`` (worst; for a scenario, of the closed
        loop and time to bank), the results behind them and the files written.

    Raises
    ------
    flightmfsmc.errors.ScenarioError
        Missing or unreadable file, a file of another kind, bad overrides.
    ValueError
        Unknown class or category.
    """
    t0 = time.perf_counter()
    c, cat = check_class(cls), check_category(category)
    path = Path(target)
    kind = _classify_target(path)
    rows, open_hq, closed, bank_res = [], None, {}, None
    if kind in ("linear_model", "jsbsim_aircraft"):
        if kind == "linear_model":
            from ..plants.linear import load_linear_model

            model = load_linear_model(path)
        else:
            from ..linearize import linearize

            model = linearize(path)
        open_hq = open_loop_hq(model, cls, cat)
        rows += _open_loop_rows(open_hq, "open loop")
    else:
        from .. import scenario as scn

        cfg, spath = load_config(path, overrides)
        setup = scn.build(cfg, spath)
        plant = setup.plant
        A = getattr(plant, "A", None)
        states = list(getattr(plant, "state_names", ()))
        if A is not None and np.shape(A) == (4, 4) and state_index(states, "beta") is not None \
                and state_index(states, "phi") is not None:
            open_hq = open_loop_hq({"A": A, "states": states}, cls, cat)
            rows += _open_loop_rows(open_hq, f"open loop (plant {getattr(plant, 'name', '')})")
        for name, ch in cfg["channels"].items():
            if rate_axis(ch["y"]) is None:
                continue
            section = f"closed loop {ch['y']}/cmd ({name})"
            try:
                res = closed_loop_hq_from_run(path, name, overrides, duration_s=duration_s, n_freq=n_freq,
                                              cls=cls, category=cat)
            except RuntimeError as exc:
                rows.append(_row(section, "sweep run", None, note=str(exc)))
                continue
            closed[name] = res
            rows += _closed_loop_rows(res, c, cat)
        phis = [o for o in plant.output_names if o == "phi" or o.startswith("phi_")]
        has_roll = any(rate_axis(ch["y"]) == "roll" for ch in cfg["channels"].values())
        if bank and phis and has_roll:
            try:
                time_to_bank_requirement(cls, cat)
            except ValueError as exc:
                rows.append(_row("time to bank", "time to bank", None, note=str(exc)))
            else:
                bank_res = closed_loop_time_to_bank(path, overrides, cls=cls, category=cat)
                note = (f"roll-rate command step {bank_res['rate_cmd_radps']:.3g} rad/s "
                        f"({math.degrees(bank_res['rate_cmd_radps']):.3g} deg/s), run {bank_res['status']}")
                if bank_res["reason"]:
                    note += f" ({bank_res['reason']})"
                rows.append(_row("time to bank", f"time to bank 0 -> {bank_res['bank_deg']:g} deg",
                                 bank_res["time_s"], "s", _lims(bank_res["limits_s"], "<="), bank_res["level"],
                                 note=note))
    # a scenario is scored on its closed loop; the open-loop rows of its plant are for reference
    scored = [r for r in rows if kind != "scenario" or not r["section"].startswith("open loop")]
    levels = [r["level"] for r in scored if r["level"] is not None]
    report = HQReport(str(path), kind, cls, cat, rows, max(levels) if levels else None, open_hq, closed, bank_res)
    if out_dir is not None:
        report.files = write_hq_files(report, out_dir)
    report.wall_s = time.perf_counter() - t0
    return report
