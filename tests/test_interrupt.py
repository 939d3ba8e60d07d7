"""Ctrl-C and SIGTERM stop a run cleanly: log and summary up to that step, status "interrupted", exit 130.

Oracle: the process's own exit code and files, and the invariant that the log ends at the
interrupted time (one row per plant step up to t_stop_s).
"""
import json
import os
import signal
import subprocess
import sys
import time

import pandas as pd
import pytest

from conftest import SCENARIOS, THESIS

GYRO_NOISE = SCENARIOS / "robustness" / "thesis_roll_gyro_noise.toml"
# the per-step loop asked for (a scenario with sensors flies compiled otherwise): minutes for 400 s
PER_STEP = 'run.engine="python"'


@pytest.fixture(autouse=True)
def _ctrl_c_handled():
    """These tests are about a process whose Ctrl-C is handled: a pytest started as a background job of a
    non-interactive shell inherits SIGINT ignored, where deferred_interrupts does nothing by design (a
    sweep's worker) and the signals these tests send would be lost or end the session."""
    before = signal.getsignal(signal.SIGINT)
    if before is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, before)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_stops_the_run_and_keeps_its_log(tmp_path, sig):
    out = tmp_path / "r"
    # on the per-step loop (minutes for 400 s): the signal lands in the loop
    p = subprocess.Popen([sys.executable, "-m", "flightmfsmc", "run", str(GYRO_NOISE), "--set", PER_STEP, "--set",
                          "run.t_final_s=400", "--set", "run.max_abs_output=1e12",
                          "--set", "run.max_abs_command=1e12", "--no-figures", "--out", str(out)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         env=dict(os.environ, PYTHONUNBUFFERED="1"))
    # the log streams to disk a chunk at a time: once its first rows are there, the loop runs (on a
    # loaded machine the imports and the build alone can take longer than any fixed sleep); the
    # signal is taken at the next multiple of 1024 steps
    log_file = out / "log.csv"
    deadline = time.monotonic() + 120.0
    while not (log_file.is_file() and log_file.stat().st_size > 10_000) and p.poll() is None \
            and time.monotonic() < deadline:
        time.sleep(0.05)
    assert p.poll() is None, "the run ended before its log reached disk"
    p.send_signal(sig)
    stdout, stderr = p.communicate(timeout=120)
    assert p.returncode == 130, (stdout, stderr)
    assert "Traceback" not in stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "interrupted" and "interrupted" in s["reason"]
    assert 0.0 < s["t_stop_s"] < 400.0 and s["verdict"] == "warnings"
    log = pd.read_csv(out / "log.csv", usecols=["t_s"])
    # every logged row is complete: the step the interrupt cut short left no row (controller) or kept
    # its own (plant), so the log ends at t_stop or one step before it, with no gap
    dt = 0.001
    assert s["t_stop_s"] - dt - 1e-9 <= log["t_s"].iloc[-1] <= s["t_stop_s"] + 1e-9
    assert len(log) == round(log["t_s"].iloc[-1] / dt) + 1
    assert "status: interrupted" in stdout


def test_a_signal_while_building_stops_the_run_at_its_first_step(tmp_path):
    """In-process: a SIGINT that arrives before the loop is held back, taken at step 0, the run written,
    and then raised, so that a caller running one scenario after another stops after this one.

    Oracle: the files on disk (status, an empty log with its header) and which runs exist.
    """
    from flightmfsmc.runner import run_scenario

    from flightmfsmc.interrupts import deferred_interrupts

    with pytest.raises(KeyboardInterrupt):
        with deferred_interrupts():
            for i in range(3):
                if i == 0:
                    os.kill(os.getpid(), signal.SIGINT)   # recorded, not raised: taken at step 0 of run 0
                out = run_scenario(THESIS / "3_3_4_roll.toml", ["run.t_final_s=0.5"], out_dir=tmp_path / f"r{i}")
                if out.summary["status"] == "interrupted":
                    break
    assert out.summary["status"] == "interrupted" and out.summary["t_stop_s"] == 0.0 and len(out.log) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r0"]
    assert json.loads((tmp_path / "r0" / "summary.json").read_text())["status"] == "interrupted"
    assert list(pd.read_csv(tmp_path / "r0" / "log.csv").columns) == list(out.log.columns)


def test_a_loop_of_runs_stops_after_the_interrupted_one(tmp_path):
    """Without an outer block (report, compare, fleet's local backend call run_scenario in a loop): the run
    the signal cut short is written and the KeyboardInterrupt ends the loop there."""
    import threading

    from flightmfsmc.runner import run_scenario

    done = []
    timer = threading.Timer(1.0, lambda: os.kill(os.getpid(), signal.SIGINT))
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            for i in range(3):
                out = run_scenario(GYRO_NOISE, ["run.t_final_s=200", "run.max_abs_command=1e12", PER_STEP],
                                   out_dir=tmp_path / f"r{i}", figures=False)
                done.append(out.summary["status"])
    finally:
        timer.cancel()
    assert done == []          # the first run raised after writing itself
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r0"]
    s = json.loads((tmp_path / "r0" / "summary.json").read_text())
    assert s["status"] == "interrupted" and 0.0 <= s["t_stop_s"] < 200.0


def test_a_process_that_ignores_ctrl_c_keeps_its_handlers():
    """A sweep's worker ignores SIGINT and is stopped by SIGTERM: the deferral must not take SIGTERM over."""
    from flightmfsmc.interrupts import deferred_interrupts

    old_int = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        term = signal.getsignal(signal.SIGTERM)
        with deferred_interrupts():
            assert signal.getsignal(signal.SIGTERM) is term and signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGINT, old_int)


def test_a_signal_the_loop_did_not_take_is_raised_when_the_block_ends():
    """A SIGTERM inside a deferred block that no loop polls comes out as KeyboardInterrupt at its end,
    and the handlers in force before the block are back afterwards."""
    from flightmfsmc.interrupts import deferred_interrupts

    before = signal.getsignal(signal.SIGTERM)
    reached = []
    with pytest.raises(KeyboardInterrupt):
        with deferred_interrupts():
            with deferred_interrupts():           # re-entrant: only the outer block raises
                os.kill(os.getpid(), signal.SIGTERM)
            reached.append("inner block ended without raising")
    assert reached and signal.getsignal(signal.SIGTERM) is before


@pytest.mark.parametrize("scenario", [THESIS / "3_3_4_roll.toml", GYRO_NOISE])
def test_the_compiled_and_the_per_step_loop_take_an_interrupt_alike(tmp_path, monkeypatch, scenario):
    """An interrupt seen at the second poll: the compiled loop (3.3.4 roll) polls between chunks of the
    log, the per-step loop (asked for, on the gyro-noise case) every 1024 steps; both end "interrupted" with a log whose rows are
    complete and end one step before t_stop_s (oracle: the row count and the times themselves)."""
    from flightmfsmc import runner, simulation
    from flightmfsmc.runner import run_scenario

    calls = {"n": 0}

    def second_poll():
        calls["n"] += 1
        return calls["n"] == 2

    monkeypatch.setattr(runner, "take_interrupt", second_poll)
    monkeypatch.setattr(simulation, "take_interrupt", second_poll)
    monkeypatch.setattr(simulation, "CHUNK_STEPS", 1500)
    out = run_scenario(scenario, ["run.t_final_s=8"] + ([PER_STEP] if scenario == GYRO_NOISE else []))
    s = out.summary
    assert out.engine == ("compiled" if scenario.name == "3_3_4_roll.toml" else "python")
    assert s["status"] == "interrupted" and "interrupted" in s["reason"]
    # the first poll before step 0; the second: compiled, after the first chunk of 1500 steps; per-step,
    # at k = 1024
    k_stop = 1500 if out.engine == "compiled" else 1024
    assert s["t_stop_s"] == pytest.approx(k_stop * 0.001, abs=1e-12)
    assert len(out.log) == k_stop and out.log["k"].iloc[-1] == k_stop - 1
