"""The execution backends of a sweep: ``local``, ``processes`` and ``dask``, and what a worker's death does.

Owns :func:`execute` (jobs to a backend, results back to the calling process as each job finishes),
the ``processes`` backend on :mod:`flightmfsmc.workerpool` and the ``dask`` backend, both sending
:func:`flightmfsmc.sweep.jobs.run_job` with scenario paths and ``key=value`` overrides (never
plants) to their workers, and the decisions on a job whose worker dies (split it, run it once more,
or record its run ``failed``).  It must not read the sweep file, write the results table or
aggregate; of the sweep modules it imports only :mod:`flightmfsmc.sweep.jobs`.
"""
from __future__ import annotations

import os
import sys

from .. import workerpool
from ..errors import ScenarioError
from .jobs import metric_row, run_job

__all__ = ["BACKENDS", "WORKER_DIED", "RUN_ATTEMPTS", "execute"]


BACKENDS = ("local", "processes", "dask")
WORKER_DIED = "worker process died"
RUN_ATTEMPTS = 2
"""Worker deaths a one-run job may cause before its row is ``failed``: it runs once more, on another worker
process (Dask too retries a task whose worker died, ``distributed.scheduler.allowed-failures`` times)."""


def _death_reason(exitcode):
    """The ``reason`` of a run whose worker process died with ``exitcode`` (negative: killed by a signal)."""
    return f"{WORKER_DIED} ({workerpool.exit_text(exitcode)}) while running this run"


def _failed_result(job, reason):
    """The result of a one-run job whose worker died: a ``failed`` row, no histories."""
    (i, seed, _), = job["runs"]
    row = metric_row(i, seed, {"status": "failed", "reason": reason, "t_stop_s": None, "channels": {}},
                      job["engine"], job["info"])
    return {"rows": [row], "dec": {}, "logs": {}, "wall_s": 0.0}


def _split_job(job):
    """One job per run of ``job`` (to find the run that kills its worker)."""
    return [dict(job, runs=[r]) for r in job["runs"]]


def _runs_text(job):
    idx = [r[0] for r in job["runs"]]
    return f"run {idx[0]}" if len(idx) == 1 else f"{len(idx)} runs ({idx[0]}..{idx[-1]})"


def _respawn_error(deaths):
    """The message of the ``processes`` backend giving up on workers that keep dying without running a job."""
    codes = "; ".join(f"{workerpool.exit_text(code)} {when}" for when, code in deaths)
    text = (f"the sweep's worker processes keep dying without running a job ({len(deaths)} in a row: {codes}). ")
    if any(when == workerpool.BEFORE_READY for when, _ in deaths):
        text += ("A worker that dies before it is ready could not start: check its traceback on stderr, that "
                 "`python -c 'import flightmfsmc.sweep'` works with this interpreter, and that a script calling "
                 "run_sweep keeps its code under `if __name__ == '__main__':` (the workers are spawned and "
                 "import the main module). ")
    if any(when != workerpool.BEFORE_READY for when, _ in deaths):
        text += ("Workers killed while idle are killed from outside the sweep: check the OOM killer (dmesg), "
                 "memory and process limits (ulimit, cgroups) and other programs sending signals. ")
    return text + "The rows already written are kept: run again with --resume."


def _run_processes(jobs, n, on_result, say):
    """The ``processes`` backend: ``n`` spawned workers, one job each at a time (:mod:`flightmfsmc.workerpool`).

    A worker that dies (a segfault in JSBSim, ``os._exit``, the OOM killer) takes only its own job with
    it, and the parent knows which job and the exit code.  Each worker acknowledges a job (``start``)
    before it runs it; a worker that dies before that (or that cannot be sent the job) ran nothing, so
    its job goes back to the front of the queue unblamed.  A worker that dies while running a job of
    several runs has them run again one per job, so the run that kills its worker is the only one
    blamed; a one-run job that kills its worker runs once more on another worker process
    (:data:`RUN_ATTEMPTS`) and becomes a ``failed`` row if it kills that one too.  Every dead worker is
    replaced and the sweep goes on; only workers that keep dying without starting a job (more than ``n``
    + :data:`flightmfsmc.workerpool.SPARE_RESPAWNS` in a row, e.g. a worker that cannot import the
    package, or the OOM killer) end it with a ``RuntimeError`` naming their exit codes and what to check.

    When a worker reports an exception (``run_job`` itself failed, not a run), the results already
    received in that round are written (``on_result``) before it is raised.
    """
    kills = {}      # run index -> worker deaths it caused as a one-run job

    def on_death(job, code):
        """The worker died while running ``job``: split it, retry it, or record its run ``failed``."""
        reason = _death_reason(code)
        if len(job["runs"]) > 1:
            say(f"{reason}: {_runs_text(job)}; running them again one per job to find the run")
            return _split_job(job)
        i = job["runs"][0][0]
        kills[i] = kills.get(i, 0) + 1
        if kills[i] < RUN_ATTEMPTS:
            say(f"{reason}: {_runs_text(job)}; retrying it once on another worker process")
            return [job]
        say(f"{reason}: {_runs_text(job)} recorded as failed (it took {kills[i]} worker processes with it)")
        return _failed_result(job, reason)

    workerpool.run_pool(jobs, run_job, n, on_result, on_death, describe=_runs_text, say=say,
                        name="sweep worker process", give_up=lambda deaths: RuntimeError(_respawn_error(deaths)))


def _dask_death_reason(exc):
    """The ``reason`` of a run whose Dask task raised ``KilledWorker`` ``exc``: a fixed text with Dask's
    retry count (``allowed-failures``), never the message (it names the task key and a worker address)."""
    retries = getattr(exc, "allowed_failures", None)
    how = f" after {retries} retries" if isinstance(retries, int) else ""
    return f"{WORKER_DIED} while running this run (dask KilledWorker{how})"


def _run_dask(jobs, workers, scheduler, on_result, say):
    """The ``dask`` backend.

    A task whose workers die raises ``KilledWorker`` once Dask has retried it on other workers
    (``distributed.scheduler.allowed-failures`` times, default 3): a one-run job becomes a ``failed`` row
    whose reason is a fixed text (:func:`_dask_death_reason`; Dask's own message, with the task key and
    the last worker's address, goes to ``say`` only, so the table is deterministic), the runs of a larger
    job run again one per task.
    """
    try:
        import dask
        from dask.distributed import Client, KilledWorker, LocalCluster, as_completed
    except ImportError:
        raise ScenarioError(None, "--backend", "dask installed (pip install 'flightmfsmc[sweep]')", "dask") \
            from None
    cluster = None
    if scheduler:
        client = Client(scheduler)
    else:
        # a worker holds only the task it runs, so a worker's death counts against that task alone
        with dask.config.set({"distributed.scheduler.worker-saturation": 1.0}):
            cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1,
                                   processes=True, dashboard_address=None)
        client = Client(cluster)
    try:
        futures = client.map(run_job, jobs, pure=False)
        job_of = {f.key: job for f, job in zip(futures, jobs)}
        pending = as_completed(futures)
        try:
            for fut in pending:
                try:
                    res = fut.result()
                except KilledWorker as exc:
                    job = job_of.pop(fut.key)
                    reason = _dask_death_reason(exc)
                    say(f"{WORKER_DIED} (dask KilledWorker: {exc})")
                    if len(job["runs"]) > 1:
                        say(f"{WORKER_DIED} (dask KilledWorker): {_runs_text(job)}; running them again one per "
                            "task to find the run")
                        parts = _split_job(job)
                        more = client.map(run_job, parts, pure=False)
                        job_of.update({f.key: j for f, j in zip(more, parts)})
                        futures += more
                        pending.update(more)
                        continue
                    say(f"{WORKER_DIED} (dask KilledWorker): {_runs_text(job)} recorded as failed")
                    res = _failed_result(job, reason)
                on_result(res)
        except BaseException:
            client.cancel(futures)
            raise
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def execute(jobs, backend, workers, scheduler, on_result, log=None):
    """Run ``jobs`` on a backend, calling ``on_result(result)`` in the calling process as each finishes."""
    say = log or (lambda msg: print(msg, file=sys.stderr))
    if backend == "local":
        for job in jobs:
            on_result(run_job(job))
        return
    if backend == "processes":
        _run_processes(jobs, workers or os.cpu_count() or 1, on_result, say)
        return
    if backend == "dask":
        _run_dask(jobs, workers, scheduler, on_result, say)
        return
    raise ScenarioError(None, "--backend", "one of " + ", ".join(BACKENDS), backend)
