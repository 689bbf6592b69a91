"""IF1 kinematics oracles: PyBullet on the generated URDF, a hand-derived homogeneous chain,
the ICR form of the track speeds."""
import numpy as np
import pytest

from slq_mpc.models import if1, irb4600
from slq_mpc.models.if1_urdf import PYBULLET_LINK_INDEX, base_inertial_offset, write_if1_urdf

P = if1.If1Params.from_config()


def _random_states(rng, n):
    lo, hi = P.arm.q_lower, P.arm.q_upper
    q = rng.uniform(np.maximum(lo, -np.pi), np.minimum(hi, np.pi), size=(n, 6))
    base = np.column_stack([rng.uniform(-3, 3, n), rng.uniform(-3, 3, n),
                            rng.uniform(-np.pi, np.pi, n)])
    return np.hstack([base, q])


def _hom(R=np.eye(3), p=(0, 0, 0)):
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = p
    return T


def _rodrigues(axis, a):
    k = np.asarray(axis, float)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(a) * K + (1 - np.cos(a)) * K @ K


def _hand_chain(x):
    """Independent oracle: 4x4 homogeneous chain written from the data table (Rodrigues)."""
    tab = [((0, 0, 0.495), (0, 0, 1)), ((0.175, 0, 0), (0, 1, 0)), ((0, 0, 1.095), (0, 1, 0)),
           ((0, 0, 0.175), (1, 0, 0)), ((1.270, 0, 0), (0, 1, 0)), ((0.135, 0, 0), (1, 0, 0))]
    T = _hom(_rodrigues((0, 0, 1), x[2]), (x[0], x[1], 0.0)) @ _hom(p=(0.25, 0, 0.75))
    for (o, ax), q in zip(tab, x[3:]):
        T = T @ _hom(p=o) @ _hom(_rodrigues(ax, q))
    return T @ _hom(_rodrigues((0, 1, 0), np.pi / 2))


def test_models_fk_zero_pose_matches_reference():
    p, _, frames = irb4600.fk_np(P.arm, np.zeros(6))
    np.testing.assert_allclose(p, [1.580, 0, 1.765], atol=1e-12)
    np.testing.assert_allclose(frames[4][0], [1.445, 0, 1.765], atol=1e-12)  # wrist centre


def test_models_fk_matches_the_hand_chain():
    """Achieved 8.9e-16 m in position, 3.9e-16 in the rotation matrix (round-off)."""
    rng = np.random.default_rng(1)
    xs = _random_states(rng, 200)
    fun = if1.ee_position_function(P)
    batch = if1.ee_positions(P, xs)
    for x, pb in zip(xs, batch):
        T = _hand_chain(x)
        p, R = if1.ee_pose(P, x)
        assert np.max(np.abs(p - T[:3, 3])) < 1e-14
        assert np.max(np.abs(R - T[:3, :3])) < 1e-14
        assert np.max(np.abs(np.asarray(fun(x)).ravel() - T[:3, 3])) < 1e-14
        assert np.max(np.abs(pb - T[:3, 3])) < 1e-14


def test_models_fk_against_pybullet(tmp_path):
    pb = pytest.importorskip('pybullet')
    urdf = write_if1_urdf(tmp_path / 'if1.urdf', P)
    cid = pb.connect(pb.DIRECT)
    try:
        rob = pb.loadURDF(str(urdf), useFixedBase=True, flags=pb.URDF_USE_INERTIA_FROM_FILE,
                          physicsClientId=cid)
        assert pb.getNumJoints(rob, physicsClientId=cid) == 8
        names = [pb.getJointInfo(rob, j, physicsClientId=cid)[12].decode() for j in range(8)]
        assert names == list(PYBULLET_LINK_INDEX)
        for j in range(1, 7):  # limits came through
            info = pb.getJointInfo(rob, j, physicsClientId=cid)
            assert info[2] == pb.JOINT_REVOLUTE
            assert abs(info[8] - P.arm.q_lower[j - 1]) < 1e-12
            assert abs(info[11] - P.arm.qd_max[j - 1]) < 1e-12
        rng = np.random.default_rng(2)
        worst_p = worst_r = 0.0
        com = base_inertial_offset(P)
        for x in _random_states(rng, 100):
            c, s = np.cos(x[2]), np.sin(x[2])
            base_pos = np.array([x[0], x[1], 0.0]) + np.array(
                [c * com[0] - s * com[1], s * com[0] + c * com[1], com[2]])
            pb.resetBasePositionAndOrientation(
                rob, base_pos.tolist(), pb.getQuaternionFromEuler([0, 0, x[2]]),
                physicsClientId=cid)
            for j in range(6):
                pb.resetJointState(rob, j + 1, x[3 + j], physicsClientId=cid)
            st = pb.getLinkState(rob, PYBULLET_LINK_INDEX['tool0'],
                                 computeForwardKinematics=1, physicsClientId=cid)
            p_pb = np.array(st[4])
            R_pb = np.array(pb.getMatrixFromQuaternion(st[5])).reshape(3, 3)
            p, R = if1.ee_pose(P, x)
            worst_p = max(worst_p, np.max(np.abs(p - p_pb)))
            worst_r = max(worst_r, np.max(np.abs(R - R_pb)))
        # PyBullet's link states carry single-precision round-off (measured worst case
        # ~2.4e-7 m over these poses), so the hand chain above is the round-off oracle and
        # PyBullet is checked at 1e-6 m / 1e-6.
        assert worst_p < 1e-6, worst_p
        assert worst_r < 1e-6, worst_r
    finally:
        pb.disconnect(cid)


def test_models_urdf_structure_and_free_base_load(tmp_path):
    import xml.etree.ElementTree as ET
    pb = pytest.importorskip('pybullet')
    path = write_if1_urdf(tmp_path / 'sub' / 'if1.urdf', P)
    root = ET.parse(path).getroot()
    links = root.findall('link')
    assert [ln.get('name') for ln in links][0] == 'base_link' and len(links) == 9
    for ln in links:
        assert ln.find('inertial/mass') is not None, ln.get('name')
        assert float(ln.find('inertial/mass').get('value')) > 0
        assert ln.find('visual') is not None and ln.find('collision') is not None
    revs = [j for j in root.findall('joint') if j.get('type') == 'revolute']
    assert len(revs) == 6
    total = sum(float(ln.find('inertial/mass').get('value')) for ln in links)
    assert abs(total - 1500.0) < 1.0    # 1.5 t robot [P]/[C]
    cid = pb.connect(pb.DIRECT)
    try:
        rob = pb.loadURDF(str(path), [0, 0, 0], flags=pb.URDF_USE_INERTIA_FROM_FILE,
                          physicsClientId=cid)
        pos, _ = pb.getBasePositionAndOrientation(rob, physicsClientId=cid)
        np.testing.assert_allclose(pos, base_inertial_offset(P), atol=1e-6)
    finally:
        pb.disconnect(cid)
