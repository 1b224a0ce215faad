"""The eq. 3 decision: which trams matter, every term, and when it cannot judge."""

from __future__ import annotations

import math

import pytest
from pyproj import Geod

from rcas_collision.decision import (
    LEVEL_CAUTION,
    LEVEL_NONE,
    LEVEL_WARNING,
    TYPE_HEAD_ON,
    TYPE_REAR_END,
    DecisionConfig,
    DecisionError,
    Other,
    Own,
    decide,
)
from rcas_common.track_map import TrackMap, default_map_path

CFG = DecisionConfig(lookahead_s=0.0)  # the paper's eq. 3: t_r = 1 s, d_s = 0


@pytest.fixture(scope='module')
def depot() -> TrackMap:
    return TrackMap.from_geojson_file(default_map_path())


def other_at(depot, s, t=100.0, speed=0.0, heading_offset=0.0, lateral=0.0, length=15.1, sid=2):
    p = depot.point_at('depot_1', s)
    lat, lon = p.latitude_deg, p.longitude_deg
    if lateral:
        lon, lat, _ = Geod(ellps='WGS84').fwd(lon, lat, p.heading_deg - 90.0, lateral)
    return Other(sid, t, lat, lon, (p.heading_deg + heading_offset) % 360.0, speed, length)


def own(s=500.0, v=10.0, t=100.0, valid=True):
    return Own(t, 'depot_1', s, v, 1, valid, '' if valid else 'position uncertainty 12 m')


def test_stationary_leader_gap_uses_its_length(depot):
    d = decide(own(), 29.0, True, [other_at(depot, 600.0)], depot, CFG)
    assert d.judged and d.collision_type == TYPE_REAR_END and d.other_station_id == 2
    assert d.gap_m == pytest.approx(600.0 - 15.1 - 500.0, abs=0.01)
    assert d.reaction_distance_m == pytest.approx(10.0)
    assert d.margin_m == pytest.approx(d.gap_m - (29.0 + 0.0 + 10.0))
    assert d.time_to_collision_s == pytest.approx(d.gap_m / 10.0)
    assert d.level == LEVEL_NONE


@pytest.mark.parametrize('d_br, level', [(80.0, LEVEL_WARNING), (74.91, LEVEL_WARNING),
                                         (74.89, LEVEL_CAUTION), (60.0, LEVEL_CAUTION),
                                         (50.0, LEVEL_NONE)])
def test_eq3_boundary(depot, d_br, level):
    # gap = 600 - 15.1 - 500 = 84.9 m; v t_r = 10 m: warn iff d_br >= 74.9 m
    d = decide(own(), d_br, True, [other_at(depot, 600.0)], depot, CFG)
    assert d.level == level


def test_lookahead_adds_one_period_of_closing_travel(depot):
    d = decide(own(), 70.0, True, [other_at(depot, 600.0)], depot, DecisionConfig(lookahead_s=0.1))
    assert d.lookahead_distance_m == pytest.approx(1.0)  # 10 m/s x 0.1 s
    assert d.margin_m == pytest.approx(84.9 - (70.0 + 10.0 + 1.0), abs=0.01)
    assert decide(own(), 74.0, True, [other_at(depot, 600.0)], depot, CFG).level == LEVEL_CAUTION
    assert decide(own(), 74.0, True, [other_at(depot, 600.0)], depot,
                  DecisionConfig(lookahead_s=0.1)).level == LEVEL_WARNING


def test_safety_margin_adds(depot):
    cfg = DecisionConfig(safety_margin_m=15.0, lookahead_s=0.0)
    assert decide(own(), 60.0, True, [other_at(depot, 600.0)], depot, CFG).level != LEVEL_WARNING
    assert decide(own(), 60.0, True, [other_at(depot, 600.0)], depot, cfg).level == LEVEL_WARNING


def test_tram_on_a_parallel_track_never_matters(depot):
    # 4 m beside my track, 30 m ahead: close, but not on my track
    d = decide(own(), 29.0, True, [other_at(depot, 540.0, lateral=4.0)], depot, CFG)
    assert d.judged and d.level == LEVEL_NONE and d.other_station_id == 0
    assert math.isnan(d.gap_m)


def test_tram_behind_me_is_not_a_leader(depot):
    d = decide(own(), 29.0, True, [other_at(depot, 450.0)], depot, CFG)
    assert d.level == LEVEL_NONE and d.other_station_id == 0


def test_nearest_of_several_and_head_on(depot):
    far = other_at(depot, 700.0, sid=3)
    oncoming = other_at(depot, 560.0, speed=5.0, heading_offset=180.0, sid=4)
    d = decide(own(), 51.0, True, [far, oncoming], depot, CFG)
    assert d.other_station_id == 4 and d.collision_type == TYPE_HEAD_ON
    assert d.gap_m == pytest.approx(60.0, abs=0.01)  # its front faces me
    assert d.time_to_collision_s == pytest.approx(60.0 / 15.0, abs=0.01)
    assert d.level == LEVEL_WARNING


def test_moving_leader_propagated_from_cam_generation_time(depot):
    # CAM generated 1 s ago at s = 600, leader drives on at 5 m/s: now at 605
    d = decide(own(t=101.0), 29.0, True, [other_at(depot, 600.0, t=100.0, speed=5.0)], depot, CFG)
    assert d.gap_m == pytest.approx(605.0 - 15.1 - 500.0, abs=0.01)


def test_lost_tram_is_reported(depot):
    d = decide(own(t=110.0), 29.0, True, [other_at(depot, 600.0, t=100.0)], depot, CFG)
    assert d.judged and d.other_station_id == 0 and 'lost' in d.status


def test_cannot_judge_from_an_invalid_state_or_prediction(depot):
    d = decide(own(valid=False), 29.0, True, [other_at(depot, 520.0)], depot, CFG)
    assert not d.judged and d.level == LEVEL_NONE and 'own state not valid' in d.status
    d = decide(own(), math.nan, False, [other_at(depot, 520.0)], depot, CFG)
    assert not d.judged and 'braking prediction' in d.status


def test_config_validation():
    with pytest.raises(DecisionError, match='reaction_time_s'):
        DecisionConfig(reaction_time_s=0.0)
    with pytest.raises(DecisionError, match='safety_margin_m'):
        DecisionConfig(safety_margin_m=-1.0)
