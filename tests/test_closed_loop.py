"""The compiled closed loop (flightmfsmc.kernels.closed_loop) through the batched engine.

Oracle: the single-run loop (:func:`flightmfsmc.simulation.simulate` with the package's classes, which
wrap the same step kernels) as in tests/test_batched_speed_parity.py.  Checked here: one run on the
compiled loop (:func:`flightmfsmc.batched.simulate_spec`) gives the single run's log bit for bit;
the loop resumed over many small chunks, and run over the cores or on one, gives the same logs and
summaries bit for bit as one chunk; a run stopped between chunks is interrupted with the rows before.
"""
import math

import numpy as np
import pytest

from conftest import THESIS, single_run_scaled
from flightmfsmc import scenario as scn
from flightmfsmc.batched import METRICS, run_spec, simulate_batched, simulate_spec

ROLL = THESIS / "3_3_4_roll.toml"
YAW = THESIS / "3_3_4_yaw.toml"


def _bits(a):
    a = np.ascontiguousarray(a, dtype=float)
    return np.where(np.isnan(a), 0, a.view(np.int64)), np.isnan(a)


def _same_log(a, b):
    assert list(a.columns) == list(b.columns) and len(a) == len(b)
    for c in a.columns:
        (xa, na), (xb, nb) = _bits(a[c].to_numpy(float)), _bits(b[c].to_numpy(float))
        assert np.array_equal(na, nb) and np.array_equal(xa, xb), c


def _same(x, y):
    if isinstance(x, dict):
        return isinstance(y, dict) and set(x) == set(y) and all(_same(x[k], y[k]) for k in x)
    if isinstance(x, float) and isinstance(y, float):
        return (x == y and math.copysign(1.0, x) == math.copysign(1.0, y)) or (math.isnan(x) and math.isnan(y))
    return type(x) is type(y) and x == y


@pytest.mark.parametrize("path, extra", [(ROLL, []), (YAW, []),
                                         (ROLL, ["controller.aileron.estimator.enabled=true",
                                                 "controller.rudder.estimator.enabled=true"])])
def test_one_run_on_the_compiled_loop_is_the_single_run(path, extra):
    over = ["run.t_final_s=1.5"] + extra
    cfg, p = scn.load(path, over)
    res = simulate_spec(run_spec(cfg, p))
    single, summary = single_run_scaled(path, over)
    _same_log(single.log, res.log)
    assert res.summary["status"] == summary["status"] == "ok"
    for y_name, m in summary["channels"].items():
        for key in set(m) & set(METRICS):
            v, w = m[key], res.summary["channels"][y_name][key]
            if isinstance(v, float) and isinstance(w, float):
                assert w == pytest.approx(v, rel=1e-10, abs=1e-300), (y_name, key)
            else:
                assert v == w, (y_name, key)


def test_chunks_and_cores_change_nothing():
    cfg, p = scn.load(ROLL, ["run.t_final_s=0.8", "channels.aileron.command.signals.0.amplitude=5.0"])
    base = run_spec(cfg, p)
    rng = np.random.default_rng(3)
    specs = [base.with_B(base.B * np.exp(rng.uniform(-0.7, 0.7, base.B.shape))) for _ in range(6)]
    ref = simulate_batched(specs, keep=range(6), history_every=10, chunk_steps=10 ** 6, parallel=False)
    for kw in (dict(chunk_steps=37, parallel=False), dict(chunk_steps=100, parallel=True)):
        got = simulate_batched(specs, keep=range(6), history_every=10, **kw)
        for a, b in zip(ref, got):
            _same_log(a.log, b.log)
            assert _same(a.summary, b.summary)
            for k in a.decimated:
                assert np.array_equal(a.decimated[k], b.decimated[k], equal_nan=True)


def test_stopping_between_chunks_is_an_interrupt_with_the_rows_before():
    cfg, p = scn.load(ROLL, ["run.t_final_s=1.0"])
    spec = run_spec(cfg, p)
    seen = []
    res = simulate_spec(spec, chunk_steps=200, on_chunk=lambda engine, k: seen.append(k) or k >= 400)
    assert seen == [200, 400]
    assert res.summary["status"] == "interrupted" and len(res.log) == 400
    assert res.summary["reason"] == "interrupted by the user (SIGINT or SIGTERM) at t = 0.4000 s"
    full = simulate_spec(spec)
    _same_log(full.log.iloc[:400].reset_index(drop=True), res.log)
