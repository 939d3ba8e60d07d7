"""A transport delay as a ring buffer: the one delay line of the sensors and of the faults (compiled).

Owns :func:`ring_push_pop`, a line of ``n`` values held from ``head`` in a cyclic array of capacity
``cap >= n + 1``: a new value is appended behind the newest and the oldest taken (``deque.append``
then ``popleft``), so the value out is the one pushed ``n`` steps earlier.  How a line is filled when
it starts (the first sample, or the surface's position) is its caller's.  Imports nothing of the
package.
"""
from __future__ import annotations

from .jit import inline_kernel

__all__ = ["ring_push_pop"]


@inline_kernel
def ring_push_pop(line, head, n, x):
    """``x`` appended to the ``n`` values of ``line`` (1-d) held from ``head``, the oldest taken.

    Returns ``(oldest, new head)``; ``n >= 1`` and ``line.shape[0] >= n + 1``.
    """
    cap = line.shape[0]
    line[(head + n) % cap] = x
    return line[head], (head + 1) % cap
