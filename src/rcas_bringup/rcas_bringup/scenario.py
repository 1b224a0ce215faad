"""Scenario generator: the paper's rear-end field tests as rosbag2 (MCAP) recordings.

A VarioLF (the follower) stands, accelerates to the approach speed, cruises and
approaches a stationary tram on the straight, flat depot track. The driver
brakes t_r_bar (Table II) after the moment the warning condition of eq. 3
becomes true on the *true* state; braking then follows the tram model (notch -7,
the torque lagging from the cruise torque). Sensors as on the OBU: GNSS 10 Hz
(white noise matching sigma_1 = 25 m^2), tachograph 2 Hz with a wheel-slip
spike while accelerating (the paper's Fig. 5), IMU 10 Hz; the leader's CAMs at
1 Hz on the simulated radio. Ground truth on its own topic.

Run ``rcas_scenario --out bags/`` to write the three bundled runs.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from rcas_braking.model import TramType, predict_braking, quasi_static_accel, torque_after
from rcas_braking.node import default_tram_type_file
from rcas_common import ros
from rcas_common.track_map import TrackMap, default_map_path
from rcas_bringup import sensors
from rcas_bringup.bags import write_bag


@dataclass(frozen=True)
class FieldRun:
    """One field test of Table II."""

    name: str
    approach_kmh: float
    driver_reaction_s: float  # t_r_bar: warning condition true -> braking onset
    seed: int
    paper_d_w_m: float
    paper_d_g_m: float

    @property
    def bag_name(self) -> str:
        return self.name  # a rosbag2 directory (metadata.yaml + .mcap)


FIELD_RUNS = (
    FieldRun('rear_end_28.8kmh', 28.8, 0.7, 288, 20.8, 0.0),
    FieldRun('rear_end_38.9kmh', 38.9, 0.5, 389, 40.4, 6.2),
    FieldRun('rear_end_49.8kmh', 49.8, 1.2, 498, 60.7, -1.6),
)


@dataclass(frozen=True)
class ScenarioConfig:
    """Everything about a field run that is not in Table II."""

    start_unix_s: float = 1_591_000_000.0  # 2020-06-01, the paper's test season
    namespace: str = '/tram_1'
    follower_id: int = 1001
    leader_id: int = 1002
    track_id: str = 'depot_1'
    leader_front_s_m: float = 900.0
    leader_length_m: float = 15.1
    leader_width_m: float = 2.48
    accel_mps2: float = 0.8          # service acceleration of the approach
    stand_before_s: float = 5.0
    cruise_s: float = 25.0
    stand_after_s: float = 5.0
    trigger_reaction_s: float = 1.0  # t_r of the warning condition on the true state
    gnss_std_m: float = 5.0          # per axis: along-track variance 25 m^2 = sigma_1
    tacho_std_mps: float = 0.5       # variance 0.25 = sigma_2
    imu_std_mps2: float = math.sqrt(0.1)  # variance 0.1 = sigma_3
    leader_position_std_m: float = 0.3
    antenna_offset_m: float = 2.0    # GNSS antenna behind the front (as in config/tram.yaml)
    slip_peak_mps: float = 2.5       # tachograph over-reading during the wheel slip
    slip_duration_s: float = 1.5
    sim_dt_s: float = 0.01


@dataclass(frozen=True)
class RunTruth:
    """Key numbers of a generated run, from the true state."""

    trigger_t: float        # warning condition true (s since start)
    brake_t: float          # driver braking onset
    stop_t: float
    trigger_gap_m: float
    final_gap_m: float      # d_g_bar
    approach_mps: float


def simulate(run: FieldRun, cfg: ScenarioConfig, tram: TramType) -> tuple[dict[str, np.ndarray], RunTruth]:
    """True motion of the follower on a 10 ms grid."""
    v_appr = run.approach_kmh / 3.6
    leader_rear = cfg.leader_front_s_m - cfg.leader_length_m
    d_trigger = predict_braking(v_appr, tram).stopping_distance_m + v_appr * cfg.trigger_reaction_s
    d_accel = v_appr**2 / (2 * cfg.accel_mps2)
    s0 = leader_rear - (d_accel + v_appr * cfg.cruise_s + d_trigger)
    dt = cfg.sim_dt_s
    t, s, v, a = 0.0, s0, 0.0, 0.0
    phase = 'stand'
    trigger_t = brake_t = stop_t = math.nan
    trigger_gap = math.nan
    cruise_torque = 0.0
    ts, ss, vs, as_, brk = [], [], [], [], []
    while True:
        gap = leader_rear - s
        if phase == 'stand' and t >= cfg.stand_before_s:
            phase = 'accel'
        if phase == 'accel':
            # Service acceleration, easing into the approach speed over ~1 s.
            a = min(cfg.accel_mps2, max(v_appr - v, 0.0) / 1.0)
            if v_appr - v < 0.01:
                phase, a = 'cruise', 0.0
        elif phase == 'cruise':
            a = 0.0
            cruise_torque = (tram.resistance_n_per_kg * tram.mass_kg
                             + tram.resistance_n_per_mps * v) * tram.wheel_radius_m
            if math.isnan(trigger_t) and gap < 3.0 * d_trigger:
                d_br = predict_braking(v, tram).stopping_distance_m
                if d_br + v * cfg.trigger_reaction_s >= gap:
                    trigger_t, trigger_gap = t, gap
            if not math.isnan(trigger_t) and t >= trigger_t + run.driver_reaction_s - 1e-9:
                phase, brake_t = 'brake', t
        if phase == 'brake':
            torque = torque_after(t - brake_t, cruise_torque, tram.brake_torque_nm, tram)
            a = quasi_static_accel(v, torque, tram)
        ts.append(t)
        ss.append(s)
        vs.append(v)
        as_.append(a)
        brk.append(phase in ('brake', 'stopped'))
        if phase == 'stopped' and t >= stop_t + cfg.stand_after_s:
            break
        v_new = v + a * dt
        if phase == 'brake' and v_new <= 0.0:
            frac = v / (v - v_new)
            s += 0.5 * v * frac * dt
            v, a, phase, stop_t = 0.0, 0.0, 'stopped', t + frac * dt
        else:
            s += 0.5 * (v + v_new) * dt
            v = v_new
        if phase == 'stopped':
            a = 0.0
        t = round(t + dt, 9)
        if t > 600.0:
            raise RuntimeError(f'{run.name}: the scenario did not end')
    truth = {'t': np.array(ts), 's': np.array(ss), 'v': np.array(vs), 'a': np.array(as_),
             'braking': np.array(brk)}
    return truth, RunTruth(trigger_t, brake_t, stop_t, trigger_gap, leader_rear - s, v_appr)


def _wheel_slip(t: np.ndarray, truth: dict[str, np.ndarray], cfg: ScenarioConfig) -> np.ndarray:
    """Tachograph over-reading: a triangular spike in the middle of the acceleration."""
    accelerating = truth['t'][truth['a'] > 0.5 * cfg.accel_mps2]
    centre = 0.5 * (accelerating[0] + accelerating[-1]) if accelerating.size else -1e9
    half = 0.5 * cfg.slip_duration_s
    return cfg.slip_peak_mps * np.clip(1.0 - np.abs(t - centre) / half, 0.0, None)


def generate(run: FieldRun, out_dir: str | Path, cfg: ScenarioConfig = ScenarioConfig(),
             tram: TramType | None = None, track_map: TrackMap | None = None) -> tuple[Path, RunTruth]:
    """Write one field run as an MCAP bag; return its path and its true key numbers."""
    tram = tram or TramType.from_yaml(default_tram_type_file())
    track_map = track_map or TrackMap.from_geojson_file(default_map_path())
    rng = np.random.default_rng(run.seed)
    truth, key = simulate(run, cfg, tram)
    t_end = truth['t'][-1]
    ns = cfg.namespace
    t0 = cfg.start_unix_s

    def at(t: float) -> int:
        return int(round(t / cfg.sim_dt_s))

    def stamp_ns(t: float) -> int:
        return int(round((t0 + t) * 1e9))

    msgs: list[tuple[str, int, Any]] = []
    # GNSS and IMU at 10 Hz, truth at 10 Hz.
    for k in range(int(t_end / 0.1) + 1):
        t = round(k * 0.1, 9)
        i = at(t)
        x, y, _ = track_map.xy_at(cfg.track_id, truth['s'][i] - cfg.antenna_offset_m)
        x += rng.normal(0.0, cfg.gnss_std_m)
        y += rng.normal(0.0, cfg.gnss_std_m)
        lat, lon = track_map.to_latlon(x, y)
        msgs.append((f'{ns}/gnss/fix', stamp_ns(t), sensors.gnss_fix(t0 + t, lat, lon, cfg.gnss_std_m, 230.0)))
        accel = truth['a'][i] + rng.normal(0.0, cfg.imu_std_mps2)
        msgs.append((f'{ns}/imu/data', stamp_ns(t), sensors.imu_accel(t0 + t, accel, cfg.imu_std_mps2)))
        gap = cfg.leader_front_s_m - cfg.leader_length_m - truth['s'][i]
        msgs.append((f'{ns}/truth/state', stamp_ns(t), sensors.ground_truth(
            t0 + t, cfg.track_id, truth['s'][i], truth['v'][i], truth['a'][i], gap,
            warning_condition=t >= key.trigger_t - 1e-9, braking=truth['braking'][i])))
    # Tachograph at 2 Hz: a stopped wheel reads exactly 0.
    tacho_t = np.round(np.arange(0.0, t_end + 1e-9, 0.5), 9)
    slip = _wheel_slip(tacho_t, truth, cfg)
    for t, extra in zip(tacho_t, slip, strict=True):
        v = truth['v'][at(t)]
        reading = 0.0 if v == 0.0 else max(0.0, v + extra + rng.normal(0.0, cfg.tacho_std_mps))
        msgs.append((f'{ns}/tacho/twist', stamp_ns(t), sensors.tacho_speed(t0 + t, reading)))
    # The stationary leader's CAMs at 1 Hz (T_GenCamMax), not aligned with the sensors.
    point = track_map.point_at(cfg.track_id, cfg.leader_front_s_m)
    lx, ly, _ = track_map.xy_at(cfg.track_id, cfg.leader_front_s_m)
    for t in np.round(np.arange(0.37, t_end, 1.0), 9):
        x = lx + rng.normal(0.0, cfg.leader_position_std_m)
        y = ly + rng.normal(0.0, cfg.leader_position_std_m)
        lat, lon = track_map.to_latlon(x, y)
        cam = sensors.tram_cam(t0 + t, cfg.leader_id, lat, lon, point.heading_deg, 0.0, cfg.leader_length_m,
                               cfg.leader_width_m, position_confidence_m=2.0 * cfg.leader_position_std_m,
                               speed_confidence_mps=0.02, altitude_m=230.0)
        msgs.append((ros.RADIO_FRAME_TOPIC, stamp_ns(t), sensors.cam_frame(cam)))
    msgs.sort(key=lambda m: m[1])  # stable: same-time messages keep their order
    out = Path(out_dir) / run.bag_name
    out.parent.mkdir(parents=True, exist_ok=True)
    write_bag(out, msgs)
    return out, key


def generate_leader(run: FieldRun, out_dir: str | Path, cfg: ScenarioConfig = ScenarioConfig(),
                    track_map: TrackMap | None = None, namespace: str = '/tram_2') -> Path:
    """The standing leader's own sensors during a field run (same start time and length), for
    running its graph too: GNSS at its antenna with the follower's noise, tachograph 0, IMU."""
    track_map = track_map or TrackMap.from_geojson_file(default_map_path())
    tram = TramType.from_yaml(default_tram_type_file())
    truth, _ = simulate(run, cfg, tram)
    rng = np.random.default_rng(run.seed + 1)
    t0 = cfg.start_unix_s
    msgs: list[tuple[str, int, Any]] = []
    ax, ay, _ = track_map.xy_at(cfg.track_id, cfg.leader_front_s_m - cfg.antenna_offset_m)
    for k in range(int(truth['t'][-1] / 0.1) + 1):
        t = round(k * 0.1, 9)
        ns_t = int(round((t0 + t) * 1e9))
        lat, lon = track_map.to_latlon(ax + rng.normal(0.0, cfg.gnss_std_m), ay + rng.normal(0.0, cfg.gnss_std_m))
        msgs.append((f'{namespace}/gnss/fix', ns_t, sensors.gnss_fix(t0 + t, lat, lon, cfg.gnss_std_m, 230.0)))
        msgs.append((f'{namespace}/imu/data', ns_t, sensors.imu_accel(
            t0 + t, rng.normal(0.0, cfg.imu_std_mps2), cfg.imu_std_mps2)))
        if k % 5 == 0:
            msgs.append((f'{namespace}/tacho/twist', ns_t, sensors.tacho_speed(t0 + t, 0.0)))
    out = Path(out_dir) / f'{run.bag_name}_leader'
    write_bag(out, msgs)
    return out


def main(args: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--out', default='bags', help='output directory (default: bags)')
    parser.add_argument('--run', action='append', help='only these runs (names); default: all')
    ns = parser.parse_args(args)
    for run in FIELD_RUNS:
        if ns.run and run.name not in ns.run:
            continue
        path, key = generate(run, ns.out)
        print(f'{path}: approach {key.approach_mps * 3.6:.1f} km/h, warning condition true at '
              f'{key.trigger_t:.2f} s (true gap {key.trigger_gap_m:.2f} m), braking at '
              f'{key.brake_t:.2f} s, stop at {key.stop_t:.2f} s, final gap {key.final_gap_m:+.2f} m')


if __name__ == '__main__':
    main()
