"""A radio flood against one tram's live graph on the UDP radio (issue 12.6).

One tram's graph runs in this process, live (wall clock), with its bridge on a private
UDP multicast port; a probe gives it the GNSS fixes of a tram standing on the depot
track and records its outputs. Another process sends, on the same port, signed CAMs:

* ``one``: ``rate`` CAMs per second from one station 30 m beside the track (fresh ones:
  a packet per millisecond, each sent rate/1000 times in its millisecond);
* ``channel``: ``stations`` stations at 10 Hz each (a full channel: 300 x 10 Hz),
  placed 100-1000 m off the track;
* ``none``: no flood (the baseline);

and, in every mode, the 10 Hz CAMs of a real tram standing 60 m ahead on my track (with
``approach_mps``, 200 m ahead, and my tram runs towards it at that speed from the
flood's start: the driver must be warned of it as without the flood).
All of it is signed with the test PKI ahead of the run (signing is slower than the
flood) and stamped with the time it is sent.

Used by ``test/test_radio_flood.py`` and ``bench/radio_flood.py``.
"""

from __future__ import annotations

import math
import os
import struct
import subprocess
import sys
import textwrap
import threading
import time
from collections import Counter
from dataclasses import dataclass, field

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import NavSatFix, NavSatStatus

from rcas_bringup.tram import graph_in_process
from rcas_common import ros
from rcas_common.testing import spin_until
from rcas_common.track_map import default_map_path, load_map
from rcas_msgs.msg import Cam, CollisionWarning, TramState

NS = '/tram_1'
REAL_STATION = 1002
FLOOD_STATION = 666
MODES = ('none', 'one', 'channel')

SENDER = textwrap.dedent('''
    import math, socket, sys, time
    from rcas_v2x_bridge.cam_codec import CamFields
    from rcas_v2x_bridge.its import generation_delta_time
    from rcas_v2x_bridge.pki import test_pki
    from rcas_v2x_bridge.security import Signer
    from rcas_v2x_bridge.station import cam_packet
    port, mode, seconds, rate, stations = int(sys.argv[1]), sys.argv[2], float(sys.argv[3]), int(sys.argv[4]), int(sys.argv[5])
    lat, lon, heading = map(float, sys.argv[6:9])
    pki = test_pki()
    def cam(sid, t, dlat=0.0, dlon=0.0):
        return CamFields(sid, 11, generation_delta_time(t), lat + dlat, lon + dlon, position_confidence_m=1.0,
                         heading_deg=heading, speed_mps=0.0, vehicle_length_m=15.1, vehicle_width_m=2.48,
                         longitudinal_acceleration_mps2=0.0, vehicle_role='publicTransport')
    real = Signer(pki.ticket(%(real)d))
    plan = []                         # (due offset s, packet) of the flood
    # The flood is signed ahead with generation times from `start`: time 200 signatures
    # to know how far ahead on this machine, now (its load varies)
    probe_signer = Signer(pki.ticket(%(real)d))
    t_sign = time.time()
    for k in range(200):
        cam_packet(cam(%(real)d, t_sign), t_sign, probe_signer)
    per_packet_s = (time.time() - t_sign) / 200
    packets_to_sign = {'none': 0, 'one': seconds * 1000, 'channel': stations * seconds * 10}[mode]
    start = time.time() + 0.5 + 1.5 * per_packet_s * packets_to_sign
    if mode == 'one':
        flooder = Signer(pki.ticket(%(flood)d))
        # beside the track (30 m north): a valid-looking tram, never in my way
        packets = [cam_packet(cam(%(flood)d, start + 1e-3 * k, 30.0 / 111195.0), start + 1e-3 * k, flooder)
                   for k in range(int(seconds * 1000))]
        copies = max(rate // 1000, 1)
        plan = [(1e-3 * k + 1e-3 * j / copies, p) for k, p in enumerate(packets) for j in range(copies)]
    elif mode == 'channel':
        for i in range(stations):
            sid = 20000 + i
            signer = Signer(pki.ticket(sid))
            angle = 2 * math.pi * i / stations
            dist = 100.0 + 900.0 * (i %% 10) / 9
            dlat, dlon = dist * math.cos(angle) / 111195.0, dist * math.sin(angle) / 71700.0
            phase = 0.1 * i / stations
            for k in range(int(seconds * 10)):
                t = start + phase + 0.1 * k
                plan.append((phase + 0.1 * k, cam_packet(cam(sid, t, dlat, dlon), t, signer)))
        plan.sort(key=lambda x: x[0])
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, socket.inet_aton('127.0.0.1'))
    s.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 1)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 4 << 20)
    dst = ('239.118.122.97', port)
    while time.time() < start:
        pass
    # signing overran (the machine got busier): the flood's packets are that much older,
    # but the run lasts its full time from now, the real tram's CAMs with it
    start = max(start, time.time())
    print('start', flush=True)
    sent = real_sent = k = 0
    next_real = start
    while (now := time.time()) - start < seconds:
        if now >= next_real:
            s.sendto(cam_packet(cam(%(real)d, now), now, real), dst)
            real_sent += 1
            next_real = max(next_real + 0.1, now + 0.05)      # a stalled sender does not burst
        elapsed, n = now - start, 0
        while k < len(plan) and plan[k][0] <= elapsed and n < 50:
            s.sendto(plan[k][1], dst)
            k += 1
            n += 1
        sent += n
        if n == 0:
            ahead = plan[k][0] - elapsed if k < len(plan) else 0.01
            time.sleep(max(0.0, min(ahead, next_real - now, 0.002)))
    print(sent, real_sent, flush=True)
''') % {'real': REAL_STATION, 'flood': FLOOD_STATION}


def cam_station_id(raw: bytes) -> int:
    """The station_id of a serialised rcas_msgs/Cam (CDR, little endian): after the 4-byte
    encapsulation, the header's stamp (8 bytes) and frame_id (length, bytes, padding to 4)."""
    n = struct.unpack_from('<I', raw, 12)[0]
    off = 16 + n
    off += -(off - 4) % 4
    return struct.unpack_from('<I', raw, off)[0]


@dataclass
class FloodRun:
    """What one tram's graph did while flooded (rates over the run less its first 2 s)."""

    mode: str
    seconds: float
    sent: int                      # flood packets sent
    real_sent: int                 # CAMs of the real tram sent
    state_hz: float
    decision_hz: float
    states_valid: bool
    judged: bool                   # every decision judged
    not_judged: dict               # why not: status -> decisions
    warned_about: set[int]         # stations a CAUTION or WARNING named in the window
    real_received: int             # the real tram's CAMs published by the bridge (whole run)
    real_delay_p50_s: float
    real_delay_p99_s: float
    stations_published: set[int]
    packets_read: int
    rate_dropped: int
    queue_dropped: int
    superseded: int
    flood_reported: bool           # /diagnostics said "radio flood"
    diagnostic_level: int          # worst level of the bridge's status during the flood
    cpu_share: float               # this process (the whole graph) over the window, 1.0 = one core
    first_warning: CollisionWarning | None = None   # the first WARNING about the real tram
    counts: dict = field(default_factory=dict)
    fix_to_warning_s: list[float] = field(default_factory=list)   # per fix in the window (wall clock)
    ignored: dict[str, int] = field(default_factory=dict)   # CAMs the bridge's screen set aside unread


def fix_to_warning(fix_stamps: list[float], warnings: list[tuple[float, CollisionWarning]],
                   within_s: float = 0.5) -> list[float]:
    """Per fix: from its stamp to the arrival of the first decision made on a state at
    least that new (with publish_on_fix the state of that fix, else the next tick's)."""
    out, k = [], 0
    ws = sorted(((ros.to_sec(w.header.stamp), t) for t, w in warnings), key=lambda x: x[0])
    for ts in sorted(fix_stamps):
        while k < len(ws) and ws[k][0] < ts - 1e-6:
            k += 1
        later = [t for stamp, t in ws[k:k + 4] if stamp <= ts + within_s]
        if later:
            out.append(min(later) - ts)
    return out


def _fix(probe: Node, pub, lat: float, lon: float) -> float:
    m = NavSatFix()
    m.header.stamp = probe.get_clock().now().to_msg()
    m.header.frame_id = 'gnss'
    m.status.status, m.status.service = NavSatStatus.STATUS_FIX, NavSatStatus.SERVICE_GPS
    m.latitude, m.longitude, m.altitude = lat, lon, 230.0
    m.position_covariance_type = NavSatFix.COVARIANCE_TYPE_UNKNOWN
    pub.publish(m)
    return ros.to_sec(m.header.stamp)


def run(mode: str = 'one', seconds: float = 12.0, rate: int = 10_000, stations: int = 300,
        port: int | None = None, approach_mps: float = 0.0,
        estimator: tuple[str, ...] = ()) -> FloodRun:
    """Flood one tram's live graph and measure it (``estimator``: its parameter overrides)."""
    if mode not in MODES:
        raise ValueError(f'mode {mode!r} is not one of {MODES}')
    port = port or 18947 + (os.getpid() % 500)
    track = load_map(default_map_path())   # the graph's own copy
    start_s = 300.0 if approach_mps <= 0 else 200.0
    ahead = track.point_at('depot_1', start_s + (60.0 if approach_mps <= 0 else 200.0))
    moving_from: list[float] = []           # wall time my tram starts (the flood's start)

    def my_position() -> tuple[float, float]:
        s_m = start_s
        if moving_from:
            s_m = min(start_s + approach_mps * (time.time() - moving_from[0]), start_s + 400.0)
        p = track.point_at('depot_1', s_m)
        return p.latitude_deg, p.longitude_deg
    overrides = {'v2x_bridge': ['radio:=udp', f'radio_port:={port}', 'security:=strict'],
                 'estimator': list(estimator)}
    got: dict[str, list] = {'state': [], 'warning': [], 'cam': [], 'diag': [], 'fix': []}
    with graph_in_process(NS, None, False, overrides, ros.private_domain_id()) as (context, executor, nodes):
        probe = Node('flood_probe', context=context)
        stamp = lambda key: lambda m: got[key].append((time.time(), m))  # noqa: E731
        probe.create_subscription(TramState, f'{NS}/state', stamp('state'), ros.STATE_QOS)
        probe.create_subscription(CollisionWarning, f'{NS}/collision/warning', stamp('warning'), ros.STATE_QOS)
        heard: list[tuple[float, int]] = []      # (wall time, station) of every CAM published

        def on_cam(raw: bytes) -> None:
            # Raw: the probe reads the station id from the CDR bytes and deserialises only the
            # real tram's CAMs, so the observer adds little to the graph's CPU it measures.
            sid = cam_station_id(raw)
            now = time.time()
            heard.append((now, sid))
            if sid == REAL_STATION:
                got['cam'].append((now, deserialize_message(raw, Cam)))
        probe.create_subscription(Cam, f'{NS}/v2x/cam_received', on_cam, ros.CAM_QOS, raw=True)
        probe.create_subscription(DiagnosticArray, '/diagnostics', stamp('diag'), 10)
        fixes = probe.create_publisher(NavSatFix, f'{NS}/gnss/fix', ros.SENSOR_QOS)
        probe.create_timer(0.1, lambda: got['fix'].append(_fix(probe, fixes, *my_position())))
        executor.add_node(probe)

        def spin(duration: float) -> None:
            spin_until(executor, lambda: False, duration)
        spin(3.0)                                   # the estimate settles, CAMs of ours go out
        sender = subprocess.Popen(
            [sys.executable, '-c', SENDER, str(port), mode, str(seconds), str(rate), str(stations),
             str(ahead.latitude_deg), str(ahead.longitude_deg), str(ahead.heading_deg)],
            stdout=subprocess.PIPE, text=True)
        lines: list[str] = []
        reader = threading.Thread(target=lambda: lines.extend(sender.stdout), daemon=True)
        reader.start()
        deadline = time.time() + 120.0
        while not lines and time.time() < deadline:     # the sender signs ahead
            spin(0.1)
        if not lines or lines[0].strip() != 'start':
            sender.kill()
            raise RuntimeError('the flood sender did not start')
        t0 = time.time()
        moving_from.append(t0)
        cpu0 = time.process_time()
        spin(seconds)
        cpu1, t1 = time.process_time(), time.time()
        spin(1.0)
        sender.wait(timeout=30)
        reader.join(timeout=5)
        bridge = next(n for n in nodes if n.get_name() == 'v2x_bridge')
        counts = dict(bridge.counts)
        inbox = bridge.inbox
        ignored = dict(bridge.screen.ignored)
        read = bridge.medium.received
        probe.destroy_node()
    sent, real_sent = map(int, lines[1].split())
    lo, hi = t0 + 2.0, t0 + seconds - 0.5
    inside = lambda key: [m for t, m in got[key] if lo <= t < hi]  # noqa: E731
    span = hi - lo
    delays = sorted(t - ros.to_sec(c.header.stamp) for t, c in got['cam']
                    if c.station_id == REAL_STATION and lo <= t < hi)
    radio = [s for t, d in got['diag'] if lo <= t < hi + 1.0 for s in d.status if s.name.endswith('v2x_bridge: radio')]
    warned = [w for _, w in got['warning'] if w.level == w.LEVEL_WARNING and w.other_station_id == REAL_STATION]
    pick = lambda q: delays[min(int(q * len(delays)), len(delays) - 1)] if delays else math.nan  # noqa: E731
    return FloodRun(
        mode=mode, seconds=seconds, sent=sent, real_sent=real_sent,
        state_hz=len(inside('state')) / span, decision_hz=len(inside('warning')) / span,
        states_valid=all(s.valid for s in inside('state')),
        judged=all(w.judged for w in inside('warning')),
        not_judged=dict(Counter(w.status for w in inside('warning') if not w.judged)),
        warned_about={w.other_station_id for w in inside('warning') if w.level != w.LEVEL_NONE},
        real_received=sum(1 for _, c in got['cam'] if c.station_id == REAL_STATION),
        real_delay_p50_s=pick(0.5), real_delay_p99_s=pick(0.99),
        stations_published={sid for t, sid in heard if lo <= t < hi},
        packets_read=read, rate_dropped=inbox.rate_dropped, queue_dropped=inbox.dropped,
        superseded=inbox.superseded, ignored=ignored,
        flood_reported=any('radio flood' in s.message for s in radio),
        diagnostic_level=max((s.level[0] if isinstance(s.level, bytes) else int(s.level) for s in radio), default=0),
        cpu_share=(cpu1 - cpu0) / (t1 - t0), first_warning=warned[0] if warned else None, counts=counts,
        fix_to_warning_s=fix_to_warning([t for t in got['fix'] if lo <= t < hi], got['warning']))
