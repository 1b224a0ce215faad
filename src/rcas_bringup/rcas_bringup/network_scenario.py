"""Scenarios on a real tram network: a tram drives a DPO route of the Ostrava map.

The route is rebuilt from the OSM ways of one route relation (their
``@relations``), following only the moves the track graph allows. The tram
accelerates, drives at a varying speed through the switches and merges of
the route, and the sensors see: GNSS noise (sigma = 5 m), a 10 s outage, two
multipath jumps of tens of metres, and a wheel-slip episode on the tachograph.
Ground truth carries the true track and s. The same streams feed the bench
(estimator core only) and the bundled bags (the node graph).

    python -m rcas_bringup.network_scenario --out out/bags   # needs ../shared/data (the OSM map)

The bags are derived from OpenStreetMap data (ODbL) and are never committed:
like the map, they are made where the data is, by the tests and on demand.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rcas_common.paths import ostrava_map_path
from rcas_common.track_map import Leg, TrackMap
from rcas_sim.lines import Route, route_path   # noqa: F401 (the scenarios' paths; one home)

# The route of the bundled runs: DPO route 11, whose longest drivable path through
# its ways is 31.8 km with 17 facing switches and 17 merges.
ROUTE = '11'


@dataclass(frozen=True)
class SwitchPassage:
    """A facing switch on the route: where it is, which way the tram goes, where it clears."""

    d_toe: float             # path distance of the toe
    true_track: str
    other_tracks: tuple[str, ...]
    clearance_m: float       # distance after the toe where the branches are 3.5 m apart
    max_separation_m: float  # how far apart the branches get within 200 m: below ~5 m
                             # (legs that rejoin, a gauntlet) GNSS cannot tell them apart


def switch_passages(track_map: TrackMap, route: Route, separation_m: float = 3.5) -> list[SwitchPassage]:
    out = []
    for k in range(len(route.legs) - 1):
        leg, nxt = route.legs[k], route.legs[k + 1]
        options = track_map.successors(leg.track_id, leg.direction)
        if len(options) < 2:
            continue
        others = tuple(t for t, _ in options if t != nxt.track_id)
        d_toe = route.starts[k + 1]
        clearance = 200.0
        widest = 0.0
        for step in np.arange(1.0, 200.0, 1.0):
            if d_toe + step >= route.length_m:
                break
            tid, s, _ = route.place(d_toe + step)
            x, y, _ = track_map.xy_at(tid, s)
            gap = min(track_map.project_on(o, x, y).distance_m for o in others)
            widest = max(widest, gap)
            if gap >= separation_m and clearance == 200.0:
                clearance = float(step)
        out.append(SwitchPassage(d_toe, nxt.track_id, others, clearance, widest))
    return out


def merges(track_map: TrackMap, route: Route) -> int:
    return sum(1 for leg in route.legs[1:] if len(track_map.predecessors(leg.track_id, leg.direction)) >= 2)


@dataclass(frozen=True)
class NetworkRunSpec:
    """One run. The defaults are the bundled runs' (white 5 m fixes, a 10 s outage, two
    multipath jumps, a wheel slip); the GNSS stress sweep changes the rest.

    Attributes:
        gnss_model: 'white' (independent errors of gnss_std_m per axis), 'correlated'
            (a first-order Gauss-Markov error of gnss_std_m per axis with correlation
            time gnss_tau_s, plus gnss_white_m of white noise: real receivers), 'rtk'
            (white, gnss_std_m of a few cm).
        report_covariance: The fixes carry their covariance (gnss_std_m^2 per axis), as a
            receiver's NavSatFix does; else the estimator has only its var_s.
        outage_drift_mps2: During the outage the receiver keeps reporting fixes (as FIX,
            with its usual covariance) from inertial propagation drifting away from the
            true position by 1/2 b t^2 along the track and 0.3 of that sideways.
        tacho, imu: Whether the tachograph and the IMU are there.
        start_speed_mps: Speed at the start (0: from standstill).
        grade: Heights imposed on the route (OSM has none): the route climbs and falls at
            +-grade in alternating 400 m pieces; the accelerometer senses gravity.
        gyro: The IMU gives its yaw rate too: the rate of the body's heading, the chord
            between its bogies (+-gyro_chord_m) on the true track, plus a bias of
            gyro_bias_dps (1 sigma, drawn per run) and white noise of gyro_std_dps per
            reading. The true track is not the map's polyline: it lies off it by a
            smooth error of map_error_m (1 sigma, correlated over map_error_corr_m).
    """

    seed: int
    d_from: float = 0.0
    length_m: float = 4500.0
    cruise_mps: float = 11.0
    accel_mps2: float = 1.0
    gnss_std_m: float = 5.0
    tacho_std_mps: float = 0.5
    imu_std_mps2: float = math.sqrt(0.1)
    outage_s: float = 10.0
    multipath_m: tuple[float, ...] = (35.0, 50.0)
    multipath_s: float = 1.0
    slip_mps: float = 3.0
    slip_s: float = 2.0
    antenna_offset_m: float = 2.0
    gnss_model: str = 'white'
    gnss_tau_s: float = 30.0
    gnss_white_m: float = 0.5
    report_covariance: bool = False
    outage_drift_mps2: float = 0.0
    tacho: bool = True
    imu: bool = True
    start_speed_mps: float = 0.0
    grade: float = 0.0
    gyro: bool = False
    gyro_std_dps: float = 0.1
    gyro_bias_dps: float = 0.8    # 1 sigma: ETH-PBL's ASM330LHH read -0.81 deg/s standing
    gyro_chord_m: float = 5.0
    map_error_m: float = 0.5
    map_error_corr_m: float = 20.0


@dataclass
class NetworkRun:
    """Sensor streams and truth of one run (times in s from the start)."""

    spec: NetworkRunSpec
    route: Route
    t: np.ndarray            # truth at 10 Hz
    d: np.ndarray
    v: np.ndarray
    a: np.ndarray
    gnss: list[tuple[float, float, float]]   # (t, lat, lon)
    tacho: list[tuple[float, float]]         # (t, speed)
    imu: list[tuple[float, float]]           # (t, accel)
    outage: tuple[float, float]
    multipath: list[tuple[float, float]]
    slip: tuple[float, float]
    passages: list[SwitchPassage]
    merges: int
    gnss_cov: tuple[float, float, float] | None = None   # what every fix reports, if anything
    grade: np.ndarray | None = None                       # true grade under the tram at 10 Hz
    yaw: list[tuple[float, float]] = field(default_factory=list)   # (t, yaw rate rad/s) with spec.gyro


def route_heights(track_map: TrackMap, route: Route, grade: float, piece_m: float = 400.0) -> TrackMap:
    """The map with heights on the route's tracks: +-grade in alternating pieces along the
    route (the OSM export has no heights), every other track flat."""
    from rcas_common.track_map import Track

    def height(d: float) -> float:
        k, r = divmod(d, 2.0 * piece_m)
        return grade * (piece_m - abs(r - piece_m))   # a triangle wave, 0 at every 800 m

    tracks = {}
    on_route = {leg.track_id: (leg, s0) for leg, s0 in zip(route.legs, route.starts, strict=True)}
    for tid, t in track_map.tracks.items():
        alt = np.zeros(len(t.s))
        if tid in on_route:
            leg, s0 = on_route[tid]
            d = s0 + leg.direction * (t.s - leg.s_from)
            alt = np.array([height(x) for x in d])
        tracks[tid] = Track(tid, t.xy, t.s, alt, t.heading)
    out = TrackMap(tracks, track_map.crs, routes=track_map.routes)
    out.digest = f'{track_map.digest}+grade{grade}'
    return out


def _correlated_errors(seed: int, n: int, spec: NetworkRunSpec, dt: float = 0.1) -> np.ndarray:
    """Per-axis Gauss-Markov GNSS errors of every 10 Hz sample plus white noise (their own
    generator: the white runs keep the random streams of the bundled bags)."""
    rng = np.random.default_rng(seed + 7919)
    phi = math.exp(-dt / spec.gnss_tau_s)
    q = spec.gnss_std_m * math.sqrt(1.0 - phi * phi)
    out = np.zeros((n, 2))
    b = rng.normal(0.0, spec.gnss_std_m, 2)
    for k in range(n):
        b = phi * b + rng.normal(0.0, q, 2)
        out[k] = b
    return out + rng.normal(0.0, spec.gnss_white_m, (n, 2))


def simulate_network_run(track_map: TrackMap, full_route: Route, spec: NetworkRunSpec) -> NetworkRun:
    rng = np.random.default_rng(spec.seed)
    route = full_route.cut(spec.d_from, spec.d_from + spec.length_m)
    dt = 0.1
    ts, ds, vs, as_ = [], [], [], []
    t = 0.0
    v = spec.start_speed_mps
    d = spec.antenna_offset_m + 1.0  # the whole tram on the stretch, antenna included
    phase = rng.uniform(0, 2 * math.pi)
    while d < route.length_m - 5.0:
        target = spec.cruise_mps * (1.0 + 0.2 * math.sin(2 * math.pi * t / 90.0 + phase))
        a = float(np.clip(target - v, -spec.accel_mps2, spec.accel_mps2)) if t > 3.0 else 0.0
        ts.append(t)
        ds.append(d)
        vs.append(v)
        as_.append(a)
        d += v * dt + 0.5 * a * dt * dt
        v = max(v + a * dt, 0.0)
        t = round(t + dt, 6)
    t_arr = np.array(ts)
    d_arr, v_arr, a_arr = np.array(ds), np.array(vs), np.array(as_)
    end = t_arr[-1]
    outage = (float(rng.uniform(0.3, 0.5) * end), 0.0)
    outage = (outage[0], outage[0] + spec.outage_s)
    multipath = [(float(rng.uniform(0.15, 0.25) * end), spec.multipath_m[0]),
                 (float(rng.uniform(0.6, 0.7) * end), spec.multipath_m[1])] if spec.multipath_m else []
    accelerating = t_arr[a_arr > 0.5 * spec.accel_mps2]
    slip_t = float(accelerating[len(accelerating) // 2]) if accelerating.size else 5.0
    correlated = _correlated_errors(spec.seed, len(t_arr), spec) if spec.gnss_model == 'correlated' else None
    cov = (spec.gnss_std_m ** 2 + (spec.gnss_white_m ** 2 if spec.gnss_model == 'correlated' else 0.0),
           0.0) if spec.report_covariance else None
    gnss_cov = (cov[0], 0.0, cov[0]) if cov else None
    grades = np.zeros(len(t_arr))
    gnss, tacho, imu = [], [], []
    for i, tk in enumerate(t_arr):
        tid, s, direction = route.place(d_arr[i] - spec.antenna_offset_m)
        x, y, _ = track_map.xy_at(tid, s)
        if correlated is not None:
            x, y = x + correlated[i, 0], y + correlated[i, 1]
        else:
            x += rng.normal(0.0, spec.gnss_std_m)
            y += rng.normal(0.0, spec.gnss_std_m)
        for t_mp, jump in multipath:
            if t_mp <= tk < t_mp + spec.multipath_s:
                angle = 2 * math.pi * ((t_mp * 7.3) % 1.0)
                x += jump * math.cos(angle)
                y += jump * math.sin(angle)
        in_outage = outage[0] <= tk < outage[1]
        if in_outage and spec.outage_drift_mps2 > 0.0:
            # the receiver's inertial propagation, reported as a fix: smooth (a few dm of
            # noise, not metres) and drifting away from the true position
            tau = tk - outage[0]
            drift = 0.5 * spec.outage_drift_mps2 * tau * tau
            x0, y0, _ = track_map.xy_at(tid, s)
            ux, uy = track_map.tangent_at(tid, s)
            ux, uy = ux * direction, uy * direction
            x = x0 + drift * ux - 0.3 * drift * uy + 0.06 * (x - x0)
            y = y0 + drift * uy + 0.3 * drift * ux + 0.06 * (y - y0)
            in_outage = False
        if not in_outage:
            lat, lon = track_map.to_latlon(x, y)
            gnss.append((float(tk), lat, lon))
        ftid, fs, fdir = route.place(d_arr[i])
        g = track_map.grade_at(ftid, fs, fdir) or 0.0
        grades[i] = g
        if spec.imu:
            sensed = a_arr[i] + 9.80665 * g / math.sqrt(1.0 + g * g)   # REP 145: gravity included
            imu.append((float(tk), float(sensed + rng.normal(0.0, spec.imu_std_mps2))))
        if spec.tacho and i % 5 == 0:
            extra = spec.slip_mps if slip_t <= tk < slip_t + spec.slip_s else 0.0
            reading = 0.0 if v_arr[i] == 0.0 else max(0.0, v_arr[i] + extra + rng.normal(0.0, spec.tacho_std_mps))
            tacho.append((float(tk), float(reading)))
    return NetworkRun(spec, route, t_arr, d_arr, v_arr, a_arr, gnss, tacho, imu, outage, multipath,
                      (slip_t, slip_t + spec.slip_s), switch_passages(track_map, route), merges(track_map, route),
                      gnss_cov, grades, _yaw_rates(track_map, route, t_arr, d_arr, spec) if spec.gyro and spec.imu else [])


def _yaw_rates(track_map: TrackMap, route: Route, t: np.ndarray, d: np.ndarray,
               spec: NetworkRunSpec) -> list[tuple[float, float]]:
    """The gyro's readings (t, rad/s): the rate of the true heading, bias and noise (their own
    generator: the other streams stay as they were)."""
    rng = np.random.default_rng(spec.seed + 104729)
    # the map's error across the track, every metre of the route (Gauss-Markov along it)
    n = int(route.length_m) + 2
    phi = math.exp(-1.0 / spec.map_error_corr_m)
    err = np.empty(n)
    err[0] = rng.normal(0.0, spec.map_error_m)
    for k in range(1, n):
        err[k] = phi * err[k - 1] + rng.normal(0.0, spec.map_error_m * math.sqrt(1.0 - phi * phi))

    def xy(x: float) -> tuple[float, float]:
        x = min(max(x, 0.0), route.length_m)
        tid, s, direction = route.place(x)
        px, py, _ = track_map.xy_at(tid, s)
        ux, uy = track_map.tangent_at(tid, s)
        off = float(np.interp(x, np.arange(n), err))
        return px - uy * off * direction, py + ux * off * direction

    heading = np.empty(len(d))
    for k, x in enumerate(d):
        (x0, y0), (x1, y1) = xy(x - spec.gyro_chord_m), xy(x + spec.gyro_chord_m)
        heading[k] = math.atan2(y1 - y0, x1 - x0)
    rate = np.gradient(np.unwrap(heading), t)
    bias = math.radians(rng.normal(0.0, spec.gyro_bias_dps))
    noise = rng.normal(0.0, math.radians(spec.gyro_std_dps), len(t))
    return [(float(tk), float(r + bias + n)) for tk, r, n in zip(t, rate, noise, strict=True)]


def write_network_bag(track_map: TrackMap, run: NetworkRun, path: Path, start_unix_s: float = 1_591_000_000.0,
                      namespace: str = '/tram_1') -> Path:
    from rcas_bringup import sensors
    from rcas_bringup.bags import write_bag

    msgs: list[tuple[str, int, Any]] = []

    def ns_of(t: float) -> int:
        return int(round((start_unix_s + t) * 1e9))

    for t, lat, lon in run.gnss:
        msgs.append((f'{namespace}/gnss/fix', ns_of(t),
                     sensors.gnss_fix(start_unix_s + t, lat, lon, run.spec.gnss_std_m)))
    yaw = dict(run.yaw)
    for t, accel in run.imu:
        msgs.append((f'{namespace}/imu/data', ns_of(t),
                     sensors.imu_accel(start_unix_s + t, accel, run.spec.imu_std_mps2, yaw.get(t),
                                       math.radians(run.spec.gyro_std_dps))))
    for t, speed in run.tacho:
        msgs.append((f'{namespace}/tacho/twist', ns_of(t), sensors.tacho_speed(start_unix_s + t, speed)))
    for i, t in enumerate(run.t):
        tid, s, _ = run.route.place(run.d[i])
        msgs.append((f'{namespace}/truth/state', ns_of(float(t)), sensors.ground_truth(
            start_unix_s + float(t), tid, s, run.v[i], run.a[i])))
    msgs.sort(key=lambda m: m[1])
    path.parent.mkdir(parents=True, exist_ok=True)
    write_bag(path, msgs)
    return path


# Two stretches of route 11 with 10 and 8 switches (facing + merging).
BUNDLED = (NetworkRunSpec(seed=11, d_from=24250.0, length_m=7000.0),
           NetworkRunSpec(seed=12, d_from=0.0, length_m=7000.0))


def ostrava_route(ref: str = ROUTE) -> tuple[TrackMap, Route] | None:
    """The Ostrava map and the longest drivable path of one of its routes, or None (said on
    stderr) where the OSM data is not beside the project: the start of every network run."""
    import sys

    path = ostrava_map_path()
    if not path.exists():
        print(f'the Ostrava map is not at {path}', file=sys.stderr)
        return None
    track_map = TrackMap.from_geojson_file(path)
    return track_map, route_path(track_map, ref)


def main(args: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--out', type=Path, default=Path('out/bags'))
    ns = parser.parse_args(args)
    loaded = ostrava_route()
    if loaded is None:
        return 1
    track_map, full = loaded
    for spec in BUNDLED:
        run = simulate_network_run(track_map, full, spec)
        bag = write_network_bag(track_map, run, ns.out / f'ostrava_route{ROUTE}_seed{spec.seed}')
        print(f'{bag}: {run.route.length_m:.0f} m, {run.t[-1]:.0f} s, {len(run.passages)} facing switches, '
              f'{run.merges} merges, outage {run.outage[0]:.0f}-{run.outage[1]:.0f} s, '
              f'multipath at {[round(t) for t, _ in run.multipath]} s, slip at {run.slip[0]:.0f} s')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
