"""The eq. 3 decision: which trams matter, every term, and when it cannot judge."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from pyproj import Geod

from rcas_collision.decision import (
    LEVEL_CAUTION,
    LEVEL_NONE,
    LEVEL_WARNING,
    TYPE_FLANK,
    TYPE_HEAD_ON,
    TYPE_REAR_END,
    Decision,
    DecisionConfig,
    DecisionError,
    Other,
    Own,
    WarningLatch,
    constant_braking,
    decide,
    my_trajectory,
)
from rcas_common.track_map import Leg, TrackMap, default_map_path

CFG = DecisionConfig(lookahead_s=0.0)  # the paper's eq. 3: t_r = 1 s, d_s = 0


@pytest.fixture(scope='module')
def depot() -> TrackMap:
    return TrackMap.from_geojson_file(default_map_path())


def other_at(depot, s, t=100.0, speed=0.0, heading_offset=0.0, lateral=0.0, length=15.1, sid=2):
    p = depot.point_at('depot_1', s)
    lat, lon = p.latitude_deg, p.longitude_deg
    if lateral:
        lon, lat, _ = Geod(ellps='WGS84').fwd(lon, lat, p.heading_deg - 90.0, lateral)
    return Other(sid, t, lat, lon, (p.heading_deg + heading_offset) % 360.0, speed, length)


def own(s=500.0, v=10.0, t=100.0, valid=True):
    return Own(t, 'depot_1', s, v, 1, valid, '' if valid else 'position uncertainty 12 m')


def test_stationary_leader_gap_uses_its_length(depot):
    d = decide(own(), 29.0, True, [other_at(depot, 600.0)], depot, CFG)
    assert d.judged and d.collision_type == TYPE_REAR_END and d.other_station_id == 2
    assert d.gap_m == pytest.approx(600.0 - 15.1 - 500.0, abs=0.01)
    assert d.reaction_distance_m == pytest.approx(10.0)
    assert d.margin_m == pytest.approx(d.gap_m - (29.0 + 0.0 + 10.0))
    assert d.time_to_collision_s == pytest.approx(d.gap_m / 10.0)
    assert d.level == LEVEL_NONE


@pytest.mark.parametrize('d_br, level', [(80.0, LEVEL_WARNING), (74.91, LEVEL_WARNING),
                                         (74.89, LEVEL_CAUTION), (60.0, LEVEL_CAUTION),
                                         (50.0, LEVEL_NONE)])
def test_eq3_boundary(depot, d_br, level):
    # gap = 600 - 15.1 - 500 = 84.9 m; v t_r = 10 m: warn iff d_br >= 74.9 m
    d = decide(own(), d_br, True, [other_at(depot, 600.0)], depot, CFG)
    assert d.level == level


def test_lookahead_adds_one_period_of_closing_travel(depot):
    d = decide(own(), 70.0, True, [other_at(depot, 600.0)], depot, DecisionConfig(lookahead_s=0.1))
    assert d.lookahead_distance_m == pytest.approx(1.0)  # 10 m/s x 0.1 s
    assert d.margin_m == pytest.approx(84.9 - (70.0 + 10.0 + 1.0), abs=0.01)
    assert decide(own(), 74.0, True, [other_at(depot, 600.0)], depot, CFG).level == LEVEL_CAUTION
    assert decide(own(), 74.0, True, [other_at(depot, 600.0)], depot,
                  DecisionConfig(lookahead_s=0.1)).level == LEVEL_WARNING


def test_safety_margin_adds(depot):
    cfg = DecisionConfig(safety_margin_m=15.0, lookahead_s=0.0)
    assert decide(own(), 60.0, True, [other_at(depot, 600.0)], depot, CFG).level != LEVEL_WARNING
    assert decide(own(), 60.0, True, [other_at(depot, 600.0)], depot, cfg).level == LEVEL_WARNING


def test_uncertainty_widens_d_s_by_k_sigma_of_the_separation(depot):
    # own sigma_s 0.6 m, sigma_v 0.2 m/s; the leader's CAM 0.8 m; v = 10 m/s, d_br = 50 m:
    # sigma = sqrt(0.6^2 + 0.8^2 + ((1 + 2*50/10) * 0.2)^2) = sqrt(0.36 + 0.64 + 4.84)
    me = replace(own(), position_std_m=0.6, speed_std_mps=0.2)
    leader = replace(other_at(depot, 600.0), position_std_m=0.8)
    plain = decide(me, 50.0, True, [leader], depot, CFG)
    widened = decide(me, 50.0, True, [leader], depot, replace(CFG, uncertainty_sigmas=2.0, safety_margin_m=1.0))
    sigma = math.sqrt(0.36 + 0.64 + 4.84)
    assert widened.safety_margin_m == pytest.approx(1.0 + 2.0 * sigma)
    assert widened.margin_m == pytest.approx(plain.margin_m - 1.0 - 2.0 * sigma)
    # k = 0 ignores the covariances: eq. 3 exactly
    assert decide(me, 50.0, True, [leader], depot, CFG).margin_m == pytest.approx(84.9 - 60.0, abs=0.01)


def test_tram_on_a_parallel_track_never_matters(depot):
    # 4 m beside my track, 30 m ahead: close, but not on my track
    d = decide(own(), 29.0, True, [other_at(depot, 540.0, lateral=4.0)], depot, CFG)
    assert d.judged and d.level == LEVEL_NONE and d.other_station_id == 0
    assert math.isnan(d.gap_m)


def test_tram_behind_me_is_not_a_leader(depot):
    d = decide(own(), 29.0, True, [other_at(depot, 450.0)], depot, CFG)
    assert d.level == LEVEL_NONE and d.other_station_id == 0


def test_nearest_of_several_and_head_on(depot):
    far = other_at(depot, 700.0, sid=3)
    oncoming = other_at(depot, 560.0, speed=5.0, heading_offset=180.0, sid=4)
    d = decide(own(), 51.0, True, [far, oncoming], depot, CFG)
    assert d.other_station_id == 4 and d.collision_type == TYPE_HEAD_ON
    assert d.gap_m == pytest.approx(60.0, abs=0.01)  # its front faces me
    assert d.time_to_collision_s == pytest.approx(60.0 / 15.0, abs=0.01)
    assert d.level == LEVEL_WARNING


def test_moving_leader_propagated_from_cam_generation_time(depot):
    # CAM generated 1 s ago at s = 600, leader drives on at 5 m/s: now at 605
    d = decide(own(t=101.0), 29.0, True, [other_at(depot, 600.0, t=100.0, speed=5.0)], depot, CFG)
    assert d.gap_m == pytest.approx(605.0 - 15.1 - 500.0, abs=0.01)


def test_lost_tram_that_matters_degrades_the_decision(depot):
    # no CAM for 10 s from a tram on my path: the safe state is "cannot judge", never silence
    d = decide(own(t=110.0), 29.0, True, [other_at(depot, 600.0, t=100.0)], depot, CFG)
    assert not d.judged and 'tram 2 lost' in d.status
    # a lost tram on another track does not
    d = decide(own(t=110.0), 29.0, True, [other_at(depot, 600.0, t=100.0, lateral=4.0)], depot, CFG)
    assert d.judged
    # ... nor does a lost tram hide one whose CAMs are fresh and which I cannot stop short of
    near = other_at(depot, 500.0 + 30.0 + 15.1, t=110.0, sid=3)      # eq. 3 needs 10 + 29 m
    d = decide(own(t=110.0), 29.0, True, [other_at(depot, 600.0, t=100.0), near], depot, CFG)
    assert d.judged and d.level == LEVEL_WARNING and d.other_station_id == 3
    assert d.status == 'tram 2 lost: no CAM for 10.0 s'
    # ... while one that is clear of me leaves the decision degraded: all is not known clear
    clear = other_at(depot, 500.0 + 200.0 + 15.1, t=110.0, sid=3)
    d = decide(own(t=110.0), 29.0, True, [other_at(depot, 600.0, t=100.0), clear], depot, CFG)
    assert not d.judged and d.level == LEVEL_NONE and 'tram 2 lost' in d.status


def test_a_stale_cam_is_widened_by_what_the_tram_can_have_done_since(depot):
    """Issue 11.2: a late CAM of a standing tram used to move it max speed x age towards me
    (44 m after 2 s); a tram can only have done what its brakes and traction allow."""
    t = 102.5                                                     # the CAM is 2.5 s old
    fresh = decide(own(t=100.0), 29.0, True, [other_at(depot, 600.0, t=100.0)], depot, CFG)
    # standing, facing my way: it cannot have come nearer
    stale = decide(own(t=t), 29.0, True, [other_at(depot, 600.0, t=100.0)], depot, CFG)
    assert stale.gap_m == pytest.approx(fresh.gap_m, abs=0.01) and stale.status == ''
    # driving my way at 10 m/s: at most it braked at 2.5 m/s^2 (20 m, not 25 m, in 2.5 s)
    moving = decide(own(t=t), 29.0, True, [other_at(depot, 600.0, t=100.0, speed=10.0)], depot, CFG)
    assert moving.gap_m == pytest.approx(fresh.gap_m + (10.0 * 2.5 - 0.5 * 2.5 * 2.5 ** 2), abs=0.01)
    assert 'stale CAM: widened 8 m' in moving.status
    # standing, heading unknown: it may have set off towards me at 1.5 m/s^2
    unknown = decide(own(t=t), 29.0, True, [replace(other_at(depot, 600.0, t=100.0), heading_deg=math.nan)],
                     depot, CFG)
    assert unknown.gap_m == pytest.approx(fresh.gap_m - 0.5 * 1.5 * 2.5 ** 2, abs=0.01)


def test_travel_bounds():
    from rcas_collision.decision import least_travel_m, most_travel_m
    assert least_travel_m(10.0, 2.5, 10.0) == pytest.approx(20.0)          # stopped after 4 s
    assert least_travel_m(0.0, 2.5, 3.0) == 0.0
    assert most_travel_m(0.0, 1.5, 22.2, 2.0) == pytest.approx(3.0)
    t1 = 2.2 / 1.5                                                           # at line speed after t1
    assert most_travel_m(20.0, 1.5, 22.2, 10.0) == pytest.approx(20.0 * t1 + 0.75 * t1 ** 2 + 22.2 * (10.0 - t1))
    assert most_travel_m(22.2, 1.5, 22.2, 3.0) == pytest.approx(66.6)


def test_standing_leader_is_exactly_eq3_with_a_real_braking_trajectory(depot):
    from rcas_braking.model import TramType, predict_braking
    from rcas_braking.node import default_tram_type_file

    tram = TramType.from_yaml(default_tram_type_file())
    v = 40 / 3.6
    traj = predict_braking(v, tram)
    trigger = traj.stopping_distance_m + v * 1.0
    gap = 600.0 - 15.1 - 500.0
    for s_me in (500.0 + gap - trigger - 0.05, 500.0 + gap - trigger + 0.05):
        d = decide(Own(100.0, 'depot_1', s_me, v, 1, True), traj.stopping_distance_m, True,
                   [other_at(depot, 600.0)], depot, CFG, traj.t, traj.s)
        eq3 = d.gap_m - (traj.stopping_distance_m + v * 1.0)
        assert d.margin_m == pytest.approx(eq3, abs=1e-6)
        assert (d.level == LEVEL_WARNING) == (eq3 <= 0.0)


def test_moving_leader_needs_less_room_than_a_standing_one(depot):
    # 10 m/s behind a leader at 6 m/s, 35 m ahead: d_br + v t_r = 39 m > 35 m, but it drives away
    standing = decide(own(), 29.0, True, [other_at(depot, 550.1)], depot, CFG)
    moving = decide(own(), 29.0, True, [other_at(depot, 550.1, speed=6.0)], depot, CFG)
    assert standing.level == LEVEL_WARNING
    assert moving.level != LEVEL_WARNING and moving.margin_m > 0.0
    assert moving.time_to_collision_s == pytest.approx(moving.gap_m / 4.0, rel=1e-6)


def test_branch_unresolved_without_the_other_places_degrades(depot):
    o = Own(100.0, 'depot_1', 500.0, 10.0, 1, True, '', branch_probability=0.6)
    d = decide(o, 29.0, True, [other_at(depot, 600.0)], depot, CFG)
    assert not d.judged and 'branch unresolved' in d.status and 'cover 0.60' in d.status
    # places below the negligible share are not judged, and do not count as covered
    o = replace(o, alternatives=(('depot_1', 300.0, 1, 0.27), ('depot_1', 100.0, 1, 0.04),
                                 ('depot_1', 150.0, 1, 0.04), ('depot_1', 200.0, 1, 0.04)))
    d = decide(o, 29.0, True, [other_at(depot, 600.0)], depot, CFG)
    assert not d.judged and '2 places cover 0.87' in d.status


def test_branch_unresolved_is_judged_on_every_candidate_path(net):
    # 20 m past the toe: the best hypothesis on 'straight' (0.6), the other on 'diverging'
    # (0.4). A standing tram 30 m down 'diverging' is a conflict on the less likely path.
    me = Own(100.0, 'straight', 20.0, 10.0, 1, True, branch_probability=0.6,
             alternatives=(('diverging', 20.0, 1, 0.4),))
    d = decide(me, 29.0, True, [cam_on(net, 'diverging', 65.0, 1, 0.0)], net, CFG)
    assert d.judged and d.level == LEVEL_WARNING and d.other_station_id == 7
    assert d.gap_m == pytest.approx(65.0 - 15.1 - 20.0, abs=0.5)
    assert 'judged on 2 paths' in d.status
    # nobody on either path: judged, not degraded
    d = decide(me, 29.0, True, [], net, CFG)
    assert d.judged and d.level == LEVEL_NONE and 'judged on 2 paths' in d.status
    # a tram on the parallel track is on neither
    d = decide(me, 29.0, True, [cam_on(net, 'parallel', 120.0, 1, 0.0)], net, CFG)
    assert d.judged and d.level == LEVEL_NONE
    # the same tram on the more likely path alone: its worst counts once
    d = decide(me, 29.0, True, [cam_on(net, 'straight', 65.0, 1, 0.0)], net, CFG)
    assert d.level == LEVEL_WARNING and len(d.others) == 1


def test_standing_behind_a_standing_tram_is_no_warning(depot):
    cfg = DecisionConfig(safety_margin_m=1.0, uncertainty_sigmas=2.0, lookahead_s=0.0)
    # 2 m behind, estimate and CAM uncertain by metres: the widened margin is negative
    me = Own(100.0, 'depot_1', 500.0, 0.03, 1, True, position_std_m=3.0, speed_std_mps=0.05)
    leader = replace(other_at(depot, 500.0 + 2.0 + 15.1), position_std_m=1.0)
    d = decide(me, 0.0, True, [leader], depot, cfg)
    assert d.judged and d.level == LEVEL_NONE and d.margin_m < 0.0
    assert 'standing behind tram 2' in d.status and d.speed_mps == 0.0
    # moving off at 1.5 m/s towards it: judged as ever (the paper's decision)
    d = decide(replace(me, speed_mps=1.5), 0.9, True, [leader], depot, cfg)
    assert d.level == LEVEL_WARNING
    # ... or, deployed, closing up on sight below 2.5 m/s: a queue at a stop
    sight = replace(cfg, on_sight_speed_mps=3.0, on_sight_max_speed_mps=4.2)
    d = decide(replace(me, speed_mps=1.5), 0.9, True, [leader], depot, sight)
    assert d.level == LEVEL_NONE and 'on sight behind tram 2' in d.status and d.margin_m < 0.0
    assert decide(replace(me, speed_mps=3.1), 2.0, True, [leader], depot, sight).level == LEVEL_WARNING
    # following a tram that departs ahead: closing in at 1 m/s at 4 m/s
    departing = replace(leader, speed_mps=3.0)
    d = decide(replace(me, speed_mps=4.0), 4.0, True, [departing], depot, sight)
    assert d.level == LEVEL_NONE and 'on sight' in d.status
    # ... but not above 15 km/h: close behind at 5 m/s, it is judged
    d = decide(replace(me, speed_mps=5.0), 6.0, True, [replace(leader, speed_mps=4.0)], depot, sight)
    assert d.level == LEVEL_WARNING
    # standing, but a tram comes towards me: still a conflict, my DENM warns it; I cannot
    # brake more, so I am shown it (a CAUTION), not given the tone. Driving, the tone.
    oncoming = other_at(depot, 540.0, heading_offset=180.0, speed=8.0)
    d = decide(me, 0.0, True, [oncoming], depot, cfg)
    assert d.collision_type == TYPE_HEAD_ON and d.level == LEVEL_CAUTION and d.denm
    assert 'my DENM warns it' in d.status and d.margin_m < 0.0
    d = decide(replace(me, speed_mps=0.8), 0.3, True, [oncoming], depot, cfg)   # creeping: the same
    assert d.level == LEVEL_CAUTION and d.denm and 'creeping: tram 2' in d.status
    d = decide(replace(me, speed_mps=2.0), 2.0, True, [oncoming], depot, cfg)
    assert d.level == LEVEL_WARNING and d.denm
    # an unverified tram: neither the tone nor a DENM
    assert not decide(me, 0.0, True, [replace(oncoming, verified=False)], depot, cfg).denm


def test_a_driver_already_braking_is_judged_on_that_braking(depot):
    # 10 m/s, braking at 1.0 m/s2 (2 sigma: 0.9): held, it stops in 55.6 m
    leader = other_at(depot, 500.0 + 60.0 + 15.1)   # its rear 60 m ahead
    holding = Own(100.0, 'depot_1', 500.0, 10.0, 1, True)
    braking = replace(holding, accel_mps2=-1.0, accel_std_mps2=0.05)
    cfg = DecisionConfig(safety_margin_m=1.0, uncertainty_sigmas=2.0, lookahead_s=0.0)
    d_br = 100.0 / (2 * 1.3)   # a 1.3 m/s2 service brake from 10 m/s
    # speed held for t_r, then the service brake: 10 + 38.5 m of 60 m: margin 10.5 m < 2 s
    assert decide(holding, d_br, True, [leader], depot, cfg).level == LEVEL_CAUTION
    d = decide(braking, d_br, True, [leader], depot, cfg)
    # the braking held for t_r: 9.55 m, then the service brake from 9.1 m/s: 31.9 m
    assert d.reaction_distance_m == pytest.approx(10.0 - 0.45, abs=0.01)
    assert d.braking_distance_m == pytest.approx(9.1 ** 2 / 2.6, abs=0.3)
    assert d.level == LEVEL_NONE and 'braking under way (-0.9 m/s2)' in d.status
    # 55 m: this braking would not stop short (brake harder), a service brake after t_r would
    d = decide(braking, d_br, True, [other_at(depot, 500.0 + 55.0 + 15.1)], depot, cfg)
    assert d.level == LEVEL_CAUTION
    # a late brake that cannot stop short, even braking harder after t_r: warned
    d = decide(braking, d_br, True, [other_at(depot, 500.0 + 40.0 + 15.1)], depot, cfg)
    assert d.level == LEVEL_WARNING
    # an acceleration within its noise of zero is no braking
    d = decide(replace(holding, accel_mps2=-0.2, accel_std_mps2=0.2), d_br, True, [leader], depot, cfg)
    assert d.reaction_distance_m == pytest.approx(10.0) and 'braking' not in d.status


def ramp_braking(v0, decel=2.0, ramp_s=0.6, dt=0.01):
    """(t, s) of a braking whose deceleration builds up linearly over ramp_s (zero initial
    torque), sampled every 0.1 s as the braking node publishes it."""
    t, s, v, ts, ss = 0.0, 0.0, v0, [0.0], [0.0]
    while v > 0.0:
        a = decel * min(t / ramp_s, 1.0)
        v_next = max(v - a * dt, 0.0)
        s, t, v = s + 0.5 * (v + v_next) * dt, t + dt, v_next
        if abs(t / 0.1 - round(t / 0.1)) < 1e-6 or v == 0.0:
            ts.append(t)
            ss.append(s)
    return np.array(ts), np.array(ss)


@pytest.mark.parametrize('v0, accel', [(5.0, -0.5), (10.0, -1.13), (14.0, -2.0)])
def test_braking_after_a_braking_under_way_builds_up_again(v0, accel):
    # Held for t_r, then the predicted braking from the speed that leaves, its build-up
    # included: the prediction's own stopping distance from that speed, as eq. 3's d_br(v)
    # and a driver who then brakes. (Its tail below that speed, as if the brakes were built
    # up already, stopped v * ramp / 2 short: 0.7-3 m.)
    t, s = ramp_braking(v0)
    my_t, my_s = my_trajectory(v0, 1.0, t, s, accel)
    v_left = v0 + accel
    wanted = v0 + 0.5 * accel + ramp_braking(v_left)[1][-1]
    assert my_s[-1] == pytest.approx(wanted, abs=0.05)
    assert np.all(np.diff(my_t) > 0.0) and np.all(np.diff(my_s) >= 0.0)
    assert my_s[10] == pytest.approx(v0 + 0.5 * accel, abs=1e-9)   # the reaction time's end


def test_a_tram_picking_up_speed_goes_on_until_the_driver_reacts(depot):
    # 10 m/s, accelerating at 1 m/s2: 10.5 m in t_r, then 1.3 m/s2 from 11 m/s: 46.5 m
    t, s = constant_braking(10.0, 1.3)
    my_t, my_s = my_trajectory(10.0, 1.0, t, s, 1.0)
    assert my_s[10] == pytest.approx(10.5) and my_s[-1] == pytest.approx(10.5 + 121.0 / 2.6, abs=0.01)
    # ... and with the build-up of a real prediction: its own stopping distance from 11 m/s,
    # within 0.3 m on the safe side (the last deceleration from the prediction's last step)
    t, s = ramp_braking(10.0)
    exact = 10.5 + ramp_braking(11.0)[1][-1]
    assert exact <= my_trajectory(10.0, 1.0, t, s, 1.0)[1][-1] <= exact + 0.3
    # the decision holds it when the estimate shows it beyond its noise: 60 m ahead, eq. 3
    # with the speed held (10 + 38.5 + 1) leaves 10.5 m, picking up speed only 1.5 m
    cfg = DecisionConfig(safety_margin_m=1.0, lookahead_s=0.0, uncertainty_sigmas=2.0, caution_time_s=0.5)
    me = Own(100.0, 'depot_1', 500.0, 10.0, 1, True, accel_mps2=1.0, accel_std_mps2=0.1)
    leader = other_at(depot, 500.0 + 60.0 + 15.1)
    d = decide(me, 100.0 / 2.6, True, [leader], depot, cfg)
    assert d.margin_m == pytest.approx(60.0 - 10.5 - 121.0 / 2.6 - 1.0, abs=0.05)
    assert d.level == LEVEL_CAUTION and 'picking up speed (+1.0 m/s2)' in d.status
    noisy = replace(me, accel_std_mps2=0.5)     # 1 - 2 * 0.5 < 0.2: not beyond its noise
    assert decide(noisy, 100.0 / 2.6, True, [leader], depot, cfg).margin_m == pytest.approx(10.5, abs=0.05)


def test_a_braking_under_way_that_will_not_do_is_judged_widened(depot):
    """A driver braking for a stop: where his braking, held, would end within the full
    widening past a standing tram (aimed at it), eq. 3 is widened by
    braking_uncertainty_sigmas; where it runs on farther (aimed at a platform beyond it, the
    city sweep's miss), by the full k sigma."""
    cfg = DecisionConfig(safety_margin_m=1.0, lookahead_s=0.0, normal_braking_mps2=1.3, uncertainty_sigmas=2.0,
                         braking_uncertainty_sigmas=1.0)
    me = Own(100.0, 'depot_1', 500.0, 10.0, 1, True, position_std_m=1.0, accel_mps2=-1.0, accel_std_mps2=0.05)
    d_br = 100.0 / (2 * 2.0)
    # aimed beyond: held to a stop after 50 m, 14-22 m past the tram. Held -0.9 m/s2 for t_r:
    # 9.55 m, then 2 m/s2 from 9.1 m/s: 20.7 m; d_s 1 m, widened by 2 sigma (2 m); a planned
    # stop (1.3 m/s2) needs 38.5 m
    for rear, level in ((36.0, LEVEL_NONE), (34.0, LEVEL_NONE), (33.0, LEVEL_WARNING), (31.0, LEVEL_WARNING)):
        d = decide(me, d_br, True, [other_at(depot, 500.0 + rear + 15.1)], depot, cfg)
        assert d.level == level, rear
        assert d.margin_m == pytest.approx(rear - 30.25 - 3.0, abs=0.05)
        assert d.safety_margin_m == pytest.approx(3.0, abs=0.01)
    # aimed at it: sigma 3 m, the full widening 6 m; held at 1.35 m/s2 to a stop after 37.0 m,
    # 5 m past the stop point short of a tram 33 m ahead: widened by 1 sigma (3 m), not 2
    aimed = replace(me, position_std_m=3.0, accel_mps2=-1.35)
    d = decide(aimed, d_br, True, [other_at(depot, 500.0 + 33.0 + 15.1)], depot, cfg)
    assert d.safety_margin_m == pytest.approx(4.0, abs=0.01) and d.level == LEVEL_NONE
    full = decide(aimed, d_br, True, [other_at(depot, 500.0 + 33.0 + 15.1)], depot,
                  replace(cfg, braking_uncertainty_sigmas=2.0))
    assert full.level == LEVEL_WARNING and full.margin_m == pytest.approx(d.margin_m - 3.0, abs=0.01)
    # ... farther ahead, 26 m, it runs on 12 m past, two widenings: aimed beyond, the full 2 sigma
    d = decide(aimed, d_br, True, [other_at(depot, 500.0 + 26.0 + 15.1)], depot, cfg)
    assert d.safety_margin_m == pytest.approx(7.0, abs=0.01) and d.level == LEVEL_WARNING
    # in between the widening grows with how far past it runs, without a step (it flipped
    # between 1 and 2 sigma from tick to tick on the estimate's acceleration): 8 m past at
    # 30 m, 1 1/3 widenings, d_s + 6 - 2/3 * 3 m
    d = decide(aimed, d_br, True, [other_at(depot, 500.0 + 30.0 + 15.1)], depot, cfg)
    assert d.safety_margin_m == pytest.approx(5.0, abs=0.05) and d.level == LEVEL_WARNING
    widths = [decide(aimed, d_br, True, [other_at(depot, 500.0 + r / 10.0 + 15.1)], depot, cfg).safety_margin_m
              for r in range(260, 341, 5)]
    assert max(abs(b - a) for a, b in zip(widths, widths[1:])) <= 0.26   # 0.5 m nearer: at most 0.25 m wider
    # on the best estimate (0 sigma, the node's default) the aimed one is left alone
    best = replace(cfg, braking_uncertainty_sigmas=0.0)
    assert decide(aimed, d_br, True, [other_at(depot, 500.0 + 33.0 + 15.1)], depot, best).level == LEVEL_NONE
    # ... and a braking that stops short on the best estimate is left alone
    firm = replace(me, accel_mps2=-1.6)    # held to a stop: 10 * 10 / 3.0 = 33.3 m
    assert decide(firm, d_br, True, [other_at(depot, 500.0 + 35.0 + 15.1)], depot, cfg).level == LEVEL_NONE


def test_cannot_judge_from_an_invalid_state_or_prediction(depot):
    d = decide(own(valid=False), 29.0, True, [other_at(depot, 520.0)], depot, CFG)
    assert not d.judged and d.level == LEVEL_NONE and 'own state not valid' in d.status
    d = decide(own(), math.nan, False, [other_at(depot, 520.0)], depot, CFG)
    assert not d.judged and 'braking prediction' in d.status


def test_config_validation():
    with pytest.raises(DecisionError, match='reaction_time_s'):
        DecisionConfig(reaction_time_s=0.0)
    with pytest.raises(DecisionError, match='safety_margin_m'):
        DecisionConfig(safety_margin_m=-1.0)


# -- on the small network: switch, merge, parallel track ---------------------------------

@pytest.fixture(scope='module')
def net() -> TrackMap:
    return TrackMap.from_geojson_file(default_map_path('test_network.geojson'))


def cam_on(net, track, s, direction, speed, sid=7, t=100.0):
    p = net.point_at(track, s)
    heading = p.heading_deg if direction > 0 else (p.heading_deg + 180.0) % 360.0
    return Other(sid, t, p.latitude_deg, p.longitude_deg, heading, speed, 15.1)


def test_leader_beyond_the_switch_is_on_my_path(net):
    me = Own(100.0, 'approach', 260.0, 10.0, 1, True)
    d = decide(me, 29.0, True, [cam_on(net, 'diverging', 20.0, 1, 0.0)], net, CFG)
    assert d.collision_type == TYPE_REAR_END and d.gap_m == pytest.approx(40.0 + 20.0 - 15.1, abs=0.5)
    assert d.level != LEVEL_NONE


def test_parallel_track_never_warns_however_close(net):
    me = Own(100.0, 'approach', 200.0, 10.0, 1, True)
    for s, speed, direction in ((205.0, 0.0, 1), (220.0, 8.0, -1), (210.0, 10.0, 1)):
        d = decide(me, 29.0, True, [cam_on(net, 'parallel', s, direction, speed)], net, CFG)
        assert d.judged and d.level == LEVEL_NONE and d.other_station_id == 0


def test_flank_at_a_merging_switch(net):
    # I drive 'straight' back towards the toe; the other comes down 'diverging' towards the
    # same toe: both paths join 'approach' there (a merge, from my side a trailing switch).
    # The conflict zone starts where the tracks come within 3.5 m of each other.
    foul = net.fouling_distance_m((Leg('straight', -1, 100.0, 0.0),), 100.0, 'diverging')
    assert 40.0 < foul < 50.0                          # a long, gentle turnout
    me = Own(100.0, 'straight', 100.0, 10.0, -1, True)
    other = cam_on(net, 'diverging', 105.0, -1, 10.0)  # at its fouling point 5.9 s from now
    d = decide(me, 50.0, True, [other], net, CFG)
    assert d.collision_type == TYPE_FLANK and d.gap_m == pytest.approx(100.0 - foul, abs=0.5)
    assert d.level == LEVEL_WARNING  # 60 m to stop, 54.5 m to the zone (at 5.5 s): it is there
    assert decide(me, 40.0, True, [other], net, CFG).level != LEVEL_WARNING  # I stop 4.5 m short
    far = cam_on(net, 'diverging', 290.0, -1, 5.0)  # it reaches the zone long after I passed
    assert decide(me, 50.0, True, [far], net, CFG).level != LEVEL_WARNING


def test_a_merging_tram_braking_to_its_signal_is_judged_on_that_braking(net):
    # It comes down 'diverging' at 6 m/s, 25 m short of its fouling point, while I pass
    # the merge: at its speed it is in the zone when I am, but its CAM says it brakes at
    # 1 m/s2, to a stop 18 m on, 7 m short (it waits at its signal). A third of a city
    # sweep's nuisance WARNINGs were flank ones of trams doing just that.
    foul = net.fouling_distance_m((Leg('straight', -1, 100.0, 0.0),), 100.0, 'diverging')
    me = Own(100.0, 'straight', 100.0, 10.0, -1, True)
    coming = cam_on(net, 'diverging', foul + 25.0, -1, 6.0)
    assert decide(me, 50.0, True, [coming], net, CFG).level == LEVEL_WARNING
    braking = replace(coming, accel_mps2=-1.0)
    d = decide(me, 50.0, True, [braking], net, CFG)
    assert d.collision_type == TYPE_FLANK and d.level != LEVEL_WARNING and d.margin_m > 0.0
    # braking too gently to stop short (0.5 m/s2: 36 m), it is still there when I am
    assert decide(me, 50.0, True, [replace(coming, accel_mps2=-0.5)], net, CFG).level == LEVEL_WARNING
    # 0.3 s on, its CAM propagated: braked, not at its CAM's speed
    later = replace(me, t=100.3)
    assert decide(later, 50.0, True, [braking], net, CFG).level != LEVEL_WARNING
    # a stale CAM's braking is not relied on: it may have released its brake since
    stale = replace(braking, t=100.0 - 2.0)
    assert decide(me, 50.0, True, [stale], net, CFG).level == LEVEL_WARNING


def test_a_flank_near_miss_is_judged_by_how_far_we_miss():
    # I pass the merge at 10 m/s (my rear clears the zone, 43.1 m on, at 4.31 s); it comes
    # at 8 m/s and reaches its fouling point 0.3 s later: it is 2.4 m short of it then
    from rcas_collision.decision import Placed, min_separation
    t = np.linspace(0.0, 10.0, 101)
    s = 10.0 * t
    after = Placed(7, 20.0, -8.0, TYPE_FLANK, other_to_conflict_m=8.0 * 4.31 + 2.4, zone_m=8.0,
                   other_zone_m=9.0, other_length_m=15.1)
    assert min_separation(after, t, s, CFG, 15.1) == pytest.approx(2.4, abs=0.01)
    # it clears the zone (its rear 24.1 m on) at 3.01 s, when I am still 9.9 m short of it
    before = replace(after, gap_m=40.0, other_to_conflict_m=0.0)
    assert min_separation(before, t, s, CFG, 15.1) == pytest.approx(40.0 - 10.0 * 24.1 / 8.0)
    # in the zone together: how far past my fouling point I get (negative)
    both = replace(after, other_to_conflict_m=8.0 * 3.0)
    assert min_separation(both, t, s, CFG, 15.1) == pytest.approx(20.0 - 100.0)


def test_standing_in_the_zone_i_am_not_warned_of_a_tram_waiting_short_of_it(net):
    # I stand with my front 3 m inside the zone (the other tram's signal holds it); it waits
    # 10 m short of its fouling point, its CAM saying 0.5 m/s and braking (a standing
    # tram's estimate is not exactly 0): it stops 0.6 m on. Widened by 2 sigma of 2 m and
    # 2 m (5.7 m) and d_s 1 m, it stays 2.7 m short: no tone. Before, a miss in time was d_s + 1 mm, and any
    # widening made it a WARNING (a half of a city sweep's flank nuisance had gap 0).
    cfg = DecisionConfig(lookahead_s=0.1, safety_margin_m=1.0, uncertainty_sigmas=2.0,
                         normal_braking_mps2=1.3, braking_uncertainty_sigmas=1.0)
    foul = net.fouling_distance_m((Leg('straight', -1, 100.0, 0.0),), 100.0, 'diverging')
    me = Own(100.0, 'straight', foul - 3.0, 0.0, -1, True, position_std_m=2.0)
    waiting = replace(cam_on(net, 'diverging', foul + 10.0, -1, 0.5), accel_mps2=-0.2, position_std_m=2.0)
    d = decide(me, 0.0, True, [waiting], net, cfg)
    assert d.collision_type == TYPE_FLANK and d.gap_m == 0.0
    assert d.level == LEVEL_NONE and d.margin_m == pytest.approx(10.0 - 0.625 - 1.0 - 4.0 * math.sqrt(2.0), abs=0.3)
    # 3 m short, it is within the widening: it might be fouling already
    close = replace(cam_on(net, 'diverging', foul + 3.0, -1, 0.5), accel_mps2=-0.2, position_std_m=2.0)
    assert decide(me, 0.0, True, [close], net, cfg).level == LEVEL_WARNING


def test_arrival_time_braking_or_not():
    from rcas_collision.decision import arrival_s
    assert arrival_s(0.0, 0.0) == 0.0 and arrival_s(10.0, 0.0) == math.inf
    assert arrival_s(30.0, 6.0) == pytest.approx(5.0)
    assert arrival_s(10.0, 6.0, -1.0) == pytest.approx(2.0)     # 6*2 - 0.5*4 = 10
    assert arrival_s(18.0, 6.0, -1.0) == pytest.approx(6.0)     # its stop, exactly
    assert arrival_s(18.5, 6.0, -1.0) == math.inf


def test_a_planned_stop_holds_the_tone_no_later_than_eq3(depot):
    # 6 m/s towards a standing tram 15 m ahead, d_br 10 m: a normal stop (1.3 m/s2) begun
    # now takes 13.8 m and stops short, but a driver who has not braked needs t_r + d_br +
    # d_s = 17 m: eq. 3 fails on the best estimate, so the tone sounds now
    cfg = DecisionConfig(lookahead_s=0.0, safety_margin_m=1.0, normal_braking_mps2=1.3)
    leader = other_at(depot, 500.0 + 15.0 + 15.1)
    d = decide(own(v=6.0), 10.0, True, [leader], depot, cfg)
    assert d.gap_m == pytest.approx(15.0, abs=0.01) and d.level == LEVEL_WARNING
    # 17.5 m ahead eq. 3 holds on the best estimate; widened by 2 sigma of 1 m it fails and
    # the planned stop still stops short: a CAUTION, as before
    unsure = replace(own(v=6.0), position_std_m=1.0)
    wide = replace(cfg, uncertainty_sigmas=2.0)
    d = decide(unsure, 10.0, True, [other_at(depot, 500.0 + 17.5 + 15.1)], depot, wide)
    assert d.level == LEVEL_CAUTION and 'a normal stop' in d.status


def test_a_tram_standing_in_the_fouling_zone_is_an_obstacle(net):
    # It overran its signal and stopped with its front 20 m before the toe, inside the
    # zone (foul 40-50 m): I must stop short of where my path enters its clearance.
    foul = net.fouling_distance_m((Leg('straight', -1, 100.0, 0.0),), 100.0, 'diverging')
    me = Own(100.0, 'straight', 100.0, 10.0, -1, True)
    fouling = cam_on(net, 'diverging', 20.0, -1, 0.0)
    d = decide(me, 50.0, True, [fouling], net, CFG)    # I stop 60 m on, 100 - foul ahead it fouls
    assert d.collision_type == TYPE_FLANK and d.other_station_id == 7
    assert d.gap_m == pytest.approx(100.0 - foul, abs=0.5) and d.level == LEVEL_WARNING
    assert decide(me, 40.0, True, [fouling], net, CFG).level != LEVEL_WARNING   # 50 m: short of it
    # waiting at its signal, short of its fouling point, it cannot reach my path
    waiting = cam_on(net, 'diverging', foul + 6.0, -1, 0.0)
    d = decide(me, 50.0, True, [waiting], net, CFG)
    assert d.judged and d.level == LEVEL_NONE and d.other_station_id == 0


def test_standing_short_of_a_merge_i_am_not_warned_of_a_tram_passing_it(net):
    # I wait at my signal 5 m short of my fouling point, my estimate and its CAM 3 m
    # uncertain (widened by 2 sigma: 8.5 m), while a tram drives through the merge
    cfg = DecisionConfig(lookahead_s=0.0, uncertainty_sigmas=2.0)
    foul = net.fouling_distance_m((Leg('straight', -1, 100.0, 0.0),), 100.0, 'diverging')
    passing = replace(cam_on(net, 'diverging', 60.0, -1, 8.0), position_std_m=3.0)
    waiting = Own(100.0, 'straight', foul + 5.0, 0.0, -1, True, position_std_m=3.0)
    d = decide(waiting, 0.0, True, [passing], net, cfg)
    assert d.judged and d.level == LEVEL_NONE and 'standing short of the merge with tram 7' in d.status
    assert not d.sends_denm     # nor does my DENM go out (held by it, a driver moving off crept on)
    # fouling myself (I overran), I am warned still
    inside = replace(waiting, s_m=foul - 5.0)
    assert decide(inside, 0.0, True, [passing], net, cfg).level == LEVEL_WARNING
    # and driving on towards the merge, I am warned
    assert decide(replace(waiting, speed_mps=6.0), 20.0, True, [passing], net, cfg).level == LEVEL_WARNING


def test_moving_off_short_of_a_merge_i_am_not_warned_of_a_tram_far_from_it(net):
    # I move off at 1.5 m/s (+0.9 m/s2) 6 m short of my fouling point, towards my signal,
    # judged with d_s = 1 m widened by 2 sigma (1 m each: 2.8 m). A tram coming at 13.9 m/s
    # 245 m short of its own fouling point (17.6 s) has time to see me stand and stop (my
    # stop, t_r, 13.9 s at 1 m/s2): I am not warned, as I am not when I would stop inside
    # the zone. Before, stopping short by less than the 2.8 m was a WARNING, five times as
    # a city driver moved off towards his signal.
    cfg = DecisionConfig(lookahead_s=0.0, safety_margin_m=1.0, uncertainty_sigmas=2.0)
    foul = net.fouling_distance_m((Leg('straight', -1, 100.0, 0.0),), 100.0, 'diverging')
    me = Own(100.0, 'straight', foul + 6.0, 1.5, -1, True, position_std_m=1.0, accel_mps2=0.9)
    far = replace(cam_on(net, 'diverging', foul + 245.0, -1, 13.9), position_std_m=1.0)
    d = decide(me, 0.0, True, [far], net, cfg)
    assert d.judged and d.collision_type == TYPE_FLANK and d.level == LEVEL_NONE
    assert d.margin_m > 5.0     # how far short of its fouling point it is when it could stop for me
    # the same tram 40 m short of its fouling point (2.9 s) is there while I stand: warned
    near = replace(far, latitude_deg=net.point_at('diverging', foul + 40.0).latitude_deg,
                   longitude_deg=net.point_at('diverging', foul + 40.0).longitude_deg)
    assert decide(me, 0.0, True, [near], net, cfg).level == LEVEL_WARNING


def test_a_tram_following_me_is_no_flank_at_the_switch_ahead(net):
    # It drives behind me on my own track and through the same trailing switch: it follows
    # me (its own decision has me ahead of it), it does not merge into my path
    me = Own(100.0, 'straight', 100.0, 8.0, -1, True)
    for gap, speed in ((30.0, 10.0), (60.0, 14.0), (20.0, 4.0)):
        d = decide(me, 30.0, True, [cam_on(net, 'straight', 100.0 + gap, -1, speed)], net, CFG)
        assert d.judged and d.level == LEVEL_NONE and d.other_station_id == 0


def test_a_tram_joining_my_track_behind_me_is_no_flank(net):
    # I drive 'approach' away from the toe (20 m behind me); the other comes down
    # 'diverging' to the same toe and enters 'approach' behind me, driving my way: it
    # follows me. Taken for a merge 20 m ahead (the distance's abs()), it was a WARNING.
    me = Own(100.0, 'approach', 280.0, 10.0, -1, True)
    for s, speed in ((30.0, 12.0), (10.0, 14.0), (60.0, 8.0)):
        d = decide(me, 30.0, True, [cam_on(net, 'diverging', s, -1, speed)], net, CFG)
        assert d.judged and d.level == LEVEL_NONE and d.other_station_id == 0, (s, d)


def test_braking_for_a_merge_signal_is_a_planned_stop(net):
    # 7 m/s, braking at 1.2 m/s2 to stop 20 m on, 30 m short of my fouling point, while a
    # tram passes through the merge: short on the best estimate, so no tone, though the
    # widening (2 sigma of 4 m and 4 m: 11 m) is more than the 10 m I stop short by.
    # Creeping up to the signal at 0.5 m/s, 2 m short, the same.
    cfg = DecisionConfig(lookahead_s=0.0, uncertainty_sigmas=2.0, normal_braking_mps2=1.3,
                         braking_uncertainty_sigmas=1.0)
    foul = net.fouling_distance_m((Leg('straight', -1, 100.0, 0.0),), 100.0, 'diverging')
    passing = replace(cam_on(net, 'diverging', 60.0, -1, 8.0), position_std_m=4.0)
    braking = Own(100.0, 'straight', foul + 30.0, 7.0, -1, True, position_std_m=4.0,
                  accel_mps2=-1.2, accel_std_mps2=0.05)
    d = decide(braking, 20.0, True, [passing], net, cfg)
    assert d.collision_type == TYPE_FLANK and d.level == LEVEL_NONE and 'braking under way' in d.status
    creeping = Own(100.0, 'straight', foul + 2.0, 0.5, -1, True, position_std_m=4.0)
    d = decide(creeping, 0.1, True, [passing], net, cfg)
    assert d.level == LEVEL_NONE and 'creeping short of the merge with tram 7' in d.status
    assert not d.sends_denm
    # not braking at 7 m/s, 35 m short: t_r and d_br (27 m) stop short only on the best
    # estimate, and a normal stop (18.8 m) still would, widened: a CAUTION (brake now)
    d = decide(replace(braking, s_m=foul + 35.0, accel_mps2=0.0), 20.0, True, [passing], net, cfg)
    assert d.level == LEVEL_CAUTION and 'a normal stop' in d.status


def test_warning_latch_holds_and_releases_with_hysteresis():
    from rcas_collision.decision import Decision, WarningLatch

    def d(level, margin, speed=10.0):
        return Decision(level, TYPE_REAR_END, True, '', 2, 50.0, speed_mps=speed, margin_m=margin)

    latch = WarningLatch(hold_s=2.0, release_m=3.0)
    assert latch.apply(0.0, d(LEVEL_WARNING, -0.5)).level == LEVEL_WARNING
    assert latch.apply(0.5, d(LEVEL_NONE, 0.5)).level == LEVEL_WARNING      # held (hold time)
    assert latch.apply(2.5, d(LEVEL_CAUTION, 2.0)).level == LEVEL_WARNING   # held (hysteresis)
    assert latch.apply(3.0, d(LEVEL_NONE, 5.0)).level == LEVEL_NONE         # released
    assert latch.apply(3.1, d(LEVEL_WARNING, -0.1)).level == LEVEL_WARNING
    assert latch.apply(3.2, d(LEVEL_NONE, 1.0, speed=0.0)).level == LEVEL_NONE  # at rest, short of it


def test_a_held_warning_keeps_the_conflict_that_caused_it():
    # issue 11.4: during the hold the message said other station 0, type none, gap NaN
    from rcas_collision.decision import Decision, WarningLatch

    def d(sid, gap, margin, level=LEVEL_NONE):
        return Decision(level, TYPE_REAR_END, True, '', sid, gap, speed_mps=8.0, margin_m=margin)

    latch = WarningLatch(hold_s=2.0, release_m=3.0)
    latch.apply(0.0, d(2, 30.0, -0.5, LEVEL_WARNING))
    # the next tick another tram is the worst, and mine is still there, judged afresh
    mine_now, other = d(2, 28.0, 1.0), d(3, 12.0, 0.5, LEVEL_CAUTION)
    held = latch.apply(0.1, replace(other, others=(other, mine_now)))
    assert held.level == LEVEL_WARNING and held.other_station_id == 2
    assert held.gap_m == 28.0 and held.margin_m == 1.0 and held.collision_type == TYPE_REAR_END
    assert held.status == 'warning held'
    # then no tram on my paths at all: the last terms of the conflict, said so
    gone = latch.apply(0.2, Decision(LEVEL_NONE, 0, True, 'no tram on my paths ahead'))
    assert gone.level == LEVEL_WARNING and gone.other_station_id == 2 and gone.gap_m == 28.0
    assert 'no longer on my paths' in gone.status
    assert latch.apply(2.5, Decision(LEVEL_NONE, 0, True, 'no tram on my paths ahead')).level == LEVEL_NONE


def test_every_tram_judged_is_in_the_decision(depot):
    far = other_at(depot, 700.0, sid=3)
    near = other_at(depot, 560.0, sid=4)
    d = decide(own(), 29.0, True, [far, near], depot, CFG)
    assert d.other_station_id == 4 and [x.other_station_id for x in d.others] == [4, 3]
    assert d.others[0].margin_m == d.margin_m and d.others[1].gap_m == pytest.approx(700.0 - 15.1 - 500.0, abs=0.01)


def test_an_unverified_tram_never_raises_a_warning_on_its_own(depot):
    real = other_at(depot, 600.0)
    assert decide(own(), 80.0, True, [real], depot, CFG).level == LEVEL_WARNING
    d = decide(own(), 80.0, True, [replace(real, verified=False)], depot, CFG)
    assert d.judged and d.level == LEVEL_CAUTION and d.other_station_id == 2
    assert d.status == 'tram 2 unverified: caution only'
    # beside a verified tram that is in conflict, the warning stands
    both = [replace(real, station_id=3, verified=False),
            other_at(depot, 605.0)]
    assert decide(own(), 80.0, True, both, depot, CFG).level == LEVEL_WARNING


def test_a_flagged_tram_is_still_judged_and_the_display_says_why(depot):
    flagged = replace(other_at(depot, 600.0), flag='position jump beyond what it could travel')
    d = decide(own(), 80.0, True, [flagged], depot, CFG)
    assert d.level == LEVEL_WARNING
    assert d.status == 'tram 2 flagged: position jump beyond what it could travel'


def test_no_tone_while_a_normal_stop_still_stops_short(depot):
    """A driver drawing up behind a queue brakes later than eq. 3's surprised driver could:
    deployed, the tone waits until a planned stop (1.3 m/s2, begun now) would not stop short,
    but no longer than eq. 3 holds on the best estimate."""
    cfg = DecisionConfig(safety_margin_m=1.0, lookahead_s=0.0, normal_braking_mps2=1.3, uncertainty_sigmas=2.0)
    me = Own(100.0, 'depot_1', 500.0, 8.0, 1, True, position_std_m=1.0)     # 28.8 km/h, not braking yet
    d_br = 64.0 / (2 * 1.6)                              # 20 m at the service brake's full notch
    # eq. 3 needs 8 + 20 + 1 = 29 m, widened by 2 sigma 31 m; a normal stop 64 / 2.6 + 1 = 25.6 m
    for rear, paper, deployed in ((32.0, LEVEL_CAUTION, LEVEL_NONE), (30.0, LEVEL_WARNING, LEVEL_CAUTION),
                                  (28.5, LEVEL_WARNING, LEVEL_WARNING), (25.0, LEVEL_WARNING, LEVEL_WARNING)):
        leader = other_at(depot, 500.0 + rear + 15.1)
        assert decide(me, d_br, True, [leader], depot, replace(cfg, normal_braking_mps2=0.0)).level == paper
        d = decide(me, d_br, True, [leader], depot, cfg)
        assert d.level == deployed, rear
        if deployed == LEVEL_CAUTION:
            assert 'a normal stop (1.3 m/s2) still stops short' in d.status
    # picking up speed at 1 m/s2, he has not begun a planned stop: it begins after t_r, from
    # 9 m/s 8.5 m on (39.7 m in all). 36 m ahead eq. 3 holds on the best estimate and fails
    # widened; a normal stop begun now (25.6 m) would stop short, so this was a CAUTION
    speeding = replace(me, accel_mps2=1.0, accel_std_mps2=0.05)
    d = decide(speeding, d_br, True, [other_at(depot, 500.0 + 36.0 + 15.1)], depot, cfg)
    assert d.level == LEVEL_WARNING and -1.0 < d.margin_m < 0.0 and 'a normal stop' not in d.status, d.status
    # head-on: eq. 3 as ever (the other's driver needs my DENM)
    towards = other_at(depot, 540.0, heading_offset=180.0, speed=5.0)
    assert decide(me, d_br, True, [towards], depot, cfg).level == LEVEL_WARNING


def test_a_driver_who_brakes_ends_a_held_warning():
    latch = WarningLatch(hold_s=2.0, release_m=3.0)
    warn = Decision(LEVEL_WARNING, TYPE_REAR_END, True, '', 2, 20.0, speed_mps=8.0, margin_m=-0.5)
    assert latch.apply(0.0, warn).level == LEVEL_WARNING
    # 0.5 s later, still closing without braking: held
    calm = replace(warn, level=LEVEL_NONE, margin_m=1.0)
    assert latch.apply(0.5, calm).level == LEVEL_WARNING
    # the driver brakes and that braking stops short: the warning has done its job
    braking = replace(calm, driver_braking=True, status='braking under way (-1.1 m/s2)')
    assert latch.apply(0.6, braking).level == LEVEL_NONE


def test_ramp_and_recent_acceleration_are_numpy_to_the_bit():
    """The decision's fast paths give numpy's own values: a ramp is np.linspace, the mean
    acceleration and its standard error are np.mean and np.std(ddof=1) / sqrt(n)."""
    from rcas_collision.decision import RecentAcceleration, ramp

    rng = np.random.default_rng(11)
    for stop in np.concatenate([[0.0, 1.0, 1e-9], rng.exponential(10.0, 300)]):
        for n in (11, 21, 40, 50):
            assert np.array_equal(ramp(float(stop), n), np.linspace(0.0, float(stop), n))
    for scale, window_s in ((0.01, 1.0), (0.3, 1.0), (2.0, 3.0)):
        acc = RecentAcceleration(window_s=window_s)
        sizes = set()
        for k in range(300):
            got = acc.add(k * 0.1 + (k // 50) * 0.01, float(rng.normal(-0.5, scale)))
            arr = np.array([x for _, x in acc.samples])
            if len(arr) >= 3:
                sizes.add(len(arr))
                assert got == (float(arr.mean()), float(arr.std(ddof=1) / math.sqrt(len(arr))))
        assert sizes >= {3, 8, 10, 11}     # below and above numpy's eight partial sums
