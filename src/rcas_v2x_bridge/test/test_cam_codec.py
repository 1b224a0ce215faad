"""The CAM codec: real third-party UPER payloads decode to their listed values; round trips."""

from __future__ import annotations

import math

import pytest

from rcas_common.paths import shared_data_dir
from rcas_v2x_bridge.cam_codec import CamFields, CodecError, decode_cam, encode_cam

VECTORS = shared_data_dir() / 'v2x-captures' / 'uper_hex_vectors.txt'


def vectors() -> dict[str, bytes]:
    out = {}
    for line in VECTORS.read_text().splitlines():
        if line.startswith('#') or not line.strip():
            continue
        name, kind, hexdata = line.split('\t')
        if kind == 'CAM':
            out[name] = bytes.fromhex(hexdata.strip())
    return out


@pytest.mark.skipif(not VECTORS.exists(), reason=f'the V2X captures are not at {VECTORS}')
def test_third_party_cams_decode_to_their_listed_values():
    v = vectors()
    a = decode_cam(v['pycrate_issue156_cam'])
    assert (a.station_id, a.generation_delta_time) == (55552, 45543)
    assert a.latitude_deg == pytest.approx(42.128, abs=0.001)
    assert a.longitude_deg == pytest.approx(-8.623, abs=0.001)
    b = decode_cam(v['asn1tools_issue179_cam'])
    assert b.station_id == 228021899
    assert b.latitude_deg == pytest.approx(53.630, abs=0.001)
    assert b.longitude_deg == pytest.approx(10.014, abs=0.001)
    assert b.speed_mps == pytest.approx(12.0)
    assert b.vehicle_length_m == pytest.approx(4.2) and b.vehicle_width_m == pytest.approx(1.8)
    assert b.longitudinal_acceleration_mps2 == pytest.approx(-1.1)
    assert b.vehicle_role == 'default'
    assert decode_cam(v['consider_it_lib_test_cam_en141']).station_id == 3725855973


def tram_cam(**kw) -> CamFields:
    base = dict(station_id=1001, station_type=11, generation_delta_time=12345,
                latitude_deg=49.8193888, longitude_deg=18.2516073, altitude_m=230.0,
                position_confidence_m=1.6, heading_deg=72.0, heading_confidence_deg=2.0,
                speed_mps=10.83, speed_confidence_mps=0.4, vehicle_length_m=15.1,
                vehicle_width_m=2.48, longitudinal_acceleration_mps2=-2.2, vehicle_role='publicTransport')
    base.update(kw)
    return CamFields(**base)


def test_round_trip_within_the_etsi_resolution():
    f = tram_cam()
    g = decode_cam(encode_cam(f))
    assert (g.station_id, g.station_type, g.generation_delta_time) == (1001, 11, 12345)
    assert g.latitude_deg == pytest.approx(f.latitude_deg, abs=0.5e-7)
    assert g.longitude_deg == pytest.approx(f.longitude_deg, abs=0.5e-7)
    assert g.speed_mps == pytest.approx(f.speed_mps, abs=0.005)
    assert g.heading_deg == pytest.approx(f.heading_deg, abs=0.05)
    assert g.vehicle_length_m == pytest.approx(15.1) and g.vehicle_width_m == pytest.approx(2.5)
    assert g.longitudinal_acceleration_mps2 == pytest.approx(-2.2)
    assert g.vehicle_role == 'publicTransport'


def test_nan_becomes_unavailable_and_ranges_are_clamped():
    g = decode_cam(encode_cam(tram_cam(heading_deg=math.nan, altitude_m=math.nan, speed_mps=500.0,
                                       longitudinal_acceleration_mps2=-50.0, vehicle_role=None)))
    assert math.isnan(g.heading_deg) and math.isnan(g.altitude_m)
    assert g.speed_mps == pytest.approx(163.82)       # the largest valid speed
    assert g.longitudinal_acceleration_mps2 == pytest.approx(-16.0)
    assert g.vehicle_role is None                     # no low-frequency container
    assert decode_cam(encode_cam(tram_cam(heading_deg=-10.0))).heading_deg == pytest.approx(350.0)


def test_malformed_and_other_versions_are_rejected():
    good = encode_cam(tram_cam())
    with pytest.raises(CodecError, match='protocolVersion 1'):
        decode_cam(bytes([1]) + good[1:])
    with pytest.raises(CodecError, match='not a CAM'):
        decode_cam(bytes([2, 1]) + good[2:])
    with pytest.raises(CodecError, match='too short'):
        decode_cam(good[:4])
    with pytest.raises(CodecError, match='malformed'):
        decode_cam(good[:10])
    with pytest.raises(CodecError, match='needs a position'):
        encode_cam(tram_cam(latitude_deg=math.nan))
