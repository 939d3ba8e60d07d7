"""Where the shipped aircraft and scenario files live.

Owns the lookup of the repository's ``aircraft/`` and ``scenarios/`` folders
(beside the package in a source checkout or editable install, else in the
working directory).  It must not read the files.
"""
from __future__ import annotations

from pathlib import Path

__all__ = ["PACKAGE_DIR", "resource_dir", "shipped"]


PACKAGE_DIR = Path(__file__).resolve().parent


def resource_dir(name):
    """The folder ``name`` (``"aircraft"`` or ``"scenarios"``), or ``None`` if not found."""
    for base in (PACKAGE_DIR.parent, Path.cwd()):
        d = base / name
        if d.is_dir():
            return d
    return None


def shipped(name, pattern="*.toml"):
    """Sorted files under the resource folder ``name`` matching ``pattern`` (recursively)."""
    d = resource_dir(name)
    return [] if d is None else sorted(d.rglob(pattern))
