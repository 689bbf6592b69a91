"""Mobile manipulators from URDF (slq_mpc.models.robot / urdf): forward kinematics against
Pinocchio (an independent URDF parser and kinematics library), Jacobians against finite
differences, the SX / numpy / batch evaluators against each other, the IF1 files against
config/if1.yaml."""
from pathlib import Path

import numpy as np
import pytest

from slq_mpc.models import if1
from slq_mpc.models.if1_urdf import urdf_string
from slq_mpc.models.resources import robots_dir
from slq_mpc.models.robot import load_robot

pin = pytest.importorskip('pinocchio')

ROBOTS = ('if1', 'tiago', 'omni_panda')
N_CONFIGS = 1000
# A chain with what the shipped robots lack: a prismatic joint behind a rotated origin,
# axes off the coordinate axes and negative, a continuous joint, fixed joints in between.
ODD_URDF = """<robot name="odd">
  <link name="ground"/>
  <link name="a"/><link name="b"/><link name="c"/><link name="d"/><link name="e"/>
  <link name="tool"/><link name="side"/>
  <joint name="lift" type="prismatic"><parent link="ground"/><child link="a"/>
    <origin xyz="0.1 -0.2 0.3" rpy="0.3 -0.7 1.1"/><axis xyz="0 0 1"/>
    <limit lower="-0.2" upper="0.5" effort="1" velocity="0.3"/></joint>
  <joint name="fix1" type="fixed"><parent link="a"/><child link="b"/>
    <origin xyz="0 0.05 0.1" rpy="0.2 0.1 -0.4"/></joint>
  <joint name="tilt" type="revolute"><parent link="b"/><child link="c"/>
    <origin xyz="0.2 0 0" rpy="0 0 0"/><axis xyz="0.3 -0.4 0.866"/>
    <limit lower="-2" upper="2" effort="1" velocity="1.5"/></joint>
  <joint name="spin" type="continuous"><parent link="c"/><child link="d"/>
    <origin xyz="0 0.3 0" rpy="1.2 0 0.5"/><axis xyz="0 -1 0"/>
    <limit effort="1" velocity="2"/></joint>
  <joint name="slide" type="prismatic"><parent link="d"/><child link="e"/>
    <origin xyz="0 0 0.1" rpy="0 0.6 0"/><axis xyz="0.6 0.8 0"/>
    <limit lower="0" upper="0.3" effort="1" velocity="0.2"/></joint>
  <joint name="tool_joint" type="fixed"><parent link="e"/><child link="tool"/>
    <origin xyz="0.05 0.02 0.2" rpy="0 1.5707963267948966 0"/></joint>
  <joint name="side_joint" type="revolute"><parent link="b"/><child link="side"/>
    <axis xyz="1 0 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
</robot>
"""


@pytest.fixture(scope='module', params=ROBOTS)
def robot(request):
    return load_robot(request.param)


@pytest.fixture(scope='module')
def odd_robot(tmp_path_factory):
    d = tmp_path_factory.mktemp('odd')
    (d / 'odd.urdf').write_text(ODD_URDF)
    (d / 'odd.yaml').write_text(
        'urdf: odd.urdf\nbase_link: ground\nee_link: tool\nbase: {type: omnidirectional, '
        'max_speed_mps: 1.0, max_yaw_rate_rad_s: 1.0, height_m: 0.25}\n')
    return load_robot(d / 'odd.yaml')


def _random_states(robot, rng, n):
    lo = np.maximum(robot.q_lower, -np.pi)
    hi = np.minimum(robot.q_upper, np.pi)
    q = rng.uniform(lo, hi, size=(n, robot.n_arm))
    base = np.column_stack([rng.uniform(-5, 5, n), rng.uniform(-5, 5, n),
                            rng.uniform(-np.pi, np.pi, n)])
    return np.hstack([base, q])


def _pinocchio_fk(robot):
    """World pose of ee_link by Pinocchio: base_link placed at (x, y, height, yaw), the arm
    joints set by name, every other joint at zero."""
    path = robot.urdf_path
    model = pin.buildModelFromUrdf(str(path))
    data = model.createData()
    fb, fe = model.getFrameId(robot.base_link), model.getFrameId(robot.ee_link)
    joints = [model.getJointId(n) for n in robot.joint_names]
    slots = [(model.idx_qs[j], model.nqs[j]) for j in joints]

    def fk(x):
        q = pin.neutral(model)
        for (k, nq), v in zip(slots, x[3:]):
            q[k:k + nq] = v if nq == 1 else (np.cos(v), np.sin(v))   # continuous: cos, sin
        pin.framesForwardKinematics(model, data, q)
        base_ee = data.oMf[fb].inverse() * data.oMf[fe]
        c, s = np.cos(x[2]), np.sin(x[2])
        Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        p0 = np.array([x[0], x[1], robot.base_height_m])
        return p0 + Rz @ base_ee.translation, Rz @ base_ee.rotation
    return fk


def _check_against_pinocchio(robot, seed):
    fk = _pinocchio_fk(robot)
    xs = _random_states(robot, np.random.default_rng(seed), N_CONFIGS)
    err_p = err_r = 0.0
    for x in xs:
        p_ref, R_ref = fk(x)
        p, R = robot.ee_pose(x)
        err_p = max(err_p, float(np.max(np.abs(p - p_ref))))
        err_r = max(err_r, float(np.max(np.abs(R - R_ref))))
    return xs, err_p, err_r


def test_models_robot_fk_matches_pinocchio_1000_configurations(robot):
    """Measured worst case over 1000 random configurations: 8.9e-16 m in position, 1.0e-15
    in the rotation matrix (round-off), on every robot."""
    xs, err_p, err_r = _check_against_pinocchio(robot, 7)
    assert err_p < 1e-14, err_p
    assert err_r < 1e-14, err_r
    fun = robot.ee_position_function()
    sx = np.array([np.asarray(fun(x)).ravel() for x in xs[:200]])
    np.testing.assert_allclose(sx, robot.ee_positions(xs[:200]), rtol=0, atol=1e-12)
    np.testing.assert_allclose(robot.ee_positions(xs),
                               np.array([robot.ee_position(x) for x in xs]), rtol=0,
                               atol=1e-12)


def test_models_robot_fk_odd_chain_matches_pinocchio(odd_robot):
    """Rotated prismatic origin, oblique and negative axes, continuous joint, folded fixed
    joints, a side branch off the chain and a raised base frame."""
    assert odd_robot.joint_names == ('lift', 'tilt', 'spin', 'slide')
    assert odd_robot.q_lower[2] == -np.inf and odd_robot.qd_max[2] == 2.0
    _, err_p, err_r = _check_against_pinocchio(odd_robot, 8)
    assert err_p < 1e-14, err_p      # measured 8.9e-16 m
    assert err_r < 1e-14, err_r      # measured 7.2e-16


def test_models_robot_jacobian_matches_finite_differences(robot):
    """Central differences of the numpy position, step 1e-6: truncation ~1e-12, round-off
    ~1e-10 (measured worst over 50 states: 7.1e-10 IF1, 4.1e-10 TIAGo, 4.7e-10 omni_panda)."""
    rng = np.random.default_rng(3)
    h = 1e-6
    worst = 0.0
    for x in _random_states(robot, rng, 50):
        J = robot.ee_jacobian(x)
        assert J.shape == (3, robot.nx)
        fd = np.empty_like(J)
        for k in range(robot.nx):
            e = np.zeros(robot.nx)
            e[k] = h
            fd[:, k] = (robot.ee_position(x + e) - robot.ee_position(x - e)) / (2 * h)
        worst = max(worst, float(np.max(np.abs(J - fd))))
    assert worst < 2e-9, worst


def test_models_robot_if1_files_agree_with_config():
    """config/robots/if1.urdf is what if1_urdf writes from config/if1.yaml, and the robot
    YAML resolves to the same model (equal fingerprints) as If1Params."""
    params = if1.If1Params.from_config()
    assert (robots_dir() / 'if1.urdf').read_text(encoding='utf-8') == urdf_string(params)
    shipped, legacy = load_robot('if1'), if1.if1_robot(params)
    assert shipped.fingerprint == legacy.fingerprint
    np.testing.assert_array_equal(shipped.u_ub, params.u_ub)
    np.testing.assert_array_equal(shipped.x_lb, params.x_lb)
    np.testing.assert_array_equal(shipped.R_diag, params.R_diag)
    assert shipped.joint_names == params.arm.names


def test_models_robot_sizes_and_limits_follow_the_urdf(robot):
    assert robot.nx == robot.nu == 3 + robot.n_arm
    assert len(robot.joint_names) == robot.n_arm
    assert robot.x_lb.shape == robot.x_ub.shape == robot.u_ub.shape == (robot.nx,)
    assert robot.R_diag.shape == (robot.nu,) and robot.Qf_diag.shape == (robot.nx,)
    assert np.all(robot.q_lower <= robot.q_home) and np.all(robot.q_home <= robot.q_upper)
    assert robot.p_layout.n == robot.nx + 10
    model = pin.buildModelFromUrdf(str(robot.urdf_path))
    for i, name in enumerate(robot.joint_names):
        jid = model.getJointId(name)
        k = model.idx_qs[jid]
        assert robot.q_lower[i] == pytest.approx(model.lowerPositionLimit[k], abs=1e-12)
        assert robot.q_upper[i] == pytest.approx(model.upperPositionLimit[k], abs=1e-12)
        assert robot.qd_max[i] == pytest.approx(model.velocityLimit[model.idx_vs[jid]],
                                                abs=1e-12)


def test_models_robot_tiago_base_gauge_from_its_wheels():
    """The YAML's half gauge is the wheel joints' lateral offset in the URDF (Pinocchio)."""
    tiago = load_robot('tiago')
    model = pin.buildModelFromUrdf(str(tiago.urdf_path))
    data = model.createData()
    pin.framesForwardKinematics(model, data, pin.neutral(model))
    ys = [data.oMi[model.getJointId(n)].translation[1]
          for n in ('wheel_left_joint', 'wheel_right_joint')]
    assert tiago.base.half_gauge_m == pytest.approx((ys[0] - ys[1]) / 2, abs=1e-9)
    assert tiago.base.kind == 'differential' and tiago.nx == 11
    assert Path(tiago.urdf_path).name == 'tiago_no_hand.urdf'
