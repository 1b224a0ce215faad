"""GNSS stress sweep of the network estimator on the real Ostrava network, measured in one run.

    . scripts/env.sh && python bench/gnss_stress.py [--runs 12] [--quick]

Beside bench/network_estimator.py (white 5 m fixes): what real receivers and real
IMUs do. Each condition drives --runs random stretches of DPO route 11 (seeded):

* long outages (60-420 s) with the tachograph and IMU, without any fix, and with
  the receiver reporting a drifting inertial position as FIX (1/2 b t^2 with
  b = 0.01 m/s^2, about 1 mg: 18 m after 60 s, 880 m after 420 s);
* GNSS only (no tachograph, no IMU), from standstill and already at 25 m/s;
* RTK-grade fixes (sigma 2 cm, covariance given);
* single fixes of sigma 1.5-5 m whose error is correlated over 10-60 s
  (Gauss-Markov, 0.5 m white on top, covariance given), also with the
  cross-track evidence weighed as if independent (learn_correlation off);
* grades of +-2/4/6 % imposed on the route (OSM has no heights) with an
  accelerometer that senses gravity;
* the correlated fixes again with the IMU's yaw rate (a gyro of 0.1 deg/s noise and
  a bias of 0.8 deg/s, on a true track 0.5 m off the map's polyline: see
  NetworkRunSpec.gyro).

Printed per condition: wrong-branch rate (still on a wrong leg 30 m past the
clearance point), believed-wrong rate (a wrong leg held with p >= 0.9 there),
share of time on the right path with branch probability < 0.9, time to
re-acquire after the outage (valid, on the true path, within 10 m for 5 s),
largest published |v| error, RMS speed error on down-grades, time per update, and
how often the estimate is off the true path while it says p >= 0.99 (a calibrated
estimator: at most 1 % of that time).
"""

from __future__ import annotations

import argparse
import statistics
from dataclasses import replace

import numpy as np

from rcas_bringup.network_eval import score_run
from rcas_bringup.network_scenario import NetworkRunSpec, ostrava_route, route_heights, simulate_network_run
from rcas_common.track_map import RUNNING_SIDES, TrackMap
from rcas_estimator.network import NetworkConfig

CLEAN = dict(multipath_m=(), slip_mps=0.0)


def conditions(quick: bool) -> list[tuple[str, dict, NetworkConfig | None]]:
    out: list[tuple[str, dict, NetworkConfig | None]] = [('white 5 m (as bench/network_estimator.py)', {}, None),
                                                         ('white 5 m, with the IMU yaw rate', dict(gyro=True), None)]
    for s in ((60.0, 420.0) if quick else (60.0, 120.0, 240.0, 420.0)):
        out.append((f'outage {s:.0f} s, no fix', dict(CLEAN, outage_s=s, length_m=(2.0 * s + 300.0) * 11.0), None))
        out.append((f'outage {s:.0f} s, drifting fix as FIX', dict(CLEAN, outage_s=s, outage_drift_mps2=0.01,
                                                                   length_m=(2.0 * s + 300.0) * 11.0), None))
        if s in (120.0, 420.0):
            out.append((f'outage {s:.0f} s, no fix, with the IMU yaw rate',
                        dict(CLEAN, outage_s=s, length_m=(2.0 * s + 300.0) * 11.0, gyro=True), None))
            out.append((f'outage {s:.0f} s, drifting fix as FIX, with the IMU yaw rate',
                        dict(CLEAN, outage_s=s, outage_drift_mps2=0.01, length_m=(2.0 * s + 300.0) * 11.0,
                             gyro=True), None))
    out.append(('GNSS only, from standstill', dict(CLEAN, tacho=False, imu=False, outage_s=0.0), None))
    out.append(('GNSS only, starting at 25 m/s', dict(CLEAN, tacho=False, imu=False, outage_s=0.0,
                                                      start_speed_mps=25.0, cruise_mps=20.0), None))
    rtk = dict(CLEAN, gnss_model='rtk', gnss_std_m=0.02, report_covariance=True)
    out.append(('RTK fixes, sigma 2 cm, covariance given (map_std_m 0.3, the default)', rtk, None))
    out.append(('RTK fixes, sigma 2 cm, on a surveyed map (map_std_m 0.02)', rtk, NetworkConfig(map_std_m=0.02)))
    for std, tau in (((3.0, 30.0),) if quick else ((1.5, 10.0), (1.5, 60.0), (3.0, 10.0), (3.0, 60.0),
                                                   (5.0, 10.0), (5.0, 60.0))):
        spec = dict(CLEAN, gnss_model='correlated', gnss_std_m=std, gnss_tau_s=tau, report_covariance=True)
        out.append((f'sigma {std} m correlated over {tau:.0f} s', spec, None))
        out.append((f'sigma {std} m correlated over {tau:.0f} s, with the IMU yaw rate', dict(spec, gyro=True), None))
        out.append((f'sigma {std} m correlated over {tau:.0f} s, weighed as independent', spec,
                    NetworkConfig(learn_correlation=False)))
    for g in ((0.04,) if quick else (0.02, 0.04, 0.06)):
        out.append((f'grades +-{g:.0%}, accelerometer senses gravity', dict(CLEAN, grade=g), None))
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--runs', type=int, default=12)
    parser.add_argument('--length', type=float, default=3000.0)
    parser.add_argument('--quick', action='store_true', help='fewer conditions')
    parser.add_argument('--only', default='', help='only the conditions whose name contains this')
    parser.add_argument('--running-side', default='', choices=('',) + RUNNING_SIDES,
                        help="the estimator's running_side (route 11 is driven right-hand, as Ostrava runs)")
    ns = parser.parse_args()
    loaded = ostrava_route()
    if loaded is None:
        return 1
    flat, full = loaded
    graded: dict[float, TrackMap] = {}
    print(f'{ns.runs} runs per condition on DPO route 11 (Ostrava, OSM), multiple hypotheses'
          + (f', running side {ns.running_side}' if ns.running_side else ''))
    print('| condition | wrong branch | believed wrong | p < 0.9 on the right path | re-acquire median / max [s] '
          '| max abs v error [m/s] | down-grade v RMS [m/s] | update median [us] | off the path at p >= 0.99 |')
    print('|---|---|---|---|---|---|---|---|---|')
    for name, fields, network in conditions(ns.quick):
        if ns.only not in name:
            continue
        rng = np.random.default_rng(2026)
        passages = wrong = believed = 0
        unresolved, reacq, vmax, down, us = [], [], [], [], []
        sure = sure_off = 0
        for k in range(ns.runs):
            spec = NetworkRunSpec(seed=1000 + k, d_from=0.0, length_m=ns.length)
            spec = replace(spec, **fields)
            spec = replace(spec, d_from=float(rng.uniform(0, full.length_m - spec.length_m)))
            track_map = flat
            if spec.grade:
                if spec.grade not in graded:
                    graded[spec.grade] = route_heights(flat, full, spec.grade)
                track_map = graded[spec.grade]
            run = simulate_network_run(track_map, full, spec)
            sc = score_run(track_map, run, 'multi_hypothesis', network=network, running_side=ns.running_side)
            passages += sc.passages
            wrong += sc.wrong_branch
            believed += sc.believed_wrong
            unresolved.append(sc.unresolved_on_right)
            if spec.outage_s > 0.0:
                reacq.append(sc.reacquire_s)
            vmax.append(sc.max_speed_err_mps)
            down.append(sc.downgrade_speed_rms_mps)
            us += sc.update_us
            sure, sure_off = sure + sc.sure_samples, sure_off + sc.sure_off_path

        def pct(n: int) -> str:
            return f'{n / max(passages, 1):.1%} ({n}/{passages})'

        re = 'never' if reacq and np.isnan(reacq).any() else (
            f'{np.median(reacq):.1f} / {np.max(reacq):.1f}' if reacq else '-')
        dn = f'{np.nanmean(down):.2f}' if np.isfinite(down).any() else '-'
        print(f'| {name} | {pct(wrong)} | {pct(believed)} | {np.nanmean(unresolved):.1%} | {re} | '
              f'{np.nanmax(vmax):.2f} | {dn} | {statistics.median(us):.0f} | {sure_off / max(sure, 1):.1%} |', flush=True)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
