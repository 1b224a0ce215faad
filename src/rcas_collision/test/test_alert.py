"""The driver alert: the tone's frequency and duration from its samples; the node writes it."""

from __future__ import annotations

import math
import time
import wave

import numpy as np
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter

from rcas_collision.alert import DEGRADED_TONE, WARNING_TONE, dominant_frequency, samples
from rcas_collision.alert_node import DriverAlertNode
from rcas_common import ros
from rcas_common.testing import ros_context, spin_until
from rcas_msgs.msg import CollisionWarning, Denm


def test_tone_frequency_and_duration_from_the_samples():
    data = samples(WARNING_TONE)
    assert len(data) / WARNING_TONE.sample_rate_hz == pytest.approx(WARNING_TONE.duration_s, abs=1e-3)
    assert dominant_frequency(data, WARNING_TONE.sample_rate_hz) == pytest.approx(2800.0, rel=0.01)
    assert np.abs(data).max() <= 32767 * 0.61
    # three beeps: the silent gaps between them
    loud = np.abs(data) > 1000
    edges = np.count_nonzero(np.diff(loud.astype(int)) == 1)
    assert edges >= 3
    assert dominant_frequency(samples(DEGRADED_TONE), DEGRADED_TONE.sample_rate_hz) == pytest.approx(700.0, rel=0.01)


def test_node_writes_the_tone_on_a_new_warning_and_on_degraded(tmp_path):
    with ros_context() as ctx:
        node = DriverAlertNode(context=ctx, namespace='/t_alert', parameter_overrides=[
            Parameter('output_dir', value=str(tmp_path)), Parameter('play', value=False),
            Parameter('input_timeout_s', value=10.0)])          # no system fault while matching
        probe = Node('probe', context=ctx)
        pub = probe.create_publisher(CollisionWarning, '/t_alert/collision/warning', ros.WARNING_QOS)
        probe.create_timer(0.1, pub.assert_liveliness)           # a collision node alive
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        ex.add_node(probe)
        assert spin_until(ex, lambda: pub.get_subscription_count() > 0)
        for k, (level, judged) in enumerate([(0, True), (2, True), (2, True), (0, True), (0, False), (0, False)]):
            w = CollisionWarning()
            w.header.stamp = ros.to_stamp(100.0 + k)
            w.level, w.judged, w.gap_m = level, judged, 30.0
            pub.publish(w)
        assert spin_until(ex, lambda: len(node.alerts) == 2)
        warning, degraded = node.alerts
        assert warning.name.startswith('warning_') and degraded.name.startswith('degraded_')
        with wave.open(str(warning)) as f:
            data = np.frombuffer(f.readframes(f.getnframes()), dtype=np.int16)
            assert f.getframerate() == 16000
            assert len(data) / 16000 == pytest.approx(WARNING_TONE.duration_s, abs=1e-3)
            assert dominant_frequency(data, 16000) == pytest.approx(2800.0, rel=0.01)
        assert math.isclose(len(list(tmp_path.glob('*.wav'))), 2)
        node.destroy_node()
        probe.destroy_node()


def test_received_denms_are_shown_once_per_event_and_when_they_end(tmp_path):
    with ros_context() as ctx:
        node = DriverAlertNode(context=ctx, namespace='/t_denm', parameter_overrides=[
            Parameter('play', value=False), Parameter('output_dir', value=str(tmp_path)),
            Parameter('input_timeout_s', value=10.0)])
        probe = Node('probe', context=ctx)
        pub = probe.create_publisher(Denm, '/t_denm/v2x/denm_received', ros.STATE_QOS)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        ex.add_node(probe)
        assert spin_until(ex, lambda: pub.get_subscription_count() > 0)
        for seq, termination in ((1, Denm.TERMINATION_NONE),) * 3 + ((1, Denm.TERMINATION_IS_CANCELLATION),
                                                                   (2, Denm.TERMINATION_NONE)):
            d = Denm()
            d.originating_station_id, d.sequence_number, d.termination = 1001, seq, termination
            d.cause_code, d.sub_cause_code = 97, 1
            pub.publish(d)
        assert spin_until(ex, lambda: len(node.display) == 3)
        assert node.display == ['DENM from station 1001: longitudinal collision risk',
                                'DENM from station 1001: longitudinal collision risk -- cancelled',
                                'DENM from station 1001: longitudinal collision risk']
        node.destroy_node()
        probe.destroy_node()


@pytest.mark.parametrize('how', ['hung', 'dead'])
def test_silent_decisions_are_a_system_fault_within_the_timeout(tmp_path, how):
    # hung: alive (its liveliness asserted) but no decisions: input_timeout_s (0.5 here);
    # dead: the liveliness lapses too: the lease (0.4 s) tells first
    with ros_context() as ctx:
        node = DriverAlertNode(context=ctx, namespace='/t_fault', parameter_overrides=[
            Parameter('output_dir', value=str(tmp_path)), Parameter('play', value=False),
            Parameter('input_timeout_s', value=0.5 if how == 'hung' else 1.0)])
        probe = Node('probe', context=ctx)
        pub = probe.create_publisher(CollisionWarning, '/t_fault/collision/warning', ros.WARNING_QOS)
        alive = [True]
        probe.create_timer(0.1, lambda: alive[0] and pub.assert_liveliness())
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        ex.add_node(probe)
        assert spin_until(ex, lambda: pub.get_subscription_count() > 0)

        def decisions(seconds: float) -> None:
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                w = CollisionWarning()
                w.judged = True
                pub.publish(w)
                spin_until(ex, lambda: False, timeout_s=0.1)

        decisions(1.0)
        assert not node.silent and not node.alerts
        alive[0] = how == 'hung'
        told = []
        assert spin_until(ex, lambda: node.silent and not told.append(time.time() - node.last_warning_t),
                          timeout_s=2.0)
        if how == 'hung':
            assert 0.4 <= told[0] <= 0.5 + 0.03, told        # within input_timeout_s, not at once
            assert node.display[-1].startswith('SYSTEM FAULT: no collision decision for 0.')
        else:
            assert 0.2 <= told[0] <= 0.4 + 0.15, told        # the lease after the last assertion, DDS's check
            assert node.display[-1].startswith('SYSTEM FAULT: collision node down (its liveliness lapsed')
        assert [p.name.split('_')[0] for p in node.alerts] == ['fault']
        alive[0] = True
        decisions(0.3)
        assert not node.silent and not node.degraded
        node.destroy_node()
        probe.destroy_node()
