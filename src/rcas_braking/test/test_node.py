"""The braking node over real DDS: one prediction per state, invalid input answered, not dropped."""

from __future__ import annotations

import math

import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter

from rcas_braking.model import BrakingError
from rcas_braking.node import BrakingNode
from rcas_common import ros
from rcas_common.testing import ros_context, spin_until
from rcas_msgs.msg import BrakingPrediction, TramState


def state(t, v, valid=True, speed_std=0.0):
    m = TramState()
    m.header.stamp = ros.to_stamp(t)
    m.speed_mps = v
    m.covariance[4] = speed_std ** 2
    m.valid = valid
    m.status = '' if valid else 'no GNSS fix yet'
    return m


def test_predictions_for_valid_and_invalid_states():
    with ros_context() as ctx:
        node = BrakingNode(context=ctx, namespace='/t_brk')
        probe = Node('probe', context=ctx)
        out = []
        probe.create_subscription(BrakingPrediction, '/t_brk/braking/prediction', out.append, ros.STATE_QOS)
        pub = probe.create_publisher(TramState, '/t_brk/state', ros.STATE_QOS)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        ex.add_node(probe)
        assert spin_until(ex, lambda: pub.get_subscription_count() > 0)
        for i, (v, valid) in enumerate([(38.9 / 3.6, True), (math.nan, True), (90.0, True),
                                        (5.0, False), (49.8 / 3.6, True)]):
            pub.publish(state(100.0 + i * 0.1, v, valid))
        assert spin_until(ex, lambda: len(out) == 5)
        assert out[0].valid and out[0].stopping_distance_m + 38.9 / 3.6 == pytest.approx(40.1, abs=0.5)
        assert out[0].trajectory[-1].speed_mps == 0.0
        assert out[0].trajectory[1].t_s == pytest.approx(0.1)
        assert not out[1].valid and 'initial speed' in out[1].status
        assert not out[2].valid and 'maximum speed' in out[2].status
        assert not out[3].valid and out[3].status.startswith('state not valid')
        assert out[4].valid  # still working after the bad ones
        assert ros.to_sec(out[4].header.stamp) == pytest.approx(100.4)
        assert node.counts['rejected input'] == 2
        node.destroy_node()
        probe.destroy_node()


def test_bad_tram_type_file_stops_the_node_with_the_field_named(tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('name: X\nmass_kg: 1\n')
    with ros_context() as ctx:
        with pytest.raises(BrakingError, match='missing field'):
            BrakingNode(context=ctx, parameter_overrides=[Parameter('tram_type_file', value=str(bad))])


def test_grade_from_map_heights_upper_bound_and_torque_from_acceleration(tmp_path):
    import json

    from rcas_common.track_map import TrackMap

    # a 1 km track falling 40 m: a 4 % down-grade in the direction of increasing s
    coords = [[18.0 + 0.0014 * i, 49.0, 240.0 - 4.0 * i] for i in range(11)]
    path = tmp_path / 'hill.geojson'
    path.write_text(json.dumps({'type': 'FeatureCollection', 'features': [
        {'type': 'Feature', 'id': 'hill', 'geometry': {'type': 'LineString', 'coordinates': coords}}]}))
    grade = -40.0 / TrackMap.from_geojson_file(path).tracks['hill'].length_m
    with ros_context() as ctx:
        node = BrakingNode(context=ctx, namespace='/t_brk2', parameter_overrides=[
            Parameter('map_file', value=str(path)), Parameter('initial_torque', value='from_acceleration')])
        probe = Node('probe', context=ctx)
        out = []
        probe.create_subscription(BrakingPrediction, '/t_brk2/braking/prediction', out.append, ros.STATE_QOS)
        pub = probe.create_publisher(TramState, '/t_brk2/state', ros.STATE_QOS)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        ex.add_node(probe)
        assert spin_until(ex, lambda: pub.get_subscription_count() > 0)
        for i, (direction, accel) in enumerate([(1, 0.0), (-1, 0.0), (1, 1.0)]):
            st = state(10.0 + i, 50 / 3.6)
            st.track_id, st.s_m, st.direction, st.acceleration_mps2 = 'hill', 300.0, direction, accel
            st.covariance = [1.0, 0, 0, 0, 0.09, 0, 0, 0, 0.01]
            pub.publish(st)
        assert spin_until(ex, lambda: len(out) == 3)
        down, up, pushing = out
        assert down.grade_ahead == pytest.approx(grade, rel=1e-3)
        assert up.grade_ahead == pytest.approx(-grade, rel=1e-3)
        assert down.stopping_distance_m > up.stopping_distance_m + 10.0
        assert down.stopping_distance_upper_m > down.stopping_distance_m * 1.05
        assert down.initial_torque_nm < 0.0  # holding 50 km/h on a 4 % down-grade takes braking torque
        assert pushing.initial_torque_nm > down.initial_torque_nm
        assert pushing.stopping_distance_m > down.stopping_distance_m
        node.destroy_node()
        probe.destroy_node()


def test_a_speed_within_the_estimate_noise_below_zero_is_standing():
    """Issue 11.6: -0.54 and -0.57 m/s were seen at a stop; -1.5 m/s with sigma 0.6 too."""
    with ros_context() as ctx:
        node = BrakingNode(context=ctx, namespace='/t_stand')
        probe = Node('probe', context=ctx)
        out = []
        probe.create_subscription(BrakingPrediction, '/t_stand/braking/prediction', out.append, ros.STATE_QOS)
        pub = probe.create_publisher(TramState, '/t_stand/state', ros.STATE_QOS)
        ex = SingleThreadedExecutor(context=ctx)
        for n in (node, probe):
            ex.add_node(n)
        assert spin_until(ex, lambda: pub.get_subscription_count() > 0)
        cases = [(-0.3, 0.0), (-0.57, 0.2), (-1.5, 0.6), (-1.5, 0.2)]
        for i, (v, std) in enumerate(cases):
            pub.publish(state(200.0 + 0.1 * i, v, speed_std=std))
        assert spin_until(ex, lambda: len(out) == len(cases))
        assert [p.valid for p in out] == [True, True, True, False]   # -1.5 with sigma 0.2: not noise
        assert all(p.stopping_distance_m == 0.0 for p in out[:3])
        for n in (node, probe):
            n.destroy_node()
