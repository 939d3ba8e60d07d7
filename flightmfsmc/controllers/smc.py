"""Classical model-based sliding mode rate control (thesis 3.1.9-3.1.10, Slotine and Li 7.1-7.2).

Owns :class:`SmcLaw` (one channel's surface, gain and switching; a thin wrapper over the compiled
step :func:`flightmfsmc.kernels.smc.smc_step`) and
:class:`SmcController` (one law per channel and the model's ``B`` to turn
them into commands), the reference the model-free law is meant to replace:
the model's ``f`` and ``b`` are known.  For a channel with output ``y`` (a
rate) the linear model gives ``ydot = f . x + sum_j b_j d_j``; with ``e = y -
y_d`` and ``s = e + lambda int(e)`` (the rate form 3.237 of 3.13)::

    v   = ydot_d - f_hat(x) - lambda e                    (3.36 for the rate law)
    K   = beta (F + eta) + (beta - 1) |v|                 (Slotine and Li 7.29)
    w   = v - K sat(s / phi)                              (3.24, 3.46 with Kbar = K)
    sum_j b_hat_j u_j = w                                 (solved for u, see ``coupling``)

``f_hat`` is the model row of ``ydot`` on the measured states.  The other
inputs enter through ``coupling``: ``"measured"`` (default) takes the other
inputs' measured applied positions as a known disturbance, ``u_i = (w_i -
sum_{j != i} b_ij d_j) / b_ii`` (one step stale with no actuator lag, close to
what is applied with one); ``"inverse"`` solves the channels' equations
together, ``u = B_cc^-1 w`` (exact with no lag); ``"none"`` ignores them.  ``F`` bounds
``|f - f_hat|`` and ``beta = sqrt((1 + g) / (1 - g))`` the effectiveness
uncertainty ``b in [(1 - g), (1 + g)] b_hat`` (3.30-3.31).  The boundary
layer is constant (3.18, 3.24 with ``phidot = 0``, so ``Kbar = K``); the
time-varying layer of 3.55-3.62 is what the MFSMC laws implement.  Actuator
lag is unmodelled dynamics.  ``model_scale`` multiplies the whole model ``B``
the law uses (``b_hat_i`` and the coupling entries ``b_hat_ij``).  It reads the
plant only for its linear model at construction; it must not step or change
the plant.
"""
from __future__ import annotations

import math

import numpy as np

from ..errors import ScenarioError
from ..kernels.smc import N_DIAG, N_PARAMS, N_STATE, S_E_INT, smc_parameters, smc_step
from ..schema import Field
from .lqr import derivative_rows, input_columns, linear_model_for
from ..units import unit_suffix


__all__ = ["SmcLaw", "COUPLINGS", "SmcController", "CHANNEL_SCHEMA", "SCHEMA", "from_config"]


class SmcLaw:
    """One channel of the model-based SMC rate law.

    :meth:`update` returns ``w = v - K sat(s/phi)``, the rate derivative the
    channel asks of the inputs (``sum_j b_hat_j u_j = w``); the controller
    turns the channels' ``w`` into commands (:class:`SmcController`).

    Parameters
    ----------
    dt : float
        Controller step (s).
    f : sequence of float
        ``f_hat`` coefficients on the measured states ``x`` (1/s times units).
    lam : float
        Surface slope ``lambda`` (rad/s), positive.
    eta : float
        Reaching rate (units of ydot), ``>= 0``.
    F : float
        Bound of ``|f - f_hat|`` (units of ydot), ``>= 0``.
    b_uncertainty : float
        ``g`` in ``b in [(1-g), (1+g)] b_hat``, ``0 <= g < 1``.
    phi : float
        Boundary-layer thickness (units of ``s``), positive.
    switching : {"sat", "sign"}
    """

    def __init__(self, dt, f, lam=5.0, eta=1.0, F=0.0, b_uncertainty=0.0, phi=0.1, switching="sat"):
        if not lam > 0:
            raise ValueError(f"lambda must be positive, got {lam!r}")
        if not (eta >= 0 and F >= 0):
            raise ValueError(f"eta and F must be >= 0, got {eta!r}, {F!r}")
        if not 0 <= b_uncertainty < 1:
            raise ValueError(f"b_uncertainty must be in [0, 1), got {b_uncertainty!r}")
        if not phi > 0:
            raise ValueError(f"phi must be positive, got {phi!r}")
        if switching not in ("sat", "sign"):
            raise ValueError(f"switching must be 'sat' or 'sign', got {switching!r}")
        self.dt, self.f = float(dt), [float(v) for v in f]
        self.lam, self.eta, self.F, self.phi = float(lam), float(eta), float(F), float(phi)
        # b/b_hat in [1 - g, 1 + g] around the model's b: the gain margin beta must satisfy
        # beta^-1 <= b/b_hat <= beta, so beta = max(1 + g, 1/(1 - g)) = 1/(1 - g) (Slotine 7.2)
        self.beta = 1.0 / (1.0 - b_uncertainty)
        self.use_sign = switching == "sign"
        # the one-law arrays of the compiled step (flightmfsmc.kernels.smc)
        self._p = smc_parameters(self.dt, self.lam, self.eta, self.F, self.phi, self.beta,
                                 self.use_sign).reshape(1, N_PARAMS)
        self._f = np.array([self.f], dtype=float).reshape(1, len(self.f))
        self._x = np.zeros(len(self.f))
        self._diag = np.zeros((1, N_DIAG))
        self.reset()

    def reset(self):
        """Recreate all state: the error integral."""
        self._st = np.zeros((1, N_STATE))
        self._diag[:] = 0.0

    e_int = property(lambda self: float(self._st[0, S_E_INT]), doc="error integral (units of y times s)")

    @property
    def diag(self):
        """Diagnostics of the last :meth:`update` (a new list): ``e, int e, s, sdot, phi, K, f_hat,
        sliding_ok, inside_layer``."""
        return self._diag[0].tolist()

    def update(self, y, ydot, x, yd, ydotd, dist=0.0):
        """One step (:func:`flightmfsmc.kernels.smc.smc_step`): measured ``y``, ``ydot``, states ``x``;
        desired ``y_d``, ``ydot_d``; returns ``w``.

        ``dist`` is the known input disturbance (units of ``ydot``) the controller
        subtracts from ``w`` afterwards; the gain bound uses the full equivalent
        control ``v - dist``.
        """
        self._x[:] = x
        return smc_step(self._p, self._f, self._st, self._diag, 0, y, ydot, self._x, yd, ydotd, dist)


COUPLINGS = ("inverse", "measured", "none")


class SmcController:
    """One :class:`SmcLaw` per channel and the model's ``B`` to turn their ``w`` into commands.

    ``coupling = "inverse"``: ``u = B_cc^-1 (w - B_co d_o)`` (``B_cc``: the
    channel inputs' block of the model ``B`` on the channel outputs, ``d_o``
    the measured positions of any plant inputs no channel drives);
    ``"measured"``: ``u_i = (w_i - sum_{j != i} b_ij d_j) / b_ii`` with every
    other input's measured position ``d_j`` a known disturbance; ``"none"``:
    ``u_i = w_i / b_ii``.

    Parameters
    ----------
    dt : float
        Controller step (s).
    channels : sequence of dict
        Each with ``name``, ``y``, ``ydot``, ``input``, ``x`` (measurement names
        of the law's states) and ``law``.
    measurement_names : sequence of str
    B : array_like, shape (m, m_in)
        ``b_hat`` of every channel output on every model input (already scaled).
    input_names : sequence of str
        The model inputs (measurement names of their applied positions), columns of ``B``.
    coupling : {"inverse", "measured", "none"}
    cond_max : float
        Largest accepted condition number of ``B_cc`` (``"inverse"``).

    Raises
    ------
    ValueError
        A zero ``b_ii``, a singular ``B_cc`` (condition number in the message), unknown names.
    """

    def __init__(self, dt, channels, measurement_names, B, input_names, coupling="measured", cond_max=1e8):
        from .mfsmc_mimo import check_conditioning

        names = list(measurement_names)
        self.dt = float(dt)
        self.channel_names = tuple(ch["name"] for ch in channels)
        if coupling not in COUPLINGS:
            raise ValueError(f"coupling must be one of {COUPLINGS}, got {coupling!r}")
        self.coupling = coupling
        B = np.atleast_2d(np.asarray(B, dtype=float))
        ins = list(input_names)
        m = len(channels)
        if B.shape != (m, len(ins)):
            raise ValueError(f"B must be {m} x {len(ins)}, got {B.shape}")
        ci = [ins.index(ch["input"]) for ch in channels]
        self.b_own = [float(B[i, ci[i]]) for i in range(m)]
        for ch, b in zip(channels, self.b_own):
            if not (b != 0 and math.isfinite(b)):
                raise ValueError(f"channel {ch['name']!r}: the model's effectiveness b_hat of its input "
                                 f"{ch['input']!r} must be finite and non-zero, got {b!r}")
        if coupling == "inverse":
            Bcc = B[:, ci]
            check_conditioning(Bcc, cond_max, "the model's B on the channel inputs")
            self.B_inv = np.linalg.inv(Bcc).tolist()
            other = [j for j in range(len(ins)) if j not in ci]
        elif coupling == "measured":
            other = None
        else:
            other = []
        # known disturbance per channel: (measurement index, b_ij) of the inputs read as measured positions
        self.dist = []
        for i in range(m):
            cols = [j for j in range(len(ins)) if j != ci[i]] if other is None else other
            self.dist.append([(ins[j], float(B[i, j])) for j in cols if B[i, j] != 0])
        self.laws, self.plan, diag = [], [], []
        for ch, dist in zip(channels, self.dist):
            need = [ch["y"], ch["ydot"]] + list(ch["x"]) + [u for u, _ in dist]
            missing = [s for s in need if s not in names]
            if missing:
                raise ValueError(f"channel {ch['name']!r}: the model-based SMC needs {missing} as measurements; "
                                 f"expected them among {names}")
            self.laws.append(ch["law"])
            self.plan.append((names.index(ch["y"]), names.index(ch["ydot"]), [names.index(s) for s in ch["x"]],
                              [(names.index(u), b) for u, b in dist]))
            p, yu, ydu, iu = ch["name"], unit_suffix(ch["y"]), unit_suffix(ch["ydot"]), unit_suffix(ch["input"])
            diag += [f"{p}_e_{yu}", f"{p}_e_int_{yu}s", f"{p}_s_{yu}", f"{p}_sdot_{ydu}", f"{p}_phi_{yu}",
                     f"{p}_K_{ydu}", f"{p}_f_hat_{ydu}", f"{p}_sliding_ok_flag", f"{p}_inside_layer_flag",
                     f"{p}_b_hat_{ydu}_per_{iu}"]
        self.diagnostic_names = tuple(diag)
        self.reset()

    def reset(self, seed=None):
        for law in self.laws:
            law.reset()

    def update(self, y, r):
        w = []
        for law, (iy, iyd, ix, dist), c in zip(self.laws, self.plan, r):
            known = sum(b * y[i] for i, b in dist)
            w.append(law.update(y[iy], y[iyd], [y[i] for i in ix], c[0], c[1], known) - known)
        if self.coupling == "inverse":
            return [sum(a * v for a, v in zip(row, w)) for row in self.B_inv]
        return [wi / b for wi, b in zip(w, self.b_own)]

    def diagnostics(self):
        out = []
        for law, b in zip(self.laws, self.b_own):
            out += law.diag + [b]
        return out


# ---------------------------------------------------------------- scenario hook
CHANNEL_SCHEMA = {
    "lambda": Field("float", 5.0, low=0.0, low_open=True, doc="sliding-surface slope (rad/s)"),
    "eta": Field("float", 1.0, low=0.0, doc="reaching rate of the sliding condition (units of ydot)"),
    "F": Field("float", 0.0, low=0.0, doc="bound of |f - f_hat| (units of ydot)"),
    "b_uncertainty": Field("float", 0.0, low=0.0, high=0.999, doc="g: b in [(1-g), (1+g)] b_hat"),
    "phi": Field("float", 0.1, low=0.0, low_open=True, doc="constant boundary-layer thickness (units of s)"),
    "switching": Field("str", "sat", choices=("sat", "sign"), doc="sat(s/phi) inside the boundary layer, or sign(s)"),
}
SCHEMA = {
    "model": Field("str", "", doc="linear-model file for f and b, relative to the scenario (e.g. "
                                  "aircraft/global5000_lateral.toml); empty: the plant's own A, B, C, D or its "
                                  "linear_model()"),
    "model_scale": Field("float", 1.0, low=0.0, low_open=True,
                         doc="factor on the model's B in the law (b_hat and the other inputs' coupling): 1 exact, "
                             "0.5 or 2 deliberately wrong"),
    "coupling": Field("str", "measured", choices=COUPLINGS,
                      doc="other inputs: 'measured' (their applied positions as a known disturbance), 'inverse' "
                          "(u = B^-1 w over the channel inputs) or 'none'"),
    "cond_max": Field("float", 1e8, low=1.0, doc="largest accepted condition number of B on the channel inputs"),
}


def from_config(cfg, channels, measurement_names, dt, file=None, plant=None, actuators=None):
    """Build :class:`SmcController` from the validated ``[controller]`` table."""
    model = linear_model_for(plant, cfg["model"], file, "the model-based SMC")
    input_columns(model, [ch.input for ch in channels], file)
    specs, rows = [], []
    for ch in channels:
        f, brow = derivative_rows(model, ch.y, file)
        rows.append(brow * cfg["model_scale"])
        xs = [(s, c) for s, c in zip(model["states"], f) if c != 0]
        c = cfg[ch.name]
        key = f"controller.{ch.name}"
        try:
            law = SmcLaw(dt, [v for _, v in xs], lam=c["lambda"], eta=c["eta"], F=c["F"],
                         b_uncertainty=c["b_uncertainty"], phi=c["phi"], switching=c["switching"])
        except ValueError as exc:
            raise ScenarioError(file, key, str(exc)) from None
        specs.append(dict(name=ch.name, y=ch.y, ydot=ch.ydot, input=ch.input, x=[s for s, _ in xs], law=law))
    try:
        return SmcController(dt, specs, measurement_names, np.array(rows), model["inputs"], cfg["coupling"],
                             cfg["cond_max"])
    except ValueError as exc:
        raise ScenarioError(file, "controller", str(exc)) from None
