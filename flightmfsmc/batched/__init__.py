"""Batched engine: N runs of a plant and its controller on the compiled closed loop.

Owns :func:`simulate_batched` (N runs of a linear state-space plant, first-order actuators with rate and
position limits and one :class:`~flightmfsmc.controllers.mfsmc.SisoMfsmcLaw` per channel, the thesis
estimator on or off, online identification off, or one PID baseline law per channel
(:mod:`flightmfsmc.controllers.pid`, its gains from each run's own effectiveness), or one law over all
channels -- the coupled-B MIMO MFSMC law, the LQR servo, INDI with a constant B_hat or the model-based
SMC (its channels coupled through the model's B), built per run by the single-run builder on the run's
own plant (:func:`whole_controller`) --, advanced together in resumable chunks by
:func:`flightmfsmc.kernels.closed_loop.closed_loop_chunk`, over the cores when there are many), the
per-run description :class:`RunSpec` read from a resolved scenario configuration (:func:`run_spec`), the
rule that scales a plant's input matrix per run (:func:`scale_input_matrices`), the summaries of
``summary.json`` from the loop's on-the-fly metrics and the test :func:`unsupported` that says which
scenarios it cannot reproduce.  It also flies single runs of any other built plant, stepped through
Python at every step (a JSBSim aircraft, an example or plug-in plant, a linear plant under online
identification), with the SISO MFSMC laws -- their online identification and zero tuning included,
whose engagement is the built controller's own -- from :func:`external_spec` (the test:
:func:`unsupported_external`).  It reproduces :func:`flightmfsmc.simulation.simulate` operation by
operation (the same step kernels, discretization, step order, timing, stop rules and messages),
keeps no time histories unless asked, and must not change the single-run loop or the scenario files
it reads; the plant and controller objects of an external run it advances only as that loop would.

Two modules, the second importing the first: :mod:`~flightmfsmc.batched.spec` (which runs the
compiled loop can fly, and the description of one run) and :mod:`~flightmfsmc.batched.engine` (the
runs advanced together, their logs and summaries).  This package re-exports their public names.
"""
from __future__ import annotations

from .spec import (AMPLITUDE_FIELDS, INACTIVE, KNOWN_KEYS, LAW_KINDS, LAW_OF_TYPE, METRICS, NEUTRAL, TOP_KEYS,
                   WHOLE_CONTROLLERS, ZERO_DIVISION, ChannelSpec, RunSpec, exact_key,
                   external_spec, pid_law, run_spec, unsupported, unsupported_external, whole_controller)
from .engine import BatchResult, coordination_arrays, log_columns, simulate_batched, simulate_spec

__all__ = ["ZERO_DIVISION", "AMPLITUDE_FIELDS", "KNOWN_KEYS", "LAW_KINDS", "LAW_OF_TYPE", "WHOLE_CONTROLLERS",
           "TOP_KEYS", "NEUTRAL", "METRICS", "INACTIVE", "exact_key", "unsupported", "unsupported_external",
           "ChannelSpec", "RunSpec", "run_spec", "external_spec", "coordination_arrays", "pid_law",
           "whole_controller", "BatchResult", "simulate_batched", "simulate_spec",
           "log_columns"]
