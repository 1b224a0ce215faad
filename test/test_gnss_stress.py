"""The estimator under what real receivers and IMUs do (issue 10), on the real Ostrava network:
a shortened form of bench/gnss_stress.py with its goals as assertions. Skipped where the OSM
data is absent."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from rcas_bringup.network_eval import Score, score_run
from rcas_bringup.network_scenario import NetworkRunSpec, ostrava_route, route_heights, simulate_network_run
from rcas_common.paths import ostrava_map_path
from rcas_common.track_map import TrackMap
from rcas_estimator.network import NetworkConfig

OSTRAVA = ostrava_map_path()
pytestmark = pytest.mark.skipif(not OSTRAVA.exists(), reason=f'the Ostrava OSM map is not at {OSTRAVA}')
CLEAN = dict(multipath_m=(), slip_mps=0.0)


@pytest.fixture(scope='module')
def ostrava():
    return ostrava_route()


def runs(ostrava, n: int, network: NetworkConfig | None = None, track_map: TrackMap | None = None,
         **fields) -> list[Score]:
    flat, full = ostrava
    rng = np.random.default_rng(2026)
    out = []
    for k in range(n):
        spec = replace(NetworkRunSpec(seed=1000 + k, length_m=3000.0), **fields)
        spec = replace(spec, d_from=float(rng.uniform(0, full.length_m - spec.length_m)))
        m = track_map or flat
        out.append(score_run(m, simulate_network_run(m, full, spec), 'multi_hypothesis', network=network))
    return out


def test_rtk_fixes_decide_every_branch_at_once(ostrava):
    scores = runs(ostrava, 6, NetworkConfig(map_std_m=0.02), gnss_model='rtk', gnss_std_m=0.02,
                  report_covariance=True, **CLEAN)
    assert sum(s.passages for s in scores) >= 6
    assert sum(s.wrong_branch for s in scores) == 0 and sum(s.believed_wrong for s in scores) == 0
    assert np.mean([s.unresolved_on_right for s in scores]) <= 0.01
    # and when it says it is sure (p >= 0.99), it is on the true path: every such sample
    assert sum(s.sure_samples for s in scores) > 1000 and sum(s.sure_off_path for s in scores) == 0


def test_correlated_fixes_do_not_make_a_wrong_leg_believed(ostrava):
    fields = dict(CLEAN, gnss_model='correlated', gnss_std_m=3.0, gnss_tau_s=30.0, report_covariance=True)
    model = runs(ostrava, 6, **fields)
    independent = runs(ostrava, 6, NetworkConfig(learn_correlation=False, along_track_bias=False), **fields)
    assert sum(s.believed_wrong for s in model) == 0
    assert sum(s.wrong_branch for s in model) < sum(s.wrong_branch for s in independent)
    assert np.mean([s.rms_m for s in model]) < np.mean([s.rms_m for s in independent])


def test_gnss_only_start_at_speed(ostrava):
    scores = runs(ostrava, 4, tacho=False, imu=False, outage_s=0.0, start_speed_mps=25.0, cruise_mps=20.0, **CLEAN)
    assert all(s.start_valid_s <= 3.0 for s in scores), [s.start_valid_s for s in scores]
    assert sum(s.believed_wrong for s in scores) == 0


def test_tunnel_drift_is_bounded_and_the_estimate_comes_back(ostrava):
    scores = runs(ostrava, 6, outage_s=120.0, outage_drift_mps2=0.01, length_m=(2 * 120.0 + 300.0) * 11.0, **CLEAN)
    reacquire = [s.reacquire_s for s in scores]
    assert all(math.isfinite(r) for r in reacquire) and np.median(reacquire) <= 5.0, reacquire
    # the drift reaches 72 m; the estimate follows at most part of it
    assert max(s.outage_max_err_m for s in scores) < 72.0


def test_a_parallel_track_born_after_a_drift_does_not_win_on_a_fresh_position(ostrava):
    # Run 0 of the 60 s drift: the drift leaves the right hypothesis 7-11 m ahead along its
    # track. A parallel-track hypothesis born then with a wide position took the returning
    # fixes from it and was believed for 50 s; born as sure as its parent, it is not.
    scores = runs(ostrava, 1, outage_s=60.0, outage_drift_mps2=0.01, length_m=(2 * 60.0 + 300.0) * 11.0, **CLEAN)
    assert scores[0].reacquire_s <= 5.0, scores[0].reacquire_s
    assert scores[0].believed_wrong == 0


def test_long_outage_ends_dead_reckoning_then_reacquires(ostrava):
    scores = runs(ostrava, 3, outage_s=240.0, length_m=(2 * 240.0 + 300.0) * 11.0, **CLEAN)
    assert all(s.reacquire_s <= 5.0 for s in scores), [s.reacquire_s for s in scores]
    assert all(s.max_speed_err_mps < 2.0 for s in scores)


def test_down_grades_with_gravity_in_the_accelerometer(ostrava):
    graded = route_heights(*ostrava, 0.04)
    scores = runs(ostrava, 4, track_map=graded, grade=0.04, **CLEAN)
    rms = [s.downgrade_speed_rms_mps for s in scores]
    assert np.mean(rms) <= 0.3 and max(rms) < 0.45, rms   # (one run: 0.39, its flat twin has the same 0.66 m/s peak)


def test_the_scenario_gyro_sees_a_track_that_is_not_the_map(ostrava):
    # NetworkRunSpec.gyro: the body's heading on a true track 0.5 m off the polyline
    # (Gauss-Markov over 20 m). Over each 10 m driven, the gyro's heading change against the
    # map's body heading (its chord, +-5 m) is off by 3.6 deg RMS (measured: 3.62 here, 3.5-3.8
    # over 6 runs); on the map itself only by the gyro's noise (0.04 deg, no bias drawn).
    flat, full = ostrava

    def residual_deg(map_error_m: float) -> float:
        spec = NetworkRunSpec(seed=1000, d_from=5000.0, length_m=3000.0, gyro=True, map_error_m=map_error_m,
                              gyro_bias_dps=0.0, **CLEAN)
        run = simulate_network_run(flat, full, spec)
        t = np.array([x for x, _ in run.yaw])
        r = np.array([w for _, w in run.yaw])
        psi = np.concatenate([[0.0], np.cumsum(0.5 * (r[1:] + r[:-1]) * np.diff(t))])

        def heading(d: float) -> float:
            (x0, y0), (x1, y1) = (flat.xy_at(*run.route.place(min(max(x, 0.0), run.route.length_m))[:2])[:2]
                                  for x in (d - 5.0, d + 5.0))
            return math.atan2(y1 - y0, x1 - x0)

        res, j0 = [], 0
        for j in range(len(t)):
            if run.d[j] - run.d[j0] >= 10.0:
                turned = (heading(run.d[j]) - heading(run.d[j0]) + math.pi) % (2.0 * math.pi) - math.pi
                res.append(math.degrees(psi[j] - psi[j0] - turned))
                j0 = j
        return float(np.sqrt(np.mean(np.square(res))))

    assert 2.5 < residual_deg(0.5) < 5.0
    assert residual_deg(0.0) < 0.5
