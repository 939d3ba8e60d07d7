"""The report's verdicts, B_hat error and tables (flightmfsmc/report.py) on constructed rows.

Oracles: the rules as the README states them, written here as expected
strings for rows built by hand (a case meets its target when it completed,
its max error is at most the target and its chatter index at most 1.5; a
file expected to diverge must stop; one expected to track must complete);
the B_hat error worked out by hand on a two-row log; and the table cells
formatted by hand.
"""
import json
from pathlib import Path

import pandas as pd
import pytest

from flightmfsmc import report
from flightmfsmc.tables import fmt_cell


def _row(**kw):
    row = {"group": "case", "scenario": "3_3_4_roll.toml", "title": "t", "memory": "actuator1",
           "estimator": "off (constant B_hat)", "output": "p_radps", "status": "ok", "t_stop_s": None,
           "reason": None, "expect": "tracks", "max_error_pct": 0.5, "rms_error": 0.01, "max_abs_u": 0.3,
           "chatter_index": 1.0, "sliding_condition_pct": 99.0, "b_hat_final": 35.0, "b_true_final": 36.49,
           "target": "<= 1 %", "wall_s": 1.0, "t_final_s": 10.0, "B_err_1s_pct": None, "B_err_final_pct": None}
    row.update(kw)
    return row


@pytest.mark.parametrize("kw, target, expected", [
    ({}, 1.0, "met"),
    ({"max_error_pct": 1.0}, 1.0, "met"),                              # at the target: met (<=)
    ({"max_error_pct": 1.0000001}, 1.0, "MISS (error)"),
    ({"max_error_pct": None}, 1.0, "MISS (error)"),                    # no error measured: not met
    ({"max_error_pct": 50.0}, None, "met"),                            # no target: only the chatter counts
    ({"chatter_index": 1.5}, 1.0, "met"),
    ({"chatter_index": 1.51}, 1.0, "MISS (chatter)"),
    ({"chatter_index": None}, None, "MISS (chatter)"),
    ({"max_error_pct": 2.0, "chatter_index": 3.0}, 1.0, "MISS (error, chatter)"),
    ({"status": "stopped", "max_error_pct": 0.1}, 1.0, "MISS (stopped)"),
    ({"status": "interrupted"}, None, "MISS (stopped)"),
    ({"group": "as_printed", "expect": "diverges", "status": "stopped"}, None, "stops as expected"),
    ({"group": "as_printed", "expect": "diverges", "status": "ok"}, None, "DID NOT STOP"),
    ({"group": "ablation", "expect": "diverges", "status": "interrupted"}, None, "DID NOT STOP"),
    ({"group": "ablation", "expect": "tracks", "status": "ok", "max_error_pct": 99.0}, 1.0, "tracks"),
    ({"group": "ablation", "expect": "tracks", "status": "stopped"}, None, "STOPPED"),
    ({"group": "mimo_variant", "expect": "", "status": "stopped"}, None, ""),
])
def test_verdict_rules(kw, target, expected):
    assert report._verdict(_row(**kw), target) == expected


def test_b_matrix_error_by_hand():
    # B = [[4, -1], [0.5, 2]]; B_hat off by 0.4 on one entry at t = 1 s and by 0.1 at the end: max|B| = 4
    log = pd.DataFrame({
        "t_s": [0.0, 0.5, 1.0, 1.5],
        "B_hat_p_by_a": [1.0, 1.0, 4.0, 4.1], "B_true_p_by_a": [4.0] * 4,
        "B_hat_p_by_b": [0.0, 0.0, -1.4, -1.0], "B_true_p_by_b": [-1.0] * 4,
        "B_hat_r_by_a": [0.5] * 4, "B_true_r_by_a": [0.5] * 4,
        "B_hat_r_by_b": [2.0] * 4, "B_true_r_by_b": [2.0] * 4})
    out = report._b_matrix_error(log)
    assert out["B_err_1s_pct"] == pytest.approx(100 * 0.4 / 4.0, rel=1e-12)     # row t = 1.0
    assert out["B_err_final_pct"] == pytest.approx(100 * 0.1 / 4.0, rel=1e-9)
    # a SISO log, or one without the true matrix: nothing to report
    assert report._b_matrix_error(log[["t_s", "B_hat_p_by_a"]]) == {"B_err_1s_pct": None, "B_err_final_pct": None}
    assert report._b_matrix_error(pd.DataFrame({"t_s": [0.0]})) == {"B_err_1s_pct": None, "B_err_final_pct": None}


def test_fmt_cell_rules():
    assert [fmt_cell(v) for v in (None, True, False, "x", 0, 0.0, 1.005, 12.345, 0.004, -0.004, 12345.6, 1e4)] == \
        ["-", "yes", "no", "x", "0.00", "0.00", "1.00", "12.35", "0.004", "-0.004", "1.23e+04", "1e+04"]
    # below the last decimal: two significant digits; at or above it: fixed decimals
    assert fmt_cell(0.0012345, 3) == "0.001" and fmt_cell(0.0012345, 4) == "0.0012"
    assert fmt_cell(0.00012345, 3) == "0.00012"
    assert fmt_cell(0.5, 3) == "0.500"
    # negative numbers by their magnitude, as their positive twins (a reversed b_hat -2.827 is not -2.8)
    assert [fmt_cell(v) for v in (-12.345, -12345.6, -2.827, -0.00012345)] == ["-12.35", "-1.23e+04", "-2.83",
                                                                               "-0.00012"]


def test_a_file_with_one_marker_only_is_refused_before_any_run(tmp_path):
    """check_block needs both markers (a README with only the begin marker failed after the whole report ran)."""
    from flightmfsmc.tables import check_block

    p = tmp_path / "README.md"
    for text in ("<!-- report:begin -->\n", "<!-- report:end -->\n", "nothing\n"):
        p.write_text(text)
        with pytest.raises(ValueError, match="expected the markers"):
            check_block(p, "report")
    p.write_text("a\n<!-- report:begin -->\nold\n<!-- report:end -->\nb\n")
    assert check_block(p, "report") == p.read_text()


def _rows():
    return [
        _row(max_error_pct=0.123456, rms_error=0.000123, chatter_index=1.0, verdict="met"),
        _row(output="r_radps", max_error_pct=None, sliding_condition_pct=None, b_hat_final=None,
             verdict="MISS (error)"),
        _row(group="mimo_variant", scenario="3_3_6_roll_online_B.toml", estimator="online RLS",
             B_err_1s_pct=1.5, B_err_final_pct=0.25, verdict=""),
        _row(group="as_printed", scenario="3_3_4_roll_as_printed.toml", memory="command2", status="stopped",
             t_stop_s=0.035, expect="diverges", max_error_pct=1234.5, chatter_index=2.0,
             verdict="stops as expected"),
        _row(group="as_printed", scenario="3_3_4_roll_as_printed.toml", memory="command2", output="r_radps",
             status="stopped", t_stop_s=0.035, expect="diverges", max_error_pct=None, chatter_index=3.25,
             verdict="stops as expected"),
    ]


def test_markdown_tables_by_hand():
    md = report.markdown(_rows())
    lines = md.splitlines()
    assert ("| 3_3_4_roll.toml | actuator1 | off (constant B_hat) | p_radps | ok | 0.123 | 0.0001 | 0.30 | 1.000 "
            "| 99.0 | 35.000 / 36.490 | <= 1 %, chatter <= 1.5 | met |") in lines
    assert ("| 3_3_4_roll.toml | actuator1 | off (constant B_hat) | r_radps | ok | - | 0.0100 | 0.30 | 1.000 "
            "| - | - / 36.490 | <= 1 %, chatter <= 1.5 | MISS (error) |") in lines
    assert "| 3_3_6_roll_online_B.toml | online RLS | p_radps | ok | 0.500 | 0.0100 | 1.000 | 1.50 | 0.25 |" in lines
    # the as-printed table: one line per scenario, the outputs' errors and chatter joined in row order
    assert ("| 3_3_4_roll_as_printed.toml | command2 | off (constant B_hat) | stopped | 0.035 | 1234.500, - "
            "| 2.000, 3.250 | diverges | stops as expected |") in lines
    assert sum(line.startswith("| 3_3_4_roll_as_printed.toml") for line in lines) == 1
    # every section is there, in order, and the ablation table is empty but present
    heads = [line for line in lines if line.startswith("## ")]
    assert heads == ["## Thesis cases (default scenarios) and the JSBSim aircraft",
                     "## MIMO law beyond the thesis's setting: real signs, online B_hat, per-channel beta",
                     "## The thesis's exact settings (`*_as_printed`)",
                     "## Memory-term readings on the 3.3.4 roll step"]
    assert lines[-1] == "|---|---|---|---|---|---|---|---|---|"
    # no case row leaks into the other tables
    assert sum("| 3_3_4_roll.toml |" in line for line in lines) == 2


def test_write_report_files_and_readme_block(tmp_path):
    readme = tmp_path / "README.md"
    readme.write_text("intro\n<!-- report:begin -->\nold\n<!-- report:end -->\ntail\n")
    rows = _rows()
    md = report.write_report(rows, tmp_path / "out", readme=readme, comparisons=[("c.toml", "### T\n\n| a |\n")])
    assert (tmp_path / "out" / "report.md").read_text() == md
    assert md.startswith(report.markdown(rows))
    assert md.endswith("\n## Comparisons (`flightmfsmc compare scenarios/compare/<file>`)\n\n`c.toml`\n\n### T\n\n| a |\n")
    assert json.loads((tmp_path / "out" / "report.json").read_text()) == rows
    csv = (tmp_path / "out" / "report.csv").read_text().splitlines()
    assert csv[0].split(",") == list(rows[0]) and len(csv) == len(rows) + 1
    doc = readme.read_text()
    assert doc.startswith(f"intro\n<!-- report:begin -->\n<!-- generated by `flightmfsmc report --readme {readme}`")
    assert "old" not in doc and doc.endswith(md + "\n<!-- report:end -->\ntail\n")


def test_logs_are_dropped_unless_kept_and_their_size_is_counted(tmp_path):
    """Oracle: the bytes written here, and the files left on disk."""
    from flightmfsmc.report import _eta, drop_logs, logs_size

    for d, n in (("a", 100), ("b/c", 250)):
        (tmp_path / d).mkdir(parents=True)
        (tmp_path / d / "log.csv").write_bytes(b"x" * n)
        (tmp_path / d / "summary.json").write_text("{}")
    (tmp_path / "b" / "log.parquet").write_bytes(b"y" * 50)
    assert logs_size(tmp_path) == 400
    assert drop_logs(tmp_path) == 400 and logs_size(tmp_path) == 0
    assert sorted(p.name for p in tmp_path.rglob("*") if p.is_file()) == ["summary.json", "summary.json"]
    import time

    s = _eta(1, 4, time.perf_counter() - 10.0)          # 10 s for the first of 4: about 30 s left
    assert s.startswith("[1/4, 10 s, about 30 s left]")


def test_run_report_rows_take_each_output_its_own_target_and_numbers(monkeypatch, tmp_path):
    """run_report on two cases with the runs replaced by summaries built by hand: the zero-tuning roll case's per
    output targets (p 1.02 %, r 0.70 %) judge each output against its own (p 0.9 % met, r 0.9 % a miss), the
    rows carry the summary's own error figures, and a SISO pair with the thesis estimator on one channel only
    reads "mixed".  Oracle: the targets as the report's table states them, the constructed numbers."""
    import types

    from flightmfsmc import scenario as scn

    thesis = Path(report.__file__).resolve().parent.parent / "scenarios" / "thesis"
    mixed_cfg = {"meta": {"title": "mixed", "expect": "tracks"},
                 "controller": {"type": "mfsmc_siso", "aileron": {"memory": "actuator1", "estimator": {"enabled": True}},
                                "rudder": {"memory": "actuator1", "estimator": {"enabled": False}}},
                 "channels": {"aileron": {"y": "p_radps"}, "rudder": {"y": "r_radps"}}}

    def fake(path, out_dir=None, figures=False):
        cfg = mixed_cfg if path.name == "3_3_4_roll.toml" else scn.load(path)[0]
        setup = types.SimpleNamespace(config=cfg, channels=[types.SimpleNamespace(name=n) for n in cfg["channels"]])
        chans = {cfg["channels"][name]["y"]: {"max_error_pct": 0.9, "rms_error": 0.01 * (j + 1), "max_abs_u": 3.0 + j,
                                              "chatter_index": 1.1, "sliding_condition_pct": 50.0, "b_hat_final": 2.0,
                                              "b_true_final": 2.1}
                 for j, name in enumerate(cfg["channels"])}
        summary = {"status": "ok", "reason": None, "t_stop_s": 10.0, "t_final_s": 10.0, "channels": chans}
        return types.SimpleNamespace(summary=summary, setup=setup, log=pd.DataFrame({"t_s": [0.0, 1.0]}), wall_s=0.1)

    monkeypatch.setattr(report, "run_scenario", fake)
    monkeypatch.setattr(report, "CASES", [c for c in report.CASES if c[0] == "ablation/3_3_4_roll_zero_tuning.toml"]
                        + [("3_3_4_roll.toml", 1.0, "<= 1 %")])
    for name in ("MIMO_VARIANTS", "AS_PRINTED", "ABLATION"):
        monkeypatch.setattr(report, name, [])
    rows = report.run_report(tmp_path, scenarios_dir=thesis, progress=lambda *_: None)
    zt = {r["output"]: r for r in rows if r["scenario"].endswith("zero_tuning.toml")}
    assert zt["p_radps"]["verdict"] == "met" and zt["r_radps"]["verdict"] == "MISS (error)"
    assert (zt["p_radps"]["max_error_pct"], zt["r_radps"]["rms_error"], zt["r_radps"]["max_abs_u"]) == (0.9, 0.02, 4.0)
    assert zt["p_radps"]["estimator"] == "zero tuning (online RLS from B = 0)"
    mixed = [r for r in rows if r["scenario"] == "3_3_4_roll.toml"]
    assert len(mixed) == 2 and all(r["estimator"] == "mixed" and r["verdict"] == "met" for r in mixed)
