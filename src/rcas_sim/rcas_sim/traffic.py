"""The true motion of a fleet of trams, each driven on sight: one core for every scene.

Every tram follows its path and its driver: moving off and picking up speed, keeping
below the line's speed envelope (curves, see :mod:`rcas_sim.lines`), drawing up at its
stops at the driver's normal braking and dwelling there, stopping a standstill gap behind
the tram ahead and creeping up when it moves, and waiting at a merge's signal until the
merge is its own. A merge (a trailing switch: two tracks joining into one) is worked as
signalling works it: one tram at a time, in the order they asked for it, from the signal
``SIGNAL_M`` before the merge point until its rear has cleared ``CLEAR_M`` beyond it.

What goes wrong is said per tram (:class:`TramPlan`) or done to it at a moment
(:meth:`Traffic.emergency_stop`, :meth:`Traffic.warn`): a driver who does not brake for
the tram ahead until warned, a tram that runs its merge's signal, a leader stopping
suddenly. Collisions are counted from the true positions: a tram's front past the rear
of the one ahead on its path, or two trams from different approaches in a merge's
fouling zone at once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from rcas_common.track_map import TrackMap
from rcas_sim.lines import Line, Route

TRAM_LENGTH_M = 15.1
LOOK_AHEAD_M = 400.0     # a driver sees (and the model follows) the tram ahead this far
SIGNAL_M = 25.0          # a merge's signal stands this far before the merge point, at least:
SIGNAL_CLEAR_M = 5.0     # ... and this far before the fouling point (where the tracks are 3.5 m apart)
CLEAR_M = 20.0           # the merge is released when the rear is this far beyond it
FOUL_M = 8.0             # the fouling zone: at least this far either side of the merge point
REQUEST_M = 150.0        # a tram asks for its merge when its front is this close to the point
DT_S = 0.1


@dataclass(frozen=True)
class Driver:
    """How one tram is driven, on sight.

    Attributes:
        line_speed_mps: Cruising speed between stops.
        accel_mps2: Moving off and picking up speed.
        service_decel_mps2: The normal braking the driver draws up with (0.8-1.3).
        standstill_gap_m: How far behind a standing tram the driver stops (1.5-3).
        creep_speed_mps: Closing up within ``creep_within_m`` of a standing tram (1-2).
    """

    line_speed_mps: float = 40.0 / 3.6
    accel_mps2: float = 1.0
    service_decel_mps2: float = 1.0
    standstill_gap_m: float = 2.0
    creep_speed_mps: float = 1.5
    creep_within_m: float = 15.0


@dataclass(frozen=True)
class TramPlan:
    """One tram: where it drives, when it sets off, where it stops, what goes wrong with it.

    Attributes:
        station_id: Its ITS station id.
        route: Its path (from its front's start).
        start_d: Where its front stands at the start.
        depart_s: When it sets off.
        stops: (path distance of the front, dwell s) in path order.
        cam_loss, gaps_per_min: The simple channel of the hand-made scenes (a share of its
            CAMs lost, 2-3 s gaps per minute); the city's channel model replaces them.
        enters_at_departure: Not on the map before it departs (leaves a terminus).
        line: Its line, whose speed envelope the driver keeps to (None: line speed only).
        exits_at_end: Leaves the map at the end of its path (else it stands there).
        inattentive: The driver does not brake for the tram ahead until warned.
        runs_signals: The driver does not stop at a merge's signal.
        cycle_m: The length of one round of a cyclic line (its stops repeat every round).
    """

    station_id: int
    route: Route
    start_d: float = 0.0
    depart_s: float = 0.0
    stops: tuple[tuple[float, float], ...] = ()
    driver: Driver = Driver()
    cam_loss: float = 0.1
    gaps_per_min: float = 1.0
    enters_at_departure: bool = False
    line: Line | None = None
    exits_at_end: bool = False
    inattentive: bool = False
    runs_signals: bool = False

    def present_at(self, t: float) -> bool:
        return not self.enters_at_departure or t >= self.depart_s


@dataclass
class Motion:
    d: float
    v: float = 0.0
    a: float = 0.0
    stop: int = 0                    # index of the next stop to serve
    dwell_until: float = -math.inf
    brake_until_stop_at: float = math.inf   # obeying a warning: brakes from then to standstill
    warned_decel_mps2: float = 1.3   # ... at this rate
    emergency_mps2: float = 0.0      # stopping suddenly at this rate (0: not)
    gone: bool = False               # left the map at the end of its path
    entered: bool = False            # on the map (from its departure, once its start is clear)
    crashed: bool = False            # in a collision: stands where it is
    distracted_until: float = -math.inf   # the driver does not brake for the tram ahead until then
    skip_merge: int = -1             # the merge (its index on the path) whose signal the driver runs
    stand_s: float = 0.0             # after an emergency stop, stands this long
    warned: bool = False             # an inattentive driver, once warned, drives on sight again
    hold_until: float = -math.inf    # the tone sounds: the driver does not pick up speed until then
    obeys_signals: bool = False      # stopped by a warning: a driver who runs signals obeys them again
    extra: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Merge:
    """A trailing switch on a tram's path: where it enters ``track_id`` in ``direction``."""

    track_id: str
    direction: int


def merges_on(track_map: TrackMap, route: Route) -> list[tuple[float, Merge]]:
    """The merges a path drives through: (path distance of the merge point, merge)."""
    found = []
    for k in range(1, len(route.legs)):
        leg = route.legs[k]
        entry = 0.0 if leg.direction > 0 else track_map.tracks[leg.track_id].length_m
        if abs(leg.s_from - entry) < 1e-6 and len(track_map.predecessors(leg.track_id, leg.direction)) >= 2:
            found.append((route.starts[k], Merge(leg.track_id, leg.direction)))
    return found


def fouling_m(track_map: TrackMap, route: Route, d_merge: float, merge: Merge) -> float:
    """How far before the merge point a tram on this path fouls the other approach (at
    least FOUL_M): the map's fouling distance against every other track entering there."""
    k = route.index(d_merge + 1e-6)
    first = max(k - 2, 0)
    legs = route.legs[first:k + 1]
    own = route.legs[k - 1].track_id
    others = [t for t, _ in track_map.predecessors(merge.track_id, merge.direction) if t != own]
    return max([FOUL_M] + [track_map.fouling_distance_m(legs, d_merge - route.starts[first], t) for t in others])


def in_a_merge(track_map: TrackMap, route: Route, d: float) -> bool:
    """Whether a front at path distance d is between a merge's signal and its release."""
    return any(d_merge - 2.0 * SIGNAL_M <= d <= d_merge + CLEAR_M + TRAM_LENGTH_M
               for d_merge, _ in merges_on(track_map, route))


# Entering trams wait until their start is this clear of other trams.
ENTRY_CLEAR_M = 2.0 * TRAM_LENGTH_M


@dataclass
class _Claim:
    holder: int = -1
    queue: list[tuple[float, int]] = field(default_factory=list)   # (asked at, tram)


@dataclass
class Collision:
    t: float
    a: int                 # rear: the tram that ran into the other
    b: int
    kind: str              # 'rear' (on the same path) or 'flank' (at a merge)
    speed_mps: float       # the closing speed


class Traffic:
    """The true motion of every tram, each driven on sight, advanced in steps of DT_S."""

    def __init__(self, track_map: TrackMap, plans: list[TramPlan] | tuple[TramPlan, ...],
                 merges: bool = True) -> None:
        self.map = track_map
        self.plans = list(plans)
        self.t = 0.0
        self.motion = [Motion(p.start_d) for p in self.plans]
        self.collisions: list[Collision] = []
        self._colliding: set[tuple[int, int]] = set()
        # each tram's merges: (path distance of the merge point, merge)
        self._merges: list[list[tuple[float, Merge]]] = []
        self._foul: list[list[float]] = []   # per merge passage: the fouling distance before it
        self._approach: list[list[str]] = []
        for p in self.plans:
            self._merges.append(merges_on(track_map, p.route) if merges else [])
            self._foul.append([fouling_m(track_map, p.route, d, mg) for d, mg in self._merges[-1]])
            # per merge passage: the track it comes from (the leg before the merge point)
            self._approach.append([p.route.legs[p.route.index(d - 1.0)].track_id for d, _ in self._merges[-1]])
        self._next_merge = [0] * len(self.plans)   # merges before it are cleared and released
        self._claims: dict[Merge, _Claim] = {}
        self._inside: dict[Merge, list[tuple[int, str]]] = {}   # in each merge's fouling zone: (tram, its leg)
        self._index: dict[str, list[tuple[int, float, int, bool]]] = {}
        self._rear_track: list[str] = [''] * len(self.plans)   # the track each tram's rear is on (as indexed)
        self._enter()
        self._reindex()

    # -- where everyone is ------------------------------------------------------------------

    def present(self, i: int) -> bool:
        m = self.motion[i]
        return m.entered and not m.gone

    def _enter(self) -> None:
        """Trams on the map from the start are there; those whose departure has come enter
        when their start is clear."""
        for i, (p, m) in enumerate(zip(self.plans, self.motion, strict=True)):
            if m.entered or not p.present_at(self.t):
                continue
            tid, s, _ = p.route.place(m.d)
            if not p.enters_at_departure or \
                    all(abs(s - s2) >= ENTRY_CLEAR_M for _, s2, _, _ in self._index.get(tid, ())):
                m.entered = True
                self._reindex()

    def place(self, i: int) -> tuple[str, float, int]:
        p, m = self.plans[i], self.motion[i]
        return p.route.place(min(m.d, p.route.length_m))

    def _reindex(self) -> None:
        """Where every tram's front is, by track; and its rear where that is on another track
        (a tram just past a switch still fouls the track it came from)."""
        index: dict[str, list[tuple[int, float, int, bool]]] = {}
        for j in range(len(self.plans)):
            if self.present(j):
                p, d = self.plans[j], min(self.motion[j].d, self.plans[j].route.length_m)
                tid, s, direction = p.route.place(d)
                index.setdefault(tid, []).append((j, s, direction, False))
                self._rear_track[j] = tid
                d_rear = d - TRAM_LENGTH_M
                if d_rear >= 0.0 and p.route.index(d_rear) != p.route.index(d):
                    tid_r, s_r, dir_r = p.route.place(d_rear)
                    index.setdefault(tid_r, []).append((j, s_r, dir_r, True))
                    self._rear_track[j] = tid_r
        self._index = index

    def ahead(self, i: int) -> tuple[float, int, float]:
        """(gap from tram i's front to the rear of the nearest tram ahead on its path, that
        tram's index, its speed); (inf, -1, 0) when none is within sight. A tram facing me
        counts from its front."""
        p, m = self.plans[i], self.motion[i]
        best = (math.inf, -1, 0.0)
        if not self.present(i):
            return best
        route = p.route
        k = route.index(max(m.d - TRAM_LENGTH_M, 0.0))
        while k < len(route.legs) and route.starts[k] - m.d < LOOK_AHEAD_M:
            leg = route.legs[k]
            lo, hi = min(leg.s_from, leg.s_to), max(leg.s_from, leg.s_to)
            for j, s, direction, is_rear in self._index.get(leg.track_id, ()):
                if j == i or not lo - 1e-6 <= s <= hi + 1e-6:
                    continue
                at = route.starts[k] + abs(s - leg.s_from) - m.d
                if is_rear:   # its rear, its front gone on to another track
                    if direction != leg.direction or at <= -TRAM_LENGTH_M:
                        continue
                    rear = at
                else:
                    if at <= -TRAM_LENGTH_M:
                        continue
                    rear = at - TRAM_LENGTH_M if direction == leg.direction else at
                    start = route.starts[k] - m.d
                    if rear < start and k > 0 and direction == leg.direction \
                            and self._rear_track[j] != route.legs[k - 1].track_id:
                        # its front just past a merge, its body on the other approach: it
                        # reaches back along my path no further than my fouling point (the
                        # tracks are apart behind it). Taken back along mine, a tram standing
                        # 3 m short of its fouling point was run into by one whose front had
                        # reached the merge point (city seed 10, 108.7 s).
                        foul = next((f for (d_mg, _), f in zip(self._merges[i], self._foul[i], strict=True)
                                     if abs(d_mg - route.starts[k]) < 1e-6), None)
                        if foul is not None:
                            rear = max(rear, start - foul)
                if rear < LOOK_AHEAD_M and rear < best[0]:
                    best = (rear, j, self.motion[j].v)
            k += 1
        return best

    # -- merges -------------------------------------------------------------------------------

    def signal_at(self, i: int, k: int) -> float:
        """Path distance of the signal of tram i's k-th merge: SIGNAL_M before the merge
        point, or SIGNAL_CLEAR_M before its fouling point where that is farther back."""
        return self._merges[i][k][0] - max(SIGNAL_M, self._foul[i][k] + SIGNAL_CLEAR_M)

    def signal_ahead(self, i: int) -> float | None:
        """Path distance of a signal at danger tram i is to stop at (None: none ahead)."""
        at = self._signal(i)
        return at if math.isfinite(at) else None

    def _runs_signal(self, i: int, k: int) -> bool:
        """Whether tram i's driver runs the signal of his k-th merge (until a warning stops him)."""
        m = self.motion[i]
        return k == m.skip_merge or (self.plans[i].runs_signals and not m.obeys_signals)

    def _signal(self, i: int) -> float:
        """Path distance of the signal tram i must stop at (inf: none)."""
        m = self.motion[i]
        for k in range(self._next_merge[i], len(self._merges[i])):
            d_merge, merge = self._merges[i][k]
            if d_merge - m.d > REQUEST_M:
                break
            claim = self._claims.get(merge)
            if not self._runs_signal(i, k) and (claim is None or claim.holder != i):
                return self.signal_at(i, k)
        return math.inf

    def _work_merges(self) -> None:
        """Ask, grant in turn, release: the interlocking of every merge."""
        for i in range(len(self.plans)):
            if not self.present(i):
                continue
            m, merges = self.motion[i], self._merges[i]
            while self._next_merge[i] < len(merges) and \
                    m.d > merges[self._next_merge[i]][0] + CLEAR_M + TRAM_LENGTH_M:
                claim = self._claims.get(merges[self._next_merge[i]][1])
                if claim is not None:
                    if claim.holder == i:
                        claim.holder = -1
                    claim.queue = [(t, j) for t, j in claim.queue if j != i]
                self._next_merge[i] += 1
            for d_merge, merge in merges[self._next_merge[i]:]:
                if d_merge - m.d > REQUEST_M:
                    break
                claim = self._claims.setdefault(merge, _Claim())
                if claim.holder != i and all(j != i for _, j in claim.queue):
                    claim.queue.append((self.t, i))
        for claim in self._claims.values():
            if claim.holder >= 0 and not self.present(claim.holder):
                claim.holder = -1
            if claim.holder < 0 and claim.queue:
                claim.queue.sort()
                _, claim.holder = claim.queue.pop(0)

    # -- driving ----------------------------------------------------------------------------

    def _target(self, i: int) -> tuple[float, bool]:
        """How far tram i may still drive (to its next stop, to its standstill gap behind the
        tram ahead, to a signal at danger, to the end of its path), and whether a standing
        tram sets it."""
        p, m = self.plans[i], self.motion[i]
        target, behind_standing = p.route.length_m - m.d, False
        if p.exits_at_end:
            target = math.inf
        if m.stop < len(p.stops):
            target = min(target, p.stops[m.stop][0] - m.d)
        target = min(target, self._signal(i) - m.d)
        attentive = not (p.inattentive or self.t < m.distracted_until) or m.warned
        if attentive:
            gap, j_ahead, v_lead = self.ahead(i)
            if gap - p.driver.standstill_gap_m < target:
                target, behind_standing = gap - p.driver.standstill_gap_m, v_lead < 0.1
            # A tram from another approach in a merge's fouling zone ahead (it ran its signal):
            # seen, it is stopped short of, as a tram ahead is. Unseen, a city sweep's driver
            # given the merge drove on into one standing there (seed 3, 152 s). Not by the
            # driver running that merge's signal: he does not look at it.
            for k in range(self._next_merge[i], len(self._merges[i])):
                d_merge, merge = self._merges[i][k]
                to_foul = d_merge - self._foul[i][k] - m.d
                if d_merge - m.d > LOOK_AHEAD_M or to_foul - p.driver.standstill_gap_m >= target:
                    break
                if to_foul <= 0.0 or self._runs_signal(i, k):
                    continue    # in it myself: no stopping short of it; or running its signal
                for j, leg in self._inside.get(merge, ()):
                    if j != i and j != j_ahead and leg != self._approach[i][k]:
                        target = to_foul - p.driver.standstill_gap_m
                        behind_standing = self.motion[j].v < 0.1
                        break
        return target, behind_standing

    def _accel(self, i: int) -> float:
        a = self._driven(i)
        return min(a, 0.0) if self.t < self.motion[i].hold_until else a

    def _driven(self, i: int) -> float:
        p, m, dr = self.plans[i], self.motion[i], self.plans[i].driver
        if m.crashed:
            return 0.0
        if m.emergency_mps2 > 0.0:
            if m.v > 0.0:
                return -min(m.emergency_mps2, m.v / DT_S)
            m.emergency_mps2 = 0.0
            m.dwell_until = max(m.dwell_until, self.t + m.stand_s)
        if self.t < p.depart_s or self.t < m.dwell_until:
            return -m.v / DT_S if m.v > 0 else 0.0
        if self.t >= m.brake_until_stop_at:
            if m.v > 0.0:
                return -m.warned_decel_mps2     # obeying the warning
            m.brake_until_stop_at = math.inf
            # Stopped by the warning, a driver who ran his signal waits (past it) until the
            # merge is given to him. Moving off again, a city sweep's runners crept on into a
            # tram in the merge (seeds 3, 8, 10) as if they had not been warned.
            m.skip_merge, m.obeys_signals = -1, True
        target, behind_standing = self._target(i)
        if target <= 0.05:
            return -m.v / DT_S if m.v > 0 else 0.0
        # the speed the driver allows himself here: down to a stop at the target at his normal
        # rate; behind a standing tram down to creeping over the last creep_within_m
        b = dr.service_decel_mps2
        cap = math.sqrt(2.0 * b * max(target - 0.3, 0.0)) if math.isfinite(target) else math.inf
        if behind_standing:
            creep = min(dr.creep_speed_mps, cap)
            cap = max(creep, math.sqrt(dr.creep_speed_mps ** 2 + 2.0 * b * max(target - dr.creep_within_m, 0.0))) \
                if target > dr.creep_within_m else creep
        cap = min(cap, dr.line_speed_mps)
        if p.line is not None:
            cap = min(cap, p.line.envelope_at(m.d))
        if m.v > cap + 1e-3:
            # brake along it (harder only when the target came nearer than it could plan for)
            return -min((m.v - cap) / DT_S, max(b, m.v * m.v / (2.0 * max(target, 0.05))), 3.0)
        return min(dr.accel_mps2, (cap - m.v) / DT_S)

    def emergency_stop(self, i: int, decel_mps2: float = 2.5, stand_s: float = 0.0) -> None:
        """Tram i stops suddenly (its driver's emergency brake, an obstacle), then stands."""
        self.motion[i].emergency_mps2 = decel_mps2
        self.motion[i].stand_s = stand_s

    def distract(self, i: int, until_s: float) -> None:
        """Tram i's driver does not brake for the tram ahead until then (or until warned)."""
        m = self.motion[i]
        m.distracted_until, m.warned = until_s, False

    def run_next_signal(self, i: int) -> None:
        """Tram i's driver does not stop at the signal of the next merge on its path."""
        self.motion[i].skip_merge = self._next_merge[i]

    def warn(self, i: int, reaction_time_s: float, decel_mps2: float = 1.3) -> None:
        """Tram i's driver heard a WARNING: brakes to a standstill after his reaction time;
        from then on he drives on sight, and once brought to a stand he obeys his signals."""
        m = self.motion[i]
        m.brake_until_stop_at = min(m.brake_until_stop_at, self.t + reaction_time_s)
        m.warned_decel_mps2 = decel_mps2
        m.warned = True

    def hold(self, i: int, until_s: float) -> None:
        """Tram i's WARNING still sounds (or, standing, it is shown a tram coming towards it):
        its driver, braked or standing, does not move off or pick up speed until then (the
        warning's onset made him brake: :meth:`warn`)."""
        self.motion[i].hold_until = max(self.motion[i].hold_until, until_s)

    def advance(self, dt: float = DT_S) -> None:
        if self._merges and any(self._merges):
            self._work_merges()
        accels = [self._accel(i) if self.present(i) else 0.0 for i in range(len(self.motion))]
        for i, (m, a) in enumerate(zip(self.motion, accels, strict=True)):
            p = self.plans[i]
            if not self.present(i):
                continue
            v1 = max(m.v + a * dt, 0.0)
            m.d += 0.5 * (m.v + v1) * dt
            m.a = (v1 - m.v) / dt
            m.v = v1
            if m.stop < len(p.stops) and m.v == 0.0 and abs(p.stops[m.stop][0] - m.d) < 3.0 \
                    and self.t >= p.depart_s:
                m.dwell_until = self.t + p.stops[m.stop][1]
                m.stop += 1
            elif m.stop < len(p.stops) and m.d > p.stops[m.stop][0] + 3.0:
                m.stop += 1   # passed it (a queue moved it up beyond the stop): not served
            if p.exits_at_end and m.d >= p.route.length_m:
                m.gone = True
        self.t = round(self.t + dt, 6)
        self._reindex()
        self._enter()
        self._check_collisions()

    # -- what happened -------------------------------------------------------------------------

    def _check_collisions(self) -> None:
        now: set[tuple[int, int]] = set()
        behind: set[tuple[int, int]] = set()    # (i, j): tram i is clear behind tram j on its path
        for i in range(len(self.plans)):
            if not self.present(i):
                continue
            gap, j, v_lead = self.ahead(i)
            if j >= 0 and gap >= 0.0:
                behind.add((i, j))
            if j >= 0 and gap < 0.0 and not any({a, b} == {i, j} for a, b, _, _ in now):
                # the faster ran into the other (overlapping, each sees the other ahead)
                a, b = (i, j) if self.motion[i].v >= v_lead else (j, i)
                now.add((a, b, 'rear', abs(self.motion[i].v - v_lead)))
        inside: dict[Merge, list[tuple[int, str]]] = {}
        for i in range(len(self.plans)):
            if not self.present(i):
                continue
            d = self.motion[i].d
            for k in range(self._next_merge[i], len(self._merges[i])):
                d_merge, merge = self._merges[i][k]
                rel = d - d_merge
                if rel <= -self._foul[i][k]:
                    break
                if rel < FOUL_M + TRAM_LENGTH_M:
                    inside.setdefault(merge, []).append((i, self._approach[i][k]))
        self._inside = inside
        for group in inside.values():
            for x in range(len(group)):
                for y in range(x + 1, len(group)):
                    (a, ta), (b, tb) = group[x], group[y]
                    # From two legs, but one clear behind the other on its path (the other's
                    # rear ahead of its front): a follower, not a flank. Counted as a flank,
                    # a tram drawing up 7 m behind one that had just taken the merge "collided"
                    # at 7.7 m/s in both runs (city seed 1, 202.8 s), a miss no warning could prevent.
                    if ta != tb and (a, b) not in behind and (b, a) not in behind:
                        now.add((min(a, b), max(a, b), 'flank', self.motion[a].v + self.motion[b].v))
        for a, b, kind, speed in now:
            if (min(a, b), max(a, b)) not in self._colliding:
                self.collisions.append(Collision(self.t, a, b, kind, speed))
                for i in (a, b):   # an accident: both stand where they are from now on
                    m = self.motion[i]
                    m.v = m.a = 0.0
                    m.crashed = True
        self._colliding |= {(min(a, b), max(a, b)) for a, b, _, _ in now}
