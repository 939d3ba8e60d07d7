"""Ctrl-C and SIGTERM delivered where a run can act on them, never in the middle of writing it.

Owns :func:`deferred_interrupts`, a context manager under which SIGINT and
SIGTERM are recorded instead of raised, and :func:`take_interrupt`, which the
simulation loop polls to stop at a step boundary.  A run started inside the
block therefore stops at the step where the signal arrived and its log,
``summary.json`` and figures are written whole; the signal is then raised as
:class:`KeyboardInterrupt` when the outermost block ends (so a command that
runs many scenarios stops too).  It must not decide
what an interrupt means for a run (the simulation loop does) or how it is
reported (the command line does).
"""
from __future__ import annotations

import contextlib
import signal
import threading

__all__ = ["deferred_interrupts", "take_interrupt"]

_state = {"depth": 0, "pending": False, "taken": False}


def _record(signum, frame):
    _state["pending"] = True


def take_interrupt():
    """True (once) when a deferred SIGINT or SIGTERM is waiting; the caller then acts on it.

    The outermost :func:`deferred_interrupts` block still raises when it ends,
    so a caller that runs one scenario after another stops after the one the
    signal ended.
    """
    if _state["pending"]:
        _state["pending"] = False
        _state["taken"] = True
        return True
    return False


@contextlib.contextmanager
def deferred_interrupts():
    """Defer SIGINT and SIGTERM to the end of the block (re-entrant; main thread only).

    Outside the main thread, where Python cannot install signal handlers, and
    in a process that ignores SIGINT (a sweep's or fleet's worker, which its
    parent stops with SIGTERM), the block runs unchanged.

    Raises
    ------
    KeyboardInterrupt
        On leaving the outermost block, when a signal arrived inside it
        (whether or not a simulation loop took it).
    """
    if threading.current_thread() is not threading.main_thread() or signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        yield     # no handlers here; a process that ignores Ctrl-C (a sweep's worker) keeps its own SIGTERM
        return
    outer = _state["depth"] == 0
    if outer:
        _state["pending"] = _state["taken"] = False
        previous = {s: signal.signal(s, _record) for s in (signal.SIGINT, signal.SIGTERM)}
    _state["depth"] += 1
    try:
        yield
    finally:
        _state["depth"] -= 1
        if outer:
            for s, h in previous.items():
                signal.signal(s, h)
    if outer and (_state["pending"] or _state["taken"]):
        _state["pending"] = _state["taken"] = False
        raise KeyboardInterrupt
