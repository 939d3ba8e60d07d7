"""The command line: outputs of a run, exit codes, list and plot."""
import json
import subprocess
import sys

import pytest

from conftest import THESIS
from flightmfsmc.cli import main


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "flightmfsmc", *args], capture_output=True, text=True)


def test_run_writes_log_meta_summary_figures_and_exits_0(tmp_path):
    out = tmp_path / "run"
    r = _cli("run", str(THESIS / "3_3_4_roll.toml"), "--out", str(out), "--set", "run.t_final_s=1.5")
    assert r.returncode == 0, r.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "ok" and summary["reason"] is None and summary["t_stop_s"] == 1.5
    keys = {"max_error_pct", "rms_error", "max_abs_u", "chatter_index", "sliding_condition_pct", "b_hat_final",
            "b_true_final"}
    assert set(summary["channels"]) == {"p_radps", "r_radps"}
    assert keys <= set(summary["channels"]["p_radps"])
    meta = json.loads((out / "meta.json").read_text())
    assert meta["overrides"] == ["run.t_final_s=1.5"]
    assert meta["scenario_resolved"]["run"]["t_final_s"] == 1.5
    assert meta["versions"]["control"]
    for f in ("log.csv", "tracking.png", "control.png", "attitude.png", "sliding.png"):
        assert (out / f).stat().st_size > 0
    # the thesis estimator is off in this scenario (b_hat held): no figure of flat lines
    assert not (out / "estimator.png").exists()


def test_stopped_run_exits_3(tmp_path):
    r = _cli("run", str(THESIS / "ablation/3_3_4_roll_command2.toml"), "--out", str(tmp_path / "r"), "--no-figures")
    assert r.returncode == 3
    s = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert s["status"] == "stopped" and s["t_stop_s"] < 1.0


def test_plot_redraws_figures(tmp_path):
    out = tmp_path / "run"
    assert _cli("run", str(THESIS / "3_3_3.toml"), "--out", str(out), "--no-figures",
                "--set", "run.t_final_s=1").returncode == 0
    assert not (out / "tracking.png").exists()
    r = _cli("plot", str(out))
    assert r.returncode == 0, r.stderr
    assert (out / "tracking.png").stat().st_size > 0


def test_list_names_scenarios_aircraft_controllers():
    r = _cli("list")
    assert r.returncode == 0
    for s in ("scenarios/thesis/3_3_4_roll.toml", "thesis_lateral", "mfsmc_siso", "example_3_3_1"):
        assert s in r.stdout


def test_hq_of_a_linear_model_writes_its_table_and_bad_class_is_exit_2(tmp_path, capsys):
    assert main(["hq", "thesis_lateral", "--out", str(tmp_path / "hq")]) == 0
    text = (tmp_path / "hq" / "hq.md").read_text()
    # oracle: open-loop Dutch roll damping of the thesis A (zeta 0.147 < 0.19: Level 2), spec table
    assert "Dutch roll" in text and "overall Level 2" in capsys.readouterr().out
    assert main(["hq", "thesis_lateral", "--class", "V", "--out", str(tmp_path / "hq2")]) == 2


def test_linearize_writes_a_model_that_reads_back(tmp_path):
    from flightmfsmc.plants.linear import load_linear_model

    out = tmp_path / "g5k.toml"
    assert main(["linearize", "global5000", "--out", str(out)]) == 0
    m = load_linear_model(out)
    # the measured effectiveness (jsbsim 1.3.3) dpdot/dda = 3.7471 per unit command, 0.1 %
    assert m["B"][1, 0] == pytest.approx(3.7471, rel=1e-3)
