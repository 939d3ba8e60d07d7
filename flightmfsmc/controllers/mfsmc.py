"""The SISO model-free sliding mode control law (thesis 3.148-3.153, 3.228-3.237).

Owns :class:`SisoMfsmcLaw` (one channel: first-order rate law or second-order
law, the four readings of the memory term, varying or constant boundary layer,
sat or sign switching, and the thesis's "sliding-condition RLS" estimator of
the input-influence gain) and :class:`MfsmcSiso`, the controller that runs one
such law per channel.  Equations are those the project derived (docs/method.md); the
thesis's equation numbers are quoted where a line implements one.  It must not
know about plants, actuators or scenario files.

Memory readings (the term added to the equivalent control):

========== ========================= ================================
reading    memory                    pair ``(m1, m2)`` used in eps_hat
========== ========================= ================================
command2   ``2 u[k-1] - u[k-2]``     ``(u[k-2], u[k-1])`` (printed 3.148)
command1   ``u[k-1]``                ``(u[k-2], u[k-1])``
actuator2  ``2 d[k] - d[k-1]``       ``(d[k-1], d[k])``
actuator1  ``d[k]`` (default)        ``(d[k-1], d[k])``
========== ========================= ================================
"""
from __future__ import annotations

import math

import numpy as np

from ..kernels.mfsmc import (N_DIAG, N_PARAMS, N_STATE, P_BETA, P_C_B, S_D_PREV, S_E_INT, S_G_HAT, S_HAS_D_PREV,
                              S_M1, S_M2, S_P, S_PHI, STEP_OK, law_initial_state, law_parameters, siso_mfsmc_step)
from ..units import time_integral, unit_suffix

__all__ = ["MEMORY_READINGS", "ESTIMATOR_SIGNS", "INSIDE_LAYER", "SisoMfsmcLaw", "MfsmcSiso", "ESTIMATOR_SCHEMA",
           "CHANNEL_SCHEMA", "layer_starts_at_zero", "LAYER_START", "check_layer_start", "law_kwargs", "SCHEMA",
           "check_sign", "from_config"]


MEMORY_READINGS = ("command2", "command1", "actuator2", "actuator1")
ESTIMATOR_SIGNS = ("printed", "reversed")
INSIDE_LAYER = ("as_is", "zero", "negate")


def layer_starts_at_zero(eta, boundary_layer, switching):
    """Whether a varying boundary layer under ``sat(s/phi)`` would start at ``phi(0) = 0`` (3.153, 3.210:
    ``phi(0)`` is proportional to ``eta``): ``eta`` (one value or one per channel) not all positive."""
    etas = eta if isinstance(eta, (list, tuple)) else [eta]
    return boundary_layer == "varying" and switching == "sat" and not all(e > 0 for e in etas)


class SisoMfsmcLaw:
    """One channel of the SISO MFSMC law.

    Parameters
    ----------
    dt : float
        Controller step (s).
    order : {1, 2}
        1: rate law, ``s = e + lambda int(e)`` (3.237); 2: ``s = edot + lambda e`` (3.101).
    lam : float
        Sliding-surface slope ``lambda`` (rad/s), positive.
    eta : float
        Reaching gain ``eta`` (units of ``e2``), non-negative.
    sigma_u : float
        Upper bound factor of the memory-term error (3.100).
    g_upp, g_low : float
        Fractions setting the running bounds ``b_upp = (1+g_upp) g_hat``,
        ``b_low = (1-g_low) g_hat``; ``0 <= g_low < 1``.
    b_upp0, b_low0 : float
        Initial bounds of ``b``: ``g_hat(0) = sqrt(b_upp0 b_low0)`` (sign kept),
        ``beta(0) = sqrt(b_upp0/b_low0)`` (sets ``phi(0)``, 3.153).
    memory : str
        One of :data:`MEMORY_READINGS`.
    boundary_layer : {"varying", "constant"}
    phi_const : float
        Boundary-layer thickness when constant (units of ``s``).
    switching : {"sat", "sign"}
    estimator : bool
        Run the thesis estimator of ``g_hat`` (3.228-3.236); off keeps ``g_hat(0)``.
    estimator_sign : {"printed", "reversed"}
        ``g_hat += -dt P W e_l`` as printed, or with the sign reversed.
    inside_layer : {"as_is", "zero", "negate"}
        What the estimator does with ``e_l`` when ``|s| < phi`` (3.233-3.234).
    P0, lambda0, k0 : float
        Estimator gain, maximum forgetting rate (1/s) and gain bound, ``|P0| <= k0``.
    forgetting : {"bounded", "constant"}
        ``lambda_f = lambda0 (1 - |P|/k0)`` (3.236) or ``lambda0``.
    """

    def __init__(self, dt, order=1, lam=5.0, eta=0.1, sigma_u=0.2, g_upp=0.1, g_low=0.1,
                 b_upp0=1.0, b_low0=1.0, memory="actuator1", boundary_layer="varying",
                 phi_const=0.1, switching="sat", estimator=True, estimator_sign="printed",
                 inside_layer="as_is", P0=5.0, lambda0=2.0, k0=500.0, forgetting="bounded"):
        if order not in (1, 2):
            raise ValueError(f"order must be 1 or 2, got {order!r}")
        if memory not in MEMORY_READINGS:
            raise ValueError(f"memory must be one of {MEMORY_READINGS}, got {memory!r}")
        if boundary_layer not in ("varying", "constant"):
            raise ValueError(f"boundary_layer must be 'varying' or 'constant', got {boundary_layer!r}")
        if switching not in ("sat", "sign"):
            raise ValueError(f"switching must be 'sat' or 'sign', got {switching!r}")
        if estimator_sign not in ESTIMATOR_SIGNS:
            raise ValueError(f"estimator_sign must be one of {ESTIMATOR_SIGNS}, got {estimator_sign!r}")
        if inside_layer not in INSIDE_LAYER:
            raise ValueError(f"inside_layer must be one of {INSIDE_LAYER}, got {inside_layer!r}")
        if forgetting not in ("bounded", "constant"):
            raise ValueError(f"forgetting must be 'bounded' or 'constant', got {forgetting!r}")
        if not lam > 0:
            raise ValueError(f"lambda must be positive, got {lam!r}")
        if not eta >= 0:
            raise ValueError(f"eta must be >= 0, got {eta!r}")
        if layer_starts_at_zero(eta, boundary_layer, switching):
            raise ValueError(f"eta must be positive with the varying boundary layer and sat switching (phi(0) = "
                             f"beta^2 eta / lambda would be 0), got {eta!r}")
        if not (g_upp >= 0 and 0 <= g_low < 1):
            raise ValueError(f"need g_upp >= 0 and 0 <= g_low < 1, got {g_upp!r}, {g_low!r}")
        if not (b_upp0 * b_low0 > 0 and math.isfinite(b_upp0 * b_low0)):
            raise ValueError(f"b_upp0 and b_low0 must be finite, non-zero and of one sign, got {b_upp0!r}, {b_low0!r}")
        if not phi_const > 0:
            raise ValueError(f"phi_const must be positive, got {phi_const!r}")
        if not (k0 > 0 and abs(P0) <= k0):
            raise ValueError(f"need k0 > 0 and |P0| <= k0, got P0={P0!r}, k0={k0!r}")
        self.dt = float(dt)
        self.order, self.lam, self.eta, self.sigma_u = order, float(lam), float(eta), float(sigma_u)
        self.g_upp, self.g_low = float(g_upp), float(g_low)
        self.b_upp0, self.b_low0 = float(b_upp0), float(b_low0)
        self.memory = memory
        self.varying_bl = boundary_layer == "varying"
        self.phi_const = float(phi_const)
        self.use_sign = switching == "sign"
        self.estimator = bool(estimator)
        self.est_sign = -1.0 if estimator_sign == "printed" else 1.0
        self.inside_layer = inside_layer
        self.P0, self.lambda0, self.k0 = float(P0), float(lambda0), float(k0)
        self.bounded_forgetting = forgetting == "bounded"
        # the constants of the compiled step (flightmfsmc.kernels.mfsmc), once
        self.params = law_parameters(self.dt, order, self.lam, self.eta, self.sigma_u, self.g_upp, self.g_low,
                                     memory, self.varying_bl, self.use_sign, self.estimator, self.est_sign,
                                     INSIDE_LAYER.index(inside_layer), self.lambda0, self.k0,
                                     self.bounded_forgetting)
        # running beta = sqrt(b_upp/b_low) = sqrt((1+g_upp)/(1-g_low)) is constant
        self.beta = float(self.params[P_BETA])
        # b_hat = sqrt(b_upp b_low) = g_hat sqrt((1+g_upp)(1-g_low))
        self.c_b = float(self.params[P_C_B])
        self._p = self.params.reshape(1, N_PARAMS)      # the one-law arrays of the compiled step (views)
        self._diag = np.zeros((1, N_DIAG))
        self.reset()

    def initial_state(self):
        """The state array of the compiled step at reset (:func:`flightmfsmc.kernels.mfsmc.law_initial_state`)."""
        return law_initial_state(self.lam, self.eta, self.b_upp0, self.b_low0, self.P0, self.varying_bl,
                                 self.phi_const)

    def reset(self):
        """Recreate all state: integral, memory, boundary layer, estimator."""
        # 3.153 with K_d(0) = beta0 eta (appendix Kd0 = gammaD*N, phi0 = gammaD*Kd0/lambda)
        self.state = self.initial_state()
        self._st = self.state.reshape(1, N_STATE)
        self._diag[:] = 0.0

    # the state, by name (views of the state array the compiled step advances)
    g_hat = property(lambda self: float(self.state[S_G_HAT]),
                     lambda self, v: self.state.__setitem__(S_G_HAT, v), doc="g_hat (b_hat = g_hat c_b)")
    P = property(lambda self: float(self.state[S_P]), lambda self, v: self.state.__setitem__(S_P, v),
                 doc="estimator gain")
    e_int = property(lambda self: float(self.state[S_E_INT]), lambda self, v: self.state.__setitem__(S_E_INT, v),
                     doc="error integral (order 1)")
    m1 = property(lambda self: float(self.state[S_M1]), lambda self, v: self.state.__setitem__(S_M1, v),
                  doc="command memory u[k-2]")
    m2 = property(lambda self: float(self.state[S_M2]), lambda self, v: self.state.__setitem__(S_M2, v),
                  doc="command memory u[k-1] (what was sent)")
    phi = property(lambda self: float(self.state[S_PHI]), lambda self, v: self.state.__setitem__(S_PHI, v),
                   doc="boundary-layer thickness (units of s)")

    @property
    def d_prev(self):
        """The applied position of the previous step, ``None`` before the first."""
        return float(self.state[S_D_PREV]) if self.state[S_HAS_D_PREV] != 0.0 else None

    @property
    def diag(self):
        """The diagnostics of the last :meth:`update` (a new list; names in :meth:`diagnostic_names`)."""
        return self._diag[0].tolist()

    def update(self, y, ydot, yddot, d, yd, ydotd, yddotd):
        """One step of the law (:func:`flightmfsmc.kernels.mfsmc.siso_mfsmc_step`).

        Parameters
        ----------
        y, ydot, yddot : float
            Measured output and its derivatives (``yddot`` used by order 2 only).
        d : float
            Applied actuator position now (used by the ``actuator`` readings).
        yd, ydotd, yddotd : float
            Desired output and derivatives.

        Returns
        -------
        float
            The actuator command ``u[k]``.

        Raises
        ------
        ZeroDivisionError
            The boundary layer or ``b_hat`` is exactly zero.
        """
        u, status = siso_mfsmc_step(self._p, self._st, self._diag, 0, y, ydot, yddot, d, yd, ydotd, yddotd)
        if status != STEP_OK:
            raise ZeroDivisionError("float division by zero")
        return u

    def diagnostic_names(self, prefix, y_name, ydot_name, yddot_name, input_name):
        """Column names, with units, of :meth:`update`'s diagnostics."""
        e1u = unit_suffix(y_name) if self.order == 1 else unit_suffix(ydot_name)
        e2u = unit_suffix(ydot_name) if self.order == 1 else unit_suffix(yddot_name)
        e0u = time_integral(e1u) if self.order == 1 else unit_suffix(y_name)   # e0 = integral of e1 dt
        return [f"{prefix}_s_{e1u}", f"{prefix}_sdot_{e2u}", f"{prefix}_phi_{e1u}",
                f"{prefix}_phidot_{e2u}", f"{prefix}_K_{e2u}", f"{prefix}_Kbar_{e2u}",
                f"{prefix}_b_hat_{e2u}_per_{unit_suffix(input_name)}", f"{prefix}_P_nd",
                f"{prefix}_lambda_f_ps", f"{prefix}_sliding_ok_flag", f"{prefix}_eps_hat_{e2u}",
                f"{prefix}_e0_{e0u}", f"{prefix}_inside_layer_flag"]


class MfsmcSiso:
    """One :class:`SisoMfsmcLaw` per channel (thesis 3.3.1-3.3.4).

    Parameters
    ----------
    dt : float
        Controller step (s).
    channels : sequence of dict
        Each with ``name``, ``y``, ``ydot``, ``yddot`` (or ``None``), ``input``
        (signal names) and ``params`` (keyword arguments of :class:`SisoMfsmcLaw`).
    measurement_names : sequence of str
        Names of the measurement vector passed to :meth:`update`.
    """

    def __init__(self, dt, channels, measurement_names, identifier=None, id_states=(), dither=None, zero_tuning=None):
        self.dt = float(dt)
        names = list(measurement_names)
        self.params = [dict(ch["params"]) for ch in channels]
        self.zt = zero_tuning
        if zero_tuning is not None and identifier is None:
            raise ValueError("zero tuning needs the online identification (an identifier)")
        self.channel_names = tuple(ch["name"] for ch in channels)
        self.laws, self.index, diag = [], [], []
        for ch in channels:
            law = SisoMfsmcLaw(dt, **ch["params"])
            if law.order == 2 and not ch.get("yddot"):
                raise ValueError(f"channel {ch['name']!r}: the second-order law needs a 'yddot' signal")
            idx = []
            for key in ("y", "ydot", "yddot", "input"):
                sig = ch.get(key)
                if sig is None:
                    idx.append(None)
                    continue
                if sig not in names:
                    raise ValueError(f"channel {ch['name']!r}: {key} = {sig!r} is not a measurement; "
                                     f"expected one of {names}")
                idx.append(names.index(sig))
            self.laws.append(law)
            self.index.append(tuple(idx))
            diag += law.diagnostic_names(ch["name"], ch["y"], ch["ydot"], ch.get("yddot") or ch["ydot"],
                                         ch["input"])
        self._make_plan()
        self.identifier, self.dither = identifier, dither
        if identifier is not None:
            if any(law.estimator for law in self.laws):
                raise ValueError("the thesis estimator and the online identification both set b_hat: "
                                 "switch one off")
            for sig in id_states:
                if sig not in names:
                    raise ValueError(f"identification state {sig!r} is not a measurement; expected one of {names}")
            self.ix = [names.index(sig) for sig in id_states]
            self.iu = [i[3] for i in self.index]
            # the identified derivative is the one the law acts on: ydot (rate law) or yddot
            deriv = [ch["ydot"] if law.order == 1 else ch["yddot"] for ch, law in zip(channels, self.laws)]
            self.iyd = [names.index(sig) for sig in deriv]
            diag += identifier.diagnostic_names(deriv, [ch["input"] for ch in channels])
        if zero_tuning is not None:
            diag.append("zt_excitation_flag")
        self.diagnostic_names = tuple(diag)
        self.reset()

    def _make_plan(self):
        # bound update and measurement indices per law; a first-order law ignores yddot, so any
        # valid index stands in for a missing one
        self._plan = [(law.update, iy, iyd, iyd if iydd is None else iydd, iu)
                      for law, (iy, iyd, iydd, iu) in zip(self.laws, self.index)]

    def reset(self, seed=None):
        if self.zt is not None:
            # back to the placeholder laws: the engaged ones are rebuilt from the new identification
            self.laws = [SisoMfsmcLaw(self.dt, **p) for p in self.params]
            self._make_plan()
            self.zt.reset()
            self.zero_tuning_record = None
        self._exc = 0.0
        for law in self.laws:
            law.reset()
        if self.identifier is not None:
            self.identifier.reset()
            if self.zt is None:
                self._use_identified(self.identifier.B_law)
        if self.dither is not None:
            self.dither.reset(seed)

    def engage(self):
        """End of the zero-tuning excitation: bounds and gains from the identification, laws rebuilt.

        Called by :meth:`update` at the last excitation step (and by the compiled closed loop, which runs
        the excitation and the identification itself, after loading their state into ``identifier`` and
        ``zt``).

        Raises
        ------
        ValueError
            An effectiveness the excitation did not identify, or bounds no law accepts.
        """
        zt, idt = self.zt, self.identifier
        B, G, sigma = zt.uncertainty(idt)
        record = {"t_engaged_s": zt.k * self.dt, "channels": {}}
        for i, law in enumerate(self.laws):
            b, g = float(B[i, i]), float(G[i, i])
            lam, eta = zt.law_params(i, g)
            p = dict(self.params[i], lam=lam, eta=eta, g_upp=g, g_low=g, b_upp0=b * (1.0 + g),
                     b_low0=b * (1.0 - g), estimator=False)
            self.laws[i] = SisoMfsmcLaw(self.dt, **p)
            record["channels"][self.channel_names[i]] = {
                "b_identified": b, "b_sigma": float(sigma[i, i]), "uncertainty": g, "beta": self.laws[i].beta,
                "lambda": lam, "eta": eta, "phi_steady": zt.phi[i]}
        self._make_plan()
        idt.min_excitation = zt.min_excitation
        idt.B_law = B.copy()
        self._use_identified(B)
        self.zero_tuning_record = record

    def _use_identified(self, B):
        # each SISO law takes its own diagonal entry as b_hat = g_hat c_b
        for i, law in enumerate(self.laws):
            law.g_hat = float(B[i, i]) / law.c_b

    def update(self, y, r):
        idt = self.identifier
        zt = self.zt
        if zt is not None and zt.exciting:
            out = zt.excitation()
            idt.min_excitation = 0.0     # every sample of the excitation counts, the quiet ones too
            idt.update([y[i] for i in self.iyd], [y[i] for i in self.iu], [y[i] for i in self.ix])
            zt.observe(idt)
            self._exc = 1.0
            if not zt.exciting:
                self.engage()
            return out
        self._exc = 0.0
        if idt is not None and (zt is None or zt.cfg["adapt"]):
            self._use_identified(idt.update([y[i] for i in self.iyd], [y[i] for i in self.iu],
                                            [y[i] for i in self.ix]))
        out = []
        for (f, iy, iyd, iydd, iu), (r0, r1, r2) in zip(self._plan, r):
            out.append(f(y[iy], y[iyd], y[iydd], y[iu], r0, r1, r2))
        if self.dither is not None:
            out = [a + b for a, b in zip(out, self.dither.next())]
            for law, v in zip(self.laws, out):
                law.m2 = v       # the command memory holds what was sent
        return out

    def diagnostics(self):
        out = []
        for law in self.laws:
            out += law.diag
        if self.identifier is not None:
            out += self.identifier.diagnostics()
        if self.zt is not None:
            out.append(self._exc)
        return out

    def b_hat_columns(self):
        """Indices into :meth:`diagnostics` of each channel's ``b_hat``."""
        return [13 * i + 6 for i in range(len(self.laws))]


# ---------------------------------------------------------------- scenario hook
from .. import identification, zero_tuning  # noqa: E402
from ..errors import ScenarioError  # noqa: E402
from ..schema import Field  # noqa: E402

ESTIMATOR_SCHEMA = {
    "enabled": Field("bool", False, doc="run the thesis estimator of g_hat (appendix g_hat_sw)"),
    "sign": Field("str", "printed", choices=ESTIMATOR_SIGNS, doc="update sign of 3.230"),
    "inside_layer": Field("str", "as_is", choices=INSIDE_LAYER, doc="e_l inside the layer (close_phi_gap_sw)"),
    "P0": Field("float", 5.0, doc="initial estimator gain"),
    "lambda0": Field("float", 2.0, low=0.0, doc="maximum forgetting rate (1/s)"),
    "k0": Field("float", 500.0, low=0.0, low_open=True, doc="gain bound, |P0| <= k0"),
    "forgetting": Field("str", "bounded", choices=("bounded", "constant"), doc="3.236 or constant lambda0"),
}

CHANNEL_SCHEMA = {
    "order": Field("int", 1, choices=(1, 2), doc="1: rate law (3.237), 2: second-order law (3.101)"),
    "lambda": Field("float", 5.0, low=0.0, low_open=True, doc="sliding-surface slope (rad/s)"),
    "eta": Field("float", 0.1, low=0.0, doc="reaching gain (units of e2)"),
    "sigma_u": Field("float", 0.2, low=0.0, doc="memory-term error bound (3.100)"),
    "g_upp": Field("float", 0.1, low=0.0, doc="upper bound fraction, appendix g_upp_percent"),
    "g_low": Field("float", 0.1, low=0.0, high=0.999, doc="lower bound fraction, appendix g_low_percent"),
    "b_upp0": Field("float", None, doc="initial upper bound of b (units of e2 per input unit); required unless "
                                       "controller.zero_tuning.enabled"),
    "b_low0": Field("float", None, doc="initial lower bound of b; required unless controller.zero_tuning.enabled"),
    "memory": Field("str", "actuator1", choices=MEMORY_READINGS, doc="reading of the memory term"),
    "boundary_layer": Field("str", "varying", choices=("varying", "constant"),
                            doc="phi follows its law (3.153) or stays at phi_const"),
    "phi_const": Field("float", 0.1, low=0.0, low_open=True, doc="constant boundary layer (units of s)"),
    "switching": Field("str", "sat", choices=("sat", "sign"), doc="sat(s/phi) inside the boundary layer, or sign(s)"),
    "estimator": ESTIMATOR_SCHEMA,
}


LAYER_START = ("a positive value with boundary_layer = 'varying' and switching = 'sat': the layer starts at "
               "phi(0) = beta^2 eta / lambda (3.153), 0 for eta = 0, and sat(s/phi) divides by it")


def check_layer_start(eta, boundary_layer, switching, file=None, key="controller.eta"):
    """Refuse ``eta = 0`` (any entry of a list) where the varying boundary layer would start at zero
    under ``sat(s/phi)`` (:func:`layer_starts_at_zero`); raises :class:`~flightmfsmc.errors.ScenarioError`
    naming ``key``."""
    if layer_starts_at_zero(eta, boundary_layer, switching):
        raise ScenarioError(file, key, LAYER_START, eta)


def law_kwargs(cfg):
    """Keyword arguments of :class:`SisoMfsmcLaw` from a validated channel table."""
    est = cfg["estimator"]
    return dict(order=cfg["order"], lam=cfg["lambda"], eta=cfg["eta"], sigma_u=cfg["sigma_u"],
                g_upp=cfg["g_upp"], g_low=cfg["g_low"], b_upp0=cfg["b_upp0"], b_low0=cfg["b_low0"],
                memory=cfg["memory"], boundary_layer=cfg["boundary_layer"], phi_const=cfg["phi_const"],
                switching=cfg["switching"], estimator=est["enabled"], estimator_sign=est["sign"],
                inside_layer=est["inside_layer"], P0=est["P0"], lambda0=est["lambda0"], k0=est["k0"],
                forgetting=est["forgetting"])


SCHEMA = {"identification": identification.ID_SCHEMA, "zero_tuning": zero_tuning.ZT_SCHEMA}


def check_sign(plant, deriv, input_name, b_hat, file, key):
    """Refuse a fixed ``b_hat`` whose sign is opposite to the plant's effectiveness at ``t = 0``.

    The plant's ``input_gain`` is read only for this check (a linear model's
    B, a JSBSim aircraft's trim linearization); a plant that cannot say
    (``nan``, 0, no such method) is not checked.
    """
    gain = getattr(plant, "input_gain", None)
    if gain is None:
        return
    try:
        b = float(gain(deriv, input_name, 0.0))
    except (KeyError, ValueError, TypeError, IndexError):
        return
    if math.isfinite(b) and b != 0.0 and b * b_hat < 0:
        raise ScenarioError(file, key, f"bounds of the sign of the plant's effectiveness: d {deriv} / d {input_name} "
                            f"= {b:.4g} at t = 0, but the law assumes b_hat = {b_hat:.4g} (a law of the wrong sign "
                            "diverges; give bounds of the other sign, or set controller.zero_tuning.enabled = true "
                            "to identify it)", b_hat)


def from_config(channel_cfgs, channels, measurement_names, dt, file=None, plant=None, actuators=None):
    """Build :class:`MfsmcSiso` from the validated ``[controller]`` table.

    Parameters
    ----------
    channel_cfgs : dict
        ``identification`` and ``zero_tuning`` (:data:`SCHEMA`) and channel
        name -> validated :data:`CHANNEL_SCHEMA` table.
    channels : sequence of flightmfsmc.simulation.Channel
    measurement_names : sequence of str
    dt : float
        Controller step (s).
    plant, actuators : optional
        Read for the sign check of fixed bounds and, with zero tuning, the
        inputs' travel (the actuators' position limits).
    """
    ztc = channel_cfgs.get("zero_tuning", {"enabled": False})
    idc = channel_cfgs.get("identification", {"enabled": False})
    zt_on = ztc["enabled"]
    specs = []
    for ch in channels:
        c = channel_cfgs[ch.name]
        if zt_on:
            if c["estimator"]["enabled"]:
                raise ScenarioError(file, f"controller.{ch.name}.estimator.enabled", "false with zero tuning (the "
                                    "identification sets b_hat)", True)
            zero_tuning.refuse_overridden(c, CHANNEL_SCHEMA, file, f"controller.{ch.name}")
            c = dict(c, b_upp0=1.0, b_low0=1.0)    # placeholders until the identification has spoken
        else:
            for k in ("b_upp0", "b_low0"):
                if c[k] is None:
                    raise ScenarioError(file, f"controller.{ch.name}.{k}", "a number (required unless "
                                        "controller.zero_tuning.enabled = true)")
        check_layer_start(c["eta"], c["boundary_layer"], c["switching"], file, f"controller.{ch.name}.eta")
        p = law_kwargs(c)
        specs.append(dict(name=ch.name, y=ch.y, ydot=ch.ydot, yddot=ch.yddot, input=ch.input, params=p))
        if not zt_on and not idc["enabled"] and plant is not None:
            g = math.copysign(math.sqrt(p["b_upp0"] * p["b_low0"]), p["b_upp0"]) if p["b_upp0"] * p["b_low0"] > 0 \
                else 0.0
            deriv = ch.ydot if p["order"] == 1 else ch.yddot
            if g and deriv:
                check_sign(plant, deriv, ch.input, g, file, f"controller.{ch.name}.b_upp0")
    identifier, dither, zt, states = None, None, None, idc.get("states", ())
    if zt_on:
        if idc["enabled"]:
            raise ScenarioError(file, "controller.identification.enabled", "false with zero tuning (zero tuning runs "
                                "its own identification, from an uninformative prior)", True)
        derivs = [ch.ydot if sp["params"]["order"] == 1 else ch.yddot for ch, sp in zip(channels, specs)]
        try:
            identifier, zt, states = zero_tuning.build(ztc, channels, measurement_names, dt, derivs, actuators,
                                                       getattr(plant, "input_names", ()))
        except ValueError as exc:
            raise ScenarioError(file, "controller.zero_tuning", str(exc)) from None
    elif idc["enabled"]:
        # the initial guess: each law's b_hat on the diagonal, no cross-coupling
        import numpy as np
        b0 = []
        for sp in specs:
            p = sp["params"]
            g = math.copysign(math.sqrt(p["b_upp0"] * p["b_low0"]), p["b_upp0"])
            b0.append(g * math.sqrt((1.0 + p["g_upp"]) * (1.0 - p["g_low"])))
        identifier = identification.from_config(idc, np.diag(b0), dt, file)
        if idc["dither_amplitude"] > 0:
            dither = identification.Dither(idc["dither_amplitude"], idc["dither_hold_steps"], len(channels))
    try:
        return MfsmcSiso(dt, specs, measurement_names, identifier, states, dither, zt)
    except ValueError as exc:
        raise ScenarioError(file, "controller", str(exc)) from None
