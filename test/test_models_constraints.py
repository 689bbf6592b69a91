"""Constraint oracles: AD Jacobians vs central differences (IF1, IF2), IF2 rolling/skidding,
IF2 Euler-rate dynamics vs differentiated rotations, full row rank of D at the task starts."""
import casadi as ca
import numpy as np
import pytest

from slq_mpc.models import if1, if2, irb4600
from slq_mpc.models.tasks import if1_inf_task, table1_tasks

P1 = if1.If1Params.from_config().with_(d=0.08)   # non-zero CoR offset exercises the d term
P2 = if2.If2Params.from_config()


def _jac_funcs(prob):
    s = prob.sym
    g = []
    if prob.n1:
        g.append(('g1', ca.Function('J1', [s['x'], s['u'], s['t'], s['p']],
                                    [ca.jacobian(s['g1'], s['x']), ca.jacobian(s['g1'], s['u'])])))
    if prob.n2:
        g.append(('g2', ca.Function('J2', [s['x'], s['t'], s['p']],
                                    [ca.jacobian(s['g2'], s['x'])])))
    return g


def _central(fun, z, h=1e-6):
    z = np.asarray(z, float)
    f0 = np.asarray(fun(z)).ravel()
    J = np.zeros((f0.size, z.size))
    for k in range(z.size):
        e = np.zeros_like(z)
        e[k] = h
        J[:, k] = (np.asarray(fun(z + e)).ravel() - np.asarray(fun(z - e)).ravel()) / (2 * h)
    return J


def _check_problem(prob, x, u, t, p, tol=2e-9):
    """AD vs central differences, relative to max(1, |J|) (achieved 3.1e-10 worst)."""
    for which, jf in _jac_funcs(prob):
        if which == 'g1':
            Jx, Ju = (np.asarray(a) for a in jf(x, u, t, p))
            Fx = _central(lambda z: prob.g1(z, u, t, p), x)
            Fu = _central(lambda z: prob.g1(x, z, t, p), u)
            assert np.max(np.abs(Jx - Fx)) < tol * max(1.0, np.max(np.abs(Fx)))
            assert np.max(np.abs(Ju - Fu)) < tol * max(1.0, np.max(np.abs(Fu)))
        else:
            Jx = np.asarray(jf(x, t, p)[0] if isinstance(jf(x, t, p), (list, tuple))
                            else jf(x, t, p))
            Fx = _central(lambda z: prob.g2(z, t, p), x)
            assert np.max(np.abs(Jx - Fx)) < tol * max(1.0, np.max(np.abs(Fx)))


@pytest.mark.parametrize('mode,form', [('hold', 'velocity'), ('track', 'velocity'),
                                       ('track', 'position'), ('free', 'velocity')])
def test_models_if1_constraint_jacobians_fd(mode, form):
    rng = np.random.default_rng(10)
    prob = if1.if1_problem(P1, ee_mode=mode, ee_form=form)
    for _ in range(5):
        x = np.r_[rng.uniform(-2, 2, 2), rng.uniform(-np.pi, np.pi), rng.uniform(-1.5, 1.5, 6)]
        u = rng.uniform(-0.5, 0.5, 9)
        p = if1.if1_parameters(x, rng.uniform(-1, 1, 3) + [2, 0, 1.5], k_ee=1.5,
                               fig8=(0.7, 0.9, 5.0), t0=0.3, params=P1)
        _check_problem(prob, x, u, rng.uniform(0, 5), p)


def test_models_if1_velocity_constraint_is_ee_velocity():
    """g1[1:4] + v_ref equals the finite-difference derivative of ee_position along u."""
    rng = np.random.default_rng(11)
    prob = if1.if1_problem(P1, ee_mode='hold', ee_form='velocity')
    for _ in range(5):
        x = np.r_[rng.uniform(-2, 2, 2), rng.uniform(-np.pi, np.pi), rng.uniform(-1.5, 1.5, 6)]
        u = rng.uniform(-0.5, 0.5, 9)
        hold = rng.uniform(-1, 1, 3)
        p = if1.if1_parameters(x, hold, k_ee=2.0, params=P1)
        h = 1e-6
        v_fd = (if1.ee_position(P1, x + h * u) - if1.ee_position(P1, x - h * u)) / (2 * h)
        v_ref = -2.0 * (if1.ee_position(P1, x) - hold)
        g = np.asarray(prob.g1(x, u, 0.0, p)).ravel()
        assert abs(g[0] - P1.base_model().constraint_residual(x[2], u)) < 1e-12
        np.testing.assert_allclose(g[1:], v_fd - v_ref, atol=1e-9)   # achieved 1.5e-10


def test_models_if1_track_reference_feedforward():
    """In 'track' mode, g1 = v_ee - dr_ref/dt + k (r_ee - r_ref): check dr_ref/dt by FD."""
    prob = if1.if1_problem(P1, ee_mode='track', ee_form='position')
    x = np.r_[0.2, -0.1, 0.3, 0.1, 0.4, -0.2, 0.3, -0.6, 0.2]
    p = if1.if1_parameters(x, [2.0, 0.1, 1.7], fig8=(0.8, 1.2, 5.0), t0=0.5, params=P1)
    ts = np.linspace(0.5, 5.5, 11)
    ref = if1.figure_eight_np(ts, p)
    for t, r in zip(ts, ref):
        g2 = np.asarray(prob.g2(x, t, p)).ravel()
        np.testing.assert_allclose(g2, if1.ee_position(P1, x) - r, atol=1e-12)
    np.testing.assert_allclose(ref[0], ref[-1], atol=1e-12)  # one closed loop per period
    np.testing.assert_allclose(ref[0], [2.0, 0.1, 1.7], atol=1e-12)
    probv = if1.if1_problem(P1, ee_mode='track', ee_form='velocity')
    pv = p.copy()
    pv[if1.P_KEE] = 0.0
    u = np.zeros(9)   # standing still: g1[1:] = -dr_ref/dt
    for t in (0.7, 2.0, 3.9):
        h = 1e-6
        dref = (if1.figure_eight_np(t + h, p) - if1.figure_eight_np(t - h, p))[0] / (2 * h)
        np.testing.assert_allclose(np.asarray(probv.g1(x, u, t, pv)).ravel()[1:], -dref,
                                   atol=2e-9)   # achieved 3.9e-10


def test_models_if2_constraint_jacobians_fd():
    rng = np.random.default_rng(12)
    prob = if2.if2_problem(P2)
    x0 = if2.start_state(P2)
    for _ in range(4):
        x = x0 + rng.normal(0, 0.2, if2.NX)
        u = rng.normal(0, 0.5, if2.NU)
        _check_problem(prob, x, u, 0.0, x0)


def _rolling_straight(v, steer=0.0):
    """Trunk translating at v along the wheel heading, every wheel spinning at v/r."""
    x = if2.start_state(P2, yaw=0.4)
    u = np.zeros(if2.NU)
    for i in range(4):
        x[if2.leg_index(i, if2.J_STEER)] = steer
        u[if2.leg_index(i, if2.J_SPIN)] = v / P2.wheel_radius
    u[3:5] = v * np.cos(steer), v * np.sin(steer)
    return x, u


def test_models_if2_rolling_satisfies_and_skidding_violates():
    prob = if2.if2_problem(P2)
    p = if2.start_state(P2)
    for v, steer in ((0.3, 0.0), (-0.2, 0.0), (0.25, 0.7), (0.4, -1.2)):
        x, u = _rolling_straight(v, steer)
        assert np.max(np.abs(np.asarray(prob.g1(x, u, 0.0, p)))) < 1e-12
        skid = u.copy()
        skid[list(if2.SPIN_IDX)] = 0.0                       # wheels locked: pure skid
        g = np.asarray(prob.g1(x, skid, 0.0, p)).reshape(4, 3)
        # each contact point slides with the trunk velocity (world frame, |g| = |v|)
        np.testing.assert_allclose(np.linalg.norm(g, axis=1), abs(v), rtol=1e-12)
        side = u.copy()
        side[3:5] += 0.1 * np.array([-np.sin(steer), np.cos(steer)])  # sideways slip
        g = np.asarray(prob.g1(x, side, 0.0, p)).reshape(4, 3)
        np.testing.assert_allclose(np.linalg.norm(g, axis=1), 0.1, rtol=1e-12)


def test_models_if2_turning_in_place_rolls():
    """Trunk yaw rate w with each wheel steered tangentially and spinning at w*rho/r."""
    prob = if2.if2_problem(P2)
    x = if2.start_state(P2)
    _, P_w = if2.wheel_points(P2, x)
    c = x[3:6]
    w = 0.3
    u = np.zeros(if2.NU)
    u[2] = w
    for i in range(4):
        rx, ry = P_w[i, 0] - c[0], P_w[i, 1] - c[1]
        rho = np.hypot(rx, ry)
        x[if2.leg_index(i, if2.J_STEER)] = np.arctan2(ry, rx) + np.pi / 2  # heading tangent
        u[if2.leg_index(i, if2.J_SPIN)] = w * rho / P2.wheel_radius
    assert np.max(np.abs(np.asarray(prob.g1(x, u, 0.0, x)))) < 1e-12


def test_models_if2_leg_motion_with_rolling_wheel():
    """Hip pitch moves a wheel; rolling compensation from an independent geometric FD."""
    prob = if2.if2_problem(P2)
    x = if2.start_state(P2)
    u = np.zeros(if2.NU)
    j = if2.leg_index(0, if2.J_HIP_PITCH)
    u[j] = 0.2
    # contact point motion along the wheel heading (world x, steer 0) when pitching
    h = 1e-6
    xp, xm = x.copy(), x.copy()
    xp[j] += h
    xm[j] -= h
    dC = (if2.wheel_points(P2, xp)[0][0] - if2.wheel_points(P2, xm)[0][0]) / (2 * h) * 0.2
    # bottom point still: dC_x - (w_pitch + w_spin) r = 0 (the pitch rotation turns the
    # disc too: angular velocity 0.2 about y)
    u[if2.leg_index(0, if2.J_SPIN)] = dC[0] / P2.wheel_radius - 0.2
    g = np.asarray(prob.g1(x, u, 0.0, x)).reshape(4, 3)
    assert np.max(np.abs(g[0, :2])) < 1e-10    # achieved 1.9e-11
    assert abs(g[0, 2] - dC[2]) < 1e-12        # the wheel centre moves up/down (achieved 0)
    assert np.max(np.abs(g[1:])) < 1e-12       # other legs untouched


def test_models_if2_dynamics_euler_rates():
    """R_WB(x + h f)  ~= R_WB(x) expm(skew(omega_B) h): compare R^T dR/dt with skew(omega)."""
    rng = np.random.default_rng(13)
    xs = ca.SX.sym('x', 3)
    Rf = ca.Function('R', [xs], [if2.rot_wb_sx(xs)])
    prob = if2.if2_problem(P2)
    for _ in range(10):
        x = if2.start_state(P2) + rng.normal(0, 0.3, if2.NX)
        u = rng.normal(0, 0.5, if2.NU)
        xd = np.asarray(prob.dynamics(x, u, x)).ravel()
        h = 1e-6
        R = np.asarray(Rf(x[:3]))
        dR = (np.asarray(Rf(x[:3] + h * xd[:3])) - np.asarray(Rf(x[:3] - h * xd[:3]))) / (2 * h)
        W = R.T @ dR
        w = u[:3]
        np.testing.assert_allclose(W, [[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]],
                                   atol=5e-10)   # achieved 1.0e-10
        np.testing.assert_allclose(xd[3:6], R @ u[3:6], atol=1e-12)
        np.testing.assert_allclose(xd[6:], u[6:], atol=0)


def test_models_if2_start_wheels_touch_ground():
    x = if2.start_state(P2, xy=(0.3, -0.2), yaw=1.0)
    C, Pc = if2.wheel_points(P2, x)
    np.testing.assert_allclose(Pc[:, 2], 0.0, atol=1e-12)
    np.testing.assert_allclose(C[:, 2], P2.wheel_radius, atol=1e-12)
    assert abs(x[5] - P2.nominal_height()) < 1e-12


def test_models_d_full_row_rank_at_task_starts():
    for task in table1_tasks() + [if1_inf_task(ee_form='velocity')]:
        s = task.problem.sym
        D = ca.Function('D', [s['x'], s['u'], s['t'], s['p']], [ca.jacobian(s['g1'], s['u'])])
        Dn = np.asarray(D(task.x0, np.zeros(task.problem.nu), 0.0, task.p))
        sv = np.linalg.svd(Dn, compute_uv=False)
        expected = 12 if task.robot == 'if2' else (1 if task.problem.n2 == 3 else 4)
        assert Dn.shape == (expected, task.problem.nu)
        assert np.linalg.matrix_rank(Dn) == task.problem.n1, task.name
        assert sv[-1] > 1e-2 * sv[0], (task.name, sv)


def test_models_if2_straight_wheels_without_hip_offset_lose_rank():
    """Oracle for the design choice: with hip_offset = 0 and parallel wheels, the four lateral
    rolling conditions are linearly dependent (rank 10 < 12)."""
    from dataclasses import replace
    p0 = replace(P2, hip_offset=0.0)
    prob = if2.if2_problem(p0)
    s = prob.sym
    D = ca.Function('D', [s['x'], s['u'], s['t'], s['p']], [ca.jacobian(s['g1'], s['u'])])
    x0 = if2.start_state(p0)
    assert np.linalg.matrix_rank(np.asarray(D(x0, np.zeros(26), 0.0, x0))) == 10


def test_models_if1_ee_position_consistent_with_arm_fk():
    x = np.r_[1.0, -2.0, 0.7, 0.3, 0.2, -0.4, 1.0, 0.5, -0.3]
    p_arm, _, _ = irb4600.fk_np(P1.arm, x[3:])
    c, s = np.cos(0.7), np.sin(0.7)
    pb = p_arm + [0.25, 0, 0.75]
    np.testing.assert_allclose(if1.ee_position(P1, x),
                               [1.0 + c * pb[0] - s * pb[1], -2.0 + s * pb[0] + c * pb[1], pb[2]],
                               atol=1e-12)


def test_models_if2_constraint_consistent_motion_keeps_wheels_on_ground():
    """Integrate random motions in the null space of D (g1 = 0 exactly, since g1 is linear in
    u): the wheels must stay on the ground plane, with centres at height r."""
    from scipy.linalg import null_space
    prob = if2.if2_problem(P2)
    s = prob.sym
    D = ca.Function('D', [s['x'], s['u'], s['t'], s['p']], [ca.jacobian(s['g1'], s['u'])])
    rng = np.random.default_rng(14)
    x = if2.start_state(P2)
    coef = rng.normal(0, 0.3, if2.NU - 12)

    def u_of(xk):
        N = null_space(np.asarray(D(xk, np.zeros(if2.NU), 0.0, xk)))
        return N @ coef[:N.shape[1]] * 0.5

    h = 0.01
    for _ in range(100):   # RK4, 1 s
        k1 = np.asarray(prob.dynamics(x, u_of(x), x)).ravel()
        k2 = np.asarray(prob.dynamics(x + h / 2 * k1, u_of(x + h / 2 * k1), x)).ravel()
        k3 = np.asarray(prob.dynamics(x + h / 2 * k2, u_of(x + h / 2 * k2), x)).ravel()
        k4 = np.asarray(prob.dynamics(x + h * k3, u_of(x + h * k3), x)).ravel()
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    C, Pc, A = if2.wheel_frames(P2, x)
    assert np.max(np.abs(Pc[:, 2])) < 1e-6
    np.testing.assert_allclose(C[:, 2], P2.wheel_radius * np.sqrt(1 - A[:, 2] ** 2), atol=1e-6)
    assert np.max(np.abs(A[:, 2])) > 1e-3                    # some camber occurred
    assert np.linalg.norm(x - if2.start_state(P2)) > 0.1     # it did move
