"""The root of slq_mpc's exception hierarchy; each layer derives its own errors from it.

Messages name the bad field (and, where there is one, the file).
"""


class SlqError(Exception):
    """Base class of every slq_mpc error."""


class ConfigError(SlqError, ValueError):
    """A setting, parameter, configuration file or robot description that cannot be used."""
