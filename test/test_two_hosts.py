"""Two hosts: the planner in one network namespace, the robot side in another
(slq_mpc.experiments.netns, slq_mpc.experiments.linkemu, ``slq-mpc bench network``).

Fast tests (no privileges, no ROS): the netem and pcap command building, the discovery
variables, the user-space link emulator on socket pairs, and the bench's summaries. The
closed-loop test (slow, ros; root or CAP_NET_ADMIN) runs experiment B across the two
namespaces with a 3 s partition in the middle of the motion and checks what the robot does
and that no DDS packet appears on the host's eth0.
"""
import json
import os
import shutil
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from slq_mpc.bench import network as bn
from slq_mpc.experiments import netns, packet_watch
from slq_mpc.experiments import network_metrics as nm
from slq_mpc.experiments.linkemu import Relay, read_impairment

ROOT = Path(__file__).resolve().parents[1]


# ----------------------------------------------------------------------------- commands
def test_netem_command_for_each_condition():
    assert netns.netem_command('ns', 'dev0', netns.Impairment()) == [
        'ip', 'netns', 'exec', 'ns', 'tc', 'qdisc', 'replace', 'dev', 'dev0', 'root',
        'netem', 'limit', '100000']
    assert netns.Impairment(delay_ms=10).netem_args()[2:] == ['delay', '10ms']
    assert netns.Impairment(delay_ms=50, jitter_ms=5).netem_args()[2:] == ['delay', '50ms',
                                                                           '5ms']
    assert netns.Impairment(loss_pct=5).netem_args()[2:] == ['loss', '5%']
    assert netns.PARTITION.netem_args()[2:] == ['loss', '100%']
    assert bn.CONDITIONS['partition3'].partition_s == 3.0


@pytest.mark.parametrize('kwargs, field', [
    (dict(delay_ms=-1.0), 'delay_ms'), (dict(loss_pct=101.0), 'loss_pct'),
    (dict(loss_pct=float('nan')), 'loss_pct'), (dict(jitter_ms=2.0), 'jitter_ms'),
    (dict(limit=0), 'limit')])
def test_impairment_rejects_bad_values_naming_the_field(kwargs, field):
    with pytest.raises(ValueError, match=field):
        netns.Impairment(**kwargs)


def test_discovery_env_is_explicit_per_mode():
    assert netns.discovery_env('subnet', '10.1.0.2') == {
        'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET', 'ROS_STATIC_PEERS': ''}
    assert netns.discovery_env('static', '10.1.0.2') == {
        'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'ROS_STATIC_PEERS': '10.1.0.2'}
    with pytest.raises(ValueError, match='discovery mode'):
        netns.discovery_env('any', '10.1.0.2')


def test_bench_requires_an_explicit_discovery_option(capsys):
    with pytest.raises(SystemExit):
        bn._parser().parse_args(['--conditions', 'none'])
    assert '--discovery' in capsys.readouterr().err


def test_rtps_filter_covers_the_domain_ports():
    # DDS port mapping: PB 7400 + DG 250 * domain (discovery multicast), +10 and up unicast
    f = packet_watch.rtps_filter(78)
    assert 'udp[8:4] = 0x52545053' in f                  # 'RTPS'
    assert 'portrange 7400-7600' in f
    assert f'portrange {7400 + 250 * 78}-{7400 + 250 * 78 + 249}' in f
    if shutil.which('tcpdump'):                           # the expression compiles
        res = subprocess.run(['tcpdump', '-d', f], capture_output=True, text=True)
        assert res.returncode == 0, res.stderr


def test_two_hosts_names_fit_the_kernel_limits():
    th = netns.TwoHosts(255, backend='tun')
    for s in th.sides:
        assert len(s.device) <= 15                        # IFNAMSIZ - 1
    assert th.robot.address == '10.255.0.1' and th.planner.address == '10.255.0.2'
    assert th.planner.prefix() == ['ip', 'netns', 'exec', 'slq255-planner']
    with pytest.raises(ValueError, match='tag'):
        netns.TwoHosts(256)
    with pytest.raises(ValueError, match='backend'):
        netns.TwoHosts(1, backend='wifi')


# ----------------------------------------------------------------------------- emulator
def _relay(tmp_path, imp: dict):
    ctl = tmp_path / 'imp.json'
    ctl.write_text(json.dumps(imp))
    a_host, a_relay = socket.socketpair(socket.AF_UNIX, socket.SOCK_DGRAM)
    b_host, b_relay = socket.socketpair(socket.AF_UNIX, socket.SOCK_DGRAM)
    for s in (a_relay, b_relay):
        s.setblocking(False)
    relay = Relay(a_relay.fileno(), b_relay.fileno(), ctl, seed=3)
    th = threading.Thread(target=relay.run, args=(tmp_path / 'stats.json',), daemon=True)
    th.start()
    return relay, th, (a_host, b_host), (a_relay, b_relay)


def _close(relay, th, *pairs):
    relay.stop = True
    th.join(2)
    for pair in pairs:
        for s in pair:
            s.close()


def test_link_emulator_delays_every_packet_both_ways(tmp_path):
    relay, th, (a, b), rel = _relay(tmp_path, {'delay_ms': 30})
    try:
        b.settimeout(2.0)
        a.settimeout(2.0)
        t0 = time.monotonic()
        a.send(b'ping')
        assert b.recv(100) == b'ping'
        t1 = time.monotonic()
        b.send(b'pong')
        assert a.recv(100) == b'pong'
        t2 = time.monotonic()
        assert 0.028 <= t1 - t0 < 0.5 and 0.028 <= t2 - t1 < 0.5
    finally:
        _close(relay, th, (a, b), rel)
    stats = json.loads((tmp_path / 'stats.json').read_text())
    assert stats['a_to_b']['packets'] == 1 and stats['b_to_a']['bytes'] == 4


def test_link_emulator_loss_partition_and_live_control(tmp_path):
    relay, th, (a, b), rel = _relay(tmp_path, {'loss_pct': 20})
    n = 1000
    try:
        got = 0
        b.settimeout(0.01)
        for i in range(n):          # small bursts: a Unix datagram queue holds only ~10
            a.send(i.to_bytes(4, 'big'))
            if i % 5 == 4:
                try:
                    while True:
                        b.recv(10)
                        got += 1
                except socket.timeout:
                    pass
        # binomial(1000, 0.8): mean 800, sd 12.6; the relay's own count is the oracle
        assert abs(got - 800) < 60
        assert got == n - relay.stats['a_to_b']['dropped']
        # partition, written while it runs (the control file's mtime changes)
        time.sleep(0.02)
        ctl = tmp_path / 'imp.json'
        ctl.write_text(json.dumps({'loss_pct': 100}))
        os.utime(ctl, ns=(time.time_ns(), time.time_ns() + 10**9))
        time.sleep(0.2)
        assert relay.imp['loss_pct'] == 100.0
        a.send(b'lost')
        with pytest.raises(socket.timeout):
            b.recv(10)
    finally:
        _close(relay, th, (a, b), rel)
    assert read_impairment(tmp_path / 'missing.json')['loss_pct'] == 0.0


_ECHO = """
import socket, sys, time
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.bind((sys.argv[1], 47000))
s.settimeout(float(sys.argv[2]))
try:
    while True:
        data, peer = s.recvfrom(100)
        s.sendto(data, peer)
except socket.timeout:
    pass
"""
_PING = """
import socket, sys, time
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.settimeout(1.0)
rtts = []
for i in range(int(sys.argv[2])):
    t = time.monotonic()
    s.sendto(b'x', (sys.argv[1], 47000))
    try:
        s.recvfrom(100)
        rtts.append(time.monotonic() - t)
    except socket.timeout:
        pass
print(len(rtts), sorted(rtts)[len(rtts) // 2] if rtts else -1)
"""


def _udp_rtt(link, count=5):
    """(answers, median round trip [s]) of UDP echoes robot -> planner over the link."""
    echo = subprocess.Popen([*link.planner.prefix(), sys.executable, '-c', _ECHO,
                             link.planner.address, '3'])
    try:
        time.sleep(0.5)
        res = subprocess.run([*link.robot.prefix(), sys.executable, '-c', _PING,
                              link.planner.address, str(count)], capture_output=True,
                             text=True, timeout=30)
    finally:
        echo.kill()
        echo.wait()
    n, rtt = res.stdout.split()
    return int(n), float(rtt)


def test_two_hosts_link_delays_partitions_and_leaves_nothing(tmp_path):
    """Real namespaces (root): UDP crosses the link, a 25 ms one-way delay shows in the round
    trip, a partition drops everything, and teardown removes both namespaces."""
    reason = netns.unavailable_reason()
    if reason:
        pytest.skip(reason)
    with netns.TwoHosts(79, work_dir=tmp_path / 'link') as link:
        assert link.exists()
        n, rtt0 = _udp_rtt(link)
        assert n == 5 and rtt0 < 0.02
        link.impair(netns.Impairment(delay_ms=25.0))
        time.sleep(0.1)
        n, rtt = _udp_rtt(link)
        assert n == 5 and 0.05 <= rtt < 0.2, rtt
        link.partition()
        time.sleep(0.1)
        assert _udp_rtt(link, 2)[0] == 0
        link.heal()
        time.sleep(0.1)
        assert _udp_rtt(link)[0] == 5
        c = link.counters(link.robot)
        assert c['tx_packets'] >= 17 and c['rx_packets'] >= 15
    assert not netns.TwoHosts(79).exists()


# ----------------------------------------------------------------------------- summaries
def test_partition_response_from_a_command_stream():
    t = np.arange(0.0, 10.0, 0.004)                       # 250 Hz
    zero = (t >= 4.7) & (t < 7.3)                         # stops 0.7 s in, resumes 0.3 s after
    r = nm.partition_response(t, zero, 4.0, 7.0)
    assert r['zero_after_s'] == pytest.approx(0.7, abs=0.005)
    assert r['zero_until_heal'] is True
    assert r['resumed_after_heal_s'] == pytest.approx(0.3, abs=0.005)
    zero[int(6.0 / 0.004)] = False                        # one moving command mid-partition
    assert nm.partition_response(t, zero, 4.0, 7.0)['zero_until_heal'] is False
    never = nm.partition_response(t, np.zeros_like(zero), 4.0, 7.0)
    assert never['zero_after_s'] is None and never['zero_until_heal'] is None


def test_zero_intervals_and_latencies():
    t = np.array([0.0, 1.0, 2.0, 3.0, 4.0, 5.0])
    z = np.array([False, True, True, False, True, True])
    assert nm.zero_intervals(t, z) == [(1.0, 3.0), (4.0, 5.0)]
    assert nm.plan_latencies_ms({1: 10.0, 2: 10.01}, [(1, 10.002), (2, 10.015), (3, 11.0)]) \
        == pytest.approx([2.0, 5.0])
    p = nm.percentiles([1.0, 2.0, 3.0, None])
    assert p['p50'] == 2.0 and p['p100'] == 3.0
    assert nm.percentiles([])['p95'] is None


def test_safety_from_controller_log():
    log = ('[WARN] [1.0] [controller]: zero commands: no plan received\n'
           '[INFO] [2.0] [controller]: commands resumed\n'
           '[WARN] [9.0] [controller]: zero commands: plan is 1.004 s old by the end of '
           'this step (> plan_timeout_s=1.0)\n'
           '[WARN] [10.0] [controller]: zero commands: plan is 2.004 s old by the end of '
           'this step (> plan_timeout_s=1.0)\n'
           '[INFO] [12.0] [controller]: commands resumed\n')
    s = nm.safety_from_log(log)
    assert s['commands_resumed'] == 2
    assert s['zero_command_logs'] == {
        'no plan received': 1,
        'plan is # s old by the end of this step (> plan_timeout_s=#)': 2}


def test_markdown_has_one_row_per_condition():
    row = dict(condition='delay10', status='settled', final_position_error_m=0.0046,
               ee_max_deviation_mm=7.0, ee_minmax_mm=[11.0, 5.0, 0.5], replan_hz_median=70.0,
               replan_hz_p5=30.0, plan_latency_ms=dict(p50=10.5, p95=12.0, p100=20.0),
               plan_age_ms=dict(p50=40.0, p95=90.0), plan_bytes=18532.0,
               link=dict(planner_to_robot_kBps=2300.0, robot_to_planner_kBps=210.0),
               zero_command_s=0.0, eth0_dds_packets=0)
    md = nm.markdown({'conditions': [row, {'condition': 'loss5', 'error': 'x'}],
                      'backend': 'tun', 'discovery': 'subnet', 'load': 'load 1'})
    lines = md.splitlines()
    assert lines[0].count('|') == lines[1].count('|') == lines[2].count('|')
    assert '| delay10 | settled | 4.6 |' in md and '10.5/12.0/20.0' in md
    assert '| loss5 | error: x |' in md


# ----------------------------------------------------------------------------- closed loop
def _skip_reason():
    reason = netns.unavailable_reason()
    if reason:
        return reason
    if shutil.which('tcpdump') is None:
        return 'tcpdump not found (the eth0 check needs it)'
    if not Path('/sys/class/net/eth0').exists():
        return 'no eth0 on this host'
    return None


@pytest.mark.slow
@pytest.mark.ros
@pytest.mark.timeout(420)
def test_partition_across_two_hosts_stops_then_resumes(tmp_path):
    """Experiment B with the planner in another namespace; a 3 s partition 4 s after the
    goal: the commands go to zero within plan_timeout_s and stay zero, the loop resumes by
    itself after the partition and the base reaches the goal; nothing on eth0, no node
    dies, the namespaces are gone afterwards."""
    pytest.importorskip('rclpy')
    reason = _skip_reason()
    if reason:
        pytest.skip(reason)
    out = tmp_path / 'net.json'
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get('PYTHONPATH', ''))
    res = subprocess.run(
        [sys.executable, '-m', 'slq_mpc.cli', 'bench', 'network', '--discovery', 'subnet',
         '--conditions', 'partition3', '--domain-id', '78', '--max-duration', '100',
         '--stop-when-reached', '--json', str(out)],
        env=env, capture_output=True, text=True, timeout=400, cwd=tmp_path)
    assert not netns.TwoHosts(78).exists()
    assert out.exists(), res.stdout[-3000:] + res.stderr[-3000:]
    (run,) = json.loads(out.read_text())['conditions']
    assert 'error' not in run, run
    log = res.stdout[-2000:]
    assert run['eth0_dds_packets'] == 0, log
    assert run['exit_codes'] == {'simulator': 0, 'controller': 0, 'planner': 0,
                                 'plan_probe': 0}, log
    part = run['partition']
    # zero within the timeout: the last plan started before the partition did. The commands
    # are timed at their receipt by the robot-side observer, whose queue lags by up to ~1.5 s
    # on a loaded machine; the controller's own bound (zero from plan start +
    # plan_timeout_s on, in its clock) is tested exactly in test_reliability_faults.py
    assert part['zero_after_s'] is not None and \
        part['zero_after_s'] <= part['plan_timeout_s'] + 2.0, part
    assert part['zero_until_heal'] is True, part
    assert part['resumed_after_heal_s'] is not None and part['resumed_after_heal_s'] < 5.0
    assert run['status'] in ('reached', 'settled'), run['status']
    assert run['final_position_error_m'] < bn.REACHED_M
    assert any('plan_timeout_s' in k for k in run['safety']['zero_command_logs']), run['safety']
    assert run['safety']['commands_resumed'] >= 2          # after start-up, after the partition
    # the plan reached the robot host over the link: the probe saw the same plans
    assert run['replans_received'] > 100 and run['plans_published'] >= run['replans_received']
    for name, before in run['rss_kib_before'].items():
        assert run['rss_kib_after'][name] < 1.2 * before, (name, before,
                                                           run['rss_kib_after'][name])


# ----------------------------------------------------------------------------- plan bridge
def _policy(t0=1.8e9, n=21, nx=9, nu=9, seed=0):
    from slq_mpc.core.policy import Policy
    rng = np.random.default_rng(seed)
    times = t0 + np.cumsum(np.r_[0.0, rng.uniform(0.05, 0.15, n - 1)])
    return Policy(times, rng.normal(size=(n, nx)), rng.normal(size=(n, nu)),
                  rng.normal(size=(n, nu)), rng.normal(size=(n, nu, nx)))


def test_plan_bridge_round_trip_float64_exact_float32_close():
    from slq_mpc.ros.plan_bridge import pack_plan, unpack_plan
    from slq_mpc.ros.plan_message import plan_from_msg, plan_to_msg
    pol = _policy()
    ref = plan_from_msg(plan_to_msg(pol, 7))          # what the controller decodes directly
    p64, s64 = unpack_plan(pack_plan(pol, 7, 'float64'))
    assert s64 == 7
    back = plan_from_msg(plan_to_msg(p64, s64))       # the decoder re-publishes it
    for f in ('times', 'x_nom', 'u_nom', 'u_ff', 'K'):
        np.testing.assert_array_equal(getattr(back.policy, f), getattr(ref.policy, f))
    packed32 = pack_plan(pol, 7, 'float32')
    p32, _ = unpack_plan(packed32)
    assert p32.times[0] == pol.times[0]               # plan_start stays float64 (wall clock)
    np.testing.assert_allclose(p32.times - pol.times[0], pol.times - pol.times[0], atol=2e-6)
    for f in ('x_nom', 'u_nom', 'u_ff', 'K'):
        np.testing.assert_allclose(getattr(p32, f), getattr(pol, f), rtol=1e-6, atol=1e-6)
    full = len(pack_plan(pol, 7, 'float64'))
    assert len(packed32) < 0.51 * full


@pytest.mark.parametrize('mutate, match', [
    (lambda b: b[:20], 'header'), (lambda b: b'XXXX' + b[4:], 'magic'),
    (lambda b: b[:-4], 'bytes'), (lambda b: b[:5] + b'\x03' + b[6:], 'element size')])
def test_plan_bridge_rejects_malformed_packets_naming_the_field(mutate, match):
    from slq_mpc.core.errors import PolicyError
    from slq_mpc.ros.plan_bridge import pack_plan, unpack_plan
    with pytest.raises(PolicyError, match=match):
        unpack_plan(mutate(pack_plan(_policy(), 1, 'float32')))


def test_fastdds_profile_limits_datagrams():
    import xml.etree.ElementTree as ET
    ns = {'d': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}
    root = ET.fromstring(netns.fastdds_profile(1400))
    td = root.find('d:profiles/d:transport_descriptors/d:transport_descriptor', ns)
    assert td.find('d:type', ns).text == 'UDPv4'
    assert td.find('d:maxMessageSize', ns).text == '1400'
    part = root.find('d:profiles/d:participant', ns)
    assert part.get('is_default_profile') == 'true'
    assert part.find('d:rtps/d:userTransports/d:transport_id', ns).text == \
        td.find('d:transport_id', ns).text
    with pytest.raises(ValueError, match='max_message_bytes'):
        netns.fastdds_profile(100)


def test_wait_ready_until_checks_pass_then_settles(capsys):
    """The start-up wait of ``two_hosts`` and ``demo``: returns after the settle spin once all
    checks pass, prints the waiting state, raises on an exited node or after the timeout."""
    from slq_mpc.experiments.monitor import wait_ready

    class Mon:
        def __init__(self):
            self.spins = []

        def spin(self, s):
            self.spins.append(s)

    class Kids:
        run_dir = '/nowhere'

        def __init__(self, dead=()):
            self._dead = list(dead)

        def dead(self):
            return self._dead

        def log_tail(self, name):
            return f'{name} log'

    calls = []

    def checks():
        calls.append(1)
        return {'clock': len(calls) >= 3, 'planner state': True}

    mon = Mon()
    wait_ready(mon, Kids(), checks, 60.0, 2.0, 'waiting', 0.0)
    assert len(calls) == 3 and mon.spins == [0.05] * 3 + [2.0]
    assert '  waiting: clock False, planner state True' in capsys.readouterr().out
    with pytest.raises(RuntimeError, match='planner exited during start-up:\nplanner log'):
        wait_ready(Mon(), Kids(['planner']), checks, 60.0, 2.0)
    with pytest.raises(RuntimeError, match='not ready after 0 s; logs in /nowhere'):
        wait_ready(Mon(), Kids(), lambda: {'clock': False}, 0.01, 2.0)
