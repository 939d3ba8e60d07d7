"""Derived copies of JSBSim models ([[jsbsim.patch]]): the 737 with its sockets and yaw damper removed.

Oracles, each independent of the code under test: the operating system (which sockets this
process holds, whether the port can be bound), the installed 737.xml (its yaw damper is a gain of
1 rudder command per rad/s of r, so switching it off must move the r column of A by exactly the
rudder column of B), the 737 effectiveness measured on jsbsim 1.3.3, a listing of
the installed package before and after, and git's list of tracked files.
"""
import copy
import os
import socket
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from conftest import AIRCRAFT, ROOT
from flightmfsmc.errors import ScenarioError
from flightmfsmc.linearize import open_loop_modes
from flightmfsmc.plants.jsbsim_plant import JSBSimPlant, jsbsim_linearization, lateral_model, load_aircraft

B737 = AIRCRAFT / "737.toml"
DT = 1.0 / 120.0
PORTS = (5137, 5139)   # the stock 737.xml's <input> directives: TCP telnet 5137, UDP QTJSBSIM 5139


def _package_dir():
    import jsbsim

    return Path(jsbsim.get_default_root_dir())


def _own_sockets():
    """Inodes of the sockets this process holds (Linux /proc)."""
    out = set()
    for fd in os.listdir("/proc/self/fd"):
        try:
            target = os.readlink(f"/proc/self/fd/{fd}")
        except OSError:
            continue
        if target.startswith("socket:"):
            out.add(target)
    return out


@pytest.fixture(scope="module")
def b737():
    return JSBSimPlant(B737, DT)


def _lateral(ac):
    lat = lateral_model(jsbsim_linearization(ac, DT), ac)
    return lat, open_loop_modes(lat["A"])


def test_derived_737_loads_trims_and_holds(b737):
    # the measured trim condition (M0.74 at 30 kft, gear up) and its measured effectiveness of the 737
    # (1.19, 0.189, -0.945 rad/s^2 per unit command, +-15 % run to run): 5 % here
    assert b737.trim["mach"] == pytest.approx(0.74, abs=1e-6)
    assert b737.trim["altitude_m"] == pytest.approx(9144.0, abs=0.01)
    lat = b737.linear_model()
    assert lat["B"][1, 0] == pytest.approx(1.19, rel=0.05)      # dpdot/dda
    assert lat["B"][2, 1] == pytest.approx(0.945, rel=0.05)     # drdot/ddr, controller sign (+dr -> +r)
    assert lat["B"][1, 1] == pytest.approx(-0.189, rel=0.05)
    # hands off for 1 s: p, r stay at the trim (residuals ~1e-10; bounds as test_jsbsim_plant)
    ip, ir = b737.output_names.index("p_radps"), b737.output_names.index("r_radps")
    Y = np.array([b737.step([0.0, 0.0]) for _ in range(120)])
    assert np.max(np.abs(Y[:, [ip, ir]])) < 1e-4
    # the record: derived from the installed 737.xml into the plant's own directory, every edit matched
    rec = b737.aircraft["derived"]
    assert Path(rec["source"]) == _package_dir() / "aircraft" / "737" / "737.xml"
    assert Path(rec["derived"]).is_file() and Path(b737.output_dir) in Path(rec["derived"]).parents
    assert [p["matched"] for p in rec["patches"]] == [2, 1, 1]
    manifest = Path(rec["derived"]).parent / "DERIVED.json"
    stamp = manifest.stat().st_mtime_ns, manifest.stat().st_ino
    b737.reset()
    assert b737.aircraft["derived"]["derived"] == rec["derived"]
    assert (manifest.stat().st_mtime_ns, manifest.stat().st_ino) == stamp   # a reset reuses the copy


def test_a_moved_or_edited_copy_is_not_trusted(tmp_path):
    # a copy found by its hash is used from where it is now, and re-derived when its XML was edited:
    # the oracle is the SHA-256 of the file on disk, recomputed here
    import hashlib
    import shutil

    plant = JSBSimPlant(B737, DT, output_dir=tmp_path / "a")
    rec = plant.aircraft["derived"]
    del plant
    shutil.move(tmp_path / "a", tmp_path / "b")
    moved = JSBSimPlant(B737, DT, output_dir=tmp_path / "b")
    rec_b = moved.aircraft["derived"]
    assert Path(rec_b["aircraft_path"]).parent == (tmp_path / "b").resolve()
    xml = Path(rec_b["derived"])
    assert hashlib.sha256(xml.read_bytes()).hexdigest() == rec_b["derived_sha256"] == rec["derived_sha256"]
    xml.write_bytes(xml.read_bytes().replace(b"fcs/yaw-damper-enable</gain>", b"1.0</gain>"))
    del moved
    again = JSBSimPlant(B737, DT, output_dir=tmp_path / "b")
    assert hashlib.sha256(Path(again.aircraft["derived"]["derived"]).read_bytes()).hexdigest() == rec["derived_sha256"]


def test_a_relative_output_dir_stays_out_of_the_package(tmp_path, monkeypatch):
    # JSBSim resolves relative paths against its own root: the plant must hand it absolute ones
    monkeypatch.chdir(tmp_path)
    plant = JSBSimPlant(B737, DT, output_dir="rel_out")
    assert Path(plant.aircraft["derived"]["derived"]).is_relative_to(tmp_path.resolve() / "rel_out")
    assert not (_package_dir() / "rel_out").exists()


def test_a_bad_property_in_an_inserted_element_names_the_patch(tmp_path):
    text = B737.read_text().replace("<gain>fcs/yaw-damper-enable</gain>", "<gain>fcs/yaw-damper-enabl</gain>")
    bad = tmp_path / "bad737.toml"
    bad.write_text(text)
    with pytest.raises(ScenarioError) as err:
        JSBSimPlant(bad, DT)
    msg = str(err.value)
    assert str(bad) in msg and "jsbsim.patch" in msg and "fcs/yaw-damper-enabl" in msg


def test_derived_737_holds_no_socket_and_port_5137_is_free(b737):
    before = _own_sockets()
    plant = JSBSimPlant(B737, DT)   # the stock model opens its sockets at run_ic, inside this build
    plant.step([0.0, 0.0])
    assert _own_sockets() <= before, "building the derived 737 opened a socket"
    for kind, port in ((socket.SOCK_STREAM, PORTS[0]), (socket.SOCK_DGRAM, PORTS[1])):
        s = socket.socket(socket.AF_INET, kind)
        try:
            s.bind(("0.0.0.0", port))   # fails (EADDRINUSE) if JSBSim listened on it
        except OSError as exc:
            pytest.fail(f"port {port} is taken after building the derived 737 ({exc}); another process?")
        finally:
            s.close()


def test_the_stock_737_does_open_its_sockets():
    """Control for the test above: the same check detects the stock model's sockets (in a subprocess)."""
    code = textwrap.dedent(f"""
        import os, sys
        sys.path.insert(0, {str(ROOT / 'tests')!r})
        from test_jsbsim_derive import _own_sockets
        from flightmfsmc.plants.jsbsim_plant import JSBSimPlant, load_aircraft
        ac = load_aircraft({str(B737)!r}); ac["patch"] = []; ac["set"] = []
        before = _own_sockets()
        plant = JSBSimPlant(ac, {DT!r})   # held: releasing the instance closes its sockets
        print(len(_own_sockets() - before))
    """)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert int(r.stdout.split()[-1]) >= 1


def test_yaw_damper_patch_changes_the_dutch_roll():
    off = load_aircraft(B737)
    on = copy.deepcopy(off)
    on["set"][0]["value"] = 1.0                                        # the switch at 1 (stock behaviour)
    bare = copy.deepcopy(off)
    bare["patch"], bare["set"] = bare["patch"][:1], []                 # only the <input> directives removed
    (lat_off, m_off), (lat_on, m_on), (lat_bare, _) = _lateral(off), _lateral(on), _lateral(bare)
    # the switch at 1 reproduces the unswitched yaw channel exactly
    np.testing.assert_allclose(lat_on["A"], lat_bare["A"], atol=1e-12)
    # 737.xml: rudder command += 1 * r above Mach 0.11. So A_on = A_off + B_dr(JSBSim sign) * 1 in the
    # column of r, and nothing else moves; B_dr(JSBSim) = -B_dr(plant, sign -1). 1e-3: the linearization's
    # finite-difference error (measured: 5e-4 against central differences)
    dA = lat_on["A"] - lat_off["A"]
    np.testing.assert_allclose(dA[:, 2], -lat_off["B"][:, 1], atol=1e-3)
    np.testing.assert_allclose(np.delete(dA, 2, axis=1), 0.0, atol=1e-9)
    # measured zeta 0.110 off, 0.329 on. The measured run-to-run variation is +-15 %, i.e. at most 0.05
    # in zeta here; the damper must change zeta by more than 0.1 (twice that, half the measured 0.22)
    assert m_on["dutch_roll_zeta"] - m_off["dutch_roll_zeta"] > 0.1
    assert m_off["dutch_roll_zeta"] < 0.2


def test_yaw_damper_output_is_zero_when_switched_off(b737):
    """Nonlinear plant: after a rudder pulse the damper's own signal moves but its output to the rudder is 0."""
    b737.reset()
    yd, final = [], []
    for k in range(120):
        b737.step([0.0, 0.05 if k < 30 else 0.0])
        yd.append(b737.fdm["fcs/yaw-damper"])
        final.append(b737.fdm["fcs/yaw-damper-final"])
    assert np.max(np.abs(yd)) > 1e-3 and np.max(np.abs(final)) == 0.0


def test_nothing_is_written_into_the_jsbsim_package(tmp_path):
    pkg = _package_dir()

    def listing():
        return {(str(p.relative_to(pkg)), p.stat().st_size, p.stat().st_mtime_ns) for p in pkg.rglob("*")
                if "__pycache__" not in p.parts}

    before = listing()
    plant = JSBSimPlant(B737, DT, output_dir=tmp_path / "out")   # JSBSim output on: the user's directory
    plant.step([0.0, 0.0])
    jsbsim_linearization(load_aircraft(B737), DT)
    assert listing() == before
    assert Path(plant.aircraft["derived"]["derived"]).is_relative_to(tmp_path / "out")


def _write_737(tmp_path, replace):
    text = B737.read_text()
    for old, new in replace:
        assert old in text
        text = text.replace(old, new)
    p = tmp_path / "b737.toml"
    p.write_text(text)
    return p


def test_a_patch_that_matches_nothing_raises_naming_file_key_and_element(tmp_path):
    p = _write_737(tmp_path, [("[@name='Yaw Damper Final']", "[@name='Yaw Damper Ultimate']")])
    with pytest.raises(ScenarioError) as exc:
        JSBSimPlant(p, DT)
    msg = str(exc.value)
    assert str(p) in msg and "jsbsim.patch[2].path" in msg and "matched no element in 737.xml" in msg
    assert "Yaw Damper Ultimate" in msg
    # the stock <output> directive is inside an XML comment: removing it matches nothing, an error too
    p = _write_737(tmp_path, [('path = "input"', 'path = "output"')])
    with pytest.raises(ScenarioError, match=r"jsbsim\.patch\[0\]\.path.*matched no element in 737\.xml"):
        JSBSimPlant(p, DT)
    # an insert must match exactly one element
    p = _write_737(tmp_path, [("path = \"flight_control\"\n", "path = \"flight_control/channel\"\n")])
    with pytest.raises(ScenarioError, match=r"jsbsim\.patch\[1\]\.path.*matched 7"):
        JSBSimPlant(p, DT)


@pytest.mark.parametrize("old, new, key", [
    ('path = "input"', 'path = "/input"', "jsbsim.patch[0].path"),                 # not a simple path
    ('op = "remove"', 'op = "delete"', "jsbsim.patch[0].op"),
    ("xml = \"<gain>fcs/yaw-damper-enable</gain>\"", "xml = \"<gain>fcs/yaw\"", "jsbsim.patch[2].xml"),
    ('doc = "the telnet', 'xml = "<x/>"\ndoc = "the telnet', "jsbsim.patch[0].xml"),  # remove takes no xml
    ('">fcs/yaw-damper-enable</property>', '">fcs/yaw damper</property>', "jsbsim.patch[1].xml"),
])
def test_bad_patch_tables_are_rejected_at_load(tmp_path, old, new, key):
    with pytest.raises(ScenarioError) as exc:
        load_aircraft(_write_737(tmp_path, [(old, new)]))
    assert f"key '{key}'" in str(exc.value) and "b737.toml" in str(exc.value)


def test_no_jsbsim_file_is_in_the_repository():
    r = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip("not a git checkout")
    pkg_names = {p.name for p in _package_dir().rglob("*.xml")}
    for rel in filter(None, r.stdout.split("\0")):
        path = ROOT / rel
        if path.suffix.lower() == ".xml" and path.is_file():
            assert path.name not in pkg_names, f"{rel}: a copy of a JSBSim package file"
            assert b"<fdm_config" not in path.read_bytes(), f"{rel}: a JSBSim aircraft definition"


def test_run_meta_records_the_derived_copy(tmp_path):
    """A 737 run's meta.json names the installed XML (its SHA-256 recomputed here) and the edits applied."""
    import hashlib
    import json

    from flightmfsmc.runner import run_scenario

    root = Path(__file__).resolve().parent.parent
    d = tmp_path / "run"
    run_scenario(root / "scenarios" / "jsbsim" / "b737_roll_step.toml", ["run.t_final_s=0.05"], out_dir=d,
                 figures=False)
    prov = json.loads((d / "meta.json").read_text())["plant_provenance"]
    rec = prov["derived"]
    assert prov["model"] == "737"
    assert rec["source_sha256"] == hashlib.sha256(Path(rec["source"]).read_bytes()).hexdigest()
    assert [p["matched"] for p in rec["patches"]] == [2, 1, 1]
    assert prov["trim"]["mach"] == pytest.approx(0.74, abs=1e-3)   # the file's trim condition


def test_t38_yaw_sas_patch_switches_only_the_yaw_rate_feedback():
    # T38.xml: the yaw SAS adds 1 x r (rad/s) to the normalized rudder input above Mach 0.11 (its sum is
    # clipped at +-0.1, not reached at trim). Oracle as for the 737: the switch at 1 equals the stock model,
    # and switching it off moves only the r column of A, by the rudder column of B (JSBSim sign).
    off = load_aircraft(AIRCRAFT / "T38.toml")
    on = copy.deepcopy(off)
    on["set"][0]["value"] = 1.0
    stock = copy.deepcopy(off)
    stock["patch"], stock["set"] = [], []
    (lat_off, m_off), (lat_on, m_on), (lat_stock, _) = _lateral(off), _lateral(on), _lateral(stock)
    np.testing.assert_allclose(lat_on["A"], lat_stock["A"], atol=1e-12)
    dA = lat_on["A"] - lat_off["A"]
    np.testing.assert_allclose(dA[:, 2], -lat_off["B"][:, 1], atol=1e-3)   # 1e-3: as the 737 test
    np.testing.assert_allclose(np.delete(dA, 2, axis=1), 0.0, atol=1e-9)
    # measured zeta 0.097 off, 0.155 on: the SAS must add more than 0.03 (the +-15 % spread is ~0.02 here)
    assert m_on["dutch_roll_zeta"] - m_off["dutch_roll_zeta"] > 0.03
