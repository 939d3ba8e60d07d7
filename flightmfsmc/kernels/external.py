"""The step of a plant that is not compiled, as a C function pointer the compiled closed loop calls.

Owns :data:`PLANT_STEP` (the C signature ``int64 step(int64 r)``) and :func:`plant_step_pointer`,
which wraps a Python function ``step(r) -> int`` in it (a linear plant's loop gets ``None`` instead,
and is compiled without the call).  The closed loop calls the
pointer in place of the linear plant step (about 0.13 us a call, measured, against about 1 us for a
``numba.objmode`` block); the Python function advances the plant of run ``r`` from and into the
loop's own arrays.  This module knows no plant and imports nothing of the package.
"""
from __future__ import annotations

import ctypes

__all__ = ["PLANT_STEP", "plant_step_pointer"]

#: ``int64 step(int64 r)``: advance run ``r``'s plant one step; 0, or a code that stops the run
PLANT_STEP = ctypes.CFUNCTYPE(ctypes.c_int64, ctypes.c_int64)


def plant_step_pointer(step):
    """``step(r) -> int`` as a :data:`PLANT_STEP` pointer the compiled loop can call.

    ``step`` must not raise: an exception in a C callback does not reach the caller (ctypes prints it
    and returns 0), so it catches what the plant raises, keeps it and returns a non-zero code.  Keep
    the returned object alive for as long as compiled code may call it.
    """
    return PLANT_STEP(step)

