"""Errors of the master: a run that cannot start (:class:`MasterError`), a failure during a run (:class:`StepFailure`)."""
from __future__ import annotations

from typing import Optional


class MasterError(Exception):
    """A run cannot start (inconsistent scenario for this master); one line."""


class StepFailure(Exception):
    """A failure during the run: which component, variable and time."""

    def __init__(self, component: str, time_s: float, message: str, variable: Optional[str] = None,
                 kind: str = "error") -> None:
        self.component = component
        self.time_s = time_s
        self.variable = variable
        self.kind = kind
        super().__init__(message)
