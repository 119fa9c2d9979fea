"""Exceptions raised for user mistakes and numerical trouble.

Every error a user can cause derives from :class:`AdaptarmError`; the CLI turns
these into a one-line message and exit code 2.
"""

from __future__ import annotations


class AdaptarmError(Exception):
    """Base class of the errors a user can cause (bad config, bad arrays, bad files)."""


class ConfigError(AdaptarmError, ValueError):
    """A configuration field is missing, unknown or has an invalid value.

    ``field`` is the dotted path of the offending field (e.g. ``controller.K``).
    """

    def __init__(self, field: str, message: str):
        self.field = field
        self.message = message
        super().__init__(f"{field}: {message}" if field else message)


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
