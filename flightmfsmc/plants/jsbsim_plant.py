"""The JSBSim nonlinear aircraft as a plant: :class:`JSBSimPlant` and its ``[plant]`` table.

Owns :class:`JSBSimPlant` (controller increments on top of the trim commands, sign flips at the
boundary, outputs in SI units read through cached property nodes, safety limits raised as
:class:`~flightmfsmc.errors.PlantLimit`, JSBSim's own turbulence, the effectiveness at trim from
the linearization), the plant's :data:`SCHEMA`, :func:`from_config` and :func:`plant_for`.  The
aircraft file, the JSBSim boundary, the derived XML copies and the trim and linearization are the
modules :mod:`~flightmfsmc.plants.jsbsim_aircraft_file`, :mod:`~flightmfsmc.plants.jsbsim_boundary`,
:mod:`~flightmfsmc.plants.jsbsim_derive` and :mod:`~flightmfsmc.plants.jsbsim_trim`, whose public
names this module re-exports (code and tests import them from here).  It must not know about
controllers, command filters or scenario files beyond its ``[plant]`` table, and it never writes
into the installed jsbsim package (JSBSim output goes to a temporary or user-given directory).
"""
from __future__ import annotations

import math
import tempfile
from pathlib import Path

from ..errors import PlantLimit, ScenarioError
from ..schema import Field
from .jsbsim_aircraft_file import (AIRCRAFT_SCHEMA, FT_PER_M, KT_PER_MPS, PATCH_OPS, PATCH_PATH_RE, PATCH_PATH_RULE,
                                   PROPERTY_NAME_RE, PROPERTY_NAME_RULE, aircraft_from_table, check_property_name,
                                   describe_condition, is_property_name, load_aircraft)
from .jsbsim_boundary import has_property
from .jsbsim_derive import DERIVE_FORMAT, DERIVED_MANIFEST, derive_model
from .jsbsim_trim import (LINEARIZATION_TIMEOUT_S, guarded_linearization, jsbsim_linearization, lateral_model,
                          linearization_worker_main, new_trimmed_fdm, trim_values)

# the plant's names, then the names of the modules below it, as this module had them all
__all__ = ["FT_PER_M", "KT_PER_MPS", "PROPERTY_NAME_RE", "PROPERTY_NAME_RULE", "is_property_name",
           "check_property_name", "PATCH_OPS", "PATCH_PATH_RE", "PATCH_PATH_RULE", "DERIVED_MANIFEST",
           "DERIVE_FORMAT", "AIRCRAFT_SCHEMA", "load_aircraft", "aircraft_from_table", "describe_condition",
           "derive_model", "new_trimmed_fdm", "trim_values", "jsbsim_linearization", "LINEARIZATION_TIMEOUT_S",
           "guarded_linearization", "linearization_worker_main", "lateral_model", "JSBSimPlant", "SCHEMA",
           "from_config", "plant_for"]

# JSBSim's linearization names its states; this maps the acceleration properties to the rates they drive.
_LIN_RATE_OF = {"accelerations/pdot-rad_sec2": "P", "accelerations/rdot-rad_sec2": "R"}


class JSBSimPlant:
    """A trimmed JSBSim aircraft on the Plant protocol.

    ``step(d)`` writes ``trim + sign * d`` (clipped to ``[cmd_min, cmd_max]``)
    to each input's JSBSim command property, runs JSBSim ``substeps`` times at
    ``dt / substeps`` and returns the configured outputs (SI units) read through
    cached property nodes.  An input held over the step shows in the
    accelerations (``pdot``) at the end of that step and in the rates (``p``)
    one step later (JSBSim integrates the rates rectangularly:
    ``p[k+1] = p[k] + dt pdot[k]`` with one substep).  Every ``reset`` builds a
    fresh ``FGFDMExec`` (``reset_to_initial_conditions`` is not deterministic,
    a second ``load_model`` crashes), so two runs are bit-identical.

    Parameters
    ----------
    aircraft : dict or str or Path
        Validated aircraft (:func:`load_aircraft`) or its file.
    dt : float
        Plant step (s).
    substeps : int
        JSBSim steps per plant step (JSBSim runs at ``substeps / dt`` Hz).
    output_dir : str or Path, optional
        Directory for JSBSim's own output files; when given, the model's
        ``<output>`` directives stay enabled.  Default: a temporary directory
        removed with the plant, output disabled.

    Attributes
    ----------
    trim : dict
        Trim point of the last reset (:func:`trim_values`).
    gains_time_varying : bool
        ``False``: :meth:`input_gain` is the effectiveness at the trim point.
    """

    def __init__(self, aircraft, dt, substeps=1, output_dir=None):
        if not (isinstance(substeps, int) and not isinstance(substeps, bool) and substeps >= 1):
            raise ValueError(f"substeps must be an integer >= 1, got {substeps!r}")
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be a positive number of seconds, got {dt!r}")
        self.aircraft = aircraft if isinstance(aircraft, dict) else load_aircraft(aircraft)
        ac = self.aircraft
        self.name = f"jsbsim:{ac['model']}"
        self.source = ac["source"]
        self.model_file = ac.get("path")
        self.dt = float(dt)
        self.substeps = substeps
        self.jsbsim_dt = self.dt / substeps
        self.input_names = tuple(ac["inputs"])
        self.output_names = tuple(ac["outputs"])
        # JSBSim's own rigid-body state (the names of its linearization, in SI)
        self.state_names = ("vt_mps", "alpha_rad", "theta_rad", "q_radps", "beta_rad", "phi_rad", "p_radps",
                            "psi_rad", "r_radps", "lat_rad", "lon_rad", "h_m")
        self.gains_time_varying = False
        self.condition = describe_condition(ac)
        if output_dir is None:
            self._tmp = tempfile.TemporaryDirectory(prefix="flightmfsmc-jsbsim-")
            self.output_dir, self.jsbsim_output = self._tmp.name, False
        else:
            self._tmp = None
            # absolute: JSBSim resolves a relative output path against its own root (inside the package)
            self.output_dir, self.jsbsim_output = str(Path(output_dir).resolve()), True
            Path(self.output_dir).mkdir(parents=True, exist_ok=True)
        self._gains = None
        lim = ac["limits"]
        self._floor, self._nmax, self._nmin = lim["altitude_floor_m"], lim["max_load_factor"], lim["min_load_factor"]
        self._bank = lim["max_bank_rad"]
        self.fdm = None
        self.turbulence = None
        self.reset()  # builds and trims once: a bad aircraft fails when the scenario is built

    #: JSBSim properties of the built-in turbulence (checked with hasNode on jsbsim 1.3.3)
    TURBULENCE_PROPERTIES = ("atmosphere/turb-type", "atmosphere/turbulence/milspec/severity",
                             "atmosphere/turbulence/milspec/windspeed_at_20ft_AGL-fps")
    #: the model's random seeds: FGFDMExec's generator and the turbulence's own (FGWinds)
    SEED_PROPERTIES = ("simulation/randomseed", "atmosphere/randomseed")
    #: gust outputs added with turbulence (the NED east component is the body lateral gust at heading 0, wings level)
    TURBULENCE_OUTPUTS = {"vgust_mps": {"property": "atmosphere/turb-east-fps", "scale": 0.3048,
                                        "doc": "turbulence velocity, NED east component"},
                          "pgust_radps": {"property": "atmosphere/p-turb-rad_sec", "scale": 1.0,
                                          "doc": "turbulence roll rate (body axes)"}}

    def set_turbulence(self, severity_index, windspeed_20ft_fps, turb_type=3, name=""):
        """Fly every run from the next ``reset`` on in JSBSim's own MIL-spec turbulence.

        After trimming (in calm air), ``reset(seed)`` writes ``seed`` to the
        model's random-seed properties (:data:`SEED_PROPERTIES`), then
        ``atmosphere/turb-type = turb_type`` (3: MIL-HDBK-1797 Dryden, 4: its
        Tustin form), the wind at 20 ft and the severity (probability-of-
        exceedance curve of MIL-F-8785C figure 7, 0 off .. 7).  The gusts are
        logged as the outputs ``vgust_mps`` and ``pgust_radps``.

        Parameters
        ----------
        severity_index : int
            ``atmosphere/turbulence/milspec/severity`` (3 light, 4 moderate, 6 severe).
        windspeed_20ft_fps : float
            Wind at 20 ft above ground (ft/s), for the low-altitude intensities.
        turb_type : int
            ``atmosphere/turb-type``.
        name : str
            Severity name, for logs.
        """
        if not (isinstance(severity_index, int) and 0 <= severity_index <= 7):
            raise ValueError(f"severity_index must be an integer 0..7, got {severity_index!r}")
        if turb_type not in (3, 4):
            raise ValueError(f"turb_type must be 3 (milspec) or 4 (tustin), got {turb_type!r}")
        for prop in self.TURBULENCE_PROPERTIES + tuple(o["property"] for o in self.TURBULENCE_OUTPUTS.values()):
            if not has_property(self.fdm, prop):
                raise ValueError(f"{self.name}: JSBSim has no property {prop} (turbulence needs it)")
        self.turbulence = {"severity_index": severity_index, "windspeed_20ft_fps": float(windspeed_20ft_fps),
                           "turb_type": turb_type, "name": name}
        for out, spec in self.TURBULENCE_OUTPUTS.items():
            self.aircraft["outputs"].setdefault(out, dict(spec))
        self.output_names = tuple(self.aircraft["outputs"])
        self.reset()

    def reset(self, seed=None):
        """Build a fresh trimmed JSBSim instance; return the outputs at the trim point (``t = 0``).

        With :meth:`set_turbulence`, ``seed`` (``None``: 0) seeds the model's
        random generators and the turbulence starts after the trim.
        """
        ac = self.aircraft
        # release the previous instance first (its bound methods would keep it alive during the new build)
        self.fdm = self._run = self._setters = self._read_nodes = None
        self._in_nodes = self._out_nodes = None
        fdm = new_trimmed_fdm(ac, self.jsbsim_dt, self.output_dir, self.jsbsim_output)
        self.fdm = fdm
        self.trim = trim_values(fdm, ac)
        turb = self.turbulence
        if turb is not None:   # after the trim, which is flown in calm air
            seed = 0 if seed is None else int(seed) % 2 ** 31
            for prop in self.SEED_PROPERTIES:
                if has_property(fdm, prop):
                    fdm[prop] = seed
            fdm["atmosphere/turb-type"] = turb["turb_type"]
            fdm["atmosphere/turbulence/milspec/windspeed_at_20ft_AGL-fps"] = turb["windspeed_20ft_fps"]
            fdm["atmosphere/turbulence/milspec/severity"] = turb["severity_index"]
        pm = fdm.get_property_manager()
        self._in_nodes = [pm.get_node(i["cmd_property"]) for i in ac["inputs"].values()]
        self._in_trim = [self.trim["commands"][i["cmd_property"]] for i in ac["inputs"].values()]
        self._in_sign = [i["sign"] for i in ac["inputs"].values()]
        self._in_lo = [i["cmd_min"] for i in ac["inputs"].values()]
        self._in_hi = [i["cmd_max"] for i in ac["inputs"].values()]
        self._out_nodes = [pm.get_node(o["property"]) for o in ac["outputs"].values()]
        self._out_scale = [o["scale"] for o in ac["outputs"].values()]
        lim = ac["limits"]
        # looked up once: step() runs at every plant step.  The outputs and the three limit
        # properties are read in one C-level map of the unbound getter over their nodes (measured
        # 0.4 us for 11 nodes against 1.1 us for a list comprehension of bound methods), each property
        # once: a limit property that is also an output (the shipped aircraft log all three) is taken
        # from the output's raw value, before any scale; only the outputs with a scale other than 1 are
        # multiplied afterwards.
        self._setters = tuple(zip([n.set_double_value for n in self._in_nodes], self._in_trim, self._in_sign,
                                  self._in_lo, self._in_hi, self.input_names))
        props = [o["property"] for o in ac["outputs"].values()]
        limit_props = [lim[k] for k in ("altitude_property", "load_factor_property", "bank_property")]
        extra = [p for p in dict.fromkeys(limit_props) if p not in props]
        self._read_nodes = tuple(self._out_nodes) + tuple(pm.get_node(p) for p in extra)
        self._get = type(self._read_nodes[-1]).get_double_value
        self._limit_at = tuple((props + extra).index(p) for p in limit_props)
        self._n_read_extra = len(extra)
        self._scaled = tuple((i, s) for i, s in enumerate(self._out_scale) if s != 1.0)
        self._run = fdm.run
        self._substep_range = range(self.substeps)
        self.k = 0
        self.t = 0.0
        return self._read()

    def _read(self):
        y = list(map(self._get, self._out_nodes))
        for i, s in self._scaled:
            y[i] *= s
        return y

    def step(self, d):
        """Hold the input increments ``d`` over one step; return the outputs at its end.

        Raises
        ------
        PlantLimit
            A non-finite input or output, JSBSim refusing to run, or the
            altitude floor, a load-factor or the bank limit crossed.
        """
        for (put, trim, sign, lo, hi, name), v in zip(self._setters, d):
            c = trim + sign * v
            if not lo <= c <= hi:
                if not math.isfinite(c):
                    raise PlantLimit(f"{self.name}: input {name} = {v!r} is not finite", self.t)
                c = lo if c < lo else hi
            put(c)
        run = self._run
        for _ in self._substep_range:
            if not run():
                raise PlantLimit(f"{self.name}: JSBSim stopped running (run() returned False)", self.t)
        self.k += 1
        self.t = t = self.k * self.dt
        y = list(map(self._get, self._read_nodes))
        ih, i_n, iphi = self._limit_at
        h, n, phi = y[ih], y[i_n], y[iphi]
        if self._n_read_extra:
            del y[-self._n_read_extra:]
        for i, s in self._scaled:
            y[i] *= s
        if not (math.isfinite(sum(y)) and h >= self._floor and self._nmin <= n <= self._nmax
                and abs(phi) <= self._bank):
            self._limit(y, h, n, phi, t)
        return y

    def _limit(self, y, h, n, phi, t):
        when = f"(end of the step, plant time {t:.4f} s)"
        for name, v in zip(self.output_names, y):
            if not math.isfinite(v):
                raise PlantLimit(f"{self.name}: output {name} = {v!r} is not finite {when}", t)
        for what, v in (("altitude", h), ("load factor", n), ("bank angle", phi)):
            if not math.isfinite(v):
                raise PlantLimit(f"{self.name}: {what} = {v!r} is not finite {when}", t)
        if h < self._floor:
            raise PlantLimit(f"{self.name}: altitude {h:.3f} m below the floor {self._floor:g} m {when}", t)
        if n > self._nmax:
            raise PlantLimit(f"{self.name}: load factor {n:.4f} g above the limit {self._nmax:g} g {when}", t)
        if n < self._nmin:
            raise PlantLimit(f"{self.name}: load factor {n:.4f} g below the limit {self._nmin:g} g {when}", t)
        if abs(phi) > self._bank:
            raise PlantLimit(f"{self.name}: bank angle |phi| = {abs(phi):.4f} rad above the limit {self._bank:g} rad "
                             f"{when}", t)
        # otherwise only the sum of the outputs overflowed: no limit is crossed

    def input_travel(self):
        """Travel of each input from the trim point: ``min(cmd_max - trim, trim - cmd_min)`` (normalized).

        The symmetric range of increments that JSBSim accepts without
        clipping at this trim point (the surface limits of the aircraft, in
        the plant's input units).
        """
        return {name: float(min(hi - trim, trim - lo))
                for name, trim, lo, hi in zip(self.input_names, self._in_trim, self._in_lo, self._in_hi)}

    def provenance(self):
        """What this plant was built from, for a run's ``meta.json``.

        Returns
        -------
        dict
            ``model``, ``aircraft_file``, ``source``, ``condition``, ``trim``
            (:func:`trim_values` of the last reset) and ``derived`` (the
            :func:`derive_model` record of the patched XML copy, ``None`` for
            the model as shipped).
        """
        ac = self.aircraft
        return {"model": ac["model"], "aircraft_file": ac.get("path"), "source": ac["source"],
                "condition": self.condition, "trim": self.trim, "derived": ac.get("derived"),
                "linearization_error": getattr(self, "linearization_error", None)}

    def linear_model(self):
        """The lateral linearization at the trim point in the plant's conventions (:func:`lateral_model`), cached."""
        if self._gains is None:
            self._gains = lateral_model(guarded_linearization(self.aircraft, self.jsbsim_dt), self.aircraft)
        return self._gains

    def input_gain(self, output, input, t=0.0):
        """Effectiveness ``d output / d input`` at the trim point, from JSBSim's linearization.

        Nonzero only for an acceleration output (``pdot``, ``rdot``) and an
        aileron or rudder input: ``B[state, input]`` in the plant's sign
        convention (rad/s^2 per unit normalized command).  Rates and angles have
        no direct feedthrough (0).  For logging the true ``b`` only: the true
        effectiveness varies with the state, this is its value at trim.
        """
        ac = self.aircraft
        out = ac["outputs"][output]
        if input not in ac["inputs"]:
            raise KeyError(f"{self.name}: no input {input!r} (inputs: {', '.join(ac['inputs'])})")
        state = _LIN_RATE_OF.get(out["property"])
        if state is None:
            return 0.0
        try:
            lat = self.linear_model()
        except ValueError:
            return math.nan      # no linearization (it failed or hung): the true gain is unknown
        if input not in lat["inputs"]:
            return math.nan
        row = {"P": 1, "R": 2}[state]
        return float(lat["B"][row, lat["inputs"].index(input)]) * out["scale"]


# ---------------------------------------------------------------- scenario hook
SCHEMA = {
    "type": Field("str", doc="'jsbsim'"),
    "aircraft": Field("str", doc="JSBSim aircraft file ([jsbsim] table), relative to the scenario, or a shipped "
                                 "aircraft name such as 'global5000'"),
    "substeps": Field("int", 1, low=1, high=1000, doc="JSBSim steps per plant step (JSBSim dt = run.dt_s / "
                                                       "substeps)"),
    "jsbsim_output_dir": Field("str", "", doc="directory for JSBSim's own output files, relative to the scenario "
                                              "(empty: output disabled)"),
    "altitude_m": Field("float", None, doc="override of the aircraft's trim altitude (m)"),
    "mach": Field("float", None, low=0.0, low_open=True, doc="override of the trim airspeed as a Mach number"),
    "vcas_mps": Field("float", None, low=0.0, low_open=True, doc="override of the trim calibrated airspeed (m/s)"),
    "vtas_mps": Field("float", None, low=0.0, low_open=True, doc="override of the trim true airspeed (m/s)"),
    "heading_rad": Field("float", None, doc="override of the trim heading (rad)"),
}


def from_config(cfg, dt, ctx):
    """Build a :class:`JSBSimPlant` from a validated ``[plant]`` table."""
    path = ctx.resolve_aircraft(cfg["aircraft"], "plant.aircraft")
    return plant_for(load_aircraft(path), cfg, dt, ctx)


def plant_for(ac, cfg, dt, ctx):
    """A :class:`JSBSimPlant` of the validated aircraft ``ac`` with the ``[plant]`` table's overrides applied."""
    speeds = [k for k in ("mach", "vcas_mps", "vtas_mps") if cfg[k] is not None]
    if len(speeds) > 1:
        raise ScenarioError(ctx.file, f"plant.{speeds[1]}", "at most one airspeed override", speeds)
    if speeds:
        for k in ("mach", "vcas_mps", "vtas_mps"):
            ac["trim"][k] = 0.0
        ac["trim"][speeds[0]] = cfg[speeds[0]]
    for k in ("altitude_m", "heading_rad"):
        if cfg[k] is not None:
            ac["trim"][k] = cfg[k]
    out_dir = ctx.resolve(cfg["jsbsim_output_dir"]) if cfg["jsbsim_output_dir"] else None
    if out_dir is not None and Path(out_dir).exists() and not Path(out_dir).is_dir():
        raise ScenarioError(ctx.file, "plant.jsbsim_output_dir", "a directory, or a path where one can be made "
                            "(this is a file)", cfg["jsbsim_output_dir"])
    plant = JSBSimPlant(ac, dt, substeps=cfg["substeps"], output_dir=out_dir)
    try:
        plant.linear_model()  # the effectiveness for b_true, computed now rather than inside the timed run
    except ValueError as exc:
        plant.linearization_error = str(exc)   # b_true is logged as nan; model-based controllers refuse the plant
    return plant
