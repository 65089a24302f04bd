"""The project's exception hierarchy: every user-facing error derives from :class:`ArmSimError`."""


class ArmSimError(Exception):
    """Base class of every error this project raises on purpose (bad input, missing solver, ...)."""


class InvalidParameterError(ArmSimError, ValueError):
    """A parameter is outside its allowed range; the message names the field, the value and the range."""


class SolverNotFoundError(ArmSimError):
    """A solver was asked for by a name that is unknown or not installed."""


class SolverError(ArmSimError):
    """A solver failed in a way the caller must hear about."""
