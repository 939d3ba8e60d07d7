"""Discrete LQR rate controller with integral action, designed on the plant's linear model.

Owns :func:`linear_model_for` (where a model-based baseline finds the linear
model: a ``model`` file, the plant's own ``A, B, C, D``, or the plant's
``linear_model()``), :func:`derivative_rows` (``ydot = f x + b d`` of a
channel's output from that model), :func:`design_lqr` (the augmented
discrete model -- plant states, first-order actuator lags, integrators of the
rate errors -- exact for the testbed's plant-step actuator convention, and its
``control.dlqr`` gain and static feedforward) and :class:`LqrController` (its step the compiled
:func:`flightmfsmc.kernels.lqr.lqr_step`).
It reads the plant and actuator objects only to obtain their model and
constants at construction; it must never step them or change them.

The design model, at the plant step ``h`` (one controller step is ``q``
plant steps, ``u`` held over it)::

    d[k+1] = (1 - a) d[k] + a u[k]          (a = 1 - exp(-h / tau), a = 1 for tau = 0)
    x[k+1] = Ad x[k] + Bd d[k+1]            (Ad, Bd: exact ZOH of A, B at h)
    xi[k+1] = xi[k] + q h (y[k] - y_d[k])   (forward-Euler integral of each channel's rate error)

which is how :class:`~flightmfsmc.actuators.Actuator` and
:class:`~flightmfsmc.plants.linear.LinearPlant` advance (the plant holds
``d[k+1]`` over the step), lifted to the controller step by composing ``q``
plant steps.  Inputs with ``tau = 0`` have no actuator state.  The law is
``u = F y_d - K_z z - K_i xi`` with ``z = [design states; lagged actuator
positions]`` (measured: plant outputs named like the design states, and the
applied positions) and ``F = N_u + K_z N_z`` the static feedforward that
puts the design model's steady state at ``y = y_d`` (the integrators then
only remove what the model gets wrong).  Position and rate limits are not in
the design and the integrators have no anti-windup.  ``model_scale``
multiplies the channel-input columns of ``B`` before anything else is
computed (a deliberately wrong design model).
"""
from __future__ import annotations

import math

import numpy as np

from ..discretize import zoh
from ..errors import ScenarioError
from ..kernels.lqr import N_DIAG as LQR_N_DIAG, lqr_step
from ..schema import Field, one_or_m
from ..units import unit_suffix


# ---------------------------------------------------------------- the linear model of a plant
__all__ = ["linear_model_for", "derivative_rows", "input_columns", "design_lqr", "LqrController", "SCHEMA",
           "CHANNEL_SCHEMA", "from_config"]


def linear_model_for(plant, model_path="", file=None, who="this controller"):
    """The linear model a model-based controller designs on.

    Parameters
    ----------
    plant : object or None
        The scenario's plant.
    model_path : str
        ``controller.model``: a linear-model file (format of
        ``aircraft/thesis_lateral.toml``, e.g. one written by ``flightmfsmc
        linearize``), resolved relative to the scenario file ``file``.  Empty:
        use the plant's own model.
    file : str or Path, optional
        The scenario file (paths and error messages).
    who : str
        Controller name for error messages.

    Returns
    -------
    dict
        ``A`` (n x n), ``B`` (n x m_in), ``C`` (q x n), ``D`` (q x m_in) as
        float arrays, ``states``, ``inputs``, ``outputs`` (lists of names) and
        ``source`` (str).

    Raises
    ------
    ScenarioError
        No model can be found, or the file is missing or malformed.
    """
    from pathlib import Path

    from ..plants.linear import load_linear_model

    if model_path:
        p = Path(model_path)
        if not p.is_absolute():
            base = Path(file).resolve().parent if file else Path.cwd()
            p = (base / p).resolve()
        if not p.is_file():
            raise ScenarioError(file, "controller.model", "an existing linear-model file (path relative to the "
                                "scenario file, e.g. aircraft/global5000_lateral.toml)", model_path)
        m = load_linear_model(p)
        return dict(A=m["A"], B=m["B"], C=m["C"], D=m["D"], states=list(m["states"]), inputs=list(m["inputs"]),
                    outputs=list(m["outputs"]), source=str(p))
    if plant is not None and all(hasattr(plant, k) for k in ("A", "B", "C", "D", "state_names", "input_names",
                                                              "output_names")):
        return dict(A=np.asarray(plant.A, float), B=np.asarray(plant.B, float), C=np.asarray(plant.C, float),
                    D=np.asarray(plant.D, float), states=list(plant.state_names), inputs=list(plant.input_names),
                    outputs=list(plant.output_names), source=f"plant {getattr(plant, 'name', 'linear')}")
    if plant is not None and callable(getattr(plant, "linear_model", None)):
        m = plant.linear_model()
        return dict(A=np.asarray(m["A"], float), B=np.asarray(m["B"], float), C=np.asarray(m["C"], float),
                    D=np.asarray(m["D"], float), states=list(m["states"]), inputs=list(m["inputs"]),
                    outputs=list(m["outputs"]), source=f"{getattr(plant, 'name', 'plant')}.linear_model()")
    name = getattr(plant, "name", type(plant).__name__) if plant is not None else "none"
    raise ScenarioError(file, "controller.model",
                        f"a linear model: {who} needs one and the plant ({name}) has neither A, B, C, D nor a "
                        "linear_model() method; give a linear-model file with controller.model = \"path.toml\" "
                        "(relative to the scenario), e.g. aircraft/global5000_lateral.toml written by "
                        "'flightmfsmc linearize'")


def derivative_rows(model, y, file=None):
    """``ydot = f . x + b . d`` of output ``y`` from the model: ``(f, b)``.

    ``y`` a model state: the rows of ``A`` and ``B``; else a model output
    ``y = c x`` (no feedthrough): ``f = c A``, ``b = c B``.

    Raises
    ------
    ScenarioError
        ``y`` is neither a state nor an output without feedthrough.
    """
    if y in model["states"]:
        i = model["states"].index(y)
        return model["A"][i].copy(), model["B"][i].copy()
    if y in model["outputs"]:
        i = model["outputs"].index(y)
        if np.any(model["D"][i] != 0):
            raise ScenarioError(file, "controller", f"an output {y!r} without direct feedthrough in the linear "
                                f"model ({model['source']})", model["D"][i].tolist())
        c = model["C"][i]
        return c @ model["A"], c @ model["B"]
    raise ScenarioError(file, "controller", f"the channel output {y!r} among the linear model's states "
                        f"{model['states']} or outputs {model['outputs']} ({model['source']})")


def input_columns(model, inputs, file=None):
    """Indices of the model's input columns for ``inputs`` (channel inputs)."""
    missing = [u for u in inputs if u not in model["inputs"]]
    if missing:
        raise ScenarioError(file, "controller", f"the linear model's inputs {model['inputs']} to include the channel "
                            f"inputs ({model['source']})", missing)
    return [model["inputs"].index(u) for u in inputs]


# ---------------------------------------------------------------- design
def _stabilizable(Phi, Gamma, tol=1e-9):
    """Modes of ``Phi`` on or outside the unit circle that ``Gamma`` cannot reach (PBH test)."""
    n = Phi.shape[0]
    bad = []
    for lam in np.linalg.eigvals(Phi):
        if abs(lam) >= 1.0 - 1e-12:
            M = np.hstack([lam * np.eye(n) - Phi, Gamma])
            sv = np.linalg.svd(M, compute_uv=False)
            if sv[-1] <= tol * max(1.0, sv[0]):
                bad.append(lam)
    return bad


def design_lqr(A, B, Cy, h, q, taus, Q, R, feedforward=True):
    """Augmented discrete model, ``control.dlqr`` gain and static feedforward.

    Parameters
    ----------
    A : array_like, shape (n, n)
        Continuous state matrix of the design states (1/s).
    B : array_like, shape (n, m)
        Continuous input matrix, one column per channel input (already scaled by ``model_scale``).
    Cy : array_like, shape (m, n + n_lag)
        Each channel's output as a combination of the design states and the
        lagged actuator positions (``y = Cy z``).
    h : float
        Plant step (s).
    q : int
        Plant steps per controller step.
    taus : sequence of float
        Actuator time constant per channel input (s), 0 for none.
    Q : sequence of float
        Diagonal of the state weight: ``n`` design states, then one per
        lagged actuator, then ``m`` integrators.
    R : sequence of float
        Diagonal of the input weight, ``m`` values.
    feedforward : bool
        Compute ``F = N_u + K_z N_z``; else ``F = 0``.

    Returns
    -------
    dict
        ``Phi, Gamma`` (the controller-step model of ``z``), ``Phi_a,
        Gamma_a`` (augmented with the integrators), ``K`` (m x (n_z + m)),
        ``K_z``, ``K_i``, ``F``, ``N_z``, ``N_u``, ``eig`` (closed-loop
        eigenvalues), ``lagged`` (channel indices with an actuator state).

    Raises
    ------
    ValueError
        Unstabilizable augmented model (with the unreachable eigenvalues), no
        steady state for the feedforward, or a failed Riccati solution.
    """
    import control

    A = np.atleast_2d(np.asarray(A, float))
    B = np.atleast_2d(np.asarray(B, float))
    n, m = A.shape[0], B.shape[1]
    lagged = [j for j in range(m) if taus[j] > 0]
    nl = len(lagged)
    Ad, Bd = zoh(A, B, h)
    alpha = [1.0 if taus[j] == 0 else -math.expm1(-h / taus[j]) for j in range(m)]
    nz = n + nl
    M = np.zeros((nz, nz))
    N = np.zeros((nz, m))
    M[:n, :n] = Ad
    for r, j in enumerate(lagged):
        a = alpha[j]
        M[:n, n + r] = Bd[:, j] * (1.0 - a)
        M[n + r, n + r] = 1.0 - a
        N[:n, j] = Bd[:, j] * a
        N[n + r, j] = a
    for j in range(m):
        if j not in lagged:
            N[:n, j] = Bd[:, j]
    Phi, Gamma = np.eye(nz), np.zeros((nz, m))
    for _ in range(q):              # u held over q plant steps
        Phi, Gamma = M @ Phi, M @ Gamma + N
    Cy = np.atleast_2d(np.asarray(Cy, float))
    if Cy.shape != (m, nz):
        raise ValueError(f"Cy must be {m} x {nz}, got {Cy.shape}")
    dtc = q * h
    Phi_a = np.block([[Phi, np.zeros((nz, m))], [dtc * Cy, np.eye(m)]])
    Gamma_a = np.vstack([Gamma, np.zeros((m, m))])
    Q = np.asarray(Q, float)
    R = np.asarray(R, float)
    if Q.shape != (nz + m,):
        raise ValueError(f"need {nz + m} state weights ({n} states, {nl} actuators, {m} integrators), got {Q.size}")
    if R.shape != (m,) or not np.all(R > 0):
        raise ValueError(f"need {m} positive input weights R, got {R.tolist()}")
    if np.any(Q < 0):
        raise ValueError(f"state weights must be >= 0, got {Q.tolist()}")
    bad = _stabilizable(Phi_a, Gamma_a)
    if bad:
        raise ValueError("the augmented model (states, actuators, rate-error integrators) is not stabilizable: "
                         f"eigenvalues {[complex(round(b.real, 6), round(b.imag, 6)) for b in bad]} cannot be moved "
                         "(an integrated output with a zero at s = 0, e.g. a lateral model's bank angle phi, "
                         "makes the integrators unreachable: leave that state out with controller.states)")
    try:
        K, _, E = control.dlqr(Phi_a, Gamma_a, np.diag(Q), np.diag(R))
    except Exception as exc:  # python-control raises several types for a failed Riccati solution
        raise ValueError(f"dlqr failed on the augmented model: {exc}") from None
    K = np.asarray(K, float)
    K_z, K_i = K[:, :nz], K[:, nz:]
    N_z, N_u = np.zeros((nz, m)), np.zeros((m, m))
    if feedforward:
        S = np.block([[Phi - np.eye(nz), Gamma], [Cy, np.zeros((m, m))]])
        rhs = np.vstack([np.zeros((nz, m)), np.eye(m)])
        c = np.linalg.cond(S)
        if not c < 1e12:
            raise ValueError(f"no steady state of the design model at y = y_d for the feedforward (condition number "
                             f"{c:.3g}); set controller.feedforward = false")
        sol = np.linalg.solve(S, rhs)
        N_z, N_u = sol[:nz], sol[nz:]
    F = N_u + K_z @ N_z
    return dict(Phi=Phi, Gamma=Gamma, Phi_a=Phi_a, Gamma_a=Gamma_a, K=K, K_z=K_z, K_i=K_i, F=F, N_z=N_z,
                N_u=N_u, eig=np.asarray(E), lagged=lagged, alpha=alpha)


# ---------------------------------------------------------------- the controller
class LqrController:
    """``u = F y_d - K_z z - K_i xi`` at the controller step.

    Parameters
    ----------
    dt : float
        Controller step (s).
    channels : sequence of dict
        Each with ``name``, ``y``, ``ydot``, ``input``.
    measurement_names : sequence of str
    design : dict
        From :func:`design_lqr`.
    z_names : sequence of str
        Measurement name of each entry of ``z`` (design states, then the lagged inputs).
    b_design : sequence of float
        Each channel's ``dydot/du`` in the design model (diagnostics only).
    """

    def __init__(self, dt, channels, measurement_names, design, z_names, b_design):
        names = list(measurement_names)
        self.dt = float(dt)
        self.channel_names = tuple(ch["name"] for ch in channels)
        missing = [s for s in z_names if s not in names]
        if missing:
            raise ValueError(f"LQR needs full state feedback: {missing} are not measurements; expected them among "
                             f"{names} (choose the design states with controller.states)")
        for ch in channels:
            if ch["y"] not in names:
                raise ValueError(f"channel {ch['name']!r}: y = {ch['y']!r} is not a measurement")
        self.design = design
        self.iz = [names.index(s) for s in z_names]
        self.iy = [names.index(ch["y"]) for ch in channels]
        self.m = len(channels)
        # the arrays of the compiled step (flightmfsmc.kernels.lqr)
        self.Kz = np.ascontiguousarray(design["K_z"], dtype=float)
        self.Ki = np.ascontiguousarray(design["K_i"], dtype=float)
        self.F = np.ascontiguousarray(design["F"], dtype=float)
        self.b_design = [float(b) for b in b_design]
        self._b = np.array(self.b_design, dtype=float)
        m, nz = self.m, len(self.iz)
        if self.F.shape != (m, m) or self.Kz.shape != (m, nz) or self.Ki.shape != (m, m):
            raise ValueError(f"the design's gains must be F {m} x {m}, K_z {m} x {nz} and K_i {m} x {m}, got "
                             f"{self.F.shape}, {self.Kz.shape} and {self.Ki.shape}")
        self._z, self._y, self._yd = np.zeros(nz), np.zeros(m), np.zeros(m)
        self._u = np.zeros(m)
        diag = []
        for ch in channels:
            yu = unit_suffix(ch["y"])
            p = ch["name"]
            diag += [f"{p}_e_{yu}", f"{p}_e_int_{yu}s", f"{p}_u_ff_{unit_suffix(ch['input'])}",
                     f"{p}_b_hat_{unit_suffix(ch['ydot'])}_per_{unit_suffix(ch['input'])}"]
        self.diagnostic_names = tuple(diag)
        self.reset()

    def reset(self, seed=None):
        """Recreate all state: the integrators."""
        self._xi = np.zeros(self.m)
        self._diag = np.zeros(LQR_N_DIAG * self.m)

    xi = property(lambda self: self._xi.tolist(), doc="integrals of y - y_d (units of y times s)")

    def update(self, y, r):
        """One step (:func:`flightmfsmc.kernels.lqr.lqr_step`): measurements ``y``, references ``r``."""
        self._z[:] = [y[i] for i in self.iz]
        self._y[:] = [y[i] for i in self.iy]
        self._yd[:] = [c[0] for c in r]
        lqr_step(self.F, self.Kz, self.Ki, self._b, self.dt, self._xi, self._z, self._y, self._yd, self._u,
                 self._diag)
        return self._u.tolist()

    def diagnostics(self):
        return self._diag.tolist()


# ---------------------------------------------------------------- scenario hook
SCHEMA = {
    "model": Field("str", "", doc="linear-model file to design on, relative to the scenario (e.g. "
                                  "aircraft/global5000_lateral.toml from 'flightmfsmc linearize'); empty: the "
                                  "plant's own A, B, C, D or its linear_model()"),
    "states": Field("strs", [], doc="model states in the design and the feedback (measured by name); empty: all"),
    "Q_states": Field("floats", [1.0], doc="diagonal of Q for the design states, one value or one per state "
                                           "(1/state unit^2)"),
    "Q_actuators": Field("floats", [0.0], doc="diagonal of Q for the lagged actuator positions, one value or one "
                                              "per channel (channels with tau 0 have none; 1/input unit^2)"),
    "Q_integrators": Field("floats", [1.0], doc="diagonal of Q for the integrals of y - y_d, one value or one per "
                                                "channel (1/(unit of y * s)^2)"),
    "R": Field("floats", [1.0], doc="diagonal of R, one value or one per channel (1/input unit^2)"),
    "feedforward": Field("bool", True, doc="static feedforward F y_d putting the design model's steady state at "
                                           "y = y_d"),
    "model_scale": Field("float", 1.0, low=0.0, low_open=True,
                         doc="factor on the B (channel-input columns) of the design model: 1 exact, 0.5 or 2 a "
                             "deliberately wrong design"),
}
CHANNEL_SCHEMA = None


def from_config(cfg, channels, measurement_names, dt, file=None, plant=None, actuators=None):
    """Build :class:`LqrController` from the validated ``[controller]`` table.

    Needs the plant (its step ``dt``, input names) and the actuators (their
    ``tau_s``) besides a linear model (:func:`linear_model_for`).
    """
    model = linear_model_for(plant, cfg["model"], file, "LQR")
    if plant is None or actuators is None:
        raise ScenarioError(file, "controller", "the plant and its actuators (LQR designs on them)")
    h = float(plant.dt)
    q = int(round(dt / h))
    if q < 1 or abs(q * h - dt) > 1e-9 * dt:
        raise ScenarioError(file, "controller", f"a controller step that is a multiple of the plant step {h:g} s", dt)
    states = cfg["states"] or list(model["states"])
    unknown = [s for s in states if s not in model["states"]]
    if unknown:
        raise ScenarioError(file, "controller.states", f"states of the linear model {model['states']}", unknown)
    si = [model["states"].index(s) for s in states]
    ins = [ch.input for ch in channels]
    ui = input_columns(model, ins, file)
    m = len(channels)
    A = model["A"][np.ix_(si, si)]
    B = model["B"][np.ix_(si, ui)] * cfg["model_scale"]
    taus = []
    for ch in channels:
        taus.append(float(actuators[list(plant.input_names).index(ch.input)].tau_s))
    lagged = [j for j in range(m) if taus[j] > 0]
    n = len(states)
    # each channel's output on z = [design states; lagged actuator positions]
    Cy = np.zeros((m, n + len(lagged)))
    for i, ch in enumerate(channels):
        if ch.y in states:
            Cy[i, states.index(ch.y)] = 1.0
        elif ch.y in model["outputs"]:
            o = model["outputs"].index(ch.y)
            dropped = [model["states"][j] for j in range(len(model["states"]))
                       if j not in si and model["C"][o, j] != 0]
            if dropped:
                raise ScenarioError(file, "controller.states", "the design states to include every model state "
                                    f"the output {ch.y!r} depends on", dropped)
            Cy[i, :n] = model["C"][o, si]
            for j, u in enumerate(ins):
                dval = model["D"][o, model["inputs"].index(u)]
                if dval != 0:
                    if j not in lagged:
                        raise ScenarioError(file, "controller", f"output {ch.y!r} without feedthrough from the "
                                            f"lag-free input {u!r}")
                    Cy[i, n + lagged.index(j)] = dval
        else:
            raise ScenarioError(file, "controller", f"the channel output {ch.y!r} among the linear model's states "
                                f"or outputs ({model['source']})")
    Qs = cfg["Q_states"] * n if len(cfg["Q_states"]) == 1 else list(cfg["Q_states"])
    if len(Qs) != n:
        raise ScenarioError(file, "controller.Q_states", f"one value or {n} (one per design state {states})",
                            cfg["Q_states"])
    Qa = one_or_m(cfg["Q_actuators"], m, file, "controller.Q_actuators")
    Qi = one_or_m(cfg["Q_integrators"], m, file, "controller.Q_integrators")
    R = one_or_m(cfg["R"], m, file, "controller.R")
    Q = Qs + [Qa[j] for j in lagged] + Qi
    try:
        design = design_lqr(A, B, Cy, h, q, taus, Q, R, cfg["feedforward"])
    except ValueError as exc:
        raise ScenarioError(file, "controller", str(exc)) from None
    design.update(states=states, source=model["source"], model_scale=cfg["model_scale"], A=A, B=B, Cy=Cy, taus=taus)
    z_names = states + [ins[j] for j in lagged]
    b_design = []
    for i, ch in enumerate(channels):
        try:
            _, brow = derivative_rows(model, ch.y, file)
            b_design.append(brow[ui[i]] * cfg["model_scale"])
        except ScenarioError:
            b_design.append(math.nan)
    specs = [dict(name=ch.name, y=ch.y, ydot=ch.ydot, input=ch.input) for ch in channels]
    try:
        return LqrController(dt, specs, measurement_names, design, z_names, b_design)
    except ValueError as exc:
        raise ScenarioError(file, "controller", str(exc)) from None
