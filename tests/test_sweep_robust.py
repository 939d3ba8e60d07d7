"""Sweeps that survive a dying worker process, and the Parquet results table.

Oracles:

- a sweep in which one run kills its worker process (SIGSEGV, as a JSBSim segfault would) against
  the same sweep in-process without the crash: the crashing run's row is ``failed`` with the
  worker-death reason, every other row is identical (``processes`` and ``dask`` backends);
- the Parquet table of an interrupted and resumed sweep against the CSV table of the same sweep
  (same values, NaN-aware, and the same dtypes);
- a parameter mixing numbers and text, run with different batchings (local: jobs of 3 + 1 runs;
  2 processes: 2 + 2) and both formats: byte-identical ``table.csv``, cells as the sweep file spells
  them (``str(2.0)``);
- the ``processes`` pool driven directly with scripted jobs and scripted worker deaths (a worker that
  dies before it is sent a job, after receiving one but before acknowledging it, before it is ready,
  while idle; a job that kills its worker once; a worker raising while another delivers): which rows
  reach ``on_result``, what is raised, and the notes naming the path taken.

Tables are compared with ``check_exact=True``: the rows are bit-identical, not merely close.

The crash is injected from here only: the tests replace ``flightmfsmc.sweep.backends.run_job`` (the function
the backends send to their workers, pickled by reference) with :func:`_crashing_run_job`, which the
worker processes import from this module, and ``flightmfsmc.workerpool._worker_main`` (the target of
the spawned workers) with :func:`_scripted_worker_main`; production code has no hook.
"""
import json
import multiprocessing
import multiprocessing.connection
import os
import signal
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from conftest import THESIS
from flightmfsmc import sweep, workerpool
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
    pd.testing.assert_frame_equal(a.drop(columns="reason"), b.drop(columns="reason"), check_exact=True)
    pd.testing.assert_series_equal(a["reason"], b["reason"], check_dtype=False, check_exact=True)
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
    monkeypatch.setattr(sweep.backends, "run_job", _crashing_run_job)
    notes = []
    got = run_sweep(p, tmp_path / "crash", backend="processes", workers=2, progress=False, figures=False,
                    log=notes.append)
    _check_crashed_table(got, ref, r"^worker process died \(exit code -11, signal SIGSEGV\) while running this run$")
    _check_outputs(tmp_path / "crash", tmp_path / "ref", ref)
    # jobs of 3 runs: the job of runs 3..5 died, its runs ran again one per job, run 4 died alone
    assert any("3 runs (3..5); running them again one per job" in n for n in notes), notes
    # run 4 alone killed a worker, ran once more on another one, killed that one too
    assert any("run 4; retrying it once on another worker process" in n for n in notes), notes
    assert any("run 4 recorded as failed (it took 2 worker processes with it)" in n for n in notes), notes
    # the failed row is a row like any other: a resume keeps it and runs nothing
    seen = []
    again = run_sweep(p, tmp_path / "crash", resume=True, progress=False, figures=False, callback=seen.append)
    assert seen == []
    pd.testing.assert_frame_equal(again, got, check_exact=True)


def test_processes_backend_single_engine_crash(tmp_path, monkeypatch):
    """One run per job (single runs): the dead worker's job is the run, no re-run needed."""
    p = _sweep_file(tmp_path, runs=5, extra='engine = "single"')
    ref = run_sweep(p, tmp_path / "ref", progress=False, figures=False)
    monkeypatch.setenv(CRASH_ENV, str(CRASH))
    monkeypatch.setattr(sweep.backends, "run_job", _crashing_run_job)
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
    monkeypatch.setattr(sweep.backends, "run_job", _crashing_run_job)
    # no retries on other workers (each costs a worker restart), and a worker holds only its running task
    notes = []
    with dask.config.set({"distributed.scheduler.allowed-failures": 0,
                          "distributed.scheduler.worker-saturation": 1.0}):
        with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                      dashboard_address=None) as cluster:
            got = run_sweep(p, tmp_path / "dask", backend="dask", scheduler=cluster.scheduler_address,
                            progress=False, figures=False, log=notes.append)
    # a fixed text (the table is deterministic); Dask's message, with its task key and worker address, is a note
    _check_crashed_table(got, ref, r"^worker process died while running this run \(dask KilledWorker after 0 "
                                   r"retries\)$")
    assert any("dask KilledWorker: Attempted to run task" in n and "all those workers died" in n for n in notes)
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
    # the CSV writes 2.0 as "2"; the column is a number column of the sweep file, read back as floats
    eta = "param.controller.aileron.eta"
    assert csv[eta].dtype == np.float64 and pq[eta].dtype == np.float64
    assert list(pq[eta]) == [2.0, 2.0, -1.0, 2.0, 2.0, -1.0, 2.0]
    pd.testing.assert_frame_equal(pq, csv, check_exact=True)   # values (NaN-aware) and dtypes
    # the table read back from the parts, as a later session (aggregation, resume) reads it
    table = sweep.Table(tmp_path / "pq_out", list(csv.columns), "parquet")
    pd.testing.assert_frame_equal(table.read(), pq, check_exact=True)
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
    pd.testing.assert_frame_equal(pq, csv, check_exact=True)


def test_an_empty_text_parameter_reads_back_as_the_empty_string(tmp_path):
    # values = ["", "bad"]: "" is a value (not a missing cell) in the CSV table as in the Parquet one
    pytest.importorskip("pyarrow")
    csv = run_sweep(_sweep_file(tmp_path, runs=4, eta='["", "bad"]'), tmp_path / "csv", progress=False,
                    figures=False)
    (tmp_path / "pq").mkdir()
    pq = run_sweep(_sweep_file(tmp_path / "pq", runs=4, eta='["", "bad"]', extra='format = "parquet"'),
                   tmp_path / "pq_out", progress=False, figures=False)
    assert list(csv["param.controller.aileron.eta"]) == ["", "bad"] * 2
    pd.testing.assert_frame_equal(pq, csv, check_exact=True)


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


# ---------------------------------------------------------------- a parameter of numbers and text
def test_mixed_parameter_table_does_not_depend_on_batching_backend_or_format(tmp_path):
    """values = [2.0, 2.0, "bad", "bad"]: locally jobs of 3 + 1 runs (2.0 next to "bad"), on 2 processes jobs
    of 2 + 2 (a job of 2.0 only); the column is text in every row, 2.0 as ``str(2.0)``, in CSV and Parquet."""
    pytest.importorskip("pyarrow")
    eta = "param.controller.aileron.eta"
    p = _sweep_file(tmp_path, runs=4, eta='[2.0, 2.0, "bad", "bad"]')
    (tmp_path / "pq").mkdir()
    q = _sweep_file(tmp_path / "pq", runs=4, eta='[2.0, 2.0, "bad", "bad"]', extra='format = "parquet"')
    quiet = {"progress": False, "figures": False, "log": lambda msg: None}
    seen = {"local": [], "procs": [], "pq": []}
    local = run_sweep(p, tmp_path / "local", callback=seen["local"].append, **quiet)
    procs = run_sweep(p, tmp_path / "procs", backend="processes", workers=2, callback=seen["procs"].append,
                      **quiet)
    pq = run_sweep(q, tmp_path / "pq_out", backend="processes", workers=2, callback=seen["pq"].append, **quiet)
    assert seen == {"local": [3, 4], "procs": [2, 4], "pq": [2, 4]}          # the batchings differ
    assert len(list((tmp_path / "pq_out" / "runs_parts").glob("part-*.parquet"))) == 2
    assert list(local[eta]) == [str(2.0), str(2.0), "bad", "bad"]
    assert list(local["status"]) == ["ok", "ok", "error", "error"]
    text = (tmp_path / "local" / "table.csv").read_text()
    assert (tmp_path / "procs" / "table.csv").read_text() == text
    assert (tmp_path / "pq_out" / "table.csv").read_text() == text
    pd.testing.assert_frame_equal(procs, local, check_exact=True)
    pd.testing.assert_frame_equal(pq, local, check_exact=True)


# ---------------------------------------------------------------- the processes pool, scripted
WORKER_ENV = "FLIGHTMFSMC_TEST_WORKER"
_REAL_WORKER_MAIN = workerpool._worker_main


def _first(flag):
    """True in exactly one process: the first to create the file ``flag``."""
    try:
        os.close(os.open(flag, os.O_CREAT | os.O_EXCL | os.O_WRONLY))
    except FileExistsError:
        return False
    return True


def _scripted_worker_main(conn, fn):
    """The spawned workers' target, scripted by ``$WORKER_ENV`` = ``mode:flag``.

    ``exit-before-ready`` / ``exit-when-ready``: every worker exits (7) before it says ready / right after
    (5).  ``...-once`` modes script the first worker only (the one that creates ``flag``), the others are
    real: ``exit-before-ready-once`` exits (7) before ready, ``exit-soon-after-ready-once`` says ready and
    exits (3) 1 s later, ``exit-after-receiving-once`` says ready, receives a job and exits (3) without
    acknowledging it.
    """
    mode, flag = os.environ[WORKER_ENV].split(":", 1)
    if mode == "exit-before-ready" or (mode == "exit-before-ready-once" and _first(flag)):
        os._exit(7)
    if mode == "exit-when-ready":
        conn.send(("ready", None))
        os._exit(5)
    if mode in ("exit-soon-after-ready-once", "exit-after-receiving-once") and _first(flag):
        conn.send(("ready", None))
        if mode == "exit-after-receiving-once":
            conn.recv()
        else:
            time.sleep(1.0)
        os._exit(3)
    return _REAL_WORKER_MAIN(conn, fn)


def _job(i, **extra):
    return {"runs": [(i, 100 + i, [])], "engine": "single", "info": {"metrics": [], "outputs": []}, **extra}


def _echo_run_job(job):
    """A stand-in for ``run_job``: one ``ok`` row per run."""
    rows = [{"run": i, "seed": seed, "status": "ok"} for i, seed, _ in job["runs"]]
    return {"rows": rows, "dec": {}, "logs": {}, "wall_s": 0.0}


def _crash_once_run_job(job):
    """``_echo_run_job``, except that the first worker to run it dies with SIGSEGV."""
    if _first(job["flag"]):
        if multiprocessing.parent_process() is None:
            raise RuntimeError("the injected crash would kill the test process itself")
        os.kill(os.getpid(), signal.SIGSEGV)
    return _echo_run_job(job)


def _barrier_run_job(job):
    """Runs 0 and 1 wait for each other, then run 0 returns and run 1 raises, within a few ms."""
    (i, _, _), = job["runs"]
    d = Path(job["dir"])
    (d / f"started-{i}").touch()
    deadline = time.monotonic() + 20
    while not all((d / f"started-{k}").exists() for k in (0, 1)):
        if time.monotonic() > deadline:
            raise TimeoutError("the other job never started")
        time.sleep(0.005)
    if i == 1:
        raise ValueError("run_job itself failed")
    return _echo_run_job(job)


def _pool(monkeypatch, tmp_path, jobs, n, run_job=_echo_run_job, mode=None, got=None, notes=None):
    """Run ``jobs`` on the ``processes`` pool with ``n`` workers; return the results and the notes."""
    got = [] if got is None else got
    notes = [] if notes is None else notes
    monkeypatch.setattr(sweep.backends, "run_job", run_job)
    if mode is not None:
        monkeypatch.setenv(WORKER_ENV, f"{mode}:{tmp_path / 'worker.flag'}")
        monkeypatch.setattr(workerpool, "_worker_main", _scripted_worker_main)
    sweep.backends._run_processes(jobs, n, got.append, notes.append)
    return got, notes


def _rows(got):
    return sorted((r for res in got for r in res["rows"]), key=lambda r: r["run"])


def test_pool_requeues_a_job_it_could_not_send(tmp_path, monkeypatch):
    """The worker dies between its 'ready' and the send (the parent is held up 2.5 s in between): the send
    raises BrokenPipeError, the job goes to a new worker, unblamed, and the sweep goes on."""
    real_poll = multiprocessing.connection.Connection.poll
    held = []

    def slow_poll(self, timeout=0.0):
        ready = real_poll(self, timeout)
        if not ready and not held:       # the first time the parent has read everything: after 'ready'
            held.append(True)
            time.sleep(2.5)
        return ready

    monkeypatch.setattr(multiprocessing.connection.Connection, "poll", slow_poll)
    got, notes = _pool(monkeypatch, tmp_path, [_job(0)], 1, mode="exit-soon-after-ready-once")
    assert any(n.startswith("could not send run 0 to a sweep worker process (BrokenPipeError") for n in notes), notes
    assert _rows(got) == [{"run": 0, "seed": 100, "status": "ok"}]


def test_pool_does_not_blame_a_job_its_worker_never_started(tmp_path, monkeypatch):
    """The worker receives the job and dies before it acknowledges it: the run ran nowhere, so it runs on the
    next worker (before the fix: a ``failed`` row)."""
    got, notes = _pool(monkeypatch, tmp_path, [_job(0)], 1, mode="exit-after-receiving-once")
    assert _rows(got) == [{"run": 0, "seed": 100, "status": "ok"}]
    assert "a sweep worker process died (exit code 3) before it started its job; run 0 back in the queue" in notes
    assert not any("failed" in n for n in notes), notes


def test_pool_runs_a_one_run_job_that_killed_its_worker_once_more(tmp_path, monkeypatch):
    got, notes = _pool(monkeypatch, tmp_path, [_job(0, flag=str(tmp_path / "crashed"))], 1,
                       run_job=_crash_once_run_job)
    assert _rows(got) == [{"run": 0, "seed": 100, "status": "ok"}]
    assert notes == ["worker process died (exit code -11, signal SIGSEGV) while running this run: run 0; "
                     "retrying it once on another worker process"]


def test_pool_replaces_a_worker_that_dies_before_it_is_ready(tmp_path, monkeypatch):
    got, notes = _pool(monkeypatch, tmp_path, [_job(0), _job(1)], 1, mode="exit-before-ready-once")
    assert _rows(got) == [{"run": 0, "seed": 100, "status": "ok"}, {"run": 1, "seed": 101, "status": "ok"}]
    assert notes == ["a sweep worker process died (exit code 7) before it was ready"]


def test_pool_gives_up_on_workers_that_never_get_ready(tmp_path, monkeypatch):
    """1 worker: 1 + SPARE_RESPAWNS = 3 deaths before 'ready' are replaced, the 4th ends the sweep."""
    got, notes = [], []
    with pytest.raises(RuntimeError, match="keep dying without running a job") as info:
        _pool(monkeypatch, tmp_path, [_job(0)], 1, mode="exit-before-ready", got=got, notes=notes)
    msg = str(info.value)
    assert "(4 in a row:" in msg and msg.count("exit code 7 before it was ready") == 4, msg
    assert "import flightmfsmc.sweep" in msg and "__main__" in msg and "--resume" in msg
    assert "OOM killer" not in msg
    assert got == [] and len(notes) == 4


def test_pool_gives_up_on_workers_that_die_while_idle(tmp_path, monkeypatch):
    """2 workers that die right after 'ready' (before or after they are sent a job): the 5th death in a row
    (2 + SPARE_RESPAWNS) ends the sweep instead of respawning forever."""
    got, notes = [], []
    with pytest.raises(RuntimeError, match="keep dying without running a job") as info:
        _pool(monkeypatch, tmp_path, [_job(0), _job(1)], 2, mode="exit-when-ready", got=got, notes=notes)
    msg = str(info.value)
    assert "(5 in a row:" in msg and msg.count("exit code 5 ") == 5, msg
    assert "OOM killer" in msg and "before it was ready" not in msg
    assert got == [] and len(notes) >= 5


def test_pool_writes_the_other_results_before_raising(tmp_path, monkeypatch):
    """Run 1's ``run_job`` raises in the same round as run 0 is delivered (the parent gathers for 0.5 s
    after each wake-up): run 0's result is written, then run 1's exception raised."""
    real_wait = multiprocessing.connection.wait

    def gathering_wait(objects, timeout=None):
        if len(objects) == 1:            # Connection.poll waits on its own connection: not the pool's wait
            return real_wait(objects, timeout)
        real_wait(objects, timeout)
        time.sleep(0.5)
        return real_wait(objects, 0)

    monkeypatch.setattr(multiprocessing.connection, "wait", gathering_wait)
    got = []
    with pytest.raises(ValueError, match="run_job itself failed"):
        _pool(monkeypatch, tmp_path, [_job(0, dir=str(tmp_path)), _job(1, dir=str(tmp_path))], 2,
              run_job=_barrier_run_job, got=got)
    assert _rows(got) == [{"run": 0, "seed": 100, "status": "ok"}]


def _scenario_error_run_job(job):
    """``run_job`` failing as on a base scenario file deleted mid-sweep: a ScenarioError (four-argument init)."""
    from flightmfsmc.errors import ScenarioError

    raise ScenarioError("/gone/base.toml", "sweep.base", "an existing scenario file", "/gone/base.toml")


class _Unrebuildable(Exception):
    def __init__(self, a, b):
        super().__init__(f"{a} and {b}")


def _unrebuildable_run_job(job):
    raise _Unrebuildable("one", "two")


def test_pool_reraises_a_scenario_error_from_a_worker_as_itself(tmp_path, monkeypatch):
    # the exception the parent raises is the worker's own (type, file and key), not a TypeError from
    # rebuilding it: ScenarioError pickles through its constructor arguments
    from flightmfsmc.errors import ScenarioError

    with pytest.raises(ScenarioError) as err:
        _pool(monkeypatch, tmp_path, [_job(0)], 1, run_job=_scenario_error_run_job)
    assert err.value.file == "/gone/base.toml" and err.value.key == "sweep.base"
    assert str(err.value) == ("/gone/base.toml: key 'sweep.base': expected an existing scenario file, "
                              "got '/gone/base.toml'")


def test_pool_reraises_an_exception_it_cannot_rebuild_as_its_text(tmp_path, monkeypatch):
    with pytest.raises(RuntimeError, match=r"^_Unrebuildable: one and two$"):
        _pool(monkeypatch, tmp_path, [_job(0)], 1, run_job=_unrebuildable_run_job)


def test_pool_worker_that_cannot_import_the_function_dies_before_ready(tmp_path, monkeypatch):
    # the function's module fails to import in the spawned workers only: every worker must die "before it
    # was ready" with its own exit code 1 (not be counted as killed while idle), and the pool gives up
    # after n + SPARE_RESPAWNS + 1 such deaths with the default message (workerpool.run_pool on its own)
    mod = tmp_path / "flaky_job_module.py"
    mod.write_text("import os\n"
                   "if os.environ.get('FLAKY_JOB_MODULE_FAIL', str(os.getpid())) != str(os.getpid()):\n"
                   "    raise ImportError('flaky_job_module refuses to import in a worker')\n"
                   "def fn(job):\n"
                   "    return job\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv("FLAKY_JOB_MODULE_FAIL", str(os.getpid()))   # any other process refuses
    import flaky_job_module

    notes, got = [], []
    with pytest.raises(RuntimeError) as err:
        workerpool.run_pool([1, 2], flaky_job_module.fn, 1, got.append, lambda job, code: None,
                            say=notes.append)
    n_deaths = 1 + workerpool.SPARE_RESPAWNS + 1
    assert got == [] and len(notes) == n_deaths
    assert all(n == f"a worker process died (exit code 1) {workerpool.BEFORE_READY}" for n in notes), notes
    assert f"({n_deaths} in a row" in str(err.value), str(err.value)


def test_pool_workers_ask_their_blas_for_one_thread_and_the_parent_keeps_its_environment(tmp_path, monkeypatch):
    """Every spawned worker starts with OPENBLAS_NUM_THREADS = OMP_NUM_THREADS = MKL_NUM_THREADS = 1 unless the
    user set one (a set value is passed on unchanged), and the parent's environment is as it was; oracle: the
    worker's own ``os.environ``, returned by the job."""
    mod = tmp_path / "blas_env_job.py"
    mod.write_text("import os\n"
                   "def fn(job):\n"
                   "    return [os.environ.get(k) for k in ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', "
                   "'MKL_NUM_THREADS')]\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    for k in workerpool.BLAS_THREAD_VARIABLES:
        monkeypatch.delenv(k, raising=False)
    monkeypatch.setenv("OMP_NUM_THREADS", "3")
    import blas_env_job

    got = []
    workerpool.run_pool([0, 1], blas_env_job.fn, 2, got.append, lambda job, code: None, say=lambda text: None)
    assert got == [["1", "3", "1"], ["1", "3", "1"]]
    assert os.environ.get("OPENBLAS_NUM_THREADS") is None and os.environ.get("MKL_NUM_THREADS") is None
    assert os.environ["OMP_NUM_THREADS"] == "3"
