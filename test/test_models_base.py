"""Mobile-base kinematics (slq_mpc.models.base) and planar functions (slq_mpc.models.planar),
against hand-built ICR / body-frame constructions."""
import math

import numpy as np
import pytest

from slq_mpc.errors import ConfigError
from slq_mpc.models.base import DifferentialBase
from slq_mpc.models.planar import body_to_world, unwrap_heading, world_to_body, wrap_angle


@pytest.mark.parametrize('d', [0.0, 0.12, -0.07])
def test_models_differential_base_eq10_and_its_inverse(d):
    """Forward speed v and yaw rate w built by hand (lateral speed d w of the reference
    point): eq. (10) gives v -/+ b w, the inverse gives the world velocity back, and the
    non-holonomic residual is zero."""
    base = DifferentialBase(0.475, d)
    rng = np.random.default_rng(3)
    for _ in range(50):
        th = rng.uniform(-np.pi, np.pi)
        v, w = rng.uniform(-0.5, 0.5), rng.uniform(-0.6, 0.6)
        u = np.array([v * math.cos(th) - d * w * math.sin(th),
                      v * math.sin(th) + d * w * math.cos(th), w])
        vl, vr = base.wheel_speeds(th, u)
        assert (vr - vl) / (2 * 0.475) == pytest.approx(w, abs=1e-12)
        assert (vr + vl) / 2 == pytest.approx(v, abs=1e-12)
        assert abs(base.constraint_residual(th, u)) < 1e-12
        np.testing.assert_allclose(base.base_velocity(th, vl, vr), u, atol=1e-12)
        np.testing.assert_allclose(base.body_twist(th, u), [v, d * w, w], atol=1e-12)


def test_models_differential_base_speed_limit_and_validation():
    base = DifferentialBase(0.5, 0.0, max_wheel_speed_mps=0.2)
    wheels, ratio = base.speed_ratio(0.0, [0.3, 0.0, 0.2])      # v 0.3, w 0.2: 0.2 / 0.4
    np.testing.assert_allclose(wheels, [0.2, 0.4])
    assert ratio == pytest.approx(2.0)
    for bad in ({'half_gauge_m': 0.0}, {'half_gauge_m': 0.5, 'cor_offset_m': math.nan},
                {'half_gauge_m': 0.5, 'max_wheel_speed_mps': 0.0}):
        with pytest.raises(ConfigError):
            DifferentialBase(**bad)


def test_models_planar_unwrap_and_wrap():
    for now, goal in ((0.0, np.pi), (3.0, -3.0), (-3.0, 3.0), (10.0, 0.0)):
        g = unwrap_heading(now, goal)
        assert -np.pi < g - now <= np.pi
        assert abs(np.sin(g - goal)) < 1e-12 and np.cos(g - goal) > 0
    a = np.linspace(-20, 20, 101)
    w = wrap_angle(a)
    assert np.all((w >= -np.pi) & (w < np.pi))
    np.testing.assert_allclose(np.sin(w), np.sin(a), atol=1e-12)
    assert wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2)


def test_models_planar_body_world_round_trip():
    rng = np.random.default_rng(0)
    for _ in range(20):
        th, v = rng.uniform(-4, 4), rng.normal(size=3)
        np.testing.assert_allclose(world_to_body(th, body_to_world(th, v)), v, atol=1e-12)
    np.testing.assert_allclose(body_to_world(math.pi / 2, [1.0, 0.0, 0.3]), [0, 1, 0.3],
                               atol=1e-12)
