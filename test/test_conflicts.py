"""Closed-loop conflict scenarios (issue: beyond the stationary leader): the driver brakes
t_r after the warning; no scenario may end in a collision, none on a parallel track may warn."""

from __future__ import annotations

import pytest

from rcas_braking.model import TramType
from rcas_braking.node import default_tram_type_file
from rcas_bringup.conflicts import Conflict, run_conflict
from rcas_common.track_map import Leg, TrackMap, default_map_path


@pytest.fixture(scope='module')
def tram() -> TramType:
    return TramType.from_yaml(default_tram_type_file())


@pytest.fixture(scope='module')
def depot() -> TrackMap:
    return TrackMap.from_geojson_file(default_map_path())


@pytest.fixture(scope='module')
def net() -> TrackMap:
    return TrackMap.from_geojson_file(default_map_path('test_network.geojson'))


def depot_leg(s_from, s_to):
    return (Leg('depot_1', 1 if s_to > s_from else -1, s_from, s_to),)


@pytest.mark.parametrize('kmh', [20.0, 35.0, 50.0, 65.0])
def test_standing_leader(depot, tram, kmh):
    c = Conflict('standing', depot_leg(50.0, 1000.0), kmh / 3.6, depot_leg(600.0, 1000.0), 0.0)
    out = run_conflict(depot, c, tram)
    assert out.warnings > 0 and out.min_gap_m > 0.0, (kmh, out.min_gap_m)


@pytest.mark.parametrize('kmh', [30.0, 50.0, 65.0])
def test_slower_leader(depot, tram, kmh):
    c = Conflict('slower', depot_leg(50.0, 1000.0), kmh / 3.6, depot_leg(200.0, 1000.0), 4.0)
    out = run_conflict(depot, c, tram)
    assert out.warnings > 0 and out.min_gap_m > 0.0, (kmh, out.min_gap_m)


@pytest.mark.parametrize('kmh', [30.0, 45.0])
def test_leader_braking_ahead(depot, tram, kmh):
    c = Conflict('braking leader', depot_leg(50.0, 1000.0), kmh / 3.6, depot_leg(130.0, 1000.0),
                 kmh / 3.6, other_brakes_at_s=5.0, other_decel_mps2=1.2)
    out = run_conflict(depot, c, tram)
    assert out.warnings > 0 and out.min_gap_m > 0.0, (kmh, out.min_gap_m)


@pytest.mark.parametrize('kmh', [20.0, 40.0])
def test_head_on_on_a_single_track(depot, tram, kmh):
    c = Conflict('head-on', depot_leg(50.0, 1000.0), kmh / 3.6, depot_leg(950.0, 0.0), 8.0,
                 other_reacts_to_denm=True)
    out = run_conflict(depot, c, tram)
    assert out.warnings > 0 and out.min_gap_m > 0.0, (kmh, out.min_gap_m)


@pytest.mark.parametrize('kmh', [20.0, 40.0])
def test_passing_on_a_parallel_track_never_warns(net, tram, kmh):
    mine = (Leg('approach', 1, 20.0, 300.0), Leg('straight', 1, 0.0, 300.0))
    theirs = (Leg('parallel', -1, 500.0, 0.0),)
    c = Conflict('parallel', mine, kmh / 3.6, theirs, kmh / 3.6, duration_s=30.0, expect_conflict=False)
    out = run_conflict(net, c, tram)
    assert out.warnings == 0 and out.last_judged


def test_leader_whose_cams_stop_ends_in_the_safe_state(depot, tram):
    c = Conflict('CAMs stop', depot_leg(50.0, 1000.0), 30 / 3.6, depot_leg(300.0, 1000.0), 0.0,
                 cams_stop_at_s=5.0, duration_s=25.0)
    out = run_conflict(depot, c, tram)
    assert out.degraded_s > 10.0            # the decision says it cannot judge, every tick
    assert not out.last_judged or out.levels[-1] == 2  # degraded or warning at the end, never silence
