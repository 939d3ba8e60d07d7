"""The coupled-B MIMO model-free sliding mode control law (thesis 3.205-3.210).

Owns :class:`MimoMfsmcLaw` (m channels, one 2x2 or m x m input-influence
matrix ``B_hat`` and bound ratio ``beta`` computed elementwise from ``B_upp``
and ``B_low`` as the appendix does, with a sign-preserving option; the matrix
and per-channel readings of ``beta``; the memory readings of the SISO law;
per-channel boundary layers with the derived branch test), a thin wrapper over the compiled
step :func:`flightmfsmc.kernels.mimo.mimo_mfsmc_step`, and :class:`MfsmcMimo`, the controller
around it, which can take ``B_hat`` from an
online :class:`~flightmfsmc.identification.IncrementalRLS`.  Equations are
those the project derived (docs/method.md, MIMO section).  It must not know about
plants, actuators or scenario files beyond its own parameters.
"""
from __future__ import annotations

import math

import numpy as np

from .. import identification, zero_tuning
from ..kernels.mfsmc import STEP_OK
from ..kernels.mimo import (C_BETA_ETA, C_BETA_II, C_ETA, C_LAM, I_D, I_Y, I_YD, I_YDDOT, I_YDDOTD,
                             I_YDOT, I_YDOTD, M_AB1, M_ABS, M_B, M_BINV, N_CH, N_DIAG, N_INPUT, N_MAT,
                             N_STATE, N_WORK, S_D_PREV, S_E_INT, S_HAS_D_PREV, S_PHI, S_U1, S_U2,
                             mimo_mfsmc_step, mimo_parameters)
from ..kernels.inverse import invert_small
from ..units import time_integral, unit_suffix
from .mfsmc import MEMORY_READINGS, check_layer_start, layer_starts_at_zero


__all__ = ["bhat_beta", "check_conditioning", "MimoMfsmcLaw", "PER_CHANNEL", "MfsmcMimo", "SCHEMA", "from_config"]


def bhat_beta(B_upp, B_low, sign_preserving=False):
    """``B_hat = (B_upp o B_low)^(1/2)`` and ``beta = (B_upp ./ B_low)^(1/2)`` elementwise.

    As the appendix computes them: the elementwise square root loses the
    signs of ``B_hat`` unless ``sign_preserving`` (then ``B_hat_ij`` takes the
    sign of ``B_upp_ij``).

    Raises
    ------
    ValueError
        When the shapes differ, an entry of ``B_low`` is zero, or an entry's
        bounds have opposite signs.
    """
    Bu = np.atleast_2d(np.asarray(B_upp, dtype=float))
    Bl = np.atleast_2d(np.asarray(B_low, dtype=float))
    if Bu.shape != Bl.shape or Bu.shape[0] != Bu.shape[1]:
        raise ValueError(f"B_upp and B_low must be square matrices of one shape, got {Bu.shape} and {Bl.shape}")
    if not (np.all(np.isfinite(Bu)) and np.all(np.isfinite(Bl))):
        raise ValueError("B_upp and B_low must be finite")
    bad = np.argwhere(~(Bu * Bl > 0))
    if bad.size:
        i, j = bad[0]
        raise ValueError(f"B_upp[{i}][{j}] = {Bu[i, j]:g} and B_low[{i}][{j}] = {Bl[i, j]:g} must be non-zero "
                         f"and of one sign (elementwise bounds of one entry)")
    Bhat = np.sqrt(Bu * Bl)
    if sign_preserving:
        Bhat *= np.sign(Bu)
    beta = np.sqrt(Bu / Bl)
    return Bhat, beta


def check_conditioning(B, cond_max, what="B_hat"):
    """Raise ``ValueError`` (condition number in the message) if ``B`` is singular or ill-conditioned."""
    c = np.linalg.cond(B)
    if not c <= cond_max:
        raise ValueError(f"{what} = {np.asarray(B).tolist()} is singular or ill-conditioned: condition number "
                         f"{c:.4g} > cond_max = {cond_max:g}; no pseudo-inverse is used")
    return c


class MimoMfsmcLaw:
    """The coupled-B MIMO law for ``m`` channels (3.205-3.210).

    Parameters
    ----------
    dt : float
        Controller step (s).
    B_upp, B_low : array_like, shape (m, m)
        Elementwise bounds of the input-influence matrix (rows: channel
        outputs, columns: channel inputs).
    order : {1, 2}
        1: rate law (3.237), 2: ``s = edot + lambda e`` (3.101).
    lam, eta : float or sequence of float
        Slope (rad/s) and reaching gain per channel.
    sigma_u : float
        Memory-term error bound (3.100).
    memory : str
        One of :data:`~flightmfsmc.controllers.mfsmc.MEMORY_READINGS`.
    sign_preserving : bool
        Keep the signs of ``B_upp`` in ``B_hat`` (the appendix loses them).
    beta_mode : {"matrix", "per_channel"}
        ``"matrix"``: the cross sums of 3.206/3.207; ``"per_channel"``:
        ``beta_i = max_j beta_ij`` and no cross sums.
    boundary_layer : {"varying", "constant"}
    phi_const : float or sequence of float
        Constant boundary layers (units of ``s``).
    switching : {"sat", "sign"}
    cond_max : float
        Largest accepted condition number of ``B_hat``.
    """

    def __init__(self, dt, B_upp, B_low, order=1, lam=5.0, eta=0.1, sigma_u=0.2, memory="actuator1",
                 sign_preserving=False, beta_mode="matrix", boundary_layer="varying", phi_const=0.5,
                 switching="sat", cond_max=1e8):
        if order not in (1, 2):
            raise ValueError(f"order must be 1 or 2, got {order!r}")
        if memory not in MEMORY_READINGS:
            raise ValueError(f"memory must be one of {MEMORY_READINGS}, got {memory!r}")
        if beta_mode not in ("matrix", "per_channel"):
            raise ValueError(f"beta_mode must be 'matrix' or 'per_channel', got {beta_mode!r}")
        if boundary_layer not in ("varying", "constant"):
            raise ValueError(f"boundary_layer must be 'varying' or 'constant', got {boundary_layer!r}")
        if switching not in ("sat", "sign"):
            raise ValueError(f"switching must be 'sat' or 'sign', got {switching!r}")
        Bhat, beta = bhat_beta(B_upp, B_low, sign_preserving)
        m = Bhat.shape[0]
        self.cond = check_conditioning(Bhat, cond_max)
        self.m, self.dt, self.order = m, float(dt), order
        self.lam = self._per_channel(lam, "lambda", positive=True)
        self.eta = self._per_channel(eta, "eta")
        if layer_starts_at_zero(self.eta, boundary_layer, switching):
            raise ValueError(f"eta must be positive with the varying boundary layers and sat switching (phi(0) = "
                             f"beta_ii (beta eta)_i / lambda_i would be 0), got {eta!r}")
        self.phi_const = self._per_channel(phi_const, "phi_const", positive=True)
        if not sigma_u >= 0:
            raise ValueError(f"sigma_u must be >= 0, got {sigma_u!r}")
        self.sigma_u = float(sigma_u)
        self.memory = memory
        self.varying_bl = boundary_layer == "varying"
        self.use_sign = switching == "sign"
        self.cond_max = float(cond_max)
        self.B_hat0 = Bhat
        if beta_mode == "per_channel":
            # beta_i = max_j beta_ij and no cross sums: every coefficient matrix is diagonal
            b = beta.max(axis=1)
            beta = np.diag(b)
            abs_beta_1 = np.diag(np.abs(b - 1.0))
            abs_beta_sigma = np.diag(np.abs(b * (1.0 + self.sigma_u) - 1.0))
        else:
            abs_beta_1 = np.abs(beta - 1.0)                                  # |beta - 1|
            abs_beta_sigma = np.abs(beta * (1.0 + self.sigma_u) - 1.0)       # |beta (1 + sigma_u) - 1|
        self.beta = beta
        # the constants of the compiled step (flightmfsmc.kernels.mimo), once
        self.params = mimo_parameters(self.dt, order, memory, self.varying_bl, self.use_sign)
        self.ch = np.empty((N_CH, m))
        self.ch[C_LAM], self.ch[C_ETA] = self.lam, self.eta
        self.ch[C_BETA_II] = np.diag(beta)
        self.ch[C_BETA_ETA] = beta @ np.asarray(self.eta)                   # beta eta
        self.mat = np.empty((N_MAT, m, m))
        self.mat[M_AB1], self.mat[M_ABS] = abs_beta_1, abs_beta_sigma
        self._inp = np.zeros((N_INPUT, m))
        self._work = np.zeros((N_WORK, m))
        self._u = np.zeros(m)
        self._diag = np.zeros(N_DIAG * m)
        self.reset()

    def _per_channel(self, v, name, positive=False):
        vals = [float(v)] * self.m if np.isscalar(v) else [float(x) for x in v]
        if len(vals) != self.m:
            raise ValueError(f"{name} must be one number or {self.m} (one per channel), got {v!r}")
        for x in vals:
            if not (x > 0 if positive else x >= 0) or not math.isfinite(x):
                raise ValueError(f"{name} must be {'positive' if positive else '>= 0'} and finite, got {v!r}")
        return vals

    def reset(self):
        """Recreate all state: integrals, memory, boundary layers, B_hat."""
        self.state = np.zeros((N_STATE, self.m))
        self.set_B_hat(self.B_hat0)
        # 3.210: phi(0) = diag(beta_ii / lambda_i) K_d(0), K_d(0) = beta eta
        self.state[S_PHI] = ([self.ch[C_BETA_II, i] * self.ch[C_BETA_ETA, i] / self.lam[i] for i in range(self.m)]
                             if self.varying_bl else self.phi_const)
        self._diag[:] = 0.0

    def set_B_hat(self, B):
        """Use ``B`` (m x m) as ``B_hat`` from now on (for an online source)."""
        B = np.asarray(B, dtype=float)
        if B.shape != (self.m, self.m):
            raise ValueError(f"B_hat must be {self.m} x {self.m}, got {B.shape}")
        self.mat[M_B] = B
        # 1 or 2 channels: the closed-form inverse the compiled loop also takes (one implementation); more:
        # numpy's (the loop never inverts those: it flies only a constant B_hat of 3 or more channels)
        code = invert_small(self.mat[M_B], self.mat[M_BINV])
        if code == 1:
            raise np.linalg.LinAlgError(f"B_hat = {B.tolist()} is singular")
        if code == 2:
            self.mat[M_BINV] = np.linalg.inv(B)

    # the state, by name (lists read from the arrays the compiled step advances)
    e_int = property(lambda self: self.state[S_E_INT].tolist(), doc="error integrals (order 1)")
    u1 = property(lambda self: self.state[S_U1].tolist(), lambda self, v: self.state.__setitem__(S_U1, v),
                  doc="u[k-1], the command memory (what was sent)")
    u2 = property(lambda self: self.state[S_U2].tolist(), doc="u[k-2]")
    phi = property(lambda self: self.state[S_PHI].tolist(), doc="boundary-layer thicknesses (units of s)")
    B_hat = property(lambda self: self.mat[M_B].tolist(), doc="B_hat in use (list of rows)")
    B_inv = property(lambda self: self.mat[M_BINV].tolist(), doc="its inverse (list of rows)")

    @property
    def d_prev(self):
        """The applied positions of the previous step, ``None`` before the first."""
        return self.state[S_D_PREV].tolist() if self.state[S_HAS_D_PREV, 0] != 0.0 else None

    @property
    def diag(self):
        """The diagnostics of the last :meth:`update` (a new list, 11 per channel: :data:`PER_CHANNEL`)."""
        return self._diag.tolist()

    def update(self, y, ydot, yddot, d, yd, ydotd, yddotd):
        """One step of the law (:func:`flightmfsmc.kernels.mimo.mimo_mfsmc_step`).

        Parameters
        ----------
        y, ydot, yddot : sequence of float
            Measured outputs and derivatives (``yddot`` used by order 2 only), length ``m``.
        d : sequence of float
            Applied actuator positions now, in channel order.
        yd, ydotd, yddotd : sequence of float
            Desired outputs and derivatives.

        Returns
        -------
        list of float
            Commands ``u[k]``, in channel order.

        Raises
        ------
        ZeroDivisionError
            A boundary layer is exactly zero under ``sat(s/phi)``.
        """
        inp = self._inp
        inp[I_Y], inp[I_YDOT], inp[I_YDDOT], inp[I_D] = y, ydot, yddot, d
        inp[I_YD], inp[I_YDOTD], inp[I_YDDOTD] = yd, ydotd, yddotd
        if mimo_mfsmc_step(self.params, self.ch, self.mat, self.state, inp, self._work, self._u,
                           self._diag) != STEP_OK:
            raise ZeroDivisionError("float division by zero")
        return self._u.tolist()


PER_CHANNEL = ("s", "sdot", "phi", "phidot", "K", "Kbar", "b_hat", "sliding_ok", "eps_hat", "e0", "inside_layer")


class MfsmcMimo:
    """Controller running one :class:`MimoMfsmcLaw` over all channels.

    Parameters
    ----------
    dt : float
        Controller step (s).
    channels : sequence of dict
        Each with ``name``, ``y``, ``ydot``, ``yddot`` (or ``None``) and ``input``.
    measurement_names : sequence of str
    law : MimoMfsmcLaw
    identifier : flightmfsmc.identification.IncrementalRLS, optional
        Online ``B_hat`` source; its states are ``id_states`` (measurement names).
    id_states : sequence of str
    dither : flightmfsmc.identification.Dither, optional
    """

    def __init__(self, dt, channels, measurement_names, law, identifier=None, id_states=(), dither=None,
                 zero_tuning=None, law_kwargs=None):
        names = list(measurement_names)
        self.dt = float(dt)
        self.law = self.law0 = law
        self.zt, self.law_kwargs = zero_tuning, dict(law_kwargs or {})
        if zero_tuning is not None and identifier is None:
            raise ValueError("zero tuning needs the online identification (an identifier)")
        if law.m != len(channels):
            raise ValueError(f"the law has {law.m} channels, the scenario {len(channels)}")
        self.channel_names = tuple(ch["name"] for ch in channels)

        def idx(sig, what):
            if sig not in names:
                raise ValueError(f"{what} = {sig!r} is not a measurement; expected one of {names}")
            return names.index(sig)

        if law.order == 2 and not all(ch.get("yddot") for ch in channels):
            raise ValueError("the second-order law needs a 'yddot' signal on every channel")
        self.iy = [idx(ch["y"], f"channel {ch['name']!r}: y") for ch in channels]
        self.iyd = [idx(ch["ydot"], f"channel {ch['name']!r}: ydot") for ch in channels]
        self.iydd = [idx(ch["yddot"], f"channel {ch['name']!r}: yddot") if ch.get("yddot") else i
                     for ch, i in zip(channels, self.iyd)]
        self.iu = [idx(ch["input"], f"channel {ch['name']!r}: input") for ch in channels]
        self.identifier = identifier
        self.ix = [idx(s, "identification state") for s in id_states]
        self.dither = dither
        deriv = [ch["yddot"] if law.order == 2 else ch["ydot"] for ch in channels]
        diag = []
        for ch, dn in zip(channels, deriv):
            e1u = unit_suffix(ch["y"]) if law.order == 1 else unit_suffix(ch["ydot"])
            e2u = unit_suffix(dn)
            e0u = time_integral(e1u) if law.order == 1 else unit_suffix(ch["y"])   # e0 = integral of e1 dt
            p = ch["name"]
            diag += [f"{p}_s_{e1u}", f"{p}_sdot_{e2u}", f"{p}_phi_{e1u}", f"{p}_phidot_{e2u}", f"{p}_K_{e2u}",
                     f"{p}_Kbar_{e2u}", f"{p}_b_hat_{e2u}_per_{unit_suffix(ch['input'])}", f"{p}_sliding_ok_flag",
                     f"{p}_eps_hat_{e2u}", f"{p}_e0_{e0u}", f"{p}_inside_layer_flag"]
        ins = [ch["input"] for ch in channels]
        self.B_names = [f"B_hat_{o}_by_{i}" for o in deriv for i in ins]
        diag += self.B_names
        if identifier is not None:
            diag += identifier.diagnostic_names(deriv, ins)[identifier.m * identifier.m_in:]
        if zero_tuning is not None:
            diag.append("zt_excitation_flag")
        self.diagnostic_names = tuple(diag)
        self.reset()

    def reset(self, seed=None):
        if self.zt is not None:
            self.law = self.law0      # the placeholder law; the engaged one is rebuilt from the identification
            self.zt.reset()
            self.zero_tuning_record = None
        self._exc = 0.0
        self.law.reset()
        if self.identifier is not None:
            self.identifier.reset()
            if self.zt is None:
                self.law.set_B_hat(self.identifier.B_law)
        if self.dither is not None:
            self.dither.reset(seed)
        self._diag = []

    def engage(self):
        """End of the zero-tuning excitation: the law rebuilt with bounds and gains from the identification
        (called by :meth:`update` at the last step of the excitation, and by the compiled loop's engine when it
        pauses there)."""
        zt, idt = self.zt, self.identifier
        B, G, sigma = zt.uncertainty(idt)
        m = B.shape[0]
        scale = float(np.max(np.abs(B)))
        Bs = np.where(B == 0.0, 1e-9 * scale, B)       # an entry identified as exactly 0 keeps a tiny bound pair
        lam, eta = zip(*(zt.law_params(i, float(G[i, i])) for i in range(m)))
        kw = dict(self.law_kwargs, lam=list(lam), eta=list(eta), sign_preserving=True)
        self.law = MimoMfsmcLaw(self.dt, Bs * (1.0 + G), Bs * (1.0 - G), **kw)
        self.law.set_B_hat(B)
        idt.min_excitation = zt.min_excitation
        idt.B_law = B.copy()
        self.zero_tuning_record = {
            "t_engaged_s": zt.k * self.dt, "B_identified": B.tolist(), "B_sigma": sigma.tolist(),
            "uncertainty": G.tolist(), "beta": self.law.beta.tolist(), "lambda": list(lam), "eta": list(eta),
            "phi_steady": list(zt.phi)}

    def update(self, y, r):
        d = [y[i] for i in self.iu]
        ydot = [y[i] for i in self.iyd]
        yddot = [y[i] for i in self.iydd]
        idt = self.identifier
        zt = self.zt
        if zt is not None and zt.exciting:
            u = zt.excitation()
            idt.min_excitation = 0.0     # every sample of the excitation counts, the quiet ones too
            idt.update(yddot if self.law.order == 2 else ydot, d, [y[i] for i in self.ix])
            zt.observe(idt)
            self._exc = 1.0
            B = self.law.B_hat
            self._diag = self.law.diag + [v for row in B for v in row] + idt.diagnostics()[idt.m * idt.m_in:] + [1.0]
            if not zt.exciting:
                self.engage()
            return u
        self._exc = 0.0
        if idt is not None and (zt is None or zt.cfg["adapt"]):
            # the identified derivative is the one the law acts on: ydot (rate law) or yddot
            B = idt.update(yddot if self.law.order == 2 else ydot, d, [y[i] for i in self.ix])
            self.law.set_B_hat(B)
        u = self.law.update([y[i] for i in self.iy], ydot, yddot, d,
                            [c[0] for c in r], [c[1] for c in r], [c[2] for c in r])
        if self.dither is not None:
            u = [a + b for a, b in zip(u, self.dither.next())]
            self.law.u1 = u      # the command memory holds what was sent
        B = self.law.B_hat
        self._diag = self.law.diag + [v for row in B for v in row]
        if idt is not None:
            self._diag += idt.diagnostics()[idt.m * idt.m_in:]
        if zt is not None:
            self._diag.append(0.0)
        return u

    def diagnostics(self):
        return list(self._diag)


# ---------------------------------------------------------------- scenario hook
from ..errors import ScenarioError  # noqa: E402
from ..schema import Field, one_or_m  # noqa: E402

SCHEMA = {
    "order": Field("int", 1, choices=(1, 2), doc="1: rate law (3.237), 2: second-order law (3.101)"),
    "lambda": Field("floats", [5.0], doc="sliding-surface slope per channel, or one for all (rad/s)"),
    "eta": Field("floats", [0.1], doc="reaching gain per channel, or one for all"),
    "sigma_u": Field("float", 0.2, low=0.0, doc="memory-term error bound (3.100)"),
    "B_upp": Field("matrix", None, doc="elementwise upper bounds of B (m x m; rows: channel outputs, columns: "
                                       "channel inputs, in the order of the [channels] tables); required unless "
                                       "zero_tuning.enabled"),
    "B_low": Field("matrix", None, doc="elementwise lower bounds of B (m x m); required unless zero_tuning.enabled"),
    "sign_preserving": Field("bool", False, doc="keep the signs of B_upp in B_hat (the appendix loses them)"),
    "beta_mode": Field("str", "matrix", choices=("matrix", "per_channel"), doc="cross sums or beta_i = max_j beta_ij"),
    "memory": Field("str", "actuator1", choices=MEMORY_READINGS, doc="reading of the memory term"),
    "boundary_layer": Field("str", "varying", choices=("varying", "constant"),
                            doc="phi follows its law (3.153) or stays at phi_const"),
    "phi_const": Field("floats", [0.5], doc="constant boundary layers per channel, or one for all"),
    "switching": Field("str", "sat", choices=("sat", "sign"), doc="sat(s/phi) inside the boundary layer, or sign(s)"),
    "cond_max": Field("float", 1e8, low=1.0, doc="largest accepted condition number of B_hat"),
    "identification": identification.ID_SCHEMA,
    "zero_tuning": zero_tuning.ZT_SCHEMA,
}


def from_config(cfg, channels, measurement_names, dt, file=None, plant=None, actuators=None):
    """Build :class:`MfsmcMimo` from the validated ``[controller]`` table."""
    m = len(channels)
    ztc = cfg["zero_tuning"]
    if ztc["enabled"]:
        if cfg["identification"]["enabled"]:
            raise ScenarioError(file, "controller.identification.enabled", "false with zero tuning (zero tuning runs "
                                "its own identification, from an uninformative prior)", True)
        zero_tuning.refuse_overridden(cfg, SCHEMA, file, "controller")
        # placeholders until the identification has spoken: a diagonal-dominant positive pair
        off = 0.01 * (np.ones((m, m)) - np.eye(m))
        cfg = dict(cfg, B_upp=(1.2 * (np.eye(m) + off)).tolist(), B_low=(0.8 * (np.eye(m) + off)).tolist())
    for key in ("B_upp", "B_low"):
        if cfg[key] is None:
            raise ScenarioError(file, f"controller.{key}", f"a {m} x {m} matrix (required unless "
                                "controller.zero_tuning.enabled = true)")
        if np.asarray(cfg[key]).shape != (m, m):
            raise ScenarioError(file, f"controller.{key}", f"a {m} x {m} matrix (one row and column per channel)",
                                cfg[key])
    check_layer_start(cfg["eta"], cfg["boundary_layer"], cfg["switching"], file, "controller.eta")
    kw = dict(order=cfg["order"], sigma_u=cfg["sigma_u"], memory=cfg["memory"], beta_mode=cfg["beta_mode"],
              boundary_layer=cfg["boundary_layer"],
              phi_const=one_or_m(cfg["phi_const"], m, file, "controller.phi_const"),
              switching=cfg["switching"], cond_max=cfg["cond_max"])
    try:
        law = MimoMfsmcLaw(dt, cfg["B_upp"], cfg["B_low"], lam=one_or_m(cfg["lambda"], m, file, "controller.lambda"),
                           eta=one_or_m(cfg["eta"], m, file, "controller.eta"),
                           sign_preserving=cfg["sign_preserving"], **kw)
    except ValueError as exc:
        if isinstance(exc, ScenarioError):
            raise
        raise ScenarioError(file, "controller", str(exc)) from None
    idc = cfg["identification"]
    identifier, dither, zt, states = None, None, None, idc["states"]
    if ztc["enabled"]:
        derivs = [ch.ydot if cfg["order"] == 1 else ch.yddot for ch in channels]
        try:
            identifier, zt, states = zero_tuning.build(ztc, channels, measurement_names, dt, derivs, actuators,
                                                       getattr(plant, "input_names", ()))
        except ValueError as exc:
            raise ScenarioError(file, "controller.zero_tuning", str(exc)) from None
    elif idc["enabled"]:
        identifier = identification.from_config(idc, law.B_hat0, dt, file)
        identifier.cond_max = min(identifier.cond_max, law.cond_max)
        if idc["dither_amplitude"] > 0:
            dither = identification.Dither(idc["dither_amplitude"], idc["dither_hold_steps"], m)
    specs = [dict(name=ch.name, y=ch.y, ydot=ch.ydot, yddot=ch.yddot, input=ch.input) for ch in channels]
    try:
        return MfsmcMimo(dt, specs, measurement_names, law, identifier, states, dither, zt, kw)
    except ValueError as exc:
        raise ScenarioError(file, "controller", str(exc)) from None
