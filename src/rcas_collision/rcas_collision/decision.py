"""Collision decision for a leader on my track: the paper's trigger (eq. 3).

    warn  <=>  d_br + d_s + v * t_r + v_c * T_look >= d_g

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
from dataclasses import dataclass

from rcas_common.checks import require
from rcas_common.track_map import TrackMap, heading_difference_deg

LEVEL_NONE, LEVEL_CAUTION, LEVEL_WARNING = 0, 1, 2
TYPE_NONE, TYPE_REAR_END, TYPE_HEAD_ON = 0, 1, 2


class DecisionError(ValueError):
    """Invalid decision configuration."""


@dataclass(frozen=True)
class DecisionConfig:
    """Decision parameters.

    Attributes:
        reaction_time_s: t_r, the driver's reaction time (Table I: 1 s).
        safety_margin_m: d_s (Table I: 0 m, for evaluation only).
        caution_time_s: CAUTION when the margin is below this many seconds of
            travel at the current speed.
        max_lateral_m: A CAM position farther from my track is on another track
            (parallel tracks run 3-6 m apart centre to centre).
        cam_timeout_s: A tram whose last CAM is older is lost, not judged.
        lookahead_s: T_look, one decision period (0: eq. 3 exactly).
    """

    reaction_time_s: float = 1.0
    safety_margin_m: float = 0.0
    caution_time_s: float = 2.0
    max_lateral_m: float = 1.5
    cam_timeout_s: float = 3.0
    lookahead_s: float = 0.1

    def __post_init__(self) -> None:
        require(self, ('reaction_time_s', 'caution_time_s', 'max_lateral_m', 'cam_timeout_s'), DecisionError)
        require(self, ('safety_margin_m', 'lookahead_s'), DecisionError, allow_zero=True)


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


@dataclass(frozen=True)
class Placed:
    """Another tram placed on my track at my time."""

    station_id: int
    gap_m: float          # my front to its nearer end, along my driving direction
    closing_mps: float    # rate at which the gap shrinks at constant speeds
    collision_type: int


def place(other: Other, own: Own, track_map: TrackMap, config: DecisionConfig) -> Placed | None:
    """The other tram on my track ahead of me, or None when it cannot collide with me."""
    proj = track_map.project(other.latitude_deg, other.longitude_deg, [own.track_id])
    if proj.distance_m > config.max_lateral_m:
        return None  # another track
    track_heading = track_map.point_at(own.track_id, proj.s_m).heading_deg
    if math.isfinite(other.heading_deg):
        # +1: the other drives towards increasing s.
        other_dir = 1 if heading_difference_deg(other.heading_deg, track_heading) <= 90.0 else -1
    else:
        other_dir = 0
    age = max(own.t - other.t, 0.0)
    front = proj.s_m + (other_dir * other.speed_mps * age if other_dir else 0.0)
    if other_dir:
        ends = (front, front - other_dir * other.length_m)
    else:
        ends = (front - other.length_m, front + other.length_m)  # unknown orientation: both
    gap = min((e - own.s_m) * own.direction for e in ends)
    if max((e - own.s_m) * own.direction for e in ends) < 0.0:
        return None  # wholly behind me
    same_way = other_dir == own.direction or other_dir == 0
    other_along = other_dir * other.speed_mps * own.direction  # its speed in my direction
    closing = own.speed_mps - other_along
    return Placed(other.station_id, gap, closing, TYPE_REAR_END if same_way else TYPE_HEAD_ON)


def decide(own: Own, braking_distance_m: float, braking_valid: bool, others: list[Other],
           track_map: TrackMap, config: DecisionConfig) -> Decision:
    """Judge the nearest tram ahead on my track with eq. 3."""
    if not own.valid:
        return Decision(LEVEL_NONE, TYPE_NONE, False, f'own state not valid: {own.status}')
    if not braking_valid or not math.isfinite(braking_distance_m):
        return Decision(LEVEL_NONE, TYPE_NONE, False, 'no valid braking prediction')
    fresh = [o for o in others if own.t - o.t <= config.cam_timeout_s]
    placed = [p for p in (place(o, own, track_map, config) for o in fresh) if p is not None]
    v = max(own.speed_mps, 0.0)
    reaction = v * config.reaction_time_s
    terms = dict(braking_distance_m=braking_distance_m, reaction_distance_m=reaction,
                 safety_margin_m=config.safety_margin_m, speed_mps=v,
                 reaction_time_s=config.reaction_time_s)
    lost = len(others) - len(fresh)
    if not placed:
        status = 'no tram ahead on my track' + (f'; {lost} tram(s) lost (no CAM)' if lost else '')
        return Decision(LEVEL_NONE, TYPE_NONE, True, status, **terms)
    nearest = min(placed, key=lambda p: p.gap_m)
    lookahead = max(nearest.closing_mps, 0.0) * config.lookahead_s
    margin = nearest.gap_m - (braking_distance_m + config.safety_margin_m + reaction + lookahead)
    if margin <= 0.0:
        level = LEVEL_WARNING
    elif margin <= v * config.caution_time_s:
        level = LEVEL_CAUTION
    else:
        level = LEVEL_NONE
    ttc = nearest.gap_m / nearest.closing_mps if nearest.closing_mps > 0.0 else math.inf
    return Decision(level, nearest.collision_type, True, '', nearest.station_id, nearest.gap_m,
                    lookahead_distance_m=lookahead, margin_m=margin,
                    time_to_collision_s=max(ttc, 0.0), **terms)
