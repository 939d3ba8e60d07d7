"""The coupled-B MIMO model-free sliding mode control law (thesis 3.205-3.210).

Owns :class:`MimoMfsmcLaw` (m channels, one 2x2 or m x m input-influence
matrix ``B_hat`` and bound ratio ``beta`` computed elementwise from ``B_upp``
and ``B_low`` as the appendix does, with a sign-preserving option; the matrix
and per-channel readings of ``beta``; the memory readings of the SISO law;
per-channel boundary layers with the derived branch test) and
:class:`MfsmcMimo`, the controller around it, which can take ``B_hat`` from an
online :class:`~flightmfsmc.identification.IncrementalRLS`.  Equations are
those the project derived (docs/method.md, MIMO section).  It must not know about
plants, actuators or scenario files beyond its own parameters.
"""
from __future__ import annotations

import math

import numpy as np

from .. import identification, zero_tuning
from ..units import unit_suffix
from .mfsmc import MEMORY_READINGS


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
        self.phi_const = self._per_channel(phi_const, "phi_const", positive=True)
        if not sigma_u >= 0:
            raise ValueError(f"sigma_u must be >= 0, got {sigma_u!r}")
        self.sigma_u = float(sigma_u)
        self.memory = memory
        self.double_memory = memory in ("command2", "actuator2")
        self.use_actuator = memory.startswith("actuator")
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
        self.beta_list = beta.tolist()
        self.abs_beta_1 = abs_beta_1.tolist()
        self.abs_beta_sigma = abs_beta_sigma.tolist()
        self.beta_eta = (beta @ np.asarray(self.eta)).tolist()              # beta eta
        self.beta_ii = [beta[i, i] for i in range(m)]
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
        m = self.m
        self.e_int = [0.0] * m
        self.u1 = [0.0] * m        # u[k-1]
        self.u2 = [0.0] * m        # u[k-2]
        self.d_prev = None
        self.set_B_hat(self.B_hat0)
        # 3.210: phi(0) = diag(beta_ii / lambda_i) K_d(0), K_d(0) = beta eta
        self.phi = ([self.beta_ii[i] * self.beta_eta[i] / self.lam[i] for i in range(m)] if self.varying_bl
                    else list(self.phi_const))
        self.diag = [0.0] * (11 * m)   # 11 diagnostics per channel, as update() writes them

    def set_B_hat(self, B):
        """Use ``B`` (m x m) as ``B_hat`` from now on (for an online source)."""
        B = np.asarray(B, dtype=float)
        if B.shape != (self.m, self.m):
            raise ValueError(f"B_hat must be {self.m} x {self.m}, got {B.shape}")
        self.B_hat = B.tolist()
        self.B_inv = np.linalg.inv(B).tolist()

    def update(self, y, ydot, yddot, d, yd, ydotd, yddotd):
        """One step of the law; all arguments are length-``m`` sequences.

        Parameters
        ----------
        y, ydot, yddot : sequence of float
            Measured outputs and derivatives (``yddot`` used by order 2 only).
        d : sequence of float
            Applied actuator positions now, in channel order.
        yd, ydotd, yddotd : sequence of float
            Desired outputs and derivatives.

        Returns
        -------
        list of float
            Commands ``u[k]``, in channel order.
        """
        m = self.m
        rm = range(m)
        lam = self.lam
        if self.order == 1:
            e1 = [y[i] - yd[i] for i in rm]
            e0 = list(self.e_int)
            e2 = [ydot[i] - ydotd[i] for i in rm]
        else:
            e0 = [y[i] - yd[i] for i in rm]
            e1 = [ydot[i] - ydotd[i] for i in rm]
            e2 = [yddot[i] - yddotd[i] for i in rm]
        s = [e1[i] + lam[i] * e0[i] for i in rm]           # 3.237 / 3.101, per channel
        sdot = [e2[i] + lam[i] * e1[i] for i in rm]
        if self.use_actuator:
            m2 = list(d)
            m1 = m2 if self.d_prev is None else self.d_prev
            self.d_prev = m2
        else:
            m1, m2 = self.u2, self.u1
        B = self.B_hat
        dm = [m2[j] - m1[j] for j in rm]
        eps = [sum(B[i][j] * dm[j] for j in rm) for i in rm]           # B_hat (m2 - m1)
        ab1, abs_, beta_eta = self.abs_beta_1, self.abs_beta_sigma, self.beta_eta
        a_e2 = [abs(v) for v in e2]
        a_le1 = [abs(lam[i] * e1[i]) for i in rm]
        a_eps = [abs(v) for v in eps]
        K = [sum(ab1[i][j] * (a_e2[j] + a_le1[j]) + abs_[i][j] * a_eps[j] for j in rm) + beta_eta[i]
             for i in rm]                                               # 3.206
        Kd = [sum(abs_[i][j] * a_eps[j] for j in rm) + beta_eta[i] for i in rm]   # 3.207 (beta_d = beta)
        phi, phidot, Kbar, sw = self.phi, [0.0] * m, list(K), [0.0] * m
        for i in rm:
            bi = self.beta_ii[i]
            if self.varying_bl:
                # per-channel branch test as derived (3.208/3.209 with the branches the right way round)
                if Kd[i] >= lam[i] * phi[i] / bi:
                    phidot[i] = bi * Kd[i] - lam[i] * phi[i]
                    Kbar[i] = K[i] - phidot[i] / bi
                else:
                    phidot[i] = Kd[i] / bi - lam[i] * phi[i] / (bi * bi)
                    Kbar[i] = K[i] - bi * phidot[i]
            if self.use_sign:
                sw[i] = 1.0 if s[i] > 0 else (-1.0 if s[i] < 0 else 0.0)
            else:
                sw[i] = max(-1.0, min(1.0, s[i] / phi[i]))
        v = [-e2[i] - lam[i] * e1[i] - Kbar[i] * sw[i] for i in rm]
        Binv = self.B_inv
        if self.double_memory:
            mem = [2.0 * m2[i] - m1[i] for i in rm]
        else:
            mem = list(m2)
        u = [sum(Binv[i][j] * v[j] for j in rm) + mem[i] for i in rm]          # 3.205
        diag = []
        for i in rm:
            a_s = abs(s[i])
            ok = 1.0 if s[i] * sdot[i] <= (phidot[i] - self.eta[i]) * a_s else 0.0
            diag += [s[i], sdot[i], phi[i], phidot[i], K[i], Kbar[i], B[i][i], ok, eps[i], e0[i],
                     1.0 if a_s < phi[i] else 0.0]
        self.diag = diag
        self.phi = [phi[i] + self.dt * phidot[i] for i in rm]
        if self.order == 1:
            self.e_int = [e0[i] + self.dt * e1[i] for i in rm]
        self.u2, self.u1 = self.u1, u
        return u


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
            e0u = f"{e1u}s" if law.order == 1 else unit_suffix(ch["y"])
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

    def _engage(self):
        """End of the zero-tuning excitation: the law rebuilt with bounds and gains from the identification."""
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
                self._engage()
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
