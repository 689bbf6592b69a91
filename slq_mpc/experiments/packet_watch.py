"""Nothing of DDS on the host's own interface: a tcpdump watch of RTPS traffic on eth0 during
a two-host run (:class:`PacketWatch`, docs/two_hosts.md)."""
from __future__ import annotations

import shutil
import subprocess
import time
from pathlib import Path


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
