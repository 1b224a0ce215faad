"""The network estimator on the small map shipped in the repo: switch, parallel track, outliers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rcas_common.track_map import TrackMap, default_map_path
from rcas_estimator.estimator import EstimatorConfig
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
