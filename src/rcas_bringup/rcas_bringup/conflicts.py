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

from rcas_braking.model import TramType, predict_braking, quasi_static_accel, torque_after
from rcas_collision.decision import LEVEL_WARNING, DecisionConfig, Other, Own, WarningLatch, decide
from rcas_common import ros
from rcas_common.track_map import Leg, TrackMap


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


@dataclass
class Outcome:
    warnings: int = 0
    first_warning_s: float = math.nan
    min_gap_m: float = math.inf           # least distance between the trams (fronts/ends)
    degraded_s: float = 0.0
    last_judged: bool = True
    levels: list[int] = field(default_factory=list)
    # per 100 ms tick: (t, my track, s, v, a, other's track, s, direction, v, a, CAM sent)
    trace: list[tuple] = field(default_factory=list)


def _position(track_map: TrackMap, path: tuple[Leg, ...], d: float) -> tuple[str, float, int, float, float]:
    for leg in path:
        if d <= leg.length_m or leg is path[-1]:
            s = leg.s_from + leg.direction * min(d, leg.length_m)
            x, y, _ = track_map.xy_at(leg.track_id, s)
            return leg.track_id, s, leg.direction, x, y
        d -= leg.length_m
    raise AssertionError('empty path')


# The paper's d_s = 0 (Table I) is for judging the braking prediction: a driver who
# reacts in exactly t_r then stops exactly at the other tram. In deployment d_s > 0
# ("must be set to warn the driver beforehand"); these scenarios use 1 m.
DEPLOYED = DecisionConfig(safety_margin_m=1.0)


def run_conflict(track_map: TrackMap, c: Conflict, tram: TramType,
                 config: DecisionConfig = DEPLOYED, length_m: float = 15.1) -> Outcome:
    dt = 0.1
    out = Outcome()
    latch = WarningLatch()
    d_me, v_me = 0.0, c.my_speed_mps
    d_o, v_o = 0.0, c.other_speed_mps
    brake_me_at = math.inf
    brake_o_at = c.other_brakes_at_s
    last_cam: Other | None = None
    t = 0.0
    while t < c.duration_s and (v_me > 0.0 or t < 1.0):
        tid, s, direction, x, y = _position(track_map, c.my_path, d_me)
        otid, os_, odir, ox, oy = _position(track_map, c.other_path, d_o)
        cam_sent = t < c.cams_stop_at_s and (last_cam is None or t - last_cam.t >= c.cam_period_s - 1e-9)
        if cam_sent:
            p = track_map.point_at(otid, os_, odir)
            braking = t >= brake_o_at and v_o > 0.0
            last_cam = Other(2, t, p.latitude_deg, p.longitude_deg, p.heading_deg, v_o, length_m,
                             -c.other_decel_mps2 if braking else 0.0)
        traj = predict_braking(v_me, tram)
        own = Own(t, tid, s, v_me, direction, True, length_m=length_m)
        dec = latch.apply(t, decide(own, traj.stopping_distance_m, True, [last_cam] if last_cam else [],
                                    track_map, config, traj.t, traj.s))
        out.levels.append(dec.level)
        out.last_judged = dec.judged
        if not dec.judged:
            out.degraded_s += dt
        if dec.level == LEVEL_WARNING:
            out.warnings += 1
            if math.isnan(out.first_warning_s):
                out.first_warning_s = t
                brake_me_at = min(brake_me_at, t + config.reaction_time_s)
                if c.other_reacts_to_denm:
                    brake_o_at = min(brake_o_at, t + config.reaction_time_s)
        # the gap: distance between the two fronts less the leading tram's length
        out.min_gap_m = min(out.min_gap_m, math.hypot(ox - x, oy - y) - (length_m if not c.other_reacts_to_denm else 0.0))
        a_me = 0.0
        if t >= brake_me_at - 1e-9 and v_me > 0.0:
            a_me = quasi_static_accel(v_me, torque_after(t - brake_me_at, 0.0, tram.brake_torque_nm, tram), tram)
        a_o = -c.other_decel_mps2 if t >= brake_o_at and v_o > 0.0 else 0.0
        out.trace.append((t, tid, s, v_me, a_me, otid, os_, odir, v_o, a_o, cam_sent))
        # motion, in 10 ms steps between the 100 ms decisions
        for k in range(10):
            tk, h = t + k * dt / 10, dt / 10
            v0 = v_me
            if tk >= brake_me_at - 1e-9 and v_me > 0.0:
                torque = torque_after(tk - brake_me_at, 0.0, tram.brake_torque_nm, tram)
                v_me = max(v_me + quasi_static_accel(v_me, torque, tram) * h, 0.0)
            d_me += 0.5 * (v0 + v_me) * h
            v0 = v_o
            if tk >= brake_o_at - 1e-9 and v_o > 0.0:
                v_o = max(v_o - c.other_decel_mps2 * h, 0.0)
            d_o += 0.5 * (v0 + v_o) * h
        t = round(t + dt, 6)
    return out


def write_conflict_bag(track_map: TrackMap, out: Outcome, path, seed: int = 0,
                       start_unix_s: float = 1_591_000_000.0, namespace: str = '/tram_1',
                       antenna_offset_m: float = 2.0, length_m: float = 15.1):
    """The follower's sensors and the other's CAMs of a closed-loop run, as a rosbag2 (MCAP).

    The recorded driver braked t_r after the decision warned on the *true* states; a
    replay shows whether the graph, on noisy sensors, warns as early.
    """
    import numpy as np

    from rcas_bringup import sensors
    from rcas_bringup.bags import write_bag

    rng = np.random.default_rng(seed)
    msgs = []
    warned = False
    for k, (t, tid, s, v, a, otid, os_, odir, v_o, a_o, cam_sent) in enumerate(out.trace):
        t_unix = start_unix_s + t
        ns = int(round(t_unix * 1e9))
        x, y, _ = track_map.xy_at(tid, s - antenna_offset_m)
        lat, lon = track_map.to_latlon(x + rng.normal(0, 5.0), y + rng.normal(0, 5.0))
        msgs.append((f'{namespace}/gnss/fix', ns, sensors.gnss_fix(t_unix, lat, lon, 5.0)))
        msgs.append((f'{namespace}/imu/data', ns, sensors.imu_accel(t_unix, a + rng.normal(0, 0.3), 0.3)))
        if k % 5 == 0:
            speed = 0.0 if v == 0.0 else max(v + rng.normal(0, 0.5), 0.0)
            msgs.append((f'{namespace}/tacho/twist', ns, sensors.tacho_speed(t_unix, speed)))
        if cam_sent:
            p = track_map.point_at(otid, os_, odir)
            msgs.append((ros.RADIO_FRAME_TOPIC, ns + 1_000_000, sensors.cam_frame(sensors.tram_cam(
                t_unix, 1002, p.latitude_deg, p.longitude_deg, p.heading_deg, v_o, length_m,
                accel_mps2=a_o, position_confidence_m=0.5, speed_confidence_mps=0.5))))
        warned = warned or out.levels[k] == LEVEL_WARNING
        ox, oy, _ = track_map.xy_at(otid, os_)
        mx, my, _ = track_map.xy_at(tid, s)
        msgs.append((f'{namespace}/truth/state', ns, sensors.ground_truth(
            t_unix, tid, s, v, a, math.hypot(ox - mx, oy - my) - length_m, warned, a < 0.0)))
    msgs.sort(key=lambda m: m[1])
    return write_bag(path, msgs)
