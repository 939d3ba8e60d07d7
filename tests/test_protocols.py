"""The protocols are the real contract: every shipped plant and controller obeys them, and the checks can fail.

Oracles: for the shipped entries, the registries themselves (every key must be
covered by a shipped scenario that builds it) and the members the protocol
lists; for the checks, hand-made objects each missing or spoiling one known
member, whose name the error must carry.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from flightmfsmc import scenario as scn
from flightmfsmc.controllers import CONTROLLERS
from flightmfsmc.plants import PLANTS
from flightmfsmc.protocols import (CONTROLLER_OPTIONAL, CONTROLLER_REQUIRED, PLANT_OPTIONAL, PLANT_REQUIRED,
                                   CommandFilter, ConformanceError, Controller, Plant, Reference, check_controller,
                                   check_plant)

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = sorted((ROOT / "scenarios").rglob("*.toml"))


def _types():
    """``{("plant" | "controller", type): [scenario files that use it]}`` over the shipped scenarios."""
    out = {}
    for p in SCENARIOS:
        try:
            cfg, _ = scn.load(p)
        except Exception:            # comparison and sweep files are no scenarios
            continue
        out.setdefault(("plant", cfg["plant"]["type"]), []).append(p)
        out.setdefault(("controller", cfg["controller"]["type"]), []).append(p)
    return out


TYPES = _types()


def _first(kind, name):
    files = TYPES.get((kind, name))
    if not files:
        pytest.fail(f"no shipped scenario uses {kind}.type = {name!r}: the registry entry is never built")
    # prefer a scenario on a linear or example plant (fast to build) for the controllers
    fast = [f for f in files if "jsbsim" not in str(f) and "any" not in f.parts]
    return (fast or files)[0]


@pytest.mark.parametrize("name", sorted(PLANTS))
def test_every_shipped_plant_obeys_the_protocol(name):
    setup = scn.build(*scn.load(_first("plant", name)))
    assert check_plant(setup.plant) is setup.plant
    assert isinstance(setup.plant, Plant)


@pytest.mark.parametrize("name", sorted(CONTROLLERS))
def test_every_shipped_controller_obeys_the_protocol(name):
    setup = scn.build(*scn.load(_first("controller", name)))
    assert check_controller(setup.controller) is setup.controller
    assert isinstance(setup.controller, Controller)


@pytest.mark.parametrize("rel", ["robustness/thesis_roll_turbulence_moderate.toml",
                                 "robustness/thesis_roll_plant_change.toml",
                                 "robustness/thesis_roll_actuator_faults.toml"])
def test_wrapped_and_instrumented_plants_obey_it(rel):
    # turbulence wraps the linear plant; faults and sensors set its instrumentation
    setup = scn.build(*scn.load(ROOT / "scenarios" / rel))
    check_plant(setup.plant)
    check_controller(setup.controller)


def test_every_reference_and_filter_obeys_its_protocol():
    setup = scn.build(*scn.load(ROOT / "scenarios/thesis/3_3_4_yaw.toml"))
    for ch in setup.channels:
        assert isinstance(ch.reference, Reference)
        assert isinstance(ch.reference.filter, CommandFilter)
        assert ch.reference.filter.order in (0, 1, 2)


def test_the_required_members_are_those_the_protocol_classes_declare():
    # two declarations of one contract (the Protocol class for type checkers, the table for the checks):
    # oracle is the class's own annotations and methods
    for proto, members in ((Plant, PLANT_REQUIRED), (Controller, CONTROLLER_REQUIRED)):
        declared = set(proto.__annotations__) | {k for k, v in vars(proto).items()
                                                 if callable(v) and not k.startswith("_")}
        assert declared == {m.name for m in members}, proto.__name__
    names = [m.name for m in PLANT_REQUIRED + PLANT_OPTIONAL + CONTROLLER_REQUIRED + CONTROLLER_OPTIONAL]
    assert all(isinstance(n, str) and n for n in names)


# ---------------------------------------------------------------------------------------------------------------
# the checks fail, naming the member

class GoodPlant:
    dt = 0.01
    input_names = ("u_nd",)
    output_names = ("y_nd",)
    state_names = ("y_nd",)
    A, B, C, D = [[-1.0]], [[1.0]], [[1.0]], [[0.0]]
    gains_time_varying = False

    def reset(self, seed=None):
        return [0.0]

    def step(self, d):
        return [0.0]

    def input_gain(self, output, input, t):
        return 0.0


class GoodController:
    diagnostic_names = ()

    def reset(self, seed=None):
        pass

    def update(self, y, r):
        return [0.0]

    def diagnostics(self):
        return []


DELETE = object()


def _spoil(cls, **changes):
    """An instance of a copy of ``cls`` with members changed (``DELETE``: removed)."""
    attrs = {a: getattr(cls, a) for a in dir(cls) if not a.startswith("__")}
    for k, v in changes.items():
        if v is DELETE:
            del attrs[k]
        else:
            attrs[k] = v
    return type("Spoiled", (), attrs)()


def test_the_good_objects_pass():
    check_plant(GoodPlant())
    check_controller(GoodController())


@pytest.mark.parametrize("member, value, words", [
    ("dt", DELETE, "is missing"), ("dt", 0.0, "finite positive"), ("dt", math.nan, "finite positive"),
    ("dt", True, "finite positive"),
    ("input_names", DELETE, "is missing"), ("input_names", "u_nd", "list or tuple"), ("input_names", (), "at least"),
    ("output_names", ("y", "y"), "distinct"),
    ("reset", DELETE, "is missing"), ("step", lambda self: [0.0], "1 positional argument"),
    ("input_gain", lambda self, o, i: 0.0, "3 positional arguments"), ("step", 3, "must be a method"),
    ("gains_time_varying", 1, "True or False"), ("A", [[1.0, 0.0]], "shape (1, 1)"),
    ("B", np.zeros((1, 2)), "shape (1, 1)"), ("C", "x", "2-D array"), ("set_matrices", lambda self, A: None, "2 pos"),
    ("x0", [0.0, 0.0], "1 values"), ("provenance", {}, "must be a method"), ("instrumentation", 3, "sensors"),
    ("linear_model", None, "must be a method"), ("name", 3, "string"),
])
def test_check_plant_names_the_member_at_fault(member, value, words):
    with pytest.raises(ConformanceError) as err:
        check_plant(_spoil(GoodPlant, **{member: value}))
    assert list(err.value.problems) == [member]
    assert member in str(err.value) and words in err.value.problems[member]


def test_check_plant_wants_an_assignable_instrumentation():
    class Slotted:
        __slots__ = ()
        dt, input_names, output_names = GoodPlant.dt, GoodPlant.input_names, GoodPlant.output_names
        reset, step, input_gain = GoodPlant.reset, GoodPlant.step, GoodPlant.input_gain

    with pytest.raises(ConformanceError) as err:
        check_plant(Slotted())
    assert list(err.value.problems) == ["instrumentation"]


def test_matrices_without_state_names_are_refused():
    obj = _spoil(GoodPlant, state_names=DELETE)
    with pytest.raises(ConformanceError) as err:
        check_plant(obj)
    assert set(err.value.problems) == {"A", "B", "C", "D"}


@pytest.mark.parametrize("member, value, words", [
    ("diagnostic_names", DELETE, "is missing"), ("diagnostic_names", [1], "strings"),
    ("update", lambda self, y: [0.0], "2 positional"), ("diagnostics", DELETE, "is missing"),
    ("reset", lambda self: None, "1 positional"), ("dt", -1.0, "positive"), ("channel_names", "p", "list or tuple"),
    ("zero_tuning_record", [], "dict or None"),
])
def test_check_controller_names_the_member_at_fault(member, value, words):
    with pytest.raises(ConformanceError) as err:
        check_controller(_spoil(GoodController, **{member: value}))
    assert list(err.value.problems) == [member]
    assert words in err.value.problems[member]


def test_every_problem_is_reported_at_once():
    with pytest.raises(ConformanceError) as err:
        check_controller(object())
    assert set(err.value.problems) == {m.name for m in CONTROLLER_REQUIRED}


def test_the_kept_signature_answers_are_those_inspect_gives():
    """``_accepts`` keeps its answer per function: for each callable the answer, asked twice, is what
    ``inspect.signature(...).bind`` says (the oracle, asked here directly), and a method of the same name on
    another class, or the same function bound and unbound, is not confused with it.  Catches a key that
    ignores the function (two ``step`` methods of different arity), or drops whether it is bound."""
    import inspect

    from flightmfsmc.protocols import _accepts

    class One:
        def step(self, d):
            return d

    class Two:
        def step(self, d, e):
            return d

    def oracle(fn, n):
        try:
            inspect.signature(fn).bind(*([None] * n))
        except TypeError:
            return False
        return True

    cases = [(One().step, 1), (Two().step, 1), (One().step, 2), (Two().step, 2), (One.step, 1), (One.step, 2),
             (lambda d: d, 1), (lambda: 0, 1)]
    for _ in range(2):
        for fn, n in cases:
            assert _accepts(fn, n) is oracle(fn, n), (fn, n)
    with pytest.raises(ConformanceError, match="1 positional argument"):
        check_plant(_spoil(GoodPlant, step=lambda self: [0.0]))


def test_a_kept_signature_answer_does_not_keep_its_function_alive():
    """The answers are held weakly: a lambda put on a plant instance, whose closure holds a large object (a
    JSBSim instance, say), is collected with it once nothing else holds it (oracle: a weak reference to the
    held object, dead after ``gc.collect``).  Catches a memo that holds its functions."""
    import gc
    import weakref

    from flightmfsmc.protocols import _accepts

    class Big:
        pass

    big = Big()
    alive = weakref.ref(big)
    plant = GoodPlant()
    plant.step = lambda d, held=big: [0.0]
    assert _accepts(plant.step, 1) is True and _accepts(plant.step, 1) is True
    check_plant(plant)
    del plant, big
    gc.collect()
    assert alive() is None
