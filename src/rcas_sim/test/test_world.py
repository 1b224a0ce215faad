"""A Monte Carlo task on the real Ostrava network (OSM, ODbL, from ../shared/data; skipped
where it is absent): every tram's chain judges, CAMs cross the channel, hazards are drawn
the same for the run with the system and the run without it."""

from __future__ import annotations

import pytest

from rcas_common.paths import ostrava_map_path
from rcas_sim.world import Hazards, TaskSpec, run_task

OSTRAVA = ostrava_map_path()
pytestmark = pytest.mark.skipif(not OSTRAVA.exists(), reason=f'the Ostrava OSM map is not at {OSTRAVA}')


def test_two_lines_for_a_minute(ostrava):
    track_map, lines = ostrava
    spec = TaskSpec(seed=3, duration_s=60.0, warmup_s=20.0, refs=('1', '11'),
                    hazards=Hazards(sudden_stop_per_h=30.0))
    with_system = run_task(track_map, lines, spec)
    without = run_task(track_map, lines, spec, system=False)
    trams = with_system.tram_hours * 3600.0 / 40.0
    assert 15 <= trams <= 30, trams
    # every tram judges at 10 Hz once scored
    assert with_system.decisions == pytest.approx(with_system.tram_hours * 3600.0 * 10.0, rel=0.02)
    assert with_system.degraded / with_system.decisions < 0.05
    # CAMs at 1-10 Hz per tram; two lines 8 min apart: a CAM reaches about one other tram
    assert 1.0 <= with_system.cams_sent / (trams * 60.0) <= 10.0
    assert 0.3 * with_system.cams_sent < with_system.cams_heard < 3.0 * with_system.cams_sent
    # the same hazards in both runs, drawn from the seed
    kinds = [(e.t, e.tram, e.kind) for e in with_system.hazards if e.kind == 'sudden_stop']
    assert kinds and kinds == [(e.t, e.tram, e.kind) for e in without.hazards if e.kind == 'sudden_stop']
    assert without.decisions == 0 and without.cams_sent == 0
    # a run stopped early (to look at one moment) is the same run up to then: the draws are
    # those of the whole task
    short = run_task(track_map, lines, spec, until_s=40.0)
    assert short.tram_hours == pytest.approx(with_system.tram_hours * 20.0 / 40.0, rel=0.1)
    early = [(e.t, e.tram, e.kind) for e in with_system.hazards if e.t < 40.0 - 1e-9]
    assert [(e.t, e.tram, e.kind) for e in short.hazards] == early
    assert [(e.t, e.tram) for e in short.warnings] == [(e.t, e.tram) for e in with_system.warnings if e.t < 40.0]


def test_the_last_moment_lets_a_braking_under_way_go_on_for_the_reaction_time():
    from collections import deque

    from rcas_sim.world import last_moment

    def run(rear_m: float, decel: float) -> float:
        mine, its = deque(), deque()
        for k in range(200):
            t = round(k * 0.1, 1)
            v = max(10.0 - decel * t, 0.0)
            d = 10.0 * t - 0.5 * decel * t * t if v > 0 else 50.0
            if d >= rear_m:
                break      # the collision
            mine.append((t, d, v, rear_m - d, 1))
            its.append((t, rear_m + 15.0, 0.0, float('inf'), -1))
        return last_moment({0: mine, 1: its}, 0, 1, rear_m + 15.0, lambda v: v * v / 4.0)

    # at 10 m/s held: 85 - 10 t - 10 (t_r) >= 25 (its stop at 2 m/s2): t <= 5.0
    assert run(85.0, 0.0) == pytest.approx(5.0)
    # braking at 1 m/s2 for a stop that is too short: u = t + 1 with 45 - 10 u + u^2 / 2 >=
    # (10 - u)^2 / 4, so u <= 10 - sqrt(20), t <= 4.53 (at constant speed for t_r: 3.1)
    assert run(45.0, 1.0) == pytest.approx(4.5)
