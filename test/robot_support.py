"""Shared test support: the IF1 model and a controller built as the node builds it."""
from __future__ import annotations

from slq_mpc.models.base import DifferentialBase
from slq_mpc.models.if1 import If1Params
from slq_mpc.mpc.control import Controller, ControllerSettings

IF1 = If1Params.from_config()


def make_controller(settings: ControllerSettings = ControllerSettings(),
                    max_track_speed: float | None = None, params: If1Params = IF1,
                    cor_offset_m: float | None = None) -> Controller:
    """A controller with the robot's base and joint limits (optionally another track speed
    limit or CoR offset)."""
    base = DifferentialBase(params.b, params.d if cor_offset_m is None else cor_offset_m,
                            params.max_track_speed if max_track_speed is None
                            else max_track_speed)
    return Controller(base, params.arm.qd_max, settings)
