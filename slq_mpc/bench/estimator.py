"""``slq-mpc bench estimator BAG... [--set NAME=VALUE ...] [--json PATH]``: open-loop replay
of recorded closed-loop runs through the controller's base-pose estimator.

The recorded track commands (log time = sim time of receipt) drive ``predict`` (base
velocity from eq. (10) inverted with the model's b and d at the estimated heading), the
recorded 20 Hz ``/odom`` poses drive ``correct``, and the estimate is scored against
``/sim/ground_truth/odom``: seconds per candidate setting instead of a minute per closed-loop
run (docs/estimator.md). The first ``skip_s`` of each bag (start-up) is not scored.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from pathlib import Path

import numpy as np

TOPICS = ('/odom', '/sim/ground_truth/odom', '/track_controller/commands')


def _pose(msg) -> tuple[float, float, float, float]:
    """(stamp [s], x [m], y [m], yaw [rad]) of a nav_msgs/Odometry."""
    p, s = msg.pose.pose, msg.header.stamp
    return (s.sec + 1e-9 * s.nanosec, p.position.x, p.position.y,
            2.0 * math.atan2(p.orientation.z, p.orientation.w))


def load_run(bag: str | Path) -> tuple[list, np.ndarray]:
    """Time-ordered events ``(t, 'odom' | 'cmd', values)`` and ground truth (n, 4)."""
    from slq_mpc.bags.bagfile import read_bag
    events, truth = [], []
    for bm, msg in read_bag(bag, TOPICS):
        if bm.topic == '/track_controller/commands':
            events.append((bm.log_time_s, 'cmd', tuple(msg.data)))
        elif bm.topic == '/odom':
            t, *z = _pose(msg)
            events.append((t, 'odom', tuple(z)))
        else:
            truth.append(_pose(msg))
    if not truth or not any(e[1] == 'odom' for e in events):
        raise ValueError(f'bag {bag}: needs /odom and /sim/ground_truth/odom messages')
    events.sort(key=lambda e: e[0])
    return events, np.array(sorted(truth))


def replay(events: list, truth: np.ndarray, settings, params=None, skip_s: float = 3.0) -> dict:
    """Run the estimator over ``events``; error statistics against ``truth`` [mm, mrad]."""
    from slq_mpc.control import BaseEstimator
    from slq_mpc.models.if1 import If1Params, base_velocity_from_tracks
    params = params or If1Params.from_config()
    est, u, t_last, rows = BaseEstimator(settings), np.zeros(3), None, []
    for t, kind, v in events:
        if t_last is not None:
            est.predict(t - t_last, u)
        t_last = t
        if kind == 'odom':
            est.correct(t, *v)
        elif est.pose is not None and len(v) == 2:
            u = base_velocity_from_tracks(params, float(est.pose[2]), v[0], v[1])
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


def _settings(pairs: list[str]):
    from slq_mpc.control import EstimatorSettings
    over = {}
    for p in pairs:
        name, sep, value = p.partition('=')
        if not sep or name not in EstimatorSettings.__dataclass_fields__:
            raise SystemExit(f'--set {p!r}: expected NAME=VALUE with NAME one of '
                             f'{sorted(EstimatorSettings.__dataclass_fields__)}')
        over[name] = float(value)
    return dataclasses.replace(EstimatorSettings(), **over)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog='slq-mpc bench estimator', description=__doc__.split(
        '\n\n')[0])
    ap.add_argument('bags', nargs='+', help='bag directories (e.g. out/demo/B_seed0/bag)')
    ap.add_argument('--set', nargs='*', default=[], metavar='NAME=VALUE',
                    help='estimator settings to change (controller.yaml names)')
    ap.add_argument('--json', type=Path, help='write the rows as JSON')
    a = ap.parse_args(argv)
    settings = _settings(a.set)
    rows = []
    print('bag  |  estimate error min-max x/y [mm], yaw [mrad]  |  RMS x/y [mm], yaw [mrad]  |'
          '  worst [mm] at t [s]  |  gated  absorbed')
    from slq_mpc.core.errors import BagError
    for bag in a.bags:
        try:
            run = load_run(bag)
        except (BagError, ValueError) as exc:
            print(f'slq-mpc bench estimator: {exc}', file=sys.stderr)
            return 2
        r = dict(bag=str(bag), **replay(*run, settings))
        rows.append(r)
        mm, rms = r['minmax'], r['rms']
        print(f'{bag}  {mm[0]:6.1f} {mm[1]:6.1f} {mm[2]:6.2f}   {rms[0]:5.1f} {rms[1]:5.1f} '
              f'{rms[2]:5.2f}   {r["worst_position_mm"]:6.1f} at {r["worst_t_s"]:6.2f}   '
              f'{r["poses_gated"]:5d} {r["offsets_absorbed"]:3d}')
    if a.json:
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text(json.dumps({'settings': dataclasses.asdict(settings), 'runs': rows},
                                     indent=1))
    return 0


if __name__ == '__main__':
    sys.exit(main())
