"""Several trams' graphs live in one process, for simulation and test benches (issue 15.5).

    ./rcas trams N [--neighbours 20] [--seconds 20] [--security strict|off]

N trams, each the full graph of ``./rcas tram`` (estimator, braking, V2X bridge,
collision, driver alert; no recorder) in its own namespace ``/tram_<k>`` with its own
station id, all nodes on one executor (rclpy's EventsExecutor), sharing one loaded track
map (``load_map``), one decoded copy of each CAM and one check of each signature that
several bridges hear (``cam_codec.decode_cam``, ``security._check_signature``).

The trams stand 45 m apart on the bundled depot track, in groups of ``neighbours`` + 1:
each group on a UDP multicast port of its own (a radio channel: out of range of the
other groups), so every tram hears exactly ``neighbours`` others' signed CAMs at 10 Hz.
One feeder publishes every tram's sensors live on the wall clock: GNSS at 10 Hz
(stamped when sent), the IMU at 10 Hz, the tachograph at 2 Hz. Measured over the
window after a settling time: per tram the rate of states and of judged decisions, the
fix -> decision latency (p50 / p99 over every tram's fixes), and the process's CPU
(100 % = one core). A tram is *live* when its states and judged decisions come at
>= 9.5 Hz and its fix -> decision p99 is within one period (100 ms).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from rcas_bringup.radio_flood import fix_to_warning
from rcas_bringup.sensors import gnss_fix, imu_accel, tacho_speed
from rcas_bringup.tram import create_nodes, nodes_context
from rcas_common.testing import spin_until

SPACING_M = 45.0
START_M = 20.0
LIVE_HZ = 9.5
LIVE_P99_S = 0.1


@dataclass(frozen=True)
class FleetRun:
    trams: int
    neighbours: int
    seconds: float
    state_hz_min: float          # of the slowest tram
    judged_hz_min: float
    latency_p50_s: float         # fix -> decision, over every tram's fixes
    latency_p99_s: float
    cpu_share: float             # this process, 100 % = one core
    warnings: int                # WARNING decisions (trams standing in a queue: none expected)

    @property
    def live(self) -> bool:
        return (self.state_hz_min >= LIVE_HZ and self.judged_hz_min >= LIVE_HZ
                and self.latency_p99_s <= LIVE_P99_S)


def _radio_ports() -> int:
    """The first of this run's UDP ports (one per group), apart from other runs' on the host."""
    return 21000 + (os.getpid() % 400) * 20


def run(trams: int, neighbours: int = 20, seconds: float = 20.0, settle_s: float = 4.0,
        security: str = 'strict') -> FleetRun:
    """Run ``trams`` graphs live in this process for ``settle_s`` + ``seconds`` and measure
    the window."""
    p = _part(trams, neighbours, seconds, security, None, range(trams), None, settle_s)
    return _summary(trams, neighbours, p['span'], p['state_hz'], p['judged_hz'], p['latencies'], p['cpu'],
                    p['warned'])


def _part(trams: int, neighbours: int, seconds: float, security: str, port: int | None,
          hosted: range, window_start: float | None, settle_s: float = 4.0) -> dict[str, Any]:
    """The trams ``hosted`` of a run of ``trams``, in this process: what was measured.

    Args:
        hosted: The trams (0-based) this process runs; the others run in
            other processes on the same radio ports (:func:`run_processes`).
        window_start: Wall time the measured window starts (default: after ``settle_s``),
            the same for every process of a run.
    """
    from rclpy.node import Node

    from rcas_common import ros
    from rcas_common.track_map import default_map_path, load_map
    from rcas_msgs.msg import CollisionWarning, TramState
    from sensor_msgs.msg import Imu, NavSatFix
    from geometry_msgs.msg import TwistStamped

    if trams < 1 or neighbours < 0:
        raise ValueError('at least one tram, and no negative neighbours')
    group = neighbours + 1
    port = port or _radio_ports()
    track = load_map(default_map_path())
    if START_M + SPACING_M * (group - 1) > track.tracks['depot_1'].length_m:
        raise ValueError(f'{group} trams do not fit on the depot track {SPACING_M:.0f} m apart')
    with tempfile.TemporaryDirectory(prefix='rcas_trams_') as out_dir, \
            nodes_context(ros.private_domain_id()) as (context, executor, nodes):
        names = []
        for k in hosted:
            ns = f'/tram_{k + 1}'
            names.append(ns)
            g = k // group
            overrides = {
                'estimator': [f'station_id:={1000 + k + 1}'],
                'v2x_bridge': [f'station_id:={1000 + k + 1}', 'radio:=udp', f'radio_port:={port + g}',
                               f'security:={security}'],
                'driver_alert': [f'output_dir:={out_dir}'],
            }
            nodes += create_nodes(context, ns, None, False, overrides, False)
        feeder = Node('fleet_feeder', context=context)
        nodes.append(feeder)
        fix_pubs = [feeder.create_publisher(NavSatFix, f'{ns}/gnss/fix', ros.SENSOR_QOS) for ns in names]
        imu_pubs = [feeder.create_publisher(Imu, f'{ns}/imu/data', ros.SENSOR_QOS) for ns in names]
        tacho_pubs = [feeder.create_publisher(TwistStamped, f'{ns}/tacho/twist', ros.SENSOR_QOS) for ns in names]
        places = [track.point_at('depot_1', START_M + SPACING_M * (k % group)) for k in hosted]
        fixes: list[list[float]] = [[] for _ in names]
        states: list[list[float]] = [[] for _ in names]
        decisions: list[list[tuple[float, CollisionWarning]]] = [[] for _ in names]
        tick = [0]

        def sensors() -> None:
            t = time.time()
            for k, p in enumerate(places):
                fix_pubs[k].publish(gnss_fix(t, p.latitude_deg, p.longitude_deg, 0.5))
                imu_pubs[k].publish(imu_accel(t, 0.0, 0.05))
                if tick[0] % 5 == 0:
                    tacho_pubs[k].publish(tacho_speed(t, 0.0))
                fixes[k].append(t)
            tick[0] += 1
        feeder.create_timer(0.1, sensors)
        for k, ns in enumerate(names):
            feeder.create_subscription(TramState, f'{ns}/state',
                                       lambda m, k=k: states[k].append(time.time()), ros.STATE_QOS)
            feeder.create_subscription(CollisionWarning, f'{ns}/collision/warning',
                                       lambda m, k=k: decisions[k].append((time.time(), m)), ros.STATE_QOS)
        for n in nodes:
            executor.add_node(n)

        spin_until(executor, lambda: False, settle_s if window_start is None else window_start - time.time())
        t0, cpu0 = time.time(), time.process_time()
        spin_until(executor, lambda: False, seconds)
        t1, cpu1 = time.time(), time.process_time()
        spin_until(executor, lambda: False, 0.5)
    span = t1 - t0
    inside = lambda ts: [t for t in ts if t0 <= t < t1]  # noqa: E731
    state_hz = [len(inside(s)) / span for s in states]
    judged_hz = [sum(1 for t, w in d if t0 <= t < t1 and w.judged) / span for d in decisions]
    lat = [x for k in range(len(names))
           for x in fix_to_warning([t for t in fixes[k] if t0 <= t < t1 - 0.5], decisions[k])]
    warned = sum(1 for d in decisions for t, w in d if t0 <= t < t1 and w.level == w.LEVEL_WARNING)
    return {'span': span, 'state_hz': state_hz, 'judged_hz': judged_hz, 'latencies': lat,
            'cpu': (cpu1 - cpu0) / span, 'warned': warned}


def _summary(trams: int, neighbours: int, span: float, state_hz: list[float], judged_hz: list[float],
             latencies: list[float], cpu: float, warned: int) -> FleetRun:
    lat = np.array(latencies)
    p50, p99 = (np.percentile(lat, [50, 99]) if lat.size else (math.inf, math.inf))
    return FleetRun(trams, min(neighbours, trams - 1), span, min(state_hz), min(judged_hz), float(p50),
                    float(p99), cpu, warned)


def run_processes(trams: int, processes: int, neighbours: int = 20, seconds: float = 20.0,
                  security: str = 'strict') -> FleetRun:
    """The same run with the trams spread over ``processes`` processes (the executor of one
    process runs on one core): every process on the same radio ports, one window."""
    import subprocess

    port = _radio_ports()
    start = time.time() + 12.0 + 0.4 * trams / processes         # every graph up and settled by then
    cuts = np.linspace(0, trams, processes + 1).astype(int)
    children = [subprocess.Popen(
        [sys.executable, '-m', 'rcas_bringup.fleet', str(trams), '--neighbours', str(neighbours),
         '--seconds', str(seconds), '--security', security, '--port', str(port),
         '--hosted', f'{a}:{b}', '--window-start', repr(start), '--json'],
        stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True) for a, b in zip(cuts[:-1], cuts[1:]) if b > a]
    parts = []
    for c in children:
        out, _ = c.communicate(timeout=start - time.time() + seconds + 120)
        if c.returncode != 0:
            raise RuntimeError(f'a fleet process failed (exit {c.returncode})')
        parts.append(json.loads(out.strip().splitlines()[-1]))
    return _summary(trams, neighbours, min(p['span'] for p in parts),
                    [h for p in parts for h in p['state_hz']], [h for p in parts for h in p['judged_hz']],
                    [x for p in parts for x in p['latencies']], sum(p['cpu'] for p in parts),
                    sum(p['warned'] for p in parts))


def main(args: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('trams', type=int, nargs='+', help='number(s) of trams, one run each')
    parser.add_argument('--neighbours', type=int, default=20, help='CAM neighbours of each tram (default 20)')
    parser.add_argument('--seconds', type=float, default=20.0)
    parser.add_argument('--security', default='strict', choices=('strict', 'off'))
    parser.add_argument('--processes', type=int, default=1, help='spread the trams over this many processes')
    parser.add_argument('--port', type=int, default=None, help=argparse.SUPPRESS)
    parser.add_argument('--hosted', default=None, help=argparse.SUPPRESS)        # a:b, one process's part
    parser.add_argument('--window-start', type=float, default=None, help=argparse.SUPPRESS)
    parser.add_argument('--json', action='store_true', help=argparse.SUPPRESS)
    a = parser.parse_args(args)
    if a.json:
        lo, hi = map(int, a.hosted.split(':'))
        out = _part(a.trams[0], a.neighbours, a.seconds, a.security, a.port, range(lo, hi), a.window_start)
        print(json.dumps(out))
        return 0
    print('| trams | processes | neighbours each | slowest tram: states / judged decisions [Hz] | '
          'fix -> decision p50 / p99 [ms] | CPU [% of a core] | WARNINGs | live |')
    print('|---|---|---|---|---|---|---|---|')
    for n in a.trams:
        r = (run(n, a.neighbours, a.seconds, security=a.security) if a.processes <= 1
             else run_processes(n, a.processes, a.neighbours, a.seconds, a.security))
        print(f'| {r.trams} | {a.processes} | {r.neighbours} | {r.state_hz_min:.1f} / {r.judged_hz_min:.1f} | '
              f'{r.latency_p50_s * 1e3:.1f} / {r.latency_p99_s * 1e3:.1f} | {100 * r.cpu_share:.0f} | '
              f'{r.warnings} | {"yes" if r.live else "no"} |', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
