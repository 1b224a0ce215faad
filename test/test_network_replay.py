"""System test: one tram's graph replayed on a real-network run (Ostrava, DPO route 11).

Skips cleanly when ../shared/data (the OSM map, ODbL) is absent: the bag is made
from it here, never committed.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from rcas_bringup.bags import read_decoded
from rcas_bringup.network_eval import NEXT_TOE_MARGIN_M
from rcas_bringup.network_scenario import BUNDLED, ROUTE, route_path, simulate_network_run, write_network_bag
from rcas_bringup.replay import replay_bag
from rcas_common.paths import ostrava_map_path
from rcas_common.ros import to_sec
from rcas_common.track_map import TrackMap

NS = '/tram_1'
T0 = 1_591_000_000.0

pytestmark = pytest.mark.skipif(not ostrava_map_path().exists(),
                                reason=f'the Ostrava OSM map is not at {ostrava_map_path()}')


def replay_run(track_map, run, tmp):
    """Write a run's bag, replay it through one tram's graph: (decoded output, stats)."""
    bag = write_network_bag(track_map, run, tmp / 'route11')
    params = tmp / 'network.yaml'
    params.write_text(f"""/**:
  ros__parameters:
    station_id: 1001
/**/estimator:
  ros__parameters:
    map_file: {ostrava_map_path()}
    track_id: ''
    branch_rule: multi_hypothesis
    antenna_offset_m: {run.spec.antenna_offset_m}
/**/braking:
  ros__parameters:
    map_file: {ostrava_map_path()}
/**/collision:
  ros__parameters:
    map_file: {ostrava_map_path()}
""")
    stats, _ = replay_bag(bag, tmp / 'out', NS, params_file=params)
    return read_decoded(tmp / 'out'), stats


def off_path_passages(track_map, run, states) -> list[float]:
    """The toes of the passages whose published estimate is off the true path from 30 m past
    the clearance point up to 10 m short of the next toe (bringup.network_eval's window)."""
    t_a = np.array([to_sec(st.header.stamp) - T0 for st in states if st.track_id])
    d_at = np.interp(t_a, run.t, run.d)
    ok = np.array([st.track_id in run.route.tracks_between(d - 30.0, d + 30.0)
                   for st, d in zip([st for st in states if st.track_id], d_at, strict=True)])
    toes = [p.d_toe for p in run.passages] + [math.inf]
    bad = []
    for n, p in enumerate(run.passages):
        end = min(p.d_toe + p.clearance_m + 150.0, toes[n + 1] - NEXT_TOE_MARGIN_M)
        after = (d_at >= p.d_toe + p.clearance_m + 30.0) & (d_at < end)
        if not ok[after].all():
            bad.append(p.d_toe)
    return bad


@pytest.fixture(scope='module')
def replayed(tmp_path_factory):
    track_map = TrackMap.from_geojson_file(ostrava_map_path())
    run = simulate_network_run(track_map, route_path(track_map, ROUTE), BUNDLED[0])
    out, stats = replay_run(track_map, run, tmp_path_factory.mktemp('network'))
    return track_map, run, out, stats


def test_route_passes_at_least_ten_switches(replayed):
    _, run, _, _ = replayed
    assert len(run.passages) + run.merges >= 10


def test_along_track_error_and_branches_through_the_node_graph(replayed):
    track_map, run, out, stats = replayed
    states = out[f'{NS}/state']
    assert len(states) == pytest.approx(10 * stats.bag_duration_s, abs=3)
    errs, t_rel = [], []
    for st in states:
        t = to_sec(st.header.stamp) - T0
        if not st.track_id:
            continue
        d = float(np.interp(t, run.t, run.d))
        tid, s, _ = run.route.place(d)
        xt, yt, _ = track_map.xy_at(tid, s)
        xe, ye, _ = track_map.xy_at(st.track_id, st.s_m)
        errs.append(math.hypot(xe - xt, ye - yt))
        t_rel.append(t)
    errs_a, t_a = np.array(errs), np.array(t_rel)
    outside = (t_a > 10.0) & ~((t_a >= run.outage[0]) & (t_a < run.outage[1] + 5.0))
    rms = float(np.sqrt(np.mean(errs_a[outside] ** 2)))
    print(f'along-track RMS outside the outage: {rms:.2f} m, max {errs_a[outside].max():.1f} m')
    assert rms <= 2.0
    assert off_path_passages(track_map, run, states) == []


def test_the_imu_yaw_rate_decides_a_branch_through_the_node_graph(tmp_path):
    # issue 10.6 through the graph: fixes of sigma 3 m correlated over 10 s that leave the
    # core estimator on a wrong leg past one of this stretch's 4 facing switches; with the
    # IMU's yaw rate in the bag's sensor_msgs/Imu every passage is on the right leg
    from dataclasses import replace

    from rcas_bringup.network_eval import score_run
    from rcas_bringup.network_scenario import NetworkRunSpec

    track_map = TrackMap.from_geojson_file(ostrava_map_path())
    spec = NetworkRunSpec(seed=1013, d_from=21677.0, length_m=3000.0, multipath_m=(), slip_mps=0.0,
                          gnss_model='correlated', gnss_std_m=3.0, gnss_tau_s=10.0, report_covariance=True)
    route = route_path(track_map, ROUTE)
    assert score_run(track_map, simulate_network_run(track_map, route, spec), 'multi_hypothesis').wrong_branch == 1
    run = simulate_network_run(track_map, route, replace(spec, gyro=True))
    out, _ = replay_run(track_map, run, tmp_path)
    assert len(run.passages) == 4
    assert off_path_passages(track_map, run, out[f'{NS}/state']) == []
    diag = [s for d in out['/diagnostics'] for s in d.status if s.name == f'{NS}/estimator: estimate']
    last = {kv.key: kv.value for kv in diag[-1].values}
    assert int(last['gyro heading points judged']) > 200     # every 10 m of the 3 km
    assert 'gyro not believed (fits no path)' not in last


def test_slip_and_multipath_rejected_and_counted(replayed):
    _, run, out, _ = replayed
    states = out[f'{NS}/state']
    slip = [st for st in states if run.slip[0] <= to_sec(st.header.stamp) - T0 < run.slip[1] + 1.0]
    worst = max(abs(st.speed_mps - float(np.interp(to_sec(st.header.stamp) - T0, run.t, run.v))) for st in slip)
    print(f'largest speed error through the wheel slip: {worst:.2f} m/s')
    assert worst < 0.5
    diag = [s for d in out['/diagnostics'] for s in d.status if s.name == f'{NS}/estimator: estimate']
    last = {kv.key: kv.value for kv in diag[-1].values}
    assert int(last['rejected speed: innovation beyond the chi-square gate']) >= 2
    assert int(last.get('rejected gnss: innovation beyond the chi-square gate', 0)) \
        + int(last.get('rejected gnss: fix more than 25 m off every track', 0)) >= 8  # two 1 s jumps
    # through the 10 s outage the estimate is reported as dead reckoning, not lost
    during = [st for st in states if run.outage[0] + 3.0 <= to_sec(st.header.stamp) - T0 < run.outage[1]]
    assert during and all(st.valid and 'dead reckoning' in st.status for st in during)


@pytest.mark.parametrize('spec', BUNDLED, ids=lambda s: f'seed{s.seed}')
def test_both_runs_scored_on_the_estimator_core(spec):
    from rcas_bringup.network_eval import score_run

    track_map = TrackMap.from_geojson_file(ostrava_map_path())
    run = simulate_network_run(track_map, route_path(track_map, ROUTE), spec)
    sc = score_run(track_map, run, 'multi_hypothesis')
    paper = score_run(track_map, run, 'paper')
    print(f'seed {spec.seed}: RMS {sc.rms_m:.2f} m (paper rule {paper.rms_m:.2f} m), '
          f'wrong branches {sc.wrong_branch}/{sc.passages} (paper rule {paper.wrong_branch}), '
          f'resolved past clearance {[round(x) for x in sc.resolve_after_clearance_m]} m, '
          f'median update {np.median(sc.update_us):.0f} us')
    assert sc.rms_m <= 2.0
    assert sc.wrong_branch == 0
    assert max(sc.resolve_after_clearance_m) <= 30.0
    assert sc.max_speed_err_in_slip_mps < 0.5
