"""Bag files: rcas_msgs registered from its .msg files, round trips, deterministic scenarios."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from sensor_msgs.msg import NavSatFix

from rcas_bringup.bags import msgs_dir, read_bag, read_decoded, typestore, write_bag
from rcas_bringup.scenario import FIELD_RUNS, ScenarioConfig, generate
from rcas_common import ros
from rcas_msgs.msg import CollisionWarning

BUNDLED = Path(__file__).resolve().parents[3] / 'bags'


def test_every_msg_file_is_registered():
    names = sorted(f.stem for f in msgs_dir().glob('*.msg'))
    assert 'TramState' in names and 'CollisionWarning' in names and len(names) >= 8
    for name in names:
        assert f'rcas_msgs/msg/{name}' in typestore().types


def test_write_read_round_trip(tmp_path):
    w = CollisionWarning()
    w.header.stamp = ros.to_stamp(12.5)
    w.level, w.gap_m, w.braking_distance_m = CollisionWarning.LEVEL_WARNING, 38.5, 28.6
    fix = NavSatFix()
    fix.latitude, fix.longitude = 49.8, math.nan
    n = write_bag(tmp_path / 'b', [('/a/warning', 12_500_000_000, w), ('/a/fix', 12_600_000_000, fix)])
    assert n == 2
    assert (tmp_path / 'b' / 'metadata.yaml').exists() and list((tmp_path / 'b').glob('*.mcap'))
    raw = list(read_bag(tmp_path / 'b'))
    assert [m.topic for m in raw] == ['/a/warning', '/a/fix']
    assert raw[0].msgtype == 'rcas_msgs/msg/CollisionWarning'
    back = read_decoded(tmp_path / 'b')
    assert back['/a/warning'][0].gap_m == 38.5 and back['/a/warning'][0].level == 2
    assert math.isnan(back['/a/fix'][0].longitude)
    # rosbags decodes our CDR with the types registered from the .msg files
    store = typestore()
    decoded = store.deserialize_cdr(raw[0].raw, raw[0].msgtype)
    assert decoded.braking_distance_m == 28.6


def test_scenario_truth_follows_table_2():
    from rcas_braking.model import TramType
    from rcas_braking.node import default_tram_type_file
    from rcas_bringup.scenario import simulate

    tram = TramType.from_yaml(default_tram_type_file())
    for run in FIELD_RUNS:
        _, key = simulate(run, ScenarioConfig(), tram)
        assert key.approach_mps * 3.6 == pytest.approx(run.approach_kmh, abs=0.05)
        assert key.brake_t - key.trigger_t == pytest.approx(run.driver_reaction_s, abs=0.011)
        # stopping after t_r_bar instead of the 1 s the trigger allows: about v (1 - t_r_bar)
        expected = key.approach_mps * (1.0 - run.driver_reaction_s)
        assert key.final_gap_m == pytest.approx(expected, abs=0.7)


@pytest.mark.skipif(not BUNDLED.is_dir(), reason='bundled bags/ not beside the package')
def test_generator_reproduces_the_bundled_bag(tmp_path):
    run = FIELD_RUNS[1]
    path, _ = generate(run, tmp_path)
    fresh = list(read_bag(path))
    bundled = list(read_bag(BUNDLED / run.bag_name))
    assert len(fresh) == len(bundled)
    for a, b in zip(fresh, bundled, strict=True):
        assert (a.topic, a.t_ns, a.msgtype) == (b.topic, b.t_ns, b.msgtype)
    # compare decoded values of one sensor (CDR padding may differ, values may not)
    fa = [m.decode() for m in fresh if m.topic.endswith('gnss/fix')]
    fb = [m.decode() for m in bundled if m.topic.endswith('gnss/fix')]
    assert all(x.latitude == y.latitude and x.longitude == y.longitude for x, y in zip(fa, fb, strict=True))
