"""Explaining one conflict of a task: the watched tram's ticks against the task's own results
(Ostrava OSM, ODbL, from ../shared/data; skipped where it is absent)."""

from __future__ import annotations

import json
import math
from dataclasses import asdict

import pytest

from rcas_common.paths import ostrava_map_path
from rcas_sim.explain import explain, main, spec_of, table
from rcas_sim.world import Hazards, TaskSpec, run_task

OSTRAVA = ostrava_map_path()
pytestmark = pytest.mark.skipif(not OSTRAVA.exists(), reason=f'the Ostrava OSM map is not at {OSTRAVA}')

# two lines, every approach by an inattentive driver: tram 10111 runs into 10005 at 48.8 s
SPEC = TaskSpec(seed=6, duration_s=90.0, warmup_s=20.0, refs=('1', '11'),
                hazards=Hazards(inattentive_per_approach=1.0, sudden_stop_per_followed=1.0))


def test_a_conflict_explained_tick_by_tick(ostrava, tmp_path):
    track_map, lines = ostrava
    e = explain(track_map, lines, SPEC, 10111, window_s=8.0)
    assert (e.tram, e.other, e.kind, e.t) == (10111, 10005, 'rear', 48.8)
    assert e.last_moment_s == pytest.approx(46.5, abs=0.05)
    # the rows are the watched tram's ticks, 10 Hz, over the window up to the collision's time + 1 s
    ts = [r.t for r in e.rows]
    assert ts[0] == pytest.approx(48.8 - 8.0, abs=0.05) and ts[-1] == pytest.approx(49.7, abs=0.05)
    assert all(b - a == pytest.approx(0.1, abs=1e-6) for a, b in zip(ts, ts[1:]))
    # they are the truth of the run with the system: its warnings are the tram's levels rising
    with_system = run_task(track_map, lines, SPEC, given=run_task(track_map, lines, SPEC, system=False).applied,
                           until_s=49.8)
    onsets = [w.t for w in with_system.warnings if w.tram == 10111 and w.t >= ts[0]]
    rising = [b.t for a, b in zip(e.rows, e.rows[1:]) if b.level == 2 and a.level < 2]
    assert rising == onsets
    if onsets:
        assert e.warned_at_s == pytest.approx(onsets[0]) and math.isfinite(e.lead_s)
    gap_rows = [r for r in e.rows if r.ahead == 10005]
    assert gap_rows and all(math.isfinite(r.gap_m) and r.speed_mps >= 0.0 for r in gap_rows)
    # the tram judged worst, whatever the kind, with its truth and its CAM: here the one ahead
    judged = [r for r in e.rows if r.judged_other == 10005]
    assert judged and all(r.judged_cam_age_s == r.cam_age_s and r.judged_cam_speed_mps == r.cam_speed_mps
                          and math.isfinite(r.judged_speed_mps) for r in judged if r.ahead == 10005)
    text = table(e)
    assert '| 10005: ' in text
    assert text.startswith('seed 6: tram 10111 ran into 10005 (rear) at 48.8 s') and '| 46.5 |' in text
    # ... and from a sweep's directory, as a user runs it
    (tmp_path / 'tasks').mkdir()
    (tmp_path / 'tasks' / 'task_6.json').write_text(json.dumps({'spec': asdict(SPEC)}))
    assert spec_of({'spec': asdict(SPEC)}) == SPEC
    assert main(['--out', str(tmp_path), '--seed', '6', '--tram', '10111', '--window-s', '2']) == 0
    with pytest.raises(ValueError, match='ran into no tram'):
        explain(track_map, lines, SPEC, 10005)


def test_any_warning_explained_tick_by_tick(ostrava, tmp_path):
    # a warning that is no conflict's (a nuisance one, say): the ticks up to it, from the
    # run with the system; the tick of its onset is a WARNING
    from rcas_sim.explain import explain_alert

    track_map, lines = ostrava
    with_system = run_task(track_map, lines, SPEC, given=run_task(track_map, lines, SPEC, system=False).applied)
    w = with_system.warnings[0]
    rows = explain_alert(track_map, lines, SPEC, w.tram, w.t, window_s=2.0)
    assert rows[0].t == pytest.approx(w.t - 2.0, abs=0.05) and rows[-1].t == pytest.approx(w.t + 0.9, abs=0.05)
    onset = next(r for r in rows if abs(r.t - w.t) < 1e-6)
    assert onset.level == 2 and onset.judged
    (tmp_path / 'tasks').mkdir()
    (tmp_path / 'tasks' / 'task_6.json').write_text(json.dumps({'spec': asdict(SPEC)}))
    assert main(['--out', str(tmp_path), '--seed', '6', '--tram', str(w.tram), '--t', str(w.t),
                 '--alert', '--window-s', '1']) == 0


# lines 4 and 8, a signal run at every red: tram 10012 runs into 10106 at a merge at 77.7 s
FLANK = TaskSpec(seed=4, duration_s=80.0, warmup_s=20.0, refs=('4', '8'),
                 hazards=Hazards(runs_signal_per_red=1.0, runs_signal_per_h=30.0))


def test_a_flank_explained_from_both_trams(ostrava):
    # at a merge either tram may be the one that should have stopped: both are watched
    track_map, lines = ostrava
    e = explain(track_map, lines, FLANK, 10012, window_s=6.0)
    assert (e.tram, e.other, e.kind, e.t) == (10012, 10106, 'flank', 77.7)
    assert len(e.rows) == len(e.other_rows) == 70
    assert [r.t for r in e.rows] == [r.t for r in e.other_rows]
    # the other tram's own truth and decision: it stood at its signal, then moved off at 75 s
    assert all(r.speed_mps == 0.0 for r in e.other_rows if r.t < 74.5)
    assert any(r.speed_mps > 1.0 for r in e.other_rows)
    assert any(r.judged_other == 10012 for r in e.other_rows)
    text = table(e)
    assert 'tram 10106, the other one at the merge, in the same ticks:' in text
    assert text.count('| t | v | a |') == 2
    # a rear conflict watches only the tram that ran in
    assert explain(track_map, lines, SPEC, 10111, window_s=2.0).other_rows == ()
