"""Two hosts on one machine: two Linux network namespaces joined by a veth pair, with
``tc netem`` impairments (delay, loss, partitions) on the link (docs/two_hosts.md).

The robot side (simulator, controller, monitor) runs in one namespace, the planner in the
other; the veth pair joins only these two namespaces, so nothing they send can reach the
host's own interfaces (eth0). Needs root or CAP_NET_ADMIN (:func:`unavailable_reason`).

The command builders (:func:`netem_command`, :meth:`Impairment.netem_args`) are pure and
tested without privileges; :class:`TwoHosts` runs them.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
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


def fastdds_profile(max_message_bytes: int = 1400) -> str:
    """A Fast DDS XML profile (for FASTRTPS_DEFAULT_PROFILES_FILE) whose only transport is
    UDPv4 with datagrams of at most ``max_message_bytes``: larger samples travel as RTPS
    fragments (DATA_FRAG) instead of IP fragments. Over a lossy link IP fragments of lost
    datagrams fill the kernel's reassembly memory (net.ipv4.ipfrag_high_thresh, 4 MB) for
    ipfrag_time (30 s), and then every fragmented datagram is dropped for seconds
    (docs/two_hosts.md). The builtin transports (shared memory too) are replaced."""
    n = int(max_message_bytes)
    if not 576 <= n <= 65500:
        raise ValueError(f'max_message_bytes must be 576-65500, got {n}')
    return f"""<?xml version="1.0" encoding="UTF-8" ?>
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>udp_no_ip_fragments</transport_id>
        <type>UDPv4</type>
        <maxMessageSize>{n}</maxMessageSize>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="slq_mpc_two_hosts" is_default_profile="true">
      <rtps>
        <userTransports><transport_id>udp_no_ip_fragments</transport_id></userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
"""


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


BACKENDS = ('auto', 'veth', 'tun')


def netem_available() -> bool:
    """Whether this kernel has ``sch_netem`` (tried on ``lo`` of a scratch namespace)."""
    name = f'slqnetem{os.getpid()}'
    if subprocess.run(['ip', 'netns', 'add', name], capture_output=True).returncode != 0:
        return False
    try:
        res = subprocess.run(['ip', 'netns', 'exec', name, 'tc', 'qdisc', 'add', 'dev', 'lo',
                              'root', 'netem', 'delay', '1ms'], capture_output=True)
        return res.returncode == 0
    finally:
        subprocess.run(['ip', 'netns', 'del', name], capture_output=True)


class TwoHosts:
    """Namespaces ``slq<tag>-robot`` and ``slq<tag>-planner`` joined by a link (10.<tag>.0.1
    and .2 /24 by default: ``tag`` 0-255), ``lo`` up in both and a multicast route on the
    link (discovery with ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET).

    The link (``backend``): ``veth``, a veth pair with a ``tc netem`` qdisc on both ends;
    ``tun``, a TUN device in each namespace and the user-space emulator
    :mod:`slq_mpc.experiments.linkemu` forwarding between them (for kernels without
    sch_netem); ``auto``: veth where netem exists, else tun. ``mtu`` [bytes] of the link.

    Use as a context manager: everything is deleted on exit, also after an error; a leftover
    of a killed run with the same tag is removed first. ``work_dir`` holds the emulator's
    control and counter files (tun).
    """

    def __init__(self, tag: int = 77, backend: str = 'auto', work_dir: Path | None = None,
                 mtu: int = 1500):
        tag = int(tag)
        if not 0 <= tag <= 255:
            raise ValueError(f'tag must be 0-255, got {tag}')
        if backend not in BACKENDS:
            raise ValueError(f'backend must be one of {BACKENDS}, got {backend!r}')
        net = f'10.{tag}.0'
        self.tag, self.mtu = tag, int(mtu)
        self.robot = Side(f'slq{tag}-robot', f'slq{tag}r', f'{net}.1')
        self.planner = Side(f'slq{tag}-planner', f'slq{tag}p', f'{net}.2')
        self.requested_backend = backend
        self.backend = backend
        self.work_dir = Path(work_dir or f'/tmp/slq-two-hosts-{tag}')
        self.control = self.work_dir / 'impairment.json'
        self.impairment = Impairment()
        self._relay = None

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
        if self.requested_backend == 'auto':
            self.backend = 'veth' if netem_available() else 'tun'
        try:
            for s in self.sides:
                _run(['ip', 'netns', 'add', s.namespace])
            if self.backend == 'veth':
                r, p = self.robot, self.planner
                _run(['ip', 'link', 'add', r.device, 'netns', r.namespace, 'type', 'veth',
                      'peer', 'name', p.device, 'netns', p.namespace])
            else:
                self._start_relay()
            for s in self.sides:
                ex = s.prefix()
                _run([*ex, 'ip', 'link', 'set', 'lo', 'up'])
                _run([*ex, 'ip', 'addr', 'add', f'{s.address}/24', 'dev', s.device])
                _run([*ex, 'ip', 'link', 'set', s.device, 'mtu', str(self.mtu), 'multicast',
                      'on', 'up'])
                _run([*ex, 'ip', 'route', 'add', '224.0.0.0/4', 'dev', s.device])
            self.impair(Impairment())
        except BaseException:
            self.teardown()
            raise

    def _start_relay(self) -> None:
        self.work_dir.mkdir(parents=True, exist_ok=True)
        self._write_control(Impairment())
        r, p = self.robot, self.planner
        self._relay = subprocess.Popen(
            [sys.executable, '-m', 'slq_mpc.experiments.linkemu', r.namespace, r.device,
             p.namespace, p.device, str(self.control)], stdout=subprocess.PIPE,
            stderr=subprocess.PIPE, text=True, env=_env_with_package())
        line = self._relay.stdout.readline()
        if line.strip() != 'ready':
            try:
                self._relay.wait(2)
                err = self._relay.stderr.read()
            except subprocess.TimeoutExpired:
                err = ''
            raise RuntimeError(f'link emulator did not start: {line} {err}'.strip())

    def teardown(self) -> None:
        """Stop the emulator and delete both namespaces (the devices go with them); no error
        if absent."""
        if self._relay is not None:
            if self._relay.poll() is None:
                self._relay.terminate()
                try:
                    self._relay.wait(5)
                except subprocess.TimeoutExpired:
                    self._relay.kill()
                    self._relay.wait(5)
            self._relay = None
        for s in self.sides:
            subprocess.run(['ip', 'netns', 'del', s.namespace], capture_output=True)

    def exists(self) -> bool:
        out = subprocess.run(['ip', 'netns', 'list'], capture_output=True, text=True).stdout
        names = {line.split()[0] for line in out.splitlines() if line.strip()}
        return any(s.namespace in names for s in self.sides)

    # ------------------------------------------------------------------ impairments
    def impair(self, imp: Impairment) -> None:
        """Apply ``imp`` to both directions of the link."""
        if self.backend == 'veth':
            for s in self.sides:
                _run(netem_command(s.namespace, s.device, imp))
        else:
            self._write_control(imp)
        self.impairment = imp

    def _write_control(self, imp: Impairment) -> None:
        self.control.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.control.with_name(self.control.name + '.tmp')
        tmp.write_text(json.dumps({'delay_ms': imp.delay_ms, 'jitter_ms': imp.jitter_ms,
                                   'loss_pct': imp.loss_pct}))
        os.replace(tmp, self.control)

    def partition(self) -> None:
        """Drop every packet both ways (loss 100 %); :meth:`heal` restores."""
        self._before_partition = self.impairment
        self.impair(PARTITION)

    def heal(self) -> None:
        self.impair(getattr(self, '_before_partition', Impairment()))

    # ------------------------------------------------------------------ measurements
    def counters(self, side: Side) -> dict:
        """Bytes and packets sent and received by ``side``'s end of the link (kernel
        counters of its device)."""
        out = {}
        for key in ('tx_bytes', 'rx_bytes', 'tx_packets', 'rx_packets'):
            res = _run([*side.prefix(), 'cat', f'/sys/class/net/{side.device}/statistics/'
                        f'{key}'])
            out[key] = int(res.stdout.strip())
        return out


def _env_with_package() -> dict:
    """This environment with this package's directory first on PYTHONPATH (the emulator
    runs as ``python -m``, also from a caller that found the package some other way)."""
    root = str(Path(__file__).resolve().parents[2])
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join([root] + [p for p in env.get('PYTHONPATH', '').split(
        os.pathsep) if p])
    return env


def _run(cmd: list[str]) -> subprocess.CompletedProcess:
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        raise RuntimeError(f'{" ".join(cmd)} failed ({res.returncode}): {res.stderr.strip()}')
    return res
