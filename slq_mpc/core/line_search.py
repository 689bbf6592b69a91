"""Filter line search over (alpha, alpha_e) along an LQ step (docs/algorithm.md).

Each candidate is a full closed-loop rollout under u_ff(alpha, alpha_e) + L x; it is judged
by its merit J + rho/2 ISE(g2) + mu/2 ISE(g1) (with g2 multipliers: J + int lambda' g2 +
rho/2 |g2|^2 dt + (terminal term) + mu/2 ISE(g1)) and its violation
ISE(g1) + ISE(g2) against a Fletcher-Leyffer filter of earlier iterates.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from slq_mpc.core.compiled import Trajectory
from slq_mpc.core.errors import NumericalError
from slq_mpc.core.lq_step import LqStep
from slq_mpc.core.solver_settings import SlqSettings


@dataclass(frozen=True)
class Iterate:
    """A rollout with its cost J (running + terminal), ISE(g1), ISE(g2), largest
    soft-limit violation ``viol`` and, with g2 multipliers, the augmented-Lagrangian term
    ``g2_term`` = int lambda' g2 + rho/2 |g2|^2 dt + lambda_f' g2_f + rho_f/2 |g2_f|^2
    (None: the penalty form rho/2 ISE(g2))."""

    traj: Trajectory
    cost: float
    ise1: float
    ise2: float
    viol: float
    g2_term: float | None = None

    def merit(self, rho: float, mu: float) -> float:
        """J + rho/2 ISE(g2) + mu/2 ISE(g1), or J + g2_term + mu/2 ISE(g1) (the augmented
        Lagrangian of g2 with the multipliers of the rollout)."""
        if self.g2_term is None:
            return self.cost + 0.5 * rho * self.ise2 + 0.5 * mu * self.ise1
        return self.cost + self.g2_term + 0.5 * mu * self.ise1

    @property
    def violation(self) -> float:
        return self.ise1 + self.ise2


@dataclass(frozen=True)
class FilterEntry:
    """An accepted point of the filter: its merit and violation."""

    merit: float
    violation: float


@dataclass(frozen=True)
class LineSearchResult:
    """The accepted candidate of a line search along ``step``, its step sizes and the
    feedforward u_ff (N, nu) on the nodes of the step's nominal that produced it."""

    step: LqStep
    accepted: Iterate
    alpha: float
    alpha_e: float
    u_ff: np.ndarray


#: rolls out u_ff (N, nu) + K (N, nu, nx) x on the nominal's nodes with at most the given
#: number of nodes, as an Iterate; NumericalError for a candidate that fails
Rollout = Callable[[np.ndarray, np.ndarray, int], Iterate]


def line_search(cur: Iterate, step: LqStep, rollout: Rollout, settings: SlqSettings,
                rho: float, filt: list[FilterEntry]) -> LineSearchResult | None:
    """Backtracking on alpha with alpha_e = 1, then on both, with a filter acceptance test.

    A candidate (merit m, violation v) is acceptable if against every filter entry
    (m_i, v_i), including the current point, v <= (1 - gamma) v_i or
    m <= m_i - gamma v_i - 1e-12 |m_i|: it must improve feasibility or the merit
    (Fletcher-Leyffer filter); a violation already below 1e-3 ise_tol cannot be improved
    (a projected forward pass leaves only round-off there). The first acceptable step wins
    and the current point joins the filter ``filt`` (which the solver clears when rho or
    the multipliers change); None if no step size is acceptable.
    """
    s = settings
    mu, gam = s.merit_g1_weight, s.filter_gamma
    here = FilterEntry(cur.merit(rho, mu), cur.violation)
    entries = filt + [here]
    v_floor = 1e-3 * s.ise_tol   # below this, feasibility is not improved (round-off)
    cap = max(500, int(s.candidate_node_growth * len(cur.traj.t)))

    def acceptable(c: Iterate) -> bool:
        m, v = c.merit(rho, mu), c.violation
        return np.isfinite(m) and all(
            (e.violation > v_floor and v <= (1 - gam) * e.violation)
            or m <= e.merit - gam * e.violation - 1e-12 * max(1.0, abs(e.merit))
            for e in entries)

    for joint in (False, True):
        alpha = 1.0
        while alpha >= s.alpha_min - 1e-15:
            alpha_e = alpha if joint else 1.0
            u_ff = step.feedforward(cur.traj, alpha, alpha_e)
            try:
                cand = rollout(u_ff, step.L, cap)
            except NumericalError:
                cand = None
            if cand is not None and acceptable(cand):
                filt.append(here)
                return LineSearchResult(step, cand, alpha, alpha_e, u_ff)
            alpha *= s.alpha_contraction
    return None
