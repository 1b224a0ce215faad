"""Issue 14: the assessment's chains decide as the tram's node graph does. A city task on
three lines is run with its trace; the trams its chains warned most are replayed through
their real nodes (one executor, the DDS radio, signed CAMs carrying the chains' bytes)."""

from __future__ import annotations

import pytest

from rcas_bringup.graph_sample import run_sample
from rcas_common.paths import ostrava_map_path
from rcas_common.track_map import load_map
from rcas_sim.lines import city_lines
from rcas_sim.world import TaskSpec

OSTRAVA = ostrava_map_path()
pytestmark = pytest.mark.skipif(not OSTRAVA.exists(), reason=f'the Ostrava map is not here ({OSTRAVA})')


def test_the_node_graph_decides_every_tick_as_the_chain_did(tmp_path):
    track_map = load_map(OSTRAVA)
    spec = TaskSpec(seed=13, duration_s=45.0, warmup_s=10.0, refs=('2', '3', '4'))
    results, _ = run_sample(track_map, str(OSTRAVA), city_lines(track_map), spec, 2, tmp_path)
    assert len(results) == 2
    # the sample is of trams that were alerted, so an alert the graph gives differently shows
    assert sum(len(r.chain_alerts) for r in results) >= 2
    for r in results:
        assert r.ticks >= 300
        assert r.cams > 45          # the graph judged a live radio: over a CAM a second
        assert r.no_graph_decision == 0
        assert r.graph_alerts == r.chain_alerts
        assert (r.same_level, r.same_judged) == (r.ticks, r.ticks), r.differ[:3]
