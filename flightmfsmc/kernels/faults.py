"""The input faults' step and their start, as plain functions over state arrays (compiled).

What :class:`flightmfsmc.faults.FaultSet` does at each plant step (``transform``) and at a fault's
start (``fire``) to the actuator positions, for the compiled closed loop: each input ``i`` of run
``r`` has an effectiveness ``gain`` (the product of its factors, ``-1`` reversed, ``0`` floating),
a stuck flag and value, and a transport-delay line (:func:`~.ring.ring_push_pop`: ``dlen`` values from
``dhead``; ``dlen = 0``: none).  :func:`fault_transform` gives the plant ``gain * delayed(d)`` (the held value
when stuck) and the position sensor ``d`` (the held value when stuck), the float operations of
``FaultSet.transform`` in its order; :func:`fault_start` starts one stuck or delay fault the way
``FaultSet.fire`` does.  What the faults change that does not depend on the run's trajectory (the
gains, the actuator limits, the plant's matrices, the logged effectiveness) is worked out once by
the caller, with ``FaultSet`` itself.  Units: those of the inputs (rad), plant steps.  Imports
nothing of the package.
"""
from __future__ import annotations

from .jit import inline_kernel, kernel
from .ring import ring_push_pop

__all__ = ["OP_STUCK_AT", "OP_STUCK_HERE", "OP_DELAY", "fault_transform", "fault_start"]

#: a fault started by :func:`fault_start`: stuck at a given value, stuck where the surface is, extra delay
OP_STUCK_AT, OP_STUCK_HERE, OP_DELAY = 0, 1, 2


@inline_kernel
def fault_transform(Da, Dp, Dpl, gain, stk, stv, dbuf, dhead, dlen, r):
    """Run ``r``'s plant inputs ``Dpl[r]`` and sensed positions ``Dp[r]`` from its actuator positions ``Da[r]``.

    Parameters (R runs along the leading axis, m inputs)
    ----------
    Da : ndarray, shape (R, m)
        Actuator positions ``d[k+1]`` (input unit).
    Dp, Dpl : ndarray, shape (R, m)
        Row ``r`` written: what the position sensors read and what the plant receives over the step.
    gain : ndarray, shape (R, m)
        Effectiveness factor of each input (1 when healthy).
    stk, stv : ndarray, shapes (R, m) int64 and (R, m)
        Stuck flag and held value of each input.
    dbuf, dhead, dlen : ndarray, shapes (R, m, cap), (R, m) int64, (R, m) int64
        Delay lines: ``dlen`` values from ``dhead`` (cyclic, ``cap >= dlen + 1``); this step's position
        is appended and the oldest taken (``deque.append`` then ``popleft``).
    r : int
    """
    for i in range(Da.shape[1]):
        if stk[r, i] != 0:
            Dpl[r, i] = stv[r, i]
            Dp[r, i] = stv[r, i]
            continue
        v = Da[r, i]
        n = dlen[r, i]
        if n > 0:
            v, dhead[r, i] = ring_push_pop(dbuf[r, i], dhead[r, i], n, v)
        Dpl[r, i] = gain[r, i] * v
        Dp[r, i] = Da[r, i]


@kernel
def fault_start(kind, i, samples, value, Da, stk, stv, dbuf, dhead, dlen, r):
    """Start one stuck or delay fault on input ``i`` of run ``r`` (``FaultSet.fire``).

    ``OP_STUCK_AT``: held at ``value``; ``OP_STUCK_HERE``: held where the actuator is (``Da[r, i]``);
    ``OP_DELAY``: ``samples`` more steps of delay -- a new line full of the actuator's position, or the
    line's newest value repeated (``deque.extend``).  Arrays as in :func:`fault_transform`.
    """
    if kind == OP_STUCK_AT:
        stk[r, i] = 1
        stv[r, i] = value
    elif kind == OP_STUCK_HERE:
        stk[r, i] = 1
        stv[r, i] = Da[r, i]
    else:
        cap = dbuf.shape[2]
        n = dlen[r, i]
        if n == 0:
            dhead[r, i] = 0
            fill = Da[r, i]
        else:
            fill = dbuf[r, i, (dhead[r, i] + n - 1) % cap]
        h = dhead[r, i]
        for t in range(samples):
            dbuf[r, i, (h + n + t) % cap] = fill
        dlen[r, i] = n + samples
