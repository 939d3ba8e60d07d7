"""Sweeps and the batched linear engine.

Oracles:

- the batched engine against the single-run loop (``flightmfsmc.simulation.simulate`` on a
  ``LinearPlant`` built with the same scaled matrices): every logged column of every run agrees to
  1e-12 (relative, absolute below 1) -- measured: bit-identical -- and the summary metrics to
  1e-10 relative (the on-the-fly sums run in another order than numpy's pairwise sums);
- the scaled input matrix against its closed form (B * S elementwise; pdot/rdot rows of D = rows of B * S);
- sweep tables against each other: uninterrupted vs interrupted + resumed, local vs Dask, same seed
  twice, batched vs single runs (1e-10);
- parameter generation against the distributions' definitions (bounds, grid size and order, the
  log-mean of a log-uniform within 5 standard errors);
- the kind of each parameter column (float / bool / text) against the values the sweep file lists;
- tables that must be identical compared with ``check_exact=True``.
"""
import argparse
import json
import math

import numpy as np
import pandas as pd
import pytest

from conftest import SCENARIOS, THESIS, assert_metrics_close, single_run_scaled
from flightmfsmc import scenario as scn
from flightmfsmc.batched import run_spec, simulate_batched, unsupported
from flightmfsmc.plants.linear import scale_input_matrices
from flightmfsmc.errors import ScenarioError
from flightmfsmc.simulation import simulate
from flightmfsmc.sweep import Plan, add_sweep_parser, choose_engine, load_sweep, main_sweep, run_sweep

ROLL = THESIS / "3_3_4_roll.toml"
T_FINAL = 1.5


def _single(overrides, scale=None):
    """The single-run loop on the scenario with B scaled (the oracle)."""
    return single_run_scaled(ROLL, overrides, scale)


CASES = [   # (overrides, B scale): different B, law parameters, command amplitudes, limits, stops
    ([], None),
    (["controller.aileron.eta=3.0", "controller.rudder.lambda=25.0"], [[1.0, 1.3], [1.5, 0.7], [0.8, 1.2], [1.0, 1.0]]),
    (["channels.aileron.command.signals.0.amplitude=10.0"], 0.6),
    (["channels.aileron.command.signals.0.amplitude=-7.5", "actuator.rate_limit_ps=100.0",
      "actuator.position_limit=20.0"], 1.7),
    (["run.max_abs_command=5.0"], None),                          # stops on the bound at a known step
    (["controller.aileron.memory=\"actuator2\"", "controller.rudder.memory=\"actuator2\"", "actuator.tau_s=0.0"],
     None),                                                       # diverges (actuator2 without lag)
    (["controller.aileron.memory=\"actuator2\"", "controller.rudder.memory=\"actuator2\""], 0.9),  # same group, tracks
    (["controller.aileron.memory=\"command2\"", "controller.rudder.memory=\"command2\""], None),   # the printed law
    (["controller.aileron.eta=5e-324"], None),     # phi(0) = beta0^2 eta / lambda underflows to 0: division by zero at k = 0
    (["controller.rudder.boundary_layer=\"constant\"", "controller.rudder.phi_const=0.05",
      "controller.aileron.switching=\"sign\""], 1.1),
    (["run.transient_s=50.0", "actuator.rate_limit_ps=50.0"], None),   # no row after the transient: None
]


def test_scaled_input_matrix_closed_form():
    m = scn.load(ROLL)[0]
    from flightmfsmc.plants.linear import load_linear_model

    model = load_linear_model(SCENARIOS.parent / "aircraft" / "thesis_lateral.toml")
    S = np.arange(1, 9, dtype=float).reshape(4, 2) / 4
    B, D = scale_input_matrices(model["A"], model["B"], model["C"], model["D"], S, model["states"], model["outputs"])
    np.testing.assert_array_equal(B, model["B"] * S)
    np.testing.assert_array_equal(D[4], model["B"][1] * S[1])      # pdot_radps2 follows the p row
    np.testing.assert_array_equal(D[5], model["B"][2] * S[2])      # rdot_radps2 follows the r row
    np.testing.assert_array_equal(D[:4], model["D"][:4])
    assert m["plant"]["type"] == "linear"
    with pytest.raises(ValueError, match="B_scale"):
        scale_input_matrices(model["A"], model["B"], model["C"], model["D"], [[1.0, 2.0]])


def test_batched_equals_single_run_per_run():
    specs, oracle = [], []
    for ovr, scale in CASES:
        ovr = ovr + [f"run.t_final_s={T_FINAL}"]
        cfg, path = scn.load(ROLL, ovr)
        specs.append(run_spec(cfg, path, B_scale=scale))
        oracle.append(_single(ovr, scale))
    out = simulate_batched(specs, keep=range(len(specs)), history_every=10)
    stops = []
    for i, (res, (single, summary)) in enumerate(zip(out, oracle)):
        got = res.summary
        assert got["status"] == summary["status"], i
        assert got["reason"] == summary["reason"], i
        if len(single.log) == 0:     # the law divided by zero at k = 0: no row, nothing measured
            assert len(res.log) == 0 and got["status"] == "stopped" and "ZeroDivisionError" in got["reason"]
            assert got["channels"] == {y: {k: v for k, v in m.items() if k in got["channels"][y]}
                                       for y, m in summary["channels"].items()}
            assert all(v is None for m in got["channels"].values() for k, v in m.items()
                       if k not in ("channel", "input", "command_magnitude"))
            continue
        assert got["t_stop_s"] == single.t_stop_s
        stops.append(single.status)
        a, b = single.log, res.log
        assert list(a.columns) == list(b.columns)
        assert len(a) == len(b)
        for c in a.columns:
            x, y = a[c].to_numpy(float), b[c].to_numpy(float)
            both_nan = np.isnan(x) & np.isnan(y)
            err = np.where(both_nan, 0.0, np.abs(x - y))
            assert np.all(err <= 1e-12 * np.maximum(1.0, np.abs(x))), (i, c, float(np.nanmax(err)))
        assert_metrics_close(summary, got, (i,))
        # decimated history: every 10th row of the log
        d = res.decimated
        k = np.arange(len(a))[::10]
        np.testing.assert_array_equal(d["p_radps"][:len(k)], a["p_radps"].to_numpy()[k])
        assert np.all(np.isnan(d["p_radps"][len(k):]))
    assert stops.count("stopped") == 3 and "ok" in stops
    # the last case has no row after its transient window: nothing to judge there, the whole run is judged
    last = out[-1].summary["channels"]["p_radps"]
    assert last["within_limits"] is None and isinstance(last["within_limits_whole_run"], bool)
    assert "left the bound |dr_rad_cmd| <= 5" in out[4].summary["reason"]


def _write(tmp_path, text, name="sweep.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def _sweep_text(extra="", runs=6, seed=3, params=None):
    params = params if params is not None else '''
[[sweep.params]]
key = "plant.B_scale"
dist = "loguniform"
low = 0.5
high = 2.0
shape = [4, 2]
'''
    return f'''
[sweep]
title = "test"
base = "{ROLL.as_posix()}"
seed = {seed}
runs = {runs}
set = ["run.t_final_s=1.0", "run.transient_s=0.5"]
history_samples = 11
{extra}
{params}
'''


def test_sweep_records_failures_and_finishes(tmp_path, capsys):
    params = '''
[[sweep.params]]
key = "controller.aileron.eta"
values = [2.0, -1.0, 2.0]
[[sweep.params]]
key = "controller.aileron.memory"
grid = ["actuator1", "command2"]
'''
    p = _write(tmp_path, _sweep_text(runs=3, params=params, extra="keep_histories = [1, 3]"))
    sub = argparse.ArgumentParser().add_subparsers()
    add_sweep_parser(sub)
    ns = argparse.Namespace(sweep=str(p), backend="local", workers=None, scheduler=None, resume=False,
                            out=str(tmp_path / "out"), no_figures=False)
    assert main_sweep(ns) == 0
    df = pd.read_csv(tmp_path / "out" / "table.csv")
    assert list(df["run"]) == list(range(6))
    assert list(df["param.controller.aileron.memory"]) == ["actuator1"] * 3 + ["command2"] * 3
    assert list(df["status"]) == ["ok", "error", "ok", "stopped", "error", "stopped"]
    assert "controller.aileron.eta" in df.loc[1, "reason"] and "got -1.0" in df.loc[1, "reason"]
    assert "is not finite" in df.loc[3, "reason"] or "left the bound" in df.loc[3, "reason"]
    agg = pd.read_json(tmp_path / "out" / "aggregate.json", typ="series")
    assert agg["failures"] == 4 and agg["failure_rate"] == pytest.approx(4 / 6)
    worst = pd.read_csv(tmp_path / "out" / "worst.csv")
    assert set(worst["run"][:4]) == {1, 3, 4, 5}                     # failures first
    assert all(c.startswith("flightmfsmc run ") for c in worst["command"])
    assert (tmp_path / "out" / "histories" / "run_000003.csv").is_file()
    assert (tmp_path / "out" / "envelopes.csv").is_file()
    assert (tmp_path / "out" / "hist_p_radps.max_error_pct.png").is_file()
    assert "failed" in capsys.readouterr().out


LAMBDA_PARAM = '''
[[sweep.params]]
key = "controller.aileron.lambda"
dist = "uniform"
low = 10.0
high = 20.0
'''


@pytest.mark.parametrize("params", [LAMBDA_PARAM, None], ids=["lambda", "B_scale"])
def test_rerun_command_reproduces_a_row(tmp_path, params):
    p = _write(tmp_path, _sweep_text(runs=2, params=params))
    df = run_sweep(p, tmp_path / "o", progress=False, figures=False)
    worst = pd.read_csv(tmp_path / "o" / "worst.csv")
    import shlex

    from flightmfsmc.runner import run_scenario

    words = shlex.split(worst["command"][0])
    sets = [words[i + 1] for i, w in enumerate(words) if w == "--set"]
    if params is None:       # plant.B_scale goes to the single run as a plain scenario key
        assert any(s.startswith("plant.B_scale=[[") for s in sets)
        assert not any(s.startswith("plant.aircraft=") for s in sets)
    out = run_scenario(words[2], sets, figures=False)
    row = df[df["run"] == worst["run"][0]].iloc[0]
    assert out.summary["channels"]["p_radps"]["max_error_pct"] == pytest.approx(row["p_radps.max_error_pct"],
                                                                                 rel=1e-10)


def test_resume_after_an_interrupted_sweep_gives_the_same_table(tmp_path):
    p = _write(tmp_path, _sweep_text(runs=7, extra="batch_size = 2"))
    full = run_sweep(p, tmp_path / "full", progress=False, figures=False)

    class Stop(Exception):
        pass

    def interrupt(n_done):
        if n_done >= 4:
            raise Stop

    with pytest.raises(Stop):
        run_sweep(p, tmp_path / "cut", progress=False, figures=False, callback=interrupt)
    part = pd.read_csv(tmp_path / "cut" / "runs.csv")
    assert len(part) == 4
    with open(tmp_path / "cut" / "runs.csv", "a") as f:   # a write cut in the middle of a line
        f.write("4,12345,ok,,")
    seen = []
    resumed = run_sweep(p, tmp_path / "cut", resume=True, progress=False, figures=False, callback=seen.append)
    assert seen[-1] == 7 and seen[0] > 4                  # only the 3 missing runs ran
    pd.testing.assert_frame_equal(resumed, full, check_exact=True)
    assert (tmp_path / "cut" / "table.csv").read_text() == (tmp_path / "full" / "table.csv").read_text()
    other = _write(tmp_path, _sweep_text(runs=7, seed=4, extra="batch_size = 2"), "other.toml")
    with pytest.raises(ScenarioError, match="resume"):
        run_sweep(other, tmp_path / "cut", resume=True, progress=False, figures=False)


def test_resume_over_a_damaged_line_in_the_middle_runs_that_run_again(tmp_path, capsys):
    """A line of runs.csv garbled in the middle (not only a cut last line): the other rows are kept, the
    damaged one's run is run again, and the table equals the uninterrupted sweep's exactly."""
    p = _write(tmp_path, _sweep_text(runs=6, extra="batch_size = 2"))
    full = run_sweep(p, tmp_path / "full", progress=False, figures=False)
    d = tmp_path / "damaged"
    d.mkdir()
    for f in ("runs.csv", "sweep.json"):
        (d / f).write_bytes((tmp_path / "full" / f).read_bytes())
    lines = (d / "runs.csv").read_bytes().split(b"\n")
    lines[3] = b"3,\xff\xfe garbage,,\"unclosed"            # the 3rd row
    lines[5] = b"not,a,row"                                   # the 5th
    (d / "runs.csv").write_bytes(b"\n".join(lines))
    seen = []
    resumed = run_sweep(p, d, resume=True, progress=False, figures=False, callback=seen.append)
    assert "2 damaged line(s) left out (line 4, 6" in capsys.readouterr().err
    assert seen == [6]          # one batch (the two damaged runs) took the count from 4 to 6
    pd.testing.assert_frame_equal(resumed, full, check_exact=True)
    assert (d / "runs.csv.damaged").is_file()


def test_same_seed_same_table_and_batched_equals_single(tmp_path):
    p = _write(tmp_path, _sweep_text(runs=4))
    a = run_sweep(p, tmp_path / "a", progress=False, figures=False)
    b = run_sweep(p, tmp_path / "b", progress=False, figures=False)
    pd.testing.assert_frame_equal(a, b, check_exact=True)
    assert set(a["engine"]) == {"batched"}
    # the oracle: single runs on the per-step loop (a single run of this scenario would take the compiled loop)
    single = _sweep_text(runs=4, extra='engine = "single"').replace('set = [', """set = ['run.engine="python"', """)
    q = _write(tmp_path, single, "single.toml")
    s = run_sweep(q, tmp_path / "s", progress=False, figures=False)
    assert set(s["engine"]) == {"single"}
    pd.testing.assert_frame_equal(a[["run", "seed", "status", "param.plant.B_scale"]],
                                  s[["run", "seed", "status", "param.plant.B_scale"]])
    cols = [c for c in a.columns if c.startswith(("p_radps.", "r_radps."))]
    np.testing.assert_allclose(a[cols].to_numpy(float), s[cols].to_numpy(float), rtol=1e-10, atol=0)
    c = run_sweep(_write(tmp_path, _sweep_text(runs=4, seed=9), "seed9.toml"), tmp_path / "c", progress=False,
                  figures=False)
    assert not np.allclose(a["p_radps.max_error_pct"], c["p_radps.max_error_pct"])


def test_dask_backend_gives_the_in_process_table(tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    p = _write(tmp_path, _sweep_text(runs=5, extra="batch_size = 2"))
    local = run_sweep(p, tmp_path / "local", progress=False, figures=False)
    # worker processes, not threads: the jobs really cross a process boundary (pickled)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        remote = run_sweep(p, tmp_path / "dask", backend="dask", scheduler=cluster.scheduler_address,
                           progress=False, figures=False)
    pd.testing.assert_frame_equal(local, remote, check_exact=True)


def test_parameter_generation(tmp_path):
    params = '''
[[sweep.params]]
key = "controller.aileron.b_upp0"
dist = "loguniform"
low = 0.5
high = 2.0
scale = true
[[sweep.params]]
key = "controller.aileron.eta"
dist = "normal"
mean = 2.0
sd = 1.0
low = 1.5
high = 3.0
[[sweep.params]]
key = "actuator.tau_s"
grid = [0.05, 0.08, 0.1]
[[sweep.params]]
key = "controller.rudder.lambda"
grid = [10.0, 15.0]
[[sweep.params]]
key = "channels.aileron.command.signals.0.amplitude"
values = [5.0, 10.0]
'''
    p = _write(tmp_path, _sweep_text(runs=700, params=params))
    plan = Plan(*load_sweep(p))
    assert plan.grid_size == 6 and plan.total == 4200
    runs = [plan.run(i) for i in range(plan.total)]
    f = np.array([r["params"]["controller.aileron.b_upp0"] for r in runs]) / 43.78908
    assert f.min() >= 0.5 and f.max() <= 2.0 + 1e-12
    se = (math.log(4.0) / math.sqrt(12.0)) / math.sqrt(f.size)
    assert abs(np.mean(np.log(f))) < 5 * se
    eta = np.array([r["params"]["controller.aileron.eta"] for r in runs])
    assert eta.min() >= 1.5 and eta.max() <= 3.0
    grid = [(r["params"]["actuator.tau_s"], r["params"]["controller.rudder.lambda"]) for r in runs[::700]]
    assert grid == [(0.05, 10.0), (0.05, 15.0), (0.08, 10.0), (0.08, 15.0), (0.1, 10.0), (0.1, 15.0)]
    amp = [r["params"]["channels.aileron.command.signals.0.amplitude"] for r in runs[:4]]
    assert amp == [5.0, 10.0, 5.0, 10.0]
    # a run's values and seed depend on the sweep seed and its index only
    again = Plan(*load_sweep(_write(tmp_path, _sweep_text(runs=700, params=params), "again.toml")))
    assert again.run(4199) == plan.run(4199)
    assert len({r["seed"] for r in runs}) == plan.total
    # overrides round-trip exactly
    ovr = dict(o.split("=", 1) for o in runs[7]["overrides"])
    assert float(ovr["controller.aileron.b_upp0"]) == runs[7]["params"]["controller.aileron.b_upp0"]


KINDS_PARAMS = '''
[[sweep.params]]
key = "plant.B_scale"
dist = "loguniform"
low = 0.5
high = 2.0
shape = [4, 2]
[[sweep.params]]
key = "controller.aileron.b_upp0"
grid = [0.5, 2]
scale = true
[[sweep.params]]
key = "controller.aileron.eta"
values = [2.0, "bad"]
[[sweep.params]]
key = "controller.rudder.eta"
values = [1, 2.5]
[[sweep.params]]
key = "controller.aileron.memory"
grid = ["actuator1", "command2"]
[[sweep.params]]
key = "plant.positive_B"
values = [false, true]
'''


def test_parameter_column_kinds_come_from_the_sweep_file(tmp_path):
    """Each parameter column's kind follows from the values the sweep file allows, not from the runs."""
    plan = Plan(*load_sweep(_write(tmp_path, _sweep_text(runs=2, params=KINDS_PARAMS))))
    assert plan.column_kinds == {"param.plant.B_scale": "text", "param.controller.aileron.b_upp0": "float",
                                 "param.controller.aileron.eta": "text", "param.controller.rudder.eta": "float",
                                 "param.controller.aileron.memory": "text", "param.plant.positive_B": "bool"}
    values = plan.run(0)["params"]
    cells = plan.cells(values)
    assert cells["param.controller.aileron.eta"] == "2.0"            # text: str(2.0), whatever the batch holds
    assert cells["param.controller.rudder.eta"] == 1.0 and isinstance(cells["param.controller.rudder.eta"], float)
    assert cells["param.plant.positive_B"] is False
    assert cells["param.controller.aileron.memory"] == "actuator1"
    assert json.loads(cells["param.plant.B_scale"]) == values["plant.B_scale"]
    assert cells["param.controller.aileron.b_upp0"] == values["controller.aileron.b_upp0"]


def test_bad_sweep_files_name_file_and_key(tmp_path):
    p = _write(tmp_path, _sweep_text(extra="colour = 1"))
    with pytest.raises(ScenarioError, match=r"sweep\.toml.*sweep\.colour"):
        load_sweep(p)
    p = _write(tmp_path, _sweep_text(params='[[sweep.params]]\nkey = "controller.aileron.eta"\ndist = "uniform"\n'
                                             'low = 2.0\nhigh = 1.0\n'))
    with pytest.raises(ScenarioError, match=r"sweep\.params\[0\]\.high"):
        load_sweep(p)
    p = _write(tmp_path, _sweep_text(params='[[sweep.params]]\nkey = "controller.aileron.etta"\nvalues = [1.0]\n'))
    with pytest.raises(ScenarioError, match=r"sweep\.params\[0\]\.key"):
        Plan(*load_sweep(p))
    p = _write(tmp_path, _sweep_text(params='[[sweep.params]]\nkey = "controller.aileron.eta"\nvalues = [1.0]\n'
                                             'grid = [2.0]\n'))
    with pytest.raises(ScenarioError, match="exactly one of"):
        load_sweep(p)
    # a bad override of the sweep's own set is the sweep file's error, on sweep.set, with the base's reason
    p = _write(tmp_path, _sweep_text().replace('set = ["run.t_final_s=1.0"', 'set = ["run.t_final=1.0"'))
    with pytest.raises(ScenarioError) as err:
        Plan(*load_sweep(p))
    assert err.value.key == "sweep.set" and str(p) in str(err.value) and "unknown key 't_final'" in str(err.value)


def test_shipped_sweeps():
    plan = Plan(*load_sweep(SCENARIOS / "sweeps" / "thesis_B_uncertainty.toml"))
    assert choose_engine(plan)[0] == "batched" and plan.total == 1000
    S = np.array([plan.run(i)["params"]["plant.B_scale"] for i in range(200)])
    assert S.shape == (200, 4, 2) and S.min() >= 0.5 and S.max() <= 2.0
    # the PID baseline under the same uncertainty: batched too, and run i flies the same B as run i above
    pid = Plan(*load_sweep(SCENARIOS / "sweeps" / "thesis_B_uncertainty_pid.toml"))
    assert choose_engine(pid)[0] == "batched" and pid.total == 1000
    assert np.array_equal(np.array([pid.run(i)["params"]["plant.B_scale"] for i in range(200)]), S)
    assert [pid.run(i)["seed"] for i in range(5)] == [plan.run(i)["seed"] for i in range(5)]
    g = Plan(*load_sweep(SCENARIOS / "sweeps" / "global5000_conditions.toml"))
    engine, why = choose_engine(g)
    assert engine == "single" and "jsbsim" in why and g.total == 16
    assert {g.run(i)["params"]["plant.altitude_m"] for i in range(16)} == {7000.0, 9144.0, 11000.0, 12500.0}


def test_batched_runs_with_different_ramp_slopes_equal_single_runs(tmp_path):
    # a ramp's slope is its amplitude field: runs that differ only in it share a batch; oracle: single runs
    text = ROLL.read_text().replace('aircraft = "../../aircraft/', f'aircraft = "{ROLL.parent.parent.parent}/aircraft/')
    text = text.replace("signals = []             # yaw rate commanded to zero",
                        'signals = [{ type = "ramp", slope_ps = 1.0, t_start_s = 0.2 }]')
    assert "ramp" in text
    scen = tmp_path / "roll_ramp.toml"
    scen.write_text(text)
    specs, singles = [], []
    for slope in (1.0, 2.5):
        ovr = ["run.t_final_s=0.5", f"channels.rudder.command.signals.0.slope_ps={slope}"]
        cfg, path = scn.load(scen, ovr)
        specs.append(run_spec(cfg, path))
        setup = scn.build(cfg, path)
        singles.append(simulate(setup.plant, setup.actuators, setup.controller, setup.channels, 0.5))
    out = simulate_batched(specs, keep=range(2))
    for res, single in zip(out, singles):
        pd.testing.assert_frame_equal(res.log, single.log, check_exact=True)
    assert out[0].log["r_radps_ref"].iloc[-1] != out[1].log["r_radps_ref"].iloc[-1]


def test_batched_runs_with_and_without_the_thesis_estimator_equal_single_runs():
    # runs that differ in the estimator (3.228-3.236: on or off, its sign, its inside-layer rule) share a
    # batch; oracle: each run's own single run, bit for bit (the estimator moves b_hat: the logs differ)
    variants = [["controller.aileron.estimator.enabled=false"],
                ["controller.aileron.estimator.enabled=true"],
                ["controller.aileron.estimator.enabled=true", 'controller.aileron.estimator.sign="reversed"',
                 'controller.aileron.estimator.inside_layer="zero"']]
    specs, singles = [], []
    for extra in variants:
        ovr = ["run.t_final_s=0.5"] + extra
        cfg, path = scn.load(ROLL, ovr)
        assert unsupported(cfg) is None
        specs.append(run_spec(cfg, path))
        setup = scn.build(cfg, path)
        singles.append(simulate(setup.plant, setup.actuators, setup.controller, setup.channels, 0.5))
    out = simulate_batched(specs, keep=range(len(specs)))
    for res, single in zip(out, singles):
        pd.testing.assert_frame_equal(res.log, single.log, check_exact=True)
    b_hat = [res.log["aileron_b_hat_radps2_per_rad"].iloc[-1] for res in out]
    assert b_hat[0] != b_hat[1] and b_hat[1] != b_hat[2]


def test_batched_tells_plus_from_minus_zero_parameters():
    # eta = 0.0 and eta = -0.0 compare equal but give logs that differ in the sign of zeros: each batched
    # run must equal its own single run bit for bit, the sign of zero included (oracle: the single-run loop)
    base = ["run.t_final_s=0.05", 'controller.aileron.switching="sign"']
    specs, singles = [], []
    for eta in ("0.0", "-0.0"):
        ovr = base + [f"controller.aileron.eta={eta}"]
        cfg, path = scn.load(ROLL, ovr)
        specs.append(run_spec(cfg, path))
        singles.append(_single(ovr)[0])
    out = simulate_batched(specs, keep=range(2))
    signs_differ = False
    for res, single in zip(out, singles):
        for c in single.log.columns:
            x, y = single.log[c].to_numpy(float), res.log[c].to_numpy(float)
            np.testing.assert_array_equal(x, y, err_msg=c)
            assert np.array_equal(np.signbit(x), np.signbit(y)), c
    for c in singles[0].log.columns:
        signs_differ |= not np.array_equal(np.signbit(singles[0].log[c].to_numpy(float)),
                                           np.signbit(singles[1].log[c].to_numpy(float)))
    assert signs_differ   # the two runs really differ, so one shared law object would have failed above


@pytest.mark.parametrize("name, base, sliding", [
    ("thesis_B_uncertainty_pid.toml", "../baselines/3_3_4_roll_pid.toml", False),
    ("thesis_B_uncertainty_mimo.toml", "../thesis/3_3_6_roll_true_sign_preserving.toml", True)])
def test_the_shipped_baseline_and_mimo_sweeps_on_the_batched_engine_equal_their_single_runs(tmp_path, name, base,
                                                                                           sliding):
    """The shipped sweeps of the PID baseline (on its nominal b) and of the coupled MIMO law under the B
    uncertainty, cut to 6 runs of 1 s, on the batched engine and on single runs (the oracle): the same
    table, metrics to 1e-10 relative (the on-the-fly sums), the sliding-surface metrics only for the
    sliding-mode law, and the same plants as the SISO sweep's run for run."""
    src = SCENARIOS / "sweeps" / name
    text = src.read_text()
    for old, new in (("runs = 1000", "runs = 6"), (f'base = "{base}"', f'base = "{(src.parent / base).resolve()}"'),
                     ("set = [", 'set = ["run.t_final_s=1.0", ')):
        assert old in text
        text = text.replace(old, new, 1)
    a = run_sweep(_write(tmp_path, text, "b.toml"), tmp_path / "a", progress=False, figures=False)
    # the oracle: single runs on the per-step loop (a single run of these would take the compiled loop)
    single = text.replace('engine = "auto"', 'engine = "single"').replace(
        "set = [", """set = ['run.engine="python"', """)
    s = run_sweep(_write(tmp_path, single, "s.toml"), tmp_path / "s", progress=False, figures=False)
    assert set(a["engine"]) == {"batched"} and set(s["engine"]) == {"single"} and len(a) == 6
    pd.testing.assert_frame_equal(a[["run", "seed", "status", "param.plant.B_scale"]],
                                  s[["run", "seed", "status", "param.plant.B_scale"]])
    cols = [c for c in a.columns if c.startswith(("p_radps.", "r_radps."))]
    assert cols and any("sliding" in c for c in cols) == sliding
    np.testing.assert_allclose(a[cols].to_numpy(float), s[cols].to_numpy(float), rtol=1e-10, atol=0)
    assert a["p_radps.max_error_pct"].nunique() == 6       # the runs flew different plants
    siso = Plan(*load_sweep(SCENARIOS / "sweeps" / "thesis_B_uncertainty.toml"))
    assert [json.loads(v) for v in a["param.plant.B_scale"]] == [siso.run(i)["params"]["plant.B_scale"]
                                                                for i in range(6)]


def test_a_varied_online_identification_takes_single_runs(tmp_path):
    """Varying a key that switches online identification on (INDI's controller.adaptive, a law's
    zero_tuning.enabled) makes the sweep single runs, with the key named: the batched engine has no online
    identification (oracle: the engine choice and its reason, before anything runs); varying its gains
    instead keeps the batched engine."""
    base = (SCENARIOS / "baselines" / "3_3_4_roll_indi.toml").resolve()
    text = f'''
[sweep]
base = "{base.as_posix()}"
runs = 1
[[sweep.params]]
key = "controller.adaptive"
values = ["none", "rls"]
'''
    plan = Plan(*load_sweep(_write(tmp_path, text, "adaptive.toml")))
    engine, why = choose_engine(plan)
    assert engine == "single" and "controller.adaptive" in why and "identification" in why
    gains = text.replace('key = "controller.adaptive"', 'key = "controller.K_p"').replace(
        'values = ["none", "rls"]', 'values = [[8.8], [12.0]]')
    fixed = Plan(*load_sweep(_write(tmp_path, gains, "gains.toml")))
    assert choose_engine(fixed) == ("batched", "linear plant and indi, every varied key and metric supported")


@pytest.mark.parametrize("base, key, low, high", [
    ("3_3_2.toml", "plant.b_high", 5.0, 7.0),                # the coupled pair, SISO laws, varying gains
    ("3_3_1_bvar.toml", "controller.u.eta", 0.5, 3.0),       # one channel, varying b
    ("3_3_5_var_bl.toml", "plant.B_variation_amplitude", 0.0, 0.4)])  # the MIMO law, coupled B(t)
def test_a_sweep_of_an_example_system_runs_batched_as_its_single_runs(tmp_path, base, key, low, high):
    """A sweep whose base is one of the thesis's example systems (compiled plants, not linear) takes the batched
    engine: each run's own plant, built from its own parameters, stepped in the compiled loop, the runs over
    the cores.  Oracle: the same sweep on single runs of the per-step loop (the plants' Python classes):
    the same runs and statuses, every metric to 1e-10 relative (the on-the-fly sums), and the runs really
    differ (the varied key reached each plant or law)."""
    path = (THESIS / base).resolve()
    cfg = scn.load(path)[0]
    if key.startswith("plant.") and key.split(".")[1] not in cfg["plant"]:
        pytest.fail(f"{base} has no {key}")
    ch = list(cfg["channels"])
    text = f'''
[sweep]
base = "{path.as_posix()}"
seed = 3
runs = 5
engine = "auto"
set = ["run.t_final_s=1.0"]
metrics = ["max_error_pct", "rms_error", "max_abs_u", "chatter_index", "sliding_condition_pct"]
history_samples = 0
worst = 0
[[sweep.params]]
key = "{key}"
dist = "uniform"
low = {low}
high = {high}
'''
    if key == "plant.b_high":
        text = text.replace(f"low = {low}\nhigh = {high}", f"low = {low}\nhigh = {high}\nshape = [2]")
    a = run_sweep(_write(tmp_path, text, "a.toml"), tmp_path / "a", progress=False, figures=False)
    single = text.replace('engine = "auto"', 'engine = "single"').replace(
        "set = [", """set = ['run.engine="python"', """)
    s = run_sweep(_write(tmp_path, single, "s.toml"), tmp_path / "s", progress=False, figures=False)
    assert set(a["engine"]) == {"batched"} and set(s["engine"]) == {"single"} and len(a) == 5
    pd.testing.assert_frame_equal(a[["run", "seed", "status"]], s[["run", "seed", "status"]])
    outs = [cfg["channels"][c]["y"] for c in ch]
    cols = [c for c in a.columns if c.startswith(tuple(f"{y}." for y in outs))]
    assert cols
    np.testing.assert_allclose(a[cols].to_numpy(float), s[cols].to_numpy(float), rtol=1e-10, atol=0)
    assert a[f"{outs[0]}.rms_error"].nunique() == 5


def test_a_sweep_of_an_example_system_the_compiled_loop_refuses_takes_single_runs(tmp_path):
    """An example system's sweep that asks for the per-step loop (``run.engine = "python"`` in its fixed
    overrides) takes single runs, the reason naming the key (oracle: the engine choice and the table's
    engine column); the same sweep without it is batched."""
    path = (THESIS / "3_3_1_bvar.toml").resolve()
    text = f'''
[sweep]
base = "{path.as_posix()}"
runs = 2
set = ["run.t_final_s=0.2", 'run.engine="python"']
history_samples = 0
worst = 0
[[sweep.params]]
key = "controller.u.eta"
dist = "uniform"
low = 0.5
high = 3.0
'''
    p = _write(tmp_path, text, "py.toml")
    engine, why = choose_engine(Plan(*load_sweep(p)))
    assert engine == "single" and "run.engine" in why
    assert set(run_sweep(p, tmp_path / "py", progress=False, figures=False)["engine"]) == {"single"}
    q = _write(tmp_path, text.replace(''', 'run.engine="python"\'''', ""), "auto.toml")
    engine, why = choose_engine(Plan(*load_sweep(q)))
    assert engine == "batched" and "compiled example plant" in why
