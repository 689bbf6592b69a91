"""``slq-mpc bench curvature``: how well the LQ model predicts the merit along its own steps.

At chosen iterations of a solve, along the feedforward direction ``alpha l`` (alpha_e = 0;
with a feasible nominal, as under ``project_rollout``, l_e vanishes and this is the line
search's direction), with every difference taken from the rollout at alpha = 0 (not the
current trajectory: re-rolling it under the interpolated policy shifts the merit by O(h^2)):

* ``slope``: d merit / d alpha at 0, by a forward difference (alpha = ``h_slope``), against
  the model's ``-2 * predicted`` (``predicted`` = the model's decrease at alpha = 1);
* ``curvature``: the second difference at alpha = 0, a, 2a (a = ``h_curv``), against the
  model's ``2 * predicted``;
* ``ratio_at``: the actual merit change at alpha = 0.25, 0.5, 1 over the model's,
  ``-predicted (2 alpha - alpha^2)``;
* ``gn_fd`` and ``lh_fd``: the Gauss-Newton form ``int dz' [Q P; P' R] dz dt`` and the
  Lagrangian's second-order term ``int dz' (lam' d2f/dz2 + nu' d2g1/dz2) dz dt`` along the
  direction, which ``hessian_model: lagrangian`` adds to the model. Here dz = (z(eps) -
  z(0)) / eps comes from a rollout at alpha = ``eps``, interpolated onto the current nodes,
  lam is the costate and nu the multipliers of :meth:`SlqSolver._multipliers`.

The solve itself is the plain one: the measurements only add rollouts. See docs/algorithm.md,
"IF2-B: slow convergence, and the false stop".
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from slq_mpc.core.codegen import CurvatureModel, block
from slq_mpc.core.errors import NumericalError
from slq_mpc.core.slq import SlqSettings, SlqSolver, _interp_rows


def _integral(t: np.ndarray, dz: np.ndarray, H: np.ndarray) -> float:
    v = np.einsum('ki,kij,kj->k', dz, H, dz)
    return float(np.sum(0.5 * (v[1:] + v[:-1]) * np.diff(t)))


class CurvatureProbe(SlqSolver):
    """An :class:`SlqSolver` that measures the model along its step at ``iterations``."""

    def __init__(self, problem, settings=None, iterations=(1,), h_slope=0.01, h_curv=0.05,
                 eps=0.02):
        super().__init__(problem, settings)
        self.at, self.h_slope, self.h_curv, self.eps = set(iterations), h_slope, h_curv, eps
        self.records: list[dict] = []
        self._it = 0
        self._predicted = float('nan')

    def _lq_step(self, ev, p, rho, newton=None, r_shift=0.0):
        out = super()._lq_step(ev, p, rho, newton, r_shift)
        if out[0] is not None:
            self._predicted = out[0][4]
        return out

    def _line_search(self, cur, L, l_ff, l_e, p, rho, t0, x0, tf, filt):
        self._it += 1
        if self._it in self.at:
            self.records.append(self._measure(cur, L, l_ff, l_e, p, rho, t0, x0, tf))
        return super()._line_search(cur, L, l_ff, l_e, p, rho, t0, x0, tf, filt)

    def _candidate(self, cur, L, l_ff, l_e, p, t0, x0, tf, alpha):
        uff = self._controller(cur.traj, L, l_ff, l_e, alpha, 0.0)
        return self._evaluate(self._rollout(cur.traj.t, uff, L, p, t0, x0, tf), p)

    def _measure(self, cur, L, l_ff, l_e, p, rho, t0, x0, tf) -> dict:
        mu, pred = self.settings.merit_g1_weight, self._predicted
        cands: dict = {}

        def cand(alpha):
            """The candidate at ``alpha`` (None if its rollout failed), rolled out once."""
            if alpha not in cands:
                try:
                    cands[alpha] = self._candidate(cur, L, l_ff, l_e, p, t0, x0, tf, alpha)
                except NumericalError:
                    cands[alpha] = None
            return cands[alpha]

        def merit(alpha):
            c = cand(alpha)
            return float('nan') if c is None else c.merit(rho, mu)

        m0 = merit(0.0)

        def dm(alpha):
            return merit(alpha) - m0

        a, h = self.h_curv, self.h_slope
        rec = dict(iteration=self._it, merit=m0, predicted=pred,
                   slope=dm(h) / h, slope_model=-2.0 * pred,
                   curvature=(dm(2 * a) - 2 * dm(a)) / a ** 2, curvature_model=2.0 * pred,
                   ratio_at={str(al): dm(al) / (-pred * (2 * al - al * al))
                             for al in (0.25, 0.5, 1.0)})
        rec.update(self._forms(cur, p, rho, cand(0.0), cand(self.eps)))
        return rec

    def _forms(self, cur, p, rho, e0, e1) -> dict:
        """GN form and the Lagrangian's second-order term along dz = (z(eps) - z(0)) / eps,
        from the candidates ``e0`` (alpha = 0) and ``e1`` (alpha = eps)."""
        tr, cp, nx = cur.traj, self.compiled, self.problem.nx
        if e0 is None or e1 is None:
            return dict(gn_fd=float('nan'), lh_fd=float('nan'))
        c0, c1 = e0.traj, e1.traj
        dz = np.hstack([_interp_rows(tr.t, c1.t, c1.x) - _interp_rows(tr.t, c0.t, c0.x),
                        _interp_rows(tr.t, c1.t, c1.u) - _interp_rows(tr.t, c0.t, c0.u)])
        dz /= self.eps
        lq = cp.lq(tr, p)
        Q, P, R = (block(lq, cp.lq_blocks, n) for n in ('Q', 'P', 'R'))
        _, g_T, H_T = cp.terminal(tr.x[-1], p)
        dxT = dz[-1, :nx]
        gn = _integral(tr.t, dz, np.block([[Q, P], [P.transpose(0, 2, 1), R]])) + dxT @ H_T @ dxT
        coef, rc, _ = cp.project(lq, rho, self.settings.rank_tol)
        if rc != 0:
            return dict(gn_fd=gn, lh_fd=float('nan'))
        if self._curvature is None:
            self._curvature = CurvatureModel(cp)
        lam = self._curvature.costate(tr.t, coef, g_T)
        Hz = self._curvature.hessian(tr, p, lam, self._multipliers(lq, lam))
        return dict(gn_fd=gn, lh_fd=_integral(tr.t, dz, 0.5 * (Hz + Hz.transpose(0, 2, 1))))


def _cases() -> dict:
    from slq_mpc.bench.peers import if1_hold_problem
    from slq_mpc.models.tasks import table1_tasks
    out = {t.name: (t.problem, t.x0, t.horizon_s, t.p, t.solver_section) for t in table1_tasks()}
    b = if1_hold_problem()
    out[b.name] = (b.problem, b.x0, b.horizon_s, b.p, b.settings_section)
    return out


def main(argv: list[str]) -> int:
    cases = _cases()
    ap = argparse.ArgumentParser(prog='slq-mpc bench curvature', description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--task', default='IF2-B', choices=sorted(cases))
    ap.add_argument('--iterations', type=int, nargs='+', default=[1, 5, 12, 18])
    ap.add_argument('--json', type=Path, default=None)
    args = ap.parse_args(argv)
    prob, x0, T, p, section = cases[args.task]
    probe = CurvatureProbe(prob, SlqSettings.from_config(section=section), args.iterations)
    res = probe.solve(x0, 0.0, T, p=p)
    print(f'{args.task}: {res.status.value} after {res.n_iterations} iterations, '
          f'cost {res.cost:.6g}')
    print(' it   slope (model)       curvature (model)   GN form   LH term   '
          'actual/model at alpha 0.25 / 0.5 / 1')
    for r in probe.records:
        ra = r['ratio_at']
        print(f"{r['iteration']:3d} {r['slope']:9.4g} ({r['slope_model']:8.4g}) "
              f"{r['curvature']:9.4g} ({r['curvature_model']:8.4g}) {r['gn_fd']:9.4g} "
              f"{r['lh_fd']:9.4g}   {ra['0.25']:6.3f} / {ra['0.5']:6.3f} / {ra['1.0']:6.3f}")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        out = dict(task=args.task, status=res.status.value, iterations=res.n_iterations,
                   cost=res.cost, records=probe.records)
        args.json.write_text(json.dumps(out, indent=2))
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
