"""Peers bench machinery on a small non-holonomic unicycle: IPOPT, FATROP and slq_mpc agree."""
import dataclasses
import json

import casadi as ca
import numpy as np
import pytest

from slq_mpc.bench import common, peers, precision
from slq_mpc.bench.crocoddyl_peer import CrocoddylPeer, crocoddyl_available
from slq_mpc.bench.transcription import NlpPeer, rk4_stage, solve_nlp
from slq_mpc.mpc.control import ControllerSettings
from slq_mpc.core.errors import PolicyError
from slq_mpc.core.policy import Policy
from slq_mpc.core.problem import OcpProblem
from slq_mpc.core.slq import SlqSettings, SlqSolver
from slq_mpc.models.tasks import Task

X0 = np.zeros(3)
T = 4.0
N = 40


def unicycle() -> OcpProblem:
    """x = [x, y, theta], u = xdot; g1: no sideways motion of the point at offset d."""
    x, u, t, p = ca.SX.sym('x', 3), ca.SX.sym('u', 3), ca.SX.sym('t'), ca.SX.sym('p', 3)
    g1 = u[1] * ca.cos(x[2]) - u[0] * ca.sin(x[2]) - 0.1 * u[2]
    return OcpProblem.from_expressions('unicycle', x, u, t, p, u, ca.sumsqr(u),
                                       30 * ca.sumsqr(x - p), g1=g1, p_default=[1, 0.5, 0.3])


@pytest.fixture(scope='module')
def unicycle_task():
    prob = unicycle()
    return Task('unicycle', prob, X0, T, prob.p_default, settings_section='default',
                n_intervals=N)


@pytest.fixture(scope='module')
def entry(unicycle_task):
    return peers.bench_problem(unicycle_task, runs=1, modes=('sx',), tol=1e-8,
                               log=lambda *a: None)


def test_bench_peers_ipopt_fatrop_slq_agree_in_cost(entry):
    rows = {r['solver']: r for r in entry['solvers']}
    assert set(rows) == {'slq_mpc', 'ipopt-ms-sx', 'fatrop-ms-sx', 'ipopt-foh-sx',
                         'fatrop-foh-sx', 'ipopt-trap-sx'}
    for r in rows.values():
        assert 'error' not in r, r
        assert r['converged'], r
    ip, fa, slq = rows['ipopt-ms-sx'], rows['fatrop-ms-sx'], rows['slq_mpc']
    # the same NLP solved by two different interior-point codes: same optimum (achieved
    # 2.2e-16; bound below the solvers' tol 1e-8)
    assert fa['cost_native'] == pytest.approx(ip['cost_native'], rel=1e-9)
    assert rows['fatrop-foh-sx']['cost_native'] == pytest.approx(
        rows['ipopt-foh-sx']['cost_native'], rel=1e-9)
    # inputs linear between nodes meet the state-input constraint between them far better
    # than held ones (second against first order in the spacing)
    assert rows['ipopt-foh-sx']['constraint_ise'] < 5e-3 * ip['constraint_ise']  # 6.8e-4
    # fine-grid costs of four independent discretisations agree with SLQ's (achieved:
    # 4.7e-3 with held inputs, 4.4e-5 linear, 3.0e-5 trapezoidal)
    bounds = {'ipopt-ms-sx': 1e-2, 'fatrop-ms-sx': 1e-2, 'ipopt-foh-sx': 3e-4,
              'ipopt-trap-sx': 3e-4}
    for name, rel in bounds.items():
        assert rows[name]['cost'] == pytest.approx(slq['cost'], rel=rel), name
        assert rows[name]['cost_ratio_to_slq'] == pytest.approx(
            rows[name]['cost'] / slq['cost'])
    # SLQ's own rollout cost and the fine-grid re-simulation agree
    assert slq['cost'] == pytest.approx(slq['cost_native'], rel=2e-3)   # achieved 3.3e-4


def test_bench_peers_json_has_required_keys(entry, tmp_path):
    path = tmp_path / 'peers.json'
    path.write_text(json.dumps({'problems': [entry]}))
    data = json.loads(path.read_text())
    assert data['problems'][0]['name'] == 'unicycle'
    for r in data['problems'][0]['solvers']:
        for key in ('solver', 'wall_s', 'cpu_s', 'iterations', 'cost', 'constraint_ise'):
            assert key in r, (r['solver'], key)
        assert r['wall_s'] > 0 and r['cpu_s'] > 0 and r['iterations'] >= 1
        assert r['constraint_ise'] == pytest.approx(r['ise_g1'] + r['ise_g2'])


def test_bench_peers_grid_evaluation_matches_closed_form():
    """Straight line at constant speed: cost and ISE known in closed form."""
    prob = unicycle()
    v = np.array([0.25, 0.0, 0.0])          # along the heading: g1 = 0
    w = np.array([0.0, 0.2, 0.0])           # sideways: g1 = 0.2
    p = prob.p_default
    for u, ise in ((v, 0.0), (w, 0.04 * T)):
        ev = common.evaluate_on_grid(prob, X0, 0.0, T, p,
                                     lambda t, u=u: np.tile(u, (len(t), 1)), 400)
        xf = X0 + u * T
        # achieved 1.0e-14, 2.2e-16 and 8.3e-17 (round-off)
        assert ev.x_final == pytest.approx(xf, abs=1e-13)
        assert ev.cost == pytest.approx(T * u @ u + 30 * np.sum((xf - p) ** 2), rel=1e-14)
        assert ev.ise_g1 == pytest.approx(ise, abs=1e-15)


def test_bench_peers_zoh_signal_is_exact_on_a_multiple_grid():
    """A piecewise-constant input re-simulated on a refined grid reproduces the RK4 stage
    map of the multiple-shooting transcription (f = u is integrated exactly by both)."""
    prob = unicycle()
    rng = np.random.default_rng(3)
    tn = np.linspace(0.0, T, N + 1)
    us = rng.normal(size=(N, 3))
    F = rk4_stage(prob, T / N)
    x = X0.copy()
    for k in range(N):
        x = np.asarray(F(x, us[k], tn[k], prob.p_default)[0]).reshape(-1)
    ev = common.evaluate_on_grid(prob, X0, 0.0, T, prob.p_default, common.zoh_signal(tn, us),
                                 N * 7)
    assert ev.x_final == pytest.approx(x, abs=1e-14)      # achieved 4.2e-16 (round-off)
    assert ev.cost == pytest.approx(T / N * np.sum(us ** 2) + 30 * np.sum(
        (x - prob.p_default) ** 2), rel=1e-14)              # achieved 0


def test_bench_peers_ms_transcription_matches_collocation_reference():
    """RK4 multiple shooting (FATROP) converges to the fine trapezoidal reference (IPOPT)."""
    prob = unicycle()
    ref = solve_nlp(prob, X0, 0.0, T, n=400, solver='ipopt')
    ms = NlpPeer(prob, X0, 0.0, T, 200, solver='fatrop', transcription='ms', tol=1e-9).solve()
    assert ref.success and ms.success
    assert ms.cost == pytest.approx(ref.cost, rel=2e-3)    # achieved 9.2e-4
    assert np.max(np.abs(ms.x - ref.x[::2])) < 5e-3       # achieved 1.5e-3


def test_bench_peers_foh_transcription_converges_to_collocation_reference():
    """RK4 multiple shooting with piecewise-linear inputs (FATROP): its optimum approaches
    the fine trapezoidal reference, with second-order convergence of the cost."""
    prob = unicycle()
    ref = solve_nlp(prob, X0, 0.0, T, n=800, solver='ipopt', tol=1e-10)
    err = []
    for n in (25, 50, 100):
        sol = NlpPeer(prob, X0, 0.0, T, n, solver='fatrop', transcription='foh',
                      tol=1e-10).solve()
        assert sol.success and sol.u.shape == (n + 1, 3) and sol.x.shape == (n + 1, 3)
        assert np.max(np.abs(sol.x - ref.x[::800 // n])) < 5e-3      # achieved 1.0e-3
        err.append(abs(sol.cost - ref.cost))
    assert err[2] < err[1] < err[0]
    assert err[0] / err[2] > 8.0          # ~16 for second order; first order would give 4
    ev = common.evaluate_on_grid(prob, X0, 0.0, T, prob.p_default,
                                 common.linear_signal(sol.t, sol.u), 1000)
    assert ev.cost == pytest.approx(sol.cost, rel=3e-6)   # re-simulation: achieved 4.4e-7


def test_bench_peers_closed_loop_evaluation_matches_exponential():
    """u = a (c - x): x(t) = c + (x0 - c) exp(-a t), evaluated through a Policy's u_ff, K."""
    prob = unicycle()
    a, c = 0.7, np.array([0.5, -0.2, 0.1])
    ts = np.linspace(0.0, T, 5)
    K = np.tile(-a * np.eye(3), (5, 1, 1))
    uff = np.tile(a * c, (5, 1))
    pol = Policy(ts, np.zeros((5, 3)), uff, uff, K)
    f_ff, f_k = common.policy_signals(pol)
    ev = common.evaluate_on_grid(prob, X0, 0.0, T, prob.p_default, f_ff, 2000, f_k)
    assert ev.x_final == pytest.approx(c + (X0 - c) * np.exp(-a * T), abs=3e-14)  # 2.9e-15
    # running cost int |a (c - x)|^2 dt = a |c - x0|^2 (1 - exp(-2 a T)) / 2
    run = a * np.sum((c - X0) ** 2) * (1 - np.exp(-2 * a * T)) / 2
    term = 30 * np.sum((ev.x_final - prob.p_default) ** 2)
    assert ev.cost == pytest.approx(run + term, rel=5e-9)     # achieved 7.1e-10


def test_bench_peers_crocoddyl_penalty_solution_matches_ipopt():
    """FDDP on the same RK4 stages with a stiff penalty approaches the constrained optimum."""
    if not crocoddyl_available():
        pytest.skip('crocoddyl not installed (the test extra installs it)')
    prob = unicycle()
    ip = NlpPeer(prob, X0, 0.0, T, N, solver='ipopt', tol=1e-9).solve()
    cr = CrocoddylPeer(prob, X0, 0.0, T, N, penalty=1e6, jit=False).solve()
    assert cr.success
    assert cr.cost == pytest.approx(ip.cost, rel=3e-5)        # achieved 4.8e-6
    assert np.max(np.abs(cr.x - ip.x)) < 5e-5                  # achieved 7.1e-6


def test_bench_peers_cli_writes_json_png_and_markdown(unicycle_task, tmp_path):
    js, png, md = tmp_path / 'p.json', tmp_path / 'p.png', tmp_path / 'p.md'
    rc = peers.main(['--json', str(js), '--png', str(png), '--md', str(md), '--runs', '1',
                     '--modes', 'sx', '--scaling-modes', 'sx', '--horizons', '2', '4',
                     '--no-crocoddyl'], tasks=[unicycle_task], scale_task=unicycle_task)
    assert rc == 0
    data = json.loads(js.read_text())
    assert [e['name'] for e in data['problems']] == ['unicycle']
    assert [e['intervals'] for e in data['scaling']] == [20, 40]   # constant 0.1-s spacing
    for e in data['problems'] + data['scaling']:
        for r in e['solvers']:
            assert {'solver', 'wall_s', 'iterations', 'cost', 'constraint_ise'} <= set(r)
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    lines = md.read_text().splitlines()
    assert sum(ln.startswith('| slq_mpc |') for ln in lines) == 1      # one problem row
    assert sum(ln.startswith('| 2 | 20 |') or ln.startswith('| 4 | 40 |') for ln in lines) == 2
    _assert_meta(data, runs=1)


def _assert_meta(data, runs):
    """The JSON records its command, options and the solver settings used."""
    meta = data['meta']
    assert set(meta) == {'git', 'command', 'settings', 'date_utc', 'machine'}
    assert meta['settings']['options']['runs'] == runs
    assert meta['settings']['solver']['default'] == dataclasses.asdict(
        SlqSettings.from_config(section='default'))
    assert meta['machine']['cores'] >= 1


def test_bench_peers_cli_rejects_unknown_problem_names(tmp_path, capsys):
    assert peers.main(['--json', str(tmp_path / 'p.json'), '--problems', 'IF1-hold',
                       'nope', '--no-crocoddyl']) == 2
    assert "unknown tasks ['nope']" in capsys.readouterr().err
    assert not (tmp_path / 'p.json').exists()


def test_timed_solves_run_round_robin():
    """Solvers are timed in alternation (so a change of machine load hits all of them),
    each for its own number of runs; the last result is returned."""
    calls = []

    def solver(name):
        def solve():
            calls.append(name)
            return len(calls)
        return solve

    out = common.interleaved({'a': solver('a'), 'b': solver('b'), 'c': solver('c')},
                             {'a': 3, 'b': 1, 'c': 2})
    assert calls == ['a', 'b', 'c', 'a', 'c', 'a']
    assert [len(out[k][1]) for k in 'abc'] == [3, 1, 2]
    assert [len(out[k][2]) for k in 'abc'] == [3, 1, 2]
    assert out['a'][0] == 6 and out['b'][0] == 2 and out['c'][0] == 5


def test_precision_matching_picks_the_fastest_run_at_least_as_good():
    slq = [dict(factor=f, cpu_s=c, cost=j, constraint_ise=e, converged=ok)
           for f, c, j, e, ok in ((0.5, 4.0, 1.000, 1e-8, True), (1.0, 2.0, 1.001, 1e-6, True),
                                  (2.0, 1.0, 1.004, 1e-5, True), (4.0, 0.5, 0.900, 1e-7, False))]
    peer = dict(solver='p', intervals=10, cpu_s=8.0, cost=1.0, constraint_ise=2e-5,
                converged=True)
    m = precision.match_slq(peer, slq, 5e-3)      # x2 is the fastest good enough; x4 diverged
    assert m['matched_slq_factor'] == 2.0 and m['matched_speedup'] == pytest.approx(8.0)
    m = precision.match_slq(dict(peer, cost=0.998), slq, 5e-3)   # x2: now > 0.5 % above
    assert m['matched_slq_factor'] == 1.0 and m['matched_speedup'] == pytest.approx(4.0)
    m = precision.match_slq(dict(peer, constraint_ise=1e-9), slq, 5e-3)
    assert m['matched_slq_factor'] is None and m['matched_speedup'] is None
    rows = [dict(peer, intervals=10, **precision.match_slq(peer, slq, 5e-3)),
            dict(peer, intervals=20, cpu_s=6.0,
                 **precision.match_slq(dict(peer, cpu_s=6.0), slq, 5e-3)),
            dict(peer, intervals=40, constraint_ise=1e-9,
                 **precision.match_slq(dict(peer, constraint_ise=1e-9), slq, 5e-3))]
    # log-log interpolation between the bracketing runs x1 (1e-6, 2 s) and x2 (1e-5, 1 s)
    assert precision.slq_cpu_at_ise(slq, 10 ** -5.5, 1.01) == pytest.approx(2 ** 0.5)
    assert precision.slq_cpu_at_ise(slq, 1e-4, 1.01) is None          # beyond the range
    assert precision.slq_cpu_at_ise(slq, 10 ** -5.5, 1.003) is None   # x2's cost too high
    assert m['interpolated_speedup'] is None                          # ISE 1e-9: below
    (s,) = precision.summarise(rows)
    assert s['min_matched_speedup'] == pytest.approx(6.0) and s['at_intervals'] == 20
    assert s['unmatched_intervals'] == [40]


def test_precision_cli_writes_json_png_and_markdown(unicycle_task, tmp_path):
    js, png, md = tmp_path / 'w.json', tmp_path / 'w.png', tmp_path / 'w.md'
    rc = peers.main(['--precision', '--json', str(js), '--png', str(png), '--md', str(md),
                     '--runs', '1', '--modes', 'sx', '--no-crocoddyl'],
                    tasks=[unicycle_task])
    assert rc == 0
    (e,) = json.loads(js.read_text())['precision']
    names = [r['solver'] for r in e['runs']]
    assert names.count('slq_mpc') == 4 and names.count('fatrop-foh-sx') == 3
    slq = sorted((r for r in e['runs'] if r['solver'] == 'slq_mpc'), key=lambda r: r['factor'])
    assert [r['nodes'] for r in slq] == sorted((r['nodes'] for r in slq), reverse=True)
    assert slq[0]['constraint_ise'] < slq[-1]['constraint_ise']   # finer nodes, smaller ISE
    assert {s['solver'] for s in e['summary']} == {'ipopt-foh-sx', 'fatrop-foh-sx'}
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    assert 'least favourable matched speed-up' in md.read_text()
    _assert_meta(json.loads(js.read_text()), runs=1)


def test_tracking_form_agrees_at_the_nodes_and_meets_g1_better_between_them():
    """The controller's policy form u_nom + K (x - x_nom(t)) (x_nom a cubic spline) equals
    u_ff + K x at every node and, on the unicycle's solution, integrates to a fine-grid
    closed loop with less than half the constraint ISE of the linear u_ff + K x."""
    prob = unicycle()
    pol = SlqSolver(prob, SlqSettings()).solve(X0, 0.0, T, p=prob.p_default).policy
    rng = np.random.default_rng(5)
    for k in range(len(pol.times)):
        x = rng.normal(size=3)
        np.testing.assert_allclose(pol.tracking(pol.times[k], x), pol(pol.times[k], x),
                                   atol=1e-12)
        np.testing.assert_allclose(pol.x_spline(pol.times[k]), pol.x_nom[k], atol=1e-12)
    ev = {}
    for form in ('affine', 'tracking'):
        uff, gain = common.policy_signals(pol, form)
        ev[form] = common.evaluate_on_grid(prob, X0, 0.0, T, prob.p_default, uff, 2000, gain)
        t = np.linspace(0.0, T, 37)[1:-1]          # the bench signal is the Policy's law
        x = rng.normal(size=(len(t), 3))
        u_sig = uff(t) + np.einsum('kij,kj->ki', gain(t), x)
        u_pol = np.array([pol.evaluate(tt, xx, form) for tt, xx in zip(t, x)])
        np.testing.assert_allclose(u_sig, u_pol, atol=1e-10)
    assert ev['tracking'].ise < 0.5 * ev['affine'].ise
    assert ev['tracking'].cost == pytest.approx(ev['affine'].cost, rel=2e-3)
    assert common.SLQ_FORM == ControllerSettings().policy_form == 'tracking'
    with pytest.raises(PolicyError, match='form'):
        pol.evaluate(0.1, X0, 'cubic')
    with pytest.raises(PolicyError, match='form'):
        common.policy_signals(pol, 'cubic')
