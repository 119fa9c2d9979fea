"""The decorator of every compiled kernel.

The kernels never allocate: they write only into caller-provided arrays, so numba's
reference-counting runtime (NRT) is switched off. With it on, each array view (``pw[W_Q, :n]``,
``Mc[ep]``, …) costs an atomic increment and decrement of its parent's count, and inside the RK4
loop those calls were about half of all the time (profiled with ``perf``; the paper's Case 2 loop
47 ms with NRT, 20 ms without). A kernel that tried to allocate would fail to compile. (``_nrt`` is
an option numba keeps for this use; a numba without it runs the same kernels with counting.)
Kernels are cached on disk (``cache=True``, in ``NUMBA_CACHE_DIR`` if set).
"""

from __future__ import annotations

import functools

from numba import njit
from numba.core.options import DefaultOptions

__all__ = ["kernel"]

_NO_NRT = {"_nrt": False} if hasattr(DefaultOptions, "_nrt") else {}
kernel = functools.partial(njit, cache=True, **_NO_NRT)
