"""Atmospheric turbulence: a scenario's ``[turbulence]`` table on linear and JSBSim plants.

Owns the MIL-F-8785C intensities and scale lengths by severity name
(:func:`mil_f_8785c`), the Dryden lateral-gust and roll-gust filters driven
by seeded white noise and discretized exactly (:class:`DrydenGust`), the
linear plant with those gusts entering its equations
(:class:`TurbulentLinearPlant`: ``v_g`` through the sideslip as ``v_g / V``,
``p_g`` through the roll-rate damping of the ``p`` equation), and the set-up of
JSBSim's own MIL-spec turbulence (severity, wind at 20 ft, the model's random
seeds) through :meth:`flightmfsmc.plants.jsbsim_plant.JSBSimPlant.set_turbulence`.
Both plants use the same severity names.  Timing on the linear plant: the gust
logged in row ``k`` is the one held over the next step, while the derivative
outputs (``pdot``...) of that row still contain the gust of the step just
taken (one step of lag, 1 ms in the shipped scenarios).  It must not know
about controllers, sensors or the simulation loop.

Intensities (MIL-F-8785C, section 3.7.2 and figures 7, 10, 11, as JSBSim's
``FGWinds`` implements them, altitude ``h`` in ft):

- below 1000 ft: ``sigma_w = 0.1 W20`` with the wind at 20 ft ``W20`` = 15, 30,
  45 kt (light, moderate, severe), ``sigma_u = sigma_v = sigma_w / (0.177 +
  0.000823 h)^0.4``; ``L_w = h``, ``L_u = L_v = h / (0.177 + 0.000823 h)^1.2``;
- above 2000 ft: ``sigma_u = sigma_v = sigma_w`` from the probability-of-
  exceedance curves of figure 7 (:data:`POE_TABLE`: light 1e-2, moderate 1e-3,
  severe 1e-5, JSBSim's severity indices 3, 4, 6), interpolated linearly in
  altitude; ``L_u = L_v = 2 L_w = 1750 ft`` (JSBSim uses ``L_w = 1750 ft``);
- between: linear interpolation of both.

At 30000 ft (the global5000 trim): light 1.55 ft/s (0.47 m/s), moderate 5.8 ft/s
(1.77 m/s), severe 18.0 ft/s (5.49 m/s).

Spectra (MIL-F-8785C, spatial frequency ``Omega`` in rad/ft, one-sided):
``Phi_v = sigma_v^2 L_v / pi (1 + 3 (L_v Omega)^2) / (1 + (L_v Omega)^2)^2``,
``Phi_p = sigma_w^2 / L_w 0.8 (pi L_w / (4 b))^(1/3) / (1 + (4 b Omega / pi)^2)``
(``b`` the wingspan).  With ``w`` continuous white noise of unit intensity
(``E w(t) w(t') = delta(t - t')``) and ``T = L_v / V`` they are the outputs of
``H_v(s) = sigma_v sqrt(T) (1 + sqrt(3) T s) / (1 + T s)^2`` and
``H_p(s) = sigma_w sqrt(0.8 pi / (L_w V)) (pi L_w / (4 b))^(1/6) / (1 + 4 b s / (pi V))``;
their variances are ``sigma_v^2`` and
``sigma_p^2 = sigma_w^2 0.8 (pi L_w / (4 b))^(1/3) pi^2 / (8 b L_w)``.
"""
from __future__ import annotations

import math

import numpy as np

from .kernels.gust import DRAWS_PER_STEP, N_GS, dryden_next_call, dryden_reset
from .sensors import refill_normals, signal_rng

__all__ = ["FT", "KT", "SEVERITIES", "JSBSIM_SEVERITY_INDEX", "W20_KT", "JSBSIM_TURB_TYPE", "POE_ALTITUDES_FT",
           "POE_TABLE", "mil_f_8785c", "DrydenGust", "TurbulentLinearPlant", "SCHEMA", "apply"]


FT = 0.3048                     # m per ft
_BLOCK = 4096                   # standard normal draws taken from the Generator at a time
KT = 1852.0 / 3600.0            # m/s per kt
SEVERITIES = ("none", "light", "moderate", "severe")
#: JSBSim ``atmosphere/turbulence/milspec/severity`` (probability-of-exceedance curve) per severity
JSBSIM_SEVERITY_INDEX = {"light": 3, "moderate": 4, "severe": 6}
#: wind speed at 20 ft (kt) per severity, MIL-F-8785C figure 11 / JSBSim FGWinds.h
W20_KT = {"light": 15.0, "moderate": 30.0, "severe": 45.0}
#: JSBSim ``atmosphere/turb-type`` values (FGWinds.h: ttMilspec = 3, ttTustin = 4)
JSBSIM_TURB_TYPE = {"milspec": 3, "tustin": 4}

# MIL-F-8785C figure 7: sigma (ft/s) against altitude (ft), one row per probability of exceedance
# (index 1..7: 2e-1, 1e-1, 1e-2, 1e-3, 1e-4, 1e-5, 1e-6), as tabulated in JSBSim's FGWinds.cpp.
POE_ALTITUDES_FT = (500.0, 1750.0, 3750.0, 7500.0, 15000.0, 25000.0, 35000.0, 45000.0, 55000.0, 65000.0,
                    75000.0, 80000.0)
POE_TABLE = {
    1: (3.2, 2.2, 1.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    2: (4.2, 3.6, 3.3, 1.6, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    3: (6.6, 6.9, 7.4, 6.7, 4.6, 2.7, 0.4, 0.0, 0.0, 0.0, 0.0, 0.0),
    4: (8.6, 9.6, 10.6, 10.1, 8.0, 6.6, 5.0, 4.2, 2.7, 0.0, 0.0, 0.0),
    5: (11.8, 13.0, 16.0, 15.1, 11.6, 9.7, 8.1, 8.2, 7.9, 4.9, 3.2, 2.1),
    6: (15.6, 17.6, 23.0, 23.6, 22.1, 20.0, 16.0, 15.1, 12.1, 7.9, 6.2, 5.1),
    7: (18.7, 21.5, 28.4, 30.2, 30.7, 31.0, 25.2, 23.1, 17.5, 10.7, 8.4, 7.2),
}


def mil_f_8785c(severity, altitude_m):
    """MIL-F-8785C Dryden intensities and scale lengths for a severity name at an altitude.

    Parameters
    ----------
    severity : {"light", "moderate", "severe"}
    altitude_m : float
        Altitude (m); clipped at 10 ft as JSBSim does.

    Returns
    -------
    dict
        ``sigma_u_mps``, ``sigma_v_mps``, ``sigma_w_mps`` (m/s), ``L_u_m``,
        ``L_v_m``, ``L_w_m`` (m), ``source`` (str).
    """
    if severity not in JSBSIM_SEVERITY_INDEX:
        raise ValueError(f"severity must be one of {tuple(JSBSIM_SEVERITY_INDEX)}, got {severity!r}")
    h = max(float(altitude_m) / FT, 10.0)
    w20 = W20_KT[severity] * KT / FT     # ft/s
    row = POE_TABLE[JSBSIM_SEVERITY_INDEX[severity]]

    def low(hh):
        s_w = 0.1 * w20
        f = 0.177 + 0.000823 * hh
        return s_w / f ** 0.4, s_w, hh / f ** 1.2, hh

    def high(hh):
        s = float(np.interp(hh, POE_ALTITUDES_FT, row))
        return s, s, 1750.0, 875.0

    if h <= 1000.0:
        s_uv, s_w, L_uv, L_w = low(h)
    elif h >= 2000.0:
        s_uv, s_w, L_uv, L_w = high(h)
    else:
        a, b = low(1000.0), high(2000.0)
        x = (h - 1000.0) / 1000.0
        s_uv, s_w, L_uv, L_w = (p + x * (q - p) for p, q in zip(a, b))
    return {"sigma_u_mps": s_uv * FT, "sigma_v_mps": s_uv * FT, "sigma_w_mps": s_w * FT, "L_u_m": L_uv * FT,
            "L_v_m": L_uv * FT, "L_w_m": L_w * FT,
            "source": "MIL-F-8785C 3.7.2, figures 7, 10, 11 (as tabulated in JSBSim FGWinds)"}


def _discretize_noise(A, B, h):
    """``(Phi, chol(Qd), chol(P))`` of ``x' = A x + B w`` (unit-intensity white ``w``) at step ``h``.

    ``Phi = exp(A h)``, ``Qd = int_0^h exp(A t) B B^T exp(A^T t) dt`` (Van Loan),
    ``P`` the stationary covariance (``A P + P A^T + B B^T = 0``).
    """
    from scipy.linalg import cholesky, expm, solve_continuous_lyapunov

    n = A.shape[0]
    Q = B @ B.T
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n], M[:n, n:], M[n:, n:] = -A, Q, A.T
    E = expm(M * h)
    Phi = E[n:, n:].T
    Qd = Phi @ E[:n, n:]
    Qd = 0.5 * (Qd + Qd.T)
    P = solve_continuous_lyapunov(A, -Q)
    return Phi, cholesky(Qd, lower=True), cholesky(0.5 * (P + P.T), lower=True)


class DrydenGust:
    """Dryden lateral gust ``v_g`` (m/s) and roll gust ``p_g`` (rad/s), exact discretization.

    ``next()`` returns ``[v_g, p_g]`` at the current step (held over it) and
    advances the filters: ``x[k+1] = Phi x[k] + chol(Qd) n[k]`` with ``n``
    standard normal from :func:`flightmfsmc.sensors.signal_rng` (name
    ``"turbulence"``).  The filter states start from their stationary
    distribution, so the gusts are stationary from ``t = 0``.

    Parameters
    ----------
    dt : float
        Step (s).
    airspeed_mps : float
        True airspeed ``V`` (m/s).
    sigma_v_mps, L_v_m : float
        Lateral intensity (m/s) and scale length (m).
    sigma_w_mps, L_w_m : float
        Vertical intensity (m/s) and scale length (m) (they set the roll gust).
    wingspan_m : float
        ``b`` (m); ``0`` for no roll gust.
    """

    def __init__(self, dt, airspeed_mps, sigma_v_mps, L_v_m, sigma_w_mps, L_w_m, wingspan_m):
        V = float(airspeed_mps)
        for label, v in (("airspeed_mps", V), ("L_v_m", L_v_m)):
            if not (v > 0 and math.isfinite(v)):
                raise ValueError(f"{label} must be positive, got {v!r}")
        if not (sigma_v_mps >= 0 and sigma_w_mps >= 0 and wingspan_m >= 0):
            raise ValueError("sigma_v_mps, sigma_w_mps and wingspan_m must be >= 0")
        self.dt, self.V = float(dt), V
        self.sigma_v, self.L_v = float(sigma_v_mps), float(L_v_m)
        self.sigma_w, self.L_w, self.b = float(sigma_w_mps), float(L_w_m), float(wingspan_m)
        T = self.L_v / V
        # H_v = sigma sqrt(T) (1 + sqrt3 T s) / (1 + T s)^2 in controllable canonical form
        A = np.array([[0.0, 1.0], [-1.0 / T ** 2, -2.0 / T]])
        B = np.array([[0.0], [1.0]])
        k = self.sigma_v * math.sqrt(T) / T ** 2
        self._Cv = [k, k * math.sqrt(3.0) * T]
        Phi, Lq, Lp = _discretize_noise(A, B, self.dt)
        self._Phi_v, self._Lq_v, self._Lp_v = Phi.tolist(), Lq.tolist(), Lp.tolist()
        self._phi_p = self._lq_p = self._lp_p = 0.0
        self.roll = self.b > 0 and self.sigma_w > 0
        if self.roll:
            if not self.L_w > 0:
                raise ValueError(f"L_w_m must be positive for a roll gust, got {L_w_m!r}")
            self.T_p = 4.0 * self.b / (math.pi * V)
            self.K_p = (self.sigma_w * math.sqrt(0.8 * math.pi / (self.L_w * V))
                        * (math.pi * self.L_w / (4.0 * self.b)) ** (1.0 / 6.0))
            Phi, Lq, Lp = _discretize_noise(np.array([[-1.0 / self.T_p]]), np.array([[self.K_p / self.T_p]]), self.dt)
            self._phi_p, self._lq_p, self._lp_p = float(Phi[0, 0]), float(Lq[0, 0]), float(Lp[0, 0])
        self.reset(0)

    @property
    def sigma_p_radps(self):
        """Standard deviation of ``p_g`` (rad/s) from the MIL-F-8785C spectrum (0 without roll gust)."""
        if not self.roll:
            return 0.0
        return self.sigma_w * math.sqrt(0.8 * (math.pi * self.L_w / (4.0 * self.b)) ** (1.0 / 3.0)
                                        * math.pi ** 2 / (8.0 * self.b * self.L_w))

    def parameters(self):
        """The filters' constants in the layout of :mod:`flightmfsmc.kernels.gust` (``GP_*``), a list."""
        P, Q, S = self._Phi_v, self._Lq_v, self._Lp_v
        return [self._Cv[0], self._Cv[1], P[0][0], P[0][1], P[1][0], P[1][1], Q[0][0], Q[1][0], Q[1][1],
                S[0][0], S[1][0], S[1][1], self._phi_p, self._lq_p, self._lp_p, 1.0 if self.roll else 0.0]

    def reset(self, seed=None):
        """The filters drawn from their stationary distribution by the Generator of ``(seed, "turbulence")``
        (:func:`flightmfsmc.kernels.gust.dryden_reset`)."""
        self._rng = signal_rng(seed, "turbulence")
        self._gs = np.zeros((1, N_GS))
        self._gp = np.array([self.parameters()], dtype=float)
        self._nb = np.zeros((1, _BLOCK))
        self._ni = np.zeros(1, dtype=np.int64)
        self._fill = 0
        self._top_up()
        dryden_reset(self._gs, self._gp, self._nb, self._ni, 0)

    def _top_up(self):
        if self._fill - int(self._ni[0]) < DRAWS_PER_STEP:
            self._fill = refill_normals(self._nb[0], int(self._ni[0]), self._fill, self._rng)
            self._ni[0] = 0

    def next(self):
        """``[v_g (m/s), p_g (rad/s)]`` for this step; advances the filters
        (:func:`flightmfsmc.kernels.gust.dryden_next`)."""
        self._top_up()
        vg, pg = dryden_next_call(self._gs, self._gp, self._nb, self._ni)
        return [vg, pg]

    @property
    def xv(self):
        """The lateral filter's two states, a list."""
        return self._gs[0, :2].tolist()

    @property
    def xp(self):
        """The roll filter's state."""
        return float(self._gs[0, 2])


class TurbulentLinearPlant:
    """A :class:`~flightmfsmc.plants.linear.LinearPlant` with Dryden gusts in its equations.

    ``xdot = A x + B d + e_v v_g + e_p p_g`` with ``e_v = -A[:, beta] / V``
    (the aerodynamic sideslip is ``beta - v_g / V``; every entry of the beta
    column of a lateral model is aerodynamic) and ``e_p`` zero but for
    ``e_p[p] = -A[p, p]`` (the roll damping acts on ``p - p_g``; ``N_p p_g``
    in the yaw equation is left out); the gusts are held over each step with
    the inputs (exact ZOH), and the derivative outputs (``pdot``, ``rdot``)
    include them.  The gusts are logged as two extra outputs ``vgust_mps`` and
    ``pgust_radps``.  Everything else (``A``, ``B``, ``input_gain``,
    ``state_space``) is the plant's own.

    Parameters
    ----------
    plant : flightmfsmc.plants.linear.LinearPlant
    gust : DrydenGust
    beta_state, p_state : str
        State names of the sideslip (rad) and the roll rate (rad/s).
    """

    GUST_OUTPUTS = ("vgust_mps", "pgust_radps")

    def __init__(self, plant, gust, beta_state="beta_rad", p_state="p_radps"):
        states = list(plant.state_names)
        for label, s in (("beta_state", beta_state), ("p_state", p_state)):
            if s not in states:
                raise ValueError(f"{label} {s!r} is not a state of the plant: {states}")
        self.inner, self.gust = plant, gust
        self.ib, self.ip = states.index(beta_state), states.index(p_state)
        self.name = f"{getattr(plant, 'name', 'linear')}+dryden"
        self.dt = plant.dt
        self.state_names, self.input_names = plant.state_names, plant.input_names
        self.output_names = tuple(plant.output_names) + self.GUST_OUTPUTS
        self.gains_time_varying = False
        self._build(list(plant.x0))

    def _build(self, x):
        from .plants.linear import LinearPlant, derivative_outputs

        p = self.inner
        A, B, C, D = p.A, p.B, p.C, p.D
        E = np.zeros((A.shape[0], 2))
        E[:, 0] = -A[:, self.ib] / self.gust.V
        E[self.ip, 1] = -A[self.ip, self.ip]
        F = np.zeros((C.shape[0], 2))
        for q, i in derivative_outputs(A, B, C, D, p.state_names, p.output_names).items():
            F[q] = E[i]
        self.E = E
        self.aug = LinearPlant(A, np.hstack([B, E]), C, np.hstack([D, F]), self.dt, p.state_names,
                               tuple(p.input_names) + ("vg_mps", "pg_radps"), p.output_names, x0=p.x0, name=self.name)
        self.aug.x = [float(v) for v in x]
        self._aug_step = self.aug.step

    # the linear model the model-based controllers read (gust outputs: zero rows)
    @property
    def A(self):
        return self.inner.A

    @property
    def B(self):
        return self.inner.B

    @property
    def C(self):
        return np.vstack([self.inner.C, np.zeros((2, self.inner.C.shape[1]))])

    @property
    def D(self):
        return np.vstack([self.inner.D, np.zeros((2, self.inner.D.shape[1]))])

    @property
    def x0(self):
        return self.inner.x0

    def reset(self, seed=None):
        """Restore the initial state, restart the gusts from ``(seed, "turbulence")``; outputs at ``t = 0``."""
        self.gust.reset(seed)
        y = self.aug.reset()
        self._g = self.gust.next()
        return y + list(self._g)

    def step(self, d):
        g = self._g
        y = self._aug_step(list(d) + g)
        self._g = g = self.gust.next()
        return y + g

    def input_gain(self, output, input, t=0.0):
        if output in self.GUST_OUTPUTS:
            return 0.0
        return self.inner.input_gain(output, input, t)

    def set_matrices(self, A=None, B=None):
        """Change the plant's ``A``/``B`` (a fault); the gust columns follow the new beta and p derivatives."""
        x = list(self.aug.x)
        self.inner.set_matrices(A, B)
        self._build(x)

    def state_space(self):
        import control

        return control.ss(self.A, self.B, self.C, self.D, inputs=list(self.input_names),
                          outputs=list(self.output_names), states=list(self.state_names))

    def __getattr__(self, name):   # source, model_file, Ad, Bd, ... of the plant
        if name in ("inner", "aug", "gust"):
            raise AttributeError(name)
        return getattr(self.inner, name)


# ---------------------------------------------------------------- scenario hook
from .errors import ScenarioError  # noqa: E402
from .schema import Field  # noqa: E402

SCHEMA = {
    "severity": Field("str", "none", choices=SEVERITIES, doc="MIL-F-8785C severity; 'none' for calm air"),
    "airspeed_mps": Field("float", 0.0, low=0.0, doc="linear plants: true airspeed V (m/s)"),
    "altitude_m": Field("float", 0.0, low=0.0, doc="linear plants: altitude for the intensities (m)"),
    "wingspan_m": Field("float", 0.0, low=0.0, doc="linear plants: wingspan b for the roll gust (m), 0 for none"),
    "sigma_v_mps": Field("float", 0.0, low=0.0, doc="linear plants: lateral intensity (m/s); 0: from severity"),
    "sigma_w_mps": Field("float", 0.0, low=0.0, doc="linear plants: vertical intensity (m/s); 0: from severity"),
    "L_v_m": Field("float", 0.0, low=0.0, doc="linear plants: lateral scale length (m); 0: MIL-F-8785C"),
    "L_w_m": Field("float", 0.0, low=0.0, doc="linear plants: vertical scale length (m); 0: MIL-F-8785C"),
    "beta_state": Field("str", "beta_rad", doc="linear plants: the sideslip state"),
    "p_state": Field("str", "p_radps", doc="linear plants: the roll-rate state"),
    "jsbsim_model": Field("str", "milspec", choices=tuple(JSBSIM_TURB_TYPE),
                          doc="JSBSim plants: atmosphere/turb-type (Dryden, MIL-HDBK-1797 or Tustin discretization)"),
}
_LINEAR_KEYS = ("airspeed_mps", "altitude_m", "wingspan_m", "sigma_v_mps", "sigma_w_mps", "L_v_m", "L_w_m")


def apply(plant, cfg, dt, file=None):
    """The plant with the ``[turbulence]`` table applied (the plant itself when the severity is ``'none'``).

    Raises
    ------
    ScenarioError
        A plant type without turbulence, missing airspeed/altitude on a
        linear plant, linear-plant keys on a JSBSim plant.
    """
    sev = cfg["severity"]
    if sev == "none":
        return plant
    from .plants.jsbsim_plant import JSBSimPlant
    from .plants.linear import LinearPlant

    if isinstance(plant, JSBSimPlant):
        for k in _LINEAR_KEYS:
            if cfg[k] != 0.0:
                raise ScenarioError(file, f"turbulence.{k}", "no value on a JSBSim plant (JSBSim takes airspeed, "
                                    "altitude and span from its model)", cfg[k])
        try:
            plant.set_turbulence(JSBSIM_SEVERITY_INDEX[sev], W20_KT[sev] * KT / FT,
                                 JSBSIM_TURB_TYPE[cfg["jsbsim_model"]], sev)
        except ValueError as exc:
            raise ScenarioError(file, "turbulence", str(exc)) from None
        return plant
    if not isinstance(plant, LinearPlant):
        raise ScenarioError(file, "turbulence.severity", "'none' on this plant (turbulence is modelled on linear and "
                            "JSBSim plants)", sev)
    for k in ("airspeed_mps", "altitude_m"):
        if not cfg[k] > 0:
            raise ScenarioError(file, f"turbulence.{k}", "a positive value on a linear plant", cfg[k])
    mil = mil_f_8785c(sev, cfg["altitude_m"])
    sv = cfg["sigma_v_mps"] or mil["sigma_v_mps"]
    sw = cfg["sigma_w_mps"] or mil["sigma_w_mps"]
    Lv = cfg["L_v_m"] or mil["L_v_m"]
    Lw = cfg["L_w_m"] or mil["L_w_m"]
    try:
        gust = DrydenGust(dt, cfg["airspeed_mps"], sv, Lv, sw, Lw, cfg["wingspan_m"])
        out = TurbulentLinearPlant(plant, gust, cfg["beta_state"], cfg["p_state"])
    except ValueError as exc:
        raise ScenarioError(file, "turbulence", str(exc)) from None
    out.turbulence = {"severity": sev, "sigma_v_mps": sv, "sigma_w_mps": sw, "L_v_m": Lv, "L_w_m": Lw,
                      "sigma_p_radps": gust.sigma_p_radps, "airspeed_mps": cfg["airspeed_mps"],
                      "source": mil["source"]}
    return out
