"""Receding-horizon plans of the URDF robots with the end effector held (TIAGo:
differential base, torso lift + 7-DoF arm; omni_panda: omnidirectional base + Panda)
against CasADi + IPOPT on the same problem (trapezoidal collocation, 300 intervals)."""
import numpy as np
import pytest

from slq_mpc.bench.transcription import solve_nlp
from slq_mpc.core.slq import SlqSolver, Status
from slq_mpc.models.robot import load_robot
from slq_mpc.mpc.planning import solver_settings

HORIZON_S = 15.0
#: base goal (x, y, theta) [m, m, rad] from the home state at the origin
GOALS = {'tiago': (0.3, 0.1, 0.0), 'omni_panda': (0.6, 0.4, 0.3)}


@pytest.mark.slow
@pytest.mark.parametrize('name', sorted(GOALS))
def test_models_robot_hold_plan_matches_ipopt(name):
    """Measured cost gaps (SLQ - IPOPT) / IPOPT: 0.08 % (TIAGo), 0.11 % (omni_panda) with
    the 'default' solver section (converged, cost_tol 1e-4); the gap stays on a
    600-interval grid, so it is SLQ's stopping tolerance. With 'receding_horizon' (at most
    10 iterations, loose integrator tolerances) the omni_panda cold start stops at 4.2 %
    and the first warm-started re-solve of the same window, as in the planner, converges
    to 0.15 % (TIAGo: 0.05 %, then 0.06 %). Base paths agree to 2.0e-3 m / rad, the
    end effector drifts by at most 2.3e-4 m."""
    robot = load_robot(name)
    x0 = robot.home_state()
    xg = x0.copy()
    xg[:3] = GOALS[name]
    p = robot.parameters(xg, robot.ee_position(x0))
    prob = robot.problem('hold', 'velocity')
    ref = solve_nlp(prob, x0, 0.0, HORIZON_S, n=300, p=p)
    assert ref.success
    res = SlqSolver(prob, solver_settings('default')).solve(x0, 0.0, HORIZON_S, p=p)
    assert res.status == Status.CONVERGED, res.reason
    assert res.cost == pytest.approx(ref.cost, rel=2e-3)
    assert res.ise_g1 < 1e-6
    rh = SlqSolver(prob, solver_settings('receding_horizon'))
    cold = rh.solve(x0, 0.0, HORIZON_S, p=p)
    warm = rh.solve(x0, 0.0, HORIZON_S, p=p, init_policy=cold.policy.shifted(0.0, HORIZON_S))
    assert warm.status == Status.CONVERGED, warm.reason
    assert warm.cost == pytest.approx(ref.cost, rel=3e-3)
    # the plans agree, and both hold the end effector (independent check on the nominal)
    x_slq = np.array([res.policy.nominal(t)[0] for t in ref.t])
    assert np.max(np.abs(x_slq[:, :3] - ref.x[:, :3])) < 3e-3
    drift = robot.ee_positions(res.policy.x_nom) - robot.ee_position(x0)
    assert np.max(np.abs(drift)) < 5e-4
