"""Axis labels are written for people: the unit of a signal name rendered (rad/s, rad/s², 1/s), never the
identifier (``[radps]``).

Oracle: the expected label of each name, written out by hand; and every column of a real run's log gets
either a rendered unit or none (no unit token left in a label).
"""
from pathlib import Path

import pytest

from conftest import SCENARIOS, THESIS
from flightmfsmc.plotting import UNITS, split_name


@pytest.mark.parametrize("name,expected", [
    ("p_radps", ("p", "rad/s")), ("pdot_radps2", ("pdot", "rad/s²")), ("da_rad", ("da", "rad")),
    ("x_nd", ("x", "-")), ("aileron_lambda_f_ps", ("aileron lambda f", "1/s")), ("t_s", ("t", "s")),
    ("aileron_b_hat_radps2_per_rad", ("aileron b hat", "(rad/s²)/rad")),
    ("B_hat_pdot_radps2_by_da_rad", ("B hat pdot / da", "(rad/s²)/rad")),
    ("zt_excitation_flag", ("zt excitation flag", None)), ("xdot_ndps", ("xdot", "1/s")),
])
def test_units_are_rendered(name, expected):
    assert split_name(name) == expected


def test_no_identifier_unit_survives_in_a_real_log():
    from flightmfsmc.runner import run_scenario

    log = run_scenario(THESIS / "3_3_4_roll.toml", ["run.t_final_s=0.05", "run.transient_s=0.01"]).log
    for c in log.columns:
        q, u = split_name(c)
        assert not any(tok in UNITS and tok not in ("s", "m", "N") for tok in q.split()), (c, q, u)


def test_plot_writes_the_formats_and_resolution_asked_for(tmp_path, capsys):
    """Oracle: the files on disk, and a PNG's pixel width = figure width (in) x dpi (read from its header)."""
    import struct

    from flightmfsmc.cli import main
    from flightmfsmc.runner import run_scenario

    run_scenario(THESIS / "3_3_4_roll.toml", ["run.t_final_s=0.3", "run.transient_s=0.1"], out_dir=tmp_path / "r",
                 figures=False)
    assert main(["plot", str(tmp_path / "r"), "--format", "png,svg,pdf", "--dpi", "200"]) == 0
    for ext in ("png", "svg", "pdf"):
        assert (tmp_path / "r" / f"tracking.{ext}").stat().st_size > 1000
    width = struct.unpack(">I", (tmp_path / "r" / "tracking.png").read_bytes()[16:20])[0]
    assert main(["plot", str(tmp_path / "r"), "--dpi", "100"]) == 0
    assert struct.unpack(">I", (tmp_path / "r" / "tracking.png").read_bytes()[16:20])[0] * 2 == width
    assert main(["plot", str(tmp_path / "r"), "--format", "jpg"]) == 2


def test_figures_are_drawn_only_when_they_show_something(tmp_path):
    """The estimator figure needs an estimate that moved; the attitude figure needs phi or beta; the MIMO law's
    B_hat is drawn in bmatrix, not as empty per-channel panels. Oracle: which logs hold which columns."""
    from flightmfsmc.runner import run_scenario

    def figs(scenario, *sets):
        d = tmp_path / scenario.replace("/", "_")
        run_scenario(THESIS / scenario, ["run.t_final_s=0.5", "run.transient_s=0.1", *sets], out_dir=d)
        return sorted(p.name for p in d.glob("*.png"))

    assert figs("3_3_4_roll.toml") == ["attitude.png", "control.png", "sliding.png", "tracking.png"]
    assert "estimator.png" in figs("3_3_4_roll_as_printed.toml")        # the thesis estimator on: b_hat moves
    assert "estimator.png" in figs("ablation/3_3_4_roll_zero_tuning.toml", "run.t_final_s=1.0")   # identified
    assert "bmatrix.png" in figs("3_3_6_roll_online_B.toml")
    # the MIMO law's diagonal b_hat moves (online B): one row of panels, no empty lambda_f / P rows
    from flightmfsmc.plotting import estimator_figure

    log = run_scenario(THESIS / "3_3_6_roll_online_B.toml", ["run.t_final_s=0.5", "run.transient_s=0.1"]).log
    fig = estimator_figure(log, [{"name": "aileron"}, {"name": "rudder"}])
    assert len(fig.axes) == 2 and all(ax.lines for ax in fig.axes)
    assert "attitude.png" not in figs("3_3_1_b1.toml")                   # no bank, no sideslip


@pytest.mark.parametrize("metric,expected", [("p_radps.max_error_pct", "p: max error [%]"),
                                             ("r_radps.settling_time_s", "r: settling time [s]"),
                                             ("p_radps.chatter_index", "p: chatter index")])
def test_sweep_metric_labels(metric, expected):
    from flightmfsmc.plotting import metric_label

    assert metric_label(metric) == expected


def test_run_writes_the_figure_formats_asked_for(tmp_path):
    from flightmfsmc.cli import main

    assert main(["run", str(THESIS / "3_3_4_roll.toml"), "--set", "run.t_final_s=0.3", "--set", "run.transient_s=0.1",
                 "--format", "svg,pdf", "--deg", "--out", str(tmp_path / "r")]) == 0
    assert (tmp_path / "r" / "tracking.svg").is_file() and (tmp_path / "r" / "control.pdf").is_file()
    assert not (tmp_path / "r" / "tracking.png").exists()
    assert "p [deg/s]" in (tmp_path / "r" / "tracking.svg").read_text()
    assert main(["run", str(THESIS / "3_3_4_roll.toml"), "--format", "gif", "--out", str(tmp_path / "x")]) == 2
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize("unit,expected", [
    ("radps", "rad"), ("radps2", "radps"), ("mps", "m"), ("ps", "nd"), ("ndps", "nd"), ("rad", "rad_s"),
    ("nd", "s"), ("m", "m_s"),
])
def test_time_integral_unit(unit, expected):
    """Oracle: dimensional analysis by hand -- the integral over time multiplies by s, which cancels one /s."""
    from flightmfsmc.units import time_integral

    assert time_integral(unit) == expected


def test_integral_of_the_error_is_logged_in_the_unit_of_its_integral():
    """The first-order law's e0 is the integral of e1 = p - p_d over time: logged as rad (not rad/s), and equal
    to the running sum of dt (p - p_d) of the logged p and reference (the law reads the true p: no sensors).

    Oracle: the rectangle sum of the log's own columns, e0[k] = dt sum_{j<k} (p_j - p_d,j) (the law integrates
    after its step, so row k holds the sum up to k - 1); tolerance 1e-12 relative to the largest |e0| (the
    same additions in the same order but for the reference, summed through the filter's own arithmetic).
    """
    import numpy as np

    from flightmfsmc.runner import run_scenario

    log = run_scenario(THESIS / "3_3_4_roll.toml", ["run.t_final_s=0.5"]).log
    assert "aileron_e0_rad" in log.columns and "rudder_e0_rad" in log.columns
    assert split_name("aileron_e0_rad") == ("aileron e0", "rad")
    dt = 0.001
    e1 = (log["p_radps"] - log["p_radps_ref"]).to_numpy()
    want = np.concatenate([[0.0], np.cumsum(dt * e1)[:-1]])
    got = log["aileron_e0_rad"].to_numpy()
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * np.abs(want).max())
    assert np.abs(want).max() > 1e-3     # the integral is not trivially zero over the step's rise


def test_mimo_law_logs_its_error_integrals_in_rad():
    """The coupled law names e0 as the SISO law does (oracle: the same dimensional analysis)."""
    from flightmfsmc.runner import run_scenario

    log = run_scenario(THESIS / "3_3_6_roll_true_sign_preserving.toml", ["run.t_final_s=0.01"]).log
    e0 = [c for c in log.columns if "_e0_" in c]
    assert len(e0) == 2 and all(c.endswith("_e0_rad") for c in e0), e0


def test_a_run_directory_holds_only_the_figures_of_its_own_run(tmp_path):
    """A zero-tuning MFSMC run draws the sliding and estimator figures (its b_hat moves; no thesis estimator, so
    no lambda_f or P rows); the PID baseline then written into the same directory has no sliding variable and
    no b_hat: its directory holds its own three figures, none of the earlier run's.  Oracle: the laws' own
    logged signals (which columns each run has), the files on disk."""
    import matplotlib.pyplot as plt

    from flightmfsmc.plotting import estimator_figure, sliding_figure
    from flightmfsmc.runner import RUN_FIGURE_FORMATS, RUN_FIGURES, run_scenario
    from flightmfsmc import plotting

    assert tuple(RUN_FIGURE_FORMATS) == tuple(plotting.FIGURE_FORMATS)
    d = tmp_path / "run"
    zt = run_scenario(SCENARIOS / "any" / "roll_step.toml", ["plant.aircraft=thesis_lateral", "run.t_final_s=1.5"],
                      out_dir=d)
    first = sorted(p.name for p in d.glob("*.png"))
    assert {"tracking.png", "control.png", "sliding.png", "estimator.png"} <= set(first)
    assert {p.rsplit(".", 1)[0] for p in first} <= set(RUN_FIGURES)
    fig = estimator_figure(zt.log, [{"name": "aileron", "y": "p_radps", "ydot": "pdot_radps2", "estimator": False},
                                    {"name": "rudder", "y": "r_radps", "ydot": "rdot_radps2", "estimator": False}])
    assert len(fig.axes) == 2 and "thesis estimator" not in fig.get_suptitle()   # b_hat only
    plt.close(fig)
    pid = run_scenario(THESIS.parent / "baselines" / "3_3_4_roll_pid.toml", ["run.t_final_s=1.5"], out_dir=d)
    assert sliding_figure(pid.log, [{"name": "aileron", "y": "p_radps", "ydot": "pdot_radps2"}]) is None
    assert sorted(p.name for p in d.glob("*.png")) == ["attitude.png", "control.png", "tracking.png"]


@pytest.mark.parametrize("unit,expected", [
    ("radps2", "radps3"), ("radps", "radps2"), ("rad", "radps"), ("nd", "ps"), ("s", "nd"), ("mps2", "mps3"),
    ("ps", "ps2"),
])
def test_time_derivative_unit(unit, expected):
    """Oracle: dimensional analysis by hand -- a rate of change divides by s."""
    from flightmfsmc.units import time_derivative, time_integral

    assert time_derivative(unit) == expected
    assert time_integral(expected) == unit          # the two undo each other


def test_the_identifier_logs_its_prediction_errors_in_the_unit_of_the_increment_rate():
    """The RLS regresses increments over a step divided by dt: a pdot (rad/s^2) error is in rad/s^3, rendered so
    (it was named pdot_radps2_ps, drawn as 'pdot radps2 [1/s]')."""
    from flightmfsmc.runner import run_scenario

    log = run_scenario(THESIS / "3_3_6_roll_online_B.toml", ["run.t_final_s=0.01"]).log
    errs = [c for c in log.columns if c.startswith("id_pred_err_")]
    assert errs == ["id_pred_err_pdot_radps3", "id_pred_err_rdot_radps3"]
    assert split_name(errs[0][len("id_pred_err_"):]) == ("pdot", "rad/s³")


def test_the_sliding_figure_follows_deg():
    """--deg draws s and its layer in deg/s on a rate channel.  Oracle: numpy's degrees of the logged s."""
    import matplotlib.pyplot as plt
    import numpy as np

    from flightmfsmc.plotting import sliding_figure
    from flightmfsmc.runner import run_scenario

    log = run_scenario(THESIS / "3_3_4_roll.toml", ["run.t_final_s=0.2"]).log
    ch = [{"name": "aileron", "y": "p_radps", "ydot": "pdot_radps2"}]
    fig = sliding_figure(log, ch, deg=True)
    ax = fig.axes[0]
    assert ax.get_ylabel() == "s [deg/s]"
    np.testing.assert_array_equal(ax.lines[0].get_ydata(), np.degrees(log["aileron_s_radps"].to_numpy()))
    plt.close(fig)
    fig = sliding_figure(log, ch)
    assert fig.axes[0].get_ylabel() == "s [rad/s]"
    plt.close(fig)


def test_every_run_figure_names_its_run(tmp_path, monkeypatch):
    """Each figure of a run carries the scenario's title (a figure lifted out of a run directory still says which
    run it is).  Oracle: the titles recorded at savefig."""
    import matplotlib.figure

    from flightmfsmc.runner import run_scenario

    seen = {}
    real = matplotlib.figure.Figure.savefig

    def record(self, path, *a, **k):
        seen[Path(path).name] = self.get_suptitle()
        return real(self, path, *a, **k)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", record)
    out = run_scenario(THESIS / "3_3_4_roll.toml", ["run.t_final_s=0.5", "run.transient_s=0.1"], out_dir=tmp_path / "r")
    title = out.setup.config["meta"]["title"]
    assert set(seen) == {"tracking.png", "control.png", "attitude.png", "sliding.png"}
    assert all(title in s for s in seen.values()), seen


def test_a_sweep_histogram_counts_whole_runs(tmp_path, monkeypatch):
    """Oracle: a count is a whole number of runs, so every tick of the count axis is an integer (3 runs in all
    gave ticks 0.5, 1.5, ...)."""
    import matplotlib.figure
    import pandas as pd

    from flightmfsmc.plotting import sweep_histogram_figure

    ticks = []
    real = matplotlib.figure.Figure.savefig

    def record(self, path, *a, **k):
        self.canvas.draw()
        ticks.extend(self.axes[0].get_yticks())
        return real(self, path, *a, **k)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", record)
    hist = pd.DataFrame({"bin_low": [0.0, 1.0, 2.0], "bin_high": [1.0, 2.0, 3.0], "count": [1, 3, 2]})
    sweep_histogram_figure(hist, "p_radps.max_error_pct", tmp_path / "h.png")
    assert ticks and all(float(t).is_integer() for t in ticks), ticks
