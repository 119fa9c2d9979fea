"""Compiled (numba) twins of the hot paths.

numba is a base dependency: the compiled path is the default wherever it exists, and the numpy
code is the readable reference and the fallback (``available()`` tells whether numba can be
imported). The kernels compile on first use and are cached on disk (numba ``cache=True``, in
``NUMBA_CACHE_DIR`` if set), so a new process does not recompile; the first compilation is
announced once (:class:`CompileNotice`), and a run that falls back to numpy says why
(:class:`FallbackWarning`).
"""

from __future__ import annotations

import importlib.util
import os
import warnings


class CompileNotice(UserWarning):
    """The numba kernels are being compiled (once; cached on disk afterwards)."""


class FallbackWarning(UserWarning):
    """A run asked for the default (``auto``) backend ran on the numpy path; the message says why."""


def available() -> bool:
    return importlib.util.find_spec("numba") is not None


_announced = False


def note_compile(dispatcher) -> None:
    """Announce, once per process, that ``dispatcher`` has no cache on disk yet and will compile."""
    global _announced
    if _announced:
        return
    try:
        index = dispatcher._cache._cache_file._index_path  # numba's on-disk cache index of the kernel
        cached = os.path.exists(index)
        where = os.path.dirname(index)
    except AttributeError:  # another numba layout: say nothing rather than guess
        return
    if not cached:
        _announced = True
        warnings.warn(f"compiling the numba kernels this kind of run needs (once: a minute or two; cached in {where})",
                      CompileNotice, stacklevel=3)


def fallback(reason: str) -> None:
    """Say, as a :class:`FallbackWarning`, why a run takes the numpy path."""
    warnings.warn(f"the controller runs on the numpy path: {reason}", FallbackWarning, stacklevel=3)


__all__ = ["available", "CompileNotice", "FallbackWarning", "note_compile", "fallback"]
