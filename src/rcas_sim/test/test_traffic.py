"""The traffic core: driving on sight, stops, merges worked one tram at a time, and the
collisions of what goes wrong, on the bundled maps."""

from __future__ import annotations

import math

import pytest

from rcas_common.track_map import Leg, TrackMap, default_map_path
from rcas_sim.lines import Route
from rcas_sim.traffic import CLEAR_M, SIGNAL_M, TRAM_LENGTH_M, Driver, Traffic, TramPlan, merges_on

DRIVER = Driver(line_speed_mps=10.0, service_decel_mps2=1.0, standstill_gap_m=2.0)


@pytest.fixture(scope='module')
def depot() -> TrackMap:
    return TrackMap.from_geojson_file(default_map_path())


@pytest.fixture(scope='module')
def net() -> TrackMap:
    return TrackMap.from_geojson_file(default_map_path('test_network.geojson'))


def straight(track_map: TrackMap) -> Route:
    length = track_map.tracks['depot_1'].length_m
    return Route((Leg('depot_1', 1, 0.0, length),), (0.0,))


def run(traffic: Traffic, seconds: float) -> None:
    while traffic.t < seconds - 1e-9:
        traffic.advance()


def test_a_follower_stops_its_standstill_gap_behind_a_standing_tram(depot):
    route = straight(depot)
    traffic = Traffic(depot, [TramPlan(1, route, 400.0, depart_s=1e9, driver=DRIVER),
                              TramPlan(2, route, 100.0, driver=DRIVER)])
    run(traffic, 120.0)
    gap, j, _ = traffic.ahead(1)
    assert j == 0 and traffic.motion[1].v == 0.0
    assert DRIVER.standstill_gap_m - 0.1 <= gap <= DRIVER.standstill_gap_m + 0.4, gap
    assert traffic.collisions == []


def test_a_stop_is_served_and_dwelt_at(depot):
    traffic = Traffic(depot, [TramPlan(1, straight(depot), 50.0, stops=((300.0, 20.0),), driver=DRIVER)])
    standing = 0.0
    while traffic.t < 120.0:
        traffic.advance()
        if traffic.motion[0].v == 0.0 and abs(traffic.motion[0].d - 300.0) < 3.0:
            standing += 0.1
    assert traffic.motion[0].stop == 1
    assert 19.5 <= standing <= 20.5, standing
    assert traffic.motion[0].d > 400.0


def test_an_inattentive_driver_runs_into_the_tram_ahead_unless_warned(depot):
    route = straight(depot)
    plans = [TramPlan(1, route, 500.0, depart_s=1e9, driver=DRIVER),
             TramPlan(2, route, 100.0, driver=DRIVER, inattentive=True)]
    traffic = Traffic(depot, plans)
    run(traffic, 80.0)
    assert [(c.a, c.b, c.kind) for c in traffic.collisions] == [(1, 0, 'rear')]   # 1 ran into 0
    assert traffic.collisions[0].speed_mps == pytest.approx(10.0, abs=0.2)
    # warned 60 m short at 10 m/s: 1 s to react, then 1.3 m/s^2 stops it in 38 m + 10 m
    warned = Traffic(depot, plans)
    while warned.ahead(1)[0] > 60.0:
        warned.advance()
    warned.warn(1, reaction_time_s=1.0)
    run(warned, 80.0)
    assert warned.collisions == []
    assert 0.0 < warned.ahead(1)[0] < 20.0


def test_a_warned_driver_does_not_move_off_while_the_tone_sounds(depot):
    route = straight(depot)
    plans = [TramPlan(1, route, 100.0, driver=DRIVER)]
    for sounding, moved in ((False, True), (True, False)):
        traffic = Traffic(depot, plans)
        run(traffic, 20.0)                          # at line speed
        traffic.warn(0, reaction_time_s=1.0)
        while traffic.motion[0].v > 0.0 or traffic.t < 22.0:
            if sounding:
                traffic.hold(0, traffic.t + 0.1 + 1e-6)
            traffic.advance()
        stopped_at = traffic.motion[0].d
        for _ in range(50):                         # 5 s more, the tone still on (or not)
            if sounding:
                traffic.hold(0, traffic.t + 0.1 + 1e-6)
            traffic.advance()
        assert (traffic.motion[0].d > stopped_at + 1.0) == moved
    # the tone ends: he drives on
    for _ in range(50):
        traffic.advance()
    assert traffic.motion[0].v > 0.0


def merge_routes(net: TrackMap) -> tuple[Route, Route]:
    """Two paths merging at the approach track's end (the switch driven backwards)."""
    a_len = net.tracks['approach'].length_m
    s_len, d_len = net.tracks['straight'].length_m, net.tracks['diverging'].length_m
    a = Route((Leg('straight', -1, s_len, 0.0), Leg('approach', -1, a_len, 0.0)), (0.0, s_len))
    b = Route((Leg('diverging', -1, d_len, 0.0), Leg('approach', -1, a_len, 0.0)), (0.0, d_len))
    return a, b


def test_a_merge_is_given_to_one_tram_at_a_time(net):
    a, b = merge_routes(net)
    assert [m.track_id for _, m in merges_on(net, a)] == ['approach']
    d_a, d_b = merges_on(net, a)[0][0], merges_on(net, b)[0][0]
    # both 120 m from the merge point at the same speed
    plans = [TramPlan(1, a, d_a - 120.0, driver=DRIVER), TramPlan(2, b, d_b - 120.0, driver=DRIVER)]
    traffic = Traffic(net, plans)
    waited = [0.0, 0.0]
    a_cleared = b_entered = math.inf
    while traffic.t < 90.0:
        traffic.advance()
        for i in range(2):
            if traffic.motion[i].v == 0.0 and abs(traffic.motion[i].d - traffic.signal_at(i, 0)) < 2.0:
                waited[i] += 0.1
        if traffic.motion[0].d - TRAM_LENGTH_M > d_a + CLEAR_M:
            a_cleared = min(a_cleared, traffic.t)
        if traffic.motion[1].d > d_b:
            b_entered = min(b_entered, traffic.t)
    assert traffic.collisions == []
    assert waited[0] == 0.0 and waited[1] > 1.0, waited   # the first to ask goes first, the other waits
    assert a_cleared < b_entered < 60.0, (a_cleared, b_entered)   # until the first has cleared
    # the signal stands before the fouling point (SIGNAL_M at least)
    assert d_b - traffic.signal_at(1, 0) >= SIGNAL_M


def signal_run(net: TrackMap, a_back_m: float, b_back_m: float) -> tuple[Traffic, float, float]:
    """Tram 1 on the straight leg, tram 2 on the diverging one running its signal, so far
    back from the merge point; the traffic and both trams' path distances of the merge."""
    a, b = merge_routes(net)
    d_a, d_b = merges_on(net, a)[0][0], merges_on(net, b)[0][0]
    plans = [TramPlan(1, a, d_a - a_back_m, driver=DRIVER),
             TramPlan(2, b, d_b - b_back_m, driver=DRIVER, runs_signals=True)]
    return Traffic(net, plans), d_a, d_b


def test_a_tram_running_its_signal_meets_the_other_in_the_merge(net):
    traffic, _, _ = signal_run(net, 120.0, 120.0)
    run(traffic, 60.0)
    kinds = [c.kind for c in traffic.collisions]
    assert kinds and kinds[0] == 'flank', kinds
    assert traffic.collisions[0].speed_mps > 5.0


def test_a_runner_stopped_by_a_warning_waits_for_the_merge(net):
    # Tram 2 runs its signal towards a merge that tram 1 holds. Warned 105 m before the merge
    # point (55 m before its signal), it stops; it then obeys its signal and waits there
    # until tram 1 has cleared the merge (before: it moved off again and ran into tram 1).
    traffic, d_a, d_b = signal_run(net, 150.0, 120.0)
    warned_at = stood = math.inf
    a_cleared = b_entered = math.inf
    while traffic.t < 90.0:
        traffic.advance()
        m = traffic.motion[1]
        if math.isinf(warned_at) and m.d > d_b - 105.0:
            warned_at = traffic.t
            traffic.warn(1, 1.0, 1.5)
        if warned_at < traffic.t and m.v == 0.0:
            stood = min(stood, traffic.t)
        if traffic.motion[0].d - TRAM_LENGTH_M > d_a + CLEAR_M:
            a_cleared = min(a_cleared, traffic.t)
        if m.d > d_b:
            b_entered = min(b_entered, traffic.t)
    assert traffic.collisions == [], traffic.collisions
    assert warned_at < stood < a_cleared < b_entered < 90.0, (warned_at, stood, a_cleared, b_entered)


def test_a_tram_standing_in_the_merge_from_the_other_leg_is_stopped_short_of(net):
    # Tram 2 stands 10 m before the merge point on its leg, inside the fouling zone (a runner
    # that stopped there); tram 1, given the merge, stops short of its own fouling point on
    # sight, as behind a tram ahead (before: it drove on into tram 2).
    a, b = merge_routes(net)
    d_a, d_b = merges_on(net, a)[0][0], merges_on(net, b)[0][0]
    plans = [TramPlan(1, a, d_a - 120.0, driver=DRIVER),
             TramPlan(2, b, d_b - 10.0, depart_s=1e9, driver=DRIVER)]
    traffic = Traffic(net, plans)
    run(traffic, 60.0)
    assert traffic.collisions == [], traffic.collisions
    to_foul = d_a - traffic._foul[0][0] - traffic.motion[0].d
    assert traffic.motion[0].v == 0.0
    assert DRIVER.standstill_gap_m - 0.1 <= to_foul <= DRIVER.standstill_gap_m + 0.5, to_foul


def test_a_tram_entering_waits_until_its_start_is_clear(depot):
    route = straight(depot)
    plans = [TramPlan(1, route, 10.0, depart_s=1e9, driver=DRIVER),
             TramPlan(2, route, 0.0, depart_s=5.0, driver=DRIVER, enters_at_departure=True)]
    traffic = Traffic(depot, plans)
    run(traffic, 20.0)
    assert not traffic.present(1) and traffic.collisions == []
    assert math.isinf(traffic.ahead(0)[0])
    assert TRAM_LENGTH_M > 10.0


def test_a_follower_through_the_merge_is_no_flank_collision(net):
    # The leader has just taken the merge from the straight leg (its rear still before the
    # merge point, in the fouling zone); the follower, on the diverging leg, stands 7 m
    # behind that rear along its path, then follows on sight: both are in the merge's zone,
    # from two legs, and never touch.
    a, b = merge_routes(net)
    d_a, d_b = merges_on(net, a)[0][0], merges_on(net, b)[0][0]
    plans = [TramPlan(1, a, d_a + 3.0, driver=DRIVER),
             TramPlan(2, b, d_b + 3.0 - TRAM_LENGTH_M - 7.0, driver=DRIVER)]
    traffic = Traffic(net, plans)
    gap, j, _ = traffic.ahead(1)
    assert j == 0 and gap == pytest.approx(7.0, abs=0.01)
    least = gap
    while traffic.t < 30.0:
        traffic.advance()
        least = min(least, traffic.ahead(1)[0])
    assert traffic.collisions == [], traffic.collisions
    assert traffic.motion[1].d > d_b + 20.0 and least > 0.5     # it did follow through the merge
