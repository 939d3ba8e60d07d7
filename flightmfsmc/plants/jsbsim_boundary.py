"""The boundary with the ``jsbsim`` package: its lazy import, its messages captured, property lookups.

Owns :func:`import_jsbsim`, the one place of the package that imports ``jsbsim`` (lazily, so
``import flightmfsmc`` neither needs nor loads it, with JSBSim's console output silenced first),
:class:`Captured` (JSBSim's messages kept in a list while inside, for error messages) and
:func:`has_property`.  It must not build, trim or step an ``FGFDMExec``, nor read aircraft files;
it imports no other ``jsbsim_*`` module.
"""
from __future__ import annotations

import os
from pathlib import Path

__all__ = ["import_jsbsim", "Captured", "has_property"]


def import_jsbsim():
    """Import jsbsim (lazily), with its console output silenced before the first instance."""
    os.environ.setdefault("JSBSIM_DEBUG", "0")
    import jsbsim

    return jsbsim


_LOGGER_CLASS = None


def _capture_logger():
    """A ``jsbsim.FGLogger`` that keeps JSBSim's messages (errors, warnings) instead of printing them."""
    global _LOGGER_CLASS
    jsbsim = import_jsbsim()
    if _LOGGER_CLASS is None:
        class CaptureLogger(jsbsim.FGLogger):
            def __init__(self):
                super().__init__()
                self.records, self._cur = [], []

            def set_level(self, level):
                self._cur = []

            def file_location(self, filename, line):
                self._cur.append(f"[{Path(filename).name}:{line}] ")

            def message(self, message):
                self._cur.append(message)

            def format(self, format):
                pass

            def flush(self):
                text = "".join(self._cur).strip()
                self._cur = []
                if text:
                    self.records.append(" ".join(text.split()))

        _LOGGER_CLASS = CaptureLogger
    return _LOGGER_CLASS()


class Captured:
    """Context manager: JSBSim messages go to a list (``.records``) while inside."""

    def __enter__(self):
        jsbsim = import_jsbsim()
        self._previous = jsbsim.get_logger()
        self.logger = _capture_logger()
        jsbsim.set_logger(self.logger)
        return self

    def __exit__(self, *exc):
        import_jsbsim().set_logger(self._previous)
        return False

    @property
    def records(self):
        return self.logger.records

    def said(self, default="nothing"):
        return "; ".join(self.records[-6:]) or default


def has_property(fdm, name):
    """``hasNode`` for a name already checked by :func:`check_property_name`."""
    return bool(fdm.get_property_manager().hasNode(name))
