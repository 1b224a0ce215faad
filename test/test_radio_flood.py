"""A radio flood against the live one-process graph on the UDP radio (issue 12.6).

One tram's graph runs live (wall clock) with its bridge on a private UDP multicast port; a
feeder gives it GNSS fixes of a tram standing on the depot track. Another process sends,
on the same port, 10 000 signed CAMs per second from one station, and the signed 10 Hz CAMs
of a real tram standing 60 m ahead. The estimate and the decision must keep their 10 Hz,
the real tram's CAMs must still come through promptly, and the bridge must say that it is
flooded.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from sensor_msgs.msg import NavSatFix, NavSatStatus

from rcas_bringup.tram import graph_in_process
from rcas_common import ros
from rcas_common.track_map import TrackMap, default_map_path
from rcas_msgs.msg import Cam, CollisionWarning, TramState

NS = '/tram_1'
PORT = 18947 + (ros.private_domain_id() % 500)
SENDER = textwrap.dedent('''
    import socket, sys, time
    from rcas_v2x_bridge.cam_codec import CamFields
    from rcas_v2x_bridge.its import generation_delta_time
    from rcas_v2x_bridge.pki import test_pki
    from rcas_v2x_bridge.security import Signer
    from rcas_v2x_bridge.station import cam_packet
    port, seconds, lat, lon, heading = int(sys.argv[1]), float(sys.argv[2]), *map(float, sys.argv[3:6])
    pki = test_pki()
    def cam(sid, t):
        return CamFields(sid, 11, generation_delta_time(t), lat, lon, position_confidence_m=1.0,
                         heading_deg=heading, speed_mps=0.0, vehicle_length_m=15.1, vehicle_width_m=2.48,
                         longitudinal_acceleration_mps2=0.0, vehicle_role='publicTransport')
    flooder, real = Signer(pki.ticket(666)), Signer(pki.ticket(1002))
    # fresh packets, as a real flooder sends: one per millisecond of the run, each sent 10
    # times in its millisecond (10 000/s), signed ahead (signing is slower than the flood)
    start = time.time() + 0.3 + seconds * 0.3
    flood = [cam_packet(cam(666, start + 1e-3 * k), start + 1e-3 * k, flooder) for k in range(int(seconds * 1000))]
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, socket.inet_aton('127.0.0.1'))
    s.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 1)
    dst = ('239.118.122.97', port)
    while time.time() < start:
        pass
    print('start', flush=True)
    sent = real_sent = 0; next_real = start
    while (now := time.time()) - start < seconds:
        if now >= next_real:
            s.sendto(cam_packet(cam(1002, now), now, real), dst); real_sent += 1
            next_real = max(next_real + 0.1, now + 0.05)   # a stalled sender does not burst
        packet = flood[min(int((now - start) * 1000), len(flood) - 1)]
        for k in range(50):
            s.sendto(packet, dst)
        sent += 50
        while time.time() < start + sent / 10_000.0:
            pass
    print(sent, real_sent, flush=True)
''')


def test_a_flood_from_one_station_does_not_stop_the_graph_or_hide_the_real_tram():
    track = TrackMap.from_geojson_file(default_map_path())
    me = track.point_at('depot_1', 300.0)
    ahead = track.point_at('depot_1', 360.0)
    overrides = {'v2x_bridge': ['radio:=udp', f'radio_port:={PORT}', 'security:=strict']}
    with graph_in_process(NS, None, False, overrides, ros.private_domain_id()) as (context, executor, nodes):
        probe = Node('probe', context=context)
        got: dict[str, list] = {'state': [], 'warning': [], 'cam': [], 'diag': []}
        probe.create_subscription(TramState, f'{NS}/state', lambda m: got['state'].append((time.time(), m)),
                                  ros.STATE_QOS)
        probe.create_subscription(CollisionWarning, f'{NS}/collision/warning',
                                  lambda m: got['warning'].append((time.time(), m)), ros.STATE_QOS)
        probe.create_subscription(Cam, f'{NS}/v2x/cam_received', lambda m: got['cam'].append((time.time(), m)),
                                  ros.STATE_QOS)
        probe.create_subscription(DiagnosticArray, '/diagnostics', lambda m: got['diag'].append(m), 10)
        fixes = probe.create_publisher(NavSatFix, f'{NS}/gnss/fix', ros.SENSOR_QOS)

        def fix() -> None:
            m = NavSatFix()
            m.header.stamp = probe.get_clock().now().to_msg()
            m.header.frame_id = 'gnss'
            m.status.status, m.status.service = NavSatStatus.STATUS_FIX, NavSatStatus.SERVICE_GPS
            m.latitude, m.longitude, m.altitude = me.latitude_deg, me.longitude_deg, 230.0
            m.position_covariance_type = NavSatFix.COVARIANCE_TYPE_UNKNOWN
            fixes.publish(m)
        probe.create_timer(0.1, fix)
        executor.add_node(probe)

        def spin(seconds: float) -> None:
            end = time.time() + seconds
            while time.time() < end:
                executor.spin_once(timeout_sec=0.01)
        spin(4.0)                                   # the estimate settles, CAMs of ours go out
        sender = subprocess.Popen([sys.executable, '-c', SENDER, str(PORT), '12', str(ahead.latitude_deg),
                                   str(ahead.longitude_deg), str(ahead.heading_deg)],
                                  stdout=subprocess.PIPE, text=True)
        lines: list[str] = []
        reader = threading.Thread(target=lambda: lines.extend(sender.stdout), daemon=True)
        reader.start()
        deadline = time.time() + 30.0
        while not lines and time.time() < deadline:     # the sender signs its flood ahead
            spin(0.1)
        assert lines and lines[0].strip() == 'start'
        t_flood = time.time()
        spin(13.0)
        sender.wait(timeout=10)
        reader.join(timeout=5)
        sent, real_sent = map(int, lines[1].split())
        bridge = next(n for n in nodes if n.get_name() == 'v2x_bridge')
        counts = dict(bridge.counts)
        inbox = (bridge.inbox.rate_dropped, bridge.inbox.dropped, bridge.medium.received)
        probe.destroy_node()
    window = (t_flood + 2.0, t_flood + 11.0)        # the sender's start-up and end left out
    inside = lambda key: [m for t, m in got[key] if window[0] <= t < window[1]]  # noqa: E731
    span = window[1] - window[0]
    print(f'flood: {sent} sent ({sent / 12:.0f}/s), real tram {real_sent}; inbox dropped by rate, by queue, '
          f'packets read {inbox}; '
          f'states {len(inside("state")) / span:.1f} Hz, decisions {len(inside("warning")) / span:.1f} Hz')
    assert sent / 12.0 > 8_000                       # the flood was a flood
    assert len(inside('state')) / span >= 9.5
    assert len(inside('warning')) / span >= 9.5
    assert all(s.valid for s in inside('state'))
    real = [c for c in inside('cam') if c.station_id == 1002]
    # every CAM of the real tram came through (the sender, starved of CPU beside the flood,
    # sends fewer than 10 per second on a 2-core machine)
    all_real = [c for _, c in got['cam'] if c.station_id == 1002]
    assert len(all_real) >= 0.95 * real_sent and len(real) >= 0.6 * 10 * span, str(sorted(counts.items()))
    delays = sorted(t - ros.to_sec(c.header.stamp) for t, c in got['cam'] if c.station_id == 1002
                    and window[0] <= t < window[1])
    assert delays[int(0.99 * len(delays))] < 0.1      # and promptly
    # the decision judges the real tram (standing 60 m ahead: no warning) and never the flooder
    assert all(w.judged and w.level == w.LEVEL_NONE for w in inside('warning'))
    assert {c.station_id for c in inside('cam')} <= {1002, 666}
    assert inbox[0] > 0.9 * sent                      # dropped on arrival, before any decoding
    flooded = [s for d in got['diag'] for s in d.status
               if s.name.endswith('v2x_bridge: radio') and 'radio flood' in s.message]
    assert flooded and flooded[0].level == bytes([1])      # WARN, and it says why
    assert counts.get('CAMs received', 0) >= len(real)
