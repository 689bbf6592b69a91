"""Errors of the bag tools."""
from slq_mpc.errors import SlqError


class BagError(SlqError):
    """A bag that cannot be written or read: truncated, corrupt, unknown type, missing topic.

    The message names the file and, where it applies, the topic or type.
    """
