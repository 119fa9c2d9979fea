"""How a run ended: one status type for the numpy loop, the compiled kernels and the command line.

A run never raises for numerical trouble: it ends with a :class:`Status` and a message, and keeps
what it recorded up to then (diffrax's ``RESULTS`` habit). The compiled kernels return the same
integers (:data:`Status.PAUSED` is theirs alone: a chunk of steps done, the run goes on), the
numpy loop uses the members, a result stores the member's :attr:`~Status.label` (the strings that
result files, sweep tables and metrics have always held), and the command line turns it into an
exit code with :func:`exit_code`. Messages come from one formatter, :func:`status_message`.
"""

from __future__ import annotations

from enum import IntEnum

__all__ = ["Status", "status_message", "exit_code"]


class Status(IntEnum):
    """The end of a run. The values are the compiled kernels' return codes."""

    SUCCESS = 0  #: the run reached t_final
    NONFINITE = 1  #: the state became NaN or inf
    DIVERGED = 2  #: |q| or |q̇| exceeded the state bound
    FAILED = 3  #: a numerical failure (solver, singular mass matrix, a plant's error)
    PAUSED = 4  #: compiled loop only: paused after its step budget (not an end; never stored)
    TERMINATED = 5  #: the plant (a Gymnasium environment) reported ``terminated``

    @property
    def label(self) -> str:
        """The lower-case name stored in results, tables and metrics (``"success"``, ``"diverged"``…)."""
        return self.name.lower()

    @classmethod
    def from_label(cls, label: str) -> "Status":
        try:
            return cls[str(label).upper()]
        except KeyError:
            raise ValueError(f"unknown run status {label!r}") from None


def status_message(status: Status, t: float, *, state_bound: float | None = None, detail: str = "") -> str:
    """The one-line message of a run that ended with ``status`` at time ``t`` (empty for success)."""
    status = Status(status)
    if status is Status.SUCCESS:
        return ""
    if status is Status.NONFINITE:
        return f"state became non-finite at t={t:.6g} s"
    if status is Status.DIVERGED:
        return f"|q| or |q̇| exceeded state_bound={state_bound:g} at t={t:.6g} s"
    if status is Status.FAILED:
        return detail or f"numerical failure at t={t:.6g} s"
    if status is Status.TERMINATED:
        return detail or f"the environment terminated the episode at t={t:.6g} s"
    return f"paused at t={t:.6g} s"


def exit_code(status) -> int:
    """The command line's exit code for a run's status (a :class:`Status` or its label): 0 for
    success, 1 for a run that ended early (what it computed is kept)."""
    s = status if isinstance(status, Status) else Status.from_label(status)
    return 0 if s is Status.SUCCESS else 1
