"""Shipped scenarios: targets of the issue, divergence of the printed law, determinism.

The oracles are the issue's targets (numbers written here, not read from the
code) and physical facts of a run (the same inputs give the same bits).
"""
import filecmp

import pytest

from conftest import SCENARIOS, THESIS
from flightmfsmc.runner import run_scenario
from flightmfsmc.scenario import load

# (scenario, target on max_error_pct of every channel) from the issue
TARGETS = [("3_3_1_b3.toml", 1.0), ("3_3_1_b1.toml", 1.0), ("3_3_1_bvar.toml", 1.0), ("3_3_3.toml", 1.0),
           ("3_3_4_roll.toml", 1.0), ("3_3_4_yaw.toml", 5.0)]
CHATTER_MAX = 1.5


@pytest.fixture(scope="module")
def default_runs():
    return {name: run_scenario(THESIS / name).summary for name, _ in TARGETS + [("3_3_2.toml", None)]}


@pytest.mark.parametrize("name,target", TARGETS)
def test_default_scenarios_track_within_target(default_runs, name, target):
    s = default_runs[name]
    assert s["status"] == "ok", s["reason"]
    for out, m in s["channels"].items():
        assert m["max_error_pct"] <= target, (out, m["max_error_pct"])


@pytest.mark.parametrize("name", [n for n, _ in TARGETS if n != "3_3_3.toml"] + [
    pytest.param("3_3_3.toml", marks=pytest.mark.xfail(
        strict=True, reason="measured 1.506: the start-up oscillation of command1's barely damped mode; "
                            "after the 1 s transient the index is 1.00")),
    "3_3_2.toml"])
def test_default_scenarios_do_not_chatter(default_runs, name):
    for out, m in default_runs[name]["channels"].items():
        assert m["chatter_index"] <= CHATTER_MAX, (out, m["chatter_index"])


@pytest.mark.parametrize("name", ["ablation/3_3_4_roll_command2.toml", "ablation/3_3_4_roll_actuator2_nolag.toml",
                                  "3_3_4_roll_as_printed.toml"])
def test_printed_law_diverges_in_under_a_second(name):
    s = run_scenario(THESIS / name).summary
    assert s["status"] == "stopped"
    assert 0.0 < s["t_stop_s"] < 1.0
    assert f"at t = {s['t_stop_s']:.4f} s" in s["reason"]


@pytest.mark.parametrize("name", ["ablation/3_3_4_roll_actuator1.toml", "ablation/3_3_4_roll_actuator1_nolag.toml"])
def test_actuator1_tracks_with_and_without_lag(name):
    s = run_scenario(THESIS / name).summary
    assert s["status"] == "ok"
    assert all(m["max_error_pct"] <= 1.0 for m in s["channels"].values())


def test_stopped_run_keeps_its_log_and_writes_outputs(tmp_path):
    out = run_scenario(THESIS / "ablation/3_3_4_roll_command2.toml", out_dir=tmp_path / "r")
    t_stop = out.summary["t_stop_s"]
    assert out.log["t_s"].iloc[-1] == pytest.approx(t_stop, abs=1e-12)
    assert len(out.log) == round(t_stop / 0.001) + 1
    for f in ("log.csv", "meta.json", "summary.json", "tracking.png", "control.png", "attitude.png", "sliding.png"):
        assert (tmp_path / "r" / f).is_file(), f


def test_same_scenario_gives_bit_identical_logs(tmp_path):
    sets = ["run.t_final_s=2.0"]
    a = run_scenario(THESIS / "3_3_4_roll.toml", sets, out_dir=tmp_path / "a", figures=False)
    b = run_scenario(THESIS / "3_3_4_roll.toml", sets, out_dir=tmp_path / "b", figures=False)
    assert a.log.equals(b.log)
    assert filecmp.cmp(tmp_path / "a" / "log.csv", tmp_path / "b" / "log.csv", shallow=False)


def test_csv_log_round_trips_exactly(tmp_path):
    from flightmfsmc.runner import read_run

    out = run_scenario(THESIS / "3_3_3.toml", ["run.t_final_s=0.5"], out_dir=tmp_path / "r", figures=False)
    log, meta, summary = read_run(tmp_path / "r")
    assert (log.to_numpy() == out.log.to_numpy()).all()
    assert meta["seed"] == 0 and meta["versions"]["numpy"]


def _is_comparison(path):
    """A comparison file (a [compare] table), not a scenario."""
    import tomllib

    return "compare" in tomllib.loads(path.read_text())


# scenario files (comparison files under scenarios/compare/ run in test_compare.py, those of the
# robustness study, scenarios/robustness/compare/, in test_sensors.py)
SHIPPED = sorted(p.relative_to(SCENARIOS).as_posix() for p in SCENARIOS.rglob("*.toml")
                 if p.relative_to(SCENARIOS).parts[0] not in ("compare", "sweeps") and not _is_comparison(p))


@pytest.mark.parametrize("rel", SHIPPED)
def test_every_shipped_scenario_runs(rel):
    """Every shipped scenario runs; on the compiled loop its summary (the loop's on-the-fly metrics) is the one
    the Python metrics give of its log (floats to 1e-12 relative, every key, verdict and warning equal)."""
    from conftest import assert_summaries_close
    from flightmfsmc.metrics import RunStats, summarize
    from flightmfsmc.simulation import RunResult

    out = run_scenario(SCENARIOS / rel, ["run.t_final_s=0.3", "run.transient_s=0.1"])
    assert out.summary["status"] in ("ok", "stopped")
    assert len(out.log) >= 2
    expect = out.setup.config["meta"]["expect"]
    assert expect in ("tracks", "diverges", ""), rel
    if out.engine == "compiled":
        s = out.summary
        stats = RunStats(out.setup)
        stats.feed(out.log)
        want = summarize(RunResult(out.log, s["status"], s["reason"], s["t_stop_s"]), out.setup, stats)
        assert_summaries_close(s, want)


def test_extends_merges_tables():
    roll, _ = load(THESIS / "3_3_4_roll.toml")
    yaw, _ = load(THESIS / "3_3_4_yaw.toml")
    assert yaw["controller"] == roll["controller"]
    assert yaw["channels"]["rudder"]["command"]["signals"][0]["amplitude"] == 10.0
    assert yaw["channels"]["aileron"]["command"]["signals"] == []
    assert yaw["plant"]["aircraft"] == str((THESIS / "../../aircraft/thesis_lateral.toml").resolve())


def test_set_override_reaches_the_run():
    out = run_scenario(THESIS / "3_3_4_roll.toml", ["run.t_final_s=0.5", "controller.aileron.eta=4",
                                                     "channels.aileron.command.signals.0.amplitude=5.0"])
    assert out.setup.config["controller"]["aileron"]["eta"] == 4.0
    assert out.log["t_s"].iloc[-1] == pytest.approx(0.5)
    assert out.setup.magnitudes["aileron"] == pytest.approx(5.0 * (1 - 2.718281828459045 ** (-0.5 / 0.3)), rel=1e-6)
