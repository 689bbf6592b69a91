"""Two hosts on one machine: two Linux network namespaces joined by a veth pair, with
``tc netem`` impairments (delay, loss, partitions) on the link (docs/two_hosts.md).

The robot side (simulator, controller, monitor) runs in one namespace, the planner in the
other; the veth pair joins only these two namespaces, so nothing they send can reach the
host's own interfaces (eth0). Needs root or CAP_NET_ADMIN (:func:`unavailable_reason`).

The command builders (:func:`netem_command`, :meth:`Impairment.netem_args`) are pure and
tested without privileges; :class:`TwoHosts` runs them.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path

#: discovery modes of the namespaced processes (docs/two_hosts.md)
DISCOVERY_MODES = ('subnet', 'static')


@dataclass(frozen=True)
class Impairment:
    """What ``tc netem`` does to every packet leaving a veth end (each direction alike).

    ``delay_ms`` [ms] one way, ``jitter_ms`` [ms] uniform spread around it, ``loss_pct``
    [%] independent loss per packet; ``loss_pct = 100`` is a partition.
    """

    delay_ms: float = 0.0
    jitter_ms: float = 0.0
    loss_pct: float = 0.0
    #: netem queue length [packets]; the default 1000 would drop packets at 50 ms delay
    #: when the link carries a few thousand packets per second
    limit: int = 100000

    def __post_init__(self):
        for f in ('delay_ms', 'jitter_ms', 'loss_pct'):
            v = getattr(self, f)
            if not (v >= 0.0 and v < float('inf')):
                raise ValueError(f'Impairment.{f} must be finite and >= 0, got {v!r}')
        if self.loss_pct > 100.0:
            raise ValueError(f'Impairment.loss_pct must be <= 100, got {self.loss_pct!r}')
        if self.jitter_ms > 0.0 and self.delay_ms == 0.0:
            raise ValueError('Impairment.jitter_ms needs a delay_ms > 0')
        if int(self.limit) < 1:
            raise ValueError(f'Impairment.limit must be >= 1, got {self.limit!r}')

    def netem_args(self) -> list[str]:
        """The ``netem`` options, e.g. ``['limit', '100000', 'delay', '10ms', 'loss',
        '5%']``; only ``limit`` for no impairment (netem then passes every packet)."""
        args = ['limit', str(int(self.limit))]
        if self.delay_ms > 0.0:
            args += ['delay', f'{self.delay_ms:g}ms']
            if self.jitter_ms > 0.0:
                args += [f'{self.jitter_ms:g}ms']
        if self.loss_pct > 0.0:
            args += ['loss', f'{self.loss_pct:g}%']
        return args


PARTITION = Impairment(loss_pct=100.0)


def netem_command(namespace: str, device: str, imp: Impairment) -> list[str]:
    """``ip netns exec NS tc qdisc replace dev DEV root netem ...`` (replace: works whether
    or not a qdisc is there)."""
    return ['ip', 'netns', 'exec', namespace, 'tc', 'qdisc', 'replace', 'dev', device, 'root',
            'netem', *imp.netem_args()]


def discovery_env(mode: str, peer_address: str) -> dict:
    """The DDS discovery variables of a namespaced process: ``subnet``
    (ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET, multicast on the link) or ``static``
    (ROS_STATIC_PEERS=``peer_address``, unicast; the range stays LOCALHOST)."""
    if mode == 'subnet':
        return {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET', 'ROS_STATIC_PEERS': ''}
    if mode == 'static':
        return {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'ROS_STATIC_PEERS': peer_address}
    raise ValueError(f'discovery mode must be one of {DISCOVERY_MODES}, got {mode!r}')


def unavailable_reason() -> str | None:
    """Why namespaces cannot be used here (None if they can): no ``ip`` / ``tc``, not root
    and no CAP_NET_ADMIN, or ``ip netns add`` failing."""
    for tool in ('ip', 'tc'):
        if shutil.which(tool) is None:
            return f'{tool} (iproute2) not found'
    if not _has_net_admin():
        return 'network namespaces need root or CAP_NET_ADMIN'
    name = f'slqprobe{os.getpid()}'
    res = subprocess.run(['ip', 'netns', 'add', name], capture_output=True, text=True)
    if res.returncode != 0:
        return f'ip netns add failed: {res.stderr.strip()}'
    subprocess.run(['ip', 'netns', 'del', name], capture_output=True)
    return None


def _has_net_admin() -> bool:
    if os.geteuid() == 0:
        return True
    try:
        for line in Path('/proc/self/status').read_text().splitlines():
            if line.startswith('CapEff:'):
                return bool(int(line.split()[1], 16) >> 12 & 1)     # CAP_NET_ADMIN = 12
    except OSError:
        pass
    return False


@dataclass(frozen=True)
class Side:
    """One end of the link: namespace, veth device and its address."""

    namespace: str
    device: str
    address: str

    def prefix(self) -> list[str]:
        """Command prefix that runs a program in this namespace."""
        return ['ip', 'netns', 'exec', self.namespace]


class TwoHosts:
    """Namespaces ``slq<tag>-robot`` and ``slq<tag>-planner`` joined by a veth pair
    (10.<tag>.0.1 and .2 /24 by default: ``tag`` 0-255), ``lo`` up in both, a multicast
    route on the veth (discovery with ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET) and a netem
    qdisc on both ends. Use as a context manager: everything is deleted on exit, also after
    an error; a leftover of a killed run with the same tag is removed first."""

    def __init__(self, tag: int = 77, subnet: str | None = None):
        tag = int(tag)
        if not 0 <= tag <= 255:
            raise ValueError(f'tag must be 0-255, got {tag}')
        net = subnet or f'10.{tag}.0'
        self.robot = Side(f'slq{tag}-robot', f'slq{tag}r', f'{net}.1')
        self.planner = Side(f'slq{tag}-planner', f'slq{tag}p', f'{net}.2')
        self.impairment = Impairment()
        self._up = False

    @property
    def sides(self) -> tuple[Side, Side]:
        return self.robot, self.planner

    def __enter__(self) -> 'TwoHosts':
        self.setup()
        return self

    def __exit__(self, *exc) -> None:
        self.teardown()

    # ------------------------------------------------------------------ life cycle
    def setup(self) -> None:
        self.teardown()
        self._up = True
        try:
            for s in self.sides:
                _run(['ip', 'netns', 'add', s.namespace])
            r, p = self.robot, self.planner
            _run(['ip', 'link', 'add', r.device, 'netns', r.namespace, 'type', 'veth',
                  'peer', 'name', p.device, 'netns', p.namespace])
            for s in self.sides:
                ex = s.prefix()
                _run([*ex, 'ip', 'link', 'set', 'lo', 'up'])
                _run([*ex, 'ip', 'addr', 'add', f'{s.address}/24', 'dev', s.device])
                _run([*ex, 'ip', 'link', 'set', s.device, 'up'])
                _run([*ex, 'ip', 'link', 'set', s.device, 'multicast', 'on'])
                _run([*ex, 'ip', 'route', 'add', '224.0.0.0/4', 'dev', s.device])
            self.impair(Impairment())
        except BaseException:
            self.teardown()
            raise

    def teardown(self) -> None:
        """Delete both namespaces (the veth pair goes with them); no error if absent."""
        for s in self.sides:
            subprocess.run(['ip', 'netns', 'del', s.namespace], capture_output=True)
        self._up = False

    def exists(self) -> bool:
        out = subprocess.run(['ip', 'netns', 'list'], capture_output=True, text=True).stdout
        names = {line.split()[0] for line in out.splitlines() if line.strip()}
        return any(s.namespace in names for s in self.sides)

    # ------------------------------------------------------------------ impairments
    def impair(self, imp: Impairment) -> None:
        """Apply ``imp`` to both directions of the link."""
        for s in self.sides:
            _run(netem_command(s.namespace, s.device, imp))
        self.impairment = imp

    def partition(self) -> None:
        """Drop every packet both ways (netem loss 100 %); :meth:`heal` restores."""
        self._before_partition = self.impairment
        self.impair(PARTITION)

    def heal(self) -> None:
        self.impair(getattr(self, '_before_partition', Impairment()))

    # ------------------------------------------------------------------ measurements
    def counters(self, side: Side) -> dict:
        """Bytes and packets sent and received by ``side``'s veth end (kernel counters)."""
        out = {}
        for key in ('tx_bytes', 'rx_bytes', 'tx_packets', 'rx_packets', 'tx_dropped'):
            res = _run([*side.prefix(), 'cat', f'/sys/class/net/{side.device}/statistics/'
                        f'{key}'])
            out[key] = int(res.stdout.strip())
        return out

    def ping_ms(self, count: int = 3) -> float | None:
        """Median round-trip time robot -> planner [ms] (None if no answer)."""
        res = subprocess.run([*self.robot.prefix(), 'ping', '-c', str(count), '-i', '0.2',
                              '-W', '2', self.planner.address], capture_output=True, text=True)
        rtts = [float(w.split('=')[1]) for w in res.stdout.split() if w.startswith('time=')]
        return sorted(rtts)[len(rtts) // 2] if rtts else None


def _run(cmd: list[str]) -> subprocess.CompletedProcess:
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        raise RuntimeError(f'{" ".join(cmd)} failed ({res.returncode}): {res.stderr.strip()}')
    return res


# ---------------------------------------------------------------------- eth0 watch
def rtps_filter(domain_id: int) -> str:
    """pcap filter for DDS traffic: RTPS magic at the UDP payload start, the ports of
    domain 0 (7400-7600, as commonly firewalled) and those of ``domain_id`` (PB 7400 + DG
    250 * domain: discovery and user multicast/unicast of up to 120 participants)."""
    base = 7400 + 250 * int(domain_id)
    return (f'udp and (udp[8:4] = 0x52545053 or portrange 7400-7600 or '
            f'portrange {base}-{base + 249})')


class PacketWatch:
    """``tcpdump`` on a host interface (default eth0) for DDS traffic while it is open;
    :meth:`stop` returns the captured packet count. Needs tcpdump and root."""

    def __init__(self, pcap: Path, domain_id: int, interface: str = 'eth0'):
        self.pcap, self.interface = Path(pcap), interface
        self.filter = rtps_filter(domain_id)
        self._proc = None

    def __enter__(self) -> 'PacketWatch':
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    def start(self, timeout_s: float = 10.0) -> None:
        if shutil.which('tcpdump') is None:
            raise RuntimeError('tcpdump not found')
        self.pcap.parent.mkdir(parents=True, exist_ok=True)
        self._err = open(self.pcap.with_suffix('.log'), 'w+')
        self._proc = subprocess.Popen(['tcpdump', '-i', self.interface, '-n', '-U', '-w',
                                       str(self.pcap), self.filter], stdout=subprocess.DEVNULL,
                                      stderr=self._err)
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:     # 'listening on eth0' once the capture is open
            self._err.seek(0)
            if 'listening on' in self._err.read():
                return
            if self._proc.poll() is not None:
                break
            time.sleep(0.05)
        self._err.seek(0)
        msg = self._err.read().strip()
        self.stop()
        raise RuntimeError(f'tcpdump on {self.interface} did not start: {msg}')

    def stop(self) -> int | None:
        """Stop the capture; the number of packets captured (None if never started)."""
        if self._proc is None:
            return None
        if self._proc.poll() is None:
            self._proc.terminate()
            try:
                self._proc.wait(5)
            except subprocess.TimeoutExpired:
                self._proc.kill()
                self._proc.wait(5)
        self._proc = None
        self._err.close()
        return self.count()

    def count(self) -> int:
        if not self.pcap.exists() or self.pcap.stat().st_size == 0:
            return 0
        res = subprocess.run(['tcpdump', '-r', str(self.pcap), '-n'], capture_output=True,
                             text=True)
        return sum(1 for line in res.stdout.splitlines() if line.strip())
