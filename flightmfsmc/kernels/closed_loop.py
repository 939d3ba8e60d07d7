"""The closed loop of N linear-plant runs and their controllers, compiled, in resumable chunks.

One function, :func:`closed_loop_chunk`, advances every run still going from plant step ``k0``
to ``k1`` (exclusive): per run (an outer ``prange`` loop, parallel over the cores in the
:func:`parallel_kernel` build, plain ``range`` in the serial one), per plant step, the single-run
step functions of this package in the order of ``flightmfsmc.simulation.simulate``:

1. every ``every`` plant steps: the references (a common sampled trajectory, or the run's own
   command signal through :func:`~.filters.first_order_step` / :func:`~.filters.second_order_step`),
   then the controller: each channel's :func:`~.mfsmc.siso_mfsmc_step` (a zero boundary layer or
   ``b_hat`` stops the run: no row ``k``) or the PID baseline's :func:`~.pid.pid_step`, or one law
   over all channels -- the coupled :func:`~.mimo.mimo_mfsmc_step` (a zero boundary layer stops
   the run), the LQR servo's :func:`~.lqr.lqr_step`, INDI's :func:`~.indi.indi_step`, or the
   model-based SMC's :func:`~.smc.smc_step` per channel coupled through its model's B;
2. the row's metrics, accumulated on the fly (the definitions of ``flightmfsmc.metrics``, row by
   row: largest and squared errors, command increments, the chatter low-pass filters, the sliding
   condition counts and the boundary layer's extremes of a sliding-mode channel, the limit activity and
   the step-response samples); the row of a kept run into the log buffer, the decimated history;
3. the stop rule: a command or an output not finite or outside its bound stops the run (row
   ``k`` kept), the first offender recorded (commands first, then outputs);
4. the faults starting at this step (:func:`~.faults.fault_start` and the changes worked out by the
   caller), the actuators (:func:`~.actuator.actuator_step`), the fault path between them and the plant
   (:func:`~.faults.fault_transform`), the plant (:func:`~.linear.linear_step`, or a thesis example system's RK4
   step, :func:`~.examples.example_step`; with turbulence the gusts
   held over the step among its inputs, and the next ones drawn, :func:`~.gust.dryden_next`) and the sensors, which
   form the measured outputs and positions the laws read at the next step (:func:`~.sensors.sensors_measure`).

A yaw-rate channel may add a turn-coordination term to its references from the row's measurements
(:func:`coordination_term`).  The SISO MFSMC laws may take their ``b_hat`` from an online
identification (:func:`~.rls.rls_update` each controller step) and start with zero tuning's
excitation; the end of the excitation pauses the run (``PAUSED``) for the caller to engage the laws
(bounds and gains from the identification, in Python) and to resume at that row.  A plant that is
not a compiled linear one (a JSBSim aircraft, any plant written in Python) is stepped by
:func:`closed_loop_chunk` given a ``plant_step``: the same loop, the plant advanced at each step by a Python call
back (:mod:`.external`) in place of the linear plant step.

The optional blocks of arguments (a law over all channels, coordination, identification, faults, sensors,
Dryden turbulence, a compiled example plant) are always arrays, with no element for a block not flown
(:func:`absent_block`): one build of the loop serves every linear-plant scenario and one every plant stepped in
Python.  The start of a fault, the coordination term, the identification and the example systems' RK4 step
are compiled functions called from the loop, not inlined into it (inlined, the first three added about 9 s
to that build, the RK4 step with its equations about 27 s); what runs at every step of the common runs stays
inlined (the actuators, the fault path, the sensors, the filters, the SISO law, the linear plant step: the sensors as a
call made a sensor-noise batch about 30 % slower).

Everything a run carries from one step to the next lives in the arrays passed in, so a call
resumes exactly where the previous one stopped (a caller streams the log and polls interrupts
between chunks).  Units: the model's (SI, radians), seconds.  Imports nothing of the package.
"""
from __future__ import annotations

import functools
import inspect
import math

import numpy as np

from .actuator import actuator_step
from .faults import fault_start, fault_transform
from .filters import first_order_step, second_order_step
from .examples import coefficient, example_step
from .gust import dryden_next
from .jit import inline_kernel, kernel, parallel_kernel, prange
from .linear import linear_step
from .sensors import sensors_measure
from .mfsmc import D_INSIDE, D_OK, D_PHI, P_C_B, S_G_HAT, S_M2, STEP_OK, siso_mfsmc_step
from .rls import RLS_NOT_FINITE, RLS_UPDATED, S_LAM, S_UPDATED, rls_update
from .mimo import (D_INSIDE as MIMO_D_INSIDE, D_OK as MIMO_D_OK, D_PHI as MIMO_D_PHI, I_D, I_Y, I_YD, I_YDDOT,
                   I_YDDOTD, I_YDOT, I_YDOTD, M_B, M_BINV, N_DIAG as MIMO_N_DIAG, S_U1 as MIMO_S_U1,
                   mimo_mfsmc_step)
from .inverse import invert_small
from .indi import (I_D as INDI_I_D, I_Y as INDI_I_Y, I_YD as INDI_I_YD, I_YDOT as INDI_I_YDOT,
                   I_YDOTD as INDI_I_YDOTD, N_DIAG as INDI_N_DIAG, indi_step)
from .lqr import lqr_step
from .pid import pid_step
from .smc import N_DIAG as SMC_N_DIAG, smc_step

__all__ = ["RUNNING", "DONE", "STOPPED_BOUND", "STOPPED_ZERO_DIVISION", "STOPPED_RAISED", "STOPPED_ID_NOT_FINITE",
           "PAUSED", "ID_NONE", "ID_ONLINE", "ID_ZERO_TUNING",
           "MF_MAXE", "MF_SUM_E2", "MF_MAXU", "MF_BU", "MF_UPREV", "MF_LP", "MF_TV_LP", "MF_MAXDU", "MF_MAXDU_LATE",
           "MF_TV", "MF_TV_AFTER", "MF_DU2", "MF_LPA", "MF_TV_LPA", "MF_PHIMIN", "MF_PHIMAX", "MF_DPREV",
           "MF_RATE_THR", "MF_POS_THR", "MF_Y_OS", "MF_YF", "MF_SGN", "MF_LO", "MF_HI", "N_MF",
           "MI_CNT_E", "MI_UFIN", "MI_UFIN_AFTER", "MI_DU_FIN", "MI_N_OK", "MI_N_IN", "MI_N_OK_IN", "MI_RATE_HIT",
           "MI_RATE_HIT_AFTER", "MI_POS_HIT", "MI_POS_HIT_AFTER", "MI_CNT", "MI_K_LAST", "MI_ANY90", "MI_K_LO",
           "MI_K_HI", "MI_K_OUT", "N_MI", "REF_COMMON", "REF_SIGNAL", "FILTER_NONE", "FILTER_FIRST",
           "FILTER_SECOND", "LAW_MFSMC", "LAW_PID", "LAW_MIMO", "LAW_LQR", "LAW_INDI", "LAW_SMC", "SMC_LOGGED",
           "COORD_NONE", "COORD_LINEAR", "COORD_NONLINEAR", "CI_PHI", "CI_P", "CI_VT", "CI_THETA", "CI_Q", "CI_R",
           "CI_BETA", "CI_BETADOT", "N_CI", "G_MPS2", "coordination_term", "log_width",
           "closed_loop_chunk", "closed_loop_chunk_parallel", "closed_loop_one", "filter_max_abs", "BLOCK_LAYOUTS",
           "absent_block", "check_block"]

# status of a run
RUNNING, DONE, STOPPED_BOUND, STOPPED_ZERO_DIVISION, STOPPED_RAISED, STOPPED_ID_NOT_FINITE, PAUSED = 0, 1, 2, 3, 4, 5, 6

# the online identification of the SISO MFSMC laws (MfsmcSiso): none, identification, zero tuning
ID_NONE, ID_ONLINE, ID_ZERO_TUNING = 0, 1, 2

# float metrics per (run, channel)
(MF_MAXE, MF_SUM_E2, MF_MAXU, MF_BU, MF_UPREV, MF_LP, MF_TV_LP, MF_MAXDU, MF_MAXDU_LATE, MF_TV, MF_TV_AFTER,
 MF_DU2, MF_LPA, MF_TV_LPA, MF_PHIMIN, MF_PHIMAX, MF_DPREV, MF_RATE_THR, MF_POS_THR, MF_Y_OS, MF_YF, MF_SGN,
 MF_LO, MF_HI) = range(24)
N_MF = 24
# integer metrics per (run, channel)
(MI_CNT_E, MI_UFIN, MI_UFIN_AFTER, MI_DU_FIN, MI_N_OK, MI_N_IN, MI_N_OK_IN, MI_RATE_HIT, MI_RATE_HIT_AFTER,
 MI_POS_HIT, MI_POS_HIT_AFTER, MI_CNT, MI_K_LAST, MI_ANY90, MI_K_LO, MI_K_HI, MI_K_OUT) = range(17)
N_MI = 17

REF_COMMON, REF_SIGNAL = 0, 1
# the law of a channel: the SISO MFSMC step (mfsmc.siso_mfsmc_step), the PID baseline (pid.pid_step), or
# (on every channel) one law over all channels: the coupled-B MIMO law (mimo.mimo_mfsmc_step), the LQR servo
# (lqr.lqr_step), INDI (indi.indi_step) or the model-based SMC (smc.smc_step per channel, coupled by B)
LAW_MFSMC, LAW_PID, LAW_MIMO, LAW_LQR, LAW_INDI, LAW_SMC = 0, 1, 2, 3, 4, 5
# the model-based SMC's logged values per channel: its 9 diagnostics (smc.N_DIAG), then its model's b_ii;
# the places of phi and of the sliding and inside-layer flags among them
SMC_LOGGED, SMC_D_PHI, SMC_D_OK, SMC_D_INSIDE = SMC_N_DIAG + 1, 4, 7, 8

FILTER_NONE, FILTER_FIRST, FILTER_SECOND = 0, 1, 2

# turn coordination of a channel's references (flightmfsmc.coordination.Coordination.term): none, the
# linearized form c phi, or the nonlinear (g/V) sin(phi) cos(theta); the measurements it reads (-1: not
# measured; an index below q is an output, else q + an input)
COORD_NONE, COORD_LINEAR, COORD_NONLINEAR = 0, 1, 2
CI_PHI, CI_P, CI_VT, CI_THETA, CI_Q, CI_R, CI_BETA, CI_BETADOT = range(8)
N_CI = 8
#: standard gravity (m/s^2), as flightmfsmc.coordination.G_MPS2
G_MPS2 = 9.80665

# The arrays of each optional block of the loop's arguments: a kind ("f" float64, "i" int64) and a number of
# dimensions per array, every array C-contiguous.  A block not flown is passed as absent_block(name), arrays of
# these kinds with no element, so that every scenario calls one build of the loop (per kind of plant step):
# numba compiles a function once per distinct argument types, about 10 s each, and None for a missing block
# made one build per combination of blocks (16 in the test suite).  The loop reads a block only when it is
# flown: a law's when every channel's kind is that law (LAW_*), the others when their first array is not
# empty (coordination: per channel of its kinds; identification: a first flag not ID_NONE).
BLOCK_LAYOUTS = {
    "mimo": "f2 f3 f4 f3 f3 f3 f2 f2",
    "lqr": "f3 f3 f3 f2 f1 i1 f2 f2 f2 f2 f2 f2",
    "indi": "f3 f3 f3 f1 f2 f3 f2 f2",
    "smc": "f3 f3 f3 f3 i2 i1 i2 f3 i1 i1 f3 f2 f2 f2",
    "coord": "i1 i2 f2 i3 f3 i2",
    "ident": "i1 i1 f2 f3 f3 f2 f2 f2 f2 f2 f2 f2 f3 f3 f3 f2 i1 f3 i1 f1",
    "flt": "f2 f2 f2 i2 f2 f3 i2 i2 i2 i1 i2 i2 i2 i2 f2 f3 f3 f3 f3 f4 i2 i4 i4 f4 i4 i4 f4",
    "sen": "f2 f2 i1 i1 i1 i2 f3 i3 f3 f3 f3 f3 i2 i1",
    "gust": "f2 f2 f2 f2 i1 i1",
    "cpl": "i1 f2 f2 i1 i1",
    "dith": "f3 i1",
}
_KINDS = {"f": np.float64, "i": np.int64}


@functools.lru_cache(maxsize=None)
def absent_block(name):
    """The arrays of block ``name`` (:data:`BLOCK_LAYOUTS`) when it is not flown: each of its kind and number
    of dimensions, with no element (one tuple per name: there is nothing in it to write)."""
    return tuple(np.zeros((0,) * int(t[1]), dtype=_KINDS[t[0]]) for t in BLOCK_LAYOUTS[name].split())


def check_block(name, arrays):
    """``arrays`` as the loop takes block ``name``: the ``None`` of a block not flown as :func:`absent_block`,
    else the arrays themselves after checking them against :data:`BLOCK_LAYOUTS` (a ``TypeError`` naming the
    block and the array that differs: another layout would build another loop)."""
    if arrays is None:
        return absent_block(name)
    want = BLOCK_LAYOUTS[name].split()
    if len(arrays) != len(want):
        raise TypeError(f"the loop's block {name!r} has {len(arrays)} arrays, expected {len(want)}")
    for i, (a, t) in enumerate(zip(arrays, want)):
        if not (isinstance(a, np.ndarray) and a.dtype == _KINDS[t[0]] and a.ndim == int(t[1])
                and a.flags.c_contiguous):
            got = f"{a.dtype} {a.ndim}-d" if isinstance(a, np.ndarray) else type(a).__name__
            raise TypeError(f"array {i} of the loop's block {name!r} is {got}, expected a C-contiguous "
                            f"{_KINDS[t[0]].__name__} array of {t[1]} dimensions")
    return arrays


def log_width(q, m, n_refs, n_gains, n_diag, faults=False, n_meas=0):
    """Values per row of the log buffer, the float columns of the log in its order: the time, outputs,
    positions, commands, the ``n_meas`` measured signals of sensors, with ``faults`` the plant's inputs,
    the channels' references (``n_refs`` in all), the logged effectiveness values (``n_gains``) and the
    laws' diagnostics (``n_diag``)."""
    return 1 + q + (3 if faults else 2) * m + int(n_meas) + int(n_refs) + int(n_gains) + int(n_diag)


@inline_kernel
def _max(a, b):
    """``numpy.maximum`` of two floats: ``nan`` if either is."""
    if a != a or b != b:
        return math.nan
    return a if a >= b else b


@inline_kernel
def _fmax(a, b):
    """``numpy.fmax``: the other value where one is ``nan``."""
    if a != a:
        return b
    if b != b:
        return a
    return a if a >= b else b


@inline_kernel
def _fmin(a, b):
    """``numpy.fmin``: the other value where one is ``nan``."""
    if a != a:
        return b
    if b != b:
        return a
    return a if a <= b else b


@inline_kernel
def _log_values(dg, r, logbuf, slot, p, kk):
    """Run ``r``'s row of ``dg`` into the log buffer from value ``p`` on; the next value's place."""
    for i in range(dg.shape[1]):
        logbuf[slot, p, kk] = dg[r, i]
        p += 1
    return p


@inline_kernel
def _log_identifier(Pm, isc, ierr, r, logbuf, slot, p, kk):
    """``IncrementalRLS.diagnostics`` after its ``B_hat``: tr P, lambda, the errors, the update flag, into the
    log buffer from value ``p`` on; the next value's place."""
    tr = Pm[r, 0, 0]
    for i in range(1, Pm.shape[1]):
        tr += Pm[r, i, i]
    logbuf[slot, p, kk] = tr
    logbuf[slot, p + 1, kk] = isc[r, S_LAM]
    p += 2
    for i in range(ierr.shape[1]):
        logbuf[slot, p, kk] = ierr[r, i]
        p += 1
    logbuf[slot, p, kk] = 1.0 if isc[r, S_UPDATED] != 0.0 else 0.0
    return p + 1


@inline_kernel
def _meas(Y, Dp, r, i, q):
    """Measurement ``i`` of run ``r``: output ``i`` below ``q``, else the applied position ``i - q``."""
    return Y[r, i] if i < q else Dp[r, i - q]


@kernel
def coordination_term(kind, ix, cp, ri, rw, rn, Y, Dp, r, q):
    """``(term, d term/dt)`` of a coordinated yaw-rate reference from run ``r``'s measurements (rad/s, rad/s^2).

    The float operations of :meth:`flightmfsmc.coordination.Coordination.term`, in its order:
    ``COORD_LINEAR``: ``c phi`` and ``c sum(a_i y_i)`` over the phidot row (``c = cp[0]``);
    ``COORD_NONLINEAR``: ``(g/V) sin(phi) cos(theta)`` (``g/V = 0`` at ``V <= 1`` m/s) and
    ``(g/V) cos(phi) cos(theta) phidot``, ``phidot = p + tan(theta) (q sin(phi) + r cos(phi))`` where
    theta is measured; then, with ``k_beta = cp[1]`` non-zero, ``+ k_beta beta`` and its derivative
    from the betadot row, else a measured betadot.  ``ix`` (N_CI,): the measurements (``CI_*``);
    ``ri, rw, rn``: the rows' measurements, weights and lengths.
    """
    phi = _meas(Y, Dp, r, ix[CI_PHI], q)
    if kind == COORD_LINEAR:
        c = cp[0]
        a = c * phi
        acc = 0.0
        for t in range(rn[0]):
            acc = acc + rw[0, t] * _meas(Y, Dp, r, ri[0, t], q)
        b = c * acc
    else:
        vt = _meas(Y, Dp, r, ix[CI_VT], q)
        theta = _meas(Y, Dp, r, ix[CI_THETA], q) if ix[CI_THETA] >= 0 else 0.0
        c = G_MPS2 / vt if vt > 1.0 else 0.0
        cth = math.cos(theta)
        sphi = math.sin(phi)
        cphi = math.cos(phi)
        a = c * sphi * cth
        phidot = _meas(Y, Dp, r, ix[CI_P], q)
        if ix[CI_THETA] >= 0:
            qv = _meas(Y, Dp, r, ix[CI_Q], q) if ix[CI_Q] >= 0 else 0.0
            rv = _meas(Y, Dp, r, ix[CI_R], q) if ix[CI_R] >= 0 else 0.0
            phidot += math.tan(theta) * (qv * sphi + rv * cphi)
        b = c * cphi * cth * phidot
    kb = cp[1]
    if kb != 0.0:
        a += kb * _meas(Y, Dp, r, ix[CI_BETA], q)
        if rn[1] > 0:
            acc = 0.0
            for t in range(rn[1]):
                acc = acc + rw[1, t] * _meas(Y, Dp, r, ri[1, t], q)
            b += kb * acc
        elif ix[CI_BETADOT] >= 0:
            b += kb * _meas(Y, Dp, r, ix[CI_BETADOT], q)
    return a, b


@inline_kernel
def _cond_ok(th, m_in, cond_max):
    """``IncrementalRLS._cond(B) <= cond_max`` of the square ``B = th[:, :m_in]`` (1 x 1 or 2 x 2: its
    closed forms, the same float operations)."""
    if m_in == 1:
        c = 1.0 if th[0, 0] != 0.0 else math.inf
    else:
        a, b, cc, d = th[0, 0], th[0, 1], th[1, 0], th[1, 1]
        det = abs(a * d - b * cc)
        if det == 0.0:
            c = math.inf
        else:
            f = a * a + b * b + cc * cc + d * d
            g = f * f - 4.0 * det * det
            s1 = math.sqrt(0.5 * (f + math.sqrt(g if not 0.0 > g else 0.0)))     # Python's max(g, 0.0)
            c = s1 * s1 / det
    return c <= cond_max


@kernel
def _identify(r, Y, Dp, q, iidx, ipar, th, Pm, prv, cur, isc, ierr, iinc, ipp, igain, imax, isg, BL, square,
              min_exc):
    """One sample of run ``r``'s online identification (``IncrementalRLS.update``): the measurements ``iidx``
    (the identified derivatives, the channels' positions, the regressor states) into ``cur``, the RLS step
    (:func:`~.rls.rls_update`, dead zone ``min_exc``) and, after an update whose ``B_hat`` is well
    conditioned (square ``B``: ``_cond_ok``), ``B_law = B_hat``; the RLS status."""
    for i in range(iidx.shape[0]):
        cur[r, i] = _meas(Y, Dp, r, iidx[i], q)
    m_in = BL.shape[2]
    st = rls_update(th[r], Pm[r], prv[r], cur[r], isc[r], ierr[r], iinc[r], ipp[r], igain[r], m_in, ipar[r, 0],
                    ipar[r, 1], ipar[r, 2], min_exc, imax[r], isg[r], ipar[r, 5])
    if st == RLS_UPDATED:
        if square == 0 or _cond_ok(th[r], m_in, ipar[r, 4]):
            for i in range(BL.shape[1]):
                for j in range(m_in):
                    BL[r, i, j] = th[r, i, j]
    return st


#: what :func:`_zt_excite` leaves: the run goes on, its RLS went non-finite, the excitation ended (pause)
ZT_GO_ON, ZT_NOT_FINITE, ZT_ENDED = 0, 1, 2


@kernel
def _zt_excite(r, Y, Dp, q, ident, U, in_idx):
    """One controller step of zero tuning's excitation of run ``r`` (``ZeroTuning.excitation`` and ``observe``,
    flightmfsmc.zero_tuning): a doublet on each channel in turn (``+amp`` for a third of the channel's slot,
    ``-amp`` for the next, then 0) as the commands ``U``, one sample of the identification with every sample
    counted (dead zone 0), the sample kept when the estimate took it, the step counted and the excitation flag
    set; ``ZT_ENDED`` at its last step (the caller engages the laws in Python), ``ZT_NOT_FINITE``, or
    ``ZT_GO_ON``."""
    (iflags, iidx, ipar, th, Pm, prv, cur, isc, ierr, iinc, ipp, igain, imax, isg, BL, amp, kzt, smp, nsmp,
     exc) = ident
    C = in_idx.shape[0]
    n_exc = iflags[3]
    slot_z = n_exc // C
    i_ch = min(kzt[r] // slot_z, C - 1)
    jj = kzt[r] - i_ch * slot_z
    third = max(1, slot_z // 3)
    for c in range(C):
        v = 0.0
        if c == i_ch:
            if jj < third:
                v = amp[r, c]
            elif jj < 2 * third:
                v = -amp[r, c]
        U[r, in_idx[c]] = v
    if _identify(r, Y, Dp, q, iidx, ipar, th, Pm, prv, cur, isc, ierr, iinc, ipp, igain, imax, isg, BL, iflags[1],
                 0.0) == RLS_NOT_FINITE:
        return ZT_NOT_FINITE
    if isc[r, S_UPDATED] != 0.0:
        for i in range(iinc.shape[1]):
            smp[r, nsmp[r], i] = iinc[r, i]
        nsmp[r] += 1
    kzt[r] += 1
    exc[r] = 1.0
    return ZT_ENDED if kzt[r] == n_exc else ZT_GO_ON


@kernel
def _identify_B(r, Y, Dp, q, ident, B, Binv, dg, at):
    """One sample of run ``r``'s identification of ``B`` for a law over all channels (:func:`_identify`), then
    ``B = B_law`` (the last well-conditioned estimate), its logged copy in ``dg[at:]`` row by row, and its
    inverse ``Binv`` (:func:`~.inverse.invert_small`).  0; ``RLS_NOT_FINITE`` (the RLS stops the run); -1 when
    ``B_law`` is singular (not reached: the identifier keeps only well-conditioned estimates)."""
    if _identify(r, Y, Dp, q, ident[1], ident[2], ident[3], ident[4], ident[5], ident[6], ident[7], ident[8],
                 ident[9], ident[10], ident[11], ident[12], ident[13], ident[14], ident[0][1],
                 ident[2][r, 3]) == RLS_NOT_FINITE:
        return RLS_NOT_FINITE
    BL = ident[14]
    m = B.shape[0]
    for i in range(m):
        for j in range(m):
            B[i, j] = BL[r, i, j]
            dg[at + i * m + j] = BL[r, i, j]
    return 0 if invert_small(B, Binv) == 0 else -1


@kernel
def _copy_terms(pc, ps, pf, cnt, src, coef, r, e):
    """Phase ``e``'s affine terms of run ``r`` (``pc[r, e]`` ..., shapes (R, E, rows, 2) and (R, E, rows, n + m))
    into its plant's (``cnt[r]`` ...)."""
    for i in range(cnt.shape[1]):
        cnt[r, i, 0] = pc[r, e, i, 0]
        cnt[r, i, 1] = pc[r, e, i, 1]
        for j in range(src.shape[2]):
            src[r, i, j] = ps[r, e, i, j]
            coef[r, i, j] = pf[r, e, i, j]


@kernel
def _run_chunk(r, k0, k1, n_steps, every, dt, ev_dt, k_after, k_from_lim, lp_a, lp_b,
               sc, ss, sf, oc, os_, of, X, Xn, Y, Dp, U, alpha, max_step, pos_lim, max_out, max_cmd,
               in_idx, iy, iyd, iydd, lkind, ndiag, lpar, lst, ldiag, mimo, lqr, indi, smc, ref_mode, traj,
               sig, sig_kc0, fkind, fpar, fst, R, coord, plant_step, ident, flt, sen, gust, cpl, dith, kfrom, resume,
               MF, MI, step_t0, keep_slot, logbuf, lref, lgain, history_every, dec, status, stop_k, rows,
               bad_which, bad_value):
    """Plant steps ``k0 .. k1 - 1`` of run ``r`` (see :func:`closed_loop_chunk`)."""
    C = in_idx.shape[0]
    m = U.shape[1]
    q = Y.shape[1]
    slot = keep_slot[r]
    ks = kfrom[r]
    skip = resume[r] != 0       # the controller of step ks ran before a pause (zero tuning's engagement)
    resume[r] = 0
    phase = ks % every
    kc = ks // every
    # what the laws read: the measured outputs and positions (with sensors), else the true ones
    has_sen = sen[0].shape[0] != 0
    has_flt = flt[0].shape[0] != 0
    has_gust = gust[0].shape[0] != 0
    has_cpl = cpl[0].shape[0] != 0
    has_dith = dith[1].shape[0] != 0
    cpl_varying = has_cpl and cpl[0][2] != 0
    has_ident = ident[0].shape[0] != 0 and ident[0][0] != ID_NONE
    Yl = sen[0] if has_sen else Y
    Dl = sen[1] if has_sen else Dp
    for k in range(ks, k1):
        new_ctrl = phase == 0
        if new_ctrl and not (skip and k == ks):
            for c in range(C):
                if ref_mode[c] == 0:
                    R[r, c, 0] = traj[c, kc, 0]
                    R[r, c, 1] = traj[c, kc, 1]
                    R[r, c, 2] = traj[c, kc, 2]
                else:
                    i = kc - sig_kc0
                    u = sig[r, c, i, 0]
                    fk = fkind[c]
                    if fk == 0:
                        R[r, c, 0] = u
                        R[r, c, 1] = sig[r, c, i, 1]
                        R[r, c, 2] = sig[r, c, i, 2]
                    elif fk == 1:
                        r0, r1, r2, y_next = first_order_step(fst[r, c, 0], u, sig[r, c, i, 1], fpar[c, 0],
                                                              fpar[c, 1], fpar[c, 2], fpar[c, 3])
                        R[r, c, 0] = r0
                        R[r, c, 1] = r1
                        R[r, c, 2] = r2
                        fst[r, c, 0] = y_next
                    else:
                        r0, r1, r2, y_next, yd_next = second_order_step(
                            fst[r, c, 0], fst[r, c, 1], u, fpar[c, 0], fpar[c, 1], fpar[c, 2], fpar[c, 3],
                            fpar[c, 4], fpar[c, 5], fpar[c, 6], fpar[c, 7], fpar[c, 8])
                        R[r, c, 0] = r0
                        R[r, c, 1] = r1
                        R[r, c, 2] = r2
                        fst[r, c, 0] = y_next
                        fst[r, c, 1] = yd_next
            ckind = coord[0]
            for c in range(ckind.shape[0]):     # (an absent block: no channel)
                if ckind[c] != COORD_NONE:      # added to the sampled references, and logged with them
                    ta, tb = coordination_term(ckind[c], coord[1][c], coord[2][c], coord[3][c], coord[4][c],
                                               coord[5][c], Yl, Dl, r, q)
                    R[r, c, 0] = R[r, c, 0] + ta
                    R[r, c, 1] = R[r, c, 1] + tb
            failed = False
            exciting = False
            if (has_ident and ident[0][0] == ID_ZERO_TUNING and ident[16][r] < ident[0][3]
                    and (lkind[0] == LAW_MFSMC or lkind[0] == LAW_MIMO)):
                # zero tuning's excitation (MfsmcSiso.update, MfsmcMimo.update): the doublets, the
                # identification, no law
                exciting = True
                code = _zt_excite(r, Yl, Dl, q, ident, U, in_idx)
                if code == ZT_NOT_FINITE:
                    status[r] = STOPPED_ID_NOT_FINITE
                    stop_k[r] = k
                    rows[r] = k
                    return
                if code == ZT_ENDED:
                    # the engagement is the controller's own Python (bounds, gains, laws rebuilt): the caller does
                    # it and resumes at row k with this step's controller done
                    status[r] = PAUSED
                    stop_k[r] = k
                    rows[r] = k
                    return
            elif has_ident and lkind[0] >= LAW_MIMO and (ident[0][0] == ID_ONLINE or ident[0][2] != 0):
                # MfsmcMimo.update, IndiController.update: the online identification of B (from the derivatives
                # the law acts on), then B_hat = B_law and its inverse, every step, before the law (after zero
                # tuning's engagement only with its adaptation on)
                if has_ident and ident[0][0] == ID_ZERO_TUNING:
                    ident[19][r] = 0.0
                if lkind[0] == LAW_MIMO:
                    code = _identify_B(r, Yl, Dl, q, ident, mimo[2][r, M_B], mimo[2][r, M_BINV], mimo[7][r],
                                       MIMO_N_DIAG * C)
                else:
                    code = _identify_B(r, Yl, Dl, q, ident, indi[1][r], indi[2][r], indi[7][r], INDI_N_DIAG * C)
                if code != 0:
                    status[r] = STOPPED_ID_NOT_FINITE if code == RLS_NOT_FINITE else STOPPED_ZERO_DIVISION
                    stop_k[r] = k
                    rows[r] = k
                    return
            elif has_ident and lkind[0] == LAW_MIMO:
                ident[19][r] = 0.0          # engaged, not adapting: the law with the identified B_hat
            # a law over all channels: its arrays are passed for the law flown, absent blocks for the others
            if lkind[0] == LAW_MIMO and not exciting:
                # one coupled law over all channels: its inputs in channel order, its commands to their inputs
                mpar, mch, mmat, mst, minp, mwork, mu, mdiag = mimo
                for c in range(C):
                    minp[r, I_Y, c] = Yl[r, iy[c]]
                    minp[r, I_YDOT, c] = Yl[r, iyd[c]]
                    minp[r, I_YDDOT, c] = Yl[r, iydd[c]]
                    minp[r, I_D, c] = Dl[r, in_idx[c]]
                    minp[r, I_YD, c] = R[r, c, 0]
                    minp[r, I_YDOTD, c] = R[r, c, 1]
                    minp[r, I_YDDOTD, c] = R[r, c, 2]
                if mimo_mfsmc_step(mpar[r], mch[r], mmat[r], mst[r], minp[r], mwork[r], mu[r], mdiag[r]) != STEP_OK:
                    failed = True
                else:
                    for c in range(C):
                        U[r, in_idx[c]] = mu[r, c]
                    # the logged B_hat is the law's (MfsmcMimo.diagnostics: after an engagement, the new law's)
                    at = MIMO_N_DIAG * C
                    for i in range(C):
                        for j in range(C):
                            mdiag[r, at + i * C + j] = mmat[r, M_B, i, j]
            if lkind[0] == LAW_LQR:
                # the LQR servo law: the fed-back states z from the measurements (outputs, then positions)
                F, Kz, Ki, bd, ldt, iz, xi, z, yv, ydv, lu, ldg = lqr
                for i in range(iz.shape[0]):
                    z[r, i] = Yl[r, iz[i]] if iz[i] < q else Dl[r, iz[i] - q]
                for c in range(C):
                    yv[r, c] = Yl[r, iy[c]]
                    ydv[r, c] = R[r, c, 0]
                lqr_step(F[r], Kz[r], Ki[r], bd[r], ldt[r], xi[r], z[r], yv[r], ydv[r], lu[r], ldg[r])
                for c in range(C):
                    U[r, in_idx[c]] = lu[r, c]
            if lkind[0] == LAW_INDI:
                K, Bm, Binv, ldt, e_int, iinp, lu, ldg = indi
                for c in range(C):
                    iinp[r, INDI_I_Y, c] = Yl[r, iy[c]]
                    iinp[r, INDI_I_YD, c] = R[r, c, 0]
                    iinp[r, INDI_I_YDOTD, c] = R[r, c, 1]
                    iinp[r, INDI_I_YDOT, c] = Yl[r, iyd[c]]
                    iinp[r, INDI_I_D, c] = Dl[r, in_idx[c]]
                indi_step(K[r], Bm[r], Binv[r], ldt[r], e_int[r], iinp[r], lu[r], ldg[r, :INDI_N_DIAG * C])
                for c in range(C):
                    U[r, in_idx[c]] = lu[r, c]
            if lkind[0] == LAW_SMC:
                # the model-based SMC: per channel w = v - K sat(s/phi) less the known coupling of the other
                # inputs' measured positions, then u = B_cc^-1 w (inverse coupling) or w / b_ii
                sp, smf, sst, sx, six, snx, sdi, sdb, snd, sinv, sbinv, sbown, sw, sdg = smc
                dg2 = sdg[r].reshape((C, SMC_LOGGED))
                for c in range(C):
                    known = 0.0
                    for t in range(snd[c]):
                        i = sdi[c, t]
                        known = known + sdb[r, c, t] * (Yl[r, i] if i < q else Dl[r, i - q])
                    for t in range(snx[c]):
                        i = six[c, t]
                        sx[r, c, t] = Yl[r, i] if i < q else Dl[r, i - q]
                    wv = smc_step(sp[r], smf[r], sst[r], dg2, c, Yl[r, iy[c]], Yl[r, iyd[c]], sx[r, c, :snx[c]],
                                  R[r, c, 0], R[r, c, 1], known)
                    sw[r, c] = wv - known
                for c in range(C):
                    if sinv[0] != 0:
                        acc = 0.0
                        for j in range(C):
                            acc = acc + sbinv[r, c, j] * sw[r, j]
                        U[r, in_idx[c]] = acc
                    else:
                        U[r, in_idx[c]] = sw[r, c] / sbown[r, c]
            if has_ident and lkind[0] == LAW_MFSMC and not exciting:
                # the online identification of the SISO laws' b_hat (after zero tuning's engagement only with
                # its adaptation on; flightmfsmc.controllers.mfsmc.MfsmcSiso.update)
                (iflags, iidx, ipar, th, Pm, prv, cur, isc, ierr, iinc, ipp, igain, imax, isg, BL, amp, kzt, smp,
                 nsmp, exc) = ident
                exc[r] = 0.0
                if iflags[0] == ID_ONLINE or iflags[2] != 0:
                    if _identify(r, Yl, Dl, q, iidx, ipar, th, Pm, prv, cur, isc, ierr, iinc, ipp, igain, imax, isg, BL,
                                 iflags[1], ipar[r, 3]) == RLS_NOT_FINITE:
                        status[r] = STOPPED_ID_NOT_FINITE
                        stop_k[r] = k
                        rows[r] = k
                        return
                    for c in range(C):                  # MfsmcSiso._use_identified: b_hat = g_hat c_b
                        lst[r * C + c, S_G_HAT] = BL[r, c, c] / lpar[r * C + c, P_C_B]
            for c in range(C if lkind[0] < LAW_MIMO and not exciting else 0):
                j = in_idx[c]
                if lkind[c] == LAW_MFSMC:
                    u, st = siso_mfsmc_step(lpar, lst, ldiag, r * C + c, Yl[r, iy[c]], Yl[r, iyd[c]],
                                            Yl[r, iydd[c]], Dl[r, j], R[r, c, 0], R[r, c, 1], R[r, c, 2])
                    if st != STEP_OK:
                        failed = True
                        break
                else:
                    u = pid_step(lpar, lst, ldiag, r * C + c, Yl[r, iy[c]], R[r, c, 0], R[r, c, 1])
                U[r, j] = u
            if failed:
                status[r] = STOPPED_ZERO_DIVISION
                stop_k[r] = k
                rows[r] = k
                return
            if has_dith and not exciting:
                # the identification's dither (flightmfsmc.identification.Dither) added to each channel's
                # command, which the law's command memory then holds (MfsmcSiso, MfsmcMimo; INDI has none)
                dlev = dith[0]
                i_d = dith[1][r]
                for c in range(C):
                    j = in_idx[c]
                    v = U[r, j] + dlev[r, i_d, c]
                    U[r, j] = v
                    if lkind[c] == LAW_MFSMC:
                        lst[r * C + c, S_M2] = v
                    elif lkind[0] == LAW_MIMO:
                        mimo[3][r, MIMO_S_U1, c] = v
                dith[1][r] = i_d + 1
        if new_ctrl and cpl_varying:
            # a compiled example plant whose gains vary: the logged ones at t_k, read with the controller's
            # step (the per-step loop's true_gains(k dt)); here, after the law, a law that failed leaves them.
            # With faults, times what they leave of the gain's input (FaultSet.input_factor: 0 when stuck)
            cg, cin = cpl[3], cpl[4]
            tk = k * dt
            for i in range(cg.shape[0]):
                if cg[i] >= 0:
                    v = coefficient(cpl[1][r], cg[i], tk)
                    if has_flt:
                        j = cin[i]
                        v = v * (0.0 if flt[3][r, j] != 0 else flt[2][r, j])
                    lgain[r, i] = v
        # ---- metrics of row k
        after = k >= k_after
        late = k >= k_from_lim
        for c in range(C):
            j = in_idx[c]
            u = U[r, j]
            yc = Y[r, iy[c]]
            e = yc - R[r, c, 0]
            ae = abs(e)
            if after:
                MF[r, c, MF_MAXE] = _max(MF[r, c, MF_MAXE], ae)
            if math.isfinite(e):
                MF[r, c, MF_SUM_E2] += e * e
                MI[r, c, MI_CNT_E] += 1
            if not math.isfinite(u):
                MI[r, c, MI_UFIN] = 0
                if after:
                    MI[r, c, MI_UFIN_AFTER] = 0
            if new_ctrl:
                MF[r, c, MF_MAXU] = _max(MF[r, c, MF_MAXU], abs(u))
                MF[r, c, MF_BU] = lp_b * u
            dlp = 0.0
            if k == 0:
                MF[r, c, MF_UPREV] = u
                MF[r, c, MF_LP] = MF[r, c, MF_BU] + lp_a * u
            else:
                if new_ctrl:
                    adu = abs(u - MF[r, c, MF_UPREV])
                    if after:
                        MF[r, c, MF_MAXDU_LATE] = _max(MF[r, c, MF_MAXDU_LATE], adu)
                    else:
                        MF[r, c, MF_MAXDU] = _max(MF[r, c, MF_MAXDU], adu)
                    if after and k > k_after:
                        MF[r, c, MF_TV_AFTER] += adu
                    else:
                        MF[r, c, MF_TV] += adu
                    if after:
                        qd = adu / ev_dt
                        if not math.isfinite(qd):
                            MI[r, c, MI_DU_FIN] = 0
                        MF[r, c, MF_DU2] += qd * qd
                    MF[r, c, MF_UPREV] = u
                lp = lp_a * MF[r, c, MF_LP] + MF[r, c, MF_BU]
                dlp = abs(lp - MF[r, c, MF_LP])
                MF[r, c, MF_TV_LP] += dlp
                MF[r, c, MF_LP] = lp
            if after:
                if k == k_after:
                    MF[r, c, MF_LPA] = MF[r, c, MF_BU] + lp_a * u
                else:
                    lpa = lp_a * MF[r, c, MF_LPA] + MF[r, c, MF_BU]
                    MF[r, c, MF_TV_LPA] += abs(lpa - MF[r, c, MF_LPA])
                    MF[r, c, MF_LPA] = lpa
            # a sliding-mode channel's counts and boundary layer (the SISO MFSMC law's, the MIMO law's, the SMC's)
            sliding = lkind[c] == LAW_MFSMC
            ok = inside = False
            phi = 0.0
            if sliding:
                ok = ldiag[r * C + c, D_OK] != 0.0
                inside = ldiag[r * C + c, D_INSIDE] != 0.0
                phi = ldiag[r * C + c, D_PHI]
            if lkind[0] == LAW_MIMO:
                sliding = True
                ok = mimo[7][r, MIMO_N_DIAG * c + MIMO_D_OK] != 0.0
                inside = mimo[7][r, MIMO_N_DIAG * c + MIMO_D_INSIDE] != 0.0
                phi = mimo[7][r, MIMO_N_DIAG * c + MIMO_D_PHI]
            if lkind[0] == LAW_SMC:
                sliding = True
                ok = smc[13][r, SMC_LOGGED * c + SMC_D_OK] != 0.0
                inside = smc[13][r, SMC_LOGGED * c + SMC_D_INSIDE] != 0.0
                phi = smc[13][r, SMC_LOGGED * c + SMC_D_PHI]
            if sliding:
                if ok:
                    MI[r, c, MI_N_OK] += 1
                if inside:
                    MI[r, c, MI_N_IN] += 1
                if ok and inside:
                    MI[r, c, MI_N_OK_IN] += 1
                if new_ctrl:
                    MF[r, c, MF_PHIMIN] = _fmin(MF[r, c, MF_PHIMIN], phi)
                    MF[r, c, MF_PHIMAX] = _fmax(MF[r, c, MF_PHIMAX], phi)
            d = Dp[r, j]
            if k > 0 and abs(d - MF[r, c, MF_DPREV]) >= MF[r, c, MF_RATE_THR]:
                MI[r, c, MI_RATE_HIT] += 1
                if late:
                    MI[r, c, MI_RATE_HIT_AFTER] += 1
            if abs(d) >= MF[r, c, MF_POS_THR]:
                MI[r, c, MI_POS_HIT] += 1
                if late:
                    MI[r, c, MI_POS_HIT_AFTER] += 1
            MF[r, c, MF_DPREV] = d
            # control.step_info's samples (a channel whose command is one held step)
            if not k * dt < step_t0[c]:
                if math.isfinite(yc):
                    MI[r, c, MI_CNT] += 1
                    MI[r, c, MI_K_LAST] = k
                else:
                    yc = math.nan
                yf = MF[r, c, MF_YF]
                ratio = yc / yf
                if ratio >= 0.9:
                    MI[r, c, MI_ANY90] = 1
                sg = MF[r, c, MF_SGN]
                if MI[r, c, MI_K_LO] < 0 and (yc - MF[r, c, MF_LO]) * sg >= 0:
                    MI[r, c, MI_K_LO] = k
                if MI[r, c, MI_K_HI] < 0 and (yc - MF[r, c, MF_HI]) * sg >= 0:
                    MI[r, c, MI_K_HI] = k
                if abs(ratio - 1) >= 0.02:
                    MI[r, c, MI_K_OUT] = k
                MF[r, c, MF_Y_OS] = _fmax(MF[r, c, MF_Y_OS], sg * yc)
        # ---- the logged row
        if slot >= 0:
            kk = k - k0
            logbuf[slot, 0, kk] = k * dt
            p = 1
            for i in range(q):
                logbuf[slot, p, kk] = Y[r, i]
                p += 1
            for i in range(m):
                logbuf[slot, p, kk] = Dp[r, i]
                p += 1
            for i in range(m):
                logbuf[slot, p, kk] = U[r, i]
                p += 1
            if has_sen:                 # with sensors: the measured signals they change (<signal>_meas)
                midx = sen[13]
                for i in range(midx.shape[0]):
                    j = midx[i]
                    logbuf[slot, p, kk] = sen[0][r, j] if j < q else sen[1][r, j - q]
                    p += 1
            if has_flt:                 # with faults: what the plant received (its <input>_plant columns)
                for i in range(m):
                    logbuf[slot, p, kk] = flt[1][r, i]
                    p += 1
            for c in range(C):
                for i in range(lref[c]):
                    logbuf[slot, p, kk] = R[r, c, i]
                    p += 1
            for i in range(lgain.shape[1]):
                logbuf[slot, p, kk] = lgain[r, i]
                p += 1
            if lkind[0] >= LAW_MIMO:       # a law over all channels: its diagnostics (then B_hat, if logged)
                if lkind[0] == LAW_MIMO:
                    p = _log_values(mimo[7], r, logbuf, slot, p, kk)
                    if has_ident:           # the identifier's diagnostics after its B_hat (logged in mimo[7])
                        p = _log_identifier(ident[4], ident[7], ident[8], r, logbuf, slot, p, kk)
                        if ident[0][0] == ID_ZERO_TUNING:   # then zero tuning's excitation flag
                            logbuf[slot, p, kk] = ident[19][r]
                            p += 1
                if lkind[0] == LAW_LQR:
                    p = _log_values(lqr[11], r, logbuf, slot, p, kk)
                if lkind[0] == LAW_INDI:
                    p = _log_values(indi[7], r, logbuf, slot, p, kk)
                    if has_ident:
                        p = _log_identifier(ident[4], ident[7], ident[8], r, logbuf, slot, p, kk)
                if lkind[0] == LAW_SMC:
                    p = _log_values(smc[13], r, logbuf, slot, p, kk)
            else:
                for c in range(C):
                    for i in range(ndiag[c]):
                        logbuf[slot, p, kk] = ldiag[r * C + c, i]
                        p += 1
                if has_ident:
                    # IncrementalRLS.diagnostics: B_hat row by row, tr P, lambda, errors, update flag; zero
                    # tuning's excitation flag
                    BL, Pm, isc, ierr = ident[14], ident[4], ident[7], ident[8]
                    for i in range(BL.shape[1]):
                        for j in range(BL.shape[2]):
                            logbuf[slot, p, kk] = BL[r, i, j]
                            p += 1
                    p = _log_identifier(Pm, isc, ierr, r, logbuf, slot, p, kk)
                    if ident[0][0] == ID_ZERO_TUNING:
                        logbuf[slot, p, kk] = ident[19][r]
                        p += 1
        if history_every > 0 and k % history_every == 0:
            h = k // history_every
            for c in range(C):
                dec[3 * c, h, r] = Y[r, iy[c]]
                dec[3 * c + 1, h, r] = R[r, c, 0]
                dec[3 * c + 2, h, r] = U[r, in_idx[c]]
        # ---- the stop rule
        bad = -1
        for i in range(m):
            if not abs(U[r, i]) <= max_cmd[r]:
                bad = i
                break
        if bad < 0:
            for i in range(q):
                if not abs(Y[r, i]) <= max_out[r]:
                    bad = m + i
                    break
        if bad >= 0:
            status[r] = STOPPED_BOUND
            stop_k[r] = k
            rows[r] = k + 1
            bad_which[r] = bad
            bad_value[r] = U[r, bad] if bad < m else Y[r, bad - m]
            return
        if k == n_steps:
            status[r] = DONE
            stop_k[r] = k
            rows[r] = k + 1
            return
        # ---- the faults starting at step k (flightmfsmc.faults.FaultSet.fire): the stuck and delay faults
        # from the run's state, then what the faults of step k leave of the gains, actuator limits, logged
        # effectiveness, limit thresholds of the metrics and the plant's matrices (worked out by the caller)
        if has_flt:
            evk, evn = flt[8], flt[9]
            e = evn[r]
            if e < evk.shape[1] and evk[r, e] == k:
                if flt[20][r, e] < 0:   # the faults of step k raised (a changed model that overflows): a stop
                    status[r] = STOPPED_RAISED
                    stop_k[r] = k
                    rows[r] = k + 1
                    return
                olo = flt[10]
                for o in range(olo[r, e], olo[r, e + 1]):
                    fault_start(flt[11][r, o], flt[12][r, o], flt[13][r, o], flt[14][r, o], flt[0], flt[3], flt[4],
                                flt[5], flt[6], flt[7], r)
                pg, pms, ppl, plg, pthr, pmat = flt[15], flt[16], flt[17], flt[18], flt[19], flt[20]
                for i in range(m):
                    flt[2][r, i] = pg[r, e, i]
                    max_step[r, i] = pms[r, e, i]
                    pos_lim[r, i] = ppl[r, e, i]
                for i in range(lgain.shape[1]):
                    lgain[r, i] = plg[r, e, i]
                for c in range(C):
                    MF[r, c, MF_RATE_THR] = pthr[r, e, c, 0]
                    MF[r, c, MF_POS_THR] = pthr[r, e, c, 1]
                if pmat[r, e] != 0:     # a matrix fault: the plant's new discrete terms from step k on
                    _copy_terms(flt[21], flt[22], flt[23], sc, ss, sf, r, e)
                    _copy_terms(flt[24], flt[25], flt[26], oc, os_, of, r, e)
                evn[r] = e + 1
        # ---- actuators d[k+1] from d[k] and u[k], then the plant over [t_k, t_k+1]
        if not has_flt:
            for i in range(m):
                Dp[r, i] = actuator_step(Dp[r, i], U[r, i], alpha[r, i], max_step[r, i], pos_lim[r, i])
            Din = Dp
        else:
            # with faults the actuators' own positions, and what the plant and the position sensors get of them
            Da = flt[0]
            for i in range(m):
                Da[r, i] = actuator_step(Da[r, i], U[r, i], alpha[r, i], max_step[r, i], pos_lim[r, i])
            fault_transform(Da, Dp, flt[1], flt[2], flt[3], flt[4], flt[5], flt[6], flt[7], r)
            Din = flt[1]
        if plant_step is None and has_cpl:
            # a compiled example plant (flightmfsmc.kernels.examples): RK4 from t_k with the input held
            example_step(cpl[0][0], cpl[1][r], dt, cpl[0][1], k, X[r], Din[r], Y[r], cpl[2][r])
        elif plant_step is None:    # a linear plant (the other branch compiled only for a plant stepped in Python)
            if has_gust:
                # Dryden turbulence: the positions and the gusts held over the step are the plant's input, the
                # new gusts (held over the next step) its last two outputs (TurbulentLinearPlant.step)
                gin = gust[0]
                for i in range(m):
                    gin[r, i] = Din[r, i]
                Din = gin
            linear_step(sc, ss, sf, oc, os_, of, X, Din, Xn, Y, r)
            for i in range(X.shape[1]):
                X[r, i] = Xn[r, i]
            if has_gust:
                vg, pg = dryden_next(gust[1], gust[2], gust[3], gust[4], r)
                Y[r, gust[5][0]] = vg
                Y[r, gust[5][1]] = pg
                gust[0][r, m] = vg
                gust[0][r, m + 1] = pg
        else:
            # a plant that is not compiled: the call back reads the positions d[k+1] just written to Dp[r]
            # and writes the outputs at t_k+1 to Y[r]
            code = plant_step(r)
            if code != 0:
                status[r] = STOPPED_RAISED
                stop_k[r] = k
                rows[r] = k + 1     # row k is logged: the plant failed while advancing from it
                bad_which[r] = code
                return
        if has_sen:             # the sensors measure the new outputs and (sensed) positions
            code = sensors_measure(Y, Dp, sen[0], sen[1], sen[2], sen[3], sen[4], sen[5], sen[6], sen[7], sen[8],
                                   sen[9], sen[10], sen[11], sen[12], r)
            if code != 0:       # a quantized value that is not finite: the per-step loop's stop, row k logged
                status[r] = STOPPED_RAISED
                stop_k[r] = k
                rows[r] = k + 1
                bad_which[r] = code
                return
        phase += 1
        if phase == every:
            phase = 0
            kc += 1
    rows[r] = k1


# Two functions, not one compiled twice: numba's on-disk cache names an entry after the function
# (qualified name and line), not after its options, so ``kernel(f)`` and ``parallel_kernel(f)`` of
# one ``f`` share one cache entry and whichever was compiled first is loaded for both (the parallel
# build then ran on one thread; tests/test_kernels.py checks the two builds are distinct).
def _chunk_serial(plant_step, k0, k1, n_steps, every, dt, ev_dt, k_after, k_from_lim, lp_a, lp_b,
                  sc, ss, sf, oc, os_, of, X, Xn, Y, Dp, U, alpha, max_step, pos_lim, max_out, max_cmd,
                  in_idx, iy, iyd, iydd, lkind, ndiag, lpar, lst, ldiag, mimo, lqr, indi, smc, ref_mode, traj,
                  sig, sig_kc0, fkind, fpar, fst, R, coord, ident, flt, sen, gust, cpl, dith, kfrom, resume,
                  MF, MI, step_t0, keep_slot, logbuf, lref, lgain, history_every, dec, status, stop_k, rows,
                  bad_which, bad_value):
    for r in range(X.shape[0]):
        if status[r] == RUNNING:
            _run_chunk(r, k0, k1, n_steps, every, dt, ev_dt, k_after, k_from_lim, lp_a, lp_b,
                       sc, ss, sf, oc, os_, of, X, Xn, Y, Dp, U, alpha, max_step, pos_lim, max_out, max_cmd,
                       in_idx, iy, iyd, iydd, lkind, ndiag, lpar, lst, ldiag, mimo, lqr, indi, smc, ref_mode, traj,
                       sig, sig_kc0, fkind, fpar, fst, R, coord, plant_step, ident, flt, sen, gust, cpl, dith, kfrom,
                       resume, MF, MI, step_t0, keep_slot, logbuf, lref, lgain, history_every, dec, status, stop_k,
                       rows, bad_which, bad_value)


def _chunk_parallel(plant_step, k0, k1, n_steps, every, dt, ev_dt, k_after, k_from_lim, lp_a, lp_b,
                    sc, ss, sf, oc, os_, of, X, Xn, Y, Dp, U, alpha, max_step, pos_lim, max_out, max_cmd,
                    in_idx, iy, iyd, iydd, lkind, ndiag, lpar, lst, ldiag, mimo, lqr, indi, smc, ref_mode, traj,
                    sig, sig_kc0, fkind, fpar, fst, R, coord, ident, flt, sen, gust, cpl, dith, kfrom, resume,
                    MF, MI, step_t0, keep_slot, logbuf, lref, lgain, history_every, dec, status, stop_k, rows,
                    bad_which, bad_value):
    for i in prange(X.shape[0]):
        r = np.int64(i)     # prange's index is unsigned: a signed one shares _run_chunk's build with the serial loop
        if status[r] == RUNNING:
            _run_chunk(r, k0, k1, n_steps, every, dt, ev_dt, k_after, k_from_lim, lp_a, lp_b,
                       sc, ss, sf, oc, os_, of, X, Xn, Y, Dp, U, alpha, max_step, pos_lim, max_out, max_cmd,
                       in_idx, iy, iyd, iydd, lkind, ndiag, lpar, lst, ldiag, mimo, lqr, indi, smc, ref_mode, traj,
                       sig, sig_kc0, fkind, fpar, fst, R, coord, plant_step, ident, flt, sen, gust, cpl, dith, kfrom,
                       resume, MF, MI, step_t0, keep_slot, logbuf, lref, lgain, history_every, dec, status, stop_k,
                       rows, bad_which, bad_value)


_DOC = """Advance every running run from plant step ``k0`` to ``k1`` (exclusive); resumable.

    Parameters (N runs, n states, m inputs, q outputs, C channels; every array C-contiguous)
    ----------
    plant_step : ctypes function pointer or None
        ``None``: the linear plants step in the loop (the call below is compiled out).  A pointer
        (:func:`flightmfsmc.kernels.external.plant_step_pointer`; serial build only): runs whose plant
        is not compiled; it reads run ``r``'s applied positions ``Dp[r]`` and writes its outputs
        ``Y[r]`` in place of the linear step (``sc .. of``, ``X``, ``Xn`` not read); a non-zero code
        stops the run as ``STOPPED_RAISED`` with row ``k`` logged (``stop_k = k``, ``bad_which`` = the
        code).
    k0, k1, n_steps : int
        The chunk and the last step of the runs (``round(t_final/dt)``).
    every : int
        Controller step in plant steps; ``dt`` the plant step (s), ``ev_dt = every * dt``.
    k_after, k_from_lim : int
        First rows after the transient (metrics' ``transient_s``; the limit activity's, 1e-12 s earlier).
    lp_a, lp_b : float
        Chatter low-pass coefficients ``exp(-2 pi f_c dt)`` and ``1 - lp_a``.
    sc, ss, sf, oc, os_, of : arrays
        Each run's discrete plant: :func:`~.linear.affine_terms` of ``(Ad, Bd)`` and of ``(C, D)``
        (:func:`~.linear.linear_step`).
    X, Xn, Y, Dp, U : (N, n), (N, n), (N, q), (N, m), (N, m)
        State, scratch, outputs, applied positions and commands (state: carried over chunks).
    alpha, max_step, pos_lim : (N, m)
        Actuators (:func:`~.actuator.actuator_step`); ``max_out, max_cmd`` (N,): stop bounds.
    in_idx, iy, iyd, iydd : (C,) int64
        Each channel's input and the output rows of y, ydot, yddot.
    lkind, ndiag : (C,) int64
        Each channel's law (``LAW_MFSMC``: :func:`~.mfsmc.siso_mfsmc_step`, ``LAW_PID``:
        :func:`~.pid.pid_step`; ``LAW_MIMO``, ``LAW_LQR``, ``LAW_INDI`` or ``LAW_SMC`` on every
        channel: one :func:`~.mimo.mimo_mfsmc_step`, :func:`~.lqr.lqr_step` or
        :func:`~.indi.indi_step` over all of them, or :func:`~.smc.smc_step` per channel coupled by B)
        and the number of its diagnostics logged (the first ``ndiag[c]`` of its row of ``ldiag``; the
        laws over all channels log their own arrays').
    lpar, lst, ldiag : (N C, N_PARAMS), (N C, N_STATE), (N C, N_DIAG)
        The laws' constants, states and diagnostics in the layouts of their step functions (a PID row
        uses the first columns), channel ``c`` of run ``r`` in row ``r C + c``.
    mimo : tuple of arrays
        The coupled law of each run when ``lkind[0] == LAW_MIMO``, else :func:`absent_block` (as ``lqr``,
        ``indi`` and ``smc``: the loop reads the block of the law flown only): ``p`` (N, mimo.N_PARAMS), ``ch``
        (N, N_CH, C), ``mat`` (N, N_MAT, C, C), ``st`` (N, N_STATE, C), ``inp`` (N, N_INPUT, C),
        ``work`` (N, N_WORK, C), ``u`` (N, C) and the logged diagnostics (N, MIMO_N_DIAG C + C^2): the
        law's, then ``B_hat`` row by row.
    lqr : tuple of arrays
        The LQR servo law of each run (``lkind[0] == LAW_LQR``, else absent): ``F`` (N, C, C), ``K_z``
        (N, C, n_z), ``K_i`` (N, C, C), ``b_design`` (N, C), its step ``dt`` (N,), ``iz`` (n_z,)
        int64 (each fed-back state's measurement: an output ``< q``, else ``q`` + an input), the
        integrators (N, C), scratch ``z`` (N, n_z), ``y``, ``y_d``, ``u`` (N, C) and the logged
        diagnostics (N, lqr.N_DIAG C).
    indi : tuple of arrays
        INDI of each run (``lkind[0] == LAW_INDI``, else absent): ``K`` (N, 2, C), ``B_hat`` and its
        inverse (N, C, C), ``dt`` (N,), the integrators (N, C), scratch inputs (N, indi.N_INPUT,
        C), ``u`` (N, C) and the logged diagnostics (N, indi.N_DIAG C + C^2): the law's, then
        ``B_hat`` row by row.
    smc : tuple of arrays
        The model-based SMC of each run (``lkind[0] == LAW_SMC``, else absent): per channel the law's
        constants (N, C, smc.N_PARAMS), model rows ``f`` (N, C, n_f), error integrals (N, C, 1),
        scratch states (N, C, n_f), their measurements ``ix`` (C, n_f) int64 and counts (C,), the
        other inputs' measurements (C, n_d) int64, their coefficients (N, C, n_d) and counts (C,),
        ``inverse`` (1,) int64 (1: ``u = B_cc^-1 w``, 0: ``u = w / b_ii``), ``B_cc^-1`` (N, C, C),
        ``b_ii`` (N, C), scratch ``w`` (N, C) and the logged values (N, SMC_LOGGED C).  A
        measurement index below ``q`` is an output, else ``q`` + an input.
    ref_mode : (C,) int64
        ``REF_COMMON``: ``traj[c, kc]`` (C, n_ctrl, 3), one trajectory for all runs; ``REF_SIGNAL``:
        ``sig[r, c, kc - sig_kc0]`` = (u, udot, uddot) of the run's command signal, through the filter
        ``fkind[c]`` with constants ``fpar[c]`` (C, 9) and state ``fst[r, c]`` (N, C, 2).
    R : (N, C, 3)
        The references of the last controller step.
    coord : tuple of arrays
        Each channel's turn coordination (absent: no channel coordinated): its
        kind (``COORD_*``), the measurements it reads (C, N_CI), ``(g_over_v, k_beta)`` (C, 2) and its
        phidot and betadot rows (measurements (C, 2, n_row), weights (C, 2, n_row), lengths (C, 2)); the term of
        :func:`coordination_term` is added to ``y_ref`` and ``ydot_ref`` at each controller step.
    ident : tuple of arrays
        The SISO laws' online identification (absent: none): flags ``(ID_*, square
        B, adapt after zero tuning, excitation steps)`` (4,) int64; the measurements of a sample
        ``iidx`` (the identified derivatives, the channels' positions, the regressor states); per run
        ``(dt, lam_min, trace_max, min_excitation, cond_max, min_abs)`` (N, 6); the RLS arrays of
        :func:`~.rls.rls_update` (``theta, P, prev, cur, sc, err, inc, Pphi, gain``, each with a
        leading run axis); the bounds and signs (N, m, m_in); ``B_law`` (N, m, m_in); zero tuning's
        excitation amplitudes (N, C), excitation step (N,) int64, the samples taken (N, steps, m + n)
        and their count (N,) int64, and the logged excitation flag (N,).
    flt : tuple of arrays
        The runs' input and plant faults (absent: none), E fault steps and O
        stuck or delay faults per run at most: the actuators' own positions ``Da`` (N, m) (``Dp`` is then
        what the position sensors read), what the plant receives ``Dpl`` (N, m), the state of
        :func:`~.faults.fault_transform` (gains (N, m), stuck flags (N, m) int64 and values (N, m), delay
        lines (N, m, cap), heads and lengths (N, m) int64); each run's fault steps (N, E) int64 (``-1``
        after its last), its next one (N,) int64, the range of its stuck and delay faults of each step
        (N, E + 1) int64 and their kind, input, samples (N, O) int64 and value (N, O)
        (:func:`~.faults.fault_start`); after the faults of its step ``e``: the gains, ``max_step`` and
        ``pos_lim`` (N, E, m), the logged effectiveness (N, E, n_gains), the metrics' rate and position
        thresholds of each channel (N, E, C, 2), whether the plant changed (N, E) int64: 1, or -1 when
        the faults of that step raised (the run stops as ``STOPPED_RAISED``, row ``k`` logged), and its
        :func:`~.linear.affine_terms` of ``(Ad, Bd)`` and ``(C, D)`` (N, E, rows, 2 or n + m).
    sen : tuple of arrays
        The runs' sensors (absent: none; :mod:`.sensors`): the measured outputs
        and positions the laws read (N, q), (N, m), each stage's kind, measurement written and read (S,)
        int64, its integer parameters (S, N_IP) int64, its float parameters (N, S, N_FP), the state
        (N, S, N_IS) int64 and (N, S, N_FS), delay lines (N, S, cap), windows (N, S, every), standard normal
        draws (N, S, n) and the next one's place (N, S) int64 (the caller fills them from each stage's own
        generator between calls), and the measurements logged as ``<signal>_meas`` (n_meas,) int64.  The
        measured vector is formed after each plant step; a quantized value that is not finite stops the run as
        ``STOPPED_RAISED`` (``bad_which`` = :data:`~.sensors.SENSOR_FLOOR_INF` or ``_NAN``), row ``k`` logged.
    gust : tuple of arrays
        The runs' Dryden turbulence of a linear plant (absent: calm air; :mod:`.gust`): the plant's input
        (N, m + 2) -- the positions, then the gusts held over the step --, the filters' states (N, N_GS) and
        constants (N, N_GP), standard normal draws (N, n) and the next one's place (N,) int64 (the caller
        fills them from each run's generator between calls), and the places of the two gust outputs (2,) int64,
        written after each plant step with the gusts of the next.
    cpl : tuple of arrays
        A plant compiled in :mod:`.examples` in place of the linear one (absent: none; ``plant_step`` is then
        ``None`` and ``sc .. of`` are not read): its kind, RK4 substeps and whether a logged gain varies in
        time (3,) int64, the coefficients (N, P), RK4 scratch (N, ``WORK`` n) and, per logged effectiveness
        value, the coefficient it is (n_gains,) int64 (-1: none, the value stays as given) and the plant input
        it is the gain of (n_gains,) int64; ``X`` is its state.  Varying gains are
        logged at ``t_k`` at each controller step (with faults: times the input's gain factor, 0 when stuck).
    dith : tuple of arrays
        The identification's dither (absent: none): each run's levels of its next controller steps (N, n_buf,
        C) -- the caller fills them from each run's ``Dither`` between calls -- and the place of the next one
        (N,) int64; added to the commands after the law (not during zero tuning's excitation), and held in the
        SISO or MIMO law's command memory.
    kfrom, resume : (N,) int64
        The step each run takes up in this call (``k0``, or a paused run's step) and whether that
        step's references and controller already ran (a resumed engagement: 1, cleared on entry).
    MF, MI : (N, C, N_MF) float, (N, C, N_MI) int64
        Metric accumulators (``MF_*``, ``MI_*``); ``step_t0`` (C,): start of a step command (``inf``: none).
    keep_slot : (N,) int64
        Block of ``logbuf`` (n_keep, :func:`log_width`, k1 - k0) a run's rows go to, or -1: value ``p``
        of row ``k`` at ``logbuf[slot, p, k - k0]`` (column-major, so each log column is contiguous).
        A row is the log's float columns in its order (:func:`log_width`): ``t = k dt``, outputs,
        positions, commands, the first ``lref[c]`` references of each channel (``lref`` (C,) int64: 3,
        or 2 without ``yddot``) -- with sensors the measured signals, with faults the plant's inputs ``Dpl``,
        between the commands and the references --, the run's logged effectiveness values ``lgain[r]`` (N, n_gains), then
        the diagnostics; so the block of a run is the log's frame as it is (no copy).
    history_every : int
        > 0: ``dec[3c + (0, 1, 2), k // history_every, r]`` = y, y_ref, command of channel c.
    status, stop_k, rows, bad_which, bad_value : (N,)
        ``RUNNING``/``DONE``/``STOPPED_*``/``PAUSED``, the last step, the rows logged, the first offender
        (command index, or ``m`` + output index) and its value.
    """


closed_loop_chunk = kernel(_chunk_serial)
closed_loop_chunk.__doc__ = _DOC
closed_loop_chunk_parallel = parallel_kernel(_chunk_parallel)
closed_loop_chunk_parallel.__doc__ = _DOC
# the place of coord in the loops' arguments after plant_step, which they take first and the per-run function
# right after coord
_I_COORD = list(inspect.signature(_chunk_serial).parameters).index("coord") - 1


def closed_loop_one(plant_step, *args):
    """:func:`closed_loop_chunk` of a batch of one run (its arguments), calling the compiled per-run function
    from Python: no compiled loop over the runs to build for it (about 2 s a variant of the loop, which a
    fresh install pays once per variant), for the cost of one call from Python per chunk."""
    status = args[-5]
    if status[0] == RUNNING:
        _run_chunk(0, *args[:_I_COORD + 1], plant_step, *args[_I_COORD + 1:])


@kernel
def filter_max_abs(kind, fpar, u, udot, fst, out):
    """Largest ``|y_d|`` of each run's filtered command: ``u, udot`` (N, n) samples, ``fst`` (N, 2)
    advanced, ``out`` (N,) running maxima (``numpy.maximum``)."""
    for r in range(u.shape[0]):
        for k in range(u.shape[1]):
            if kind == 0:
                v = u[r, k]
            elif kind == 1:
                v, r1, r2, y_next = first_order_step(fst[r, 0], u[r, k], udot[r, k], fpar[0], fpar[1], fpar[2],
                                                     fpar[3])
                fst[r, 0] = y_next
            else:
                v, r1, r2, y_next, yd_next = second_order_step(fst[r, 0], fst[r, 1], u[r, k], fpar[0], fpar[1],
                                                               fpar[2], fpar[3], fpar[4], fpar[5], fpar[6],
                                                               fpar[7], fpar[8])
                fst[r, 0] = y_next
                fst[r, 1] = yd_next
            out[r] = _max(out[r], abs(v))
