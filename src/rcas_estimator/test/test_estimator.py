"""Sensor checks, fusion order and validity of the track estimator."""

from __future__ import annotations

import math

import pytest

from rcas_common.track_map import TrackMap, default_map_path
from rcas_estimator.network import make_estimator
from rcas_estimator.estimator import EstimatorConfig, EstimatorError, TrackEstimator


@pytest.fixture(scope='module')
def depot() -> TrackMap:
    return TrackMap.from_geojson_file(default_map_path())


def fix_at(depot, s, lateral=0.0):
    p = depot.point_at('depot_1', s)
    return p.latitude_deg, p.longitude_deg


def test_invalid_until_first_fix_then_tracks(depot):
    est = TrackEstimator(depot, EstimatorConfig())
    est.add_speed(0.0, 5.0)
    est.process(0.0)
    assert est.estimate(0.0) is None
    assert est.add_gnss(0.1, *fix_at(depot, 100.0)) is None
    est.process(0.1)
    e = est.estimate(0.1)
    assert e.valid and e.track_id == 'depot_1'
    assert e.s_m == pytest.approx(100.0, abs=1e-6)
    assert e.speed_mps == pytest.approx(5.0)  # initialised from the latest tachograph speed
    assert e.heading_deg == pytest.approx(72.0, abs=0.01)


def test_antenna_offset_and_direction(depot):
    est = TrackEstimator(depot, EstimatorConfig(antenna_offset_m=2.0, direction=-1))
    est.add_gnss(0.0, *fix_at(depot, 300.0))
    est.process(0.0)
    e = est.estimate(0.0)
    assert e.s_m == pytest.approx(298.0, abs=1e-6)  # the front is 2 m further along -s
    assert e.heading_deg == pytest.approx(252.0, abs=0.01)


@pytest.mark.parametrize('call, reason', [
    (lambda e, d: e.add_gnss(1.0, math.nan, 18.2), 'gnss: NaN position'),
    (lambda e, d: e.add_gnss(1.0, 91.0, 18.2), 'gnss: position out of WGS84 range'),
    (lambda e, d: e.add_gnss(1.0, *fix_at(d, 10.0), has_fix=False), 'gnss: no fix'),
    (lambda e, d: e.add_gnss(1.0, 49.9, 18.2), 'gnss: fix'),  # kilometres off the track
    (lambda e, d: e.add_speed(1.0, -1.0), 'speed: negative speed'),
    (lambda e, d: e.add_speed(1.0, math.nan), 'speed: NaN speed'),
    (lambda e, d: e.add_speed(1.0, 80.0), 'speed: speed out of range'),
    (lambda e, d: e.add_accel(1.0, math.inf), 'accel: NaN acceleration'),
    (lambda e, d: e.add_accel(1.0, 20.0), 'accel: acceleration out of range'),
])
def test_bad_input_is_rejected_and_counted(depot, call, reason):
    est = TrackEstimator(depot, EstimatorConfig())
    assert call(est, depot) is not None
    assert sum(est.rejected.values()) == 1
    assert next(iter(est.rejected)).startswith(reason)
    assert not est._pending


def test_old_and_duplicate_stamps_rejected(depot):
    est = TrackEstimator(depot, EstimatorConfig())
    assert est.add_gnss(1.0, *fix_at(depot, 10.0)) is None
    assert est.add_gnss(1.0, *fix_at(depot, 10.0)) == 'stamp not newer than the previous message'
    assert est.add_gnss(0.5, *fix_at(depot, 10.0)) == 'stamp not newer than the previous message'
    est.process(2.0)
    assert est.add_speed(0.9, 3.0) == 'stamp older than the estimate'
    assert est.rejected['gnss: stamp not newer than the previous message'] == 2
    assert est.rejected['speed: stamp older than the estimate'] == 1


def test_measurements_sharing_a_stamp_make_one_step(depot):
    est = TrackEstimator(depot, EstimatorConfig())
    for k in range(10):
        t = k * 0.1
        est.add_gnss(t, *fix_at(depot, 100.0))
        est.add_accel(t, 0.0)
        if k % 5 == 0:
            est.add_speed(t, 0.0)
    assert est.process(1.0) == 10


def test_dead_reckoning_on_odometry_then_invalid_without_sensors(depot):
    est = TrackEstimator(depot, EstimatorConfig(max_position_std_m=3.0, gnss_timeout_s=2.0))
    est.add_gnss(0.0, *fix_at(depot, 100.0))
    for k in range(1, 300):
        est.add_speed(k * 0.1, 0.0)
    est.process(1.0)
    assert est.estimate(1.0).valid and est.estimate(1.0).status == ''
    est.process(30.0)
    e = est.estimate(30.0)
    # The tachograph alone carries the position: valid, but the status says so.
    assert e.valid and e.status.startswith('dead reckoning: no GNSS fix for 30.0 s')
    assert 1.0 < e.position_std_m < 3.0
    # Then every sensor stops: the covariance grows until the estimate is not valid.
    stds = [est.estimate(30.0 + dt).position_std_m for dt in (1.0, 2.0, 4.0)]
    assert stds == sorted(stds)
    e = est.estimate(34.0)
    assert not e.valid and 'position uncertainty' in e.status


def test_config_errors(depot):
    with pytest.raises(EstimatorError, match='direction'):
        EstimatorConfig(direction=0)
    for rule in ('single_track', 'multi_hypothesis', 'paper'):
        # refused when built, naming the parameter and the map's ids (was: an argmin
        # of an empty sequence at the first fix for the network rules)
        with pytest.raises(EstimatorError, match=r"estimator.track_id 'nope' is not a track of the map "
                                                 r"\(1 tracks: depot_1\)"):
            make_estimator(depot, EstimatorConfig(track_id='nope'), rule)


@pytest.mark.parametrize('rule', ['single_track', 'multi_hypothesis'])
def test_a_standing_tram_is_estimated_standing(depot, rule):
    # It stands at 100 m for 60 s: fixes 10 Hz whose error drifts (2 m over 30 s, as the
    # city's receiver) plus 1 m white, the IMU's noise, the tachograph reading 0 (no wheel
    # pulses) at 2 Hz. Weighed as any reading (var_v), the speed follows the drift (the
    # network estimator less, the drift learned as a slow bias), near or above the 0.1 m/s
    # a collision decision takes for standing; two zeros in a row weighed as a standstill
    # hold it.
    import numpy as np

    phi = math.exp(-0.1 / 30.0)

    def speeds(std):
        rng = np.random.default_rng(3)
        est = make_estimator(depot, EstimatorConfig(standstill_speed_std_mps=std), rule)
        out, drift = [], 0.0
        for k in range(600):
            t = 0.1 * k
            drift = phi * drift + math.sqrt(1.0 - phi * phi) * 2.0 * rng.normal()
            p = depot.point_at('depot_1', 100.0 + drift + rng.normal(0.0, 1.0))
            est.add_gnss(t, p.latitude_deg, p.longitude_deg)
            est.add_accel(t, rng.normal(0.0, 0.1))
            if k % 5 == 0:
                est.add_speed(t, 0.0)
            est.process(t)
            if t >= 10.0:
                out.append(abs(est.estimate(t).speed_mps))
        return np.quantile(out, 0.95)

    assert speeds(0.0) > 0.07         # measured 0.13 / 0.08 (single track / network)
    assert speeds(0.05) < 0.04        # 0.03
    assert speeds(0.0) > 2.0 * speeds(0.05)


def test_one_tachograph_zero_alone_is_not_a_standstill(depot):
    est = TrackEstimator(depot, EstimatorConfig(standstill_speed_std_mps=0.05))
    var_v = est.config.filter.var_v
    # a slow tram between wheel pulses reads 0 now and then: only a second zero in a row counts
    assert [est._tacho_var(v) for v in (0.3, 0.0, 0.4, 0.0, 0.0, 0.0, 0.2)] == \
        [var_v, var_v, var_v, var_v, 0.05 ** 2, 0.05 ** 2, var_v]
    with pytest.raises(EstimatorError, match='standstill_speed_std_mps'):
        EstimatorConfig(standstill_speed_std_mps=-0.1)


@pytest.mark.parametrize('rule', ['single_track', 'multi_hypothesis'])
def test_a_braking_tram_stops_it_does_not_reverse(depot, rule):
    # From 11 m/s at 2.4 m/s2 to a stand at 75.2 m, as a warned driver brakes: the IMU
    # reads the true deceleration until the stop, the tachograph 2 Hz. The model carried the
    # braking on through zero until the tachograph's zeros came: -0.7 m/s in a closed loop,
    # which the braking node refused.
    import numpy as np

    rng = np.random.default_rng(4)
    est = make_estimator(depot, EstimatorConfig(standstill_speed_std_mps=0.05), rule)
    t_stop = 11.0 / 2.4
    after = []
    for k in range(100):
        t = 0.1 * k
        tc = min(t, t_stop)
        s, v = 50.0 + 11.0 * tc - 1.2 * tc * tc, max(11.0 - 2.4 * t, 0.0)
        p = depot.point_at('depot_1', s + rng.normal(0.0, 1.0))
        est.add_gnss(t, p.latitude_deg, p.longitude_deg)
        est.add_accel(t, (-2.4 if t < t_stop else 0.0) + rng.normal(0.0, 0.1))
        if k % 5 == 0:
            est.add_speed(t, v and max(v + rng.normal(0.0, 0.2), 0.0))
        est.process(t)
        if t > t_stop - 0.5:
            after.append(est.estimate(t).speed_mps)
    assert min(after) > -0.2     # measured -0.03 (the network estimator without the stand: -0.75)
    assert est.counters['braked to a stand (speed held at 0)'] >= 1
