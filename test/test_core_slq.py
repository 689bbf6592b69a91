"""Constrained SLQ against independent references (Riccati/CARE, fine-grid NLP, KKT)."""
import ast
import pathlib
import re
from dataclasses import replace

import casadi as ca
import numpy as np
import pytest
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.integrate import solve_ivp

from slq_mpc.bench.transcription import solve_nlp
from slq_mpc.config import load_yaml
from slq_mpc.core.codegen import KERNEL_SOURCES, KERNELS, set_block
from slq_mpc.core.compiled import E_NONFINITE
from slq_mpc.core.errors import NumericalError, PolicyError, ProblemDefinitionError
from slq_mpc.core.line_search import LineSearchResult
from slq_mpc.core.policy import Policy
from slq_mpc.core.problem import OcpProblem
from slq_mpc.core.slq import SlqSettings, SlqSolver, Status
from slq_mpc.errors import ConfigError
from slq_mpc.settings import markdown_table, specs

TIGHT = SlqSettings(rtol_forward=1e-9, atol_forward=1e-9, rtol_backward=1e-10,
                    atol_backward=1e-10)


def _syms(nx, nu, np_=0):
    return ca.SX.sym('x', nx), ca.SX.sym('u', nu), ca.SX.sym('t'), ca.SX.sym('p', np_)


def lq_problem(name='lq2'):
    x, u, t, p = _syms(2, 1)
    A = np.array([[0, 1], [-0.5, -0.1]])
    B = np.array([[0], [1.]])
    Q, R, Qf = np.diag([1, 0.5]), np.array([[0.2]]), np.diag([5, 1.])
    prob = OcpProblem.from_expressions(name, x, u, t, p, ca.mtimes(A, x) + ca.mtimes(B, u),
                                       0.5 * ca.bilin(Q, x, x) + 0.5 * ca.bilin(R, u, u),
                                       0.5 * ca.bilin(Qf, x, x))
    return prob, (A, B, Q, R, Qf)


def unicycle_problem(d=0.1):
    """Two-wheel base of Sec. IV-A: x = [x, y, theta], u = xdot, CoR offset d."""
    x, u, t, p = _syms(3, 3, 3)
    g1 = u[1] * ca.cos(x[2]) - u[0] * ca.sin(x[2]) - u[2] * d
    e = x - p
    return OcpProblem.from_expressions('unicycle', x, u, t, p, u, ca.sumsqr(u),
                                       30 * ca.sumsqr(e), g1=g1, p_default=[1, 0.5, 0.3])


def test_unconstrained_lq_one_iteration_matches_riccati_ode():
    prob, (A, B, Q, R, Qf) = lq_problem()
    T = 4.0
    res = SlqSolver(prob, TIGHT).solve([1.0, 0.0], 0.0, T)
    assert res.converged, res.reason
    assert res.n_iterations == 1
    # independent fine ODE solve of the Riccati equation backward from T
    Ri = np.linalg.inv(R)

    def rhs(t, s):
        S = s.reshape(2, 2)
        return -(A.T @ S + S @ A - S @ B @ Ri @ B.T @ S + Q).ravel()

    sol = solve_ivp(rhs, (T, 0.0), Qf.ravel(), rtol=1e-12, atol=1e-12, dense_output=True)
    pol = res.policy
    for k in range(0, len(pol.times), 7):
        S = sol.sol(pol.times[k]).reshape(2, 2)
        K_ref = -Ri @ B.T @ S
        np.testing.assert_allclose(pol.K[k], K_ref, rtol=1e-9, atol=0)  # achieved 1.3e-10
    # optimal cost = x0' S(0) x0 / 2
    S0 = sol.sol(0.0).reshape(2, 2)
    J_ref = 0.5 * np.array([1, 0]) @ S0 @ np.array([1, 0])
    assert res.cost == pytest.approx(J_ref, rel=5e-7)   # achieved 6.8e-8


def test_long_horizon_gain_matches_care():
    prob, (A, B, Q, R, Qf) = lq_problem('lq2b')
    res = SlqSolver(prob, TIGHT).solve([1.0, 0.0], 0.0, 30.0)
    P = sla.solve_continuous_are(A, B, Q, R)
    K_inf = -np.linalg.solve(R, B.T @ P)
    # achieved 1.2e-15 (round-off), bound at 100x of it for other BLAS builds
    np.testing.assert_allclose(res.policy.K[0], K_inf, rtol=1e-13)


def _constrained_lq(kind):
    x, u, t, p = _syms(3, 2)
    A = np.array([[0, 1, 0], [0, 0, 1], [-0.2, 0, -0.3]])
    B = np.array([[0, 0], [1, 0], [0, 1.]])
    Q, R = np.diag([1, 0.1, 0.1]), np.diag([1, 2.])
    C, D, e, F, h = None, None, None, None, None
    g1 = g2 = None
    if kind == 'state_input':
        C, D, e = np.array([[0.5, 0, 1]]), np.array([[1, -1.]]), np.array([0.2])
        g1 = ca.mtimes(C, x) + ca.mtimes(D, u) + e
    else:
        F, h = np.array([[0, 1, 1.]]), np.array([-0.0])
        g2 = ca.mtimes(F, x) + h
    prob = OcpProblem.from_expressions(
        'clq_' + kind, x, u, t, p, ca.mtimes(A, x) + ca.mtimes(B, u),
        0.5 * ca.bilin(Q, x, x) + 0.5 * ca.bilin(R, u, u), 5.0 * ca.sumsqr(x), g1=g1, g2=g2)
    return prob, (A, B, Q, R, C, D, e, F, h)


def test_equality_constrained_lq_matches_kkt():
    """State-input constraint; the state-only case: test_core_g2_multipliers.py."""
    prob, (A, B, Q, R, C, D, e, F, h) = _constrained_lq('state_input')
    x0 = np.array([1.0, 0.5, -0.5])
    T = 3.0
    res = SlqSolver(prob, TIGHT.replace(max_iterations=30)).solve(x0, 0.0, T)
    assert res.status is Status.CONVERGED, res.reason
    # terminal cost 5|x|^2 = 0.5 x' (10 I) x in the reference
    Qf = 10 * np.eye(3)
    J_ref, x_ref, u_ref = _kkt_reference(A, B, Q, R, C, D, e, F, h, x0, T, 600, Qf)
    assert res.cost == pytest.approx(J_ref, rel=1e-4)     # achieved 1.4e-5
    ts = np.linspace(0, T, 601)
    x_slq = np.array([res.policy.nominal(t)[0] for t in ts])
    assert np.max(np.abs(x_slq - x_ref)) < 6e-3           # achieved 2.0e-3
    assert res.ise_g1 < 1e-20                             # achieved 2e-30 (projected)


def _kkt_reference(A, B, Q, R, C, D, e, F, h, x0, T, n, Qf):
    """Direct KKT solve of the trapezoidal discretisation (inputs at nodes) of the LQ problem."""
    nx, nu = B.shape
    dt = T / n
    nz = (n + 1) * (nx + nu)
    H = np.zeros((nz, nz))
    w = np.full(n + 1, dt)
    w[0] = w[-1] = dt / 2
    rows, rhs = [], []
    for k in range(n + 1):
        a = k * (nx + nu)
        H[a:a + nx, a:a + nx] += w[k] * Q + (Qf if k == n else 0)
        H[a + nx:a + nx + nu, a + nx:a + nx + nu] += w[k] * R
        if C is not None:
            row = np.zeros((C.shape[0], nz))
            row[:, a:a + nx], row[:, a + nx:a + nx + nu] = C, D
            rows.append(row)
            rhs.append(-e)
        if F is not None and k > 0:
            row = np.zeros((F.shape[0], nz))
            row[:, a:a + nx] = F
            rows.append(row)
            rhs.append(-h)
    row = np.zeros((nx, nz))
    row[:, :nx] = np.eye(nx)
    rows.append(row)
    rhs.append(x0)
    for k in range(n):
        a, b = k * (nx + nu), (k + 1) * (nx + nu)
        row = np.zeros((nx, nz))
        row[:, a:a + nx] = -np.eye(nx) - 0.5 * dt * A
        row[:, a + nx:a + nx + nu] = -0.5 * dt * B
        row[:, b:b + nx] = np.eye(nx) - 0.5 * dt * A
        row[:, b + nx:b + nx + nu] = -0.5 * dt * B
        rows.append(row)
        rhs.append(np.zeros(nx))
    G, g = sp.csr_matrix(np.vstack(rows)), np.concatenate(rhs)
    K = sp.bmat([[sp.csr_matrix(H), G.T], [G, None]], format='csc')
    z = spla.spsolve(K, np.concatenate([np.zeros(nz), g]))[:nz]
    zz = z.reshape(n + 1, nx + nu)
    return 0.5 * z @ H @ z, zz[:, :nx], zz[:, nx:]


def test_nonholonomic_matches_ipopt_and_satisfies_constraint():
    prob = unicycle_problem()
    res = SlqSolver(prob, SlqSettings()).solve([0, 0, 0], 0.0, 5.0)
    assert res.converged, res.reason
    assert res.ise_g1 < 1e-7                               # achieved 2.5e-8
    ref = solve_nlp(prob, [0, 0, 0], 0.0, 5.0, n=400)
    assert ref.success
    assert res.cost == pytest.approx(ref.cost, rel=1e-3)   # achieved 2.5e-4
    # trajectories agree
    x_slq = np.array([res.policy.nominal(t)[0] for t in ref.t])
    assert np.max(np.abs(x_slq - ref.x)) < 6e-3            # achieved 1.9e-3
    # independent check of the constraint along the nominal
    xs, us = res.policy.x_nom, res.policy.u_nom
    g = us[:, 1] * np.cos(xs[:, 2]) - us[:, 0] * np.sin(xs[:, 2]) - 0.1 * us[:, 2]
    assert np.max(np.abs(g)) < 5e-4                        # achieved 1.4e-4


def test_projected_rollout_rolls_exactly_and_matches_ipopt():
    """project_rollout: every forward pass satisfies g1 to round-off, the optimum is the
    same as without projection / IPOPT."""
    prob = unicycle_problem()
    res = SlqSolver(prob, SlqSettings(project_rollout=True)).solve([0, 0, 0], 0.0, 5.0)
    assert res.converged, res.reason
    assert res.ise_g1 < 1e-20 and all(it.ise_g1 < 1e-20 for it in res.iterations)
    xs, us = res.policy.x_nom, res.policy.u_nom
    g = us[:, 1] * np.cos(xs[:, 2]) - us[:, 0] * np.sin(xs[:, 2]) - 0.1 * us[:, 2]
    assert np.max(np.abs(g)) < 1e-14                       # achieved 5.3e-16
    ref = solve_nlp(prob, [0, 0, 0], 0.0, 5.0, n=400)
    assert res.cost == pytest.approx(ref.cost, rel=5e-4)   # achieved 1.2e-4


def test_projected_rollout_is_a_second_order_correction():
    """A feedforward step eps * du in the null space of D (what an SLQ step is) from a
    feasible nominal: projected and plain closed loops then differ by O(eps^2) (the LQ
    model of the projected rollout is the plain one)."""
    prob = unicycle_problem()
    solver = SlqSolver(prob, TIGHT.replace(project_rollout=True))
    pol = solver.solve([0, 0, 0], 0.0, 5.0).policy
    th = pol.x_nom[:, 2]
    D = np.stack([-np.sin(th), np.cos(th), -0.1 * np.ones_like(th)], axis=1)
    du = np.random.default_rng(0).standard_normal(pol.u_ff.shape)
    du -= D * (np.sum(D * du, axis=1) / np.sum(D * D, axis=1))[:, None]

    def gap(eps):
        uff = pol.u_ff + eps * du
        a, b = (solver.compiled.rollout(pol.times, uff, pol.K, prob.p_default, 0.0,
                                        np.zeros(3), 5.0, 1e-10, 1e-10, 0.01, 1e-9,
                                        project=pr) for pr in (False, True))
        return b.x[-1] - a.x[-1], a.ise_g1, b.ise_g1

    g0 = gap(0.0)[0]      # interpolation between nodes only: tiny
    (g1, ise_plain, ise_proj), (g2, _, _) = gap(1e-1), gap(1e-2)
    assert np.abs(g0).max() < 1e-4 and ise_proj < 1e-3 * ise_plain
    d1, d2 = np.abs(g1 - g0).max(), np.abs(g2 - g0).max()
    assert d2 < d1 / 30    # quadratic: 100x smaller for 10x smaller eps


def test_rollout_node_cap_raises():
    prob = unicycle_problem()
    solver = SlqSolver(prob, SlqSettings())
    pol = Policy.zero(0.0, 5.0, np.zeros(3), 3)
    with pytest.raises(NumericalError, match='more than 10 nodes'):
        solver.compiled.rollout(pol.times, pol.u_ff, pol.K, prob.p_default, 0.0,
                                np.zeros(3), 5.0, 1e-6, 1e-6, 0.1, 1e-9, max_nodes=10)


def test_rollout_interval_node_cap_counts_nodes_per_policy_interval():
    """The per-interval cap rejects a rollout that crowds nodes into one interval of the policy
    grid and leaves one spreading the same nodes over the grid alone."""
    prob = unicycle_problem()
    solver = SlqSolver(prob, SlqSettings())

    def roll(n_pol, cap):
        t = np.linspace(0.0, 5.0, n_pol)
        pol = Policy(t, np.zeros((n_pol, 3)), np.zeros((n_pol, 3)), np.zeros((n_pol, 3)),
                     np.zeros((n_pol, 3, 3)))
        return solver.compiled.rollout(pol.times, pol.u_ff, pol.K, prob.p_default, 0.0,
                                       np.zeros(3), 5.0, 1e-6, 1e-6, 0.1, 1e-9,
                                       max_interval_nodes=cap)

    assert len(roll(2, 0).t) > 40                  # max step 0.1 s: ~50 nodes in 5 s
    with pytest.raises(NumericalError, match='more than 20 nodes in one policy interval'):
        roll(2, 20)                                # one interval holds them all
    assert len(roll(51, 20).t) == len(roll(2, 0).t)   # 0.1-s grid: ~1 node per interval


def test_tighter_tolerances_give_more_nodes():
    prob = unicycle_problem()
    nodes = []
    for tol in (1e-3, 1e-6, 1e-9):
        s = SlqSettings(rtol_forward=tol, atol_forward=tol, rtol_backward=tol,
                        atol_backward=tol, max_step_s=1.0)
        nodes.append(len(SlqSolver(prob, s).solve([0, 0, 0], 0.0, 5.0).policy.times))
    assert nodes[0] < nodes[1] < nodes[2]


def test_warm_start_after_perturbation_converges_fast():
    prob = unicycle_problem()
    solver = SlqSolver(prob, SlqSettings())
    res = solver.solve([0, 0, 0], 0.0, 5.0)
    assert res.converged
    # half a second later, slightly off the plan
    x_pert = res.policy.nominal(0.5)[0] + np.array([0.01, -0.01, 0.01])
    warm = solver.solve(x_pert, 0.5, 5.0, init_policy=res.policy)
    assert warm.converged, warm.reason
    assert warm.n_iterations <= 3
    cold = solver.solve(x_pert, 0.5, 5.0)
    assert warm.n_iterations < cold.n_iterations
    assert warm.cost == pytest.approx(cold.cost, rel=1e-2)


def test_soft_limits_reduce_violation_and_report_it():
    x, u, t, p = _syms(3, 3, 3)
    g1 = u[1] * ca.cos(x[2]) - u[0] * ca.sin(x[2]) - u[2] * 0.1
    common = dict(g1=g1, p_default=[2, 0, 0])
    free = OcpProblem.from_expressions('lim_free', x, u, t, p, u, ca.sumsqr(u),
                                       30 * ca.sumsqr(x - p), **common)
    lim = OcpProblem.from_expressions('lim_box', x, u, t, p, u, ca.sumsqr(u),
                                      30 * ca.sumsqr(x - p), u_bounds=([-0.3] * 3, [0.3] * 3),
                                      limit_weight=1e3, **common)
    fine = SlqSettings(max_step_s=0.02)  # the penalty's kink needs nodes to resolve it
    r_free = SlqSolver(free, fine).solve([0, 0, 0], 0.0, 4.0)
    r_lim = SlqSolver(lim, fine).solve([0, 0, 0], 0.0, 4.0)
    assert np.max(np.abs(r_free.policy.u_nom[:, 0])) > 0.4
    assert r_lim.iterations[-1].limit_violation < 0.05
    assert np.max(np.abs(r_lim.policy.u_nom[:, 0])) < 0.35


# ------------------------------------------------------------------ bad input


def test_inconsistent_dimensions_raise():
    x, u, t, p = _syms(3, 2)
    with pytest.raises(ProblemDefinitionError, match='dynamics'):
        OcpProblem.from_expressions('bad', x, u, t, p, u, ca.sumsqr(u), ca.sumsqr(x))
    with pytest.raises(ProblemDefinitionError, match='g1'):
        OcpProblem.from_expressions('bad', x, u, t, p, ca.vertcat(u, 0), ca.sumsqr(u),
                                    ca.sumsqr(x), g1=ca.vertcat(u, u[0]))
    prob = unicycle_problem()
    solver = SlqSolver(prob)
    with pytest.raises(ProblemDefinitionError, match='x0'):
        solver.solve([0, 0], 0.0, 1.0)
    with pytest.raises(ProblemDefinitionError, match='NaN'):
        solver.solve([0, np.nan, 0], 0.0, 1.0)
    with pytest.raises(ProblemDefinitionError, match='parameter'):
        solver.solve([0, 0, 0], 0.0, 1.0, p=[1, 2])
    with pytest.raises(PolicyError):
        Policy(np.array([0.0, 1.0]), np.zeros((2, 3)), np.zeros((2, 3)), np.zeros((2, 3)),
               np.zeros((2, 3, 2)))


def test_rank_loss_of_D_is_reported_with_location():
    # g1 = [u0 - u1, x0 * u1]: D = [[1, -1], [0, x0]] is singular where x0 = 0.
    x, u, t, p = _syms(2, 2)
    g1 = ca.vertcat(u[0] - u[1], x[0] * u[1])
    prob = OcpProblem.from_expressions('rank', x, u, t, p, u, ca.sumsqr(u),
                                       ca.sumsqr(x - ca.DM([1, 1])), g1=g1)
    res = SlqSolver(prob).solve([0.0, -1.0], 0.0, 2.0)
    assert res.status is Status.RANK_DEFICIENT
    assert 'full row rank at node 0' in res.reason and 't = 0.0000' in res.reason


def test_nan_in_a_pass_stops_with_diagnostic_and_keeps_last_policy():
    # L = u^2 + sqrt(x): finite at the start x = 0, but its gradient 1/(2 sqrt(x)) is Inf.
    x, u, t, p = _syms(1, 1)
    prob = OcpProblem.from_expressions('nan', x, u, t, p, u, ca.sumsqr(u) + ca.sqrt(x[0]),
                                       10 * ca.sumsqr(x - 2.0))
    res = SlqSolver(prob).solve([0.0], 0.0, 2.0)
    assert res.status is Status.NUMERICAL_ERROR
    assert 'NaN/Inf in the LQ approximation at node 0' in res.reason
    assert np.all(np.isfinite(res.policy.u_ff)) and np.all(res.policy.u_ff == 0)


def test_no_convergence_returns_best_policy_with_flag():
    prob = unicycle_problem()
    res = SlqSolver(prob, SlqSettings(max_iterations=1)).solve([0, 0, 0], 0.0, 5.0)
    assert res.status is Status.MAX_ITERATIONS and not res.converged
    assert 'no convergence' in res.reason
    assert res.n_iterations == 1
    assert res.cost < 0.25 * 30 * (1 + 0.25 + 0.09)  # below the zero policy's cost


def test_core_does_not_import_rclpy():
    root = pathlib.Path(__file__).resolve().parents[1] / 'slq_mpc'
    files = [f for sub in ('core', 'models', 'sim', 'mpc') for f in (root / sub).glob('*.py')]
    files += [root / n for n in ('settings.py', 'errors.py', 'config.py',
                                 'experiments/scenarios.py', 'experiments/metrics.py',
                                 'experiments/closed_loop.py')]
    for f in files:
        for node in ast.walk(ast.parse(f.read_text())):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            assert not any(n.split('.')[0] == 'rclpy' for n in names), f


def test_settings_reject_unknown_backward_method():
    with pytest.raises(ConfigError, match='backward_method'):
        SlqSettings(backward_method='rk4')


def test_settings_are_documented_and_checked_with_the_key_and_the_file_section():
    """Every solver setting has a description and a range; unknown names and bad values
    from a file raise ConfigError naming the setting and where it came from."""
    for spec in specs(SlqSettings):
        assert spec.doc and (spec.range_text() or spec.kind == 'bool'), spec.name
    with pytest.raises(ConfigError, match=r"'cost_toll' \(did you mean 'cost_tol'\?\) in "
                                          r"solver.yaml, section 'x'"):
        SlqSettings.from_dict({'cost_toll': 1e-3}, "solver.yaml, section 'x'")
    with pytest.raises(ConfigError, match=r"alpha_min=2.0 is not in \(0, 1\]"):
        SlqSettings.from_dict({'alpha_min': 2.0})
    with pytest.raises(ConfigError, match='max_iterations.*an integer'):
        SlqSettings.from_dict({'max_iterations': 2.5})
    with pytest.raises(ConfigError, match="no section 'nowhere'"):
        SlqSettings.from_config(section='nowhere')
    with pytest.raises(ConfigError, match='min_step_s'):
        SlqSettings(min_step_s=1.0, max_step_s=0.1)
    for section in load_yaml('solver'):      # every section of config/solver.yaml is valid
        SlqSettings.from_config(section=section)
    hold = SlqSettings.from_config(section='if1_hold')
    assert hold.project_rollout and hold.max_iterations == 30
    assert hold.replace(max_iterations=5).max_iterations == 5
    with pytest.raises(ConfigError, match='unknown parameter'):
        hold.replace(hessian_model='lagrangian')


def test_settings_table_in_the_algorithm_doc_is_generated_from_the_fields():
    doc = (pathlib.Path(__file__).resolve().parents[1] / 'docs' / 'algorithm.md').read_text()
    table = doc.split('<!-- settings table: SlqSettings -->\n')[1].split('\n<!-- end')[0]
    assert table == markdown_table(SlqSettings)


def test_every_kernel_source_enters_the_library_cache_key():
    """kernels.c includes the other kernel files (one translation unit); each of them is a
    source of the cache key, so editing any one rebuilds the libraries."""
    included = re.findall(r'#include "([^"]+)"', KERNELS.read_text())
    names = {f.name for f in KERNEL_SOURCES}
    assert names == {KERNELS.name, *included}
    assert names == {f.name for f in KERNELS.parent.glob('*.c')}


def test_interp_rows_matches_numpy_interp_per_column():
    from slq_mpc.core.slq import _interp_rows
    rng = np.random.default_rng(1)
    for _ in range(50):
        tp = np.unique(rng.uniform(0.0, 5.0, rng.integers(2, 40)))
        if len(tp) < 2:
            continue
        yp = rng.standard_normal((len(tp), 4))
        t = np.concatenate([rng.uniform(-1.0, 6.0, 30), tp])   # outside, inside, on nodes
        ref = np.column_stack([np.interp(t, tp, yp[:, i]) for i in range(4)])
        np.testing.assert_allclose(_interp_rows(t, tp, yp), ref, rtol=0, atol=1e-12)


def test_compiled_terminal_cost_matches_casadi():
    prob = unicycle_problem()
    cp = SlqSolver(prob, SlqSettings()).compiled
    s = prob.sym
    H, g = ca.hessian(s['Phi'], s['x'])
    ref = ca.Function('ref', [s['x'], s['p']], [s['Phi'], g, ca.densify(H)])
    rng = np.random.default_rng(2)
    for _ in range(10):
        x, p = rng.standard_normal(3), rng.standard_normal(prob.np_)
        v, gv, Hv = cp.terminal(x, p)
        v_ref, g_ref, H_ref = (np.asarray(a, float) for a in ref(x, p))
        assert abs(v - v_ref.item()) < 1e-12
        np.testing.assert_allclose(gv, g_ref.ravel(), atol=1e-12)
        np.testing.assert_allclose(Hv, H_ref, atol=1e-12)
    with pytest.raises(ValueError, match='do not match'):
        cp.terminal(np.zeros(4), np.zeros(prob.np_))


class _TinyStep(SlqSolver):
    """Accepts, at every iteration, the alpha = 0 rollout with its cost lowered by 1e-9 and
    reported as the step ``alpha``: a step that changes J by (almost) nothing."""

    alpha = 0.5

    def _line_search(self, run, step):
        uff = step.feedforward(run.cur.traj, 0.0, 0.0)
        cand = self._evaluate(self._rollout(run.cur.traj.t, uff, step.L, run.p, run.t0, run.x0,
                                            run.tf), run.p)
        return LineSearchResult(step, replace(cand, cost=run.cur.cost - 1e-9), self.alpha, 1.0,
                                uff)


@pytest.mark.parametrize('alpha', [0.5, 1.0])
def test_small_cost_change_is_not_convergence_while_the_model_predicts_a_decrease(alpha):
    """A step that changes J by little, backtracked or full, is not convergence while the
    LQ model still predicts a decrease (IF2-B stopped 3 % above a local minimum after a
    backtracked one; a full step across a valley does the same). The predicted
    decrease decides: from a converged solve's policy the solver stops at once."""
    prob = unicycle_problem()
    solver = _TinyStep(prob, SlqSettings(max_iterations=4))
    solver.alpha = alpha
    res = solver.solve([0, 0, 0], 0.0, 5.0)
    assert res.status is Status.MAX_ITERATIONS and res.n_iterations == 4, res.reason
    done = SlqSolver(prob, SlqSettings()).solve([0, 0, 0], 0.0, 5.0)
    assert done.converged and 'predicted' in done.reason, done.reason
    again = SlqSolver(prob, SlqSettings()).solve([0, 0, 0], 0.0, 5.0, init_policy=done.policy)
    assert again.converged and again.n_iterations == 0, again.reason


def test_riccati_sweep_through_a_conjugate_point_reports_nonfinite():
    """With Q indefinite enough the LQ problem has a conjugate point: the sweep takes tiny
    steps until S overflows and reports NaN/Inf at a node."""
    prob, (A, B, Q, R, Qf) = lq_problem('lq_escape')
    solver = SlqSolver(prob, TIGHT)
    cp = solver.compiled
    t = np.linspace(0.0, 10.0, 101)
    traj = cp.rollout(t, np.zeros((101, 1)), np.zeros((101, 1, 2)), np.zeros(0), 0.0,
                      np.array([1.0, 0.0]), 10.0, 1e-8, 1e-8, 0.1, 1e-9)
    lq = cp.lq(traj, np.zeros(0))
    set_block(lq, cp.lq_blocks, 'Q', np.tile(np.diag([-20.0, -20.0]), (len(traj.t), 1, 1)))
    proj = cp.project(lq, 0.0, 1e-10)
    assert proj.ok and proj.node == -1
    sweep = cp.riccati(traj.t, proj.coef, np.zeros((2, 2)), np.zeros(2), 1e-6, 1e-6, 0.1)
    assert sweep.code == E_NONFINITE and not sweep.ok and 0 <= sweep.node < len(traj.t) - 1


class _FailFirst(SlqSolver):
    """Its line search rejects every step of the unregularised model (R as given)."""

    def _line_search(self, run, step):
        return super()._line_search(run, step) if step.input_shift > 0 else None


def test_failed_line_search_retries_with_a_regularised_input_hessian():
    """No acceptable step: the iteration retries with R + mu I (mu = 1, 10, 100, as DDP
    raises its regularisation), takes that step and records mu; without retries the solve
    ends LINE_SEARCH_FAILED."""
    prob = unicycle_problem()
    res = _FailFirst(prob, SlqSettings()).solve([0, 0, 0], 0.0, 5.0)
    assert res.converged, res.reason
    assert res.iterations and all(it.input_shift == 1.0 for it in res.iterations)
    assert list(SlqSettings().retry_input_shifts()) == [1.0, 10.0, 100.0]
    off = _FailFirst(prob, SlqSettings(retry_input_shift=0.0)).solve([0, 0, 0], 0.0, 5.0)
    assert off.status is Status.LINE_SEARCH_FAILED and not off.iterations
    plain = SlqSolver(prob, SlqSettings()).solve([0, 0, 0], 0.0, 5.0)
    assert all(it.input_shift == 0.0 for it in plain.iterations)
    assert res.cost == pytest.approx(plain.cost, rel=1e-3)


def test_final_policy_is_consistent_with_the_returned_nominal():
    """A solve that ends on an accepted step returns the alpha = 0 policy of one more LQ
    step around that nominal: u_ff + K x_nom = u_nom meets g1 = 0 at its nodes, and its
    closed loop reproduces the nominal."""
    prob = unicycle_problem()
    s = SlqSettings(project_rollout=True, max_iterations=2)
    res = SlqSolver(prob, s).solve([0, 0, 0], 0.0, 5.0)
    assert res.status is Status.MAX_ITERATIONS
    pol = res.policy
    xs, us = pol.x_nom, pol.u_ff + np.einsum('kij,kj->ki', pol.K, pol.x_nom)
    np.testing.assert_allclose(us, pol.u_nom, atol=1e-12)
    g = us[:, 1] * np.cos(xs[:, 2]) - us[:, 0] * np.sin(xs[:, 2]) - 0.1 * us[:, 2]
    closed = SlqSolver(prob, SlqSettings(max_iterations=1)).compiled.rollout(
        pol.times, pol.u_ff, pol.K, prob.p_default, 0.0, np.zeros(3), 5.0, 1e-10, 1e-10,
        0.01, 1e-9)
    assert np.max(np.abs(g)) < 1e-10
    assert res.lq_iterations == 3             # two iterations and the final LQ step
    # the consistent policy's closed loop ends where the returned nominal ends
    assert np.abs(closed.x[-1] - res.policy.x_nom[-1]).max() < 1e-3


def test_iteration_limit_reached_at_the_optimum_counts_as_converged():
    """The final LQ step at the iteration limit also tests convergence: a solve limited to
    exactly the iterations it needs is converged; one iteration fewer is not."""
    prob = unicycle_problem()
    k = SlqSolver(prob, SlqSettings()).solve([0, 0, 0], 0.0, 5.0).n_iterations
    assert k >= 2
    res = SlqSolver(prob, SlqSettings(max_iterations=k)).solve([0, 0, 0], 0.0, 5.0)
    assert res.converged and 'after the last iteration' in res.reason, res.reason
    res = SlqSolver(prob, SlqSettings(max_iterations=k - 1)).solve([0, 0, 0], 0.0, 5.0)
    assert res.status is Status.MAX_ITERATIONS
