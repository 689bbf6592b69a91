"""What a solve returns: its status, per-iteration statistics and the policy."""
from __future__ import annotations

import enum
from dataclasses import dataclass, field

from slq_mpc.core.policy import Policy


class Status(enum.Enum):
    """How a solve ended."""

    CONVERGED = 'converged'
    MAX_ITERATIONS = 'max_iterations'          # best policy returned, not converged
    LINE_SEARCH_FAILED = 'line_search_failed'  # no step was acceptable to the filter
    RANK_DEFICIENT = 'rank_deficient'          # D(t) lost full row rank
    NUMERICAL_ERROR = 'numerical_error'        # NaN/Inf in a pass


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
    wall_s: float          #: wall time of this iteration [s]
    input_shift: float = 0.0  #: mu of R + mu I of a retried step (0: none was needed)
    multiplier_max: float = 0.0  #: max |lambda| of the g2 multipliers used (0: none)


@dataclass(frozen=True)
class SolveResult:
    """A solve's policy, how it ended, and per-iteration statistics."""

    policy: Policy
    status: Status
    reason: str
    iterations: list = field(default_factory=list)   #: IterationStats of accepted steps
    cost: float = float('nan')
    ise_g1: float = float('nan')
    ise_g2: float = float('nan')
    wall_time_s: float = 0.0
    #: LQ approximations + Riccati sweeps done, including the one that found convergence
    #: or gave the final policy (``iterations`` holds only the accepted steps); a converged
    #: warm start has >= 1
    lq_iterations: int = 0

    @property
    def converged(self) -> bool:
        return self.status is Status.CONVERGED

    @property
    def n_iterations(self) -> int:
        return len(self.iterations)
