"""Score an estimator on a network run: along-track error, branches, rejections, time per update."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from rcas_bringup.network_scenario import NetworkRun
from rcas_common.track_map import TrackMap
from rcas_estimator.estimator import EstimatorConfig
from rcas_estimator.network import NetworkConfig, make_estimator


@dataclass
class Score:
    rule: str
    rms_m: float                       # outside the GNSS outage
    max_err_m: float
    passages: int                      # observable passages scored
    wrong_branch: int                  # passages still on a wrong branch 30 m past the clearance point
    resolve_after_clearance_m: list[float] = field(default_factory=list)  # per passage
    resolve_after_toe_m: list[float] = field(default_factory=list)
    max_speed_err_in_slip_mps: float = math.nan
    rejected: dict[str, int] = field(default_factory=dict)
    update_us: list[float] = field(default_factory=list)
    unobservable: int = 0              # branches never more than 5 m apart (they rejoin)
    in_outage: int = 0                 # clearance point passed without GNSS: scored from the first fix
    believed_wrong: int = 0            # passages with p >= 0.9 on a wrong leg past clearance + allowance
    unresolved_on_right: float = 0.0   # share of samples on the true path with p < 0.9 (after 10 s)
    reacquire_s: float = math.nan      # after the outage: until valid, on the true path, within 10 m for 5 s
    max_speed_err_mps: float = math.nan   # largest published |v| error (valid estimates, after 10 s)
    downgrade_speed_rms_mps: float = math.nan  # on down-grades, outside the outage and the slip
    start_valid_s: float = math.nan    # first valid estimate within 5 m and 1 m/s of the truth
    outage_max_err_m: float = math.nan  # largest error of a valid estimate during the outage
    unscorable: int = 0                # passages whose next switch comes before they can be judged
    sure_samples: int = 0              # samples (valid, after 10 s) it calls resolved (p >= resolved_share, 0.99) ...
    sure_off_path: int = 0             # ... and of them, those off the true path (the calibration)


NEXT_TOE_MARGIN_M = 10.0


def score_run(track_map: TrackMap, run: NetworkRun, rule: str, allowance_m: float = 30.0,
              network: NetworkConfig | None = None, running_side: str = '') -> Score:
    est = make_estimator(track_map, EstimatorConfig(antenna_offset_m=run.spec.antenna_offset_m,
                                                    running_side=running_side), rule, network)
    events = sorted([(t, 0, (lat, lon)) for t, lat, lon in run.gnss]
                    + [(t, 1, v) for t, v in run.tacho] + [(t, 2, a) for t, a in run.imu]
                    + [(t, 3, r) for t, r in run.yaw],
                    key=lambda e: (e[0], e[1]))
    i = 0
    errs, on_true, speed_err, prob, valid_ = [], [], [], [], []
    update_us = []
    for k, t in enumerate(run.t):
        t0 = time.perf_counter()
        while i < len(events) and events[i][0] <= t + 1e-9:
            et, kind, val = events[i]
            if kind == 0:
                est.add_gnss(et, *val, covariance=run.gnss_cov)
            elif kind == 1:
                est.add_speed(et, val)
            elif kind == 2:
                est.add_accel(et, val)
            else:
                est.add_yaw_rate(et, val, math.radians(run.spec.gyro_std_dps) ** 2)
            i += 1
        est.process(float(t))
        e = est.estimate(float(t))
        update_us.append((time.perf_counter() - t0) * 1e6)
        if e is None:
            errs.append(math.nan)
            on_true.append(False)
            speed_err.append(math.nan)
            prob.append(0.0)
            valid_.append(False)
            continue
        prob.append(e.branch_probability)
        valid_.append(e.valid)
        tid, s, _ = run.route.place(run.d[k])
        xt, yt, _ = track_map.xy_at(tid, s)
        xe, ye, _ = track_map.xy_at(e.track_id, e.s_m)
        errs.append(math.hypot(xe - xt, ye - yt))
        # On the true path: the estimate's track is one the route uses within 30 m of the truth.
        on_true.append(e.track_id in run.route.tracks_between(run.d[k] - 30.0, run.d[k] + 30.0))
        speed_err.append(abs(e.speed_mps - run.v[k]))
    errs_a = np.array(errs)
    outside = ~((run.t >= run.outage[0]) & (run.t < run.outage[1] + 5.0))
    valid = outside & np.isfinite(errs_a) & (run.t > 10.0)  # after the start has settled
    rms = float(np.sqrt(np.mean(errs_a[valid] ** 2)))
    wrong, believed, after_clear, after_toe = 0, 0, [], []
    prob_a, valid_a = np.array(prob), np.array(valid_)
    on_true_a = np.array(on_true)
    toes = [p.d_toe for p in run.passages] + [math.inf]
    d_outage = np.interp(run.outage, run.t, run.d)
    unobservable = in_outage = scored = unscorable = 0
    for n, p in enumerate(run.passages):
        if p.max_separation_m < 5.0:
            unobservable += 1
            continue
        # Where the branch becomes observable: the clearance point, or the first fix
        # after the outage if the tram passed the clearance point without GNSS.
        observable_from = p.d_toe + p.clearance_m
        if d_outage[0] - 30.0 <= observable_from <= d_outage[1]:
            observable_from = float(d_outage[1])
            in_outage += 1
        # samples from the toe for 150 m past that point, or up to 10 m short of the next
        # toe: an estimate a few metres ahead of the truth is already choosing there, and
        # that choice is the next passage's (it cost a passage of a sigma 1.5 m run)
        end = min(observable_from + 150.0, toes[n + 1] - NEXT_TOE_MARGIN_M)
        if end < observable_from + allowance_m:
            unscorable += 1   # the next switch comes before this one can be judged (a long outage)
            continue
        scored += 1
        sel = (run.d >= p.d_toe) & (run.d < end)
        idx = np.nonzero(sel)[0]
        if not idx.size:
            continue
        ok = on_true_a[idx]
        # resolved: from the last sample that was off the true path on
        bad = np.nonzero(~ok)[0]
        resolved_at = run.d[idx[bad[-1] + 1]] if bad.size and bad[-1] + 1 < len(idx) else (
            run.d[idx[0]] if not bad.size else math.inf)
        after_toe.append(float(resolved_at - p.d_toe))
        after_clear.append(float(max(resolved_at - observable_from, 0.0)))
        if resolved_at > observable_from + allowance_m:
            wrong += 1
        late = run.d[idx] >= observable_from + allowance_m
        if np.any(late & ~ok & (prob_a[idx] >= 0.9)):
            believed += 1
    slip = (run.t >= run.slip[0]) & (run.t < run.slip[1] + 1.0)
    rejected = {k: v for k, v in est.rejected.items()}
    speed_a = np.array(speed_err)
    on_path = on_true_a & valid_a & (run.t > 10.0)   # after the start (both directions at a standstill)
    unresolved = float(np.mean(prob_a[on_path] < 0.9)) if on_path.any() else math.nan
    good = valid_a & on_true_a & (np.nan_to_num(errs_a, nan=1e9) < 10.0)
    reacquire = math.nan
    after = np.nonzero(run.t >= run.outage[1])[0]
    for j in after:   # the first sample from which 5 s in a row are good
        window = (run.t >= run.t[j]) & (run.t < run.t[j] + 5.0)
        if good[window].all():
            reacquire = float(run.t[j] - run.outage[1])
            break
    late = valid_a & (run.t > 10.0)
    sure = late & (prob_a >= (network or NetworkConfig()).resolved_share)   # where it says the branch is resolved
    max_v = float(np.nanmax(speed_a[late])) if late.any() else math.nan
    down = (run.grade < -1e-6) & outside & ~slip & valid_a if run.grade is not None else np.zeros(len(run.t), bool)
    down_rms = float(np.sqrt(np.nanmean(speed_a[down] ** 2))) if down.any() else math.nan
    start_ok = valid_a & (np.nan_to_num(errs_a, nan=1e9) < 5.0) & (np.nan_to_num(speed_a, nan=1e9) < 1.0)
    start_valid = float(run.t[np.argmax(start_ok)]) if start_ok.any() else math.nan
    during = (run.t >= run.outage[0]) & (run.t < run.outage[1]) & valid_a
    outage_err = float(np.nanmax(errs_a[during])) if during.any() else math.nan
    return Score(rule, rms, float(np.nanmax(errs_a[valid])), scored, wrong, after_clear,
                 after_toe, float(np.nanmax(speed_a[slip])) if slip.any() else math.nan,
                 rejected, update_us, unobservable, in_outage, believed, unresolved, reacquire, max_v,
                 down_rms, start_valid, outage_err, unscorable, int(sure.sum()), int((sure & ~on_true_a).sum()))
