"""The verdict rules on constructed summaries: each warning when its rule is broken, and its absence.

The oracle is the rule set as documented (chatter 1.5, 5 % of the run at a limit, 5 deg of sideslip
on a coordinated manoeuvre, the scenario's target), applied to numbers chosen on either side.
"""
import copy

import pytest

from flightmfsmc.verdict import notes, verdict

CFG = {"run": {"target_max_error_pct": 5.0, "transient_s": 1.0, "t_final_s": 8.0},
       "channels": {"aileron": {"command": {"coordination": "none"}},
                    "rudder": {"command": {"coordination": "turn"}}}}


def _summary(**over):
    ch = {"input": "da_nd", "max_error_pct": 1.0, "chatter_index": 1.1, "chatter_index_after_transient": 1.1,
          "position_limited_pct_whole_run": 0.0, "rate_limited_pct_whole_run": None}
    ch.update(over)
    return {"status": "ok", "reason": None, "beta_max_deg": 1.0,
            "channels": {"p_radps": ch, "r_radps": dict(ch, input="dr_nd")}}


def test_clean_run():
    assert verdict(_summary(), CFG) == ("clean", [])


@pytest.mark.parametrize("over,needle", [
    ({"chatter_index_after_transient": 1.51}, "chatters"),
    ({"position_limited_pct_whole_run": 5.1}, "position limit"),
    ({"rate_limited_pct_whole_run": 12.0}, "rate limit"),
    ({"max_error_pct": 5.01}, "above the target 5 %"),
])
def test_each_rule_warns(over, needle):
    v, w = verdict(_summary(**over), CFG)
    assert v == "warnings"
    assert len(w) == 2 and all(needle in x for x in w)      # both channels broke it


@pytest.mark.parametrize("over", [{"chatter_index_after_transient": 1.5}, {"position_limited_pct_whole_run": 5.0},
                                  {"max_error_pct": 5.0}])
def test_at_the_threshold_is_still_clean(over):
    assert verdict(_summary(**over), CFG)[0] == "clean"


def test_sideslip_at_the_threshold_is_still_clean():
    s = _summary()
    s["beta_max_deg"] = 5.0
    assert verdict(s, CFG)[0] == "clean"


def test_transient_chatter_is_not_judged_when_the_later_index_exists():
    assert verdict(_summary(chatter_index=3.0, chatter_index_after_transient=1.2), CFG)[0] == "clean"
    assert verdict(_summary(chatter_index=3.0, chatter_index_after_transient=None), CFG)[0] == "warnings"
    # and each sentence says which index it judged (the whole run's, when nothing came after the window)
    w = verdict(_summary(chatter_index=3.0, chatter_index_after_transient=None), CFG)[1][0]   # (both channels)
    assert "3.00" in w and "over the whole run" in w and "after the transient window" not in w
    w = verdict(_summary(chatter_index=1.0, chatter_index_after_transient=1.7), CFG)[1][0]
    assert "1.70" in w and "after the transient window" in w


def test_sideslip_only_on_coordinated_manoeuvres():
    s = _summary()
    s["beta_max_deg"] = 6.0
    v, w = verdict(s, CFG)
    assert v == "warnings" and "sideslip reached 6.0 deg" in w[0]
    flat = copy.deepcopy(CFG)
    flat["channels"]["rudder"]["command"]["coordination"] = "none"
    assert verdict(s, flat) == ("clean", [])
    # not judged there, but named: the sideslip the uncoordinated command asks for
    assert notes(s, CFG) == []
    (n,) = notes(s, flat)
    assert "sideslip reached 6.0 deg" in n and "uncoordinated" in n
    s["beta_max_deg"] = 5.0
    assert notes(s, flat) == []


def test_a_radian_command_beyond_any_travel_with_no_limit_is_noted():
    """Oracle: 90 deg (pi/2 rad) as the travel no surface exceeds; a command in other units (nd), or one with a
    position limit (which the limit rules judge), is not noted."""
    cfg = copy.deepcopy(CFG)
    s = _summary(max_abs_u=2.0, input="da_rad")      # the r channel's input stays dr_nd
    (n,) = notes(s, cfg)
    assert "da_rad_cmd reached 2 rad (115 deg) with no position limit" in n
    assert notes(_summary(max_abs_u=1.5, input="da_rad"), cfg) == []
    assert notes(_summary(max_abs_u=2.0, input="da_nd"), cfg) == []
    cfg["actuator"] = {"position_limit": 0.4}
    assert notes(s, cfg) == []
    cfg["actuator"] = {"position_limit": float("inf"), "per_input": {"da_rad": {"position_limit": 0.4}}}
    assert notes(s, cfg) == []


def test_no_target_no_error_warning_and_a_stopped_run_warns():
    cfg = copy.deepcopy(CFG)
    cfg["run"]["target_max_error_pct"] = 0.0
    assert verdict(_summary(max_error_pct=80.0), cfg)[0] == "clean"
    s = _summary()
    s["status"], s["reason"] = "stopped", "p_radps = inf is not finite at t = 1.0000 s"
    v, w = verdict(s, cfg)
    assert v == "warnings" and "did not complete" in w[0] and "t = 1.0000 s" in w[0]


def test_verdict_reaches_the_summary_and_the_cli(capsys, tmp_path):
    from conftest import THESIS
    from flightmfsmc.cli import main

    # the 3.3.4 roll step with the aileron position limited to 1 rad: at the limit for most of the run
    code = main(["run", str(THESIS / "3_3_4_roll.toml"), "--set", "actuator.position_limit=1.0", "--set",
                 "run.t_final_s=2", "--no-figures", "--out", str(tmp_path / "r")])
    out = capsys.readouterr().out
    assert code == 0
    assert "verdict: warnings" in out and "da_rad is at its position limit" in out


def test_a_window_as_long_as_the_run_and_a_fault_after_its_end_are_named():
    """Both are legal (a shortened run of a longer scenario) but nothing was measured / the fault never acted."""
    cfg = copy.deepcopy(CFG)
    assert verdict(_summary(), cfg)[0] == "clean"
    cfg["run"]["transient_s"] = 8.0                       # equal to t_final_s: no sample after it
    v, w = verdict(_summary(), cfg)
    assert v == "warnings" and any("nothing was measured" in x for x in w)
    cfg = copy.deepcopy(CFG)
    cfg["faults"] = [{"type": "stuck", "t_s": 8.0}, {"type": "reversed", "t_s": 8.5}]   # at the end acts, after not
    v, w = verdict(_summary(), cfg)
    assert w == ["faults.1 (reversed) starts at t = 8.5 s, after the end of the run (8 s): it never acted"]


def test_swapped_mfsmc_bounds_are_named():
    """beta(0) = sqrt(b_upp0 / b_low0) < 1 when the bounds are swapped (the 3.3.3 appendix): legal, named."""
    cfg = copy.deepcopy(CFG)
    cfg["controller"] = {"type": "mfsmc_siso", "u": {"b_upp0": 0.1, "b_low0": 1.0}, "v": {"b_upp0": 2.0, "b_low0": 1.0}}
    v, w = verdict(_summary(), cfg)
    assert w == ["controller.u: b_low0 = 1 exceeds b_upp0 = 0.1 (beta(0) = 0.316 < 1: the bounds are swapped)"]
    cfg["controller"] = {"type": "mfsmc_mimo", "B_upp": [[2.0, 0.1], [0.1, 2.0]], "B_low": [[1.0, 0.2], [0.1, 1.0]]}
    assert any("[0][1]: 0.2 against 0.1" in x for x in verdict(_summary(), cfg)[1])
    cfg["controller"]["B_low"] = [[1.0, 0.05], [0.1, 1.0]]
    assert verdict(_summary(), cfg)[0] == "clean"
    # negative bounds (a reversed surface) are judged by magnitude: beta(0) = sqrt(|upp| / |low|)
    cfg["controller"] = {"type": "mfsmc_siso", "u": {"b_upp0": -3.0, "b_low0": -2.0}}
    assert verdict(_summary(), cfg)[0] == "clean"
    cfg["controller"] = {"type": "mfsmc_siso", "u": {"b_upp0": -2.0, "b_low0": -3.0}}
    assert verdict(_summary(), cfg)[1] == ["controller.u: b_low0 = -3 exceeds b_upp0 = -2 (beta(0) = 0.816 < 1: "
                                           "the bounds are swapped)"]
    cfg["controller"] = {"type": "mfsmc_mimo", "B_upp": [[2.0, -9.7], [0.1, 2.0]], "B_low": [[1.0, -6.5], [0.1, 1.0]]}
    assert verdict(_summary(), cfg)[0] == "clean"
    cfg["controller"]["B_low"] = [[1.0, -12.0], [0.1, 1.0]]
    assert any("[0][1]: -12 against -9.7" in x for x in verdict(_summary(), cfg)[1])


def test_the_default_thesis_run_carries_its_notes_and_stays_clean(capsys, tmp_path):
    """The thesis 3.3.4 roll step, 2 s: r held at 0 through a 20 rad/s roll (uncoordinated) on a model without
    surface limits.  Its summary notes the sideslip at its own beta_max_deg and both commands past 90 deg, and
    the command line prints them under a clean verdict.  Oracle: the summary's own numbers."""
    from conftest import THESIS
    from flightmfsmc.cli import main
    from flightmfsmc.runner import run_scenario

    s = run_scenario(THESIS / "3_3_4_roll.toml", ["run.t_final_s=2"]).summary
    assert s["verdict"] == "clean" and s["beta_max_deg"] > 5.0
    assert s["notes"][0].startswith(f"sideslip reached {s['beta_max_deg']:.1f} deg")
    assert [n.split("_cmd")[0] for n in s["notes"][1:]] == ["da_rad", "dr_rad"]
    assert main(["run", str(THESIS / "3_3_4_roll.toml"), "--set", "run.t_final_s=2", "--no-figures", "--out",
                 str(tmp_path / "r")]) == 0
    assert capsys.readouterr().out.count("\n  note: ") == 3


def test_the_command_line_prints_the_chatter_index_the_verdict_judges(capsys, tmp_path):
    """3.3.3: whole run 1.506 (a miss of the thesis's 1.5), after the transient 1.003 (clean): both printed, so
    the console and the verdict agree.  Oracle: summary.json's own two indices."""
    import json

    from conftest import THESIS
    from flightmfsmc.cli import main

    assert main(["run", str(THESIS / "3_3_3.toml"), "--no-figures", "--out", str(tmp_path / "r")]) == 0
    out = capsys.readouterr().out
    m = json.loads((tmp_path / "r" / "summary.json").read_text())["channels"]["x_ndps"]
    assert f"chatter {round(m['chatter_index'], 3)} ({round(m['chatter_index_after_transient'], 3)} after the " \
           "transient)" in out
    assert m["chatter_index"] > 1.5 > m["chatter_index_after_transient"] and "verdict: clean" in out
