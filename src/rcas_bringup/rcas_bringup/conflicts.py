"""Closed-loop conflict scenarios: does a driver who brakes t_r after the warning stop in time?

Two trams on a track map. Mine drives at a set speed; the other does what the
scenario says (stands, drives slower, brakes, comes towards me, heads for a
merge, passes on a parallel track, stops sending CAMs). Every 0.1 s the
collision decision (rcas_collision, the core the node runs) judges from my
true state, my predicted braking (rcas_braking) and the other's last CAM;
after the first warning my driver waits t_r and brakes at the service notch
(the braking model). A tram coming towards me brakes t_r after my DENM.
Scored: warnings, and the least gap between the two trams.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from rcas_braking.model import DRY, GradeProfile, TramType, predict_braking, quasi_static_accel, torque_after
from rcas_collision.decision import LEVEL_WARNING, DecisionConfig, Other, Own, WarningLatch, decide
from rcas_common import ros
from rcas_common.track_map import Leg, TrackMap, place_on


@dataclass(frozen=True)
class Conflict:
    name: str
    my_path: tuple[Leg, ...]          # where I drive (from my front's start)
    my_speed_mps: float
    other_path: tuple[Leg, ...]       # where the other drives (its front)
    other_speed_mps: float
    other_brakes_at_s: float = math.inf   # it brakes on its own (a leader braking ahead)
    other_decel_mps2: float = 1.2
    other_reacts_to_denm: bool = False    # it brakes t_r after my first warning (head-on)
    cam_period_s: float = 0.5
    cams_stop_at_s: float = math.inf
    duration_s: float = 200.0
    expect_conflict: bool = True          # False: it must never warn
    # a flank conflict: (my, its) travel to the merging switch's conflict point; the gap is
    # then measured along the shared track
    merge_at_m: tuple[float, float] | None = None
    # a driver drawing up behind a queue: a normal brake at this rate once the true gap is
    # below my_normal_brake_at_gap_m (a late braker: too late for that rate); the warning's
    # brake (t_r after it) is the service brake's full notch
    my_normal_brake_at_gap_m: float = -math.inf
    my_normal_decel_mps2: float = 1.0


@dataclass
class Outcome:
    warnings: int = 0
    first_warning_s: float = math.nan
    min_gap_m: float = math.inf           # least distance between the trams (fronts/ends)
    degraded_s: float = 0.0
    last_judged: bool = True
    levels: list[int] = field(default_factory=list)
    gaps: list[float] = field(default_factory=list)   # the true gap of every tick (World.gap)
    # per 100 ms tick: (t, my track, s, direction, v, a, other's track, s, direction, v, a, CAM sent)
    trace: list[tuple] = field(default_factory=list)

    def record(self, row: tuple, level: int, judged: bool | None, gap_m: float) -> bool:
        """Score one 100 ms tick (judged None: no decision published yet); True on the
        first warning."""
        self.trace.append(row)
        self.levels.append(level)
        self.gaps.append(gap_m)
        self.min_gap_m = min(self.min_gap_m, gap_m)
        self.last_judged = bool(judged)
        if judged is False:
            self.degraded_s += 0.1
        if level != LEVEL_WARNING:
            return False
        self.warnings += 1
        return self.warnings == 1


def _position(track_map: TrackMap, path: tuple[Leg, ...], d: float) -> tuple[str, float, int, float, float]:
    leg, s = place_on(path, d)
    x, y, _ = track_map.xy_at(leg.track_id, s)
    return leg.track_id, s, leg.direction, x, y


# The paper's d_s = 0 (Table I) is for judging the braking prediction: a driver who
# reacts in exactly t_r then stops exactly at the other tram. On the true states these
# scenarios judge with d_s = 1 m and nothing for uncertainty (there is none); the graph
# in the loop deploys more (rcas_bringup.closed_loop.DEPLOYED).
ON_TRUE_STATES = DecisionConfig(safety_margin_m=1.0)
TRAM_WIDTH_M = 2.48
GRAVITY_MPS2 = 9.80665


class World:
    """The true motion of both trams of a conflict, and the other's CAMs.

    Both closed loops use it: the decision on the true states (:func:`run_conflict`) and
    the node graph on noisy sensors (:mod:`rcas_bringup.closed_loop`).
    """

    def __init__(self, track_map: TrackMap, c: Conflict, tram: TramType, length_m: float = 15.1) -> None:
        self.map, self.c, self.tram, self.length_m = track_map, c, tram, length_m
        self.t = 0.0
        self.d_me, self.v_me = 0.0, c.my_speed_mps
        self.d_o, self.v_o = 0.0, c.other_speed_mps
        self.brake_me_at = math.inf
        self.normal_me = False             # my driver's own normal brake is on
        self.brake_o_at = c.other_brakes_at_s
        self.last_cam: Other | None = None
        self.foul = (0.0, 0.0)
        if c.merge_at_m is not None:
            self.foul = (track_map.fouling_distance_m(c.my_path, c.merge_at_m[0], c.other_path[0].track_id),
                         track_map.fouling_distance_m(c.other_path, c.merge_at_m[1], c.my_path[0].track_id))

    @property
    def running(self) -> bool:
        """Until I stand (after the first second); at a merge also until the other's rear
        has passed it, since it may still come while I stand fouling the zone."""
        if self.t >= self.c.duration_s:
            return False
        if self.c.merge_at_m is not None and self.v_o > 0.0 and \
                self.d_o < self.c.merge_at_m[1] + self.length_m:
            return True
        return self.v_me > 0.0 or self.t < 1.0

    def mine(self) -> tuple[str, float, int, float, float]:
        return _position(self.map, self.c.my_path, self.d_me)

    def theirs(self) -> tuple[str, float, int, float, float]:
        return _position(self.map, self.c.other_path, self.d_o)

    def cam(self) -> Other | None:
        """The CAM the other sends now, if one is due."""
        c, t = self.c, self.t
        if t >= c.cams_stop_at_s or (self.last_cam is not None and t - self.last_cam.t < c.cam_period_s - 1e-9):
            return None
        otid, os_, odir, _, _ = self.theirs()
        p = self.map.point_at(otid, os_, odir)
        braking = t >= self.brake_o_at and self.v_o > 0.0
        self.last_cam = Other(2, t, p.latitude_deg, p.longitude_deg, p.heading_deg, self.v_o, self.length_m,
                              -c.other_decel_mps2 if braking else 0.0, 0.25, 0.25)
        return self.last_cam

    def row(self, cam_sent: bool) -> tuple:
        """This tick as the trace keeps it: (t, my track, s, direction, v, a, its track, s,
        direction, v, a, CAM sent)."""
        tid, s, direction, _, _ = self.mine()
        otid, os_, odir, _, _ = self.theirs()
        a_me, a_o = self.accelerations()
        return (self.t, tid, s, direction, self.v_me, a_me, otid, os_, odir, self.v_o, a_o, cam_sent)

    def driver_brakes(self, at_s: float) -> None:
        self.brake_me_at = min(self.brake_me_at, at_s)

    def other_brakes(self, at_s: float) -> None:
        self.brake_o_at = min(self.brake_o_at, at_s)

    def grade_me(self) -> float:
        """The grade under my tram in my driving direction (0 where the map has no heights)."""
        tid, s, direction, _, _ = self.mine()
        return self.map.grade_at(tid, s, direction) or 0.0

    def grade_ahead_me(self, length_m: float = 300.0) -> GradeProfile:
        tid, s, direction, _, _ = self.mine()
        ahead = self.map.grade_ahead(tid, s, direction, length_m)
        return GradeProfile(*ahead) if ahead is not None else GradeProfile.constant(0.0)

    def accelerations(self) -> tuple[float, float]:
        t, tram = self.t, self.tram
        a_me = -self.c.my_normal_decel_mps2 if self.normal_me and self.v_me > 0.0 else 0.0
        if t >= self.brake_me_at - 1e-9 and self.v_me > 0.0:
            a_me = quasi_static_accel(self.v_me, torque_after(t - self.brake_me_at, 0.0, tram.brake_torque_nm, tram),
                                      tram, grade=self.grade_me())
        a_o = -self.c.other_decel_mps2 if t >= self.brake_o_at and self.v_o > 0.0 else 0.0
        return a_me, a_o

    def gap(self) -> float:
        """The distance between the two fronts less the leading tram's length (head-on:
        front to front; flank: along the shared track past the merge, negative when both
        are in the conflict zone at once)."""
        if self.c.merge_at_m is not None:
            # along each path from where it starts to foul the other track (the same
            # geometry the decision uses); the zone is blocked until the first one's rear
            # has passed the merge
            (x_me, z_me), (x_o, z_o) = ((self.d_me - self.c.merge_at_m[0] + self.foul[0], self.foul[0]),
                                        (self.d_o - self.c.merge_at_m[1] + self.foul[1], self.foul[1]))
            (x_l, z_l), (x_f, z_f) = sorted(((x_me, z_me), (x_o, z_o)), reverse=True)
            if x_l <= 0.0:
                return math.inf       # nobody in the zone yet: nothing to collide with
            rear_past_merge = x_l - z_l - self.length_m
            if rear_past_merge <= 0.0:
                return -x_f           # the zone is blocked: negative when both are in it
            return rear_past_merge - (x_f - z_f)   # then one follows the other on the shared track
        _, _, _, x, y = self.mine()
        _, _, _, ox, oy = self.theirs()
        if not self.c.expect_conflict:
            # no shared path (parallel, crossing tracks): only side by side could they touch
            return math.hypot(ox - x, oy - y) - TRAM_WIDTH_M
        return math.hypot(ox - x, oy - y) - (0.0 if self.c.other_reacts_to_denm else self.length_m)

    def advance(self, dt: float = 0.1) -> None:
        """Both trams' motion over one decision period, in 10 ms steps."""
        tram = self.tram
        grade = self.grade_me()   # under the tram for this period (a map vertex is metres apart)
        if not self.normal_me and self.gap() <= self.c.my_normal_brake_at_gap_m:
            self.normal_me = True
        for k in range(10):
            tk, h = self.t + k * dt / 10, dt / 10
            v0 = self.v_me
            if tk >= self.brake_me_at - 1e-9 and self.v_me > 0.0:
                # braking on the grade under the tram; before, the driver holds the speed
                torque = torque_after(tk - self.brake_me_at, 0.0, tram.brake_torque_nm, tram)
                self.v_me = max(self.v_me + quasi_static_accel(self.v_me, torque, tram, grade=grade) * h, 0.0)
            elif self.normal_me and self.v_me > 0.0:
                self.v_me = max(self.v_me - self.c.my_normal_decel_mps2 * h, 0.0)
            self.d_me += 0.5 * (v0 + self.v_me) * h
            v0 = self.v_o
            if tk >= self.brake_o_at - 1e-9 and self.v_o > 0.0:
                self.v_o = max(self.v_o - self.c.other_decel_mps2 * h, 0.0)
            self.d_o += 0.5 * (v0 + self.v_o) * h
        self.t = round(self.t + dt, 6)


def last_moment_s(track_map: TrackMap, c: Conflict, tram: TramType, reaction_time_s: float = 1.0,
                  length_m: float = 15.1) -> float:
    """The last moment a warning still lets my driver stop short: braking t_r after it (and a
    tram coming towards me t_r after my DENM), the least true gap stays >= 0. NaN when even
    a warning at the start is too late or none is ever needed (bisection to 10 ms)."""
    def clear(t_w: float) -> bool:
        w = World(track_map, c, tram, length_m)
        least = math.inf
        while w.running:
            w.cam()
            if w.t >= t_w - 1e-9:
                w.driver_brakes(t_w + reaction_time_s)
                if c.other_reacts_to_denm:
                    w.other_brakes(t_w + reaction_time_s)
            least = min(least, w.gap())
            w.advance()
        return least >= 0.0

    lo, hi = 0.0, c.duration_s
    if not clear(lo) or clear(hi):
        return math.nan
    while hi - lo > 0.01:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if clear(mid) else (lo, mid)
    return lo


def run_conflict(track_map: TrackMap, c: Conflict, tram: TramType,
                 config: DecisionConfig = ON_TRUE_STATES, length_m: float = 15.1) -> Outcome:
    """The closed loop on the true states: the decision core judges every 0.1 s."""
    out = Outcome()
    latch = WarningLatch()
    w = World(track_map, c, tram, length_m)
    while w.running:
        t = w.t
        row = w.row(w.cam() is not None)
        _, tid, s, direction = row[:4]
        traj = predict_braking(w.v_me, tram, DRY, w.grade_ahead_me())
        own = Own(t, tid, s, w.v_me, direction, True, length_m=length_m)
        others = [w.last_cam] if w.last_cam else []
        dec = latch.apply(t, decide(own, traj.stopping_distance_m, True, others, track_map, config,
                                    traj.t, traj.s))
        if out.record(row, dec.level, dec.judged, w.gap()):
            out.first_warning_s = t
            w.driver_brakes(t + config.reaction_time_s)
            if c.other_reacts_to_denm:
                w.other_brakes(t + config.reaction_time_s)
        w.advance()
    return out


@dataclass(frozen=True)
class SensorModel:
    """The follower's sensors as the scenario bags carry them."""

    gnss_std_m: float = 5.0
    tacho_std_mps: float = 0.5
    imu_std_mps2: float = 0.3
    antenna_offset_m: float = 2.0
    other_id: int = 1002
    length_m: float = 15.1
    imu_senses_gravity: bool = True   # REP 145: linear_acceleration includes gravity (on a grade)
    gnss_outage_s: tuple[float, float] = (math.inf, math.inf)   # no fix from .. to (s)
    slip: tuple[float, float, float] = (math.inf, math.inf, 0.0)  # from, to (s), extra m/s (wheel slip)


def tick_messages(track_map: TrackMap, k: int, row: tuple, gap_m: float, warned: bool, rng, t0: float,
                  namespace: str, model: SensorModel = SensorModel()) -> list[tuple[str, int, object]]:
    """What one 100 ms tick of a conflict puts into the bag: GNSS, IMU, (2 Hz) tachograph,
    the other's CAM bytes when it sends one (1 ms later: the radio), and the ground truth."""
    from rcas_bringup import sensors

    t, tid, s, direction, v, a, otid, os_, odir, v_o, a_o, cam_sent = row
    t_unix = t0 + t
    ns = int(round(t_unix * 1e9))
    x, y, _ = track_map.xy_at(tid, s - direction * model.antenna_offset_m)   # the antenna, behind the front
    lat, lon = track_map.to_latlon(x + rng.normal(0, model.gnss_std_m), y + rng.normal(0, model.gnss_std_m))
    sensed = a
    grade = track_map.grade_at(tid, s, direction) if model.imu_senses_gravity else None
    if grade:
        sensed += GRAVITY_MPS2 * grade / math.sqrt(1.0 + grade * grade)   # nose down on a down-grade
    msgs: list[tuple[str, int, object]] = [
        (f'{namespace}/imu/data', ns, sensors.imu_accel(t_unix, sensed + rng.normal(0, model.imu_std_mps2),
                                                          model.imu_std_mps2))]
    if not model.gnss_outage_s[0] <= t < model.gnss_outage_s[1]:
        msgs.insert(0, (f'{namespace}/gnss/fix', ns, sensors.gnss_fix(t_unix, lat, lon, model.gnss_std_m)))
    if k % 5 == 0:
        slip = model.slip[2] if model.slip[0] <= t < model.slip[1] else 0.0
        speed = 0.0 if v == 0.0 else max(v + slip + rng.normal(0, model.tacho_std_mps), 0.0)
        msgs.append((f'{namespace}/tacho/twist', ns, sensors.tacho_speed(t_unix, speed)))
    if cam_sent:
        p = track_map.point_at(otid, os_, odir)
        msgs.append((ros.RADIO_FRAME_TOPIC, ns + 1_000_000, sensors.cam_frame(sensors.tram_cam(
            t_unix, model.other_id, p.latitude_deg, p.longitude_deg, p.heading_deg, v_o, model.length_m,
            accel_mps2=a_o, position_confidence_m=0.5, speed_confidence_mps=0.5))))
    msgs.append((f'{namespace}/truth/state', ns, sensors.ground_truth(
        t_unix, tid, s, v, a, gap_m if math.isfinite(gap_m) else math.nan, warned, a < 0.0)))
    return msgs


def write_conflict_bag(track_map: TrackMap, out: Outcome, path, seed: int = 0,
                       start_unix_s: float = 1_591_000_000.0, namespace: str = '/tram_1',
                       model: SensorModel = SensorModel()):
    """The follower's sensors and the other's CAMs of a closed-loop run, as a rosbag2 (MCAP).

    The recorded driver braked t_r after the decision warned on the *true* states; a
    replay shows whether the graph, on noisy sensors, warns as early.
    """
    import numpy as np

    from rcas_bringup.bags import write_bag

    rng = np.random.default_rng(seed)
    msgs = []
    warned = False
    for k, row in enumerate(out.trace):
        warned = warned or out.levels[k] == LEVEL_WARNING
        msgs += tick_messages(track_map, k, row, out.gaps[k], warned, rng, start_unix_s, namespace, model)
    msgs.sort(key=lambda m: m[1])
    return write_bag(path, msgs)
