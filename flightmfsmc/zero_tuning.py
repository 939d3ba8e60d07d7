"""Zero-tuning MFSMC: every number the law needs from the identification, the command filters and the clock.

Owns :class:`ZeroTuning`, the start-up stage that the SISO and MIMO MFSMC
controllers run when ``[controller.zero_tuning] enabled = true``:

1. **Excitation.** For ``excitation_s`` the controller sends a doublet on
   each input in turn (``+a`` then ``-a`` for a third of the input's slot
   each, then nothing), ``a = excitation_fraction`` times the input's travel
   (the actuator's position limit, itself capped at the plant's travel when
   ``actuator.limit_from_plant``; 1 input unit where there is none).  The
   law is not engaged; the log's ``zt_excitation_flag`` is 1.
2. **Identification.** The incremental RLS (:mod:`flightmfsmc.identification`)
   runs from an uninformative prior (``B0 = 0``, large ``P0``) on the
   measured increments of the accelerations, the actuator positions and the
   lateral states, and keeps running (``adapt``) once the law is engaged.
3. **Bounds.** At the end of the excitation each entry's standard error is
   ``sigma_ij = sqrt(s_i^2 P_jj)``, with ``s_i^2`` the residual variance of
   output ``i`` over the excitation's samples with the final estimate (sum of
   squared residuals over samples minus parameters); the relative
   uncertainty ``g_ij = clip(k sigma_ij / |B_ij|, g_min, g_max)`` gives the
   law's ``beta = sqrt((1+g)/(1-g))`` (the ratio of the bounds ``B (1 -+ g)``)
   around ``b_hat = B``, the estimate itself, so the interval the law covers
   is ``B/beta .. B beta``.  A
   channel whose own effectiveness is not distinguishable from zero
   (``k sigma_ii >= |B_ii|``: its sign unknown) stops the run with a message
   that names the input, the output and the numbers.  The sign of the law's
   ``b_hat`` is the identified one, so an input that acts with the opposite
   sign to a convention is flown, not diverged on.
4. **Gains.** ``lambda_i = min(lambda_per_bandwidth * w_i, max_lambda_dt / dt)``
   with ``w_i`` the command filter's bandwidth (``1/tau`` first order, ``w_n``
   second order, ``1/(10 dt)`` without a filter); the varying boundary layer
   settles at ``phi = beta^2 eta / lambda``, so ``eta_i = lambda_i phi_i /
   beta_i^2`` puts it at ``phi_i = boundary_layer_fraction`` times the
   channel's command magnitude (for the SISO law; the MIMO law's cross terms
   of beta settle it wider).

It must not know about plants or scenario files; the controllers own the
laws it configures.
"""
from __future__ import annotations

import math

import numpy as np

from .schema import Field

__all__ = ["ZT_SCHEMA", "ZeroTuning", "DEFAULT_STATES", "OVERRIDDEN", "filter_bandwidth", "refuse_overridden"]

DEFAULT_STATES = ("beta_rad", "p_radps", "r_radps", "phi_rad")

ZT_SCHEMA = {
    "enabled": Field("bool", False, doc="no aircraft-specific number: identify B online from an uninformative "
                                        "prior after a start-up excitation, bounds from the identification, gains "
                                        "from the command filters and the controller step"),
    "excitation_s": Field("float", 0.5, low=0.0, low_open=True, doc="length of the start-up excitation (s)"),
    "excitation_fraction": Field("float", 0.03, low=0.0, low_open=True, high=1.0,
                                 doc="doublet amplitude as a fraction of each input's travel"),
    "sigma_factor": Field("float", 3.0, low=0.0, low_open=True, doc="k: bounds at k standard errors"),
    "min_uncertainty": Field("float", 0.2, low=0.0, high=0.9, doc="g_min: smallest relative bound half-width"),
    "max_uncertainty": Field("float", 0.5, low=0.0, low_open=True, high=0.9,
                             doc="g_max: largest relative bound half-width"),
    "lambda_per_bandwidth": Field("float", 3.0, low=0.0, low_open=True,
                                  doc="lambda over the command filter's bandwidth"),
    "max_lambda_dt": Field("float", 0.2, low=0.0, low_open=True, doc="largest lambda times the controller step"),
    "boundary_layer_fraction": Field("float", 0.05, low=0.0, low_open=True,
                                     doc="steady boundary layer as a fraction of the command magnitude"),
    "memory_s": Field("float", 5.0, low=0.0, low_open=True, doc="forgetting horizon of the RLS (s)"),
    "P0": Field("float", 1e4, low=0.0, low_open=True, doc="initial RLS covariance P0 * I (uninformative)"),
    "states": Field("strs", list(DEFAULT_STATES), doc="measured states regressed on (those the plant has)"),
    "adapt": Field("bool", True, doc="keep identifying B after the excitation"),
}


def filter_bandwidth(filt, dt):
    """Bandwidth of a command filter (rad/s): ``1/tau``, ``w_n``, or ``1/(10 dt)`` for none."""
    if getattr(filt, "order", 0) == 1:
        return 1.0 / filt.tau_s
    if getattr(filt, "order", 0) == 2:
        return filt.wn
    return 1.0 / (10.0 * dt)


class ZeroTuning:
    """The start-up excitation, the bounds from the identification and the gains.

    Parameters
    ----------
    cfg : dict
        Validated :data:`ZT_SCHEMA` table.
    dt : float
        Controller step (s).
    amplitudes : sequence of float
        Excitation amplitude per channel input (input units).
    bandwidths : sequence of float
        Command-filter bandwidth per channel (rad/s).
    magnitudes : sequence of float
        Command magnitude per channel (units of y).
    inputs, derivs : sequence of str
        Channel input and identified-derivative names (for messages).
    """

    def __init__(self, cfg, dt, amplitudes, bandwidths, magnitudes, inputs, derivs):
        if not cfg["min_uncertainty"] <= cfg["max_uncertainty"]:
            raise ValueError(f"zero_tuning.min_uncertainty = {cfg['min_uncertainty']:g} must not exceed "
                             f"max_uncertainty = {cfg['max_uncertainty']:g}")
        self.cfg = dict(cfg)
        self.dt = float(dt)
        self.m = len(amplitudes)
        self.amplitudes = [float(a) for a in amplitudes]
        self.n_exc = max(3 * self.m, int(round(cfg["excitation_s"] / dt)))
        self.inputs, self.derivs = list(inputs), list(derivs)
        lam = [min(cfg["lambda_per_bandwidth"] * w, cfg["max_lambda_dt"] / dt) for w in bandwidths]
        self.lam = lam
        self.phi = [cfg["boundary_layer_fraction"] * (mg if mg > 0 else 1.0) for mg in magnitudes]
        self.reset()

    def reset(self):
        self.k = 0
        self.samples = []

    @property
    def exciting(self):
        return self.k < self.n_exc

    def excitation(self):
        """The command of this controller step during the excitation (one value per channel)."""
        slot = self.n_exc // self.m
        out = [0.0] * self.m
        i = min(self.k // slot, self.m - 1)
        j = self.k - i * slot
        third = max(1, slot // 3)
        if j < third:
            out[i] = self.amplitudes[i]
        elif j < 2 * third:
            out[i] = -self.amplitudes[i]
        return out

    def observe(self, identifier):
        """Take the identifier's step: keep the samples it updated on (for the residuals at the end)."""
        if identifier.updated:
            self.samples.append((identifier.z.copy(), identifier.phi.copy()))
        self.k += 1

    def uncertainty(self, identifier):
        """``(B, G, sigma)``: identified ``B``, relative bound half-widths and standard errors.

        Raises
        ------
        ValueError
            A channel's own effectiveness is not distinguishable from zero.
        """
        cfg = self.cfg
        theta = identifier.theta
        B = np.array(theta[:, :identifier.m_in], dtype=float)
        n = len(self.samples)
        if n > theta.shape[1]:
            Z = np.array([z for z, _ in self.samples])
            X = np.array([x for _, x in self.samples])
            s2 = np.sum((Z - X @ theta.T) ** 2, axis=0) / (n - theta.shape[1])   # residual variance per output
        else:
            s2 = np.full(self.m, np.inf)     # fewer samples than parameters: nothing is identified
        Pd = np.diag(identifier.P)[:identifier.m_in]
        sigma = np.sqrt(np.outer(s2, Pd))
        k = cfg["sigma_factor"]
        for i in range(self.m):
            if not (abs(B[i, i]) > k * sigma[i, i] and abs(B[i, i]) > 0):
                raise ValueError(f"zero tuning: the effectiveness of {self.inputs[i]} on {self.derivs[i]} is not "
                                 f"identified after the {self.n_exc * self.dt:g} s excitation: {B[i, i]:.4g} +- "
                                 f"{sigma[i, i]:.3g} (its sign is unknown); the input may not act on this output")
        with np.errstate(divide="ignore", invalid="ignore"):
            rel = np.where(np.abs(B) > 0, k * sigma / np.abs(B), np.inf)
        G = np.clip(rel, cfg["min_uncertainty"], cfg["max_uncertainty"])
        return B, G, sigma

    def law_params(self, i, g):
        """``(lambda, eta)`` of channel ``i`` for relative uncertainty ``g``."""
        beta2 = (1.0 + g) / (1.0 - g)
        return self.lam[i], self.lam[i] * self.phi[i] / beta2

    def forgetting(self):
        """The RLS's smallest forgetting factor for the ``memory_s`` horizon."""
        return math.exp(-self.dt / self.cfg["memory_s"])


def build(cfg, channels, measurement_names, dt, derivs, actuators=None, input_names=()):
    """The identifier, the :class:`ZeroTuning` stage and the regressor states of a zero-tuning controller.

    Parameters
    ----------
    cfg : dict
        Validated :data:`ZT_SCHEMA` table.
    channels : sequence of flightmfsmc.simulation.Channel
        With their references (for the filter bandwidths) and magnitudes.
    measurement_names : sequence of str
    dt : float
        Controller step (s).
    derivs : sequence of str
        The identified derivative of each channel (``ydot`` for the rate law).
    actuators : sequence of flightmfsmc.actuators.Actuator, optional
        One per plant input (``input_names``): their position limits are the travel.
    input_names : sequence of str
        The plant's input names, in the order of ``actuators``.

    Returns
    -------
    (IncrementalRLS, ZeroTuning, list of str)
    """
    from .identification import IncrementalRLS

    names = list(measurement_names)
    if list(cfg["states"]) != list(DEFAULT_STATES):     # the default list takes what the plant has; a user's, all
        unknown = [s for s in cfg["states"] if s not in names]
        if unknown:
            raise ValueError(f"zero_tuning.states must name measured signals ({', '.join(names)}); not measured: "
                             f"{unknown}")
    states = [s for s in cfg["states"] if s in names]
    m = len(channels)
    amps = []
    for ch in channels:
        travel = 1.0
        if actuators is not None and ch.input in input_names:
            lim = actuators[list(input_names).index(ch.input)].position_limit
            if math.isfinite(lim):
                travel = lim
        amps.append(cfg["excitation_fraction"] * travel)
    bw = [filter_bandwidth(ch.reference.filter, dt) for ch in channels]
    zt = ZeroTuning(cfg, dt, amps, bw, [ch.magnitude for ch in channels], [ch.input for ch in channels], derivs)
    n_par = m + len(states)
    # dead zone once engaged: input increments below 0.1 % of an excitation edge carry no information on B
    zt.min_excitation = 1e-3 * min(amps) / dt
    idt = IncrementalRLS(dt, np.zeros((m, m)), n_states=len(states), P0=cfg["P0"], lam_min=zt.forgetting(),
                         trace_max=10.0 * cfg["P0"] * n_par, min_excitation=zt.min_excitation)
    return idt, zt, states


OVERRIDDEN = ("lambda", "eta", "g_upp", "g_low", "b_upp0", "b_low0", "B_upp", "B_low")


def refuse_overridden(table, schema, file, key):
    """A law setting that zero tuning derives itself, given a non-default value, is an error (it would be ignored).

    Raises
    ------
    flightmfsmc.errors.ScenarioError
        Naming ``key.<setting>``.
    """
    from .errors import ScenarioError

    for k in OVERRIDDEN:
        if k in schema and k in table and table[k] != schema[k].default:
            raise ScenarioError(file, f"{key}.{k}", f"its default ({schema[k].default!r}): with "
                                "controller.zero_tuning.enabled = true the law's bounds and gains come from the "
                                "identification and the command filters", table[k])
