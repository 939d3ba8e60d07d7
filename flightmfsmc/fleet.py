"""The fleet evaluation behind ``flightmfsmc fleet``: every fixed-wing aircraft of the jsbsim package, no tuning.

Owns the study that shows where model-free MFSMC holds and where it does not:
for each model of the installed jsbsim package (or a given list) it decides
whether the model is a fixed-wing aircraft (a row with the reason when not),
derives cruise conditions from the model's own data and trims at the first
that JSBSim accepts (a row with JSBSim's words when none does), writes the
aircraft file it used (``aircraft/<model>.toml`` under the output folder, for
a user to adopt), linearizes it and scores its open-loop handling-quality
Levels (MIL-F-8785C, class II, category A), then flies every scenario of
``scenarios/any/`` with the zero-tuning SISO pair (the scenario's own
controller), the zero-tuning MIMO law and the model-based INDI and LQR
baselines (their models from the plant: its trim linearization).  It writes
``fleet.csv`` (one row per aircraft, scenario and controller, appended as
each aircraft finishes, so an interrupted fleet keeps what finished and
``--resume`` goes on from there), ``fleet.md`` and the figure grid
``fleet.png``.  It runs aircraft in parallel on worker processes (a worker
that dies becomes a row with its exit code) or on Dask.  It must not
implement control laws, plants or metrics: it runs scenarios.
"""
from __future__ import annotations

import copy
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

from . import workerpool
from .errors import ScenarioError

__all__ = ["WORKER_DIED", "fleet_headline_markdown", "COLUMNS", "CONTROLLERS", "add_fleet_parser", "fleet_job", "fleet_markdown",
           "fleet_summary_markdown", "main_fleet", "run_fleet", "summarize_fleet"]

#: the controllers every aircraft is flown with: the scenario's own zero-tuning SISO pair, the zero-tuning
#: MIMO law, and the model-based baselines (the shipped presets, whose B_hat / linear model come from the plant)
CONTROLLERS = ("mfsmc_siso", "mfsmc_mimo", "indi", "lqr")


def _model_based(ctrl):
    """Whether the fleet's controller ``ctrl`` (a controller type) is designed on the plant's model."""
    from .controllers import CONTROLLERS as TYPES

    return TYPES[ctrl].model_based


WORKER_DIED = "the worker process died"     # how a row of an aircraft whose worker died begins
COLUMNS = ["aircraft", "trimmed", "reason", "condition", "kind", "hq_level_roll", "hq_level_dutch_roll",
           "hq_level_spiral", "roll_tau_s", "dutch_roll_zeta", "dutch_roll_wn_radps", "scenario", "controller",
           "model_based", "status", "p_max_error_pct", "r_max_error_pct", "beta_max_deg", "chatter_max",
           "limit_time_pct", "verdict", "warnings", "b_p_identified", "b_r_identified", "wall_s"]
HQ_CLASS, HQ_CATEGORY = "II", "A"
TRACE_POINTS = 200


def _controller_table(name, scenario_path):
    if name == "mfsmc_siso":
        return None
    if name == "mfsmc_mimo":
        return {"type": "mfsmc_mimo", "zero_tuning": {"enabled": True}}
    from .compare import preset_controller

    return preset_controller(name, scenario_path)


def _scenario_files(scenarios_dir=None):
    from .resources import resource_dir

    d = Path(scenarios_dir) if scenarios_dir else resource_dir("scenarios") / "any"
    files = sorted(d.glob("*.toml"))
    if not files:
        raise ScenarioError(d, None, "a folder of scenario files (scenarios/any/*.toml)")
    return files


def _with_controller(doc, controller, path):
    """A copy of the scenario document ``doc`` flown by the fleet's ``controller`` (its table, or the scenario's own)."""
    doc = copy.deepcopy(doc)
    table = _controller_table(controller, path)
    if table is not None:
        doc["controller"] = table
    return doc


def _check_overrides(files, controllers, aircraft, overrides):
    """Refuse, before any run, an override that the fleet's runs would refuse (a ScenarioError naming the file,
    the key and the expectation, as ``flightmfsmc run`` gives): each scenario and controller is resolved on the
    first aircraft with and without the overrides; one that fails without them is that aircraft's own
    problem, left to its row."""
    if not overrides:
        return
    from .scenario import apply_overrides, read_scenario, resolve

    for f in files:
        path = Path(f)
        doc = read_scenario(path)
        for ctrl in controllers:
            d = _with_controller(doc, ctrl, path)
            base = [f"plant.aircraft={aircraft}"]
            try:
                resolve(apply_overrides(copy.deepcopy(d), base, path), path)
            except ScenarioError:
                continue
            resolve(apply_overrides(d, base + list(overrides), path), path)


def _run_row(doc, path, aircraft_file, controller, overrides):
    """Fly one scenario document on one aircraft file with one controller; return its row fields."""
    from .runner import run_scenario

    t0 = time.perf_counter()
    try:
        doc = _with_controller(doc, controller, path)
        out = run_scenario(doc, [f"plant.aircraft={aircraft_file}", *overrides], source=path, figures=False)
    except ScenarioError as exc:
        return {"status": "error", "verdict": "warnings", "warnings": str(exc), "wall_s": time.perf_counter() - t0}, None
    except KeyboardInterrupt:
        raise
    except Exception as exc:     # noqa: BLE001 - one aircraft's failure is a row, never the end of the fleet
        return {"status": "error", "verdict": "warnings", "warnings": f"{type(exc).__name__}: {exc}",
                "wall_s": time.perf_counter() - t0}, None
    s = out.summary
    ch = s["channels"]
    chat = [m.get("chatter_index_after_transient") for m in ch.values()]
    lim = [m.get(k) for m in ch.values() for k in ("position_limited_pct_whole_run", "rate_limited_pct_whole_run")]
    zt = s.get("zero_tuning") or {}
    b = {}
    if "channels" in zt:
        b = {"b_p_identified": zt["channels"].get("aileron", {}).get("b_identified"),
             "b_r_identified": zt["channels"].get("rudder", {}).get("b_identified")}
    elif "B_identified" in zt:
        b = {"b_p_identified": zt["B_identified"][0][0], "b_r_identified": zt["B_identified"][1][1]}
    row = {"status": s["status"], "p_max_error_pct": ch.get("p_radps", {}).get("max_error_pct"),
           "r_max_error_pct": ch.get("r_radps", {}).get("max_error_pct"), "beta_max_deg": s.get("beta_max_deg"),
           "chatter_max": max((c for c in chat if c is not None), default=None),
           "limit_time_pct": max((v for v in lim if v is not None), default=None),
           "verdict": s["verdict"], "warnings": "; ".join(s["warnings"]), "wall_s": out.wall_s, **b}
    trace = None
    if "p_radps" in out.log and "p_radps_ref" in out.log:
        step = max(1, len(out.log) // TRACE_POINTS)
        lg = out.log.iloc[::step]
        trace = {"t_s": lg["t_s"].tolist(), "p_radps": lg["p_radps"].tolist(), "p_radps_ref": lg["p_radps_ref"].tolist()}
    return row, trace


def _trimmed_aircraft(name, out_dir):
    """``(aircraft file, condition index, facts, record)`` of the first derived condition that trims.

    ``record`` holds the reason (``trimmed`` False) when the model is left out or no condition trims.
    """
    import tempfile

    from .plants import jsbsim_models as jm
    from .plants import jsbsim_plant as jp

    try:
        facts = jm.model_facts(name)
    except ValueError as exc:
        return None, None, None, {"trimmed": False, "reason": str(exc)}
    ok, why = facts.flyable()
    if not ok:
        return None, None, facts, {"trimmed": False, "reason": f"left out: {why}"}
    errors = []
    for i in range(len(jm.cruise_conditions(facts))):
        table = jm.aircraft_table(name, i)
        try:
            ac = jp.aircraft_from_table(table)
            with tempfile.TemporaryDirectory(prefix="flightmfsmc-fleet-") as tmp:
                jp.new_trimmed_fdm(ac, 0.01, tmp)
        except ScenarioError as exc:
            errors.append(f"condition {i} ({jp.describe_condition(ac) if 'ac' in dir() else i}): {exc.expected}")
            continue
        path = Path(out_dir) / "aircraft" / f"{name}.toml"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(jm.aircraft_toml(table))
        return path, i, facts, {"trimmed": True, "reason": ""}
    return None, None, facts, {"trimmed": False, "reason": "no derived condition trims: " + " | ".join(errors)}


def fleet_job(job):
    """One aircraft: trim, linearize, score, fly every scenario with every controller.

    Parameters
    ----------
    job : dict
        ``aircraft`` (model name), ``out_dir``, ``scenarios`` (paths), ``controllers``, ``overrides``.

    Returns
    -------
    dict
        ``rows`` (dicts with :data:`COLUMNS`) and ``trace`` (the roll-step p tracking of the SISO pair, or None).
    """
    from .hq import open_loop_hq
    from .plants import jsbsim_plant as jp
    from .scenario import read_scenario

    name = job["aircraft"]
    path, cond, facts, rec = _trimmed_aircraft(name, job["out_dir"])
    base = {"aircraft": name, "condition": cond, "kind": facts.kind if facts else None, **rec}
    if path is None:
        return {"rows": [dict(base)], "trace": None}
    try:
        ac = jp.load_aircraft(path)
        lin = jp.lateral_model(jp.guarded_linearization(ac, 0.01), ac)
        hq = open_loop_hq(lin, HQ_CLASS, HQ_CATEGORY)
        m = hq["modes"]
        base.update(hq_level_roll=hq["levels"]["roll"], hq_level_dutch_roll=hq["levels"]["dutch_roll"],
                    hq_level_spiral=hq["levels"]["spiral"], roll_tau_s=m["roll_tau_s"],
                    dutch_roll_zeta=m["dutch_roll_zeta"], dutch_roll_wn_radps=m["dutch_roll_wn_radps"])
    except (ScenarioError, ValueError, np.linalg.LinAlgError) as exc:
        base["reason"] = f"linearization or HQ scoring failed: {exc}"
    rows, trace = [], None
    for spath in job["scenarios"]:
        spath = Path(spath)
        doc = read_scenario(spath)
        for ctrl in job["controllers"]:
            fields, tr = _run_row(doc, spath, path, ctrl, job["overrides"])
            rows.append({**base, "scenario": spath.stem, "controller": ctrl, "model_based": _model_based(ctrl),
                         **fields})
            if spath.stem == "roll_step" and ctrl == "mfsmc_siso":
                trace = tr
    return {"rows": rows, "trace": trace}


def _death_rows(job, code):
    return {"rows": [{"aircraft": job["aircraft"], "trimmed": False, "status": "died",
                      "reason": f"{WORKER_DIED} while flying this aircraft ({workerpool.exit_text(code)})"}],
            "trace": None}


def _run_dask(jobs, workers, on_result):
    try:
        import dask
        from dask.distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise ScenarioError(None, "--backend", "dask installed (pip install 'flightmfsmc[sweep]')", "dask") from None
    with dask.config.set({"distributed.scheduler.worker-saturation": 1.0}):
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None)
    client = Client(cluster)
    try:
        futures = client.map(fleet_job, jobs, pure=False)
        job_of = {f.key: j for f, j in zip(futures, jobs)}
        for fut in as_completed(futures):
            try:
                on_result(fut.result())
            except Exception as exc:  # noqa: BLE001  (a worker death: dask.distributed.KilledWorker)
                on_result(_death_rows(job_of[fut.key], f"dask: {type(exc).__name__}"))
    finally:
        client.close()
        cluster.close()


def run_fleet(out_dir, aircraft=None, backend="processes", workers=None, resume=False, overrides=(),
              scenarios_dir=None, controllers=CONTROLLERS, progress=True, say=None):
    """Run the fleet; write ``fleet.csv``, ``fleet.md``, ``fleet.png``; return the table.

    Parameters
    ----------
    out_dir : str or Path
    aircraft : sequence of str, optional
        Model names (default: every model of the installed jsbsim package).
    backend : {"processes", "dask", "local"}
    workers : int, optional
        Worker processes (default: the CPU count).
    resume : bool
        Keep the aircraft already in ``fleet.csv`` and fly only the others.
    overrides : sequence of str
        ``key=value`` overrides for every run (e.g. ``run.t_final_s=3`` for short manoeuvres).
    """
    from .plants import jsbsim_models as jm

    out = Path(out_dir).resolve()     # aircraft files are named to scenarios elsewhere: absolute
    out.mkdir(parents=True, exist_ok=True)
    say = say or (lambda msg: print(msg, file=sys.stderr))
    names = list(aircraft) if aircraft else jm.installed_models()
    known = set(jm.installed_models())
    for n in names:
        if n not in known:
            raise ScenarioError(None, "--aircraft", "models of the installed jsbsim package (" + ", ".join(sorted(known))
                                + ")", n)
    unknown_ctrl = [c for c in controllers if c not in CONTROLLERS]
    if unknown_ctrl:
        raise ScenarioError(None, "--controllers", "some of " + ", ".join(CONTROLLERS), unknown_ctrl[0])
    files = [str(p) for p in _scenario_files(scenarios_dir)]
    _check_overrides(files, controllers, names[0], overrides)
    csv = out / "fleet.csv"
    done = set()
    if resume and csv.is_file():
        try:
            prev = pd.read_csv(csv)
        except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
            raise ScenarioError(csv, None, f"a fleet table written by 'flightmfsmc fleet' ({exc}); remove it or run "
                                "without --resume", None) from None
        # a row whose worker died is not a result: a resume flies that aircraft again
        died = prev["reason"].astype(str).str.startswith(WORKER_DIED)
        done = set(prev.loc[~died, "aircraft"].astype(str))
        if died.any():          # their rows go; the new ones are appended
            prev.loc[~died].to_csv(csv, index=False)
    else:
        if csv.exists():
            csv.unlink()
        for p in (out / "traces").glob("*.json"):     # a new fleet: no panel of an earlier one in fleet.png
            p.unlink()
    jobs = [{"aircraft": n, "out_dir": str(out), "scenarios": files, "controllers": list(controllers),
             "overrides": list(overrides)} for n in names if n not in done]
    (out / "traces").mkdir(exist_ok=True)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(names), initial=len(names) - len(jobs), unit="aircraft", desc="fleet", file=sys.stderr,
                   dynamic_ncols=True)

    def on_result(res):
        rows = res["rows"]
        df = pd.DataFrame(rows).reindex(columns=COLUMNS)
        df.to_csv(csv, mode="a", header=not csv.is_file(), index=False)
        if res["trace"] is not None:
            (out / "traces" / f"{rows[0]['aircraft']}.json").write_text(json.dumps(res["trace"]))
        if bar is not None:
            bar.update(1)
            bar.set_postfix_str(rows[0]["aircraft"])

    try:
        if backend == "local" or not jobs:
            for j in jobs:
                on_result(fleet_job(j))
        elif backend == "processes":
            workerpool.run_pool(jobs, fleet_job, min(workers or os.cpu_count() or 1, len(jobs)), on_result,
                                _death_rows, describe=lambda j: j["aircraft"], say=say, name="fleet worker process")
        elif backend == "dask":
            _run_dask(jobs, workers or os.cpu_count() or 1, on_result)
        else:
            raise ScenarioError(None, "--backend", "processes, dask or local", backend)
    finally:
        if bar is not None:
            bar.close()
    table = pd.read_csv(csv) if csv.is_file() else pd.DataFrame(columns=COLUMNS)
    (out / "fleet.md").write_text(fleet_markdown(table))
    _figure_grid(table, out)
    return table


def summarize_fleet(table, scenario="roll_step", p_target=5.0, chatter_target=1.5):
    """The issue's headline numbers: aircraft that trim and, per zero-tuning controller, the share that pass.

    An aircraft passes ``scenario`` with a controller when the run completed, its p max error is at most
    ``p_target`` %, its chatter index at most ``chatter_target`` and its verdict is clean.
    """
    t = table.copy()
    trimmed = sorted(set(t.loc[t["trimmed"] == True, "aircraft"].astype(str)))   # noqa: E712
    out = {"aircraft": int(t["aircraft"].nunique()), "trimmed": len(trimmed), "controllers": {}}
    present = set(t["controller"].dropna())
    for ctrl in [c for c in CONTROLLERS if c in present]:
        r = t[(t["scenario"] == scenario) & (t["controller"] == ctrl) & (t["aircraft"].astype(str).isin(trimmed))]
        ok = r[(r["status"] == "ok") & (r["p_max_error_pct"] <= p_target) & (r["chatter_max"] <= chatter_target)
               & (r["verdict"] == "clean")]
        out["controllers"][ctrl] = {"flown": int(len(r)), "pass": int(len(ok)),
                                    "pass_pct": 100.0 * len(ok) / len(r) if len(r) else None,
                                    "failing": sorted(set(r["aircraft"]) - set(ok["aircraft"]))}
    return out


def _cell(v, nd=2):
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    if isinstance(v, float):
        return f"{v:.{nd}f}"
    return str(v)


def _controller_label(c):
    return c + (" (model-based)" if _model_based(c) else " (zero tuning)")


def _hq_levels(row):
    """``"1/2/1"``: the open-loop HQ Levels (roll, Dutch roll, spiral) of a row, ``-`` where none was scored."""
    return "/".join(_cell(row[k], 0) for k in ("hq_level_roll", "hq_level_dutch_roll", "hq_level_spiral"))


def fleet_markdown(table):
    """``fleet.md``: the headline numbers, the aircraft left out or not trimmed, one line per run."""
    s = summarize_fleet(table)
    lines = ["# Fleet: zero-tuning MFSMC on the jsbsim package's aircraft", "",
             f"{s['aircraft']} models, {s['trimmed']} trimmed at a derived cruise condition.", "",
             "Pass on `roll_step` = completed, p max error <= 5 % after the transient, chatter index <= 1.5, "
             "verdict clean.", "", "| controller | flown | pass | pass % | not passing |", "|---|---|---|---|---|"]
    for c, v in s["controllers"].items():
        label = _controller_label(c)
        lines.append(f"| {label} | {v['flown']} | {v['pass']} | {_cell(v['pass_pct'], 1)} | "
                     f"{', '.join(v['failing']) or '-'} |")
    left = table[table["trimmed"] != True].drop_duplicates("aircraft")   # noqa: E712
    if len(left):
        lines += ["", "## Not flown", "", "| aircraft | reason |", "|---|---|"]
        for _, r in left.iterrows():
            lines.append(f"| {r['aircraft']} | {str(r['reason']).replace('|', '/')[:300]} |")
    runs = table[table["trimmed"] == True]   # noqa: E712
    if len(runs):
        lines += ["", "## Runs", "", "| aircraft | HQ Levels (roll, DR, spiral) | scenario | controller | status | "
                  "p err % | r err % | beta max deg | chatter | at limit % | verdict | warnings |",
                  "|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for _, r in runs.iterrows():
            lv = _hq_levels(r)
            lines.append(f"| {r['aircraft']} | {lv} | {r['scenario']} | {r['controller']} | {r['status']} | "
                         f"{_cell(r['p_max_error_pct'])} | {_cell(r['r_max_error_pct'])} | {_cell(r['beta_max_deg'], 1)} | "
                         f"{_cell(r['chatter_max'])} | {_cell(r['limit_time_pct'], 1)} | {r['verdict']} | "
                         f"{str(r['warnings']).replace('|', '/') if isinstance(r['warnings'], str) else ''} |")
    return "\n".join(lines) + "\n"


def fleet_headline_markdown(table, wall_s=None):
    """The ``fleet-summary`` block: the headline sentence and one line per controller."""
    return fleet_summary_markdown(table, wall_s, per_aircraft=False)


def fleet_summary_markdown(table, wall_s=None, per_aircraft=True):
    """The ``fleet`` block: the headline numbers and one line per trimmed aircraft on ``roll_step``."""
    s = summarize_fleet(table)
    head = (f"{s['aircraft']} models in the jsbsim package, {s['trimmed']} trimmed at a cruise condition derived from "
            "their own data" + (f"; the whole fleet took {wall_s:.0f} s" if wall_s else "") + ". `roll_step` passes "
            "when the run completed with p max error <= 5 %, chatter <= 1.5 and a clean verdict:")
    lines = [head, "", "| controller | roll_step pass | roll_doublet clean | yaw_step clean |", "|---|---|---|---|"]
    t = table[table["trimmed"] == True]   # noqa: E712
    for c, v in s["controllers"].items():
        label = _controller_label(c)
        clean = {sc: int(((t["scenario"] == sc) & (t["controller"] == c) & (t["verdict"] == "clean")).sum())
                 for sc in ("roll_doublet", "yaw_step")}
        lines.append(f"| {label} | {v['pass']}/{v['flown']} ({_cell(v['pass_pct'], 0)} %) | "
                     f"{clean['roll_doublet']}/{v['flown']} | {clean['yaw_step']}/{v['flown']} |")
    if not per_aircraft:
        return "\n".join(lines) + "\n"
    lines += ["", "| aircraft | open-loop HQ Levels (roll, Dutch roll, spiral) | " + " | ".join(
        f"{c} p err % / verdict" for c in s["controllers"]) + " |", "|---|---|" + "---|" * len(s["controllers"])]
    r = t[t["scenario"] == "roll_step"]
    for name in sorted(set(r["aircraft"].astype(str))):
        a = r[r["aircraft"] == name]
        lv = _hq_levels(a.iloc[0])
        cells = []
        for c in s["controllers"]:
            x = a[a["controller"] == c]
            cells.append("-" if not len(x) else f"{_cell(x['p_max_error_pct'].iloc[0])} / {x['verdict'].iloc[0]}"
                         + ("" if x["status"].iloc[0] == "ok" else f" ({x['status'].iloc[0]})"))
        lines.append(f"| {name} | {lv} | " + " | ".join(cells) + " |")
    skipped = table[table["trimmed"] != True].drop_duplicates("aircraft")   # noqa: E712
    left_out = skipped[skipped["reason"].astype(str).str.startswith("left out")]
    died = skipped[skipped["reason"].astype(str).str.startswith(WORKER_DIED)]
    untrimmed = skipped[~skipped["aircraft"].isin(left_out["aircraft"]) & ~skipped["aircraft"].isin(died["aircraft"])]
    if len(skipped):
        lines += ["", f"Not flown: {len(left_out)} models left out as not fixed-wing aircraft (spacecraft, "
                  "balloons, airships, rockets, no roll axis), and "
                  f"{len(untrimmed)} that trimmed at none of their derived conditions: "
                  + (", ".join(sorted(untrimmed["aircraft"].astype(str))) or "none") + " (reasons in `fleet.md`)."
                  + (f" The worker process died on {len(died)}: " + ", ".join(sorted(died["aircraft"].astype(str)))
                     + " (`--resume` flies them again)." if len(died) else "")]
    return "\n".join(lines) + "\n"


def _figure_grid(table, out):
    """``fleet.png``: one small panel per trimmed aircraft, roll-step p and its reference (deg/s)."""
    traces = sorted((out / "traces").glob("*.json"))
    if not traces:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(traces)
    cols = min(6, n)
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(2.2 * cols, 1.7 * rows), sharex=True, squeeze=False)
    for ax, p in zip(axes.flat, traces):
        tr = json.loads(p.read_text())
        ax.plot(tr["t_s"], np.degrees(tr["p_radps_ref"]), color="0.6", lw=1.0, label="reference")
        ax.plot(tr["t_s"], np.degrees(tr["p_radps"]), color="C0", lw=0.9, label="p")
        r = table[(table["aircraft"] == p.stem) & (table["scenario"] == "roll_step")
                  & (table["controller"] == "mfsmc_siso")]
        err = r["p_max_error_pct"].iloc[0] if len(r) else float("nan")
        ax.set_title(f"{p.stem}  {_cell(err, 1)} %", fontsize=7)
        ax.tick_params(labelsize=6)
    for k in range(n, rows * cols):
        r, c = divmod(k, cols)
        axes[r, c].set_visible(False)
        if r > 0:       # the panel above is the bottom of its column: it shows the time axis (shared x)
            axes[r - 1, c].tick_params(labelbottom=True)
    fig.supxlabel("t [s]", fontsize=8)
    fig.supylabel("roll rate p [deg/s]", fontsize=8)
    fig.suptitle("Zero-tuning SISO MFSMC, coordinated roll-rate pulse (title: p max error)", fontsize=9)
    fig.tight_layout()
    path = out / "fleet.png"
    fig.savefig(path, dpi=150)
    plt.close(fig)
    return path


# ---------------------------------------------------------------- command line
def add_fleet_parser(subparsers):
    """Add the ``fleet`` subcommand."""
    f = subparsers.add_parser("fleet", help="fly scenarios/any on every fixed-wing aircraft of the jsbsim package "
                                            "with zero-tuning MFSMC and model-based baselines")
    f.add_argument("--aircraft", help="comma-separated model names (default: every model of the jsbsim package)")
    f.add_argument("--backend", default="processes", choices=("processes", "dask", "local"))
    f.add_argument("--workers", type=int, help="worker processes (default: the CPU count)")
    f.add_argument("--out", default=str(Path("runs") / "fleet"), help="output directory (default runs/fleet)")
    f.add_argument("--resume", action="store_true", help="keep the aircraft already in OUT/fleet.csv")
    f.add_argument("--controllers", default=",".join(CONTROLLERS), help="comma-separated: " + ", ".join(CONTROLLERS))
    f.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override for every run, e.g. run.t_final_s=3")
    f.add_argument("--readme", action="append", help="also rewrite the generated blocks of this markdown file: "
                   "<!-- fleet:begin/end --> (the per-aircraft table) and/or <!-- fleet-summary:begin/end --> (the "
                   "headline table); repeatable")
    f.set_defaults(func=main_fleet)
    return f


def main_fleet(args):
    """``flightmfsmc fleet``: run the fleet, print ``fleet.md``'s headline and any run that raised, return 0."""
    if args.workers is not None and args.workers < 1:
        raise ScenarioError(None, "--workers", "an integer >= 1", args.workers)
    names = [a.strip() for a in args.aircraft.split(",") if a.strip()] if args.aircraft else None
    ctrls = [c.strip() for c in args.controllers.split(",") if c.strip()]
    readmes = getattr(args, "readme", None) or []
    if isinstance(readmes, str):
        readmes = [readmes]
    from .tables import check_block, replace_block

    blocks = {}
    for path in readmes:                            # before the fleet flies, not after
        found = []
        for marker in ("fleet", "fleet-summary"):
            try:
                check_block(path, marker)
                found.append(marker)
            except ValueError:
                pass
        if not found:
            raise ScenarioError(path, "--readme", "a file with the fleet markers (<!-- fleet:begin --> and "
                                "<!-- fleet:end -->, or the same with fleet-summary)")
        blocks[path] = found
    t0 = time.perf_counter()
    table = run_fleet(args.out, names, args.backend, args.workers, args.resume, args.set, controllers=ctrls,
                      progress=sys.stderr.isatty())
    wall = time.perf_counter() - t0 if not args.resume else None
    command = "flightmfsmc fleet " + " ".join(f"--readme {p}" for p in readmes)
    for path, found in blocks.items():
        for marker in found:
            md = fleet_summary_markdown(table, wall) if marker == "fleet" else fleet_headline_markdown(table, wall)
            replace_block(path, marker, md, command)
    s = summarize_fleet(table)
    print(f"{s['aircraft']} aircraft, {s['trimmed']} trimmed; roll_step pass (p <= 5 %, chatter <= 1.5, clean):")
    for c, v in s["controllers"].items():
        print(f"  {c}: {v['pass']}/{v['flown']}" + (f" ({v['pass_pct']:.0f} %)" if v["pass_pct"] is not None else ""))
    errors = table[table["status"].astype(str) == "error"]
    if len(errors):     # a run that raised is not a flight result: say so, with the first reason
        print(f"warning: {len(errors)} of {len(table[table['trimmed'] == True])} runs failed with an error, "   # noqa: E712
              f"e.g. {errors['aircraft'].iloc[0]} {errors['scenario'].iloc[0]} {errors['controller'].iloc[0]}: "
              f"{errors['warnings'].iloc[0]}")
    print(f"wrote {args.out}/fleet.csv, fleet.md, fleet.png, aircraft/ ({time.perf_counter() - t0:.0f} s)")
    return 0
