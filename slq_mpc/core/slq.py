"""Constrained SLQ (Sec. II, Algorithm 1), continuous time, ROS-free.

Each iteration: adaptive closed-loop rollout -> LQ approximation at the nodes ->
projection of the state-input constraints (R-weighted pseudo-inverse) and
penalty of the state-only constraints -> adaptive backward Riccati sweep ->
controller update -> line search over (alpha, alpha_e) on a merit function.
The equations, derived from the KKT conditions of the LQ subproblem, are in
docs/algorithm.md. The hot path runs in compiled code (see codegen.py).
"""
from __future__ import annotations

import enum
import time
from dataclasses import dataclass, field, fields

import numpy as np

from slq_mpc.core.codegen import (BACKWARD_METHODS, E_RANK, E_RNOTPD, CompiledProblem,
                                  Trajectory, block, set_block)
from slq_mpc.core.errors import NumericalError, ProblemDefinitionError
from slq_mpc.core.policy import Policy
from slq_mpc.core.problem import OcpProblem


class Status(enum.Enum):
    """How a solve ended."""

    CONVERGED = 'converged'
    MAX_ITERATIONS = 'max_iterations'          # best policy returned, not converged
    LINE_SEARCH_FAILED = 'line_search_failed'  # no step was acceptable to the filter
    RANK_DEFICIENT = 'rank_deficient'          # D(t) lost full row rank
    NUMERICAL_ERROR = 'numerical_error'        # NaN/Inf in a pass


@dataclass(frozen=True)
class SlqSettings:
    """Solver settings (config/solver.yaml). Times in s."""

    max_iterations: int = 20            #: iteration limit
    cost_tol: float = 1e-4              #: converged if the LQ-predicted cost decrease is
    #: <= cost_tol * max(1, |J|) and both constraint ISEs are <= ise_tol (docs/algorithm.md)
    ise_tol: float = 1e-6
    rtol_forward: float = 1e-6          #: forward pass relative tolerance
    atol_forward: float = 1e-6          #: forward pass absolute tolerance
    rtol_backward: float = 1e-6         #: Riccati sweep relative tolerance
    atol_backward: float = 1e-6         #: Riccati sweep absolute tolerance
    backward_method: str = 'dp5'        #: 'dp5' (Dormand-Prince 5(4)) or 'bs3' (3(2), cheaper)
    max_step_s: float = 0.1             #: largest integrator step (node spacing bound) [s]
    min_step_s: float = 1e-7            #: smallest forward step [s]
    max_nodes: int = 20000              #: node buffer size
    candidate_node_growth: float = 8.0  #: a line-search candidate needing more than this
    #: many times the current nodes (and > 500) is rejected unfinished (a diverging step)
    candidate_interval_nodes: int = 64  #: ... or more than this many nodes inside one
    #: interval of the current grid (a step gone stiff or divergent there; 0: no such cap)
    alpha_min: float = 1.0 / 64         #: smallest line-search step
    alpha_contraction: float = 0.5      #: backtracking factor
    penalty_initial: float = 100.0      #: rho_0 of the state-only constraint penalty
    penalty_growth: float = 10.0        #: rho_{k+1} = min(growth rho_k, rho_max) while ISE2 > tol
    penalty_max: float = 1e5            #: rho_max
    merit_g1_weight: float = 10.0       #: mu: merit = J + rho/2 ISE(g2) + mu/2 ISE(g1)
    filter_gamma: float = 1e-4          #: filter margin: a step must cut ISE by this fraction
    #: or the merit by gamma * ISE against every filter entry (see _line_search)
    rank_tol: float = 1e-10             #: relative pivot tolerance of D R^-1 D^T
    project_rollout: bool = False       #: forward pass projects u onto g1 = 0 at every
    #: evaluation (second-order correction; kernels.c project_input)
    retry_input_shift: float = 1.0      #: no acceptable step: retry with R + mu I, mu =
    #: this, x retry_input_shift_growth, ... up to retry_input_shift_max (DDP regularisation;
    #: units of the cost Hessian; 0: no retry)
    retry_input_shift_growth: float = 10.0
    retry_input_shift_max: float = 100.0

    def __post_init__(self):
        if self.backward_method not in BACKWARD_METHODS:
            raise ProblemDefinitionError(f'backward_method must be one of '
                                         f'{sorted(BACKWARD_METHODS)}, not '
                                         f'{self.backward_method!r}')

    @staticmethod
    def from_dict(d: dict) -> 'SlqSettings':
        """Build from a mapping; unknown keys are an error."""
        names = {f.name: f.type for f in fields(SlqSettings)}
        unknown = set(d) - set(names)
        if unknown:
            raise ProblemDefinitionError(f'unknown solver settings: {sorted(unknown)}')
        kw = {}
        for k, v in d.items():
            default = getattr(SlqSettings, k)
            kw[k] = type(default)(v)
        return SlqSettings(**kw)

    @staticmethod
    def from_config(name: str = 'solver', section: str | None = None) -> 'SlqSettings':
        """Load ``config/<name>.yaml`` (optionally one named section of it)."""
        from slq_mpc.config import load_yaml
        d = load_yaml(name)
        if section is not None:
            d = d[section]
        return SlqSettings.from_dict(d)

    def replace(self, **kw) -> 'SlqSettings':
        d = {f.name: getattr(self, f.name) for f in fields(self)}
        d.update(kw)
        return SlqSettings(**d)


@dataclass(frozen=True)
class IterationStats:
    """Statistics of one SLQ iteration (after its line search)."""

    iteration: int
    cost: float            #: J of the accepted trajectory (without penalties)
    merit: float           #: line-search merit
    ise_g1: float          #: integral of |g1|^2 dt
    ise_g2: float          #: integral of |g2|^2 dt
    limit_violation: float  #: max |soft-limit violation| over nodes
    alpha: float
    alpha_e: float
    penalty: float         #: rho used in this iteration
    nodes: int             #: nodes of the forward pass (LQ grid)
    riccati_steps: int     #: accepted steps of the backward sweep
    wall_s: float          #: wall time of this iteration
    input_shift: float = 0.0  #: mu of R + mu I of a retried step (0: none was needed)


@dataclass(frozen=True)
class SolveResult:
    """A solve's policy, how it ended, and per-iteration statistics."""

    policy: Policy
    status: Status
    reason: str
    iterations: list = field(default_factory=list)
    cost: float = float('nan')
    ise_g1: float = float('nan')
    ise_g2: float = float('nan')
    wall_time_s: float = 0.0
    #: LQ approximations + Riccati sweeps done, including the one that found convergence
    #: or gave the final policy
    #: (``iterations`` holds only the accepted steps); a converged warm start has >= 1
    lq_iterations: int = 0

    @property
    def converged(self) -> bool:
        return self.status is Status.CONVERGED

    @property
    def n_iterations(self) -> int:
        return len(self.iterations)


@dataclass
class _Eval:
    traj: Trajectory
    cost: float
    ise1: float
    ise2: float
    viol: float

    def merit(self, rho: float, mu: float) -> float:
        return self.cost + 0.5 * rho * self.ise2 + 0.5 * mu * self.ise1

    @property
    def violation(self) -> float:
        return self.ise1 + self.ise2


def _interp_rows(t: np.ndarray, tp: np.ndarray, yp: np.ndarray) -> np.ndarray:
    """Rows of ``yp`` (N, m) at node times ``tp`` linearly interpolated to ``t`` (end rows
    held outside [tp[0], tp[-1]], like np.interp per column)."""
    i = np.clip(np.searchsorted(tp, t, side='right') - 1, 0, len(tp) - 2)
    w = np.clip((t - tp[i]) / (tp[i + 1] - tp[i]), 0.0, 1.0)[:, None]
    return (1.0 - w) * yp[i] + w * yp[i + 1]


def _geometric(first: float, growth: float, last: float):
    """first, first * growth, ... while positive and <= last."""
    mu = first
    while 0 < mu <= last:
        yield mu
        mu *= growth


class SlqSolver:
    """Constrained SLQ for one :class:`OcpProblem`; build once, solve many times."""

    def __init__(self, problem: OcpProblem, settings: SlqSettings | None = None):
        self.problem = problem
        self.settings = settings or SlqSettings()
        self.compiled = CompiledProblem(problem, self.settings.max_nodes)
        self._sweep_fail = -1
        self._lq_at = None   # (traj, rho, lq, coef, g_T, H_T) of the last LQ approximation

    # ------------------------------------------------------------------ passes
    def _rollout(self, pol_t, uff, K, p, t0, x0, tf, max_nodes=None,
                 max_interval_nodes=0) -> Trajectory:
        s = self.settings
        return self.compiled.rollout(pol_t, uff, K, p, t0, x0, tf, s.rtol_forward,
                                     s.atol_forward, s.max_step_s, s.min_step_s,
                                     s.project_rollout, max_nodes, max_interval_nodes)

    def _evaluate(self, traj: Trajectory, p) -> _Eval:
        phi, _, _ = self.compiled.terminal(traj.x[-1], p)
        cost = traj.running_cost + phi
        if not np.isfinite(cost):
            raise NumericalError('NaN/Inf in the cost of the forward pass')
        return _Eval(traj, cost, traj.ise_g1, traj.ise_g2, traj.max_violation)

    def _rank_reason(self, lq: np.ndarray, traj: Trajectory, k: int, what: int) -> str:
        if what == E_RNOTPD:
            return (f'R(t) = d2L/du2 is not positive definite at node {k} '
                    f'(t = {traj.t[k]:.4f} s); the running cost must penalise every input')
        D = block(lq, self.compiled.lq_blocks, 'D')[k]
        sv = np.linalg.svd(D, compute_uv=False)
        return (f'D(t) = dg1/du lost full row rank at node {k} (t = {traj.t[k]:.4f} s, '
                f'x = {np.array2string(traj.x[k], precision=3)}): singular values '
                f'{np.array2string(sv, precision=3)}; the state-input constraints are dependent '
                'there (e.g. a kinematic singularity of the constrained point)')

    def _lq_step(self, ev: _Eval, p, rho: float, r_shift: float = 0.0):
        """LQ approximation, projection and Riccati sweep around ev.traj.

        Returns ((L, l_ff, l_e, sweep steps, predicted decrease), '') or (None, reason).
        ``r_shift`` > 0 regularises the input Hessian, R + r_shift I.
        """
        cp, traj = self.compiled, ev.traj
        if self._lq_at is not None and self._lq_at[0] is traj and self._lq_at[1] == rho:
            lq, coef, g, H = self._lq_at[2:]     # a second model around the same nominal
        else:
            lq = cp.lq(traj, p)
            coef, why = self._project(lq, traj, rho)
            if coef is None:
                return None, why
            _, g, H = cp.terminal(traj.x[-1], p)
            self._lq_at = (traj, rho, lq, coef, g, H)
        if r_shift > 0:
            lq = lq.copy()
            R = block(lq, cp.lq_blocks, 'R')
            set_block(lq, cp.lq_blocks, 'R', R + r_shift * np.eye(self.problem.nu))
            coef, why = self._project(lq, traj, rho)
            if coef is None:
                return None, why
        out = self._sweep(traj.t, coef, H, g)
        if out is None:
            raise NumericalError(f'NaN/Inf in the backward (Riccati) pass at node '
                                 f'{self._sweep_fail} (t = {traj.t[self._sweep_fail]:.4f} s)')
        return self._step(lq, traj, out), ''

    def _project(self, lq, traj: Trajectory, rho: float):
        """(Riccati coefficients, '') or (None, reason) if D or R lost rank; NaN raises."""
        coef, rc, k = self.compiled.project(lq, rho, self.settings.rank_tol)
        if rc in (E_RANK, E_RNOTPD):
            return None, self._rank_reason(lq, traj, k, rc)
        if rc < 0:
            raise NumericalError(f'NaN/Inf in the constraint projection at node {k} '
                                 f'(t = {traj.t[k]:.4f} s)')
        return coef, ''

    def _sweep(self, t, coef, H, g):
        """Riccati sweep; (L, l_ff, l_e, steps) or None if it escaped (node in _sweep_fail)."""
        s = self.settings
        _, L, l_ff, l_e, rc, k, steps = self.compiled.riccati(
            t, coef, H, g, s.rtol_backward, s.atol_backward, s.max_step_s, s.backward_method)
        if rc < 0:
            self._sweep_fail = k
            return None
        return L, l_ff, l_e, steps

    def _step(self, lq, traj: Trajectory, sweep):
        """(L, l_ff, l_e, steps, predicted), with the LQ-model cost decrease of the step
        alpha = 1: 1/2 int l' R l dt (docs/algorithm.md)."""
        L, l_ff, l_e, steps = sweep
        R = block(lq, self.compiled.lq_blocks, 'R')
        lRl = np.einsum('ki,kij,kj->k', l_ff, R, l_ff)
        predicted = 0.5 * float(np.sum(0.5 * (lRl[1:] + lRl[:-1]) * np.diff(traj.t)))
        return L, l_ff, l_e, steps, predicted

    def _input_shifts(self):
        """Input-Hessian shifts of the retries after a failed line search."""
        s = self.settings
        return _geometric(s.retry_input_shift, s.retry_input_shift_growth,
                          s.retry_input_shift_max)

    @staticmethod
    def _controller(traj: Trajectory, L, l_ff, l_e, alpha, alpha_e):
        """u_ff = u_bar + alpha l + alpha_e l_e - L x_bar;  K = L."""
        uff = traj.u + alpha * l_ff + alpha_e * l_e - np.einsum('kij,kj->ki', L, traj.x)
        return uff

    def _policy(self, traj_lq: Trajectory, uff, K, ev: _Eval) -> Policy:
        """Policy on the LQ grid with the nominal of the accepted rollout."""
        tr = ev.traj
        t = traj_lq.t
        x_nom = _interp_rows(t, tr.t, tr.x)
        u_nom = uff + np.einsum('kij,kj->ki', K, x_nom)
        return Policy(t, x_nom, u_nom, uff, K)

    # ------------------------------------------------------------------ solve
    def solve(self, x0, t0: float, horizon_s: float, p=None,
              init_policy: Policy | None = None) -> SolveResult:
        """Solve from state ``x0`` at time ``t0`` [s] over ``[t0, t0 + horizon_s]``.

        ``init_policy`` (e.g. the previous plan) warm-starts the solve; it is
        shifted to the new window. Without it the zero policy u = 0 is used.
        """
        wall0 = time.perf_counter()
        pr, s = self.problem, self.settings
        x0 = np.asarray(x0, float).reshape(-1)
        if x0.shape != (pr.nx,):
            raise ProblemDefinitionError(f'x0 has length {x0.size}, problem {pr.name!r} '
                                         f'has nx = {pr.nx}')
        if not np.all(np.isfinite(x0)):
            raise ProblemDefinitionError(f'x0 contains NaN/Inf: {x0}')
        if not (np.isfinite(t0) and np.isfinite(horizon_s) and horizon_s > 0):
            raise ProblemDefinitionError(f'bad time window t0={t0}, horizon_s={horizon_s}')
        p = pr.check_p(p)
        tf = t0 + horizon_s
        if init_policy is not None:
            if (init_policy.nx, init_policy.nu) != (pr.nx, pr.nu):
                raise ProblemDefinitionError(
                    f'init_policy has (nx, nu) = ({init_policy.nx}, {init_policy.nu}), '
                    f'problem has ({pr.nx}, {pr.nu})')
            pol = init_policy.shifted(t0, tf)
        else:
            pol = Policy.zero(t0, tf, x0, pr.nu)
        stats: list[IterationStats] = []
        rho = s.penalty_initial
        self._lq_at = None
        filt: list[tuple[float, float]] = []  # line-search filter, reset when rho changes
        try:
            cur = self._evaluate(self._rollout(pol.times, pol.u_ff, pol.K, p, t0, x0, tf), p)
        except NumericalError as exc:
            return SolveResult(pol, Status.NUMERICAL_ERROR, f'initial rollout: {exc}',
                               stats, wall_time_s=time.perf_counter() - wall0)
        best_pol = pol
        status, reason = Status.MAX_ITERATIONS, f'no convergence in {s.max_iterations} iterations'
        n_lq = 0
        for it in range(1, s.max_iterations + 1):
            it0 = time.perf_counter()
            try:
                step, why = self._lq_step(cur, p, rho)
                n_lq += 1
                if step is None:
                    status, reason = Status.RANK_DEFICIENT, why
                    break
                L, l_ff, l_e, ric_steps, predicted = step
                tol = self._cost_tol(cur.cost)
                if predicted <= tol and self._feasible(cur):
                    # The LQ model predicts no further decrease: converged at the current
                    # nominal; keep the feedback gains of this last LQ step.
                    best_pol = self._policy_at(cur, L)
                    status, reason = Status.CONVERGED, 'predicted cost decrease below cost_tol'
                    break
                acc = self._line_search(cur, L, l_ff, l_e, p, rho, t0, x0, tf, filt)
                r_shift = 0.0
                for r_shift in self._input_shifts() if acc is None else ():
                    # No acceptable step: a regularised model, R + mu I, with smaller gains
                    # and a shorter step (as DDP raises its regularisation on failure).
                    shifted, _ = self._lq_step(cur, p, rho, r_shift=r_shift)
                    if shifted is None:
                        break
                    acc = self._line_search(cur, *shifted[:3], p, rho, t0, x0, tf, filt)
                    if acc is not None:
                        L, l_ff, l_e, ric_steps, _ = shifted
                        break
            except NumericalError as exc:
                status, reason = Status.NUMERICAL_ERROR, f'iteration {it}: {exc}'
                break
            if acc is None:
                best_pol = self._policy_at(cur, L)
                if self._feasible(cur):
                    status, reason = (Status.LINE_SEARCH_FAILED,
                                      f'iteration {it}: no acceptable step although the LQ '
                                      f'model predicts a decrease of {predicted:.3g} '
                                      f'({predicted / max(1.0, abs(cur.cost)):.2g} relative): '
                                      'the model does not describe the problem here')
                else:
                    status, reason = (Status.LINE_SEARCH_FAILED,
                                      f'iteration {it}: no step size was acceptable (ISE1 = '
                                      f'{cur.ise1:.3g}, ISE2 = {cur.ise2:.3g})')
                break
            new, alpha, alpha_e, uff = acc
            best_pol = self._policy(cur.traj, uff, L, new)
            stats.append(IterationStats(it, new.cost, new.merit(rho, s.merit_g1_weight),
                                        new.ise1, new.ise2, new.viol, alpha, alpha_e, rho,
                                        len(cur.traj.t), ric_steps, time.perf_counter() - it0,
                                        r_shift))
            cur = new
            # Convergence is decided by the next LQ step's predicted decrease: a step that
            # changes J by little, backtracked or full, can be far from a stationary point
            # (IF2-B, docs/algorithm.md).
            if new.ise2 > s.ise_tol and rho < s.penalty_max:
                rho = min(rho * s.penalty_growth, s.penalty_max)
                filt.clear()
        if status == Status.MAX_ITERATIONS and stats:
            best_pol, predicted = self._final_policy(cur, p, rho, best_pol)
            n_lq += 1
            if predicted <= self._cost_tol(cur.cost) and self._feasible(cur):
                status, reason = Status.CONVERGED, ('predicted cost decrease below cost_tol '
                                                    'after the last iteration')
        return SolveResult(best_pol, status, reason, stats, cur.cost, cur.ise1, cur.ise2,
                           time.perf_counter() - wall0, n_lq)

    def _final_policy(self, cur: _Eval, p, rho: float, fallback: Policy):
        """(policy, predicted decrease) of an LQ step around the final nominal, with
        alpha = alpha_e = 0: u_ff + K x_bar = u_bar at its nodes, K from the LQ model there.
        The policy that produced that nominal was designed around the previous one: its
        u_ff + K x meets g1 = 0 only up to second-order terms in the last step (~1e-4 on
        IF2-A). (``fallback``, inf) if the LQ step fails."""
        try:
            step, _ = self._lq_step(cur, p, rho)
        except NumericalError:
            return fallback, float('inf')
        if step is None:
            return fallback, float('inf')
        return self._policy_at(cur, step[0]), step[4]

    def _policy_at(self, cur: _Eval, L) -> Policy:
        """The alpha = alpha_e = 0 policy with gains L around cur's nominal: u_ff = u_bar - L
        x_bar on its nodes, so u_ff + L x_bar = u_bar there."""
        return self._policy(cur.traj, self._controller(cur.traj, L, 0.0, 0.0, 0.0, 0.0), L, cur)

    def _cost_tol(self, cost: float) -> float:
        """Convergence bound on the predicted (or, exact-Hessian, actual) decrease."""
        return self.settings.cost_tol * max(1.0, abs(cost))

    def _feasible(self, ev: _Eval) -> bool:
        return ev.ise1 <= self.settings.ise_tol and ev.ise2 <= self.settings.ise_tol

    def _line_search(self, cur: _Eval, L, l_ff, l_e, p, rho, t0, x0, tf, filt):
        """Backtracking on alpha with alpha_e = 1, then on both, with a filter acceptance test.

        A candidate (merit m, violation v = ISE1 + ISE2) is acceptable if against every
        filter entry (m_i, v_i), including the current point, v <= (1 - gamma) v_i or
        m <= m_i - gamma v_i - 1e-12 |m_i|: it must improve feasibility or the merit
        (Fletcher-Leyffer filter); a violation already below 1e-3 ise_tol cannot be improved
        (a projected forward pass leaves only round-off there). The first acceptable step
        wins.
        """
        s = self.settings
        mu, gam = s.merit_g1_weight, s.filter_gamma
        entries = filt + [(cur.merit(rho, mu), cur.violation)]
        v_floor = 1e-3 * s.ise_tol   # below this, feasibility is not improved (round-off)
        cap = max(500, int(s.candidate_node_growth * len(cur.traj.t)))

        def acceptable(c: _Eval) -> bool:
            m, v = c.merit(rho, mu), c.violation
            return np.isfinite(m) and all(
                (vi > v_floor and v <= (1 - gam) * vi)
                or m <= mi - gam * vi - 1e-12 * max(1.0, abs(mi))
                for mi, vi in entries)

        for joint in (False, True):
            alpha = 1.0
            while alpha >= s.alpha_min - 1e-15:
                alpha_e = alpha if joint else 1.0
                uff = self._controller(cur.traj, L, l_ff, l_e, alpha, alpha_e)
                try:
                    cand = self._evaluate(self._rollout(cur.traj.t, uff, L, p, t0, x0, tf,
                                                        cap, s.candidate_interval_nodes), p)
                except NumericalError:
                    cand = None
                if cand is not None and acceptable(cand):
                    filt.append(entries[-1])
                    return cand, alpha, alpha_e, uff
                alpha *= s.alpha_contraction
        return None
