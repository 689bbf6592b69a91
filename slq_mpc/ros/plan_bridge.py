"""``slq-mpc plan-bridge encode|decode``: carry the plan between two hosts in a compact
encoding (docs/two_hosts.md, "Traffic").

On the planner host ``encode`` reads the planner's plan (``--in``, default ``plan_out``:
start the planner with ``-r plan:=plan_out``) and publishes it as one
``std_msgs/UInt8MultiArray`` (``--out``, default ``plan_packed``); on the robot host
``decode`` reads that and publishes the plan again as the standard ``Float64MultiArray``
on ``plan`` for the controller, so neither node changes. Only the packed plan crosses
the network, once per remote reader. The plan topics on each host: reliable, transient
local, depth 1 (PLAN_QOS). The packed topic on the link (``--link-qos``): ``best_effort``
(default; volatile, depth 1) or ``reliable`` (PLAN_QOS). Every plan is whole and superseded
by the next, so a lost one needs no repair, and a best-effort reader never holds a newer plan
back behind a lost one. Over a lossy link keep DDS from sending IP fragments as well
(docs/two_hosts.md, "Settings"). The decoder subscribes best
effort, which matches either.

Packed layout (little endian): ``b'SLQP'``, version (u8, 1), element size (u8: 4 =
float32, 8 = float64), 2 pad bytes, nodes N, nx, nu (u32 each), seq (u64), plan_start
(f64, never narrowed: it may be a wall-clock time of ~1.8e9 s), then ``times`` relative to
plan_start (N), ``x_nom`` (N*nx), ``u_nom`` (N*nu), ``u_ff`` (N*nu), ``K`` (N*nu*nx), row
major, in the element type. float32 halves the plan (18.5 -> 9.2 kB for the default 2 s
window); its rounding (relative 6e-8: 0.15 um at 2.5 m, 1 us on a 15 s time) is far below
the controller's noise. :func:`unpack_plan` validates and raises ``PolicyError`` naming
the field; the controller validates the re-published plan again.
"""
from __future__ import annotations

import argparse
import array
import struct
import sys

import numpy as np

from slq_mpc.core.errors import PolicyError
from slq_mpc.core.policy import Policy

MAGIC = b'SLQP'
VERSION = 1
_HEAD = struct.Struct('<4sBB2xIIIQd')
DTYPES = {'float32': np.dtype('<f4'), 'float64': np.dtype('<f8')}
#: sanity bounds of the decoder (a plan of the default 2 s window has 21 nodes)
MAX_NODES, MAX_DIM = 100000, 1000


def pack_plan(policy: Policy, seq: int, encoding: str = 'float32') -> bytes:
    """The packed bytes of ``policy`` (absolute times) with sequence number ``seq``."""
    dt = DTYPES[encoding]
    t0 = float(policy.times[0])
    n, nx, nu = len(policy.times), policy.nx, policy.nu
    head = _HEAD.pack(MAGIC, VERSION, dt.itemsize, n, nx, nu, int(seq), t0)
    blocks = (policy.times - t0, policy.x_nom, policy.u_nom, policy.u_ff, policy.K)
    body = np.concatenate([np.ravel(a) for a in blocks])
    return head + body.astype(dt).tobytes()


def unpack_plan(data: bytes) -> tuple[Policy, int]:
    """(policy with absolute float64 times, seq) from :func:`pack_plan`'s bytes."""
    data = bytes(data)
    if len(data) < _HEAD.size:
        raise PolicyError(f'packed plan has {len(data)} bytes, less than its header')
    magic, ver, size, n, nx, nu, seq, t0 = _HEAD.unpack_from(data)
    if magic != MAGIC or ver != VERSION:
        raise PolicyError(f'packed plan magic/version {magic!r}/{ver}, expected '
                          f'{MAGIC!r}/{VERSION}')
    dt = {4: DTYPES['float32'], 8: DTYPES['float64']}.get(size)
    if dt is None:
        raise PolicyError(f'packed plan element size {size}, expected 4 or 8')
    if not (2 <= n <= MAX_NODES and 1 <= nx <= MAX_DIM and 1 <= nu <= MAX_DIM):
        raise PolicyError(f'packed plan shape nodes={n}, nx={nx}, nu={nu} is invalid')
    if not np.isfinite(t0):
        raise PolicyError('packed plan plan_start is not finite')
    sizes = (n, n * nx, n * nu, n * nu, n * nu * nx)
    want = _HEAD.size + sum(sizes) * size
    if len(data) != want:
        raise PolicyError(f'packed plan has {len(data)} bytes, expected {want}')
    v = np.frombuffer(data, dt, offset=_HEAD.size).astype(np.float64)
    blocks, o = [], 0
    for s in sizes:
        blocks.append(v[o:o + s])
        o += s
    rel, x, u, uff, k = blocks
    if rel[0] != 0.0:
        raise PolicyError(f'packed plan times[0] must be 0, got {rel[0]}')
    return Policy(t0 + rel, x.reshape(n, nx), u.reshape(n, nu), uff.reshape(n, nu),
                  k.reshape(n, nu, nx)), int(seq)


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(prog='slq-mpc plan-bridge', description=__doc__.split('\n')[0])
    ap.add_argument('mode', choices=('encode', 'decode'))
    ap.add_argument('--encoding', choices=tuple(DTYPES), default='float32',
                    help='element type of the packed plan (encode)')
    ap.add_argument('--link-qos', choices=('best_effort', 'reliable'), default='best_effort',
                    help='QoS of the packed plan on the link (encode)')
    ap.add_argument('--in', dest='topic_in', default=None,
                    help='input topic (default: plan_out for encode, plan_packed for decode)')
    ap.add_argument('--out', dest='topic_out', default=None,
                    help='output topic (default: plan_packed for encode, plan for decode)')
    args, ros_args = ap.parse_known_args(argv)
    import rclpy
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.serialization import deserialize_message
    from std_msgs.msg import Float64MultiArray, UInt8MultiArray

    from slq_mpc.ros.plan_message import plan_from_msg, plan_to_msg
    from slq_mpc.ros.qos import PLAN_QOS
    enc = args.mode == 'encode'
    best_effort = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT,
                             durability=DurabilityPolicy.VOLATILE)
    link_qos = PLAN_QOS if args.link_qos == 'reliable' else best_effort
    t_in = args.topic_in or ('plan_out' if enc else 'plan_packed')
    t_out = args.topic_out or ('plan_packed' if enc else 'plan')
    rclpy.init(args=['prog', *ros_args])
    node = rclpy.create_node(f'plan_bridge_{args.mode}')
    pub = node.create_publisher(UInt8MultiArray if enc else Float64MultiArray, t_out,
                                link_qos if enc else PLAN_QOS)
    log = node.get_logger()

    def on_plan(raw: bytes) -> None:
        try:
            if enc:
                pm = plan_from_msg(deserialize_message(raw, Float64MultiArray))
                out = UInt8MultiArray()
                out.data = array.array('B', pack_plan(pm.policy, pm.seq, args.encoding))
            else:
                m = deserialize_message(raw, UInt8MultiArray)
                policy, seq = unpack_plan(bytes(m.data))
                out = plan_to_msg(policy, seq)
        except PolicyError as exc:
            log.error(f'rejected plan: {exc}', throttle_duration_sec=1.0)
            return
        pub.publish(out)
    node.create_subscription(Float64MultiArray if enc else UInt8MultiArray, t_in, on_plan,
                             PLAN_QOS if enc else best_effort, raw=True)
    log.info(f'plan bridge {args.mode}: {node.resolve_topic_name(t_in)} -> '
             f'{node.resolve_topic_name(t_out)}'
             + (f' ({args.encoding}, {args.link_qos})' if enc else ''))
    from rclpy.executors import ExternalShutdownException
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
