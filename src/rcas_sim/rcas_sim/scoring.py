"""A task's two runs scored: each conflict of the run without the system matched with the run
with it, each alert classified (what a worker returns; what the sweep merges).

This module and the simulation's own are what a task's numbers depend on
(:func:`rcas_sim.assess.code_digest`); the sweep, its table and report are not.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import asdict
from functools import lru_cache
from typing import Any

from rcas_sim.chain import ChainConfig
from rcas_sim.world import TaskSpec, last_moment_warned, run_task, same_course, stopping_of

CONFLICT_WINDOW_S = 60.0   # a warning this long before a conflict is its warning
HAZARD_WINDOW_S = 60.0     # a hazard this long before an alert explains it
HAZARDS = ('sudden_stop', 'inattentive', 'runs_signal')


@lru_cache(maxsize=1)
def _network() -> tuple[Any, list]:
    """The map and its lines, once per worker process."""
    from rcas_common.paths import ostrava_map_path
    from rcas_common.track_map import load_map
    from rcas_sim.lines import city_lines

    track_map = load_map(ostrava_map_path())
    return track_map, city_lines(track_map)


def run_pair(spec: TaskSpec, config: ChainConfig | None = None) -> dict[str, Any]:
    """One task, both runs, scored: what a worker returns (plain values). ``config``: the
    trams' chain (default the bundled tram.yaml's), which the scoring's braking is too."""
    track_map, lines = _network()
    config = config or ChainConfig.from_file()
    without = run_task(track_map, lines, spec, system=False, config=config)
    with_system = run_task(track_map, lines, spec, system=True, given=without.applied, pairs=without.conflicts,
                           config=config)
    return score(spec, with_system, without, config)


def _hazards_of(hazards: list, station: int, t0: float, t1: float) -> list[str]:
    return [h.kind for h in hazards if h.tram == station and t0 <= h.t <= t1 and h.kind in HAZARDS]


def matched(c: dict[str, Any], with_system: Any) -> tuple[float, bool]:
    """One conflict of the run without, in the run with the system: the time of its first
    WARNING (to the tram that ran in, or to either tram of a flank conflict; nan: none)
    and whether the same two trams collided."""
    alerted = [w for w in with_system.warnings if c['t'] - CONFLICT_WINDOW_S <= w.t <= c['t'] + 0.5
               and (w.tram == c['tram'] or (c['kind'] == 'flank' and w.tram == c['other']))]
    return (alerted[0].t if alerted else math.nan), math.isfinite(collided_at(c, with_system))


def collided_at(c: dict[str, Any], with_system: Any) -> float:
    """When the conflict's two trams collided in the run with the system, within
    CONFLICT_WINDOW_S of the run without's collision (a warning elsewhere may have moved it);
    nan: they did not."""
    pair = {c['tram'], c['other']}
    return next((e.t for e in with_system.collisions
                 if {e.tram, e.other} == pair and abs(e.t - c['t']) <= CONFLICT_WINDOW_S), math.nan)


def judged(c: dict[str, Any], with_system: Any, stopping_m) -> tuple[float, bool, float, str]:
    """One conflict of the run without, in the run with the system: :func:`matched`'s two,
    then the last moment its warning is judged by and the run it comes from. That is the run
    without's, where the two trams were still where it had them when that moment came (or
    when the warning did, if before); else the run with the system's own
    (:func:`last_moment_warned`), where it kept their rows."""
    t_w, collided = matched(c, with_system)
    last = c['last_moment_s']
    if c['kind'] != 'rear' or not math.isfinite(t_w) or collided or not with_system.paths:
        return t_w, collided, last, 'without'
    t_check = min(t_w, last) if math.isfinite(last) else t_w
    if same_course(c, with_system.paths, t_check):
        return t_w, collided, last, 'without'
    last = last_moment_warned(with_system.paths.get(c['tram'], []), with_system.paths.get(c['other'], []),
                              c['other'], t_w, stopping_m)
    return t_w, collided, last, 'with'


def score(spec: TaskSpec, with_system: Any, without: Any, config: ChainConfig | None = None) -> dict[str, Any]:
    """The task's conflicts matched with the run with the system, its alerts classified; the
    last moments by the braking of ``config``, the chain the runs had (default tram.yaml's)."""
    hazards = with_system.hazards
    stopping_m = stopping_of(config or ChainConfig.from_file())
    conflicts = []
    for c in without.conflicts:
        t_w, collided, last, judged_on = judged(c, with_system, stopping_m)
        alerted = math.isfinite(t_w)
        lead = last - t_w if c['kind'] == 'rear' else math.nan
        causes = (_hazards_of(hazards, c['tram'], c['t'] - spec.hazards.inattentive_s - 10.0, c['t'])
                  + _hazards_of(hazards, c['other'], c['t'] - HAZARD_WINDOW_S, c['t']))
        cls = next((h for h in HAZARDS if h in causes), 'traffic')
        # With the system the traffic may have gone otherwise before the hazard came to a
        # head (a warned driver ahead braked, say): neither warned nor collided, the
        # conflict did not arise, and says nothing of a warning either way.
        # Nor did it arise when the tram it ran into was not ahead of it when it was warned
        # (the warning was of another tram: judged on the run with the system, no last moment).
        arose = alerted and (judged_on == 'without' or math.isfinite(last))
        outcome = ('collided' if collided else 'diverged' if not arose
                   else 'late' if math.isfinite(lead) and lead < 0.0 else 'in time')
        conflicts.append(dict(seed=spec.seed, t=c['t'], tram=c['tram'], other=c['other'], kind=c['kind'],
                              scenario=cls, junction=c['junction'], speed_mps=c['speed_mps'],
                              warned_at=t_w, last_moment=last, lead_s=lead, judged_on=judged_on,
                              collided=collided, outcome=outcome, missed=outcome in ('collided', 'late')))
    alerts = []
    for e in with_system.warnings + with_system.cautions:
        in_conflict = any(e.tram in (c['tram'], c['other']) and e.t - 5.0 <= c['t'] <= e.t + CONFLICT_WINDOW_S
                          for c in without.conflicts)
        near_hazard = bool(_hazards_of(hazards, e.tram, e.t - HAZARD_WINDOW_S, e.t)
                           or (e.other and _hazards_of(hazards, e.other, e.t - HAZARD_WINDOW_S, e.t))
                           or _hazards_of(hazards, e.tram, e.t - spec.hazards.inattentive_s, e.t))
        alerts.append(dict(seed=spec.seed, t=e.t, tram=e.tram, level=e.kind, other=e.other, gap_m=e.value,
                           status=e.detail, junction=e.junction,
                           cause='conflict' if in_conflict else 'hazard' if near_hazard else 'nuisance',
                           **e.extra))
    return dict(
        spec=asdict(spec), tram_hours=with_system.tram_hours, decisions=with_system.decisions,
        degraded=with_system.degraded, cams_sent=with_system.cams_sent, cams_heard=with_system.cams_heard,
        # as the conflicts and the tram-hours: from the end of the warm-up (two trams of two
        # lines may start overlapped across a track's end: seed 7's collision at 0.1 s)
        collisions_with=sum(e.t >= spec.warmup_s for e in with_system.collisions),
        collisions_without=sum(e.t >= spec.warmup_s for e in without.collisions_without),
        hazards=dict(Counter(h.kind for h in hazards)), opportunities=without.opportunities,
        conflicts=conflicts, alerts=alerts,
        junction_decisions={str(k): v for k, v in with_system.junction_decisions.items()},
        junction_degraded={str(k): v for k, v in with_system.junction_degraded.items()},
        cpu_s=with_system.cpu_s + without.cpu_s, wall_s=with_system.wall_s + without.wall_s)
