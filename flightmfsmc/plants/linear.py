"""Linear state-space plants and their aircraft files.

Owns :class:`LinearPlant` (continuous ``A, B, C, D`` discretized exactly with a
zero-order hold at the run's step) and the reader of linear-model aircraft
files such as ``aircraft/thesis_lateral.toml``.  A user adds another
aircraft's linear model by writing such a file, no code.  It must not know
about controllers, command filters or JSBSim.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..discretize import zoh
from ..errors import ScenarioError
from ..kernels.linear import affine_terms, linear_output, linear_step
from ..textfiles import read_toml_file

__all__ = ["MODEL_KEYS", "LinearPlant", "derivative_outputs", "output_derivative_rows", "scale_input_matrices",
           "load_linear_model", "SCHEMA", "from_config"]


MODEL_KEYS = {
    "name": "model name (string)",
    "description": "one-line description (string)",
    "source": "where the numbers come from (string)",
    "states": "list of state names with units, e.g. 'p_radps'",
    "inputs": "list of input names with units, e.g. 'da_rad'",
    "outputs": "list of output names with units",
    "A": "n x n matrix (list of rows)",
    "B": "n x m matrix",
    "C": "q x n matrix (optional, default identity)",
    "D": "q x m matrix (optional, default zeros)",
    "x0": "initial state, n values (optional, default zeros)",
    "notes": "free text (string)",
}


class LinearPlant:
    """``xdot = A x + B d``, ``y = C x + D d``, exact ZOH at step ``dt``.

    Parameters
    ----------
    A, B, C, D : array_like
        Continuous-time matrices, shapes (n, n), (n, m), (q, n), (q, m).
    dt : float
        Plant step (s).
    state_names, input_names, output_names : sequence of str
        Names with units.
    x0 : array_like, optional
        Initial state (default zeros).
    name : str
        Model name, for logs.
    """

    def __init__(self, A, B, C, D, dt, state_names, input_names, output_names, x0=None, name="linear"):
        A = np.atleast_2d(np.asarray(A, dtype=float))
        B = np.atleast_2d(np.asarray(B, dtype=float))
        C = np.atleast_2d(np.asarray(C, dtype=float))
        D = np.atleast_2d(np.asarray(D, dtype=float))
        n, m, q = A.shape[0], B.shape[1], C.shape[0]
        for label, M, shape in (("A", A, (n, n)), ("B", B, (n, m)), ("C", C, (q, n)), ("D", D, (q, m))):
            if M.shape != shape:
                raise ValueError(f"{label} must have shape {shape}, got {M.shape}")
        for label, names, size in (("state_names", state_names, n), ("input_names", input_names, m),
                                   ("output_names", output_names, q)):
            if len(names) != size:
                raise ValueError(f"{label} must list {size} names, got {len(names)}")
        if len(set(output_names)) != q:
            raise ValueError(f"output_names must be unique, got {list(output_names)}")
        self.name = name
        self.A, self.B, self.C, self.D = A, B, C, D
        self.dt = float(dt)
        self.state_names, self.input_names = tuple(state_names), tuple(input_names)
        self.output_names = tuple(output_names)
        self.x0 = np.zeros(n) if x0 is None else np.asarray(x0, dtype=float).reshape(n)
        self.Ad, self.Bd = _finite_zoh(A, B, C, D, dt)
        self._one_plant()
        self.gains_time_varying = False
        self.reset()

    def _one_plant(self):
        """The arrays of the compiled step for this one plant (a leading axis of one)."""
        self._step_terms = affine_terms(self.Ad[None], self.Bd[None])
        self._out_terms = affine_terms(self.C[None], self.D[None])
        self._xn = np.empty((1, self.A.shape[0]))
        self._y = np.empty((1, self.C.shape[0]))

    @property
    def x(self):
        """The state now (a list of floats, model units)."""
        return self._x[0].tolist()

    @x.setter
    def x(self, values):
        self._x = np.array(values, dtype=float).reshape(1, self.A.shape[0])

    def reset(self, seed=None):
        """Restore the initial state; return the outputs at ``t = 0`` with zero input."""
        self.x = self.x0
        self.t = 0.0
        self.k = 0
        linear_output(*self._out_terms, self._x, np.zeros((1, self.B.shape[1])), self._y, 0)
        return self._y[0].tolist()

    def step(self, d):
        """Advance one step with the input ``d`` held over it (:func:`flightmfsmc.kernels.linear.linear_step`);
        return the outputs at the new time (a list)."""
        xn = self._xn
        linear_step(*self._step_terms, *self._out_terms, self._x, np.asarray(d, dtype=float).reshape(1, -1), xn,
                    self._y, 0)
        self._xn, self._x = self._x, xn
        self.k += 1
        self.t = self.k * self.dt
        return self._y[0].tolist()

    def outputs(self, x, d):
        """``C x + D d`` of a state ``x`` and an input ``d`` (sequences), a list (the compiled output map)."""
        y = np.empty((1, self.C.shape[0]))
        linear_output(*self._out_terms, np.asarray(x, dtype=float).reshape(1, -1),
                      np.asarray(d, dtype=float).reshape(1, -1), y, 0)
        return y[0].tolist()

    _out_fn = outputs     # its name before the kernels (the unrolled output function), kept for its callers

    def input_gain(self, output, input, t=0.0):
        """``D[output, input]``: the direct effect of ``input`` on ``output``."""
        return float(self.D[self.output_names.index(output), self.input_names.index(input)])

    def set_matrices(self, A=None, B=None):
        """Replace ``A`` and/or ``B`` (same shapes) from now on, keeping the state (a plant fault).

        The outputs that are the derivative of a state (see
        :func:`derivative_outputs`, e.g. ``pdot_radps2`` = row ``p_radps`` of
        ``A``, ``B``) follow the new rows; the discretization is redone.
        """
        A_new = self.A if A is None else np.atleast_2d(np.asarray(A, dtype=float)).copy()
        B_new = self.B if B is None else np.atleast_2d(np.asarray(B, dtype=float)).copy()
        if A_new.shape != self.A.shape or B_new.shape != self.B.shape or not (
                np.all(np.isfinite(A_new)) and np.all(np.isfinite(B_new))):
            raise ValueError(f"A and B must keep their shapes {self.A.shape}, {self.B.shape} and be finite")
        C, D = self.C.copy(), self.D.copy()
        for q, i in derivative_outputs(self.A, self.B, self.C, self.D, self.state_names, self.output_names).items():
            C[q], D[q] = A_new[i], B_new[i]
        self.A, self.B, self.C, self.D = A_new, B_new, C, D
        self.Ad, self.Bd = _finite_zoh(A_new, B_new, C, D, self.dt)
        self._one_plant()

    def state_space(self):
        """The continuous model as a python-control ``StateSpace``."""
        import control

        return control.ss(self.A, self.B, self.C, self.D, inputs=list(self.input_names),
                          outputs=list(self.output_names), states=list(self.state_names))


def derivative_outputs(A, B, C, D, state_names, output_names):
    """Outputs that are the time derivative of a state: ``{output index: state index}``.

    Output ``Xdot_<unit>`` is the derivative of state ``X_<unit>`` when its
    rows of ``C`` and ``D`` equal the state's rows of ``A`` and ``B`` (both the
    name and the numbers must agree, so a kinematic row such as ``phidot = p``
    is never taken for the output ``p``).
    """
    out = {}
    prefix = [n.split("_", 1)[0] for n in state_names]
    for q, name in enumerate(output_names):
        head = name.split("_", 1)[0]
        if not head.endswith("dot") or head[:-3] not in prefix:
            continue
        i = prefix.index(head[:-3])
        if np.array_equal(C[q], A[i]) and np.array_equal(D[q], B[i]):
            out[q] = i
    return out


def output_derivative_rows(A, B, C, D, state_names=None, output_names=None):
    """For each output row, the state whose time derivative it is, else -1.

    Output ``Xdot_<unit>`` is the derivative of state ``X_<unit>`` when its ``C`` and ``D`` rows equal
    that state's ``A`` and ``B`` rows (the rule of :func:`derivative_outputs`).
    Without names, the numbers alone decide.
    """
    q = C.shape[0]
    rows = [-1] * q
    if state_names is not None and output_names is not None:
        prefix = [n.split("_", 1)[0] for n in state_names]
        for r, name in enumerate(output_names):
            head = name.split("_", 1)[0]
            if not head.endswith("dot") or head[:-3] not in prefix:
                continue
            i = prefix.index(head[:-3])
            if np.array_equal(C[r], A[i]) and np.array_equal(D[r], B[i]):
                rows[r] = i
        return rows
    for r in range(q):
        if np.any(C[r] != 0.0) or np.any(D[r] != 0.0):
            for i in range(A.shape[0]):
                if np.array_equal(C[r], A[i]) and np.array_equal(D[r], B[i]):
                    rows[r] = i
                    break
    return rows


def scale_input_matrices(A, B, C, D, scale, state_names=None, output_names=None):
    """``B`` and ``D`` of a linear model whose input matrix is scaled elementwise.

    ``B' = B * S`` elementwise, with ``S`` a number, a list of ``m`` numbers (one per input column) or
    an ``n x m`` matrix.  An output that is the derivative of a state (its ``C`` row equals that
    state's ``A`` row and its ``D`` row that state's ``B`` row, as ``pdot_radps2`` in
    ``aircraft/thesis_lateral.toml``, whose name is the state's with ``dot``) takes the scaled ``B``
    row as its ``D`` row, so measured accelerations stay consistent with the dynamics; every other
    ``D`` row is unchanged.

    Parameters
    ----------
    A, B, C, D : array_like
        Continuous model, shapes (n, n), (n, m), (q, n), (q, m).
    scale : float or array_like
        The factor(s) ``S``, dimensionless.
    state_names, output_names : sequence of str, optional
        Names with units; with them an output must also be named ``<state>dot_...`` to follow ``B``.

    Returns
    -------
    B_scaled : ndarray, shape (n, m)
    D_scaled : ndarray, shape (q, m)

    Raises
    ------
    ValueError
        ``scale`` has another shape, or is not finite.
    """
    A, B, C, D = (np.atleast_2d(np.asarray(M, dtype=float)) for M in (A, B, C, D))
    n, m = B.shape
    try:
        S = np.asarray(scale, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"B_scale must be a number, {m} numbers or a {n} x {m} matrix, got {scale!r}") from None
    if S.ndim == 0:
        S = np.full((n, m), float(S))
    elif S.shape == (m,):
        S = np.tile(S, (n, 1))
    elif S.shape != (n, m):
        raise ValueError(f"B_scale must be a number, {m} numbers or a {n} x {m} matrix, got shape {S.shape}")
    if not np.all(np.isfinite(S)):
        raise ValueError(f"B_scale must be finite, got {scale!r}")
    with np.errstate(over="ignore", invalid="ignore"):     # an overflow is refused by the plant, by name
        Bs = B * S
    Ds = D.copy()
    for r, i in enumerate(output_derivative_rows(A, B, C, D, state_names, output_names)):
        if i >= 0:
            Ds[r] = Bs[i]
    return Bs, Ds


def _finite_zoh(A, B, C, D, dt):
    """:func:`~flightmfsmc.discretize.zoh` of ``A, B``; ``ValueError`` naming the matrix unless all is finite."""
    for label, M in (("A", A), ("B", B), ("C", C), ("D", D)):
        if not np.all(np.isfinite(M)):
            raise ValueError(f"the model's {label} has entries that are not finite")
    with np.errstate(all="ignore"):
        Ad, Bd = zoh(A, B, dt)
    if not (np.all(np.isfinite(Ad)) and np.all(np.isfinite(Bd))):
        raise ValueError(f"the model discretized at dt = {dt:g} s overflows (largest |A| {np.max(np.abs(A)):.3g}, "
                         f"|B| {np.max(np.abs(B)):.3g})")
    return Ad, Bd


def _matrix(data, key, file, shape=None):
    try:
        M = np.array(data, dtype=float)
    except (TypeError, ValueError):
        raise ScenarioError(file, key, "a matrix of numbers (list of equal-length rows)", data) from None
    if M.ndim != 2:
        raise ScenarioError(file, key, "a matrix (list of rows)", data)
    if shape is not None and M.shape != shape:
        raise ScenarioError(file, key, f"shape {shape[0]} x {shape[1]}", f"{M.shape[0]} x {M.shape[1]}")
    if not np.all(np.isfinite(M)):
        raise ScenarioError(file, key, "finite numbers", data)
    return M


def _outputs_by_name(states, outputs, A, B, C, D, path):
    """``C, D`` that agree with the output names.

    An output named like a state is that state; ``Xdot_<unit>`` of a state
    ``X_<unit>`` is its derivative (rows of ``A`` and ``B``).  With ``C``
    omitted the rows are built from the names, never by position; with ``C``
    given, a named row that says otherwise is an error naming the row.
    """
    n, nu = A.shape[0], B.shape[1]
    heads = [s.split("_", 1)[0] for s in states]
    rows = {}
    for q, name in enumerate(outputs):
        head = name.split("_", 1)[0]
        if name in states:
            rows[q] = (np.eye(n)[states.index(name)], np.zeros(nu), f"state {name}")
        elif head.endswith("dot") and head[:-3] in heads:
            i = heads.index(head[:-3])
            rows[q] = (A[i], B[i], f"the derivative of state {states[i]} (row {i} of A and B)")
    if C is None:
        other = [o for q, o in enumerate(outputs) if q not in rows]
        if other:
            raise ScenarioError(path, "model.outputs", "with C omitted, each output a state name or the "
                                f"derivative of one (Xdot_<unit> of a state X_<unit>); give C for {other}", outputs)
        C = np.array([rows[q][0] for q in range(len(outputs))]).reshape(len(outputs), n)
        D = np.array([rows[q][1] for q in range(len(outputs))]).reshape(len(outputs), nu) if D is None else D
    if D is None:
        D = np.array([rows[q][1] if q in rows else np.zeros(nu) for q in range(len(outputs))]).reshape(len(outputs), nu)
    for q, (c, d, what) in rows.items():
        if not (np.array_equal(C[q], c) and np.array_equal(D[q], d)):
            raise ScenarioError(path, "model.C", f"row {q} of C and D (output {outputs[q]}) equal to {what}",
                                f"C row {C[q].tolist()}, D row {D[q].tolist()}")
    return C, D


def load_linear_model(path):
    """Read a linear-model aircraft file.

    Returns
    -------
    dict
        ``A, B, C, D`` (ndarrays), ``states, inputs, outputs`` (lists of str),
        ``x0`` and the descriptive strings.

    Raises
    ------
    ScenarioError
        Missing file, TOML syntax error, unknown key or bad matrix shape; the
        message names the file and the key.
    """
    path = Path(path)
    doc = read_toml_file(path, "aircraft file")
    if set(doc) != {"model"}:
        raise ScenarioError(path, None, "exactly one table [model]", sorted(doc))
    m = doc["model"]
    unknown = sorted(set(m) - set(MODEL_KEYS))
    if unknown:
        raise ScenarioError(path, f"model.{unknown[0]}", f"one of {sorted(MODEL_KEYS)}")
    for key in ("states", "inputs", "outputs", "A", "B"):
        if key not in m:
            raise ScenarioError(path, f"model.{key}", MODEL_KEYS[key] + " (required)")
    for key in ("states", "inputs", "outputs"):
        if not (isinstance(m[key], list) and all(isinstance(s, str) and s.isidentifier() for s in m[key])):
            raise ScenarioError(path, f"model.{key}", "a list of identifier strings", m[key])
    n, nu, q = len(m["states"]), len(m["inputs"]), len(m["outputs"])
    A = _matrix(m["A"], "model.A", path, (n, n))
    B = _matrix(m["B"], "model.B", path, (n, nu))
    C = _matrix(m["C"], "model.C", path, (q, n)) if "C" in m else None
    D = _matrix(m["D"], "model.D", path, (q, nu)) if "D" in m else None
    C, D = _outputs_by_name(m["states"], m["outputs"], A, B, C, D, path)
    x0 = np.zeros(n) if "x0" not in m else _matrix([m["x0"]], "model.x0", path, (1, n))[0]
    return {"A": A, "B": B, "C": C, "D": D, "states": m["states"], "inputs": m["inputs"],
            "outputs": m["outputs"], "x0": x0, "name": m.get("name", path.stem),
            "description": m.get("description", ""), "source": m.get("source", ""), "path": str(path)}



# ---------------------------------------------------------------- scenario hook
from ..schema import Field  # noqa: E402

SCHEMA = {
    "type": Field("str", doc="'linear'"),
    "aircraft": Field("str", doc="linear-model aircraft file, relative to the scenario, or a shipped "
                                 "aircraft name such as 'thesis_lateral'"),
    "x0": Field("floats", [], doc="initial state, one value per state (default zeros)"),
    "positive_B": Field("bool", False, doc="replace B and D by their elementwise absolute values "
                                           "(thesis 3.3.6 sets every element of B positive)"),
    "B_scale": Field("any", 1.0, doc="multiply B elementwise (after positive_B): a number, one number per "
                                     "input, or an n x m matrix; derivative outputs (pdot...) follow"),
}


def from_config(cfg, dt, ctx):
    """Build a :class:`LinearPlant` from a validated ``[plant]`` table."""
    path = ctx.resolve_aircraft(cfg["aircraft"], "plant.aircraft")
    model = load_linear_model(path)
    x0 = cfg["x0"] or None
    if x0 is not None and len(x0) != len(model["states"]):
        raise ScenarioError(ctx.file, "plant.x0", f"{len(model['states'])} values for {model['states']}", x0)
    B, D = model["B"], model["D"]
    if cfg["positive_B"]:
        B, D = np.abs(B), np.abs(D)
    if cfg["B_scale"] != 1.0:
        try:
            B, D = scale_input_matrices(model["A"], B, model["C"], D, cfg["B_scale"], model["states"],
                                        model["outputs"])
        except (TypeError, ValueError) as exc:
            raise ScenarioError(ctx.file, "plant.B_scale", f"a number, {B.shape[1]} numbers or a {B.shape[0]} x "
                                f"{B.shape[1]} matrix ({exc})", cfg["B_scale"]) from None
    try:
        plant = LinearPlant(model["A"], B, model["C"], D, dt, model["states"], model["inputs"],
                            model["outputs"], x0=x0 if x0 is not None else model["x0"], name=model["name"])
    except ValueError as exc:
        key, file = ("plant.B_scale", ctx.file) if cfg["B_scale"] != 1.0 else ("model", path)
        raise ScenarioError(file, key, f"a model the testbed can step ({exc})",
                            cfg["B_scale"] if key == "plant.B_scale" else None) from None
    plant.source = model["source"]
    plant.model_file = model["path"]
    return plant
