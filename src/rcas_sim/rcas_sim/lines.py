"""The lines of a real tram network: their paths, stops and speed limits.

A line is rebuilt from the OSM ways of its route relation (the ways' ``@relations``),
following only the moves the track graph allows: the longest drivable path through
them. On the Ostrava export that path is the round trip (out on one track, back on the
other, through both terminal loops), closed into a cycle for most lines.

Stops: the export has no platforms, so stops are placed every 400-600 m (uniform,
seeded) along the lines in turn, and a line passing within ``STOP_SHARE_M`` of a stop
already placed on the same track serves that one: lines sharing a street share its
stops, and their trams queue there.

Speed limits: from the track's curvature, v = sqrt(a_lat / kappa) with an
uncompensated lateral acceleration of ``LATERAL_MPS2`` (street track has no cant),
kappa from the heading change over 20 m, between ``MIN_SPEED_MPS`` and the line
speed. A driver keeps below the envelope of these limits braked to at ``ENVELOPE_MPS2``.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np

from rcas_common.paths import OSTRAVA_RUNNING_SIDE
from rcas_common.track_map import Leg, TrackMap

LINE_SPEED_MPS = 50.0 / 3.6     # the city's street limit for trams
LATERAL_MPS2 = 0.8              # uncompensated lateral acceleration a driver allows in curves
MIN_SPEED_MPS = 10.0 / 3.6      # the tightest curves and switches of the network
ENVELOPE_MPS2 = 0.8             # the rate at which a driver slows for a limit ahead
STOP_SPACING_M = (400.0, 600.0)
STOP_SHARE_M = 150.0
LIMIT_STEP_M = 5.0


class LineError(ValueError):
    """A line cannot be built from the map."""


@dataclass(frozen=True)
class Route:
    """A drivable path: legs with their start distance along the path."""

    legs: tuple[Leg, ...]
    starts: tuple[float, ...]

    @property
    def length_m(self) -> float:
        return self.starts[-1] + self.legs[-1].length_m

    def index(self, d: float) -> int:
        """The leg that path distance ``d`` falls on."""
        return max(bisect.bisect_right(self.starts, d) - 1, 0)

    def place(self, d: float) -> tuple[str, float, int]:
        i = self.index(d)
        leg = self.legs[i]
        return leg.track_id, leg.s_from + leg.direction * (d - self.starts[i]), leg.direction

    def tracks_between(self, d_from: float, d_to: float) -> set[str]:
        """The tracks of every leg overlapping [d_from, d_to]."""
        return {leg.track_id for leg, s0 in zip(self.legs, self.starts, strict=True)
                if s0 <= d_to and s0 + leg.length_m >= d_from}

    def cut(self, d_from: float, d_to: float) -> Route:
        legs, starts = [], []
        for leg, s0 in zip(self.legs, self.starts, strict=True):
            a, b = max(s0, d_from), min(s0 + leg.length_m, d_to)
            if b <= a:
                continue
            legs.append(Leg(leg.track_id, leg.direction, leg.s_from + leg.direction * (a - s0),
                            leg.s_from + leg.direction * (b - s0)))
            starts.append(a - d_from)
        return Route(tuple(legs), tuple(starts))

    def repeated(self, times: int) -> Route:
        """The path driven ``times`` over (a line closed into a cycle)."""
        legs, starts, d = [], [], 0.0
        for _ in range(times):
            for leg in self.legs:
                legs.append(leg)
                starts.append(d)
                d += leg.length_m
        return Route(tuple(legs), tuple(starts))


def route_path(track_map: TrackMap, ref: str, exclude: frozenset[str] = frozenset(),
               directions: dict[str, int] | None = None) -> Route:
    """The longest path through the ways of a route that the graph lets a tram drive (not
    over the ``exclude`` tracks: without one direction's ways, the other direction's; on a
    track of ``directions`` only in the direction given there)."""
    ways = [t for t, refs in track_map.routes.items() if ref in refs and t not in exclude]
    if not ways:
        raise LineError(f'no ways of route {ref!r} in the map')

    def allowed(t: str, d: int) -> bool:
        return directions is None or directions.get(t, d) == d

    best: list[tuple[str, int]] = []
    best_len = -1.0
    for start in ways:
        for direction in (1, -1):
            if not allowed(start, direction):
                continue
            path, used = [(start, direction)], {start}
            while True:
                nexts = [(t, d) for t, d in track_map.successors(*path[-1])
                         if t not in used and t not in exclude and ref in track_map.routes[t] and allowed(t, d)]
                if not nexts:
                    break
                path.append(nexts[0])
                used.add(nexts[0][0])
            length = sum(track_map.tracks[t].length_m for t, _ in path)
            if length > best_len:
                best, best_len = path, length
    legs, starts, d = [], [], 0.0
    for tid, direction in best:
        t = track_map.tracks[tid]
        s0, s1 = (0.0, t.length_m) if direction > 0 else (t.length_m, 0.0)
        legs.append(Leg(tid, direction, s0, s1))
        starts.append(d)
        d += t.length_m
    return Route(tuple(legs), tuple(starts))


@dataclass(frozen=True)
class Stop:
    track_id: str
    s_m: float
    name: str


@dataclass(frozen=True)
class Line:
    """One line: its path (a cycle driven round, or a path from end to end), the path
    distances of its stops, and the highest speed a driver allows at each point.

    Attributes:
        ref: The route's name (OSM ``ref``).
        route: The path, once round (``cyclic``: its end leads back to its start).
        stops: (path distance of the front at the stop, stop) in path order.
        limit_mps: Speed limit every ``LIMIT_STEP_M`` of the path (curvature, line speed).
        envelope_mps: The limits ahead braked to at ``ENVELOPE_MPS2``: what a driver keeps to.
    """

    ref: str
    route: Route
    cyclic: bool
    stops: tuple[tuple[float, Stop], ...]
    limit_mps: np.ndarray
    envelope_mps: np.ndarray

    @property
    def length_m(self) -> float:
        return self.route.length_m

    def envelope_at(self, d: float) -> float:
        """The envelope at path distance d (a cyclic line's path wraps round)."""
        if self.cyclic:
            d = d % self.length_m
        i = min(max(int(d / LIMIT_STEP_M), 0), len(self.envelope_mps) - 1)
        return float(self.envelope_mps[i])


def curvature_limits(track_map: TrackMap, route: Route, line_speed_mps: float = LINE_SPEED_MPS,
                     cyclic: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Speed limit and its braking envelope every LIMIT_STEP_M along a path."""
    d = np.arange(0.0, route.length_m, LIMIT_STEP_M)
    xy = np.array([track_map.xy_at(*route.place(float(x))[:2])[:2] for x in d])
    n = len(d)
    half = max(int(round(10.0 / LIMIT_STEP_M)), 1)
    idx = np.arange(n)
    lo, hi = idx - half, idx + half
    if cyclic:
        lo, hi = lo % n, hi % n
    else:
        lo, hi = np.clip(lo, 0, n - 1), np.clip(hi, 0, n - 1)
    a = xy[idx] - xy[lo]
    b = xy[hi] - xy[idx]
    turn = np.abs(np.arctan2(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0], (a * b).sum(axis=1)))
    span = np.maximum(np.linalg.norm(a, axis=1) + np.linalg.norm(b, axis=1), 1e-6)
    kappa = turn / (0.5 * span)   # the chords' directions are half the span apart along the arc
    with np.errstate(divide='ignore'):
        limit = np.clip(np.sqrt(LATERAL_MPS2 / np.maximum(kappa, 1e-9)), MIN_SPEED_MPS, line_speed_mps)
    # backward pass: v(d) <= sqrt(v(d + step)^2 + 2 b step); a cycle twice round
    env = limit.copy()
    for _ in range(2 if cyclic else 1):
        nxt = env[0] if cyclic else line_speed_mps
        for i in range(n - 1, -1, -1):
            env[i] = min(env[i], math.sqrt(nxt * nxt + 2.0 * ENVELOPE_MPS2 * LIMIT_STEP_M))
            nxt = env[i]
    return limit, env


def _is_cycle(track_map: TrackMap, route: Route) -> bool:
    last, first = route.legs[-1], route.legs[0]
    return (first.track_id, first.direction) in track_map.successors(last.track_id, last.direction)


def city_lines(track_map: TrackMap, seed: int = 1, refs: tuple[str, ...] | None = None,
               line_speed_mps: float = LINE_SPEED_MPS) -> list[Line]:
    """Every line of the map (or those of ``refs``) with stops shared where lines share track."""
    names = refs or tuple(sorted({r for rs in track_map.routes.values() for r in rs},
                                 key=lambda r: (not r.isdigit(), int(r) if r.isdigit() else 0, r)))
    rng = np.random.default_rng(seed)
    placed: dict[str, list[Stop]] = {}
    lines = []
    directions = track_map.running_directions(OSTRAVA_RUNNING_SIDE)
    for ref in names:
        route = route_path(track_map, ref, directions=directions)
        cyclic = _is_cycle(track_map, route)
        stops: list[tuple[float, Stop]] = []
        next_at = float(rng.uniform(*STOP_SPACING_M)) / 2.0
        for leg, d0 in zip(route.legs, route.starts, strict=True):
            lo, hi = sorted((leg.s_from, leg.s_to))
            # the stops other lines placed on this leg, in driving order: this line serves them
            existing = sorted((d0 + abs(st.s_m - leg.s_from), st) for st in placed.get(leg.track_id, ())
                              if lo <= st.s_m <= hi)
            k = 0
            while True:
                if k < len(existing) and existing[k][0] <= next_at:
                    d, stop = existing[k]
                    k += 1
                elif next_at < d0 + leg.length_m:
                    d = next_at
                    s = leg.s_from + leg.direction * (d - d0)
                    if any(abs(st.s_m - s) < STOP_SHARE_M for st in placed.get(leg.track_id, ())):
                        next_at += float(rng.uniform(*STOP_SPACING_M))
                        continue   # one is near: served when reached
                    stop = Stop(leg.track_id, float(s), f'{ref}/{len(stops) + 1}')
                    placed.setdefault(leg.track_id, []).append(stop)
                else:
                    break
                if not stops or d - stops[-1][0] > STOP_SHARE_M:
                    stops.append((d, stop))
                next_at = d + float(rng.uniform(*STOP_SPACING_M))
        stops.sort(key=lambda ds: ds[0])
        limit, env = curvature_limits(track_map, route, line_speed_mps, cyclic)
        lines.append(Line(ref, route, cyclic, tuple(stops), limit, env))
    return lines


def junctions(track_map: TrackMap, tol_m: float = 1.0) -> np.ndarray:
    """Where three or more track ends meet (switches, merges, crossings): (x, y) per junction."""
    ends = []
    for t in track_map.tracks.values():
        ends += [t.xy[0], t.xy[-1]]
    pts = np.array(ends)
    taken = np.zeros(len(pts), dtype=bool)
    out = []
    for k in range(len(pts)):
        if taken[k]:
            continue
        near = np.hypot(*(pts - pts[k]).T) < tol_m
        taken |= near
        if near.sum() >= 3:
            out.append(pts[near].mean(axis=0))
    return np.array(out).reshape(-1, 2)
