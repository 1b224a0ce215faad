"""Collision decision: which trams matter on the track graph, and whether my braking clears them.

For a standing leader on my path this is the paper's trigger (eq. 3):

    warn  <=>  d_br + d_s + v * t_r + v_c * T_look >= d_g

and in general: my trajectory (speed held for t_r, then the predicted braking)
against the other's (propagated from its CAM at constant speed; a tram coming
towards me assumed to brake after t_r), warning when the least separation
would fall below d_s.

The last term is ours: the decision runs once per estimate (T = 0.1 s), so
eq. 3 alone first fires up to one period of closing travel (1.4 m at 50 km/h)
after the moment it became true. Looking ahead by one period v_c * T (v_c:
the closing speed) warns at the last decision before the condition holds
instead of the first after. With T_look = 0 this is exactly eq. 3.

d_g is the gap from my front to the other tram's nearer end, along my track.
Positions follow the ETSI convention (reference position = centre of the
vehicle's front side), so the other's rear lies one vehicle length behind its
reported position, in its own driving direction. The other tram's position is
propagated from its CAM's generation time to now at its reported speed (a
stationary leader stays put).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from rcas_common.checks import require
from rcas_common.track_map import MAX_TRAM_SPEED_MPS, Leg, Projection, TrackMap, heading_difference_deg

LEVEL_NONE, LEVEL_CAUTION, LEVEL_WARNING = 0, 1, 2
TYPE_NONE, TYPE_REAR_END, TYPE_HEAD_ON, TYPE_FLANK = 0, 1, 2, 3
# At this speed or less my braking changes a conflict by a metre or two (t_r and d_br: 1.4 m):
# a merge's signal is stopped at on sight, and a tram coming towards me is the one to stop.
# (Above the standing speed, too: the estimate's speed noise crosses 2 sigma every few
# seconds, and each crossing was a WARNING onset to a tram standing still.)
CREEP_MPS = 1.0


class DecisionError(ValueError):
    """Invalid decision configuration."""


@dataclass(frozen=True)
class DecisionConfig:
    """Decision parameters.

    Attributes:
        reaction_time_s: t_r, the driver's reaction time (Table I: 1 s).
        safety_margin_m: d_s (Table I: 0 m, for evaluation only).
        caution_time_s: CAUTION when the margin is below this many seconds of travel (head-on,
            flank; rear-end only with ``normal_braking_mps2`` = 0, else rear-end CAUTION means
            brake now, or brake harder)
        max_lateral_m: A CAM position farther from my track is on another track
            (parallel tracks run 3-6 m apart centre to centre).
        lost_after_s: A tram whose last CAM is older is lost: degraded while it matters.
        lookahead_s: T_look, one decision period (0: eq. 3 exactly).
        uncertainty_sigmas: k: d_s grows by k standard deviations of the separation
            (own position and speed from the estimate's covariance, the other's from its
            CAM confidences); 0 judges the estimate as exact, like the paper.
        on_sight_speed_mps: Closing in on it slower than this, while I drive slower than
            ``on_sight_max_speed_mps`` (and always while I stand), a tram ahead that stands or
            drives away is not warned of: trams close up in a queue and follow one that
            departs on sight, 1.5-3 m apart, nearer than eq. 3 allows even at 1 m/s and than
            GNSS can resolve.
        braking_uncertainty_sigmas: While my estimate shows a braking that will not stop short
            of a tram ahead, but held to a stop ends within k sigma past it (aimed at it), eq. 3
            is widened by this many sigma instead of k (0: on the best estimate; he attends to
            the gap). A braking that runs on farther is aimed beyond the tram: k sigma.
        normal_braking_mps2: A WARNING of a tram ahead (standing or driving away) or of a
            merge also needs that a normal stop begun now (at this rate, no reaction time: a
            planned stop, as at a signal) would not stop short; while one still would, eq. 3
            gives a CAUTION (brake now). 0: eq. 3 alone.
    """

    reaction_time_s: float = 1.0
    safety_margin_m: float = 0.0
    caution_time_s: float = 2.0
    max_lateral_m: float = 1.5
    lookahead_s: float = 0.1
    stale_after_s: float = 1.5       # an older CAM is widened by what the tram could have done since
    lost_after_s: float = 5.0        # 1 Hz CAMs with 2-3 s gaps are normal: lost after more
    forget_after_s: float = 60.0     # ... until it could be anywhere
    max_tram_speed_mps: float = MAX_TRAM_SPEED_MPS
    other_braking_mps2: float = 1.0  # head-on: the other brakes this hard after t_r (on our DENM)
    min_branch_probability: float = 0.9
    uncertainty_sigmas: float = 0.0
    emergency_braking_mps2: float = 2.5   # a tram's emergency brake (with track brakes), DENM-announced
    max_traction_mps2: float = 1.5   # a tram's best acceleration (from standstill; less above it)
    negligible_branch_probability: float = 0.05   # branch unresolved: places below are not judged
    braking_under_way_mps2: float = 0.2   # my estimate decelerates harder (less k sigma): the driver brakes
    braking_uncertainty_sigmas: float = 0.0   # ... then a tram ahead is judged widened by this many sigma, not k
    on_sight_speed_mps: float = 0.0   # closing up on sight below this: a tram ahead is not warned of (0: paper)
    on_sight_max_speed_mps: float = 0.0   # ... while I drive slower than this (a yard, a queue)
    normal_braking_mps2: float = 0.0  # the firmest braking of a planned stop (0: eq. 3 alone warns, paper)

    def __post_init__(self) -> None:
        require(self, ('reaction_time_s', 'caution_time_s', 'max_lateral_m'), DecisionError)
        require(self, ('safety_margin_m', 'lookahead_s', 'uncertainty_sigmas', 'on_sight_speed_mps',
                       'on_sight_max_speed_mps', 'normal_braking_mps2', 'braking_uncertainty_sigmas'),
                DecisionError, allow_zero=True)
        require(self, ('stale_after_s', 'lost_after_s', 'forget_after_s', 'max_tram_speed_mps',
                       'other_braking_mps2', 'emergency_braking_mps2', 'max_traction_mps2',
                       'braking_under_way_mps2'), DecisionError)
        if not 0.0 <= self.negligible_branch_probability < self.min_branch_probability <= 1.0:
            raise DecisionError('need 0 <= negligible_branch_probability < min_branch_probability <= 1, got '
                                f'{self.negligible_branch_probability} and {self.min_branch_probability}')


# node parameter -> DecisionConfig field, where the names differ
_PARAM_FIELDS = {'cam_timeout_s': 'lost_after_s'}


def config_from_params(p: Mapping[str, Any]) -> DecisionConfig:
    """The configuration from the collision node's parameters (the node's declared values, or
    a tram's parameter file: keys it does not give keep the defaults)."""
    names = set(DecisionConfig.__dataclass_fields__)
    values = {_PARAM_FIELDS.get(k, k): v for k, v in p.items()}
    return DecisionConfig(**{k: v for k, v in values.items() if k in names})


def latch_from_params(p: Mapping[str, Any]) -> WarningLatch:
    return WarningLatch(p.get('warning_hold_s', 2.0), p.get('release_margin_m', 3.0))


UNKNOWN_POSITION_STD_M = 2.5   # a CAM without position confidence: a 5 m (95 %) receiver
UNKNOWN_SPEED_STD_MPS = 0.5


def cam_sigmas(position_confidence_m: float, speed_confidence_mps: float) -> tuple[float, float]:
    """1-sigma position and speed of a CAM from its 95 % confidences (unavailable: a plain
    GNSS receiver's)."""
    pos = position_confidence_m / 2 if math.isfinite(position_confidence_m) else UNKNOWN_POSITION_STD_M
    speed = speed_confidence_mps / 2 if math.isfinite(speed_confidence_mps) else UNKNOWN_SPEED_STD_MPS
    return pos, speed


@dataclass(frozen=True)
class Own:
    """My state, as the estimator published it."""

    t: float
    track_id: str
    s_m: float
    speed_mps: float
    direction: int
    valid: bool
    status: str = ''
    branch_probability: float = 1.0
    length_m: float = 15.1
    position_std_m: float = 0.0     # 1-sigma of s, from the estimate's covariance
    speed_std_mps: float = 0.0
    accel_mps2: float = 0.0         # the estimate's acceleration (< 0: braking)
    accel_std_mps2: float = 0.0
    # branch unresolved: the other places the hypotheses put me, (track, s, direction,
    # probability), most probable first
    alternatives: tuple[tuple[str, float, int, float], ...] = ()


@dataclass(frozen=True)
class Other:
    """Another tram, from its last CAM."""

    station_id: int
    t: float  # CAM generation time
    latitude_deg: float
    longitude_deg: float
    heading_deg: float  # NaN: unavailable
    speed_mps: float
    length_m: float
    accel_mps2: float = 0.0  # its longitudinal acceleration from the CAM (braking < 0)
    position_std_m: float = 0.0   # 1-sigma, from the CAM's 95 % confidence
    speed_std_mps: float = 0.0
    verified: bool = True         # False: its CAM failed the security check (permissive mode)
    flag: str = ''                # why the bridge flagged the station (misbehaviour), if it did


@dataclass(frozen=True)
class Decision:
    """Every term of the decision, as published in CollisionWarning."""

    level: int
    collision_type: int
    judged: bool
    status: str
    other_station_id: int = 0
    gap_m: float = math.nan
    braking_distance_m: float = math.nan
    reaction_distance_m: float = math.nan
    safety_margin_m: float = math.nan
    speed_mps: float = math.nan
    reaction_time_s: float = math.nan
    lookahead_distance_m: float = math.nan
    margin_m: float = math.nan
    time_to_collision_s: float = math.inf
    driver_braking: bool = False        # my estimate shows a braking under way (judged on it)
    # as judged: a WARNING of a verified tram, or the CAUTION of my standing or creeping while
    # one comes towards me (it must stop; I cannot brake more). Read :attr:`sends_denm`,
    # which covers the latched WARNINGs too.
    denm: bool = False
    others: tuple[Decision, ...] = ()   # the same terms for every tram judged this tick (worst first)

    @property
    def sends_denm(self) -> bool:
        """My collision-risk DENM goes out: with every WARNING (latched ones too), and with a
        standing head-on CAUTION."""
        return self.level == LEVEL_WARNING or self.denm


@dataclass(frozen=True)
class Placed:
    """Another tram placed on one of my paths ahead, at my time."""

    station_id: int
    gap_m: float          # my front to its nearer end (rear-end, head-on) or to the conflict point (flank)
    other_speed_mps: float  # along my path: + moving away from me, - coming towards me
    collision_type: int
    other_to_conflict_m: float = math.nan  # flank: its front to where it fouls my track
    zone_m: float = 0.0        # flank: from my fouling point to the merge (where the tracks join)
    other_zone_m: float = 0.0  # flank: the same on its side
    other_length_m: float = 0.0
    widened_m: float = 0.0   # how far a stale CAM moved it towards me
    other_accel_mps2: float = 0.0  # along its own motion: < 0 it is braking


def _other_direction(other: Other, track_map: TrackMap, track_id: str, s_m: float) -> int:
    """+1 / -1: the other drives towards increasing / decreasing s of that track; 0: unknown."""
    if not math.isfinite(other.heading_deg):
        return 0
    track_heading = track_map.heading_at(track_id, s_m)
    return 1 if heading_difference_deg(other.heading_deg, track_heading) <= 90.0 else -1


def least_travel_m(v0: float, braking_mps2: float, t: float) -> float:
    """The shortest a tram at v0 can travel in t: braking at ``braking_mps2`` to a stop."""
    return travelled_m(t, v0, -braking_mps2)


def most_travel_m(v0: float, accel_mps2: float, max_speed_mps: float, t: float) -> float:
    """The farthest a tram at v0 can travel in t: accelerating at ``accel_mps2`` up to
    ``max_speed_mps``."""
    v0 = min(max(v0, 0.0), max_speed_mps)
    t1 = (max_speed_mps - v0) / accel_mps2
    if t <= t1:
        return v0 * t + 0.5 * accel_mps2 * t * t
    return v0 * t1 + 0.5 * accel_mps2 * t1 * t1 + max_speed_mps * (t - t1)


def travelled_m(t: float, v0: float, accel_mps2: float = 0.0) -> float:
    """How far a tram at v0 braking at ``accel_mps2`` (<= 0) travels in t (to its stop)."""
    if v0 <= 0.0:
        return 0.0
    if accel_mps2 < 0.0:
        t = min(t, v0 / -accel_mps2)
        return v0 * t + 0.5 * accel_mps2 * t * t
    return v0 * t


def arrival_s(distance_m: float, v0: float, accel_mps2: float = 0.0) -> float:
    """When a tram at v0 braking at ``accel_mps2`` (<= 0) has travelled ``distance_m``:
    0 for none, inf when it stops (or stands) short of it."""
    if distance_m <= 0.0:
        return 0.0
    if v0 <= 0.0:
        return math.inf
    if accel_mps2 >= 0.0:
        return distance_m / v0
    disc = v0 * v0 + 2.0 * accel_mps2 * distance_m
    return math.inf if disc < 0.0 else (v0 - math.sqrt(disc)) / -accel_mps2


def stale_widening_m(other: Other, rel: int, travel_m: float, age_s: float, config: DecisionConfig) -> float:
    """How much nearer to me a tram can be than its last CAM, propagated, says.

    What a tram can physically have done since (not line speed from a standstill): one
    that drives my way may have braked at its emergency rate; one that comes towards me,
    or whose direction is unknown, may have accelerated at its traction limit up to the
    line speed. A fresh CAM (``stale_after_s``) is taken as it is.
    """
    if age_s <= config.stale_after_s:
        return 0.0
    most = most_travel_m(other.speed_mps, config.max_traction_mps2, config.max_tram_speed_mps, age_s)
    if rel > 0:
        return max(travel_m - least_travel_m(other.speed_mps, config.emergency_braking_mps2, age_s), 0.0)
    if rel < 0:
        return max(most - travel_m, 0.0)
    return most


_ITS_PATHS: dict[tuple, tuple[tuple[Leg, ...], ...]] = {}


def _its_paths(track_map: TrackMap, track_id: str, s_m: float, direction: int,
               reach_m: float) -> tuple[tuple[Leg, ...], ...]:
    """The other's paths ahead of its CAM's position, remembered: a CAM is judged at every
    decision tick until the next one comes (1-10 Hz against 10 Hz), by every tram that
    hears it."""
    key = (track_map.digest, track_id, s_m, direction, reach_m)
    hit = _ITS_PATHS.get(key)
    if hit is None:
        if len(_ITS_PATHS) >= 4096:   # bounded: old positions do not come back
            _ITS_PATHS.clear()
        hit = _ITS_PATHS[key] = tuple(tuple(p) for p in track_map.paths_ahead(track_id, s_m, direction, reach_m))
    return hit


_LOCATED: dict[tuple, tuple[tuple[Projection, int], ...]] = {}

# How far along its own paths a tram is followed to a merge with mine: 20 s at its speed, and
# 50 m more (a tram standing at the signal before the merge).
FLANK_REACH_S, FLANK_REACH_M = 20.0, 50.0


def out_of_reach(other: Other, x_m: float, y_m: float, track_map: TrackMap, config: DecisionConfig,
                 horizon_m: float) -> bool:
    """Whether the other is too far from (x, y) to be placed on any path of mine.

    A path is never shorter than the straight line: a tram placed on my paths lies within
    the horizon of me, one merging within its reach of the merge, its CAM within
    ``max_lateral_m`` of its track. So this is what :func:`place` would find, only cheaper
    than projecting most of a city's trams each tick."""
    ox, oy = track_map.xy_of_latlon(other.latitude_deg, other.longitude_deg)
    bound = horizon_m + other.speed_mps * FLANK_REACH_S + FLANK_REACH_M + config.max_lateral_m + 1.0
    return math.hypot(ox - x_m, oy - y_m) > bound    # NaN: not out of reach, place judges it


def _located(other: Other, track_map: TrackMap, radius_m: float) -> tuple[tuple[Projection, int], ...]:
    """The tracks near the other's CAM position and its direction on each, remembered as
    :func:`_its_paths` is."""
    key = (track_map.digest, other.latitude_deg, other.longitude_deg, other.heading_deg, radius_m)
    hit = _LOCATED.get(key)
    if hit is None:
        if len(_LOCATED) >= 4096:
            _LOCATED.clear()
        hit = _LOCATED[key] = tuple(
            (proj, _other_direction(other, track_map, proj.track_id, proj.s_m))
            for proj in track_map.nearby_latlon(other.latitude_deg, other.longitude_deg, radius_m))
    return hit


@dataclass(frozen=True)
class Ahead:
    """My paths ahead, indexed by track once per tick for every tram judged against them."""

    paths: tuple[tuple[Leg, ...], ...]
    legs: Mapping[str, tuple[tuple[float, Leg], ...]]     # per track: (distance to it, leg), path by path
    first: Mapping[str, tuple[float, Leg, tuple[Leg, ...]]]   # per track: its first leg and path

    @classmethod
    def of(cls, paths: list[list[Leg]] | tuple[tuple[Leg, ...], ...]) -> Ahead:
        legs: dict[str, list[tuple[float, Leg]]] = {}
        first: dict[str, tuple[float, Leg, tuple[Leg, ...]]] = {}
        frozen = tuple(tuple(p) for p in paths)
        for path in frozen:
            d0 = 0.0
            for leg in path:
                # a path holds a track once (paths_ahead makes no loops)
                legs.setdefault(leg.track_id, []).append((d0, leg))
                first.setdefault(leg.track_id, (d0, leg, path))
                d0 += leg.length_m
        return cls(frozen, {k: tuple(v) for k, v in legs.items()}, first)


def place(other: Other, own: Own, track_map: TrackMap, config: DecisionConfig,
          horizon_m: float = 400.0, paths: list | Ahead | None = None) -> Placed | None:
    """Where the other tram is relative to me on the track graph, or None when it cannot matter.

    It matters when it stands or drives on one of my paths ahead (rear-end if it
    drives my way, head-on if it comes towards me), or when a path of its own
    joins one of mine ahead (flank, at a merging switch). A tram on a parallel
    or crossing track that shares no path with mine never matters.
    """
    candidates = _located(other, track_map, config.max_lateral_m)
    if not candidates:
        return None
    age = max(own.t - other.t, 0.0)
    if paths is None:
        paths = track_map.paths_ahead(own.track_id, own.s_m, own.direction, horizon_m)
    ahead = paths if isinstance(paths, Ahead) else Ahead.of(paths)
    # Propagate from the CAM's generation time to now: at its speed, or braking to a stop
    # when its CAM says it decelerates.
    a_o = min(other.accel_mps2, 0.0) if math.isfinite(other.accel_mps2) else 0.0
    v_now = max(other.speed_mps + a_o * age, 0.0)
    travel = travelled_m(age, other.speed_mps, a_o)
    best: Placed | None = None
    for proj, other_dir in candidates:
        for d0, leg in ahead.legs.get(proj.track_id, ()):
            lo, hi = min(leg.s_from, leg.s_to), max(leg.s_from, leg.s_to)
            if not lo - 1e-6 <= proj.s_m <= hi + 1e-6:
                continue
            at = d0 + abs(proj.s_m - leg.s_from)  # its reported front, along my path
            if other_dir == 0:
                rel, speed = 0, 0.0
            else:
                rel = 1 if other_dir == leg.direction else -1  # +1: drives my way
                speed = rel * v_now
                at += rel * travel
            # a stale CAM: stay on the safe side of what it can have done since
            widened = stale_widening_m(other, rel, travel, age, config)
            ends = (at - other.length_m, at) if rel > 0 else (at, at + other.length_m) \
                if rel < 0 else (at - other.length_m, at)
            near = min(ends) - widened
            if max(ends) < 0.0:
                continue  # behind me on this path
            kind = TYPE_HEAD_ON if rel < 0 else TYPE_REAR_END
            cand = Placed(other.station_id, near, speed, kind, other_length_m=other.length_m,
                          widened_m=widened, other_accel_mps2=a_o)
            if best is None or cand.gap_m < best.gap_m:
                best = cand
        if best is not None or other_dir == 0:
            continue
        # Flank: does a path of its own join one of mine ahead? A tram that stands matters
        # only when it fouls my path already (it overran its signal, say): then it is an
        # obstacle where my path enters its clearance; one standing short of its fouling
        # point (waiting at the signal) cannot reach my path.
        standing = other.speed_mps < 0.1
        my_tracks = ahead.first
        reach = other.speed_mps * FLANK_REACH_S + FLANK_REACH_M
        widened = stale_widening_m(other, -1, travel, age, config)   # towards the merge
        for its_path in _its_paths(track_map, proj.track_id, proj.s_m, other_dir, reach):
            d_other = 0.0
            for k, leg in enumerate(its_path):
                if leg.track_id in my_tracks and leg.track_id != proj.track_id:
                    d_mine, my_leg, my_path = my_tracks[leg.track_id]
                    its_before = its_path[k - 1].track_id if k > 0 else proj.track_id
                    j = next(i for i, m in enumerate(my_path) if m.track_id == leg.track_id)
                    my_before = my_path[j - 1].track_id if j > 0 else leg.track_id
                    if its_before == my_before:
                        # it comes from my own track, behind me: it follows me (its decision
                        # judges me ahead of it), it does not merge. Taken for a merge, a
                        # tram behind me fouled my whole track (a 120 m zone) at the next
                        # track boundary: half of a city task's flank WARNINGs.
                        break
                    # the merge: where its path enters the shared track; the conflict zone
                    # starts earlier, where the two tracks come within a tram's clearance
                    entry = (leg.s_from - my_leg.s_from) * my_leg.direction
                    if entry < -1e-6:
                        # it enters the track I am on behind me: it will follow me (or
                        # drive away from me). Taken for a merge as far ahead of me as it
                        # is behind (an abs()), a tram joining behind me was a WARNING 48 m
                        # ahead of me at 13.9 m/s (city seed 7, 72.5 s), braked for at 2 m/s2.
                        break
                    d_mine += entry
                    mine_foul = track_map.fouling_distance_m(my_path, d_mine, its_before)
                    its_foul = track_map.fouling_distance_m(its_path, d_other, my_before)
                    if standing and d_other - its_foul - widened > 0.0:
                        break
                    cand = Placed(other.station_id, max(d_mine - mine_foul, 0.0), -v_now, TYPE_FLANK,
                                  other_to_conflict_m=max(d_other - its_foul - travel - widened, 0.0),
                                  zone_m=min(mine_foul, d_mine), other_zone_m=its_foul,
                                  other_length_m=other.length_m, widened_m=widened,
                                  other_accel_mps2=0.0 if widened > 0.0 else a_o)
                    if best is None or cand.gap_m < best.gap_m:
                        best = cand
                    break
                d_other += leg.length_m
    return best


# DENMs that say the sending tram is braking (CDD causeCode / subCauseCode):
# dangerousSituation / emergencyElectronicBrakeEngaged. A collision-risk DENM (97) is
# not one: its sender has only warned its driver.
BRAKING_DENM_CAUSES = frozenset({(99, 1)})


def announced_braking(other: Other, braking_mps2: float) -> Other:
    """The other as its DENM announces it: braking at (at least) ``braking_mps2``."""
    return replace(other, accel_mps2=min(other.accel_mps2, -abs(braking_mps2)))


def my_trajectory(speed_mps: float, reaction_time_s: float, braking_t: np.ndarray,
                  braking_s: np.ndarray, accel_mps2: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """My front's travel from now: what I do now held for t_r, then the predicted braking.

    What I do now is the speed held (the paper), or, while the driver already brakes
    (``accel_mps2`` < 0) or picks up speed (> 0), that acceleration held (a driver who has
    not reacted yet goes on as he did); the predicted braking then starts from
    the speed it leaves, with the predicted deceleration over time, build-up included (the
    paper's zero initial torque, as eq. 3's d_br(v) has it). The prediction from my speed
    v0 started at the lower speed v0 - dv travels s(t) - dv * t until its speed v(t) falls
    to dv: on the VarioLF at 3-14 m/s that is the model's own stopping distance from the
    lower speed within 0.2 m. Taking the prediction's tail below that speed instead, as if
    the build-up had been waited for already, stopped 1-3 m shorter (5-10 m/s) than the
    model predicts from that speed and than a driver braking then does.
    """
    t_react = ramp(reaction_time_s, 11)
    a = accel_mps2 if math.isfinite(accel_mps2) else 0.0
    if a == 0.0 or speed_mps <= 0.0:
        return (np.concatenate([t_react, reaction_time_s + braking_t[1:]]),
                np.concatenate([speed_mps * t_react, speed_mps * reaction_time_s + braking_s[1:]]))
    if a > 0.0:
        # picking up speed until the driver reacts: the braking from the speed gained runs
        # on past the prediction's stop at its last deceleration
        gain = a * reaction_time_s
        s_react = speed_mps * t_react + 0.5 * a * t_react * t_react
        if len(braking_t) < 2:
            return t_react, s_react
        b_t, b_s = braking_t.astype(float), (braking_s + gain * braking_t).astype(float)
        dt = float(b_t[-1] - b_t[-2])
        a_end = max(2.0 * float(braking_s[-1] - braking_s[-2]) / (dt * dt), 0.1) if dt > 0.0 else 1.0
        b_t = np.append(b_t, b_t[-1] + gain / a_end)
        b_s = np.append(b_s, b_s[-1] + gain * gain / (2.0 * a_end))
        return (np.concatenate([t_react, reaction_time_s + b_t[1:]]),
                np.concatenate([s_react, s_react[-1] + b_s[1:]]))
    t_zero = speed_mps / -a
    tc = np.minimum(t_react, t_zero)
    s_react = speed_mps * tc + 0.5 * a * tc * tc
    v_left = max(speed_mps + a * reaction_time_s, 0.0)
    if v_left <= 0.0 or len(braking_t) < 2:
        return t_react, s_react
    shed = speed_mps - v_left
    moved = braking_s - shed * braking_t        # increases while v(t) > shed: until I stand
    k = int(np.argmax(moved))
    b_t, b_s = braking_t[:k + 1].astype(float), moved[:k + 1].astype(float)
    if 0 < k < len(moved) - 1:
        # the stop between samples: the vertex of the parabola through the three around it
        (t1, t2, t3), (s1, s2, s3) = braking_t[k - 1:k + 2], moved[k - 1:k + 2]
        den = (t1 - t2) * (t1 - t3) * (t2 - t3)
        a2 = (t3 * (s2 - s1) + t2 * (s1 - s3) + t1 * (s3 - s2)) / den
        a1 = (t3 * t3 * (s1 - s2) + t2 * t2 * (s3 - s1) + t1 * t1 * (s2 - s3)) / den
        if a2 < 0.0:
            t_v = -a1 / (2.0 * a2)
            if t1 < t_v < t3:
                c0 = s2 - a1 * t2 - a2 * t2 * t2
                keep = k if t_v < t2 else k + 1     # the vertex replaces the sample past it
                b_t = np.append(braking_t[:keep], t_v).astype(float)
                b_s = np.append(moved[:keep], c0 + a1 * t_v + a2 * t_v * t_v).astype(float)
    b_s = np.maximum.accumulate(b_s - b_s[0])
    return (np.concatenate([t_react, reaction_time_s + b_t[1:] - b_t[0]]),
            np.concatenate([s_react, s_react[-1] + b_s[1:]]))


def min_separation(placed: Placed, my_t: np.ndarray, my_s: np.ndarray, config: DecisionConfig,
                   my_length_m: float) -> float:
    """The least distance between my front and the other over my trajectory (flank: how far
    short of the conflict point I stop, negative when I cannot and the other is there; when
    we pass it at different times, how far short of it one is while the other is in it)."""
    stop_s = float(my_s[-1])
    if placed.collision_type == TYPE_FLANK:
        short = placed.gap_m - stop_s
        v_o = abs(placed.other_speed_mps)
        # It comes on at its speed, or braking as its CAM says (towards its signal, as a tram
        # ahead brakes to a stop): one that stops, or stands, in the conflict zone stays
        # there, an obstacle; one that stops short of it never arrives.
        a_o = placed.other_accel_mps2
        o_in = arrival_s(placed.other_to_conflict_m, v_o, a_o)
        clear = placed.gap_m + placed.zone_m + my_length_m   # my rear past the merge
        if stop_s > clear:
            t_out = float(np.interp(clear, my_s, my_t))
        else:
            # I stop short of the merge or fouling it: a tram arriving later than it needs
            # to see me and stop (t_r, then its braking) can stop itself.
            t_out = float(my_t[-1]) + config.reaction_time_s + v_o / config.other_braking_mps2
        if short > 0.0:
            # Stopping short by less than d_s (my place may be wrong by that much) matters
            # only to a tram that arrives before it could see me standing and stop: as when
            # I stop inside the zone. Judged by the stop alone, a tram moving off towards
            # its signal while the other was 300 m (22 s) from the merge was warned at each
            # of five starts (city seed 1, 155-168 s).
            if o_in > t_out:
                return max(short, placed.other_to_conflict_m - travelled_m(t_out, v_o, a_o))
            return short
        # I reach the conflict point: is the other there while I pass it?
        t_in = float(np.interp(placed.gap_m, my_s, my_t))
        o_out = arrival_s(placed.other_to_conflict_m + placed.other_zone_m + placed.other_length_m, v_o, a_o)
        if o_in <= t_out and o_out >= t_in:
            return short
        # We miss each other: by how far, so that d_s and the uncertainty widening (a
        # distance) judge it. Before, a miss was d_s + 1 mm: every widening made it a
        # WARNING, even of a tram standing 16 m short of the zone as I stood inside it.
        sep = 0.0
        if o_in > t_out:     # it arrives after I clear: how far short of the zone it is then
            sep = placed.other_to_conflict_m - travelled_m(t_out, v_o, a_o)
        if o_out < t_in:     # it has cleared before I arrive: how far short of the zone I am then
            sep = max(sep, placed.gap_m - float(np.interp(o_out, my_t, my_s)))
        return sep
    v_o = placed.other_speed_mps
    if v_o >= 0.0:
        # Ahead of me, standing or driving away: at constant speed, or braking to a stop
        # when its CAM says it decelerates (eq. 3 when it stands).
        a_o = placed.other_accel_mps2
        if a_o < 0.0 and v_o > 0.0:
            t_stop = v_o / -a_o
            t = np.union1d(my_t, ramp(max(t_stop, float(my_t[-1])), 40))
            tc = np.minimum(t, t_stop)
            other = placed.gap_m + v_o * tc + 0.5 * a_o * tc * tc
            return float(np.min(other - np.interp(t, my_t, my_s)))
        other = placed.gap_m + v_o * my_t
        return float(np.min(other - my_s))
    # Coming towards me: it keeps its speed for t_r, then brakes at the assumed rate.
    t_r, a = config.reaction_time_s, config.other_braking_mps2
    v = -v_o
    t_stop_o = t_r + v / a
    t = np.union1d(my_t, ramp(max(t_stop_o, float(my_t[-1])), 50))
    travel_o = np.where(t < t_r, v * t, v * t_r + v * (np.minimum(t, t_stop_o) - t_r)
                        - 0.5 * a * (np.minimum(t, t_stop_o) - t_r) ** 2)
    mine = np.interp(t, my_t, my_s)  # I stay where I stopped after my last point
    return float(np.min(placed.gap_m - travel_o - mine))


_STEPS: dict[int, np.ndarray] = {}


def ramp(stop: float, n: int) -> np.ndarray:
    """``np.linspace(0.0, stop, n)``, the same values, without its general machinery: a
    decision builds four or five of them per tram judged, ten times a second (a sixth of
    its time went to linspace's checks)."""
    steps = _STEPS.get(n)
    if steps is None:
        steps = _STEPS[n] = np.arange(n, dtype=float)
    out = steps * (stop / (n - 1))
    out[-1] = stop
    return out


def constant_braking(v0: float, decel_mps2: float) -> tuple[np.ndarray, np.ndarray]:
    """(t, s) of braking from v0 to a stop at a constant deceleration, 21 points."""
    t_stop = v0 / decel_mps2 if v0 > 0.0 and decel_mps2 > 0.0 else 0.0
    t = ramp(t_stop, 21)
    return t, (v0 * t - 0.5 * decel_mps2 * t * t if t_stop > 0.0 else np.zeros_like(t))


class RecentAcceleration:
    """My acceleration over the last ``window_s`` (the estimate's, averaged: the IMU makes
    it jitter by +-0.3 m/s2 from one state to the next) and the standard error of that mean."""

    def __init__(self, window_s: float = 1.0) -> None:
        self.window_s = window_s
        self.samples: deque[tuple[float, float]] = deque(maxlen=100)   # (t, a)

    def add(self, t: float, accel_mps2: float) -> tuple[float, float]:
        """Take the state's acceleration at t; return (mean, its standard error)."""
        if math.isfinite(accel_mps2):
            self.samples.append((t, accel_mps2))
        while self.samples and (self.samples[0][0] < t - self.window_s or self.samples[0][0] > t):
            self.samples.popleft()
        if len(self.samples) < 3:
            return (accel_mps2, 1.0) if math.isfinite(accel_mps2) else (0.0, 0.0)   # no braking yet
        a = [x for _, x in self.samples]
        n = len(a)
        mean = _sum(a) / n
        return mean, math.sqrt(_sum([(x - mean) * (x - mean) for x in a]) / (n - 1)) / math.sqrt(n)


def _sum(xs: list[float]) -> float:
    """The sum in numpy's own order (pairwise, eight partial sums), so that the mean and
    standard deviation are those of ``np.mean``/``np.std`` to the last bit, in a tenth of
    their time on the ten samples of a second."""
    n = len(xs)
    if n < 8:
        total = 0.0
        for x in xs:
            total += x
        return total
    r = xs[:8]
    i, end = 8, n - n % 8
    while i < end:
        for j in range(8):
            r[j] += xs[i + j]
        i += 8
    total = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]))
    for x in xs[end:]:
        total += x
    return total


def overrun_m(p: Placed, trajectory: tuple[np.ndarray, np.ndarray], lookahead_m: float,
              config: DecisionConfig, my_length_m: float) -> float:
    """How far a trajectory of mine ends past the point it must stop short of (d_s
    included; negative: it stops short)."""
    return config.safety_margin_m + lookahead_m - min_separation(p, *trajectory, config, my_length_m)


def standing_speed_mps(own: Own, config: DecisionConfig) -> float:
    """Below this speed I stand: 0.1 m/s, or k sigma of the estimate's speed (at most 0.5)."""
    return min(max(0.1, config.uncertainty_sigmas * own.speed_std_mps), 0.5)


def accelerating_now_mps2(own: Own, config: DecisionConfig) -> float:
    """The acceleration my estimate shows with confidence (k sigma less still above
    ``braking_under_way_mps2``), or 0: held for t_r like a braking under way."""
    if not math.isfinite(own.accel_mps2):
        return 0.0
    sure = own.accel_mps2 - config.uncertainty_sigmas * own.accel_std_mps2
    return own.accel_mps2 if sure > config.braking_under_way_mps2 else 0.0


def braking_now_mps2(own: Own, config: DecisionConfig) -> float:
    """The deceleration my estimate shows with confidence (k sigma less), or 0 when it shows
    none beyond ``braking_under_way_mps2``."""
    if not math.isfinite(own.accel_mps2):
        return 0.0
    a = own.accel_mps2 + config.uncertainty_sigmas * own.accel_std_mps2
    return a if a < -config.braking_under_way_mps2 else 0.0


def decide(own: Own, braking_distance_m: float, braking_valid: bool, others: list[Other],
           track_map: TrackMap, config: DecisionConfig,
           braking_t: np.ndarray | None = None, braking_s: np.ndarray | None = None) -> Decision:
    """Judge every tram that matters; the nearest conflict decides.

    My trajectory is what I do now held for t_r (my speed; a braking under way), then the
    predicted braking (braking_t/braking_s; a constant deceleration to braking_distance_m
    when they are not given). Warn when, at any time before we stop, my front would come
    within d_s of the other (lookahead: one decision period of closing travel more). For a
    standing leader this is exactly eq. 3. While the branch I am on is unresolved, every
    place the estimate's hypotheses give with a non-negligible probability is judged and
    the worst decides; it is degraded only when those places do not cover
    ``min_branch_probability`` of the weight.
    """
    if not own.valid:
        return Decision(LEVEL_NONE, TYPE_NONE, False, f'own state not valid: {own.status}')
    places = [(own.track_id, own.s_m, own.direction, own.branch_probability)]
    branch_note = ''
    if own.branch_probability < config.min_branch_probability:
        places += [a for a in own.alternatives if a[3] >= config.negligible_branch_probability]
        covered = sum(p[3] for p in places)
        if covered < config.min_branch_probability:
            return Decision(LEVEL_NONE, TYPE_NONE, False,
                            f'branch unresolved near a switch (best {own.branch_probability:.2f}, '
                            f'{len(places)} places cover {covered:.2f})')
        branch_note = f'branch unresolved (best {own.branch_probability:.2f}): judged on {len(places)} paths'
    if not braking_valid or not math.isfinite(braking_distance_m):
        return Decision(LEVEL_NONE, TYPE_NONE, False, 'no valid braking prediction')
    v = max(own.speed_mps, 0.0)
    if v < standing_speed_mps(own, config):
        v = 0.0
    if braking_t is None or braking_s is None or len(braking_t) < 2:
        braking_t, braking_s = constant_braking(
            v, v * v / (2.0 * braking_distance_m) if braking_distance_m > 0.0 else math.inf)
    a_now = braking_now_mps2(own, config)
    a_held = a_now if a_now < 0.0 or v == 0.0 else accelerating_now_mps2(own, config)
    my_t, my_s = my_trajectory(v, config.reaction_time_s, np.asarray(braking_t), np.asarray(braking_s), a_held)
    reaction = float(np.interp(config.reaction_time_s, my_t, my_s))
    terms = dict(braking_distance_m=float(my_s[-1]) - reaction if a_held != 0.0 else braking_distance_m,
                 reaction_distance_m=reaction, safety_margin_m=config.safety_margin_m, speed_mps=v,
                 reaction_time_s=config.reaction_time_s)
    horizon = float(my_s[-1]) + config.max_tram_speed_mps * 10.0 + 100.0
    fresh, lost = [], []
    for o in others:
        (fresh if own.t - o.t <= config.lost_after_s else lost).append(o)
    placed: list[Placed] = []
    lost_note = ''
    for tid, s, direction, _ in places:
        x0, y0, _ = track_map.xy_at(tid, s)
        near = [o for o in fresh if not out_of_reach(o, x0, y0, track_map, config, horizon)]
        near_lost = [] if lost_note else [o for o in lost if own.t - o.t <= config.forget_after_s
                                          and not out_of_reach(o, x0, y0, track_map, config, horizon)]
        if not near and not near_lost:
            continue    # no tram within reach of this place: no paths to look along
        here = replace(own, track_id=tid, s_m=s, direction=direction)
        paths = Ahead.of(track_map.paths_ahead(tid, s, direction, horizon))  # once per tick and place
        placed += [p for p in (place(o, here, track_map, config, horizon, paths) for o in near) if p is not None]
        if lost_note:
            continue    # one lost tram that matters is enough to say so; no need to place the rest
        lost_relevant = [o for o in near_lost if place(o, here, track_map, config, horizon, paths) is not None]
        if lost_relevant:
            ids = ', '.join(str(o.station_id) for o in lost_relevant)
            lost_note = f'tram {ids} lost: no CAM for {own.t - max(o.t for o in lost_relevant):.1f} s'
    if lost_note and not placed:
        return Decision(LEVEL_NONE, TYPE_NONE, False, lost_note, **terms)
    if not placed:
        return Decision(LEVEL_NONE, TYPE_NONE, True, '; '.join(
            x for x in ('no tram on my paths ahead', branch_note) if x), **terms)
    held = constant_braking(v, -a_now) if a_now < 0.0 else None      # the braking under way, to a stop
    # ... as the estimate has it (not k sigma less): whether it stops short is judged on the
    # best estimate (a driver drawing up behind a queue firms up his braking; k sigma less
    # of a 1 s mean judged him a metre or more too long)
    held_best = constant_braking(v, -own.accel_mps2) if a_now < 0.0 else None
    normal_rate = max(config.normal_braking_mps2, -a_now)    # a planned stop: at least as firm as now
    normal = constant_braking(v, normal_rate) if config.normal_braking_mps2 > 0.0 else None
    if normal is not None and a_held > 0.0:
        # picking up speed, the driver has not begun a planned stop: it begins after t_r, at
        # the speed gained (begun now, a CAUTION went to an inattentive driver accelerating
        # at 1 m/s2 towards a braking tram 0.2 s past his last moment: city seed 5, 260.9 s)
        normal = my_trajectory(v, config.reaction_time_s, *normal, a_held)
    by_id = {o.station_id: o for o in fresh}
    # how much my stopping point moves per m/s of speed error: t_r + d(d_br)/dv ~ t_r + 2 d_br / v
    sensitivity = config.reaction_time_s + (2.0 * braking_distance_m / v if v > 0.1 else 0.0)
    t_stop = float(my_t[-1])

    def judged(p: Placed) -> tuple[float, float, float, float]:
        """(separation less lookahead and uncertainty, closing speed, lookahead, uncertainty
        margin) of one tram."""
        closing = v - p.other_speed_mps if p.collision_type != TYPE_FLANK else v
        lookahead = max(closing, 0.0) * config.lookahead_s
        widen = 0.0
        if config.uncertainty_sigmas > 0.0:
            o = by_id[p.station_id]
            sigma = math.sqrt(own.position_std_m ** 2 + o.position_std_m ** 2
                              + (sensitivity * own.speed_std_mps) ** 2 + (t_stop * o.speed_std_mps) ** 2)
            widen = config.uncertainty_sigmas * sigma
        sep = min_separation(p, my_t, my_s, config, own.length_m) - lookahead - widen
        return sep, closing, lookahead, widen

    def decision(p: Placed) -> Decision:
        sep, closing, lookahead, widen = judged(p)
        margin = sep - config.safety_margin_m
        ahead = p.collision_type == TYPE_REAR_END and p.other_speed_mps >= 0.0  # stands or drives away
        # a place I stop short of as at a signal: the rear of a tram that stands or drives
        # away, or a merge's fouling point
        stop_point = ahead or p.collision_type == TYPE_FLANK
        notes = [f'stale CAM: widened {p.widened_m:.0f} m'] if p.widened_m > 0 else []

        def short_of(t_s: np.ndarray, s_s: np.ndarray, widen_m: float | None = None) -> bool:
            return overrun_m(p, (t_s, s_s), lookahead, config, own.length_m) \
                + (widen if widen_m is None else widen_m) < 0.0

        applied = widen

        if stop_point and normal is not None:
            # Deployed, a tram ahead that stands or drives away, or a merge, whose signal a
            # driver stops at as he would behind a tram (4 in 10 of a city task's flank
            # WARNINGs went to drivers creeping or braking up to one): a braking under way that stops
            # short (on the best estimate: the widening would put every stop 1.5-3 m behind a
            # tram inside it) or ends before a warning could be acted on (t_r) is left alone;
            # the tone needs eq. 3 (widened) and that a planned stop begun now would not do.
            # A braking that will not stop short is judged on eq. 3 widened by
            # braking_uncertainty_sigmas instead (he attends to the gap, but his braking may
            # be aimed at a platform beyond the tram): on the best estimate, 6 of 25
            # conflicts of a city sweep were warned 0.1-1.4 s after the last moment, the gap
            # 1-2.5 m long and the speed 0.2-0.3 m/s low; widened by the full k sigma, every
            # queue drawn up to from 30 km/h at 1 m/s2 was warned.
            # But a planned stop holds the tone no later than eq. 3 on the best estimate: past
            # that last moment a driver who has not braked (t_r, then the predicted braking)
            # could no longer stop short, and below ~30 km/h a normal stop needs less room
            # than that driver does.
            # Only a braking aimed at the tram, within the widening, is given the narrower
            # one: held to a stop on the best estimate, it ends no farther past the stop point
            # than the full widening. One that runs on past that is aimed beyond it (a platform):
            # the inattentive driver of the city sweep's one miss (seed 13, 174.5 s) braked at
            # 0.83 m/s2 for a stop 15 m past a standing tram, judged 4.2-4.7 m long by two
            # correlated GNSS errors, and 1 sigma warned him 0.4 s after his last moment.
            # Between the two, the narrower widening gives way to the full one as the stop runs
            # on from one widening past to two: where the stop lies is itself as uncertain as
            # the widening, and a switch at one widening flipped 1 and 2 sigma from tick to
            # tick on the estimate's acceleration (seed 1, 30.7 s: a driver braking at 1.08
            # m/s2 to stop 3 m short of a standing tram, warned at the 2 sigma ticks).
            k = config.uncertainty_sigmas
            if held is not None and held_best is not None and k > 0.0 and widen > 0.0:
                past = overrun_m(p, held_best, lookahead, config, own.length_m)
                aimed = min(max(2.0 - past / widen, 0.0), 1.0)   # 1 within a widening, 0 beyond two
                narrow = widen * config.braking_uncertainty_sigmas / k
                applied = widen - aimed * (widen - narrow)
                margin += widen - applied
            best_margin = margin + applied
            if held_best is not None and (short_of(*held_best, widen_m=0.0) or v / -a_now <= config.reaction_time_s):
                level = LEVEL_NONE
            elif margin <= 0.0 and (best_margin <= 0.0 or not short_of(*normal, widen_m=applied)):
                level = LEVEL_WARNING
            elif margin <= 0.0:
                level = LEVEL_CAUTION
                notes.append(f'brake now: a normal stop ({normal_rate:.1f} m/s2) still stops short')
            else:
                level = LEVEL_NONE
        elif margin <= 0.0:
            level = LEVEL_WARNING
        elif held is not None:
            # braking under way: CAUTION when that braking, held to a stop, does not stop short
            level = LEVEL_CAUTION if not short_of(*held) else LEVEL_NONE
        elif margin <= v * config.caution_time_s:
            level = LEVEL_CAUTION
        else:
            level = LEVEL_NONE
        ttc = p.gap_m / closing if closing > 0.0 else math.inf
        on_sight = v < config.on_sight_max_speed_mps and v - p.other_speed_mps < config.on_sight_speed_mps
        if (v == 0.0 or on_sight) and level > LEVEL_NONE and ahead:
            # I stand or close up on sight, and it does not come towards me: a queue at a stop
            level = LEVEL_NONE
            notes.append(f'{"standing" if v == 0.0 else "on sight"} behind tram {p.station_id}')
        shown_towards = False    # a head-on CAUTION whose DENM still goes out
        if v <= CREEP_MPS and level == LEVEL_WARNING and p.collision_type == TYPE_HEAD_ON:
            # I stand or creep: no braking of mine changes it, so the tone would tell my driver
            # nothing to do (333 of a city sweep's 3440 WARNINGs went to trams standing
            # still). The one coming towards me has me on its path as a standing tram, and
            # my DENM still goes out to it; I am shown it.
            level, shown_towards = LEVEL_CAUTION, True
            notes.append(f'{"standing" if v == 0.0 else "creeping"}: tram {p.station_id} comes towards me '
                         f'(my DENM warns it)')
        creeps_short = v <= CREEP_MPS and p.gap_m - float(my_s[-1]) > 0.0
        if (v == 0.0 or creeps_short) and level > LEVEL_NONE and p.collision_type == TYPE_FLANK and p.gap_m > 0.0:
            # I stand short of where my path fouls the other's (at a merge's signal): a tram
            # passing through cannot reach me and I cannot brake more. Had I overrun into
            # its clearance (gap 0), the passing tram would be warned of me as an obstacle.
            # Creeping up to the signal, stopping short on the best estimate, is judged the
            # same: the widening (3.5-4 m in a city task) is the GNSS's, not the driver's,
            # who stops at the signal he sees within the half metre he needs.
            # (Nor does my DENM go out, as with every level lowered here: held by it, a city
            # sweep's drivers moving off at a merge crept on into it, seeds 3, 8, 10.)
            level = LEVEL_NONE
            notes.append(f'{"standing" if v == 0.0 else "creeping"} short of the merge with tram {p.station_id}')
        if a_now < 0.0:
            notes.append(f'braking under way ({a_now:.1f} m/s2)')
        elif a_held > 0.0:
            notes.append(f'picking up speed (+{a_held:.1f} m/s2)')
        o = by_id[p.station_id]
        if not o.verified:
            # anyone can send an unsigned CAM: it may make the driver look, never brake
            if level == LEVEL_WARNING:
                level = LEVEL_CAUTION
            notes.append(f'tram {o.station_id} unverified: caution only')
        if o.flag:
            notes.append(f'tram {o.station_id} flagged: {o.flag}')
        if branch_note:
            notes.append(branch_note)
        status = '; '.join(notes)
        return Decision(level, p.collision_type, True, status, p.station_id, p.gap_m,
                        lookahead_distance_m=lookahead, margin_m=margin, time_to_collision_s=max(ttc, 0.0),
                        driver_braking=a_now < 0.0,
                        denm=(level == LEVEL_WARNING or shown_towards) and o.verified, **dict(terms, safety_margin_m=config.safety_margin_m + applied))

    # the highest level decides (an unverified tram's capped one may not hide a real conflict),
    # then the smallest margin; a tram on two candidate paths counts once, at its worst
    each, seen = [], set()
    for d in sorted((decision(p) for p in placed), key=lambda x: (-x.level, x.margin_m)):
        if d.other_station_id not in seen:
            seen.add(d.other_station_id)
            each.append(d)
    if lost_note:
        # A lost tram that matters leaves me unable to say all is clear (degraded), but not
        # unable to warn of a tram whose CAMs are fresh: a degraded decision had hidden an
        # inattentive driver's run into the tram ahead (city seed 1, 180.9 s), its CAMs
        # 0.3-0.8 s old, for the 12 s a third tram was lost.
        worst = each[0]
        if worst.level == LEVEL_NONE:
            return Decision(LEVEL_NONE, TYPE_NONE, False, lost_note, **terms)
        return replace(worst, others=tuple(each), status='; '.join(x for x in (worst.status, lost_note) if x))
    return replace(each[0], others=tuple(each))


class WarningLatch:
    """A warning held for hold_s and released only when the margin is back above release_m.

    So it does not flicker on the noise of the estimate: the driver hears one
    warning, and it ends when the risk has clearly gone.
    """

    def __init__(self, hold_s: float = 2.0, release_m: float = 3.0) -> None:
        self.hold_s = hold_s
        self.release_m = release_m
        self.since: float | None = None
        self.latched: Decision | None = None

    def apply(self, t: float, d: Decision) -> Decision:
        if not d.judged:
            return d  # degraded is reported as it is, never hidden by a latched level
        if d.level == LEVEL_WARNING:
            self.since, self.latched = t, replace(d, others=())
            return d
        if self.latched is not None:
            # The conflict that caused the warning, as judged this tick (another tram may be
            # the worst now, or none may be on my paths: then its last terms are kept).
            mine = next((x for x in (d.others or (d,)) if x.other_station_id == self.latched.other_station_id),
                        None)
            # A tram at rest short of the other is no longer at risk, however close:
            # the warning has done its job.
            ref = mine or d
            standing = d.speed_mps < 0.1 and math.isfinite(ref.margin_m) and ref.level < LEVEL_WARNING
            # ... and so has a driver who brakes enough to stop short (the braking under way)
            standing = standing or (ref.driver_braking and ref.level < LEVEL_WARNING)
            held = self.since is not None and t - self.since < self.hold_s
            close = mine is not None and (not math.isfinite(mine.margin_m) or mine.margin_m < self.release_m)
            if not standing and (held or close):
                base = replace(mine, others=()) if mine is not None else self.latched
                self.latched = base
                note = 'warning held' if mine is not None else 'warning held (its tram no longer on my paths)'
                return replace(base, level=LEVEL_WARNING, speed_mps=d.speed_mps, others=d.others,
                               status=(base.status + '; ' if base.status else '') + note)
            self.latched = None
        return d
