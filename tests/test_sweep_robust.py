"""Sweeps that survive a dying worker process, and the Parquet results table.

Oracles:

- a sweep in which one run kills its worker process (SIGSEGV, as a JSBSim segfault would) against
  the same sweep in-process without the crash: the crashing run's row is ``failed`` with the
  worker-death reason, every other row is identical (``processes`` and ``dask`` backends);
- the Parquet table of an interrupted and resumed sweep against the CSV table of the same sweep
  (same values, NaN-aware, and the same dtypes).

The crash is injected from here only: the tests replace ``flightmfsmc.sweep.run_job`` (the function
the backends send to their workers, pickled by reference) with :func:`_crashing_run_job`, which the
worker processes import from this module; production code has no hook.
"""
import json
import multiprocessing
import os
import signal

import numpy as np
import pandas as pd
import pytest

from conftest import THESIS
from flightmfsmc import sweep
from flightmfsmc.errors import ScenarioError
from flightmfsmc.sweep import run_sweep

ROLL = THESIS / "3_3_4_roll.toml"
CRASH_ENV = "FLIGHTMFSMC_TEST_CRASH_RUN"
_REAL_RUN_JOB = sweep.run_job          # in a worker this module is imported fresh: the unpatched one


def _crashing_run_job(job):
    """``run_job``, except that the worker process dies with SIGSEGV on the run named by ``$CRASH_ENV``."""
    crash = int(os.environ[CRASH_ENV])
    if any(i == crash for i, _, _ in job["runs"]):
        if multiprocessing.parent_process() is None:
            raise RuntimeError("the injected crash would kill the test process itself")
        os.kill(os.getpid(), signal.SIGSEGV)
    return _REAL_RUN_JOB(job)


def _sweep_file(tmp_path, runs=6, extra="", eta="[2.0, 2.0, -1.0]"):
    p = tmp_path / "sweep.toml"
    p.write_text(f'''
[sweep]
title = "robust"
base = "{ROLL.as_posix()}"
seed = 5
runs = {runs}
set = ["run.t_final_s=1.0", "run.transient_s=0.5"]
history_samples = 11
batch_size = 3
keep_histories = [1, 4]
{extra}

[[sweep.params]]
key = "plant.B_scale"
dist = "loguniform"
low = 0.5
high = 2.0
shape = [4, 2]

[[sweep.params]]
key = "controller.aileron.eta"
values = {eta}
''')
    return p


CRASH = 4


def _check_crashed_table(got, ref, reason_pattern):
    assert list(got["run"]) == list(ref["run"])
    row = got[got["run"] == CRASH].iloc[0]
    assert row["status"] == "failed"
    assert pd.Series([row["reason"]]).str.contains(reason_pattern, regex=True).all(), row["reason"]
    metric_cols = [c for c in got.columns if c.startswith(("p_radps.", "r_radps."))]
    assert row[metric_cols].isna().all()
    assert row["seed"] == ref.loc[ref["run"] == CRASH, "seed"].iloc[0]
    assert row["param.plant.B_scale"] == ref.loc[ref["run"] == CRASH, "param.plant.B_scale"].iloc[0]
    others = (got["run"] != CRASH).to_numpy()
    a, b = got[others].reset_index(drop=True), ref[others].reset_index(drop=True)
    # the failed row's text makes got's reason column object where ref's may be all-NaN float
    pd.testing.assert_frame_equal(a.drop(columns="reason"), b.drop(columns="reason"))
    pd.testing.assert_series_equal(a["reason"], b["reason"], check_dtype=False)
    assert set(ref["status"]) >= {"ok", "error"}        # the sweep mixes ok and error rows


def _check_outputs(out, ref_out, ref):
    agg = json.loads((out / "aggregate.json").read_text())
    ref_agg = json.loads((ref_out / "aggregate.json").read_text())
    assert agg["runs"] == len(ref) and agg["failures"] == ref_agg["failures"] + (ref.loc[CRASH, "status"] == "ok")
    assert agg["worker_deaths"] == 1 and ref_agg["worker_deaths"] == 0
    assert len(pd.read_csv(out / "runs.csv")) == len(ref)               # every run got exactly one row
    assert (out / "histories" / "run_000001.csv").is_file()
    assert not (out / "histories" / f"run_{CRASH:06d}.csv").exists()
    assert "worker deaths" in (out / "aggregate.md").read_text()


def test_processes_backend_records_a_run_that_kills_its_worker(tmp_path, monkeypatch):
    p = _sweep_file(tmp_path)
    ref = run_sweep(p, tmp_path / "ref", progress=False, figures=False)
    assert ref.loc[CRASH, "status"] == "ok"
    monkeypatch.setenv(CRASH_ENV, str(CRASH))
    monkeypatch.setattr(sweep, "run_job", _crashing_run_job)
    notes = []
    got = run_sweep(p, tmp_path / "crash", backend="processes", workers=2, progress=False, figures=False,
                    log=notes.append)
    _check_crashed_table(got, ref, r"^worker process died \(exit code -11, signal SIGSEGV\) while running this run$")
    _check_outputs(tmp_path / "crash", tmp_path / "ref", ref)
    # jobs of 3 runs: the job of runs 3..5 died, its runs ran again one per job, run 4 died alone
    assert any("3 runs (3..5); running them again one per job" in n for n in notes), notes
    assert any("run 4 recorded as failed" in n for n in notes), notes
    # the failed row is a row like any other: a resume keeps it and runs nothing
    seen = []
    again = run_sweep(p, tmp_path / "crash", resume=True, progress=False, figures=False, callback=seen.append)
    assert seen == []
    pd.testing.assert_frame_equal(again, got)


def test_processes_backend_single_engine_crash(tmp_path, monkeypatch):
    """One run per job (single runs): the dead worker's job is the run, no re-run needed."""
    p = _sweep_file(tmp_path, runs=5, extra='engine = "single"')
    ref = run_sweep(p, tmp_path / "ref", progress=False, figures=False)
    monkeypatch.setenv(CRASH_ENV, str(CRASH))
    monkeypatch.setattr(sweep, "run_job", _crashing_run_job)
    notes = []
    got = run_sweep(p, tmp_path / "crash", backend="processes", workers=2, progress=False, figures=False,
                    log=notes.append)
    _check_crashed_table(got, ref, r"^worker process died \(exit code -11, signal SIGSEGV\) while running this run$")
    assert set(got["engine"]) == {"single"}
    assert not any("again" in n for n in notes), notes


def test_dask_backend_records_a_killed_worker(tmp_path, monkeypatch):
    distributed = pytest.importorskip("dask.distributed")
    import dask

    p = _sweep_file(tmp_path)
    ref = run_sweep(p, tmp_path / "ref", progress=False, figures=False)
    monkeypatch.setenv(CRASH_ENV, str(CRASH))       # before the cluster spawns its workers
    monkeypatch.setattr(sweep, "run_job", _crashing_run_job)
    # no retries on other workers (each costs a worker restart), and a worker holds only its running task
    with dask.config.set({"distributed.scheduler.allowed-failures": 0,
                          "distributed.scheduler.worker-saturation": 1.0}):
        with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                      dashboard_address=None) as cluster:
            got = run_sweep(p, tmp_path / "dask", backend="dask", scheduler=cluster.scheduler_address,
                            progress=False, figures=False, log=lambda msg: None)
    _check_crashed_table(got, ref, r"^worker process died while running this run \(dask KilledWorker: .*"
                                   r"all those workers died while running it")
    _check_outputs(tmp_path / "dask", tmp_path / "ref", ref)


# ---------------------------------------------------------------- Parquet
def test_parquet_table_equals_csv_table_after_resume(tmp_path):
    pytest.importorskip("pyarrow")
    p_csv = _sweep_file(tmp_path, runs=7)
    csv = run_sweep(p_csv, tmp_path / "csv", progress=False, figures=False)
    (tmp_path / "pq").mkdir()
    p_pq = _sweep_file(tmp_path / "pq", runs=7, extra='format = "parquet"')

    class Stop(Exception):
        pass

    def interrupt(n_done):
        if n_done >= 3:
            raise Stop

    with pytest.raises(Stop):
        run_sweep(p_pq, tmp_path / "pq_out", progress=False, figures=False, callback=interrupt)
    parts = sorted((tmp_path / "pq_out" / "runs_parts").glob("part-*.parquet"))
    assert len(parts) == 1 and len(pd.read_parquet(parts[0])) == 3
    assert not (tmp_path / "pq_out" / "runs.csv").exists()
    # a part written twice (a job re-run after its part was written) and a leftover temporary file
    (parts[0].parent / (parts[0].stem + "-again.parquet")).write_bytes(parts[0].read_bytes())
    (parts[0].parent / ".part-00000003-1.tmp").write_bytes(b"PAR1 half a file")
    seen = []
    pq = run_sweep(p_pq, tmp_path / "pq_out", resume=True, progress=False, figures=False, callback=seen.append)
    assert seen[0] > 3 and seen[-1] == 7                 # only the missing runs ran
    assert set(csv["status"]) >= {"ok", "error"}
    # columns that are all missing in one part (reason, t_stop_s, settling_time_s) keep their type
    assert pq["t_stop_s"].dtype == np.float64 and pq["p_radps.settling_time_s"].dtype == np.float64
    assert pq["reason"].dtype == csv["reason"].dtype
    # the one dtype the CSV loses: 2.0 is written "2" and read back as an integer; Parquet keeps the float
    eta = "param.controller.aileron.eta"
    assert csv[eta].dtype == np.int64 and pq[eta].dtype == np.float64
    assert list(pq[eta]) == [2.0, 2.0, -1.0, 2.0, 2.0, -1.0, 2.0]
    pd.testing.assert_frame_equal(pq, csv.astype({eta: np.float64}))   # values (NaN-aware) and dtypes
    # the table read back from the parts, as a later session (aggregation, resume) reads it
    table = sweep.Table(tmp_path / "pq_out", list(csv.columns), "parquet")
    pd.testing.assert_frame_equal(table.read(), pq)
    assert not list((tmp_path / "pq_out" / "runs_parts").glob(".part-*.tmp"))   # the resume removed it
    assert table.done() == set(range(7))
    assert (tmp_path / "pq_out" / "table.csv").read_text() == (tmp_path / "csv" / "table.csv").read_text()
    for name in ("aggregate.json", "percentiles.csv", "worst.csv", "histograms.csv", "envelopes.csv"):
        a = (tmp_path / "pq_out" / name).read_text().replace(str(p_pq), "SWEEP")
        b = (tmp_path / "csv" / name).read_text().replace(str(p_csv), "SWEEP")
        assert a == b, name
    row = pq[pq["status"] == "error"].iloc[0]
    assert np.isnan(row["p_radps.max_error_pct"]) and "controller.aileron.eta" in row["reason"]


def test_parquet_table_with_a_parameter_of_mixed_types(tmp_path):
    """values = [2.0, "bad"] (one way to inject a failing run): the Parquet part holds the column as text."""
    pytest.importorskip("pyarrow")
    csv = run_sweep(_sweep_file(tmp_path, runs=4, eta='[2.0, "bad"]'), tmp_path / "csv", progress=False,
                    figures=False)
    (tmp_path / "pq").mkdir()
    pq = run_sweep(_sweep_file(tmp_path / "pq", runs=4, eta='[2.0, "bad"]', extra='format = "parquet"'),
                   tmp_path / "pq_out", progress=False, figures=False)
    assert list(pq["status"]) == ["ok", "error"] * 2
    assert list(pq["param.controller.aileron.eta"]) == ["2.0", "bad"] * 2
    pd.testing.assert_frame_equal(pq, csv)


def test_parquet_needs_pyarrow(tmp_path, monkeypatch):
    import builtins

    real_import = builtins.__import__

    def no_pyarrow(name, *args, **kwargs):
        if name == "pyarrow" or name.startswith("pyarrow."):
            raise ImportError("no pyarrow")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_pyarrow)
    with pytest.raises(ScenarioError, match="pyarrow"):
        run_sweep(_sweep_file(tmp_path, extra='format = "parquet"'), tmp_path / "o", progress=False, figures=False)
