"""The stress sweep's errors."""

from __future__ import annotations

from armsim.controller.errors import ArmSimError


class StressError(ArmSimError):
    """A stress sweep that cannot start or go on (bad options, Ray missing or unreachable, output folder)."""


class StressInterruptedError(StressError):
    """The sweep was interrupted; the finished episodes are kept."""
