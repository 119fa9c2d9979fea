"""Exceptions raised for user mistakes and numerical trouble.

Every error a user can cause derives from :class:`AdaptarmError`; the CLI turns
these into a one-line message and exit code 2.
"""

from __future__ import annotations


def one_line(text: str) -> str:
    """``text`` with control characters (a newline in a key name, a NUL in a path) written as
    escapes, so that an error about hostile input is still one line."""
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


class AdaptarmError(Exception):
    """Base class of the errors a user can cause (bad config, bad arrays, bad files)."""


class ConfigError(AdaptarmError, ValueError):
    """A configuration field is missing, unknown or has an invalid value.

    ``field`` is the dotted path of the offending field (e.g. ``controller.K``).
    """

    def __init__(self, field: str, message: str):
        self.field = one_line(str(field))
        self.message = one_line(str(message))
        super().__init__(f"{self.field}: {self.message}" if self.field else self.message)


class ShapeError(AdaptarmError, ValueError):
    """An array argument has the wrong shape or contains non-finite values."""


class MissingExtraError(AdaptarmError, ImportError):
    """A feature needs an optional dependency group that is not installed."""

    def __init__(self, feature: str, extra: str):
        self.extra = extra
        super().__init__(
            f"{feature} needs the optional extra '{extra}': pip install 'adaptarm[{extra}]'"
        )


class ResultFileError(AdaptarmError, OSError):
    """A results file is missing, truncated or not written by adaptarm."""


class SingularityError(AdaptarmError, ArithmeticError):
    """The Jacobian is singular (or numerically so) where its inverse is needed."""
