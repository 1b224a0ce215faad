"""The closed loop with the node graph in it (issue: beyond the stationary leader): a driver
braking t_r after the graph's warning must stop short of the other tram in every conflict
scenario; trams on parallel tracks never warn; a leader whose CAMs stop ends degraded or
warned, never silent. The deployed decision: d_s = 1 m widened by 2 sigma."""

from __future__ import annotations

import math

import pytest

from rcas_braking.model import TramType
from rcas_braking.node import default_tram_type_file
from rcas_bringup.bags import read_decoded
from rcas_bringup.closed_loop import DEPLOYED, OSTRAVA_MERGES, ostrava_scenarios, run_in_the_loop, scenarios
from rcas_bringup.conflicts import last_moment_s, run_conflict
from rcas_bringup.fieldtests import PAPER_TABLE_I
from rcas_bringup.tram import merge_overrides
from rcas_collision.decision import DecisionConfig
from rcas_common.paths import ostrava_map_path
from rcas_common.track_map import default_map_path, load_map

SCENARIOS = {s.name: s for s in scenarios()}
OSTRAVA = ostrava_map_path()


@pytest.fixture(scope='module')
def tram() -> TramType:
    return TramType.from_yaml(default_tram_type_file())


@pytest.mark.parametrize('name', sorted(SCENARIOS))
def test_scenario_with_the_graph_in_the_loop(name, tram):
    s = SCENARIOS[name]
    track_map = load_map(s.map_file or default_map_path())
    o = run_in_the_loop(track_map, s.conflict, tram, overrides=s.overrides(DEPLOYED), seed=7, model=s.model).outcome
    lead = last_moment_s(track_map, s.conflict, tram) - o.first_warning_s if s.approach else math.nan
    print(f'{name}: graph warned at {o.first_warning_s:.1f} s ({lead:+.1f} s before the last moment), '
          f'least true gap {o.min_gap_m:.2f} m')
    if s.approach:
        # issue 11: warned 0-2 s before the last moment a driver braking t_r after it stops short
        assert 0.0 <= lead <= s.lead_within_s
    if s.conflict.cams_stop_at_s < math.inf:
        assert o.degraded_s > 10.0                                   # says it cannot judge
        assert not o.last_judged or o.levels[-1] == 2                # never silence
    elif not s.conflict.expect_conflict:
        assert o.warnings == 0 and o.last_judged and o.min_gap_m > 0.0
    else:
        assert o.warnings > 0 and o.min_gap_m > 0.0                  # stopped short: 0 collisions


@pytest.mark.skipif(not OSTRAVA.exists(), reason=f'the Ostrava OSM map is not at {OSTRAVA}')
@pytest.mark.parametrize('k', range(2 * len(OSTRAVA_MERGES)))
def test_flank_at_a_real_ostrava_merge(k, tram):
    track_map = load_map(OSTRAVA)
    s = ostrava_scenarios(track_map, str(OSTRAVA))[k]
    o = run_in_the_loop(track_map, s.conflict, tram, overrides=s.overrides(DEPLOYED), seed=7).outcome
    print(f'{s.name}: graph warned at {o.first_warning_s:.1f} s, least true gap {o.min_gap_m:.2f} m')
    assert o.warnings > 0 and o.min_gap_m > 0.0


def test_a_run_is_recorded_with_its_ground_truth(tram, tmp_path):
    s = SCENARIOS['head_on_40kmh']
    r = run_in_the_loop(load_map(default_map_path()), s.conflict, tram, overrides=s.overrides(DEPLOYED),
                        seed=7, bag=tmp_path / 'head_on')
    o = read_decoded(tmp_path / 'head_on')
    truth = o['/tram_1/truth/state']
    warnings = o['/tram_1/collision/warning']
    assert len(truth) == len(r.outcome.trace) and len(warnings) >= len(truth) - 2
    assert any(w.level == 2 and w.collision_type == 2 for w in warnings)        # head-on
    # every warning says what it is about (issue 11.4; a held one: rcas_collision test_node)
    assert all(w.other_station_id == 1002 and w.collision_type == 2 and math.isfinite(w.gap_m)
               and math.isfinite(w.margin_m) for w in warnings if w.level == 2)
    assert r.first_denm_s == pytest.approx(r.outcome.first_warning_s, abs=0.15)  # my DENM went out
    assert '/its_g5/frames' in o                                          # the radio, as bytes
    assert min(t.gap_m for t in truth) == pytest.approx(r.outcome.min_gap_m) and r.outcome.min_gap_m > 0.0


PAPER_DECISION = PAPER_TABLE_I


@pytest.mark.parametrize('kmh', [40, 50])
def test_down_grade_approach_warns_when_eq3_becomes_true(kmh, tram):
    # issue 10.7: on a 4 % down-grade the accelerometer senses 0.39 m/s^2 of gravity; taken
    # as braking it ran the speed low and the warning came late. Eq. 3 on the true state
    # (the true braking on the grade) against the graph on noisy sensors, paper decision.
    s = SCENARIOS[f'standing_leader_downgrade_4pct_{kmh}kmh']
    track_map = load_map(s.map_file)
    truth = run_conflict(track_map, s.conflict, tram, DecisionConfig(safety_margin_m=0.0))
    lags, late = [], []
    for seed in (7, 8):
        o = run_in_the_loop(track_map, s.conflict, tram, overrides=s.overrides(PAPER_DECISION), seed=seed).outcome
        lags.append(o.first_warning_s - truth.first_warning_s)
        left_in = s.overrides(merge_overrides(PAPER_DECISION, {'estimator': ['imu_gravity_compensated:=true']}))
        late.append(run_in_the_loop(track_map, s.conflict, tram, overrides=left_in, seed=seed).outcome)
    print(f'{kmh} km/h: eq. 3 true at {truth.first_warning_s:.1f} s; graph lags {lags}; gravity left in: '
          f'{[round(o.first_warning_s - truth.first_warning_s, 1) for o in late]} s, gaps '
          f'{[round(o.min_gap_m, 2) for o in late]} m')
    assert all(abs(lag) <= 0.3 + 1e-3 for lag in lags)      # stamps: float seconds; flat: within 0.2 s
    assert all(o.first_warning_s - truth.first_warning_s >= 0.35 for o in late)
    assert any(o.min_gap_m < 0.0 for o in late)               # the control: too late, collides
    # and the deployed decision stops a driver braking t_r after the warning clear
    o = run_in_the_loop(track_map, s.conflict, tram, overrides=s.overrides(DEPLOYED), seed=7).outcome
    assert o.warnings > 0 and o.min_gap_m > 2.0
