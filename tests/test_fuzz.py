"""Fuzz: generated inputs end in exit 0, 2 or 3 -- never a Python exception out of the command line.

Three generators, run through ``flightmfsmc.cli.main`` in-process (so an exception that escapes it
fails the example with its traceback):

- overrides of every key of the shipped scenarios on linear and example plants (the resolved keys,
  list entries by index, and unknown keys), with numbers of every size and sign, nan and inf, wrong
  types, strings with odd characters, lists of any length, inline tables and raw unparsable text;
- linear-model aircraft files: names, shapes and entries (finite, huge, tiny, nan, inf), sometimes
  with bytes that are not UTF-8;
- sweep files: keys, distributions, bounds, grids and sizes.

The oracle is the contract itself: exit code in {0, 2, 3}; a 2 comes with a ``flightmfsmc: error:``
line. Runs are capped at MAX_RUN_STEPS plant steps so that the suite stays short (a longer run of the
same input only takes longer). ``--hypothesis-profile long`` runs ten times as many examples.
JSBSim scenarios are left out (a trim per example); their keys are fuzzed on the linear scenarios,
where they are unknown keys.
"""
import contextlib
import io
import json
import math
import tempfile
from pathlib import Path

import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import event, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from conftest import SCENARIOS  # noqa: E402
from flightmfsmc import scenario as scn  # noqa: E402
from flightmfsmc.cli import main  # noqa: E402
from flightmfsmc.errors import ScenarioError  # noqa: E402


MAX_RUN_STEPS = 400
OK_CODES = {0, 2, 3}

FUZZED = [SCENARIOS / p for p in (
    "thesis/3_3_4_roll.toml", "thesis/3_3_4_yaw.toml", "thesis/3_3_1_b1.toml", "thesis/3_3_2.toml",
    "thesis/3_3_5_const_bl.toml", "thesis/3_3_6_roll_online_B.toml", "thesis/ablation/3_3_4_roll_zero_tuning.toml",
    "baselines/3_3_4_roll_indi.toml", "baselines/3_3_4_roll_lqr.toml", "baselines/3_3_4_roll_pid.toml",
    "baselines/3_3_4_roll_smc.toml", "robustness/thesis_roll_plant_change.toml",
    "robustness/thesis_roll_sensor_chain.toml", "robustness/thesis_roll_actuator_faults.toml",
    "robustness/thesis_roll_turbulence_moderate.toml")]


def _paths(node, prefix=""):
    """Every key path of a resolved scenario: tables by key, lists by index."""
    if isinstance(node, dict):
        out = [prefix[:-1]] if prefix else []
        for k, v in node.items():
            out += _paths(v, f"{prefix}{k}.")
        return out
    if isinstance(node, list):
        out = [prefix[:-1]]
        for i, v in enumerate(node):
            out += _paths(v, f"{prefix}{i}.")
        return out
    return [prefix[:-1]]


def _value_at(node, path):
    for part in path.split("."):
        node = node[int(part)] if isinstance(node, list) else node[part]
    return node


KEYS, CURRENT = {}, {}
for _p in FUZZED:
    _cfg, _ = scn.load(_p)
    KEYS[_p] = sorted(set(_paths(_cfg)) - {""}) + ["run.no_such_key", "plant.altitude_m", "channels.x.y",
                                                     "controller.aileron.nope", "faults.0.t_s", "sensors.p_radps.noise"]
    for _k in KEYS[_p]:
        try:
            CURRENT[(_p, _k)] = _value_at(_cfg, _k)
        except (KeyError, IndexError, TypeError, ValueError):
            pass


def _toml(v):
    """``v`` as a TOML value (the text after ``key=`` of an override)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list):
        return "[" + ", ".join(_toml(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(k)} = {_toml(x)}" for k, x in v.items()) + "}"
    raise TypeError(v)


SPECIAL = st.sampled_from([math.nan, math.inf, -math.inf, 0.0, -0.0, 1e308, -1e308, 5e-324, 1e-300, 1e300, 1e-12,
                           -1.0, 1.0, 2.0, 1e9, 0.5, 10.0])
NUMBERS = st.one_of(SPECIAL, st.floats(), st.integers(min_value=-2 ** 70, max_value=2 ** 70),
                    st.integers(min_value=-3, max_value=20))
TEXT = st.text(alphabet=st.characters(blacklist_categories=("Cs",)), max_size=12)
NAMES = st.sampled_from(["p_radps", "r_radps", "da_rad", "dr_rad", "beta_rad", "pdot_radps2", "step", "sine",
                         "first_order", "none", "actuator1", "command2", "turn", "sideslip", "linear", "mfsmc_mimo",
                         "indi", "x", ""])
SCALARS = st.one_of(NUMBERS, st.booleans(), TEXT, NAMES)
VALUES = st.recursive(SCALARS, lambda inner: st.one_of(st.lists(inner, max_size=5),
                                                       st.dictionaries(st.sampled_from(["type", "amplitude", "x",
                                                                                        "t_s", "input"]), inner,
                                                                       max_size=3)),
                      max_leaves=10)


def _main(*argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main([str(a) for a in argv])
    return code, err.getvalue()


def _check(code, err):
    event(f"exit {code}")            # --hypothesis-show-statistics: how deep the examples reach
    assert code in OK_CODES, (code, err)
    assert "Traceback" not in err
    if code == 2:
        assert "flightmfsmc: error:" in err, err


def _capped(scenario, overrides):
    """The overrides plus a shorter run when the fuzzed input asks for more than MAX_RUN_STEPS steps."""
    try:
        cfg, _ = scn.load(scenario, overrides)
    except ScenarioError:
        return overrides             # the command line will say why; no run
    run = cfg["run"]
    n = run["t_final_s"] / run["dt_s"]
    if n > MAX_RUN_STEPS:
        t = MAX_RUN_STEPS * run["dt_s"]
        return overrides + [f"run.t_final_s={t!r}", f"run.transient_s={min(run['transient_s'], t / 2)!r}"]
    return overrides


STRINGS = st.sampled_from(["step", "pulse", "doublet", "ramp", "sine", "chirp", "first_order", "second_order",
                           "none", "unity", "printed", "actuator1", "actuator2", "command1", "command2", "varying",
                           "constant", "sat", "sign", "reversed", "zero", "negate", "bounded", "turn", "sideslip",
                           "linear", "example_3_3_1", "aircraft", "thesis_lateral", "mfsmc_siso", "mfsmc_mimo",
                           "indi", "lqr", "pid", "smc", "csv", "parquet", "filtered", "exact", "moderate", "light",
                           "severe", "stuck", "floating", "A_step", "B_step", "delay", "p_radps", "r_radps",
                           "da_rad", "dr_rad", "beta_rad", "phi_rad", "pdot_radps2", "rdot_radps2", "x"])


def _like(v):
    """Values of the type the key holds now: numbers of every size and sign for a number, the same list
    lengths (and one more or less) for a list, plausible words for a string."""
    if isinstance(v, bool):
        return st.booleans()
    if isinstance(v, int):
        return st.one_of(st.integers(-3, 20), st.integers(-2 ** 40, 2 ** 40), st.sampled_from([0, 1, 2, 10 ** 9]))
    if isinstance(v, float):
        return st.one_of(SPECIAL, st.floats(), st.floats(min_value=-1e3, max_value=1e3),
                         st.floats(min_value=min(v * 0.1, v * 10) - 1, max_value=max(v * 0.1, v * 10) + 1)
                         if math.isfinite(v) and abs(v) < 1e300 else SPECIAL)
    if isinstance(v, str):
        return st.one_of(STRINGS, TEXT)
    if isinstance(v, list):
        n = len(v)
        inner = _like(v[0]) if v and not isinstance(v[0], dict) else st.one_of(NUMBERS, STRINGS)
        return st.lists(inner, min_size=max(0, n - 1), max_size=n + 1)
    return VALUES


@given(data=st.data())
def test_fuzzed_overrides_of_every_key(data):
    scenario = data.draw(st.sampled_from(FUZZED), label="scenario")
    n = data.draw(st.sampled_from([1, 1, 1, 2, 3]), label="n overrides")
    overrides = []
    for _ in range(n):
        key = data.draw(st.sampled_from(KEYS[scenario]), label="key")
        how = data.draw(st.integers(0, 9), label="how")
        if how == 0:
            text = data.draw(st.text(max_size=25), label="raw text")      # anything, parsed or taken as text
        elif how <= 3 or (scenario, key) not in CURRENT:
            text = _toml(data.draw(VALUES, label="value"))               # any type
        else:
            text = _toml(data.draw(_like(CURRENT[(scenario, key)]), label="value of its type"))
        overrides.append(f"{key}={text}")
    with tempfile.TemporaryDirectory() as d:
        argv = ["run", scenario, "--no-figures", "--out", Path(d) / "o"]
        for o in _capped(scenario, overrides):
            argv += ["--set", o]
        _check(*_main(*argv))


MATRIX_ENTRY = st.one_of(st.floats(min_value=-100, max_value=100), st.floats(min_value=-100, max_value=100),
                         st.floats(min_value=-100, max_value=100), st.floats(min_value=-100, max_value=100),
                         st.floats(min_value=-100, max_value=100), st.floats(min_value=-100, max_value=100),
                         SPECIAL, st.floats(), TEXT, st.booleans())


@st.composite
def _linear_model(draw):
    n = draw(st.sampled_from([4, 4, 4, 0, 1, 2, 3, 5]))
    m = draw(st.sampled_from([2, 2, 2, 0, 1, 3]))
    standard = ["beta_rad", "p_radps", "r_radps", "phi_rad"][:n] + [f"x{i}_nd" for i in range(max(0, n - 4))]
    states = standard if draw(st.integers(0, 3)) else draw(st.lists(st.one_of(NAMES, TEXT), min_size=n, max_size=n))
    inputs = draw(st.one_of(st.just(["da_rad", "dr_rad", "dx_rad"][:m]), st.lists(NAMES, min_size=m, max_size=m)))
    outputs = draw(st.one_of(st.just(list(states) + ["pdot_radps2", "rdot_radps2"]),
                             st.just(["p_radps", "r_radps", "pdot_radps2", "rdot_radps2"]),
                             st.lists(NAMES, max_size=6)))
    dn = draw(st.sampled_from([0, 0, 0, 0, -1, 1]))

    entry = MATRIX_ENTRY if draw(st.integers(0, 9)) < 3 else st.floats(min_value=-60, max_value=60)

    def mat(rows, cols):
        return draw(st.lists(st.lists(entry, min_size=max(cols, 0), max_size=max(cols, 0)),
                             min_size=max(rows, 0), max_size=max(rows, 0)))

    model = {"states": states, "inputs": inputs, "outputs": outputs, "A": mat(n + dn, n), "B": mat(n, m)}
    if draw(st.integers(0, 4)) == 0:            # C and D given (random: mostly disagreeing with the names)
        model["C"] = mat(len(outputs), n)
    if draw(st.integers(0, 4)) == 0:
        model["D"] = mat(len(outputs), m)
    if draw(st.integers(0, 4)) == 0:
        model["x0"] = draw(st.lists(entry, min_size=max(0, n - 1), max_size=n + 1))
    text = "[model]\n" + "".join(f"{k} = {_toml(v)}\n" for k, v in model.items())
    raw = text.encode("utf-8")
    if draw(st.integers(0, 9)) == 0:
        raw = b"# \xe9\xff\n" + raw                                 # not UTF-8
    return raw


@given(model=_linear_model(), sets=st.lists(st.sampled_from(["plant.x0=[0.1, 0.0, 0.0, 0.0]", "plant.B_scale=2.0",
                                                              "plant.positive_B=true"]), max_size=2))
def test_fuzzed_linear_aircraft_files(model, sets):
    with tempfile.TemporaryDirectory() as d:
        f = Path(d) / "aircraft.toml"
        f.write_bytes(model)
        argv = ["run", SCENARIOS / "thesis/3_3_4_roll.toml", "--no-figures", "--out", Path(d) / "o",
                "--set", f'plant.aircraft="{f}"', "--set", "run.t_final_s=0.2", "--set", "run.transient_s=0.1"]
        for s in sets:
            argv += ["--set", s]
        _check(*_main(*argv))


SWEEP_KEYS = st.sampled_from(["plant.B_scale", "controller.aileron.eta", "controller.aileron.lambda",
                              "controller.rudder.b_upp0", "actuator.tau_s", "run.dt_s", "run.seed",
                              "channels.aileron.command.signals.0.amplitude", "controller.aileron.memory",
                              "no.such.key", "controller", "run"])


@st.composite
def _sweep(draw):
    params = []
    for _ in range(draw(st.integers(0, 3))):
        p = {"key": draw(SWEEP_KEYS)}
        kind = draw(st.sampled_from(["values", "grid", "uniform", "loguniform", "normal", "junk"]))
        if kind in ("values", "grid"):
            p[kind] = draw(st.lists(st.one_of(NUMBERS, NAMES), max_size=4))
        elif kind == "junk":
            p[draw(st.sampled_from(["dist", "low", "shape", "scale", "x"]))] = draw(VALUES)
        else:
            p["dist"] = kind
            for k in (("mean", "sd") if kind == "normal" else ("low", "high")):
                if draw(st.integers(0, 5)):
                    p[k] = draw(NUMBERS)
            if draw(st.booleans()):
                p["shape"] = draw(st.one_of(st.just([4, 2]), st.lists(st.integers(-1, 5), max_size=3)))
            if draw(st.booleans()):
                p["scale"] = draw(st.booleans())
        params.append(p)
    sweep = {"title": draw(TEXT), "seed": draw(st.one_of(st.integers(0, 10), NUMBERS)),
             # a count between 4 and the refused 1e7 would only make the example long, not different
             "runs": draw(st.one_of(st.integers(1, 3), st.integers(-2, 0), st.integers(10 ** 7 + 1, 2 ** 70),
                                    SPECIAL, st.booleans(), TEXT)),
             "engine": draw(st.sampled_from(["auto", "single", "batched", "nope"])),
             "batch_size": draw(st.one_of(st.integers(1, 4), NUMBERS)),
             "history_samples": draw(st.integers(0, 5)), "worst": draw(st.integers(0, 3)),
             "keep_histories": draw(st.one_of(st.just([]), st.lists(st.integers(-1, 4), max_size=2), VALUES)),
             "set": ["run.t_final_s=0.2", "run.transient_s=0.1"]}
    return sweep, params


@settings(max_examples=max(1, settings().max_examples // 5))
@given(spec=_sweep())
def test_fuzzed_sweep_files(spec):
    sweep, params = spec
    with tempfile.TemporaryDirectory() as d:
        f = Path(d) / "sweep.toml"
        body = "[sweep]\n" + f'base = "{(SCENARIOS / "thesis/3_3_4_roll.toml").as_posix()}"\n'
        body += "".join(f"{k} = {_toml(v)}\n" for k, v in sweep.items())
        for p in params:
            body += "\n[[sweep.params]]\n" + "".join(f"{json.dumps(k)} = {_toml(v)}\n" for k, v in p.items())
        f.write_text(body)
        _check(*_main("sweep", f, "--backend", "local", "--out", Path(d) / "o", "--no-figures"))


def test_the_fuzzed_keys_cover_the_scenarios():
    """The generator reaches the keys a user can set: run, plant, actuator, channels, controller, faults,
    sensors and turbulence tables all appear among the fuzzed paths."""
    tops = {k.split(".", 1)[0] for keys in KEYS.values() for k in keys}
    assert {"run", "plant", "actuator", "channels", "controller", "faults", "sensors", "turbulence"} <= tops
    assert sum(len(v) for v in KEYS.values()) > 500
