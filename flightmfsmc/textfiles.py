"""Reading the project's text inputs: UTF-8 TOML files, with errors that name the file.

Owns :func:`read_toml_file` (scenario, aircraft, sweep and comparison files
are all UTF-8 TOML, as the TOML specification requires) and
:func:`read_utf8`.  A missing file, a byte that is not UTF-8 or a TOML
syntax error becomes a :class:`~flightmfsmc.errors.ScenarioError` naming the
file and where in it; it must not interpret what the document says.
"""
from __future__ import annotations

import tomllib
from pathlib import Path

from .errors import ScenarioError

__all__ = ["read_toml_file", "read_utf8"]


def read_utf8(path, what="a text file"):
    """The text of ``path``; :class:`ScenarioError` naming the line and byte of the first that is not UTF-8."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise ScenarioError(path, None, f"an existing {what}") from None
    except IsADirectoryError:
        raise ScenarioError(path, None, f"{what}, not a directory") from None
    except OSError as exc:
        raise ScenarioError(path, None, f"a readable {what} ({exc.strerror})") from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data[:exc.start].count(b"\n") + 1
        raise ScenarioError(path, None, f"UTF-8 text (byte 0x{data[exc.start]:02x} at line {line} is not UTF-8; "
                            "save the file as UTF-8)") from None


def read_toml_file(path, what="TOML file"):
    """Parse the UTF-8 TOML file ``path``; every failure is a :class:`ScenarioError` naming it."""
    text = read_utf8(path, what)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(path, None, f"valid TOML ({exc})") from None
