"""Bad input: each gets an error naming the file, the key and what was expected, and no traceback."""
import subprocess
import sys

import pytest

from conftest import THESIS
from flightmfsmc.errors import ScenarioError
from flightmfsmc.runner import run_scenario

BASE = (THESIS / "3_3_4_roll.toml").read_text()


def _write(tmp_path, text, name="s.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def _aircraft_abs(text):
    return text.replace("../../aircraft/thesis_lateral.toml", str(THESIS.parent.parent / "aircraft/thesis_lateral.toml"))


CASES = {
    "syntax": (lambda t: t.replace("[run]", "[run", 1), None, "valid TOML"),
    "unknown_key": (lambda t: t.replace("dt_s = 0.001", "dt_s = 0.001\ndtt_s = 1"), "run.dtt_s",
                    "one of the valid keys: controller_every, dt_s"),
    "unknown_table": (lambda t: t + "\n[plnt]\ntype = 'x'\n", "plnt", "valid top-level keys"),
    "negative_dt": (lambda t: t.replace("dt_s = 0.001", "dt_s = -0.001"), "run.dt_s", "> 0"),
    "wrong_type": (lambda t: t.replace("t_final_s = 10.0", "t_final_s = 'ten'"), "run.t_final_s", "a number"),
    "missing_aircraft": (lambda t: t.replace("thesis_lateral.toml", "nope.toml"), "plant.aircraft",
                         "an existing aircraft file"),
    "bad_choice": (lambda t: t.replace('memory = "actuator1"', 'memory = "actuator3"', 1),
                   "controller.aileron.memory", "'command2', 'command1', 'actuator2', 'actuator1'"),
    "bad_channel_signal": (lambda t: t.replace('y = "p_radps"', 'y = "p_degps"'), "channels.aileron.y",
                           "a plant output"),
    "bad_plant_type": (lambda t: t.replace('type = "linear"', 'type = "lineer"'), "plant.type", "one of"),
    # relations between keys (found untested by mutation: each check could be removed unseen)
    "unknown_law_key": (lambda t: t.replace("lambda = 15.0", "lamda = 15.0", 1), "controller.aileron.lamda",
                        "lambda"),
    "unknown_controller_key": (lambda t: t.replace('type = "mfsmc_siso"', 'type = "mfsmc_siso"\ngain = 2.0'),
                               "controller.gain", "or a channel name: aileron, rudder"),
    "two_channels_one_input": (lambda t: t.replace('input = "dr_rad"', 'input = "da_rad"'), "channels.rudder.input",
                               "an input no other channel drives"),
    "per_input_not_an_input": (lambda t: t.replace("tau_s = 0.08\n", "tau_s = 0.08\n[actuator.per_input.dx_rad]\n"
                                                   "rate_limit_ps = 1.0\n", 1),
                               "actuator.per_input.dx_rad", "a plant input: da_rad, dr_rad"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_scenario_errors_name_file_key_and_expectation(tmp_path, case):
    edit, key, expected = CASES[case]
    p = _write(tmp_path, _aircraft_abs(edit(BASE)) if case != "missing_aircraft" else edit(BASE))
    with pytest.raises(ScenarioError) as exc:
        run_scenario(p)
    msg = str(exc.value)
    assert str(p) in msg
    if key:
        assert f"key '{key}'" in msg
    assert expected in msg


def test_missing_scenario_file(tmp_path):
    with pytest.raises(ScenarioError, match="expected an existing scenario file"):
        run_scenario(tmp_path / "nothere.toml")


def test_wrong_matrix_shape_in_aircraft_file(tmp_path):
    ac = (THESIS.parent.parent / "aircraft/thesis_lateral.toml").read_text()
    bad = ac.replace("0.0631, 0.0   ],", "0.0631 ],", 1)   # row 4 of A loses its last entry
    assert bad != ac
    acp = _write(tmp_path, bad, "ac.toml")
    p = _write(tmp_path, BASE.replace("../../aircraft/thesis_lateral.toml", "ac.toml"))
    with pytest.raises(ScenarioError) as exc:
        run_scenario(p)
    assert str(acp) in str(exc.value) and "key 'model.A'" in str(exc.value)


def test_bad_override():
    with pytest.raises(ScenarioError, match="key 'run.t_final_s'"):
        run_scenario(THESIS / "3_3_4_roll.toml", ["run.t_final_s=-1"])
    with pytest.raises(ScenarioError, match="key.path=value"):
        run_scenario(THESIS / "3_3_4_roll.toml", ["run.t_final_s"])


def test_cli_bad_input_exit_code_2_without_traceback(tmp_path):
    p = _write(tmp_path, _aircraft_abs(BASE.replace("dt_s = 0.001", "dt_s = -0.001")))
    r = subprocess.run([sys.executable, "-m", "flightmfsmc", "run", str(p), "--out", str(tmp_path / "o")],
                       capture_output=True, text=True)
    assert r.returncode == 2
    assert "Traceback" not in r.stderr
    assert "run.dt_s" in r.stderr and str(p) in r.stderr


@pytest.mark.parametrize("engine", ["auto", "python"])
def test_eta_zero_with_a_varying_sat_layer_is_refused_at_load_on_both_engines(engine):
    """phi(0) = beta^2 eta / lambda (3.153) is 0 for eta = 0, and sat(s/phi) divides by it: refused when the
    scenario loads, naming the channel's key, on the compiled loop and the per-step loop alike (before,
    the SISO run stopped at t = 0 with a division by zero)."""
    with pytest.raises(ScenarioError) as e:
        run_scenario(THESIS / "3_3_4_roll.toml", ["controller.aileron.eta=0.0", f'run.engine="{engine}"'])
    assert e.value.key == "controller.aileron.eta" and "phi(0)" in str(e.value)
    # the same eta is fine with sign switching (no division) or a constant layer
    for ok in ('controller.aileron.switching="sign"', 'controller.aileron.boundary_layer="constant"'):
        out = run_scenario(THESIS / "3_3_4_roll.toml", ["controller.aileron.eta=0.0", ok, "run.t_final_s=0.2",
                                                        f'run.engine="{engine}"'])
        assert out.summary["t_stop_s"] == pytest.approx(0.2)


def test_eta_zero_with_varying_sat_layers_is_refused_for_the_mimo_law():
    with pytest.raises(ScenarioError) as e:
        run_scenario(THESIS / "3_3_6_roll.toml", ["controller.eta=[0.0, 0.1]"])
    assert e.value.key == "controller.eta" and "phi(0)" in str(e.value)


def test_a_cycle_of_extends_through_two_files_is_named(tmp_path):
    """A extends B extends A: a ScenarioError naming the cycle (not a RecursionError).  Oracle: the two files."""
    _write(tmp_path, 'extends = "b.toml"\n', "a.toml")
    _write(tmp_path, 'extends = "a.toml"\n', "b.toml")
    with pytest.raises(ScenarioError, match="cycle"):
        run_scenario(tmp_path / "a.toml")


def test_zero_tuning_uncertainty_bounds_in_the_wrong_order_are_refused():
    """min_uncertainty above max_uncertainty would be clipped silently to max (np.clip)."""
    from conftest import SCENARIOS

    with pytest.raises(ScenarioError, match="min_uncertainty = 0.6 must not exceed max_uncertainty = 0.5") as exc:
        run_scenario(SCENARIOS / "any" / "roll_step.toml", ["plant.aircraft=thesis_lateral",
                                                            "controller.zero_tuning.min_uncertainty=0.6",
                                                            "controller.zero_tuning.max_uncertainty=0.5"])
    assert exc.value.key == "controller.zero_tuning"


def test_an_unknown_key_names_the_nearest_valid_one_and_a_file_of_another_kind_its_command(tmp_path):
    """A mistyped key gets the closest valid one (difflib); a comparison file given to run names its command.
    Oracle: the schema's own keys; the comparison file's top table."""
    from conftest import SCENARIOS

    with pytest.raises(ScenarioError, match=r"unknown key 't_final' \(did you mean 't_final_s'\?\)"):
        run_scenario(THESIS / "3_3_4_roll.toml", ["run.t_final=3"])
    with pytest.raises(ScenarioError) as exc:
        run_scenario(THESIS / "3_3_4_roll.toml", ["run.zzzz=3"])
    assert "did you mean" not in str(exc.value)          # nothing close: no guess
    with pytest.raises(ScenarioError, match="a comparison file: flightmfsmc compare FILE runs it"):
        run_scenario(SCENARIOS / "compare" / "controllers_roll.toml")
