"""Compiled (numba) twins of the hot paths; optional extra ``fast``.

``available()`` tells whether numba can be imported. The kernels compile on first
use and are cached on disk (numba ``cache=True``), so a new process does not recompile.
"""

from __future__ import annotations

import importlib.util


def available() -> bool:
    return importlib.util.find_spec("numba") is not None


__all__ = ["available"]
