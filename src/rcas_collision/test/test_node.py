"""The collision node over real DDS: one decision per prediction, DENM requests, degraded status."""

from __future__ import annotations

import math

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from rcas_collision.node import CollisionNode
from rcas_common import ros
from rcas_common.testing import ros_context, spin_until
from rcas_common.track_map import TrackMap, default_map_path
from rcas_msgs.msg import BrakingPrediction, Cam, CollisionWarning, Denm, DenmRequest, TramState


def test_warning_denm_and_degraded():
    depot = TrackMap.from_geojson_file(default_map_path())
    lead = depot.point_at('depot_1', 600.0)
    with ros_context() as ctx:
        node = CollisionNode(context=ctx, namespace='/t_col')
        probe = Node('probe', context=ctx)
        warnings, requests, diags = [], [], []
        probe.create_subscription(CollisionWarning, '/t_col/collision/warning', warnings.append, ros.STATE_QOS)
        probe.create_subscription(DenmRequest, '/t_col/denm/request', requests.append, ros.STATE_QOS)
        probe.create_subscription(DiagnosticArray, '/diagnostics', diags.append, 10)
        st_pub = probe.create_publisher(TramState, '/t_col/state', ros.STATE_QOS)
        pr_pub = probe.create_publisher(BrakingPrediction, '/t_col/braking/prediction', ros.STATE_QOS)
        cam_pub = probe.create_publisher(Cam, '/t_col/v2x/cam_received', ros.STATE_QOS)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        ex.add_node(probe)
        assert spin_until(ex, lambda: st_pub.get_subscription_count() and pr_pub.get_subscription_count()
                          and cam_pub.get_subscription_count())
        t0 = 1000.0
        cam = Cam()
        cam.header.stamp = ros.to_stamp(t0)
        cam.station_id, cam.latitude_deg, cam.longitude_deg = 2, lead.latitude_deg, lead.longitude_deg
        cam.heading_deg, cam.speed_mps, cam.vehicle_length_m = lead.heading_deg, 0.0, 15.1
        cam_pub.publish(cam)
        assert spin_until(ex, lambda: 2 in node.others)

        def tick(t, s, v, d_br, valid=True):
            st = TramState()
            st.header.stamp = ros.to_stamp(t)
            st.track_id, st.s_m, st.speed_mps, st.direction, st.valid = 'depot_1', s, v, 1, valid
            st.status = '' if valid else 'position uncertainty 11.0 m > 10.0 m'
            pr = BrakingPrediction()
            pr.header = st.header
            pr.stopping_distance_m, pr.valid = d_br, valid
            st_pub.publish(st)
            assert spin_until(ex, lambda: (st.header.stamp.sec, st.header.stamp.nanosec) in node.states)
            pr_pub.publish(pr)
            n = len(warnings)
            assert spin_until(ex, lambda: len(warnings) > n)
            return warnings[-1]

        w = tick(t0 + 0.1, 500.0, 10.0, 30.0)
        assert w.level == CollisionWarning.LEVEL_NONE and w.judged
        assert w.gap_m == pytest.approx(84.9, abs=0.01) and w.margin_m == pytest.approx(84.9 - 30.0 - 10.0 - 1.0, abs=0.01)  # 1 m lookahead
        w = tick(t0 + 0.2, 550.0, 10.0, 30.0)   # gap 34.9 <= 30 + 10
        assert w.level == CollisionWarning.LEVEL_WARNING and w.other_station_id == 2
        assert w.collision_type == CollisionWarning.TYPE_REAR_END
        assert w.braking_distance_m == 30.0 and w.reaction_distance_m == pytest.approx(10.0)
        assert spin_until(ex, lambda: requests and requests[-1].active)
        assert requests[-1].cause_code == 97 and requests[-1].sub_cause_code == 1
        w = tick(t0 + 0.3, 550.0, 8.0, 20.0)    # braking, the margin back a little: held
        assert w.level == CollisionWarning.LEVEL_WARNING and 'held' in w.status
        # the held warning says what it is about, judged afresh (issue 11.4)
        assert w.other_station_id == 2 and w.collision_type == CollisionWarning.TYPE_REAR_END
        assert w.gap_m == pytest.approx(34.9, abs=0.01) and math.isfinite(w.margin_m) and w.margin_m > 0.0
        cam.header.stamp = ros.to_stamp(t0 + 2.4)  # a fresh CAM (an old one would be widened)
        cam_pub.publish(cam)
        assert spin_until(ex, lambda: node.others[2].t == pytest.approx(t0 + 2.4))
        w = tick(t0 + 2.5, 550.0, 0.0, 0.0)     # stopped short of it: released, DENM cancelled
        assert w.level != CollisionWarning.LEVEL_WARNING
        assert spin_until(ex, lambda: not requests[-1].active)
        w = tick(t0 + 2.6, 550.0, 5.0, 5.0, valid=False)
        assert not w.judged and 'own state not valid' in w.status

        def degraded():
            return any(s.level == DiagnosticStatus.ERROR and s.message.startswith('degraded')
                       for d in diags for s in d.status if s.name.startswith('/t_col/collision'))

        assert spin_until(ex, degraded, timeout_s=3.0)
        node.destroy_node()
        probe.destroy_node()


def test_a_leader_whose_denm_says_it_brakes_is_judged_braking():
    depot = TrackMap.from_geojson_file(default_map_path())
    lead = depot.point_at('depot_1', 530.1)   # its rear 15 m ahead of my front at 500 m
    with ros_context() as ctx:
        node = CollisionNode(context=ctx, namespace='/t_brk')
        probe = Node('probe', context=ctx)
        warnings = []
        probe.create_subscription(CollisionWarning, '/t_brk/collision/warning', warnings.append, ros.STATE_QOS)
        st_pub = probe.create_publisher(TramState, '/t_brk/state', ros.STATE_QOS)
        pr_pub = probe.create_publisher(BrakingPrediction, '/t_brk/braking/prediction', ros.STATE_QOS)
        cam_pub = probe.create_publisher(Cam, '/t_brk/v2x/cam_received', ros.STATE_QOS)
        denm_pub = probe.create_publisher(Denm, '/t_brk/v2x/denm_received', ros.STATE_QOS)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        ex.add_node(probe)
        assert spin_until(ex, lambda: st_pub.get_subscription_count() and pr_pub.get_subscription_count()
                          and cam_pub.get_subscription_count() and denm_pub.get_subscription_count())
        t0 = 1000.0

        def tick(t):
            cam = Cam()   # the leader 15 m ahead, as fast as I am: no conflict at constant speed
            cam.header.stamp = ros.to_stamp(t)
            cam.station_id, cam.latitude_deg, cam.longitude_deg = 2, lead.latitude_deg, lead.longitude_deg
            cam.heading_deg, cam.speed_mps, cam.vehicle_length_m = lead.heading_deg, 10.0, 15.1
            cam_pub.publish(cam)
            assert spin_until(ex, lambda: node.others.get(2) is not None and node.others[2].t == t)
            st = TramState()
            st.header.stamp = ros.to_stamp(t)
            st.track_id, st.s_m, st.speed_mps, st.direction, st.valid = 'depot_1', 500.0, 10.0, 1, True
            pr = BrakingPrediction()
            pr.header, pr.stopping_distance_m, pr.valid = st.header, 30.0, True
            st_pub.publish(st)
            assert spin_until(ex, lambda: (st.header.stamp.sec, st.header.stamp.nanosec) in node.states)
            n = len(warnings)
            pr_pub.publish(pr)
            assert spin_until(ex, lambda: len(warnings) > n)
            return warnings[-1]

        w = tick(t0)
        assert w.level != CollisionWarning.LEVEL_WARNING and w.margin_m == pytest.approx(15.0, abs=0.3)
        d = Denm()   # emergency electronic brake engaged: it stops in 10^2 / (2 * 2.5) = 20 m
        d.originating_station_id, d.station_id, d.cause_code, d.sub_cause_code = 2, 2, 99, 1
        d.termination, d.reference_time, d.validity_duration_s = Denm.TERMINATION_NONE, ros.to_stamp(t0), 5.0
        denm_pub.publish(d)
        assert spin_until(ex, lambda: 2 in node.braking_until)
        w = tick(t0 + 0.1)    # I need 10 + 30 m, it stands 15 + 20 m ahead: warn, 5 m short
        assert w.level == CollisionWarning.LEVEL_WARNING and w.other_station_id == 2
        assert w.margin_m == pytest.approx(15.0 + 20.0 - 40.0, abs=0.3)
        d.termination = Denm.TERMINATION_IS_CANCELLATION
        denm_pub.publish(d)
        assert spin_until(ex, lambda: 2 not in node.braking_until)
        node.destroy_node()
        probe.destroy_node()


def test_a_tram_off_every_track_inside_the_map_is_misbehaviour():
    from pyproj import Geod
    depot = TrackMap.from_geojson_file(default_map_path())
    p = depot.point_at('depot_1', 500.0)
    with ros_context() as ctx:
        node = CollisionNode(context=ctx, namespace='/t_off')
        probe = Node('probe', context=ctx)
        cam_pub = probe.create_publisher(Cam, '/t_off/v2x/cam_received', ros.STATE_QOS)
        ex = SingleThreadedExecutor(context=ctx)
        for n in (node, probe):
            ex.add_node(n)
        assert spin_until(ex, lambda: cam_pub.get_subscription_count())
        for sid, lateral in ((5, 0.0), (6, 120.0), (7, 20_000.0)):   # on the track, off it, off the map
            lon, lat, _ = Geod(ellps='WGS84').fwd(p.longitude_deg, p.latitude_deg, p.heading_deg - 90.0, lateral)
            cam = Cam()
            cam.header.stamp = ros.to_stamp(1000.0)
            cam.station_id, cam.station_type, cam.latitude_deg, cam.longitude_deg = sid, 11, lat, lon
            cam.heading_deg, cam.speed_mps, cam.vehicle_length_m = p.heading_deg, 0.0, 15.1
            cam_pub.publish(cam)
        assert spin_until(ex, lambda: len(node.others) == 3)
        x, y = depot.to_xy(*reversed(Geod(ellps='WGS84').fwd(p.longitude_deg, p.latitude_deg,
                                                              p.heading_deg - 90.0, 120.0)[:2]))
        assert depot.covers(x, y)
        assert node.counts['misbehaviour: tram off every track'] == 1
        assert node.others[6].flag == 'tram off every track (120 m)'
        assert node.others[5].flag == '' and node.others[7].flag == ''   # beyond my map: no judgement
        for n in (node, probe):
            n.destroy_node()
