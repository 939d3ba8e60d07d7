"""The streamed log's edges, each test written against a mutation of the streaming code that the other
tests let through (mutation testing of the chunked loop, metrics, figure series, log reader and runner).

Oracles:
- a scripted loop (a plant that integrates its input, a controller that outputs its step counter,
  a reference ``y_d = t``) whose every logged value has a closed form, so each chunk's rows, the
  chunk edges and the stop row are checked exactly (integers and sums of integers: no tolerance);
- the whole-array metrics of ``test_streaming`` (numpy, python-control's ``step_info``) on logs
  with non-finite commands, a response that falls back from its target, and short last chunks;
- pandas ``groupby`` of the raw rows for every bin of the figure series, the partial last bin included;
- the documented invariants: the sink is called at least once, gc's state is restored, a sink's
  exception reaches the caller as itself, a streamed log is never refused for the machine's memory,
  a figure's series hold at most ``4 * bins`` rows.
"""
import gc
import math

import numpy as np
import pandas as pd
import pytest

from conftest import THESIS
from flightmfsmc import scenario as scn
from flightmfsmc import simulation
from flightmfsmc.actuators import Actuator
from flightmfsmc.errors import ScenarioError
from flightmfsmc.logio import LogWriter, iter_log
from flightmfsmc.metrics import ChannelStats, step_figures
from flightmfsmc.plotting import FIGURE_BINS, FigureData
from flightmfsmc.runner import run_scenario
from flightmfsmc.simulation import Channel, Instrumentation, log_columns, simulate
from test_streaming import _generated_log, _whole_array_metrics

DT = 0.01


class _Ramp:
    """The reference ``y_d = t``, ``ydot_d = 1`` (no filter)."""

    def chunks(self, n, dt, size):
        for k0 in range(0, n, size):
            yield [(j * dt, 1.0, 0.0) for j in range(k0, min(n, k0 + size))]


class _Integrator:
    """``y[k+1] = y[k] + d[k+1]``; two equal outputs (so that their sum can exceed a bound neither does)."""

    dt = DT
    output_names = ["y_radps", "z_radps"]
    input_names = ["da_rad"]
    gains_time_varying = False

    def reset(self, seed=None):
        self.y = 0.0
        return [0.0, 0.0]

    def step(self, d):
        self.y += d[0]
        return [self.y, self.y]

    def input_gain(self, output, input, t):
        return 2.0


class _Counter:
    """Outputs ``u = u_of(j)`` at its ``j``-th step; logs ``j``; raises ZeroDivisionError at step ``raise_at``."""

    diagnostic_names = ["x_j_nd"]

    def __init__(self, u_of=float, raise_at=None):
        self.u_of, self.raise_at = u_of, raise_at

    def reset(self, seed=None):
        self.j = -1

    def update(self, y, r):
        self.j += 1
        if self.j == self.raise_at:
            raise ZeroDivisionError("b_hat = 0")
        return [self.u_of(self.j)]

    def diagnostics(self):
        return [float(self.j)]


def _run(t_final, every=1, sink=None, u_of=float, raise_at=None, **kw):
    ch = Channel(name="x", reference=_Ramp(), input="da_rad", y="y_radps", ydot="ydot_radps2")
    return simulate(_Integrator(), [Actuator(DT)], _Counter(u_of, raise_at), [ch], t_final, controller_every=every,
                    sink=sink, **kw)


def _closed_form(n, every, u_of=float):
    """The log rows 0 .. n-1 of the scripted loop: u held over each controller step, d one step behind, y its sum."""
    k = np.arange(n)
    j = k // every
    u = np.array([u_of(int(i)) for i in j], dtype=float)
    d = np.concatenate(([0.0], u[:-1]))
    y = np.cumsum(d)
    return {"t_s": k * DT, "k": k, "y_radps": y, "z_radps": y, "da_rad": d, "da_rad_cmd": u,
            "y_radps_ref": j * (every * DT), "ydot_radps2_ref": np.ones(n), "x_b_true_radps2_per_rad": 2.0 + 0 * k,
            "x_j_nd": j.astype(float)}


@pytest.mark.parametrize("every", [1, 3])
@pytest.mark.parametrize("extra", [-1, 0, 1])
def test_chunks_hold_the_closed_form_rows_and_end_at_their_edges(monkeypatch, every, extra):
    """A run of exactly 3 chunks of rows, one row fewer and one more: each chunk has CHUNK_STEPS * every
    rows (the last the rest), the rows are consecutive and every value is the closed form, exactly."""
    monkeypatch.setattr(simulation, "CHUNK_STEPS", 4)
    rows = 3 * 4 * every + extra
    got = []
    res = _run((rows - 1) * DT, every, sink=got.append)
    assert res.log is None and res.status == "ok"
    sizes = [len(c) for c in got]
    assert sizes == [4 * every] * (rows // (4 * every)) + ([rows % (4 * every)] if rows % (4 * every) else [])
    log = pd.concat(got, ignore_index=True)
    for c in got:
        assert list(c.columns) == list(got[0].columns)
    for col, want in _closed_form(rows, every).items():
        np.testing.assert_array_equal(log[col].to_numpy(), want, err_msg=col)
    assert log["k"].dtype == np.int64


def test_a_run_that_logs_no_row_gives_the_sink_one_empty_chunk_of_the_log_columns():
    """A law that raises at k = 0: the sink is still called, once, with no row and every column
    (so a streamed run directory gets a log file with its header); ``k`` keeps its integer type."""
    got = []
    res = _run(1.0, sink=got.append, raise_at=0)
    assert res.status == "stopped" and res.t_stop_s == 0.0 and "ZeroDivisionError" in res.reason
    assert len(got) == 1 and len(got[0]) == 0
    ch = Channel(name="x", reference=_Ramp(), input="da_rad", y="y_radps", ydot="ydot_radps2")
    assert list(got[0].columns) == log_columns(_Integrator(), _Counter(), [ch])
    assert got[0]["k"].dtype == np.int64 and got[0]["t_s"].dtype == np.float64
    whole = _run(1.0, raise_at=0)
    assert len(whole.log) == 0 and list(whole.log.columns) == list(got[0].columns)


def test_a_controller_that_raises_at_a_chunk_edge_leaves_the_rows_before_it(monkeypatch):
    """Raising at controller step 8 = the first row of the third chunk (CHUNK_STEPS 4): rows 0..7 kept."""
    monkeypatch.setattr(simulation, "CHUNK_STEPS", 4)
    got = []
    res = _run(1.0, sink=got.append, raise_at=8)
    assert res.status == "stopped" and res.t_stop_s == pytest.approx(8 * DT, abs=1e-15)
    assert [len(c) for c in got] == [4, 4, 0]
    log = pd.concat(got, ignore_index=True)
    for col, want in _closed_form(8, 1).items():
        np.testing.assert_array_equal(log[col].to_numpy(), want, err_msg=col)


@pytest.mark.parametrize("how", ["ok", "controller raises", "sink raises"])
def test_the_garbage_collector_is_left_as_it_was(how):
    """The loop switches gc off while it runs; it must be on again however the run ends."""
    assert gc.isenabled()

    def bad_sink(chunk):
        raise OSError(28, "No space left on device")

    try:
        if how == "sink raises":
            with pytest.raises(OSError):
                _run(0.2, sink=bad_sink)
        else:
            _run(0.2, raise_at=5 if how == "controller raises" else None)
        assert gc.isenabled()
    finally:
        gc.enable()


@pytest.mark.parametrize("exc", [ValueError("pyarrow: schema mismatch"), OSError(28, "No space left on device"),
                                 ZeroDivisionError("in the sink")])
def test_a_sink_that_raises_reaches_the_caller_as_itself(monkeypatch, exc):
    """A sink's error is not a diverged run: not "stopped" (even for a ValueError or an ArithmeticError,
    which the loop takes as a stop), not wrapped, and the sink is not called again after it raised."""
    monkeypatch.setattr(simulation, "CHUNK_STEPS", 4)
    calls = []

    def sink(chunk):
        calls.append(len(chunk))
        if len(calls) == 2:
            raise exc

    with pytest.raises(type(exc)) as info:
        _run(1.0, sink=sink)
    assert info.value is exc and type(info.value) is type(exc)
    assert calls == [4, 4]


def test_a_row_left_incomplete_is_trimmed_and_the_run_stops_there():
    """A sensor stage that raises after the step's true values were logged (the position of an
    asynchronous Ctrl-C between two appends): row 6 is incomplete, the log keeps rows 0..5."""

    class Sensors:
        measured_names = ["y_radps"]

        def reset(self, seed=None):
            self.calls = 0

        def measure(self, true):
            return list(true)

        def picked(self, meas):
            self.calls += 1
            if self.calls == 7:
                raise ValueError("sensor model failed")
            return [meas[0]]

    ch = Channel(name="x", reference=_Ramp(), input="da_rad", y="y_radps", ydot="ydot_radps2")
    res = simulate(_Integrator(), [Actuator(DT)], _Counter(), [ch], 1.0,
                   instrumentation=Instrumentation(sensors=Sensors()))
    assert res.status == "stopped" and "sensor model failed" in res.reason
    assert res.t_stop_s == pytest.approx(6 * DT, abs=1e-15)
    assert len(res.log) == 6
    want = _closed_form(6, 1)
    for col, v in want.items():
        np.testing.assert_array_equal(res.log[col].to_numpy(), v, err_msg=col)
    np.testing.assert_array_equal(res.log["y_radps_meas"].to_numpy(), want["y_radps"])


def test_a_value_exactly_at_its_bound_does_not_stop_the_run():
    """The run stops when a value *leaves* [-bound, bound]: with u = 1 the outputs are y = z = k at row k;
    with bound 5 their sum leaves 5 from row 3 on but each is inside up to row 5 (y = 5, exactly at the
    bound), so the run stops at row 6 (y = 6), which is logged."""
    res = _run(1.0, u_of=lambda j: 1.0, max_abs_output=5.0)
    assert res.status == "stopped" and "y_radps = 6" in res.reason
    assert res.t_stop_s == pytest.approx(6 * DT, abs=1e-15)
    assert len(res.log) == 7 and res.log["y_radps"].iloc[-1] == 6.0 and res.log["y_radps"].iloc[-2] == 5.0


# ---- the chunked metrics: non-finite commands, a response that falls back, short last chunks --------

def _check_metrics(log, cuts, transient=0.05, every=3, step=(0.01, 2.0), pos_limit=0.1,
                   changes=((0.2, "position_limit", 0.05),)):
    ch = Channel(name="x", reference=None, input="da_rad", y="y_radps", ydot="y_radps")
    limits = {"rate_limit_ps": 10.0, "position_limit": pos_limit, "changes": list(changes)}
    args = (ch, 2.0, transient, 0.001, step, every, limits)
    want = _whole_array_metrics(log, *args)
    acc = ChannelStats(*args)
    edges = sorted({0, len(log), *cuts})
    for a, b in zip(edges[:-1], edges[1:]):
        acc.feed(log.iloc[a:b])
    got = acc.result()
    for k, v in want.items():
        if isinstance(v, float):
            # chunked sums: a different order of additions (a few ulp per chunk)
            assert got[k] == pytest.approx(v, rel=1e-10, abs=1e-12), k
        else:
            assert got[k] == v, k
    return got


@pytest.mark.parametrize("nan_row", [9, 99])     # controller steps (every 3) inside the transient window, after it
def test_a_non_finite_command_in_an_early_chunk_is_not_forgotten(nan_row):
    """A command that was nan once: the chatter index and the command-rate figures are undefined
    (None) for the whole run, even when every later chunk is finite."""
    log = _generated_log(5, 600, [], 0.001)
    log.loc[nan_row, "da_rad_cmd"] = np.nan
    got = _check_metrics(log, [150, 300, 450])
    assert got["chatter_index"] is None and got["max_abs_u"] is None
    if nan_row >= 50:
        assert got["rms_u_rate"] is None and got["chatter_index_after_transient"] is None


def test_a_limit_a_fault_lifts_in_an_early_chunk_still_counts():
    """Rate and position limits finite until 0.2 s, lifted (inf, which a fault may set) after it, the
    log cut after the change: the limits were finite in the run, so their shares are numbers, not None
    (oracle: :func:`limit_activity` on the whole arrays, through the whole-array metrics)."""
    log = _generated_log(3, 600, [], 0.001)
    got = _check_metrics(log, [100, 300, 301], changes=[(0.2, "rate_limit", math.inf), (0.2, "position_limit", math.inf)])
    assert got["rate_limited_pct_whole_run"] is not None and got["position_limited_pct_whole_run"] is not None


def test_a_log_with_no_row_has_no_metrics():
    """A run stopped before its first row: every channel metric None (not 0, not a crash), whether the
    empty chunk was fed or nothing was."""
    from flightmfsmc.metrics import EMPTY_LOG_METRICS

    log = _generated_log(1, 10, [], 0.001).iloc[:0]
    ch = Channel(name="x", reference=None, input="da_rad", y="y_radps", ydot="y_radps")
    limits = {"rate_limit_ps": 10.0, "position_limit": 0.1, "changes": []}
    for feed in (True, False):
        acc = ChannelStats(ch, 2.0, 0.0, 0.001, (0.0, 2.0), 1, limits)
        if feed:
            acc.feed(log)
        got = acc.result()
        assert got == {**dict.fromkeys(EMPTY_LOG_METRICS), "command_magnitude": 2.0}


@pytest.mark.parametrize("last", [1, 2, 3, 50])
def test_a_response_that_falls_back_from_its_target_in_the_last_chunk(last):
    """The response reaches 90 % of its target, then falls back to 0 over the last ``last`` rows, which
    come as their own chunk: step_info still finds a rise (it reached 90 % earlier) and counts every
    sample (a last chunk of fewer than 3 rows must not make the run 'too short')."""
    log = _generated_log(9, 500, [], 0.001)
    log.loc[len(log) - last:, "y_radps"] = 0.0
    got = _check_metrics(log, [len(log) - last])
    assert got["rise_time_s"] is not None and got["overshoot_pct"] is not None


def test_a_short_last_chunk_keeps_the_step_figures():
    dt, n = 0.001, 400
    t = np.arange(n) * dt
    y = 2.0 * (1 - np.exp(-t / 0.05))
    log = pd.DataFrame({"t_s": t, "y_radps": y, "y_radps_ref": y, "da_rad_cmd": np.zeros(n),
                        "x_b_true_radps2_per_rad": np.ones(n)})
    ch = Channel(name="x", reference=None, input="da_rad", y="y_radps", ydot="y_radps")
    want = step_figures(t, y, 2.0, 0.0)      # python-control's step_info on the whole response
    for last in (1, 2):
        acc = ChannelStats(ch, 2.0, 0.0, dt, (0.0, 2.0))
        acc.feed(log.iloc[:n - last])
        acc.feed(log.iloc[n - last:])
        got = acc.result()
        for k in ("overshoot_pct", "rise_time_s", "settling_time_s"):
            assert got[k] == pytest.approx(want[k], rel=1e-12), (last, k)


# ---- the figures' series: a partial last bin, the bin count, the whole-log threshold ---------------

def _figure_log(n, seed=11):
    rng = np.random.default_rng(seed)
    return pd.DataFrame({"t_s": np.arange(n) * 1e-3, "p_radps": np.cumsum(rng.normal(0, 1, n)) + 5.0,
                         "p_radps_ref": rng.normal(0, 1, n), "a_sliding_ok_flag": (rng.random(n) > 0.5) * 1.0})


@pytest.mark.parametrize("n, cuts", [(50_023, [37, 20_000, 20_001, 49_999]), (8_001, [4000])])
def test_figure_series_bins_include_the_partial_last_bin(n, cuts):
    """n rows not a multiple of the bin: ceil(n / bins) rows per bin, at most ``bins`` bins (so at most
    4 * bins rows held), every bin's first/min/max/last those of pandas' groupby of the raw rows (the
    partial last bin too), the min and max drawn at the bin's middle time (first and last times' mean)."""
    log = _figure_log(n)
    bins = 1000 if n > 10_000 else FIGURE_BINS
    data = FigureData([{"name": "a", "y": "p_radps", "ydot": "pdot"}], n, bins=bins)
    edges = [0] + cuts + [n]
    for a, b in zip(edges[:-1], edges[1:]):
        data.feed(log.iloc[a:b])
    out = data.frame()
    m = data.per_bin
    assert m == math.ceil(n / bins)
    nb = math.ceil(n / m)
    assert nb <= bins and len(out) == 4 * nb <= 4 * bins
    full = log.assign(p_radps_error=log["p_radps"] - log["p_radps_ref"])
    g = full.groupby(np.arange(n) // m)
    for col in ("p_radps", "p_radps_error", "a_sliding_ok_flag"):
        v = out[col].to_numpy().reshape(-1, 4)
        # min / max / first / last select raw values: exact
        np.testing.assert_array_equal(v[:, 0], g[col].first(), err_msg=col)
        np.testing.assert_array_equal(v[:, 1], g[col].min(), err_msg=col)
        np.testing.assert_array_equal(v[:, 2], g[col].max(), err_msg=col)
        np.testing.assert_array_equal(v[:, 3], g[col].last(), err_msg=col)
    tt = out["t_s"].to_numpy().reshape(-1, 4)
    mid = 0.5 * (g["t_s"].first().to_numpy() + g["t_s"].last().to_numpy())
    np.testing.assert_array_equal(tt[:, 0], g["t_s"].first())
    np.testing.assert_allclose(tt[:, 1], mid, rtol=1e-15, atol=0)   # the same expression: to the last ulp
    np.testing.assert_allclose(tt[:, 2], mid, rtol=1e-15, atol=0)
    np.testing.assert_array_equal(tt[:, 3], g["t_s"].last())


def test_a_log_of_exactly_four_bins_of_rows_is_kept_whole():
    n, bins = 4000, 1000
    log = _figure_log(n)
    data = FigureData([{"name": "a", "y": "p_radps", "ydot": "pdot"}], n, bins=bins)
    data.feed(log.iloc[:1234])
    data.feed(log.iloc[1234:])
    out = data.frame()
    assert data.per_bin == 1 and len(out) == n
    np.testing.assert_array_equal(out["p_radps"].to_numpy(), log["p_radps"].to_numpy())
    np.testing.assert_array_equal(out["t_s"].to_numpy(), log["t_s"].to_numpy())


def test_streamed_figure_series_hold_at_most_four_bins_of_rows(tmp_path, monkeypatch):
    """A streamed run of 4 * FIGURE_BINS + 1 rows, one more than is kept whole: the series it gathers for
    the figures are binned, at most 4 * FIGURE_BINS rows (the figures' memory bound), and span the run."""
    from flightmfsmc import plotting

    drawn = []
    monkeypatch.setattr(plotting, "write_run_figures", lambda source, *a, **k: drawn.append(source))
    rows = 4 * FIGURE_BINS + 1
    out = run_scenario(THESIS / "3_3_4_roll.toml", [f"run.t_final_s={(rows - 1) * 0.001:g}"], out_dir=tmp_path / "r",
                       keep_log=False)
    assert drawn == [out.figure_data]
    frame = out.figure_data.frame()
    assert len(frame) <= 4 * FIGURE_BINS
    assert frame["t_s"].iloc[0] == 0.0 and frame["t_s"].iloc[-1] == pytest.approx((rows - 1) * 0.001, abs=1e-12)


# ---- the log reader -----------------------------------------------------------------------------

@pytest.mark.parametrize("fmt", ["csv", "parquet"])
def test_iter_log_reads_every_chunk_and_only_the_columns_asked(tmp_path, fmt):
    rng = np.random.default_rng(4)
    df = pd.DataFrame(rng.standard_normal((2500, 3)), columns=["t_s", "a_rad", "b_nd"])
    df["k"] = np.arange(2500)
    path = tmp_path / f"log.{fmt}"
    with LogWriter(path) as w:
        for i in range(0, 2500, 1000):       # three chunks: Parquet's three row groups
            w.write(df.iloc[i:i + 1000])
    assert w.rows == 2500
    parts = list(iter_log(path, block_bytes=4096))
    back = pd.concat(parts, ignore_index=True)
    assert len(back) == 2500 and list(back.columns) == list(df.columns)
    np.testing.assert_array_equal(back.to_numpy(), df.to_numpy())
    sub = pd.concat(list(iter_log(path, columns=["k", "a_rad"], block_bytes=4096)), ignore_index=True)
    assert sorted(sub.columns) == ["a_rad", "k"] and len(sub) == 2500
    np.testing.assert_array_equal(sub["a_rad"].to_numpy(), df["a_rad"].to_numpy())


# ---- the runner ----------------------------------------------------------------------------------

def test_a_streamed_log_is_not_refused_for_the_machines_memory(monkeypatch, tmp_path):
    """A machine whose memory holds no log (every value said to take 1 PB): the run that keeps its log in
    memory is refused naming run.t_final_s; the streamed one runs (its memory does not grow with the log)."""
    monkeypatch.setattr(scn, "BYTES_PER_VALUE_MEMORY", 10 ** 15)
    with pytest.raises(ScenarioError, match="run.t_final_s"):
        run_scenario(THESIS / "3_3_4_roll.toml", ["run.t_final_s=0.2"], out_dir=tmp_path / "kept", figures=False)
    out = run_scenario(THESIS / "3_3_4_roll.toml", ["run.t_final_s=0.2"], out_dir=tmp_path / "streamed",
                       figures=False, keep_log=False)
    assert out.log is None and out.summary["status"] == "ok"
    assert sum(len(p) for p in iter_log(out.log_path)) == 201


def test_the_sideslip_maximum_of_an_early_chunk_is_kept():
    """|beta| largest in the first of three chunks: summary's beta_max_deg is the whole column's
    max |beta| in degrees (numpy on the whole array; max selects a value: exact up to the degree
    conversion, the same expression)."""
    from flightmfsmc.metrics import RunStats, summarize

    whole = run_scenario(THESIS / "3_3_4_roll.toml", ["run.t_final_s=0.3"])
    log = whole.log.copy()
    t = log["t_s"].to_numpy()
    log["beta_rad"] = 0.2 * np.exp(-t / 0.05) * np.cos(40.0 * t)      # largest at t = 0
    stats = RunStats(whole.setup)
    for a, b in ((0, 100), (100, 200), (200, len(log))):
        stats.feed(log.iloc[a:b])
    result = simulation.RunResult(log=None, status="ok", reason=None, t_stop_s=0.3)
    got = summarize(result, whole.setup, stats)["beta_max_deg"]
    assert got == math.degrees(float(np.max(np.abs(log["beta_rad"].to_numpy()))))
    # a sideslip to the other side: its magnitude counts (max of beta itself would report 0.01 rad)
    log["beta_rad"] = np.where(t < 0.1, -0.2, 0.01)
    stats = RunStats(whole.setup)
    for a, b in ((0, 100), (100, 200), (200, len(log))):
        stats.feed(log.iloc[a:b])
    assert summarize(result, whole.setup, stats)["beta_max_deg"] == math.degrees(0.2)
