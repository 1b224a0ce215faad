"""Moving-leader conflicts replayed through the node graph: how much later than the decision
on the true states (after which the recorded driver braked) does it warn on noisy sensors?"""

from __future__ import annotations

import pytest

from rcas_braking.model import TramType
from rcas_braking.node import default_tram_type_file
from rcas_bringup.bags import read_decoded
from rcas_bringup.conflicts import Conflict, run_conflict, write_conflict_bag
from rcas_bringup.replay import replay_bag
from rcas_common.ros import to_sec
from rcas_common.track_map import Leg, TrackMap, default_map_path

NS = '/tram_1'
T0 = 1_591_000_000.0


def depot_leg(s_from, s_to):
    return (Leg('depot_1', 1 if s_to > s_from else -1, s_from, s_to),)


CASES = {
    'slower_leader_50kmh': Conflict('slower leader', depot_leg(50.0, 1000.0), 50 / 3.6,
                                    depot_leg(300.0, 1000.0), 4.0, duration_s=60.0),
    'braking_leader_40kmh': Conflict('braking leader', depot_leg(50.0, 1000.0), 40 / 3.6,
                                     depot_leg(140.0, 1000.0), 40 / 3.6, other_brakes_at_s=8.0,
                                     other_decel_mps2=1.2, duration_s=60.0),
}


@pytest.mark.parametrize('name', sorted(CASES))
def test_graph_warns_as_early_as_the_truth(name, tmp_path):
    depot = TrackMap.from_geojson_file(default_map_path())
    tram = TramType.from_yaml(default_tram_type_file())
    out = run_conflict(depot, CASES[name], tram)
    assert out.warnings > 0 and out.min_gap_m > 0.0  # the recorded driver stopped short
    bag = write_conflict_bag(depot, out, tmp_path / name, seed=7)
    assert bag > 0
    # the bundled tram.yaml (antenna offset, track, direction), d_s as in the closed loop
    replay_bag(tmp_path / name, tmp_path / 'out', NS, overrides={'collision': ['safety_margin_m:=1.0']})
    warnings = read_decoded(tmp_path / 'out', [f'{NS}/collision/warning'])[f'{NS}/collision/warning']
    first = next(to_sec(w.header.stamp) - T0 for w in warnings if w.level == 2)
    print(f'{name}: warning on the true states at {out.first_warning_s:.1f} s, '
          f'from the graph on noisy sensors at {first:.1f} s; least true gap {out.min_gap_m:.2f} m')
    # Measured with the bundled tram.yaml (d_s = 1 m widened by 2 sigma): 0.2-0.4 s *before*
    # the decision on the true states; with the widening off (k = 0) 0.1-0.3 s after it (a
    # 0.4 m/s low speed estimate, the estimate's position noise), which is what the widening
    # covers (test_closed_loop.py).
    assert first <= out.first_warning_s + 0.6
