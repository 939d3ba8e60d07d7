"""A pool of spawned worker processes that survives the death of any of them, behind the ``processes`` backend.

Owns the worker processes (spawned, one ``(function, job)`` pair each at a time, every job acknowledged
with ``start`` before it runs), the pipe protocol between them and the parent (:func:`_worker_main`), the
exceptions carried back from a worker (re-raised in the parent as themselves, or as a ``RuntimeError``
with their text when they cannot be rebuilt, chained to the worker's traceback), the bookkeeping that
tells the caller exactly which job a dead worker held and its exit code (:func:`exit_text`), the
requeueing, unblamed, of the jobs a dead worker never started or could not be sent, the replacement of
every dead worker and the cap on deaths in a row that started no job (:data:`SPARE_RESPAWNS`).  What a
job is, what to do with a job whose worker died while running it, and how jobs are named in the notes
belong to the caller (callbacks of :func:`run_pool`): it must not know about sweeps, rows or runs, nor
import anything from :mod:`flightmfsmc` (a worker imports the caller's function, with its module and what
that imports, before it says ``ready``).
"""
from __future__ import annotations

import signal

__all__ = ["SPARE_RESPAWNS", "BEFORE_READY", "BEFORE_START", "WHILE_IDLE", "BLAS_THREAD_VARIABLES", "exit_text",
           "give_up_text", "run_pool"]


SPARE_RESPAWNS = 2
"""The pool tolerates ``n + SPARE_RESPAWNS`` worker deaths in a row that started no job (before ``ready``,
while idle, or between receiving a job and acknowledging it); the next one ends the pool (with one worker:
the fourth death in a row)."""

BEFORE_READY = "before it was ready"
BEFORE_START = "before it started its job"
WHILE_IDLE = "while idle"


def exit_text(exitcode):
    """``exit code -11, signal SIGSEGV``, or ``exit code 3`` for a process that exited by itself.

    Parameters
    ----------
    exitcode : int or None
        :attr:`multiprocessing.Process.exitcode` (negative: killed by that signal).

    Returns
    -------
    str
    """
    if exitcode is not None and exitcode < 0:
        try:
            sig = signal.Signals(-exitcode).name
        except ValueError:
            sig = f"signal {-exitcode}"
        return f"exit code {exitcode}, signal {sig}"
    return f"exit code {exitcode}"


def give_up_text(deaths):
    """The default message of a pool giving up on workers that keep dying without running a job.

    Parameters
    ----------
    deaths : list of (str, int or None)
        ``(when, exit code)`` of the deaths in a row; ``when`` is :data:`BEFORE_READY`,
        :data:`BEFORE_START` or :data:`WHILE_IDLE`.

    Returns
    -------
    str
    """
    codes = "; ".join(f"{exit_text(code)} {when}" for when, code in deaths)
    return f"the worker processes keep dying without running a job ({len(deaths)} in a row: {codes})"


class _RemoteTraceback(Exception):
    def __str__(self):
        return self.args[0]


def _worker_main(conn, fn):
    """A worker: run ``fn(job)`` for the jobs received on ``conn``, one at a time, until ``None``.

    ``fn`` comes with the process's arguments, so its module (and what that imports) is imported before
    the worker says ``ready``: a worker that cannot import it dies "before it was ready".  Messages to
    the parent: ``("ready", None)`` once, then for each job ``("start", None)`` before it runs (a worker
    that dies before it gets that far has run nothing: the parent puts its job back unblamed), then
    ``("done", result)`` or ``("raise", (exception, traceback text))``; a job that cannot be unpickled
    is acknowledged and raised like an exception of ``fn``.
    """
    import traceback

    signal.signal(signal.SIGINT, signal.SIG_IGN)    # the parent handles Ctrl-C and ends its workers
    conn.send(("ready", None))
    while True:
        try:
            job = conn.recv()
        except (EOFError, OSError):
            return
        except Exception as exc:  # noqa: BLE001  (the job could not be unpickled here)
            job, bad = None, exc
        else:
            bad = None
            if job is None:
                return
        try:
            conn.send(("start", None))
        except OSError:
            return
        try:
            if bad is not None:
                raise bad
            out = ("done", fn(job))
        except BaseException as exc:  # noqa: BLE001  (re-raised in the parent)
            out = ("raise", (_portable(exc), traceback.format_exc()))
        try:
            conn.send(out)
        except Exception as exc:  # noqa: BLE001  (an unpicklable result or exception)
            conn.send(("raise", (RuntimeError(f"{type(exc).__name__}: {exc}"), traceback.format_exc())))


def _portable(exc):
    """``exc`` if it survives a pickle round trip (the parent re-raises it), else a RuntimeError with its text."""
    import pickle

    try:
        pickle.loads(pickle.dumps(exc))
        return exc
    except Exception:  # noqa: BLE001  (an exception type that cannot be rebuilt from its args)
        return RuntimeError(f"{type(exc).__name__}: {exc}")


class _Worker:
    """One spawned worker process and the job it holds.

    Attributes
    ----------
    ready : bool
        The worker said ``ready`` (it imported what it needs and waits for jobs).
    job : object or None
        The job sent to it and not finished.
    started : bool
        The worker acknowledged ``job`` (``start``): from then on, its death is the job's doing.
    """

    def __init__(self, ctx, fn):
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=_worker_main, args=(child, fn), daemon=True)
        with _one_blas_thread_env():
            self.proc.start()
        child.close()
        self.ready = False
        self.job = None
        self.started = False

    def receive(self):
        """``(messages, eof)``: the messages waiting on the pipe, and whether it is closed (the worker is gone)."""
        msgs = []
        try:
            while self.conn.poll():
                msgs.append(self.conn.recv())
        except (EOFError, OSError):
            return msgs, True
        return msgs, False

    def stop(self, graceful):
        if graceful and self.proc.is_alive():
            try:
                self.conn.send(None)
            except OSError:
                pass
            self.proc.join(5)
        if self.proc.is_alive():
            self.proc.terminate()
            self.proc.join(5)
        if self.proc.is_alive():  # pragma: no cover
            self.proc.kill()
            self.proc.join()
        self.conn.close()


#: the thread counts of the BLAS libraries numpy and scipy may load, read when they are imported
BLAS_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


class _one_blas_thread_env:
    """Context: the environment a worker is spawned with asks its BLAS for one thread (unless the user set
    the variable).  The pool already runs one worker per core; a threaded BLAS in each would put two
    threads on a core for every small matrix a run factors (a command filter's ``expm``, a trim), whose
    workers then wait for each other (measured while another process kept both cores busy, 200 calls
    2 ms apart: a 2 x 2 ``expm`` took 0.12 ms median, 9.9 ms at the 90th percentile threaded, against
    0.14 and 0.25 ms on one thread).  The parent's own environment is restored once the worker has
    started."""

    def __enter__(self):
        import os

        self.saved = {k: os.environ.get(k) for k in BLAS_THREAD_VARIABLES}
        for k, v in self.saved.items():
            if v is None:
                os.environ[k] = "1"

    def __exit__(self, *exc):
        import os

        for k, v in self.saved.items():
            if v is None:
                os.environ.pop(k, None)


class _Pool:
    """``n`` spawned workers, one job each at a time (see :func:`run_pool`)."""

    def __init__(self, jobs, fn, n, on_result, on_death, describe, say, name, give_up):
        import multiprocessing
        from collections import deque

        self.ctx = multiprocessing.get_context("spawn")
        self.queue = deque(jobs)
        self.fn, self.n, self.on_result, self.say = fn, n, on_result, say
        self.on_death, self.describe, self.name = on_death, describe, name
        self.give_up = give_up or (lambda deaths: RuntimeError(give_up_text(deaths)))
        self.workers = []
        self.idle_deaths = []   # (when, exit code) of the deaths in a row that started no job
        self.abort = None       # the exception to raise once this round's results are delivered

    def run(self):
        from multiprocessing.connection import wait

        ok = False
        try:
            while self.queue or any(w.job is not None for w in self.workers):
                busy = sum(w.job is not None for w in self.workers)
                while len(self.workers) < min(self.n, len(self.queue) + busy):
                    self.workers.append(_Worker(self.ctx, self.fn))
                hits = set(wait([w.conn for w in self.workers] + [w.proc.sentinel for w in self.workers]))
                results, error = [], None
                for w in [w for w in self.workers if w.conn in hits or w.proc.sentinel in hits]:
                    error = self._read(w, w.proc.sentinel in hits, results) or error
                if error is None and self.abort is None:
                    self._dispatch(results)      # before delivering the results: the workers stay busy
                for res in results:              # also when a worker raised: the other results are kept
                    self.on_result(res)
                if error is not None:
                    exc, tb = error
                    raise exc from _RemoteTraceback(tb)
                if self.abort is not None:
                    raise self.abort
            ok = True
        finally:
            for w in self.workers:
                w.stop(graceful=ok)

    def _read(self, w, exited, results):
        """Handle the messages of worker ``w`` (results into ``results``) and its death; return a ``raise`` value."""
        msgs, eof = w.receive()
        error = None
        for kind, value in msgs:
            if kind == "ready":
                w.ready = True
            elif kind == "start":
                w.started = True
                self.idle_deaths.clear()
            else:                                # "done" or "raise": the job is over
                w.job, w.started = None, False
                if kind == "done":
                    results.append(value)
                elif error is None:
                    error = value
        if eof or exited:
            self._retire(w, results)
        return error

    def _dispatch(self, results):
        for w in list(self.workers):
            if self.abort is not None:
                return
            if not (w.ready and w.job is None and self.queue):
                continue
            w.job = self.queue.popleft()
            try:
                w.conn.send(w.job)
            except OSError as exc:               # the worker died since it was last heard from
                self.say(f"could not send {self.describe(w.job)} to a {self.name} ({type(exc).__name__}: {exc})")
                self._retire(w, results)

    def _retire(self, w, results):
        """Worker ``w`` is gone: replace it (the loop spawns), and requeue its job or hand it to ``on_death``."""
        self.workers.remove(w)
        w.proc.join(5.0)      # a worker whose pipe just closed is exiting (slowly on a loaded machine): its own exit code
        w.stop(graceful=False)
        code, job = w.proc.exitcode, w.job
        if job is not None and w.started:
            out = self.on_death(job, code)
            if isinstance(out, list):
                self.queue.extendleft(reversed(out))
            else:
                results.append(out)
            return
        when = BEFORE_READY if not w.ready else BEFORE_START if job is not None else WHILE_IDLE
        note = f"a {self.name} died ({exit_text(code)}) {when}"
        if job is not None:
            self.queue.appendleft(job)           # it ran nothing: no blame
            note += f"; {self.describe(job)} back in the queue"
        self.say(note)
        self.idle_deaths.append((when, code))
        if len(self.idle_deaths) > self.n + SPARE_RESPAWNS and self.abort is None:
            err = self.give_up(list(self.idle_deaths))
            self.abort = err if isinstance(err, BaseException) else RuntimeError(give_up_text(self.idle_deaths))


def run_pool(jobs, fn, n, on_result, on_death, describe=str, say=print, name="worker process", give_up=None):
    """Run ``fn(job)`` for every job on ``n`` spawned worker processes, one job each at a time.

    A worker that dies (a segfault, ``os._exit``, the OOM killer) takes only its own job with it, and the
    pool knows which job and the exit code.  Each worker acknowledges a job (``start``) before it runs it;
    a worker that dies before that (or that cannot be sent the job) ran nothing, so its job goes back to
    the front of the queue unblamed, with a note.  A worker that dies while running a job is the job's
    doing: ``on_death`` decides what becomes of it.  Every dead worker is replaced and the pool goes on;
    only workers that keep dying without starting a job (more than ``n`` + :data:`SPARE_RESPAWNS` in a row)
    end it with the exception ``give_up`` returns.  When ``fn`` raises in a worker, the results already
    received in that round are delivered (``on_result``) before the exception is raised in the caller.

    Parameters
    ----------
    jobs : iterable
        Picklable jobs, run in this order (requeued jobs go to the front).
    fn : callable
        ``fn(job) -> result``, picklable (a module-level function: the spawned workers import its module).
    n : int
        Number of worker processes.
    on_result : callable
        ``on_result(result)``, called in the calling process as each job finishes.
    on_death : callable
        ``on_death(job, exitcode)``, called when a worker dies while running ``job``: returns a list of jobs
        to run again (first in the queue, in that order; may be empty), or any other value, delivered to
        ``on_result`` as the job's result.
    describe : callable, optional
        ``describe(job) -> str``, the job as the notes name it.
    say : callable, optional
        ``say(text)``, the notes on dead workers and requeued jobs.
    name : str, optional
        A worker as the notes name it (``"a {name} died (exit code 7) before it was ready"``).
    give_up : callable, optional
        ``give_up(deaths) -> exception`` (``deaths``: ``(when, exit code)`` pairs, see :func:`give_up_text`);
        default: a ``RuntimeError`` with :func:`give_up_text`.

    Raises
    ------
    BaseException
        The exception ``fn`` raised in a worker (itself, or a ``RuntimeError`` with its text if it cannot be
        pickled), or the one ``give_up`` returned.  The workers are ended in any case.
    """
    _Pool(jobs, fn, n, on_result, on_death, describe, say, name, give_up).run()
