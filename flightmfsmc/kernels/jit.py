"""How the kernels are compiled: ``numba.njit(cache=True)`` with numpy's float error model.

Owns :func:`kernel` (a plain compiled function) and :func:`parallel_kernel` (the same with
``numba.prange`` run over the cores).  The error model is numpy's: a division by zero gives
``inf``/``nan`` instead of an exception (the kernels test their divisors themselves and return a
status, so compiled code and plain Python, under ``NUMBA_DISABLE_JIT=1``, behave alike).  No
``fastmath``: every float operation is the IEEE one the Python code does, in the same order, so
compiled and interpreted results are equal bit for bit.  No reference counting (numba's
``_nrt=False``): the kernels allocate nothing, and numba's counting of the arrays passed to an
inlined step with a branch costs an atomic call pair per array per step that its pruning pass does
not remove (measured: the SISO law step 49 ns with them, 12 ns without).

numba's on-disk cache of a function notices edits to its own file only, and the closed loop
inlines the step functions of the other kernel files; :func:`drop_stale_cache` (run at import)
therefore removes the whole package's cached machine code, wherever numba keeps it, when any kernel
source has changed.
"""
from __future__ import annotations

import hashlib
from pathlib import Path

import numba

__all__ = ["JIT_DISABLED", "SOURCES_STAMP", "drop_stale_cache", "numba_cache_dir", "kernel", "inline_kernel",
           "parallel_kernel", "prange"]

SOURCES_STAMP = "flightmfsmc-kernel-sources.sha256"


def _probe():
    """A function for numba's cache locators to place (they read its first line number only)."""


def numba_cache_dir(package_dir):
    """Where numba caches the compiled functions of the sources in ``package_dir``: the first of its cache
    locators that applies, in numba's order -- ``NUMBA_CACHE_DIR``'s subdirectory for that directory, the
    directory's own ``__pycache__`` when it can be written, else the user-wide cache.  Falls back to
    ``__pycache__`` if numba's locators cannot be asked (their list is not public API)."""
    package_dir = Path(package_dir)
    sources = sorted(package_dir.glob("*.py"))
    try:
        from numba.core.caching import CacheImpl

        for cls in CacheImpl._locator_classes:
            loc = cls.from_function(_probe, str(sources[0]))
            if loc is not None:
                return Path(loc.get_cache_path())
    except Exception:       # pragma: no cover (another numba)
        pass
    return package_dir / "__pycache__"


def drop_stale_cache(package_dir=Path(__file__).resolve().parent, cache=None):
    """Remove numba's cached code (``*.nbi``, ``*.nbc``) of ``package_dir`` when its sources changed.

    The SHA-256 of every ``*.py`` file of the directory is kept beside the cache; a different digest (or
    none) drops every cache file and records the new digest.  A directory that cannot be written is left
    alone (numba then caches elsewhere or not at all).

    Parameters
    ----------
    package_dir : pathlib.Path
        The kernels' source directory.
    cache : pathlib.Path, optional
        The cache directory; by default where numba puts it (:func:`numba_cache_dir`: with
        ``NUMBA_CACHE_DIR`` set, or a package directory that cannot be written, it is not ``__pycache__``).

    Returns
    -------
    int
        Cache files removed.
    """
    h = hashlib.sha256()
    for f in sorted(Path(package_dir).glob("*.py")):
        h.update(f.name.encode() + b"\0" + f.read_bytes() + b"\0")
    digest = h.hexdigest()
    cache = Path(cache) if cache is not None else numba_cache_dir(package_dir)
    stamp = cache / SOURCES_STAMP
    try:
        if stamp.is_file() and stamp.read_text().strip() == digest:
            return 0
        removed = 0
        for f in list(cache.glob("*.nbi")) + list(cache.glob("*.nbc")):
            f.unlink()
            removed += 1
        cache.mkdir(exist_ok=True)
        stamp.write_text(digest + "\n")
        return removed
    except OSError:
        return 0


drop_stale_cache()

JIT_DISABLED = bool(numba.config.DISABLE_JIT)
"""True when ``NUMBA_DISABLE_JIT=1``: every kernel is the plain Python function."""

prange = numba.prange


def kernel(fn):
    """``fn`` compiled with ``numba.njit(cache=True, error_model="numpy", _nrt=False)`` (the function itself
    without JIT).  ``fn`` must not create arrays (no reference counting: views of its arguments only)."""
    return numba.njit(cache=True, error_model="numpy", _nrt=False)(fn)


def inline_kernel(fn):
    """As :func:`kernel`, with ``inline="always"``: a kernel calling it gets its body (numba IR inlining), not
    a call.  For the small step functions of the closed loop: a call passes every array as its exploded
    struct (pointer, shape, strides...) through the stack and stops the compiler from keeping values in
    registers across it.  The float operations are the same, in the same order (no numeric change)."""
    return numba.njit(cache=True, error_model="numpy", inline="always", _nrt=False)(fn)


def parallel_kernel(fn):
    """As :func:`kernel`, with ``parallel=True``: its ``prange`` loops run over the cores."""
    return numba.njit(cache=True, error_model="numpy", parallel=True, _nrt=False)(fn)
