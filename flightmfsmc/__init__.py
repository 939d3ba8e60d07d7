"""flightmfsmc: a model-free sliding mode control (MFSMC) flight-control testbed.

The Python API in one line: ``run_scenario(path, overrides=(), out_dir=None)``
returns the log DataFrame and the summary of a scenario run.  Modules:
:mod:`~flightmfsmc.scenario` (TOML in), :mod:`~flightmfsmc.plants`,
:mod:`~flightmfsmc.actuators`, :mod:`~flightmfsmc.commands`,
:mod:`~flightmfsmc.controllers`, :mod:`~flightmfsmc.simulation` (the loop),
:mod:`~flightmfsmc.metrics`, :mod:`~flightmfsmc.plotting`,
:mod:`~flightmfsmc.report`, :mod:`~flightmfsmc.cli`.
"""
__all__ = ["run_scenario", "read_run", "RunOutput", "ScenarioError"]
__version__ = "0.1.0"


def __getattr__(name):
    """The public names, imported when first used: importing one module of the package (the JSBSim linearization's
    child process imports :mod:`flightmfsmc.plants.jsbsim_trim`) does not import the runner and all it needs
    (numba, pandas, scipy: about 1 s)."""
    if name == "ScenarioError":
        from .errors import ScenarioError
        return ScenarioError
    if name in ("RunOutput", "read_run", "run_scenario"):
        from . import runner
        return getattr(runner, name)
    raise AttributeError(f"module 'flightmfsmc' has no attribute {name!r}")


def __dir__():
    return sorted(list(globals()) + __all__)
