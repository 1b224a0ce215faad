"""Track-position estimator: sensor checks + map projection + the paper's filter.

Measurements are checked when they arrive (NaN, range, stamp order, distance
from the track), buffered, and fused in time order when :meth:`process` is
called; measurements that share a stamp form one filter step with H and R
reduced to what is present. Every rejection is counted by reason.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, NamedTuple

import numpy as np

from rcas_common.checks import require

from rcas_common.track_map import RUNNING_SIDES, TrackMap
from rcas_estimator import kalman
from rcas_estimator.kalman import FilterConfig, FilterState, Measurement

GNSS, SPEED, ACCEL, YAW = 'gnss', 'speed', 'accel', 'yaw_rate'
GRAVITY_MPS2 = 9.80665
# a tram in a 20 m curve at 8 m/s turns at 0.4 rad/s; beyond 2 a reading is not of the tram
MAX_YAW_RATE_RPS = 2.0


class Fix(NamedTuple):
    """A GNSS fix in the map's metric CRS with its horizontal covariance.

    ``cov`` is (east-east, east-north, north-north) in m^2, as a receiver reports
    it (sensor_msgs/NavSatFix, ENU), floored at ``min_fix_std_m``; None where the
    receiver gives none, and then ``var_s`` of Table I stands for both axes.
    """

    x: float
    y: float
    cov: tuple[float, float, float] | None = None

    def variance_along(self, ux: float, uy: float, default: float) -> float:
        """Variance of the fix along a unit direction (ux, uy) of the map."""
        if self.cov is None:
            return default
        ee, en, nn = self.cov
        return ux * ux * ee + 2.0 * ux * uy * en + uy * uy * nn

    def mean_variance(self, default: float) -> float:
        """The per-axis variance of the fix averaged over east and north (half the trace)."""
        return default if self.cov is None else 0.5 * (self.cov[0] + self.cov[2])


def widened(st: FilterState, x: np.ndarray) -> np.ndarray:
    """P of a state moved from st.x to x by a bound: each component's variance grows by the
    square of its move, so the filter does not claim to know a value it was just forced to
    (a tachograph that disagrees would otherwise stay gated out)."""
    P = st.P.copy()
    d = x - st.x
    P[np.diag_indices(len(d))] += d * d
    return P


def log_normal_cdf(z: float) -> float:
    """log P(N(0, 1) <= z), floored at -50 (one hypothesis' evidence never outweighs all)."""
    return max(math.log(max(0.5 * math.erfc(-z / math.sqrt(2.0)), 1e-300)), -50.0)


class EstimatorError(ValueError):
    """Invalid estimator configuration."""


def running_side_message(side: str) -> str:
    """Why ``side`` is not a running side (the config's check and the node's refusal)."""
    return f"running_side must be one of {RUNNING_SIDES} or '' (unknown), got {side!r}"


def unknown_track_message(track_map: TrackMap, track_id: str, shown: int = 20) -> str:
    """Why a start track is refused: the parameter, the id, and the ids the map has."""
    ids = sorted(track_map.tracks)
    more = f' and {len(ids) - shown} more' if len(ids) > shown else ''
    return (f'estimator.track_id {track_id!r} is not a track of the map ({len(ids)} tracks: '
            f'{", ".join(ids[:shown])}{more}); leave it empty to find the track from the fixes')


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
        max_speed_std_mps: Nor when that of v exceeds this: a fresh start without
            a tachograph knows its place before its speed, and a speed guessed
            +-5 m/s widens every gap by tens of metres (a warning from garbage).
            GNSS alone holds about 2.1 m/s (Table I's q); a start is below 3 m/s
            after 1.4-1.8 s.
        gnss_timeout_s: Without a GNSS fix for longer, the status says so.
        max_speed_mps: Tachograph readings above this are out of range; the
            estimated speed is held within it (plus ``speed_margin_mps``).
        max_accel_mps2: IMU readings beyond +-this are out of range.
        speed_margin_mps: Margin of the speed bound over ``max_speed_mps``; also
            how fast the estimate may run backwards (a tram does not reverse in
            service; noise at a standstill does).
        max_tram_accel_mps2: Bound of the estimated |a|: a tram's traction gives
            about 1.5 m/s^2 and an emergency brake with track brakes about 3.
        max_dead_reckoning_s: Without a position fix for longer, dead reckoning
            ends: the estimate is dropped and starts again from the next fixes.
        min_fix_std_m: Floor of a receiver's reported standard deviation (the
            map's own error and the antenna's place are never better).
        imu_gravity_compensated: True when the IMU driver already removed
            gravity from linear_acceleration (REP 145: it includes it).
        standstill_speed_std_mps: A tachograph counts wheel pulses: two readings of 0 in a
            row say the tram stands, to the pulse resolution, and are weighed with this
            standard deviation instead of var_v's (0: as any reading, the paper). A
            standing tram's estimate otherwise wanders +-0.15 m/s on the GNSS noise (city,
            1 sigma), and its CAM tells every other tram it moves.
        running_side: 'right' or 'left' when trams run on that side of a double-track
            street, so each of its two tracks is driven one way (the map's
            ``running_directions``); '' when nothing is known. Between two parallel
            tracks 3.5-4 m apart a receiver whose error leans one way for a minute
            cannot tell them apart; this knowledge can.
    """

    filter: FilterConfig = field(default_factory=FilterConfig)
    track_id: str = ''
    direction: int = 1
    antenna_offset_m: float = 0.0
    max_offtrack_m: float = 25.0
    max_position_std_m: float = 10.0
    max_speed_std_mps: float = 3.0
    gnss_timeout_s: float = 2.0
    max_speed_mps: float = 30.0
    max_accel_mps2: float = 6.0
    speed_margin_mps: float = 2.0
    max_tram_accel_mps2: float = 4.0
    max_dead_reckoning_s: float = 120.0
    min_fix_std_m: float = 0.02
    imu_gravity_compensated: bool = False
    standstill_speed_std_mps: float = 0.0
    running_side: str = ''

    def __post_init__(self) -> None:
        if self.direction not in (1, -1):
            raise EstimatorError(f'direction must be +1 or -1, got {self.direction}')
        if self.running_side and self.running_side not in RUNNING_SIDES:
            raise EstimatorError(running_side_message(self.running_side))
        require(self, ('max_offtrack_m', 'max_position_std_m', 'max_speed_std_mps', 'gnss_timeout_s', 'max_speed_mps',
                       'max_accel_mps2', 'speed_margin_mps', 'max_tram_accel_mps2',
                       'max_dead_reckoning_s', 'min_fix_std_m'), EstimatorError)
        require(self, ('standstill_speed_std_mps',), EstimatorError, allow_zero=True)


def config_from_params(p: Mapping[str, Any]) -> EstimatorConfig:
    """The configuration from the estimator node's parameters (the node's declared values, or
    a tram's parameter file: keys it does not give keep the defaults)."""
    d, f = EstimatorConfig(), FilterConfig()
    return EstimatorConfig(
        filter=FilterConfig(q=p.get('q', f.q), var_s=p.get('var_s', f.var_s), var_v=p.get('var_v', f.var_v),
                            var_a=p.get('var_a', f.var_a)),
        track_id=p.get('track_id', d.track_id), direction=p.get('driving_direction', d.direction),
        antenna_offset_m=p.get('antenna_offset_m', d.antenna_offset_m),
        max_offtrack_m=p.get('max_offtrack_m', d.max_offtrack_m),
        max_position_std_m=p.get('max_position_std_m', d.max_position_std_m),
        max_speed_std_mps=p.get('max_speed_std_mps', d.max_speed_std_mps),
        gnss_timeout_s=p.get('gnss_timeout_s', d.gnss_timeout_s),
        max_speed_mps=p.get('max_speed_mps', d.max_speed_mps),
        max_tram_accel_mps2=p.get('max_tram_accel_mps2', d.max_tram_accel_mps2),
        max_dead_reckoning_s=p.get('max_dead_reckoning_s', d.max_dead_reckoning_s),
        min_fix_std_m=p.get('min_fix_std_m', d.min_fix_std_m),
        imu_gravity_compensated=p.get('imu_gravity_compensated', d.imu_gravity_compensated),
        standstill_speed_std_mps=p.get('standstill_speed_std_mps', d.standstill_speed_std_mps),
        running_side=p.get('running_side', d.running_side))


class Place(NamedTuple):
    """A place where hypotheses put the tram's front, with their share of the weight."""

    track_id: str
    s_m: float
    direction: int
    probability: float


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
    branch_probability: float = 1.0  # share of the hypotheses at the best one's place (1: no competing track)
    hypotheses: int = 1
    alternatives: tuple[Place, ...] = ()  # the other places the hypotheses put the tram, most probable first

    @property
    def position_std_m(self) -> float:
        return math.sqrt(self.covariance[0])


class TrackEstimator:
    """Sensor fusion on one track of a :class:`TrackMap`."""

    def __init__(self, track_map: TrackMap, config: EstimatorConfig) -> None:
        if config.track_id and config.track_id not in track_map.tracks:
            raise EstimatorError(unknown_track_message(track_map, config.track_id))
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
        self.counters: Counter[str] = Counter()   # events worth a line in /diagnostics
        self._grades: dict[tuple[str, int, int], float | None] = {}

    # -- input -------------------------------------------------------------------

    def add_gnss(self, t: float, lat_deg: float, lon_deg: float, has_fix: bool = True,
                 covariance: tuple[float, float, float] | None = None) -> str | None:
        """Offer a GNSS fix; returns the rejection reason, or None if accepted.

        Args:
            t: Stamp of the fix, s.
            lat_deg: WGS84 latitude.
            lon_deg: WGS84 longitude.
            has_fix: False for a receiver's NO_FIX (the position is then ignored).
            covariance: The receiver's horizontal covariance (east-east,
                east-north, north-north) in m^2, or None where it gives none.
        """
        if not has_fix:
            return self._reject(GNSS, 'no fix')
        if not (math.isfinite(lat_deg) and math.isfinite(lon_deg)):
            return self._reject(GNSS, 'NaN position')
        if abs(lat_deg) > 90.0 or abs(lon_deg) > 180.0:
            return self._reject(GNSS, 'position out of WGS84 range')
        reason = self._check_stamp(GNSS, t)
        if reason:
            return reason
        if covariance is not None:
            ee, en, nn = covariance
            if not (all(math.isfinite(c) for c in covariance) and ee >= 0.0 and nn >= 0.0
                    and en * en <= ee * nn * (1.0 + 1e-9)):
                return self._reject(GNSS, 'covariance not finite or not positive semi-definite')
            floor = self.config.min_fix_std_m ** 2
            covariance = (max(ee, floor), en, max(nn, floor))
        x, y = self.map.to_xy(lat_deg, lon_deg)
        value = self._gnss_value(Fix(x, y, covariance))
        if isinstance(value, str):
            return self._reject(GNSS, value)
        return self._accept(GNSS, t, value)

    def _gnss_value(self, fix: Fix) -> object:
        """The fix as a measurement (here: s of the front and its variance), or why it cannot be used."""
        proj = self.map.project_xy(fix.x, fix.y, [self.track_id] if self.track_id else None)
        if proj.distance_m > self.config.max_offtrack_m:
            self.nearest_rejected_m = proj.distance_m
            return f'fix {proj.distance_m:.0f} m off the track'
        if not self.track_id:
            self.track_id = proj.track_id
        var = max(fix.variance_along(proj.ux, proj.uy, self.config.filter.var_s), self.config.min_fix_std_m ** 2)
        return proj.s_m + self.config.direction * self.config.antenna_offset_m, var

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

    def add_accel(self, t: float, accel_mps2: float, pitch_sin: float | None = None) -> str | None:
        """Offer an IMU longitudinal acceleration (m/s^2, positive forward).

        Args:
            t: Stamp, s.
            accel_mps2: linear_acceleration.x, gravity included unless the config
                says the driver compensated it (REP 145).
            pitch_sin: Sine of the IMU's pitch (nose up > 0) where the driver gives
                its orientation; None: gravity is taken from the map's grade.
        """
        if not math.isfinite(accel_mps2):
            return self._reject(ACCEL, 'NaN acceleration')
        if abs(accel_mps2) > self.config.max_accel_mps2:
            return self._reject(ACCEL, 'acceleration out of range')
        if pitch_sin is not None and not (math.isfinite(pitch_sin) and abs(pitch_sin) <= 0.3):
            return self._reject(ACCEL, 'orientation not finite or pitched beyond 17 degrees')
        reason = self._check_stamp(ACCEL, t)
        if reason:
            return reason
        return self._accept(ACCEL, t, (accel_mps2, pitch_sin))

    def add_yaw_rate(self, t: float, rate_rps: float, variance: float | None = None) -> str | None:
        """Offer the IMU's yaw rate (angular_velocity.z, rad/s, counter-clockwise seen from
        above: REP 103), with its variance where the driver gives one.

        On one track it says nothing; on a network the heading it integrates tells the
        legs of a switch apart where GNSS cannot (:class:`NetworkEstimator`).
        """
        if not math.isfinite(rate_rps) or (variance is not None and not math.isfinite(variance)):
            return self._reject(YAW, 'NaN yaw rate')
        if abs(rate_rps) > MAX_YAW_RATE_RPS:
            return self._reject(YAW, 'yaw rate out of range')
        reason = self._check_stamp(YAW, t)
        if reason:
            return reason
        return self._accept(YAW, t, (rate_rps, variance if variance is not None and variance > 0.0 else None))

    def _own_accel(self, value: tuple[float, float | None], track_id: str, s_m: float, direction: int) -> float:
        """The tram's own acceleration from an IMU reading: gravity removed by the IMU's
        pitch where known, else by the map's grade at the estimated position (on a
        4 % down-grade an uncompensated accelerometer reads 0.39 m/s^2 of braking)."""
        accel, pitch_sin = value
        if self.config.imu_gravity_compensated:
            return accel
        if pitch_sin is None:
            grade = self._grade(track_id, s_m, direction) if track_id else None
            if grade is None:
                self.gravity_from = 'none (flat map, no orientation)'
                return accel
            self.gravity_from = 'map grade'
            pitch_sin = grade / math.sqrt(1.0 + grade * grade)
        else:
            self.gravity_from = 'IMU orientation'
        return accel - GRAVITY_MPS2 * pitch_sin

    gravity_from = 'none yet'

    def _grade(self, track_id: str, s_m: float, direction: int) -> float | None:
        """The map's grade, looked up once per metre of track (every hypothesis asks at 10 Hz)."""
        key = (track_id, int(s_m), direction)
        if key not in self._grades:
            if len(self._grades) > 4096:
                self._grades.clear()
            self._grades[key] = self.map.grade_at(track_id, s_m, direction)
        return self._grades[key]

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
        if self._tracking() and until_t - self._last_fix_t > self.config.max_dead_reckoning_s:
            self.counters['dead reckoning ended'] += 1
            self._lose(f'dead reckoning ended: no position fix for {until_t - self._last_fix_t:.0f} s '
                       f'(max_dead_reckoning_s {self.config.max_dead_reckoning_s:.0f} s); '
                       'starting again from the next GNSS fixes')
        return steps

    lost_reason = ''
    nearest_rejected_m = math.nan     # distance to the track of the last fix refused as off it

    @property
    def no_estimate_reason(self) -> str:
        """Why :meth:`estimate` gives None: dead reckoning ended, every fix so far refused
        (saying why, and how far off the map they were), or no fix yet."""
        if self.lost_reason:
            return self.lost_reason
        refused = {k[len(GNSS) + 2:]: n for k, n in self.rejected.items() if k.startswith(f'{GNSS}: ')}
        if refused:
            total = sum(refused.values())
            reason = max(refused, key=refused.get)
            where = (f'; nearest track {self.nearest_rejected_m:.0f} m away'
                     if 'off' in reason and math.isfinite(self.nearest_rejected_m) else '')
            return f'no estimate: {total} GNSS fixes received, all refused ({reason}{where})'
        return 'no GNSS fix yet'

    def _tracking(self) -> bool:
        return self.state is not None

    def _lose(self, reason: str) -> None:
        self.state = None
        self.lost_reason = reason

    def _step(self, t: float, values: dict[str, object]) -> int:
        """One filter step with what was measured at t; returns the steps taken (0 or 1)."""
        cfg = self.config.filter
        if self.state is None:
            if GNSS not in values:
                return 0  # s is unknown until the first fix
            v0 = values.get(SPEED, self._latest_speed or 0.0)
            s0, _ = values[GNSS]
            a0 = self._own_accel(values[ACCEL], self.track_id, s0, self.config.direction) if ACCEL in values else 0.0
            self.state = kalman.initial_state(t, s0, v0, a0, cfg)
            self._last_fix_t = t
            self.lost_reason = ''
            return 1
        accel = None
        if ACCEL in values:
            accel = self._own_accel(values[ACCEL], self.track_id, self.state.s, self.config.direction)
        s_meas = None
        if GNSS in values:
            s_meas, var = values[GNSS]
            cfg = replace(cfg, var_s=var)
            self._last_fix_t = t
        if SPEED in values:
            cfg = replace(cfg, var_v=self._tacho_var(float(values[SPEED])))
        z = Measurement(s_meas, values.get(SPEED), accel)
        predicted = self._braked_to_a_stand(self.state, kalman.predict(self.state, t, cfg))
        self.state = self._bounded(kalman.update(predicted, z, cfg))
        return 1

    _last_fix_t = -math.inf
    _last_tacho = math.nan

    def _tacho_var(self, speed_mps: float) -> float:
        """The variance a tachograph reading is weighed with: var_v, or the standstill's
        when it and the reading before it are 0 (no wheel pulses). One zero alone may be
        a slow tram between pulses."""
        still = speed_mps == 0.0 and self._last_tacho == 0.0
        self._last_tacho = speed_mps
        std = self.config.standstill_speed_std_mps
        var = self.config.filter.var_v
        return min(var, std * std) if still and std > 0.0 else var

    def _braked_to_a_stand(self, before: FilterState, after: FilterState) -> FilterState:
        """A brake stops a tram; it does not drive it backwards. Where the model's own
        prediction takes a braking tram's speed through zero (v >= 0 before, < 0 after,
        decelerating), the tram stands: v = 0, a = 0. Without this the filter carried the
        braking on for the tachograph's half second: after a stop from 40 km/h the speed
        went to -0.73 m/s, and the braking node refused it (a DEGRADED alert). A reversal
        still shows, from the measurements: only the prediction is held."""
        if not (before.x[kalman.V] >= 0.0 > after.x[kalman.V] and after.x[kalman.A] < 0.0):
            return after
        self.counters['braked to a stand (speed held at 0)'] += 1
        x = after.x.copy()
        x[kalman.V] = 0.0
        x[kalman.A] = 0.0
        return FilterState(after.t, x, after.P)

    def _bounded(self, st: FilterState) -> FilterState:
        """The state held within what a tram can do: |v| and |a| bounded (dead reckoning
        must not extrapolate an acceleration for minutes), counted when it bites."""
        c = self.config
        v_lo, v_hi = -c.speed_margin_mps, c.max_speed_mps + c.speed_margin_mps
        a_hi = c.max_tram_accel_mps2
        if v_lo <= st.v <= v_hi and -a_hi <= st.a <= a_hi:
            return st
        self.counters['state bounded (speed or acceleration)'] += 1
        x = st.x.copy()
        x[kalman.V] = min(max(x[kalman.V], v_lo), v_hi)
        x[kalman.A] = min(max(x[kalman.A], -a_hi), a_hi)
        return FilterState(st.t, x, widened(st, x))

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
                  hypotheses: int = 1, alternatives: tuple[Place, ...] = ()) -> Estimate:
        """The published estimate of a filter state placed at (track, s): validity and status."""
        std = math.sqrt(max(st.P[0, 0], 0.0))
        problems = list(problems)
        if std > self.config.max_position_std_m:
            problems.insert(0, f'position uncertainty {std:.1f} m > {self.config.max_position_std_m:.1f} m')
        std_v = math.sqrt(max(st.P[1, 1], 0.0))
        if std_v > self.config.max_speed_std_mps:
            problems.append(f'speed not yet known: uncertainty {std_v:.1f} m/s > '
                            f'{self.config.max_speed_std_mps:.1f} m/s')
        notes = list(notes)
        if not problems and st.t - self._last_gnss_t > self.config.gnss_timeout_s:
            notes.append(f'dead reckoning: no GNSS fix for {st.t - self._last_gnss_t:.1f} s')
        point = self.map.point_at(track_id, s, direction)
        return Estimate(
            t=st.t, track_id=track_id, s_m=s, speed_mps=st.v, acceleration_mps2=st.a,
            covariance=tuple(np.asarray(st.P, dtype=float).ravel().tolist()),
            latitude_deg=point.latitude_deg, longitude_deg=point.longitude_deg,
            heading_deg=point.heading_deg, direction=direction, valid=not problems,
            status='; '.join(problems + notes), branch_probability=branch_probability,
            hypotheses=hypotheses, alternatives=alternatives)
