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


class NotConvergedError(MetachronError):
    """An iterative computation (limit cycle, adjoint, ...) did not converge."""
