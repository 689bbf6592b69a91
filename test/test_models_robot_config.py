"""Robot YAML + URDF input (slq_mpc.models.robot_config / urdf / resources): every bad input
is one ConfigError naming the element and the file; the omnidirectional base; the problem
and parameter vector sizes follow the robot."""
import math
from pathlib import Path

import numpy as np
import pytest

from slq_mpc.errors import ConfigError
from slq_mpc.models.base import OmniBase
from slq_mpc.models.check_robot import main
from slq_mpc.models.profile import synthetic_robot
from slq_mpc.models.robot import load_robot
from slq_mpc.models.tasks import ROBOT_HOLD_GOAL, robot_hold_task
from slq_mpc.models.urdf import extract_chain, parse_urdf

URDF = """<robot name="r">
  <link name="ground"/><link name="a"/><link name="b"/><link name="tool"/><link name="side"/>
  <joint name="lift" type="prismatic"><parent link="ground"/><child link="a"/>
    <axis xyz="0 0 1"/><limit lower="0" upper="0.5" effort="1" velocity="0.3"/></joint>
  <joint name="tilt" type="revolute"><parent link="a"/><child link="b"/>
    <origin xyz="0.2 0 0" rpy="0 0.3 0"/><axis xyz="0 1 0"/>
    <limit lower="-2" upper="2" effort="1" velocity="1.5"/></joint>
  <joint name="tool_joint" type="fixed"><parent link="b"/><child link="tool"/>
    <origin xyz="0.3 0 0"/></joint>
  <joint name="side_joint" type="revolute"><parent link="a"/><child link="side"/>
    <axis xyz="1 0 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
</robot>
"""
YAML = """urdf: r.urdf
base_link: ground
ee_link: tool
base: {type: omnidirectional, max_speed_mps: 1.0, max_yaw_rate_rad_s: 1.0}
"""
TILT_LIMIT = '<limit lower="-2" upper="2" effort="1" velocity="1.5"/>'

#: name -> (URDF text, YAML text, the words the message must hold)
BAD = {
    'urdf does not parse': (URDF[:-12], YAML, ['does not parse', 'r.urdf']),
    'urdf without links': ('<robot name="r"></robot>', YAML, ['no links', 'r.urdf']),
    'missing ee link': (URDF, YAML.replace('ee_link: tool', 'ee_link: hand'),
                        ["ee_link 'hand'", 'r.urdf', 'r.yaml']),
    'missing base link': (URDF, YAML.replace('base_link: ground', 'base_link: floor'),
                          ["base_link 'floor'", 'r.urdf']),
    'joint names a missing link': (URDF.replace('<child link="tool"/>', '<child link="t"/>'),
                                   YAML, ["'tool_joint'", "'t'", 'r.urdf']),
    'link with two parents': (URDF.replace('<child link="side"/>', '<child link="b"/>'), YAML,
                              ["['b']", 'not a tree', 'r.urdf']),
    'chain not serial': (URDF, YAML.replace('base_link: ground', 'base_link: side'),
                         ["'side'", "'tool'", 'no serial chain', 'r.urdf']),
    'mimic joint in chain': (URDF.replace('<axis xyz="0 1 0"/>',
                                          '<axis xyz="0 1 0"/><mimic joint="lift"/>'), YAML,
                             ["'tilt'", 'mimics', 'r.urdf']),
    'floating joint in chain': (URDF.replace('"tilt" type="revolute"',
                                             '"tilt" type="floating"'), YAML,
                                ["'tilt'", 'floating', 'r.urdf']),
    'planar joint in chain': (URDF.replace('"tilt" type="revolute"', '"tilt" type="planar"'),
                              YAML, ["'tilt'", 'planar', 'r.urdf']),
    'joint without limits': (URDF.replace(TILT_LIMIT, ''), YAML,
                             ["'tilt'", 'no <limit>', 'joints.tilt', 'r.urdf']),
    'limits upside down': (URDF.replace('lower="-2" upper="2"', 'lower="2" upper="-2"'), YAML,
                           ["'tilt'", 'lower < upper', 'r.urdf']),
    'zero axis': (URDF.replace('<axis xyz="0 1 0"/>', '<axis xyz="0 0 0"/>'), YAML,
                  ["'tilt'", 'axis', 'r.urdf']),
    'base link on a moving joint': (URDF, YAML.replace('base_link: ground', 'base_link: a'),
                                    ["'lift'", 'rigidly', 'r.urdf']),
    'number of wrong type': (URDF, YAML.replace('max_speed_mps: 1.0', 'max_speed_mps: fast'),
                             ['base.max_speed_mps', 'fast', 'r.yaml']),
    'list of wrong type': (URDF, YAML + 'planner: {R_joints: 0.1}\n',
                           ['planner.R_joints', 'list of numbers', 'r.yaml']),
    'joint override of wrong type': (URDF, YAML + 'joints: {tilt: {velocity: quick}}\n',
                                     ['joints.tilt.velocity', 'r.yaml']),
    'joint override key unknown': (URDF, YAML + 'joints: {tilt: {speed: 1}}\n',
                                   ['joints.tilt', "['speed']", 'r.yaml']),
    'joint override not in chain': (URDF, YAML + 'joints: {side_joint: {velocity: 1}}\n',
                                    ["['side_joint']", 'r.yaml']),
    'home of wrong type': (URDF, YAML + 'home: {tilt: up}\n', ['home.tilt', 'r.yaml']),
    'home outside limits': (URDF, YAML + 'home: {tilt: 3.0}\n', ['home.tilt', 'r.yaml']),
    'home joint not in chain': (URDF, YAML + 'home: {side_joint: 0.1}\n',
                                ["['side_joint']", 'r.yaml']),
    'unknown field': (URDF, YAML + 'planer: {}\n', ['planer', 'r.yaml']),
    'unknown planner field': (URDF, YAML + 'planner: {R_bse: [1, 1, 1]}\n',
                              ["'planner.R_bse'", "'planner.R_base'", 'r.yaml']),
    'unknown base type': (URDF, YAML.replace('omnidirectional', 'legged'),
                          ['base.type', 'legged', 'r.yaml']),
    'differential without its fields': (URDF, YAML.replace('omnidirectional', 'differential'),
                                        ['half_gauge_m', 'max_wheel_speed_mps', 'r.yaml']),
    'omni with a differential field': (URDF, YAML.replace('max_speed_mps', 'half_gauge_m: 0.2'
                                                          ', max_speed_mps'),
                                       ["'half_gauge_m'", 'r.yaml']),
    'weights of wrong length': (URDF, YAML + 'planner: {R_joints: [1, 2, 3]}\n',
                                ['planner.R_joints', '1 or 2', 'r.yaml']),
    'weight out of range': (URDF, YAML + 'planner: {R_base: [1, 0, 1]}\n',
                            ['R_base', 'r.yaml']),
    'missing urdf field': (URDF, YAML.replace('urdf: r.urdf\n', ''), ['urdf', 'r.yaml']),
    'missing urdf file': (URDF, YAML.replace('r.urdf', 'gone.urdf'), ['gone.urdf', 'r.yaml']),
    'package not installed': (URDF, YAML.replace('urdf: r.urdf', 'urdf: package://nope/r.urdf'),
                              ["'nope'", 'SLQ_MPC_PACKAGE_PATH', 'r.yaml']),
    'yaml not a mapping': (URDF, '- 1\n- 2\n', ['mapping', 'r.yaml']),
    'yaml does not parse': (URDF, 'urdf: [\n', ['r.yaml']),
}


def _write(tmp_path, urdf_text, yaml_text):
    (tmp_path / 'r.urdf').write_text(urdf_text)
    (tmp_path / 'r.yaml').write_text(yaml_text)
    return tmp_path / 'r.yaml'


@pytest.mark.parametrize('case', sorted(BAD))
def test_models_robot_bad_input_is_one_config_error_naming_element_and_file(tmp_path, case):
    urdf_text, yaml_text, words = BAD[case]
    with pytest.raises(ConfigError) as info:
        load_robot(_write(tmp_path, urdf_text, yaml_text))
    for w in words:
        assert w in str(info.value), (w, str(info.value))


def test_models_robot_missing_limits_can_come_from_the_yaml(tmp_path):
    robot = load_robot(_write(tmp_path, URDF.replace(TILT_LIMIT, ''), YAML + (
        'joints: {tilt: {lower: -1.0, upper: 1.5, velocity: 0.5}, lift: {velocity: 0.1}}\n')))
    np.testing.assert_array_equal(robot.q_lower, [0.0, -1.0])
    np.testing.assert_array_equal(robot.q_upper, [0.5, 1.5])
    np.testing.assert_array_equal(robot.qd_max, [0.1, 0.5])
    np.testing.assert_array_equal(robot.u_ub, [1.0, 1.0, 1.0, 0.1, 0.5])


def test_models_robot_lookup_by_name_path_and_package(tmp_path, monkeypatch):
    with pytest.raises(ConfigError, match="robot 'no_such_robot'.*if1"):
        load_robot('no_such_robot')
    pkg = tmp_path / 'pkgs' / 'my_robot_description' / 'urdf'
    pkg.mkdir(parents=True)
    (pkg / 'r.urdf').write_text(URDF)
    path = _write(tmp_path, URDF, YAML.replace(
        'urdf: r.urdf', 'urdf: package://my_robot_description/urdf/r.urdf'))
    monkeypatch.setenv('SLQ_MPC_PACKAGE_PATH', str(tmp_path / 'pkgs'))
    robot = load_robot(str(path))
    assert robot.urdf_path == pkg / 'r.urdf'
    assert robot.name == 'r' and robot.joint_names == ('lift', 'tilt')


def test_models_robot_fingerprint_follows_content_not_layout(tmp_path):
    a = load_robot(_write(tmp_path, URDF, YAML))
    b = load_robot(_write(tmp_path, URDF, '# a comment\n' + YAML.replace(', ', ',  ')))
    c = load_robot(_write(tmp_path, URDF, YAML.replace('max_speed_mps: 1.0',
                                                       'max_speed_mps: 0.9')))
    d = load_robot(_write(tmp_path, URDF.replace('0.3 0 0', '0.31 0 0'), YAML))
    assert a.fingerprint == b.fingerprint
    assert len({a.fingerprint, c.fingerprint, d.fingerprint}) == 3
    assert a.with_(k_ee=1.0).fingerprint != a.fingerprint


def test_models_robot_chain_keeps_urdf_values_without_a_yaml():
    """The chain alone: URDF order, limits as written, the fixed tool offset in ``tip``."""
    chain = extract_chain(parse_urdf(URDF, 'inline'), 'ground', 'tool', 'inline')
    assert chain.joint_names == ('lift', 'tilt')
    assert [j.kind for j in chain.joints] == ['prismatic', 'revolute']
    assert (chain.joints[1].lower, chain.joints[1].upper, chain.joints[1].velocity) == (
        -2.0, 2.0, 1.5)
    np.testing.assert_array_equal(chain.tip.xyz, [0.3, 0.0, 0.0])


def test_models_omni_base_body_twist_command_and_limits():
    """Body twist built by hand from the heading; the command is its inverse; the speed
    ratio is the larger of planar speed / limit and yaw rate / limit."""
    base = OmniBase(max_speed_mps=0.5, max_yaw_rate_rad_s=0.8)
    rng = np.random.default_rng(1)
    for _ in range(20):
        th = rng.uniform(-np.pi, np.pi)
        vx, vy, w = rng.uniform(-0.4, 0.4, 3)
        u = np.array([vx * math.cos(th) - vy * math.sin(th),
                      vx * math.sin(th) + vy * math.cos(th), w])
        np.testing.assert_allclose(base.command(th, u), [vx, vy, w], atol=1e-12)
        np.testing.assert_allclose(base.base_velocity(th, vx, vy, w), u, atol=1e-12)
        assert base.constraint_residual(th, u) == 0.0
        _, ratio = base.speed_ratio(th, u)
        assert ratio == pytest.approx(max(math.hypot(vx, vy) / 0.5, abs(w) / 0.8))
    assert base.constraint_sx(None, None).shape == (0, 1)
    np.testing.assert_array_equal(base.u_ub(), [0.5, 0.5, 0.8])
    with pytest.raises(ConfigError, match='max_speed_mps'):
        OmniBase(max_speed_mps=0.0)


@pytest.mark.parametrize('name,n1_base', [('if1', 1), ('tiago', 1), ('omni_panda', 0)])
def test_models_robot_problem_sizes_follow_the_robot(name, n1_base):
    robot = load_robot(name)
    hold = robot.problem('hold', 'velocity')
    assert (hold.nx, hold.nu, hold.np_) == (robot.nx, robot.nu, robot.nx + 10)
    assert hold.n1 == n1_base + 3 and hold.n2 == 0
    pos = robot.problem('hold', 'position')
    assert (pos.n1, pos.n2) == (n1_base, 3)
    assert robot.problem('free').n1 == n1_base
    x0 = robot.home_state((1.0, 2.0), 0.3)
    p = robot.parameters(x0, robot.ee_position(x0), fig8=(0.1, 0.2, 4.0), t0=1.0)
    lay = robot.p_layout
    np.testing.assert_array_equal(p[lay.xr], x0)
    np.testing.assert_array_equal(p[lay.ee], robot.ee_position(x0))
    assert (p[lay.kee], p[lay.t0]) == (robot.k_ee, 1.0)
    np.testing.assert_array_equal(p[lay.fig], [0.1, 0.2, 4.0])
    np.testing.assert_array_equal(p[lay.dock], [robot.docking_weight, robot.docking_eps_m])
    # at the hold point with zero input the end-effector rows of g1 vanish
    g1 = np.asarray(hold.g1(x0, np.zeros(robot.nu), 0.0, p)).ravel()
    np.testing.assert_allclose(g1, 0.0, atol=1e-14)


def test_models_robot_synthetic_arms_for_scaling_measurements():
    """slq_mpc.models.profile's robots of any joint count: sizes, and the stretched arm's
    reach at the zero posture (0.5 m mount + n links of 0.3 m + 0.3 m tool, straight up)."""
    for n, kind in ((3, 'omnidirectional'), (9, 'differential')):
        robot = synthetic_robot(n, kind)
        assert (robot.nx, robot.n_arm, robot.base.kind) == (3 + n, n, kind)
        np.testing.assert_allclose(robot.ee_position(np.zeros(robot.nx)),
                                   [0.3, 0.0, 0.5 + 0.3 * (n - 1)], atol=1e-12)


def test_models_robot_docs_worked_example_loads_and_checks(tmp_path, capsys):
    """The YAML of docs/robots.md's worked example, as printed there, is a valid robot, and
    check_robot prints its chain (exit 0) or one error line (exit 2)."""
    doc = (Path(__file__).resolve().parents[1] / 'docs' / 'robots.md').read_text()
    block = doc.split('## Worked example')[1].split('```yaml\n')[1].split('```')[0]
    (tmp_path / 'mobile_ur5.yaml').write_text(block)
    robot = load_robot(tmp_path / 'mobile_ur5.yaml')
    assert (robot.name, robot.nx, robot.base.kind) == ('mobile_ur5', 9, 'omnidirectional')
    assert robot.q_upper[0] == 3.14 and robot.q_home[1] == -1.2
    assert robot.ee_position(robot.home_state())[2] > robot.base_height_m
    assert main([str(tmp_path / 'mobile_ur5.yaml')]) == 0
    assert 'shoulder_pan_joint' in capsys.readouterr().out
    (tmp_path / 'bad.yaml').write_text(block.replace('tool0', 'tool9'))
    assert main([str(tmp_path / 'bad.yaml')]) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and "'tool9'" in err and 'bad.yaml' in err


@pytest.mark.parametrize('name', ['if1', 'tiago', 'omni_panda'])
def test_models_robot_hold_task_of_any_robot(name):
    """robot_hold_task: home start at the origin, base goal ROBOT_HOLD_GOAL, hold point =
    the start end-effector position, the IF1-hold grid for the peers."""
    robot = load_robot(name)
    task = robot_hold_task(robot)
    lay = robot.p_layout
    np.testing.assert_array_equal(task.x0, robot.home_state())
    np.testing.assert_array_equal(task.p[lay.xr][:3], ROBOT_HOLD_GOAL)
    np.testing.assert_array_equal(task.p[lay.xr][3:], robot.q_home)
    np.testing.assert_array_equal(task.p[lay.ee], robot.ee_position(task.x0))
    assert (task.name, task.solver_section, task.n_intervals) == (f'{name}-hold', 'default',
                                                                  150)
    assert task.problem.nx == robot.nx
