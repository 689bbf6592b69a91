"""Benchmark tasks: Table-I goals as specified, IF1-inf provably beyond a fixed base's reach,
IF1-hold as the peers, scaling and replan benchmarks use it, bench table1 CLI."""
import json
from types import SimpleNamespace as It

import numpy as np
import pytest

from slq_mpc.bench import table1
from slq_mpc.core.slq import SlqSettings
from slq_mpc.errors import ConfigError
from slq_mpc.models import if1, if2
from slq_mpc.models.tasks import (IF1_HOLD_SPACING_S, Task, if1_hold_case, if1_hold_task,
                                  peer_tasks, select_tasks, table1_tasks)


def _tasks():
    return {t.name: t for t in table1_tasks()}


def test_models_tasks_goals_and_horizons():
    t = _tasks()
    assert list(t) == ['IF2-A', 'IF2-B', 'IF1-inf']
    a, b, c = t['IF2-A'], t['IF2-B'], t['IF1-inf']
    assert a.horizon_s == b.horizon_s == 12.0 and c.horizon_s == 5.0
    np.testing.assert_allclose(a.p[3:5] - a.x0[3:5], [1.0, 1.0], atol=1e-15)
    np.testing.assert_allclose(a.p[0:3], a.x0[0:3], atol=0)
    np.testing.assert_allclose(np.linalg.norm(b.p[3:5] - b.x0[3:5]), 1.0, atol=1e-15)
    np.testing.assert_allclose(b.p[2] - b.x0[2], np.pi, atol=1e-15)
    assert (a.paper.iterations, b.paper.iterations, c.paper.iterations) == (15, 17, 8)
    for task in t.values():
        assert task.x0.shape == (task.problem.nx,) and task.p.shape == (task.problem.np_,)
        # the start is consistent: standing still satisfies every constraint
        g1 = np.asarray(task.problem.g1(task.x0, np.zeros(task.problem.nu), 0.0, task.p))
        # (IF1-inf: the reference moves at t = 0, so only the non-holonomic row is zero)
        assert abs(g1[0, 0]) < 1e-15
        if task.robot == 'if2':
            assert np.max(np.abs(g1)) < 1e-15
    # IF2 start: wheels on the ground, within soft joint limits
    p2 = if2.If2Params.from_config()
    assert np.all(a.x0 >= p2.x_lb) and np.all(a.x0 <= p2.x_ub)


def test_models_if1_inf_requires_base_motion():
    """Independent reach bound: the flange is at most 1.095 + |(1.270, 0.175)| + 0.135 m from
    the shoulder (joint 2), which lies on a circle of radius 0.175 m, 0.495 m above the arm
    base. The figure-eight's far point is farther than that from every shoulder position."""
    task = _tasks()['IF1-inf']
    prm = if1.If1Params.from_config()
    reach = 1.095 + np.hypot(1.270, 0.175) + 0.135
    ts = np.linspace(0, 5, 501)
    ref = if1.figure_eight_np(ts, task.p)
    base = np.array([task.x0[0], task.x0[1], 0.0]) + prm.mount_xyz   # theta0 = 0
    q1 = np.linspace(-np.pi, np.pi, 721)
    shoulders = base + np.column_stack([0.175 * np.cos(q1), 0.175 * np.sin(q1),
                                        0.495 + 0 * q1])
    dist = np.linalg.norm(ref[:, None, :] - shoulders[None, :, :], axis=2).min(axis=1)
    assert dist.max() > reach + 0.1     # at least 10 cm out of reach
    # ... while the start pose is consistent with the reference
    np.testing.assert_allclose(if1.ee_position(prm, task.x0), ref[0], atol=1e-12)


def test_models_if1_hold_task_holds_the_end_effector_while_the_base_moves():
    task = if1_hold_task()
    prm = if1.If1Params.from_config()
    assert (task.name, task.horizon_s, task.robot) == ('IF1-hold', 15.0, 'if1')
    assert task.problem.n1 == 4 and task.problem.n2 == 0         # velocity form, g1 only
    assert task.n_intervals == 150 == round(task.horizon_s / IF1_HOLD_SPACING_S)
    assert if1_hold_task(30.0).n_intervals == 300
    np.testing.assert_allclose(task.p[if1.P_XR][:3], [2.0, 0.5, task.x0[2]], atol=0)
    np.testing.assert_allclose(task.p[if1.P_EE], if1.ee_position(prm, task.x0), atol=0)
    g1 = np.asarray(task.problem.g1(task.x0, np.zeros(task.problem.nu), 0.0, task.p))
    assert np.max(np.abs(g1)) < 1e-15                              # standing still is feasible
    for section in (task.solver_section, *task.extra_sections):
        SlqSettings.from_config(section=section)                  # every section exists
    prob, x0, p = if1_hold_case()
    np.testing.assert_array_equal(x0, task.x0)
    np.testing.assert_array_equal(p, task.p)
    assert prob.nx == task.problem.nx and prob.name == task.problem.name


def test_models_task_selection_and_solver_sections():
    assert [t.name for t in peer_tasks()] == ['IF1-inf', 'IF1-hold', 'IF2-A']
    tasks = table1_tasks()
    assert [t.name for t in select_tasks(tasks, ['IF1-inf', 'IF2-A'])] == ['IF2-A', 'IF1-inf']
    assert select_tasks(tasks, None) == tasks and select_tasks(tasks, []) == tasks
    with pytest.raises(ConfigError, match='nope'):
        select_tasks(tasks, ['IF2-A', 'nope'])
    assert [t.solver_section for t in tasks] == ['table1_if2', 'table1_if2', 'table1_if1_inf']
    t = tasks[0]
    assert Task('x', t.problem, t.x0, 1.0, t.p).solver_section == 'default'
    assert Task('x', t.problem, t.x0, 1.0, t.p, robot='if1').solver_section == 'table1_if1'


def test_models_bench_table1_cli(tmp_path):
    out = tmp_path / 'table1.json'
    rc = table1.main(['--json', str(out), '--runs', '1', '--tasks', 'IF1-inf',
                      '--png-dir', str(tmp_path)])
    assert rc == 0
    data = json.loads(out.read_text())
    rows = data['tasks']
    assert [r['name'] for r in rows] == ['IF1-inf']
    r = rows[0]
    for k in ('name', 'horizon_s', 'iterations', 'constraint_ise', 'cpu_time_s', 'converged'):
        assert k in r
    assert r['horizon_s'] == 5.0 and r['cpu_time_s'] > 0 and r['iterations'] >= 1
    assert (tmp_path / 'if1_inf_top.png').stat().st_size > 1000
    assert (tmp_path / 'if1_inf_singularity.png').stat().st_size > 1000
    o = r['original_rule']
    # the C++ original's looser rule fires on IF1-inf (measured: at 4 of 6 iterations)
    assert o['iterations'] is not None and 2 <= o['iterations'] < r['iterations']
    assert 0.0 < o['wall_fraction'] < 1.0
    assert o['cpu_time_s'] == pytest.approx(r['cpu_time_s'] * o['wall_fraction'])
    meta = data['meta']
    assert meta['settings']['options']['tasks'] == ['IF1-inf']
    assert meta['settings']['solver']['table1_if1_inf']['max_step_s'] == 0.025
    assert meta['command'] and meta['date_utc'].endswith('+00:00')
    assert table1.main(['--json', str(out), '--tasks', 'nope']) == 2


def test_models_bench_table1_original_rule_stop():
    """The C++ original's rule fires at the first small absolute cost change (or step below
    0.05) with ISE(g1) <= 1e-3, wherever slq_mpc's own rule went on."""
    its = [It(cost=c, alpha=a, ise_g1=e, wall_s=1.0) for c, a, e in (
        (10.0, 1.0, 1e-6), (9.0, 0.5, 1e-6), (8.9995, 1.0, 1e-2),   # small change, ISE too big
        (8.999, 0.25, 1e-6), (8.5, 0.03, 1e-6))]
    assert table1.original_rule_stop(its) == dict(iterations=4, cost=8.999, wall_fraction=0.8)
    assert table1.original_rule_stop(its[:3])['iterations'] is None
    its[1] = It(cost=9.0, alpha=0.04, ise_g1=1e-6, wall_s=1.0)    # rejected-step case
    assert table1.original_rule_stop(its)['iterations'] == 2
