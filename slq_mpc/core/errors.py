"""Errors of the solver layer (derived from :class:`slq_mpc.errors.SlqError`); messages name
the bad field."""
from slq_mpc.errors import ConfigError, SlqError


class ProblemDefinitionError(ConfigError):
    """Inconsistent dimensions or an ill-formed problem definition."""


class RankDeficiencyError(SlqError):
    """D(t) = dg1/du lost full row rank at some node."""


class NumericalError(SlqError):
    """NaN/Inf appeared in a forward or backward pass."""


class PolicyError(SlqError, ValueError):
    """A policy (or plan message) with bad shapes, non-finite values or bad times."""
