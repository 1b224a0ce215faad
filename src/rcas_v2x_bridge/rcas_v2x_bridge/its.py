"""ETSI ITS pieces of the bridge that need no radio: time, CAM generation rules, DENM events.

* ETSI time: TimestampIts is milliseconds since 2004-01-01T00:00:00 UTC
  *including* leap seconds; generationDeltaTime = TimestampIts mod 65536.
* CAM generation (EN 302 637-2 sec. 6.1.3): checked every T_CheckCamGen =
  100 ms; a CAM is due when heading changed > 4 deg, position > 4 m or speed >
  0.5 m/s since the last CAM, or when T_GenCam has elapsed. After a
  dynamics-triggered CAM, T_GenCam becomes the elapsed time for N_GenCam = 3
  CAMs, then returns to T_GenCamMax = 1000 ms.
* DENM events (EN 302 637-3): a new event gets a new actionID (originating
  station, sequence number + 1); updates keep it with a new referenceTime;
  the originator ends it with termination isCancellation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from rcas_common.track_map import heading_difference_deg

# Unix time of 2004-01-01T00:00:00 UTC and the leap seconds inserted since then.
ITS_EPOCH_UNIX_S = 1_072_915_200
LEAP_SECONDS_UNIX_S = (
    1_136_073_600,  # 2006-01-01 (after 2005-12-31 23:59:60)
    1_230_768_000,  # 2009-01-01
    1_341_100_800,  # 2012-07-01
    1_435_708_800,  # 2015-07-01
    1_483_228_800,  # 2017-01-01
)


EARTH_RADIUS_M = 6_371_000.0


def east_north_m(lat0_deg: float, lon0_deg: float, lat_deg: float, lon_deg: float) -> tuple[float, float]:
    """(east, north) metres of a position from a reference, in the local equirectangular
    view ETSI areas, certificate regions and CAM plausibility need (km wide, not more)."""
    return (math.radians(lon_deg - lon0_deg) * EARTH_RADIUS_M * math.cos(math.radians(lat0_deg)),
            math.radians(lat_deg - lat0_deg) * EARTH_RADIUS_M)


def timestamp_its_ms(unix_s: float) -> int:
    """TimestampIts (ms since 2004, leap seconds counted) of a Unix time."""
    leaps = sum(1 for leap in LEAP_SECONDS_UNIX_S if unix_s >= leap)
    return int(round((unix_s - ITS_EPOCH_UNIX_S + leaps) * 1000.0))


def generation_delta_time(unix_s: float) -> int:
    return timestamp_its_ms(unix_s) % 65536


@dataclass(frozen=True)
class Kinematics:
    """What the CAM rules compare: position in a local metric frame, heading, speed."""

    x_m: float
    y_m: float
    heading_deg: float
    speed_mps: float


@dataclass(frozen=True)
class CamRules:
    t_gen_cam_min_s: float = 0.1
    t_gen_cam_max_s: float = 1.0
    n_gen_cam: int = 3
    heading_delta_deg: float = 4.0
    position_delta_m: float = 4.0
    speed_delta_mps: float = 0.5
    t_gen_lf_min_s: float = 0.5     # low-frequency container at most this often


@dataclass(frozen=True)
class CamGenState:
    """Memory of the CAM generation: the last CAM sent and the current interval."""

    last_t: float = -math.inf
    last: Kinematics | None = None
    t_gen_cam_s: float = 1.0
    dynamic_left: int = 0


def cam_due(state: CamGenState, t: float, now: Kinematics,
            rules: CamRules = CamRules()) -> tuple[bool, CamGenState]:
    """Decide at a 100 ms check whether a CAM goes out; return the new state.

    Returns:
        (send, new_state). When send is True the caller sends a CAM for ``now``.
    """
    elapsed = t - state.last_t
    if state.last is None:
        return True, CamGenState(t, now, rules.t_gen_cam_max_s, 0)
    if elapsed < rules.t_gen_cam_min_s - 1e-9:
        return False, state
    dh = heading_difference_deg(now.heading_deg, state.last.heading_deg)
    dynamic = (
        (math.isfinite(dh) and dh > rules.heading_delta_deg)
        or math.hypot(now.x_m - state.last.x_m, now.y_m - state.last.y_m) > rules.position_delta_m
        or abs(now.speed_mps - state.last.speed_mps) > rules.speed_delta_mps
    )
    if dynamic:
        interval = min(max(elapsed, rules.t_gen_cam_min_s), rules.t_gen_cam_max_s)
        return True, CamGenState(t, now, interval, rules.n_gen_cam)
    if elapsed >= state.t_gen_cam_s - 1e-9:
        left = max(state.dynamic_left - 1, 0)
        interval = state.t_gen_cam_s if left > 0 else rules.t_gen_cam_max_s
        return True, CamGenState(t, now, interval, left)
    return False, state


def low_frequency_due(last_lf_t: float, t: float, rules: CamRules = CamRules()) -> bool:
    """Whether the CAM sent at t carries the low-frequency container (EN 302 637-2 6.1.3)."""
    return t - last_lf_t >= rules.t_gen_lf_min_s - 1e-9


@dataclass(frozen=True)
class DenmEvent:
    """One DENM event as the originator keeps it."""

    originating_station_id: int
    sequence_number: int
    detection_time: float
    reference_time: float
    cause_code: int
    sub_cause_code: int
    latitude_deg: float
    longitude_deg: float
    validity_duration_s: float
    transmission_interval_s: float
    terminated: bool = False
    last_sent: float = -math.inf


class DenmService:
    """The originator side of the DENM lifecycle: new, update, repeat, cancel."""

    def __init__(self, station_id: int, transmission_interval_s: float = 0.5) -> None:
        self.station_id = station_id
        self.interval = transmission_interval_s
        self.sequence = 0
        self.event: DenmEvent | None = None

    def request(self, t: float, active: bool, cause_code: int, sub_cause_code: int,
                lat: float, lon: float, validity_s: float) -> DenmEvent | None:
        """Apply a request; return the DENM to send now (None: nothing to send)."""
        ev = self.event
        if active:
            if ev is None or ev.terminated or t > ev.reference_time + ev.validity_duration_s:
                self.sequence = (self.sequence + 1) % 65536
                ev = DenmEvent(self.station_id, self.sequence, t, t, cause_code, sub_cause_code,
                               lat, lon, validity_s, self.interval)
            else:
                if t - ev.last_sent < self.interval:
                    # An update inside the interval refreshes the event without flooding the air.
                    self.event = replace(ev, reference_time=t, latitude_deg=lat, longitude_deg=lon)
                    return None
                ev = replace(ev, reference_time=t, latitude_deg=lat, longitude_deg=lon)
        else:
            if ev is None or ev.terminated:
                return None
            ev = replace(ev, reference_time=t, terminated=True)
        self.event = replace(ev, last_sent=t)
        return self.event

    def repeat(self, t: float) -> DenmEvent | None:
        """The repetition due at t, if any (until validity ends)."""
        ev = self.event
        if ev is None or ev.terminated or t - ev.last_sent < ev.transmission_interval_s - 1e-9:
            return None
        if t > ev.reference_time + ev.validity_duration_s:
            self.event = None
            return None
        self.event = replace(ev, last_sent=t)
        return self.event


def unix_s_from_timestamp_its(ms: int) -> float:
    """Unix time of a TimestampIts (the inverse of :func:`timestamp_its_ms`)."""
    t = ms / 1000.0 + ITS_EPOCH_UNIX_S
    # Each leap second inserted before t makes TimestampIts one second ahead of Unix time.
    for leap in LEAP_SECONDS_UNIX_S:
        if t - 1.0 >= leap:
            t -= 1.0
    return t


def generation_time_from_delta(delta: int, now_unix_s: float) -> float:
    """The generation time of a CAM whose generationDeltaTime is ``delta``, received at
    ``now_unix_s``: the time nearest ``now`` with that TimestampIts mod 65536."""
    now_ms = timestamp_its_ms(now_unix_s)
    offset = (delta - now_ms) % 65536
    if offset > 32768:
        offset -= 65536
    return unix_s_from_timestamp_its(now_ms + offset)
