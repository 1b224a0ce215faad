"""The estimator node over real DDS: bad input is logged, counted, and the node keeps publishing."""

from __future__ import annotations

import math

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistStamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import NavSatFix, NavSatStatus

from rcas_common import ros
from rcas_common.testing import ros_context, spin_until
from rcas_common.track_map import TrackMap, default_map_path
from rcas_estimator.node import EstimatorNode
from rcas_msgs.msg import TramState


def fix(t, lat, lon, status=NavSatStatus.STATUS_FIX):
    m = NavSatFix()
    m.header.stamp = ros.to_stamp(t)
    m.status.status = status
    m.latitude, m.longitude = lat, lon
    return m


def speed(t, v):
    m = TwistStamped()
    m.header.stamp = ros.to_stamp(t)
    m.twist.linear.x = v
    return m


def wired(ctx, ns: str, *overrides: Parameter):
    """The estimator in namespace ns and a probe that records its states and /diagnostics:
    (node, probe, states, diags, executor)."""
    node = EstimatorNode(context=ctx, namespace=ns, parameter_overrides=list(overrides))
    probe = Node('probe', context=ctx)
    states, diags = [], []
    probe.create_subscription(TramState, f'{ns}/state', states.append, ros.STATE_QOS)
    probe.create_subscription(DiagnosticArray, '/diagnostics', diags.append, 10)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    ex.add_node(probe)
    return node, probe, states, diags, ex


def test_bad_input_counted_and_node_keeps_publishing():
    depot = TrackMap.from_geojson_file(default_map_path())
    p = depot.point_at('depot_1', 200.0)
    with ros_context() as ctx:
        node, probe, states, diags, ex = wired(ctx, '/t_est', Parameter('station_id', value=7))
        gnss = probe.create_publisher(NavSatFix, '/t_est/gnss/fix', 10)
        tacho = probe.create_publisher(TwistStamped, '/t_est/tacho/twist', 10)
        assert spin_until(ex, lambda: gnss.get_subscription_count() > 0 and states)
        assert not states[-1].valid and states[-1].status == 'no GNSS fix yet'
        t0 = node.get_clock().now().nanoseconds * 1e-9
        gnss.publish(fix(t0, p.latitude_deg, p.longitude_deg))
        tacho.publish(speed(t0, 0.0))   # one fix places the tram; the speed comes from the wheels
        assert spin_until(ex, lambda: states[-1].valid)
        assert states[-1].station_id == 7
        assert abs(states[-1].s_m - 200.0) < 1e-3
        gnss.publish(fix(t0 + 0.1, math.nan, p.longitude_deg))          # NaN
        gnss.publish(fix(t0 + 0.2, 95.0, p.longitude_deg))              # out of range
        gnss.publish(fix(t0 - 5.0, p.latitude_deg, p.longitude_deg))    # older stamp
        gnss.publish(fix(t0 + 0.3, p.latitude_deg, p.longitude_deg, NavSatStatus.STATUS_NO_FIX))
        tacho.publish(speed(t0 + 0.1, -2.0))                            # negative
        tacho.publish(speed(t0 + 0.2, math.nan))                        # NaN

        def counted():
            return sum(node.core.rejected.values()) == 6

        assert spin_until(ex, counted)
        n = len(states)
        assert spin_until(ex, lambda: len(states) >= n + 3)  # still publishing
        assert states[-1].valid

        def diag_total():
            for d in diags:
                for s in d.status:
                    if s.name.startswith('/t_est/estimator'):
                        values = {kv.key: kv.value for kv in s.values}
                        if values.get('rejected total') == '6':
                            return values
            return None

        assert spin_until(ex, lambda: diag_total() is not None, timeout_s=3.0)
        values = diag_total()
        assert values['rejected gnss: NaN position'] == '1'
        assert values['rejected gnss: stamp not newer than the previous message'] == '1'
        assert values['rejected speed: negative speed'] == '1'
        node.destroy_node()
        probe.destroy_node()


def test_receiver_covariance_and_imu_orientation_reach_the_filter():
    # issue 10.5/10.7 through the node: an RTK fix's own covariance (2 cm) sets the state's
    # position uncertainty; an IMU message with orientation has its gravity removed by its pitch
    from geometry_msgs.msg import Quaternion
    from sensor_msgs.msg import Imu

    depot = TrackMap.from_geojson_file(default_map_path())
    p = depot.point_at('depot_1', 300.0)
    with ros_context() as ctx:
        node, probe, states, _, ex = wired(ctx, '/t_rtk', Parameter('track_id', value='depot_1'))
        gnss = probe.create_publisher(NavSatFix, '/t_rtk/gnss/fix', 10)
        imu = probe.create_publisher(Imu, '/t_rtk/imu/data', 10)
        assert spin_until(ex, lambda: gnss.get_subscription_count() > 0 and states)
        t0 = node.get_clock().now().nanoseconds * 1e-9
        tacho = probe.create_publisher(TwistStamped, '/t_rtk/tacho/twist', 10)
        for k in range(20):
            if k % 5 == 0:
                tacho.publish(speed(t0 + 0.1 * k, 0.0))
            m = fix(t0 + 0.1 * k, p.latitude_deg, p.longitude_deg, NavSatStatus.STATUS_GBAS_FIX)
            m.position_covariance = [4e-4, 0.0, 0.0, 0.0, 4e-4, 0.0, 0.0, 0.0, 1e-3]
            m.position_covariance_type = NavSatFix.COVARIANCE_TYPE_DIAGONAL_KNOWN
            gnss.publish(m)
            # standing on a 4 % rise, nose up: the accelerometer reads g sin(pitch) = 0.39 m/s^2
            q = Imu()
            q.header.stamp = ros.to_stamp(t0 + 0.1 * k)
            half = 0.5 * math.atan(0.04)
            q.orientation = Quaternion(x=0.0, y=-math.sin(half), z=0.0, w=math.cos(half))  # nose up
            q.linear_acceleration.x = 9.80665 * math.sin(math.atan(0.04))
            imu.publish(q)
            # sensor QoS keeps 5: let each sample in before the next
            assert spin_until(ex, lambda k=k: node.core.accepted['accel'] > k and node.core.accepted['gnss'] > k)
        # REP 145: an all-zero covariance is "unknown", the yaw rate is given; element 0 at
        # -1 says there are no rates (as bringup's sensors write when they have none)
        assert node.core.accepted['yaw_rate'] == 20
        n = len(states)
        assert spin_until(ex, lambda: len(states) >= n + 2 and states[-1].valid)
        s = states[-1]
        # RTK: s known to the map's own error (map_std_m 0.3 m), not to var_s = 25 m^2
        assert math.sqrt(s.covariance[0]) < 0.35
        assert abs(s.acceleration_mps2) < 0.05            # standing: the 0.39 m/s^2 was gravity
        assert node.core.gravity_from == 'IMU orientation'
        q = Imu()
        q.header.stamp = ros.to_stamp(t0 + 2.05)
        q.orientation_covariance[0] = q.angular_velocity_covariance[0] = -1.0
        imu.publish(q)
        assert spin_until(ex, lambda: node.core.accepted['accel'] > 20)
        assert node.core.accepted['yaw_rate'] == 20
        node.destroy_node()
        probe.destroy_node()


def test_a_fix_is_published_at_once_not_at_the_next_tick():
    # issue 15.1: with a 1 Hz timer a fix-driven state comes within milliseconds, stamped
    # with the fix; with publish_on_fix false only the timer publishes (its own times)
    import time

    p = TrackMap.from_geojson_file(default_map_path()).point_at('depot_1', 200.0)
    for on_fix in (True, False):
        with ros_context() as ctx:
            node, probe, states, _, ex = wired(ctx, '/t_evt', Parameter('rate_hz', value=1.0),
                                               Parameter('publish_on_fix', value=on_fix))
            gnss = probe.create_publisher(NavSatFix, '/t_evt/gnss/fix', 10)
            tacho = probe.create_publisher(TwistStamped, '/t_evt/tacho/twist', 10)
            assert spin_until(ex, lambda: gnss.get_subscription_count() > 0 and states)
            n = len(states)
            t0 = node.get_clock().now().nanoseconds * 1e-9
            tacho.publish(speed(t0, 0.0))
            sent = time.monotonic()
            gnss.publish(fix(t0, p.latitude_deg, p.longitude_deg))
            got = spin_until(ex, lambda: any(abs(ros.to_sec(s.header.stamp) - t0) < 1e-6 for s in states[n:]),
                             timeout_s=0.4)
            took = time.monotonic() - sent
            if on_fix:
                assert got and took < 0.2
                first = next(s for s in states[n:] if abs(ros.to_sec(s.header.stamp) - t0) < 1e-6)
                assert first.valid and abs(first.s_m - 200.0) < 1e-3
            else:
                assert not got
