"""The network estimator on the small map shipped in the repo: switch, parallel track, outliers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rcas_common.track_map import TrackMap, default_map_path
from rcas_estimator.estimator import EstimatorConfig
from rcas_estimator import kalman
from rcas_estimator.network import NetworkEstimator, make_estimator

SPEED = 10.0


@pytest.fixture(scope='module')
def net() -> TrackMap:
    return TrackMap.from_geojson_file(default_map_path('test_network.geojson'))


def drive(net, branch, rule='multi_hypothesis', seed=0, jump=None, slip=None, outage=None, seconds=50.0):
    """Drive 'approach' from s = 60 m into `branch` at 10 m/s; returns (estimator, log)."""
    rng = np.random.default_rng(seed)
    est = make_estimator(net, EstimatorConfig(antenna_offset_m=0.0), rule)
    log = []
    for k in range(int(seconds * 10)):
        t = k * 0.1
        d = 60.0 + SPEED * t
        tid, s = ('approach', d) if d < 300.0 else (branch, d - 300.0)
        x, y, _ = net.xy_at(tid, s)
        x, y = x + rng.normal(0, 5.0), y + rng.normal(0, 5.0)
        if jump and jump[0] <= t < jump[0] + 1.0:
            x += jump[1]
        if not (outage and outage[0] <= t < outage[1]):
            est.add_gnss(t, *net.to_latlon(x, y))
        est.add_accel(t, rng.normal(0.0, 0.3))
        if k % 5 == 0:
            extra = 3.0 if slip and slip[0] <= t < slip[0] + 2.0 else 0.0
            est.add_speed(t, SPEED + extra + rng.normal(0.0, 0.5))
        est.process(t)
        e = est.estimate(t)
        tx, ty, _ = net.xy_at(tid, s)
        ex, ey, _ = net.xy_at(e.track_id, e.s_m)
        log.append((t, d, tid, e, math.hypot(ex - tx, ey - ty)))
    return est, log


def clearance(net, separation=3.5):
    """Distance after the toe where the two legs are `separation` apart."""
    for step in range(1, 200):
        x, y, _ = net.xy_at('diverging', float(step))
        if net.project_on('straight', x, y).distance_m >= separation:
            return float(step)
    raise AssertionError('the legs never separate')


@pytest.mark.parametrize('branch', ['diverging', 'straight'])
def test_multi_hypothesis_resolves_every_passage_within_30_m_of_clearance(net, branch):
    clear = clearance(net)
    assert 40.0 < clear < 50.0  # R = 300 m: 3.5 m apart after ~46 m
    for seed in range(15):
        _, log = drive(net, branch, seed=seed, seconds=40.0)
        after = [(d, e) for _, d, tid, e, _ in log if d >= 300.0 + clear + 30.0]
        assert after and all(e.track_id == branch for _, e in after), (branch, seed)
        assert after[-1][1].branch_probability > 0.99


def test_branch_hypotheses_and_probability_are_published(net):
    _, log = drive(net, 'diverging', seed=3, seconds=40.0)
    near_toe = [e for _, d, _, e, _ in log if 300.0 <= d < 310.0]
    assert max(e.hypotheses for e in near_toe) >= 2
    assert min(e.branch_probability for e in near_toe) < 0.9  # unresolved: says so
    assert 'hypotheses' in near_toe[0].status
    # ... and where the others are: unresolved past the toe, the other leg at the same distance
    past = [(d, e) for _, d, _, e, _ in log if 300.0 < d < 350.0 and e.branch_probability < 0.9]
    assert past
    for d, e in past:
        assert e.alternatives and e.branch_probability + sum(a.probability for a in e.alternatives) \
            == pytest.approx(1.0, abs=1e-6)
        other = {'straight': 'diverging', 'diverging': 'straight'}[e.track_id]
        alt = next(a for a in e.alternatives if a.track_id == other)
        assert alt.direction == 1 and abs(alt.s_m - e.s_m) < 3.0 and alt.probability > 0.1


def test_parallel_track_never_wins_and_error_is_small(net):
    for seed in range(5):
        _, log = drive(net, 'straight', seed=seed, seconds=30.0)
        # (a first fix 15 m off can start it on the parallel track: a newborn hypothesis
        # on the right one takes over within seconds)
        assert all(e.track_id != 'parallel' for t, _, _, e, _ in log if t > 6.0)
        errs = [err for t, _, _, _, err in log if t > 6.0]
        assert math.sqrt(np.mean(np.square(errs))) < 2.0


def test_multipath_jump_rejected(net):
    est, log = drive(net, 'straight', seed=1, jump=(12.0, 40.0), seconds=30.0)
    assert est.rejected['gnss: innovation beyond the chi-square gate'] >= 8
    assert max(err for t, _, _, _, err in log if 11.0 < t < 16.0) < 3.0


def test_wheel_slip_rejected_speed_kept(net):
    est, log = drive(net, 'straight', seed=2, slip=(12.0, None), seconds=30.0)
    assert est.rejected['speed: innovation beyond the chi-square gate'] >= 3
    assert max(abs(e.speed_mps - SPEED) for t, _, _, e, _ in log if 11.0 < t < 16.0) < 0.5


def test_outage_dead_reckoning_covariance_grows_then_shrinks(net):
    est, log = drive(net, 'straight', seed=4, outage=(10.0, 20.0), seconds=30.0)
    std = {round(t, 1): e.position_std_m for t, _, _, e, _ in log}
    assert std[19.9] > 1.5 * std[9.9]   # growing without GNSS (the tachograph still carries it)
    assert std[29.9] < 0.7 * std[19.9]  # back once fixes return
    status = next(e.status for t, _, _, e, _ in log if abs(t - 15.0) < 1e-6)
    assert 'dead reckoning' in status
    assert max(err for t, _, _, _, err in log if 10.0 <= t < 20.0) < 5.0


def test_invalid_when_uncertain(net):
    est = NetworkEstimator(net, EstimatorConfig(max_position_std_m=6.0))
    x, y, _ = net.xy_at('approach', 100.0)
    est.add_gnss(0.0, *net.to_latlon(x, y))
    est.add_speed(0.0, 0.0)   # the tachograph tells the speed the one fix cannot
    est.process(0.0)
    assert est.estimate(0.0).valid
    e = est.estimate(8.0)  # eight seconds with no measurement at all
    assert not e.valid and 'position uncertainty' in e.status


def test_paper_rule_resets_onto_the_other_branch(net):
    # the paper picks a branch at the toe; a wrong pick is corrected by a reset, late
    late, resets = [], 0
    for seed in range(10):
        est, log = drive(net, 'diverging', rule='paper', seed=seed, seconds=40.0)
        resets += est.counters['branch resets (paper rule)']
        wrong = [d for _, d, _, e, _ in log if d > 300.0 and e.track_id != 'diverging']
        late.append(max(wrong) - 300.0 if wrong else 0.0)
    assert resets >= 1
    assert all(x < 200.0 for x in late)


# -- field-grade robustness (issue 10) ------------------------------------------------

def standing_then_fixes(depot, imu_bias, outage_s, seconds, tacho=False, s_true=500.0):
    """A tram standing at s_true on the depot track, GNSS sigma 2 m, and a GNSS outage
    from 10 s during which the IMU reads imu_bias too much (gravity left in, say)."""
    rng = np.random.default_rng(5)
    est = NetworkEstimator(depot, EstimatorConfig())
    x, y, _ = depot.xy_at('depot_1', s_true)
    log = []
    for k in range(int(seconds * 10)):
        t = k * 0.1
        if not 10.0 <= t < 10.0 + outage_s:
            est.add_gnss(t, *depot.to_latlon(x + rng.normal(0, 2.0), y + rng.normal(0, 2.0)),
                         covariance=(4.0, 0.0, 4.0))
        in_outage = 10.0 <= t < 10.0 + outage_s
        est.add_accel(t, (imu_bias if in_outage else 0.0) + rng.normal(0, 0.1))
        if tacho and k % 5 == 0:
            est.add_speed(t, 0.0)
        est.process(t)
        log.append((t, est.estimate(t)))
    return est, log


@pytest.fixture(scope='module')
def depot() -> TrackMap:
    return TrackMap.from_geojson_file(default_map_path())


def test_run_away_estimate_is_bounded_and_reacquired_from_gnss(depot):
    # An IMU reading 0.4 m/s^2 too much and no tachograph: 50 s of dead reckoning
    # ran the filter off the end of the 1 km track. The state stays physical, and
    # consistent fixes start it again within 5 s of their return (issue 10.1, 10.4).
    est, log = standing_then_fixes(depot, imu_bias=0.4, outage_s=50.0, seconds=80.0)
    assert max(abs(e.speed_mps) for _, e in log if e) <= 32.0 + 1e-9
    assert max(abs(e.acceleration_mps2) for _, e in log if e) <= 4.0 + 1e-9
    assert all(-1e-6 <= e.s_m <= depot.tracks['depot_1'].length_m + 1e-6 for _, e in log if e)
    before = [e for t, e in log if 55.0 < t < 60.0]
    assert abs(before[-1].s_m - 500.0) > 300.0   # the run-away (the outage ends at 60 s)
    back = next(t for t, e in log if t >= 60.0 and e and e.valid and abs(e.s_m - 500.0) < 5.0)
    assert back - 60.0 < 5.0
    assert est.counters['relocalisations'] >= 1
    # GNSS only after the restart (sigma_v 15 m/s at first): settles within seconds
    assert all(abs(e.s_m - 500.0) < 6.0 and abs(e.speed_mps) < 1.5 for t, e in log if t > back + 2.0)
    assert all(abs(e.speed_mps) < 0.5 for t, e in log if t > back + 8.0)


def test_dead_reckoning_ends_then_starts_again_from_gnss(depot):
    est, log = standing_then_fixes(depot, imu_bias=0.0, outage_s=150.0, seconds=170.0, tacho=True)
    gone = [t for t, e in log if e is None]
    assert gone and abs(gone[0] - (10.0 + 120.0)) < 0.15   # max_dead_reckoning_s after the last fix
    assert 'dead reckoning ended' in est.lost_reason or est.counters['dead reckoning ended'] == 1
    assert log[-1][1] is not None and log[-1][1].valid and abs(log[-1][1].s_m - 500.0) < 5.0


def test_start_while_moving_without_tachograph(net):
    # GNSS only, already at 25 m/s: valid and at the right speed within seconds (issue 10.3)
    rng = np.random.default_rng(1)
    est = NetworkEstimator(net, EstimatorConfig())
    out = []
    for k in range(80):
        t = k * 0.1
        x, y, _ = net.xy_at('straight', 10.0 + 25.0 * t)
        est.add_gnss(t, *net.to_latlon(x + rng.normal(0, 1.5), y + rng.normal(0, 1.5)),
                     covariance=(2.25, 0.0, 2.25))
        est.process(t)
        out.append((t, est.estimate(t)))
    late = [e for t, e in out if t >= 3.0]
    assert all(e.valid and e.direction == 1 for e in late)
    assert max(abs(e.speed_mps - 25.0) for e in late) < 1.5
    assert est.rejected['gnss: innovation beyond the chi-square gate'] <= 3
    # the first fixes place the tram but do not yet tell its speed: no estimate
    # guessed +-15 m/s is published as valid (a decision on it warns from garbage)
    early = [e for t, e in out if e is not None and t < 0.5]
    assert early and not any(e.valid for e in early)
    assert all('speed not yet known' in e.status for e in early)
    first_valid = next(t for t, e in out if e is not None and e.valid)
    assert 0.5 <= first_valid < 3.0
    assert all(math.sqrt(e.covariance[4]) <= 3.0 for t, e in out if e is not None and e.valid)


def test_relocalisation_takes_its_direction_from_the_motion(net):
    # A filter that ran backwards (a bogus speed during an outage) is started again
    # driving the way the fixes move, never with its diverged signed speed (issue 10.2).
    est, _ = drive(net, 'straight', seed=3, seconds=20.0)
    top = max(est.hyps, key=lambda h: h.log_w)
    est.hyps = [top]   # the only hypothesis left, and it diverges
    top.state = kalman.FilterState(top.state.t, np.array([top.state.s - 150.0, -30.0, 0.0, 0.0]), top.state.P)
    rng = np.random.default_rng(9)
    for k in range(200, 300):
        t = k * 0.1
        d = 60.0 + SPEED * t
        x, y, _ = net.xy_at('approach', d) if d < 300.0 else net.xy_at('straight', d - 300.0)
        est.add_gnss(t, *net.to_latlon(x + rng.normal(0, 2.0), y + rng.normal(0, 2.0)))
        est.add_speed(t, SPEED)
        est.process(t)
    e = est.estimate(29.9)
    assert est.counters['relocalisations'] >= 1
    assert e.direction == 1 and abs(e.speed_mps - SPEED) < 1.0 and e.track_id == 'straight'


def test_receiver_covariance_weighs_the_fix(depot):
    # the same fix claimed at 2 cm (RTK) pulls s to it; claimed at 10 m it barely moves s
    pulls = []
    for cov in ((4e-4, 0.0, 4e-4), (100.0, 0.0, 100.0)):
        est = NetworkEstimator(depot, EstimatorConfig(track_id='depot_1'))
        x, y, _ = depot.xy_at('depot_1', 100.0)
        est.add_gnss(0.0, *depot.to_latlon(x, y), covariance=(25.0, 0.0, 25.0))
        est.add_speed(0.0, 0.0)
        est.process(0.0)
        x, y, _ = depot.xy_at('depot_1', 104.0)
        est.add_gnss(0.1, *depot.to_latlon(x, y), covariance=cov)
        est.process(0.1)
        pulls.append(est.estimate(0.1).s_m - 100.0)
    assert pulls[0] > 3.9 and pulls[1] < 1.2
    est = NetworkEstimator(depot, EstimatorConfig())
    assert est.add_gnss(0.0, 49.8, 18.2, covariance=(math.nan, 0.0, 1.0)) == \
        'covariance not finite or not positive semi-definite'


def downgrade_run(compensated_by_driver: bool, seed: int = 0, seconds: float = 60.0):
    """A tram on a 4 % down-grade: accelerates at 0.8 m/s^2 to 12 m/s, cruises, brakes
    at 1 m/s^2; its accelerometer senses gravity (REP 145), -0.39 m/s^2 here."""
    track = TrackMap.from_geojson_file(default_map_path('depot_downgrade_4pct.geojson'))
    rng = np.random.default_rng(seed)
    est = NetworkEstimator(track, EstimatorConfig(track_id='depot_1', imu_gravity_compensated=compensated_by_driver))
    g_along = -9.80665 * 0.04 / math.sqrt(1 + 0.04 ** 2)
    s, v, errs = 50.0, 0.0, []
    for k in range(int(seconds * 10)):
        t = k * 0.1
        a = 0.8 if v < 12.0 and t < 40.0 else (0.0 if t < 40.0 else (-1.0 if v > 0.0 else 0.0))
        x, y, _ = track.xy_at('depot_1', s)
        est.add_gnss(t, *track.to_latlon(x + rng.normal(0, 5.0), y + rng.normal(0, 5.0)))
        est.add_accel(t, a + g_along + rng.normal(0, 0.3))
        if k % 5 == 0:
            est.add_speed(t, max(v + rng.normal(0, 0.5), 0.0))
        est.process(t)
        errs.append(est.estimate(t).speed_mps - v)
        s += v * 0.1 + 0.5 * a * 0.01
        v = max(v + a * 0.1, 0.0)
    return est, np.array(errs)


def test_gravity_is_removed_with_the_map_grade():
    # issue 10.7: the 0.39 m/s^2 of gravity taken as braking ran the speed 2 m/s low and the
    # gate then locked the (right) tachograph out
    est, errs = downgrade_run(compensated_by_driver=False)
    assert est.gravity_from == 'map grade'
    assert np.sqrt(np.mean(errs[50:] ** 2)) < 0.3 and np.max(np.abs(errs[50:])) < 0.8
    assert est.rejected['speed: innovation beyond the chi-square gate'] <= 3


def test_no_sensor_stays_locked_out_by_the_gate():
    # gravity left in (a driver said it compensates, and does not): the tachograph, right and
    # self-consistent, is rejected for a while, then the filter's speed variance is re-examined
    # (the IMU, biased by 0.39 m/s^2 at 10 Hz, keeps pulling: without the re-examination
    # 85 of 120 readings were rejected, as 216 of 241 in the field)
    est, errs = downgrade_run(compensated_by_driver=True)
    assert est.counters['gate re-examined: speed'] >= 1
    accepted = est.accepted['speed'] - est.rejected['speed: innovation beyond the chi-square gate']
    assert accepted > 0.6 * est.accepted['speed']


@pytest.mark.parametrize('rule', ['multi_hypothesis', 'single_track'])
def test_refused_fixes_are_said_not_hidden_as_no_fix_yet(depot, rule):
    """Issue 11.7: 74-130 fixes received, all refused as off the map, said "no GNSS fix yet"."""
    est = make_estimator(depot, EstimatorConfig(track_id='depot_1'), rule)
    assert est.no_estimate_reason == 'no GNSS fix yet'
    x, y, _ = depot.xy_at('depot_1', 500.0)
    for k in range(80):                                    # 300 m beside the track
        est.add_gnss(0.1 * k, *depot.to_latlon(x, y + 300.0))
        est.process(0.1 * k)
    assert est.estimate(8.0) is None
    reason = est.no_estimate_reason
    assert reason.startswith('no estimate: 80 GNSS fixes received, all refused (fix ')
    assert 'off' in reason and 'nearest track' in reason
    nearest = float(reason.split('nearest track ')[1].split(' m')[0])
    assert 250.0 < nearest < 310.0


def drive_parallel(net, track, direction, seed, running_side, std_m, tau_s, white_m, seconds):
    """Drive ``track`` of the double-track pair at 8 m/s with a receiver whose error is
    Gauss-Markov (``std_m`` per axis over ``tau_s``) plus white; per tick: on the track?"""
    rng = np.random.default_rng(seed)
    est = NetworkEstimator(net, EstimatorConfig(track_id=track, direction=direction, running_side=running_side))
    length = net.tracks[track].length_m
    bias, phi = rng.normal(0.0, std_m, 2), math.exp(-0.1 / tau_s)
    var = std_m ** 2 + white_m ** 2
    on = []
    for k in range(int(seconds * 10)):
        t = k * 0.1
        s = 20.0 + 8.0 * t if direction > 0 else length - 20.0 - 8.0 * t
        x, y, _ = net.xy_at(track, s)
        bias = phi * bias + math.sqrt(1.0 - phi * phi) * rng.normal(0.0, std_m, 2)
        e = bias + rng.normal(0.0, white_m, 2)
        est.add_gnss(t, *net.to_latlon(x + e[0], y + e[1]), covariance=(var, 0.0, var))
        if k % 5 == 0:
            est.add_speed(t, 8.0 + rng.normal(0.0, 0.2))
        est.add_accel(t, rng.normal(0.0, 0.1))
        est.process(t)
        got = est.estimate(t)
        on.append(got is not None and got.track_id == track)
    return on


def test_running_side_keeps_a_leaning_receiver_on_its_track(net):
    # 'parallel' and 'approach' are a double-track pair 4 m apart; right-hand running drives
    # 'parallel' towards +s. A receiver of 3 m over 30 s that leans towards 'approach' for a
    # while puts the estimate there; knowing the running side, hardly ever. (The city's 2 m
    # receiver no longer does, its correlation learned: off 0.002 of the time without a side.)
    assert net.running_directions('right')['parallel'] == 1
    off = {}
    for side in ('', 'right'):
        runs = [drive_parallel(net, 'parallel', 1, seed, side, 3.0, 30.0, 0.5, 50.0) for seed in range(20)]
        off[side] = float(np.mean([1.0 - np.mean(r[50:]) for r in runs]))
        ended_off = sum(1 for r in runs if not all(r[-50:]))
        if side:
            assert ended_off == 0           # every run back on its own track for the last 5 s
        else:
            assert ended_off >= 2           # measured 3 of 20
    assert off[''] > 0.08 and off['right'] < 0.02     # measured: 0.11 and 0.00
    city = [drive_parallel(net, 'parallel', 1, seed, '', 2.0, 30.0, 0.5, 50.0) for seed in range(20)]
    assert float(np.mean([1.0 - np.mean(r[50:]) for r in city])) < 0.02


def test_running_side_yields_to_fixes_that_can_tell(net):
    # against the running direction (wrong-line working), with fixes good enough to tell
    # 4 m apart tracks: the fixes decide, the prior does not move it to the parallel track
    for seed in range(5):
        on = drive_parallel(net, 'approach', 1, seed, 'right', 0.5, 30.0, 0.5, 25.0)
        assert all(on[30:]), seed


def test_running_side_is_checked():
    with pytest.raises(Exception, match='running_side'):
        EstimatorConfig(running_side='middle')


def drive_turning(net, branch, seed, gyro='good', lean_m=0.0, white_m=5.0):
    """Drive 'approach' into ``branch`` at 10 m/s with fixes ``white_m`` white, leaning
    ``lean_m`` towards the other leg, and an IMU yaw rate: 'good' (the body's true turn, a
    0.3 deg/s bias, 0.1 deg/s noise), 'zero' (a driver reporting zeros), 'flipped' (mounted
    upside down) or 'none'; returns how far past the toe the estimate stays p >= 0.9 on
    ``branch`` from, and the estimator."""
    other = 'straight' if branch == 'diverging' else 'diverging'
    rng = np.random.default_rng(seed)
    est = make_estimator(net, EstimatorConfig(antenna_offset_m=0.0), 'multi_hypothesis')

    def xy(track, d):
        x, y, _ = net.xy_at(*(('approach', d) if d < 300.0 else (track, d - 300.0)))
        return x, y

    def heading(d):   # the body's: the chord between its bogies, 10 m apart
        (x0, y0), (x1, y1) = xy(branch, d - 5.0), xy(branch, d + 5.0)
        return math.atan2(y1 - y0, x1 - x0)

    last, bad = heading(60.0), 0.0
    for k in range(350):
        t = k * 0.1
        d = 60.0 + SPEED * t
        x, y = xy(branch, d)
        ox, oy = xy(other, d)
        gap = math.hypot(ox - x, oy - y)
        if lean_m and gap > 1e-3:
            x, y = x + (ox - x) / gap * lean_m, y + (oy - y) / gap * lean_m
        var = white_m ** 2 + lean_m ** 2
        est.add_gnss(t, *net.to_latlon(x + rng.normal(0, white_m), y + rng.normal(0, white_m)),
                     covariance=(var, 0.0, var))
        est.add_accel(t, rng.normal(0.0, 0.3))
        h = heading(d)
        rate = ((h - last + math.pi) % (2.0 * math.pi) - math.pi) / 0.1
        last = h
        rate = {'good': rate + math.radians(0.3 + rng.normal(0.0, 0.1)), 'zero': 0.0, 'flipped': -rate}.get(gyro)
        if rate is not None:
            est.add_yaw_rate(t, rate, math.radians(0.1) ** 2)
        if k % 5 == 0:
            est.add_speed(t, SPEED + rng.normal(0.0, 0.5))
        est.process(t)
        e = est.estimate(t)
        if d > 300.0 and (e.track_id != branch or e.branch_probability < 0.9):
            bad = d - 300.0
    return bad, est


@pytest.mark.parametrize('branch', ['diverging', 'straight'])
def test_the_gyro_tells_the_legs_apart_where_leaning_fixes_cannot(net, branch):
    # issue 10.6: fixes that lean 3 m towards the other leg (a receiver's slow error) hold
    # the estimate between the legs; the yaw rate shows which way the body turned. Measured
    # (10 seeds), p >= 0.9 on the right leg from: straight 42-56 m past the toe without,
    # 33-42 m with (mean 49 -> 36); diverging 48-55 m, 32-43 m (51 -> 37).
    without = [drive_turning(net, branch, seed, 'none', lean_m=3.0, white_m=1.0)[0] for seed in range(10)]
    with_gyro = [drive_turning(net, branch, seed, 'good', lean_m=3.0, white_m=1.0) for seed in range(10)]
    assert all(b < w for (b, _), w in zip(with_gyro, without, strict=True))   # every seed sooner
    assert np.mean(without) - np.mean([b for b, _ in with_gyro]) > 8.0
    assert all(e.counters['gyro heading points judged'] > 25 for _, e in with_gyro)


def test_a_gyro_that_lies_delays_the_branch_but_does_not_decide_it(net):
    # A driver that reports zeros as rates, or an IMU mounted upside down: on the
    # diverging leg (turning 1.9 deg/s) the estimate still ends on it, later than without
    # (measured 10 seeds: 34-63 m without, 54-75 m zeros, 60-73 m flipped).
    for gyro in ('zero', 'flipped'):
        resolved = [drive_turning(net, 'diverging', seed, gyro)[0] for seed in range(10)]
        assert max(resolved) < 100.0, gyro


def test_a_gyro_that_fits_no_path_is_not_believed():
    # rates of +-20 deg/s swinging over 19 s on a straight track (another axis wired as z,
    # say): no path turns so, the gyro is not believed and the fixes keep the estimate
    net = TrackMap.from_geojson_file(default_map_path('test_network.geojson'))
    est = make_estimator(net, EstimatorConfig(antenna_offset_m=0.0), 'multi_hypothesis')
    for k in range(230):     # 'approach' ends at 300 m, the toe
        t = k * 0.1
        x, y, _ = net.xy_at('approach', 60.0 + SPEED * t)
        est.add_gnss(t, *net.to_latlon(x, y), covariance=(1.0, 0.0, 1.0))
        est.add_yaw_rate(t, math.radians(20.0) * math.sin(t / 3.0), math.radians(0.1) ** 2)
        if k % 5 == 0:
            est.add_speed(t, SPEED)
        est.process(t)
    assert est.counters['gyro not believed (fits no path)'] >= 1
    e = est.estimate(t)
    assert e.valid and e.track_id == 'approach'


def test_bad_yaw_rates_are_counted_not_used(net):
    est = make_estimator(net, EstimatorConfig(antenna_offset_m=0.0), 'multi_hypothesis')
    assert est.add_yaw_rate(1.0, math.nan) == 'NaN yaw rate'
    assert est.add_yaw_rate(1.0, 3.0) == 'yaw rate out of range'
    assert est.add_yaw_rate(1.0, 0.1) is None
    assert est.add_yaw_rate(0.5, 0.1) == 'stamp not newer than the previous message'
    assert est.rejected['yaw_rate: NaN yaw rate'] == 1 and est.accepted['yaw_rate'] == 1


def test_relocalised_onto_a_double_track_street_it_keeps_its_running_side(net):
    # City seed 25: relocalised beside a parallel track, its receiver restarted as white and
    # no running-side prior, a tram took the parallel track the wrong way on 0.7 s of fixes
    # leaning towards it. Relocalisation keeps the receiver's slow share learned so far, and a
    # candidate against the running way starts as a birth so does: 100 times less likely.
    rng = np.random.default_rng(4)
    est = NetworkEstimator(net, EstimatorConfig(track_id='parallel', direction=1, running_side='right'))
    bias, phi = rng.normal(0.0, 2.0, 2), math.exp(-0.1 / 30.0)
    # 'straight' (run -s) lies 4 m to the left of 'parallel' driven +s (the way it is run) there
    (x0, y0, _), (x1, y1, _) = net.xy_at('parallel', 100.0), net.xy_at('parallel', 101.0)
    left = np.array([-(y1 - y0), x1 - x0]) / math.hypot(x1 - x0, y1 - y0)
    share_before, at_reloc, on = None, None, []
    for k in range(850):
        t = k * 0.1
        if k == 600:
            share_before = est._receiver.share
            top = max(est.hyps, key=lambda h: h.log_w)
            est.hyps = [top]   # diverged: 150 m behind and reversing
            top.state = kalman.FilterState(top.state.t, np.array([top.state.s - 150.0, -30.0, 0.0, 0.0]), top.state.P)
        x, y, _ = net.xy_at('parallel', 20.0 + 6.0 * t)
        bias = phi * bias + math.sqrt(1.0 - phi * phi) * rng.normal(0.0, 2.0, 2)
        e = bias + rng.normal(0.0, 0.5, 2) + (2.5 * left if k >= 600 else 0.0)   # leaning 2.5 m to 'straight'
        est.add_gnss(t, *net.to_latlon(x + e[0], y + e[1]), covariance=(4.25, 0.0, 4.25))
        if k % 5 == 0:
            est.add_speed(t, 6.0 + rng.normal(0.0, 0.2))
        est.add_accel(t, rng.normal(0.0, 0.1))
        est.process(t)
        if at_reloc is None and est.counters['relocalisations']:
            at_reloc = est._receiver.share, {(h.legs[0].track_id, h.legs[0].direction): h.log_w for h in est.hyps}
        got = est.estimate(t)
        if k > 600:
            on.append(got is not None and got.valid and got.track_id == 'parallel')
    assert est.counters['relocalisations'] == 1
    share, weights = at_reloc
    assert share_before > 0.5 and share == share_before        # not restarted as white
    assert weights[('parallel', 1)] - weights[('straight', 1)] == pytest.approx(math.log(100.0))
    assert sum(on) >= 0.95 * len(on), f'on its own track {sum(on)} of {len(on)} ticks after relocalising'
