"""``flightmfsmc compare``: each variant equals its scenario run alone; bad files name the key.

Oracle: a variant of a comparison is the same run as the scenario it names with
the same overrides (bit-identical log), so the comparison adds nothing of its own.
"""
import numpy as np
import pandas as pd
import pytest

from conftest import SCENARIOS, THESIS
from flightmfsmc.cli import main
from flightmfsmc.compare import run_compare
from flightmfsmc.errors import ScenarioError
from flightmfsmc.runner import run_scenario


def _write(tmp_path, text):
    p = tmp_path / "cmp.toml"
    p.write_text(text)
    return p


def test_variant_equals_the_scenario_run_alone(tmp_path):
    thesis = THESIS.as_posix()
    p = _write(tmp_path, f'''
[compare]
title = "t"
t_final_s = 0.5
[[compare.runs]]
label = "siso"
scenario = "{thesis}/3_3_4_roll.toml"
set = ["actuator.tau_s=0.05"]
[[compare.runs]]
label = "mimo on the positive-B plant"
scenario = "{thesis}/3_3_6_roll.toml"
plant = {{ type = "linear", aircraft = "{(SCENARIOS.parent / 'aircraft').as_posix()}/thesis_lateral.toml" }}
''')
    rows, figs = run_compare(p, tmp_path / "out", progress=lambda s: None)
    assert [r["label"] for r in rows] == ["siso"] * 2 + ["mimo on the positive-B plant"] * 2  # one row per channel
    alone = run_scenario(THESIS / "3_3_4_roll.toml", ["actuator.tau_s=0.05", "run.t_final_s=0.5"]).log
    got = pd.read_csv(tmp_path / "out" / "siso" / "log.csv")
    np.testing.assert_array_equal(got["p_radps"].to_numpy(), alone["p_radps"].to_numpy())
    # the replaced plant table: the real-sign model (b12 < 0) instead of 3.3.6's positive B
    got2 = pd.read_csv(tmp_path / "out" / "mimo_on_the_positive-B_plant" / "log.csv")
    assert got2["B_true_pdot_radps2_by_dr_rad"].iloc[0] == pytest.approx(-8.109)
    assert (tmp_path / "out" / "compare.md").read_text().count("| siso |") == 2
    assert {f.name for f in figs} == {"overlay_p_radps.png", "overlay_r_radps.png"}


def test_unknown_key_in_a_comparison_names_file_and_key(tmp_path):
    p = _write(tmp_path, '[compare]\ntitle = "t"\n[[compare.runs]]\nlabel = "a"\nscenario = "x.toml"\ncolour = 1\n')
    with pytest.raises(ScenarioError, match=r"cmp\.toml.*compare\.runs\[0\]\.colour"):
        run_compare(p, tmp_path / "out")
    assert main(["compare", str(p), "--out", str(tmp_path / "o")]) == 2


@pytest.mark.parametrize("rel", sorted(p.name for p in (SCENARIOS / "compare").glob("*.toml")))
def test_every_shipped_comparison_runs(rel, tmp_path):
    rows, figs = run_compare(SCENARIOS / "compare" / rel, tmp_path, progress=lambda s: None,
                             overrides=["run.t_final_s=0.3", "run.transient_s=0.1"], hq=False)
    # every shipped variant tracks (none is an as-printed divergence case)
    assert rows and all(r["status"] == "ok" for r in rows), [(r["label"], r["reason"]) for r in rows]
    assert figs and all(f.is_file() for f in figs)


def test_mismatch_factor_scales_the_named_keys_and_ratios_refer_to_nominal(tmp_path, monkeypatch):
    thesis = THESIS.as_posix()
    p = _write(tmp_path, f'''
[compare]
t_final_s = 1.5
mismatch = [0.5, 1.0]
[[compare.runs]]
label = "siso"
scenario = "{thesis}/3_3_4_roll.toml"
scale = ["controller.aileron.b_upp0", "controller.aileron.b_low0"]
''')
    import matplotlib.figure

    titles = []
    real = matplotlib.figure.Figure.savefig

    def record(self, path, *a, **k):
        titles.extend(ax.get_title() for ax in self.axes)
        return real(self, path, *a, **k)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", record)
    rows, _ = run_compare(p, tmp_path / "out", progress=lambda s: None)
    # the overlays draw the nominal runs only, and say so
    assert titles and any("the runs with the nominal model, factor 1" in t for t in titles)
    # oracle: the same run with the bounds halved by hand
    alone = run_scenario(THESIS / "3_3_4_roll.toml", ["run.t_final_s=1.5", "controller.aileron.b_upp0=21.89454",
                                                      "controller.aileron.b_low0=14.59636"]).summary
    half = {r["output"]: r for r in rows if r["model_factor"] == 0.5}
    assert half["p_radps"]["max_error_pct"] == alone["channels"]["p_radps"]["max_error_pct"]
    nominal = {r["output"]: r for r in rows if r["model_factor"] == 1.0}
    assert half["p_radps"]["error_ratio"] == pytest.approx(
        half["p_radps"]["max_error_pct"] / nominal["p_radps"]["max_error_pct"], rel=1e-15)
    assert nominal["p_radps"]["error_ratio"] == 1.0


def test_scenario_with_controller_presets(tmp_path):
    from flightmfsmc.compare import run_variants, scenario_comparison

    cfg, spath = scenario_comparison(THESIS / "3_3_4_roll.toml", ["mfsmc", "indi"], [1.0, 2.0])
    cfg["t_final_s"] = 0.5
    rows, _ = run_variants(cfg, spath, tmp_path, progress=lambda s: None, overrides=["run.transient_s=0.2"])
    # the scenario's own MFSMC laws at 1 and 2 (their b bounds scaled), the INDI preset (model_scale) at 1 and 2
    assert [(r["label"], r["model_factor"]) for r in rows if r["output"] == "p_radps"] == \
        [("mfsmc", 1.0), ("mfsmc", 2.0), ("indi", 1.0), ("indi", 2.0)]
    assert {r["controller"] for r in rows} == {"mfsmc_siso", "indi"}
    assert {(r["controller"], r["model_based"]) for r in rows} == {("mfsmc_siso", False), ("indi", True)}
    # oracle of the factor on the laws: the scenario run alone with every b bound doubled (and the override)
    from flightmfsmc.scenario import load

    c = load(THESIS / "3_3_4_roll.toml")[0]["controller"]
    doubled = [f"controller.{ch}.{k}={2 * c[ch][k]!r}" for ch in ("aileron", "rudder") for k in ("b_upp0", "b_low0")]
    alone = run_scenario(THESIS / "3_3_4_roll.toml", ["run.t_final_s=0.5", "run.transient_s=0.2", *doubled]).summary
    row = next(r for r in rows if r["label"] == "mfsmc" and r["model_factor"] == 2.0 and r["output"] == "p_radps")
    assert row["max_error_pct"] == alone["channels"]["p_radps"]["max_error_pct"]
    with pytest.raises(ScenarioError, match="--controllers"):
        scenario_comparison(THESIS / "3_3_4_roll.toml", ["no_such_controller"])


def test_controller_model_path_in_a_replacement_table_is_relative_to_the_comparison_file(tmp_path):
    import shutil

    (tmp_path / "sub").mkdir()
    shutil.copy(SCENARIOS.parent / "aircraft" / "thesis_lateral.toml", tmp_path / "sub" / "model.toml")
    p = _write(tmp_path, f'''
[compare]
t_final_s = 0.2
[[compare.runs]]
label = "lqr"
scenario = "{THESIS.as_posix()}/3_3_4_roll.toml"
controller = {{ type = "lqr", model = "sub/model.toml", states = ["beta_rad", "p_radps", "r_radps"] }}
''')
    rows, _ = run_compare(p, tmp_path / "out", progress=lambda s: None)
    assert rows[0]["controller"] == "lqr" and rows[0]["status"] == "ok"


def test_bad_mismatch_on_the_command_line_is_exit_2(tmp_path):
    assert main(["compare", str(THESIS / "3_3_4_roll.toml"), "--controllers", "indi", "--mismatch", "0.5,x",
                 "--out", str(tmp_path)]) == 2
    assert main(["compare", str(THESIS / "3_3_4_roll.toml"), "--controllers", "indi", "--mismatch", "0,1",
                 "--out", str(tmp_path)]) == 2


def test_compare_takes_set_overrides_like_run(tmp_path):
    """--set reaches every variant: the runs are 0.3 s long (301 rows at 1 kHz)."""
    code = main(["compare", str(THESIS / "3_3_4_roll.toml"), "--controllers", "mfsmc,pid", "--set", "run.t_final_s=0.3",
                 "--set", "run.transient_s=0.1", "--out", str(tmp_path / "o")])
    assert code in (0, 3)
    for label in ("mfsmc", "pid"):
        assert len(pd.read_csv(tmp_path / "o" / label / "log.csv", usecols=["t_s"])) == 301


def test_every_registered_controller_says_whether_it_is_model_based():
    """The registry is the one place that says it: the MFSMC laws take at most bounds of b, the baselines read
    the plant's model (oracle: each preset's module reads the plant's linear model or input gain)."""
    from flightmfsmc.controllers import CONTROLLERS

    assert {k: v.model_based for k, v in CONTROLLERS.items()} == {
        "mfsmc_siso": False, "mfsmc_mimo": False, "indi": True, "lqr": True, "pid": True, "smc": True}


def test_a_model_based_row_is_tagged_once():
    """The comparison table tags a model-based controller's rows itself (the registry's ``model_based``), so a
    row label that already says it would read "(model-based) (model-based)": no shipped comparison's label
    does, and a table of one model-based and one model-free row tags the first only (oracle: the label
    cells of :func:`flightmfsmc.compare.markdown`)."""
    import tomllib

    from flightmfsmc.compare import markdown

    for f in sorted((SCENARIOS / "compare").glob("*.toml")):
        for r in tomllib.loads(f.read_text()).get("compare", {}).get("runs", []):
            assert "model-based" not in r.get("label", ""), (f.name, r["label"])
    row = {"label": "SMC", "model_factor": 1.0, "output": "p_radps", "status": "ok", "max_error_pct": 1.0,
           **{k: 0.0 for k in ("rms_error", "max_abs_u", "max_abs_u_rate", "chatter_index", "overshoot_pct",
                               "rise_time_s", "settling_time_s")}}
    table = markdown([dict(row, model_based=True), dict(row, label="MFSMC", model_based=False)])
    cells = [line.split(" | ")[0].lstrip("| ") for line in table.splitlines() if line.startswith("| SMC")
             or line.startswith("| MFSMC")]
    assert cells == ["SMC (model-based)", "MFSMC"]
