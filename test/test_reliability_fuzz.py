"""Fuzzing the message decoders of slq_mpc.ros.conversions: >= 10 000 seeded random
and mutated inputs. Every input is either decoded into values that match an independent
reading of the message, or rejected with PolicyError / ValueError naming the field; nothing
else may escape (no IndexError, TypeError, OverflowError, ...)."""
from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

pytest.importorskip('rclpy')

from geometry_msgs.msg import PoseWithCovarianceStamped  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import MultiArrayDimension  # noqa: E402

from slq_mpc.core.errors import PolicyError  # noqa: E402
from slq_mpc.core.policy import Policy  # noqa: E402
from slq_mpc.models.planar import wrap_angle  # noqa: E402
from slq_mpc.ros import conversions as cv  # noqa: E402
from slq_mpc.ros import plan_message as pmsg  # noqa: E402

JOINTS = [f'joint_{i}' for i in range(1, 7)]
LABELS = pmsg.PLAN_SHAPE_LABELS + pmsg.PLAN_BLOCK_LABELS
SPECIAL = [math.nan, math.inf, -math.inf, 1e308, -1e308, 1e300, 5e-324, 0.0, -0.0, 2.0 ** 53]
PLAN_WORDS = ('plan',)


def _plan(rng, n=None, nx=None, nu=None) -> Policy:
    n = n or int(rng.integers(2, 5))
    nx = nx or int(rng.integers(1, 4))
    nu = nu or int(rng.integers(1, 4))
    times = 100.0 + np.cumsum(rng.uniform(0.05, 0.2, n)) - 0.05
    return Policy(times, rng.normal(size=(n, nx)), rng.normal(size=(n, nu)),
                  rng.normal(size=(n, nu)), rng.normal(size=(n, nu, nx)))


def _weird_value(rng):
    return SPECIAL[int(rng.integers(len(SPECIAL)))] if rng.random() < 0.7 else \
        float(rng.normal() * 10.0 ** rng.integers(-3, 300))


def _mutate_plan(rng, msg):
    """Apply 1-3 random mutations to a real Float64MultiArray plan message (in place)."""
    for _ in range(int(rng.integers(1, 4))):
        dims = list(msg.layout.dim)
        kind = int(rng.integers(9))
        if kind == 0 and dims:          # wrong size
            d = dims[int(rng.integers(len(dims)))]
            d.size = int(rng.choice([0, 1, 2, d.size + 1, max(0, d.size - 1), 2 ** 32 - 1,
                                     int(rng.integers(0, 100))]))
        elif kind == 1 and dims:        # wrong stride
            d = dims[int(rng.integers(len(dims)))]
            d.stride = int(rng.choice([0, d.stride + 1, max(0, d.stride - 1), 2 ** 32 - 1]))
        elif kind == 2 and dims:        # wrong label
            d = dims[int(rng.integers(len(dims)))]
            d.label = str(rng.choice(list(LABELS) + ['', 'x', 'K ', 'NODES', '\u00e9']))
        elif kind == 3:                 # drop, duplicate or swap dims
            if dims and rng.random() < 0.4:
                dims.pop(int(rng.integers(len(dims))))
            elif dims and rng.random() < 0.5:
                dims.insert(int(rng.integers(len(dims) + 1)), dims[int(rng.integers(len(dims)))])
            elif len(dims) > 1:
                i, j = rng.choice(len(dims), 2, replace=False)
                dims[i], dims[j] = dims[j], dims[i]
            msg.layout.dim = dims
        elif kind == 4 and len(msg.data):   # NaN / Inf / huge value somewhere
            msg.data[int(rng.integers(len(msg.data)))] = _weird_value(rng)
        elif kind == 5:                 # truncate or extend the data
            data = list(msg.data)
            cut = int(rng.integers(0, len(data) + 1))
            msg.data = data[:cut] if rng.random() < 0.5 else data + [0.0] * int(
                rng.integers(1, 5))
        elif kind == 6:
            msg.layout.data_offset = int(rng.choice([1, 7, 2 ** 32 - 1]))
        elif kind == 7 and len(dims) == 10 and all(
                d.stride + 1 < len(msg.data) for d in dims[3:6]):   # seq / start / times
            which = int(rng.integers(4))
            if which == 0:
                msg.data[dims[4].stride] = float(rng.choice([-1.0, 0.5, 1e300, -0.0]))
            elif which == 1:
                msg.data[dims[3].stride] = float(rng.choice([-1.0, -1e-9, 1e300]))
            elif which == 2 and dims[5].size >= 2:
                msg.data[dims[5].stride + 1] = float(rng.choice([0.0, -0.1]))
            else:
                msg.data[dims[5].stride] = float(rng.choice([1e-9, -1e-9]))
        elif kind == 8:                 # random garbage dims
            msg.layout.dim = [MultiArrayDimension(
                label=str(rng.choice(LABELS)), size=int(rng.integers(0, 50)),
                stride=int(rng.integers(0, 50))) for _ in range(int(rng.integers(0, 12)))]
    return msg


def _check_plan_ok(msg, pm):
    """Oracle for an accepted plan: an independent reading of the layout gives the same."""
    dims = {d.label: d for d in msg.layout.dim}
    data = np.array(msg.data, dtype=float)
    n, nx, nu = (dims[k].size for k in pmsg.PLAN_SHAPE_LABELS)
    blk = lambda k: data[dims[k].stride:dims[k].stride + dims[k].size]  # noqa: E731
    pol = pm.policy
    np.testing.assert_array_equal(pol.times, blk('plan_start')[0] + blk('times'))
    np.testing.assert_array_equal(pol.K.ravel(), blk('K'))
    assert pol.x_nom.shape == (n, nx) and pol.u_ff.shape == (n, nu)
    assert pm.seq == blk('seq')[0] and pm.seq >= 0
    assert np.all(np.isfinite(data)) and np.all(np.diff(pol.times) > 0)


def _expect_rejection(exc_type, fn, words):
    try:
        return fn(), None
    except exc_type as e:
        msg = str(e)
        assert msg and any(w in msg for w in words), f'unclear rejection: {msg!r}'
        return None, msg


def test_reliability_fuzz_plan_decoder():
    rng = np.random.default_rng(20240901)
    accepted = rejected = 0
    reasons = set()
    for i in range(4000):
        msg = pmsg.plan_to_msg(_plan(rng), seq=int(rng.integers(0, 1000)))
        if i % 10:                      # 10 % stay valid: the decoder must accept them
            _mutate_plan(rng, msg)
        pm, why = _expect_rejection(PolicyError, lambda: pmsg.plan_from_msg(msg), PLAN_WORDS)
        if pm is None:
            rejected += 1
            reasons.add(why.split(' ')[1] if why.startswith('plan ') else why[:20])
        else:
            _check_plan_ok(msg, pm)
            accepted += 1
    assert accepted >= 400 and rejected >= 3000
    # the rejections name different fields (layout, block, data, shape)
    assert {'layout.dim', 'block', 'data', 'shape'} <= reasons, reasons


def test_reliability_fuzz_plan_decoder_duck_typed():
    """Negative counts, non-integer sizes, non-numeric data: stand-in messages that the ROS
    types cannot even hold (e.g. from a buggy bridge)."""
    rng = np.random.default_rng(7)
    for i in range(1000):
        good = pmsg.plan_to_msg(_plan(rng, n=2, nx=9, nu=9), seq=1)
        dims = [SimpleNamespace(label=d.label, size=d.size, stride=d.stride)
                for d in good.layout.dim]
        data = list(good.data)
        k = int(rng.integers(len(dims)))
        kind = i % 4
        if kind == 0:
            dims[k].size = -int(rng.integers(1, 10 ** 6))
        elif kind == 1:
            dims[k].stride = -int(rng.integers(1, 100))
        elif kind == 2:
            data[int(rng.integers(len(data)))] = 'abc'
        else:
            dims[k].size = float(dims[k].size) + 0.5
        msg = SimpleNamespace(layout=SimpleNamespace(dim=dims, data_offset=0), data=data)
        pm, why = _expect_rejection(PolicyError, lambda: pmsg.plan_from_msg(msg), PLAN_WORDS)
        assert pm is None, f'accepted a broken plan (mutation {kind})'


def _odom(rng) -> Odometry:
    m = cv.odometry_to_msg(cv.BasePose(float(rng.uniform(0, 1e4)), 'world',
                                       float(rng.normal()), float(rng.normal()),
                                       float(rng.uniform(-3, 3))))
    p, q = m.pose.pose.position, m.pose.pose.orientation
    fields = [(p, 'x'), (p, 'y'), (q, 'x'), (q, 'y'), (q, 'z'), (q, 'w')]
    for _ in range(int(rng.integers(0, 3))):
        obj, f = fields[int(rng.integers(len(fields)))]
        setattr(obj, f, _weird_value(rng))
    if rng.random() < 0.1:
        q.x = q.y = q.z = q.w = 0.0
    if rng.random() < 0.1:
        m.header.stamp.nanosec = int(rng.integers(10 ** 9, 2 ** 32))
    return m


def test_reliability_fuzz_odometry_and_joint_states():
    rng = np.random.default_rng(11)
    n_ok = n_bad = 0
    for k in range(2500):
        m = _odom(rng)
        if k % 2:       # the same fields as the absolute pose (PoseWithCovarianceStamped)
            m = PoseWithCovarianceStamped(header=m.header, pose=m.pose)
            decode, words = cv.pose_with_covariance_from_msg, ('pose',)
        else:
            decode, words = cv.odometry_from_msg, ('odometry',)
        pose, why = _expect_rejection(ValueError, lambda: decode(m), words)
        if pose is None:
            n_bad += 1
            continue
        n_ok += 1
        p, q = m.pose.pose.position, m.pose.pose.orientation
        assert (pose.x, pose.y) == (p.x, p.y) and abs(pose.x) <= cv.MAX_ABS_POSITION_M
        assert math.isfinite(pose.yaw) and -math.pi <= pose.yaw <= math.pi
        # oracle: the yaw of the normalised quaternion (numpy, float128-free but scaled)
        v = np.array([q.x, q.y, q.z, q.w]) / np.max(np.abs([q.x, q.y, q.z, q.w]))
        v /= np.linalg.norm(v)
        yaw = math.atan2(2 * (v[3] * v[2] + v[0] * v[1]), 1 - 2 * (v[1] ** 2 + v[2] ** 2))
        assert abs(wrap_angle(pose.yaw - yaw)) < 1e-9
        assert pose.t == pytest.approx(m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec)
    assert n_ok > 300 and n_bad > 300

    n_ok = n_bad = 0
    for _ in range(2500):
        names = list(JOINTS)
        rng.shuffle(names)
        pos = rng.normal(size=6).tolist()
        kind = int(rng.integers(6))
        if kind == 0:
            names.pop(int(rng.integers(6)))
            pos.pop()
        elif kind == 1:
            pos.append(0.0)
        elif kind == 2:
            pos[int(rng.integers(6))] = _weird_value(rng)
        elif kind == 3:
            names[int(rng.integers(6))] = names[int(rng.integers(6))]
        elif kind == 4:
            names.append('gripper')
            pos.append(_weird_value(rng))
        m = JointState(name=names, position=pos)
        if rng.random() < 0.1:
            m.header.stamp.nanosec = int(rng.integers(10 ** 9, 2 ** 32))
        q, why = _expect_rejection(
            ValueError, lambda: (cv.joint_positions_from_msg(m, JOINTS),
                                 cv.joint_state_stamp(m)), ('joint_states',))
        if q is None:
            n_bad += 1
            continue
        n_ok += 1
        expect = [pos[names.index(n)] for n in JOINTS]
        np.testing.assert_array_equal(q[0], expect)
        assert len(set(names)) == len(names) and np.all(np.abs(q[0]) <= cv.MAX_ABS_JOINT_RAD)
    assert n_ok > 300 and n_bad > 300


def test_reliability_fuzz_goals():
    rng = np.random.default_rng(13)
    n_ok = n_bad = 0
    for i in range(1500):
        wps = rng.normal(size=(int(rng.integers(0, 4)), 3)) * 5.0
        if i % 2:
            msg = cv.goal_path_to_msg(1.0, 'world', wps)
            poses = [ps.pose for ps in msg.poses]
            if msg.poses and rng.random() < 0.1:
                msg.poses[int(rng.integers(len(msg.poses)))].header.frame_id = 'map'
            fn = lambda: cv.goal_path_from_msg(msg)  # noqa: E731
        else:
            msg = cv.goal_pose_to_msg(1.0, 'world', *(wps[0] if len(wps) else (0.0, 0.0, 0.0)))
            poses = [msg.pose]
            fn = lambda: cv.goal_pose_from_msg(msg)  # noqa: E731
        for _ in range(int(rng.integers(0, 3))):
            if poses:
                ps = poses[int(rng.integers(len(poses)))]
                obj, f = [(ps.position, 'x'), (ps.position, 'y'), (ps.orientation, 'z'),
                          (ps.orientation, 'w')][int(rng.integers(4))]
                setattr(obj, f, _weird_value(rng))
        goal, why = _expect_rejection(ValueError, fn, ('goal_pose', 'goal_path'))
        if goal is None:
            n_bad += 1
            continue
        n_ok += 1
        assert goal.waypoints.shape == (len(poses), 3) and np.all(np.isfinite(goal.waypoints))
        np.testing.assert_array_equal(goal.waypoints[:, 0], [p.position.x for p in poses])
    assert n_ok > 300 and n_bad > 300
