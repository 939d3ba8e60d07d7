"""The ``flightmfsmc`` command line.

Owns argument parsing, exit codes (0 run completed, 3 run stopped early, 2 bad
input, 130 interrupted by Ctrl-C or SIGTERM) and the console output of ``run``, ``list``, ``plot`` and ``report``.
Bad input is reported as one line naming the file, the key and what was
expected, without a traceback.  It must not hold simulation logic.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tomllib
from pathlib import Path

from .errors import ScenarioError

__all__ = ["EXIT_OK", "EXIT_BAD_INPUT", "EXIT_STOPPED", "EXIT_INTERRUPTED", "cmd_run", "cmd_list", "cmd_keys",
           "cmd_plot", "cmd_report", "cmd_compare", "cmd_linearize", "cmd_hq", "build_parser", "main"]


EXIT_OK, EXIT_BAD_INPUT, EXIT_STOPPED, EXIT_INTERRUPTED = 0, 2, 3, 130
# a bug (the traceback written to a file); the reader of the output went away (128 + SIGPIPE, as a pipe's writer
# killed by the signal ends)
EXIT_CODE_ERROR, EXIT_BROKEN_PIPE = 1, 141


def _print_summary(summary, out_dir, figures=True):
    print(f"status: {summary['status']}" + (f" ({summary['reason']})" if summary["reason"] else ""))
    if "verdict" in summary:
        print(f"verdict: {summary['verdict']}" + "".join(f"\n  warning: {w}" for w in summary["warnings"])
              + "".join(f"\n  note: {w}" for w in summary.get("notes", ())))
    for name, m in summary["channels"].items():
        err = m["max_error_pct"]
        print(f"  {name:>14s}: max error {'-' if err is None else f'{err:.3f}'} %, "
              f"rms error {m['rms_error'] if m['rms_error'] is None else round(m['rms_error'], 5)}, "
              f"max |u| {m['max_abs_u'] if m['max_abs_u'] is None else round(m['max_abs_u'], 4)}, "
              f"chatter {m['chatter_index'] if m['chatter_index'] is None else round(m['chatter_index'], 3)}"
              + _after_transient(m.get("chatter_index_after_transient")))
    if out_dir:
        print(f"wrote {out_dir}/ (log, meta.json, summary.json" + (", figures)" if figures else ")"))


def _after_transient(ci):
    """The chatter index after the transient window, which the verdict judges, beside the whole run's."""
    return "" if ci is None else f" ({round(ci, 3)} after the transient)"


def cmd_run(args):
    from .interrupts import deferred_interrupts
    from .runner import run_scenario

    out_dir = args.out or str(Path("runs") / Path(args.scenario).stem)
    # before any work; not with --no-figures, which then loads no plotting code (about 0.8 s)
    formats, dpi = _figure_options(args) if not args.no_figures else (["png"], None)
    opts = {"formats": formats, "dpi": dpi, "deg": args.deg}
    with deferred_interrupts():      # the outer block: an interrupted run's summary is printed before exit 130
        out = run_scenario(args.scenario, args.set or (), out_dir=out_dir, figures=not args.no_figures,
                           figure_options=opts, keep_log=False)   # the log streams: memory bounded
        _print_summary(out.summary, out_dir, figures=not args.no_figures)
        if out.error is not None:
            print(f"the traceback of that {type(out.error).__name__}: {out_dir}/error.txt")
    return {"ok": EXIT_OK, "interrupted": EXIT_INTERRUPTED}.get(out.summary["status"], EXIT_STOPPED)


def cmd_list(args):
    from .controllers import CONTROLLERS
    from .plants import PLANTS
    from .resources import resource_dir, shipped

    sdir = resource_dir("scenarios")
    print("scenarios:")
    def table_of(p):
        try:
            return next(iter(tomllib.loads(p.read_text())), None)
        except tomllib.TOMLDecodeError:
            return None

    kinds = {p: table_of(p) for p in shipped("scenarios")}
    comparisons = [p for p, k in kinds.items() if k == "compare"]
    sweeps = [p for p, k in kinds.items() if k == "sweep"]
    for p in (p for p in kinds if p not in comparisons and p not in sweeps):
        try:
            from .scenario import read_scenario

            title = read_scenario(p).get("meta", {}).get("title", "")
        except ScenarioError:
            title = "(unreadable)"
        print(f"  {p.relative_to(sdir.parent)}  {title}")
    print("comparisons (flightmfsmc compare FILE):")
    for p in comparisons:
        try:
            title = tomllib.loads(p.read_text()).get("compare", {}).get("title", "")
        except tomllib.TOMLDecodeError:
            title = "(unreadable)"
        print(f"  {p.relative_to(sdir.parent)}  {title}")
    print("sweeps (flightmfsmc sweep FILE):")
    for p in sweeps:
        print(f"  {p.relative_to(sdir.parent)}  {tomllib.loads(p.read_text())['sweep'].get('title', '')}")
    print("aircraft:")
    for p in shipped("aircraft"):
        try:
            doc = tomllib.loads(p.read_text())
            desc = (doc.get("model") or doc.get("jsbsim") or {}).get("description", "")
        except tomllib.TOMLDecodeError:
            desc = "(unreadable)"
        print(f"  {p.stem}  {desc}")
    print("plants:")
    for k, v in PLANTS.items():
        print(f"  {k}  {v.doc}")
    print("  package.module:Class  a plant class from outside the package (docs/extending.md)")
    print("controllers:")
    for k, v in CONTROLLERS.items():
        print(f"  {k}  {v.doc}")
    print("  package.module:Class  a controller class from outside the package (docs/extending.md)")
    return EXIT_OK


def cmd_keys(args):
    from .keyref import reference_markdown

    text = reference_markdown()
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(text)
        print(f"wrote {args.out}")
    else:
        print(text, end="")
    return EXIT_OK


def _figure_options(args):
    """``(formats, dpi)`` from ``--format`` and ``--dpi``."""
    from .plotting import FIGURE_FORMATS

    formats = [f.strip() for f in (getattr(args, "format", None) or "png").split(",") if f.strip()]
    bad = [f for f in formats if f not in FIGURE_FORMATS]
    if bad or not formats:
        raise ScenarioError(None, "--format", "some of " + ",".join(FIGURE_FORMATS) + ", comma-separated",
                            getattr(args, "format", None))
    dpi = getattr(args, "dpi", None)
    if dpi is not None and not 10 <= dpi <= 2400:
        raise ScenarioError(None, "--dpi", "an integer from 10 to 2400", dpi)
    return formats, dpi


def cmd_plot(args):
    from .plotting import write_run_figures
    from .runner import figure_channels, log_completeness, read_run

    formats, dpi = _figure_options(args)     # before reading anything
    d = Path(args.run_dir)
    if not (d / "meta.json").is_file():
        raise ScenarioError(d, None, "a run directory with meta.json (written by 'flightmfsmc run')")
    log, meta, summary = read_run(d)
    short = log_completeness(log, meta, summary)
    if short:
        print(f"flightmfsmc: warning: {d / meta['log_file']}: {short}; drawing what it holds", file=sys.stderr)
    if len(log) == 0:
        raise ScenarioError(d / meta["log_file"], None, "a log with at least one row to draw")
    cfg = meta["scenario_resolved"]
    try:
        chans = figure_channels(cfg)
    except (TypeError, KeyError, AttributeError):
        raise ScenarioError(d / "meta.json", "scenario_resolved.channels", "channels with y and ydot") from None
    missing = [c[k] for c in chans for k in ("y", "ydot") if c[k] and c[k] not in log]
    if missing:
        raise ScenarioError(d / meta["log_file"], None, f"the channels' signals {missing} (named in meta.json)")
    inputs = [c[:-4] for c in log.columns if c.endswith("_cmd")]
    for p in write_run_figures(log, chans, inputs, d, summary, (cfg.get("meta") or {}).get("title", ""), formats, dpi,
                               deg=args.deg):
        print(f"wrote {p}")
    return EXIT_OK


def cmd_report(args):
    from .report import run_comparisons, run_report, write_report
    from .tables import check_block

    if args.readme:
        try:
            check_block(args.readme, "report")     # before the runs, not after them
        except ValueError as exc:
            raise ScenarioError(args.readme, "--readme", f"a file with the report markers ({exc})") from None
    rows = run_report(args.out, figures=args.figures, keep_logs=args.keep_logs)
    md = write_report(rows, args.out, readme=args.readme, comparisons=run_comparisons(args.out,
                                                                                       keep_logs=args.keep_logs))
    print(md)
    print(f"wrote {args.out}/report.md, report.csv, report.json" + (f" and updated {args.readme}" if args.readme else ""))
    if args.keep_logs:
        from .report import logs_size

        print(f"kept the run logs under {args.out}/: {logs_size(args.out) / 2**20:.0f} MiB")
    return EXIT_OK


def cmd_compare(args):
    from .compare import run_compare, run_variants, scenario_comparison
    from .scenario import read_toml

    target = Path(args.target)
    out_dir = args.out or str(Path("runs") / ("compare_" + target.stem))
    mismatch = None
    if args.mismatch:
        try:
            mismatch = [float(x) for x in args.mismatch.split(",")]
        except ValueError:
            raise ScenarioError(None, "--mismatch", "comma-separated positive numbers, e.g. 0.5,1,2",
                                args.mismatch) from None
        if not all(f > 0 and f != float("inf") for f in mismatch):
            raise ScenarioError(None, "--mismatch", "positive finite model factors, e.g. 0.5,1,2", args.mismatch)
    if "compare" in read_toml(target):
        if args.controllers:
            raise ScenarioError(target, "--controllers", "a scenario file (a comparison file lists its own runs)")
        if mismatch:
            raise ScenarioError(target, "--mismatch", "a scenario file (a comparison file sets compare.mismatch)")
        rows, figures = run_compare(target, out_dir, hq=True if args.hq else None, overrides=args.set or ())
    else:
        if not args.controllers:
            raise ScenarioError(target, "--controllers", "a comma-separated list, e.g. scenario,indi,lqr,pid,smc")
        cfg, spath = scenario_comparison(target, args.controllers.split(","), mismatch or [1.0], args.hq)
        rows, figures = run_variants(cfg, spath, out_dir, overrides=args.set or ())
    print((Path(out_dir) / "compare.md").read_text())
    for p in figures:
        print(f"wrote {p}")
    print(f"wrote {out_dir}/compare.md, compare.csv, compare.json and one run directory per variant")
    return EXIT_OK if all(r["status"] == "ok" for r in rows) else EXIT_STOPPED


def _aircraft_path(ref):
    from .resources import resource_dir

    p = Path(ref)
    if p.is_file():
        return p
    d = resource_dir("aircraft")
    if d is not None and (d / f"{ref}.toml").is_file():
        return d / f"{ref}.toml"
    raise ScenarioError(ref, None, "an aircraft file, or the name of a shipped aircraft (flightmfsmc list)")


def cmd_linearize(args):
    from .linearize import format_modes, linearize, write_linear_model_toml

    model = linearize(_aircraft_path(args.aircraft))
    print(f"{model['name']}: {model['description']}")
    print(f"states {model['states']}, inputs {model['inputs']}")
    np_print = lambda label, M: print(f"{label} =\n" + "\n".join("  [" + ", ".join(f"{v: .5g}" for v in row) + "]"
                                                                   for row in M))  # noqa: E731
    np_print("A", model["A"])
    np_print("B", model["B"])
    for line in format_modes(model["modes"]):
        print(line)
    if args.out:
        print(f"wrote {write_linear_model_toml(model, args.out)}")
    return EXIT_OK


def cmd_hq(args):
    from .hq import hq_report

    from .hq import check_category, check_class

    out_dir = Path(args.out or (Path("runs") / ("hq_" + Path(args.target).stem)))
    for key, check, value in (("--class", check_class, args.cls), ("--category", check_category, args.category)):
        try:
            check(value)
        except ValueError as exc:
            raise ScenarioError(None, key, str(exc)) from None
    try:
        rep = hq_report(_aircraft_path(args.target) if not Path(args.target).is_file() else args.target,
                        cls=args.cls, category=args.category, out_dir=out_dir, overrides=args.set or ())
    except ValueError as exc:
        if isinstance(exc, ScenarioError):
            raise
        raise ScenarioError(args.target, None, f"a target hq can score ({exc})") from None
    from .plotting import bode_fit_figure

    for name, res in rep.closed_loop.items():
        fit = res.get("fit") or {}
        if "H" in fit:
            p = bode_fit_figure(fit["w_radps"], fit["H"], fit["H_fit"], out_dir / f"bode_{name}.png",
                                f"{name}: closed-loop response and its LOES fit")
            rep.files[f"bode_{name}"] = p
    print(Path(rep.files["md"]).read_text() if "md" in rep.files else "")
    print(f"overall Level {rep.level} (Class {args.cls}, Category {args.category})")
    for k, p in rep.files.items():
        print(f"wrote {p}")
    return EXIT_OK


def build_parser():
    p = argparse.ArgumentParser(prog="flightmfsmc", description="Model-free sliding mode control flight testbed")
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="run a scenario and write its log, figures and summary")
    r.add_argument("scenario", help="scenario TOML file")
    r.add_argument("--out", help="run directory (default runs/<scenario name>)")
    r.add_argument("--set", action="append", metavar="KEY.PATH=VALUE",
                   help="override a scenario value, e.g. --set run.t_final_s=100 (repeatable)")
    r.add_argument("--no-figures", action="store_true", help="skip the figures")
    r.add_argument("--format", default="png", help="comma-separated figure formats: png, svg, pdf (default png)")
    r.add_argument("--dpi", type=int, help="resolution of PNG figures (default 110; 300 for print)")
    r.add_argument("--deg", action="store_true", help="draw angles and rates in deg and deg/s (default rad, rad/s)")
    r.set_defaults(func=cmd_run)
    ls = sub.add_parser("list", help="list shipped scenarios, aircraft, plants and controllers")
    ls.set_defaults(func=cmd_list)
    ky = sub.add_parser("keys", help="the reference of every scenario, sweep and comparison key (from the schemas)")
    ky.add_argument("--out", help="write it to this markdown file instead of printing it")
    ky.set_defaults(func=cmd_keys)
    pl = sub.add_parser("plot", help="redraw the figures of a run directory")
    pl.add_argument("run_dir")
    pl.add_argument("--format", default="png", help="comma-separated figure formats: png, svg, pdf (default png)")
    pl.add_argument("--dpi", type=int, help="resolution of PNG figures (default 110; 300 for print)")
    pl.add_argument("--deg", action="store_true", help="draw angles and rates in deg and deg/s (default rad, rad/s)")
    pl.set_defaults(func=cmd_plot)
    rp = sub.add_parser("report", help="run the thesis scenarios and write the results table")
    rp.add_argument("--out", default="report", help="report directory (default report/)")
    rp.add_argument("--readme", help="also replace the <!-- report:begin/end --> block of this markdown file "
                                     "(docs/results.md)")
    rp.add_argument("--figures", action="store_true", help="also write each run's figures")
    rp.add_argument("--keep-logs", action="store_true", help="keep every run's log (about 0.7 GB in all); by "
                                                               "default only summaries and meta.json stay")
    rp.set_defaults(func=cmd_report)
    cp = sub.add_parser("compare", help="run variants side by side: a comparison file, or one scenario flown by "
                                        "several controllers")
    cp.add_argument("target", help="comparison TOML file ([compare] with [[compare.runs]]) or a scenario file")
    cp.add_argument("--controllers", help="with a scenario: comma-separated 'mfsmc' or 'scenario' (its own controller), "
                                          "shipped presets indi,lqr,pid,smc, or TOML files with a [controller] table")
    cp.add_argument("--mismatch", help="with a scenario: model factors, e.g. 0.5,1,2 (scale the presets' model_scale "
                                       "and the own MFSMC controller's bounds)")
    cp.add_argument("--hq", action="store_true", help="also fit the closed-loop roll LOES (T_R, Level) of each run")
    cp.add_argument("--out", help="output directory (default runs/compare_<file name>)")
    cp.add_argument("--set", action="append", metavar="KEY.PATH=VALUE",
                    help="override a value of every variant, as for run (repeatable)")
    cp.set_defaults(func=cmd_compare)
    ln = sub.add_parser("linearize", help="trim a JSBSim aircraft and write its lateral-directional linear model")
    ln.add_argument("aircraft", help="JSBSim aircraft file or shipped name, e.g. global5000")
    ln.add_argument("--out", help="write the model as a linear-model aircraft TOML file")
    ln.set_defaults(func=cmd_linearize)
    from .fleet import add_fleet_parser
    from .sweep import add_sweep_parser

    add_sweep_parser(sub)
    add_fleet_parser(sub)
    hq = sub.add_parser("hq", help="handling-quality Levels (MIL-F-8785C) of a linear model, JSBSim aircraft or "
                                   "scenario (closed-loop LOES from frequency sweeps)")
    hq.add_argument("target", help="linear aircraft file, JSBSim aircraft file or shipped name, or a scenario")
    hq.add_argument("--class", dest="cls", default="II", help="aircraft class I, II, II-C, II-L, III, IV (default II)")
    hq.add_argument("--category", default="A", help="flight-phase category A, B, C (default A)")
    hq.add_argument("--out", help="output directory (default runs/hq_<name>)")
    hq.add_argument("--set", action="append", metavar="KEY.PATH=VALUE", help="scenario override (repeatable)")
    hq.set_defaults(func=cmd_hq)
    return p


def _sigterm_as_interrupt(signum, frame):
    raise KeyboardInterrupt


def _from_set(exc, sets):
    """``" (given by --set KEY=VALUE)"`` when the bad key of ``exc`` is one a ``--set`` override wrote (the message
    names the scenario file, which does not hold that value), else ``""``."""
    key = getattr(exc, "key", None)
    for s in sets or ():
        k = s.split("=", 1)[0].strip()
        if key and (key == k or key.startswith(k + ".") or k.startswith(key + ".")):
            return f" (given by --set {s})"
    return ""


def _traceback_file(exc):
    """Write ``exc``'s traceback to a new file in the temporary directory; ``'traceback in <file>'``, or why not."""
    import tempfile
    import traceback

    try:
        fd, name = tempfile.mkstemp(prefix="flightmfsmc-traceback-", suffix=".txt")
        with os.fdopen(fd, "w") as f:
            f.write("".join(traceback.format_exception(exc)))
        return f"traceback in {name}"
    except OSError as err:
        return f"its traceback could not be written: {err}"


def main(argv=None):
    args = build_parser().parse_args(argv)
    import signal
    import threading

    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGTERM, _sigterm_as_interrupt)   # SIGTERM stops a run like Ctrl-C
    else:
        previous = None
    try:
        return args.func(args)
    except KeyboardInterrupt:
        print("flightmfsmc: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except ScenarioError as exc:
        print(f"flightmfsmc: error: {exc}{_from_set(exc, getattr(args, 'set', None))}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except BrokenPipeError:      # the reader went away (``flightmfsmc list | head``): nothing to say to it
        try:
            sys.stdout = open(os.devnull, "w")     # the interpreter's own flush at exit would fail again
        except OSError:
            pass
        return EXIT_BROKEN_PIPE
    except OSError as exc:       # e.g. a disk that filled up while writing: say which file and why
        where = f"{exc.filename}: " if getattr(exc, "filename", None) else ""
        print(f"flightmfsmc: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except json.JSONDecodeError as exc:
        print(f"flightmfsmc: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except Exception as exc:     # a bug (of the testbed or of a plug-in's code): one line, the traceback to a file
        print(f"flightmfsmc: error: {type(exc).__name__}: {exc} (an error of the code, not of the input; "
              f"{_traceback_file(exc)})", file=sys.stderr)
        return EXIT_CODE_ERROR
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":
    sys.exit(main())
