"""One tram's RCAS in the simulation: the cores the nodes run, values in and values out.

Per tram, as its graph does it: the estimator core (``NetworkEstimator``, multiple
hypotheses) fuses its GNSS fixes, tachograph and IMU; the braking model predicts its
braking from the estimate (``predict_braking``: the bundled VarioLF, dry rails, the
paper's zero initial torque); the bridge's CAM generation rules (EN 302 637-2) decide
when a CAM of the estimate goes out and the UPER codec writes its real bytes; the
bytes another tram hears are decoded by the same codec and become an ``Other``; and the
collision decision (``decide``, its warning latch) judges them at each state. The
configuration is a tram's parameter file (``rcas_bringup/config/tram.yaml``), read by
the same functions the nodes use (``config_from_params``).

Left out, and why: message transport and signatures (the bytes are exchanged as they
are; forging is not simulated here), and the DENM (a head-on partner brakes on its own
warning in these runs). The braking prediction is remembered per speed to 0.01 m/s: the
same function, without recomputing it for every tram standing or cruising alike.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from rcas_braking.model import DRY, Adhesion, BrakingError, GradeProfile, TramType, braking_start_speed, predict_braking
from rcas_collision.decision import (
    Decision,
    DecisionConfig,
    Other,
    Own,
    RecentAcceleration,
    cam_sigmas,
    config_from_params,
    decide,
    latch_from_params,
)
from rcas_common.paths import share_file
from rcas_common.track_map import TrackMap
from rcas_estimator.estimator import Estimate, EstimatorConfig
from rcas_estimator.estimator import config_from_params as estimator_config
from rcas_estimator.network import NetworkConfig, NetworkEstimator
from rcas_v2x_bridge.cam_codec import CamFields, CodecError, decode_cam, encode_cam
from rcas_v2x_bridge.its import CamGenState, Kinematics, cam_due, generation_delta_time, generation_time_from_delta

STATION_TYPE_TRAM = 11     # ETSI StationType: tram
EPOCH_UNIX_S = 1_591_000_000.0   # simulated t = 0 as a UTC time: what CAMs are stamped with


def tram_params_file() -> Path:
    """The deployed tram's parameter file (rcas_bringup's), the nodes' own configuration."""
    return share_file('rcas_bringup', 'config/tram.yaml')


def node_params(path: str | Path, node: str) -> dict[str, Any]:
    """One node's parameters from a ROS 2 parameter file: its section over the common one."""
    data = yaml.safe_load(Path(path).read_text()) or {}
    out: dict[str, Any] = {}
    for key in ('/**', f'/**/{node}'):
        out.update((data.get(key) or {}).get('ros__parameters', {}))
    return out


@dataclass(frozen=True)
class ChainConfig:
    estimator: EstimatorConfig
    decision: DecisionConfig
    collision: Mapping[str, Any] = field(default_factory=dict)   # the latch's parameters
    tram: TramType | None = None
    adhesion: Adhesion = DRY
    length_m: float = 15.1
    width_m: float = 2.48
    output_step_s: float = 0.1
    network: NetworkConfig = NetworkConfig()   # the estimator's on the track graph (the node's defaults)

    @cached_property
    def braking_key(self) -> tuple:
        """What a braking prediction depends on: configurations that differ elsewhere (the
        estimator's, say) share their predictions."""
        return (self.tram, self.adhesion, self.output_step_s)

    @classmethod
    def from_file(cls, path: str | Path | None = None) -> ChainConfig:
        path = path or tram_params_file()
        est = node_params(path, 'estimator')
        col = node_params(path, 'collision')
        brk = node_params(path, 'braking')
        bridge = node_params(path, 'v2x_bridge')
        tram = TramType.from_yaml(brk.get('tram_type_file') or share_file('rcas_braking', 'config/varioLF.yaml'))
        adhesion = Adhesion(brk.get('adhesion_a', DRY.a), brk.get('adhesion_b', DRY.b),
                            brk.get('adhesion_c', DRY.c), brk.get('adhesion_d', DRY.d))
        return cls(estimator_config(est), config_from_params(col), dict(col), tram, adhesion,
                   bridge.get('vehicle_length_m', 15.1), bridge.get('vehicle_width_m', 2.48),
                   brk.get('output_step_s', 0.1))


class TramChain:
    """One tram's estimator, braking prediction, CAM service and collision decision."""

    def __init__(self, track_map: TrackMap, station_id: int, config: ChainConfig,
                 track_id: str, direction: int, epoch_unix_s: float = EPOCH_UNIX_S) -> None:
        from dataclasses import replace

        self.map = track_map
        self.epoch = epoch_unix_s
        self.station_id = station_id
        self.config = config
        self.estimator = NetworkEstimator(track_map, replace(config.estimator, track_id=track_id,
                                                             direction=direction), config.network)
        self.latch = latch_from_params(config.collision)
        self.accel = RecentAcceleration()
        self.others: dict[int, Other] = {}
        self.gen = CamGenState()
        self.last: Decision | None = None
        self.counts: dict[str, int] = {}

    # -- the estimator -----------------------------------------------------------------------

    def sense(self, t: float, fix: tuple[float, float, tuple[float, float, float] | None] | None,
              speed_mps: float | None, accel_mps2: float | None) -> Estimate | None:
        """This tick's readings in; the estimate at t out."""
        if accel_mps2 is not None:
            self.estimator.add_accel(t, accel_mps2)
        if speed_mps is not None:
            self.estimator.add_speed(t, speed_mps)
        if fix is not None:
            self.estimator.add_gnss(t, fix[0], fix[1], covariance=fix[2])
        self.estimator.process(t)
        return self.estimator.estimate(t)

    # -- the CAM service -------------------------------------------------------------------

    def cam(self, t: float, est: Estimate | None) -> bytes | None:
        """The bytes of a CAM of the estimate, when the generation rules say one is due."""
        if est is None or not est.valid:
            return None
        x, y = self.map.to_xy(est.latitude_deg, est.longitude_deg)
        send, self.gen = cam_due(self.gen, t, Kinematics(x, y, est.heading_deg, est.speed_mps))
        if not send:
            return None
        return encode_cam(CamFields(
            station_id=self.station_id, station_type=STATION_TYPE_TRAM,
            generation_delta_time=generation_delta_time(self.epoch + t),
            latitude_deg=est.latitude_deg, longitude_deg=est.longitude_deg,
            position_confidence_m=2.0 * math.sqrt(max(est.covariance[0], 0.0)),
            heading_deg=est.heading_deg, speed_mps=est.speed_mps,
            speed_confidence_mps=2.0 * math.sqrt(max(est.covariance[4], 0.0)),
            vehicle_length_m=self.config.length_m, vehicle_width_m=self.config.width_m,
            longitudinal_acceleration_mps2=est.acceleration_mps2))

    def hear(self, t: float, data: bytes) -> None:
        """A CAM's bytes received at t."""
        try:
            f = decode_cam(data)
        except CodecError:
            self.counts['malformed CAM'] = self.counts.get('malformed CAM', 0) + 1
            return
        if f.station_id == self.station_id:
            return
        pos_std, speed_std = cam_sigmas(f.position_confidence_m, f.speed_confidence_mps)
        self.others[f.station_id] = Other(
            f.station_id, generation_time_from_delta(f.generation_delta_time, self.epoch + t) - self.epoch,
            f.latitude_deg,
            f.longitude_deg, f.heading_deg, f.speed_mps, f.vehicle_length_m, f.longitudinal_acceleration_mps2,
            pos_std, speed_std)

    # -- braking and the decision ------------------------------------------------------------

    def judge(self, t: float, est: Estimate | None) -> Decision:
        if est is None:
            d = Decision(0, 0, False, 'no estimate yet')
            self.last = d
            return d
        speed_std = math.sqrt(max(est.covariance[4], 0.0)) if math.isfinite(est.covariance[4]) else 0.0
        accel_mean, accel_se = self.accel.add(t, est.acceleration_mps2)
        own = Own(t, est.track_id, est.s_m, est.speed_mps, est.direction or 1, est.valid, est.status,
                  est.branch_probability if est.hypotheses else 1.0, self.config.length_m,
                  math.sqrt(max(est.covariance[0], 0.0)), speed_std, accel_mean, accel_se,
                  tuple((a.track_id, a.s_m, a.direction, a.probability) for a in est.alternatives))
        valid, d_br, t_br, s_br = False, math.nan, None, None
        if est.valid:
            v0 = braking_start_speed(est.speed_mps, speed_std)
            try:
                d_br, t_br, s_br = self._braking(round(v0, 2))
                valid = True
            except BrakingError:
                self.counts['no braking prediction'] = self.counts.get('no braking prediction', 0) + 1
        d = decide(own, d_br, valid, list(self.others.values()), self.map, self.config.decision, t_br, s_br)
        d = self.latch.apply(t, d)
        self.last = d
        return d

    def _braking(self, v0: float) -> tuple[float, np.ndarray, np.ndarray]:
        return braking(self.config, v0)


_BRAKING: dict[tuple, tuple[float, np.ndarray, np.ndarray]] = {}


def braking(config: ChainConfig, v0: float) -> tuple[float, np.ndarray, np.ndarray]:
    """The braking model's prediction from v0 (flat track, zero initial torque, as the braking
    node by default): (stopping distance, t, s), remembered per braking model and speed."""
    key = (config.braking_key, v0)
    hit = _BRAKING.get(key)
    if hit is None:
        traj = predict_braking(v0, config.tram, config.adhesion, GradeProfile.constant(0.0), 0.0,
                               sample_dt=config.output_step_s)
        hit = (traj.stopping_distance_m, np.asarray(traj.t), np.asarray(traj.s))
        _BRAKING[key] = hit
    return hit
