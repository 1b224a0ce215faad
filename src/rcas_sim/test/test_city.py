"""The lines and the traffic of the real Ostrava network (OSM, ODbL, read from ../shared/data;
skipped where it is absent), and the speed limits of a curve."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from pyproj import Transformer

from rcas_common.paths import ostrava_map_path
from rcas_common.track_map import Leg, TrackMap
from rcas_sim.city import Timetable, city_plans
from rcas_sim.lines import LATERAL_MPS2, LINE_SPEED_MPS, Route, curvature_limits
from rcas_sim.traffic import Merge, Traffic, fouling_m, merges_on

OSTRAVA = ostrava_map_path()
needs_ostrava = pytest.mark.skipif(not OSTRAVA.exists(), reason=f'the Ostrava OSM map is not at {OSTRAVA}')


def test_a_curve_of_60_m_radius_is_driven_at_sqrt_a_r():
    # a straight, a quarter circle of radius 60 m, a straight (UTM 34N, in Ostrava)
    to_ll = Transformer.from_crs('EPSG:32634', 'EPSG:4326', always_xy=True)
    x0, y0, r = 365_000.0, 5_520_000.0, 60.0
    pts = [(x0 - 200.0 + 10.0 * k, y0) for k in range(20)]
    pts += [(x0 + r * math.sin(a), y0 + r - r * math.cos(a)) for a in np.linspace(0.0, math.pi / 2, 40)]
    pts += [(x0 + r, y0 + r + 10.0 * k) for k in range(1, 21)]
    coords = [list(to_ll.transform(x, y)) for x, y in pts]
    track_map = TrackMap.from_geojson({'type': 'FeatureCollection', 'features': [
        {'type': 'Feature', 'id': 'curve', 'properties': {},
         'geometry': {'type': 'LineString', 'coordinates': coords}}]})
    length = track_map.tracks['curve'].length_m
    limit, env = curvature_limits(track_map, Route((Leg('curve', 1, 0.0, length),), (0.0,)))
    d = np.arange(len(limit)) * 5.0
    in_curve = (d > 200.0 + 15.0) & (d < 200.0 + r * math.pi / 2 - 15.0)
    assert np.median(limit[in_curve]) == pytest.approx(math.sqrt(LATERAL_MPS2 * r), rel=0.05)
    assert limit[d < 150.0].min() == pytest.approx(LINE_SPEED_MPS)
    # the envelope is down to the curve's limit before it, braked to at 0.8 m/s^2
    v_curve = math.sqrt(LATERAL_MPS2 * r)
    at = int(round((200.0 - 100.0) / 5.0))
    assert env[at] == pytest.approx(min(math.sqrt(v_curve ** 2 + 2 * 0.8 * 100.0), LINE_SPEED_MPS), rel=0.08)


@needs_ostrava
def test_the_fifteen_lines_with_shared_stops_and_right_hand_running(ostrava):
    track_map, lines = ostrava
    assert len(lines) == 15
    assert sum(line.cyclic for line in lines) >= 8
    driven: dict[str, set[int]] = {}
    for line in lines:
        for leg in line.route.legs:
            driven.setdefault(leg.track_id, set()).add(leg.direction)
        gaps = np.diff([d for d, _ in line.stops])
        assert gaps.min() > 150.0 and gaps.max() < 800.0 and 400.0 <= np.median(gaps) <= 600.0
    assert all(len(d) == 1 for d in driven.values())   # no track is driven both ways
    served: dict[object, set[str]] = {}
    for line in lines:
        for _, stop in line.stops:
            served.setdefault(stop, set()).add(line.ref)
    assert sum(len(v) > 1 for v in served.values()) / len(served) > 0.5


@needs_ostrava
def test_ten_minutes_of_the_city_at_an_8_minute_headway(ostrava):
    track_map, lines = ostrava
    plans = city_plans(track_map, lines, Timetable(headway_s=480.0, duration_s=600.0), seed=1)
    assert 120 <= len(plans) <= 200
    traffic = Traffic(track_map, plans)
    speeds = []
    while traffic.t < 600.0:
        traffic.advance()
        if round(traffic.t * 10) % 100 == 0:
            speeds.append(np.mean([traffic.motion[i].v for i in range(len(plans)) if traffic.present(i)]))
    assert traffic.collisions == []
    # a tram's commercial speed in a city, stops and signals included
    assert 15.0 <= np.mean(speeds) * 3.6 <= 25.0, np.mean(speeds) * 3.6
    assert sum(m.stop for m in traffic.motion) > 800


@needs_ostrava
def test_no_two_trams_start_overlapped_where_a_track_ends(ostrava):
    # The start's spacing was kept per track: seeds 7, 12 and 22 placed two trams of two
    # lines overlapped across a track's end, and they collided at 0.1 s.
    track_map, lines = ostrava
    for seed in (7, 12, 22):
        traffic = Traffic(track_map, city_plans(track_map, lines, Timetable(480.0, 300.0), seed=seed))
        traffic.advance()
        assert traffic.collisions == [], seed


@needs_ostrava
def test_a_tram_just_past_a_merge_reaches_back_to_the_other_approachs_fouling_point(ostrava):
    # Seed 10's merge (way/322295211 and way/322295218 into way/322295206, fouling 10 m, less
    # than a tram's length): tram 10707's front 0.5 m past the merge point, its body on its own
    # approach; tram 11410 stands on the other one 3 m short of its fouling point. It is 3 m
    # behind tram 10707 (its body reaches my fouling point), not 15.1 m of body taken back
    # along my own approach (-1.6 m: a collision of trams that never touched).
    track_map, lines = ostrava
    plans = city_plans(track_map, lines, Timetable(480.0, 300.0), 10)
    by_id = {p.station_id: p for p in plans}
    runner, waiting = by_id[10707], by_id[11410]
    d_r = next(d for d, mg in merges_on(track_map, runner.route) if mg.track_id == 'way/322295206')
    d_w = next(d for d, mg in merges_on(track_map, waiting.route) if mg.track_id == 'way/322295206')
    foul = fouling_m(track_map, waiting.route, d_w, Merge('way/322295206', 1))
    assert foul == pytest.approx(10.0, abs=0.5)
    traffic = Traffic(track_map, [replace(runner, start_d=d_r + 0.5, depart_s=1e9),
                                  replace(waiting, start_d=d_w - foul - 3.0, depart_s=1e9)])
    gap, j, _ = traffic.ahead(1)
    assert j == 0 and gap == pytest.approx(3.0, abs=0.05)
    for _ in range(50):
        traffic.advance()
    assert traffic.collisions == []
