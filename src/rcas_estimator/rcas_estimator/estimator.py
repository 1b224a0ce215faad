"""Track-position estimator: sensor checks + map projection + the paper's filter.

Measurements are checked when they arrive (NaN, range, stamp order, distance
from the track), buffered, and fused in time order when :meth:`process` is
called; measurements that share a stamp form one filter step with H and R
reduced to what is present. Every rejection is counted by reason.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from rcas_common.checks import require

from rcas_common.track_map import TrackMap
from rcas_estimator import kalman
from rcas_estimator.kalman import FilterConfig, FilterState, Measurement

GNSS, SPEED, ACCEL = 'gnss', 'speed', 'accel'


class EstimatorError(ValueError):
    """Invalid estimator configuration."""


@dataclass(frozen=True)
class EstimatorConfig:
    """Estimator parameters besides the filter's own.

    Attributes:
        filter: Kalman filter parameters (Table I).
        track_id: Track to estimate on; '' means the track nearest the first fix.
        direction: +1 when the tram drives towards increasing s, -1 otherwise.
        antenna_offset_m: GNSS antenna distance behind the tram's front.
        max_offtrack_m: A fix farther than this from the track is rejected.
        max_position_std_m: The estimate is not valid when the standard
            deviation of s exceeds this.
        gnss_timeout_s: Without a GNSS fix for longer, the status says so.
        max_speed_mps: Tachograph readings above this are out of range.
        max_accel_mps2: IMU readings beyond +-this are out of range.
    """

    filter: FilterConfig = field(default_factory=FilterConfig)
    track_id: str = ''
    direction: int = 1
    antenna_offset_m: float = 0.0
    max_offtrack_m: float = 25.0
    max_position_std_m: float = 10.0
    gnss_timeout_s: float = 2.0
    max_speed_mps: float = 30.0
    max_accel_mps2: float = 6.0

    def __post_init__(self) -> None:
        if self.direction not in (1, -1):
            raise EstimatorError(f'direction must be +1 or -1, got {self.direction}')
        require(self, ('max_offtrack_m', 'max_position_std_m', 'gnss_timeout_s', 'max_speed_mps',
                       'max_accel_mps2'), EstimatorError)


@dataclass(frozen=True)
class Estimate:
    """The published estimate: filter state at t, placed on the map."""

    t: float
    track_id: str
    s_m: float
    speed_mps: float
    acceleration_mps2: float
    covariance: tuple[float, ...]  # row-major 3x3 of [s, v, a]
    latitude_deg: float
    longitude_deg: float
    heading_deg: float  # driving direction
    direction: int
    valid: bool
    status: str
    branch_probability: float = 1.0  # share of the best hypothesis (1: no competing branch)
    hypotheses: int = 1

    @property
    def position_std_m(self) -> float:
        return math.sqrt(self.covariance[0])


class TrackEstimator:
    """Sensor fusion on one track of a :class:`TrackMap`."""

    def __init__(self, track_map: TrackMap, config: EstimatorConfig) -> None:
        if config.track_id and config.track_id not in track_map.tracks:
            raise EstimatorError(f'track {config.track_id!r} is not in the map '
                                 f'(it has {sorted(track_map.tracks)[:5]}...)')
        self.map = track_map
        self.config = config
        self.track_id = config.track_id
        self.state: FilterState | None = None
        self.accepted: Counter[str] = Counter()
        self.rejected: Counter[str] = Counter()
        self._pending: list[tuple[float, str, object]] = []
        self._last_stamp: dict[str, float] = {}
        self._last_gnss_t = -math.inf
        self._latest_speed: float | None = None

    # -- input -------------------------------------------------------------------

    def add_gnss(self, t: float, lat_deg: float, lon_deg: float, has_fix: bool = True) -> str | None:
        """Offer a GNSS fix; returns the rejection reason, or None if accepted."""
        if not has_fix:
            return self._reject(GNSS, 'no fix')
        if not (math.isfinite(lat_deg) and math.isfinite(lon_deg)):
            return self._reject(GNSS, 'NaN position')
        if abs(lat_deg) > 90.0 or abs(lon_deg) > 180.0:
            return self._reject(GNSS, 'position out of WGS84 range')
        reason = self._check_stamp(GNSS, t)
        if reason:
            return reason
        value = self._gnss_value(lat_deg, lon_deg)
        if isinstance(value, str):
            return self._reject(GNSS, value)
        return self._accept(GNSS, t, value)

    def _gnss_value(self, lat_deg: float, lon_deg: float) -> float | str:
        """The fix as a measurement of s (the front), or why it cannot be used."""
        proj = self.map.project(lat_deg, lon_deg, [self.track_id] if self.track_id else None)
        if proj.distance_m > self.config.max_offtrack_m:
            return f'fix {proj.distance_m:.0f} m off the track'
        if not self.track_id:
            self.track_id = proj.track_id
        return proj.s_m + self.config.direction * self.config.antenna_offset_m

    def add_speed(self, t: float, speed_mps: float) -> str | None:
        """Offer a tachograph speed (magnitude, m/s)."""
        if not math.isfinite(speed_mps):
            return self._reject(SPEED, 'NaN speed')
        if speed_mps < 0.0:
            return self._reject(SPEED, 'negative speed')
        if speed_mps > self.config.max_speed_mps:
            return self._reject(SPEED, 'speed out of range')
        reason = self._check_stamp(SPEED, t)
        if reason:
            return reason
        self._latest_speed = speed_mps
        return self._accept(SPEED, t, speed_mps)

    def add_accel(self, t: float, accel_mps2: float) -> str | None:
        """Offer an IMU longitudinal acceleration (m/s^2, positive forward)."""
        if not math.isfinite(accel_mps2):
            return self._reject(ACCEL, 'NaN acceleration')
        if abs(accel_mps2) > self.config.max_accel_mps2:
            return self._reject(ACCEL, 'acceleration out of range')
        reason = self._check_stamp(ACCEL, t)
        if reason:
            return reason
        return self._accept(ACCEL, t, accel_mps2)

    def _check_stamp(self, sensor: str, t: float) -> str | None:
        if not math.isfinite(t):
            return self._reject(sensor, 'invalid stamp')
        if t <= self._last_stamp.get(sensor, -math.inf):
            return self._reject(sensor, 'stamp not newer than the previous message')
        if t < self._filter_time():
            return self._reject(sensor, 'stamp older than the estimate')
        return None

    def _filter_time(self) -> float:
        return self.state.t if self.state is not None else -math.inf

    def _accept(self, sensor: str, t: float, value: object) -> None:
        self._last_stamp[sensor] = t
        self._pending.append((t, sensor, value))
        self.accepted[sensor] += 1
        return None

    def _reject(self, sensor: str, reason: str) -> str:
        self.rejected[f'{sensor}: {reason}'] += 1
        return reason

    # -- fusion ------------------------------------------------------------------

    def process(self, until_t: float) -> int:
        """Fuse the buffered measurements stamped at or before until_t.

        Returns:
            The number of filter steps taken.
        """
        ready = sorted((m for m in self._pending if m[0] <= until_t), key=lambda m: (m[0], m[1]))
        self._pending = [m for m in self._pending if m[0] > until_t]
        steps = 0
        i = 0
        while i < len(ready):
            t = ready[i][0]
            values: dict[str, object] = {}
            while i < len(ready) and ready[i][0] == t:
                values[ready[i][1]] = ready[i][2]
                i += 1
            if GNSS in values:
                self._last_gnss_t = t
            steps += self._step(t, values)
        return steps

    def _step(self, t: float, values: dict[str, object]) -> int:
        """One filter step with what was measured at t; returns the steps taken (0 or 1)."""
        if self.state is None:
            if GNSS not in values:
                return 0  # s is unknown until the first fix
            v0 = values.get(SPEED, self._latest_speed or 0.0)
            self.state = kalman.initial_state(t, values[GNSS], v0, values.get(ACCEL, 0.0),
                                              self.config.filter)
            return 1
        z = Measurement(values.get(GNSS), values.get(SPEED), values.get(ACCEL))
        self.state = kalman.step(self.state, t, z, self.config.filter)
        return 1

    # -- output ------------------------------------------------------------------

    def estimate(self, t: float) -> Estimate | None:
        """The estimate predicted to t (the filter itself is not changed)."""
        if self.state is None:
            return None
        st = kalman.predict(self.state, max(t, self.state.t), self.config.filter)
        length = self.map.tracks[self.track_id].length_m
        off = []
        if not -self.config.max_offtrack_m <= st.s <= length + self.config.max_offtrack_m:
            off.append(f's = {st.s:.1f} m is off the end of track {self.track_id}')
        return self._estimate(st, self.track_id, st.s, self.config.direction, off)

    def _estimate(self, st: FilterState, track_id: str, s: float, direction: int,
                  problems: Sequence[str] = (), notes: Sequence[str] = (), branch_probability: float = 1.0,
                  hypotheses: int = 1) -> Estimate:
        """The published estimate of a filter state placed at (track, s): validity and status."""
        std = math.sqrt(max(st.P[0, 0], 0.0))
        problems = list(problems)
        if std > self.config.max_position_std_m:
            problems.insert(0, f'position uncertainty {std:.1f} m > {self.config.max_position_std_m:.1f} m')
        notes = list(notes)
        if not problems and st.t - self._last_gnss_t > self.config.gnss_timeout_s:
            notes.append(f'dead reckoning: no GNSS fix for {st.t - self._last_gnss_t:.1f} s')
        point = self.map.point_at(track_id, s, direction)
        return Estimate(
            t=st.t, track_id=track_id, s_m=s, speed_mps=st.v, acceleration_mps2=st.a,
            covariance=tuple(float(c) for c in np.asarray(st.P).ravel()),
            latitude_deg=point.latitude_deg, longitude_deg=point.longitude_deg,
            heading_deg=point.heading_deg, direction=direction, valid=not problems,
            status='; '.join(problems + notes), branch_probability=branch_probability,
            hypotheses=hypotheses)
