"""A link emulator in user space for kernels without ``sch_netem``: one TUN device in each of
the two namespaces, and this process between them forwarding every IP packet after a delay,
dropping a fraction of them, or all of them (a partition).

Both namespaces keep their real IP/UDP stacks; only the wire is emulated, as a WAN emulator
box between two hosts would do. The impairment is read from a JSON control file
(``{"delay_ms": 10, "jitter_ms": 0, "loss_pct": 5}``; written atomically by
:meth:`slq_mpc.experiments.netns.TwoHosts.impair`) whenever its mtime changes, so any
process may change it during a run. Counters (packets and bytes forwarded and dropped per
direction) go to ``<control>.stats.json`` every 0.5 s and on exit.

Run (root)::

    python -m slq_mpc.experiments.linkemu NS_A DEV_A NS_B DEV_B CONTROL_JSON [--mtu 1500]

It prints ``ready`` once both devices exist; SIGTERM / SIGINT end it (the devices go too).
"""
from __future__ import annotations

import argparse
import ctypes
import fcntl
import heapq
import json
import os
import random
import select
import signal
import struct
import sys
import time
from pathlib import Path

TUNSETIFF = 0x400454ca
IFF_TUN = 0x0001
IFF_NO_PI = 0x1000
CLONE_NEWNET = 0x40000000


def _setns(path: str) -> None:
    libc = ctypes.CDLL(None, use_errno=True)
    fd = os.open(path, os.O_RDONLY)
    try:
        if libc.setns(fd, CLONE_NEWNET) != 0:
            err = ctypes.get_errno()
            raise OSError(err, f'setns({path}): {os.strerror(err)}')
    finally:
        os.close(fd)


def open_tun(namespace: str, device: str) -> int:
    """A TUN device ``device`` created in network namespace ``namespace``; its fd
    (non-blocking). The caller's namespace is restored."""
    home = f'/proc/{os.getpid()}/task/{os.getpid()}/ns/net'
    home_fd = os.open(home, os.O_RDONLY)
    try:
        _setns(f'/run/netns/{namespace}')
        fd = os.open('/dev/net/tun', os.O_RDWR | os.O_NONBLOCK)
        fcntl.ioctl(fd, TUNSETIFF, struct.pack('16sH22x', device.encode(), IFF_TUN | IFF_NO_PI))
    finally:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.setns(home_fd, CLONE_NEWNET)
        os.close(home_fd)
    return fd


def read_impairment(path: Path) -> dict:
    try:
        d = json.loads(path.read_text())
    except (OSError, ValueError):
        return {'delay_ms': 0.0, 'jitter_ms': 0.0, 'loss_pct': 0.0}
    return {k: float(d.get(k, 0.0)) for k in ('delay_ms', 'jitter_ms', 'loss_pct')}


class Relay:
    """Forwards packets between two fds with ``delay_ms`` (+ uniform ``jitter_ms``) and
    ``loss_pct``; one queue for both directions, ordered by due time."""

    def __init__(self, fd_a: int, fd_b: int, control: Path, seed: int = 0):
        self.fds = (fd_a, fd_b)
        self.control = Path(control)
        self.rng = random.Random(seed)
        self.imp = read_impairment(self.control)
        self._mtime = None
        self.stats = {d: dict(packets=0, bytes=0, dropped=0) for d in ('a_to_b', 'b_to_a')}
        self._queue: list = []
        self._n = 0
        self.stop = False

    def poll_control(self) -> None:
        try:
            m = self.control.stat().st_mtime_ns
        except OSError:
            return
        if m != self._mtime:
            self._mtime = m
            self.imp = read_impairment(self.control)

    def _receive(self, i: int, now: float) -> None:
        fd, out = self.fds[i], self.fds[1 - i]
        st = self.stats['a_to_b' if i == 0 else 'b_to_a']
        for _ in range(256):
            try:
                pkt = os.read(fd, 65536)
            except BlockingIOError:
                return
            st['packets'] += 1
            st['bytes'] += len(pkt)
            if self.imp['loss_pct'] > 0.0 and self.rng.random() * 100.0 < self.imp['loss_pct']:
                st['dropped'] += 1
                continue
            delay = self.imp['delay_ms']
            if self.imp['jitter_ms'] > 0.0:
                delay = max(0.0, delay + self.rng.uniform(-1.0, 1.0) * self.imp['jitter_ms'])
            if delay <= 0.0 and not self._queue:
                self._send(out, pkt)
                continue
            self._n += 1
            heapq.heappush(self._queue, (now + 1e-3 * delay, self._n, out, pkt))

    @staticmethod
    def _send(fd: int, pkt: bytes) -> None:
        try:
            os.write(fd, pkt)
        except OSError:       # device going away, or its queue full: the packet is lost
            pass

    def run(self, stats_path: Path) -> None:
        last_ctl = last_stats = 0.0
        while not self.stop:
            now = time.monotonic()
            timeout = 0.02
            if self._queue:
                timeout = min(timeout, max(0.0, self._queue[0][0] - now))
            try:
                ready, _, _ = select.select(self.fds, [], [], timeout)
            except InterruptedError:
                continue
            now = time.monotonic()
            for fd in ready:
                self._receive(self.fds.index(fd), now)
            while self._queue and self._queue[0][0] <= now:
                _, _, out, pkt = heapq.heappop(self._queue)
                self._send(out, pkt)
            if now - last_ctl > 0.02:
                self.poll_control()
                last_ctl = now
            if now - last_stats > 0.5:
                write_stats(stats_path, self.stats, self.imp)
                last_stats = now
        write_stats(stats_path, self.stats, self.imp)


def write_stats(path: Path, stats: dict, imp: dict) -> None:
    tmp = path.with_name(path.name + '.tmp')
    tmp.write_text(json.dumps(dict(stats, impairment=imp)))
    os.replace(tmp, path)


def stats_path(control: Path) -> Path:
    return Path(control).with_suffix('.stats.json')


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(prog='python -m slq_mpc.experiments.linkemu',
                                 description=__doc__.splitlines()[0])
    ap.add_argument('ns_a')
    ap.add_argument('dev_a')
    ap.add_argument('ns_b')
    ap.add_argument('dev_b')
    ap.add_argument('control', type=Path)
    ap.add_argument('--seed', type=int, default=0)
    args = ap.parse_args(argv)
    fa = open_tun(args.ns_a, args.dev_a)
    fb = open_tun(args.ns_b, args.dev_b)
    relay = Relay(fa, fb, args.control, args.seed)

    def _stop(*_):
        relay.stop = True
    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGINT, _stop)
    print('ready', flush=True)
    try:
        relay.run(stats_path(args.control))
    finally:
        os.close(fa)
        os.close(fb)
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
