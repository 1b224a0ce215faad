"""Where one tram's memory goes: resident size step by step, in one process, measured in one run.

    . scripts/env.sh && python bench/memory.py [--map FILE] [--processes]

One process builds one tram's graph the way ``./rcas tram`` does (every node, the
recorder too) on the given map (default: the Ostrava network from ../shared/data, else
the bundled depot track) and prints its resident set size (VmRSS) after each step: the
interpreter, rclpy and the message types, each package's imports, the map, the nodes,
and 5 s of running. With ``--trace`` also the largest Python allocations by package
(tracemalloc, of the steps after the imports; it adds memory of its own). With ``--processes`` also the size of each node process of
``./rcas tram --processes`` after 8 s (issue 15: one process <= 150 MiB).
"""

from __future__ import annotations

import argparse
import importlib
import os
import signal
import subprocess
import sys
import time
import tracemalloc
from collections import Counter
from pathlib import Path


def rss_mib(pid: str = 'self') -> float:
    for line in Path(f'/proc/{pid}/status').read_text().splitlines():
        if line.startswith('VmRSS:'):
            return int(line.split()[1]) / 1024.0
    return float('nan')


def step(rows: list[tuple[str, float]], name: str) -> None:
    now = rss_mib()
    before = rows[-1][1] if rows else 0.0
    rows.append((name, now))
    print(f'| {name} | {now:.0f} | {now - before:+.0f} |', flush=True)


def by_package(snapshot: tracemalloc.Snapshot, top: int = 8) -> list[tuple[str, float]]:
    sizes: Counter[str] = Counter()
    for stat in snapshot.statistics('filename'):
        path = stat.traceback[0].filename
        parts = Path(path).parts
        name = next((p for p in parts if p.startswith(('rcas_', 'rclpy', 'pycrate', 'scipy', 'numpy',
                                                          'pyproj', 'cryptography', 'rosbags'))), None)
        sizes[name or Path(path).name] += stat.size
    return [(k, v / 2 ** 20) for k, v in sizes.most_common(top)]


def processes(map_file: Path, seconds: float = 8.0) -> None:
    env = dict(os.environ, ROS_DOMAIN_ID=str(100 + os.getpid() % 100), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    proc = subprocess.Popen([sys.executable, '-m', 'rcas_bringup.tram', '--processes', '--namespace', '/mem',
                             '-p', f'map_file:={map_file}', '-p', 'estimator.track_id:=',
                             '-p', 'driver_alert.output_dir:=/tmp', '-p', 'recorder.output_dir:=/tmp/rcas_mem_rec'],
                            env=env, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        time.sleep(seconds)
        out = subprocess.run(['ps', '--ppid', str(proc.pid), '-o', 'pid=,args='], capture_output=True, text=True)
        print('\n| process (--processes) | RSS [MiB] |\n|---|---|')
        print(f'| supervisor | {rss_mib(str(proc.pid)):.0f} |')
        total = rss_mib(str(proc.pid))
        for line in out.stdout.splitlines():
            pid, args = line.split(None, 1)
            name = Path(args.split()[1]).name if len(args.split()) > 1 else args
            size = rss_mib(pid)
            total += size
            print(f'| {name} | {size:.0f} |')
        print(f'| all | {total:.0f} |')
    finally:
        os.killpg(proc.pid, signal.SIGINT)
        proc.wait(timeout=30)


def main() -> None:
    from rcas_common.paths import ostrava_map_path
    from rcas_common.track_map import default_map_path

    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--map', type=Path, default=None)
    parser.add_argument('--processes', action='store_true')
    parser.add_argument('--trace', action='store_true', help='also tracemalloc (which adds its own memory)')
    a = parser.parse_args()
    map_file = a.map or (ostrava_map_path() if ostrava_map_path().exists() else default_map_path())
    print(f'map: {map_file}\n')
    print('| step (one process, all nodes) | RSS [MiB] | added [MiB] |\n|---|---|---|')
    rows: list[tuple[str, float]] = []
    step(rows, 'python, rcas_common.paths')
    import rclpy
    import rcas_msgs.msg  # noqa: F401
    from rcas_common import ros  # noqa: F401
    step(rows, 'rclpy, messages')
    for module in ('rcas_estimator.node', 'rcas_braking.node', 'rcas_v2x_bridge.node',
                   'rcas_collision.node', 'rcas_collision.alert_node', 'rcas_bringup.recorder'):
        importlib.import_module(module)
        step(rows, f'import {module}')
    import pyproj
    pyproj.CRS.from_epsg(32634)
    step(rows, 'the pyproj database')
    if a.trace:
        tracemalloc.start()
    from rcas_common.track_map import load_map
    track = load_map(map_file)
    step(rows, f'map ({track.report.tracks} tracks, {track.report.length_km:.0f} km)')
    track.corridor(100.0)
    step(rows, "the bridge's 100 m corridor raster")
    from rcas_bringup.tram import graph_in_process
    overrides = {node: [f'map_file:={map_file}'] for node in ('estimator', 'braking', 'collision', 'v2x_bridge')}
    overrides['estimator'].append('track_id:=')
    overrides['driver_alert'] = ['output_dir:=/tmp']
    overrides['recorder'] = ['output_dir:=/tmp/rcas_mem_rec']
    with graph_in_process('/mem', None, False, overrides, 100 + os.getpid() % 100, recorder=True) as (ctx, ex, nodes):
        step(rows, f'{len(nodes)} nodes created')
        end = time.time() + 5.0
        while time.time() < end:
            ex.spin_once(timeout_sec=0.1)
        step(rows, '5 s running')
        snap = tracemalloc.take_snapshot() if a.trace else None
        # the graph's own imports: scipy is not among them (the map's index is numpy)
        print(f"scipy imported by the graph: {'yes' if 'scipy' in sys.modules else 'no'}")
    if snap is not None:
        print('\n| Python allocations since the imports, by package | MiB |\n|---|---|')
        for name, mib in by_package(snap):
            print(f'| {name} | {mib:.1f} |')
    del rclpy
    if a.processes:
        processes(map_file)


if __name__ == '__main__':
    main()
