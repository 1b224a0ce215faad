from __future__ import annotations

import math

import numpy as np
import pytest
from pyproj import Geod

from rcas_common.track_map import Leg, PointGrid, TrackMap, TrackMapError, default_map_path, heading_difference_deg


def line(coords, fid='t1'):
    return {'type': 'Feature', 'id': fid, 'properties': {},
            'geometry': {'type': 'LineString', 'coordinates': coords}}


def collection(*features):
    return {'type': 'FeatureCollection', 'features': list(features)}


@pytest.fixture(scope='module')
def depot() -> TrackMap:
    return TrackMap.from_geojson_file(default_map_path())


def test_depot_map_report(depot):
    assert depot.report.tracks == 1
    assert depot.report.length_km == pytest.approx(1.0, abs=0.002)
    assert depot.crs.to_epsg() == 32634  # Ostrava, 18.2 E: UTM zone 34N
    assert 'EPSG:32634' in str(depot.report)


def test_round_trip_s_to_latlon_and_back(depot):
    for s in (0.0, 1.0, 123.45, 500.0, 999.0):
        p = depot.point_at('depot_1', s)
        proj = depot.project(p.latitude_deg, p.longitude_deg)
        assert proj.track_id == 'depot_1'
        assert proj.s_m == pytest.approx(s, abs=1e-6)
        assert proj.distance_m < 1e-6


def test_lateral_offset_and_true_heading(depot):
    p = depot.point_at('depot_1', 400.0)
    # The map was drawn on a geodesic of azimuth 72 deg: heading is true north, not grid north.
    assert p.heading_deg == pytest.approx(72.0, abs=0.01)
    geod = Geod(ellps='WGS84')
    lon, lat, _ = geod.fwd(p.longitude_deg, p.latitude_deg, p.heading_deg - 90.0, 3.0)  # 3 m left
    proj = depot.project(lat, lon)
    assert proj.s_m == pytest.approx(400.0, abs=0.01)
    assert proj.lateral_m == pytest.approx(3.0, abs=0.01)
    lon, lat, _ = geod.fwd(p.longitude_deg, p.latitude_deg, p.heading_deg + 90.0, 3.0)
    assert depot.project(lat, lon).lateral_m == pytest.approx(-3.0, abs=0.01)


def test_altitude_interpolated_and_missing():
    m = TrackMap.from_geojson(collection(line([[18.0, 49.0, 200.0], [18.001, 49.0, 210.0]])))
    half = m.tracks['t1'].length_m / 2
    assert m.point_at('t1', half).altitude_m == pytest.approx(205.0)
    flat = TrackMap.from_geojson(collection(line([[18.0, 49.0], [18.001, 49.0]])))
    assert math.isnan(flat.point_at('t1', 1.0).altitude_m)


def test_nearest_of_two_tracks():
    m = TrackMap.from_geojson(collection(line([[18.0, 49.0], [18.01, 49.0]], 'a'),
                                         line([[18.0, 49.001], [18.01, 49.001]], 'b')))
    assert m.project(49.0002, 18.005).track_id == 'a'
    assert m.project(49.0008, 18.005).track_id == 'b'
    assert m.project(49.0008, 18.005, ['a']).track_id == 'a'


@pytest.mark.parametrize('data, message', [
    ({'type': 'Feature'}, 'FeatureCollection'),
    (collection(), 'no LineString'),
    (collection(line([[18.0, 49.0]], 'short')), 'feature short: LineString with fewer than 2 points'),
    (collection(line([[18.0, 49.0], [float('nan'), 49.0]], 'bad')), 'feature bad: NaN'),
    (collection(line([[18.0, 49.0], [18.0, 95.0]], 'far')), 'feature far: coordinate outside'),
    (collection(line([[18.0, 49.0], [18.0, 49.0]], 'dot')), 'feature dot: zero-length'),
    (collection(line([[18.0, 49.0], ['x', 49.0]], 'txt')), 'feature txt: bad coordinate'),
])
def test_broken_input_names_the_feature(data, message):
    with pytest.raises(TrackMapError, match=message):
        TrackMap.from_geojson(data)


def test_unreadable_file(tmp_path):
    with pytest.raises(TrackMapError, match='cannot read map'):
        TrackMap.from_geojson_file(tmp_path / 'missing.geojson')
    bad = tmp_path / 'bad.geojson'
    bad.write_text('{not json')
    with pytest.raises(TrackMapError, match='not valid JSON'):
        TrackMap.from_geojson_file(bad)


def test_duplicate_vertices_dropped_and_counted():
    m = TrackMap.from_geojson(collection(line([[18.0, 49.0], [18.0, 49.0], [18.001, 49.0]])))
    assert m.report.dropped_duplicate_vertices == 1
    assert len(m.tracks['t1'].xy) == 2


def test_heading_difference():
    assert heading_difference_deg(350.0, 10.0) == pytest.approx(20.0)
    assert heading_difference_deg(0.0, 180.0) == pytest.approx(180.0)


def test_grade_ahead_in_either_direction():
    m = TrackMap.from_geojson(collection(line([[18.0, 49.0, 200.0], [18.001, 49.0, 202.0],
                                               [18.002, 49.0, 202.0], [18.003, 49.0, 198.0]])))
    seg = m.tracks['t1'].s
    starts, grades = m.grade_ahead('t1', 10.0, 1, 1000.0)
    assert starts == pytest.approx((0.0, seg[1] - 10.0, seg[2] - 10.0))
    assert grades == pytest.approx((2.0 / seg[1], 0.0, -4.0 / (seg[3] - seg[2])))
    starts, grades = m.grade_ahead('t1', seg[3] - 5.0, -1, 1000.0)  # driving back: signs flip
    assert grades[0] == pytest.approx(4.0 / (seg[3] - seg[2])) and grades[-1] == pytest.approx(-2.0 / seg[1])
    assert m.grade_ahead('t1', 10.0, 1, 20.0) == ((0.0,), (pytest.approx(2.0 / seg[1]),))
    flat = TrackMap.from_geojson(collection(line([[18.0, 49.0], [18.001, 49.0]])))
    assert flat.grade_ahead('t1', 1.0, 1, 100.0) is None


# -- the graph, on the small network shipped in the repo --------------------------------

@pytest.fixture(scope='module')
def net() -> TrackMap:
    return TrackMap.from_geojson_file(default_map_path('test_network.geojson'))


def test_network_report(net):
    r = net.report
    assert (r.ways, r.tracks, r.split_ways) == (9, 10, 1)  # 'beyond' split where 'spur' ends
    assert (r.junctions, r.switches, r.crossings) == (3, 1, 1)
    assert r.dead_ends == 10 and r.blocked_ends == 1  # the spur meets 'beyond' at ~60 degrees


def test_switch_moves_toe_to_both_legs_never_leg_to_leg(net):
    assert sorted(net.successors('approach', 1)) == [('diverging', 1), ('straight', 1)]
    assert net.successors('straight', -1) == [('approach', -1)]
    assert net.successors('diverging', -1) == [('approach', -1)]


def test_diamond_crossing_straight_through_only(net):
    assert net.successors('straight', 1) == [('beyond#1', 1)]
    assert net.successors('cross_south', 1) == [('cross_north', 1)]
    assert net.successors('beyond#1', -1) == [('straight', -1)]


def test_no_join_without_a_shared_node(net):
    # the flyover crosses 'straight' and 'parallel' geometrically; the parallel track runs 4 m beside
    assert net.successors('flyover', 1) == [] and net.successors('flyover', -1) == []
    assert net.successors('parallel', 1) == [] and net.successors('parallel', -1) == []
    assert net.successors('spur', 1) == []  # blocked: no smooth move at its end


def test_paths_ahead_branch_at_the_switch(net):
    paths = net.paths_ahead('approach', 250.0, 1, 200.0)
    assert sorted(p[-1].track_id for p in paths) == ['diverging', 'straight']
    assert all(sum(leg.length_m for leg in p) == pytest.approx(200.0) for p in paths)
    back = net.paths_ahead('straight', 50.0, -1, 400.0)
    assert [[leg.track_id for leg in p] for p in back] == [['straight', 'approach']]
    assert sum(leg.length_m for leg in back[0]) == pytest.approx(50.0 + 300.0)  # ends at the dead end


def test_nearby_finds_parallel_tracks(net):
    x, y, _ = net.xy_at('approach', 200.0)
    found = {p.track_id: p.distance_m for p in net.nearby(x, y, 10.0)}
    assert found['approach'] == pytest.approx(0.0, abs=1e-6)
    assert found['parallel'] == pytest.approx(4.0, abs=0.01)


def test_self_overlapping_way_rejected():
    with pytest.raises(TrackMapError, match='feature back: self-overlapping way'):
        TrackMap.from_geojson(collection(line([[18.0, 49.0], [18.002, 49.0], [18.001, 49.0]], 'back')))


@pytest.mark.skipif(not __import__('rcas_common.paths', fromlist=['x']).ostrava_map_path().exists(),
                    reason='the Ostrava OSM map is not in ../shared/data')
def test_ostrava_network_loads_fast_and_reports_its_graph():
    import time

    from rcas_common.paths import ostrava_map_path

    t0 = time.perf_counter()
    m = TrackMap.from_geojson_file(ostrava_map_path())
    elapsed = time.perf_counter() - t0
    assert elapsed < 2.0
    assert m.report.ways == 320
    assert m.report.length_km == pytest.approx(123.0, abs=1.0)
    assert m.report.junctions == 78
    assert m.report.dead_ends == 14
    assert sum(1 for refs in m.routes.values() if '11' in refs) > 50


def test_load_map_builds_once_per_file(tmp_path):
    import json

    from rcas_common.track_map import load_map

    path = tmp_path / 'm.geojson'
    path.write_text(json.dumps(collection(line([[18.0, 49.0], [18.001, 49.0]]))))
    first = load_map(path)
    assert load_map(path) is first                  # the nodes of one tram share it
    path.write_text(json.dumps(collection(line([[18.0, 49.0], [18.002, 49.0]]))))
    assert load_map(path) is not first              # changed on disk: loaded again
    with pytest.raises(TrackMapError, match='cannot read map'):
        load_map(tmp_path / 'absent.geojson')


def test_fouling_distance_is_the_geometry_behind_the_merge_walked_once():
    net = TrackMap.from_geojson_file(default_map_path('test_network.geojson'))
    after = Leg('approach', -1, 300.0, 0.0)
    # the same merge seen from a tram 250 m and 120 m before it: one distance, one walk
    far = net.fouling_distance_m((Leg('straight', -1, 250.0, 0.0), after), 250.0, 'diverging')
    near = net.fouling_distance_m((Leg('straight', -1, 120.0, 0.0), after), 120.0, 'diverging')
    assert far == near == pytest.approx(45.5, abs=0.5)
    assert len(net._fouling) == 1
    # a tram already inside the fouling zone still gets the zone's full length
    assert net.fouling_distance_m((Leg('straight', -1, 20.0, 0.0), after), 20.0, 'diverging') == far
    # a track that never comes near: no zone
    assert net.fouling_distance_m((Leg('parallel', -1, 500.0, 0.0),), 300.0, 'straight') == 0.0


# -- maps from real exports (issue 10.8) ----------------------------------------------

_GEOD = Geod(ellps='WGS84')
_LAT0, _LON0 = 49.83, 18.25


def _lonlat(east_m: float, north_m: float) -> list[float]:
    lon, lat, _ = _GEOD.fwd(_LON0, _LAT0, 90.0, east_m)
    lon, lat, _ = _GEOD.fwd(lon, lat, 0.0, north_m)
    return [lon, lat]


def _way(points, **props):
    return {'type': 'Feature', 'properties': props,
            'geometry': {'type': 'LineString', 'coordinates': [_lonlat(*p) for p in points]}}


@pytest.mark.parametrize('key, props, expect', [
    ('properties.id', lambda k: {'id': f'trk-{k}'}, 'trk-0'),
    ('properties.@id', lambda k: {'@id': f'way/{100 + k}'}, 'way/100'),
    ('properties.ref', lambda k: {'ref': f'{k + 1}a'}, '1a'),
    ('feature index', lambda k: {'ref': 'same'}, '0'),   # a ref shared by two: not an id
])
def test_track_ids_from_the_usual_places(key, props, expect):
    m = TrackMap.from_geojson(collection(_way([(0, 0), (100, 0)], **props(0)),
                                         _way([(0, 50), (100, 50)], **props(1))))
    assert m.report.id_key == key and f'ids from {key}' in str(m.report)
    assert expect in m.tracks and len(m.tracks) == 2


def _switch_ways():
    # a toe at (0, 0), a straight leg east and a leg curving away to the north-east
    toe = _way([(-100, 0), (0, 0)], id='toe')
    straight = _way([(0, 0), (100, 0)], id='straight')
    diverging = _way([(0, 0), (30, 1.5), (60, 6), (100, 16)], id='diverging')
    return toe, straight, diverging


def test_stated_connectivity_is_used_instead_of_geometry():
    m = TrackMap.from_geojson(collection(*_switch_ways()))
    assert sorted(m.successors('toe', 1)) == [('diverging', 1), ('straight', 1)]   # inferred
    relations = [
        {'type': 'Feature', 'geometry': None, 'properties': {
            'type': 'netRelation', 'id': 'r1', 'elementA': 'toe', 'positionOnA': 1,
            'elementB': 'straight', 'positionOnB': 0, 'navigability': 'Both'}},
        {'type': 'Feature', 'geometry': None, 'properties': {   # a spur that may only be left
            'type': 'netRelation', 'id': 'r2', 'elementA': 'diverging', 'positionOnA': 0,
            'elementB': 'toe', 'positionOnB': 1, 'navigability': 'AB'}},
    ]
    m = TrackMap.from_geojson(collection(*_switch_ways(), *relations))
    assert m.report.connections == 2 and 'connectivity from 2 stated relations' in str(m.report)
    assert m.successors('toe', 1) == [('straight', 1)]
    assert m.successors('diverging', -1) == [('toe', -1)]
    assert m.successors('straight', -1) == [('toe', -1)]
    bad = dict(relations[0], properties=dict(relations[0]['properties'], elementB='nowhere'))
    with pytest.raises(TrackMapError, match="netRelation r1: no track 'nowhere'"):
        TrackMap.from_geojson(collection(*_switch_ways(), bad))


@pytest.mark.parametrize('angle_deg', [3.0, 8.0, 14.0, 40.0, 90.0])
def test_a_diamond_crossing_is_passable_straight_through_only(angle_deg):
    a = math.radians(angle_deg)
    ways = [_way([(-100, 0), (0, 0)], id='a_in'), _way([(0, 0), (100, 0)], id='a_out'),
            _way([(-100 * math.cos(a), -100 * math.sin(a)), (0, 0)], id='b_in'),
            _way([(0, 0), (100 * math.cos(a), 100 * math.sin(a))], id='b_out')]
    m = TrackMap.from_geojson(collection(*ways))
    assert m.successors('a_in', 1) == [('a_out', 1)]
    assert m.successors('b_in', 1) == [('b_out', 1)]
    assert m.report.crossings == 1 and m.report.switches == 0


def test_ids_listed_on_request(capsys):
    from rcas_common.track_map import main

    assert main([str(default_map_path('test_network.geojson')), '--ids']) == 0
    out = capsys.readouterr().out
    assert 'ids from id' in out and 'parallel\t550.0 m' in out and 'beyond#1' in out


def _corridor_check(m: TrackMap, width_m: float, n: int, seed: int, cell_m: float = 25.0) -> tuple[int, int]:
    """Random points around the map's tracks: (inside the corridor, within width exactly)."""
    corridor = m.corridor(width_m, cell_m)
    rng = np.random.default_rng(seed)
    pts = m._index.data[rng.integers(0, len(m._index.data), n)]
    pts = pts + rng.uniform(-4 * width_m, 4 * width_m, pts.shape)
    inside = near = 0
    loose = corridor.outer_m
    for x, y in pts:
        lat, lon = m.to_latlon(float(x), float(y))
        exact = min((p.distance_m for p in m.nearby(float(x), float(y), loose + 10.0)), default=math.inf)
        got = (lat, lon) in corridor
        if exact <= width_m:
            assert got, f'a point {exact:.1f} m from a track is outside the {width_m} m corridor'
            near += 1
        if got:
            assert exact <= loose, f'a point {exact:.1f} m from every track is inside the {width_m} m corridor'
            inside += 1
    return inside, near


def test_the_corridor_holds_every_point_near_a_track_and_none_far():
    m = TrackMap.from_geojson_file(default_map_path('test_network.geojson'))
    inside, near = _corridor_check(m, 100.0, 3000, seed=1)
    assert near > 500 and inside < 1.6 * near
    # the collision node's "surely on a track" raster: fine cells, a tight outer bound
    inside, near = _corridor_check(m, 15.0, 3000, seed=3, cell_m=10.0)
    assert near > 300 and m.corridor(15.0, 10.0).outer_m < 50.0
    assert (math.nan, math.nan) not in m.corridor(100.0)
    assert m.corridor(100.0) is m.corridor(100.0)


@pytest.mark.skipif(not __import__('rcas_common.paths', fromlist=['x']).ostrava_map_path().exists(),
                    reason='the Ostrava OSM map is not in ../shared/data')
def test_the_corridor_of_the_ostrava_network():
    from rcas_common.paths import ostrava_map_path

    m = TrackMap.from_geojson_file(ostrava_map_path())
    inside, near = _corridor_check(m, 100.0, 3000, seed=2)
    assert near > 500 and inside < 1.6 * near
    assert len(m.corridor(100.0).cells) < 100_000 and len(m.corridor(15.0, 10.0).cells) < 500_000


def test_point_grid_answers_as_a_search_over_every_point():
    """The map's spatial index against brute force: points within a radius (cell corners,
    radii from below a cell to many cells), the nearest point from near and far, pairs."""
    rng = np.random.default_rng(7)
    # clustered points along a few lines (as track points) and some strays
    t = rng.uniform(0.0, 1.0, 3000)
    pts = np.concatenate([np.column_stack([t * 2000.0, 300.0 + 50.0 * np.sin(t * 9.0)]),
                          np.column_stack([500.0 + 10.0 * t, t * 1500.0]),
                          rng.uniform(-100.0, 2100.0, (200, 2))])
    grid = PointGrid(pts, 25.0)
    queries = np.concatenate([rng.uniform(-3000.0, 5000.0, (300, 2)), pts[::37] + rng.normal(0, 5, (len(pts[::37]), 2)),
                              [[0.0, 0.0], [25.0, 25.0], grid.mins, grid.maxes]])
    within_counts = []
    for x, y in queries:
        d = np.hypot(pts[:, 0] - x, pts[:, 1] - y)
        assert grid.nearest_distance(x, y) == pytest.approx(d.min(), abs=1e-9)
        for r in (0.5, 12.0, 60.0, 400.0):
            got = np.sort(grid.within(x, y, r))
            assert got.tolist() == np.flatnonzero(d <= r).tolist()
            within_counts.append(len(got))
    assert max(within_counts) > 500 and min(within_counts) == 0      # the look-ups and the pass both ran
    few = pts[::20]
    brute = {(i, j) for i in range(len(few)) for j in range(i + 1, len(few))
             if math.hypot(*(few[i] - few[j])) <= 30.0}
    assert set(grid_pairs := PointGrid(few, 30.0).pairs_within(30.0)) == brute and len(grid_pairs) == len(brute) > 50
    with pytest.raises(TrackMapError):
        PointGrid(np.zeros((0, 2)))


def test_running_directions_of_a_double_track_pair():
    # 'approach' and 'parallel' run side by side 4 m apart, 'parallel' on approach's right
    net = TrackMap.from_geojson_file(default_map_path('test_network.geojson'))
    right = net.running_directions('right')
    assert right['approach'] == -1 and right['parallel'] == 1     # the other track on the driver's left
    assert right['straight'] == -1       # the switch's straight leg goes on beside 'parallel'
    assert 'diverging' not in right      # it leaves the pair: driven either way
    left = net.running_directions('left')
    assert {k: -v for k, v in left.items()} == right
    with pytest.raises(TrackMapError, match='running side'):
        net.running_directions('middle')


def test_the_scalar_queries_give_the_vectorised_values_to_the_bit():
    """project_on and xy_at walk a few segments in Python floats (the estimator's and the
    decision's 10 Hz queries); they must give what the numpy projection over the same
    segments gives, bit for bit, on a short curve (the scalar path) and a long one (numpy)."""
    k = np.arange(121)
    arc = [[18.0 + 0.0004 * math.sin(i / 20.0), 49.0 + 0.0002 * i] for i in k]
    tm = TrackMap.from_geojson(collection(line(arc[:21], 'short'), line([[x + 0.01, y] for x, y in arc], 'long')))
    rng = np.random.default_rng(3)
    checked = 0
    for tid in ('short', 'long'):
        length = tm.tracks[tid].length_m
        for s in rng.uniform(-20.0, length + 20.0, 200):
            x, y, _ = tm.xy_at(tid, float(s))
            x, y = x + rng.normal(0.0, 8.0), y + rng.normal(0.0, 8.0)
            assert tm.project_on(tid, x, y) == tm.project_xy(x, y, track_ids=[tid])
            checked += 1
            # a window: the projection onto its segments, as brute force has it
            lo, hi = float(s) - 60.0, float(s) + 60.0
            got = tm.project_on(tid, x, y, lo, hi)
            t = tm.tracks[tid]
            i0 = min(max(int(np.searchsorted(t.s, lo, side='right')) - 1, 0), len(t.s) - 2)
            i1 = min(max(int(np.searchsorted(t.s, hi, side='left')), 1), len(t.s) - 1)
            a, b = t.xy[i0:max(i1, i0 + 1)], t.xy[i0 + 1:max(i1, i0 + 1) + 1]
            d = b - a
            u = np.clip(((x - a[:, 0]) * d[:, 0] + (y - a[:, 1]) * d[:, 1]) / (d * d).sum(axis=1), 0.0, 1.0)
            dist = np.hypot(a[:, 0] + u * d[:, 0] - x, a[:, 1] + u * d[:, 1] - y)
            assert got.distance_m == pytest.approx(dist.min(), abs=1e-9)
            assert lo - 60.0 <= got.s_m <= hi + 60.0 or not 0.0 <= s <= length
    assert checked == 400 and len(tm.tracks['long'].s) > 100 and len(tm.tracks['short'].s) < 25


def test_within_distance_is_distance_to_nearest_within(net):
    rng = np.random.default_rng(5)
    x0, y0, _ = net.xy_at('approach', 150.0)
    points = rng.normal(0.0, 40.0, (3000, 2)) + (x0, y0)
    for limit in (3.0, 25.0):
        got = [net.within_distance(x, y, limit) for x, y in points]
        assert got == [net.distance_to_nearest(x, y) <= limit for x, y in points]
        assert 100 < sum(got) < 2900       # both answers were given
    again = [net.within_distance(x, y, 25.0) for x, y in points]      # from the remembered cells
    assert again == [net.distance_to_nearest(x, y) <= 25.0 for x, y in points]


def test_nearby_in_python_floats_is_the_vectorised_answer_to_the_bit(net):
    """nearby over a few index cells walks Python floats; it must give the projections the
    numpy path gives (every segment near at once, the nearest per track, nearest first),
    bit for bit and in the same order, and fall back to numpy for a wide radius."""

    vectorised = net._nearby_vectorised
    rng = np.random.default_rng(11)
    found = 0
    for tid in net.tracks:
        for s in rng.uniform(0.0, net.tracks[tid].length_m, 60):
            x, y, _ = net.xy_at(tid, float(s))
            x, y = x + rng.normal(0.0, 6.0), y + rng.normal(0.0, 6.0)
            for radius in (10.0, 15.0):
                assert net._index.within_few(x, y, radius + net._index_spacing) is not None
                got = net.nearby(x, y, radius)
                assert got == vectorised(x, y, radius)
                found += len(got)
            assert net._index.within_few(x, y, 300.0) is None       # numpy's, unchanged
            assert net.nearby(x, y, 300.0) == vectorised(x, y, 300.0)
    assert found > 200
    # far from every track: nothing, either way
    x, y, _ = net.xy_at(next(iter(net.tracks)), 0.0)
    assert net.nearby(x + 5000.0, y + 5000.0, 10.0) == [] == vectorised(x + 5000.0, y + 5000.0, 10.0)


@pytest.mark.skipif(not __import__('rcas_common.paths', fromlist=['x']).ostrava_map_path().exists(),
                    reason='Ostrava map not present')
def test_ostrava_running_directions_hold_in_pointwork():
    from rcas_common.paths import ostrava_map_path

    m = TrackMap.from_geojson_file(ostrava_map_path())
    right = m.running_directions('right')
    # way/323347764 runs 3.2-3.8 m beside way/323347763 for its whole 54 m; a junction piece
    # passes 2.3 m on its other side at one sample: it is still 763's pair, driven the other way
    # (their s run opposite ways, so both +1)
    assert right['way/323347763'] == 1 and right['way/323347764'] == 1
    # the middle track of three (a siding between the two running lines) is driven either way
    assert 'way/29045663' not in right
    assert 265 <= len(right) <= 280 and len(right) < len(m.tracks) == 320
