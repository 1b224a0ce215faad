"""Two trams' bridges exchanging real ITS-G5 bytes: over the DDS medium and over UDP
multicast on loopback, with real DDS for the ROS side."""

from __future__ import annotations

import os
from contextlib import contextmanager

import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter

from rcas_common import ros
from rcas_common.testing import ros_context, spin_until
from rcas_msgs.msg import Cam, Denm, DenmRequest, RadioFrame, TramState
from rcas_v2x_bridge.link import gn_packets
from rcas_v2x_bridge.node import V2xBridgeNode
from rcas_v2x_bridge.station import receive


def state(node, lat, lon, v):
    m = TramState()
    m.header.stamp = node.get_clock().now().to_msg()
    m.latitude_deg, m.longitude_deg, m.heading_deg, m.speed_mps = lat, lon, 72.0, v
    m.covariance = [1.0, 0, 0, 0, 0.04, 0, 0, 0, 0.01]
    m.valid = True
    return m


def keep_publishing(node, pub, lat, lon, v):
    """Publish a state now and every 0.1 s (as the estimator does): a bridge sends nothing
    from an estimate older than own_state_timeout_s."""
    pub.publish(state(node, lat, lon, v))
    node.create_timer(0.1, lambda: pub.publish(state(node, lat, lon, v)))


@contextmanager
def bridge_on_the_air(*params: Parameter):
    """One bridge (station 2, /tram_b, the DDS radio) and a probe that publishes frames on
    the air and collects the CAMs the bridge delivers: (executor, bridge, air, delivered)."""
    with ros_context() as ctx:
        b = V2xBridgeNode(context=ctx, namespace='/tram_b', parameter_overrides=[
            Parameter('station_id', value=2), Parameter('radio', value='dds'), *params])
        probe = Node('probe', context=ctx)
        got: list[Cam] = []
        probe.create_subscription(Cam, '/tram_b/v2x/cam_received', got.append, ros.STATE_QOS)
        air = probe.create_publisher(RadioFrame, ros.RADIO_FRAME_TOPIC, ros.RADIO_QOS)
        ex = SingleThreadedExecutor(context=ctx)
        for n in (b, probe):
            ex.add_node(n)
        assert spin_until(ex, lambda: air.get_subscription_count() >= 1)
        try:
            yield ex, b, air, got
        finally:
            for n in (b, probe):
                n.destroy_node()


def radio_params(radio: str, tmp_path, name: str) -> list[Parameter]:
    # A port of this test process only, so a tram graph running on the host is not heard.
    port = 20000 + os.getpid() % 20000
    return [Parameter('radio', value=radio), Parameter('radio_port', value=port),
            Parameter('pcap_path', value=str(tmp_path / f'{name}.pcap'))]


@pytest.mark.parametrize('radio', ['dds', 'udp'])
def test_cams_and_denms_between_two_trams(radio, tmp_path):
    with ros_context() as ctx:
        a = V2xBridgeNode(context=ctx, namespace='/tram_a', parameter_overrides=[
            Parameter('station_id', value=1), Parameter('vehicle_length_m', value=31.4),
            *radio_params(radio, tmp_path, 'a')])
        b = V2xBridgeNode(context=ctx, namespace='/tram_b', parameter_overrides=[
            Parameter('station_id', value=2), *radio_params(radio, tmp_path, 'b')])
        probe = Node('probe', context=ctx)
        at_b, at_a, denm_at_b = [], [], []
        probe.create_subscription(Cam, '/tram_b/v2x/cam_received', at_b.append, ros.STATE_QOS)
        probe.create_subscription(Cam, '/tram_a/v2x/cam_received', at_a.append, ros.STATE_QOS)
        probe.create_subscription(Denm, '/tram_b/v2x/denm_received', denm_at_b.append, ros.STATE_QOS)
        sa = probe.create_publisher(TramState, '/tram_a/state', ros.STATE_QOS)
        sb = probe.create_publisher(TramState, '/tram_b/state', ros.STATE_QOS)
        req = probe.create_publisher(DenmRequest, '/tram_a/denm/request', ros.STATE_QOS)
        ex = SingleThreadedExecutor(context=ctx)
        for n in (a, b, probe):
            ex.add_node(n)
        assert spin_until(ex, lambda: sa.get_subscription_count() and sb.get_subscription_count()
                          and req.get_subscription_count())
        keep_publishing(probe, sa, 49.8181, 18.2450, 8.0)
        keep_publishing(probe, sb, 49.8190, 18.2480, 0.0)
        assert spin_until(ex, lambda: at_b and at_a)
        cam = at_b[-1]
        assert cam.station_id == 1 and cam.station_type == Cam.STATION_TYPE_TRAM == 11
        assert cam.vehicle_length_m == pytest.approx(31.4)
        assert cam.vehicle_role == Cam.VEHICLE_ROLE_PUBLIC_TRANSPORT
        assert cam.latitude_deg == pytest.approx(49.8181, abs=1e-7) and cam.speed_mps == pytest.approx(8.0)
        assert cam.position_confidence_m == pytest.approx(2.0)  # 95 %: 2 sigma
        # generation time rebuilt from generationDeltaTime: at most a few ms before arrival
        assert 0.0 <= ros.to_sec(probe.get_clock().now().to_msg()) - ros.to_sec(cam.header.stamp) < 1.0
        assert all(c.station_id == 2 for c in at_a)  # own CAMs are not delivered back
        assert a.counts['own packets heard'] >= 1

        r = DenmRequest()
        r.active, r.cause_code, r.sub_cause_code = True, Denm.CAUSE_CODE_COLLISION_RISK, 1
        r.event_latitude_deg, r.event_longitude_deg, r.validity_duration_s = 49.8181, 18.2450, 2.0
        req.publish(r)
        assert spin_until(ex, lambda: denm_at_b)
        d = denm_at_b[0]
        assert (d.originating_station_id, d.sequence_number, d.cause_code, d.sub_cause_code) == (1, 1, 97, 1)
        assert d.termination == Denm.TERMINATION_NONE and d.validity_duration_s == 2.0
        r.active = False
        req.publish(r)
        assert spin_until(ex, lambda: denm_at_b[-1].termination == Denm.TERMINATION_IS_CANCELLATION)
        assert denm_at_b[-1].sequence_number == 1
        for n in (a, b, probe):
            n.destroy_node()
    if radio == 'udp':
        # the pcap of tram a holds what it sent and heard, as Ethernet/0x8947 frames
        decoded = [receive(gn) for _, gn in gn_packets(tmp_path / 'a.pcap') if isinstance(gn, bytes)]
        assert any(x.cam is not None and x.cam.station_id == 1 for x in decoded)
        assert any(x.denm is not None and x.denm.station_id == 1 for x in decoded)
        assert any(x.cam is not None and x.cam.station_id == 2 for x in decoded)


def test_malformed_frames_on_the_air_are_rejected_counted_and_not_published():
    with bridge_on_the_air() as (ex, b, air, got):
        for data in (b'', b'\x01\x00', bytes(60), b'\x11\x00\x05\x01' + bytes(8)):
            air.publish(RadioFrame(data=data))
        assert spin_until(ex, lambda: sum(v for k, v in b.counts.items() if 'rejected' in k) == 4)
        assert b.counts['packet rejected: too short for a GN basic header'] == 2
        assert b.counts['packet rejected: GeoNetworking version not supported (only 1)'] == 1
        assert b.counts['packet rejected: GN header type not supported'] == 1
        ex.spin_once(timeout_sec=0.1)
        assert got == []


def test_denm_is_not_delivered_outside_its_destination_area():
    with ros_context() as ctx:
        a = V2xBridgeNode(context=ctx, namespace='/tram_a', parameter_overrides=[
            Parameter('station_id', value=1), Parameter('radio', value='dds'),
            Parameter('denm_relevance_radius_m', value=500)])
        near = V2xBridgeNode(context=ctx, namespace='/tram_n', parameter_overrides=[
            Parameter('station_id', value=2), Parameter('radio', value='dds')])
        far = V2xBridgeNode(context=ctx, namespace='/tram_f', parameter_overrides=[
            Parameter('station_id', value=3), Parameter('radio', value='dds')])
        probe = Node('probe', context=ctx)
        got = {'n': [], 'f': []}
        probe.create_subscription(Denm, '/tram_n/v2x/denm_received', got['n'].append, ros.STATE_QOS)
        probe.create_subscription(Denm, '/tram_f/v2x/denm_received', got['f'].append, ros.STATE_QOS)
        pubs = {k: probe.create_publisher(TramState, f'/tram_{k}/state', ros.STATE_QOS) for k in 'anf'}
        req = probe.create_publisher(DenmRequest, '/tram_a/denm/request', ros.STATE_QOS)
        ex = SingleThreadedExecutor(context=ctx)
        for n in (a, near, far, probe):
            ex.add_node(n)
        assert spin_until(ex, lambda: all(p.get_subscription_count() for p in pubs.values())
                          and req.get_subscription_count())
        keep_publishing(probe, pubs['a'], 49.8181, 18.2450, 8.0)
        keep_publishing(probe, pubs['n'], 49.8190, 18.2480, 0.0)     # ~240 m away
        keep_publishing(probe, pubs['f'], 49.8370, 18.2450, 0.0)     # 2.1 km north
        assert spin_until(ex, lambda: all(n.latest is not None for n in (a, near, far)))
        r = DenmRequest()
        r.active, r.cause_code, r.sub_cause_code = True, Denm.CAUSE_CODE_COLLISION_RISK, 1
        r.event_latitude_deg, r.event_longitude_deg, r.validity_duration_s = 49.8181, 18.2450, 2.0
        req.publish(r)
        assert spin_until(ex, lambda: got['n'] and far.counts['DENMs outside their destination area (not delivered)'])
        ex.spin_once(timeout_sec=0.1)
        assert got['f'] == [] and got['n'][0].originating_station_id == 1
        for n in (a, near, far, probe):
            n.destroy_node()


def test_bridges_sign_with_tickets_from_a_pki_directory(tmp_path):
    from rcas_v2x_bridge import pki
    pki.write(tmp_path / 'pki', [1, 2])
    with ros_context() as ctx:
        params = lambda sid: [Parameter('station_id', value=sid), Parameter('radio', value='dds'),  # noqa: E731
                              Parameter('pki_dir', value=str(tmp_path / 'pki'))]
        a = V2xBridgeNode(context=ctx, namespace='/tram_a', parameter_overrides=params(1))
        b = V2xBridgeNode(context=ctx, namespace='/tram_b', parameter_overrides=params(2))
        probe = Node('probe', context=ctx)
        at_b, air = [], []
        probe.create_subscription(Cam, '/tram_b/v2x/cam_received', at_b.append, ros.STATE_QOS)
        probe.create_subscription(RadioFrame, ros.RADIO_FRAME_TOPIC, air.append, ros.RADIO_QOS)
        sa = probe.create_publisher(TramState, '/tram_a/state', ros.STATE_QOS)
        ex = SingleThreadedExecutor(context=ctx)
        for n in (a, b, probe):
            ex.add_node(n)
        assert spin_until(ex, lambda: sa.get_subscription_count())
        keep_publishing(probe, sa, 49.8181, 18.2450, 8.0)
        assert spin_until(ex, lambda: len(at_b) >= 3)
        assert all(c.security == Cam.SECURITY_VERIFIED for c in at_b)
        assert all(receive(bytes(f.data)).packet.secured for f in air)
        ticket = pki.load_identity(tmp_path / 'pki/tickets/1.cert').certificate
        assert b.guard.verifier.tickets.get(ticket.digest) is not None     # tram a's own ticket
        for n in (a, b, probe):
            n.destroy_node()
        # a station without a ticket in the directory does not start, and says what to do
        with pytest.raises(ValueError, match=r'pki_dir=.*tickets/3.cert.*rcas pki DIR --stations 3'):
            V2xBridgeNode(context=ctx, namespace='/tram_c', parameter_overrides=params(3))


def test_no_cam_or_denm_from_a_stale_or_invalid_own_estimate():
    with ros_context() as ctx:
        a = V2xBridgeNode(context=ctx, namespace='/tram_a', parameter_overrides=[
            Parameter('station_id', value=1), Parameter('radio', value='dds')])
        probe = Node('probe', context=ctx)
        air, diags = [], []
        probe.create_subscription(RadioFrame, ros.RADIO_FRAME_TOPIC, air.append, ros.RADIO_QOS)
        from diagnostic_msgs.msg import DiagnosticArray
        probe.create_subscription(DiagnosticArray, '/diagnostics', diags.append, 10)
        sa = probe.create_publisher(TramState, '/tram_a/state', ros.STATE_QOS)
        req = probe.create_publisher(DenmRequest, '/tram_a/denm/request', ros.STATE_QOS)
        ex = SingleThreadedExecutor(context=ctx)
        for n in (a, probe):
            ex.add_node(n)
        assert spin_until(ex, lambda: sa.get_subscription_count() and req.get_subscription_count())
        sa.publish(state(probe, 49.8181, 18.2450, 8.0))          # one estimate, then the estimator dies
        assert spin_until(ex, lambda: air)
        sent_before = len(air)
        spin_until(ex, lambda: False, timeout_s=1.5)
        assert len(air) == sent_before == 1                        # nothing more from a frozen state
        assert a.counts['CAM withheld: own estimate stale'] >= 10
        r = DenmRequest()
        r.active, r.cause_code, r.sub_cause_code = True, Denm.CAUSE_CODE_COLLISION_RISK, 1
        r.event_latitude_deg, r.event_longitude_deg, r.validity_duration_s = 49.8181, 18.2450, 2.0
        req.publish(r)
        assert spin_until(ex, lambda: a.counts['DENM withheld: own estimate stale or invalid'] >= 1)
        assert len(air) == 1
        radio = lambda: [s for d in diags for s in d.status if s.name.endswith('v2x_bridge: radio')]  # noqa: E731
        assert spin_until(ex, lambda: any('CAMs withheld: own estimate' in s.message for s in radio()))
        assert [s for s in radio() if 'CAMs withheld' in s.message][0].level == bytes([2])    # ERROR
        # an invalid estimate: the same
        bad = state(probe, 49.8181, 18.2450, 8.0)
        bad.valid = False
        sa.publish(bad)
        spin_until(ex, lambda: False, timeout_s=0.5)
        assert len(air) == 1 and a.counts['CAM withheld: own estimate not valid'] >= 1
        for n in (a, probe):
            n.destroy_node()


@pytest.mark.parametrize('mode, published, security', [
    ('strict', False, None), ('permissive', True, Cam.SECURITY_UNVERIFIED), ('off', True, Cam.SECURITY_OFF)])
def test_an_unsigned_cam_in_each_security_mode(mode, published, security):
    from rcas_v2x_bridge.cam_codec import CamFields
    from rcas_v2x_bridge.its import generation_delta_time
    from rcas_v2x_bridge.station import cam_packet
    with bridge_on_the_air(Parameter('security', value=mode)) as (ex, b, air, got):
        t = b.now_s()
        cam = CamFields(7, 11, generation_delta_time(t), 49.82, 18.25, position_confidence_m=1.0, heading_deg=72.0,
                        speed_mps=5.0, vehicle_length_m=31.4, vehicle_width_m=2.4, longitudinal_acceleration_mps2=0.0)
        air.publish(RadioFrame(data=cam_packet(cam, t)))
        if published:
            assert spin_until(ex, lambda: got)
            assert got[0].station_id == 7 and got[0].security == security
        else:
            assert spin_until(ex, lambda: b.counts['packet rejected: unsigned'] == 1)
            ex.spin_once(timeout_sec=0.1)
            assert got == []
