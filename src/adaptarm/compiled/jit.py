"""The decorator of every compiled kernel, and the on-disk cache's notion of "the source changed".

The kernels never allocate: they write only into caller-provided arrays, so numba's
reference-counting runtime (NRT) is switched off. With it on, each array view (``pw[W_Q, :n]``,
``Mc[ep]``, …) costs an atomic increment and decrement of its parent's count, and inside the RK4
loop those calls were about half of all the time (profiled with ``perf``; the paper's Case 2 loop
47 ms with NRT, 20 ms without). A kernel that tried to allocate would fail to compile. (``_nrt`` is
an option numba keeps for this use; a numba without it runs the same kernels with counting.)

Kernels are cached on disk (``cache=True``, in ``NUMBA_CACHE_DIR`` if set). Numba keys a cached kernel
on its own source file only, but the kernels inline and call each other across this package's files
(the sampled loop inlines the recorder of ``loop.py`` and the law of ``law.py``): after an edit or an
upgrade that changes one file, the kernels of the others would load stale machine code from the cache,
silently computing with the old layout. So every kernel of this package is stamped with one SHA-256 of
all its modules' sources (:func:`layer_stamp`): a change to any of them recompiles them all. The stamp
goes in through numba's list of cache locators (``numba.core.caching.CacheImpl._locator_classes``, not a
public API: checked at import, ``LOCATORS_INSTALLED``), one twin per file-backed locator numba itself
would use; a numba without that list keeps its own per-file stamps (then empty ``NUMBA_CACHE_DIR`` after
changing a kernel file).
"""

from __future__ import annotations

import functools
import hashlib
from pathlib import Path

from numba import njit
from numba.core.options import DefaultOptions

__all__ = ["kernel", "layer_stamp", "kernels_stamp", "LOCATORS_INSTALLED"]

_HERE = Path(__file__).resolve().parent


def layer_stamp(folder) -> str:
    """SHA-256 over the names and contents of every ``*.py`` in ``folder`` (sorted): the kernels' cache stamp."""
    h = hashlib.sha256()
    for f in sorted(Path(folder).glob("*.py")):
        h.update(f.name.encode())
        h.update(b"\0")
        h.update(f.read_bytes())
    return h.hexdigest()


@functools.cache
def kernels_stamp() -> str:
    """:func:`layer_stamp` of this package (computed once per process)."""
    return layer_stamp(_HERE)


def _install_locators() -> bool:
    """Put a whole-layer-stamped twin of each of numba's file-backed cache locators in front of numba's own,
    for this package's files only; True when installed (or already)."""
    try:
        from numba.core import caching
    except ImportError:  # pragma: no cover - numba always has it
        return False
    impl = getattr(caching, "CacheImpl", None)
    classes = getattr(impl, "_locator_classes", None)
    bases = [getattr(caching, n, None) for n in ("UserProvidedCacheLocator", "InTreeCacheLocator", "UserWideCacheLocator")]
    if not isinstance(classes, list) or any(b is None for b in bases):
        return False
    if any(getattr(c, "adaptarm_layer", False) for c in classes):
        return True

    def twin(base):
        class Locator(base):
            adaptarm_layer = True

            def get_source_stamp(self):
                return ("adaptarm kernels", kernels_stamp())

            @classmethod
            def from_function(cls, py_func, py_file):
                if Path(py_file).resolve().parent != _HERE:
                    return None
                return super().from_function(py_func, py_file)

        Locator.__name__ = Locator.__qualname__ = f"Layer{base.__name__}"
        return Locator

    classes[:0] = [twin(b) for b in bases]
    return True


LOCATORS_INSTALLED = _install_locators()

_NO_NRT = {"_nrt": False} if hasattr(DefaultOptions, "_nrt") else {}
kernel = functools.partial(njit, cache=True, **_NO_NRT)

