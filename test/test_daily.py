"""Daily operation with the graph in the loop (issue 11): stops, queues, trams meeting and
passing must not sound the warning; the scenes are what they say they are."""

from __future__ import annotations

import math

import pytest

from rcas_bringup.daily import Fleet, depot_scene, ostrava_scenes, run_scene
from rcas_collision.decision import LEVEL_WARNING
from rcas_common.paths import ostrava_map_path
from rcas_common.track_map import default_map_path, load_map

OSTRAVA = ostrava_map_path()


def drive(track_map, scene, seed=7):
    """The fleet alone (no graph): my least gap, how long I stood queued, my standstill gaps."""
    f = Fleet(track_map, scene, seed)
    me = scene.trams[0]
    end = (me.depart_s if me.enters_at_departure else 0.0) + scene.duration_s
    least, queued, standstill = math.inf, 0.0, []
    while f.t < end - 1e-9:
        gaps = [f.ahead(i)[0] for i in range(len(scene.trams))]
        least = min(least, min(g for g in gaps))
        if f.motion[0].v == 0.0 and gaps[0] < 5.0:
            queued += 0.1
            standstill.append(gaps[0])
        f.advance()
    return least, queued, standstill, f


def test_depot_yard_scene_queues_nose_to_tail():
    track_map = load_map(default_map_path())
    scene = depot_scene()
    least, queued, standstill, f = drive(track_map, scene)
    assert least > 1.4                              # nobody touches
    assert queued > 5.0 and 1.5 <= min(standstill) and max(standstill) <= 3.5
    assert max(m.v for m in f.motion) <= 15.0 / 3.6 + 1e-6


def test_depot_yard_with_the_graph_is_quiet():
    track_map = load_map(default_map_path())
    r = run_scene(track_map, depot_scene())
    print(r.events)
    assert r.collisions == 0 and r.least_gap_m > 1.4 and r.queued_s > 5.0
    assert r.warnings == 0                                     # no tone at any queue
    assert r.degraded_share <= 0.01
    # every decision a driver saw while standing in the queue was judged and silent
    standing = [tr for tr in r.trace if tr[1] == 0.0 and tr[2] < 5.0]
    assert standing and all(tr[3] != LEVEL_WARNING for tr in standing)


@pytest.mark.skipif(not OSTRAVA.exists(), reason=f'the Ostrava OSM map is not at {OSTRAVA}')
def test_ostrava_scenes_are_what_they_say():
    track_map = load_map(OSTRAVA)
    scenes = {s.name: s for s in ostrava_scenes(track_map, str(OSTRAVA))}
    assert {'line_11_queue_of_three', 'line_11_parallel_passes', 'line_11_facing_switch',
            'line_11_trailing_switch'} <= set(scenes)
    least, queued, standstill, f = drive(track_map, scenes['line_11_queue_of_three'])
    assert least > 1.4 and queued > 30.0 and 1.5 <= min(standstill) and max(standstill) <= 3.5
    stops = scenes['line_11_queue_of_three'].trams[0].stops
    assert all(400.0 <= b[0] - a[0] <= 600.0 and 20.0 <= a[1] <= 60.0 for a, b in zip(stops, stops[1:]))
    # the parallel passes come within 3-6 m side by side, never on my track
    s = scenes['line_11_parallel_passes']
    f = Fleet(track_map, s, 7)
    nearest = {}
    while f.t < s.duration_s:
        x, y, _ = track_map.xy_at(*f.place(0)[:2])
        for j in range(1, len(s.trams)):
            if f.present(j):
                ox, oy, _ = track_map.xy_at(*f.place(j)[:2])
                nearest[j] = min(nearest.get(j, math.inf), math.hypot(ox - x, oy - y))
        assert f.ahead(0)[1] == -1
        f.advance()
    assert len(nearest) == 4 and all(3.0 <= d <= 6.0 for d in nearest.values())


@pytest.mark.skipif(not OSTRAVA.exists(), reason=f'the Ostrava OSM map is not at {OSTRAVA}')
def test_a_queue_of_three_with_the_graph_is_quiet():
    track_map = load_map(OSTRAVA)
    scene = next(s for s in ostrava_scenes(track_map, str(OSTRAVA)) if s.name == 'line_11_queue_of_three')
    r = run_scene(track_map, scene)
    print(r.events)
    assert r.collisions == 0 and r.queued_s > 30.0 and r.stops_served >= 3
    assert r.degraded_share <= 0.01
    # One tone at most: a driver drawing up at 19 km/h 15 m behind a tram that has just
    # stopped, within 1 sigma of eq. 3 on the true state, while his braking shows too weak
    # to stop short on the estimate (README, daily operation)
    assert r.warnings <= 1
    for t, level, status in r.events:
        if level == LEVEL_WARNING:
            row = next(tr for tr in r.trace if tr[0] == t)
            v, gap = row[1], row[2]
            assert 'braking under way' in status and v < 6.0 and gap > 1.4
