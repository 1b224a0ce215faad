"""A city's timetable: every line served at a headway, its trams already out at the start.

Each line's trams stand spread along it at the start, one headway of travel apart (at
``COMMERCIAL_MPS``, the average speed with stops), so the network is in service from the
first second rather than filling up from the termini. On a cyclic line they go round; on
a line from end to end, new trams enter at its start every headway and leave at its end.
Dwell times are uniform in ``DWELL_S``; drivers differ in their normal braking (0.8-1.3
m/s^2), standstill gap (1.5-3 m) and creeping speed (1-2 m/s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rcas_sim.lines import LINE_SPEED_MPS, Line
from rcas_common.track_map import TrackMap
from rcas_sim.traffic import TRAM_LENGTH_M, Driver, TramPlan, in_a_merge

COMMERCIAL_MPS = 18.0 / 3.6    # a tram's average speed over a line, stops included
DWELL_S = (15.0, 45.0)


@dataclass(frozen=True)
class Timetable:
    headway_s: float = 480.0
    duration_s: float = 1800.0


def driver(rng: np.random.Generator, line_speed_mps: float = LINE_SPEED_MPS) -> Driver:
    return Driver(line_speed_mps=line_speed_mps, service_decel_mps2=float(rng.uniform(0.8, 1.3)),
                  standstill_gap_m=float(rng.uniform(1.5, 3.0)), creep_speed_mps=float(rng.uniform(1.0, 2.0)))


def _stops(line: Line, rounds: int, rng: np.random.Generator, after_m: float) -> tuple[tuple[float, float], ...]:
    out = []
    for r in range(rounds):
        for d, _ in line.stops:
            d_r = d + r * line.length_m
            if d_r > after_m + 3.0:
                out.append((d_r, float(rng.uniform(*DWELL_S))))
    return tuple(out)


def city_plans(track_map: TrackMap, lines: list[Line], timetable: Timetable, seed: int) -> list[TramPlan]:
    """Every tram of the city for one run of ``timetable.duration_s``."""
    rng = np.random.default_rng(seed)
    spacing = timetable.headway_s * COMMERCIAL_MPS
    reach = LINE_SPEED_MPS * timetable.duration_s   # no tram drives farther in a run
    plans: list[TramPlan] = []
    for n, line in enumerate(lines):
        station = 10_000 + 100 * n
        offset = float(rng.uniform(0.0, spacing))
        if line.cyclic:
            rounds = int(math.ceil((line.length_m + reach) / line.length_m)) + 1
            route = line.route.repeated(rounds)
            count = max(int(line.length_m // spacing), 1)
            gap = line.length_m / count
            starts = [offset % gap + k * gap for k in range(count)]
            for k, d0 in enumerate(starts):
                plans.append(TramPlan(station + k, route, d0, 0.0, _stops(line, rounds, rng, d0),
                                      driver(rng), line=line))
        else:
            route = line.route
            starts = np.arange(offset, line.length_m - 2.0 * TRAM_LENGTH_M, spacing)
            for k, d0 in enumerate(starts):
                plans.append(TramPlan(station + k, route, float(d0), 0.0, _stops(line, 1, rng, float(d0)),
                                      driver(rng), line=line, exits_at_end=True))
            k0 = len(starts)
            for k, t0 in enumerate(np.arange(timetable.headway_s, timetable.duration_s, timetable.headway_s)):
                plans.append(TramPlan(station + k0 + k, route, 0.0, float(t0), _stops(line, 1, rng, 0.0),
                                      driver(rng), enters_at_departure=True, line=line, exits_at_end=True))
    return _apart(track_map, plans)


def _body(plan: TramPlan, step_m: float = 2.0) -> list[tuple[str, float]]:
    """(track, s) of points along a standing tram, front to rear: its body may span a
    track's end, where the next track's s starts again."""
    d0 = plan.start_d
    ds = np.append(np.arange(d0, max(d0 - TRAM_LENGTH_M, 0.0), -step_m), max(d0 - TRAM_LENGTH_M, 0.0))
    return [plan.route.place(float(d))[:2] for d in ds]


def _apart(track_map: TrackMap, plans: list[TramPlan], clear_m: float = 3.0 * TRAM_LENGTH_M) -> list[TramPlan]:
    """The trams standing at the start no closer than ``clear_m`` to one another (lines sharing
    a street would otherwise put two in one place) and none inside a merge (the interlocking
    starts with every merge free): such a one is left out. Judged on every point of each
    body, on every track it spans (per front alone, two lines' trams stood overlapped across
    a track's end)."""
    kept: list[TramPlan] = []
    where: dict[str, list[float]] = {}
    for p in plans:
        if not p.enters_at_departure:
            body = _body(p)
            if any(abs(s - s2) < clear_m for tid, s in body for s2 in where.get(tid, ())) or \
                    in_a_merge(track_map, p.route, p.start_d):
                continue
            for tid, s in body:
                where.setdefault(tid, []).append(s)
        kept.append(p)
    return kept
