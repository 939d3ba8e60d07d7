"""Online identification of the input-influence (effectiveness) matrix.

Owns :class:`IncrementalRLS` (its step the compiled :func:`flightmfsmc.kernels.rls.rls_update`):
recursive least squares with bounded-gain
forgetting on the incremental model ``ydot_k - ydot_{k-1} = B (d_k - d_{k-1})
+ A (x_k - x_{k-1})`` (the thesis's future work: real-time estimation of the
input-influence matrix), with a dead zone on weak
excitation, elementwise bounds and optional sign constraints on ``B_hat``, a
conditioning guard, and its diagnostics.  Both the SISO and the MIMO MFSMC
laws use it as their ``b_hat`` / ``B_hat`` source.  It must not know about
control laws, plants or scenario files beyond its own parameters, and it never
touches the commands (dither is added by the controller that owns it).
"""
from __future__ import annotations

import math

import numpy as np

from .units import time_derivative, unit_suffix
from .kernels.rls import N_SCALARS, RLS_NOT_FINITE, RLS_UPDATED, S_HAS_PREV, S_LAM, S_UPDATED, project, rls_update

__all__ = ["NOT_FINITE", "IncrementalRLS", "ID_SCHEMA", "from_config", "Dither"]


#: what an update that made the estimate non-finite raises (ArithmeticError), also the compiled loop's reason
NOT_FINITE = "the effectiveness estimate became non-finite"


class IncrementalRLS:
    """Multi-output RLS on measured increments, common regressor.

    The regressor at sample ``k`` is ``phi_k = [(d_k - d_{k-1})/dt ; (x_k -
    x_{k-1})/dt]`` (actuator positions, then measured states) and the target
    ``z_k = (ydot_k - ydot_{k-1})/dt`` (one entry per controlled output).  The
    parameters ``Theta = [B_hat | A_hat]`` (shape ``(m, m_in + n)``) follow
    ``Theta += e k^T`` with ``e = z - Theta phi`` (a-priori prediction error),
    ``k = P phi / (lam + phi^T P phi)``, ``P = (P - k phi^T P) / lam``.

    Bounded-gain forgetting: ``lam = 1 - (1 - lam_min) (1 - tr P / trace_max)``
    clipped to ``[lam_min, 1]``, the discrete analogue of the thesis's
    ``lambda_f = lambda0 (1 - |P|/k0)`` (3.236): forgetting stops as the gain
    approaches its bound, so ``P`` cannot wind up.

    Parameters
    ----------
    dt : float
        Sample period (s).
    B0 : array_like, shape (m, m_in)
        Initial guess of ``B`` (units of ``ydot`` per unit input per second).
    n_states : int
        Number of measured-state regressors (0 regresses on inputs only).
    P0 : float
        Initial covariance ``P0 * I`` (regressor units squared, inverse).
    lam_min : float
        Smallest forgetting factor, in ``(0, 1]``.
    trace_max : float
        Bound of ``tr P`` for the bounded-gain forgetting, ``> P0 * size``.
    min_excitation : float
        Dead zone: no update when ``|(d_k - d_{k-1})/dt|_inf`` is below this
        (input unit per second).
    max_abs : array_like or float, optional
        Bound of ``|B_hat_ij|`` (scalar or ``(m, m_in)``); ``None`` for none.
    signs : array_like, optional
        ``(m, m_in)`` of ``+1``, ``-1`` or ``0`` (free): entries with a sign are
        kept on that side of zero (projection onto ``[0, inf)`` or ``(-inf, 0]``,
        with ``min_abs`` as the margin).
    min_abs : float
        Smallest ``|B_hat_ij|`` for sign-constrained entries.
    cond_max : float
        For square ``B``: an update whose ``B_hat`` would have a condition
        number above this is not passed on (:attr:`B_law` keeps the last good one).
    """

    def __init__(self, dt, B0, n_states=0, P0=1e3, lam_min=0.995, trace_max=1e6, min_excitation=1e-3,
                 max_abs=None, signs=None, min_abs=1e-6, cond_max=1e6):
        B0 = np.atleast_2d(np.asarray(B0, dtype=float))
        if B0.ndim != 2 or not np.all(np.isfinite(B0)):
            raise ValueError(f"B0 must be a finite (m, m_in) matrix, got {B0.tolist()!r}")
        if not (isinstance(n_states, int) and n_states >= 0):
            raise ValueError(f"n_states must be an integer >= 0, got {n_states!r}")
        if not dt > 0:
            raise ValueError(f"dt must be positive, got {dt!r}")
        if not P0 > 0:
            raise ValueError(f"P0 must be positive, got {P0!r}")
        if not 0 < lam_min <= 1:
            raise ValueError(f"lam_min must be in (0, 1], got {lam_min!r}")
        self.m, self.m_in = B0.shape
        self.n_states = n_states
        self.n_par = self.m_in + n_states
        if not trace_max > P0 * self.n_par:
            raise ValueError(f"trace_max must exceed P0 * {self.n_par} = {P0 * self.n_par:g}, got {trace_max!r}")
        if not min_excitation >= 0:
            raise ValueError(f"min_excitation must be >= 0, got {min_excitation!r}")
        self.dt = float(dt)
        self.B0 = B0.copy()
        self.P0, self.lam_min, self.trace_max = float(P0), float(lam_min), float(trace_max)
        self.min_excitation = float(min_excitation)
        if max_abs is None:
            self.max_abs = np.full(B0.shape, np.inf)
        else:
            self.max_abs = np.broadcast_to(np.asarray(max_abs, dtype=float), B0.shape).copy()
            if not np.all(self.max_abs > 0):
                raise ValueError(f"max_abs must be positive, got {np.asarray(max_abs).tolist()!r}")
        if signs is None:
            self.signs = np.zeros(B0.shape)
        else:
            self.signs = np.ascontiguousarray(signs, dtype=float)
            if self.signs.shape != B0.shape or not np.all(np.isin(self.signs, (-1.0, 0.0, 1.0))):
                raise ValueError(f"signs must be a {B0.shape} matrix of -1, 0, +1, got {np.asarray(signs).tolist()!r}")
        self.min_abs = float(min_abs)
        self.cond_max = float(cond_max)
        self.square = self.m == self.m_in
        # an all-zero B0 is the uninformative prior of zero tuning: the law does not use B_law before it is identified
        if self.square and np.any(B0 != 0) and np.linalg.cond(self._project(B0.copy())) > cond_max:
            raise ValueError(f"the initial B_hat has condition number {np.linalg.cond(B0):.3g} > cond_max = "
                             f"{cond_max:g}: {B0.tolist()}")
        self.reset()

    def _project(self, B):
        """Apply the bounds and sign constraints to ``B`` (m x m_in) in place
        (:func:`~flightmfsmc.kernels.rls.project`); return it."""
        project(B, B.shape[1], self.max_abs, self.signs, self.min_abs)
        return B

    def reset(self):
        """Recreate all state: parameters, covariance, previous sample."""
        self.theta = np.zeros((self.m, self.n_par))
        self.theta[:, :self.m_in] = self._project(self.B0.copy())
        self.P = np.eye(self.n_par) * self.P0
        self._prev = np.zeros(self.m + self.n_par)
        self._cur = np.zeros(self.m + self.n_par)
        self._sc = np.zeros(N_SCALARS)
        self._sc[S_LAM] = 1.0
        self.B_law = self.theta[:, :self.m_in].copy()
        self.err = np.zeros(self.m)
        # the sample of the last step (target, regressor), views of the increments, for residual statistics
        self._inc = np.zeros(self.m + self.n_par)
        self.z, self.phi = self._inc[:self.m], self._inc[self.m:]
        self._Pphi, self._gain = np.zeros(self.n_par), np.zeros(self.n_par)

    lam = property(lambda self: float(self._sc[S_LAM]), doc="forgetting factor of the last update")
    updated = property(lambda self: bool(self._sc[S_UPDATED] != 0.0),
                       doc="whether the last sample updated the estimate")

    @property
    def prev(self):
        """The previous sample (``ydot``, ``d``, ``x``), ``None`` before the first."""
        return self._prev.copy() if self._sc[S_HAS_PREV] != 0.0 else None

    def _cond(self, B):
        """2-norm condition number of the square ``B``: closed form for 1 x 1 and 2 x 2 (as
        ``numpy.linalg.cond`` up to rounding, without its per-call cost), numpy's otherwise."""
        if self.m == 1:
            return 1.0 if B[0, 0] != 0.0 else math.inf
        if self.m == 2:
            a, b, c, d = float(B[0, 0]), float(B[0, 1]), float(B[1, 0]), float(B[1, 1])
            det = abs(a * d - b * c)
            if det == 0.0:
                return math.inf
            f = a * a + b * b + c * c + d * d           # s1^2 + s2^2; s1 s2 = |det|
            s1 = math.sqrt(0.5 * (f + math.sqrt(max(f * f - 4.0 * det * det, 0.0))))
            return s1 * s1 / det                       # s1 / s2 = s1^2 / (s1 s2)
        return float(np.linalg.cond(B))

    def update(self, ydot, d, x=()):
        """Take sample ``k`` (:func:`flightmfsmc.kernels.rls.rls_update`); return ``B_hat`` for the law,
        shape ``(m, m_in)``.

        Parameters
        ----------
        ydot : sequence of float
            Measured derivative of each controlled output at ``k``.
        d : sequence of float
            Applied actuator positions at ``k`` (held over the step that ended at ``k``).
        x : sequence of float
            Measured states at ``k`` (``n_states`` values).

        Raises
        ------
        ValueError
            Not ``m`` + ``m_in`` + ``n_states`` values in all.
        ArithmeticError
            The estimate became non-finite.
        """
        m, m_in = self.m, self.m_in
        if len(ydot) != m or len(d) != m_in or len(x) != self.n_states:
            raise ValueError(f"need {m} ydot, {m_in} d and {self.n_states} x values, got "
                             f"{len(ydot) + len(d) + len(x)} in all")
        cur = self._cur
        cur[:m] = ydot
        cur[m:m + m_in] = d
        if self.n_states:
            cur[m + m_in:] = x
        st = rls_update(self.theta, self.P, self._prev, cur, self._sc, self.err, self._inc, self._Pphi, self._gain,
                        m_in, self.dt, self.lam_min, self.trace_max, self.min_excitation, self.max_abs, self.signs,
                        self.min_abs)
        if st == RLS_UPDATED:
            B = self.theta[:, :m_in]
            if not self.square or self._cond(B) <= self.cond_max:
                self.B_law = B.copy()
        elif st == RLS_NOT_FINITE:
            raise ArithmeticError(NOT_FINITE)
        return self.B_law

    def state_arrays(self):
        """The arrays :func:`~flightmfsmc.kernels.rls.rls_update` advances, as they are now (not copies):
        ``theta, P, prev, cur, sc, err, inc, Pphi, gain`` (the compiled closed loop starts from them)."""
        return (self.theta, self.P, self._prev, self._cur, self._sc, self.err, self._inc, self._Pphi, self._gain)

    @property
    def A_hat(self):
        """Estimated state coefficients, shape ``(m, n_states)``."""
        return self.theta[:, self.m_in:].copy()

    def diagnostics(self):
        """``B_hat`` (row-major), ``tr P``, forgetting factor, prediction errors, update flag."""
        sc = self._sc
        return (self.B_law.ravel().tolist() + [float(self.P.trace()), float(sc[S_LAM])] + self.err.tolist()
                + [1.0 if sc[S_UPDATED] != 0.0 else 0.0])

    def diagnostic_names(self, ydot_names, input_names, prefix="id"):
        """Column names (with units) of :meth:`diagnostics`."""
        names = [f"{prefix}_B_hat_{yd}_by_{u}" for yd in ydot_names for u in input_names]
        names += [f"{prefix}_P_trace_nd", f"{prefix}_lambda_nd"]
        # the error of the increment over the step divided by dt: the derivative's unit per second
        names += [f"{prefix}_pred_err_{yd.split('_', 1)[0]}_{time_derivative(unit_suffix(yd))}"
                  for yd in ydot_names]
        return names + [f"{prefix}_updated_flag"]


# ---------------------------------------------------------------- scenario hook
from .schema import Field  # noqa: E402

ID_SCHEMA = {
    "enabled": Field("bool", False, doc="identify B_hat online (incremental RLS)"),
    "states": Field("strs", [], doc="measured states used as regressors (plant outputs, e.g. 'beta_rad')"),
    "B0": Field("matrix", [[0.0]], doc="initial guess of B (m x m), rows: channel outputs, cols: channel inputs; "
                                      "[[0.0]] means the law's own initial B_hat"),
    "P0": Field("float", 1e3, low=0.0, low_open=True, doc="initial covariance P0 * I"),
    "lam_min": Field("float", 0.995, low=0.0, low_open=True, high=1.0, doc="smallest forgetting factor"),
    "trace_max": Field("float", 1e6, low=0.0, low_open=True, doc="bound of trace(P)"),
    "min_excitation": Field("float", 1e-3, low=0.0, doc="dead zone on |delta d|/dt (input unit/s)"),
    "max_abs": Field("float", math.inf, low=0.0, low_open=True, allow_inf=True,
                     doc="bound of |B_hat_ij| as a multiple of max|B0|"),
    "max_abs_value": Field("float", 0.0, low=0.0, doc="bound of |B_hat_ij| in B's units (> 0: used instead of "
                                                    "max_abs, so the bound does not move with the initial guess)"),
    "signs": Field("matrix", [[0.0]], doc="m x m of +1, -1, 0 (free); [[0.0]] for none"),
    "min_abs": Field("float", 1e-6, low=0.0, doc="margin from zero of sign-constrained entries"),
    "cond_max": Field("float", 1e6, low=1.0, doc="largest condition number passed to the law"),
    "dither_amplitude": Field("float", 0.0, low=0.0, doc="PRBS dither added to every command (input unit)"),
    "dither_hold_steps": Field("int", 20, low=1, doc="controller steps each dither level is held"),
}


def from_config(cfg, B_guess, dt, file=None, key="controller.identification"):
    """Build :class:`IncrementalRLS` from a validated :data:`ID_SCHEMA` table.

    Parameters
    ----------
    cfg : dict
    B_guess : array_like
        The law's own initial ``B_hat``, used when ``cfg['B0']`` is ``[[0.0]]``.
    dt : float
        Controller step (s).
    """
    from .errors import ScenarioError

    B_guess = np.atleast_2d(np.asarray(B_guess, dtype=float))
    B0 = B_guess if cfg["B0"] == [[0.0]] else np.asarray(cfg["B0"], dtype=float)
    if B0.shape != B_guess.shape:
        raise ScenarioError(file, f"{key}.B0", f"a {B_guess.shape[0]} x {B_guess.shape[1]} matrix", cfg["B0"])
    signs = None if cfg["signs"] == [[0.0]] else cfg["signs"]
    if signs is not None and np.asarray(signs).shape != B0.shape:
        raise ScenarioError(file, f"{key}.signs", f"a {B0.shape[0]} x {B0.shape[1]} matrix of -1, 0, +1", signs)
    if cfg["max_abs_value"] > 0:
        max_abs = cfg["max_abs_value"]
    else:
        max_abs = None if math.isinf(cfg["max_abs"]) else cfg["max_abs"] * float(np.max(np.abs(B0)))
    try:
        return IncrementalRLS(dt, B0, n_states=len(cfg["states"]), P0=cfg["P0"], lam_min=cfg["lam_min"],
                              trace_max=cfg["trace_max"], min_excitation=cfg["min_excitation"],
                              max_abs=max_abs, signs=signs, min_abs=cfg["min_abs"], cond_max=cfg["cond_max"])
    except ValueError as exc:
        raise ScenarioError(file, key, str(exc)) from None


class Dither:
    """Seeded pseudo-random binary dither, one independent sequence per input.

    Parameters
    ----------
    amplitude : float
        Level (input unit); 0 switches it off.
    hold_steps : int
        Controller steps each level is held.
    m : int
        Number of inputs.
    """

    def __init__(self, amplitude, hold_steps, m):
        self.amplitude, self.hold, self.m = float(amplitude), int(hold_steps), int(m)
        self.reset(None)

    def reset(self, seed):
        self.rng = np.random.default_rng(seed)
        self.k = 0
        self.level = [0.0] * self.m

    def next(self):
        """The dither of this controller step, one value per input."""
        if self.amplitude == 0.0:
            return self.level
        return self.levels(1)[0].tolist()

    def levels(self, n):
        """The dither of the next ``n`` controller steps, an (n, m) array (what ``n`` calls of :meth:`next`
        return, from the same stream: a new level per input every ``hold_steps``, ``+-amplitude`` with
        probability 1/2 each, held in between)."""
        out = np.empty((n, self.m))
        if self.amplitude == 0.0:
            out[:] = self.level
            return out
        k0 = self.k
        starts = [i for i in range(n) if (k0 + i) % self.hold == 0]      # the steps that draw a new level
        draws = self.amplitude * np.where(self.rng.random((len(starts), self.m)) < 0.5, -1.0, 1.0)
        level = np.asarray(self.level, dtype=float)
        j = 0
        for i in range(n):
            if j < len(starts) and starts[j] == i:
                level = draws[j]
                j += 1
            out[i] = level
        self.level = level.tolist()
        self.k = k0 + n
        return out
