"""The law benchmark runs and compares every law it names (its timings are not checked here:
speed targets live in the benchmark's own output, never in a timed test).

Oracle: the benchmark's rows, one per law, each with two positive times and their ratio; a
benchmark that lost a law or broke its import of the tests' old implementations fails here."""
import importlib.util
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_bench_laws_times_every_law_against_the_code_before_it(capsys):
    spec = importlib.util.spec_from_file_location("bench_laws", ROOT / "benchmarks" / "bench_laws.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    mod.main(["--repeats", "1", "--steps", "30"])
    rows = re.findall(r"^  (.+?)\s+before\s+([\d.]+) us\s+compiled\s+([\d.]+) us\s+speed-up\s+([\d.]+)x$",
                      capsys.readouterr().out, re.M)
    names = [r[0].strip() for r in rows]
    assert names == ["MIMO MFSMC (2 ch)", "PID (1 ch)", "SMC (1 ch)", "LQR (2 ch)", "INDI (2 ch)",
                     "RLS (1 out, 0 states)", "RLS (2 out, 4 states)"]
    for _, before, after, ratio in rows:
        assert float(before) > 0 and float(after) > 0
        # the times are printed to 0.01 us: their ratio within 3 % and 0.01 of the printed one
        assert abs(float(ratio) - float(before) / float(after)) <= 0.01 + 0.03 * float(ratio)


def test_bench_layout_compares_codes_that_compute_the_same_values(capsys):
    """The layout benchmark's three pairs run and agree (it exits with a message when the previous affine map,
    rebuilt from today's terms, the two log layouts or the engine's two column strides give other
    values: a change of ``affine_terms``' format that the benchmark's conversion no longer matches fails
    here); its rows parse, times positive."""
    spec = importlib.util.spec_from_file_location("bench_layout", ROOT / "benchmarks" / "bench_layout.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    mod.main(["--repeats", "1"])
    out = capsys.readouterr().out
    plant = re.search(r"two loops ([\d.]+) ns per step, one loop with a source test ([\d.]+) ns; old / new median "
                      r"ratio ([\d.]+)", out)
    log = re.search(r"row-major writes \+ transposed copy ([\d.]+) ms, column-major writes ([\d.]+) ms", out)
    stride = re.search(r"columns padded to (\d+) values ([\d.]+) ms, columns of 16384 ([\d.]+) ms", out)
    assert plant and log and stride, out
    assert all(float(v) > 0 for v in plant.groups() + log.groups() + stride.groups())
    assert int(stride.group(1)) == 16392       # 32 x 512 + 8: one cache line past 128 KiB
