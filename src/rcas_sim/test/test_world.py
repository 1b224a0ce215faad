"""A Monte Carlo task on the real Ostrava network (OSM, ODbL, from ../shared/data; skipped
where it is absent): every tram's chain judges, CAMs cross the channel, hazards are drawn
the same for the run with the system and the run without it."""

from __future__ import annotations

import math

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


def test_an_approach_under_way_when_scoring_begins_is_no_opportunity(ostrava):
    # Every approach an opportunity (share 1), an inattention that changes nothing (0 s): the
    # traffic is the same whatever the warm-up, and the opportunities drawn after a warm-up
    # are the approaches that begin after it, not those under way when it ends.
    track_map, lines = ostrava
    hazards = Hazards(inattentive_per_approach=1.0, inattentive_s=0.0, sudden_stop_per_followed=0.0,
                      runs_signal_per_red=0.0)

    def onsets(warmup_s: float) -> list[tuple[float, int]]:
        spec = TaskSpec(seed=4, duration_s=80.0, warmup_s=warmup_s, hazards=hazards)
        run = run_task(track_map, lines, spec, system=False)
        return [(t, i) for t, i, kind, _ in run.applied if kind == 'inattentive']

    every = onsets(0.0)
    after = [x for x in every if x[0] > 40.0]
    assert len(after) >= 3, every
    # (before the fix: the trams approaching at 40 s were drawn at 40.1 s as well)
    assert onsets(40.0) == after


def test_a_warned_run_is_judged_without_what_the_warning_changed():
    from rcas_sim.world import last_moment_warned, same_course

    def rows(t_w: float, rear_m: float = 85.0) -> tuple[list, list]:
        """At 10 m/s towards a tram standing with its rear at rear_m; warned at t_w and
        braking at once at 4 m/s2 (faster than any reaction: what the warning changed)."""
        mine, its, d, v = [], [], 0.0, 10.0
        for k in range(150):
            t = round(k * 0.1, 1)
            mine.append((t, d, v, rear_m - d, 7))
            its.append((t, rear_m + 15.0, 0.0, float('nan'), 0))
            if t >= t_w:
                v = max(v - 0.4, 0.0)
            d += v * 0.1
        return mine, its

    def stopping(v: float) -> float:
        return v * v / 4.0
    # as the run without has it (test above): 85 - 10 t - 10 >= 25 until t = 5.0
    assert last_moment_warned(*rows(6.0), 7, 6.0, stopping) == pytest.approx(5.0)
    # warned in time: its own moment; a reaction reaching past it goes on at 10 m/s
    assert last_moment_warned(*rows(4.0), 7, 4.0, stopping) == pytest.approx(4.0)
    assert last_moment_warned(*rows(5.5), 7, 5.5, stopping) == pytest.approx(5.0)
    # the tram ahead moving on: it is where it was when mine would have stood
    mine, its = rows(9.0)
    its = [(t, d + 5.0 * t, 5.0, g, a) for t, d, _, g, a in its]
    # 85 + 5 (t_stop - t) - 10 - 10 t >= 25, t_stop = t + 1 + 5: t <= 8.0
    assert last_moment_warned(mine, its, 7, 9.0, stopping) == pytest.approx(8.0)
    # never behind it: nan
    assert last_moment_warned([(t, d, v, g, 3) for t, d, v, g, _ in mine], its, 7, 9.0, stopping) != \
        last_moment_warned(mine, its, 7, 9.0, stopping)
    # ahead of it until 5.0 s, then gone another way: a warning at 6.0 s was of another tram,
    # no last moment (not the last row that had it ahead, 6 s before)
    gone = [(t, d, v, g, 7 if t < 5.0 else 3) for t, d, v, g, _ in rows(6.0)[0]]
    assert math.isnan(last_moment_warned(gone, rows(6.0)[1], 7, 6.0, stopping))
    assert last_moment_warned(gone, rows(6.0)[1], 7, 4.9, stopping) == pytest.approx(4.9)
    # the same course: both trams where the run without had them, to half a metre
    without = dict(tram=1, other=2, d_tram={5.0: 50.0}, d_other={5.0: 100.0})
    assert same_course(without, {1: [(5.0, 50.2, 0, 0, 0)], 2: [(5.0, 100.0, 0, 0, 0)]}, 5.0)
    assert not same_course(without, {1: [(5.0, 50.0, 0, 0, 0)], 2: [(5.0, 133.0, 0, 0, 0)]}, 5.0)
    assert not same_course(without, {1: [(5.0, 50.0, 0, 0, 0)]}, 5.0)


def test_collisions_are_counted_from_the_end_of_the_warm_up():
    from rcas_sim.scoring import score
    from rcas_sim.world import Event, TaskResult

    spec = TaskSpec(seed=1, duration_s=100.0, warmup_s=30.0)
    with_system, without = TaskResult({}), TaskResult({})
    with_system.collisions = [Event(0.1, 1, 'rear', 2, 0.0), Event(50.0, 3, 'rear', 4, 5.0)]
    without.collisions_without = [Event(0.1, 1, 'rear', 2, 0.0), Event(29.9, 5, 'flank', 6, 3.0),
                                  Event(30.0, 7, 'rear', 8, 4.0)]
    got = score(spec, with_system, without)
    # (before: 2 and 3, the start's overlap and the warm-up counted against scored hours)
    assert (got['collisions_with'], got['collisions_without']) == (1, 1)
