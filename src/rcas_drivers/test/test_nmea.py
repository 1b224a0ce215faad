"""NMEA epochs of three real receivers (GPSD's recordings, test/data/NOTICE.md) and bad input."""

from __future__ import annotations

import datetime as dt
import math
from pathlib import Path

import pytest

from rcas_drivers.nmea import (
    COVARIANCE_TYPE_APPROXIMATED,
    COVARIANCE_TYPE_DIAGONAL_KNOWN,
    STATUS_FIX,
    STATUS_GBAS_FIX,
    STATUS_NO_FIX,
    STATUS_SBAS_FIX,
    ClockMonitor,
    EpochAssembler,
)

DATA = Path(__file__).parent / 'data'


def sentences(name: str) -> list[str]:
    return [line for line in (DATA / name).read_text().splitlines() if line.startswith('$')]


def run(lines: list[str], a: EpochAssembler | None = None, wall0: float = 0.0):
    a = a or EpochAssembler()
    fixes = []
    for k, line in enumerate(lines):
        fixes += a.feed(line, wall0 + 0.01 * k)
    fixes += a.flush(math.inf)
    return a, fixes


def test_rtk_float_receiver_with_gst():
    a, fixes = run(sentences('gpsd-ublox-zed-f9r.nmea'))
    assert len(fixes) == 12 and not a.rejected          # 48 sentences, 4 per epoch
    f = fixes[0]
    assert (f.quality, f.status, f.quality_name) == (5, STATUS_GBAS_FIX, 'RTK float')
    assert f.t_unix == dt.datetime(2025, 4, 11, 23, 14, 8, tzinfo=dt.timezone.utc).timestamp()
    assert f.latitude_deg == pytest.approx(45 + 3.94632 / 60) and f.longitude_deg == pytest.approx(7 + 39.54368 / 60)
    assert f.altitude_m == pytest.approx(257.4 + 47.2)
    # the first epoch goes out at its GGA (no GST seen yet); from then on each waits for its GST
    assert f.covariance_type == COVARIANCE_TYPE_APPROXIMATED
    assert {g.covariance_type for g in fixes[1:]} == {COVARIANCE_TYPE_DIAGONAL_KNOWN}
    f = fixes[1]
    # its GST: sigma lat 0.049, lon 0.077, alt 0.088 -> ENU variances
    assert f.covariance[0] == pytest.approx(0.077 ** 2) and f.covariance[4] == pytest.approx(0.049 ** 2)
    assert f.covariance[8] == pytest.approx(0.088 ** 2)
    assert f.speed_mps == pytest.approx(0.027 / 3.6)                  # VTG after RMC: its km/h
    assert [round(b.t_unix - a_.t_unix, 3) for a_, b in zip(fixes, fixes[1:])] == [1.0] * 11


def test_standalone_and_sbas_receivers():
    _, gps = run(sentences('gpsd-ublox-zed-f9p-nmea.nmea'))
    _, sbas = run(sentences('gpsd-ublox-neo-m9n-nmea.nmea'))
    assert gps and {f.status for f in gps} == {STATUS_FIX}
    assert sbas and {f.status for f in sbas} == {STATUS_SBAS_FIX}
    for f in gps + sbas:
        assert f.covariance_type in (COVARIANCE_TYPE_DIAGONAL_KNOWN, COVARIANCE_TYPE_APPROXIMATED)
        assert 0.0 < f.covariance[0] < 100.0 and -90 <= f.latitude_deg <= 90


def test_hdop_covariance_without_gst():
    gga = [s for s in sentences('gpsd-ublox-zed-f9p-nmea.nmea') if 'GGA' in s][:3]
    _, fixes = run(gga)
    f = fixes[0]
    assert f.covariance_type == COVARIANCE_TYPE_APPROXIMATED
    assert math.sqrt(f.covariance[0]) == pytest.approx(f.hdop * 4.0 / math.sqrt(2))


def _checksum(body: str) -> str:
    c = 0
    for ch in body:
        c ^= ord(ch)
    return f'${body}*{c:02X}'


def test_bad_sentences_are_rejected_by_reason_and_never_become_fixes():
    good = sentences('gpsd-ublox-zed-f9r.nmea')[:8]             # two epochs
    gga = next(s for s in good if 'GGA' in s)
    bad = [
        gga[:-2] + ('00' if gga[-2:] != '00' else '11'),     # checksum
        gga[:30],                                             # truncated (and its checksum gone)
        _checksum('GNGGA,231410.00,,,,,0,00,99.99,,,,,,'),    # receiver says: no fix
        _checksum('GNGGA,231411.00,4503.94632,N,00739.54368,E,6,12,0.82,257.4,M,47.2,M,,'),  # dead reckoning
        '\x00\xb5b\x01\x07garbage',                           # UBX binary between sentences
        _checksum('GNGGA,231405.00,4503.94632,N,00739.54368,E,5,12,0.82,257.4,M,47.2,M,,'),  # time backwards
    ]
    a, fixes = run(good + bad)
    assert [f.t_unix % 86400 for f in fixes] == [83648.0, 83649.0, 83651.0]
    assert fixes[-1].status == STATUS_NO_FIX                  # dead reckoning is published as no fix
    assert a.rejected == {'bad checksum': 1, 'checksum missing': 1, 'no fix': 1, 'not an NMEA sentence': 1,
                          'time went backwards': 1}


def test_clock_offset_is_reported_above_50_ms():
    _, fixes = run(sentences('gpsd-ublox-zed-f9r.nmea'))
    ok, late = ClockMonitor(), ClockMonitor()
    for f in fixes:
        ok.add(type(f)(**{**f.__dict__, 'received_s': f.t_unix + 0.03}))    # 30 ms of output latency
        late.add(type(f)(**{**f.__dict__, 'received_s': f.t_unix + 0.25}))
    assert ok.offset_s == pytest.approx(0.03) and ok.problem() is None
    assert late.problem() == ('system clock ahead of the GNSS receiver by 250 ms (> 50 ms): '
                              'CAM times would be wrong')


def test_simulated_epochs_read_back():
    from rcas_drivers.nmea import epoch_sentences

    lines = []
    for k in range(3):
        lines += epoch_sentences(1_700_000_000.0 + 0.1 * k, 49.8209 - 0.001 * k, -18.2625, 10.0, 90.0)
    a, fixes = run(lines)
    assert not a.rejected and len(fixes) == 3
    assert [round(f.t_unix - 1_700_000_000.0, 2) for f in fixes] == [0.0, 0.1, 0.2]
    assert fixes[2].latitude_deg == pytest.approx(49.8189, abs=1e-7)
    assert fixes[2].longitude_deg == pytest.approx(-18.2625, abs=1e-7)
    assert fixes[2].status == STATUS_GBAS_FIX and fixes[2].covariance[0] == pytest.approx(0.05 ** 2)
