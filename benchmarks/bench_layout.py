"""Two layout choices of the compiled closed loop, each beside its alternative, in one process.

1. The affine map of the linear plant step (:func:`flightmfsmc.kernels.linear.linear_step`): the
   state terms and the input terms of a row summed in two loops, against the previous single loop that
   tested each term's source (``j < n``: a state, else an input).  Both are compiled here the same way
   (``numba.njit``, no fastmath) and step the thesis lateral model (4 states, 2 inputs, 6 outputs;
   its ZOH at 1 kHz) 10,000 times from the same inputs; their states are checked equal bit for bit.
2. The log buffer a run's rows are written to, the layout kept and the one tried and dropped:
   column-major (each value of a step goes to its own column, ``width`` store streams one row of the
   log apart; the frame takes the block as it is) against row-major (a step writes its values to one
   contiguous row, then one transposed copy makes the frame's columns contiguous), for 10,001 rows of
   about the 3.3.4 roll case's width.
3. The column stride of that buffer in the engine itself: the 3.3.4 roll case (10 s) through
   :func:`flightmfsmc.batched.simulate_spec` with the log kept and the command line's chunk of 16,384 steps,
   its columns padded to one cache line past a multiple of 4 KiB
   (:func:`flightmfsmc.batched.engine.log_columns_stride`), against columns exactly a chunk long (a power
   of two: every column of a row in the same cache sets); the two logs are checked equal.

The machine is shared and its speed drifts (about +-30 % between processes), so each pair is timed
interleaved (``--repeats`` rounds, each round both codes once), and the median of the per-round
ratios is printed with the fastest time of each.

Usage: ``python benchmarks/bench_layout.py [--repeats 31]``
"""
from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numba
import numpy as np

from flightmfsmc.discretize import zoh
from flightmfsmc.kernels.linear import affine_terms, linear_step
from flightmfsmc.plants.linear import load_linear_model

ROOT = Path(__file__).resolve().parent.parent


@numba.njit(cache=False)
def _affine_one_loop(cnt, src, coef, x, d, out, r):
    """The previous affine map: one loop over a row's terms, each tested for its source."""
    n = x.shape[1]
    for i in range(cnt.shape[1]):
        t_n = cnt[r, i]
        if t_n == 0:
            out[r, i] = 0.0
            continue
        j = src[r, i, 0]
        acc = coef[r, i, 0] * (x[r, j] if j < n else d[r, j - n])
        for t in range(1, t_n):
            j = src[r, i, t]
            acc = acc + coef[r, i, t] * (x[r, j] if j < n else d[r, j - n])
        out[r, i] = acc


@numba.njit(cache=False)
def _run_one_loop(sc, ss, sf, oc, os_, of, x, xn, y, inputs):
    for k in range(inputs.shape[0]):
        _affine_one_loop(sc, ss, sf, x, inputs[k:k + 1], xn, 0)
        _affine_one_loop(oc, os_, of, xn, inputs[k:k + 1], y, 0)
        for i in range(x.shape[1]):
            x[0, i] = xn[0, i]


@numba.njit(cache=False)
def _run_two_loops(sc, ss, sf, oc, os_, of, x, xn, y, inputs):
    for k in range(inputs.shape[0]):
        linear_step(sc, ss, sf, oc, os_, of, x, inputs[k:k + 1], xn, y, 0)
        for i in range(x.shape[1]):
            x[0, i] = xn[0, i]


def _one_loop_terms(M, N):
    """The previous terms: a count per row, sources ``j < n`` states and ``n + i`` inputs."""
    cnt, src, coef = affine_terms(M, N)
    n = M.shape[2]
    src = src.copy()
    for r in range(src.shape[0]):
        for i in range(src.shape[1]):
            src[r, i, cnt[r, i, 0]:cnt[r, i, 1]] += n
    return np.ascontiguousarray(cnt[:, :, 1]), src, coef


@numba.njit(cache=False)
def _write_rows(buf, vals):
    """Row-major: value p of step k at buf[k, p]."""
    for k in range(buf.shape[0]):
        for p in range(buf.shape[1]):
            buf[k, p] = vals[p] + k
    return buf


@numba.njit(cache=False)
def _write_columns(buf, vals):
    """Column-major: value p of step k at buf[p, k]."""
    for k in range(buf.shape[1]):
        for p in range(buf.shape[0]):
            buf[p, k] = vals[p] + k
    return buf


def _interleaved(a, b, repeats):
    ta, tb, ratios = [], [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        a()
        t1 = time.perf_counter()
        b()
        t2 = time.perf_counter()
        ta.append(t1 - t0)
        tb.append(t2 - t1)
        ratios.append((t2 - t1) / (t1 - t0))
    return min(ta), min(tb), statistics.median(ratios)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=31)
    args = ap.parse_args(argv)
    model = load_linear_model(ROOT / "aircraft" / "thesis_lateral.toml")
    A, B, C, D = (np.asarray(model[k], dtype=float) for k in "ABCD")
    Ad, Bd = zoh(A, B, 0.001)
    new_terms = affine_terms(Ad[None], Bd[None]) + affine_terms(C[None], D[None])
    old_terms = _one_loop_terms(Ad[None], Bd[None]) + _one_loop_terms(C[None], D[None])
    inputs = np.random.default_rng(0).normal(0.0, 0.01, (10000, 2))
    n, q = A.shape[0], C.shape[0]
    states = {}

    def run(fn, terms, key):
        def go():
            x, xn, y = np.full((1, n), 0.01), np.zeros((1, n)), np.zeros((1, q))
            fn(*terms, x, xn, y, inputs)
            states[key] = (x.copy(), y.copy())
        return go

    new, old = run(_run_two_loops, new_terms, "new"), run(_run_one_loop, old_terms, "old")
    new(), old()                                    # compile
    if not (np.array_equal(states["new"][0], states["old"][0]) and np.array_equal(states["new"][1], states["old"][1])):
        raise SystemExit("the two affine maps disagree: the benchmark compares different arithmetic")
    t_new, t_old, ratio = _interleaved(new, old, args.repeats)
    print(f"linear plant step, thesis lateral model, 10,000 steps: two loops {t_new / 1e4 * 1e9:.1f} ns per step, "
          f"one loop with a source test {t_old / 1e4 * 1e9:.1f} ns; old / new median ratio {ratio:.2f}")
    width, rows = 45, 10001
    vals = np.arange(width, dtype=float)
    row_buf, col_buf = np.empty((rows, width)), np.empty((width, rows))

    def rows_then_transpose():
        np.ascontiguousarray(_write_rows(row_buf, vals).T)

    def columns():
        _write_columns(col_buf, vals)

    rows_then_transpose(), columns()
    if not np.array_equal(row_buf.T, col_buf):
        raise SystemExit("the two log layouts hold different values")
    t_r, t_c, ratio = _interleaved(rows_then_transpose, columns, args.repeats)
    print(f"log of {rows} rows x {width} values: row-major writes + transposed copy {t_r * 1e3:.2f} ms, column-major "
          f"writes {t_c * 1e3:.2f} ms; column-major / row-major median ratio {ratio:.2f}")
    _stride(args.repeats)


def _stride(repeats):
    from flightmfsmc import batched, scenario as scn
    from flightmfsmc.batched import engine

    spec = batched.run_spec(*scn.load(ROOT / "scenarios" / "thesis" / "3_3_4_roll.toml"))
    padded = engine.log_columns_stride
    logs = {}

    def run(stride, key):
        def go():
            engine.log_columns_stride = stride
            try:
                logs[key] = batched.simulate_spec(spec, chunk_steps=16384).log
            finally:
                engine.log_columns_stride = padded
        return go

    pad, pow2 = run(padded, "padded"), run(lambda rows: int(rows), "power of two")
    pad(), pow2()
    if not logs["padded"].equals(logs["power of two"]):
        raise SystemExit("the two column strides gave different logs")
    t_p, t_2, ratio = _interleaved(pad, pow2, repeats)
    print(f"engine, 3.3.4 roll 10 s with its log, chunk 16384: columns padded to {padded(16384)} values "
          f"{t_p * 1e3:.2f} ms, columns of 16384 {t_2 * 1e3:.2f} ms; power-of-two / padded median ratio {ratio:.2f}")


if __name__ == "__main__":
    main()
