"""Two trams' bridges on the simulated channel over real DDS."""

from __future__ import annotations

import math

import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter

from rcas_common import ros
from rcas_common.testing import ros_context, spin_until
from rcas_msgs.msg import Cam, Denm, DenmRequest, TramState
from rcas_v2x_bridge.node import V2xBridgeNode


def state(node, lat, lon, v):
    m = TramState()
    m.header.stamp = node.get_clock().now().to_msg()
    m.latitude_deg, m.longitude_deg, m.heading_deg, m.speed_mps = lat, lon, 72.0, v
    m.covariance = [1.0, 0, 0, 0, 0.04, 0, 0, 0, 0.01]
    m.valid = True
    return m


def test_cams_and_denms_between_two_trams():
    with ros_context() as ctx:
        a = V2xBridgeNode(context=ctx, namespace='/tram_a', parameter_overrides=[
            Parameter('station_id', value=1), Parameter('vehicle_length_m', value=31.4)])
        b = V2xBridgeNode(context=ctx, namespace='/tram_b', parameter_overrides=[
            Parameter('station_id', value=2)])
        probe = Node('probe', context=ctx)
        at_b, at_a, denm_at_b = [], [], []
        probe.create_subscription(Cam, '/tram_b/v2x/cam_received', at_b.append, ros.STATE_QOS)
        probe.create_subscription(Cam, '/tram_a/v2x/cam_received', at_a.append, ros.STATE_QOS)
        probe.create_subscription(Denm, '/tram_b/v2x/denm_received', denm_at_b.append, ros.STATE_QOS)
        sa = probe.create_publisher(TramState, '/tram_a/state', ros.STATE_QOS)
        sb = probe.create_publisher(TramState, '/tram_b/state', ros.STATE_QOS)
        req = probe.create_publisher(DenmRequest, '/tram_a/denm/request', ros.STATE_QOS)
        air = probe.create_publisher(Cam, ros.RADIO_CAM_TOPIC, ros.RADIO_QOS)
        ex = SingleThreadedExecutor(context=ctx)
        for n in (a, b, probe):
            ex.add_node(n)
        assert spin_until(ex, lambda: sa.get_subscription_count() and sb.get_subscription_count()
                          and req.get_subscription_count())
        sa.publish(state(probe, 49.8181, 18.2450, 8.0))
        sb.publish(state(probe, 49.8190, 18.2480, 0.0))
        assert spin_until(ex, lambda: at_b and at_a)
        cam = at_b[-1]
        assert cam.station_id == 1 and cam.station_type == Cam.STATION_TYPE_TRAM == 11
        assert cam.vehicle_length_m == 31.4 and cam.vehicle_role == Cam.VEHICLE_ROLE_PUBLIC_TRANSPORT
        assert cam.latitude_deg == pytest.approx(49.8181) and cam.speed_mps == 8.0
        assert cam.position_confidence_m == pytest.approx(2.0)  # 95 %: 2 sigma
        assert all(c.station_id == 2 for c in at_a)  # own CAMs are not delivered back

        # A malformed CAM on the air: rejected, counted, not delivered.
        n_b = len(at_b)
        bad = Cam()
        bad.header.stamp = probe.get_clock().now().to_msg()
        bad.station_id, bad.latitude_deg, bad.longitude_deg, bad.vehicle_length_m = 9, math.nan, 18.0, 15.0
        air.publish(bad)
        assert spin_until(ex, lambda: b.counts['CAM rejected: NaN position'] == 1)
        assert all(c.station_id != 9 for c in at_b[n_b:])

        r = DenmRequest()
        r.active, r.cause_code, r.sub_cause_code = True, Denm.CAUSE_CODE_COLLISION_RISK, 1
        r.event_latitude_deg, r.event_longitude_deg, r.validity_duration_s = 49.8181, 18.2450, 2.0
        req.publish(r)
        assert spin_until(ex, lambda: denm_at_b)
        d = denm_at_b[0]
        assert (d.originating_station_id, d.sequence_number, d.cause_code, d.sub_cause_code) == (1, 1, 97, 1)
        assert d.termination == Denm.TERMINATION_NONE
        r.active = False
        req.publish(r)
        assert spin_until(ex, lambda: denm_at_b[-1].termination == Denm.TERMINATION_IS_CANCELLATION)
        assert denm_at_b[-1].sequence_number == 1
        for n in (a, b, probe):
            n.destroy_node()
