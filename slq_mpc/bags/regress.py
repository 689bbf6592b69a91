"""Planner regression against a recorded run: ``slq-mpc regress BAG``.

For every recorded plan (``/plan``, decoded with
:func:`slq_mpc.ros.plan_message.plan_from_msg`) the ROS-free
:class:`slq_mpc.mpc.planning.Planner` is given the inputs the planner node had when that
solve started and re-plans:

1. events are applied in log-time order: the base pose the planner read
   (``/base_estimate``, the controller's estimate, when the bag has it; else ``/pose``;
   bags recorded before the topic names became relative have ``/slq_mpc/plan``,
   ``/slq_mpc/base_estimate`` and ``/odom``, which are read the same way) and
   ``/joint_states`` -> ``set_state`` (state (9,) = x, y, yaw from that pose, arm joints by
   name), ``/goal_pose`` -> ``set_goal_pose``, ``/goal_path`` -> ``set_goal_path``;
2. the cut time of plan k is its ``plan_start`` when the bag's log times are on the planner's
   clock (a :class:`~slq_mpc.bags.record.BagRecorder` on the planner node or a sim-time
   recorder: ``|log_time - plan_start| < 5 s``), else the plan message's log time; a goal
   counts from its header stamp (its send time) when that lies up to 1 s before its log time
   (a loaded recorder logs late; the planner's first solve after a goal is always later
   than the goal's arrival);
3. the solve's start state is the recorded plan's first nominal state ``x_nom[0]`` (exactly
   the state the node solved from, whichever odometry sample that was);
4. warm start: a plan whose predecessor (``seq - 1``) is in the bag is re-planned from that
   predecessor, as the node did (record consecutive plan pairs: ``--every plan:N:2``);
   the first plan after a goal is a cold start (when no plan between them went unrecorded);
   any other plan is skipped (not compared), because its warm start is unknown. An
   unchanged planner then reproduces the recorded plans to rounding error;
5. replayed and recorded plans are compared at the recorded plan's node times inside their
   common window: nominal state ``x_nom``, feedforward ``u_ff`` and gains ``K``.

A quantity passes when ``|a - b| <= atol + rtol * max|b|`` at every node and component
(``max|b|`` over the recorded plan, so the relative part scales with the quantity).
Defaults (:class:`Tolerances`): x_nom 1e-3 + 1e-3 (m, rad), u_ff 1e-3 + 1e-2 (m/s, rad/s),
K 1e-2 + 5e-2 (1/s). The exit code is 1 if any plan fails (or none could be compared).
"""
from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np
import yaml

from slq_mpc.bags.bagfile import BagMessage, BagReader
from slq_mpc.bags.errors import BagError
from slq_mpc.core.errors import PolicyError
from slq_mpc.errors import ConfigError
from slq_mpc.models.robot import load_robot
from slq_mpc.mpc.planning import GoalError, Planner, PlannerSettings, robot_defaults
from slq_mpc.ros.conversions import (MessageError, goal_path_from_msg, goal_pose_from_msg,
                                     joint_positions_from_msg, odometry_from_msg, time_to_sec)
from slq_mpc.ros.plan_message import PlanMessage, plan_from_msg
from slq_mpc.ros.robot_identity import IDENTITY_TOPIC
from slq_mpc.settings import from_flat

#: plan topic, first one found (bags recorded before the names became relative used
#: /slq_mpc/plan, /slq_mpc/base_estimate and /odom)
PLAN_TOPICS = ('/plan', '/slq_mpc/plan')
POSE_TOPICS = ('/base_estimate', '/slq_mpc/base_estimate', '/pose', '/odom')
INPUT_TOPICS = ('/joint_states', '/goal_pose', '/goal_path')
SAME_CLOCK_S = 5.0  # log time within this of plan_start -> log times are the planner clock
GOAL_TOPICS = ('/goal_pose', '/goal_path')
GOAL_STAMP_WINDOW_S = 1.0  # a goal's stamp this close before its log time is its send time


def _effective_time(bm: Any, msg: Any) -> float:
    """When an input reached the planner, at the latest [s]: its log time; for goals the
    header stamp (the send time) when that is plausible, since a loaded recorder logs late."""
    t = bm.log_time * 1e-9
    if bm.topic in GOAL_TOPICS:
        st = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        if 0.0 < st <= t and t - st < GOAL_STAMP_WINDOW_S:
            return st
    return t


@dataclass(frozen=True)
class Tolerances:
    """Absolute + relative tolerances per compared quantity (see module doc)."""

    x_atol: float = 1e-3
    x_rtol: float = 1e-3
    u_atol: float = 1e-3
    u_rtol: float = 1e-2
    K_atol: float = 1e-2
    K_rtol: float = 5e-2


@dataclass(frozen=True)
class PlanComparison:
    """One recorded plan vs its re-plan.

    index: plan number in the bag; seq: its sequence number; t_start: plan start [s];
    nodes: compared nodes; err_x / err_u / err_K: max |a-b| / (atol + rtol max|b|)
    (pass <= 1); max_dx / max_du / max_dK: max absolute differences; note: why not compared.
    """

    index: int
    seq: int
    t_start: float
    nodes: int = 0
    err_x: float = float('nan')
    err_u: float = float('nan')
    err_K: float = float('nan')
    max_dx: float = float('nan')
    max_du: float = float('nan')
    max_dK: float = float('nan')
    note: str = ''
    skipped: bool = False   #: not compared (warm start unknown); neither passed nor failed

    @property
    def passed(self) -> bool:
        if self.skipped:
            return True
        return (not self.note) and max(self.err_x, self.err_u, self.err_K) <= 1.0


@dataclass(frozen=True)
class RegressionReport:
    """All comparisons of a bag; ``passed`` when every plan was re-planned within tolerance."""

    bag: str
    tolerances: Tolerances
    comparisons: tuple = field(default_factory=tuple)

    @property
    def compared(self) -> int:
        return sum(not c.skipped for c in self.comparisons)

    @property
    def passed(self) -> bool:
        return self.compared > 0 and all(c.passed for c in self.comparisons)

    @property
    def n_failed(self) -> int:
        return sum(not c.passed for c in self.comparisons)

    def __str__(self) -> str:
        tol = self.tolerances
        lines = [f'regression of {self.bag}: {len(self.comparisons)} plans, {self.compared} '
                 f'compared, {self.n_failed} failed -> {"PASS" if self.passed else "FAIL"}',
                 f'tolerances: x {tol.x_atol:g}+{tol.x_rtol:g}*max|x|, u_ff {tol.u_atol:g}+'
                 f'{tol.u_rtol:g}*max|u|, K {tol.K_atol:g}+{tol.K_rtol:g}*max|K|',
                 f'{"#":>4} {"seq":>5} {"t_start":>10} {"nodes":>5} {"err_x":>8} {"err_u":>8} '
                 f'{"err_K":>8} {"max|dx|":>9} {"max|du|":>9} {"max|dK|":>9}  result']
        for c in self.comparisons:
            if c.skipped:
                lines.append(f'{c.index:>4} {c.seq:>5} {c.t_start:>10.3f}  skipped: {c.note}')
                continue
            res = 'ok' if c.passed else ('FAIL ' + c.note).strip()
            lines.append(f'{c.index:>4} {c.seq:>5} {c.t_start:>10.3f} {c.nodes:>5} '
                         f'{c.err_x:>8.3g} {c.err_u:>8.3g} {c.err_K:>8.3g} {c.max_dx:>9.3g} '
                         f'{c.max_du:>9.3g} {c.max_dK:>9.3g}  {res}')
        if not self.comparisons:
            lines.append('no plans in the bag')
        return '\n'.join(lines)


def compare_policies(replayed: Any, recorded: Any, tol: Tolerances, index: int = 0,
                     seq: int = 0) -> PlanComparison:
    """Compare two :class:`~slq_mpc.core.policy.Policy` at the recorded nodes in their overlap."""
    t0 = max(replayed.t_start, recorded.t_start)
    t1 = min(replayed.t_end, recorded.t_end)
    ts = recorded.times[(recorded.times >= t0 - 1e-12) & (recorded.times <= t1 + 1e-12)]
    if ts.size < 2 or (replayed.nx, replayed.nu) != (recorded.nx, recorded.nu):
        return PlanComparison(index, seq, recorded.t_start,
                              note='no common window or different dimensions')
    a_x = np.array([replayed.nominal(t)[0] for t in ts])
    b_x = np.array([recorded.nominal(t)[0] for t in ts])
    ga = [replayed.gains(t) for t in ts]
    gb = [recorded.gains(t) for t in ts]
    a_u, b_u = np.array([g[0] for g in ga]), np.array([g[0] for g in gb])
    a_K, b_K = np.array([g[1] for g in ga]), np.array([g[1] for g in gb])

    def err(a, b, atol, rtol):
        d = np.abs(a - b)
        return float(np.max(d / (atol + rtol * np.max(np.abs(b))))), float(np.max(d))

    ex, dx = err(a_x, b_x, tol.x_atol, tol.x_rtol)
    eu, du = err(a_u, b_u, tol.u_atol, tol.u_rtol)
    eK, dK = err(a_K, b_K, tol.K_atol, tol.K_rtol)
    return PlanComparison(index, seq, recorded.t_start, int(ts.size), ex, eu, eK, dx, du, dK)


def default_planner_factory(overrides: dict | None = None,
                            robot: str = 'if1') -> Callable[[], Planner]:
    """A factory of planners as the planner node builds them for ``robot`` (its default
    parameters and the robot's), with planner parameter ``overrides``
    (``{'horizon_s': 10.0}``)."""
    def make() -> Planner:
        model = load_robot(robot)
        values = dict(robot_defaults(model), **(overrides or {}))
        return Planner(model, from_flat(PlannerSettings, values, where='regression overrides'))
    return make


def bag_robot(bag: str | Path) -> str:
    """The robot the bag's planner ran (its ``robot_identity``; ``if1`` for bags without
    one). BagError if config/robots no longer describes that robot the same way."""
    with BagReader(bag) as reader:
        topic = next((t for t in reader.topics if t.endswith(IDENTITY_TOPIC)), None)
        stated = [json.loads(m.data) for _, m in reader.decoded([topic])] if topic else []
    planner = [d for d in stated if str(d.get('node', '')).endswith('/planner')]
    if not planner:
        return 'if1'
    name, fp = str(planner[0]['robot']), planner[0].get('fingerprint')
    now = load_robot(name).fingerprint
    if fp != now:
        raise BagError(f'bag {bag}: recorded with robot {name!r} of fingerprint {fp}; '
                       f'config/robots/{name}.yaml now gives {now} (the robot changed)')
    return name


@dataclass(frozen=True)
class _RecordedPlan:
    """A recorded plan: its bag message (log time) and the decoded plan."""

    message: BagMessage
    plan: PlanMessage


@dataclass(frozen=True)
class _RecordedRun:
    """What a bag holds for the regression: the topics read, the recorded plans and the
    planner's inputs ((BagMessage, message) pairs) in log-time order, and whether the log
    times are on the planner's clock (module doc, step 2)."""

    plan_topic: str
    pose_topic: str
    plans: tuple[_RecordedPlan, ...]
    inputs: tuple[tuple[BagMessage, Any], ...]
    same_clock: bool


def _read_run(bag: str | Path, plan_topic: str | None) -> _RecordedRun:
    """Read and decode the plans and planner inputs of ``bag`` (plan topic: the given one or
    the first of :data:`PLAN_TOPICS` in the bag)."""
    with BagReader(bag) as reader:
        if plan_topic is None:
            plan_topic = next((t for t in PLAN_TOPICS if t in reader.topics), PLAN_TOPICS[0])
        if plan_topic not in reader.topics:
            raise BagError(f'bag {bag}: no plan topic {plan_topic}; it has '
                           f'{sorted(reader.topics)}')
        pose_topic = next((t for t in POSE_TOPICS if t in reader.topics), POSE_TOPICS[-1])
        topics = [t for t in (pose_topic,) + INPUT_TOPICS if t in reader.topics] + [plan_topic]
        events = list(reader.decoded(topics))
    plans = []
    for bm, msg in events:
        if bm.topic == plan_topic:
            try:
                pm = plan_from_msg(msg)
            except PolicyError as exc:
                raise BagError(f'bag {bag}: {plan_topic} at {bm.log_time} ns: {exc}') from None
            plans.append(_RecordedPlan(bm, pm))
    same_clock = bool(plans) and all(
        abs(p.message.log_time * 1e-9 - p.plan.policy.t_start) < SAME_CLOCK_S for p in plans)
    inputs = tuple((bm, msg) for bm, msg in events if bm.topic != plan_topic)
    return _RecordedRun(plan_topic, pose_topic, tuple(plans), inputs, same_clock)


_GOAL_READERS = {'/goal_pose': goal_pose_from_msg, '/goal_path': goal_path_from_msg}


class _InputReplay:
    """Gives ``planner`` the recorded inputs of ``run`` in log-time order (module doc,
    step 1): base pose and joint states -> ``set_state``, goals -> ``set_goal_path``."""

    def __init__(self, bag: str | Path, planner: Planner, joint_names: list[str],
                 run: _RecordedRun) -> None:
        self._bag, self._planner, self._names, self._run = bag, planner, joint_names, run
        self._next = 0
        self._pose = None      # the last base pose read
        self._t_pose = None    # its log time on the planner's clock, if the bag has that
        self._joints = None

    def apply_until(self, cut: float) -> None:
        """Apply every input not yet applied that reached the planner by ``cut`` [s]."""
        inputs = self._run.inputs
        while self._next < len(inputs) and _effective_time(*inputs[self._next]) <= cut:
            bm, msg = inputs[self._next]
            self._next += 1
            self._apply(bm, msg)

    def _apply(self, bm: BagMessage, msg: Any) -> None:
        t_msg = bm.log_time * 1e-9 if self._run.same_clock else None
        try:
            if bm.topic == self._run.pose_topic:
                self._pose, self._t_pose = odometry_from_msg(msg), t_msg
            elif bm.topic == '/joint_states':
                self._joints = joint_positions_from_msg(msg, self._names)
            elif bm.topic in _GOAL_READERS:
                g = _GOAL_READERS[bm.topic](msg)
                self._planner.set_goal_path(t_msg if t_msg is not None
                                            else time_to_sec(msg.header.stamp), g.waypoints)
        except (MessageError, GoalError) as exc:
            raise BagError(f'bag {self._bag}: {bm.topic} at {bm.log_time} ns: {exc}') from None
        if bm.topic in (self._run.pose_topic, '/joint_states') and self._pose is not None \
                and self._joints is not None:
            pose = self._pose
            t_state = self._t_pose if self._t_pose is not None else pose.t
            self._planner.set_state(t_state, np.concatenate([[pose.x, pose.y, pose.yaw],
                                                             self._joints]))


def _replay_plan(planner: Planner, index: int, pm: PlanMessage, pred: Any, cold: bool,
                 tol: Tolerances) -> PlanComparison:
    """Re-plan the recorded plan ``pm`` (cold, or warm from its predecessor policy ``pred``)
    from its first nominal state and compare."""
    t_plan = pm.policy.t_start
    if not cold:
        if pred is None:
            return PlanComparison(index, pm.seq, t_plan, skipped=True,
                                  note=f'predecessor plan {pm.seq - 1} not recorded')
        planner.plan, planner._cold = pred, False   # the node's own warm start
    planner.set_state(t_plan, pm.policy.x_nom[0])   # the state the node solved from
    res = planner.replan(t_plan)
    if res is None:
        return PlanComparison(index, pm.seq, t_plan,
                              note=f'planner did not plan: {planner.skip_reason}')
    return compare_policies(res.policy, pm.policy, tol, index, pm.seq)


def run_regression(bag: str | Path, planner_factory: Callable[[], Planner] | None = None,
                   tol: Tolerances = Tolerances(), plan_topic: str | None = None,
                   joint_names: list[str] | None = None) -> RegressionReport:
    """Re-plan every recorded plan of ``bag`` and compare (see module doc)."""
    planner = (planner_factory or default_planner_factory(robot=bag_robot(bag)))()
    names = joint_names or list(planner.robot.joint_names)
    run = _read_run(bag, plan_topic)
    replay = _InputReplay(bag, planner, names, run)
    by_seq = {p.plan.seq: p.plan.policy for p in run.plans}
    comps = []
    last_seq = None
    for index, recorded in enumerate(run.plans):
        pm = recorded.plan
        replay.apply_until(pm.policy.t_start if run.same_clock
                           else recorded.message.log_time * 1e-9)
        # a goal arrived since the last replayed plan and no plan went unrecorded since:
        # this is the node's cold start after that goal
        cold = planner._cold and (last_seq == pm.seq - 1 or (last_seq is None and pm.seq <= 1))
        last_seq = pm.seq
        comps.append(_replay_plan(planner, index, pm, by_seq.get(pm.seq - 1), cold, tol))
    return RegressionReport(str(bag), tol, tuple(comps))


def _parse_override(s: str) -> tuple[str, Any]:
    if '=' not in s:
        raise argparse.ArgumentTypeError(f'--set expects NAME=VALUE, got {s!r}')
    k, v = s.split('=', 1)
    return k.strip(), yaml.safe_load(v)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='slq-mpc regress', description=__doc__.split('\n')[0])
    p.add_argument('bag', help='bag directory recorded from a planner run')
    p.add_argument('--plan-topic', default=None,
                   help=f'plan topic (default: the first of {", ".join(PLAN_TOPICS)} in the bag)')
    p.add_argument('--set', dest='overrides', type=_parse_override, action='append',
                   default=[], metavar='NAME=VALUE',
                   help='override a planner parameter (slq-mpc planner --help), YAML value')
    for f in Tolerances.__dataclass_fields__:
        p.add_argument(f'--{f.replace("_", "-")}', dest=f, type=float,
                       default=getattr(Tolerances, f), help=f'tolerance {f}')
    return p


def main(argv: list[str]) -> int:
    """Entry point of ``slq-mpc regress``; 0 pass, 1 regression, 2 bad input."""
    args = _parser().parse_args(argv)
    tol = Tolerances(**{f: getattr(args, f) for f in Tolerances.__dataclass_fields__})
    try:
        factory = default_planner_factory(dict(args.overrides), bag_robot(args.bag))
        report = run_regression(args.bag, factory, tol, args.plan_topic)
    except (BagError, ConfigError) as exc:
        print(f'slq-mpc regress: {exc}', file=sys.stderr)
        return 2
    print(report)
    return 0 if report.passed else 1


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
