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
    o = run_in_the_loop(track_map, s.conflict, tram, overrides=s.overrides(DEPLOYED), seed=7).outcome
    print(f'{name}: graph warned at {o.first_warning_s:.1f} s, least true gap {o.min_gap_m:.2f} m')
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
    assert r.first_denm_s == pytest.approx(r.outcome.first_warning_s, abs=0.15)  # my DENM went out
    assert '/its_g5/frames' in o                                          # the radio, as bytes
    assert min(t.gap_m for t in truth) == pytest.approx(r.outcome.min_gap_m) and r.outcome.min_gap_m > 0.0
