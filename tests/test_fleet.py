"""The fleet on three aircraft (short manoeuvres): rows, reasons, the adoptable aircraft files, resume.

Oracles: what each model is (a balloon is left out, two aircraft trim), JSBSim re-trimming the
aircraft file the fleet wrote, and the table's own row count before and after a resume.
"""
import os

import pandas as pd
import pytest

from flightmfsmc.cli import main
from flightmfsmc.fleet import COLUMNS, CONTROLLERS, summarize_fleet
from flightmfsmc.plants.jsbsim_plant import load_aircraft, new_trimmed_fdm

AIRCRAFT = ["c172p", "global5000", "weather-balloon"]


@pytest.fixture(scope="module")
def fleet(tmp_path_factory):
    base = tmp_path_factory.mktemp("fleet")
    here = os.getcwd()
    os.chdir(base)     # a relative --out, as a user types it: the aircraft files must still be found
    try:
        code = main(["fleet", "--aircraft", ",".join(AIRCRAFT), "--out", "out", "--workers", "2",
                     "--set", "run.t_final_s=3.5"])
    finally:
        os.chdir(here)
    out = base / "out"
    return code, out, pd.read_csv(out / "fleet.csv")


def test_rows_per_aircraft_scenario_and_controller(fleet):
    code, out, t = fleet
    assert code == 0
    assert list(t.columns) == COLUMNS
    flown = t[t["trimmed"] == True]          # noqa: E712
    assert sorted(set(flown["aircraft"])) == ["c172p", "global5000"]
    assert len(flown) == 2 * 3 * len(CONTROLLERS)            # 3 scenarios of scenarios/any, 4 controllers
    assert set(flown["scenario"]) == {"roll_step", "roll_doublet", "yaw_step"}
    assert set(flown["model_based"]) == {True, False}
    assert (flown["status"] == "ok").all(), flown[flown["status"] != "ok"][["aircraft", "controller", "warnings"]]
    balloon = t[t["aircraft"] == "weather-balloon"]
    assert len(balloon) == 1 and not balloon["trimmed"].iloc[0] and "lighter-than-air" in balloon["reason"].iloc[0]
    for f in ("fleet.md", "fleet.png"):
        assert (out / f).is_file()


def test_the_written_aircraft_file_trims_again(fleet, tmp_path):
    _, out, _ = fleet
    ac = load_aircraft(out / "aircraft" / "c172p.toml")
    fdm = new_trimmed_fdm(ac, 0.01, tmp_path)
    assert abs(fdm["position/h-sl-meters"] - ac["trim"]["altitude_m"]) < 5.0


def test_zero_tuning_identifies_on_every_flown_aircraft(fleet):
    _, _, t = fleet
    zt = t[(t["trimmed"] == True) & t["controller"].isin(["mfsmc_siso", "mfsmc_mimo"])]   # noqa: E712
    assert (zt["b_p_identified"] > 0).all() and zt["b_r_identified"].notna().all()
    s = summarize_fleet(t)
    assert s["trimmed"] == 2 and s["aircraft"] == 3


def test_resume_keeps_the_table(fleet, capsys):
    _, out, t = fleet
    assert main(["fleet", "--aircraft", ",".join(AIRCRAFT), "--out", str(out), "--resume"]) == 0
    assert pd.read_csv(out / "fleet.csv").equals(t)


def test_unknown_aircraft_is_exit_2(tmp_path, capsys):
    assert main(["fleet", "--aircraft", "no_such", "--out", str(tmp_path)]) == 2
    assert "--aircraft" in capsys.readouterr().err


def test_an_override_no_run_accepts_is_exit_2_before_any_run(tmp_path, capsys):
    """A mistyped key in --set is refused as `flightmfsmc run` refuses it (it once flew all 12 runs as errors and
    exited 0).  Oracle: the scenario schema (run has t_final_s, not t_final); nothing was flown (no table)."""
    assert main(["fleet", "--aircraft", "c172p", "--out", str(tmp_path), "--set", "run.t_final=3"]) == 2
    err = capsys.readouterr().err
    assert "key 'run.t_final'" in err and "t_final_s" in err
    assert not (tmp_path / "fleet.csv").exists()


def test_readme_block_counts_what_was_not_flown(fleet):
    """The README block's tallies equal the table's own: the balloon is left out, both aircraft flown."""
    from flightmfsmc.fleet import fleet_summary_markdown

    _, _, t = fleet
    md = fleet_summary_markdown(t)
    assert "Not flown: 1 models left out" in md and "and 0 that trimmed at none" in md
    rows = [ln for ln in md.splitlines() if ln.startswith(("| c172p |", "| global5000 |"))]
    assert len(rows) == 2


def test_a_dead_worker_is_counted_apart_and_flown_again_on_resume():
    """Constructed table: a row whose worker died is neither 'left out' nor 'trimmed at none'."""
    from flightmfsmc.fleet import WORKER_DIED, fleet_summary_markdown

    rows = [{**dict.fromkeys(COLUMNS), "aircraft": "a", "trimmed": False, "reason": "left out: a balloon"},
            {**dict.fromkeys(COLUMNS), "aircraft": "b", "trimmed": False, "reason": "no derived condition trims: x"},
            {**dict.fromkeys(COLUMNS), "aircraft": "c", "trimmed": False, "status": "died",
             "reason": f"{WORKER_DIED} while flying this aircraft (signal 9)"}]
    md = fleet_summary_markdown(pd.DataFrame(rows, columns=COLUMNS))
    assert "1 models left out" in md and "1 that trimmed at none of their derived conditions: b " in md
    assert "The worker process died on 1: c" in md


def test_resume_flies_again_an_aircraft_whose_worker_died(tmp_path):
    from flightmfsmc.fleet import WORKER_DIED

    out = tmp_path / "f"
    out.mkdir()
    row = {**dict.fromkeys(COLUMNS), "aircraft": "c172p", "trimmed": False, "status": "died",
           "reason": f"{WORKER_DIED} while flying this aircraft (signal 9)"}
    pd.DataFrame([row], columns=COLUMNS).to_csv(out / "fleet.csv", index=False)
    assert main(["fleet", "--aircraft", "c172p", "--out", str(out), "--resume", "--controllers", "mfsmc_siso",
                 "--workers", "1", "--set", "run.t_final_s=2.0"]) == 0
    t = pd.read_csv(out / "fleet.csv")
    assert len(t) == 3 and (t["trimmed"] == True).all() and (t["status"] != "died").all()   # noqa: E712


def test_the_pass_rule_of_the_headline_counts_each_criterion():
    """The README's pass counts: an aircraft passes roll_step when the run completed, p error <= 5 %, chatter
    <= 1.5 and the verdict is clean.  Oracle: a table built by hand in which aircraft a meets every rule and b-e
    each break exactly one (chatter 3.0, stopped, warnings, p error 6 %); f passes but only on roll_doublet
    (another scenario); g did not trim (not counted as flown).  So 5 flown, 1 pass, 20 %."""
    base = {"trimmed": True, "scenario": "roll_step", "controller": "mfsmc_siso", "status": "ok",
            "p_max_error_pct": 1.0, "chatter_max": 1.1, "verdict": "clean"}
    rows = [dict(base, aircraft="a"), dict(base, aircraft="b", chatter_max=3.0),
            dict(base, aircraft="c", status="stopped"), dict(base, aircraft="d", verdict="warnings"),
            dict(base, aircraft="e", p_max_error_pct=6.0), dict(base, aircraft="f", scenario="roll_doublet"),
            dict(base, aircraft="g", trimmed=False)]
    s = summarize_fleet(pd.DataFrame(rows))
    assert s["aircraft"] == 7 and s["trimmed"] == 6
    c = s["controllers"]["mfsmc_siso"]
    assert (c["flown"], c["pass"], c["pass_pct"], c["failing"]) == (5, 1, 20.0, ["b", "c", "d", "e"])
    # at the thresholds themselves a run still passes (<=)
    s = summarize_fleet(pd.DataFrame([dict(base, aircraft="h", p_max_error_pct=5.0, chatter_max=1.5)]))
    assert s["controllers"]["mfsmc_siso"]["pass"] == 1


@pytest.mark.parametrize("law", ["siso", "mimo"])
def test_a_fleet_row_takes_the_worst_channel_and_the_identified_diagonal(monkeypatch, tmp_path, law):
    """A row's chatter is the larger channel's (after the transient), its limit time the largest position or rate
    share of any input, and the identified effectiveness b_p (aileron on p) and b_r (rudder on r): the SISO
    laws' per channel, the MIMO law's diagonal.  Oracle: a summary built by hand, given to the row code in place
    of a run (each number distinct, so a swap or a min shows)."""
    import types

    from flightmfsmc import fleet, runner

    chans = {"p_radps": {"max_error_pct": 1.5, "chatter_index_after_transient": 1.2,
                         "position_limited_pct_whole_run": 1.0, "rate_limited_pct_whole_run": 7.0},
             "r_radps": {"max_error_pct": 0.5, "chatter_index_after_transient": 3.0,
                         "position_limited_pct_whole_run": 2.0, "rate_limited_pct_whole_run": None}}
    zt = ({"channels": {"aileron": {"b_identified": 36.5}, "rudder": {"b_identified": 2.83}}} if law == "siso" else
          {"B_identified": [[36.5, -8.1], [0.49, 2.83]]})
    summary = {"status": "ok", "channels": chans, "beta_max_deg": 0.4, "verdict": "warnings", "warnings": ["w1", "w2"],
               "zero_tuning": zt}
    log = pd.DataFrame({"t_s": [0.0, 0.01], "p_radps": [0.0, 0.1], "p_radps_ref": [0.0, 0.1]})
    monkeypatch.setattr(runner, "run_scenario", lambda *a, **k: types.SimpleNamespace(summary=summary, log=log,
                                                                                       wall_s=0.25))
    row, _ = fleet._run_row({"run": {}}, tmp_path / "s.toml", "x.toml", "mfsmc_siso", [])
    assert (row["chatter_max"], row["limit_time_pct"], row["b_p_identified"], row["b_r_identified"]) == \
        (3.0, 7.0, 36.5, 2.83)
    assert (row["p_max_error_pct"], row["r_max_error_pct"], row["beta_max_deg"], row["warnings"]) == \
        (1.5, 0.5, 0.4, "w1; w2")


def test_the_grid_figure_shows_a_time_axis_under_every_column(tmp_path, monkeypatch):
    """Eight aircraft on a grid of 6 columns: the second row has two panels, so columns 3-6 end on the first row,
    whose panels must carry the time labels (sharex hides them above the bottom row).  Oracle: the grid's
    arithmetic (8 = 6 + 2) and matplotlib's own tick parameters at savefig."""
    import json

    import matplotlib.figure

    from flightmfsmc import fleet

    (tmp_path / "traces").mkdir()
    rows = []
    for i in range(8):
        (tmp_path / "traces" / f"a{i}.json").write_text(json.dumps({"t_s": [0.0, 1.0], "p_radps": [0.0, 0.1],
                                                                     "p_radps_ref": [0.0, 0.1]}))
        rows.append({"aircraft": f"a{i}", "scenario": "roll_step", "controller": "mfsmc_siso", "p_max_error_pct": 1.0})
    shown = {}
    real = matplotlib.figure.Figure.savefig

    def record(self, path, *a, **k):
        for ax in self.axes:
            if ax.get_visible():
                shown[ax.get_title().split()[0]] = ax.xaxis.get_tick_params(which="major").get("labelbottom", True)
        return real(self, path, *a, **k)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", record)
    fleet._figure_grid(pd.DataFrame(rows), tmp_path)
    assert [k for k, v in sorted(shown.items()) if v] == ["a2", "a3", "a4", "a5", "a6", "a7"]
