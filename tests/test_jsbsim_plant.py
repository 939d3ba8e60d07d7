"""The JSBSim plant, its linearization and its safety stops.

Oracles, each independent of the code under test: the measured facts of
measured on jsbsim 1.3.3 (trim, signs, the integration invariant, the
global5000 lateral matrices), physics (a trimmed aircraft stays put; the
same inputs give the same bits), finite differences on the nonlinear plant
against JSBSim's own linearization, matrices built from chosen eigenvalues,
and JSBSim itself in a subprocess (which property names abort the process).
"""
import math
import os
import signal
import subprocess
import sys
import tempfile
import textwrap

import numpy as np
import pytest

from conftest import AIRCRAFT, SCENARIOS
from flightmfsmc.errors import PlantLimit, ScenarioError
from flightmfsmc.linearize import linearize, open_loop_modes, write_linear_model_toml
from flightmfsmc.plants.jsbsim_plant import JSBSimPlant, is_property_name, load_aircraft
from flightmfsmc.plants.linear import LinearPlant, load_linear_model
from flightmfsmc.runner import run_scenario

G5K = AIRCRAFT / "global5000.toml"
C172 = AIRCRAFT / "c172p.toml"
DT = 1.0 / 120.0
ROLL = SCENARIOS / "jsbsim" / "global5000_roll_step.toml"
YAW = SCENARIOS / "jsbsim" / "global5000_yaw_step.toml"

# measured on jsbsim 1.3.3: global5000 at M0.78 / 30 kft, yaw damper off, x = [beta, p, r, phi],
# u = [da, dr] in JSBSim's command units and signs (+rudder gives -r)
SPEC_A = np.array([[-0.1468, 0.0687, -0.9976, 0.0412], [-13.5933, -2.5662, 0.9624, 0.0],
                   [3.6640, 0.0, -0.2745, 0.0], [0.0, 1.0, 0.0689, 0.0]])
SPEC_B_JSBSIM = np.array([[0.0, 0.0], [3.7471, 0.3406], [0.0, -0.9716], [0.0, 0.0]])


@pytest.fixture(scope="module")
def g5k():
    return JSBSimPlant(G5K, DT)


@pytest.fixture(scope="module")
def g5k_lin():
    return linearize(G5K, dt=DT)


def _idx(plant, *names):
    return [plant.output_names.index(n) for n in names]


def _run(plant, inputs):
    y0 = plant.reset()
    return np.array([y0] + [plant.step(d) for d in inputs])


# ---------------------------------------------------------------- trim
@pytest.mark.parametrize("path", [G5K, C172])
def test_trim_holds_hands_off_for_2_s(path):
    """A trimmed aircraft with the controls at their trim values stays at its equilibrium.

    Bounds: the trim residuals are about 1e-10 rad/s^2 (global5000) and 1e-7 (c172p), which over
    2 s moves p and r by less than 1e-6 rad/s; 1e-4 rad/s and 1e-3 rad of bank change are 100x
    that, and 100x below what an untrimmed lateral axis does (the c172x was measured to spiral to 57 deg
    in 20 s). The altitude held within 6 ft over 20 s in an earlier measurement: 0.5 m over 2 s.
    """
    plant = JSBSimPlant(path, DT)
    Y = _run(plant, [[0.0, 0.0]] * 240)
    p, r, phi, beta, h = (Y[:, i] for i in _idx(plant, "p_radps", "r_radps", "phi_rad", "beta_rad", "h_m"))
    assert np.max(np.abs(p)) < 1e-4 and np.max(np.abs(r)) < 1e-4
    assert np.max(np.abs(phi - phi[0])) < 1e-3 and np.max(np.abs(beta)) < 1e-3
    assert np.max(np.abs(h - h[0])) < 0.5
    assert h[0] == pytest.approx(load_aircraft(path)["trim"]["altitude_m"], abs=0.01)


def test_trim_point_of_global5000_matches_the_spec(g5k):
    # spec: M0.78 at 30 kft, throttle 0.854, alpha 3.94 deg (numbers vary +-15 % between runs; these did not)
    assert g5k.trim["throttle_nd"] == pytest.approx(0.854, abs=0.01)
    assert math.degrees(g5k.trim["alpha_rad"]) == pytest.approx(3.94, abs=0.05)
    assert g5k.trim["mach"] == pytest.approx(0.78, abs=1e-6)


# ---------------------------------------------------------------- determinism, integration, signs
def test_two_resets_and_two_plants_are_bit_identical(g5k):
    rng = np.random.default_rng(3)
    inputs = (0.05 * rng.standard_normal((300, 2))).tolist()
    a = _run(g5k, inputs)
    b = _run(g5k, inputs)
    c = _run(JSBSimPlant(G5K, DT), inputs)
    assert np.array_equal(a, b) and np.array_equal(a, c)
    assert np.max(np.abs(a[:, _idx(g5k, "p_radps")[0]])) > 1e-3  # the inputs did excite the aircraft


def test_rates_integrate_their_accelerations_rectangularly(g5k):
    """Spec invariant: p[k+1] = p[k] + dt pdot[k], pdot[k] read after step k with its input held (to 1e-10)."""
    inputs = [[0.05 * math.sin(0.05 * k), 0.03 * math.cos(0.07 * k)] for k in range(240)]
    Y = _run(g5k, inputs)
    for rate, acc in (("p_radps", "pdot_radps2"), ("r_radps", "rdot_radps2")):
        i, j = _idx(g5k, rate, acc)
        # pdot after step k (input held over step k) integrates into p one step later
        pred = Y[1:-1, i] + DT * Y[1:-1, j]
        np.testing.assert_allclose(Y[2:, i], pred, rtol=0, atol=1e-10 + 1e-9 * np.max(np.abs(Y[:, i])))


@pytest.mark.parametrize("path", [G5K, C172])
def test_controller_sees_the_documented_signs(path):
    """+da_nd gives +pdot; +dr_nd gives +rdot (JSBSim's +rudder gives -r: flipped at the boundary)."""
    plant = JSBSimPlant(path, DT)
    ip, ir = _idx(plant, "pdot_radps2", "rdot_radps2")
    base = _run(plant, [[0.0, 0.0]])[-1]
    da = _run(plant, [[0.01, 0.0]])[-1]
    dr = _run(plant, [[0.0, 0.01]])[-1]
    assert da[ip] - base[ip] > 0.01 * 1.0
    assert dr[ir] - base[ir] > 0.01 * 0.5
    assert dr[ip] - base[ip] < 0  # JSBSim: +rudder gives +p, so +dr_nd gives -p
    # the JSBSim command really is trim - dr: the applied rudder moves opposite to dr_nd
    irud = plant.output_names.index("rudpos_rad")
    assert _run(plant, [[0.0, 0.05]] * 30)[-1][irud] < -1e-3


# ---------------------------------------------------------------- effectiveness and linearization
def test_effectiveness_by_finite_differences_matches_the_linearization(g5k, g5k_lin):
    """One-step central differences on the nonlinear plant against JSBSim's FGLinearization B (2 %)."""
    ip, ir = _idx(g5k, "pdot_radps2", "rdot_radps2")
    h = 1e-3
    for j, name in enumerate(g5k.input_names):
        d = [0.0, 0.0]
        d[j] = h
        up = _run(g5k, [d])[-1]
        d[j] = -h
        dn = _run(g5k, [d])[-1]
        fd = (up[[ip, ir]] - dn[[ip, ir]]) / (2 * h)
        B = g5k_lin["B"][[1, 2], j]
        np.testing.assert_allclose(fd, B, rtol=0.02, atol=0.02 * np.max(np.abs(B)))
        # and the plant's input_gain (logged as b_true) is that linearization
        assert g5k.input_gain("pdot_radps2", name) == pytest.approx(B[0], rel=1e-9, abs=1e-12)
        assert g5k.input_gain("rdot_radps2", name) == pytest.approx(B[1], rel=1e-9, abs=1e-12)
    assert g5k.input_gain("p_radps", "da_nd") == 0.0
    # spec: dpdot/dda = 3.75, drdot/ddr = -0.972 in JSBSim's sign (+0.972 for the controller)
    assert g5k.input_gain("pdot_radps2", "da_nd") == pytest.approx(3.75, rel=0.02)
    assert g5k.input_gain("rdot_radps2", "dr_nd") == pytest.approx(0.972, rel=0.02)


def test_linearization_of_global5000_matches_the_spec(g5k_lin):
    """A and B against the matrices measured on jsbsim 1.3.3 (4 decimals): 1e-3 absolute plus 1 %.

    That B is in JSBSim's rudder sign; the model is in the plant's, so its dr column is
    those times -1.
    """
    m = g5k_lin
    assert m["states"] == ["beta_rad", "p_radps", "r_radps", "phi_rad"] and m["inputs"] == ["da_nd", "dr_nd"]
    assert m["outputs"][4:] == ["pdot_radps2", "rdot_radps2"]
    np.testing.assert_allclose(m["A"], SPEC_A, rtol=0.01, atol=1e-3)
    np.testing.assert_allclose(m["B"], SPEC_B_JSBSIM * [1.0, -1.0], rtol=0.01, atol=1e-3)
    # C, D: the states, then the p and r rows of A and B
    np.testing.assert_array_equal(m["C"][4:], m["A"][1:3])
    np.testing.assert_array_equal(m["D"][4:], m["B"][1:3])
    modes = m["modes"]  # spec: Dutch roll 2.06 rad/s, zeta 0.151; roll tau 0.42 s; spiral nearly neutral
    assert modes["dutch_roll_wn_radps"] == pytest.approx(2.06, abs=0.01)
    assert modes["dutch_roll_zeta"] == pytest.approx(0.151, abs=0.002)
    assert modes["roll_tau_s"] == pytest.approx(0.42, abs=0.01)
    assert abs(modes["spiral_eigenvalue_ps"]) < 0.01


def test_small_aileron_pulse_stays_within_5_pct_of_the_linearization(g5k, g5k_lin):
    """Issue target: a 0.02 aileron pulse (0.5 s), 2 s of response; spec measured 2-4 %.

    Error measured as max |p_nonlinear - p_linear| over max |p_linear|, and the same for r.
    """
    m = g5k_lin
    lin = LinearPlant(m["A"], m["B"], m["C"], m["D"], DT, m["states"], m["inputs"], m["outputs"])
    n = 240
    inputs = [[0.02 if k < 60 else 0.0, 0.0] for k in range(n)]
    Yn = _run(g5k, inputs)
    Yl = np.array([lin.reset()] + [lin.step(d) for d in inputs])
    for name in ("p_radps", "r_radps", "phi_rad"):
        i, j = g5k.output_names.index(name), m["outputs"].index(name)
        err = np.max(np.abs(Yn[:, i] - Yl[:, j])) / np.max(np.abs(Yl[:, j]))
        assert err < 0.05, (name, err)


def test_linear_model_file_round_trips_exactly(tmp_path, g5k_lin):
    p = write_linear_model_toml(g5k_lin, tmp_path / "sub" / "g5k_lateral.toml")
    back = load_linear_model(p)
    for k in ("A", "B", "C", "D", "x0"):
        assert np.array_equal(back[k], g5k_lin[k]), k
    for k in ("states", "inputs", "outputs", "name", "description", "source"):
        assert back[k] == g5k_lin[k], k
    # the written file drives a linear plant through the ordinary scenario path
    out = run_scenario(ROLL, ["plant.type=linear", f"plant.aircraft={p}", "run.t_final_s=0.5"])
    assert out.summary["status"] == "ok"


def test_write_linear_model_round_trips_a_hand_made_model(tmp_path):
    m = {"A": [[-1.0, 0.1], [0.2, -3.0]], "B": [[1.0 / 3.0], [math.pi]], "states": ["x_m", "v_mps"],
         "inputs": ["u_n"], "outputs": ["x_m", "v_mps"], "name": 'quote " name', "description": "d\nline"}
    back = load_linear_model(write_linear_model_toml(m, tmp_path / "m.toml"))
    assert np.array_equal(back["A"], m["A"]) and np.array_equal(back["B"], m["B"])
    assert back["name"] == m["name"] and back["description"] == m["description"]
    np.testing.assert_array_equal(back["C"], np.eye(2))


def test_open_loop_modes_recover_chosen_eigenvalues():
    """A built as T diag-block T^-1 from chosen modes: Dutch roll 2 rad/s zeta 0.15, roll tau 0.4 s, spiral."""
    wn, zeta, tau_roll = 2.0, 0.15, 0.4
    dr = np.array([[0.0, 1.0], [-wn ** 2, -2 * zeta * wn]])
    T = np.array([[1.0, 0.2, 0.0, 0.1], [0.3, 1.0, 0.5, 0.0], [0.0, 0.4, 1.0, 0.2], [0.1, 0.0, 0.3, 1.0]])
    for lam_s in (0.01, -0.02):
        J = np.zeros((4, 4))
        J[:2, :2] = dr
        J[2, 2] = -1.0 / tau_roll
        J[3, 3] = lam_s
        m = open_loop_modes(T @ J @ np.linalg.inv(T))
        assert m["dutch_roll_wn_radps"] == pytest.approx(wn, rel=1e-9)
        assert m["dutch_roll_zeta"] == pytest.approx(zeta, rel=1e-9)
        assert m["roll_tau_s"] == pytest.approx(tau_roll, rel=1e-9)
        assert m["spiral_eigenvalue_ps"] == pytest.approx(lam_s, rel=1e-8)
        assert m["spiral_stable"] is (lam_s < 0)
        if lam_s > 0:
            assert m["spiral_time_to_double_s"] == pytest.approx(math.log(2) / lam_s, rel=1e-8)
        else:
            assert m["spiral_time_to_half_s"] == pytest.approx(math.log(2) / -lam_s, rel=1e-8)
    with pytest.raises(ValueError, match="4 x 4"):
        open_loop_modes(np.eye(3))


# ---------------------------------------------------------------- property names, bad input
# names the validator rejects, each of which aborts a process that reads it (measured below)
ABORTING = ["fcs/aileron cmd", "1abc", "-abc", "fcs/-x", "fcs/x[a]", "fcs/.x", "fcs/x:y"]
# names the validator accepts: JSBSim reads them (KeyError when absent), never aborts
SAFE = ["fcs/aileron-cmd-norm", "fcs/x-y", "fcs/x.y", "fcs/x[0]", "_x", "fcs/throttle-cmd-norm[1]"]
PROBE = textwrap.dedent("""
    import os, sys
    os.environ["JSBSIM_DEBUG"] = "0"
    import jsbsim
    fdm = jsbsim.FGFDMExec(jsbsim.get_default_root_dir())
    fdm.set_debug_level(0)
    for name in sys.argv[1:]:
        try:
            fdm[name]
        except KeyError:
            pass
    print("survived")
""")


def _probe(*names):
    return subprocess.run([sys.executable, "-c", PROBE, *names], capture_output=True, text=True, timeout=60)


def test_validator_rejects_exactly_the_names_that_abort_jsbsim():
    assert not any(is_property_name(n) for n in ABORTING)
    assert all(is_property_name(n) for n in SAFE)
    assert not any(is_property_name(n) for n in ("", "/fcs/x", "fcs/x/", "fcs//x", "fcs/x[0][1]", None))
    ok = _probe(*SAFE)
    assert ok.returncode == 0 and "survived" in ok.stdout, ok.stderr
    for name in ABORTING[:4]:  # a few, in subprocesses: each would kill this test process
        r = _probe(name)
        assert r.returncode == -signal.SIGABRT, (name, r.returncode, r.stderr[-300:])


def _aircraft_variant(tmp_path, old, new, name="variant.toml"):
    text = G5K.read_text()
    assert old in text
    p = tmp_path / name
    p.write_text(text.replace(old, new))
    return p


def test_bad_property_name_is_rejected_before_jsbsim(tmp_path):
    p = _aircraft_variant(tmp_path, '"velocities/p-rad_sec"', '"velocities/p rad_sec"')
    with pytest.raises(ScenarioError, match=r"jsbsim\.outputs\.p_radps\.property.*JSBSim property name"):
        JSBSimPlant(p, DT)


def test_mistyped_property_is_an_error_not_a_silent_creation(tmp_path):
    p = _aircraft_variant(tmp_path, '"fcs/yaw-damper-enable"', '"fcs/yaw-damper-enabel"')
    with pytest.raises(ScenarioError, match=r"jsbsim\.set\[0\]\.property.*silently create"):
        JSBSimPlant(p, DT)


def test_unknown_model_and_missing_file_are_clear_errors(tmp_path):
    p = _aircraft_variant(tmp_path, 'model = "global5000"', 'model = "global9000"')
    with pytest.raises(ScenarioError, match=r"jsbsim\.model.*JSBSim said: .*global9000"):
        JSBSimPlant(p, DT)
    with pytest.raises(ScenarioError, match="an existing JSBSim aircraft file"):
        load_aircraft(tmp_path / "nope.toml")
    with pytest.raises(ScenarioError, match="plant.aircraft"):
        run_scenario(ROLL, ["plant.aircraft=no_such_aircraft"])


def test_untrimmable_condition_names_the_condition_and_jsbsim_message(tmp_path):
    p = _aircraft_variant(tmp_path, "mach = 0.78", "mach = 3.5")
    with pytest.raises(ScenarioError) as info:
        JSBSimPlant(p, DT)
    msg = str(info.value)
    assert "jsbsim.trim" in msg and "Mach 3.5" in msg and "9144 m" in msg and "Trim Failed" in msg


def test_two_airspeeds_are_rejected(tmp_path):
    p = _aircraft_variant(tmp_path, "mach = 0.78", "mach = 0.78\nvcas_mps = 130.0")
    with pytest.raises(ScenarioError, match="exactly one airspeed"):
        load_aircraft(p)


def test_nan_command_ends_with_its_message(g5k):
    g5k.reset()
    with pytest.raises(PlantLimit, match="input da_nd = nan is not finite"):
        g5k.step([math.nan, 0.0])


# ---------------------------------------------------------------- safety stops in closed loop
@pytest.mark.parametrize("old,new,words", [
    ("altitude_floor_m = 6096.0", "altitude_floor_m = 9143.9", "below the floor 9143.9 m"),
    ("max_bank_rad = 1.3", "max_bank_rad = 0.2", "bank angle |phi|"),
])
def test_limits_stop_the_run_with_reason_and_time(tmp_path, old, new, words):
    p = _aircraft_variant(tmp_path, old, new)
    out = run_scenario(ROLL, [f"plant.aircraft={p}", "run.t_final_s=4.0"])
    s = out.summary
    assert s["status"] == "stopped", s
    assert words in s["reason"] and s["reason"].startswith("PlantLimit: jsbsim:global5000")
    assert 0.5 < s["t_stop_s"] < 4.0
    assert f"at t = {s['t_stop_s']:.4f} s" in s["reason"]
    # the log is kept: every complete row up to the step whose advance crossed the limit
    assert len(out.log) >= 100 and out.log["t_s"].iloc[-1] == pytest.approx(s["t_stop_s"], abs=1e-12)
    if "bank" in words:
        assert np.max(np.abs(out.log["phi_rad"])) <= 0.2


def test_a_limit_property_that_is_no_output_is_read_and_checked(tmp_path, g5k):
    """Each property is read once per step: the three limit properties are taken from the outputs' raw values
    where they are outputs, and read beside them where they are not.  Here the load factor is no output.
    Oracles: the shipped aircraft (which logs it) gives the other outputs bit for bit over the same inputs,
    and a load-factor floor above level flight (1 g) stops the first step with the load factor JSBSim holds
    (``fdm[...]``, read directly).  Catches a limit read from the wrong place of the read list, and an extra
    read left in the outputs."""
    p = _aircraft_variant(tmp_path, 'nz_g = { property = "accelerations/Nz", doc = "normal load factor, +1 in '
                          'level flight" }\n', "")
    lean = JSBSimPlant(p, DT)
    assert "nz_g" not in lean.output_names and len(lean.output_names) == len(g5k.output_names) - 1
    inputs = [[0.02 * math.sin(0.05 * k), 0.01] for k in range(60)]
    full, ours = _run(g5k, inputs), _run(lean, inputs)
    keep = [g5k.output_names.index(n) for n in lean.output_names]
    assert ours.tobytes() == full[:, keep].tobytes()
    tight_file = tmp_path / "tight.toml"
    tight_file.write_text(p.read_text().replace("min_load_factor = -0.5", "min_load_factor = 1.2"))
    tight = JSBSimPlant(tight_file, DT)
    assert "nz_g" not in tight.output_names
    with pytest.raises(PlantLimit, match="load factor .* g below the limit 1.2 g") as err:
        tight.step([0.0, 0.0])
    nz = tight.fdm["accelerations/Nz"]
    assert nz < 1.2 and f"load factor {nz:.4f} g" in str(err.value)


# ---------------------------------------------------------------- closed loop, scenarios
@pytest.mark.parametrize("path", [ROLL, YAW])
def test_closed_loop_steps_meet_the_issue_target(path):
    """Issue 4: max_error_pct <= 5 % after the transient, surface commands inside limits, no chattering."""
    out = run_scenario(path)
    s = out.summary
    assert s["status"] == "ok", s["reason"]
    for name, m in s["channels"].items():
        assert m["max_error_pct"] <= 5.0, (name, m["max_error_pct"])
        assert m["chatter_index"] <= 1.5, (name, m["chatter_index"])
        assert m["max_abs_u"] < 0.5  # the actuator position limit; JSBSim's range is -1..1
    # the commanded channel did move: a step of 10 deg/s in p, or 2 deg/s in r
    assert np.max(np.abs(out.log["p_radps" if path == ROLL else "r_radps"])) > (0.17 if path == ROLL else 0.034)


def test_substeps_equal_jsbsim_run_at_the_finer_step():
    """A plant at 2 dt with 2 substeps is the plant at dt with each input held twice (same bits)."""
    fine = JSBSimPlant(G5K, DT)
    coarse = JSBSimPlant(G5K, 2 * DT, substeps=2)
    inputs = [[0.03 * math.sin(0.1 * k), 0.01] for k in range(60)]
    a = _run(fine, [d for d in inputs for _ in range(2)])[::2]
    b = _run(coarse, inputs)
    assert np.array_equal(a, b)


def test_import_does_not_load_jsbsim_and_nothing_is_written_outside_temp(tmp_path):
    code = "import sys, flightmfsmc, flightmfsmc.scenario, flightmfsmc.linearize; print('jsbsim' in sys.modules)"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.stdout.strip() == "False", r.stderr
    import jsbsim

    root = jsbsim.get_default_root_dir()
    before = {p: set(os.listdir(p)) for p in (root, os.path.join(root, "aircraft", "global5000"))}
    cwd = os.getcwd()
    os.chdir(tmp_path)
    try:
        plant = JSBSimPlant(G5K, DT)
        for _ in range(10):
            plant.step([0.0, 0.0])
    finally:
        os.chdir(cwd)
    assert os.listdir(tmp_path) == []
    assert {p: set(os.listdir(p)) for p in before} == before
    # JSBSim's own output file (global5000 has an <output> directive) went to the plant's temporary directory
    tmp = os.path.realpath(tempfile.gettempdir())
    assert os.path.commonpath([os.path.realpath(plant.output_dir), tmp]) == tmp
    assert os.listdir(plant.output_dir) == ["global5000.csv"]


def test_shipped_linearization_file_is_what_linearize_writes_today():
    """aircraft/global5000_lateral.toml is derived data: regenerating it must give the same model."""
    from flightmfsmc.plants.linear import load_linear_model

    shipped = load_linear_model(G5K.parent / "global5000_lateral.toml")
    fresh = linearize(G5K)          # the CLI's default step, as used to write the file
    for k in ("A", "B", "C", "D"):
        # same JSBSim version and recipe: identical here (repr round-trips); 1e-9 of max|M| allows
        # for another machine's libm in the trim iterations
        np.testing.assert_allclose(shipped[k], fresh[k], rtol=0, atol=1e-9 * np.abs(shipped[k]).max(), err_msg=k)
    assert shipped["states"] == fresh["states"] and shipped["inputs"] == fresh["inputs"]


def test_limit_from_plant_caps_a_limit_at_the_travel_and_keeps_a_tighter_one():
    """actuator.limit_from_plant caps each position limit at the plant's travel from the trim point: a limit of
    0.01 (tighter) is kept, one of 10 (looser) becomes the travel.  Oracle: the plant's own input_travel()."""
    from conftest import SCENARIOS
    from flightmfsmc import scenario as scn

    for given in (0.01, 10.0):
        cfg, path = scn.load(SCENARIOS / "jsbsim" / "global5000_roll_step.toml",
                             ["actuator.limit_from_plant=true", f"actuator.position_limit={given}", "run.t_final_s=0.1"])
        setup = scn.build(cfg, path)
        travel = setup.plant.input_travel()
        assert all(0.01 < v < 10.0 for v in travel.values())
        for name, a in zip(setup.plant.input_names, setup.actuators):
            assert a.position_limit == min(given, travel[name])
