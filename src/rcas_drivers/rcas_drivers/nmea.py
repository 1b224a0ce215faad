"""NMEA 0183 from a GNSS receiver -> position fixes with a status and a covariance. No ROS.

One epoch of a receiver is a burst of sentences with the same UTC time of day: GGA
(position, quality, HDOP), RMC (date, validity, speed, course), GST (the receiver's own
1-sigma errors of latitude, longitude and altitude) and VTG (speed, course). The
:class:`EpochAssembler` collects them and emits one :class:`GnssFix` per epoch: when the
epoch's GST has arrived (receivers send it after GGA), when the next epoch begins, or
``gst_wait_s`` after the GGA at the latest, so a receiver that sends no GST costs no delay.

Status from the GGA quality indicator (as sensor_msgs/NavSatStatus): RTK fixed (4) and
float (5) -> GBAS_FIX; DGPS (2) -> SBAS_FIX; GPS (1) and PPS (3) -> FIX; invalid (0),
dead reckoning (6), manual (7) and simulation (8) -> NO_FIX, which the estimator takes as
no fix at all (a receiver "fixing" from inertial drift in a tunnel says 6).

Covariance (ENU, m^2): from GST when the epoch has one (DIAGONAL_KNOWN); otherwise from
HDOP times a user equivalent range error per quality (APPROXIMATED): the 1-sigma range
error of a standalone GPS fix is taken as 4.0 m, 1.0 m with SBAS/DGPS, 0.5 m RTK float and
0.05 m RTK fixed (parameters of the driver). Per horizontal axis sigma = HDOP * UERE / sqrt(2);
vertical sigma = 2 * that (VDOP is not in GGA).
"""

from __future__ import annotations

import datetime as dt
import math
from dataclasses import dataclass, field

import pynmea2

# sensor_msgs/NavSatStatus and NavSatFix constants (kept here: this module imports no ROS)
STATUS_NO_FIX, STATUS_FIX, STATUS_SBAS_FIX, STATUS_GBAS_FIX = -1, 0, 1, 2
COVARIANCE_TYPE_APPROXIMATED, COVARIANCE_TYPE_DIAGONAL_KNOWN = 1, 2

QUALITY_STATUS = {0: STATUS_NO_FIX, 1: STATUS_FIX, 2: STATUS_SBAS_FIX, 3: STATUS_FIX, 4: STATUS_GBAS_FIX,
                  5: STATUS_GBAS_FIX, 6: STATUS_NO_FIX, 7: STATUS_NO_FIX, 8: STATUS_NO_FIX}
QUALITY_NAME = {0: 'invalid', 1: 'GPS', 2: 'DGPS', 3: 'PPS', 4: 'RTK fixed', 5: 'RTK float',
                6: 'dead reckoning', 7: 'manual', 8: 'simulation'}
KNOTS = 1852.0 / 3600.0


class NmeaError(ValueError):
    """A sentence that cannot be used; its message says why (counted by the driver)."""


@dataclass(frozen=True)
class UereTable:
    """1-sigma user equivalent range error [m] per quality, for HDOP-only covariances."""

    gps_m: float = 4.0
    dgps_m: float = 1.0
    rtk_float_m: float = 0.5
    rtk_fixed_m: float = 0.05

    def for_quality(self, quality: int) -> float:
        return {2: self.dgps_m, 4: self.rtk_fixed_m, 5: self.rtk_float_m}.get(quality, self.gps_m)


@dataclass(frozen=True)
class GnssFix:
    """One epoch of the receiver, ready for a sensor_msgs/NavSatFix."""

    t_unix: float                    # the epoch's UTC time (receiver clock), Unix seconds
    received_s: float                # system (wall) time the epoch's GGA arrived
    latitude_deg: float
    longitude_deg: float
    altitude_m: float                # above the ellipsoid (GGA altitude + geoid separation), NaN unknown
    quality: int
    status: int
    satellites: int
    hdop: float
    covariance: tuple[float, ...]    # 3x3 row-major, ENU [m^2]
    covariance_type: int
    speed_mps: float = math.nan      # RMC/VTG, NaN when the epoch had neither
    course_deg: float = math.nan

    @property
    def quality_name(self) -> str:
        return QUALITY_NAME.get(self.quality, f'quality {self.quality}')


def split_sentences(text: str) -> list[str]:
    """The sentences in one line read off the wire: binary bytes of another protocol (UBX,
    RTCM) before a '$' are dropped, and a sentence cut short by the next one stays a piece
    of its own, which the checksum then rejects."""
    return ['$' + piece.rstrip('\r\n') for piece in text.split('$')[1:]]


def parse(line: str) -> pynmea2.NMEASentence:
    """One sentence, checksum required; NmeaError says what is wrong with it."""
    text = line.strip()
    if not text.startswith('$'):
        raise NmeaError('not an NMEA sentence')
    try:
        return pynmea2.parse(text, check=True)
    except pynmea2.ChecksumError as exc:
        raise NmeaError('checksum missing' if 'missing' in str(exc.args[0]) else 'bad checksum') from None
    except pynmea2.SentenceTypeError:
        raise NmeaError('sentence type not handled') from None
    except (pynmea2.ParseError, ValueError, TypeError) as exc:
        raise NmeaError(f'malformed: {exc}') from None


def _seconds_of_day(t: dt.time | None) -> float:
    if t is None:
        raise NmeaError('truncated: no time')
    return t.hour * 3600 + t.minute * 60 + t.second + t.microsecond * 1e-6


def _number(value: str, what: str) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise NmeaError(f'truncated: no {what}') from None
    if not math.isfinite(x):
        raise NmeaError(f'{what} not finite')
    return x


@dataclass
class _Epoch:
    time_of_day: float
    gga: pynmea2.NMEASentence | None = None
    gga_wall_s: float = math.nan
    gst: pynmea2.NMEASentence | None = None
    speed_mps: float = math.nan
    course_deg: float = math.nan


@dataclass
class EpochAssembler:
    """Sentences in, fixes out; rejections counted by reason in ``rejected``.

    Attributes:
        uere: Range errors for covariances from HDOP.
        gst_wait_s: Wait this long after a GGA for its GST (only once the receiver has
            been seen to send GST).
        min_std_m: Floor of a GST standard deviation (RTK receivers report millimetres).
    """

    uere: UereTable = field(default_factory=UereTable)
    gst_wait_s: float = 0.15
    min_std_m: float = 0.01
    rejected: dict[str, int] = field(default_factory=dict)
    sentences: int = 0
    epoch: _Epoch | None = None
    date: dt.date | None = None          # from RMC; until then the system's UTC date
    last_t_unix: float = -math.inf
    sends_gst: bool = False

    def reject(self, reason: str) -> None:
        self.rejected[reason] = self.rejected.get(reason, 0) + 1

    def feed(self, line: str, wall_s: float) -> list[GnssFix]:
        """One line from the receiver at system time ``wall_s``: the fixes now complete."""
        self.sentences += 1
        try:
            msg = parse(line)
            return self._sentence(msg, wall_s)
        except NmeaError as exc:
            self.reject(str(exc).split(':')[0])
            return []

    def flush(self, wall_s: float) -> list[GnssFix]:
        """Emit an epoch whose GST is overdue (call it from a timer)."""
        e = self.epoch
        if e is not None and e.gga is not None and wall_s - e.gga_wall_s >= self.gst_wait_s:
            return self._emit()
        return []

    def _sentence(self, msg: pynmea2.NMEASentence, wall_s: float) -> list[GnssFix]:
        kind = msg.sentence_type
        if kind not in ('GGA', 'RMC', 'GST', 'VTG'):
            return []                                    # GSA, GSV, ...: nothing we use
        out: list[GnssFix] = []
        if kind == 'VTG':                                 # no time: belongs to the open epoch
            if self.epoch is not None and msg.spd_over_grnd_kmph not in (None, ''):
                self.epoch.speed_mps = _number(msg.spd_over_grnd_kmph, 'speed') / 3.6
            return out
        tod = _seconds_of_day(msg.timestamp)
        if self.epoch is not None and abs(tod - self.epoch.time_of_day) > 1e-6:
            out += self._emit()                           # a new epoch begins
        if self.epoch is None:
            self.epoch = _Epoch(tod)
        e = self.epoch
        if kind == 'RMC':
            if msg.datestamp is not None:
                self.date = msg.datestamp
            if msg.status == 'A' and msg.spd_over_grnd not in (None, ''):
                e.speed_mps = _number(msg.spd_over_grnd, 'speed') * KNOTS
                if msg.true_course not in (None, ''):
                    e.course_deg = _number(msg.true_course, 'course')
        elif kind == 'GGA':
            e.gga, e.gga_wall_s = msg, wall_s
            if not self.sends_gst:
                out += self._emit()                       # nothing more to wait for
        elif kind == 'GST':
            self.sends_gst = True
            e.gst = msg
            if e.gga is not None:
                out += self._emit()
        return out

    def _t_unix(self, time_of_day: float, wall_s: float) -> float:
        date = self.date or dt.datetime.fromtimestamp(wall_s, dt.timezone.utc).date()
        t = dt.datetime(date.year, date.month, date.day, tzinfo=dt.timezone.utc).timestamp() + time_of_day
        if self.date is None and t - wall_s > 43200.0:   # before midnight by the system's date
            t -= 86400.0
        elif self.date is None and wall_s - t > 43200.0:
            t += 86400.0
        return t

    def _emit(self) -> list[GnssFix]:
        e, self.epoch = self.epoch, None
        if e is None or e.gga is None:
            return []
        g = e.gga
        try:
            quality = int(g.gps_qual or 0)
            if not g.lat or not g.lon:
                if quality == 0:
                    raise NmeaError('no fix')
                raise NmeaError('truncated: no position')
            lat, lon = g.latitude, g.longitude
            if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
                raise NmeaError('position out of range')
            t = self._t_unix(e.time_of_day, e.gga_wall_s)
            if t <= self.last_t_unix:
                raise NmeaError('time went backwards' if t < self.last_t_unix else 'duplicate epoch')
            hdop = _number(g.horizontal_dil, 'HDOP') if g.horizontal_dil else math.nan
            altitude = (_number(g.altitude, 'altitude') + (_number(g.geo_sep, 'geoid separation')
                                                           if g.geo_sep else 0.0)) if g.altitude else math.nan
            cov, kind = self._covariance(e.gst, quality, hdop)
        except NmeaError as exc:
            self.reject(str(exc).split(':')[0])
            return []
        self.last_t_unix = t
        return [GnssFix(t, e.gga_wall_s, lat, lon, altitude, quality, QUALITY_STATUS.get(quality, STATUS_NO_FIX),
                        int(g.num_sats or 0), hdop, cov, kind, e.speed_mps, e.course_deg)]

    def _covariance(self, gst: pynmea2.NMEASentence | None, quality: int,
                    hdop: float) -> tuple[tuple[float, ...], int]:
        if gst is not None and gst.std_dev_latitude and gst.std_dev_longitude:
            sn = max(_number(gst.std_dev_latitude, 'GST latitude error'), self.min_std_m)
            se = max(_number(gst.std_dev_longitude, 'GST longitude error'), self.min_std_m)
            su = (max(_number(gst.std_dev_altitude, 'GST altitude error'), self.min_std_m)
                  if gst.std_dev_altitude else 2.0 * max(sn, se))
            return (se * se, 0.0, 0.0, 0.0, sn * sn, 0.0, 0.0, 0.0, su * su), COVARIANCE_TYPE_DIAGONAL_KNOWN
        if not math.isfinite(hdop) or hdop <= 0.0:
            raise NmeaError('no HDOP and no GST: unknown accuracy')
        s = hdop * self.uere.for_quality(quality) / math.sqrt(2.0)
        return (s * s, 0.0, 0.0, 0.0, s * s, 0.0, 0.0, 0.0, 4 * s * s), COVARIANCE_TYPE_APPROXIMATED


@dataclass
class ClockMonitor:
    """The receiver's clock against the system's: the smallest (arrival - epoch time) over a
    window. NMEA leaves the receiver some tens of ms after its epoch, so this is an upper
    bound of the offset; above ``max_offset_s`` (CAM times are TAI-based: 50 ms) it is reported.
    """

    window_s: float = 10.0
    max_offset_s: float = 0.05
    samples: list[tuple[float, float]] = field(default_factory=list)

    def add(self, fix: GnssFix) -> None:
        self.samples.append((fix.received_s, fix.received_s - fix.t_unix))
        while self.samples and fix.received_s - self.samples[0][0] > self.window_s:
            self.samples.pop(0)

    @property
    def offset_s(self) -> float:
        """The offset bound with its sign (system ahead > 0), NaN without samples."""
        if not self.samples:
            return math.nan
        return min(o for _, o in self.samples)

    def problem(self) -> str | None:
        o = self.offset_s
        if math.isfinite(o) and abs(o) > self.max_offset_s:
            return (f'system clock {"ahead of" if o > 0 else "behind"} the GNSS receiver by {abs(o) * 1e3:.0f} ms '
                    f'(> {self.max_offset_s * 1e3:.0f} ms): CAM times would be wrong')
        return None


def _ddmm(value: float, positive: str, negative: str, degree_digits: int) -> tuple[str, str]:
    hemisphere = positive if value >= 0 else negative
    value = abs(value)
    degrees = int(value)
    minutes = (value - degrees) * 60.0
    if round(minutes, 5) >= 60.0:
        degrees, minutes = degrees + 1, 0.0
    return f'{degrees:0{degree_digits}d}{minutes:08.5f}', hemisphere


def epoch_sentences(t_unix: float, lat_deg: float, lon_deg: float, speed_mps: float, course_deg: float,
                    quality: int = 4, std_m: float = 0.05, talker: str = 'GN') -> list[str]:
    """The RMC, GGA and GST sentences a receiver sends for one epoch (a receiver simulator
    for live tests and benches; the driver reads them back)."""
    t = dt.datetime.fromtimestamp(t_unix, dt.timezone.utc)
    hhmmss = t.strftime('%H%M%S') + f'.{t.microsecond // 10000:02d}'
    lat, ns = _ddmm(lat_deg, 'N', 'S', 2)
    lon, ew = _ddmm(lon_deg, 'E', 'W', 3)
    knots = f'{speed_mps / KNOTS:.3f}'
    rmc = pynmea2.RMC(talker, 'RMC', (hhmmss, 'A', lat, ns, lon, ew, knots, f'{course_deg % 360:.1f}',
                                      t.strftime('%d%m%y'), '', '', 'R' if quality in (4, 5) else 'A', 'V'))
    gga = pynmea2.GGA(talker, 'GGA', (hhmmss, lat, ns, lon, ew, str(quality), '12', '0.8', '250.0', 'M',
                                      '45.0', 'M', '1.0' if quality in (2, 4, 5) else '', '0000' if quality in (2, 4, 5) else ''))
    gst = pynmea2.GST(talker, 'GST', (hhmmss, f'{std_m:.3f}', f'{std_m:.3f}', f'{std_m:.3f}', '0.0',
                                      f'{std_m:.3f}', f'{std_m:.3f}', f'{2 * std_m:.3f}'))
    return [str(rmc), str(gga), str(gst)]
