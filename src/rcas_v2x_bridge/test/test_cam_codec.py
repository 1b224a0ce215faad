"""The CAM codec: real third-party UPER payloads decode to their listed values; round trips."""

from __future__ import annotations

import dataclasses
import math
import random

import pytest

from rcas_common.paths import shared_data_dir
from rcas_v2x_bridge.cam_codec import (_CAM, _FIXED, CamFields, CodecError, _decode_any, _read_common, decode_cam,
                                       encode_cam, uper_encode)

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


# -- the direct reader of common CAMs against pycrate, field by field -----------------

def _random_cam(rng: random.Random) -> dict:
    """A pycrate value of a CAM with random fields, optional parts present at random."""
    def pick(low: int, high: int) -> int:
        return rng.choice((low, high, rng.randint(low, high)))
    hf = {
        'heading': {'headingValue': pick(0, 3601), 'headingConfidence': pick(1, 127)},
        'speed': {'speedValue': pick(0, 16383), 'speedConfidence': pick(1, 127)},
        'driveDirection': rng.choice(('forward', 'backward', 'unavailable')),
        'vehicleLength': {'vehicleLengthValue': pick(1, 1023),
                          'vehicleLengthConfidenceIndication': rng.choice(('noTrailerPresent', 'unavailable'))},
        'vehicleWidth': pick(1, 62),
        'longitudinalAcceleration': {'longitudinalAccelerationValue': pick(-160, 161),
                                     'longitudinalAccelerationConfidence': pick(0, 102)},
        'curvature': {'curvatureValue': pick(-1023, 1023), 'curvatureConfidence': 'unavailable'},
        'curvatureCalculationMode': rng.choice(('yawRateUsed', 'yawRateNotUsed', 'unavailable')),
        'yawRate': {'yawRateValue': pick(-32766, 32767), 'yawRateConfidence': 'unavailable'},
    }
    optional = {
        'accelerationControl': (rng.randint(0, 127), 7),
        'lanePosition': pick(-1, 14),
        'steeringWheelAngle': {'steeringWheelAngleValue': pick(-511, 512), 'steeringWheelAngleConfidence': pick(1, 127)},
        'lateralAcceleration': {'lateralAccelerationValue': pick(-160, 161), 'lateralAccelerationConfidence': pick(0, 102)},
        'verticalAcceleration': {'verticalAccelerationValue': pick(-160, 161), 'verticalAccelerationConfidence': pick(0, 102)},
        'performanceClass': pick(0, 7),
        'cenDsrcTollingZone': {'protectedZoneLatitude': pick(-900000000, 900000001),
                               'protectedZoneLongitude': pick(-1800000000, 1800000001),
                               **({'cenDsrcTollingZoneID': pick(0, 134217727)} if rng.random() < 0.5 else {})},
    }
    hf.update({k: v for k, v in optional.items() if rng.random() < 0.3})
    params = {
        'basicContainer': {'stationType': pick(0, 255), 'referencePosition': {
            'latitude': pick(-900000000, 900000001), 'longitude': pick(-1800000000, 1800000001),
            'positionConfidenceEllipse': {'semiMajorConfidence': pick(0, 4095), 'semiMinorConfidence': pick(0, 4095),
                                          'semiMajorOrientation': pick(0, 3601)},
            'altitude': {'altitudeValue': pick(-100000, 800001), 'altitudeConfidence': 'unavailable'}}},
        'highFrequencyContainer': ('basicVehicleContainerHighFrequency', hf),
    }
    if rng.random() < 0.5:
        points = [{'pathPosition': {'deltaLatitude': pick(-131071, 131072), 'deltaLongitude': pick(-131071, 131072),
                                    'deltaAltitude': pick(-12700, 12800)},
                   **({'pathDeltaTime': pick(1, 65535)} if rng.random() < 0.7 else {})}
                  for _ in range(rng.choice((0, 1, rng.randint(0, 40))))]
        params['lowFrequencyContainer'] = ('basicVehicleContainerLowFrequency', {
            'vehicleRole': rng.choice(('default', 'publicTransport', 'emergency', 'reserved3')),
            'exteriorLights': (rng.randint(0, 255), 8), 'pathHistory': points})
    if rng.random() < 0.1:      # not the common shape: pycrate reads it
        params['specialVehicleContainer'] = ('publicTransportContainer', {'embarkationStatus': True})
    return {'header': {'protocolVersion': 2, 'messageID': 2, 'stationID': pick(0, 4294967295)},
            'cam': {'generationDeltaTime': pick(0, 65535), 'camParameters': params}}


def _same(a: CamFields, b: CamFields) -> bool:
    return all(x == y or (isinstance(x, float) and math.isnan(x) and math.isnan(y))
               for x, y in zip(dataclasses.astuple(a), dataclasses.astuple(b)))


def test_the_direct_reader_gives_pycrates_fields_for_every_shape_it_reads():
    rng = random.Random(15)
    read = special = 0
    for _ in range(400):
        value = _random_cam(rng)
        data = uper_encode(_CAM, value, 'CAM')
        fast = _read_common(data)
        if 'specialVehicleContainer' in value['cam']['camParameters']:
            assert fast is None
            special += 1
            continue
        assert fast is not None, value
        assert _same(fast, _decode_any(data)), value
        read += 1
    assert read > 300 and special > 10


def _agrees_with_pycrate(data: bytes) -> bool:
    """Whether decode_cam reads what pycrate reads, or rejects it too (True: pycrate rejected)."""
    try:
        slow = _decode_any(data)
    except CodecError:
        with pytest.raises(CodecError):
            decode_cam.__wrapped__(data)
        return True
    assert _same(decode_cam.__wrapped__(data), slow), data.hex()
    return False


def test_the_direct_reader_reads_no_packet_pycrate_rejects():
    """Bit flips and truncations of valid CAMs, and each field of the fixed part at its
    largest raw value: decode_cam rejects what pycrate rejects and reads what it reads."""
    rng = random.Random(16)
    rejected = 0
    for _ in range(300):
        data = bytearray(uper_encode(_CAM, _random_cam(rng), 'CAM'))
        for _ in range(rng.randint(1, 3)):
            data[rng.randrange(2, len(data))] ^= 1 << rng.randrange(8)
        if rng.random() < 0.3:
            data = data[:rng.randrange(6, len(data))]
        rejected += _agrees_with_pycrate(bytes(data))
    assert 30 < rejected < 250
    data = encode_cam(tram_cam(vehicle_role=None))
    whole, bits, at = int.from_bytes(data, 'big'), 8 * len(data), 0
    rejected = 0
    for width in _FIXED:
        at += width
        rejected += _agrees_with_pycrate((whole | ((1 << width) - 1) << (bits - at)).to_bytes(len(data), 'big'))
    assert rejected >= 19        # the 17 fields whose width allows more than their range, and the header's two


@pytest.mark.skipif(not VECTORS.exists(), reason=f'the V2X captures are not at {VECTORS}')
def test_third_party_cams_are_read_directly():
    for name, data in vectors().items():
        fast = _read_common(data)
        assert fast is not None, name
        assert _same(fast, _decode_any(data)), name


def test_the_direct_writer_gives_pycrates_bytes():
    """A CAM without a low-frequency container is written straight as its bits: the same
    bytes as pycrate writes, for values across every field's range, NaN and out of range."""
    from rcas_v2x_bridge.cam_codec import _encode

    rng = random.Random(17)

    def anything(low: float, high: float) -> float:
        return rng.choice([math.nan, low - 1.0, high + 1.0, rng.uniform(low, high), rng.uniform(low, high)])

    for _ in range(500):
        f = CamFields(
            station_id=rng.randrange(0, 1 << 32), station_type=rng.randrange(0, 256),
            generation_delta_time=rng.randrange(0, 1 << 20),
            latitude_deg=rng.uniform(-90.0, 90.0), longitude_deg=rng.uniform(-180.0, 180.0),
            altitude_m=anything(-1000.0, 8000.0), position_confidence_m=anything(0.0, 41.0),
            heading_deg=anything(-720.0, 720.0), heading_confidence_deg=anything(0.1, 12.7),
            speed_mps=anything(-5.0, 164.0), speed_confidence_mps=anything(0.01, 1.27),
            drive_direction=rng.choice(['forward', 'backward', 'unavailable', 'sideways']),
            vehicle_length_m=anything(0.1, 102.3), vehicle_width_m=anything(0.1, 6.2),
            longitudinal_acceleration_mps2=anything(-16.0, 16.0))
        data = encode_cam(f)
        assert data == _encode(f, by_pycrate=True), f
        assert _same(decode_cam(data), _decode_any(data))
    # with a low-frequency container pycrate writes it, and the reader reads it back
    lf = encode_cam(tram_cam())
    assert lf == _encode(tram_cam(), by_pycrate=True) and decode_cam(lf).vehicle_role == tram_cam().vehicle_role


@pytest.mark.skipif(not VECTORS.exists(), reason=f'the V2X captures are not at {VECTORS}')
def test_third_party_cams_written_again_by_the_direct_writer():
    """The real captures' CAMs, read and written again without their low-frequency
    container: the direct writer gives pycrate's bytes, and they read back to the fields."""
    from rcas_v2x_bridge.cam_codec import _encode

    for name, data in vectors().items():
        f = dataclasses.replace(decode_cam(data), vehicle_role=None)
        written = encode_cam(f)
        assert written == _encode(f, by_pycrate=True), name
        assert decode_cam(written) == f, name
