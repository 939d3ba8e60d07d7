"""Any aircraft by name: the plant type follows from what plant.aircraft names.

Oracles: the kind of file (a [model] or a [jsbsim] table), the installed jsbsim package's own
folders, and JSBSim itself for the facts read from a model's XML (its weight and wing area after
loading).
"""
import tempfile

import pytest

from conftest import SCENARIOS
from flightmfsmc.errors import ScenarioError
from flightmfsmc.plants.jsbsim_models import aircraft_table, cruise_conditions, installed_models, model_facts
from flightmfsmc.plants.jsbsim_plant import JSBSimPlant
from flightmfsmc.plants.linear import LinearPlant
from flightmfsmc.scenario import build, load

ROLL = SCENARIOS / "any/roll_step.toml"


def _plant(*sets):
    cfg, path = load(ROLL, ["run.t_final_s=0.1", *sets])
    return build(cfg, path).plant


def test_shipped_linear_model_by_name():
    p = _plant("plant.aircraft=thesis_lateral")
    assert isinstance(p, LinearPlant) and p.input_names == ("da_rad", "dr_rad")


def test_shipped_jsbsim_file_by_name():
    p = _plant("plant.aircraft=c172p")
    assert isinstance(p, JSBSimPlant) and p.aircraft["model"] == "c172p"
    assert p.aircraft["path"].endswith("aircraft/c172p.toml")


def test_bare_installed_model_name_is_derived_and_trimmed():
    assert "c172r" in installed_models()
    p = _plant("plant.aircraft=c172r")
    assert isinstance(p, JSBSimPlant) and p.aircraft["model"] == "c172r" and p.aircraft["path"] is None
    assert p.input_names == ("da_nd", "dr_nd")
    assert abs(p.trim["altitude_m"] - 1219.2) < 5.0          # the first derived condition: 4000 ft


def test_trim_overrides_apply_to_jsbsim_and_are_refused_for_linear_models():
    p = _plant("plant.aircraft=global5000", "plant.altitude_m=6000", "plant.mach=0.6")
    assert p.trim["mach"] == pytest.approx(0.6, abs=2e-3) and p.trim["altitude_m"] == pytest.approx(6000, abs=5)
    with pytest.raises(ScenarioError, match="plant.mach"):
        _plant("plant.aircraft=thesis_lateral", "plant.mach=0.6")
    with pytest.raises(ScenarioError, match="plant.B_scale"):
        _plant("plant.aircraft=c172p", "plant.B_scale=2")


def test_numeric_name_and_unknown_names():
    p = _plant("plant.aircraft=737")                       # parses as a number; the shipped 737 file
    assert p.aircraft["model"] == "737"
    with pytest.raises(ScenarioError, match="plant.aircraft") as e:
        _plant("plant.aircraft=no_such_plane")
    assert "c172r" in str(e.value)                          # the message lists what exists
    with pytest.raises(ScenarioError, match="lighter-than-air"):
        _plant("plant.aircraft=weather-balloon")


def test_facts_read_from_the_xml_agree_with_jsbsim():
    from flightmfsmc.plants.jsbsim_plant import new_trimmed_fdm

    f = model_facts("c172p")
    assert f.kind == "propeller" and f.flyable() == (True, "")
    with tempfile.TemporaryDirectory() as tmp:
        from flightmfsmc.plants.jsbsim_plant import aircraft_from_table

        fdm = new_trimmed_fdm(aircraft_from_table(aircraft_table("c172p", 0)), 0.01, tmp)
        weight_kg = fdm["inertia/weight-lbs"] * 0.45359237
        area_m2 = fdm["metrics/Sw-sqft"] * 0.09290304
    assert f.wing_area_m2 == pytest.approx(area_m2, rel=1e-6)
    assert f.mass_kg == pytest.approx(weight_kg, rel=0.01)   # JSBSim's weight after loading: same masses


def test_cruise_conditions_by_kind():
    jet, prop = model_facts("global5000"), model_facts("c172p")
    assert jet.kind == "jet" and cruise_conditions(jet)[0]["mach"] == 0.6
    c = cruise_conditions(prop)[0]
    # the airspeed at which the weight needs C_L = 0.4 at sea-level density
    w = prop.mass_kg * 9.80665
    assert c["vcas_mps"] == pytest.approx((2 * w / (1.225 * prop.wing_area_m2 * 0.4)) ** 0.5, abs=0.01)
    for name, why in (("Shuttle", "spacecraft"), ("weather-balloon", "lighter-than-air"), ("X15", "rocket")):
        ok, reason = model_facts(name).flyable()
        assert not ok and why in reason, (name, reason)


def test_condition_is_refused_for_an_aircraft_file():
    """A JSBSim aircraft file trims at its own [jsbsim.trim]: plant.condition would be ignored, so it is an error."""
    with pytest.raises(ScenarioError, match="plant.condition"):
        _plant("plant.aircraft=global5000", "plant.condition=2")


def test_fixed_gear_is_read_from_the_contacts_retractable_element():
    """Oracle: the installed XML, read here independently (a contact's <retractable> text is 1 or 0)."""
    import xml.etree.ElementTree as ET

    from flightmfsmc.plants.jsbsim_models import model_xml

    for name in ("c172p", "J3Cub", "737", "f16"):
        x = ET.parse(model_xml(name)).getroot()
        retract = any((c.findtext("retractable") or "0").strip() == "1" for c in x.iter("contact"))
        assert model_facts(name).fixed_gear is (not retract), name
    assert model_facts("c172p").fixed_gear and not model_facts("737").fixed_gear
