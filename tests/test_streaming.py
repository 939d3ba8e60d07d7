"""The log streamed a chunk at a time: the same log, the same metrics, the same figures' series.

Oracles:
- the loop's chunking is invisible: a run cut into chunks of 7 controller steps logs bit for bit what
  the same run logs in one chunk (references with their filter state carried across chunks,
  coordination terms, sensors and faults included);
- a run streamed to its directory (``keep_log=False``, what ``flightmfsmc run`` does) writes the
  same log bytes as the whole-log writer, and its summary equals the one computed from the whole
  log within 1e-12 relative (the only difference allowed is the order of floating-point sums);
- the chunked metrics against a second, whole-array implementation written here from numpy and
  python-control's ``step_info`` (the form the metrics had before they streamed), on generated
  logs with nans, limits, faults' limit changes, a held command (``every`` > 1) and random chunking;
- the decimated figure series against pandas: each bin's minimum and maximum equal those of the
  raw rows (``groupby``), the derived sliding shares equal ``cumsum`` / ``rolling`` of the whole log.
"""
import json
import math

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings, strategies as st

from conftest import SCENARIOS, THESIS, assert_summaries_close
from flightmfsmc import simulation
from flightmfsmc.logio import LogWriter, iter_log, write_log
from flightmfsmc.metrics import ChannelStats, chatter_index, limit_activity, step_figures, total_variation
from flightmfsmc.plotting import SLIDING_WINDOW, FigureData
from flightmfsmc.runner import read_run, run_scenario
from flightmfsmc.simulation import Channel


def _logs_equal(a, b):
    assert list(a.columns) == list(b.columns)
    assert len(a) == len(b)
    for c in a.columns:
        np.testing.assert_array_equal(a[c].to_numpy(), b[c].to_numpy(), err_msg=c)


@pytest.mark.parametrize("scenario, overrides", [
    (THESIS / "3_3_4_roll.toml", ["run.t_final_s=0.5", "run.controller_every=3"]),
    (SCENARIOS / "any/roll_step.toml", ["run.t_final_s=1.5"]),                       # coordination, zero tuning
    (SCENARIOS / "robustness/thesis_roll_sensor_chain.toml", ["run.t_final_s=0.5"]),  # sensors
    (SCENARIOS / "robustness/thesis_roll_actuator_faults.toml", []),                  # faults
])
def test_chunking_does_not_change_the_log(monkeypatch, scenario, overrides):
    whole = run_scenario(scenario, overrides)
    monkeypatch.setattr(simulation, "CHUNK_STEPS", 7)
    chunked = run_scenario(scenario, overrides)
    assert len(whole.log) > 20 * 7      # many chunks
    _logs_equal(whole.log, chunked.log)
    assert chunked.summary["status"] == whole.summary["status"]


@pytest.mark.parametrize("fmt", ["csv", "parquet"])
def test_a_streamed_run_writes_what_the_whole_log_writer_writes(tmp_path, monkeypatch, fmt):
    monkeypatch.setattr(simulation, "CHUNK_STEPS", 500)    # a 3 s run in 7 chunks
    ov = ["run.t_final_s=3", f"run.log_format={fmt}"]
    whole = run_scenario(THESIS / "3_3_4_roll.toml", ov, out_dir=tmp_path / "whole", figures=False)
    streamed = run_scenario(THESIS / "3_3_4_roll.toml", ov, out_dir=tmp_path / "streamed", figures=False,
                            keep_log=False)
    assert streamed.log is None
    name = f"log.{fmt}"
    if fmt == "csv":
        assert (tmp_path / "whole" / name).read_bytes() == (tmp_path / "streamed" / name).read_bytes()
    log, meta, summary = read_run(tmp_path / "streamed")
    _logs_equal(whole.log, log)
    assert_summaries_close(json.loads((tmp_path / "whole" / "summary.json").read_text()), summary)
    m_whole = json.loads((tmp_path / "whole" / "meta.json").read_text())
    assert meta["columns"] == m_whole["columns"] == list(whole.log.columns)


def test_log_writer_chunks_are_the_whole_file_and_read_back_in_blocks(tmp_path):
    rng = np.random.default_rng(3)
    df = pd.DataFrame(rng.standard_normal((3000, 4)) * 10.0 ** rng.integers(-300, 300, (3000, 4)),
                      columns=["t_s", "a_rad", "b", "c"])
    df.loc[5, "a_rad"], df.loc[9, "b"] = np.nan, -np.inf
    df["k"] = np.arange(3000)
    write_log(df, tmp_path / "one.csv")
    with LogWriter(tmp_path / "chunks.csv") as w:
        for i in range(0, 3000, 777):
            w.write(df.iloc[i:i + 777])
    assert (tmp_path / "one.csv").read_bytes() == (tmp_path / "chunks.csv").read_bytes()
    parts = list(iter_log(tmp_path / "chunks.csv", block_bytes=8192))
    assert len(parts) > 5
    _logs_equal(df, pd.concat(parts, ignore_index=True))


# ---- the chunked metrics against a whole-array implementation --------------------------------------

def _whole_array_metrics(log, ch, magnitude, transient_s, dt, step, every, limits):
    """The channel metrics computed on whole arrays (numpy, control.step_info): the oracle."""
    t = log["t_s"].to_numpy()
    y = log[ch.y].to_numpy()
    e = y - log[f"{ch.y}_ref"].to_numpy()
    u = log[f"{ch.input}_cmd"].to_numpy()
    after = t >= transient_s
    finite = np.isfinite(e)

    def f(x):
        x = float(x)
        return x if math.isfinite(x) else None

    out = {
        "max_error_pct": f(np.max(np.abs(e[after])) / magnitude * 100.0) if after.any() and magnitude > 0 else None,
        "max_abs_error": f(np.max(np.abs(e[after]))) if after.any() else None,
        "rms_error": f(np.sqrt(np.mean(e[finite] ** 2))) if finite.any() else None,
        "command_magnitude": f(magnitude),
        "max_abs_u": f(np.max(np.abs(u))),
        "max_abs_u_rate": f(np.max(np.abs(np.diff(u))) / dt) if u.size > 1 else None,
        "total_variation_u": f(total_variation(u)),
        "chatter_index": f(chatter_index(u, dt)) if np.all(np.isfinite(u)) else None,
        "chatter_index_after_transient": f(chatter_index(u[after], dt))
        if after.sum() > 1 and np.all(np.isfinite(u[after])) else None,
    }
    uc, tc = u[::every], t[::every]
    du = np.diff(uc) / (every * dt)
    late = tc[1:] >= transient_s
    fin = late.any() and np.all(np.isfinite(du[late]))
    out["rms_u_rate"] = f(np.sqrt(np.mean(du[late] ** 2))) if fin else None
    out["max_abs_u_rate_after_transient"] = f(np.max(np.abs(du[late]))) if fin else None
    d = log[ch.input].to_numpy()
    args = (t, d, dt, limits["rate_limit_ps"], limits["position_limit"], limits["changes"])
    rate_pct, pos_pct = limit_activity(*args, t_from=transient_s)
    rate_all, pos_all = limit_activity(*args)
    out["rate_limited_pct"], out["position_limited_pct"] = rate_pct, pos_pct
    out["within_limits"] = (None if rate_pct is None and pos_pct is None
                            else not any(v for v in (rate_pct, pos_pct) if v is not None))
    out["rate_limited_pct_whole_run"], out["position_limited_pct_whole_run"] = rate_all, pos_all
    out["within_limits_whole_run"] = (None if rate_all is None and pos_all is None
                                      else not any(v for v in (rate_all, pos_all) if v is not None))
    flag = log["x_sliding_ok_flag"].to_numpy()
    inside = log["x_inside_layer_flag"].to_numpy() > 0.5
    out["sliding_condition_pct"] = f(100.0 * flag.mean())
    out["sliding_condition_outside_pct"] = f(100.0 * flag[~inside].mean()) if (~inside).any() else None
    out["sliding_condition_inside_pct"] = f(100.0 * flag[inside].mean()) if inside.any() else None
    out["inside_layer_pct"] = f(100.0 * inside.mean())
    phi = log["x_phi_radps"].to_numpy()
    out["phi_min"], out["phi_max"] = f(np.nanmin(phi)), f(np.nanmax(phi))
    out["b_hat_final"] = f(log["x_b_hat_radps2_per_rad"].iloc[-1])
    out["b_true_final"] = f(log["x_b_true_radps2_per_rad"].iloc[-1])
    out.update(step_figures(t, y, step[1], step[0]))
    return out


def _generated_log(seed, n, nan_at, dt):
    rng = np.random.default_rng(seed)
    t = np.arange(n) * dt
    y_final = 2.0
    # a second-order-like response with noise: rises, overshoots, settles (or not, with the noise)
    y = y_final * (1 - np.exp(-t / 0.05) * np.cos(t / 0.04)) + rng.normal(0, 0.03, n)
    y[t < 0.01] = 0.0
    u = np.repeat(rng.normal(0, 1, (n + 2) // 3), 3)[:n]
    d = np.clip(np.cumsum(rng.normal(0, 0.02, n)), -0.3, 0.3)
    log = pd.DataFrame({"t_s": t, "k": np.arange(n), "y_radps": y, "y_radps_ref": y_final * (1 - np.exp(-t / 0.05)),
                        "da_rad": d, "da_rad_cmd": u,
                        "x_sliding_ok_flag": (rng.random(n) > 0.3).astype(float),
                        "x_inside_layer_flag": (rng.random(n) > 0.6).astype(float),
                        "x_phi_radps": rng.random(n), "x_b_hat_radps2_per_rad": rng.random(n),
                        "x_b_true_radps2_per_rad": rng.random(n)})
    for i in nan_at:
        if i < n:
            log.loc[i, "y_radps"] = np.nan
            log.loc[i, "x_phi_radps"] = np.nan
    return log


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31), n=st.integers(2, 700), cuts=st.lists(st.integers(1, 699), max_size=8),
       every=st.sampled_from([1, 3]), transient=st.sampled_from([0.0, 0.05, 0.3, 10.0]),
       nan_at=st.lists(st.integers(0, 699), max_size=3), pos_limit=st.sampled_from([math.inf, 0.1, 0.3]),
       change=st.booleans())
def test_chunked_metrics_equal_the_whole_array_metrics(seed, n, cuts, every, transient, nan_at, pos_limit, change):
    dt = 0.001
    log = _generated_log(seed, n, nan_at, dt)
    ch = Channel(name="x", reference=None, input="da_rad", y="y_radps", ydot="y_radps")
    limits = {"rate_limit_ps": 10.0, "position_limit": pos_limit,
              "changes": [(0.2, "position_limit", 0.05), (0.1, "rate_limit", 5.0)] if change else []}
    args = (ch, 2.0, transient, dt, (0.01, 2.0), every, limits)
    want = _whole_array_metrics(log, *args)
    acc = ChannelStats(*args)
    edges = sorted({0, n, *[c for c in cuts if c < n]})
    for a, b in zip(edges[:-1], edges[1:]):
        acc.feed(log.iloc[a:b])
    got = acc.result()
    assert set(want) <= set(got)
    for k, v in want.items():
        if isinstance(v, float):
            # sums taken a chunk at a time: the order of additions differs (a few ulp per chunk)
            assert got[k] == pytest.approx(v, rel=1e-10, abs=1e-12), k
        else:
            assert got[k] == v, k


# ---- the figures' series ---------------------------------------------------------------------------

@pytest.mark.parametrize("n, cuts", [(50_000, [1, 17_000, 17_001, 40_000]), (3_000, [1000, 2000])])
def test_figure_series_keep_every_bins_extremes_and_the_exact_shares(n, cuts):
    rng = np.random.default_rng(7)
    log = pd.DataFrame({"t_s": np.arange(n) * 1e-3, "p_radps": np.cumsum(rng.normal(0, 1, n)),
                        "p_radps_ref": rng.normal(0, 1, n), "a_sliding_ok_flag": (rng.random(n) > 0.5) * 1.0})
    data = FigureData([{"name": "a", "y": "p_radps", "ydot": "pdot"}], n, bins=1000)
    edges = [0] + cuts + [n]
    for a, b in zip(edges[:-1], edges[1:]):
        data.feed(log.iloc[a:b])
    out = data.frame()
    err = log["p_radps"] - log["p_radps_ref"]
    share = 100.0 * log["a_sliding_ok_flag"].cumsum() / np.arange(1, n + 1)
    window = 100.0 * log["a_sliding_ok_flag"].rolling(SLIDING_WINDOW, min_periods=1).mean()
    if n <= 4000:                  # short: kept whole
        assert len(out) == n
        np.testing.assert_allclose(out["p_radps_error"], err, rtol=0, atol=0)
        np.testing.assert_allclose(out["a_sliding_share_pct"], share, rtol=1e-12)
        np.testing.assert_allclose(out["a_sliding_window_pct"], window, rtol=1e-9, atol=1e-9)
        return
    m = data.per_bin
    assert m == 50 and len(out) == 4 * (n // m)
    full = log.assign(p_radps_error=err, a_sliding_share_pct=share, a_sliding_window_pct=window)
    g = full.groupby(np.arange(n) // m)
    for col in ("p_radps", "p_radps_error", "a_sliding_share_pct", "a_sliding_window_pct"):
        v = out[col].to_numpy().reshape(-1, 4)
        np.testing.assert_allclose(v[:, 0], g[col].first(), rtol=1e-9, atol=1e-9, err_msg=col)
        np.testing.assert_allclose(v[:, 1], g[col].min(), rtol=1e-9, atol=1e-9, err_msg=col)
        np.testing.assert_allclose(v[:, 2], g[col].max(), rtol=1e-9, atol=1e-9, err_msg=col)
        np.testing.assert_allclose(v[:, 3], g[col].last(), rtol=1e-9, atol=1e-9, err_msg=col)
    tt = out["t_s"].to_numpy().reshape(-1, 4)
    np.testing.assert_array_equal(tt[:, 0], g["t_s"].first())
    np.testing.assert_array_equal(tt[:, 3], g["t_s"].last())


def test_step_figures_streamed_with_a_cut_at_every_row_near_the_settling_time():
    """A clean first-order step (no noise): the last sample outside the 2 % band is one definite row;
    a chunk that ends exactly there must take the settling time from the next chunk's first row.
    Oracle: python-control's step_info on the whole response (through :func:`step_figures`)."""
    dt, n = 0.001, 400
    t = np.arange(n) * dt
    y = 2.0 * (1 - np.exp(-t / 0.05))
    log = pd.DataFrame({"t_s": t, "y_radps": y, "y_radps_ref": y, "da_rad_cmd": np.zeros(n),
                        "x_b_true_radps2_per_rad": np.ones(n)})
    ch = Channel(name="x", reference=None, input="da_rad", y="y_radps", ydot="y_radps")
    want = step_figures(t, y, 2.0, 0.0)
    last_out = int(np.nonzero(np.abs(y / 2.0 - 1) >= 0.02)[0][-1])
    assert 150 < last_out < 250 and want["settling_time_s"] == pytest.approx((last_out + 1) * dt)
    for cut in range(last_out - 2, last_out + 4):
        acc = ChannelStats(ch, 2.0, 0.0, dt, (0.0, 2.0))
        acc.feed(log.iloc[:cut])
        acc.feed(log.iloc[cut:])
        got = acc.result()
        for k in ("overshoot_pct", "rise_time_s", "settling_time_s"):
            assert got[k] == pytest.approx(want[k], rel=1e-12), (cut, k)


def test_a_log_taken_in_part_leaves_its_tail_numbered_after_the_rows_taken():
    """``engine.take_history`` streams a compiled run's log; the rows no ``on_chunk`` took are the result's
    ``log``, numbered from where the takes stopped (``k`` and ``t_s = k dt`` continue the taken rows, not
    restart at 0).  Here only the first of 4 chunks is taken.  Oracle: the per-step loop
    (:func:`flightmfsmc.simulation.simulate`) on the same scenario: the taken rows and the tail together
    are its log, bit for bit (tolerance: none), and the tail's ``k`` is ``len(taken) ..``."""
    from conftest import single_run_scaled
    from flightmfsmc import scenario as scn
    from flightmfsmc.batched import run_spec, simulate_spec

    ov = ["run.t_final_s=0.4"]
    spec = run_spec(*scn.load(THESIS / "3_3_4_roll.toml", ov))
    taken = []

    def on_chunk(engine, k_end):
        if not taken:
            taken.append(engine.take_history(0))
        return False

    res = simulate_spec(spec, keep_log=True, chunk_steps=100, on_chunk=on_chunk)
    ref, _ = single_run_scaled(THESIS / "3_3_4_roll.toml", ov)
    assert len(taken[0]) == 100 and res.log is not None and len(res.log) == len(ref.log) - 100 == 301
    assert res.log["k"].iloc[0] == 100 and res.log["t_s"].iloc[0] == ref.log["t_s"].iloc[100]
    _logs_equal(pd.concat([taken[0], res.log], ignore_index=True), ref.log)


@pytest.mark.parametrize("blocks_api", [True, False], ids=["from_blocks", "insert"])
def test_the_compiled_log_frame_is_the_per_step_loops_either_way(monkeypatch, blocks_api):
    """The compiled loop's log frame is made from its buffer's blocks by pandas' ``create_dataframe_from_blocks``
    where pandas has it (3.0 on), else by an insert of ``k``: both give the per-step loop's frame (the oracle,
    :func:`flightmfsmc.simulation.simulate` through ``run.engine = "python"``), values, column order, column
    dtypes and index, compared exactly, over several chunks (one frame of many blocks).  Catches ``k`` placed
    elsewhere, a float ``k`` and a column shifted by the placement."""
    from flightmfsmc.batched import engine

    if not blocks_api:
        monkeypatch.setattr(engine, "_frame_from_blocks", lambda: None)
    elif engine._frame_from_blocks() is None:
        pytest.skip("this pandas has no create_dataframe_from_blocks")
    ov = ["run.t_final_s=0.3"]
    ref = run_scenario(THESIS / "3_3_4_roll.toml", ov + ['run.engine="python"']).log
    monkeypatch.setattr(simulation, "CHUNK_STEPS", 64)
    ours = run_scenario(THESIS / "3_3_4_roll.toml", ov).log
    pd.testing.assert_frame_equal(ours, ref, check_exact=True)
    assert list(ours.columns[:2]) == ["t_s", "k"] and ours["k"].dtype == np.int64
