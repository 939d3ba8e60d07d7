"""A trimmed JSBSim instance, its trim point, and JSBSim's linearization at that point.

Owns :func:`new_trimmed_fdm` (a fresh ``FGFDMExec`` for every reset: debug off, output directed,
the derived copy loaded when the aircraft has edits, every configured property checked to exist,
initial conditions, gear up, engines running, full trim), :func:`trim_values`,
:func:`jsbsim_linearization` (``jsbsim.FGLinearization``), :func:`guarded_linearization` (the same
in a child process with a time limit, cached per process; the child runs
:func:`linearization_worker_main`, imported by this module's path) and :func:`lateral_model`.  It
must not know about the Plant protocol, controllers or scenario files, and must not import
:mod:`flightmfsmc.plants.jsbsim_plant`, which builds on it.
"""
from __future__ import annotations

import math
import os
import tempfile
from pathlib import Path

import numpy as np

from ..errors import ScenarioError
from .jsbsim_aircraft_file import FT_PER_M, KT_PER_MPS, check_property_name, describe_condition, load_aircraft
from .jsbsim_boundary import Captured, has_property, import_jsbsim
from .jsbsim_derive import derive_model

__all__ = ["new_trimmed_fdm", "trim_values", "jsbsim_linearization", "LINEARIZATION_TIMEOUT_S",
           "guarded_linearization", "linearization_worker_main", "lateral_model"]

# JSBSim's linearization names the command inputs and states; these map them to properties.
_LIN_INPUT_OF = {"fcs/throttle-cmd-norm": "ThtlCmd", "fcs/aileron-cmd-norm": "DaCmd",
                 "fcs/elevator-cmd-norm": "DeCmd", "fcs/rudder-cmd-norm": "DrCmd"}
_LIN_STATE_OF = {"aero/beta-rad": "Beta", "velocities/p-rad_sec": "P", "velocities/r-rad_sec": "R",
                 "attitude/phi-rad": "Phi"}


def new_trimmed_fdm(ac, dt, output_dir, jsbsim_output=False):
    """Build a fresh ``FGFDMExec`` for aircraft ``ac``, set up and trimmed.

    The recipe measured on jsbsim 1.3.3: debug off, ``set_dt`` before
    ``load_model``, output directed to ``output_dir`` (and disabled unless
    ``jsbsim_output``), the model loaded from its derived copy in
    ``output_dir`` when the aircraft has ``[[jsbsim.patch]]`` edits
    (:func:`derive_model`; the record goes to ``ac["derived"]``, ``None``
    for the model as shipped), every configured property checked to exist, the
    ``[[jsbsim.set]]`` properties written, the initial conditions set in the
    order altitude, airspeed, beta/gamma/phi, heading, then ``run_ic``, gear up,
    engines running and ``do_trim(1)``.

    Parameters
    ----------
    ac : dict
        Validated aircraft (:func:`load_aircraft`).
    dt : float
        JSBSim step (s).
    output_dir : str or Path
        Where JSBSim may write its output files.
    jsbsim_output : bool
        Keep the model's own ``<output>`` directives enabled.

    Returns
    -------
    jsbsim.FGFDMExec

    Raises
    ------
    ScenarioError
        Unknown model, a configured property the model does not have, or a
        trim failure (the message names the aircraft, the condition and what
        JSBSim said).
    """
    jsbsim = import_jsbsim()
    file = ac.get("path")
    with Captured() as log:
        derived = derive_model(ac, output_dir) if ac.get("patch") else None
        ac["derived"] = derived   # what was derived and how (None: the installed model as shipped)
        fdm = jsbsim.FGFDMExec(jsbsim.get_default_root_dir())
        fdm.set_debug_level(0)
        fdm.set_output_path(str(output_dir))
        fdm.set_dt(float(dt))
        blame, copy_note = "jsbsim.trim", ""
        if derived is not None:
            fdm.set_aircraft_path(derived["aircraft_path"])
            blame = "jsbsim.patch"
            copy_note = (f" (the model is the derived copy {derived['derived']} made by jsbsim.patch[0.."
                         f"{len(derived['patches']) - 1}]: check those edits)")
        try:
            loaded, raised = fdm.load_model(ac["model"]), ""
        except Exception as exc:  # noqa: BLE001  (jsbsim's own exception types, e.g. on a bad inserted element)
            loaded, raised = False, f"load_model raised {type(exc).__name__}: {exc}; "
        if not loaded:
            if derived is not None:
                raise ScenarioError(file, "jsbsim.patch", f"edits after which JSBSim still loads the model"
                                    f"{copy_note}; {raised}JSBSim said: {log.said()}", ac["model"])
            raise ScenarioError(file, "jsbsim.model", "a JSBSim model shipped with the jsbsim package "
                                f"(a folder of {Path(jsbsim.get_default_root_dir()) / 'aircraft'}); {raised}"
                                f"JSBSim said: {log.said()}", ac["model"])
        if not jsbsim_output:
            fdm.disable_output()
        _check_properties_exist(fdm, ac, file)
        for s in ac["set"]:
            fdm[s["property"]] = s["value"]
        t = ac["trim"]
        fdm["ic/h-sl-ft"] = t["altitude_m"] * FT_PER_M
        if t["mach"] > 0:
            fdm["ic/mach"] = t["mach"]
        elif t["vcas_mps"] > 0:
            fdm["ic/vc-kts"] = t["vcas_mps"] * KT_PER_MPS
        else:
            fdm["ic/vt-fps"] = t["vtas_mps"] * FT_PER_M
        fdm["ic/beta-rad"] = 0.0
        fdm["ic/gamma-rad"] = t["gamma_rad"]
        fdm["ic/phi-rad"] = 0.0
        fdm["ic/psi-true-rad"] = t["heading_rad"]  # last: setting beta with IC airspeed 0 resets the heading
        try:
            ic_ok, said = fdm.run_ic(), ""
        except Exception as exc:  # noqa: BLE001  (e.g. a property an inserted element names does not exist)
            ic_ok, said = False, f"{type(exc).__name__}: {exc}; "
        if not ic_ok:
            raise ScenarioError(file, blame, f"initial conditions JSBSim accepts ({describe_condition(ac)})"
                                f"{copy_note}; JSBSim said: {said}{log.said()}")
        if t["gear_up"]:
            fdm["gear/gear-cmd-norm"] = 0.0
        fdm["propulsion/set-running"] = -1
        try:
            fdm.do_trim(1)
        except jsbsim.TrimFailureError as exc:
            raise ScenarioError(file, "jsbsim.trim", f"a condition JSBSim can trim (full trim, do_trim(1)): "
                                f"{describe_condition(ac)} failed with '{exc}'{copy_note}; JSBSim said: "
                                f"{log.said()}") from None
        except Exception as exc:  # noqa: BLE001  (jsbsim's other exception types)
            raise ScenarioError(file, blame, f"a model JSBSim can trim ({describe_condition(ac)}){copy_note}; "
                                f"do_trim(1) raised {type(exc).__name__}: {exc}; JSBSim said: {log.said()}") from None
    return fdm


def _check_properties_exist(fdm, ac, file):
    """Every configured property must exist on the loaded model: writing a mistyped one would create it."""
    wanted = [(f"jsbsim.inputs.{n}.cmd_property", i["cmd_property"]) for n, i in ac["inputs"].items()]
    wanted += [(f"jsbsim.outputs.{n}.property", o["property"]) for n, o in ac["outputs"].items()]
    wanted += [(f"jsbsim.set[{i}].property", s["property"]) for i, s in enumerate(ac["set"])]
    wanted += [(f"jsbsim.limits.{k}", ac["limits"][k])
               for k in ("altitude_property", "load_factor_property", "bank_property")]
    for key, name in wanted:
        check_property_name(name, file, key)  # never pass an unchecked name to JSBSim
        if not has_property(fdm, name):
            raise ScenarioError(file, key, f"a property of JSBSim model '{ac['model']}' (it has none of this name; "
                                "writing it would silently create it)", name)


def trim_values(fdm, ac):
    """Trim point of a trimmed instance, in SI units and normalized commands.

    Returns
    -------
    dict
        ``commands`` (command property -> trim value, normalized), and
        ``alpha_rad``, ``theta_rad``, ``vtas_mps``, ``mach``, ``altitude_m``,
        ``pitch_trim_nd``, ``throttle_nd`` (first engine).
    """
    out = {"commands": {i["cmd_property"]: float(fdm[i["cmd_property"]]) for i in ac["inputs"].values()}}
    for key, prop, scale in (("alpha_rad", "aero/alpha-rad", 1.0), ("theta_rad", "attitude/theta-rad", 1.0),
                             ("vtas_mps", "velocities/vt-fps", 0.3048), ("mach", "velocities/mach", 1.0),
                             ("altitude_m", "position/h-sl-meters", 1.0),
                             ("pitch_trim_nd", "fcs/pitch-trim-cmd-norm", 1.0),
                             ("throttle_nd", "fcs/throttle-cmd-norm[0]", 1.0)):
        out[key] = float(fdm[prop]) * scale if has_property(fdm, prop) else math.nan
    return out


def jsbsim_linearization(ac, dt=1.0 / 120.0):
    """JSBSim's own linearization (``jsbsim.FGLinearization``) at the trim point of ``ac``.

    Built on a throw-away trimmed instance (the linearization leaves its dt at
    0; it is set back all the same).  Matrices are in JSBSim's units and sign
    conventions (commands normalized, no sign flips).

    Parameters
    ----------
    ac : dict or str or Path
        Validated aircraft, or the path of its file.
    dt : float
        JSBSim step (s) used while trimming.

    Returns
    -------
    dict
        ``A, B, C, D`` (ndarrays), ``x_names, x_units, u_names, u_units,
        y_names, y_units`` (lists of str), ``x0, u0`` (ndarrays), ``trim``
        (:func:`trim_values`), ``condition`` (str), ``aircraft`` (the
        validated aircraft dict) and ``derived`` (:func:`derive_model`'s record
        of the throw-away copy, already removed; ``None`` without patches).
    """
    if not isinstance(ac, dict):
        ac = load_aircraft(ac)
    jsbsim = import_jsbsim()
    with tempfile.TemporaryDirectory(prefix="flightmfsmc-jsbsim-") as tmp:
        work = dict(ac)   # its "derived" record points into tmp: keep it off the caller's aircraft (a plant's)
        fdm = new_trimmed_fdm(work, dt, tmp)
        trim = trim_values(fdm, ac)
        with Captured():
            lin = jsbsim.FGLinearization(fdm)
        fdm.set_dt(float(dt))
        out = {"A": np.array(lin.system_matrix, dtype=float), "B": np.array(lin.input_matrix, dtype=float),
               "C": np.array(lin.output_matrix, dtype=float), "D": np.array(lin.feedforward_matrix, dtype=float),
               "x_names": list(lin.x_names), "x_units": list(lin.x_units), "u_names": list(lin.u_names),
               "u_units": list(lin.u_units), "y_names": list(lin.y_names), "y_units": list(lin.y_units),
               "x0": np.array(lin.x0, dtype=float), "u0": np.array(lin.u0, dtype=float), "trim": trim,
               "condition": describe_condition(ac), "aircraft": ac, "derived": work.get("derived")}
        del lin, fdm
    return out


#: seconds a linearization may take in its child process before it is given up (FGLinearization can hang,
#: e.g. at a trim point that is not an equilibrium, and it holds the GIL, so it cannot be interrupted in-process)
LINEARIZATION_TIMEOUT_S = 30.0
_LINEARIZATIONS = {}     # (aircraft, dt) -> linearization dict, per process


def _linearization_key(ac, dt):
    import json

    return json.dumps({k: v for k, v in ac.items() if k != "derived"}, sort_keys=True, default=str), float(dt)


def guarded_linearization(ac, dt=1.0 / 120.0, timeout_s=None):
    """:func:`jsbsim_linearization` in a child process with a time limit, cached per process.

    Raises
    ------
    ValueError
        The linearization failed or did not finish in ``timeout_s`` (default
        :data:`LINEARIZATION_TIMEOUT_S`); the message says which.
    """
    import json
    import subprocess
    import sys

    key = _linearization_key(ac, dt)
    if key in _LINEARIZATIONS:
        hit = _LINEARIZATIONS[key]
        if isinstance(hit, ValueError):
            raise ValueError(str(hit))    # a failure is remembered too: it would take as long again
        return hit
    timeout = LINEARIZATION_TIMEOUT_S if timeout_s is None else timeout_s
    job = json.dumps({"aircraft": {k: v for k, v in ac.items() if k != "derived"}, "dt": float(dt)}, default=str)
    code = "from flightmfsmc.plants.jsbsim_trim import linearization_worker_main as m; m()"
    try:
        r = subprocess.run([sys.executable, "-c", code], input=job, capture_output=True, text=True, timeout=timeout,
                           env=dict(os.environ, JSBSIM_DEBUG="0"))
    except subprocess.TimeoutExpired:
        err = ValueError(f"JSBSim's linearization of {ac['model']} did not finish in {timeout:g} s (FGLinearization "
                         "can hang at a trim point that is not an equilibrium)")
        _LINEARIZATIONS[key] = err
        raise err from None
    if r.returncode != 0 or not r.stdout.strip():
        last = (r.stderr.strip().splitlines() or ["no message"])[-1]
        err = ValueError(f"JSBSim's linearization of {ac['model']} failed (exit code {r.returncode}): {last}")
        _LINEARIZATIONS[key] = err
        raise err
    d = json.loads(r.stdout)
    for k in ("A", "B", "C", "D", "x0", "u0"):
        d[k] = np.array(d[k], dtype=float)
    d["aircraft"] = ac
    _LINEARIZATIONS[key] = d
    return d


def linearization_worker_main():
    """Child-process side of :func:`guarded_linearization`: a JSON job on stdin, the matrices on stdout."""
    import json
    import sys

    job = json.loads(sys.stdin.read())
    d = jsbsim_linearization(job["aircraft"], job["dt"])
    out = {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in d.items() if k not in ("aircraft",)}
    sys.stdout.write(json.dumps(out, default=str))


def lateral_model(lin, ac=None):
    """Lateral-directional model (beta, p, r, phi; the aircraft's lateral inputs) from :func:`jsbsim_linearization`.

    Inputs and outputs are in the plant's conventions: each input column of
    ``B`` is multiplied by the input's ``sign``, so the model and
    :class:`JSBSimPlant` see the same sign; output names are the aircraft's
    names for the properties (standard names where it has none).

    Returns
    -------
    dict
        ``A`` (4 x 4), ``B`` (4 x m), ``C`` (6 x 4), ``D`` (6 x m), ``states``,
        ``inputs``, ``outputs`` (names with units), ``signs`` (per input).
    """
    ac = ac or lin["aircraft"]
    names = {o["property"]: n for n, o in ac["outputs"].items() if o["scale"] == 1.0}
    std = {"aero/beta-rad": "beta_rad", "velocities/p-rad_sec": "p_radps", "velocities/r-rad_sec": "r_radps",
           "attitude/phi-rad": "phi_rad", "accelerations/pdot-rad_sec2": "pdot_radps2",
           "accelerations/rdot-rad_sec2": "rdot_radps2"}
    props = ["aero/beta-rad", "velocities/p-rad_sec", "velocities/r-rad_sec", "attitude/phi-rad"]
    xi = [lin["x_names"].index(_LIN_STATE_OF[p]) for p in props]
    inputs, ui, signs = [], [], []
    for name, inp in ac["inputs"].items():
        u = _LIN_INPUT_OF.get(inp["cmd_property"])
        if u in ("DaCmd", "DrCmd"):
            inputs.append(name)
            ui.append(lin["u_names"].index(u))
            signs.append(inp["sign"])
    if not inputs:
        raise ValueError(f"aircraft {ac['model']} has no aileron or rudder input to linearize")
    A = lin["A"][np.ix_(xi, xi)]
    B = lin["B"][np.ix_(xi, ui)] * np.array(signs)
    C = np.vstack([np.eye(4), A[1:3]])
    D = np.vstack([np.zeros((4, len(ui))), B[1:3]])
    outputs = [names.get(p, std[p]) for p in props + ["accelerations/pdot-rad_sec2", "accelerations/rdot-rad_sec2"]]
    return {"A": A, "B": B, "C": C, "D": D, "states": [names.get(p, std[p]) for p in props], "inputs": inputs,
            "outputs": outputs, "signs": signs}
