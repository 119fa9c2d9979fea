"""Connecting to a Dask cluster (extra ``distributed``), for sweeps and tuning alike.

One place decides what a bad scheduler address is: an address Dask cannot parse (``foo://bar:1``),
one that does not answer within the timeout, or a missing extra, each a one-line error naming the
command-line option.
"""

from __future__ import annotations

from ..errors import ConfigError, MissingExtraError

__all__ = ["dask_client"]


def dask_client(address: str, feature: str, *, field: str = "--scheduler", timeout: str = "10s"):
    """A ``dask.distributed.Client`` connected to ``address`` (use it as a context manager)."""
    try:
        from dask.distributed import Client
    except ImportError:
        raise MissingExtraError(feature, "distributed") from None
    if not isinstance(address, str) or not address or any(ord(c) < 32 for c in address):
        raise ConfigError(field, f"not a scheduler address: {address!r}")
    try:
        return Client(address, timeout=timeout)
    except (OSError, TimeoutError, ValueError, TypeError) as exc:
        detail = str(exc).splitlines()[0][:200] if str(exc) else type(exc).__name__
        raise ConfigError(field, f"cannot reach the Dask scheduler at {address}: {detail}") from None
