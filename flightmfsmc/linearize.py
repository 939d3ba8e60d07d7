"""Lateral-directional linear models of JSBSim aircraft, their TOML files and their open-loop modes.

Owns :func:`linearize` (trim a JSBSim aircraft file and slice JSBSim's own
linearization into the lateral model: states beta, p, r, phi; inputs aileron
and rudder; outputs the states plus pdot, rdot, in the plant's sign
convention), :func:`write_linear_model_toml` (the format of
``aircraft/thesis_lateral.toml``, read back by
:func:`flightmfsmc.plants.linear.load_linear_model`) and
:func:`open_loop_modes` (Dutch roll, roll mode, spiral from the eigenvalues
of ``A``).  It must not import ``jsbsim``: the JSBSim calls live in
:mod:`flightmfsmc.plants.jsbsim_plant`.  It must not parse command lines.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .plants import jsbsim_plant

__all__ = ["DEFAULT_DT_S", "linearize", "open_loop_modes", "format_modes", "write_linear_model_toml"]


DEFAULT_DT_S = 1.0 / 120.0


def linearize(aircraft_path, dt=DEFAULT_DT_S):
    """Trim a JSBSim aircraft and return its lateral-directional linear model.

    Parameters
    ----------
    aircraft_path : str or Path
        JSBSim aircraft file (``[jsbsim]`` table, e.g. ``aircraft/global5000.toml``).
    dt : float
        JSBSim step while trimming (s); the model is continuous-time.

    Returns
    -------
    dict
        The keys of :func:`~flightmfsmc.plants.linear.load_linear_model`:
        ``A`` (4 x 4, 1/s), ``B`` (4 x m, rad/s^2 per unit normalized command
        in the rows of p and r), ``C`` (6 x 4), ``D`` (6 x m), ``states``
        (``beta_rad, p_radps, r_radps, phi_rad``), ``inputs`` (e.g. ``da_nd,
        dr_nd``), ``outputs`` (the states, ``pdot_radps2, rdot_radps2``),
        ``x0`` (zeros), ``name``, ``description``, ``source``; and ``trim``
        (trim point, SI), ``condition`` (str), ``modes``
        (:func:`open_loop_modes`), ``jsbsim`` (JSBSim's full matrices and
        names, its own sign conventions).

    Raises
    ------
    flightmfsmc.errors.ScenarioError
        Missing or bad aircraft file, unknown model, trim failure.
    """
    ac = jsbsim_plant.load_aircraft(aircraft_path)
    lin = jsbsim_plant.jsbsim_linearization(ac, dt)
    lat = jsbsim_plant.lateral_model(lin, ac)
    flipped = [n for n, s in zip(lat["inputs"], lat["signs"]) if s < 0]
    model = {
        "A": lat["A"], "B": lat["B"], "C": lat["C"], "D": lat["D"], "states": lat["states"],
        "inputs": lat["inputs"], "outputs": lat["outputs"], "x0": np.zeros(4),
        "name": f"{ac['model']}_lateral",
        "description": f"Lateral-directional linearization of JSBSim {ac['model']}: {lin['condition']}",
        "source": (f"jsbsim.FGLinearization at the trim point of {Path(aircraft_path).name} "
                   f"(flightmfsmc.linearize, dt {dt:g} s)"),
        "path": str(aircraft_path),
        "trim": lin["trim"], "condition": lin["condition"], "modes": open_loop_modes(lat["A"]),
        "jsbsim": {k: lin[k] for k in ("A", "B", "C", "D", "x_names", "x_units", "u_names", "u_units")},
        "sign_note": ("inputs are normalized command increments on the trim commands; "
                      + (f"sign flipped at the JSBSim boundary for {', '.join(flipped)} (JSBSim +rudder gives -r), "
                         "so those columns of B are -1 x JSBSim's" if flipped else "no input sign is flipped")),
    }
    return model


def open_loop_modes(A):
    """Open-loop lateral-directional modes from the eigenvalues of ``A`` (x = beta, p, r, phi).

    The complex pair is the Dutch roll; of the real eigenvalues the fastest is
    the roll mode and the slowest the spiral.

    Parameters
    ----------
    A : array_like
        4 x 4 state matrix (1/s).

    Returns
    -------
    dict
        ``eigenvalues`` (list of complex, 1/s), ``dutch_roll_wn_radps``,
        ``dutch_roll_zeta``, ``roll_tau_s`` (``-1/lambda``),
        ``spiral_eigenvalue_ps``, ``spiral_tau_s`` (``-1/lambda``, negative when
        unstable), ``spiral_stable`` (bool), ``spiral_time_to_double_s``
        (``ln 2 / lambda`` when unstable, else ``None``),
        ``spiral_time_to_half_s`` (``ln 2 / -lambda`` when stable, else
        ``None``).  Entries are ``None`` when ``A`` has no such mode.
    """
    A = np.asarray(A, dtype=float)
    if A.shape != (4, 4):
        raise ValueError(f"A must be 4 x 4 (beta, p, r, phi), got shape {A.shape}")
    ev = np.linalg.eigvals(A)
    out = {"eigenvalues": [complex(v) for v in ev], "dutch_roll_wn_radps": None, "dutch_roll_zeta": None,
           "roll_tau_s": None, "spiral_eigenvalue_ps": None, "spiral_tau_s": None, "spiral_stable": None,
           "spiral_time_to_double_s": None, "spiral_time_to_half_s": None}
    cplx = [v for v in ev if v.imag > 1e-9]
    real = sorted((float(v.real) for v in ev if abs(v.imag) <= 1e-9), key=abs)
    if cplx:
        v = cplx[0]
        wn = abs(v)
        out["dutch_roll_wn_radps"] = float(wn)
        out["dutch_roll_zeta"] = float(-v.real / wn)
    if len(real) >= 2:
        spiral, roll = real[0], real[-1]
        out["roll_tau_s"] = -1.0 / roll if roll != 0 else math.inf
        out["spiral_eigenvalue_ps"] = spiral
        out["spiral_tau_s"] = -1.0 / spiral if spiral != 0 else math.inf
        out["spiral_stable"] = spiral < 0
        if spiral > 0:
            out["spiral_time_to_double_s"] = math.log(2.0) / spiral
        elif spiral < 0:
            out["spiral_time_to_half_s"] = math.log(2.0) / -spiral
    return out


def format_modes(modes):
    """The modes of :func:`open_loop_modes` as printable lines."""
    lines = []
    if modes["dutch_roll_wn_radps"] is not None:
        lines.append(f"Dutch roll: wn = {modes['dutch_roll_wn_radps']:.4f} rad/s, zeta = {modes['dutch_roll_zeta']:.4f}")
    if modes["roll_tau_s"] is not None:
        lines.append(f"roll mode: tau = {modes['roll_tau_s']:.4f} s")
    if modes["spiral_eigenvalue_ps"] is not None:
        lam = modes["spiral_eigenvalue_ps"]
        if modes["spiral_time_to_double_s"] is not None:
            lines.append(f"spiral: unstable, lambda = {lam:.5f} 1/s, time to double = "
                         f"{modes['spiral_time_to_double_s']:.1f} s")
        elif modes["spiral_time_to_half_s"] is not None:
            lines.append(f"spiral: stable, lambda = {lam:.5f} 1/s, tau = {modes['spiral_tau_s']:.1f} s, "
                         f"time to half = {modes['spiral_time_to_half_s']:.1f} s")
        else:
            lines.append("spiral: neutral (lambda = 0)")
    return lines


def _toml_str(s):
    s = str(s)
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'


def _toml_matrix(M):
    M = np.atleast_2d(np.asarray(M, dtype=float))
    rows = ["  [" + ", ".join(repr(float(v)) for v in row) + "]," for row in M]
    return "[\n" + "\n".join(rows) + "\n]"


def write_linear_model_toml(model, path):
    """Write a linear model in the format of ``aircraft/thesis_lateral.toml``.

    Numbers are written with ``repr`` so that
    :func:`~flightmfsmc.plants.linear.load_linear_model` reads them back
    bit-identical.  The trim point and the open-loop modes, when the model has
    them (:func:`linearize`), go into comments and the ``notes`` string.

    Parameters
    ----------
    model : dict
        ``A, B`` (required), ``C, D, x0`` (optional), ``states, inputs,
        outputs`` (lists of names with units), ``name, description, source``.
    path : str or Path
        File to write (its folder is created).

    Returns
    -------
    Path
        The file written.
    """
    path = Path(path)
    A = np.atleast_2d(np.asarray(model["A"], dtype=float))
    B = np.atleast_2d(np.asarray(model["B"], dtype=float))
    n, m = A.shape[0], B.shape[1]
    states, inputs, outputs = list(model["states"]), list(model["inputs"]), list(model["outputs"])
    if A.shape != (n, n) or B.shape != (n, m) or len(states) != n or len(inputs) != m:
        raise ValueError(f"inconsistent model: A {A.shape}, B {B.shape}, {len(states)} states, {len(inputs)} inputs")
    for label, names in (("states", states), ("inputs", inputs), ("outputs", outputs)):
        if not all(isinstance(s, str) and s.isidentifier() for s in names):
            raise ValueError(f"{label} must be identifier strings, got {names}")
    modes = model.get("modes")
    notes = []
    if model.get("condition"):
        notes.append(f"Trim: {model['condition']}.")
    if model.get("trim"):
        t = model["trim"]
        notes.append("Trim point: " + ", ".join(f"{k} = {v:.6g}" for k, v in t.items() if isinstance(v, float))
                     + "; trim commands " + ", ".join(f"{k} = {v:.6g}" for k, v in t.get("commands", {}).items())
                     + ".")
    if model.get("sign_note"):
        notes.append(model["sign_note"][0].upper() + model["sign_note"][1:] + ".")
    if modes:
        notes.append("Open-loop modes: " + "; ".join(format_modes(modes)) + ".")
    if model.get("notes"):
        notes.append(str(model["notes"]))
    lines = [f"# Linear model {model.get('name', path.stem)}, written by flightmfsmc.linearize.write_linear_model_toml.",
             "# Format: that of aircraft/thesis_lateral.toml (read by flightmfsmc.plants.linear.load_linear_model)."]
    lines += [f"# {s}" for s in notes]
    lines += ["[model]",
              f"name = {_toml_str(model.get('name', path.stem))}",
              f"description = {_toml_str(model.get('description', ''))}",
              f"source = {_toml_str(model.get('source', ''))}",
              "states = [" + ", ".join(_toml_str(s) for s in states) + "]",
              "inputs = [" + ", ".join(_toml_str(s) for s in inputs) + "]",
              "outputs = [" + ", ".join(_toml_str(s) for s in outputs) + "]",
              f"A = {_toml_matrix(A)}",
              f"B = {_toml_matrix(B)}"]
    if model.get("C") is not None:
        lines.append(f"C = {_toml_matrix(model['C'])}")
    if model.get("D") is not None:
        lines.append(f"D = {_toml_matrix(model['D'])}")
    if model.get("x0") is not None:
        lines.append("x0 = [" + ", ".join(repr(float(v)) for v in np.asarray(model["x0"], dtype=float)) + "]")
    if notes:
        lines.append(f"notes = {_toml_str(' '.join(notes))}")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n")
    return path
