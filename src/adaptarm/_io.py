"""Files: atomic writes with unique temporary names, guarded reads, output folders checked up front.

Every file the project writes goes through :func:`atomic_write` (or :func:`atomic_path`): the data
go to a uniquely named temporary file in the same folder, get the permissions an ordinary file
would get under the current umask, and replace the target in one ``os.replace`` — so a reader never
sees half a file, two writers never share a temporary name, and a crash leaves the old file intact.

Reads of user files go through :func:`read_user_file`, which refuses what is not a regular file
(``/dev/zero``, a FIFO, a folder) and what is larger than a stated limit, with one-line errors.
"""

from __future__ import annotations

import contextlib
import os
import secrets
import stat
import tempfile
from pathlib import Path

from .errors import AdaptarmError, ConfigError

__all__ = ["atomic_write", "atomic_path", "write_figure", "read_user_file", "prepare_output_dir", "OutputError", "os_error_message"]


class OutputError(AdaptarmError, OSError):
    """An output path cannot be created or written."""


def os_error_message(exc: OSError, path=None) -> str:
    """``PATH: reason`` for an OS error, on one line."""
    where = path if path is not None else (exc.filename or "")
    reason = exc.strerror or str(exc) or type(exc).__name__
    return f"{where}: {reason}" if where else reason


@contextlib.contextmanager
def atomic_path(path, suffix: str = ".tmp"):
    """Yield a unique temporary path beside ``path``; on normal exit it replaces ``path``."""
    path = Path(path)
    # created as ``open(..., "w")`` would create it (mode 0o666 less the umask, applied by the
    # kernel: the process umask is never read or changed), exclusively, under a random name
    for _ in range(100):
        tmp = path.parent / f".{path.name}.{secrets.token_hex(6)}{suffix}"
        try:
            os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
            break
        except FileExistsError:
            continue
    else:  # pragma: no cover - 100 collisions of 48 random bits
        raise FileExistsError(f"{path.parent}: no free temporary name")
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)


def atomic_write(path, data: str | bytes) -> Path:
    """Write ``data`` (text as UTF-8) to ``path`` atomically; returns the path."""
    path = Path(path)
    raw = data.encode() if isinstance(data, str) else data
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(raw)
    return path


def write_figure(fig, path, dpi: int = 110) -> Path:
    """Save a Matplotlib figure to ``path`` atomically (the format from the suffix): like every
    write here, a symlink at ``path`` is replaced, never written through."""
    path = Path(path)
    with atomic_path(path, suffix=path.suffix) as tmp:  # Matplotlib takes the format from the suffix
        fig.savefig(tmp, dpi=dpi)
    return path


def check_user_file(path, what: str, max_bytes: int) -> os.stat_result:
    """The checks every file a user hands the library passes before it is opened: it exists, it is a
    regular file (a FIFO or a device would block or never end a read), at most ``max_bytes``.

    Errors are one-line :class:`~adaptarm.errors.ConfigError` naming the path.
    """
    path = Path(path)
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise ConfigError("", f"{path}: no such {what} file") from None
    except (OSError, ValueError) as exc:  # a name too long, a NUL byte
        raise ConfigError("", f"{str(path)[:200]}: cannot read {what} ({getattr(exc, 'strerror', None) or exc})") \
            from None
    if stat.S_ISDIR(st.st_mode):
        raise ConfigError("", f"{path}: cannot read {what}: it is a directory, not a file")
    if not stat.S_ISREG(st.st_mode):
        raise ConfigError("", f"{path}: not a regular file (a device, pipe or socket); give a {what} file")
    if st.st_size > max_bytes:
        raise ConfigError("", f"{path}: {st.st_size} bytes, more than the {max_bytes} allowed for a {what} file")
    return st


def read_user_file(path, what: str, max_bytes: int) -> bytes:
    """The bytes of a user's file, after :func:`check_user_file`.

    Errors are one-line :class:`~adaptarm.errors.ConfigError` naming the path.
    """
    path = Path(path)
    check_user_file(path, what, max_bytes)
    try:
        with open(path, "rb") as fh:
            data = fh.read(max_bytes + 1)
    except OSError as exc:
        raise ConfigError("", f"{path}: cannot read {what} ({exc.strerror or exc})") from None
    if len(data) > max_bytes:
        raise ConfigError("", f"{path}: more than the {max_bytes} bytes allowed for a {what} file")
    return data


def prepare_output_dir(path, option: str = "--out") -> Path:
    """Create the output folder and prove it writable *before* any work is done.

    Raises :class:`OutputError` (one line, naming the path) when the path or a parent is a file,
    permission is denied, or a probe file cannot be written (read-only or full file system).
    """
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise OutputError(f"{option}: {out} exists and is not a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except NotADirectoryError:
        parent = next((p for p in out.parents if p.exists() and not p.is_dir()), out.parent)
        raise OutputError(f"{option}: cannot create {out}: {parent} is a file, not a directory") from None
    except OSError as exc:
        raise OutputError(f"{option}: cannot create {out}: {exc.strerror or exc}") from None
    try:
        fd, probe = tempfile.mkstemp(dir=out, prefix=".adaptarm-probe.")
        try:
            os.write(fd, b"0" * 4096)
        finally:
            os.close(fd)
            os.unlink(probe)
    except OSError as exc:
        raise OutputError(f"{option}: cannot write in {out}: {exc.strerror or exc}") from None
    return out
