"""Incoming CAM throughput of the V2X bridge: N trams x 10 Hz over UDP multicast, measured in one run.

    . scripts/env.sh && python bench/bridge_throughput.py [--trams 10 50 100 200] [--seconds 10]
        [--security strict|off]

The bridge runs as its own process (``v2x_bridge_node``, radio udp on a private port,
``security`` strict by default: every CAM's signature and ticket checked); this process
plays N trams, each sending a CAM every 100 ms (GN + BTP-B + UPER bytes, signed with the
station's test-PKI ticket, the certificate once a second, generation times current:
signed ahead of the run, sent on schedule), and counts what the bridge publishes on
``v2x/cam_received``. The bridge's CPU share is its own user + system time over the
window (/proc), so 100 % is one core. Also prints the encode, sign and verify cost per CAM.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import multiprocessing
import os
import socket
import statistics
import subprocess
import sys
import time

import rclpy
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from diagnostic_msgs.msg import DiagnosticArray

from rcas_msgs.msg import Cam
from rcas_v2x_bridge.cam_codec import CamFields
from rcas_v2x_bridge.its import generation_delta_time
from rcas_v2x_bridge.pki import test_pki
from rcas_v2x_bridge.radio import DEFAULT_GROUP
from rcas_v2x_bridge.security import Signer, Verifier, sign
from rcas_v2x_bridge.station import cam_packet

TICK = os.sysconf('SC_CLK_TCK')


def cpu_s(pid: int) -> float:
    """User + system CPU seconds of a process and its threads."""
    fields = open(f'/proc/{pid}/stat').read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICK


CENTRE = (49.8193888, 18.2516073)     # on the bundled depot track (the bridge's default map)
SCATTERED = False                      # --screen: stations 100-1000 m around the centre


def tram_cam(station: int, t: float) -> CamFields:
    lat, lon = 49.82 + station * 1e-5, 18.25
    if SCATTERED:                      # as radio_flood's full channel: a ring of rings
        angle, dist = 2 * math.pi * (station % 97) / 97, 100.0 + 900.0 * (station % 10) / 9
        lat, lon = CENTRE[0] + dist * math.cos(angle) / 111195.0, CENTRE[1] + dist * math.sin(angle) / 71700.0
    return CamFields(station, 11, generation_delta_time(t), lat, lon, position_confidence_m=1.0,
                     heading_deg=72.0, speed_mps=10.0 + station % 7, vehicle_length_m=31.4, vehicle_width_m=2.4,
                     longitudinal_acceleration_mps2=0.0, vehicle_role=None)


def bridge_process(port: int, security: str, screen: bool) -> subprocess.Popen:
    cmd = [sys.executable, '-m', 'rcas_v2x_bridge.node', '--ros-args', '-p', 'radio:=udp',
           '-p', f'radio_port:={port}', '-p', 'station_id:=1', '-p', f'security:={security}',
           '-r', '__ns:=/bench']
    if not screen:      # every CAM takes the full path (the cost of CAMs that can matter)
        cmd += ['-p', 'ignore_off_track_m:=0.0', '-p', 'ignore_beyond_m:=0.0']
    return subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


SIGNERS: dict[int, Signer] = {}


def send_plan(plan: list[tuple[float, bytes]], port: int, report) -> None:
    """Send each packet at its monotonic due time (a child process); report (sent, worst lag)."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, socket.inet_aton('127.0.0.1'))
    sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, 1)
    sent, worst_lag = 0, 0.0
    for due, data in plan:
        left = due - time.monotonic()
        if left > 0:
            time.sleep(left)
        worst_lag = max(worst_lag, time.monotonic() - due)
        sock.sendto(data, (DEFAULT_GROUP, port))
        sent += 1
    sock.close()
    report.send((sent, worst_lag))


def measure(node: Node, got: list[int], proc: subprocess.Popen, port: int, trams: int,
            seconds: float, signed: bool, warm_up: bool = False) -> tuple[int, int, float, float]:
    """Send CAMs of ``trams`` stations at 10 Hz for ``seconds``; (sent, received, CPU %, send lag)."""
    got.clear()
    # every packet made (and signed) ahead, stamped with the time it is due: time 50 of
    # them first to know how far ahead on this machine now (its load varies)
    if signed:            # the stations' tickets first (a key pair and a certificate each)
        for i in range(trams):
            if 100 + i not in SIGNERS:
                SIGNERS[100 + i] = Signer(test_pki().ticket(100 + i))
    t_probe = time.perf_counter()
    for k in range(50):
        cam_packet(tram_cam(100 + k % trams, 1.7e9), 1.7e9, SIGNERS[100 + k % trams] if signed else None)
    per_packet = (time.perf_counter() - t_probe) / 50
    lead = 1.0 + 1.5 * trams * seconds * 10 * per_packet
    start_wall, start_mono = time.time() + lead, time.monotonic() + lead
    plan = []
    for k in range(int(seconds * 10)):
        for i in range(trams):
            offset = 0.1 * k + 0.1 * i / trams       # stations spread over the 100 ms
            t = start_wall + offset
            sid = 100 + i
            signer = SIGNERS[sid] if signed else None      # made above
            fields = tram_cam(sid, t)
            if warm_up:           # on the track: published whatever the screen
                fields = dataclasses.replace(fields, latitude_deg=CENTRE[0], longitude_deg=CENTRE[1])
            plan.append((start_mono + offset, cam_packet(fields, t, signer)))
    # a child process sends on schedule while this one serves its node (counting what the
    # bridge publishes): in one process the sender fell up to 1 s behind at 3 000/s
    results, report = multiprocessing.Pipe(duplex=False)
    sender = multiprocessing.get_context('fork').Process(target=send_plan, args=(plan, port, report))
    sender.start()
    while time.monotonic() < plan[0][0]:
        rclpy.spin_once(node, timeout_sec=0.01)
    cpu0, wall0 = cpu_s(proc.pid), time.monotonic()      # the bridge's CPU over the schedule
    while sender.is_alive():
        rclpy.spin_once(node, timeout_sec=0.01)
    cpu1, wall1 = cpu_s(proc.pid), time.monotonic()
    sent, worst_lag = results.recv()
    sender.join()
    deadline = time.monotonic() + 2.0
    while len(got) < sent and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.01)
    return sent, len(got), 100.0 * (cpu1 - cpu0) / (wall1 - wall0), worst_lag


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--trams', type=int, nargs='+', default=[10, 50, 100, 200])
    parser.add_argument('--seconds', type=float, default=10.0)
    parser.add_argument('--security', choices=('strict', 'off'), default='strict')
    parser.add_argument('--screen', action='store_true',
                        help='stations 100-1000 m around the depot track, the screen on (default: every CAM '
                             'decoded and checked)')
    ns = parser.parse_args()
    global SCATTERED
    SCATTERED = ns.screen
    signed = ns.security == 'strict'

    enc = []
    for k in range(2000):
        t0 = time.perf_counter()
        cam_packet(tram_cam(100 + k % 100, 1.7e9 + k), 1.7e9 + k)
        enc.append(time.perf_counter() - t0)
    print(f'encode one CAM frame (UPER + GN + BTP): median {statistics.median(enc) * 1e6:.0f} us, '
          f'95 % {sorted(enc)[int(0.95 * len(enc))] * 1e6:.0f} us')
    pki = test_pki()
    payload = cam_packet(tram_cam(100, 1.7e9), 1.7e9)[4:]
    for kind in ('', 'brainpool'):
        me = pki.ticket(100, kind)
        verifier = Verifier(pki.store)
        verifier.verify(sign(payload, 36, 1.7e9, me, True), 1.7e9)
        cost = {}
        for name, with_cert in (('digest', False), ('certificate', True)):
            s_t, v_t = [], []
            for k in range(300):
                t0 = time.perf_counter()
                data = sign(payload, 36, 1.7e9 + k * 0.1, me, with_cert)
                t1 = time.perf_counter()
                verifier.verify(data, 1.7e9 + k * 0.1)
                v_t.append(time.perf_counter() - t1)
                s_t.append(t1 - t0)
            cost[name] = (statistics.median(s_t) * 1e6, statistics.median(v_t) * 1e6)
        curve = 'brainpoolP256r1' if kind else 'NIST P-256'
        print(f'{curve}: sign {cost["digest"][0]:.0f} us; verify a digest-signed CAM {cost["digest"][1]:.0f} us, '
              f'a certificate-signed one {cost["certificate"][1]:.0f} us (median of 300)')

    port = 30000 + os.getpid() % 20000
    rclpy.init()
    node = Node('bridge_bench')
    got: list[int] = []
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5000, reliability=ReliabilityPolicy.RELIABLE)
    node.create_subscription(Cam, '/bench/v2x/cam_received', lambda m: got.append(m.station_id), qos)
    diags: list = []
    node.create_subscription(DiagnosticArray, '/diagnostics', lambda m: diags.extend(
        s for s in m.status if s.name.endswith('v2x_bridge: radio')), 10)
    proc = bridge_process(port, ns.security, ns.screen)
    try:
        # warm-up: until the bridge is up and its publisher matched
        deadline = time.monotonic() + 20.0
        while not got and time.monotonic() < deadline:
            measure(node, got, proc, port, 1, 0.5, signed, warm_up=True)
        if not got:
            raise SystemExit('the bridge never published a CAM')
        print(f'security {ns.security}, ' + ('stations 100-1000 m around, screen on' if ns.screen
                                             else 'every CAM decoded and checked'))
        print('| trams x 10 Hz | CAMs/s | sent | published | dropped | bridge CPU [% of one core] | '
              'CPU per CAM [us] | sender lag max [ms] |')
        print('|---|---|---|---|---|---|---|---|')
        for n in ns.trams:
            sent, received, cpu, lag = measure(node, got, proc, port, n, ns.seconds, signed)
            rate = sent / ns.seconds
            print(f'| {n} | {rate:.0f} | {sent} | {received} | {sent - received} | {cpu:.1f} | '
                  f'{cpu / 100.0 / rate * 1e6:.0f} | {lag * 1e3:.1f} |')
            if diags and sent > received:
                drops = {kv.key: kv.value for kv in diags[-1].values
                         if ('dropped' in kv.key or 'rejected' in kv.key or 'late' in kv.key) and kv.value != '0'}
                print(f'  (bridge /diagnostics: {drops})')
    finally:
        proc.terminate()
        proc.wait(timeout=10)
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
