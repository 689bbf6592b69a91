"""Errors of the simulator layer."""
from slq_mpc.errors import ConfigError


class SimConfigError(ConfigError):
    """A simulator setting (slip, noise, world, node parameter) is out of range."""
