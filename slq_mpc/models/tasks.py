"""The benchmark tasks, ROS-free: Table I (IF2-A, IF2-B, IF1-inf) and the IF1 hold
repositioning (IF1-hold) of ``bench peers``, ``bench scaling`` and ``bench replan``.

Each :class:`Task` carries its problem (from the robot factories), a start state, the horizon,
the parameter vector, its solver settings section and, for Table I, the paper's row.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from slq_mpc.core.problem import OcpProblem
from slq_mpc.errors import ConfigError
from slq_mpc.models import if1, if2
from slq_mpc.models.robot import MobileManipulator


@dataclass(frozen=True)
class PaperRow:
    """A row of Table I: iterations, constraint ISE bound, single-core CPU time [s]."""

    iterations: int
    ise_bound: float
    cpu_time_s: float


@dataclass(frozen=True)
class Task:
    """One benchmark task.

    problem: the OcpProblem;  x0: (nx,) start state;  horizon_s: [s];  p: (np,) parameters;
    ise_bound: constraint ISE the solution should stay below;  paper: the published row
    (both None outside Table I);  robot: 'if1', 'if2' or '' (another problem);
    settings_section: section of config/solver.yaml;  n_intervals: the peer solvers' uniform
    interval count (None: slq_mpc's node count);  extra_sections: further solver settings
    sections that ``bench peers`` reports as extra rows.
    """

    name: str
    problem: OcpProblem
    x0: np.ndarray
    horizon_s: float
    p: np.ndarray
    ise_bound: float | None = None
    paper: PaperRow | None = None
    robot: str = ''
    settings_section: str = ''   #: '' -> table1_<robot> ('default' without a robot)
    n_intervals: int | None = None
    extra_sections: tuple[str, ...] = ()

    @property
    def solver_section(self) -> str:
        """The section of config/solver.yaml the task is solved with."""
        if self.settings_section:
            return self.settings_section
        return f'table1_{self.robot}' if self.robot else 'default'


# Start arm pose of IF1-inf [P]: upper arm 0.5 rad forward, wrist bent -0.5 rad (away from
# the q5 = 0 singularity); the flange is 2.03 m in front of axis 1, 1.0 m above the arm base.
IF1_INF_Q0 = np.array([0.0, 0.5, 0.0, 0.0, -0.5, 0.0])
# Figure-eight (a_x, a_y, T) [m, m, s]: x spans +-0.8 m, so the far point lies 2.83 m in
# front of axis 1 while the flange reaches at most ~2.63 m at that height: the base must move.
IF1_INF_FIG8 = (0.8, 1.2, 5.0)


def if1_inf_task(params: if1.If1Params | None = None, ee_form: str = 'velocity') -> Task:
    """IF1-inf: the end effector follows one loop of a figure-eight in 5 s (Fig. 3c, 4).

    ee_form 'velocity' (default; eq. 11 first form, g1 = v_ee - v_ref with the k_ee
    position feedback): the constraint is met by the projection, no penalty; the ISE of g1
    has a floor from interpolating u between nodes (3.6e-4 at 0.1-s node spacing, falling
    as spacing^4: 2.4e-6 at 0.025 s, the spacing of solver section ``table1_if1_inf``).
    ee_form 'position' (g2 = r_ee - r_ref(t) by multipliers, solver section ``table1_if1``)
    reaches ISE(g2) ~9e-7 on ~130 nodes in 7 iterations.
    """
    params = params or if1.If1Params.from_config()
    x0 = np.r_[0.0, 0.0, 0.0, IF1_INF_Q0]
    r0 = if1.ee_position(params, x0)
    p = if1.if1_parameters(x0, r0, k_ee=params.k_ee, fig8=IF1_INF_FIG8, t0=0.0,
                           docking=(0.0, 0.01))   # the paper's cost
    prob = if1.if1_problem(params, ee_mode='track', ee_form=ee_form, name='IF1-inf')
    section = 'table1_if1_inf' if ee_form == 'velocity' else 'table1_if1'
    return Task('IF1-inf', prob, x0, 5.0, p, 1e-4, PaperRow(8, 1e-4, 0.091), 'if1', section)


def if2_tasks(params: if2.If2Params | None = None) -> list[Task]:
    """IF2-A (move 1 m in x and 1 m in y) and IF2-B (translate 1 m in x, rotate the trunk 180
    deg); 12 s each. Goal: the full start body pose moved (wheel spin angles not penalised)."""
    params = params or if2.If2Params.from_config()
    prob = if2.if2_problem(params)
    x0 = if2.start_state(params)
    xa = x0.copy()
    xa[3:5] += [1.0, 1.0]
    xb = x0.copy()
    xb[3] += 1.0
    xb[2] = np.pi
    return [Task('IF2-A', prob, x0, 12.0, if2.if2_parameters(xa), 1e-4,
                 PaperRow(15, 1e-4, 3.35), 'if2'),
            Task('IF2-B', prob, x0, 12.0, if2.if2_parameters(xb), 1e-3,
                 PaperRow(17, 1e-3, 3.92), 'if2')]


def table1_tasks() -> list[Task]:
    """The three Table-I tasks in paper order: IF2-A, IF2-B, IF1-inf."""
    return if2_tasks() + [if1_inf_task()]


#: IF1-hold start state [m, m, rad, rad x 6]: base at the origin, upper arm 0.5 rad forward,
#: wrist bent -0.5 rad.
IF1_HOLD_X0 = np.array([0.0, 0.0, 0.0, 0.0, 0.5, 0.0, 0.0, -0.5, 0.0])
#: IF1-hold base goal (x, y) [m]; the goal heading is the start heading.
IF1_HOLD_GOAL_XY = (2.0, 0.5)
#: node spacing of the peers' uniform grid on IF1-hold, at every horizon [s]
IF1_HOLD_SPACING_S = 0.1
#: horizons [s] of ``bench scaling`` and of the scaling part of ``bench peers``
SCALING_HORIZONS_S = (5.0, 10.0, 15.0, 30.0, 60.0)


def if1_hold_task(horizon_s: float = 15.0, params: if1.If1Params | None = None,
                  ee_form: str = 'velocity') -> Task:
    """IF1-hold: the base drives to :data:`IF1_HOLD_GOAL_XY` while the end effector stays at
    its start position (velocity form, g1 only: non-holonomic + end-effector velocity;
    ``ee_form='position'``: the end-effector position in g2).

    Solver section ``if1_hold`` (extra rows ``table1_if1``, ``receding_horizon``); the peers
    use ``horizon_s / IF1_HOLD_SPACING_S`` intervals.
    """
    params = params or if1.If1Params.from_config()
    x0 = IF1_HOLD_X0.copy()
    xg = x0.copy()
    xg[:2] = IF1_HOLD_GOAL_XY
    p = if1.if1_parameters(xg, if1.ee_position(params, x0), params=params)
    prob = if1.if1_problem(params, ee_mode='hold', ee_form=ee_form)
    return Task('IF1-hold', prob, x0, horizon_s, p, robot='if1', settings_section='if1_hold',
                n_intervals=int(round(horizon_s / IF1_HOLD_SPACING_S)),
                extra_sections=('table1_if1', 'receding_horizon'))


def if1_hold_case(params: if1.If1Params | None = None,
                  ee_form: str = 'velocity') -> tuple[OcpProblem, np.ndarray, np.ndarray]:
    """(problem, x0 (9,), p (np,)) of :func:`if1_hold_task`."""
    task = if1_hold_task(params=params, ee_form=ee_form)
    return task.problem, task.x0, task.p


#: IF1-reposition start state [m, m, rad, rad x 6] and base goal (x, y, theta) [m, m, rad]
IF1_REPOSITION_X0 = np.array([0.0, 0.0, 0.0, 0.0, 0.4, -0.2, 0.0, 0.6, 0.0])
IF1_REPOSITION_GOAL = (2.0, 0.0, 0.0)


def if1_reposition_task(ee_form: str = 'velocity', params: if1.If1Params | None = None,
                        section: str = 'default') -> Task:
    """IF1-reposition: the planner's repositioning, the base 2 m straight ahead in 15 s
    with the end effector held where it starts; the robot's weights, the docking term off
    (the paper's cost). ``ee_form``: the hold constraint in g1 ('velocity') or g2
    ('position'); solver section ``section``."""
    params = params or if1.If1Params.from_config()
    x0 = IF1_REPOSITION_X0.copy()
    xg = x0.copy()
    xg[:3] = IF1_REPOSITION_GOAL
    p = if1.if1_parameters(xg, if1.ee_position(params, x0), params=params,
                           docking=(0.0, params.docking_eps_m))
    prob = if1.if1_problem(params, ee_mode='hold', ee_form=ee_form)
    return Task('IF1-reposition', prob, x0, 15.0, p, robot='if1', settings_section=section)


#: base goal (x, y, theta) of :func:`robot_hold_task` [m, m, rad]: small enough for the
#: arms of TIAGo and the Panda to keep the end effector in place
ROBOT_HOLD_GOAL = (0.3, 0.1, 0.0)


def robot_hold_task(robot: MobileManipulator, goal=ROBOT_HOLD_GOAL, horizon_s: float = 15.0,
                    section: str = 'default') -> Task:
    """IF1-hold for any robot: the base drives from its home state at the origin to
    ``goal`` (x, y, theta) while the end effector stays where it started (velocity form).

    Task name ``<robot>-hold``; solver section ``section``; the peers' uniform grid has
    the spacing of IF1-hold.
    """
    x0 = robot.home_state()
    xg = x0.copy()
    xg[:3] = goal
    p = robot.parameters(xg, robot.ee_position(x0))
    prob = robot.problem('hold', 'velocity')
    return Task(f'{robot.name}-hold', prob, x0, horizon_s, p, robot=robot.name,
                settings_section=section,
                n_intervals=int(round(horizon_s / IF1_HOLD_SPACING_S)))


def peer_tasks() -> list[Task]:
    """The problems of ``bench peers`` in table order: IF1-inf, IF1-hold (15 s), IF2-A."""
    return [if1_inf_task(), if1_hold_task(), if2_tasks()[0]]


def select_tasks(tasks: list[Task], names: list[str] | None) -> list[Task]:
    """The tasks named in ``names`` (all for None or empty), in the order of ``tasks``;
    raises ConfigError naming any unknown name."""
    if not names:
        return list(tasks)
    unknown = sorted(set(names) - {t.name for t in tasks})
    if unknown:
        raise ConfigError(f'unknown tasks {unknown}; known: {[t.name for t in tasks]}')
    return [t for t in tasks if t.name in names]
