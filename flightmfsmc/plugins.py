"""Registry entries from outside the package: ``type = "package.module:Class"``.

Owns the rule by which a scenario's ``plant.type`` or ``controller.type``
names an object outside the shipped registries: the text before the colon is
a module importable from ``sys.path`` (an installed package, or a directory on
``PYTHONPATH``), the text after it an attribute of that module (dots reach
nested attributes).  The registries (:mod:`flightmfsmc.plants`,
:mod:`flightmfsmc.controllers`) turn the object into an entry; this module
only finds it and says why it cannot.  It must not know what a plant or a
controller is.
"""
from __future__ import annotations

import importlib
import inspect
import re

__all__ = ["EXTERNAL_PATTERN", "PluginError", "is_external", "load_object", "accepts", "first_doc_line"]

# dotted module path, a colon, a dotted attribute path
EXTERNAL_PATTERN = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*:"
                              r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*$")


class PluginError(ValueError):
    """An external ``module:attribute`` reference that cannot be used; the message says what was expected."""


def is_external(type_name):
    """Whether a ``type`` value names an object outside the package (it holds a colon).

    Parameters
    ----------
    type_name : object

    Returns
    -------
    bool
    """
    return isinstance(type_name, str) and ":" in type_name


def load_object(spec):
    """Import ``"package.module:Attribute"`` and return the attribute.

    Parameters
    ----------
    spec : str

    Returns
    -------
    object

    Raises
    ------
    PluginError
        ``spec`` is not of that form, the module cannot be imported (the
        exception it raised is named), or it lacks the attribute.
    """
    if not EXTERNAL_PATTERN.match(spec):
        raise PluginError("'package.module:Class' (a dotted module path, a colon and an attribute name)")
    module_name, attr = spec.split(":", 1)
    try:
        obj = importlib.import_module(module_name)
    except Exception as exc:       # anything the module raises while importing is the plug-in's fault
        raise PluginError(f"an importable module {module_name!r} (importing it raised {type(exc).__name__}: "
                          f"{exc}; is it on sys.path or PYTHONPATH?)") from None
    for i, part in enumerate(attr.split(".")):
        if not hasattr(obj, part):
            where = ".".join([module_name] + attr.split(".")[:i])
            raise PluginError(f"an attribute {part!r} of {where} (it has none of that name)")
        obj = getattr(obj, part)
    return obj


def first_doc_line(obj):
    """The first line of ``obj``'s docstring, or ``""``."""
    return ((getattr(obj, "__doc__", None) or "").strip().split("\n") or [""])[0]


def accepts(fn, n_positional, keywords=()):
    """Whether ``fn`` can be called with ``n_positional`` positional arguments and the ``keywords``.

    Parameters
    ----------
    fn : callable
    n_positional : int
    keywords : sequence of str

    Returns
    -------
    bool or None
        ``None`` when ``fn`` has no signature to read (some builtins).
    """
    try:
        sig = inspect.signature(fn)
    except (TypeError, ValueError):
        return None
    try:
        sig.bind(*([None] * n_positional), **{k: None for k in keywords})
    except TypeError:
        return False
    return True
