"""The sensor drivers feeding the live graph to a warning: my tram's receiver speaks NMEA
through a pseudo-terminal, its tachograph TCO1 frames on python-can's virtual bus, and a
tram standing 200 m ahead sends signed CAMs on the UDP radio. The graph (one process, wall
clock, as on the tram) warns when eq. 3 with the deployed margins becomes true.
"""

from __future__ import annotations

import os
import time

import can
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter

from rcas_bringup.live import StandingTram
from rcas_bringup.tram import graph_in_process
from rcas_common import ros
from rcas_common.track_map import default_map_path, load_map
from rcas_drivers.gnss_node import GnssDriverNode
from rcas_drivers.nmea import epoch_sentences
from rcas_drivers.tacho_node import TachoDriverNode
from rcas_msgs.msg import CollisionWarning, TramState

NS = '/t_drv'
LEADER = 1002
SPEED_MPS = 10.0


def test_nmea_and_can_drivers_feed_the_live_graph_to_a_warning(tmp_path):
    track = load_map(default_map_path())
    port = 19500 + os.getpid() % 400
    leader = StandingTram(LEADER, track, 'depot_1', 400.0, port)
    channel = f'rcas_drv_{os.getpid()}'
    master, slave = os.openpty()
    bus = can.Bus(interface='virtual', channel=channel)
    overrides = {'v2x_bridge': ['radio:=udp', f'radio_port:={port}', 'security:=strict'],
                 'driver_alert': [f'output_dir:={tmp_path}']}
    warnings: list[CollisionWarning] = []
    states: list[TramState] = []
    with graph_in_process(NS, None, False, overrides, ros.private_domain_id()) as (context, executor, nodes):
        gnss = GnssDriverNode(context=context, namespace=NS, parameter_overrides=[
            Parameter('port', value=os.ttyname(slave))])
        tacho = TachoDriverNode(context=context, namespace=NS, parameter_overrides=[
            Parameter('can_interface', value='virtual'), Parameter('can_channel', value=channel)])
        probe = Node('probe', context=context)
        probe.create_subscription(CollisionWarning, f'{NS}/collision/warning', warnings.append, ros.STATE_QOS)
        probe.create_subscription(TramState, f'{NS}/state', states.append, ros.STATE_QOS)
        for n in (gnss, tacho, probe):
            executor.add_node(n)
        t0 = time.time()
        next_fix = next_speed = t0
        try:
            while time.time() - t0 < 30.0 and not any(w.level == CollisionWarning.LEVEL_WARNING for w in warnings):
                now = time.time()
                moving = now - t0 > 3.0                       # 3 s standing: the estimate settles
                s_m = 200.0 + (SPEED_MPS * (now - t0 - 3.0) if moving else 0.0)
                speed = SPEED_MPS if moving else 0.0
                if now >= next_fix:                           # the receiver: 10 Hz, RTK fixed
                    p = track.point_at('depot_1', s_m)
                    for line in epoch_sentences(now, p.latitude_deg, p.longitude_deg, speed, p.heading_deg):
                        os.write(master, line.encode() + b'\r\n')
                    next_fix += 0.1
                if now >= next_speed:                         # TCO1 every 50 ms
                    bus.send(can.Message(arbitration_id=0x0CFE6CEE, is_extended_id=True,
                                         data=bytes(6) + int(speed * 3.6 * 256).to_bytes(2, 'little')))
                    next_speed += 0.05
                leader.tick(now)                              # the standing leader: 1 Hz (ETSI)
                executor.spin_once(timeout_sec=0.005)
            fixes, readings = gnss.fixes, tacho.readings
            rejected = {**gnss.assembler.rejected, **tacho.decoder.rejected}
        finally:
            for n in (gnss, tacho, probe):
                executor.remove_node(n)
                n.destroy_node()
            bus.shutdown()
            leader.close()
            os.close(master)
            os.close(slave)
    warned = [w for w in warnings if w.level == CollisionWarning.LEVEL_WARNING]
    assert warned, [w.status for w in warnings[-5:]]
    w = warned[0]
    trigger = w.braking_distance_m + w.safety_margin_m + w.reaction_distance_m + w.lookahead_distance_m
    print(f'warned at a gap of {w.gap_m:.1f} m (trigger {trigger:.1f} m) after {fixes} NMEA fixes and '
          f'{readings} TCO1 readings')
    assert w.other_station_id == LEADER
    assert -2.0 <= w.margin_m <= 0.0 and w.gap_m > w.braking_distance_m + w.reaction_distance_m
    assert w.speed_mps == pytest.approx(SPEED_MPS, abs=0.5)
    assert fixes > 100 and readings > 200 and not rejected
    moving = [st for st in states if st.valid and st.speed_mps > 5.0]
    assert moving and max(abs(st.speed_mps - SPEED_MPS) for st in moving[-10:]) < 0.5
