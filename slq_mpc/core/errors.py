"""One exception hierarchy for slq_mpc; messages name the bad field."""


class SlqError(Exception):
    """Base class of every slq_mpc error."""


class ProblemDefinitionError(SlqError, ValueError):
    """Inconsistent dimensions or an ill-formed problem definition."""


class RankDeficiencyError(SlqError):
    """D(t) = dg1/du lost full row rank at some node."""


class NumericalError(SlqError):
    """NaN/Inf appeared in a forward or backward pass."""


class PolicyError(SlqError, ValueError):
    """A policy (or plan message) with bad shapes, non-finite values or bad times."""


class SimConfigError(SlqError, ValueError):
    """A simulator setting (slip, noise, world, node parameter) is out of range."""


class BagError(SlqError):
    """A bag that cannot be written or read: truncated, corrupt, unknown type, missing topic.

    The message names the file and, where it applies, the topic or type.
    """
