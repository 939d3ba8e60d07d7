"""Compiled kernels: each law, filter, actuator and linear plant step written once.

Plain functions over float arrays and scalars, compiled with ``numba.njit(cache=True)``
(:mod:`.jit`); with ``NUMBA_DISABLE_JIT=1`` the same code runs as plain Python.  The classes users
see (``SisoMfsmcLaw``, ``MimoMfsmcLaw``, ``PidLaw``, ``SmcLaw``, the LQR and INDI controllers,
``Actuator``, ``LinearPlant``, the thesis's example plants, the command filters, the sensors, ``FaultSet``) are thin wrappers over them, and the batched
engine's closed loop (:mod:`.closed_loop`) is built from the same functions, so a single run and a
batch of runs do the same float operations.  This package imports nothing from the rest of
``flightmfsmc``.

Modules: :mod:`.mfsmc` (the SISO MFSMC law step, thesis 3.148-3.153, 3.228-3.237), :mod:`.mimo`
(the coupled-B MIMO MFSMC law step, thesis 3.205-3.210), :mod:`.pid`, :mod:`.smc`, :mod:`.lqr` and
:mod:`.indi` (the baselines' steps: PID, model-based SMC, LQR servo, INDI), :mod:`.actuator`
(first-order lag with rate and position limits), :mod:`.linear` (ZOH linear plant step), :mod:`.examples` (the thesis's example nonlinear systems and their RK4 step),
:mod:`.filters` (first- and second-order command filters, thesis 3.3.3/3.3.4), :mod:`.sensors` (the
sensor chain, the acceleration sources and the synchroniser), :mod:`.faults` (the input faults' step and
start), :mod:`.ring` (the delay line both use), :mod:`.inverse` (the
closed-form inverse of the MIMO law's and INDI's ``B_hat``), :mod:`.gust` (the Dryden gust filters), :mod:`.closed_loop` (N runs of plant, actuators, faults, sensors, filters, turn coordination and
every law with on-the-fly metrics) and
:mod:`.external` (the C call back through which the closed loop steps a plant written in Python).
"""
from __future__ import annotations

from .jit import JIT_DISABLED

__all__ = ["JIT_DISABLED"]
