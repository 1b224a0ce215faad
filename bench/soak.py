"""A live soak of one supervised tram with the incident recorder on.

    . scripts/env.sh && python bench/soak.py [--minutes 30] [--kill-every 300] [--out out/soak]

`rcas_tram --processes` runs with real-time input from this script: my tram's GNSS fixes
at 10 Hz and a tram standing 250 m ahead sending signed CAMs on the UDP radio. Each cycle
my tram stands, drives at 10 m/s towards it, brakes at 2 m/s2 when warned, stands, and
then (a GNSS outage of 3 s) is back at the start. Every `--kill-every` seconds one node
is killed with SIGKILL, in turn (estimator, braking, v2x_bridge, collision, driver_alert,
recorder). Measured: the resident memory of every process over the run (growth from the
second minute to the end), the WARNINGs given and the incident bags kept, and for each
bag a replay (`rcas_bringup.replay`) that must give again every WARNING inside it.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import NavSatFix

from rcas_bringup.bags import read_bag, read_decoded
from rcas_bringup.live import StandingTram, fix_on_track
from rcas_common import ros
from rcas_common.track_map import default_map_path, load_map
from rcas_msgs.msg import CollisionWarning

NS = '/soak'
LEADER = 1002
KILL_ORDER = ('estimator_node', 'braking_node', 'v2x_bridge_node', 'collision_node', 'driver_alert_node',
              'recorder_node')


def rss_mib(pid: int) -> float:
    try:
        for line in Path(f'/proc/{pid}/status').read_text().splitlines():
            if line.startswith('VmRSS:'):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    return 0.0


def family(pid: int) -> dict[str, int]:
    """The supervisor and its node processes (and the recorder's writer) by name."""
    out = {'supervisor': pid}
    r = subprocess.run(['ps', '-o', 'pid=,args=', '--ppid', str(pid)], capture_output=True, text=True)
    for line in r.stdout.splitlines():
        child, args = line.split(None, 1)
        name = next((k for k in KILL_ORDER if k in args), args.split()[0])
        out[name] = int(child)
        if name == 'recorder_node':
            w = subprocess.run(['ps', '-o', 'pid=', '--ppid', child], capture_output=True, text=True)
            for g in w.stdout.split():
                out['recorder writer'] = int(g)
    return out


class Cycle:
    """My tram's motion: stand 10 s at 150 m, 10 m/s towards the leader, brake 2 m/s2 once
    warned, stand 10 s, a 3 s outage, again."""

    def __init__(self) -> None:
        self.phase, self.t0, self.s_m, self.v = 'stand', time.time(), 150.0, 0.0

    def step(self, now: float, dt: float, warned: bool) -> float | None:
        """Position at `now` (None: no fix, the outage)."""
        age = now - self.t0
        if self.phase == 'stand' and age > 10.0:
            self.phase, self.t0, self.v = 'drive', now, 10.0
        elif self.phase == 'drive' and (warned or self.s_m > 380.0):
            self.phase, self.t0 = 'brake', now
        elif self.phase == 'brake':
            self.v = max(self.v - 2.0 * dt, 0.0)
            if self.v == 0.0:
                self.phase, self.t0 = 'stopped', now
        elif self.phase == 'stopped' and age > 10.0:
            self.phase, self.t0 = 'outage', now
        elif self.phase == 'outage':
            if age > 3.0:
                self.phase, self.t0, self.s_m, self.v = 'stand', now, 150.0, 0.0
            return None
        self.s_m += self.v * dt
        return self.s_m


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--minutes', type=float, default=30.0)
    parser.add_argument('--kill-every', type=float, default=300.0)
    parser.add_argument('--out', type=Path, default=Path('out/soak'))
    ns = parser.parse_args()
    out = ns.out.resolve()
    if out.exists():
        import shutil
        shutil.rmtree(out)
    out.mkdir(parents=True)
    port = 19900 + os.getpid() % 90
    domain = str(ros.private_domain_id())
    env = dict(os.environ, ROS_DOMAIN_ID=domain, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    log = open(out / 'tram.log', 'w')
    proc = subprocess.Popen([sys.executable, '-m', 'rcas_bringup.tram', '--processes', '--namespace', NS,
                             '-p', f'driver_alert.output_dir:={out}/alerts', '-p', f'recorder.output_dir:={out}/rec',
                             '-p', 'v2x_bridge.radio:=udp', '-p', f'v2x_bridge.radio_port:={port}'],
                            env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    track = load_map(default_map_path())
    leader = StandingTram(LEADER, track, 'depot_1', 400.0, port)
    os.environ['ROS_DOMAIN_ID'] = domain
    ctx = rclpy.Context()
    rclpy.init(args=[], context=ctx, domain_id=int(domain))
    probe = Node('soak_probe', context=ctx)
    fixes = probe.create_publisher(NavSatFix, f'{NS}/gnss/fix', ros.SENSOR_QOS)
    onsets: list[CollisionWarning] = []
    level = [CollisionWarning.LEVEL_NONE]

    def on_warning(w: CollisionWarning) -> None:
        if w.level == CollisionWarning.LEVEL_WARNING and level[0] != CollisionWarning.LEVEL_WARNING:
            onsets.append(w)
        level[0] = w.level
    probe.create_subscription(CollisionWarning, f'{NS}/collision/warning', on_warning, ros.STATE_QOS)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(probe)
    cycle = Cycle()
    memory: list[tuple[float, dict[str, float]]] = []
    kills: list[tuple[float, str]] = []
    t0 = time.time()
    next_fix, next_sample, next_kill = t0, t0 + 10.0, t0 + ns.kill_every
    try:
        while time.time() - t0 < ns.minutes * 60.0:
            now = time.time()
            if now >= next_fix:
                s_m = cycle.step(now, 0.1, level[0] == CollisionWarning.LEVEL_WARNING)
                if s_m is not None:
                    fixes.publish(fix_on_track(track, 'depot_1', s_m, now))
                next_fix += 0.1
            leader.tick(now)
            if now >= next_sample:
                memory.append((now - t0, {k: rss_mib(p) for k, p in family(proc.pid).items()}))
                next_sample += 10.0
            if now >= next_kill:
                exe = KILL_ORDER[len(kills) % len(KILL_ORDER)]
                pid = family(proc.pid).get(exe)
                if pid:
                    os.kill(pid, signal.SIGKILL)
                    kills.append((now - t0, exe))
                next_kill += ns.kill_every
            ex.spin_once(timeout_sec=0.005)
    finally:
        os.killpg(proc.pid, signal.SIGINT)
        proc.wait(timeout=60)
        probe.destroy_node()
        rclpy.try_shutdown(context=ctx)
        leader.close()
        log.close()
    print(f'{ns.minutes:.0f} min live, {len(kills)} nodes killed: {", ".join(f"{e} at {t:.0f} s" for t, e in kills)}')
    print(f'WARNING onsets: {len(onsets)}')
    # memory: growth of each process from the second minute to the end (a killed one restarts)
    first = next(m for t, m in memory if t >= 120.0)
    last = memory[-1][1]
    print('| process | RSS at 2 min [MiB] | at the end [MiB] | max [MiB] |')
    print('|---|---|---|---|')
    for name in sorted(last):
        peak = max(m.get(name, 0.0) for _, m in memory)
        print(f'| {name} | {first.get(name, 0.0):.0f} | {last[name]:.0f} | {peak:.0f} |')
    print(f'total: {sum(first.values()):.0f} MiB at 2 min, {sum(last.values()):.0f} MiB at the end')
    # every WARNING inside a kept window, and each window replays to its warnings
    kept = sorted((out / 'rec' / 'incidents').glob('*'))
    spans = []
    for bag in kept:
        stamps = [m.t_ns * 1e-9 for m in read_bag(bag)]
        spans.append((bag, stamps[0], stamps[-1]))
    onset_t = [ros.to_sec(w.header.stamp) for w in onsets]
    outside = [t for t in onset_t if not any(lo <= t <= hi for _, lo, hi in spans)]
    print(f'incident bags kept: {len(kept)}; WARNING onsets outside every kept window: {len(outside)}')
    reproduced = total = 0
    for bag, lo, hi in spans:
        inside = [t for t in onset_t if lo + 10.0 <= t <= hi]      # the estimate settles in the first 10 s
        if not inside:
            continue
        replay_out = out / 'replayed' / bag.name
        r = subprocess.run([sys.executable, '-m', 'rcas_bringup.replay', str(bag), '--namespace', NS,
                            '--out', str(replay_out), '-p', f'driver_alert.output_dir:={out}/replayed_alerts'],
                           capture_output=True, text=True)
        if r.returncode != 0:
            print(f'{bag.name}: replay failed: {r.stderr[-500:]}')
            continue
        again = [ros.to_sec(w.header.stamp) for w in read_decoded(replay_out).get(f'{NS}/collision/warning', [])
                 if w.level == CollisionWarning.LEVEL_WARNING]
        for t in inside:
            total += 1
            reproduced += any(abs(a - t) <= 0.3 for a in again)
    print(f'WARNING onsets replayed from the kept windows (more than 10 s into one): {reproduced} of {total} '
          f'within 0.3 s')


if __name__ == '__main__':
    main()
