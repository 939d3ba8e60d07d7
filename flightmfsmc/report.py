"""The thesis results report behind ``flightmfsmc report``.

Owns the list of thesis cases with their targets, running them (default
scenarios, ``*_as_printed`` variants and the memory-term ablation), and
writing the results as markdown and CSV, optionally into the README between
the ``<!-- report:begin -->`` and ``<!-- report:end -->`` markers.  It must
not change any scenario: it runs the shipped files as they are.
"""
from __future__ import annotations

import csv
import json
import time
from pathlib import Path

from .resources import resource_dir
from .runner import run_scenario
from .tables import fmt_cell, replace_block

# (scenario relative to scenarios/thesis, max_error_pct target (one for every output, or per output) or
# None, what the target says)
__all__ = ["drop_logs", "logs_size", "CASES", "MIMO_VARIANTS", "COMPARISONS", "AS_PRINTED", "ABLATION",
           "CHATTER_TARGET", "run_report", "run_comparisons", "markdown", "write_report"]


CASES = [
    ("3_3_1_b3.toml", 1.0, "<= 1 %"),
    ("3_3_1_b1.toml", 1.0, "<= 1 %"),
    ("3_3_1_bvar.toml", 1.0, "<= 1 %"),
    ("3_3_2.toml", None, "no target"),
    ("3_3_3.toml", 1.0, "<= 1 %"),
    ("3_3_4_roll.toml", 1.0, "<= 1 % on p and r"),
    ("3_3_4_yaw.toml", 5.0, "<= 5 % on p and r"),
    ("3_3_5_const_bl.toml", 1.0, "<= 1 % on both"),
    ("3_3_5_var_bl.toml", 1.0, "<= 1 % on both"),
    ("3_3_6_roll.toml", 1.0, "<= 1 % on p and r"),
    ("3_3_6_yaw.toml", 1.0, "<= 1 % on p and r"),
    ("../jsbsim/global5000_roll_step.toml", 5.0, "<= 5 %"),
    ("../jsbsim/global5000_yaw_step.toml", 5.0, "<= 5 %"),
    ("../jsbsim/b737_roll_step.toml", None, "no target (second aircraft, derived XML copy)"),
    ("../jsbsim/t38_roll_step.toml", None, "no target (derived XML copy)"),
    # zero tuning on the thesis model: within 2x of the tuned 3.3.4 errors (targets per output)
    ("ablation/3_3_4_roll_zero_tuning.toml", {"p_radps": 1.02, "r_radps": 0.70},
     "<= 2x tuned 3_3_4_roll (p 1.02 %, r 0.70 %)"),
    ("ablation/3_3_4_yaw_zero_tuning.toml", {"p_radps": 5.4, "r_radps": 2.7},
     "<= 2x tuned 3_3_4_yaw (p 5.4 %, r 2.7 %)"),
]
# MIMO variants beyond the thesis's setting (no target): the model's real signs, online B_hat
MIMO_VARIANTS = ["3_3_6_roll_true_sign.toml", "3_3_6_roll_true_sign_preserving.toml", "3_3_6_roll_online_B.toml",
                 "3_3_6_yaw_true_sign.toml", "3_3_6_yaw_true_sign_preserving.toml", "3_3_6_yaw_online_B.toml",
                 "ablation/3_3_6_roll_per_channel_beta.toml", "ablation/3_3_6_yaw_per_channel_beta.toml"]
# comparison files (relative to scenarios/compare) whose tables go into the report
COMPARISONS = ["lateral_laws_roll.toml", "lateral_laws_yaw.toml", "roll_step_linear_vs_nonlinear.toml",
               "controllers_roll.toml", "controllers_yaw.toml", "controllers_global5000_roll.toml"]
AS_PRINTED = ["3_3_1_b3_as_printed.toml", "3_3_1_b1_as_printed.toml", "3_3_1_bvar_as_printed.toml",
              "3_3_2_as_printed.toml", "3_3_3_as_printed.toml", "3_3_4_roll_as_printed.toml",
              "3_3_4_yaw_as_printed.toml", "3_3_5_const_bl_as_printed.toml", "3_3_5_var_bl_as_printed.toml",
              "3_3_6_roll_as_printed.toml", "3_3_6_yaw_as_printed.toml"]
ABLATION = ["ablation/3_3_4_roll_command2.toml", "ablation/3_3_4_roll_command1.toml",
            "ablation/3_3_4_roll_actuator2.toml", "ablation/3_3_4_roll_actuator1.toml",
            "ablation/3_3_4_roll_actuator2_nolag.toml", "ablation/3_3_4_roll_actuator1_nolag.toml"]
CHATTER_TARGET = 1.5


def _fmt(x, nd=2):
    return fmt_cell(x, nd)


def _readings(out):
    ctrl = out.setup.config["controller"]
    if "memory" in ctrl:                       # one law over all channels (MIMO)
        return ctrl["memory"]
    vals = {ctrl[ch.name]["memory"] for ch in out.setup.channels}
    return "/".join(sorted(vals))


def _estimator(out):
    """'online RLS' when B_hat is identified, else the thesis estimator's switch per channel."""
    ctrl = out.setup.config["controller"]
    if ctrl.get("zero_tuning", {}).get("enabled"):
        return "zero tuning (online RLS from B = 0)"
    if ctrl.get("identification", {}).get("enabled"):
        return "online RLS"
    if "estimator" not in ctrl.get(out.setup.channels[0].name, {}):
        return "off (constant B_hat)"
    on = {ctrl[ch.name]["estimator"]["enabled"] for ch in out.setup.channels}
    return "on" if on == {True} else ("off" if on == {False} else "mixed")


def _eta(k, n, t0):
    """``"k/n, elapsed E s, about R s left"`` after run ``k`` of ``n`` started at ``t0``."""
    el = time.perf_counter() - t0
    return f"[{k}/{n}, {el:.0f} s, about {el / k * (n - k):.0f} s left]"


def _logs(out_dir):
    return list(Path(out_dir).rglob("log.csv")) + list(Path(out_dir).rglob("log.parquet"))


def logs_size(out_dir):
    """Total size (bytes) of the run logs under ``out_dir``."""
    return sum(p.stat().st_size for p in _logs(out_dir))


def drop_logs(out_dir):
    """Delete the ``log.csv``/``log.parquet`` files under ``out_dir``; return their total size (bytes)."""
    total = logs_size(out_dir)
    for p in _logs(out_dir):
        p.unlink()
    return total


def run_report(out_dir, scenarios_dir=None, figures=False, progress=print, keep_logs=True):
    """Run every report scenario; return the list of row dicts.

    Progress lines carry the run's count and an estimate of the time left. With
    ``keep_logs`` false each run's log is deleted once its row is made (its
    ``summary.json`` and ``meta.json`` stay; the logs of all runs are about 0.7 GB).
    """
    base = Path(scenarios_dir) if scenarios_dir else resource_dir("scenarios") / "thesis"
    out_dir = Path(out_dir)
    rows = []
    groups = [("case", c) for c in CASES] + [("mimo_variant", (s, None, "")) for s in MIMO_VARIANTS] \
        + [("as_printed", (s, None, "stops")) for s in AS_PRINTED] + [("ablation", (s, None, "")) for s in ABLATION]
    t0 = time.perf_counter()
    for k, (group, (rel, target, target_text)) in enumerate(groups, start=1):
        path = base / rel
        run_dir = out_dir / "runs" / Path(rel).with_suffix("").as_posix().replace("/", "__")
        out = run_scenario(path, out_dir=run_dir, figures=figures)
        s = out.summary
        expect = out.setup.config["meta"]["expect"]
        for name, m in s["channels"].items():
            row = {"group": group, "scenario": rel, "title": out.setup.config["meta"]["title"],
                   "memory": _readings(out), "estimator": _estimator(out), "output": name,
                   "status": s["status"], "t_stop_s": s["t_stop_s"] if s["status"] == "stopped" else None,
                   "reason": s["reason"], "expect": expect,
                   "max_error_pct": m["max_error_pct"], "rms_error": m["rms_error"], "max_abs_u": m["max_abs_u"],
                   "chatter_index": m["chatter_index"], "sliding_condition_pct": m.get("sliding_condition_pct"),
                   "b_hat_final": m.get("b_hat_final"), "b_true_final": m["b_true_final"],
                   "target": target_text, "wall_s": out.wall_s, "t_final_s": s["t_final_s"]}
            row.update(_b_matrix_error(out.log))
            row["verdict"] = _verdict(row, target.get(name) if isinstance(target, dict) else target)
            rows.append(row)
        if not keep_logs:
            drop_logs(run_dir)
        progress(f"{_eta(k, len(groups), t0)} {rel}: {s['status']}" + (f" ({s['reason']})" if s["reason"] else ""))
    return rows


def _b_matrix_error(log):
    """Largest ``|B_hat_ij - B_ij|`` in percent of ``max|B|``, at t = 1 s and at the end (MIMO logs)."""
    hat = [c for c in log.columns if c.startswith("B_hat_")]
    if not hat or any(f"B_true_{c[6:]}" not in log for c in hat):
        return {"B_err_1s_pct": None, "B_err_final_pct": None}
    out = {}
    for key, i in (("B_err_1s_pct", min(len(log) - 1, int((log["t_s"] <= 1.0).sum()) - 1)),
                   ("B_err_final_pct", len(log) - 1)):
        err = max(abs(log[c].iloc[i] - log[f"B_true_{c[6:]}"].iloc[i]) for c in hat)
        scale = max(abs(log[f"B_true_{c[6:]}"].iloc[i]) for c in hat)
        out[key] = 100.0 * err / scale
    return out


def run_comparisons(out_dir, compare_dir=None, progress=print, keep_logs=True):
    """Run the report's comparison files; return ``[(title, markdown table)]`` (logs dropped unless ``keep_logs``)."""
    from .compare import load_compare, markdown, run_compare

    base = Path(compare_dir) if compare_dir else resource_dir("scenarios") / "compare"
    tables = []
    for rel in COMPARISONS:
        cfg, _ = load_compare(base / rel)
        where = Path(out_dir) / "compare" / Path(rel).stem
        rows, _ = run_compare(base / rel, where, progress=progress)
        if not keep_logs:
            drop_logs(where)
        tables.append((rel, markdown(rows, cfg["title"])))
    return tables


def _verdict(row, target):
    if row["group"] == "case":
        if row["status"] != "ok":
            return "MISS (stopped)"
        misses = []
        if target is not None and (row["max_error_pct"] is None or row["max_error_pct"] > target):
            misses.append("error")
        if row["chatter_index"] is None or row["chatter_index"] > CHATTER_TARGET:
            misses.append("chatter")
        return "met" if not misses else "MISS (" + ", ".join(misses) + ")"
    if row["expect"] == "diverges":
        return "stops as expected" if row["status"] == "stopped" else "DID NOT STOP"
    if row["expect"] == "tracks":
        return "tracks" if row["status"] == "ok" else "STOPPED"
    return ""


def markdown(rows):
    """The report as markdown tables."""
    lines = ["## Thesis cases (default scenarios) and the JSBSim aircraft", "",
             "| scenario | memory | estimator | output | status | max error % | RMS error | max abs u "
             "| chatter | sliding cond. % | b_hat / b final | target | verdict |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if r["group"] != "case":
            continue
        bb = f"{_fmt(r['b_hat_final'], 3)} / {_fmt(r['b_true_final'], 3)}"
        lines.append(f"| {r['scenario']} | {r['memory']} | {r['estimator']} | {r['output']} | {r['status']} "
                     f"| {_fmt(r['max_error_pct'], 3)} | {_fmt(r['rms_error'], 4)} | {_fmt(r['max_abs_u'])} "
                     f"| {_fmt(r['chatter_index'], 3)} | {_fmt(r['sliding_condition_pct'], 1)} | {bb} "
                     f"| {r['target']}, chatter <= {CHATTER_TARGET} | {r['verdict']} |")
    lines += ["", "## MIMO law beyond the thesis's setting: real signs, online B_hat, per-channel beta", "",
              "| scenario | estimator | output | status | max error % | RMS error | chatter "
              "| B_hat error at 1 s (% of max abs B) | at the end |",
              "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if r["group"] == "mimo_variant":
            lines.append(f"| {r['scenario']} | {r['estimator']} | {r['output']} | {r['status']} "
                         f"| {_fmt(r['max_error_pct'], 3)} | {_fmt(r['rms_error'], 4)} | {_fmt(r['chatter_index'], 3)} "
                         f"| {_fmt(r['B_err_1s_pct'], 2)} | {_fmt(r['B_err_final_pct'], 2)} |")
    for group, title in (("as_printed", "The thesis's exact settings (`*_as_printed`)"),
                         ("ablation", "Memory-term readings on the 3.3.4 roll step")):
        lines += ["", f"## {title}", "",
                  "| scenario | memory | estimator | status | stopped at t [s] | max error % (p, r) | chatter (p, r) "
                  "| expected | verdict |",
                  "|---|---|---|---|---|---|---|---|---|"]
        seen = {}
        for r in rows:
            if r["group"] == group:
                seen.setdefault(r["scenario"], []).append(r)
        for scen, rs in seen.items():
            r0 = rs[0]
            errs = ", ".join(_fmt(r["max_error_pct"], 3) for r in rs)
            chat = ", ".join(_fmt(r["chatter_index"], 3) for r in rs)
            lines.append(f"| {scen} | {r0['memory']} | {r0['estimator']} | {r0['status']} | {_fmt(r0['t_stop_s'], 3)} "
                         f"| {errs} | {chat} | {r0['expect']} | {r0['verdict']} |")
    return "\n".join(lines) + "\n"


def write_report(rows, out_dir, readme=None, comparisons=()):
    """Write ``report.md``, ``report.csv`` and ``report.json``; update ``readme`` between the markers.

    ``comparisons`` is a list of ``(file, markdown table)`` appended under their own heading.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    md = markdown(rows)
    if comparisons:
        md += "\n## Comparisons (`flightmfsmc compare scenarios/compare/<file>`)\n"
        for rel, table in comparisons:
            md += f"\n`{rel}`\n\n" + table
    (out_dir / "report.md").write_text(md)
    with open(out_dir / "report.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    (out_dir / "report.json").write_text(json.dumps(rows, indent=1) + "\n")
    if readme:
        replace_block(readme, "report", md, f"flightmfsmc report --readme {readme}")
    return md
