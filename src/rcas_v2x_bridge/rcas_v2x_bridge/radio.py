"""Radio media for GN packets: the same bytes on each.

* :class:`UdpMulticast` -- GN packets as UDP datagrams to 239.118.122.97:8947 (as
  other stacks carry GN over IP), on loopback by default: unprivileged, and every
  bridge on the host hears every other.
* :class:`RawEthernet` -- Ethernet II frames with EtherType 0x8947 on an interface
  (an OBU's host link, or a veth pair between network namespaces); needs
  CAP_NET_RAW.

A medium runs one reader thread that hands each received packet to a callback;
with ``pcap_path`` every frame sent and received is written to a pcap as
Ethernet/0x8947, so tshark dissects it natively.
"""

from __future__ import annotations

import select
import socket
import threading
import time
from pathlib import Path
from typing import Callable

from rcas_v2x_bridge.geonet import ETHERTYPE_GN
from rcas_v2x_bridge.link import PcapWriter, ethernet_frame, gn_from_ethernet

DEFAULT_GROUP = '239.118.122.97'
DEFAULT_PORT = 8947
_PACKET_OUTGOING = 4          # sll_pkttype of a frame this host sent
_MAX_FRAME = 65535

OnPacket = Callable[[bytes, float], None]   # (GN packet, arrival time, wall clock)


RECEIVE_BUFFER_BYTES = 512 << 10


class RadioError(OSError):
    """A medium that cannot be opened (no such interface, no permission)."""


class Medium:
    """Base of the media: reader thread, pcap tap, counters."""

    name = 'medium'

    def __init__(self, source_mid: int, pcap_path: str | Path | None = None) -> None:
        self.source_mid = source_mid
        self.pcap = PcapWriter(pcap_path) if pcap_path else None
        self.sent = 0
        self.received = 0
        self.send_errors = 0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    # -- to be provided by a medium --------------------------------------------------

    def _socket(self) -> socket.socket:
        raise NotImplementedError

    def _transmit(self, gn: bytes) -> None:
        raise NotImplementedError

    def _read(self) -> tuple[bytes, int | None] | None:
        """One received GN packet and the link source address (None: ours, or not GN)."""
        raise NotImplementedError

    # -- common ----------------------------------------------------------------------

    def _tap(self, gn: bytes, mid: int) -> None:
        if self.pcap is not None:
            self.pcap.write_gn(time.time(), gn, mid)

    def send(self, gn: bytes) -> bool:
        """Transmit one GN packet; False (and counted) when the medium refused it."""
        try:
            self._transmit(gn)
        except OSError:
            self.send_errors += 1
            return False
        self.sent += 1
        self._tap(gn, self.source_mid)
        return True

    # After a burst is read the reader pauses this long, so one wake-up (and one hand-over
    # of the interpreter lock to and from the executor's thread) serves the datagrams of
    # a few ms: at 1 000 CAMs/s a wake-up per datagram cost the bridge about as much as
    # the rest of its work on a screened CAM (bench/bridge_throughput.py). The executor
    # takes packets every 20 ms; the kernel queue holds the burst meanwhile.
    batch_s = 0.005

    def start(self, on_packet: OnPacket) -> None:
        """Start the reader thread; ``on_packet`` runs in it."""
        def loop() -> None:
            sock = self._socket()
            while not self._stop.is_set():
                ready, _, _ = select.select([sock], [], [], 0.2)
                if not ready:
                    continue
                while True:                   # every datagram waiting (the socket does not block)
                    try:
                        got = self._read()
                    except BlockingIOError:
                        break
                    except OSError:
                        if self._stop.is_set():
                            return
                        break
                    if got is None:
                        continue
                    gn, mid = got
                    self.received += 1
                    self._tap(gn, mid if mid is not None else 0)
                    on_packet(gn, time.time())
                self._stop.wait(self.batch_s)

        self._thread = threading.Thread(target=loop, name=f'rcas-{self.name}', daemon=True)
        self._thread.start()

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self._socket().close()
        if self.pcap is not None:
            self.pcap.close()


class UdpMulticast(Medium):
    """GN packets as UDP datagrams to a multicast group (loopback by default)."""

    name = 'udp'

    def __init__(self, source_mid: int, group: str = DEFAULT_GROUP, port: int = DEFAULT_PORT,
                 interface_address: str = '127.0.0.1', pcap_path: str | Path | None = None) -> None:
        super().__init__(source_mid, pcap_path)
        self.destination = (group, port)
        try:
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM, socket.IPPROTO_UDP)
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEPORT, 1)   # several trams on one host
            s.bind((group, port))
            iface = socket.inet_aton(interface_address)
            s.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP, socket.inet_aton(group) + iface)
            s.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, iface)
            s.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 1)
            s.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, 1)       # one hop, like the air
            # Bounded: under a flood the kernel queue is a wait that every other station's
            # CAMs share. 4 MiB (8 MiB with the kernel's accounting, ~1 KiB per small
            # datagram) could hold about a second of a 10 000/s flood; 512 KiB holds about
            # 0.1 s of it, and still ~0.3 s of a full channel (3 000 frames/s) if the reader stalls.
            s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECEIVE_BUFFER_BYTES)
            s.setblocking(False)
        except OSError as exc:
            raise RadioError(f'cannot join {group}:{port} on {interface_address}: {exc}') from exc
        self._sock = s

    def _socket(self) -> socket.socket:
        return self._sock

    def _transmit(self, gn: bytes) -> None:
        self._sock.sendto(gn, self.destination)

    def _read(self) -> tuple[bytes, int | None] | None:
        data, _addr = self._sock.recvfrom(_MAX_FRAME)
        return data, None   # own packets are recognised by their GN source address


class RawEthernet(Medium):
    """Ethernet II frames with EtherType 0x8947 on one interface."""

    name = 'ethernet'

    def __init__(self, source_mid: int, interface: str, pcap_path: str | Path | None = None) -> None:
        super().__init__(source_mid, pcap_path)
        try:
            s = socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.htons(ETHERTYPE_GN))
            s.bind((interface, ETHERTYPE_GN))
            s.setblocking(False)
        except (OSError, AttributeError) as exc:
            raise RadioError(f'cannot open raw EtherType 0x8947 on {interface!r}: {exc}') from exc
        self.interface = interface
        self._sock = s

    def _socket(self) -> socket.socket:
        return self._sock

    def _transmit(self, gn: bytes) -> None:
        self._sock.send(ethernet_frame(gn, self.source_mid))

    def _read(self) -> tuple[bytes, int | None] | None:
        frame, addr = self._sock.recvfrom(_MAX_FRAME)
        if addr[2] == _PACKET_OUTGOING:
            return None
        try:
            gn = gn_from_ethernet(frame)
        except ValueError:
            return None
        return gn, int.from_bytes(frame[6:12], 'big')


def open_medium(kind: str, source_mid: int, interface: str = '', group: str = DEFAULT_GROUP,
                port: int = DEFAULT_PORT, pcap_path: str | None = None) -> Medium:
    """A medium by name: 'udp' (interface = local IPv4 address) or 'ethernet' (interface name)."""
    if kind == 'udp':
        return UdpMulticast(source_mid, group, port, interface or '127.0.0.1', pcap_path)
    if kind == 'ethernet':
        if not interface:
            raise RadioError('the ethernet medium needs an interface name')
        return RawEthernet(source_mid, interface, pcap_path)
    raise RadioError(f'unknown medium {kind!r} (udp, ethernet)')

