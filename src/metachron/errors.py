"""Exceptions raised by metachron.

Every error a user can cause derives from :class:`MetachronError`, so that the command line
reports it in one line, without a traceback, and exits non-zero.
"""

from __future__ import annotations

from typing import Any


class MetachronError(Exception):
    """Base class of every error metachron reports to a user."""


class ParameterError(MetachronError, ValueError):
    """A parameter is outside its allowed range.

    Parameters
    ----------
    name
        The parameter's name as the user spells it (``eps``, ``dx``, ``--t-end``...).
    value
        The offending value.
    allowed
        A human-readable statement of the allowed range.
    """

    def __init__(self, name: str, value: Any, allowed: str) -> None:
        self.name = name
        self.value = value
        self.allowed = allowed
        super().__init__(f"{name} = {value!r} is not allowed: {allowed}")


class RunFileError(MetachronError):
    """A file is not a valid metachron run file, checkpoint or summary."""


class SimulationBlowUp(MetachronError):
    """The solution became non-finite (NaN or overflow) during a run."""


class Interrupted(MetachronError):
    """A run stopped by SIGINT (Ctrl-C) or SIGTERM after writing its checkpoint.

    Parameters
    ----------
    signum
        The signal's number; the command line exits with ``128 + signum`` (130, 143).
    message
        One line: when it stopped and how to continue.
    """

    def __init__(self, signum: int, message: str) -> None:
        self.signum = signum
        super().__init__(message)


class NotConvergedError(MetachronError):
    """An iterative computation (limit cycle, adjoint, ...) did not converge."""
