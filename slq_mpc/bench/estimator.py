"""``slq-mpc bench estimator BAG... [--set NAME=VALUE ...] [--resimulate N [--seed S]
[--command-delay S]] [--no-encoders] [--json PATH]``: open-loop replay of recorded
closed-loop runs through the controller's base-pose estimator.

The track encoder speeds in ``/joint_states`` (``track_left``, ``track_right``; bags from
before the encoders have none) or, without fresh ones (as in the controller, and always with
``--no-encoders``), the recorded track commands (log time = sim time of receipt) drive
``predict`` (base velocity from eq. (10) inverted with the model's b and d at the estimated
heading), the recorded 20 Hz ``pose`` messages drive ``correct``, and the estimate is scored
against
``ground_truth/odom``: seconds per candidate setting instead of a minute per closed-loop
run (docs/estimator.md). The first ``skip_s`` of each bag (start-up) is not scored.

``--resimulate N`` scores fresh data instead, to check a tuning on noise it was not fitted to:
each bag's recorded track and arm commands (at their log times) drive the ROS-free PyBullet
simulation (:class:`slq_mpc.sim.simulation.Simulation`, default settings) N times, with seeds
``S + N * i + j`` (slip and pose noise), and the estimator replays the poses and encoder
speeds it produces. ``--command-delay`` makes the simulated robot apply each command that much
later than the estimator sees it (a late start, as when the simulator is starved of CPU).
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from slq_mpc.bags.bagfile import BagReader
from slq_mpc.bags.errors import BagError
from slq_mpc.bench.common import write_json
from slq_mpc.bench.results import json_help, json_path
from slq_mpc.errors import ConfigError
from slq_mpc.models.if1 import TRACK_JOINTS, If1Params
from slq_mpc.mpc.estimation import BaseEstimator, EstimatorSettings
from slq_mpc.settings import from_flat, to_flat
from slq_mpc.sim.config import SimConfig
from slq_mpc.sim.simulation import Simulation

#: (role, candidate topics): the first one in the bag is read (bags recorded before the
#: names became relative have the second names)
ROLES = {'pose': ('/pose', '/odom'), 'truth': ('/ground_truth/odom', '/sim/ground_truth/odom'),
         'tracks': ('/track_controller/commands',), 'arm': ('/arm_controller/commands',),
         'joints': ('/joint_states',)}


def _pose(msg) -> tuple[float, float, float, float]:
    """(stamp [s], x [m], y [m], yaw [rad]) of a nav_msgs/Odometry."""
    p, s = msg.pose.pose, msg.header.stamp
    return (s.sec + 1e-9 * s.nanosec, p.position.x, p.position.y,
            2.0 * math.atan2(p.orientation.z, p.orientation.w))


def _track_speeds(msg) -> tuple[float, float] | None:
    """(left, right) belt speeds [m/s] of a sensor_msgs/JointState, or None without them."""
    names = list(msg.name)
    if len(msg.velocity) != len(names) or not all(n in names for n in TRACK_JOINTS):
        return None
    return tuple(float(msg.velocity[names.index(n)]) for n in TRACK_JOINTS)


def _read(bag: str | Path, roles: tuple[str, ...]) -> list[tuple[str, object, object]]:
    """(role, BagMessage, message) of the bag's topics for ``roles``, in log-time order."""
    with BagReader(bag) as r:
        names = {}
        for role in roles:
            found = [t for t in ROLES[role] if t in r.topics]
            if found:
                names[found[0]] = role
        return [(names[bm.topic], bm, msg) for bm, msg in r.decoded(list(names))]


def load_run(bag: str | Path) -> tuple[list, np.ndarray]:
    """Time-ordered events ``(t, 'odom' | 'cmd' | 'enc', values)`` and ground truth (n, 4)."""
    events, truth = [], []
    for role, bm, msg in _read(bag, ('pose', 'truth', 'tracks', 'joints')):
        if role == 'tracks':
            events.append((bm.log_time_s, 'cmd', tuple(msg.data)))
        elif role == 'joints':
            v = _track_speeds(msg)
            if v is not None:
                s = msg.header.stamp
                events.append((s.sec + 1e-9 * s.nanosec, 'enc', v))
        elif role == 'pose':
            t, *z = _pose(msg)
            events.append((t, 'odom', tuple(z)))
        else:
            truth.append(_pose(msg))
    if not truth or not any(e[1] == 'odom' for e in events):
        raise BagError(f'bag {bag}: needs base pose and ground-truth messages')
    events.sort(key=lambda e: e[0])
    return events, np.array(sorted(truth))


def load_commands(bag: str | Path) -> tuple[list, list]:
    """Recorded (log time [s], values) of the track [m/s] and arm [rad/s] commands."""
    out = {'tracks': [], 'arm': []}
    for role, bm, msg in _read(bag, ('tracks', 'arm')):
        out[role].append((bm.log_time_s, tuple(msg.data)))
    if not out['tracks']:
        raise BagError(f'bag {bag}: needs track command messages')
    return out['tracks'], out['arm']


def resimulate(tracks: list, arm: list, seed: int, config=None, params=None,
               command_delay_s: float = 0.0) -> tuple[list, np.ndarray]:
    """Events and ground truth (as :func:`load_run`) of the commands re-driven through the
    ROS-free simulation with ``seed``; the robot applies each command ``command_delay_s``
    [s] after the estimator's 'cmd' event."""
    params = params or If1Params.from_config()
    cfg = from_flat(SimConfig, {'seed': int(seed)}, base=config or SimConfig())
    events, truth, it, ia, ic = [], [], 0, 0, 0
    with Simulation(params, cfg) as sim:
        while sim.t < tracks[-1][0]:
            ev = sim.step()
            t = sim.t
            while ic < len(tracks) and tracks[ic][0] <= t:
                events.append((t, 'cmd', tracks[ic][1]))
                ic += 1
            while it < len(tracks) and tracks[it][0] + command_delay_s <= t:
                sim.world.set_track_command(*tracks[it][1])
                it += 1
            if ev.joint_states:
                events.append((t, 'enc', tuple(sim.world.track_states()[1].tolist())))
            while ia < len(arm) and arm[ia][0] <= t:
                sim.world.set_arm_command(arm[ia][1])
                ia += 1
            if ev.pose:
                events.append((t, 'odom', tuple(float(v) for v in sim.last_estimate)))
            if ev.ground_truth:
                truth.append((t, *sim.world.pose))
    return events, np.array(truth)


def replay(events: list, truth: np.ndarray, settings, params=None, skip_s: float = 3.0,
           encoders: bool = True, encoder_timeout_s: float = 0.05) -> dict:
    """Run the estimator over ``events``; error statistics against ``truth`` [mm, mrad].

    Dead reckoning as in :class:`slq_mpc.mpc.control.Controller`: from the last 'enc'
    speeds while younger than ``encoder_timeout_s`` [s] (and ``encoders``), else the last
    'cmd'."""
    base = (params or If1Params.from_config()).base_model()
    est, u, t_last, rows = BaseEstimator(settings), np.zeros(3), None, []
    enc, t_enc = None, -math.inf
    for t, kind, v in events:
        if t_last is not None:
            if encoders and enc is not None and est.pose is not None \
                    and t - t_enc <= encoder_timeout_s:
                est.predict(t - t_last, base.base_velocity(float(est.pose[2]), *enc),
                            measured=True)
            else:
                est.predict(t - t_last, u)
        t_last = t
        if kind == 'odom':
            est.correct(t, *v)
        elif kind == 'enc':
            enc, t_enc = v, t
        elif est.pose is not None and len(v) == 2:
            u = base.base_velocity(float(est.pose[2]), v[0], v[1])
        if est.pose is not None:
            rows.append((t, *est.pose))
    a = np.array(rows)
    a = a[a[:, 0] >= a[0, 0] + skip_s]
    g = np.column_stack([np.interp(a[:, 0], truth[:, 0], truth[:, i]) for i in (1, 2)])
    yaw_t = np.interp(a[:, 0], truth[:, 0], np.unwrap(truth[:, 3]))
    err = np.column_stack([a[:, 1:3] - g, (a[:, 3] - yaw_t + np.pi) % (2 * np.pi) - np.pi])
    k = int(np.argmax(np.hypot(err[:, 0], err[:, 1])))
    scale = np.array([1e3, 1e3, 1e3])
    return {'minmax': ((err.max(0) - err.min(0)) * scale).tolist(),
            'rms': (np.sqrt(np.mean(err ** 2, axis=0)) * scale).tolist(),
            'worst_position_mm': float(1e3 * np.hypot(*err[k, :2])), 'worst_t_s': float(a[k, 0]),
            'poses_gated': est.n_gated, 'offsets_absorbed': est.n_forced}


def _settings(pairs: list[str]) -> EstimatorSettings:
    """EstimatorSettings with ``NAME=VALUE`` changes (ConfigError naming a bad one)."""
    over = {}
    for p in pairs:
        name, sep, value = p.partition('=')
        if not sep:
            raise ConfigError(f'--set {p!r}: expected NAME=VALUE')
        over[name] = float(value)
    return from_flat(EstimatorSettings, over, where='--set')


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog='slq-mpc bench estimator', description=__doc__.split(
        '\n\n')[0])
    ap.add_argument('bags', nargs='+', help='bag directories (e.g. out/demo/B_seed0/bag)')
    ap.add_argument('--set', nargs='*', default=[], metavar='NAME=VALUE',
                    help='estimator settings to change (the estimator.* parameters, without '
                    'the prefix)')
    ap.add_argument('--resimulate', type=int, default=0, metavar='N',
                    help='re-drive each bag\'s commands through the simulation N times with '
                    'fresh seeds and score those runs instead')
    ap.add_argument('--seed', type=int, default=1000, help='first seed of --resimulate')
    ap.add_argument('--command-delay', type=float, default=0.0, metavar='S',
                    help='with --resimulate: the robot applies each command S seconds late')
    ap.add_argument('--no-encoders', action='store_true',
                    help='dead-reckon from the commands even where track encoder speeds exist')
    ap.add_argument('--json', type=Path, default=None, help=json_help('estimator'))
    a = ap.parse_args(argv)
    try:
        settings = _settings(a.set)
    except ConfigError as exc:
        print(f'slq-mpc bench estimator: {exc}', file=sys.stderr)
        return 2
    rows = []
    print('bag  |  estimate error min-max x/y [mm], yaw [mrad]  |  RMS x/y [mm], yaw [mrad]  |'
          '  worst [mm] at t [s]  |  gated  absorbed')
    for i, bag in enumerate(a.bags):
        try:
            if a.resimulate > 0:
                cmds = load_commands(bag)
                seeds = [a.seed + a.resimulate * i + j for j in range(a.resimulate)]
                runs = [(f'{bag}#seed{s}', resimulate(*cmds, s, command_delay_s=a.command_delay))
                        for s in seeds]
            else:
                runs = [(str(bag), load_run(bag))]
        except BagError as exc:
            print(f'slq-mpc bench estimator: {exc}', file=sys.stderr)
            return 2
        for name, run in runs:
            rows.append(_row(name, run, settings, not a.no_encoders))
    if rows:
        xy = [max(r['minmax'][:2]) for r in rows]
        print(f'{len(rows)} runs: worst x/y min-max {max(xy):.1f} mm, mean {np.mean(xy):.1f} mm')
    flat = to_flat(settings)
    write_json(json_path(a.json, 'estimator'), {'settings': flat, 'runs': rows},
               dict(options=vars(a), estimator=flat))
    return 0


def _row(name: str, run: tuple, settings, encoders: bool) -> dict:
    """Replay one run, print its line, return the JSON row."""
    r = dict(bag=name, **replay(*run, settings, encoders=encoders))
    mm, rms = r['minmax'], r['rms']
    print(f'{name}  {mm[0]:6.1f} {mm[1]:6.1f} {mm[2]:6.2f}   {rms[0]:5.1f} {rms[1]:5.1f} '
          f'{rms[2]:5.2f}   {r["worst_position_mm"]:6.1f} at {r["worst_t_s"]:6.2f}   '
          f'{r["poses_gated"]:5d} {r["offsets_absorbed"]:3d}')
    return r


if __name__ == '__main__':
    sys.exit(main())
