"""bench curvature: the probe's model checks on problems whose answers are known."""
import casadi as ca
import numpy as np

from slq_mpc.bench import curvature
from slq_mpc.bench.curvature import CurvatureProbe
from slq_mpc.core.problem import OcpProblem
from slq_mpc.core.slq import SlqSettings

TIGHT = SlqSettings(rtol_forward=1e-10, atol_forward=1e-10, rtol_backward=1e-10,
                    atol_backward=1e-10)


def _lq_problem():
    x, u, t, p = ca.SX.sym('x', 2), ca.SX.sym('u', 1), ca.SX.sym('t'), ca.SX.sym('p', 0)
    A, B = np.array([[0, 1], [-0.5, -0.1]]), np.array([[0], [1.]])
    Q, R, Qf = np.diag([1, 0.5]), np.array([[0.2]]), np.diag([5, 1.])
    return OcpProblem.from_expressions('lq2', x, u, t, p, ca.mtimes(A, x) + ca.mtimes(B, u),
                                       0.5 * ca.bilin(Q, x, x) + 0.5 * ca.bilin(R, u, u),
                                       0.5 * ca.bilin(Qf, x, x))


def _unicycle():
    x, u, t, p = ca.SX.sym('x', 3), ca.SX.sym('u', 3), ca.SX.sym('t'), ca.SX.sym('p', 3)
    g1 = u[1] * ca.cos(x[2]) - u[0] * ca.sin(x[2]) - 0.1 * u[2]
    return OcpProblem.from_expressions('unicycle', x, u, t, p, u, ca.sumsqr(u),
                                       30 * ca.sumsqr(x - p), g1=g1, p_default=[1, 0.5, 0.3])


def test_lq_model_is_exact_along_its_step():
    """Linear dynamics and a quadratic cost: the merit along the step is the model's parabola
    and the Gauss-Newton form is its curvature; there is no constraint curvature."""
    probe = CurvatureProbe(_lq_problem(), TIGHT, iterations=(1,))
    probe.solve([1.0, 0.0], 0.0, 4.0)
    (r,) = probe.records
    assert abs(r['slope'] / r['slope_model'] - 1) < 0.01   # forward difference: O(h)
    assert abs(r['curvature'] / r['curvature_model'] - 1) < 1e-3
    assert all(abs(v - 1) < 1e-3 for v in r['ratio_at'].values())
    assert abs(r['gn_fd'] / r['curvature_model'] - 1) < 0.02
    assert r['lh_fd'] == 0.0


def test_curved_constraint_curvature_term_closes_the_gap():
    """On the non-holonomic base the Gauss-Newton model misses curvature; the
    constraint-curvature term along the step accounts for most of it."""
    probe = CurvatureProbe(_unicycle(), TIGHT.replace(project_rollout=True), iterations=(1, 2))
    probe.solve([0.0, 0.0, 0.0], 0.0, 5.0)
    assert probe.records
    for r in probe.records:
        miss_gn = abs(r['curvature'] - r['curvature_model'])
        miss_lh = abs(r['curvature'] - (r['gn_fd'] + r['lh_fd']))
        assert np.isfinite(r['lh_fd']) and r['lh_fd'] != 0.0
        assert miss_lh < 0.5 * miss_gn, r


def test_cli_writes_json(tmp_path, monkeypatch):
    cases = {'lq2': (_lq_problem(), np.array([1.0, 0.0]), 4.0, np.zeros(0), 'default')}
    monkeypatch.setattr(curvature, '_cases', lambda: cases)
    out = tmp_path / 'c.json'
    assert curvature.main(['--task', 'lq2', '--iterations', '1', '--json', str(out)]) == 0
    import json
    d = json.loads(out.read_text())
    assert d['task'] == 'lq2' and len(d['records']) == 1
