"""A logged u-blox receiver and IMU, as recorded on a train, to a rosbag2 bag of standard messages.

    python -m rcas_bringup.ubx_log RECORDING.csv --out out/bags/modena [--namespace /tram_1]

The input is the format of the ETH-PBL *Railway-Precise-Localization* recordings (an
ETR103 train between Modena and Formigine, October 2022: a u-blox ZED-F9P with RTK
corrections and an ST ASM330LHH IMU; the repository is MIT-licensed, the full runs are
on Zenodo, record 7823090): one ``TIMESTAMP,TYPE,DATA`` line per record, the timestamp
the logger's own clock since its start.

* ``U``: a UBX frame in hex. NAV-PVT becomes a ``gnss/fix`` sensor_msgs/NavSatFix: RTK
  fixed (carrSoln 2) is STATUS_GBAS_FIX, a 3D or GNSS+DR fix STATUS_FIX, anything
  else (no fix, dead reckoning only, gnssFixOK clear) STATUS_NO_FIX; the covariance is
  NAV-COV's (NED turned to ENU) where the log has it for the same epoch, else hAcc and
  vAcc squared (APPROXIMATED). Other UBX messages are skipped.
* ``I``: 12 bytes of the IMU, gyroscope then accelerometer x, y, z, each a 16-bit two's
  complement at +-125 deg/s and +-2 g full scale. The bytes are little-endian (the
  sensor's register order): read so, a standing train's accelerometer reads 1.00 g;
  read big-endian as the dataset's README says, 0.46 g. The samples (about 1.7 kHz)
  are averaged over ``--imu-period-s`` into ``imu/data`` sensor_msgs/Imu: the forward
  axis (``--forward``) as linear_acceleration.x, gravity included (REP 145), z as the
  yaw rate in angular_velocity.z with its variance from the bin's scatter.
* ``BRK``, ``ARR``, ``DEP``: events, counted.

The logger's clock drifts against GNSS time (about 1 %): each record's stamp is the
UTC of a straight line fitted through the (logger time, UTC) pairs of every NAV-PVT
that has a valid time.
"""

from __future__ import annotations

import argparse
import math
import struct
import sys
from collections import Counter
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, NamedTuple

GYRO_RAD_PER_LSB = math.radians(4.375e-3)      # +-125 deg/s full scale
ACCEL_MPS2_PER_LSB = 0.061e-3 * 9.80665        # +-2 g full scale
AXES = ('x', '-x', 'y', '-y')
_FORWARD = {'x': (0, 1.0), '-x': (0, -1.0), 'y': (1, 1.0), '-y': (1, -1.0)}   # IMU axis, sign
_LEFT = {'x': (1, 1.0), '-x': (1, -1.0), 'y': (0, -1.0), '-y': (0, 1.0)}


class UbxLogError(ValueError):
    """A recording that cannot be read as the format says."""


class Pvt(NamedTuple):
    """What of a UBX-NAV-PVT a NavSatFix needs."""

    itow_ms: int
    utc_s: float             # nan: the receiver's time is not valid yet
    fix_type: int            # 0 none, 1 dead reckoning only, 2 2D, 3 3D, 4 GNSS + DR, 5 time only
    fix_ok: bool             # gnssFixOK
    carrier: int             # carrSoln: 0 none, 1 RTK float, 2 RTK fixed
    num_sv: int
    lat_deg: float
    lon_deg: float
    height_m: float          # above the WGS 84 ellipsoid (NavSatFix.altitude)
    h_acc_m: float
    v_acc_m: float


class Cov(NamedTuple):
    """UBX-NAV-COV's position covariance (NED, m^2)."""

    itow_ms: int
    nn: float
    ne: float
    nd: float
    ee: float
    ed: float
    dd: float


@dataclass(frozen=True)
class ImuSample:
    t_log: float
    gyro_rps: tuple[float, float, float]
    accel_mps2: tuple[float, float, float]


def log_time(text: str) -> float:
    """``[h]:mm:ss.ffffff`` since the logger's start, in seconds."""
    try:
        h, m, s = text.split(':')
        return int(h) * 3600.0 + int(m) * 60.0 + float(s)
    except ValueError as exc:
        raise UbxLogError(f'not a logger time: {text!r}') from exc


def ubx_frame(data: bytes) -> tuple[int, int, bytes]:
    """(class, id, payload) of one UBX frame, its checksum checked."""
    if len(data) < 8 or data[0] != 0xB5 or data[1] != 0x62:
        raise UbxLogError('not a UBX frame (no 0xB5 0x62 sync)')
    cls, mid, n = data[2], data[3], struct.unpack_from('<H', data, 4)[0]
    if len(data) < 8 + n:
        raise UbxLogError(f'UBX frame {cls:#04x}/{mid:#04x} cut short: {len(data)} of {8 + n} bytes')
    a = b = 0
    for byte in data[2:6 + n]:
        a = (a + byte) & 0xFF
        b = (b + a) & 0xFF
    if (a, b) != (data[6 + n], data[7 + n]):
        raise UbxLogError(f'UBX frame {cls:#04x}/{mid:#04x}: checksum mismatch')
    return cls, mid, data[6:6 + n]


def nav_pvt(payload: bytes) -> Pvt:
    if len(payload) != 92:
        raise UbxLogError(f'NAV-PVT of {len(payload)} bytes (92 expected)')
    (itow, year, month, day, hour, minute, sec, valid, _t_acc, nano, fix_type, flags, _flags2, num_sv,
     lon, lat, height, _hmsl, h_acc, v_acc) = struct.unpack_from('<IHBBBBBBIiBBBBiiiiII', payload, 0)
    utc = math.nan
    if valid & 0x03 == 0x03:   # validDate and validTime
        try:
            utc = datetime(year, month, day, hour, minute, sec, tzinfo=timezone.utc).timestamp() + nano * 1e-9
        except ValueError:
            utc = math.nan
    return Pvt(itow, utc, fix_type, bool(flags & 0x01), (flags >> 6) & 0x03, num_sv, lat * 1e-7, lon * 1e-7,
               height * 1e-3, h_acc * 1e-3, v_acc * 1e-3)


def nav_cov(payload: bytes) -> Cov | None:
    """The position covariance, or None where the receiver says it is not valid."""
    if len(payload) != 64:
        raise UbxLogError(f'NAV-COV of {len(payload)} bytes (64 expected)')
    itow, _version, pos_valid = struct.unpack_from('<IBB', payload, 0)
    if not pos_valid:
        return None
    return Cov(itow, *struct.unpack_from('<6f', payload, 16))


def imu_sample(t_log: float, data: bytes) -> ImuSample:
    if len(data) != 12:
        raise UbxLogError(f'IMU record of {len(data)} bytes (12 expected)')
    gx, gy, gz, ax, ay, az = struct.unpack('<6h', data)
    return ImuSample(t_log, (gx * GYRO_RAD_PER_LSB, gy * GYRO_RAD_PER_LSB, gz * GYRO_RAD_PER_LSB),
                     (ax * ACCEL_MPS2_PER_LSB, ay * ACCEL_MPS2_PER_LSB, az * ACCEL_MPS2_PER_LSB))


@dataclass
class Recording:
    """A recording read: fixes and IMU samples on the logger's clock, and what was skipped."""

    fixes: list[tuple[float, Pvt, Cov | None]]   # (logger time, NAV-PVT, NAV-COV of its epoch)
    imu: list[ImuSample]
    events: Counter[str]
    skipped: Counter[str]


def read_recording(lines: Iterable[str]) -> Recording:
    """Read the records; a malformed line is counted under ``skipped``, not fatal."""
    pvts: list[tuple[float, Pvt]] = []
    covs: dict[int, Cov] = {}
    imu: list[ImuSample] = []
    events: Counter[str] = Counter()
    skipped: Counter[str] = Counter()
    for n, line in enumerate(lines, 1):
        line = line.strip()
        if not line:
            continue
        parts = line.split(',', 2)
        if len(parts) != 3:
            skipped['lines without three fields'] += 1
            continue
        stamp, kind, data = parts
        try:
            t = log_time(stamp)
            if kind == 'I':
                imu.append(imu_sample(t, bytes.fromhex(data)))
            elif kind == 'U':
                cls, mid, payload = ubx_frame(bytes.fromhex(data))
                if (cls, mid) == (0x01, 0x07):
                    pvts.append((t, nav_pvt(payload)))
                elif (cls, mid) == (0x01, 0x36):
                    cov = nav_cov(payload)
                    if cov is not None:
                        covs[cov.itow_ms] = cov
                else:
                    skipped[f'UBX {cls:#04x}/{mid:#04x}'] += 1
            elif kind in ('BRK', 'ARR', 'DEP'):
                events[f'{kind} {data}'] += 1
            else:
                skipped[f'record type {kind!r}'] += 1
        except (UbxLogError, ValueError) as exc:
            skipped[f'malformed ({type(exc).__name__})'] += 1
            if skipped.total() <= 5:
                print(f'line {n}: skipped: {exc}', file=sys.stderr)
    fixes = [(t, p, covs.get(p.itow_ms)) for t, p in pvts]
    return Recording(fixes, imu, events, skipped)


def clock_fit(fixes: list[tuple[float, Pvt, Cov | None]]) -> tuple[float, float]:
    """UTC = a + b * logger time, least squares over the fixes with a valid time."""
    pairs = [(t, p.utc_s) for t, p, _ in fixes if math.isfinite(p.utc_s)]
    if len(pairs) < 2:
        raise UbxLogError(f'{len(pairs)} NAV-PVT with a valid time: at least 2 are needed to set the clock')
    n = len(pairs)
    mt = sum(t for t, _ in pairs) / n
    mu = sum(u for _, u in pairs) / n
    var = sum((t - mt) ** 2 for t, _ in pairs)
    b = sum((t - mt) * (u - mu) for t, u in pairs) / var if var > 0.0 else 1.0
    return mu - b * mt, b


def imu_bins(samples: list[ImuSample], period_s: float) -> Iterator[tuple[float, list[ImuSample]]]:
    """The samples grouped by ``period_s`` of logger time: (bin centre, samples)."""
    if not samples:
        return
    start = samples[0].t_log
    current, group = 0, []
    for s in samples:
        k = int((s.t_log - start) / period_s)
        if k != current and group:
            yield start + (current + 0.5) * period_s, group
            group = []
        current = k
        group.append(s)
    if group:
        yield start + (current + 0.5) * period_s, group


def fix_message(t_utc: float, pvt: Pvt, cov: Cov | None) -> Any:
    """The NavSatFix of a NAV-PVT (bringup.sensors builds it; status and covariance are the receiver's)."""
    from sensor_msgs.msg import NavSatFix, NavSatStatus

    from rcas_bringup.sensors import gnss_fix

    msg = gnss_fix(t_utc, pvt.lat_deg, pvt.lon_deg, pvt.h_acc_m, pvt.height_m)
    if not pvt.fix_ok or pvt.fix_type not in (2, 3, 4):
        msg.status.status = NavSatStatus.STATUS_NO_FIX
    else:
        msg.status.status = NavSatStatus.STATUS_GBAS_FIX if pvt.carrier == 2 else NavSatStatus.STATUS_FIX
    msg.status.service = NavSatStatus.SERVICE_GPS | NavSatStatus.SERVICE_GALILEO
    if cov is not None:
        # NED to ENU: east-east, east-north, east-up (up = -down) ...
        msg.position_covariance = [cov.ee, cov.ne, -cov.ed, cov.ne, cov.nn, -cov.nd, -cov.ed, -cov.nd, cov.dd]
        msg.position_covariance_type = NavSatFix.COVARIANCE_TYPE_KNOWN
    else:
        h, v = pvt.h_acc_m ** 2, pvt.v_acc_m ** 2
        msg.position_covariance = [h, 0.0, 0.0, 0.0, h, 0.0, 0.0, 0.0, v]
        msg.position_covariance_type = NavSatFix.COVARIANCE_TYPE_APPROXIMATED
    return msg


def imu_message(t_utc: float, group: list[ImuSample], forward: str) -> Any:
    """The Imu of one bin of samples (bringup.sensors builds it, REP 145's conventions in one place)."""
    from rcas_bringup.sensors import imu_accel

    n = len(group)
    axis, sign = _FORWARD[forward]
    left_axis, left_sign = _LEFT[forward]       # z up, right-handed (REP 103)
    acc = [sum(s.accel_mps2[i] for s in group) / n for i in range(3)]
    yaw = [s.gyro_rps[2] for s in group]
    mean_yaw = sum(yaw) / n
    var_yaw = sum((w - mean_yaw) ** 2 for w in yaw) / max(n - 1, 1) / n   # of the bin's mean
    var_acc = sum((s.accel_mps2[axis] - acc[axis]) ** 2 for s in group) / max(n - 1, 1) / n
    msg = imu_accel(t_utc, sign * acc[axis], math.sqrt(var_acc), mean_yaw,
                    math.sqrt(max(var_yaw, GYRO_RAD_PER_LSB ** 2)))
    msg.linear_acceleration.y = left_sign * acc[left_axis]
    msg.linear_acceleration.z = acc[2]
    return msg


def convert(csv: Path, out: Path, namespace: str = '/tram_1', forward: str = 'x',
            imu_period_s: float = 0.1) -> tuple[Recording, int]:
    """Read ``csv`` and write the bag ``out``: (the recording, messages written)."""
    from rcas_bringup.bags import write_bag

    if forward not in AXES:
        raise UbxLogError(f'forward must be one of {AXES}, got {forward!r}')
    with csv.open() as f:
        rec = read_recording(f)
    a, b = clock_fit(rec.fixes)
    msgs: list[tuple[str, int, Any]] = []
    for t, pvt, cov in rec.fixes:
        utc = a + b * t
        msgs.append((f'{namespace}/gnss/fix', int(round(utc * 1e9)), fix_message(utc, pvt, cov)))
    for t, group in imu_bins(rec.imu, imu_period_s):
        utc = a + b * t
        msgs.append((f'{namespace}/imu/data', int(round(utc * 1e9)), imu_message(utc, group, forward)))
    msgs.sort(key=lambda m: m[1])
    out.parent.mkdir(parents=True, exist_ok=True)
    return rec, write_bag(out, msgs)


def main(args: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('csv', type=Path)
    parser.add_argument('--out', type=Path, required=True, help='the bag to write (a directory)')
    parser.add_argument('--namespace', default='/tram_1')
    parser.add_argument('--forward', default='x', choices=AXES, help="the IMU axis that points forward")
    parser.add_argument('--imu-period-s', type=float, default=0.1, help='IMU samples averaged over this long')
    ns = parser.parse_args(args)
    try:
        rec, n = convert(ns.csv, ns.out, ns.namespace, ns.forward, ns.imu_period_s)
    except (OSError, UbxLogError) as exc:
        print(f'ubx_log: {exc}', file=sys.stderr)
        return 1
    rtk = sum(1 for _, p, _ in rec.fixes if p.carrier == 2)
    print(f'{ns.out}: {n} messages; {len(rec.fixes)} fixes ({rtk} RTK fixed), {len(rec.imu)} IMU samples, '
          f'{sum(rec.events.values())} events; skipped {dict(rec.skipped) or "nothing"}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
