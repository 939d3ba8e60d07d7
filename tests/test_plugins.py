"""Plants and controllers from outside the package, named ``type = "module:Class"`` in a scenario.

The example plug-ins live in ``tests/extplugins/`` (one file each): a
first-order rate plant ``pdot = -a p + b d`` discretized exactly under a
zero-order hold, and a proportional controller ``u = K (y_d - y)``.  The
oracle of the end-to-end run is the closed form of that loop, written here
independently of the plug-ins' code.
"""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from flightmfsmc import run_scenario
from flightmfsmc.controllers import controller_entry
from flightmfsmc.errors import ScenarioError
from flightmfsmc.plants import plant_entry
from flightmfsmc.protocols import check_controller, check_plant

HERE = Path(__file__).resolve().parent
PLUGINS = HERE / "extplugins"
SCENARIO = PLUGINS / "scenario.toml"


def test_external_plant_and_controller_run_end_to_end_through_the_command_line(tmp_path):
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(PLUGINS), os.environ.get("PYTHONPATH", "")]))
    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "flightmfsmc", "run", str(SCENARIO), "--out", str(out)],
                          env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    log = pd.read_csv(out / "log.csv")
    meta = json.loads((out / "meta.json").read_text())
    summary = json.loads((out / "summary.json").read_text())

    # the closed form: with an ideal actuator the plant holds u_k = K (r - p_k) over step k, so
    # p_{k+1} = Ad p_k + Bd K (r - p_k),  Ad = exp(-a dt),  Bd = b (1 - Ad) / a, p_0 = 0, whence
    # p_k = p_ss (1 - lam^k) with lam = Ad - Bd K and p_ss = Bd K r / (1 - lam) = b K r / (a + b K)
    a, b, K, r, dt = 2.0, 10.0, 3.0, 0.2, 0.01
    Ad = math.exp(-a * dt)
    Bd = b * (1.0 - Ad) / a
    lam = Ad - Bd * K
    p_ss = b * K * r / (a + b * K)
    k = log["k"].to_numpy()
    p_oracle = p_ss * (1.0 - lam ** k)
    assert len(log) == 201 and summary["status"] == "ok"
    # tolerance: the loop and the closed form differ only by float rounding, about 1e-16 relative per step
    # over 200 steps (the CSV log round-trips floats exactly); 1e-12 absolute is 1e-11 of p_ss
    np.testing.assert_allclose(log["p_radps"], p_oracle, rtol=0, atol=1e-12)
    # continuous-time oracle of the same loop, p(t) = p_ss (1 - exp(-(a + b K) t)); the ZOH loop lags it
    # by about half a step of the fast pole (a + b K = 32 1/s, dt = 0.01 s): within 0.2 p_ss everywhere,
    # and equal at the end (2 s = 64 time constants)
    p_cont = p_ss * (1.0 - np.exp(-(a + b * K) * log["t_s"].to_numpy()))
    assert np.max(np.abs(log["p_radps"] - p_cont)) < 0.2 * p_ss
    assert log["p_radps"].iloc[-1] == pytest.approx(p_ss, rel=1e-12)
    # the derivative output is evaluated with the input held over the step just taken
    np.testing.assert_allclose(log["pdot_radps2"].iloc[1:], -a * log["p_radps"].iloc[1:]
                               + b * log["da_rad"].iloc[1:], rtol=0, atol=1e-12)
    np.testing.assert_allclose(log["da_rad_cmd"], K * (r - log["p_radps"]), rtol=0, atol=1e-12)
    assert (log["roll_b_true_radps2_per_rad"] == b).all()
    np.testing.assert_allclose(log["roll_e"], r - log["p_radps"], rtol=0, atol=1e-15)
    # max_error_pct after the 1 s transient: the proportional loop's steady offset (r - p_ss) / r
    assert summary["channels"]["p_radps"]["max_error_pct"] == pytest.approx(100 * (r - p_ss) / r, rel=1e-9)
    assert meta["plant"] == "first_order"
    assert meta["plant_provenance"] == {"model": "pdot = -a p + b da", "a_ps": a, "b_ps2": b}
    assert meta["scenario_resolved"]["plant"]["type"] == "first_order_plant:FirstOrderPlant"


@pytest.fixture
def plugins(monkeypatch):
    monkeypatch.syspath_prepend(str(PLUGINS))


def test_external_entries_obey_the_protocols(plugins):
    from first_order_plant import FirstOrderPlant
    from p_controller import ProportionalController

    check_plant(FirstOrderPlant(2.0, 10.0, 0.01))
    check_controller(ProportionalController(0.01, [1.0], 0.0, [0], ["roll"]))
    e = controller_entry("p_controller:ProportionalController")
    assert e.external and not e.model_based and set(e.channel_schema) == {"gain"} and set(e.schema) == {"bias"}
    assert e.doc.startswith("Example external controller")
    p = plant_entry("first_order_plant:FirstOrderPlant")
    assert p.external and "type" in p.schema and {"a_ps", "b_ps2", "p0_radps"} <= set(p.schema)


def test_shipped_names_still_resolve_to_the_registry():
    from flightmfsmc.controllers import CONTROLLERS
    from flightmfsmc.plants import PLANTS

    assert all(plant_entry(n) is PLANTS[n] and not PLANTS[n].external for n in PLANTS)
    assert all(controller_entry(n) is CONTROLLERS[n] and not CONTROLLERS[n].external for n in CONTROLLERS)


def test_the_controller_keys_of_an_external_type_are_validated(plugins):
    with pytest.raises(ScenarioError) as err:
        run_scenario(SCENARIO, ["controller.roll.gain=-1"])
    assert err.value.key == "controller.roll.gain" and str(SCENARIO) in str(err.value)
    with pytest.raises(ScenarioError) as err:
        run_scenario(SCENARIO, ["plant.a_psx=1"])
    assert err.value.key == "plant.a_psx"


BROKEN = {
    # module text -> the attribute to name
    "no_build.py": ("class P:\n    SCHEMA = {}\n", "P", "plant.type", "has no from_config"),
    "no_schema.py": ("class P:\n    @classmethod\n    def from_config(cls, cfg, dt, ctx):\n        return cls()\n",
                     "P", "plant.type", "has no SCHEMA"),
    "raises.py": ("raise RuntimeError('broken on import')\n", "P", "plant.type", "broken on import"),
}


def _write_module(tmp_path, monkeypatch, name, text):
    monkeypatch.syspath_prepend(str(tmp_path))
    (tmp_path / name).write_text(textwrap.dedent(text))
    sys.modules.pop(Path(name).stem, None)


def _scenario_with(tmp_path, **types):
    text = SCENARIO.read_text()
    for key, value in types.items():
        old = {"plant": 'type = "first_order_plant:FirstOrderPlant"',
               "controller": 'type = "p_controller:ProportionalController"'}[key]
        text = text.replace(old, f'type = "{value}"')
    p = tmp_path / "s.toml"
    p.write_text(text)
    return p


@pytest.mark.parametrize("key, value, words", [
    ("plant", "no_such_module_xyz:Plant", ["an importable module 'no_such_module_xyz'", "ModuleNotFoundError"]),
    ("plant", "first_order_plant:Nope", ["an attribute 'Nope' of first_order_plant"]),
    ("plant", "first_order_plant:FirstOrderPlant.Inner", ["an attribute 'Inner' of first_order_plant.FirstOrderPlant"]),
    ("plant", "first_order_plant:", ["'package.module:Class'"]),
    ("plant", "lineer", ["one of aircraft", "'package.module:Class'"]),
    ("controller", "no_such_module_xyz:C", ["an importable module"]),
    ("controller", "p_controller:Nope", ["an attribute 'Nope' of p_controller"]),
    # a plant class has SCHEMA and from_config, but not the controller's from_config signature
    ("controller", "first_order_plant:FirstOrderPlant", ["from_config must be callable as from_config(cfg, "
                                                         "channels"]),
    ("plant", "p_controller:ProportionalController", ["from_config must accept (cfg, dt, ctx)"]),
    ("controller", "first_order_plant:math", ["has no SCHEMA and no from_config"]),
    ("controller", "pid2", ["one of indi", "'package.module:Class'"]),
])
def test_a_bad_external_type_names_file_key_and_what_was_expected(tmp_path, plugins, key, value, words):
    path = _scenario_with(tmp_path, **{key: value})
    with pytest.raises(ScenarioError) as err:
        run_scenario(path)
    assert err.value.key == f"{key}.type" and err.value.file == str(path)
    for w in words:
        assert w in str(err.value), str(err.value)


@pytest.mark.parametrize("name", sorted(BROKEN))
def test_a_module_that_is_not_a_plant_entry_is_named(tmp_path, monkeypatch, plugins, name):
    text, attr, key, words = BROKEN[name]
    _write_module(tmp_path, monkeypatch, name, text)
    path = _scenario_with(tmp_path, plant=f"{Path(name).stem}:{attr}")
    with pytest.raises(ScenarioError) as err:
        run_scenario(path)
    assert err.value.key == key and words in str(err.value), str(err.value)


def test_a_built_plant_that_does_not_conform_is_refused_naming_the_member(tmp_path, monkeypatch, plugins):
    # the first-order plant without input_gain (the loop logs b_true from it)
    _write_module(tmp_path, monkeypatch, "gainless.py", """
        from first_order_plant import FirstOrderPlant


        class Gainless(FirstOrderPlant):
            input_gain = None
        """)
    path = _scenario_with(tmp_path, plant="gainless:Gainless")
    with pytest.raises(ScenarioError) as err:
        run_scenario(path)
    assert err.value.key == "plant.type"
    assert "flightmfsmc.protocols.Plant" in str(err.value) and "input_gain must be a method" in str(err.value)


def test_a_built_controller_that_does_not_conform_is_refused_naming_the_member(tmp_path, monkeypatch, plugins):
    _write_module(tmp_path, monkeypatch, "nodiag.py", """
        from p_controller import ProportionalController


        class NoDiagnostics(ProportionalController):
            def __init__(self, *args):
                super().__init__(*args)
                del self.diagnostic_names
        """)
    path = _scenario_with(tmp_path, controller="nodiag:NoDiagnostics")
    with pytest.raises(ScenarioError) as err:
        run_scenario(path)
    assert err.value.key == "controller.type"
    assert "diagnostic_names is missing" in str(err.value)


@pytest.mark.parametrize("member, value, words", [("CHANNEL_SCHEMA", "[]", "CHANNEL_SCHEMA must be"),
                                                   ("MODEL_BASED", "1", "MODEL_BASED must be True or False"),
                                                   ("SCHEMA", "None", "SCHEMA must be a dict")])
def test_an_optional_controller_member_of_the_wrong_kind_is_named(tmp_path, monkeypatch, plugins, member, value,
                                                                  words):
    mod = f"odd_{member.lower()}"
    _write_module(tmp_path, monkeypatch, f"{mod}.py", f"""
        from p_controller import ProportionalController


        class Odd(ProportionalController):
            {member} = {value}
        """)
    with pytest.raises(ScenarioError) as err:
        controller_entry(f"{mod}:Odd", "f.toml")
    assert err.value.key == "controller.type" and words in str(err.value), str(err.value)


def test_the_key_reference_documents_the_external_form():
    page = (HERE.parent / "docs" / "reference" / "keys.md").read_text()
    for key in ("plant.type", "controller.type"):
        row = next(line for line in page.splitlines() if line.startswith(f"| `{key}` |"))
        assert "'package.module:Class'" in row and "flightmfsmc.protocols" in row


@pytest.mark.parametrize("kind", ["plant_keyerror", "controller_short"])
def test_a_plug_in_that_breaks_mid_run_stops_cleanly_with_its_log_and_traceback(tmp_path, kind):
    """A plant whose step raises a KeyError at its 51st step, or a controller returning no command for its one
    channel: both are errors of the plug-in's code.  The command line prints no traceback: the run
    stops (exit 3) at that step, says which error and when, and writes its log up to there, with the traceback
    in error.txt.  Oracle: the step counts by hand (dt 0.01 s: the plant fails advancing from t = 0.50 s, row 50
    kept; the controller fails at its first update, no row)."""
    if kind == "plant_keyerror":
        module, text, key = "brokenplant.py", """
            from first_order_plant import FirstOrderPlant


            class Broken(FirstOrderPlant):
                def reset(self, seed=None):
                    self.n = 0
                    return super().reset(seed)

                def step(self, d):
                    self.n += 1
                    if self.n > 50:
                        raise KeyError("lost a property")
                    return super().step(d)
            """, "plant"
    else:
        module, text, key = "shortctl.py", """
            from p_controller import ProportionalController


            class Short(ProportionalController):
                def update(self, y, r):
                    return []
            """, "controller"
    (tmp_path / module).write_text(textwrap.dedent(text))
    scen = _scenario_with(tmp_path, **{key: f"{Path(module).stem}:{'Broken' if key == 'plant' else 'Short'}"})
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(tmp_path), str(PLUGINS), os.environ.get("PYTHONPATH", "")]))
    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "flightmfsmc", "run", str(scen), "--out", str(out), "--no-figures"],
                          env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 3, proc.stdout + proc.stderr
    assert "Traceback" not in proc.stdout + proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    log = pd.read_csv(out / "log.csv")
    assert summary["status"] == "stopped" and "not a result of the flight" in summary["reason"]
    if kind == "plant_keyerror":
        assert summary["reason"].startswith("KeyError: 'lost a property' at t = 0.5000 s")
        assert len(log) == 51 and log["t_s"].iloc[-1] == pytest.approx(0.5, abs=1e-12)
    else:
        assert summary["reason"].startswith("TypeError: Short.update returned 0 commands, expected 1 (one per "
                                            "channel) at t = 0.0000 s")
        assert len(log) == 0
    err = (out / "error.txt").read_text()
    assert err.startswith("Traceback") and ("lost a property" in err or "Short.update" in err)
    assert f"{out}/error.txt" in proc.stdout
    # a clean rerun into the same directory leaves no error.txt of the broken run behind
    proc = subprocess.run([sys.executable, "-m", "flightmfsmc", "run", str(SCENARIO), "--out", str(out),
                           "--no-figures"], env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert not (out / "error.txt").exists()
