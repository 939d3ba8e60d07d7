"""Side-by-side runs behind ``flightmfsmc compare``.

Owns the comparison file format (a ``[compare]`` table with a title, the
signals to overlay, optional model-mismatch factors and handling-quality
scoring, and ``[[compare.runs]]``, each a scenario with optional whole-table
replacements ``plant``, ``actuator``, ``controller`` and ``channels``, ``set``
overrides and the ``scale`` keys that a mismatch factor multiplies), the
scenario-plus-controller-presets form (``compare SCENARIO --controllers
...``), running every variant, and writing the overlay figures and one metrics
table (markdown and CSV).  Paths are resolved relative to the comparison file.
It must not change any scenario file and draws nothing itself (figures come
from :mod:`flightmfsmc.plotting`).
"""
from __future__ import annotations

import copy
import csv
import json
import math
import re
from pathlib import Path

from . import scenario as scn
from .controllers import controller_entry
from .errors import ScenarioError
from .resources import resource_dir
from .runner import run_scenario
from .tables import fmt_cell
from .schema import Field, ListOf, validate

__all__ = ["slug", "OWN_CONTROLLER", "own_bounds", "REPLACEABLE", "RUN_SCHEMA",
           "COMPARE_SCHEMA", "METRICS", "load_compare", "PRESET_PATTERN", "preset_controller",
           "scenario_comparison", "run_variants", "run_compare", "markdown", "write_tables"]


REPLACEABLE = ("plant", "actuator", "controller", "channels")

RUN_SCHEMA = {
    "label": Field("str", doc="legend and table label"),
    "scenario": Field("str", doc="scenario file, relative to this file"),
    "set": Field("strs", [], doc="key.path=value overrides, applied after the replacements"),
    "scale": Field("strs", [], doc="keys (dotted) whose numbers a mismatch factor multiplies, e.g. "
                                   "'controller.model_scale' or 'controller.aileron.b_upp0'"),
    **{k: Field("any", None, doc=f"a whole [{k}] table replacing the scenario's") for k in REPLACEABLE},
}
COMPARE_SCHEMA = {
    "title": Field("str", "", doc="title of the figures and the table"),
    "signals": Field("strs", [], doc="signals to overlay (default: every channel's y)"),
    "t_final_s": Field("float", 0.0, low=0.0, doc="override every run's final time when > 0 (s)"),
    "mismatch": Field("floats", [1.0], doc="model factors: each run once per factor, its 'scale' keys multiplied"),
    "hq": Field("bool", False, doc="closed-loop LOES of the roll-rate channel (T_R and Level) of each nominal run"),
    "hq_class": Field("str", "II", doc="aircraft class for the Levels"),
    "hq_category": Field("str", "A", doc="flight-phase category for the Levels"),
    "runs": ListOf(RUN_SCHEMA, doc="the variants"),
}

METRICS = ("max_error_pct", "rms_error", "max_abs_u", "max_abs_u_rate", "chatter_index", "overshoot_pct",
           "rise_time_s", "settling_time_s", "sliding_condition_pct")


def load_compare(path):
    """Read and validate a comparison file; return ``(config, path)``."""
    path = Path(path)
    doc = scn.read_toml(path)
    if set(doc) != {"compare"}:
        raise ScenarioError(path, None, "exactly one table [compare] with [[compare.runs]]", sorted(doc))
    cfg = validate(doc["compare"], COMPARE_SCHEMA, path, "compare")
    _check_runs(cfg, path)
    return cfg, path


def _check_runs(cfg, path):
    if not cfg["runs"]:
        raise ScenarioError(path, "compare.runs", "at least one [[compare.runs]] entry")
    labels = [r["label"] for r in cfg["runs"]]
    if len(set(labels)) != len(labels):
        raise ScenarioError(path, "compare.runs", "distinct labels", labels)
    for i, r in enumerate(cfg["runs"]):
        if len(set(r["scale"])) != len(r["scale"]):
            raise ScenarioError(path, f"compare.runs[{i}].scale", "distinct keys (each is scaled once)", r["scale"])
    if any(not (f > 0 and math.isfinite(f)) for f in cfg["mismatch"]) or not cfg["mismatch"]:
        raise ScenarioError(path, "compare.mismatch", "positive model factors, e.g. [0.5, 1.0, 2.0]",
                            cfg["mismatch"])


PRESET_PATTERN = "baselines/3_3_4_roll_{}.toml"


def preset_controller(name, file):
    """The ``[controller]`` table of a controller preset: a shipped name or a TOML file.

    A shipped name ``X`` is the ``[controller]`` table of
    ``scenarios/baselines/3_3_4_roll_X.toml`` (``indi``, ``lqr``, ``pid``,
    ``smc``): the baseline as tuned on the thesis lateral model, for scenarios
    with ``aileron`` and ``rudder`` channels.  A path is any TOML file with a
    ``[controller]`` table (a scenario file included).
    """
    p = Path(name)
    base = resource_dir("scenarios")
    if not p.suffix and base is not None:
        p = base / PRESET_PATTERN.format(name)
    if not p.is_file():
        shipped = sorted(q.stem.rsplit("_", 1)[-1] for q in base.glob(PRESET_PATTERN.format("*"))) if base else []
        raise ScenarioError(file, "--controllers", "'scenario' or 'mfsmc' (the scenario's own controller), a shipped "
                            "preset (" + ", ".join(shipped) + ") or a TOML file with a [controller] table", name)
    doc = scn.read_toml(p)
    if "controller" not in doc or not isinstance(doc["controller"], dict):
        raise ScenarioError(p, "controller", "a [controller] table")
    table = copy.deepcopy(doc["controller"])
    table.pop("replace", None)
    for v in table.values():
        if isinstance(v, dict):
            v.pop("replace", None)
    return scn.absolute_paths({"controller": table}, p)["controller"]   # its paths: relative to the preset


OWN_CONTROLLER = ("scenario", "mfsmc")     # names of the scenario's own controller in --controllers


def own_bounds(scenario):
    """The keys a model factor scales on the scenario's own MFSMC controller: its effectiveness bounds.

    ``b_upp0`` and ``b_low0`` of every channel (SISO pair), ``B_upp`` and ``B_low`` (MIMO law); none for
    zero tuning (nothing of the model is given) or another controller type (its ``model_scale``).
    """
    cfg, _ = scn.load(scenario)
    c = cfg["controller"]
    raw = scn.read_scenario(scenario).get("controller", {})      # the keys the file gives (what can be scaled)
    if c.get("zero_tuning", {}).get("enabled"):
        return []
    if c["type"] == "mfsmc_siso":
        keys = [(ch, k) for ch in cfg["channels"] for k in ("b_upp0", "b_low0")]
        return [f"controller.{ch}.{k}" for ch, k in keys if k in raw.get(ch, {})]
    if c["type"] == "mfsmc_mimo":
        return [f"controller.{k}" for k in ("B_upp", "B_low") if k in raw]
    return ["controller.model_scale"] if "model_scale" in raw else []


def scenario_comparison(scenario, controllers, mismatch=(1.0,), hq=False):
    """A comparison configuration: one scenario flown by several controllers.

    Parameters
    ----------
    scenario : str or Path
        Scenario file (same plant, actuators, commands for every variant).
    controllers : sequence of str
        ``"scenario"`` or ``"mfsmc"`` (its own controller), a shipped preset
        (``indi``, ``lqr``, ``pid``, ``smc``; see :func:`preset_controller`) or
        a TOML file with a ``[controller]`` table.  Mismatch factors scale the
        presets' ``controller.model_scale`` and the bounds of the scenario's
        own MFSMC controller (:func:`own_bounds`; a zero-tuning controller has
        none and runs at factor 1 only).
    """
    scenario = Path(scenario).resolve()
    runs = []
    for name in controllers:
        name = name.strip()
        entry = {"label": name, "scenario": str(scenario), "set": [], "scale": []}
        entry.update({k: None for k in REPLACEABLE})
        if name in OWN_CONTROLLER:
            entry["scale"] = own_bounds(scenario)
        else:
            entry["controller"] = preset_controller(name, scenario)
            if "model_scale" in entry["controller"]:
                entry["scale"] = ["controller.model_scale"]
        runs.append(entry)
    cfg = {"title": f"{scenario.stem}: " + ", ".join(controllers), "signals": [], "t_final_s": 0.0,
           "mismatch": [float(f) for f in mismatch], "hq": bool(hq), "hq_class": "II", "hq_category": "A",
           "runs": runs}
    _check_runs(cfg, scenario)
    return cfg, scenario


def slug(label):
    """``label`` as a directory name: runs of other characters than letters, digits, ``_.-`` become ``_``."""
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", label).strip("_") or "run"


def _scale_value(v, f, where, file, key):
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        return v * f
    if isinstance(v, list):
        return [_scale_value(x, f, where, file, key) for x in v]
    raise ScenarioError(file, key, f"scenario key {where!r} to hold a number or a matrix of numbers to scale", v,
                        has_got=True)


def _scale(doc, keys, factor, file, i):
    for key in keys:
        node = doc
        parts = key.split(".")
        for part in parts[:-1]:
            node = node.get(part) if isinstance(node, dict) else None
        if not isinstance(node, dict) or parts[-1] not in node:
            raise ScenarioError(file, f"compare.runs[{i}].scale", f"keys present in the scenario ({key!r} is not)")
        node[parts[-1]] = _scale_value(node[parts[-1]], factor, key, file, f"compare.runs[{i}].scale")


def _variant_doc(entry, cpath, i):
    """The scenario document of one variant, with its replacements applied (paths absolute)."""
    spath = (cpath.resolve().parent / entry["scenario"]).resolve()
    doc = scn.absolute_paths(scn.read_scenario(spath), spath)
    for key in REPLACEABLE:
        table = entry[key]
        if table is None:
            continue
        if not isinstance(table, dict):
            raise ScenarioError(cpath, f"compare.runs[{i}].{key}", "a table", table, has_got=True)
        doc[key] = copy.deepcopy(table)
        # paths inside a replacement table (plant.aircraft, controller.model) are relative to the comparison file
        replaced = scn.absolute_paths({key: doc[key]}, cpath)
        doc[key] = replaced[key]
    return doc, spath


def _roll_channel(setup):
    return next((ch.name for ch in setup.channels if ch.y == "p" or ch.y.startswith("p_")), None)


def _check_signals(cfg, cpath, overrides):
    """Before any run: every ``compare.signals`` entry is a signal that at least one variant logs."""
    if not cfg["signals"]:
        return
    known, plant_names = set(), set()
    for i, entry in enumerate(cfg["runs"]):
        doc, spath = _variant_doc(entry, cpath, i)
        c = scn.resolve(scn.apply_overrides(doc, list(entry["set"]) + list(overrides), spath), spath)
        setup = scn.build(c, spath)
        ins = list(setup.plant.input_names)
        plant_names |= set(setup.plant.output_names) | set(ins)
        known |= plant_names | {f"{n}_cmd" for n in ins}
        known |= {f"{ch.y}_ref" for ch in setup.channels} | set(getattr(setup.controller, "diagnostic_names", ()))
    missing = [x for x in cfg["signals"] if x not in known]
    if missing:
        plant_names = sorted(plant_names)
        raise ScenarioError(cpath, "compare.signals", "signals that at least one variant logs: a plant output or "
                            "input (" + ", ".join(plant_names[:12]) + (", ..." if len(plant_names) > 12 else "")
                            + "), <input>_cmd, <y>_ref or a controller diagnostic", missing)


def run_variants(cfg, cpath, out_dir, progress=print, overrides=()):
    """Run every variant (and mismatch factor) of a comparison configuration; write figures and tables.

    Returns
    -------
    rows : list of dict
        One row per variant, factor and controlled output, with the metrics,
        ``model_factor``, ``error_ratio`` (max error over the same run's at
        factor 1) and, with ``hq``, on the roll-rate row, ``T_R_s``, the Level of
        the roll LOES (worst of T_R and the equivalent delay) and the fit cost.
    figures : list of Path
    """
    out_dir = Path(out_dir)
    _check_signals(cfg, cpath, overrides)
    out_dir.mkdir(parents=True, exist_ok=True)
    logs, rows, signals = {}, [], list(cfg["signals"])
    factors = cfg["mismatch"]
    for i, entry in enumerate(cfg["runs"]):
        for factor in factors:
            if not entry["scale"] and factor != (1.0 if 1.0 in factors else factors[0]):
                continue  # nothing to scale: the run would repeat the nominal one
            if not entry["scale"]:
                factor = 1.0
            doc, spath = _variant_doc(entry, cpath, i)
            _scale(doc, entry["scale"], factor, cpath, i)
            ovr = list(entry["set"])
            if cfg["t_final_s"] > 0:
                ovr.append(f"run.t_final_s={cfg['t_final_s']!r}")
            ovr += list(overrides)
            label = entry["label"] if factor == 1.0 else f"{entry['label']} (model x{factor:g})"
            out = run_scenario(doc, ovr, out_dir=out_dir / slug(label), figures=False, source=spath)
            s = out.summary
            if factor == 1.0 or len(factors) == 1:
                logs[label] = out.log
            if not cfg["signals"]:
                signals += [ch.y for ch in out.setup.channels if ch.y not in signals]
            hq_res = None
            if cfg["hq"] and factor == 1.0 and s["status"] == "ok":
                hq_res = _hq(doc, ovr, spath, out.setup, cfg)
            for name, m in s["channels"].items():
                ctype = out.setup.config["controller"]["type"]
                row = {"label": entry["label"], "model_factor": factor, "scenario": entry["scenario"],
                       "controller": ctype, "model_based": controller_entry(ctype).model_based,
                       "plant": out.setup.config["plant"]["type"], "output": name, "status": s["status"],
                       "t_stop_s": s["t_stop_s"] if s["status"] != "ok" else None, "reason": s["reason"]}
                row.update({k: m.get(k) for k in METRICS})
                row["error_ratio"] = None
                mine = hq_res is not None and hq_res["output"] == name   # the roll LOES belongs to the p row
                row["T_R_s"] = hq_res["T_R_s"] if mine else None
                row["roll_level"] = hq_res["level"] if mine else None
                row["hq_fit_cost"] = hq_res["cost"] if mine else None
                row["wall_s"] = out.wall_s
                rows.append(row)
            progress(f"{label}: {s['status']}" + (f" ({s['reason']})" if s["reason"] else ""))
    nominal = {(r["label"], r["output"]): r["max_error_pct"] for r in rows if r["model_factor"] == 1.0}
    for r in rows:
        e0 = nominal.get((r["label"], r["output"]))
        if r["max_error_pct"] is not None and e0:
            r["error_ratio"] = r["max_error_pct"] / e0
    from .plotting import overlay_figure

    figures = []
    # with several model factors only the nominal runs are overlaid (their logs are the ones kept): say so
    title = cfg["title"] + (" (the runs with the nominal model, factor 1)" if len(factors) > 1 else "")
    for sig in signals:
        have = {k: v for k, v in logs.items() if sig in v}
        if have:
            figures.append(overlay_figure(have, sig, out_dir / f"overlay_{sig}.png", title))
    write_tables(rows, out_dir, cfg["title"])
    (out_dir / "compare.json").write_text(json.dumps({"file": str(cpath), "title": cfg["title"], "rows": rows},
                                                     indent=1, default=float) + "\n")
    return rows, figures


def _hq(doc, ovr, spath, setup, cfg):
    """T_R, Level and fit cost of the roll-rate channel's closed-loop LOES, or a note why not."""
    from .hq import closed_loop_hq_from_run

    ch = _roll_channel(setup)
    if ch is None:
        return None
    try:
        res = closed_loop_hq_from_run(doc, ch, [o for o in ovr if not o.startswith("run.t_final_s")], source=spath,
                                      cls=cfg["hq_class"], category=cfg["hq_category"])
    except (RuntimeError, ValueError) as exc:
        return {"T_R_s": None, "level": None, "cost": None, "output": None, "note": str(exc)}
    return {"T_R_s": res["fit"]["T_R_s"], "level": res["level"], "cost": res["fit"]["cost"],
            "output": res["y"], "note": ""}


def run_compare(path, out_dir, progress=print, overrides=(), hq=None):
    """Run every variant of a comparison file; write figures and tables; return ``(rows, figure paths)``.

    ``overrides`` (``key.path=value``) apply to every variant after its own;
    ``hq`` (``True``/``False``) overrides the file's ``hq`` switch.
    """
    cfg, cpath = load_compare(path)
    if hq is not None:
        cfg["hq"] = bool(hq)
    return run_variants(cfg, cpath, out_dir, progress, overrides)


def _fmt(x, nd=3):
    return fmt_cell(x, nd)


def markdown(rows, title=""):
    """The comparison as one markdown table (mismatch and HQ columns when present)."""
    mism = any(r["model_factor"] != 1.0 for r in rows)
    hq = any(r.get("T_R_s") is not None for r in rows)
    head = ["run"] + (["model factor"] if mism else []) + ["output", "status", "max error %"] \
        + (["error / nominal"] if mism else []) + ["RMS error", "max abs u", "max abs u rate", "chatter",
                                                   "overshoot %", "rise time s", "settling time s"] \
        + (["equiv. T_R s", "roll LOES Level (T_R, delay)", "LOES cost"] if hq else [])
    lines = [f"### {title}" if title else "### Comparison", "", "| " + " | ".join(head) + " |",
             "|" + "---|" * len(head)]
    for r in rows:
        status = r["status"] if r["status"] == "ok" else f"stopped at {r['t_stop_s']:.3f} s"
        label = r["label"] + (" (model-based)" if r.get("model_based") else "")
        cells = [label] + ([f"{r['model_factor']:g}"] if mism else []) + [r["output"], status,
                                                                              _fmt(r["max_error_pct"])]
        cells += [_fmt(r["error_ratio"], 2)] if mism else []
        cells += [_fmt(r[k]) for k in ("rms_error", "max_abs_u", "max_abs_u_rate", "chatter_index", "overshoot_pct",
                                       "rise_time_s", "settling_time_s")]
        if hq:
            lvl = r.get("roll_level")
            cells += [_fmt(r.get("T_R_s")), "-" if lvl is None else str(lvl), _fmt(r.get("hq_fit_cost"), 2)]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def write_tables(rows, out_dir, title=""):
    """Write ``compare.md`` and ``compare.csv`` into ``out_dir``."""
    out_dir = Path(out_dir)
    (out_dir / "compare.md").write_text(markdown(rows, title))
    with open(out_dir / "compare.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
