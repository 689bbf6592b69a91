"""The LQ step around a nominal: approximation, constraint projection, Riccati sweep, gains.

The LQ model (eqs. 3-4) is built once per nominal and penalty; its step is the solution of
the projected LQ subproblem (docs/algorithm.md, "The LQ step from its KKT conditions"),
optionally with the input Hessian regularised, R + mu I (the retries of a failed line
search).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from slq_mpc.core.codegen import block, set_block
from slq_mpc.core.compiled import E_RANK, E_RNOTPD, CompiledProblem, Trajectory
from slq_mpc.core.errors import NumericalError, RankDeficiencyError
from slq_mpc.core.policy import Multipliers
from slq_mpc.core.solver_settings import SlqSettings


@dataclass(frozen=True)
class LqModel:
    """The LQ approximation around ``nominal`` (N nodes) with g2 penalty ``rho`` (and the
    multiplier term lambda' g2 in its state gradient, q + F' lambda): the blocks ``lq``
    (N, lq_size), their projection ``coef`` (N, coef_size) and the terminal cost's
    gradient ``phi_x`` (nx,) and Hessian ``phi_xx`` (nx, nx) at the final state."""

    nominal: Trajectory
    rho: float
    lq: np.ndarray
    coef: np.ndarray
    phi_x: np.ndarray
    phi_xx: np.ndarray


@dataclass(frozen=True)
class LqStep:
    """The controller update of one LQ step on the model's nodes: feedback ``L``
    (N, nu, nx), optimality step ``l_ff`` (N, nu) and constraint step ``l_e`` (N, nu);
    ``riccati_steps`` of its sweep; ``predicted_decrease`` of the cost for alpha = 1 by the
    LQ model, 1/2 int l' R l dt; ``input_shift`` mu of R + mu I (0: the plain model)."""

    L: np.ndarray
    l_ff: np.ndarray
    l_e: np.ndarray
    riccati_steps: int
    predicted_decrease: float
    input_shift: float = 0.0

    def feedforward(self, nominal: Trajectory, alpha: float, alpha_e: float) -> np.ndarray:
        """(N, nu) u_ff = u_bar + alpha l + alpha_e l_e - L x_bar (with K = L)."""
        return (nominal.u + alpha * self.l_ff + alpha_e * self.l_e
                - np.einsum('kij,kj->ki', self.L, nominal.x))


def lq_model(compiled: CompiledProblem, nominal: Trajectory, p: np.ndarray, rho: float,
             rank_tol: float, lq: np.ndarray | None = None,
             multipliers: Multipliers | None = None,
             terminal_penalty: float = 0.0) -> LqModel:
    """The LQ model around ``nominal`` from its blocks ``lq`` (computed if None).

    With g2 ``multipliers`` (path (N, n2) on the nominal's nodes, terminal lambda_f) and the
    terminal penalty rho_f: q + F' lambda, and at tf the term lambda_f' g2 + rho_f/2 |g2|^2,
    Phi_x + F_f' (lambda_f + rho_f g2_f), Phi_xx + rho_f F_f' F_f (Gauss-Newton: without the
    curvature of lambda' g2). RankDeficiencyError if D lost row rank or R is not positive
    definite, NumericalError on NaN/Inf."""
    lq = compiled.lq(nominal, p) if lq is None else lq
    _, phi_x, phi_xx = compiled.terminal(nominal.x[-1], p)
    if multipliers is not None:
        lq = lq.copy()
        F, h = block(lq, compiled.lq_blocks, 'F'), block(lq, compiled.lq_blocks, 'h')
        q = block(lq, compiled.lq_blocks, 'q')
        set_block(lq, compiled.lq_blocks, 'q', q + np.einsum('kai,ka->ki', F, multipliers.path))
        lam_f = multipliers.terminal
        phi_x = phi_x + F[-1].T @ (lam_f + terminal_penalty * h[-1])
        phi_xx = phi_xx + terminal_penalty * F[-1].T @ F[-1]
    coef = _projected(compiled, lq, nominal, rho, rank_tol)
    return LqModel(nominal, rho, lq, coef, phi_x, phi_xx)


def lq_step(compiled: CompiledProblem, model: LqModel, settings: SlqSettings,
            input_shift: float = 0.0) -> LqStep:
    """The step of ``model``, with R + ``input_shift`` I if that is > 0 (the projection is
    then redone; RankDeficiencyError as :func:`lq_model`). NumericalError if the backward
    sweep meets NaN/Inf."""
    s, traj, lq, coef = settings, model.nominal, model.lq, model.coef
    if input_shift > 0:
        lq = lq.copy()
        R = block(lq, compiled.lq_blocks, 'R')
        set_block(lq, compiled.lq_blocks, 'R', R + input_shift * np.eye(compiled.prob.nu))
        coef = _projected(compiled, lq, traj, model.rho, s.rank_tol)
    sweep = compiled.riccati(traj.t, coef, model.phi_xx, model.phi_x, s.rtol_backward,
                             s.atol_backward, s.max_step_s, s.backward_method)
    if not sweep.ok:
        raise NumericalError(f'NaN/Inf in the backward (Riccati) pass at node {sweep.node} '
                             f'(t = {traj.t[sweep.node]:.4f} s)')
    R = block(lq, compiled.lq_blocks, 'R')
    lRl = np.einsum('ki,kij,kj->k', sweep.l_ff, R, sweep.l_ff)
    predicted = 0.5 * float(np.sum(0.5 * (lRl[1:] + lRl[:-1]) * np.diff(traj.t)))
    return LqStep(sweep.L, sweep.l_ff, sweep.l_e, sweep.steps, predicted, input_shift)


def _projected(compiled: CompiledProblem, lq: np.ndarray, traj: Trajectory, rho: float,
               rank_tol: float) -> np.ndarray:
    """Riccati coefficients of ``lq``; RankDeficiencyError / NumericalError naming the node."""
    proj = compiled.project(lq, rho, rank_tol)
    if proj.code in (E_RANK, E_RNOTPD):
        raise RankDeficiencyError(_rank_reason(compiled, lq, traj, proj.node, proj.code))
    if not proj.ok:
        raise NumericalError(f'NaN/Inf in the constraint projection at node {proj.node} '
                             f'(t = {traj.t[proj.node]:.4f} s)')
    return proj.coef


def _rank_reason(compiled: CompiledProblem, lq: np.ndarray, traj: Trajectory, k: int,
                 code: int) -> str:
    if code == E_RNOTPD:
        return (f'R(t) = d2L/du2 is not positive definite at node {k} '
                f'(t = {traj.t[k]:.4f} s); the running cost must penalise every input')
    D = block(lq, compiled.lq_blocks, 'D')[k]
    sv = np.linalg.svd(D, compute_uv=False)
    return (f'D(t) = dg1/du lost full row rank at node {k} (t = {traj.t[k]:.4f} s, '
            f'x = {np.array2string(traj.x[k], precision=3)}): singular values '
            f'{np.array2string(sv, precision=3)}; the state-input constraints are dependent '
            'there (e.g. a kinematic singularity of the constrained point)')
