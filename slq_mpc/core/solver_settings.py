"""Settings of the Constrained SLQ solver (config/solver.yaml, one section per use).

Every parameter is a documented :func:`slq_mpc.settings.setting` field: its default,
description, unit and allowed range are the one source of the YAML sections, the generated
parameter tables and the checks of user input (docs/algorithm.md explains their roles).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Iterator, Mapping

from slq_mpc.config import config_path, load_yaml
from slq_mpc.core.compiled import BACKWARD_METHODS
from slq_mpc.errors import ConfigError
from slq_mpc.settings import from_flat, setting, validate

_BIG = 1e12   # upper bound of the open-ended weights and tolerances
#: treatments of the state-only constraints g2 (docs/algorithm.md)
G2_METHODS = ('multipliers', 'penalty')


@dataclass(frozen=True)
class SlqSettings:
    """Solver settings; times in s. Build from YAML with :meth:`from_config`."""

    max_iterations: int = setting(20, 'iteration limit (accepted line-search steps)',
                                  'iterations', 0, 100000)
    cost_tol: float = setting(1e-4, 'converged if the LQ-predicted decrease is <= '
                              'cost_tol * max(1, |J|) and both ISEs are <= ise_tol', '',
                              0.0, 1.0, lo_open=True)
    ise_tol: float = setting(1e-6, 'feasibility bound on ISE(g1) and ISE(g2)', 'g^2 s',
                             0.0, _BIG, lo_open=True)
    rtol_forward: float = setting(1e-6, 'forward pass relative error bound', '', 0.0, 1.0,
                                  lo_open=True)
    atol_forward: float = setting(1e-6, 'forward pass absolute error bound', 'state units',
                                  0.0, _BIG, lo_open=True)
    rtol_backward: float = setting(1e-6, 'Riccati sweep relative error bound', '', 0.0, 1.0,
                                   lo_open=True)
    atol_backward: float = setting(1e-6, 'Riccati sweep absolute error bound',
                                   'Riccati units', 0.0, _BIG, lo_open=True)
    backward_method: str = setting('dp5', 'Riccati integrator: dp5 (Dormand-Prince 5(4)) or '
                                   'bs3 (Bogacki-Shampine 3(2), cheaper)',
                                   choices=tuple(BACKWARD_METHODS))
    max_step_s: float = setting(0.1, 'largest integrator step (bound on the node spacing)', 's',
                                0.0, 1e6, lo_open=True)
    min_step_s: float = setting(1e-7, 'smallest forward step', 's', 0.0, 1e6, lo_open=True)
    max_nodes: int = setting(20000, 'node buffer size of a rollout', 'nodes', 2, 10000000)
    candidate_node_growth: float = setting(8.0, 'a line-search candidate needing more than '
                                           'this many times the current nodes (and > 500) is '
                                           'rejected unfinished', '', 1.0, _BIG)
    candidate_interval_nodes: int = setting(64, 'a candidate with more nodes than this in one '
                                            'interval of the current grid is rejected '
                                            'unfinished (0: no such cap)', 'nodes', 0, 10000000)
    alpha_min: float = setting(1.0 / 64, 'smallest line-search step', '', 0.0, 1.0,
                               lo_open=True)
    alpha_contraction: float = setting(0.5, 'backtracking factor of the line search', '',
                                       0.0, 0.999, lo_open=True)
    g2_method: str = setting('multipliers', 'state-only constraints g2: multipliers '
                             '(augmented Lagrangian with a fixed rho = multiplier_penalty, '
                             'lambda <- lambda + rho g2 after nearly converged full steps) or '
                             'penalty (rho grown from penalty_initial up to penalty_max, no '
                             'multipliers)',
                             choices=G2_METHODS)
    multiplier_penalty: float = setting(30.0, 'g2_method multipliers: rho of the augmented '
                                        'Lagrangian (fixed)', 'cost / (g^2 s)', 0.0, _BIG,
                                        lo_open=True)
    multiplier_terminal_penalty: float = setting(10.0, 'g2_method multipliers: rho_f of the '
                                                 'terminal term lambda_f g2 + rho_f/2 |g2|^2 '
                                                 'at the final time', 'cost / g^2', 0.0, _BIG)
    multiplier_update_tol: float = setting(0.1, 'g2_method multipliers: they are updated '
                                           'after a full step (alpha = alpha_e = 1) whose LQ '
                                           'model predicted a decrease of at most this times '
                                           'max(1, |J|)', '', 0.0, _BIG, lo_open=True)
    penalty_initial: float = setting(100.0, 'g2_method penalty: rho_0 of the state-only '
                                     'constraint penalty', 'cost / (g^2 s)', 0.0, _BIG)
    penalty_growth: float = setting(10.0, 'g2_method penalty: rho <- min(growth rho, '
                                    'penalty_max) after an iteration with ISE(g2) > ise_tol',
                                    '', 1.0, _BIG)
    penalty_max: float = setting(1e5, 'g2_method penalty: largest rho', 'cost / (g^2 s)', 0.0,
                                 _BIG)
    merit_g1_weight: float = setting(10.0, 'mu of the merit J + rho/2 ISE(g2) + mu/2 ISE(g1)',
                                     'cost / (g^2 s)', 0.0, _BIG)
    filter_gamma: float = setting(1e-4, 'filter margin: a step must cut the violation by this '
                                  'fraction or the merit by gamma * violation', '', 0.0, 0.5)
    rank_tol: float = setting(1e-10, 'relative pivot tolerance of D R^-1 D^T', '', 0.0, 1.0,
                              lo_open=True)
    project_rollout: bool = setting(False, 'the forward pass projects u onto g1 = 0 at every '
                                    'evaluation (second-order correction)')
    retry_input_shift: float = setting(1.0, 'no acceptable step: retry with R + mu I from '
                                       'this mu (0: no retry)', 'cost Hessian units',
                                       0.0, _BIG)
    retry_input_shift_growth: float = setting(10.0, 'factor between the retry shifts', '',
                                              1.0, _BIG, lo_open=True)
    retry_input_shift_max: float = setting(100.0, 'largest retry shift', 'cost Hessian units',
                                           0.0, _BIG)

    def __post_init__(self):
        validate(self)
        if self.min_step_s > self.max_step_s:
            raise ConfigError(f'min_step_s={self.min_step_s} s is above '
                              f'max_step_s={self.max_step_s} s')

    @staticmethod
    def from_dict(d: Mapping[str, Any], where: str = '') -> 'SlqSettings':
        """From a mapping of setting names; unknown names and bad values raise ConfigError
        naming the setting (and ``where``, e.g. the file and section)."""
        return from_flat(SlqSettings, d, where=where)

    @staticmethod
    def from_config(name: str = 'solver', section: str | None = None) -> 'SlqSettings':
        """From ``config/<name>.yaml`` (one named ``section`` of it, or the whole file).

        FileNotFoundError if there is no such file; ConfigError for a missing section,
        unknown names or bad values."""
        data = load_yaml(name)
        where = str(config_path(name))
        if section is not None:
            if not isinstance(data.get(section), Mapping):
                raise ConfigError(f'{where} has no section {section!r} '
                                  f'(sections: {", ".join(map(str, data))})')
            data, where = data[section], f'{where}, section {section!r}'
        return SlqSettings.from_dict(data, where)

    def replace(self, **kw) -> 'SlqSettings':
        """A copy with the settings ``kw`` changed (checked like :meth:`from_dict`)."""
        return from_flat(SlqSettings, kw, base=self)

    def retry_input_shifts(self) -> Iterator[float]:
        """The shifts mu of R + mu I tried after a failed line search: retry_input_shift,
        x growth, ... while positive and <= retry_input_shift_max."""
        mu = self.retry_input_shift
        while 0 < mu <= self.retry_input_shift_max:
            yield mu
            mu *= self.retry_input_shift_growth
