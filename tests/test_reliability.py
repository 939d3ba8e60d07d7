"""Bad input and damaged files end in a clear exit (2 bad input, 3 stopped), never a traceback.

Each case is one reproduction of a class of failure; the oracle is the exit code, the key or file the
message must name, and, for the linear-model trap, a second model of the same aircraft whose C and D
are given in full (the run must be bit-identical).
"""
import json
import shutil
import tomllib

import numpy as np
import pytest

from conftest import AIRCRAFT, THESIS
from flightmfsmc.cli import main
from flightmfsmc.errors import ScenarioError
from flightmfsmc.runner import run_scenario

ROLL = THESIS / "3_3_4_roll.toml"


def _cli(capsys, *argv):
    code = main([str(a) for a in argv])
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return code, err


def _model(tmp_path, name, **change):
    """The thesis lateral model rewritten as a TOML file, C and D dropped unless given."""
    m = tomllib.loads((AIRCRAFT / "thesis_lateral.toml").read_text())["model"]
    m = {k: v for k, v in m.items() if k not in ("C", "D")}
    m.update(change)
    p = tmp_path / f"{name}.toml"
    p.write_text("[model]\n" + "".join(f"{k} = {json.dumps(v)}\n" for k, v in m.items()))
    return p


@pytest.mark.parametrize("sets,key", [
    (["plant.B_scale=1e308"], "plant.B_scale"),                 # overflows B: once written as 'inf' into code
    (["run.t_final_s=1e9"], "run.t_final_s"),                   # 1e12 steps
    (["run.dt_s=1e-300"], "run.t_final_s"),                     # 1e301 steps
    (["run.t_final_s=1e5"], "run.t_final_s"),                   # 1e8 steps: a log of > 100 GiB in memory
    (["controller=5"], "key 'controller'"),                     # not a table
    (["run.controller_every=100000"], "run.controller_every"),  # longer than the run
])
def test_bad_sizes_and_values_exit_2_naming_the_key(capsys, tmp_path, sets, key):
    argv = ["run", ROLL, "--out", tmp_path / "o", "--no-figures"]
    for s in sets:
        argv += ["--set", s]
    code, err = _cli(capsys, *argv)
    assert code == 2 and key in err, err
    assert not (tmp_path / "o").exists()          # refused before any work


def test_jsbsim_substeps_are_bounded(capsys, tmp_path):
    from conftest import SCENARIOS

    code, err = _cli(capsys, "run", SCENARIOS / "jsbsim/global5000_roll_step.toml", "--set", "plant.substeps=100000",
                     "--out", tmp_path / "o")
    assert code == 2 and "plant.substeps" in err


def test_a_model_that_overflows_when_discretized_names_its_file(capsys, tmp_path):
    m = tomllib.loads((AIRCRAFT / "thesis_lateral.toml").read_text())["model"]
    A = [list(r) for r in m["A"]]
    A[1][1] = 1e300
    p = _model(tmp_path, "big", A=A)
    code, err = _cli(capsys, "run", ROLL, "--set", f'plant.aircraft="{p}"', "--out", tmp_path / "o")
    assert code == 2 and str(p) in err and "overflows" in err


def test_outputs_without_c_are_taken_by_name_not_by_position(tmp_path):
    """Outputs p, r, pdot, rdot with C omitted: p is state p (not beta, the first state), pdot the p row of
    A and B.  Oracle: the shipped model with C and D in full flies bit-identically."""
    p = _model(tmp_path, "by_name", outputs=["p_radps", "r_radps", "pdot_radps2", "rdot_radps2"])
    a = run_scenario(ROLL, ["run.t_final_s=0.5", f'plant.aircraft="{p}"']).log
    b = run_scenario(ROLL, ["run.t_final_s=0.5"]).log
    for c in ("p_radps", "r_radps", "pdot_radps2", "rdot_radps2", "da_rad_cmd", "dr_rad_cmd"):
        np.testing.assert_array_equal(a[c].to_numpy(), b[c].to_numpy(), err_msg=c)


def test_outputs_that_disagree_with_their_names_are_refused(tmp_path):
    bad = _model(tmp_path, "unknown", outputs=["p_radps", "r_radps", "pdot_radps2", "zz_nd"])
    with pytest.raises(ScenarioError, match=r"model\.outputs") as e:
        run_scenario(ROLL, ["run.t_final_s=0.1", f'plant.aircraft="{bad}"'])
    assert "zz_nd" in str(e.value)
    m = tomllib.loads((AIRCRAFT / "thesis_lateral.toml").read_text())["model"]
    C = [list(r) for r in m["C"]]
    C[5][3] = 0.5                       # rdot's row no longer the r row of A
    wrong = _model(tmp_path, "wrong_c", C=C, D=m["D"])
    with pytest.raises(ScenarioError, match=r"model\.C") as e:
        run_scenario(ROLL, ["run.t_final_s=0.1", f'plant.aircraft="{wrong}"'])
    assert "rdot_radps2" in str(e.value)


def test_files_that_are_not_utf8_name_the_file_and_line(capsys, tmp_path):
    scen = tmp_path / "latin1.toml"
    scen.write_bytes(b"# caf\xe9\n" + ROLL.read_bytes().replace(b'"../../aircraft/', f'"{AIRCRAFT}/'.encode()))
    code, err = _cli(capsys, "run", scen, "--out", tmp_path / "o")
    assert code == 2 and str(scen) in err and "UTF-8" in err and "line 1" in err
    ac = tmp_path / "latin1_aircraft.toml"
    ac.write_bytes(b"# \xe9\n" + (AIRCRAFT / "thesis_lateral.toml").read_bytes())
    code, err = _cli(capsys, "run", ROLL, "--set", f'plant.aircraft="{ac}"', "--out", tmp_path / "o")
    assert code == 2 and str(ac) in err and "UTF-8" in err     # the aircraft file, not the scenario's key


def test_python_overrides_given_as_one_string_are_refused():
    with pytest.raises(ScenarioError, match="overrides"):
        run_scenario(ROLL, "run.t_final_s=1")


def test_a_plant_fault_that_makes_the_model_explode_stops_the_run_with_its_time(capsys, tmp_path):
    from conftest import SCENARIOS

    code, err = _cli(capsys, "run", SCENARIOS / "robustness/thesis_roll_plant_change.toml", "--set",
                     "faults.1.factor=-1e6", "--out", tmp_path / "o", "--no-figures")
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert code == 3 and s["status"] == "stopped" and "overflows" in s["reason"] and "t = 2.0000 s" in s["reason"]


@pytest.fixture(scope="module")
def good_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("good")
    run_scenario(ROLL, ["run.t_final_s=1.5"], out_dir=d / "run", figures=False)
    return d / "run"


@pytest.mark.parametrize("damage,needle", [
    ("empty", "log.csv"), ("header", "at least one row"), ("garbage", "log.csv"), ("meta", "scenario_resolved"),
    ("cut_mid_row", "log.csv"), ("no_summary", "summary.json"),
    ("rows_lost_mid_log", "row 300 has k = 400 after k = 299"), ("text_in_a_value", "holding text"),
    ("quote_swallows_rows", "log.csv"),
])
def test_plot_on_a_damaged_run_directory_exits_2(capsys, tmp_path, good_run, damage, needle):
    d = tmp_path / "d"
    shutil.copytree(good_run, d)
    log = (d / "log.csv").read_bytes()
    if damage == "empty":
        (d / "log.csv").write_bytes(b"")
    elif damage == "header":
        (d / "log.csv").write_bytes(log.split(b"\n", 1)[0] + b"\n")
    elif damage == "garbage":
        (d / "log.csv").write_bytes(np.random.default_rng(0).bytes(3000))
    elif damage == "meta":
        (d / "meta.json").write_text('{"log_file": "log.csv"}')
    elif damage == "cut_mid_row":
        (d / "log.csv").write_bytes(log[: len(log) // 2])
    elif damage in ("rows_lost_mid_log", "text_in_a_value", "quote_swallows_rows"):
        # parses as a CSV of the right width: only the rows' content tells (k counts the plant steps)
        lines = log.split(b"\n")
        if damage == "rows_lost_mid_log":
            lines = lines[:301] + lines[401:]          # header + rows 0..299, then 400..
        elif damage == "text_in_a_value":
            cells = lines[200].split(b",")
            lines[200] = b",".join([cells[0], b"xx"] + cells[2:])
        else:   # a quote opened in one row's last value and closed 100 rows later: those rows become one value
            lines[200] = lines[200] + b'"'
            lines[300] = b'"' + lines[300]
        (d / "log.csv").write_bytes(b"\n".join(lines))
    else:
        (d / "summary.json").unlink()
    code, err = _cli(capsys, "plot", d)
    assert code == 2 and needle in err, err


def test_plot_of_a_log_cut_at_a_row_boundary_warns_and_draws(capsys, tmp_path, good_run):
    d = tmp_path / "d"
    shutil.copytree(good_run, d)
    lines = (d / "log.csv").read_bytes().split(b"\n")
    (d / "log.csv").write_bytes(b"\n".join(lines[:501]) + b"\n")     # header + 500 of 1501 rows
    code, err = _cli(capsys, "plot", d)
    assert code == 0 and "holds 500 rows" in err and "truncated" in err
    assert (d / "tracking.png").is_file()


def test_comparison_signals_are_checked_before_any_run(capsys, tmp_path):
    from conftest import SCENARIOS

    text = (SCENARIOS / "compare/controllers_roll.toml").read_text()
    text = text.replace('signals = ["p_radps", "r_radps", "da_rad", "dr_rad"]', 'signals = ["p_radps", "zz_radps"]')
    text = text.replace('"../', f'"{SCENARIOS}/')
    p = tmp_path / "c.toml"
    p.write_text(text)
    code, err = _cli(capsys, "compare", p, "--out", tmp_path / "o")
    assert code == 2 and "compare.signals" in err and "zz_radps" in err and "beta_rad" in err
    assert not (tmp_path / "o").exists()


def test_jsbsim_output_dir_that_is_a_file(capsys, tmp_path):
    from conftest import SCENARIOS

    f = tmp_path / "a_file"
    f.write_text("")
    code, err = _cli(capsys, "run", SCENARIOS / "jsbsim/global5000_roll_step.toml", "--set",
                     f'plant.jsbsim_output_dir="{f}"', "--out", tmp_path / "o")
    assert code == 2 and "plant.jsbsim_output_dir" in err


def test_a_write_that_fails_names_the_file(capsys, tmp_path, monkeypatch):
    """A full disk, simulated: pyarrow's writer raising OSError (ENOSPC) without a file name."""
    import errno

    import pyarrow.csv as pacsv

    def full(*a, **k):
        raise OSError(errno.ENOSPC, "No space left on device")

    class FullWriter:          # the streaming writer of 'flightmfsmc run': the disk fills at the first chunk
        def __init__(self, *a, **k):
            pass

        write_table = full

        def close(self):
            pass

    monkeypatch.setattr(pacsv, "write_csv", full)
    monkeypatch.setattr(pacsv, "CSVWriter", FullWriter)
    code, err = _cli(capsys, "run", ROLL, "--set", "run.t_final_s=0.2", "--out", tmp_path / "o", "--no-figures")
    assert code == 2 and str(tmp_path / "o" / "log.csv") in err and "No space left" in err
    # the whole-log writer of the Python API names the file too
    from flightmfsmc.runner import run_scenario

    with pytest.raises(OSError, match="log.csv"):
        run_scenario(ROLL, ["run.t_final_s=0.2"], out_dir=tmp_path / "p", figures=False)


@pytest.mark.parametrize("scenario", ["3_3_4_roll.toml", "../baselines/3_3_4_roll_lqr.toml"])
@pytest.mark.parametrize("key", ["y", "ydot"])
def test_an_empty_channel_signal_is_refused_naming_the_key(capsys, scenario, key):
    """Found by the fuzz test: ``channels.aileron.ydot=''`` reached ``input_gain('')`` (ValueError, exit 1)."""
    code, err = _cli(capsys, "run", THESIS / scenario, "--set", f'channels.aileron.{key}=""', "--no-figures",
                     "--out", "/dev/null/never")
    assert code == 2 and f"channels.aileron.{key}" in err and "a plant output" in err


def test_a_set_path_found_only_from_the_working_directory_says_so(capsys, tmp_path, monkeypatch):
    """`--set plant.aircraft=aircraft/x.toml` is taken relative to the scenario file (like the file's own paths);
    when that finds nothing but the working directory has the file, the error names both (a tutorial step once
    failed on this with no hint).  Oracle: the two files' existence, made here."""
    (tmp_path / "aircraft").mkdir()
    shutil.copy(AIRCRAFT / "thesis_lateral.toml", tmp_path / "aircraft" / "x.toml")
    monkeypatch.chdir(tmp_path)
    code, err = _cli(capsys, "run", ROLL, "--set", "plant.aircraft=aircraft/x.toml", "--out", tmp_path / "o")
    assert code == 2 and "plant.aircraft" in err and str(tmp_path / "aircraft" / "x.toml") in err
    assert "absolute path" in err
    code, err = _cli(capsys, "run", ROLL, "--set", f"plant.aircraft={tmp_path / 'aircraft' / 'x.toml'}", "--set",
                     "run.t_final_s=0.01", "--out", tmp_path / "o", "--no-figures")
    assert code == 0, err


def test_an_output_directory_that_is_a_file_or_cannot_be_made_is_exit_2(capsys, tmp_path):
    """Named as the output directory, not as the disk's size or a bare 'File exists', and refused before any work
    (nothing made).  Oracle: the paths made here (a file; a directory under a file, which no system can make)."""
    f = tmp_path / "afile"
    f.write_text("")
    code, err = _cli(capsys, "run", ROLL, "--out", f)
    assert code == 2 and "--out" in err and "an existing file" in err
    code, err = _cli(capsys, "run", ROLL, "--out", f / "sub")
    assert code == 2 and "--out" in err and f"below the file {f}" in err and "t_final_s" not in err
    assert not (f.parent / "sub").exists()


def test_a_final_time_between_two_steps_is_refused_naming_the_nearest(capsys, tmp_path):
    """t_final_s = 0.0015 at dt_s = 0.001 is 1.5 steps: it ran 2 (half-to-even rounding) and ended past its own
    t_final_s.  Oracle: the arithmetic (1.5 steps; the nearest whole step 0.002 s); 0.002 itself runs."""
    code, err = _cli(capsys, "run", ROLL, "--set", "run.t_final_s=0.0015", "--out", tmp_path / "o")
    assert code == 2 and "run.t_final_s" in err and "whole number of plant steps" in err and "1.5 steps" in err
    code, err = _cli(capsys, "run", ROLL, "--set", "run.t_final_s=0.002", "--set", "run.transient_s=0",
                     "--out", tmp_path / "o", "--no-figures")
    assert code == 0, err


def test_an_error_in_a_set_value_says_it_came_from_set(capsys, tmp_path):
    """The message names the scenario file, which does not hold the bad value: it says which --set gave it;
    an error of the file's own keys does not.  Oracle: the overrides given."""
    code, err = _cli(capsys, "run", ROLL, "--set", "run.t_final=3", "--out", tmp_path / "o")
    assert code == 2 and "key 'run.t_final'" in err and "(given by --set run.t_final=3)" in err
    code, err = _cli(capsys, "run", ROLL, "--set", "controller.aileron={lambda=-1.0}", "--out", tmp_path / "o")
    assert code == 2 and "given by --set controller.aileron=" in err
    code, err = _cli(capsys, "run", ROLL, "--set", "run.dt_s=1e-300", "--out", tmp_path / "o")
    assert code == 2 and "run.t_final_s" in err and "given by --set" not in err   # a relation: not that key
