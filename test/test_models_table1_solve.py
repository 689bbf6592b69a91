"""Each Table I task solved with the solver settings the benchmark uses (slow: ~5 s)."""
import pytest

from slq_mpc.core.slq import SlqSettings, SlqSolver
from slq_mpc.models.tasks import table1_tasks

TASKS = {t.name: t for t in table1_tasks()}


def _solve(name):
    task = TASKS[name]
    settings = SlqSettings.from_config(section=task.solver_section)
    return task, SlqSolver(task.problem, settings).solve(task.x0, 0.0, task.horizon_s, p=task.p)


@pytest.mark.slow
@pytest.mark.parametrize('name', ['IF2-A', 'IF2-B', 'IF1-inf'])
def test_models_table1_task_below_paper_ise_bound(name):
    task, res = _solve(name)
    assert res.ise_g1 + res.ise_g2 < task.paper.ise_bound, res.reason
    if task.robot == 'if2':   # the goal is reached: far below the cost of standing still
        assert res.cost < 0.5 * float(task.problem.terminal_cost(task.x0, task.p))


@pytest.mark.slow
@pytest.mark.parametrize('name', [
    'IF2-A', 'IF1-inf',
    pytest.param('IF2-B', marks=pytest.mark.xfail(
        strict=True, reason='known gap: IF2-B needs 166 Gauss-Newton iterations to a local '
        'minimum, the paper 17 (docs/algorithm.md, "IF2-B")'))])
def test_models_table1_task_converges_within_paper_iterations(name):
    task, res = _solve(name)
    assert res.converged, res.reason
    assert res.n_iterations <= task.paper.iterations


@pytest.mark.slow
def test_models_table1_if2b_descends_to_a_local_minimum():
    """IF2-B with the projected forward pass: every iterate rolls (ISE(g1) is round-off), the
    cost falls at every iteration, and only the LQ model's predicted decrease ends it (a
    rule that stops on a small cost change stops at 23 iterations, at 43.195)."""
    task, res = _solve('IF2-B')
    assert res.ise_g1 < 1e-20
    assert all(it.ise_g1 < 1e-20 for it in res.iterations)
    costs = [it.cost for it in res.iterations]
    assert all(b < a for a, b in zip(costs, costs[1:]))
    assert res.converged, res.reason
    assert res.reason.startswith('predicted cost decrease below cost_tol'), res.reason
    assert res.n_iterations > 23, res.n_iterations
    # which local minimum of IF2-B's rugged landscape it reaches depends on the CPU's
    # floating point (the kernels are built with -march=native and FMA contraction):
    # 41.901 after 166 iterations on one CPU, 43.131 after 61 on another; both below
    # where a small-cost-change rule stops (43.195)
    assert res.cost < 43.19, res.reason
