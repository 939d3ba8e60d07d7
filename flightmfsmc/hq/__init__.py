"""Handling-quality scoring against the MIL-F-8785C lateral-directional criteria.

Owns the Level tables of MIL-F-8785C (roll-mode time
constant, Dutch roll minimums with the ``w_nd^2 |phi/beta|_d > 20`` raise,
spiral time to double, time to bank, equivalent time delay) and the functions
that put numbers through them: the open-loop modes of a lateral linear model
(:func:`open_loop_hq`, modes from :func:`flightmfsmc.linearize.open_loop_modes`),
low-order equivalent system (LOES) fits of closed-loop frequency responses
(:func:`fit_roll_loes`, :func:`fit_second_order_loes`), frequency responses
from a state-space model or from a sweep run's time history, closed-loop
scoring of any scenario by a frequency-sweep run on one channel
(:func:`closed_loop_hq_from_run`), time to bank (:func:`time_to_bank`) and the
table written by ``flightmfsmc hq`` (:func:`hq_report`).

Levels are integers: 1, 2, 3, or 4 for "worse than Level 3".  A value exactly
on a table boundary meets that Level (maximums are ``<=``, minimums ``>=``).
Class is one of ``"I", "II", "II-C", "II-L", "III", "IV"`` and the flight-phase
category one of ``"A", "B", "C"``.  Where the tables split Class II into II-C
(carrier) and II-L (land), plain ``"II"`` is read as II-L (land-based business
jets, the aircraft of this testbed).

One module per concept, each importing only those before it in this list:
:mod:`~flightmfsmc.hq.criteria` (the tables and Level lookups),
:mod:`~flightmfsmc.hq.frequency_response`, :mod:`~flightmfsmc.hq.loes` (the fits),
:mod:`~flightmfsmc.hq.open_loop` (modes of a linear model),
:mod:`~flightmfsmc.hq.experiments` (the sweep and bank runs that measure a closed loop) and
:mod:`~flightmfsmc.hq.report` (the table and its files).  This package re-exports their public
names; it must not import matplotlib (figures are drawn by
:mod:`flightmfsmc.plotting` from the arrays returned here) nor jsbsim (JSBSim
runs go through :func:`flightmfsmc.runner.run_scenario`), nor parse command
lines.
"""
from __future__ import annotations

from .criteria import (CATEGORIES, CLASSES, DUTCH_ROLL_MIN_L1, DUTCH_ROLL_MIN_L2, DUTCH_ROLL_MIN_L3, DUTCH_ROLL_RAISE,
                       DUTCH_ROLL_RAISE_THRESHOLD, LEVEL_WORSE_THAN_3, ROLL_TAU_MAX_S, SPEC, SPIRAL_T2_MIN_S,
                       TIME_DELAY_MAX_S, TIME_TO_BANK, check_category, check_class, dutch_roll_criteria,
                       dutch_roll_level, dutch_roll_limits, roll_mode_level, roll_mode_limits, spiral_level,
                       time_delay_level, time_to_bank_level, time_to_bank_requirement)
from .frequency_response import frequency_response_from_log, frequency_response_from_ss
from .loes import (LOES_BAND_RADPS, LOES_COST_ACCEPTABLE, LOES_COST_GOOD, PHASE_WEIGHT, fit_roll_loes,
                   fit_second_order_loes)
from .open_loop import dutch_roll_phi_beta, open_loop_hq
from .experiments import closed_loop_hq_from_run, closed_loop_time_to_bank, time_to_bank
from .report import ROW_KEYS, HQReport, hq_report, write_hq_files

__all__ = ["CLASSES", "CATEGORIES", "LEVEL_WORSE_THAN_3", "ROLL_TAU_MAX_S", "DUTCH_ROLL_MIN_L1",
           "DUTCH_ROLL_MIN_L2", "DUTCH_ROLL_MIN_L3", "DUTCH_ROLL_RAISE", "DUTCH_ROLL_RAISE_THRESHOLD",
           "SPIRAL_T2_MIN_S", "TIME_TO_BANK", "TIME_DELAY_MAX_S", "PHASE_WEIGHT", "LOES_BAND_RADPS",
           "LOES_COST_GOOD", "LOES_COST_ACCEPTABLE", "SPEC", "roll_mode_limits", "roll_mode_level",
           "dutch_roll_limits", "dutch_roll_criteria", "dutch_roll_level", "spiral_level",
           "time_to_bank_requirement", "time_to_bank_level", "time_delay_level", "dutch_roll_phi_beta",
           "open_loop_hq", "frequency_response_from_ss", "frequency_response_from_log", "fit_roll_loes",
           "fit_second_order_loes", "time_to_bank", "closed_loop_hq_from_run", "closed_loop_time_to_bank",
           "HQReport", "ROW_KEYS", "write_hq_files", "hq_report", "check_class", "check_category"]
