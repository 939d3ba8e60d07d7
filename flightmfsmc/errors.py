"""Error types of the testbed.

Owns the exceptions raised for bad input (:class:`ScenarioError`) and for runs
that stop early (:class:`PlantLimit`, raised by a plant whose state left its
safe envelope; the simulation loop records its message as the stop reason).
It must not import any other module of the package, so every module can
raise these without import cycles.
"""
from __future__ import annotations


__all__ = ["ScenarioError", "PlantLimit"]


class ScenarioError(ValueError):
    """Bad scenario or aircraft input.

    Parameters
    ----------
    file : str or None
        The file the bad value came from (``None`` for values given in code).
    key : str or None
        Dotted key path of the bad value, e.g. ``"run.dt_s"``.
    expected : str
        What was expected, in words.
    got : object, optional
        The value that was found.
    """

    def __init__(self, file, key, expected, got=None, *, has_got=False):
        self.file = None if file is None else str(file)
        self.key = key
        self.expected = expected
        self.got = got
        self._has_got = has_got
        parts = []
        if self.file:
            parts.append(self.file)
        if key:
            parts.append(f"key '{key}'")
        where = ": ".join(parts)
        msg = f"expected {expected}"
        if has_got or got is not None:
            msg += f", got {got!r}"
        super().__init__(f"{where}: {msg}" if where else msg)

    def __reduce__(self):
        # rebuilt from its constructor arguments, e.g. when a sweep worker process sends it to the parent
        return _rebuild_scenario_error, (self.file, self.key, self.expected, self.got, self._has_got)


def _rebuild_scenario_error(file, key, expected, got, has_got):
    return ScenarioError(file, key, expected, got, has_got=has_got)


class PlantLimit(ArithmeticError):
    """A plant's state left its safe envelope: non-finite, below the altitude floor, past a limit.

    Raised by a plant's ``step``.  It derives from :class:`ArithmeticError`, one
    of the exception types on which :func:`flightmfsmc.simulation.simulate`
    stops a run and keeps its log, with ``"PlantLimit: <message> at t = ... s"``
    as the reason.

    Parameters
    ----------
    message : str
        What left which limit, with values and units.
    t_s : float, optional
        Plant time at which the limit was found (s).
    """

    def __init__(self, message, t_s=None):
        self.t_s = t_s
        super().__init__(message)

    def __reduce__(self):
        return PlantLimit, (self.args[0], self.t_s)
