"""No exception in any callback stops the executor (issue 10.9): injected faults in each node of
the one-process graph are logged, counted in /diagnostics and turn the outputs degraded; the
graph keeps running and, once the fault is gone, warns as before. And the track map is one
for the whole tram: a state made on another map is judged by nobody."""

from __future__ import annotations


import pytest

import rcas_braking.node
import rcas_collision.node
from rcas_bringup.bags import decode_by_topic
from rcas_bringup.replay import DDS_RADIO, GraphReplay, output_topics
from rcas_bringup.tram import graph_in_process, merge_overrides, parse_overrides
from rcas_common import ros
from rcas_common.track_map import default_map_path

NS = '/tram_1'
T0 = 1_591_000_000.0


class Injected(RuntimeError):
    pass


def failing_between(func, t_from, t_to, clock):
    """func, raising Injected while the graph's clock is within [t_from, t_to)."""
    def wrapped(*args, **kwargs):
        now = clock() - T0
        if t_from <= now < t_to:
            raise Injected(f'injected fault at {now:.1f} s')
        return func(*args, **kwargs)
    return wrapped


def test_faults_in_every_node_leave_the_graph_running_and_degraded(bags_dir, monkeypatch):
    with graph_in_process(NS, None, True, merge_overrides(DDS_RADIO), ros.private_domain_id()) as (
            context, executor, nodes):
        by_name = {n.get_name(): n for n in nodes}
        est, col = by_name['estimator'], by_name['collision']
        clock = lambda: est.get_clock().now().nanoseconds * 1e-9  # noqa: E731 -- sim time
        # a fault in each node's callbacks, one after the other, before the warning (~40 s)
        monkeypatch.setattr(est.core, 'add_gnss', failing_between(est.core.add_gnss, 10.0, 11.0, clock))
        monkeypatch.setattr(rcas_braking.node, 'predict_braking',
                            failing_between(rcas_braking.node.predict_braking, 14.0, 15.0, clock))
        monkeypatch.setattr(rcas_collision.node, 'decide',
                            failing_between(rcas_collision.node.decide, 18.0, 19.0, clock))
        bridge = by_name['v2x_bridge']
        monkeypatch.setattr(bridge, 'on_packet', failing_between(bridge.on_packet, 22.0, 23.0, clock))
        stats, recorded = GraphReplay(context, executor, nodes).play(
            bags_dir / 'rear_end_38.9kmh', output_topics(NS))
        errors = {n.get_name(): sum(n.callback_errors.values()) for n in nodes}
    out = decode_by_topic(m for _, _, m in recorded)
    states = out[f'{NS}/state']
    warnings = out[f'{NS}/collision/warning']

    def at(msgs, lo, hi):
        return [m for m in msgs if lo <= ros.to_sec(m.header.stamp) - T0 < hi]

    assert stats.messages_in > 1700                          # the whole bag was played
    assert errors['estimator'] >= 9 and errors['braking'] >= 9
    assert errors['collision'] >= 1      # then held degraded for fault_hold_s without judging
    assert errors['v2x_bridge'] >= 1
    # estimator: invalid states saying why, then valid again
    bad = [s for s in at(states, 10.0, 11.0) if not s.valid]
    assert bad and all('internal error' in s.status and 'Injected' in s.status for s in bad)
    assert all(s.valid for s in at(states, 14.0, 30.0))
    # braking: an invalid prediction for the states it could not predict
    preds = at(out[f'{NS}/braking/prediction'], 14.0, 15.0)
    assert sum('internal error' in p.status for p in preds) >= 9
    # collision: degraded (not judged) during each fault, never silent, judged again after
    for lo in (10.0, 14.0, 18.0):
        w = at(warnings, lo, lo + 1.0)
        assert w and any(not x.judged for x in w), lo
    held = at(warnings, 18.0, 20.0)
    assert len(held) >= 19 and all(not x.judged and 'internal error' in x.status for x in held)
    assert all(x.judged for x in at(warnings, 26.0, 35.0))
    # and the graph still warns the driver once the faults are gone
    assert any(x.level == x.LEVEL_WARNING for x in warnings)
    diags = [kv for d in out['/diagnostics'] for s in d.status for kv in s.values
             if kv.key == 'callback exceptions']
    assert max(int(kv.value) for kv in diags) >= 9


def test_one_map_for_the_whole_tram(tmp_path):
    # on the command line the map is one parameter; a node's own map_file is refused
    assert parse_overrides(['map_file:=/maps/x.geojson']) == {
        n: ['map_file:=/maps/x.geojson'] for n in ('estimator', 'braking', 'collision', 'v2x_bridge')}
    with pytest.raises(SystemExit, match='one parameter of the whole tram'):
        parse_overrides(['collision.map_file:=/maps/y.geojson'])


def test_a_state_on_another_map_is_judged_by_nobody(bags_dir):
    # estimator on the test network, braking and collision on the depot map: the old graph
    # raised TrackMapError in the collision callback and stopped every node
    net = str(default_map_path('test_network.geojson'))
    overrides = merge_overrides(DDS_RADIO, {'estimator': [f'map_file:={net}', "track_id:=''"]})
    with graph_in_process(NS, None, True, overrides, ros.private_domain_id()) as (context, executor, nodes):
        stats, recorded = GraphReplay(context, executor, nodes).play(
            bags_dir / 'rear_end_38.9kmh', output_topics(NS))
    out = decode_by_topic(m for _, _, m in recorded)
    warnings = out[f'{NS}/collision/warning']
    preds = out[f'{NS}/braking/prediction']
    assert stats.messages_in > 1700 and len(warnings) > 400
    assert all(not w.judged for w in warnings)
    assert any('one map_file for the whole tram' in w.status for w in warnings)
    assert all(not p.valid for p in preds)
