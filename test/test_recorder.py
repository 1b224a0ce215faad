"""The incident recorder on a live tram: a WARNING's window is kept as an MCAP bag, and
`rcas replay` of that bag reproduces the warning that was given."""

from __future__ import annotations

import os
import subprocess
import sys
import time

from rclpy.node import Node
from sensor_msgs.msg import NavSatFix

from rcas_bringup.bags import read_bag, read_decoded
from rcas_bringup.live import StandingTram, fix_on_track
from rcas_bringup.tram import graph_in_process
from rcas_common import ros
from rcas_common.track_map import default_map_path, load_map
from rcas_msgs.msg import CollisionWarning

NS = '/t_rec'
LEADER = 1002
WINDOW_S = 6.0


def approach_m(t: float) -> float:
    """Where the probe tram is t s after the start: 3 s standing at 200 m, then up to 10 m/s at
    1.2 m/s^2 towards the leader and a 1.5 m/s^2 stop at 390 m. (Fixes without scatter are
    taken for a slow bias, and their differences trusted: a step of the speed would be
    rejected, as no tram makes one.)"""
    v, a_up, a_down, stop = 10.0, 1.2, 1.5, 390.0
    t = max(t - 3.0, 0.0)
    t_up, d_up, d_down = v / a_up, v * v / (2.0 * a_up), v * v / (2.0 * a_down)
    t_brake = t_up + (stop - 200.0 - d_up - d_down) / v
    if t < t_up:
        return 200.0 + 0.5 * a_up * t * t
    if t < t_brake:
        return 200.0 + d_up + v * (t - t_up)
    tb = min(t - t_brake, v / a_down)
    return stop - d_down + v * tb - 0.5 * a_down * tb * tb


def test_a_warning_window_is_kept_and_replays_to_the_same_warning(tmp_path):
    track = load_map(default_map_path())
    port = 19100 + os.getpid() % 400
    leader = StandingTram(LEADER, track, 'depot_1', 400.0, port)
    rec = tmp_path / 'rec'
    overrides = {'v2x_bridge': ['radio:=udp', f'radio_port:={port}', 'security:=strict'],
                 'driver_alert': [f'output_dir:={tmp_path}'],
                 'recorder': [f'output_dir:={rec}', 'segment_s:=1.0', f'window_s:={WINDOW_S}']}
    warnings: list[tuple[float, CollisionWarning]] = []
    with graph_in_process(NS, None, False, overrides, ros.private_domain_id(), recorder=True) as (ctx, ex, nodes):
        recorder = next(n for n in nodes if n.get_name() == 'recorder')
        probe = Node('probe', context=ctx)
        fixes = probe.create_publisher(NavSatFix, f'{NS}/gnss/fix', ros.SENSOR_QOS)
        probe.create_subscription(CollisionWarning, f'{NS}/collision/warning',
                                  lambda w: warnings.append((time.time(), w)), ros.STATE_QOS)
        ex.add_node(probe)
        t0 = time.time()
        next_fix = t0
        warned_at = None
        while time.time() - t0 < 40.0 and (warned_at is None or time.time() < warned_at + WINDOW_S + 2.0):
            now = time.time()
            if now >= next_fix:
                fixes.publish(fix_on_track(track, 'depot_1', approach_m(now - t0), now))
                next_fix += 0.1
            leader.tick(now)
            ex.spin_once(timeout_sec=0.005)
            if warned_at is None:
                warned_at = next((t for t, w in warnings if w.level == CollisionWarning.LEVEL_WARNING), None)
        costs = sorted(recorder.costs_us)
        dropped, messages = recorder.dropped, recorder.messages
        ex.remove_node(probe)
        probe.destroy_node()
    leader.close()
    assert warned_at is not None
    live = next(w for _, w in warnings if w.level == CollisionWarning.LEVEL_WARNING)
    print(f'recorder: {messages} messages, {dropped} dropped, callback p99 '
          f'{costs[int(0.99 * len(costs))]:.0f} us, max {costs[-1]:.0f} us')
    assert dropped == 0 and messages > 500

    kept = sorted((rec / 'incidents').iterdir())
    assert [p.name.split('_', 1)[1] for p in kept] == [f'warning_{LEADER}'], kept
    bag = kept[0]
    stamps = [m.t_ns for m in read_bag(bag)]
    t_warn = ros.to_sec(live.header.stamp)
    assert stamps[0] * 1e-9 <= t_warn - WINDOW_S + 1.0 and stamps[-1] * 1e-9 >= t_warn + WINDOW_S - 1.0
    topics = {m.topic for m in read_bag(bag)}
    assert {f'{NS}/gnss/fix', ros.RADIO_FRAME_TOPIC, f'{NS}/collision/warning', f'{NS}/state'} <= topics

    # the kept window replays, as a user would run it, to the warning that was given
    out = tmp_path / 'replayed'
    r = subprocess.run([sys.executable, '-m', 'rcas_bringup.replay', str(bag), '--namespace', NS,
                        '--out', str(out)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    replayed = [w for w in read_decoded(out)[f'{NS}/collision/warning'] if w.level == CollisionWarning.LEVEL_WARNING]
    assert replayed, r.stderr[-2000:]
    again = replayed[0]
    print(f'live warning at {t_warn:.2f} s, gap {live.gap_m:.1f} m; replayed at '
          f'{ros.to_sec(again.header.stamp):.2f} s, gap {again.gap_m:.1f} m')
    assert again.other_station_id == LEADER
    assert abs(ros.to_sec(again.header.stamp) - t_warn) <= 0.3
    assert abs(again.gap_m - live.gap_m) <= 3.0
