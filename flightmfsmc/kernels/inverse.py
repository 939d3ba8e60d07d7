"""The inverse of a 1 x 1 or 2 x 2 matrix in closed form (compiled): the ``B_hat`` inverse of the MIMO law and
INDI.

Owns :func:`invert_small`, which the laws' Python classes (``MimoMfsmcLaw.set_B_hat``,
``IndiController``) and the compiled closed loop (an online identification replaces ``B_hat`` every
step) call, so both invert with the same float operations.  Larger matrices are the caller's (numpy's
LAPACK inverse; the compiled loop never inverts them).  Imports nothing of the package.
"""
from __future__ import annotations

from .jit import kernel

__all__ = ["invert_small"]


@kernel
def invert_small(A, out):
    """``out = A^-1`` of a 1 x 1 or 2 x 2 matrix in closed form: ``1/a``; ``[[d, -b], [-c, a]] / det`` with
    ``det = a d - b c``, each entry one division.  Returns 0, or 1 when ``det`` is exactly zero (``out`` left
    as it was).  ``A`` and ``out`` must not be the same array.  Other sizes: 2 (the caller inverts)."""
    m = A.shape[0]
    if m == 1:
        if A[0, 0] == 0.0:
            return 1
        out[0, 0] = 1.0 / A[0, 0]
        return 0
    if m != 2:
        return 2
    a, b, c, d = A[0, 0], A[0, 1], A[1, 0], A[1, 1]
    det = a * d - b * c
    if det == 0.0:
        return 1
    out[0, 0] = d / det
    out[0, 1] = -b / det
    out[1, 0] = -c / det
    out[1, 1] = a / det
    return 0
