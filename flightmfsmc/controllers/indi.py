"""Incremental nonlinear dynamic inversion (INDI) rate controller with actuator-position feedback.

Owns :class:`IndiController` (its step the compiled :func:`flightmfsmc.kernels.indi.indi_step`):
``u_k = d_k + B_hat^-1 (nu_k - ydot_meas,k)``
with the virtual control ``nu = ydot_d + K_p (y_d - y) + K_i int(y_d - y)``
per channel, ``d_k`` the applied actuator positions and ``ydot_meas`` the
measured rate derivatives; ``B_hat`` (m x m, rows: channel derivatives,
columns: channel inputs) fixed, or adaptive from
:class:`~flightmfsmc.identification.IncrementalRLS` (``adaptive = "rls"``).
Also :func:`plant_effectiveness`, the plant's own ``dydot/dd`` used when a
baseline is given no effectiveness.  It must not know about plants beyond
that one query, nor step or change them.

Timing: with no actuator lag the plant holds ``d_{k+1} = u_k`` over the next
step, so a plant with ``ydot = A x + B d`` gives ``ydot_{k+1} = nu_k +
A (x_{k+1} - x_k)`` with the exact ``B``: the inversion is exact up to the
state change over one step (and exact for ``A = 0`` in the rate rows).
``model_scale`` multiplies ``B_hat`` (and the initial guess of the online
identification): 1 exact, 0.5 or 2 a deliberately wrong effectiveness.
"""
from __future__ import annotations

import math

import numpy as np

from .. import identification
from ..errors import ScenarioError
from ..kernels.indi import I_D, I_Y, I_YD, I_YDOT, I_YDOTD, N_DIAG as INDI_N_DIAG, N_INPUT, indi_step
from ..kernels.inverse import invert_small
from ..schema import Field, one_or_m
from ..units import unit_suffix
from .mfsmc_mimo import check_conditioning


__all__ = ["plant_effectiveness", "IndiController", "SCHEMA", "CHANNEL_SCHEMA", "from_config"]


def plant_effectiveness(plant, ydots, inputs, file=None, key="controller"):
    """``B[i][j] = d ydot_i / d input_j`` from ``plant.input_gain`` at ``t = 0``.

    Raises
    ------
    ScenarioError
        No plant, or a gain that is not finite.
    """
    if plant is None or not callable(getattr(plant, "input_gain", None)):
        raise ScenarioError(file, key, "an effectiveness (the plant gives none)")
    B = np.array([[plant.input_gain(o, u, 0.0) for u in inputs] for o in ydots], dtype=float)
    if not np.all(np.isfinite(B)):
        raise ScenarioError(file, key, "an effectiveness: the plant's input gains are not all finite", B.tolist())
    return B


class IndiController:
    """INDI rate loop over ``m`` channels.

    Parameters
    ----------
    dt : float
        Controller step (s).
    channels : sequence of dict
        Each with ``name``, ``y``, ``ydot``, ``input`` (measurement names).
    measurement_names : sequence of str
    B_hat : array_like, shape (m, m)
        Effectiveness used in the inversion (units of ``ydot`` per input unit).
    K_p : sequence of float
        Proportional rate-loop gain per channel (1/s), ``> 0``.
    K_i : sequence of float
        Integral gain per channel (1/s^2), ``>= 0``.
    cond_max : float
        Largest accepted condition number of ``B_hat``.
    identifier : flightmfsmc.identification.IncrementalRLS, optional
        Online ``B_hat`` (then ``B_hat`` is its initial guess).
    id_states : sequence of str
        Measurement names of the identification's state regressors.
    dither : flightmfsmc.identification.Dither, optional
        Added to every command (excitation for the identification).

    Raises
    ------
    ValueError
        Singular or ill-conditioned ``B_hat`` (condition number in the message),
        bad gains or unknown signal names.
    """

    def __init__(self, dt, channels, measurement_names, B_hat, K_p, K_i, cond_max=1e8, identifier=None,
                 id_states=(), dither=None):
        names = list(measurement_names)
        self.dt = float(dt)
        m = len(channels)
        self.m = m
        self.channel_names = tuple(ch["name"] for ch in channels)
        B = np.atleast_2d(np.asarray(B_hat, dtype=float))
        if B.shape != (m, m) or not np.all(np.isfinite(B)):
            raise ValueError(f"B_hat must be a finite {m} x {m} matrix, got {B.tolist()}")
        self.cond_max = float(cond_max)
        self.cond = check_conditioning(B, self.cond_max)
        self.B0 = B
        self.K_p = [float(v) for v in K_p]
        self.K_i = [float(v) for v in K_i]
        if len(self.K_p) != m or len(self.K_i) != m:
            raise ValueError(f"K_p and K_i need one value per channel ({m})")
        if not all(v > 0 and math.isfinite(v) for v in self.K_p):
            raise ValueError(f"K_p must be positive, got {self.K_p}")
        if not all(v >= 0 and math.isfinite(v) for v in self.K_i):
            raise ValueError(f"K_i must be >= 0, got {self.K_i}")

        def idx(sig, what):
            if sig not in names:
                raise ValueError(f"{what} = {sig!r} is not a measurement; expected one of {names}")
            return names.index(sig)

        self.iy = [idx(ch["y"], f"channel {ch['name']!r}: y") for ch in channels]
        self.iyd = [idx(ch["ydot"], f"channel {ch['name']!r}: ydot") for ch in channels]
        self.iu = [idx(ch["input"], f"channel {ch['name']!r}: input") for ch in channels]
        self.identifier, self.dither = identifier, dither
        self.ix = [idx(s, "identification state") for s in id_states]
        diag = []
        for ch in channels:
            p, yu, ydu, iu = ch["name"], unit_suffix(ch["y"]), unit_suffix(ch["ydot"]), unit_suffix(ch["input"])
            diag += [f"{p}_e_{yu}", f"{p}_e_int_{yu}s", f"{p}_nu_{ydu}", f"{p}_b_hat_{ydu}_per_{iu}"]
        deriv = [ch["ydot"] for ch in channels]
        ins = [ch["input"] for ch in channels]
        diag += [f"B_hat_{o}_by_{i}" for o in deriv for i in ins]
        if identifier is not None:
            diag += identifier.diagnostic_names(deriv, ins)[identifier.m * identifier.m_in:]
        self.diagnostic_names = tuple(diag)
        # the arrays of the compiled step (flightmfsmc.kernels.indi)
        self._K = np.array([self.K_p, self.K_i], dtype=float)
        self._B, self._Binv = np.zeros((m, m)), np.zeros((m, m))
        self._inp = np.zeros((N_INPUT, m))
        self._u = np.zeros(m)
        self._chdiag = np.zeros(INDI_N_DIAG * m)
        self.reset()

    def set_B_hat(self, B):
        """Use ``B`` (m x m) from now on; raises ``ValueError`` when it is singular or ill-conditioned."""
        B = np.asarray(B, dtype=float)
        check_conditioning(B, self.cond_max)
        self._use_B(B)

    def _use_B(self, B):
        """``B_hat = B`` and its inverse: 1 or 2 channels the closed form the compiled loop also takes
        (:func:`flightmfsmc.kernels.inverse.invert_small`), more numpy's (the loop flies those only constant)."""
        self._B[:] = B
        code = invert_small(self._B, self._Binv)
        if code == 1:
            raise np.linalg.LinAlgError(f"B_hat = {self._B.tolist()} is singular")
        if code == 2:
            self._Binv[:] = np.linalg.inv(self._B)

    B_hat = property(lambda self: self._B.tolist(), doc="B_hat in use (list of rows)")
    B_inv = property(lambda self: self._Binv.tolist(), doc="its inverse (list of rows)")
    e_int = property(lambda self: self._e_int.tolist(), doc="integrals of y - y_d (units of y times s)")

    def reset(self, seed=None):
        """Recreate all state: integrators, ``B_hat``, the identification and the dither."""
        self._e_int = np.zeros(self.m)
        if self.identifier is not None:
            self.identifier.reset()
            self.set_B_hat(self.identifier.B_law)
        else:
            self.set_B_hat(self.B0)
        if self.dither is not None:
            self.dither.reset(seed)
        self._diag = [0.0] * len(self.diagnostic_names)

    def update(self, y, r):
        """One step (:func:`flightmfsmc.kernels.indi.indi_step`): measurements ``y``, references ``r``."""
        inp = self._inp
        d = [y[i] for i in self.iu]
        ydot = [y[i] for i in self.iyd]
        idt = self.identifier
        if idt is not None:
            # B_law is the last estimate that passed the identifier's own condition check (cond_max no larger
            # than this controller's): used as it is, as the compiled loop uses it
            self._use_B(np.asarray(idt.update(ydot, d, [y[i] for i in self.ix]), dtype=float))
        inp[I_Y] = [y[i] for i in self.iy]
        inp[I_YD] = [c[0] for c in r]
        inp[I_YDOTD] = [c[1] for c in r]
        inp[I_YDOT], inp[I_D] = ydot, d
        indi_step(self._K, self._B, self._Binv, self.dt, self._e_int, inp, self._u, self._chdiag)
        u = self._u.tolist()
        if self.dither is not None:
            u = [a + b for a, b in zip(u, self.dither.next())]
        diag = self._chdiag.tolist() + self._B.ravel().tolist()
        if idt is not None:
            diag += idt.diagnostics()[idt.m * idt.m_in:]
        self._diag = diag
        return u

    def diagnostics(self):
        return list(self._diag)


# ---------------------------------------------------------------- scenario hook
SCHEMA = {
    "B_hat": Field("matrix", [[0.0]], doc="effectiveness B_hat (m x m; rows: channel derivatives ydot, columns: "
                                          "channel inputs, in the order of the [channels] tables; units of ydot "
                                          "per input unit); [[0.0]] takes the plant's own input gains at t = 0"),
    "K_p": Field("floats", [5.0], doc="proportional rate-loop gain per channel, or one for all (1/s)"),
    "K_i": Field("floats", [0.0], doc="integral rate-loop gain per channel, or one for all (1/s^2)"),
    "model_scale": Field("float", 1.0, low=0.0, low_open=True,
                         doc="factor on B_hat (and the identification's initial guess): 1 exact, 0.5 or 2 "
                             "deliberately wrong"),
    "cond_max": Field("float", 1e8, low=1.0, doc="largest accepted condition number of B_hat"),
    "adaptive": Field("str", "none", choices=("none", "rls"),
                      doc="'rls': B_hat from online incremental RLS ([controller.identification])"),
    "identification": identification.ID_SCHEMA,
}
CHANNEL_SCHEMA = None


def from_config(cfg, channels, measurement_names, dt, file=None, plant=None, actuators=None):
    """Build :class:`IndiController` from the validated ``[controller]`` table."""
    m = len(channels)
    deriv = [ch.ydot for ch in channels]
    ins = [ch.input for ch in channels]
    if cfg["B_hat"] == [[0.0]]:
        B = plant_effectiveness(plant, deriv, ins, file, "controller.B_hat")
    else:
        B = np.asarray(cfg["B_hat"], dtype=float)
        if B.shape != (m, m):
            raise ScenarioError(file, "controller.B_hat", f"a {m} x {m} matrix (one row and column per channel)",
                                cfg["B_hat"])
    B = B * cfg["model_scale"]
    K_p = one_or_m(cfg["K_p"], m, file, "controller.K_p")
    K_i = one_or_m(cfg["K_i"], m, file, "controller.K_i")
    idc = cfg["identification"]
    identifier, dither = None, None
    if cfg["adaptive"] == "rls":
        try:
            check_conditioning(B, cfg["cond_max"])
        except ValueError as exc:
            raise ScenarioError(file, "controller.B_hat", str(exc)) from None
        identifier = identification.from_config(idc, B, dt, file)
        identifier.cond_max = min(identifier.cond_max, cfg["cond_max"])
        if idc["dither_amplitude"] > 0:
            dither = identification.Dither(idc["dither_amplitude"], idc["dither_hold_steps"], m)
    elif idc["enabled"]:
        raise ScenarioError(file, "controller.adaptive", "'rls' when controller.identification.enabled = true "
                            "(INDI selects the online B_hat with adaptive = \"rls\")", cfg["adaptive"])
    specs = [dict(name=ch.name, y=ch.y, ydot=ch.ydot, input=ch.input) for ch in channels]
    try:
        return IndiController(dt, specs, measurement_names, B, K_p, K_i, cfg["cond_max"], identifier,
                              idc["states"] if identifier is not None else (), dither)
    except ValueError as exc:
        raise ScenarioError(file, "controller", str(exc)) from None
