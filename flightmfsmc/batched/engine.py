"""The batched engine: N run descriptions advanced together on the compiled closed loop, and their results.

Owns :func:`simulate_batched` (runs of equal signature grouped, each group one engine), the single
run :func:`simulate_spec`, :class:`BatchResult` and the names of a kept block's rows
(:func:`log_columns`).  The engine lays the runs' descriptions (:mod:`.spec`) out as the arrays of
:func:`flightmfsmc.kernels.closed_loop.closed_loop_chunk` -- per-run ZOH of the plants, actuators, laws,
references and their filters, identification, coordination --, calls it chunk by chunk (a plant
stepped through Python through a C call back), pauses for zero tuning's engagement (the built
controller's own), streams the kept logs, and builds ``summary.json``'s metrics from the loop's
on-the-fly accumulators.  It reproduces :func:`flightmfsmc.simulation.simulate` operation by
operation (the same step kernels, discretization, step order, timing, stop rules and messages); it
must not change the single-run loop, and advances the plant and controller objects of an external
run only as that loop would.
"""
from __future__ import annotations

import copy
import ctypes
import functools
import math
import struct
import threading
from dataclasses import dataclass

import numpy as np

from .. import commands
from ..actuators import Actuator
from ..controllers.mfsmc import SisoMfsmcLaw
from ..controllers import pid as pid_controller
from ..discretize import one_blas_thread, zoh
from ..faults import MATRIX_FAULTS, FaultSet
from ..sensors import build_suite, floor_error, refill_normals, signal_rng
from ..identification import NOT_FINITE
from ..scenario import build_reference
from ..simulation import code_error, column_names, gain_pairs, not_outputs, stop_reason
from ..kernels.closed_loop import (DONE, FILTER_FIRST, FILTER_NONE, FILTER_SECOND, MF_DU2, MF_HI, MF_LO, MF_MAXDU,
                                  MF_MAXDU_LATE, MF_MAXE, MF_MAXU, MF_PHIMAX, MF_PHIMIN, MF_POS_THR, MF_RATE_THR,
                                  MF_SGN, MF_SUM_E2, MF_TV, MF_TV_AFTER, MF_TV_LP, MF_TV_LPA, MF_Y_OS, MF_YF,
                                  MI_ANY90, MI_CNT, MI_CNT_E, MI_DU_FIN, MI_K_HI, MI_K_LAST, MI_K_LO, MI_K_OUT,
                                  MI_N_IN, MI_N_OK, MI_N_OK_IN, MI_POS_HIT, MI_POS_HIT_AFTER, MI_RATE_HIT,
                                  MI_RATE_HIT_AFTER, MI_UFIN, MI_UFIN_AFTER, N_MF, N_MI, REF_COMMON, REF_SIGNAL,
                                  RUNNING, PAUSED, STOPPED_BOUND, STOPPED_ID_NOT_FINITE, STOPPED_RAISED,
                                  STOPPED_ZERO_DIVISION, ID_ONLINE, ID_ZERO_TUNING, LAW_INDI,
                                  LAW_LQR, LAW_MFSMC, LAW_MIMO,
                                  LAW_PID, LAW_SMC, SMC_LOGGED, COORD_LINEAR, COORD_NONLINEAR, CI_BETA,
                                  CI_BETADOT, CI_P, CI_PHI, CI_Q, CI_R, CI_THETA, CI_VT, closed_loop_chunk,
                                  closed_loop_chunk_parallel, closed_loop_one, check_block, filter_max_abs,
                                  log_width)
from ..kernels.examples import WORK as EXAMPLE_WORK
from ..kernels.external import plant_step_pointer
from ..kernels.gust import DRAWS_PER_STEP, N_GS, dryden_next, dryden_reset
from ..kernels.faults import OP_DELAY, OP_STUCK_AT, OP_STUCK_HERE
from ..kernels.sensors import measure_call
from ..kernels.linear import affine_terms, linear_output
from ..kernels.mfsmc import D_B_HAT, N_DIAG, N_PARAMS, N_STATE
from ..kernels.pid import N_DIAG as PID_N_DIAG, N_PARAMS as PID_N_PARAMS, pid_parameters
from ..kernels import indi as indi_kernel, lqr as lqr_kernel, mimo as mimo_kernel, smc as smc_kernel
from .spec import (AMPLITUDE_FIELDS, LAW_OF_TYPE, ZERO_DIVISION, exact_key, pid_law,
                   whole_controller)


__all__ = ["coordination_arrays", "BatchResult", "simulate_batched", "simulate_spec", "log_columns",
           "log_columns_stride"]


def _matrix_faulted(spec):
    """Whether run ``spec`` has a fault of the plant's matrices (:data:`flightmfsmc.faults.MATRIX_FAULTS`)."""
    return any(f["type"] in MATRIX_FAULTS for f in spec.faults)


def _smc_arrays(ctrls, C):
    """The closed loop's SMC arrays (:func:`flightmfsmc.kernels.closed_loop.closed_loop_chunk`, ``smc``) of
    the built controllers of N runs (:class:`~flightmfsmc.controllers.smc.SmcController`): per channel its
    law's constants and model row, the measurements of its states and of the other inputs it counts as a
    known disturbance (the same in every run of a batch), and the coupling."""
    N, K = len(ctrls), smc_kernel
    plan0 = ctrls[0].plan
    nx = [len(p[2]) for p in plan0]
    nd = [len(p[3]) for p in plan0]
    for ctrl in ctrls:
        if [len(p[2]) for p in ctrl.plan] != nx or [[i for i, _ in p[3]] for p in ctrl.plan] != \
                [[i for i, _ in p[3]] for p in plan0] or [p[2] for p in ctrl.plan] != [p[2] for p in plan0]:
            raise ValueError("the runs of one batch feed the model-based SMC different measurements (their "
                             "models differ in structure); run them in separate sweeps")
    nf, ndm = max(1, max(nx)), max(1, max(nd))
    sp, sf = np.zeros((N, C, K.N_PARAMS)), np.zeros((N, C, nf))
    six, sdi = np.zeros((C, nf), dtype=np.int64), np.zeros((C, ndm), dtype=np.int64)
    sdb = np.zeros((N, C, ndm))
    for c, p in enumerate(plan0):
        six[c, :nx[c]] = p[2]
        sdi[c, :nd[c]] = [i for i, _ in p[3]]
    inverse = ctrls[0].coupling == "inverse"
    sbinv, sbown = np.zeros((N, C, C)), np.zeros((N, C))
    dg = np.zeros((N, SMC_LOGGED * C))
    for r, ctrl in enumerate(ctrls):
        for c, (law, p) in enumerate(zip(ctrl.laws, ctrl.plan)):
            sp[r, c] = K.smc_parameters(law.dt, law.lam, law.eta, law.F, law.phi, law.beta, law.use_sign)
            sf[r, c, :len(law.f)] = law.f
            sdb[r, c, :nd[c]] = [b for _, b in p[3]]
            dg[r, SMC_LOGGED * c + K.N_DIAG] = ctrl.b_own[c]       # the model's b_ii, logged after the law's
        sbown[r] = ctrl.b_own
        if inverse:
            sbinv[r] = ctrl.B_inv
    return (sp, sf, np.zeros((N, C, K.N_STATE)), np.zeros((N, C, nf)), six, np.array(nx, dtype=np.int64), sdi, sdb,
            np.array(nd, dtype=np.int64), np.array([1 if inverse else 0], dtype=np.int64), sbinv, sbown,
            np.zeros((N, C)), dg)


def _pid_arrays(law):
    """``(params, diagnostics at reset)`` rows of a :class:`~flightmfsmc.controllers.pid.PidLaw` in the
    closed loop's law arrays: its constants (:func:`~flightmfsmc.kernels.pid.pid_parameters`), and its
    ``b`` after the law's own diagnostics (the value logged in its ``b_hat`` column)."""
    p = np.zeros(N_PARAMS)
    p[:PID_N_PARAMS] = pid_parameters(law.dt, law.K_p, law.K_i, law.K_d, law.T_f, law.b, law.feedforward, law.limit,
                                      law.anti_windup)
    diag = np.zeros(N_DIAG)
    diag[PID_N_DIAG] = law.b
    return p, diag


def _zoh_many(As, Bs, dt):
    """:func:`flightmfsmc.discretize.zoh` of many ``(A, B)`` of equal shapes, as a list of ``(Ad, Bd)``.

    One call of ``scipy.linalg.expm`` on the stacked Van Loan matrices.  This relies on scipy
    (>= 1.9) applying its 2-D algorithm to each slice on its own, so that every result is the one
    :func:`zoh` gives (read in scipy's source; the parity tests compare runs with different B
    against single runs bit for bit).  The guard here compares the first pair only: on a
    difference every pair goes through :func:`zoh` itself.
    """
    first = zoh(As[0], Bs[0], dt)
    if len(As) == 1:
        return [first]
    from scipy.linalg import expm

    A = np.array(As, dtype=float)
    B = np.array(Bs, dtype=float)
    k, n, m = A.shape[0], A.shape[1], B.shape[2]
    M = np.zeros((k, n + m, n + m))
    M[:, :n, :n] = A
    M[:, :n, n:] = B
    # tiny LAPACK calls, one per model: threaded, each woke OpenBLAS's workers, which spin (on a loaded machine the
    # set-up of 10,000 models took 3-14 s instead of 0.6 s)
    with one_blas_thread():
        E = expm(M * dt)
    if not (np.array_equal(E[0, :n, :n], first[0]) and np.array_equal(E[0, :n, n:], first[1])):
        return [first] + [zoh(a, b, dt) for a, b in zip(As[1:], Bs[1:])]  # pragma: no cover
    return [first] + [(E[i, :n, :n], E[i, :n, n:]) for i in range(1, k)]


# ---------------------------------------------------------------- references
class _CommonRef:
    """Every run of the batch has the same command: one trajectory, computed by the single-run code."""

    vector = False

    def __init__(self, cmd, cdt, n_ctrl, n_mag, file, key):
        ref = build_reference(cmd, cdt, file, key)
        self.traj = np.ascontiguousarray(ref.trajectory_array(n_ctrl, cdt))
        y = ref.trajectory_array(n_mag, cdt)[:, 0] if n_mag != n_ctrl else self.traj[:, 0]
        self.auto_magnitude = float(np.max(np.abs(y)))


class _VectorRef:
    """Runs differ only in their signals' amplitudes: the single-run signal code on amplitude arrays, the
    filter step of :mod:`flightmfsmc.kernels.filters` in the compiled loop.

    Signals are evaluated on chunks of controller steps with the amplitudes as arrays (the
    broadcasting does the same float operations as the scalar code).
    """

    vector = True

    def __init__(self, cmds, cdt, file, key):
        base = cmds[0]
        comps = []
        for p, sig in enumerate(base["signals"]):
            cls = commands.SIGNAL_TYPES[sig["type"]]
            amp = AMPLITUDE_FIELDS[sig["type"]]
            kw = {k: v for k, v in sig.items() if k != "type"}
            kw[amp] = np.array([float(c["signals"][p][amp]) for c in cmds])
            comps.append(cls(**kw))
        self.signal = commands.SignalSum(comps)
        f = build_reference(base, cdt, file, key).filter
        self.cdt = cdt
        self.n = len(cmds)
        self.kind, self.fpar = _filter_constants(f)
        u0 = np.broadcast_to(np.asarray(self.signal.value_before(0.0), dtype=float), (self.n,))
        self.fst0 = np.zeros((self.n, 2))
        if self.kind == FILTER_FIRST:
            self.fst0[:, 0] = f.gain * u0
        elif self.kind == FILTER_SECOND:
            self.fst0[:, 0] = f.dc_gain * u0

    def samples(self, kc0, n):
        """``(N, n, 3)``: the signal, its first and second derivative at controller steps ``kc0 .. kc0 + n - 1``."""
        t = (np.arange(kc0, kc0 + n) * self.cdt)[:, None]
        s = self.signal
        out = np.empty((self.n, n, 3))
        for i, fn in enumerate((s.value, s.d1, s.d2)):
            out[:, :, i] = np.broadcast_to(fn(t), (n, self.n)).T
        return out

    def max_abs_value(self, n, chunk=4096):
        """Largest ``|y_d|`` over the first ``n`` controller steps (a fresh pass of the filter)."""
        fst = self.fst0.copy()
        m = np.zeros(self.n)
        for k0 in range(0, n, chunk):
            smp = self.samples(k0, min(chunk, n - k0))
            filter_max_abs(self.kind, self.fpar, np.ascontiguousarray(smp[:, :, 0]),
                           np.ascontiguousarray(smp[:, :, 1]), fst, m)
        return m


def _filter_constants(f):
    """The filter kind and constants of :func:`flightmfsmc.kernels.closed_loop.closed_loop_chunk`."""
    p = np.zeros(9)
    if f.order == 0:
        return FILTER_NONE, p
    if f.order == 1:
        p[:4] = (f.gain, f.tau_s, f._a, f._b)
        return FILTER_FIRST, p
    p[:] = f.coefficients()
    return FILTER_SECOND, p


# ---------------------------------------------------------------- the engine
@dataclass
class BatchResult:
    """What :func:`simulate_batched` returns for one run.

    Attributes
    ----------
    summary : dict
        As ``summary.json`` of :func:`flightmfsmc.runner.run_scenario` (``status``, ``reason``,
        ``t_stop_s``, ``t_final_s``, ``channels``); a run that logged no row has every
        channel metric ``None``, as in a single run.
    log : pandas.DataFrame or None
        The full log (the single-run columns) when this run's history was asked for.
    decimated : dict or None
        ``{signal: ndarray}`` sampled every ``history_every`` plant steps (``t_s`` included), NaN
        after the run stopped.
    error : BaseException or None
        What the code of a plant stepped through Python, or a controller's engagement, raised that stopped the
        run and is not a result of the flight (:func:`flightmfsmc.simulation.code_error`), its traceback kept.
    """

    summary: dict
    log: object = None
    decimated: dict | None = None
    error: BaseException | None = None


def _f(x):
    x = float(x)
    return x if math.isfinite(x) else None


def _use_parallel(N, parallel):
    if parallel is not None:
        return bool(parallel) and N > 1
    # the thread pool of numba's parallel loops is started from the main thread only (a sweep's worker
    # threads run their batches on one core each)
    return N > 1 and threading.current_thread() is threading.main_thread()


def _widened(buf, width):
    """A buffer of normal draws grown to ``width`` along its last axis, the draws in it kept in place."""
    grown = np.zeros(buf.shape[:-1] + (width,))
    grown[..., :buf.shape[-1]] = buf
    return grown


_COORD_INDEX = {"phi": CI_PHI, "p": CI_P, "vt": CI_VT, "theta": CI_THETA, "q": CI_Q, "r": CI_R, "beta": CI_BETA,
                "betadot": CI_BETADOT}


def coordination_arrays(chans, q):
    """The closed loop's ``coord`` arrays of the channels' :class:`~flightmfsmc.coordination.Coordination`
    (measurement indices as the controller's: outputs, then inputs, so ``< q`` is an output), or ``None``
    when no channel is coordinated."""
    coords = [ch.coordination for ch in chans]
    if all(c is None for c in coords):
        return None         # (the loop is passed an absent block)
    width = max([1] + [max(len(c.phidot_row), len(c.betadot_row)) for c in coords if c is not None])
    kind, ix, cp = np.zeros(len(chans), dtype=np.int64), np.full((len(chans), len(_COORD_INDEX)), -1, np.int64), \
        np.zeros((len(chans), 2))
    ri, rw = np.zeros((len(chans), 2, width), dtype=np.int64), np.zeros((len(chans), 2, width))
    rn = np.zeros((len(chans), 2), dtype=np.int64)
    for c, co in enumerate(coords):
        if co is None:
            continue
        kind[c] = COORD_LINEAR if co.g_over_v is not None else COORD_NONLINEAR
        for name, i in co.index.items():
            ix[c, _COORD_INDEX[name]] = i
        cp[c] = (co.g_over_v if co.g_over_v is not None else 0.0, co.k_beta)
        for t, row in enumerate((co.phidot_row, co.betadot_row)):
            rn[c, t] = len(row)
            for j, (i, w) in enumerate(row):
                ri[c, t, j], rw[c, t, j] = i, w
    return kind, ix, cp, ri, rw, rn


class _Engine:
    """One lock-step batch (runs of equal :meth:`RunSpec.signature`) on the compiled closed loop."""

    def __init__(self, specs, keep=(), history_every=0, chunk_steps=None, parallel=None):
        s0 = specs[0]
        self.specs = specs
        self.N = N = len(specs)
        self.dt = dt = s0.dt_s
        self.every = every = s0.controller_every
        self.cdt = cdt = dt * every
        self.n_steps = int(round(s0.t_final_s / dt))
        self.n_ctrl = self.n_steps // every + 1
        self.n_mag = int(round(s0.t_final_s / cdt)) + 1
        self.transient = s0.transient_s
        self.file = s0.file
        self.in_names, self.out_names = list(s0.input_names), list(s0.output_names)
        n, m, q = len(s0.state_names), len(s0.input_names), len(s0.output_names)
        self.n, self.m, self.q = n, m, q
        chans = s0.channels
        self.C = C = len(chans)
        self.ids = np.arange(N)
        # a plant stepped through Python (external_spec), one per run, or the linear plants' matrices
        self.plants = [s.plant for s in specs] if s0.plant is not None else None
        self.errors = {}
        # with Dryden turbulence the plant's input is the positions and the two gusts, held over each step
        # (flightmfsmc.turbulence.TurbulentLinearPlant: B and D widened by the gust columns E and F)
        Bs = [np.hstack([s.B, s.gust[0]]) if s.gust is not None else s.B for s in specs]
        Ds = [np.hstack([s.D, s.gust[1]]) if s.gust is not None else s.D for s in specs]
        m_in = Bs[0].shape[1]
        self.Ad = np.empty((N, n, n))
        self.Bd = np.empty((N, n, m_in))
        if self.plants is None:
            # exact ZOH per distinct (A, B)
            keys = [(s.A.tobytes(), B.tobytes()) for s, B in zip(specs, Bs)]
            first = {}
            for r, key in enumerate(keys):
                first.setdefault(key, r)
            cache = dict(zip(first, _zoh_many([specs[r].A for r in first.values()],
                                              [Bs[r] for r in first.values()], dt)))
            for r, key in enumerate(keys):
                self.Ad[r], self.Bd[r] = cache[key]
        self.Cm = np.ascontiguousarray(np.stack([s.C for s in specs]), dtype=float)
        self.Dm = np.ascontiguousarray(np.stack([s.D for s in specs]), dtype=float)
        self.step_terms = affine_terms(self.Ad, self.Bd)
        self.out_terms = affine_terms(self.Cm, np.ascontiguousarray(np.stack(Ds), dtype=float))
        self.X = np.ascontiguousarray(np.stack([s.x0 for s in specs]), dtype=float)
        self.Xn = np.empty_like(self.X)
        self.Dp = np.zeros((N, m))
        self.U = np.zeros((N, m))
        self.Y = np.empty((N, q))
        zero = np.zeros((N, m_in))
        for r in range(N):                      # reset(): outputs with zero input
            if self.plants is None:
                linear_output(*self.out_terms, self.X, zero, self.Y, r)
            else:
                if _matrix_faulted(specs[r]):
                    # the plant back at its nominal matrices first (its own FaultSet's reset, as the per-step
                    # loop starts): a previous run's matrix faults stay with the plant (_plant_step)
                    own = getattr(getattr(self.plants[r], "instrumentation", None), "faults", None)
                    if own is not None:
                        own.reset()
                y = self.plants[r].reset(specs[r].seed)
                try:
                    if len(y) != q:
                        raise ValueError
                    self.Y[r] = y
                except Exception:
                    raise not_outputs(y, q, self.plants[r], "reset") from None
        # actuators
        act = [[Actuator(dt, *s.actuators[j]) for j in range(m)] for s in specs]
        self.alpha = np.array([[a.alpha for a in row] for row in act]).reshape(N, m)
        self.max_step = np.array([[a.max_step for a in row] for row in act]).reshape(N, m)
        self.pos_lim = np.array([[a.position_limit for a in row] for row in act]).reshape(N, m)
        self.max_out = np.array([s.max_abs_output for s in specs], dtype=float)
        self.max_cmd = np.array([s.max_abs_command for s in specs], dtype=float)
        # channels
        self.in_idx = np.array([s0.input_names.index(ch.input) for ch in chans], dtype=np.int64)
        self.iy = np.array([s0.output_names.index(ch.y) for ch in chans], dtype=np.int64)
        self.iyd = np.array([s0.output_names.index(ch.ydot) for ch in chans], dtype=np.int64)
        self.iydd = np.array([s0.output_names.index(ch.yddot) if ch.yddot else self.iyd[c]
                              for c, ch in enumerate(chans)], dtype=np.int64)
        # the logged effectiveness values (simulation.gain_pairs): D of a linear plant, gathered at once, or the
        # input_gain at t = 0 of a plant stepped through Python (constant: see unsupported_external); each
        # channel's own pair (its b_true) comes first
        pairs = gain_pairs(chans)
        if self.plants is None:
            oi = np.array([s0.output_names.index(o) for o, _ in pairs], dtype=np.int64)
            ii = np.array([s0.input_names.index(i) for _, i in pairs], dtype=np.int64)
            self.lgain = np.ascontiguousarray(self.Dm[:, oi, ii]).reshape(N, len(pairs))
        else:
            self.lgain = np.array([[float(p.input_gain(o, i, 0.0)) for o, i in pairs] for p in self.plants],
                                  dtype=float).reshape(N, len(pairs))
        self.b_true = np.ascontiguousarray(self.lgain[:, :C].T)
        self.cpl = self._compiled_plant(pairs)
        self.coord = coordination_arrays(chans, q)
        self._laws(specs, cdt)
        self._identification(specs)
        self._dither_block(specs)
        self._refs(specs, cdt)
        self._metrics_init(specs)
        self._faults(specs, pairs)
        self._plant_in = self.flt[1] if self.flt is not None else self.Dp     # what the plant receives
        self._gust(specs, m_in)
        self._sensors(specs)
        self.keep = sorted({int(r) for r in keep if 0 <= int(r) < N})
        self.keep_slot = np.full(N, -1, dtype=np.int64)
        for i, r in enumerate(self.keep):
            self.keep_slot[r] = i
        self.hist = {r: [] for r in self.keep}
        self.taken = {}         # run -> log rows handed over by take_history (a streamed log)
        self.history_every = int(history_every)
        if self.history_every > 0:
            ns = self.n_steps // self.history_every + 1
            self.dec_t = np.arange(ns) * self.history_every * dt
            self.dec = np.full((3 * C, ns, N), np.nan)
        else:
            self.dec = np.zeros((1, 1, 1))
        self.status = np.zeros(N, dtype=np.int64)
        self.stop_k = np.zeros(N, dtype=np.int64)
        self.rows = np.zeros(N, dtype=np.int64)
        self.bad_which = np.full(N, -1, dtype=np.int64)
        self.bad_value = np.zeros(N)
        self.results = [None] * N
        self.kfrom = np.zeros(N, dtype=np.int64)      # where each run takes up a chunk (after a pause: mid-chunk)
        self.resume = np.zeros(N, dtype=np.int64)     # 1: the controller of that step already ran
        self.n_logged_diag = int(self.ndiag.sum()) + self.n_id_diag
        self.lref = np.array([3 if ch.yddot else 2 for ch in chans], dtype=np.int64)    # references logged
        self.width = width = log_width(q, m, int(self.lref.sum()), len(pairs), self.n_logged_diag,
                                       faults=self.flt is not None, n_meas=len(self.measured_names))
        if chunk_steps is None:
            # bounded buffers: at most ~32 MiB of kept rows and of command samples per chunk
            # (and of the sensors' normal draws: two per sample of each noisy stage at most)
            per_step = 8 * (len(self.keep) * width + (N * C * 3 / every if self.vector_refs else 0)
                            + N * self.n_noisy * 2 + (N * DRAWS_PER_STEP if self.gust is not None else 0)) + 1
            chunk_steps = int(max(every, min(self.n_steps + 1, 2 ** 25 / per_step)))
        self.chunk_steps = max(every, (int(chunk_steps) // every) * every)
        self.logbuf = self._new_logbuf()
        if self.sen is not None:        # the measurement at t = 0, after the plants' reset
            self._top_up_normals(1)
            for r in range(N):
                code = measure_call(self.Y, self.Dp, *self.sen[:13], r)
                if code:
                    raise floor_error(code)
        self._diag_names = None
        if self.keep and len(log_columns(self)) != self.width:
            # before the loop writes a row this wide (a narrower buffer than its row would be overrun)
            raise RuntimeError(f"the compiled loop's row has {self.width} values, the log {len(log_columns(self))} "
                               "besides k")
        if self.plants is not None and self.cpl is None:
            # serial: the plant's step holds the GIL (a single run: the per-run function called from Python)
            self.kernel = closed_loop_one if N == 1 else closed_loop_chunk
            # the call back's reads of the inputs and writes of the outputs, through the buffers of the loop's
            # own arrays (a ctypes view of each run's input row; struct into Y's row): 0.1 and 0.16 us, against
            # 0.17 us for ndarray.tolist and 0.47 us for Y[r] = y (a list of q floats), at every plant step
            self._in_rows = [(ctypes.c_double * self.m).from_address(self._plant_in[r].ctypes.data) for r in range(N)]
            self._put_y = struct.Struct(f"{q}d").pack_into
            self._y_bytes = memoryview(self.Y).cast("B")
            self._step_pointer = plant_step_pointer(self._plant_step())    # alive as long as the engine
        else:
            self.kernel = (closed_loop_one if N == 1 else closed_loop_chunk_parallel if _use_parallel(N, parallel)
                           else closed_loop_chunk)

    def _compiled_plant(self, pairs):
        """The loop's ``cpl`` block when every run's plant offers the same compiled form (``compiled_form()``, the
        thesis's example systems: :mod:`flightmfsmc.kernels.examples`), its states put in :attr:`X`; else ``None``
        (a plant stepped through Python, or linear plants)."""
        if self.plants is None or not all(callable(getattr(p, "compiled_form", None)) for p in self.plants):
            return None
        forms = [p.compiled_form() for p in self.plants]     # after reset(): the state at t = 0
        if any(f is None for f in forms):
            return None
        f0 = forms[0]
        if any((f.kind, f.substeps, f.par.shape, f.x.shape) != (f0.kind, f0.substeps, f0.par.shape, f0.x.shape)
               for f in forms):
            return None
        self.X = np.ascontiguousarray(np.stack([f.x for f in forms]), dtype=float)
        self.Xn = np.empty_like(self.X)
        flags = np.array([f0.kind, f0.substeps, int(any(f.varying for f in forms))], dtype=np.int64)
        gidx = np.array([f0.gain_of.get(pair, -1) for pair in pairs], dtype=np.int64)
        # the input of each logged gain: a fault's factor on that input scales it (simulation's true_gains)
        gin = np.array([list(self.plants[0].input_names).index(i) for _, i in pairs], dtype=np.int64)
        return (flags, np.ascontiguousarray(np.stack([f.par for f in forms]), dtype=float),
                np.zeros((self.N, EXAMPLE_WORK * max(1, f0.x.shape[0]))), gidx, gin)

    def _plant_step(self):
        """The call back of the compiled loop, ``step(r)``: advance run ``r``'s plant stepped through Python from its
        input (``Dp[r]``, with faults what they leave of it) into ``Y[r]``; 0, or 1 with what it raised kept in
        :attr:`errors`.  A matrix fault of plant step k reaches the run's own plant (its ``set_matrices``) before
        that step.  Outputs that are not ``q`` numbers (a wrong count or values that are not numbers, in
        ``struct``'s packing; not a sequence, in the unpacking of ``y``) are a broken plant, not a diverged run: the
        TypeError of :func:`~flightmfsmc.simulation.not_outputs`, which stops the run as the per-step loop stops it
        (an error of the code, :attr:`BatchResult.error`).  The names it reads are bound once: it runs at every
        plant step."""
        steps = [p.step for p in self.plants]
        rows, errors, put, y_bytes, q = self._in_rows, self.errors, self._put_y, self._y_bytes, self.q
        matrix_steps, calls = self._matrix_steps, [0] * self.N      # plant steps called back per run

        def step(r):
            try:
                if matrix_steps:
                    k = calls[r]
                    calls[r] = k + 1
                    mats = matrix_steps.get(r, {}).get(k)
                    if mats is not None:
                        self.plants[r].set_matrices(*mats)
                y = steps[r](rows[r][:])
            except BaseException as exc:    # carried past the compiled code, worded by _results
                errors[r] = exc
                return 1
            try:
                put(y_bytes, 8 * q * r, *y)
            except Exception:
                errors[r] = not_outputs(y, q, self.plants[r], "step")
                return 1
            return 0

        return step

    # ------------------------------------------------------------ set-up
    def _new_logbuf(self):
        """A buffer for one chunk of the kept runs' rows: (n_keep, log width, columns of at least chunk steps),
        column-major per run, so a chunk's block of one run is handed to :attr:`hist` as it is (no copy) and
        each log column of it is contiguous.

        Each column is one cache line longer than a multiple of 4 KiB (:func:`log_columns_stride`): each step
        writes one value into every column, and columns a power of two apart (the default chunk of 16,384
        steps) all fall into the same cache sets, which evict one another at every step (measured on the
        thesis 3.3.4 case, 10 s, 48 log columns: the loop 2.7-3.0 ms, against 1.7-2.0 ms padded)."""
        return np.empty((max(1, len(self.keep)), self.width,
                         log_columns_stride(self.chunk_steps) if self.keep else 1))

    def _laws(self, specs, cdt):
        C, N = self.C, self.N
        cache, by_id = {}, {}

        def law(kw):
            hit = by_id.get(id(kw))             # runs made by RunSpec.with_B share their channels' dicts
            if hit is not None and hit[0] is kw:
                return hit[1]
            key = tuple(sorted((k, exact_key(v)) for k, v in kw.items()))
            if key not in cache:
                cache[key] = SisoMfsmcLaw(cdt, **kw)
            by_id[id(kw)] = (kw, cache[key])
            return cache[key]

        chans = specs[0].channels
        self.lkind = np.array([LAW_OF_TYPE.get(ch.law.get("type"), LAW_MFSMC) for ch in chans], dtype=np.int64)
        # logged diagnostics per channel: the SISO MFSMC law's 13; the PID's 6 and its b; the MIMO law's 11 and a
        # row of B_hat; the LQR's 4; INDI's 4 and a row of B_hat; the SMC's 9 and its model's b
        per = {LAW_PID: PID_N_DIAG + 1, LAW_MIMO: mimo_kernel.N_DIAG + C, LAW_LQR: lqr_kernel.N_DIAG,
               LAW_INDI: indi_kernel.N_DIAG + C, LAW_SMC: SMC_LOGGED}
        self.ndiag = np.array([per.get(k, N_DIAG) for k in self.lkind], dtype=np.int64)
        self._whole_laws(specs, cdt)
        self.lpar = np.zeros((N, C, N_PARAMS))
        self.lst = np.zeros((N, C, N_STATE))
        self.ldiag = np.zeros((N, C, N_DIAG))
        pid_cache = {}
        for c in range(C):
            if self.lkind[c] == LAW_PID:
                for r, s in enumerate(specs):
                    if s.plant is not None:     # the law built on the plant stepped through Python (its b)
                        self.lpar[r, c], self.ldiag[r, c] = _pid_arrays(s.controller.laws[c])
                        continue
                    # the gains follow the run's own effectiveness (b = 0 in the table: D[ydot, input])
                    key = (id(s.channels[c].law), s.D.tobytes(), s.actuators)
                    hit = pid_cache.get(key)
                    if hit is None or hit[0] is not s.channels[c].law:
                        pid = pid_law(s.channels[c], s.D, s.output_names, s.input_names, s.actuators, cdt, s.file)
                        hit = pid_cache[key] = (s.channels[c].law, _pid_arrays(pid))
                    self.lpar[r, c], self.ldiag[r, c] = hit[1]
            elif self.lkind[c] == LAW_MFSMC:
                for r, s in enumerate(specs):
                    law_ = law(s.channels[c].law)
                    self.lpar[r, c] = law_.params
                    self.lst[r, c] = law_.initial_state()
        self.channel_names = [ch.name for ch in chans]

    def _faults(self, specs, pairs):
        """The arrays of the runs' faults (:attr:`flt`; ``None`` without faults, the loop then passed an
        absent block).  What a fault step leaves of the gains, actuator limits, the logged effectiveness and
        the plant's matrices does not depend on the trajectory: it is read from the single run's own
        :class:`~flightmfsmc.faults.FaultSet`, fired step by step on a copy of the run's plant and
        actuators; the stuck and delay faults, which read where the surface is, start in the loop
        (:func:`~flightmfsmc.kernels.faults.fault_start`).  The metrics' limit thresholds follow
        :func:`flightmfsmc.metrics.limit_activity`'s rule (the changes in sorted order, from the row after)."""
        from ..metrics import LIMIT_RTOL
        from ..plants.linear import LinearPlant
        from ..turbulence import TurbulentLinearPlant

        self.flt = None
        self._matrix_steps = {}      # run -> {plant step: (A, B)} of a plant stepped through Python
        if not specs[0].faults:
            return
        N, m, C, dt = self.N, self.m, self.C, self.dt
        runs = []
        for r, s in enumerate(specs):
            # a plant stepped through Python: the faults are fired on a copy of the run's own plant (its input
            # gains the logged effectiveness); the matrices a fault step leaves (FaultSet.A, B) go to the run's
            # plant through its set_matrices, from the call back of that step (_plant_step)
            plant = s.plant
            if plant is None:
                plant = LinearPlant(s.A, s.B, s.C, s.D, dt, s.state_names, s.input_names, s.output_names, x0=s.x0)
            elif _matrix_faulted(s):
                plant = copy.deepcopy(plant)    # at its nominal matrices (reset in __init__)
            if s.gust is not None:
                # a turbulent linear plant: its matrix faults move the gust columns with the model (the single
                # run's TurbulentLinearPlant.set_matrices); the loop's model is its augmented one, the gust
                # outputs' zero rows appended (RunSpec.gust)
                inner = LinearPlant(s.A, s.B, s.C[:-2], s.D[:-2], dt, s.state_names, s.input_names,
                                    s.output_names[:-2], x0=s.x0)
                plant = TurbulentLinearPlant(inner, s.gust[3][0], beta_state=s.gust[3][1], p_state=s.gust[3][2])
            acts = [Actuator(dt, *a) for a in s.actuators]
            fs = FaultSet(s.faults, plant, acts, dt, s.file)
            changes = [sorted((f["t_s"], f["type"], f["rate_limit_ps" if f["type"] == "rate_limit" else
                                                     "position_limit"])
                              for f in s.faults if f["type"] in ("rate_limit", "position_limit")
                              and f["input"] == s.input_names[j]) for j in self.in_idx]
            steps = []
            for k in fs.event_steps:
                ops = [(OP_DELAY, f["index"], f["samples"], 0.0) if f["type"] == "delay" else
                       (OP_STUCK_HERE, f["index"], 0, 0.0) if f["value"] is None else
                       (OP_STUCK_AT, f["index"], 0, float(f["value"]))
                       for f in fs.specs if f["k"] == k and f["type"] in ("stuck", "delay")]
                try:
                    changed = fs.fire(k)
                except (ArithmeticError, ValueError) as exc:    # e.g. a changed model that overflows
                    # the per-step loop's stop at step k, row k logged: the loop stops the run there
                    self.errors[len(runs)] = exc
                    steps.append((k, [], None, None, None, None, None, "raised"))
                    break
                thr = []
                for c, j in enumerate(self.in_idx):
                    rate, pos = float(s.actuators[j][1]), float(s.actuators[j][2])
                    for t_s, kind, v in changes[c]:
                        if int(round(t_s / dt)) <= k:
                            rate, pos = (v, pos) if kind == "rate_limit" else (rate, v)
                    thr.append(((rate * dt) * (1.0 - LIMIT_RTOL), pos * (1.0 - LIMIT_RTOL)))
                terms = None
                if changed and s.plant is not None:
                    self._matrix_steps.setdefault(r, {})[k] = (fs.A.copy(), fs.B.copy())
                elif changed and s.gust is not None:
                    aug, two = plant.aug, np.zeros((2, plant.aug.D.shape[1]))
                    terms = (affine_terms(aug.Ad[None], aug.Bd[None]),
                             affine_terms(np.vstack([aug.C, np.zeros((2, aug.C.shape[1]))])[None],
                                          np.vstack([aug.D, two])[None]))
                elif changed:
                    terms = (affine_terms(plant.Ad[None], plant.Bd[None]), affine_terms(plant.C[None], plant.D[None]))
                steps.append((k, ops, list(fs.gain), [a.max_step for a in acts], [a.position_limit for a in acts],
                              [plant.input_gain(o, i, k * dt) * fs.input_factor(i) for o, i in pairs], thr, terms))
            runs.append((steps, changes, fs.delay_capacity))
        E = max(1, max(len(st) for st, _, _ in runs))
        O = max(1, max(sum(len(x[1]) for x in st) for st, _, _ in runs))
        cap = max(c for _, _, c in runs)
        evk = np.full((N, E), -1, dtype=np.int64)
        olo = np.zeros((N, E + 1), dtype=np.int64)
        okind, oin, osmp = (np.zeros((N, O), dtype=np.int64) for _ in range(3))
        oval = np.zeros((N, O))
        pg, pms, ppl = np.ones((N, E, m)), np.zeros((N, E, m)), np.zeros((N, E, m))
        plg = np.zeros((N, E, self.lgain.shape[1]))
        pthr = np.zeros((N, E, C, 2))
        pmat = np.zeros((N, E), dtype=np.int64)
        terms = [np.zeros((N, E) + a.shape[1:], dtype=a.dtype) for a in (*self.step_terms, *self.out_terms)]
        self.limit_changes = []
        for r, (steps, changes, _) in enumerate(runs):
            o = 0
            for e, (k, ops, g, ms, pl, lg, thr, tm) in enumerate(steps):
                evk[r, e] = k
                olo[r, e] = o
                for kind, i, smp, v in ops:
                    okind[r, o], oin[r, o], osmp[r, o], oval[r, o] = kind, i, smp, v
                    o += 1
                if tm == "raised":
                    pmat[r, e] = -1
                    continue
                pg[r, e], pms[r, e], ppl[r, e], plg[r, e], pthr[r, e] = g, ms, pl, lg, thr
                if tm is not None:
                    pmat[r, e] = 1
                    for dst, src in zip(terms, (*tm[0], *tm[1])):
                        dst[r, e] = src[0]
            olo[r, len(steps):] = o
            self.limit_changes.append(changes)
        Dp0 = self.Dp.copy()
        self.flt = (Dp0.copy(), Dp0.copy(), np.ones((N, m)), np.zeros((N, m), dtype=np.int64), np.zeros((N, m)),
                    np.zeros((N, m, cap)), np.zeros((N, m), dtype=np.int64), np.zeros((N, m), dtype=np.int64),
                    evk, np.zeros(N, dtype=np.int64), olo, okind, oin, osmp, oval, pg, pms, ppl, plg, pthr, pmat,
                    *terms)

    def _gust(self, specs, m_in):
        """The arrays of the runs' Dryden turbulence (:attr:`gust`; ``None`` in calm air): the plant's input
        (positions, then the gusts held over the step), each run's filters reset from its own
        ``(seed, "turbulence")`` Generator and their first gusts (the turbulent plant's reset) put in the
        outputs and the held input, and the buffer of draws (:func:`flightmfsmc.kernels.gust.dryden_next`)."""
        self.gust = None
        if specs[0].gust is None:
            return
        N, m, q = self.N, self.m, self.q
        gp = np.stack([s.gust[2] for s in specs])
        self._gust_rngs = [signal_rng(s.seed, "turbulence") for s in specs]
        self._gust_fill = np.zeros(N, dtype=np.int64)
        gin = np.zeros((N, m_in))
        self.gust = (gin, np.zeros((N, N_GS)), gp, np.zeros((N, 0)), np.zeros(N, dtype=np.int64),
                     np.array([q - 2, q - 1], dtype=np.int64))
        self._top_up_gust(1)
        _, gs, gp, nb, ni, gout = self.gust
        for r in range(N):
            dryden_reset(gs, gp, nb, ni, r)
            vg, pg = dryden_next(gs, gp, nb, ni, r)
            self.Y[r, gout[0]], self.Y[r, gout[1]] = vg, pg
            gin[r, m], gin[r, m + 1] = vg, pg

    def _top_up_gust(self, steps):
        """Enough standard normal draws in each run's gust buffer for ``steps`` more steps (and a reset), drawn
        from its Generator after those left (:func:`flightmfsmc.sensors.refill_normals`)."""
        g = list(self.gust)
        nb, ni = g[3], g[4]
        need = DRAWS_PER_STEP * (steps + 2)
        if nb.shape[1] < need:
            nb = g[3] = _widened(nb, need)
            self.gust = tuple(g)
        for r, rng in enumerate(self._gust_rngs):
            i, f = int(ni[r]), int(self._gust_fill[r])
            if f - i >= need:
                continue
            self._gust_fill[r] = refill_normals(nb[r], i, f, rng)
            ni[r] = 0

    def _sensors(self, specs):
        """The arrays of the runs' sensors (:attr:`sen`; ``None`` without sensors, the loop then passed an
        absent block): each run's :class:`~flightmfsmc.sensors.SensorSuite` as the single run builds it (its
        stages, parameters, state and the noise Generators of the run's seed)."""
        self.sen = None
        self.measured_names = []
        self.n_noisy = 0
        if not specs[0].sensors:
            return
        N, q, m = self.N, self.q, self.m
        names = self.out_names + self.in_names
        cache, suites = {}, []
        for s in specs:         # one suite per distinct set of tables (its stages' parameters); seeds per run
            key = exact_key(s.sensors)
            if key not in cache:
                cache[key] = build_suite(s.sensors, names, s.channels, self.dt, s.plant, s.file)   # (plant: checks)
            suites.append(cache[key])
        su = suites[0]
        self.measured_names = list(su.measured_names)
        states, self._rngs = [], []
        for s, suite in zip(specs, suites):
            st, rngs = suite.new_state(s.seed, runs=1, buffer=0)
            states.append(st)
            self._rngs.append(rngs)
        ist, fst, line, win = (np.concatenate([st[i] for st in states]) for i in range(4))
        fp = np.stack([suite.stage_floats() for suite in suites])
        self.n_noisy = sum(r is not None for r in self._rngs[0])
        midx = np.array([names.index(n) for n in self.measured_names], dtype=np.int64)
        self._nb_fill = np.zeros((N, len(su.objects)), dtype=np.int64)
        self.sen = (np.zeros((N, q)), np.zeros((N, m)), su.stage_kinds, su.stage_targets, su.stage_sources,
                    su.stage_ints, fp, ist, fst, line, win, np.zeros((N, len(su.objects), 0)),
                    np.zeros((N, len(su.objects)), dtype=np.int64), midx)

    def _top_up_normals(self, steps):
        """Enough standard normal draws in each noisy stage's buffer for ``steps`` more measurements (two per
        sample at most), drawn from its Generator after those left (the same stream as the single run's)."""
        sen = list(self.sen)
        nb, ni, ip = sen[11], sen[12], sen[5]
        need = max([2 * (steps // int(ip[s, 0]) + 2) for s in range(ip.shape[0])] + [0])
        if nb.shape[2] < need:
            nb = sen[11] = _widened(nb, need)
            self.sen = tuple(sen)
        for r, rngs in enumerate(self._rngs):
            for s, rng in enumerate(rngs):
                if rng is None:
                    continue
                i, f = int(ni[r, s]), int(self._nb_fill[r, s])
                if f - i >= need:
                    continue
                self._nb_fill[r, s] = refill_normals(nb[r, s], i, f, rng)
                ni[r, s] = 0

    def _fault_limits_seen(self):
        """``m_rate_on``, ``m_pos_on`` of runs with faults: a limit counts when it is finite at some logged
        row (a change at step ``k_f`` holds from row ``k_f + 1``), as :func:`flightmfsmc.metrics.limit_activity`."""
        for r, changes in enumerate(self.limit_changes):
            rows = int(self.rows[r])
            for c, ch in enumerate(changes):
                for t_s, kind, v in ch:
                    if int(round(t_s / self.dt)) + 1 <= rows - 1 and math.isfinite(v):
                        (self.m_rate_on if kind == "rate_limit" else self.m_pos_on)[c, r] = True

    def _identifying_controllers(self, specs):
        """Each run's built controller whose online identification (and dither) the loop reproduces: the law over
        all channels (MIMO, INDI) of :meth:`_whole_laws`, else the SISO pair the spec carries (``None`` without)."""
        return self._whole_ctrls if self.lkind[0] in (LAW_MIMO, LAW_INDI) else [s.controller for s in specs]

    def _identification(self, specs):
        """The arrays of each run's online identification and zero tuning (:attr:`ident`), from its
        controller reset (:attr:`RunSpec.controller`; placeholders without one), and the laws' states
        after that reset (the identification's initial ``b_hat`` is in them)."""
        N, C = self.N, self.C
        ctrls = self._identifying_controllers(specs)
        self.n_id_diag = 0
        self._id_names = None
        if getattr(ctrls[0], "identifier", None) is None:      # (a built baseline's: no identification)
            self.ident = None       # (the loop is passed an absent block)
            return
        for ctrl, s in zip(ctrls, specs):
            ctrl.reset(s.seed)
        idt0, zt0 = ctrls[0].identifier, getattr(ctrls[0], "zt", None)     # (INDI has no zero tuning)
        m, m_in, n = idt0.m, idt0.m_in, idt0.n_par
        n_exc = zt0.n_exc if zt0 is not None else 0
        iflags = np.array([ID_ZERO_TUNING if zt0 is not None else ID_ONLINE, int(idt0.square),
                           int(bool(zt0.cfg["adapt"])) if zt0 is not None else 0, n_exc], dtype=np.int64)
        mimo = self.lkind[0] == LAW_MIMO
        # the identified derivatives: the rate laws' ydot (the coupled law of order 2: its yddot), positions, states
        deriv = ctrls[0].iydd if mimo and ctrls[0].law.order == 2 else ctrls[0].iyd
        iidx = np.array(list(deriv) + list(ctrls[0].iu) + list(ctrls[0].ix), dtype=np.int64)
        arrays = [np.stack([np.array(a, dtype=float) for a in arr])
                  for arr in zip(*[c.identifier.state_arrays() for c in ctrls])]
        ipar = np.array([[c.identifier.dt, c.identifier.lam_min, c.identifier.trace_max,
                          c.identifier.min_excitation, c.identifier.cond_max, c.identifier.min_abs] for c in ctrls])
        imax = np.stack([c.identifier.max_abs for c in ctrls]).astype(float)
        isg = np.stack([c.identifier.signs for c in ctrls]).astype(float)
        BL = np.stack([c.identifier.B_law for c in ctrls]).astype(float)
        amp = np.array([c.zt.amplitudes if getattr(c, "zt", None) is not None else [0.0] * C for c in ctrls],
                       dtype=float)
        self.ident = (iflags, iidx, ipar, *arrays, imax, isg, BL, amp, np.zeros(N, dtype=np.int64),
                      np.zeros((N, max(1, n_exc), m + n)), np.zeros(N, dtype=np.int64), np.zeros(N))
        if mimo:
            # the coupled law after the reset (B_hat = the identifier's B_law); its B_hat is logged with its own
            # diagnostics, the identifier's others after them
            mmat, mst, mdiag = self.mimo[2], self.mimo[3], self.mimo[7]
            for r, ctrl in enumerate(ctrls):
                mmat[r], mst[r] = ctrl.law.mat, ctrl.law.state
                mdiag[r, mimo_kernel.N_DIAG * C:] = ctrl.law.mat[mimo_kernel.M_B].ravel()
            self.n_id_diag = 2 + m + 1 + (1 if zt0 is not None else 0)      # (then zero tuning's excitation flag)
            return
        if self.lkind[0] == LAW_INDI:
            # INDI after the reset (B_hat = the identifier's B_law); logged as the coupled law's is
            Bm, Binv, dg = self.indi[1], self.indi[2], self.indi[7]
            for r, ctrl in enumerate(ctrls):
                Bm[r], Binv[r] = ctrl.B_hat, ctrl.B_inv
                dg[r, indi_kernel.N_DIAG * C:] = Bm[r].ravel()
            self.n_id_diag = 2 + m + 1
            return
        for r, ctrl in enumerate(ctrls):
            for c, law in enumerate(ctrl.laws):
                self.lst[r, c] = law.state
        self.n_id_diag = m * m_in + 2 + m + 1 + (1 if zt0 is not None else 0)
        self._id_names = list(ctrls[0].diagnostic_names)

    def _dither_block(self, specs):
        """The loop's ``dith`` block (:attr:`dith`) when the runs' controllers carry the identification's
        dither (``None`` otherwise): each run's ``Dither``, reset with its controller in :meth:`_identification`,
        draws its levels between calls of the loop (:meth:`_top_up_dither`)."""
        ctrls = self._identifying_controllers(specs)
        dithers = [getattr(c, "dither", None) for c in ctrls]
        self.dith, self._dithers = None, None
        if dithers[0] is None:
            return
        if any(d is None for d in dithers) or any(d.m != self.C for d in dithers):
            raise ValueError("the runs of one batch differ in their dither")   # pragma: no cover (signature)
        self._dithers = dithers
        self._d_fill = np.zeros(self.N, dtype=np.int64)
        self.dith = (np.zeros((self.N, 1, self.C)), np.zeros(self.N, dtype=np.int64))

    def _top_up_dither(self, steps):
        """Enough dither levels in each run's buffer for the controller steps of ``steps`` more plant steps,
        drawn from its ``Dither`` after those left (the stream of the single run's controller)."""
        lev, pos = self.dith
        need = steps // self.every + 2
        if lev.shape[1] < need:
            grown = np.zeros((self.N, need, self.C))
            grown[:, :lev.shape[1]] = lev
            lev = grown
            self.dith = (lev, pos)
        for r, d in enumerate(self._dithers):
            i, f = int(pos[r]), int(self._d_fill[r])
            if f - i >= need:
                continue
            left = f - i
            lev[r, :left] = lev[r, i:f]
            lev[r, left:need] = d.levels(need - left)
            self._d_fill[r] = need
            pos[r] = 0

    def _engage(self, r):
        """Zero tuning's engagement of run ``r``, paused by the compiled loop at the end of the excitation:
        the controller's own ``engage`` (:meth:`~flightmfsmc.controllers.mfsmc.MfsmcSiso.engage`,
        :meth:`~flightmfsmc.controllers.mfsmc_mimo.MfsmcMimo.engage`) on the loop's
        identification state, whose laws and ``B_hat`` the loop then takes; ``False`` (the error kept in
        :attr:`errors`) when the engagement raises what the per-step loop turns into a stop."""
        ctrl = self.specs[r].controller
        idt, zt = ctrl.identifier, ctrl.zt
        ident = self.ident
        for dst, src in zip(idt.state_arrays(), ident[3:12]):
            dst[...] = src[r]
        m = idt.m
        zt.k = int(ident[16][r])
        zt.samples = [(row[:m].copy(), row[m:].copy()) for row in ident[17][r, :int(ident[18][r])]]
        try:
            ctrl.engage()
        except Exception as exc:        # the per-step loop's stop of a controller that raised
            self.errors[r] = exc
            return False
        ident[14][r] = idt.B_law
        ident[2][r, 3] = idt.min_excitation
        if self.lkind[0] == LAW_MIMO:
            # the coupled law rebuilt (MfsmcMimo.engage): its constants and state from the next step on; row k
            # still logs the excitation's diagnostics (the loop logs the new B_hat after the law's next step)
            law = ctrl.law
            self.mimo[0][r], self.mimo[1][r], self.mimo[2][r], self.mimo[3][r] = law.params, law.ch, law.mat, law.state
            return True
        for c, law in enumerate(ctrl.laws):
            self.lpar[r, c] = law.params
            self.lst[r, c] = law.state
            self.ldiag[r, c] = 0.0           # a new law's diagnostics (MfsmcSiso.diagnostics of this row)
        return True

    def _whole_laws(self, specs, cdt):
        """The arrays of each run's law over all channels (:attr:`mimo`, :attr:`lqr`, :attr:`indi`,
        :attr:`smc`; ``None`` for the kinds not flown), read from the controllers the single-run
        builder makes (:func:`whole_controller`), with their diagnostics' names."""
        N, C = self.N, self.C
        M, L, I = mimo_kernel, lqr_kernel, indi_kernel
        kind = self.lkind[0]
        self.mimo = self.lqr = self.indi = self.smc = None     # (the loop is passed absent blocks for the others)
        self._whole_names = None
        self._whole_ctrls = [None] * N
        if kind < LAW_MIMO:
            return
        # a plant stepped through Python: the controller built on its own model (external_spec)
        ctrls = [s.controller if s.plant is not None else whole_controller(s, cdt) for s in specs]
        self._whole_ctrls = ctrls       # (the coupled law's online identification reads them too)
        self._whole_names = list(ctrls[0].diagnostic_names)
        if kind == LAW_MIMO:
            mpar, mch = np.zeros((N, M.N_PARAMS)), np.zeros((N, M.N_CH, C))
            mmat, mst = np.zeros((N, M.N_MAT, C, C)), np.zeros((N, M.N_STATE, C))
            mdiag = np.zeros((N, M.N_DIAG * C + C * C))
            for r, ctrl in enumerate(ctrls):
                law = ctrl.law
                mpar[r], mch[r], mmat[r], mst[r] = law.params, law.ch, law.mat, law.state
                # the logged B_hat (constant: no identification), row by row as MfsmcMimo.diagnostics lists it
                mdiag[r, M.N_DIAG * C:] = law.mat[M.M_B].ravel()
            self.mimo = (mpar, mch, mmat, mst, np.zeros((N, M.N_INPUT, C)), np.zeros((N, M.N_WORK, C)),
                         np.zeros((N, C)), mdiag)
        elif kind == LAW_LQR:
            iz = np.array(ctrls[0].iz, dtype=np.int64)
            nz = iz.size
            if any(list(c.iz) != list(iz) for c in ctrls):
                raise ValueError("the runs of one batch feed back different states")  # pragma: no cover (signature)
            F, Kz, Ki = np.zeros((N, C, C)), np.zeros((N, C, nz)), np.zeros((N, C, C))
            bd, ldt = np.zeros((N, C)), np.zeros(N)
            for r, ctrl in enumerate(ctrls):
                F[r], Kz[r], Ki[r], bd[r], ldt[r] = ctrl.F, ctrl.Kz, ctrl.Ki, ctrl.b_design, ctrl.dt
            self.lqr = (F, Kz, Ki, bd, ldt, iz, np.zeros((N, C)), np.zeros((N, nz)), np.zeros((N, C)),
                        np.zeros((N, C)), np.zeros((N, C)), np.zeros((N, L.N_DIAG * C)))
        elif kind == LAW_SMC:
            self.smc = _smc_arrays(ctrls, C)
        else:
            K, Bm, Binv, ldt = np.zeros((N, 2, C)), np.zeros((N, C, C)), np.zeros((N, C, C)), np.zeros(N)
            dg = np.zeros((N, I.N_DIAG * C + C * C))
            for r, ctrl in enumerate(ctrls):
                K[r] = [ctrl.K_p, ctrl.K_i]
                Bm[r], Binv[r], ldt[r] = ctrl.B_hat, ctrl.B_inv, ctrl.dt
                dg[r, I.N_DIAG * C:] = Bm[r].ravel()      # the logged B_hat (constant), row by row
            self.indi = (K, Bm, Binv, ldt, np.zeros((N, C)), np.zeros((N, I.N_INPUT, C)), np.zeros((N, C)), dg)

    def _refs(self, specs, cdt):
        self.refs = []
        C, N = self.C, self.N
        for c, ch in enumerate(specs[0].channels):
            cmds = [s.channels[c].command for s in specs]
            key = f"channels.{ch.name}.command"
            k0 = exact_key(cmds[0])     # runs made by RunSpec.with_B share their channels' dicts: no key to make
            if all(cmd is cmds[0] or exact_key(cmd) == k0 for cmd in cmds):
                self.refs.append(_CommonRef(cmds[0], cdt, self.n_ctrl, self.n_mag, self.file, key))
            else:
                self.refs.append(_VectorRef(cmds, cdt, self.file, key))
        self.vector_refs = any(r.vector for r in self.refs)
        self.ref_mode = np.array([REF_SIGNAL if r.vector else REF_COMMON for r in self.refs], dtype=np.int64)
        self.traj = np.zeros((C, self.n_ctrl, 3))
        self.fkind = np.zeros(C, dtype=np.int64)
        self.fpar = np.zeros((C, 9))
        self.fst = np.zeros((N, C, 2))
        for c, r in enumerate(self.refs):
            if r.vector:
                self.fkind[c], self.fpar[c] = r.kind, r.fpar
                self.fst[:, c] = r.fst0
            else:
                self.traj[c] = r.traj
        self.R = np.zeros((N, C, 3))
        self.sig = np.zeros((1, 1, 1, 3))
        # magnitudes for max_error_pct (scenario._magnitudes)
        auto = np.zeros((C, N))
        for c, r in enumerate(self.refs):
            auto[c] = r.max_abs_value(self.n_mag) if r.vector else r.auto_magnitude
        largest = auto.max(axis=0)
        given = np.array([[float(s.channels[c].command["magnitude"]) for s in specs] for c in range(C)])
        self.magnitude = np.where(given > 0, given, np.where(auto > 0, auto, largest))

    def _dec_names(self):
        out = []
        for ch in self.specs[0].channels:
            out += [ch.y, f"{ch.y}_ref", f"{ch.input}_cmd"]
        return out

    def _metrics_init(self, specs):
        from ..metrics import CHATTER_CUTOFF_HZ, LIMIT_RTOL, single_step

        C, N, dt = self.C, self.N, self.dt
        MF = self.MF = np.zeros((N, C, N_MF))
        MI = self.MI = np.zeros((N, C, N_MI), dtype=np.int64)
        MF[:, :, MF_PHIMIN] = MF[:, :, MF_PHIMAX] = np.nan
        MF[:, :, MF_Y_OS] = -np.inf
        MI[:, :, (MI_UFIN, MI_UFIN_AFTER, MI_DU_FIN)] = 1
        MI[:, :, (MI_K_LAST, MI_K_LO, MI_K_HI, MI_K_OUT)] = -1
        self.k_after = next((k for k in range(self.n_steps + 1) if k * dt >= self.transient), self.n_steps + 1)
        self.k_from_lim = next((k for k in range(self.n_steps + 1) if k * dt >= self.transient - 1e-12),
                               self.n_steps + 1)
        # limit activity of each channel's actuator (metrics.limit_activity)
        for c, j in enumerate(self.in_idx):
            rate = np.array([s.actuators[j][1] for s in specs])
            pos = np.array([s.actuators[j][2] for s in specs])
            MF[:, c, MF_RATE_THR] = (rate * dt) * (1.0 - LIMIT_RTOL)
            MF[:, c, MF_POS_THR] = pos * (1.0 - LIMIT_RTOL)
        self.m_rate_on = np.isfinite(np.array([[s.actuators[j][1] for s in specs] for j in self.in_idx]))
        self.m_pos_on = np.isfinite(np.array([[s.actuators[j][2] for s in specs] for j in self.in_idx]))
        self.lp_a = math.exp(-2.0 * math.pi * CHATTER_CUTOFF_HZ * dt)
        self.lp_b = 1.0 - self.lp_a
        # step figures (control.step_info) per channel whose command is a single held step
        self.steps = {}
        self.step_t0 = np.full(C, np.inf)
        for c, ch in enumerate(specs[0].channels):
            cmds = [s.channels[c].command for s in specs]
            steps = [single_step(cmd["signals"], cmd["filter"], cmd["gain"], cmd["numerator"], cmd["wn_radps"])
                     for cmd in cmds]
            valid = np.array([st is not None for st in steps])
            if not valid.any():
                continue
            t0 = next(st for st in steps if st is not None)[0]
            self.step_t0[c] = t0
            yf = np.array([st[1] if st is not None else 0.0 for st in steps])
            MF[:, c, MF_YF] = yf
            MF[:, c, MF_SGN] = np.sign(yf)
            MF[:, c, MF_LO] = 0.1 * yf
            MF[:, c, MF_HI] = 0.9 * yf
            k_first = next((k for k in range(self.n_steps + 1) if not k * dt < t0), -1)
            self.steps[c] = {"valid": valid, "k_first": k_first}

    # ------------------------------------------------------------ the loop
    def run(self, on_chunk=None):
        """Advance every run to its end or its stop; the :class:`BatchResult` of each, in the order of the specs.

        ``on_chunk(engine, k_end)``, when given, is called after each chunk of plant steps (a caller
        may stream the kept logs or poll an interrupt there; returning ``True`` stops the runs still
        going, as interrupted).
        """
        every, n_steps = self.every, self.n_steps
        k0 = 0
        interrupted = None
        while k0 <= n_steps and np.any(self.status == RUNNING):
            k1 = min(k0 + self.chunk_steps, n_steps + 1)
            kc0 = k0 // every
            if self.vector_refs:
                n_kc = (k1 - 1) // every - kc0 + 1
                sig = np.zeros((self.N, self.C, n_kc, 3))
                for c, r in enumerate(self.refs):
                    if r.vector:
                        sig[:, c] = r.samples(kc0, n_kc)
            else:
                sig = self.sig
            self.kfrom[:] = k0
            if self.sen is not None:
                self._top_up_normals(k1 - k0)
            if self.gust is not None:
                self._top_up_gust(k1 - k0)
            if self.dith is not None:
                self._top_up_dither(k1 - k0)
            self._chunk(k0, k1, kc0, sig)
            while np.any(self.status == PAUSED):      # zero tuning engages: in Python, then on from that row
                paused = np.flatnonzero(self.status == PAUSED)
                self.kfrom[:] = k1                    # the others are at the chunk's end already
                for r in paused:
                    if self._engage(r):
                        self.status[r], self.resume[r], self.kfrom[r] = RUNNING, 1, self.stop_k[r]
                    else:
                        self.status[r] = STOPPED_RAISED      # no row k: the controller raised at step k
                self._chunk(k0, k1, kc0, sig)
            if self.keep:
                for r in self.keep:
                    n_new = int(self.rows[r]) - k0
                    if n_new > 0:
                        block = self.logbuf[self.keep_slot[r], :, :n_new]
                        # a view of the chunk's buffer, or (a short tail) a copy that does not keep it alive
                        self.hist[r].append(block if 2 * n_new >= self.chunk_steps else block.copy())
                if k1 <= n_steps and np.any(self.status == RUNNING):
                    self.logbuf = self._new_logbuf()    # the blocks handed over are not written again
            k0 = k1
            if on_chunk is not None and on_chunk(self, k1) and k1 <= n_steps:
                interrupted = k1
                break
        return self._results(interrupted)

    def _chunk(self, k0, k1, kc0, sig):
        """One call of the compiled loop over the chunk of plant steps ``k0 .. k1 - 1`` (each run taking up at
        :attr:`kfrom`), then what a plant stepped through Python raised, re-raised if it is not a stop."""
        every = self.every
        args = (k0, k1, self.n_steps, every, self.dt, every * self.dt, self.k_after, self.k_from_lim,
                self.lp_a, self.lp_b, *self.step_terms, *self.out_terms, self.X, self.Xn, self.Y,
                self.Dp, self.U, self.alpha, self.max_step, self.pos_lim, self.max_out, self.max_cmd,
                self.in_idx, self.iy, self.iyd, self.iydd, self.lkind, self.ndiag,
                self.lpar.reshape(-1, N_PARAMS),
                self.lst.reshape(-1, N_STATE), self.ldiag.reshape(-1, N_DIAG), check_block("mimo", self.mimo),
                check_block("lqr", self.lqr), check_block("indi", self.indi), check_block("smc", self.smc),
                self.ref_mode, self.traj, sig, kc0, self.fkind, self.fpar, self.fst, self.R,
                check_block("coord", self.coord), check_block("ident", self.ident), check_block("flt", self.flt),
                check_block("sen", self.sen), check_block("gust", self.gust), check_block("cpl", self.cpl),
                check_block("dith", self.dith),
                self.kfrom, self.resume,
                self.MF, self.MI, self.step_t0, self.keep_slot, self.logbuf, self.lref, self.lgain,
                self.history_every, self.dec,
                self.status, self.stop_k, self.rows, self.bad_which, self.bad_value)
        if self.plants is None or self.cpl is not None:
            self.kernel(None, *args)
            for r in np.flatnonzero(self.status == STOPPED_RAISED):
                if r not in self.errors:        # a sensor's quantized value that is not finite (math.floor's error)
                    self.errors[r] = floor_error(int(self.bad_which[r]))
        else:       # what the plant raised stopped its run (kept in errors), as the per-step loop stops it
            self.kernel(self._step_pointer, *args)

    # ------------------------------------------------------------ histories
    def _finish_history(self, r):
        if r not in self.hist:
            return None
        blocks = self.hist.pop(r)
        if r in self.taken and not blocks:
            return None     # streamed: every row was taken (a frame of none costs as much as a full one)
        return self.history_frame(r, blocks, self.taken.get(r, 0))

    def take_history(self, r):
        """The log rows of kept run ``r`` not taken yet (from ``on_chunk``), as a DataFrame: the log is
        then streamed, and the run's :attr:`BatchResult.log` holds the rows after the last take (``None``
        when there are none)."""
        blocks, self.hist[r] = self.hist[r], []
        frame = self.history_frame(r, blocks, self.taken.get(r, 0))
        self.taken[r] = self.taken.get(r, 0) + len(frame)
        return frame

    def history_frame(self, r, blocks, k0):
        """The log rows of run ``r`` in ``blocks`` (blocks of :attr:`hist`, each (values, rows)), the first at
        plant step ``k0``, as a DataFrame of the single-run columns (:func:`flightmfsmc.simulation.column_names`)."""
        import pandas as pd

        data = (blocks[0] if len(blocks) == 1 else np.concatenate(blocks, axis=1) if blocks
                else np.zeros((self.width, 0)))
        names = log_columns(self)
        if len(names) != self.width:
            raise RuntimeError(f"the compiled loop's row has {self.width} values, the log {len(names)} besides k")
        # the block is the log's float columns in order (one pandas block, a view: no chunk writes into a block
        # handed over), and the step index a block of its own in second place
        k = np.arange(k0, k0 + data.shape[1], dtype=np.int64)
        columns = _column_index((names[0], "k", *names[1:]))
        from_blocks = _frame_from_blocks()
        if from_blocks is not None:     # pandas >= 3: the two blocks as they are (11 us against 74 us, 53 columns)
            return from_blocks([(data, np.r_[0, 2:data.shape[0] + 1]), (k.reshape(1, -1), np.array([1]))],
                                index=pd.RangeIndex(data.shape[1]), columns=columns)
        # the step index put in under a number and named with the rest: pandas' insert of a string label into a
        # string Index costs about 90 us more
        frame = pd.DataFrame(data.T, copy=False)
        frame.insert(1, -1, k)
        frame.columns = columns
        return frame

    def _diagnostic_names(self):
        """The controller's diagnostic columns: channel after channel (:meth:`SisoMfsmcLaw.diagnostic_names`,
        :func:`flightmfsmc.controllers.pid.diagnostic_names`), or a law over all channels' own
        ``diagnostic_names``."""
        if self._diag_names is None and self._whole_names is not None:
            self._diag_names = self._whole_names
        if self._diag_names is None and self._id_names is not None:     # the controller's, identifier's included
            self._diag_names = self._id_names
        if self._diag_names is None:
            names = []
            for ch in self.specs[0].channels:
                if ch.law.get("type") == "pid":
                    names += pid_controller.diagnostic_names(ch.name, ch.y, ch.ydot, ch.input)
                    continue
                law = SisoMfsmcLaw(self.cdt, **ch.law)
                names += law.diagnostic_names(ch.name, ch.y, ch.ydot, ch.yddot or ch.ydot, ch.input)
            self._diag_names = names
        return self._diag_names

    # ------------------------------------------------------------ summaries
    def _summary_values(self):
        """The per-run values :meth:`_summary` reads, each indexed ``[c][p]`` (steps: ``[c][name][p]``)."""
        MF, MI = self.MF, self.MI
        if self.flt is not None:
            self._fault_limits_seen()
            self.b_true = np.ascontiguousarray(self.lgain[:, :self.C].T)   # the effectiveness the faults left
        f = lambda i: MF[:, :, i].T.tolist()        # noqa: E731
        g = lambda i: MI[:, :, i].T.tolist()        # noqa: E731
        v = {"magnitude": self.magnitude.tolist(), "m_maxe": f(MF_MAXE), "m_tv": f(MF_TV),
             "m_tv_after": f(MF_TV_AFTER), "m_sum_e2": f(MF_SUM_E2), "m_cnt_e": g(MI_CNT_E), "m_maxu": f(MF_MAXU),
             "m_tv_lp": f(MF_TV_LP), "m_tv_lpa": f(MF_TV_LPA), "m_ufinite": g(MI_UFIN),
             "m_ufinite_after": g(MI_UFIN_AFTER), "m_n_ok": g(MI_N_OK), "m_n_in": g(MI_N_IN),
             "m_n_ok_in": g(MI_N_OK_IN), "m_phimin": f(MF_PHIMIN), "m_phimax": f(MF_PHIMAX),
             "m_du_finite": g(MI_DU_FIN), "m_du2": f(MF_DU2), "m_maxdu_late": f(MF_MAXDU_LATE),
             "b_true": self.b_true.tolist(), "m_rate_on": self.m_rate_on.tolist(), "m_pos_on": self.m_pos_on.tolist(),
             "m_rate_hit": g(MI_RATE_HIT), "m_rate_hit_after": g(MI_RATE_HIT_AFTER), "m_pos_hit": g(MI_POS_HIT),
             "m_pos_hit_after": g(MI_POS_HIT_AFTER)}
        v["max_du"] = np.maximum(MF[:, :, MF_MAXDU], MF[:, :, MF_MAXDU_LATE]).T.tolist()  # before and after
        # each channel's logged effectiveness (_b_hat)
        v["b_hat"] = [self._b_hat(c, k).tolist() for c, k in enumerate(self.lkind)]
        v["steps"] = {c: {"valid": st["valid"].tolist(), "cnt": MI[:, c, MI_CNT].tolist(),
                          "yf": MF[:, c, MF_YF].tolist(), "any90": MI[:, c, MI_ANY90].tolist(),
                          "k_lo": MI[:, c, MI_K_LO].tolist(), "k_hi": MI[:, c, MI_K_HI].tolist(),
                          "k_out": MI[:, c, MI_K_OUT].tolist(), "k_last": MI[:, c, MI_K_LAST].tolist(),
                          "y_os": MF[:, c, MF_Y_OS].tolist()}
                      for c, st in self.steps.items()}
        return v

    def _b_hat(self, c, kind):
        """Each run's logged effectiveness of channel ``c`` (its ``b_hat`` column): the MFSMC laws' b_hat,
        the PID's b, the LQR design's b, INDI's B_hat_ii, the SMC model's b_ii."""
        if kind == LAW_MIMO:
            return self.mimo[7][:, mimo_kernel.N_DIAG * c + mimo_kernel.D_B_HAT]
        if kind == LAW_LQR:
            return self.lqr[11][:, lqr_kernel.N_DIAG * c + 3]
        if kind == LAW_INDI:
            return self.indi[7][:, indi_kernel.N_DIAG * c + 3]
        if kind == LAW_SMC:
            return self.smc[13][:, SMC_LOGGED * c + smc_kernel.N_DIAG]
        return self.ldiag[:, c, PID_N_DIAG if kind == LAW_PID else D_B_HAT]

    def _summary(self, p, status, reason, t_stop, rows, v=None):
        """The summary dict of the run at position ``p`` with ``rows`` logged rows (``v``: :meth:`_summary_values`)."""
        spec = self.specs[int(self.ids[p])]
        if v is None:
            v = self._summary_values()
        if rows == 0:     # as metrics.channel_metrics: nothing to measure
            from ..metrics import EMPTY_LOG_METRICS

            chans = {ch.y: {"channel": ch.name, "input": ch.input, **dict.fromkeys(EMPTY_LOG_METRICS),
                            "command_magnitude": _f(float(v["magnitude"][c][p]))}
                     for c, ch in enumerate(spec.channels)}
            return {"status": status, "reason": reason, "t_stop_s": t_stop, "t_final_s": spec.t_final_s,
                    "channels": chans}
        dt = self.dt
        n_after = max(0, rows - self.k_after)
        n_du = self._n_du(rows)
        chans = {}
        for c, ch in enumerate(spec.channels):
            mag = float(v["magnitude"][c][p])
            maxe = v["m_maxe"][c][p]
            tv_after = v["m_tv_after"][c][p]
            tv = float(v["m_tv"][c][p] + tv_after)
            cnt_e = v["m_cnt_e"][c][p]
            out = {
                "max_error_pct": _f(maxe / mag * 100.0) if n_after and mag > 0 else None,
                "max_abs_error": _f(maxe) if n_after else None,
                "rms_error": _f(math.sqrt(v["m_sum_e2"][c][p] / cnt_e)) if cnt_e else None,
                "command_magnitude": _f(mag),
                "max_abs_u": _f(v["m_maxu"][c][p]),
                "max_abs_u_rate": _f(v["max_du"][c][p] / dt) if rows > 1 else None,
                "total_variation_u": _f(tv),
                "chatter_index": _f(_chatter(tv, float(v["m_tv_lp"][c][p]))) if v["m_ufinite"][c][p] else None,
                "chatter_index_after_transient":
                    _f(_chatter(float(tv_after), float(v["m_tv_lpa"][c][p])))
                    if n_after > 1 and v["m_ufinite_after"][c][p] else None,
            }
            late_ok = n_du and v["m_du_finite"][c][p]
            out["rms_u_rate"] = _f(math.sqrt(v["m_du2"][c][p] / n_du)) if late_ok else None
            out["max_abs_u_rate_after_transient"] = _f(v["m_maxdu_late"][c][p] / (self.every * self.dt)) \
                if late_ok else None
            out.update(self._limits(c, p, rows, v))
            if self.lkind[c] in (LAW_MFSMC, LAW_MIMO, LAW_SMC):      # a sliding surface (as metrics.ChannelStats)
                n_ok, n_in, n_ok_in = int(v["m_n_ok"][c][p]), int(v["m_n_in"][c][p]), int(v["m_n_ok_in"][c][p])
                out["sliding_condition_pct"] = _f(100.0 * (n_ok / rows))
                out["sliding_condition_outside_pct"] = _f(100.0 * ((n_ok - n_ok_in) / (rows - n_in))) \
                    if rows - n_in > 0 else None
                out["sliding_condition_inside_pct"] = _f(100.0 * (n_ok_in / n_in)) if n_in > 0 else None
                out["inside_layer_pct"] = _f(100.0 * (n_in / rows))
                out["phi_min"], out["phi_max"] = _f(v["m_phimin"][c][p]), _f(v["m_phimax"][c][p])
            out["b_hat_final"] = _f(v["b_hat"][c][p])
            out["b_true_final"] = _f(v["b_true"][c][p])
            if c in self.steps and v["steps"][c]["valid"][p]:
                out.update(self._step_figures(c, p, v["steps"][c]))
            chans[ch.y] = {"channel": ch.name, "input": ch.input, **out}
        return {"status": status, "reason": reason, "t_stop_s": t_stop, "t_final_s": spec.t_final_s,
                "channels": chans}

    def _n_du(self, rows):
        """Controller-step increments after the transient within the first ``rows`` rows (metrics.rms_u_rate)."""
        e = self.every
        k1 = -(-max(e, self.k_after) // e) * e
        return 0 if k1 > rows - 1 else (rows - 1 - k1) // e + 1

    def _limits(self, c, p, rows, v):
        n_late = max(0, rows - self.k_from_lim)
        n_late_rate = max(0, rows - max(self.k_from_lim, 1))
        rate_on, pos_on = bool(v["m_rate_on"][c][p]), bool(v["m_pos_on"][c][p])
        rate = _f(100.0 * (int(v["m_rate_hit_after"][c][p]) / n_late_rate)) if rate_on and n_late_rate else None
        pos = _f(100.0 * (int(v["m_pos_hit_after"][c][p]) / n_late)) if pos_on and n_late else None
        rate_all = _f(100.0 * (int(v["m_rate_hit"][c][p]) / (rows - 1))) if rate_on and rows > 1 else None
        pos_all = _f(100.0 * (int(v["m_pos_hit"][c][p]) / rows)) if pos_on and rows else None
        out = {"rate_limited_pct": rate, "position_limited_pct": pos}
        # as metrics.channel_metrics, in its order: None when no finite limit or no sample to judge
        out["within_limits"] = None if rate is None and pos is None else not any(v for v in (rate, pos) if v)
        out["rate_limited_pct_whole_run"], out["position_limited_pct_whole_run"] = rate_all, pos_all
        out["within_limits_whole_run"] = (None if rate_all is None and pos_all is None
                                          else not any(v for v in (rate_all, pos_all) if v))
        return out

    def _step_figures(self, c, p, st):
        none = {"overshoot_pct": None, "rise_time_s": None, "settling_time_s": None}
        dt = self.dt
        cnt = int(st["cnt"][p])
        yf = float(st["yf"][p])
        if cnt < 3 or yf == 0 or not st["any90"][p]:
            return none
        k0 = self.steps[c]["k_first"]
        t0 = k0 * dt
        klo, khi = int(st["k_lo"][p]), int(st["k_hi"][p])
        if klo < 0 or khi < 0:
            return none  # pragma: no cover  (control.step_info would raise IndexError)
        rise = (khi * dt - t0) - (klo * dt - t0)
        kout = int(st["k_out"][p])
        klast = int(st["k_last"][p])
        if kout < 0:
            settle = k0 * dt - t0
        elif kout + 1 <= klast:
            settle = (kout + 1) * dt - t0
        else:
            settle = math.nan
        y_os = float(st["y_os"][p])
        dy = abs(y_os) - abs(yf)
        over = abs(100.0 * dy / yf) if dy > 0 else 0.0
        return {"overshoot_pct": _f(over), "rise_time_s": _f(rise), "settling_time_s": _f(settle)}

    def _results(self, interrupted=None):
        dt, n_steps = self.dt, self.n_steps
        v = self._summary_values()
        out = []
        for r in range(self.N):
            st, k, rows = int(self.status[r]), int(self.stop_k[r]), int(self.rows[r])
            if st == DONE:
                summary = self._summary(r, "ok", None, n_steps * dt, rows, v)
            elif st == STOPPED_BOUND:
                summary = self._summary(r, "stopped", self._reason(r), k * dt, rows, v)
            elif st == STOPPED_ZERO_DIVISION:
                summary = self._summary(r, "stopped", f"{ZERO_DIVISION} at t = {k * dt:.4f} s", k * dt, rows, v)
            elif st == STOPPED_ID_NOT_FINITE:   # as IncrementalRLS.update raises it
                status, reason, t = stop_reason(ArithmeticError(NOT_FINITE), k * dt)
                summary = self._summary(r, status, reason, t, rows, v)
            elif st == STOPPED_RAISED:      # as the per-step loop words what the plant or the engagement raised
                status, reason, t = stop_reason(self.errors[r], k * dt)
                summary = self._summary(r, status, reason, t, rows, v)
            else:       # stopped between chunks (on_chunk asked for it): as an interrupted single run
                t = interrupted * dt
                summary = self._summary(r, "interrupted", f"interrupted by the user (SIGINT or SIGTERM) at t = "
                                        f"{t:.4f} s", t, rows, v)
            dec = None
            if self.history_every > 0:
                dec = {"t_s": self.dec_t, **{name: self.dec[i, :, r] for i, name in enumerate(self._dec_names())}}
            exc = self.errors.get(r) if st == STOPPED_RAISED else None
            out.append(BatchResult(summary, self._finish_history(r), dec, exc if exc is not None and code_error(exc)
                                   else None))
        return out

    def _reason(self, r):
        t = int(self.stop_k[r]) * self.dt
        i, v = int(self.bad_which[r]), float(self.bad_value[r])
        if i < self.m:
            name, bound = f"{self.in_names[i]}_cmd", self.max_cmd[r]
        else:
            name, bound = self.out_names[i - self.m], self.max_out[r]
        what = "is not finite" if not math.isfinite(v) else f"left the bound |{name}| <= {bound:g}"
        return f"{name} = {v:.6g} {what} at t = {t:.4f} s"


def _chatter(tv, tv_lp):
    if tv_lp == 0.0:
        return 1.0 if tv == 0.0 else math.inf
    return tv / tv_lp


def simulate_batched(specs, keep=(), history_every=0, chunk_steps=None, parallel=None, on_chunk=None):
    """Run many linear-plant runs of any controller of :data:`LAW_KINDS`; return one :class:`BatchResult` per run.

    Runs are grouped by :meth:`RunSpec.signature` (same step, final time, names, law structure and
    command shape); each group runs on the compiled closed loop
    (:func:`flightmfsmc.kernels.closed_loop.closed_loop_chunk`): per run the single-run step functions
    of :mod:`flightmfsmc.kernels`, the runs spread over the cores.  Per run the results are those of
    :func:`flightmfsmc.runner.run_scenario`: the same states and commands bit for bit (the same
    discretization, operation order and step timing), the same stop rule and reason, and the metrics
    of ``summary.json`` accumulated on the fly (sums in another order than numpy's pairwise sums:
    relative differences of order 1e-15).

    Parameters
    ----------
    specs : sequence of RunSpec
    keep : iterable of int
        Positions in ``specs`` whose full log is kept (:attr:`BatchResult.log`).
    history_every : int
        When > 0, every channel's output, reference and command sampled every ``history_every``
        plant steps for every run (:attr:`BatchResult.decimated`).
    chunk_steps : int, optional
        Plant steps per call of the compiled loop (default: bounded by the kept logs' buffer).
    parallel : bool, optional
        Spread the runs over the cores (default: for more than one run, from the main thread).
    on_chunk : callable, optional
        ``on_chunk(engine, k_end)`` after each chunk; ``True`` stops the runs still going (interrupted).

    Returns
    -------
    list of BatchResult
        In the order of ``specs``.
    """
    specs = list(specs)
    keep = set(int(r) for r in keep)
    groups, sigs = {}, {}
    for i, s in enumerate(specs):
        # specs made by RunSpec.with_B share everything but B and D: one signature for them
        key = (id(s.channels), s.dt_s, s.t_final_s, s.controller_every, s.transient_s, s.state_names,
               s.input_names, s.output_names)
        hit = sigs.get(key)
        if hit is None or hit[0] is not s.channels:
            hit = sigs[key] = (s.channels, s.signature())
        groups.setdefault(hit[1], []).append(i)
    results = [None] * len(specs)
    for idx in groups.values():
        local_keep = [j for j, i in enumerate(idx) if i in keep]
        engine = _Engine([specs[i] for i in idx], local_keep, history_every, chunk_steps, parallel)
        for i, r in zip(idx, engine.run(on_chunk)):
            results[i] = r
    return results


def simulate_spec(spec, keep_log=True, history_every=0, chunk_steps=None, on_chunk=None):
    """One run of a linear plant and its controller (no sensors, faults or turbulence) on the compiled loop.

    The closed loop of :func:`simulate_batched` with one run, on the calling thread: the log (the
    columns of :func:`flightmfsmc.simulation.simulate`, bit for bit) and ``summary.json``'s metrics.
    A caller that streams the log takes the rows of each chunk in ``on_chunk(engine, k_end)``
    (``engine.take_history(0)``, a DataFrame; or the raw blocks ``engine.hist[0]``, see
    :func:`log_columns`) and may stop the run there (return ``True``: interrupted, as by Ctrl-C).

    Parameters
    ----------
    spec : RunSpec
        From :func:`run_spec` (a scenario :func:`unsupported` accepts).
    keep_log : bool
        Keep the full log (:attr:`BatchResult.log`).
    history_every, chunk_steps, on_chunk
        As :func:`simulate_batched`.

    Returns
    -------
    BatchResult
    """
    engine = _Engine([spec], [0] if keep_log else [], history_every, chunk_steps, parallel=False)
    return engine.run(on_chunk)[0]


def _frame_from_blocks():
    """pandas' ``create_dataframe_from_blocks`` (pandas >= 3.0: a frame made of the blocks given), or ``None``."""
    try:
        from pandas.api.internals import create_dataframe_from_blocks
    except ImportError:  # pragma: no cover  (pandas 2)
        return None
    return create_dataframe_from_blocks


@functools.lru_cache(maxsize=64)
def _column_index(names):
    """``pandas.Index(names)`` of a tuple of names, made once per tuple (an Index is immutable: frames may share
    it)."""
    import pandas as pd

    return pd.Index(names)


def log_columns_stride(rows):
    """Values per column of a log buffer of ``rows`` rows: ``rows`` rounded up to a multiple of 512 (4 KiB of
    float64), plus 8 (one 64-byte cache line), so that consecutive columns start in consecutive cache sets."""
    return -(-int(rows) // 512) * 512 + 8


def log_columns(engine):
    """The names of the rows of a block of ``engine.hist[r]`` (shape (values, log rows)): the log's columns
    (:func:`flightmfsmc.simulation.column_names`) but the step index ``k`` -- ``t_s``, outputs, applied
    positions, commands, references, the effectiveness values, the controller's diagnostics."""
    names = column_names(engine.out_names, engine.in_names, engine.specs[0].channels, engine._diagnostic_names(),
                         measured_names=engine.measured_names, faults=engine.flt is not None)
    return [names[0]] + names[2:]
