"""The robustness study: its comparison files run side by side and tabulated with the degradation metrics.

Owns :func:`run_study` (each comparison file of ``scenarios/robustness/compare/``
through :func:`flightmfsmc.compare.run_compare`, then every variant's
``summary.json`` read back for the metrics the comparison table does not show:
``rms_u_rate``, ``max_abs_u_rate_after_transient``, ``within_limits`` and the
share of samples at the rate limit), :func:`markdown` (one table per file,
rows ``condition / controller``), :func:`wide_markdown` (one row per
condition, the controllers side by side) and the command line ``python -m
flightmfsmc.robustness [FILE ...] [--out DIR] [--set key=value ...]``.
Variant labels are ``"<controller> / <condition>"``.  It must not change any
scenario file, nor draw figures itself (the comparison writes its overlays).
"""
from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

from .compare import load_compare, slug, run_compare
from .resources import resource_dir
from .tables import fmt_cell, replace_block

__all__ = ["COLUMNS", "default_files", "run_study", "markdown", "wide_markdown", "write", "main"]


COLUMNS = ("max_error_pct", "rms_error", "rms_u_rate", "max_abs_u_rate_after_transient", "within_limits",
           "rate_limited_pct", "position_limited_pct")


def default_files():
    """The shipped comparison files of the study (thesis model first)."""
    base = resource_dir("scenarios")
    d = base / "robustness" / "compare" if base else Path("scenarios/robustness/compare")
    return [d / "thesis_roll.toml", d / "global5000_roll.toml"]


def run_study(files=None, out_dir="runs/robustness", overrides=(), progress=print, outputs=("p_radps",)):
    """Run the study's comparison files; return one row per variant and controlled output in ``outputs``.

    Parameters
    ----------
    files : sequence of str or Path, optional
        Comparison files (default :func:`default_files`).
    out_dir : str or Path
        One sub-directory per file (the comparison's run directories, figures and tables).
    overrides : sequence of str
        ``key.path=value`` applied to every variant (e.g. ``run.t_final_s=1``).
    outputs : sequence of str
        Controlled outputs to tabulate (``p_radps``: the roll step).

    Returns
    -------
    list of dict
        ``file``, ``title``, ``controller``, ``condition``, ``output``, ``status``,
        ``reason`` and :data:`COLUMNS`.
    """
    rows = []
    for f in files or default_files():
        f = Path(f)
        cfg, _ = load_compare(f)
        d = Path(out_dir) / f.stem
        run_compare(f, d, progress=progress, overrides=list(overrides), hq=False)
        for entry in cfg["runs"]:
            label = entry["label"]
            ctrl, _, cond = label.partition(" / ")
            summary = json.loads((d / slug(label) / "summary.json").read_text())
            for out, m in summary["channels"].items():
                if outputs and out not in outputs:
                    continue
                row = {"file": f.name, "title": cfg["title"], "controller": ctrl, "condition": cond or label,
                       "output": out, "status": summary["status"], "reason": summary["reason"]}
                row.update({k: m.get(k) for k in COLUMNS})
                rows.append(row)
    return rows


def _fmt(x, nd=3):
    return fmt_cell(x, nd)


def markdown(rows):
    """One markdown table per comparison file: condition, controller and the degradation metrics."""
    head = ["condition", "controller", "status", "max error %", "RMS error", "RMS command rate /s",
            "max command rate after transient /s", "within limits", "at rate limit %"]
    out, current = [], None
    for r in rows:
        if r["file"] != current:
            current = r["file"]
            out += ["", f"#### {r['title']} (`{r['file']}`, output {r['output']})", "",
                    "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        status = r["status"] if r["status"] == "ok" else "stopped"
        out.append("| " + " | ".join([r["condition"], r["controller"], status, _fmt(r["max_error_pct"], 2),
                                       _fmt(r["rms_error"], 4), _fmt(r["rms_u_rate"], 3),
                                       _fmt(r["max_abs_u_rate_after_transient"], 3), _fmt(r["within_limits"]),
                                       _fmt(r["rate_limited_pct"], 1)]) + " |")
    return "\n".join(out).lstrip("\n") + "\n"


def wide_markdown(rows, controllers=("MFSMC", "INDI", "LQR")):
    """One table per file, one row per condition, one cell per controller:
    ``max error % / RMS error / RMS command rate / within limits``."""
    out, files = [], []
    for r in rows:
        if r["file"] not in files:
            files.append(r["file"])
    for f in files:
        mine = [r for r in rows if r["file"] == f]
        conds = []
        for r in mine:
            if r["condition"] not in conds:
                conds.append(r["condition"])
        out += ["", f"#### {mine[0]['title']} (output {mine[0]['output']})", "",
                "Each cell: max error % / RMS error (rad/s) / RMS command rate (input unit/s) / within limits.", "",
                "| condition | " + " | ".join(controllers) + " |", "|" + "---|" * (len(controllers) + 1)]
        for c in conds:
            cells = []
            for ctrl in controllers:
                r = next((x for x in mine if x["condition"] == c and x["controller"] == ctrl), None)
                if r is None:
                    cells.append("-")
                    continue
                cell = " / ".join([_fmt(r["max_error_pct"], 2), _fmt(r["rms_error"], 4), _fmt(r["rms_u_rate"], 3),
                                   _fmt(r["within_limits"])])
                cells.append(cell if r["status"] == "ok" else cell + " (stopped)")
            out.append(f"| {c} | " + " | ".join(cells) + " |")
    return "\n".join(out).lstrip("\n") + "\n"


def write(rows, out_dir):
    """Write ``robustness.md``, ``robustness_wide.md``, ``robustness.csv`` and ``robustness.json`` into ``out_dir``."""
    d = Path(out_dir)
    d.mkdir(parents=True, exist_ok=True)
    (d / "robustness.md").write_text(markdown(rows))
    (d / "robustness_wide.md").write_text(wide_markdown(rows))
    (d / "robustness.json").write_text(json.dumps(rows, indent=1) + "\n")
    with open(d / "robustness.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m flightmfsmc.robustness", description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="*", help="comparison files (default: scenarios/robustness/compare/*)")
    ap.add_argument("--out", default="runs/robustness", help="output directory")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override for every variant")
    ap.add_argument("--readme", help="also replace the block between <!-- MARKER:begin --> and <!-- MARKER:end --> "
                                     "of this file with the wide tables")
    ap.add_argument("--marker", default="robustness", help="marker name for --readme (default robustness)")
    args = ap.parse_args(argv)
    rows = run_study(args.files or None, args.out, args.set)
    write(rows, args.out)
    print(markdown(rows))
    if args.readme:
        replace_block(args.readme, args.marker, wide_markdown(rows),
                      f"python -m flightmfsmc.robustness --readme {args.readme}"
                      + "".join(f" --set {o}" for o in args.set)
                      + (f" --marker {args.marker}" if args.marker != "robustness" else ""))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
