"""Constrained SLQ (Sec. II, Algorithm 1), continuous time, ROS-free.

Each iteration: adaptive closed-loop rollout -> LQ approximation at the nodes ->
multiplier update of the state-only constraints -> projection of the state-input
constraints (R-weighted pseudo-inverse) with the state-only constraints in the cost
(augmented Lagrangian) -> adaptive backward Riccati sweep -> controller update -> line
search over (alpha, alpha_e) on a merit function.
The equations, derived from the KKT conditions of the LQ subproblem, are in
docs/algorithm.md. The hot path runs in compiled code (codegen.py, compiled.py).

The settings and result types are defined in their own modules and importable from here::

    from slq_mpc.core.slq import SlqSolver, SlqSettings, SolveResult, Status, IterationStats
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np

from slq_mpc.core.codegen import block
from slq_mpc.core.compiled import CompiledProblem, Trajectory
from slq_mpc.core.errors import NumericalError, ProblemDefinitionError, RankDeficiencyError
from slq_mpc.core.line_search import FilterEntry, Iterate, LineSearchResult, line_search
from slq_mpc.core.lq_step import LqModel, LqStep, lq_model, lq_step
from slq_mpc.core.policy import Multipliers, Policy
from slq_mpc.core.problem import OcpProblem
from slq_mpc.core.results import IterationStats, SolveResult, Status
from slq_mpc.core.solver_settings import SlqSettings

__all__ = ['IterationStats', 'SlqSettings', 'SlqSolver', 'SolveResult', 'Status']


def _interp_rows(t: np.ndarray, tp: np.ndarray, yp: np.ndarray) -> np.ndarray:
    """Rows of ``yp`` (N, m) at node times ``tp`` linearly interpolated to ``t`` (end rows
    held outside [tp[0], tp[-1]], like np.interp per column)."""
    i = np.clip(np.searchsorted(tp, t, side='right') - 1, 0, len(tp) - 2)
    w = np.clip((t - tp[i]) / (tp[i + 1] - tp[i]), 0.0, 1.0)[:, None]
    return (1.0 - w) * yp[i] + w * yp[i + 1]


@dataclass
class _Run:
    """The state of one solve, handed between its steps (local to :meth:`SlqSolver.solve`)."""

    p: np.ndarray         #: parameter vector (np,)
    t0: float             #: start of the window [s]
    x0: np.ndarray        #: initial state (nx,)
    tf: float             #: end of the window [s]
    cur: Iterate          #: the current nominal
    policy: Policy        #: what the solve returns if it ends now
    rho: float            #: penalty of the state-only constraints
    #: multipliers of g2, the path on the nodes of ``cur`` (None: g2_method penalty or no
    #: g2); after an LQ model they include rho g2 of its nominal
    lam: Multipliers | None = None
    #: the next LQ model updates lam: the last step was a full one (alpha = alpha_e = 1)
    #: whose model predicted a decrease of at most multiplier_update_tol max(1, |J|)
    update_lam: bool = False
    filt: list[FilterEntry] = field(default_factory=list)   #: reset when rho or lam change
    stats: list[IterationStats] = field(default_factory=list)
    lq_steps: int = 0     #: LQ steps done (SolveResult.lq_iterations)


@dataclass(frozen=True)
class _End:
    """How a solve ends."""

    status: Status
    reason: str


class SlqSolver:
    """Constrained SLQ for one :class:`OcpProblem`; build once (compiles the problem's
    code), solve many times."""

    def __init__(self, problem: OcpProblem, settings: SlqSettings | None = None):
        self.problem = problem
        self.settings = settings or SlqSettings()
        self.compiled = CompiledProblem(problem, self.settings.max_nodes)

    def solve(self, x0: np.ndarray, t0: float, horizon_s: float, p: np.ndarray | None = None,
              init_policy: Policy | None = None) -> SolveResult:
        """Solve from state ``x0`` (nx,) at time ``t0`` [s] over ``[t0, t0 + horizon_s]``.

        ``init_policy`` (e.g. the previous plan) warm-starts the solve; it is
        shifted to the new window. Without it the zero policy u = 0 is used.
        """
        wall0 = time.perf_counter()
        x0 = self._checked_start(x0, t0, horizon_s)
        p = self.problem.check_p(p)
        tf = t0 + horizon_s
        pol = self._initial_policy(x0, t0, tf, init_policy)
        lam = self._initial_multipliers(pol)
        try:
            cur = self._evaluate(self._rollout(pol.times, pol.u_ff, pol.K, p, t0, x0, tf,
                                               multipliers=lam), p, lam)
        except NumericalError as exc:
            return SolveResult(pol, Status.NUMERICAL_ERROR, f'initial rollout: {exc}', [],
                               wall_time_s=time.perf_counter() - wall0)
        if lam is not None:
            lam = Multipliers(_interp_rows(cur.traj.t, pol.times, lam.path), lam.terminal)
        rho = self.settings.penalty_initial if lam is None else self.settings.multiplier_penalty
        run = _Run(p, t0, x0, tf, cur, pol, rho, lam)
        end = None
        for it in range(1, self.settings.max_iterations + 1):
            end = self._iteration(run, it)
            if end is not None:
                break
        if end is None:
            end = self._at_iteration_limit(run)
        return SolveResult(run.policy, end.status, end.reason, run.stats, run.cur.cost,
                           run.cur.ise1, run.cur.ise2, time.perf_counter() - wall0,
                           run.lq_steps)

    # ------------------------------------------------------------------ set-up
    def _checked_start(self, x0, t0: float, horizon_s: float) -> np.ndarray:
        """``x0`` as a float vector (nx,); ProblemDefinitionError for a bad state or window."""
        pr = self.problem
        x0 = np.asarray(x0, float).reshape(-1)
        if x0.shape != (pr.nx,):
            raise ProblemDefinitionError(f'x0 has length {x0.size}, problem {pr.name!r} '
                                         f'has nx = {pr.nx}')
        if not np.all(np.isfinite(x0)):
            raise ProblemDefinitionError(f'x0 contains NaN/Inf: {x0}')
        if not (np.isfinite(t0) and np.isfinite(horizon_s) and horizon_s > 0):
            raise ProblemDefinitionError(f'bad time window t0={t0}, horizon_s={horizon_s}')
        return x0

    def _initial_policy(self, x0: np.ndarray, t0: float, tf: float,
                        init_policy: Policy | None) -> Policy:
        """``init_policy`` shifted to [t0, tf], or the zero policy."""
        pr = self.problem
        if init_policy is None:
            return Policy.zero(t0, tf, x0, pr.nu)
        if (init_policy.nx, init_policy.nu) != (pr.nx, pr.nu):
            raise ProblemDefinitionError(
                f'init_policy has (nx, nu) = ({init_policy.nx}, {init_policy.nu}), '
                f'problem has ({pr.nx}, {pr.nu})')
        return init_policy.shifted(t0, tf)

    def _initial_multipliers(self, pol: Policy) -> Multipliers | None:
        """The g2 multipliers of the initial policy ``pol`` (path on its nodes): its own if
        it has them (a warm start shifts them with the plan), else zero; None without
        multipliers (no g2, or g2_method penalty)."""
        n2 = self.problem.n2
        if n2 == 0 or self.settings.g2_method != 'multipliers':
            return None
        if pol.multipliers is not None and pol.multipliers.terminal.shape == (n2,):
            return pol.multipliers
        return Multipliers(np.zeros((len(pol.times), n2)), np.zeros(n2))

    # ------------------------------------------------------------------ one iteration
    def _iteration(self, run: _Run, it: int) -> _End | None:
        """Iteration ``it`` around ``run.cur``: LQ step, convergence test, line search (and
        its regularised retries); ``run`` moves to the accepted candidate. An _End if the
        solve ends here."""
        it0 = time.perf_counter()
        before = (run.cur, run.lam, run.update_lam)
        try:
            model, step = self._model_and_step(run)
        except RankDeficiencyError as exc:
            run.lq_steps += 1
            return _End(Status.RANK_DEFICIENT, str(exc))
        except NumericalError as exc:
            return _End(Status.NUMERICAL_ERROR, f'iteration {it}: {exc}')
        run.lq_steps += 1
        if self._converged(run.cur, step):
            # The LQ model predicts no further decrease: converged at the current nominal;
            # keep the feedback gains of this last LQ step.
            run.policy = self._policy_at(run, step)
            return _End(Status.CONVERGED, 'predicted cost decrease below cost_tol')
        try:
            found = self._search(run, model, step)
            if found is None and before[2]:
                # no step descends the model of the updated multipliers: withdraw the update
                run.cur, run.lam, run.update_lam = before[0], before[1], False
                model, step = self._model_and_step(run)
                found = self._search(run, model, step)
        except NumericalError as exc:
            return _End(Status.NUMERICAL_ERROR, f'iteration {it}: {exc}')
        if found is None:
            run.policy = self._policy_at(run, step)
            return _End(Status.LINE_SEARCH_FAILED, self._no_step_reason(run.cur, step, it))
        self._accept(run, it, found, it0)
        return None

    def _model_and_step(self, run: _Run) -> tuple[LqModel, LqStep]:
        """The LQ model around ``run.cur`` (updating the multipliers if due) and its step;
        after an update the current point is re-evaluated under the new multipliers."""
        model = self._lq_model(run)
        step = self._lq_step(model)
        if run.lam is not None and run.update_lam:
            run.cur = self._reevaluated(run, step)
        return model, step

    def _reevaluated(self, run: _Run, step: LqStep) -> Iterate:
        """The current nominal's values under the updated multipliers: the closed loop of
        ``step``'s alpha = alpha_e = 0 policy (the one a solve ending here returns), rolled
        out like the line-search candidates, so that the filter compares merits integrated
        alike (the nominal itself stays the LQ grid)."""
        traj = self._rollout(run.cur.traj.t, step.feedforward(run.cur.traj, 0.0, 0.0), step.L,
                             run.p, run.t0, run.x0, run.tf, multipliers=run.lam)
        ev = self._evaluate(traj, run.p, run.lam)
        return replace(ev, traj=run.cur.traj)

    def _search(self, run: _Run, model: LqModel, step: LqStep) -> LineSearchResult | None:
        """The line search along ``step``; if no step size is acceptable, along the steps of
        the regularised models R + mu I (mu: SlqSettings.retry_input_shifts), which have
        smaller gains and a shorter step (as DDP raises its regularisation on failure)."""
        found = self._line_search(run, step)
        for shift in self.settings.retry_input_shifts() if found is None else ():
            try:
                shifted = self._lq_step(model, shift)
            except RankDeficiencyError:
                break
            found = self._line_search(run, shifted)
            if found is not None:
                break
        return found

    def _accept(self, run: _Run, it: int, found: LineSearchResult, it0: float) -> None:
        """Move ``run`` to the accepted candidate; carry the multipliers over to it, or (the
        penalty method) raise the penalty while ISE(g2) is above ise_tol. Convergence is
        decided by the next LQ step's predicted decrease: a step that changes J by little can
        be far from a stationary point (docs/algorithm.md)."""
        s, new, grid = self.settings, found.accepted, run.cur.traj.t
        run.policy = self._policy(run.cur.traj, found.u_ff, found.step.L, new.traj, run.lam)
        run.stats.append(IterationStats(
            it, new.cost, new.merit(run.rho, s.merit_g1_weight), new.ise1, new.ise2, new.viol,
            found.alpha, found.alpha_e, run.rho, len(grid), found.step.riccati_steps,
            time.perf_counter() - it0, found.step.input_shift,
            0.0 if run.lam is None else float(np.max(np.abs(run.lam.path)))))
        if run.lam is not None:
            self._carry_multipliers(run, found)
        elif new.ise2 > s.ise_tol and run.rho < s.penalty_max:
            run.rho = min(run.rho * s.penalty_growth, s.penalty_max)
            run.filt.clear()
        run.cur = new

    def _carry_multipliers(self, run: _Run, found: LineSearchResult) -> None:
        """The multipliers resampled onto the accepted candidate's nodes; the next LQ model
        updates them if the step was a full one whose model predicted at most
        multiplier_update_tol max(1, |J|) decrease: then the candidate approximates the
        minimiser of the augmented Lagrangian that the update assumes."""
        cur, new = run.cur, found.accepted
        run.lam = Multipliers(_interp_rows(new.traj.t, cur.traj.t, run.lam.path),
                              run.lam.terminal)
        run.update_lam = (found.alpha == 1.0 and found.alpha_e == 1.0
                          and found.step.predicted_decrease
                          <= self.settings.multiplier_update_tol * max(1.0, abs(cur.cost)))

    def _no_step_reason(self, cur: Iterate, step: LqStep, it: int) -> str:
        if not self._feasible(cur):
            return (f'iteration {it}: no step size was acceptable (ISE1 = {cur.ise1:.3g}, '
                    f'ISE2 = {cur.ise2:.3g})')
        pred = step.predicted_decrease
        return (f'iteration {it}: no acceptable step although the LQ model predicts a '
                f'decrease of {pred:.3g} ({pred / max(1.0, abs(cur.cost)):.2g} relative): '
                'the model does not describe the problem here')

    # ------------------------------------------------------------------ the final policy
    def _at_iteration_limit(self, run: _Run) -> _End:
        """The end of a solve that used all its iterations. After an accepted step, one more
        LQ step around the final nominal gives the returned policy, alpha = alpha_e = 0:
        the policy that produced that nominal was designed around the previous one, and its
        u_ff + K x meets g1 = 0 only up to second-order terms in the last step (~1e-4 on
        IF2-A). Converged after all if that step predicts no decrease."""
        limit = _End(Status.MAX_ITERATIONS,
                     f'no convergence in {self.settings.max_iterations} iterations')
        if not run.stats:
            return limit
        run.lq_steps += 1
        try:
            step = self._lq_step(self._lq_model(run))
        except (NumericalError, RankDeficiencyError):
            return limit
        run.policy = self._policy_at(run, step)
        if self._converged(run.cur, step):
            return _End(Status.CONVERGED,
                        'predicted cost decrease below cost_tol after the last iteration')
        return limit

    def _policy(self, grid: Trajectory, u_ff: np.ndarray, K: np.ndarray,
                nominal: Trajectory, lam: Multipliers | None) -> Policy:
        """Policy on the nodes of ``grid`` (the LQ grid) with the states of ``nominal``
        interpolated there, u_nom = u_ff + K x_nom and the g2 multipliers ``lam`` (on the
        nodes of ``grid``, or None)."""
        x_nom = _interp_rows(grid.t, nominal.t, nominal.x)
        u_nom = u_ff + np.einsum('kij,kj->ki', K, x_nom)
        return Policy(grid.t, x_nom, u_nom, u_ff, K, lam)

    def _policy_at(self, run: _Run, step: LqStep) -> Policy:
        """The alpha = alpha_e = 0 policy of ``step`` around the current nominal: u_ff =
        u_bar - L x_bar on its nodes, so u_ff + L x_bar = u_bar there."""
        cur = run.cur
        return self._policy(cur.traj, step.feedforward(cur.traj, 0.0, 0.0), step.L, cur.traj,
                            run.lam)

    # ------------------------------------------------------------------ passes
    def _rollout(self, pol_t, uff, K, p, t0, x0, tf, max_nodes=None,
                 max_interval_nodes=0, multipliers=None) -> Trajectory:
        """Closed-loop rollout of the policy (pol_t, uff, K) with the forward-pass settings
        (and int lambda' g2 dt for the multipliers' path on pol_t, if given)."""
        s = self.settings
        return self.compiled.rollout(pol_t, uff, K, p, t0, x0, tf, s.rtol_forward,
                                     s.atol_forward, s.max_step_s, s.min_step_s,
                                     s.project_rollout, max_nodes, max_interval_nodes,
                                     None if multipliers is None else multipliers.path,
                                     s.multiplier_penalty)

    def _evaluate(self, traj: Trajectory, p, lam: Multipliers | None = None) -> Iterate:
        """``traj`` with its cost J = running + terminal (and with multipliers its term
        int lambda' g2 dt + lambda_f' g2_f + rho_f/2 |g2_f|^2, g2_f = g2 at the final time);
        NumericalError if J is NaN/Inf."""
        phi, _, _ = self.compiled.terminal(traj.x[-1], p)
        cost = traj.running_cost + phi
        if not np.isfinite(cost):
            raise NumericalError('NaN/Inf in the cost of the forward pass')
        term = None
        if lam is not None:
            g2f = np.asarray(self.problem.g2(traj.x[-1], traj.t[-1], p), float).ravel()
            term = traj.multiplier_term + float(lam.terminal @ g2f) + \
                0.5 * self.settings.multiplier_terminal_penalty * float(g2f @ g2f)
        return Iterate(traj, cost, traj.ise_g1, traj.ise_g2, traj.max_violation, term)

    def _lq_model(self, run: _Run) -> LqModel:
        """The LQ model around ``run.cur``. With multipliers it first updates them by the
        first-order rule of the augmented Lagrangian, lambda <- lambda + rho g2(x_bar, t) at
        the nodes and lambda_f <- lambda_f + rho_f g2(x_bar(tf), tf) (docs/algorithm.md);
        the filter is reset (a new merit)."""
        cur, s = run.cur, self.settings
        if run.lam is None:
            return lq_model(self.compiled, cur.traj, run.p, run.rho, s.rank_tol)
        lq = self.compiled.lq(cur.traj, run.p)
        rho_f = s.multiplier_terminal_penalty
        if run.update_lam:
            h = block(lq, self.compiled.lq_blocks, 'h')
            run.lam = Multipliers(run.lam.path + run.rho * h, run.lam.terminal + rho_f * h[-1])
            run.filt.clear()
        return lq_model(self.compiled, cur.traj, run.p, run.rho, s.rank_tol, lq, run.lam,
                        rho_f)

    def _lq_step(self, model: LqModel, input_shift: float = 0.0) -> LqStep:
        return lq_step(self.compiled, model, self.settings, input_shift)

    def _line_search(self, run: _Run, step: LqStep) -> LineSearchResult | None:
        """:func:`line_search.line_search` of ``run.cur`` along ``step``, each candidate
        rolled out on the current nodes with the candidate node caps."""
        s, grid = self.settings, run.cur.traj.t

        def rollout(u_ff: np.ndarray, K: np.ndarray, max_nodes: int) -> Iterate:
            traj = self._rollout(grid, u_ff, K, run.p, run.t0, run.x0, run.tf, max_nodes,
                                 s.candidate_interval_nodes, run.lam)
            return self._evaluate(traj, run.p, run.lam)

        return line_search(run.cur, step, rollout, s, run.rho, run.filt)

    def _converged(self, cur: Iterate, step: LqStep) -> bool:
        """Feasible, and the LQ model predicts at most cost_tol max(1, |J|) decrease."""
        s = self.settings
        return (step.predicted_decrease <= s.cost_tol * max(1.0, abs(cur.cost))
                and self._feasible(cur))

    def _feasible(self, ev: Iterate) -> bool:
        return ev.ise1 <= self.settings.ise_tol and ev.ise2 <= self.settings.ise_tol
