"""The small protocols that carry the architecture, and the checks that an object obeys them.

Owns the typing contracts every plant, controller, command filter and command
reference obeys, so that the simulation loop can drive any of them, and
:func:`check_plant` / :func:`check_controller`, which say by name which member
an object lacks or has of the wrong kind.  It must hold no behaviour of the
testbed: implementations live in :mod:`flightmfsmc.plants`,
:mod:`flightmfsmc.controllers` and :mod:`flightmfsmc.commands`.

The members below are those :mod:`~flightmfsmc.simulation`,
:mod:`~flightmfsmc.runner` and :mod:`~flightmfsmc.scenario` (and the modules
they build through: faults, sensors, turbulence, coordination, metrics, the
model-based controllers) really use.  The *required* ones are declared on the
protocol classes; the *optional* ones are listed in :data:`PLANT_OPTIONAL` and
:data:`CONTROLLER_OPTIONAL` with what is read when they are present and what
happens without them.

A plant is clocked at the plant step ``dt``.  ``reset(seed)`` recreates all of
its state and returns the outputs at ``t = 0``; ``step(d)`` holds the input
vector ``d`` (one float per name in ``input_names``) over one step and returns
the outputs at the end of it (one float per name in ``output_names``).
Derivative outputs (``pdot_radps2``) are evaluated with the input that was
held over the step just taken.  ``input_gain(output, input, t)`` is the true
partial derivative of an output with respect to an input, logged as the
channel's ``b_true`` (``nan`` when the plant cannot say).

A controller is clocked at its own step.  ``update(y, r)`` takes the
measurement vector ``y`` (plant outputs followed by applied actuator
positions, named by ``measurement_names`` given at construction) and the
references ``r`` (one ``(y_d, ydot_d, yddot_d)`` triple per channel) and
returns the command vector ``u`` (one float per channel).  ``diagnostics()``
returns the floats named by ``diagnostic_names`` for the step just computed.
Both must return a new list at every call: the simulation loop keeps them in
its log without copying.
"""
from __future__ import annotations

import inspect
import math
import weakref
from dataclasses import dataclass
from numbers import Real
from typing import Protocol, Sequence, runtime_checkable

__all__ = ["Plant", "Controller", "CommandFilter", "Reference", "Member", "PLANT_REQUIRED", "PLANT_OPTIONAL",
           "CONTROLLER_REQUIRED", "CONTROLLER_OPTIONAL", "ConformanceError", "check_plant", "check_controller"]


@runtime_checkable
class Plant(Protocol):
    """What the simulation loop needs of every plant (the optional members are in :data:`PLANT_OPTIONAL`)."""

    dt: float
    input_names: Sequence[str]
    output_names: Sequence[str]

    def reset(self, seed: int | None = None) -> list[float]:
        """Recreate the state (``seed`` for any random part); the outputs at ``t = 0``."""
        ...

    def step(self, d: Sequence[float]) -> list[float]:
        """Hold the inputs ``d`` over one step; the outputs at its end."""
        ...

    def input_gain(self, output: str, input: str, t: float) -> float:
        """True partial derivative of ``output`` with respect to ``input`` at time ``t``."""
        ...


@runtime_checkable
class Controller(Protocol):
    """What the simulation loop needs of every controller (optional members: :data:`CONTROLLER_OPTIONAL`)."""

    diagnostic_names: Sequence[str]

    def reset(self, seed: int | None = None) -> None:
        """Recreate the state (``seed`` for any random part)."""
        ...

    def update(self, y: Sequence[float], r: Sequence[tuple[float, float, float]]) -> list[float]:
        """The commands (one per channel) for measurements ``y`` and references ``r``."""
        ...

    def diagnostics(self) -> list[float]:
        """The values named by ``diagnostic_names`` for the step just computed."""
        ...


@runtime_checkable
class CommandFilter(Protocol):
    """A handling-quality command filter, as :class:`flightmfsmc.commands.Reference` drives it.

    ``order`` 0 passes the signal through (its own derivatives are the
    desired ones) and needs nothing else; a filter of order 1 or 2 also has
    ``reset(u0)`` (steady state for the constant input ``u0``) and
    ``run(u, udot)`` (the ``(y, ydot, yddot)`` triples over the input
    sequences, advancing the state by their length).
    """

    order: int
    dt: float


@runtime_checkable
class Reference(Protocol):
    """The desired trajectory of one channel (:attr:`flightmfsmc.simulation.Channel.reference`)."""

    def trajectory(self, n: int, dt: float) -> list[tuple[float, float, float]]:
        """``[(y_d, ydot_d, yddot_d)]`` at ``t = 0, dt, ..., (n-1) dt`` (a new list each call)."""
        ...


@dataclass(frozen=True)
class Member:
    """One member of a protocol, as :func:`check_plant` and :func:`check_controller` check it.

    Attributes
    ----------
    name : str
    kind : {"step", "names", "nonempty names", "bool", "str", "matrix", "vector", "method", "instrumentation",
            "dict or None", "any"}
        What the value must be: ``"step"`` a finite positive number; ``"names"`` a list or tuple of distinct
        strings (``"nonempty names"``: at least one); ``"matrix"`` / ``"vector"`` a 2-D / 1-D array of numbers;
        ``"method"`` a callable that accepts ``nargs`` positional arguments; ``"instrumentation"`` ``None`` or an
        object with ``sensors`` and ``faults``; ``"any"`` anything.
    doc : str
        What it is and who reads it.
    nargs : int
        For a method: the positional arguments it is called with.
    """

    name: str
    kind: str
    doc: str
    nargs: int = 0


PLANT_REQUIRED = (
    Member("dt", "step", "plant step (s); the simulation loop's clock"),
    Member("input_names", "nonempty names", "the inputs, one actuator each, in the order of step's vector"),
    Member("output_names", "nonempty names", "the outputs, in the order of reset's and step's lists"),
    Member("reset", "method", "reset(seed) -> outputs at t = 0", 1),
    Member("step", "method", "step(d) -> outputs after holding d over one step", 1),
    Member("input_gain", "method", "input_gain(output, input, t) -> true d output / d input (the logged b_true)",
           3),
)

PLANT_OPTIONAL = (
    Member("name", "str", "label in meta.json and messages (default: the class name)"),
    Member("gains_time_varying", "bool", "False when input_gain does not depend on t: the loop then reads it "
                                         "once (default True: at every controller step)"),
    Member("instrumentation", "instrumentation", "set by flightmfsmc.scenario.build when the scenario has sensors "
                                                 "or faults, read by the loop; a plant without the attribute must "
                                                 "accept it being set (an instance __dict__)"),
    Member("provenance", "method", "provenance() -> JSON-able dict of what the plant was built from, stored in "
                                   "meta.json (default: null)"),
    Member("input_travel", "method", "input_travel() -> {input: travel from the trim point}, read by "
                                     "actuator.limit_from_plant (default: no cap)"),
    Member("linear_model", "method", "linear_model() -> dict with A, B, C, D, states, inputs, outputs: the "
                                     "model the model-based controllers design on (lqr, smc, pid, indi)"),
    Member("state_names", "names", "the states of A (linear plants; faults on A or B, coordination, turbulence, "
                                   "the model-based controllers and hq read them)"),
    Member("A", "matrix", "continuous state matrix, n x n with n = len(state_names)"),
    Member("B", "matrix", "continuous input matrix, n x len(input_names)"),
    Member("C", "matrix", "output matrix, len(output_names) x n"),
    Member("D", "matrix", "feedthrough matrix, len(output_names) x len(input_names)"),
    Member("x0", "vector", "initial state, n values (turbulence wraps it)"),
    Member("set_matrices", "method", "set_matrices(A, B): the A/B-step faults change the plant through it", 2),
    Member("compiled_form", "method", "compiled_form() -> the system of flightmfsmc.kernels.examples the compiled "
                                      "loop steps in place of step (kind, substeps, par, x, gain_of, varying), or "
                                      "None: step is then called back through Python", 0),
)

CONTROLLER_REQUIRED = (
    Member("diagnostic_names", "names", "names of the values diagnostics() returns (log columns; may be empty)"),
    Member("reset", "method", "reset(seed): recreate the state", 1),
    Member("update", "method", "update(y, r) -> commands, one per channel", 2),
    Member("diagnostics", "method", "diagnostics() -> values named by diagnostic_names", 0),
)

CONTROLLER_OPTIONAL = (
    Member("dt", "step", "controller step (s), controller_every plant steps"),
    Member("channel_names", "names", "the channels, in the order of update's commands"),
    Member("zero_tuning_record", "dict or None", "what zero tuning identified, read into summary.json"),
    Member("zt", "any", "the zero-tuning procedure, or None; when present summary.json has a zero_tuning entry"),
)


class ConformanceError(TypeError):
    """An object does not obey a protocol; ``problems`` maps each member at fault to what is wrong with it."""

    def __init__(self, what, problems):
        self.problems = dict(problems)
        super().__init__(f"{what} does not obey the protocol: "
                         + "; ".join(f"{k} {v}" for k, v in self.problems.items()))


_ACCEPTS = weakref.WeakKeyDictionary()     # function -> {(bound, nargs): answer}, gone with the function


def _accepts(fn, nargs):
    """Whether ``fn`` can be called with ``nargs`` positional arguments (``None`` when it cannot be told).

    Kept per function (a bound method's function, and whether it is bound): ``inspect.signature`` costs
    tens of microseconds, and every build checks the same few methods of its plant and controller.  The
    answers are held weakly, so a function (a lambda on an instance, with what its closure holds) is not
    kept alive by them; a callable that cannot be held weakly is told every time."""
    func = getattr(fn, "__func__", None)
    bound = func is not None and getattr(fn, "__self__", None) is not None
    target = func if bound else fn
    try:
        answers = _ACCEPTS.get(target)
        if answers is None:
            answers = _ACCEPTS[target] = {}
    except TypeError:                   # not weakly referable, or not hashable
        return _told_accepts(fn, nargs)
    key = (bound, nargs)
    if key not in answers:
        answers[key] = _told_accepts(fn, nargs)
    return answers[key]


def _told_accepts(fn, nargs):
    try:
        sig = inspect.signature(fn)
    except (TypeError, ValueError):     # builtins without a signature: give them the benefit of the doubt
        return None
    try:
        sig.bind(*([None] * nargs))
    except TypeError:
        return False
    return True


def _is_number(v):
    return isinstance(v, Real) and not isinstance(v, bool)


def _shape(v):
    """Shape of a nested list/tuple/array of numbers, or ``None`` when it is not one."""
    shape = getattr(v, "shape", None)
    if shape is not None:
        return tuple(shape)
    if _is_number(v):
        return ()
    if isinstance(v, (list, tuple)):
        inner = [_shape(e) for e in v]
        if any(s is None for s in inner) or len(set(inner)) > 1:
            return None
        return (len(v),) + (inner[0] if inner else ())
    return None


def _problem(obj, member):
    """What is wrong with ``member`` of ``obj`` (present), or ``None``."""
    v = getattr(obj, member.name)
    kind = member.kind
    if kind == "step":
        if not (_is_number(v) and math.isfinite(v) and v > 0):
            return f"must be a finite positive number (s), got {v!r}"
    elif kind in ("names", "nonempty names"):
        if not (isinstance(v, (list, tuple)) and all(isinstance(n, str) for n in v)):
            return f"must be a list or tuple of strings, got {type(v).__name__} {v!r}"[:200]
        if kind == "nonempty names" and not v:
            return "must name at least one signal"
        if len(set(v)) != len(v):
            return f"must hold distinct names, got {list(v)}"
    elif kind == "bool":
        if not isinstance(v, bool):
            return f"must be True or False, got {v!r}"
    elif kind == "str":
        if not isinstance(v, str):
            return f"must be a string, got {type(v).__name__}"
    elif kind in ("matrix", "vector"):
        s = _shape(v)
        if s is None or len(s) != (2 if kind == "matrix" else 1):
            return f"must be a {'2-D' if kind == 'matrix' else '1-D'} array of numbers, got {type(v).__name__}"
    elif kind == "method":
        if not callable(v):
            return f"must be a method, got {type(v).__name__}"
        if _accepts(v, member.nargs) is False:
            return f"must accept {member.nargs} positional argument{'s' if member.nargs != 1 else ''} ({member.doc})"
    elif kind == "instrumentation":
        if v is not None and not (hasattr(v, "sensors") and hasattr(v, "faults")):
            return f"must be None or have sensors and faults, got {type(v).__name__}"
    elif kind == "dict or None":
        if v is not None and not isinstance(v, dict):
            return f"must be a dict or None, got {type(v).__name__}"
    return None


def _check(obj, what, required, optional):
    problems = {}
    for m in required:
        if not hasattr(obj, m.name):
            problems[m.name] = f"is missing ({m.doc})"
        else:
            p = _problem(obj, m)
            if p:
                problems[m.name] = p
    for m in optional:
        if hasattr(obj, m.name):
            p = _problem(obj, m)
            if p:
                problems[m.name] = p
    return problems


def check_plant(obj):
    """Check that ``obj`` obeys the :class:`Plant` protocol.

    Reads the members only (no method is called): each required member of
    :data:`PLANT_REQUIRED` must be present and of its kind, each member of
    :data:`PLANT_OPTIONAL` of its kind where present, and the matrices
    present must have the shapes the names give.

    Parameters
    ----------
    obj : object

    Returns
    -------
    object
        ``obj``.

    Raises
    ------
    ConformanceError
        Naming every member at fault and what it must be.
    """
    problems = _check(obj, f"plant {type(obj).__name__}", PLANT_REQUIRED, PLANT_OPTIONAL)
    if not hasattr(obj, "instrumentation") and not hasattr(obj, "__dict__"):
        problems["instrumentation"] = "cannot be set (no instance __dict__ and no such attribute)"
    n = len(obj.state_names) if "state_names" not in problems and hasattr(obj, "state_names") else None
    m = len(obj.input_names) if "input_names" not in problems and hasattr(obj, "input_names") else None
    q = len(obj.output_names) if "output_names" not in problems and hasattr(obj, "output_names") else None
    for name, rows, cols in (("A", n, n), ("B", n, m), ("C", q, n), ("D", q, m)):
        if hasattr(obj, name) and name not in problems:
            if not hasattr(obj, "state_names"):
                problems[name] = "needs state_names (the states its rows and columns stand for)"
                continue
            if rows is None or cols is None:      # names at fault are reported already
                continue
            s = _shape(getattr(obj, name))
            if s != (rows, cols) and not (s is not None and 0 in s and rows * cols == 0):
                problems[name] = f"must have shape ({rows}, {cols}) from the names, got {s}"
    if hasattr(obj, "x0") and "x0" not in problems and n is not None and _shape(obj.x0) != (n,):
        problems["x0"] = f"must hold {n} values (one per state), got shape {_shape(obj.x0)}"
    if problems:
        raise ConformanceError(f"plant {type(obj).__name__}", problems)
    return obj


def check_controller(obj):
    """Check that ``obj`` obeys the :class:`Controller` protocol.

    Reads the members only (no method is called): each member of
    :data:`CONTROLLER_REQUIRED` must be present and of its kind, each member
    of :data:`CONTROLLER_OPTIONAL` of its kind where present.

    Parameters
    ----------
    obj : object

    Returns
    -------
    object
        ``obj``.

    Raises
    ------
    ConformanceError
        Naming every member at fault and what it must be.
    """
    problems = _check(obj, f"controller {type(obj).__name__}", CONTROLLER_REQUIRED, CONTROLLER_OPTIONAL)
    if problems:
        raise ConformanceError(f"controller {type(obj).__name__}", problems)
    return obj
