"""Peak memory of a long run against a short one, side by side: the 3.3.4 roll case at 1 kHz.

Each run is a fresh process (``flightmfsmc run ...``, log written; once with ``--no-figures``, once
with the figures) whose peak resident set size it prints itself (``ru_maxrss``). The target (issue
"Reliability"): a 1000 s run within 1.5x of a 10 s run. Usage:
``python benchmarks/bench_memory.py [--long-s 1000]``.
"""
import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def peak_rss_mib(t_final_s, figures):
    with tempfile.TemporaryDirectory() as d:
        cmd = [sys.executable, "-c",
               "import resource, sys; from flightmfsmc.cli import main; code = main(sys.argv[1:]); "
               "print('PEAK', resource.getrusage(resource.RUSAGE_SELF).ru_maxrss); sys.exit(code)",
               "run", str(ROOT / "scenarios/thesis/3_3_4_roll.toml"), "--set", f"run.t_final_s={t_final_s}",
               "--set", "run.max_abs_command=1e12", "--set", "run.max_abs_output=1e12",
               "--out", str(Path(d) / "r")] + ([] if figures else ["--no-figures"])
        t0 = time.perf_counter()
        r = subprocess.run(cmd, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        peak = next(int(line.split()[1]) for line in r.stdout.splitlines() if line.startswith("PEAK"))
        return peak / 1024.0, wall, r.returncode


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--short-s", type=float, default=10.0)
    ap.add_argument("--long-s", type=float, default=1000.0)
    args = ap.parse_args()
    for figures in (False, True):
        what = "with figures" if figures else "--no-figures"
        short, ws, cs = peak_rss_mib(args.short_s, figures)
        long_, wl, cl = peak_rss_mib(args.long_s, figures)
        print(f"{what}: {args.short_s:g} s run: peak RSS {short:.0f} MiB, {ws:.1f} s wall, exit {cs}")
        print(f"{what}: {args.long_s:g} s run: peak RSS {long_:.0f} MiB, {wl:.1f} s wall, exit {cl}")
        print(f"{what}: ratio long / short: {long_ / short:.2f} (target <= 1.5)")


if __name__ == "__main__":
    main()
