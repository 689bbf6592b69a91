"""State-only constraints g2 by multipliers (augmented Lagrangian) against independent
references: the direct KKT solve of a state-only-constrained LQ problem, CasADi + IPOPT on
the IF1 hold repositioning in the position form, a Python ODE solve of the rollout's
multiplier term."""
import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from slq_mpc.bench.transcription import solve_nlp
from slq_mpc.core.errors import PolicyError
from slq_mpc.core.policy import Multipliers, Policy
from slq_mpc.core.problem import OcpProblem
from slq_mpc.core.slq import SlqSettings, SlqSolver, Status
from slq_mpc.models.robot import load_robot
from slq_mpc.models.tasks import IF1_REPOSITION_X0, if1_inf_task, if1_reposition_task
from slq_mpc.mpc.planning import solver_settings

from test_core_slq import TIGHT, _constrained_lq, _kkt_reference

HOLD_X0 = IF1_REPOSITION_X0
HOLD_HORIZON_S = 15.0


def _hold_case(form: str):
    """The planner's hold repositioning (2 m straight ahead, docking term off)."""
    task = if1_reposition_task(form)
    return task.problem, task.p


def test_state_only_lq_matches_kkt():
    """g2 = x2 + x3 = 0 on a 3-state LQ problem. Measured against the KKT solve of its
    trapezoidal discretisation (2400 intervals; 600 -> 2400 moves J by 5e-6 relative):
    cost 2.0e-6 relative, states 1.6e-4, ISE(g2) 9.7e-11 after 15 iterations; the growing
    penalty (g2_method penalty, rho up to 1e6) stops 7.4e-4 off in cost, 2.0e-3 in the
    states."""
    prob, (A, B, Q, R, C, D, e, F, h) = _constrained_lq('state_only')
    x0, T = np.array([1.0, 0.5, -0.5]), 3.0
    settings = TIGHT.replace(max_iterations=40, ise_tol=1e-10, multiplier_penalty=1e3,
                             multiplier_terminal_penalty=1e3)
    res = SlqSolver(prob, settings).solve(x0, 0.0, T)
    assert res.status is Status.CONVERGED, res.reason
    J_ref, x_ref, _ = _kkt_reference(A, B, Q, R, C, D, e, F, h, x0, T, 2400, 10 * np.eye(3))
    assert res.cost == pytest.approx(J_ref, rel=5e-6)
    x_slq = np.array([res.policy.nominal(t)[0] for t in np.linspace(0, T, 2401)])
    assert np.max(np.abs(x_slq - x_ref)) < 4e-4
    assert res.ise_g2 < 1e-10
    assert res.policy.multipliers is not None


@pytest.mark.slow
def test_if1_hold_position_form_matches_ipopt():
    """The planner's hold repositioning with the end effector in g2 ('default' section).
    Measured: cost (SLQ - IPOPT) / IPOPT = 1.1e-5 against 300 trapezoidal intervals (1.0e-4
    against 600: the reference's own grid moves it by 9e-5), base path within 2.8e-4 m / rad,
    ISE(g2) 2.4e-7 after 10 iterations on 155 nodes."""
    prob, p = _hold_case('position')
    res = SlqSolver(prob, solver_settings('default')).solve(HOLD_X0, 0.0, HOLD_HORIZON_S, p=p)
    assert res.status is Status.CONVERGED, res.reason
    assert res.ise_g2 < 1e-6
    ref = solve_nlp(prob, HOLD_X0, 0.0, HOLD_HORIZON_S, n=300, p=p)
    assert ref.success
    assert res.cost == pytest.approx(ref.cost, rel=5e-5)   # achieved 1.1e-5
    x_slq = np.array([res.policy.nominal(t)[0] for t in ref.t])
    assert np.max(np.abs(x_slq[:, :3] - ref.x[:, :3])) < 1.5e-3


def test_rollout_multiplier_term_matches_an_ode_solve():
    """The compiled rollout's int lambda' g2 + rho/2 |g2|^2 dt, lambda linear between the
    policy nodes, against scipy's DOP853 of the same closed loop, interval by interval of
    the policy grid (measured: 4.9e-12 in the term, 8.8e-13 in the final state)."""
    prob, (A, B, *_) = _constrained_lq('state_only')
    F = np.array([0.0, 1.0, 1.0])
    solver = SlqSolver(prob, TIGHT)
    t = np.linspace(0.0, 2.0, 21)
    rng = np.random.default_rng(1)
    uff, K = rng.normal(0, 0.5, (21, 2)), rng.normal(0, 0.3, (21, 2, 3))
    lam, rho, x0 = np.sin(3 * t)[:, None], 7.0, np.array([0.3, -0.2, 0.5])
    traj = solver.compiled.rollout(t, uff, K, prob.p_default, 0.0, x0, 2.0, 1e-10, 1e-10, 0.01,
                                   1e-9, multipliers=lam, rho=rho)

    def rhs(tt, y):
        u = (np.array([np.interp(tt, t, uff[:, i]) for i in range(2)])
             + np.array([[np.interp(tt, t, K[:, i, j]) for j in range(3)]
                         for i in range(2)]) @ y[:3])
        g = F @ y[:3]
        return np.r_[A @ y[:3] + B @ u, np.interp(tt, t, lam[:, 0]) * g + 0.5 * rho * g * g]

    y = np.r_[x0, 0.0]
    for a, b in zip(t[:-1], t[1:]):
        y = solve_ivp(rhs, (a, b), y, method='DOP853', rtol=1e-13, atol=1e-14).y[:, -1]
    assert abs(traj.multiplier_term - y[3]) < 2e-11                      # achieved 4.9e-12
    np.testing.assert_allclose(traj.x[-1], y[:3], rtol=0, atol=4e-12)   # achieved 8.8e-13


def test_warm_start_continues_from_the_shifted_multipliers():
    """IF1-inf in the position form (multipliers of ~3 along the figure-eight), re-solved
    0.01 s later from the converged plan: with the plan's multipliers, shifted with it, the
    re-solve takes 2 steps (measured), with them dropped (zero multipliers) 8."""
    task = if1_inf_task(ee_form='position')
    solver = SlqSolver(task.problem, SlqSettings.from_config(section=task.solver_section))
    cold = solver.solve(task.x0, 0.0, task.horizon_s, p=task.p)
    assert cold.status is Status.CONVERGED, cold.reason
    pol = cold.policy
    x1 = pol.nominal(0.01)[0]
    warm = solver.solve(x1, 0.01, task.horizon_s, p=task.p, init_policy=pol)
    bare = Policy(pol.times, pol.x_nom, pol.u_nom, pol.u_ff, pol.K)
    zero = solver.solve(x1, 0.01, task.horizon_s, p=task.p, init_policy=bare)
    assert warm.status is Status.CONVERGED and zero.status is Status.CONVERGED
    assert warm.n_iterations <= 2 and zero.n_iterations >= 6


def test_policy_shift_interpolates_the_multipliers():
    t = np.linspace(0.0, 2.0, 5)
    lam = np.column_stack([t ** 2, -t])
    pol = Policy(t, np.zeros((5, 2)), np.zeros((5, 1)), np.zeros((5, 1)), np.zeros((5, 1, 2)),
                 Multipliers(lam, np.array([0.5, -0.5])))
    sh = pol.shifted(0.3, 2.5)
    for j in range(2):
        np.testing.assert_allclose(sh.multipliers.path[:, j], np.interp(sh.times, t, lam[:, j]))
    np.testing.assert_array_equal(sh.multipliers.terminal, [0.5, -0.5])
    with pytest.raises(PolicyError, match='multipliers.path'):
        Policy(t, np.zeros((5, 2)), np.zeros((5, 1)), np.zeros((5, 1)), np.zeros((5, 1, 2)),
               Multipliers(lam[:3], np.zeros(2)))


def test_penalty_method_stays_available():
    """g2_method penalty grows rho (no multipliers in the plan); multipliers keep it fixed."""
    prob, _ = _constrained_lq('state_only')
    x0 = np.array([1.0, 0.5, -0.5])
    pen = SlqSolver(prob, TIGHT.replace(g2_method='penalty')).solve(x0, 0.0, 3.0)
    mul = SlqSolver(prob, TIGHT).solve(x0, 0.0, 3.0)
    assert pen.policy.multipliers is None and mul.policy.multipliers is not None
    assert max(it.penalty for it in pen.iterations) > TIGHT.penalty_initial
    assert {it.penalty for it in mul.iterations} == {TIGHT.multiplier_penalty}


def test_problem_without_g2_has_no_multipliers():
    x, u, t, p = ca.SX.sym('x', 1), ca.SX.sym('u', 1), ca.SX.sym('t'), ca.SX.sym('p', 0)
    prob = OcpProblem.from_expressions('scalar_lq', x, u, t, p, u, ca.sumsqr(u), ca.sumsqr(x))
    res = SlqSolver(prob, SlqSettings()).solve([1.0], 0.0, 1.0)
    assert res.converged and res.policy.multipliers is None


def test_receding_horizon_re_solves_of_the_position_form_do_not_drift():
    """TIAGo's hold plan in the position form, re-solved six times over the same window in
    the receding-horizon settings (each from the last plan), against the velocity form's
    'default' solve: measured within 0.57 % (rho = 30 there drifted up to 14 %)."""
    robot = load_robot('tiago')
    x0 = robot.home_state()
    xg = x0.copy()
    xg[:3] = (0.3, 0.1, 0.0)
    p = robot.parameters(xg, robot.ee_position(x0))
    ref = SlqSolver(robot.problem('hold', 'velocity'), solver_settings('default')).solve(
        x0, 0.0, 15.0, p=p)
    assert ref.converged, ref.reason
    solver = SlqSolver(robot.problem('hold', 'position'), solver_settings('receding_horizon'))
    res = solver.solve(x0, 0.0, 15.0, p=p)
    costs = []
    for _ in range(6):
        res = solver.solve(x0, 0.0, 15.0, p=p, init_policy=res.policy.shifted(0.0, 15.0))
        assert res.status is Status.CONVERGED, res.reason
        costs.append(res.cost)
    assert np.max(np.abs(np.array(costs) / ref.cost - 1.0)) < 1e-2
