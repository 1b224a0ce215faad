"""A logged u-blox receiver and IMU to a bag: frames built here, and a real recording where given.

The real one is an ETH-PBL Railway-Precise-Localization CSV (MIT; the full runs are on
Zenodo, record 7823090): set RCAS_ETH_RAIL_CSV to one of its files to check it. Without
it that test skips.
"""

from __future__ import annotations

import math
import os
import struct
from datetime import datetime, timezone
from pathlib import Path

import pytest

from rcas_bringup.ubx_log import (GYRO_RAD_PER_LSB, UbxLogError, clock_fit, convert, imu_sample, nav_pvt,
                                  read_recording, ubx_frame)


def frame(cls: int, mid: int, payload: bytes) -> bytes:
    body = bytes([cls, mid]) + struct.pack('<H', len(payload)) + payload
    a = b = 0
    for byte in body:
        a = (a + byte) & 0xFF
        b = (b + a) & 0xFF
    return b'\xb5\x62' + body + bytes([a, b])


def pvt_payload(itow=1000, when=datetime(2022, 10, 20, 10, 8, 19, tzinfo=timezone.utc), fix_type=3,
                flags=0x01, lat=44.6548699, lon=10.9295854, height_m=90.083, h_acc_m=1.8, v_acc_m=2.3) -> bytes:
    head = struct.pack('<IHBBBBBBIiBBBBiiiiII', itow, when.year, when.month, when.day, when.hour, when.minute,
                       when.second, 0x37, 50, -384008, fix_type, flags, 0, 30, round(lon * 1e7), round(lat * 1e7),
                       round(height_m * 1e3), 0, round(h_acc_m * 1e3), round(v_acc_m * 1e3))
    return head + bytes(92 - len(head))


def test_nav_pvt_fields_and_fix_status():
    from sensor_msgs.msg import NavSatFix, NavSatStatus

    from rcas_bringup.ubx_log import fix_message

    cls, mid, payload = ubx_frame(frame(0x01, 0x07, pvt_payload()))
    p = nav_pvt(payload)
    assert (cls, mid) == (0x01, 0x07) and p.num_sv == 30
    assert p.lat_deg == pytest.approx(44.6548699) and p.lon_deg == pytest.approx(10.9295854)
    assert p.utc_s == pytest.approx(datetime(2022, 10, 20, 10, 8, 19, tzinfo=timezone.utc).timestamp() - 384008e-9)
    assert fix_message(p.utc_s, p, None).status.status == NavSatStatus.STATUS_FIX
    m = fix_message(p.utc_s, p, None)
    assert m.position_covariance_type == NavSatFix.COVARIANCE_TYPE_APPROXIMATED
    assert m.position_covariance[0] == pytest.approx(1.8 ** 2) and m.position_covariance[8] == pytest.approx(2.3 ** 2)
    rtk = nav_pvt(pvt_payload(flags=0x01 | (2 << 6)))       # carrSoln 2: RTK fixed
    assert fix_message(0.0, rtk, None).status.status == NavSatStatus.STATUS_GBAS_FIX
    for bad in (pvt_payload(flags=0x00), pvt_payload(fix_type=1), pvt_payload(fix_type=0)):
        # gnssFixOK clear, dead reckoning only, no fix: no fix, whatever the position says
        assert fix_message(0.0, nav_pvt(bad), None).status.status == NavSatStatus.STATUS_NO_FIX


def test_imu_bytes_are_little_endian_at_their_full_scales():
    # 1 g on z is 16393 LSB at 0.061 mg; 1 deg/s on z is 228.6 LSB at 4.375 mdps
    s = imu_sample(0.0, struct.pack('<6h', 0, 0, 229, 0, 0, 16393))
    assert s.accel_mps2[2] == pytest.approx(9.80665, rel=1e-3)
    assert s.gyro_rps[2] == pytest.approx(229 * GYRO_RAD_PER_LSB) and math.degrees(s.gyro_rps[2]) == pytest.approx(1.0, abs=0.01)


def test_bad_records_are_counted_not_fatal():
    good = frame(0x01, 0x07, pvt_payload()).hex()
    broken = bytearray(frame(0x01, 0x07, pvt_payload(itow=2000)))
    broken[20] ^= 0xFF
    rec = read_recording([f'00:00:01.000000,U,{good}', f'00:00:02.000000,U,{broken.hex()}',
                          '00:00:02.100000,I,0102', 'garbage', '00:00:03.000000,ARR,Modena',
                          '00:00:03.500000,U,' + frame(0x01, 0x35, b'\x00' * 8).hex()])
    assert len(rec.fixes) == 1 and rec.events['ARR Modena'] == 1
    assert rec.skipped == {'malformed (UbxLogError)': 2, 'lines without three fields': 1, 'UBX 0x01/0x35': 1}
    with pytest.raises(UbxLogError, match='at least 2'):
        clock_fit(rec.fixes)


def test_the_logger_clock_is_fitted_to_gnss_time(tmp_path):
    # a logger clock 1 % fast: UTC from the fitted line, not from the logger
    from rcas_bringup.bags import read_decoded

    t0 = datetime(2022, 10, 20, 10, 8, 19, tzinfo=timezone.utc)
    lines = []
    for k in range(5):
        when = datetime.fromtimestamp(t0.timestamp() + k, timezone.utc)
        lines.append(f'00:02:{1.01 * k:09.6f},U,{frame(0x01, 0x07, pvt_payload(itow=1000 * k, when=when)).hex()}')
        lines.append(f'00:02:{1.01 * k + 0.5:09.6f},I,{struct.pack("<6h", 0, 0, 0, 0, 0, 16393).hex()}')
    csv = tmp_path / 'run.csv'
    csv.write_text('\n'.join(lines) + '\n')
    rec, n = convert(csv, tmp_path / 'bag')
    assert n == 10 and len(rec.imu) == 5
    out = read_decoded(tmp_path / 'bag')
    fixes = out['/tram_1/gnss/fix']
    stamps = [f.header.stamp.sec + f.header.stamp.nanosec * 1e-9 for f in fixes]
    assert [s - stamps[0] for s in stamps] == pytest.approx([0.0, 1.0, 2.0, 3.0, 4.0], abs=1e-6)
    imu = out['/tram_1/imu/data']
    assert imu[0].linear_acceleration.z == pytest.approx(9.80665, rel=1e-3)
    assert imu[0].angular_velocity_covariance[0] != -1.0     # the yaw rate is given (REP 145)


@pytest.mark.skipif(not os.environ.get('RCAS_ETH_RAIL_CSV'), reason='RCAS_ETH_RAIL_CSV not set (a real recording)')
def test_a_real_recording(tmp_path):
    # measured on 20221020_1217_R90121_Modena_SN1_sample.csv (1.2 s at Modena station,
    # standing): 2 fixes 44.65487 N 10.92959 E, 1996 IMU samples, |a| 9.91 m/s^2, z rate -0.81 deg/s
    from rcas_bringup.bags import read_decoded

    rec, _ = convert(Path(os.environ['RCAS_ETH_RAIL_CSV']), tmp_path / 'bag')
    assert rec.fixes and not rec.skipped.get('malformed (UbxLogError)')
    out = read_decoded(tmp_path / 'bag')
    for f in out['/tram_1/gnss/fix']:
        assert 44.0 < f.latitude < 45.0 and 10.5 < f.longitude < 11.5     # Modena - Formigine
        assert 1_666_000_000 < f.header.stamp.sec < 1_667_000_000          # October 2022
    still = out['/tram_1/imu/data'][0]
    a = still.linear_acceleration
    assert math.sqrt(a.x ** 2 + a.y ** 2 + a.z ** 2) == pytest.approx(9.81, abs=0.3)   # gravity: little-endian
