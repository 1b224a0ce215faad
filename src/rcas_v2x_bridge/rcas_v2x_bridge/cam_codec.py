"""CAM (EN 302 637-2 v1.4.1, protocolVersion 2) in UPER, to and from SI values.

The ASN.1 is pycrate's precompiled ETSI module ITS_CAM_2. Conversions follow the
CDD: latitude/longitude in 1e-7 degree, altitude 0.01 m, speed 0.01 m/s,
heading 0.1 degree, vehicle length and width 0.1 m, acceleration 0.1 m/s^2;
values are clamped to their valid range, NaN becomes the standard
"unavailable" value. Confidences are 95 % bounds.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any

from pycrate_asn1dir import ITS_CAM_2

PROTOCOL_VERSION = 2
MESSAGE_ID_CAM = 2
_CAM = ITS_CAM_2.CAM_PDU_Descriptions.CAM


class CodecError(ValueError):
    """Bytes the bridge cannot read (frame, GN packet, CAM, DENM) or values it cannot write.

    ``reason`` is the stable part of the message, what diagnostics count by;
    ``detail`` names the offending value.
    """

    def __init__(self, reason: str, detail: str = '') -> None:
        super().__init__(f'{reason}: {detail}' if detail else reason)
        self.reason = reason
        self.detail = detail


@dataclass(frozen=True)
class CamFields:
    """A CAM in SI units (NaN: unavailable)."""

    station_id: int
    station_type: int
    generation_delta_time: int
    latitude_deg: float
    longitude_deg: float
    altitude_m: float = math.nan
    position_confidence_m: float = math.nan   # semi-major axis, 95 %
    heading_deg: float = math.nan
    heading_confidence_deg: float = math.nan
    speed_mps: float = math.nan
    speed_confidence_mps: float = math.nan
    drive_direction: str = 'forward'
    vehicle_length_m: float = math.nan
    vehicle_width_m: float = math.nan
    longitudinal_acceleration_mps2: float = math.nan
    vehicle_role: str | None = None            # set: a low-frequency container goes out
    protocol_version: int = PROTOCOL_VERSION


def to_etsi(value: float, scale: float, low: int, high: int, unavailable: int) -> int:
    """SI value -> ETSI integer, clamped to [low, high]; NaN -> unavailable."""
    if value is None or not math.isfinite(value):
        return unavailable
    return int(min(max(round(value * scale), low), high))


def from_etsi(value: int, scale: float, unavailable: int | None) -> float:
    """ETSI integer -> SI value; the unavailable value -> NaN."""
    return math.nan if unavailable is not None and value == unavailable else value / scale


def uper_encode(pdu: Any, value: dict[str, Any], name: str) -> bytes:
    """UPER bytes of a facilities PDU (CAM, DENM) from its pycrate value."""
    try:
        pdu.set_val(value)
        return pdu.to_uper()
    except Exception as exc:  # pycrate raises its own error types
        raise CodecError(f'cannot encode {name}', str(exc)) from exc


def uper_decode(pdu: Any, data: bytes, name: str, message_id: int) -> dict[str, Any]:
    """The pycrate value of a UPER facilities PDU, after checking its ItsPduHeader."""
    if len(data) < 6:
        raise CodecError(f'too short for a {name}', f'{len(data)} bytes')
    # ItsPduHeader: protocolVersion and messageID are the first two octets.
    if data[1] != message_id:
        raise CodecError(f'messageID is not a {name} ({message_id})', f'messageID {data[1]}')
    if data[0] != PROTOCOL_VERSION:
        # Version 1 bytes decode without error but to wrong values under version 2.
        raise CodecError('protocolVersion not supported (only 2): rejected, not misread',
                         f'protocolVersion {data[0]}')
    try:
        pdu.from_uper(data)
        return pdu.get_val()
    except Exception as exc:
        raise CodecError(f'malformed {name}', str(exc)) from exc


def encode_cam(f: CamFields) -> bytes:
    """UPER bytes of a CAM with the basic and high-frequency containers (and low-frequency
    container when vehicle_role is set).

    Without a low-frequency container the CAM has a fixed shape and is written straight
    as its bits (the same bytes as pycrate's, tested; `python bench/cam_codec.py`: about a
    tenth of pycrate's time); with one, pycrate writes it.
    """
    return _encode(f)


def _encode(f: CamFields, by_pycrate: bool = False) -> bytes:
    if not 0 <= f.station_id <= 4294967295:
        raise CodecError(f'stationID {f.station_id} is outside 0..4294967295')
    if not (math.isfinite(f.latitude_deg) and math.isfinite(f.longitude_deg)):
        raise CodecError('a CAM needs a position (latitude and longitude)')
    semi = to_etsi(f.position_confidence_m, 100, 0, 4094, 4095)
    heading = to_etsi(f.heading_deg % 360.0 if math.isfinite(f.heading_deg) else f.heading_deg,
                      10, 0, 3599, 3601)
    heading_conf = to_etsi(f.heading_confidence_deg, 10, 1, 126, 127)
    speed = to_etsi(max(f.speed_mps, 0.0) if math.isfinite(f.speed_mps) else f.speed_mps, 100, 0, 16382, 16383)
    speed_conf = to_etsi(f.speed_confidence_mps, 100, 1, 126, 127)
    drive = f.drive_direction if f.drive_direction in ('forward', 'backward') else 'unavailable'
    length = to_etsi(f.vehicle_length_m, 10, 1, 1022, 1023)
    width = to_etsi(f.vehicle_width_m, 10, 1, 61, 62)
    accel = to_etsi(f.longitudinal_acceleration_mps2, 10, -160, 160, 161)
    lat = to_etsi(f.latitude_deg, 1e7, -900000000, 900000000, 900000001)
    lon = to_etsi(f.longitude_deg, 1e7, -1800000000, 1800000000, 1800000001)
    alt = to_etsi(f.altitude_m, 100, -100000, 800000, 800001)
    delta = int(f.generation_delta_time) % 65536
    if not by_pycrate and f.vehicle_role is None and 0 <= int(f.station_type) <= 255:
        return _write_common((PROTOCOL_VERSION, MESSAGE_ID_CAM, int(f.station_id), delta, 0, 0, 0, 0,
                              int(f.station_type), lat + 900000000, lon + 1800000000, semi, semi, 3601,
                              alt + 100000, _ALTITUDE_UNAVAILABLE, 0, 0, 0, heading, heading_conf - 1, speed,
                              speed_conf - 1, _DRIVE_INDEX[drive], length - 1, _NO_TRAILER, width - 1,
                              accel + 160, 102, 2046, _CURVATURE_UNAVAILABLE, 0, _MODE_UNAVAILABLE,
                              65533, _YAW_RATE_UNAVAILABLE))
    hf = {
        'heading': {'headingValue': heading, 'headingConfidence': heading_conf},
        'speed': {'speedValue': speed, 'speedConfidence': speed_conf},
        'driveDirection': drive,
        'vehicleLength': {'vehicleLengthValue': length, 'vehicleLengthConfidenceIndication': 'noTrailerPresent'},
        'vehicleWidth': width,
        'longitudinalAcceleration': {'longitudinalAccelerationValue': accel,
                                     'longitudinalAccelerationConfidence': 102},
        'curvature': {'curvatureValue': 1023, 'curvatureConfidence': 'unavailable'},
        'curvatureCalculationMode': 'unavailable',
        'yawRate': {'yawRateValue': 32767, 'yawRateConfidence': 'unavailable'},
    }
    params: dict[str, Any] = {
        'basicContainer': {
            'stationType': int(f.station_type),
            'referencePosition': {
                'latitude': lat, 'longitude': lon,
                'positionConfidenceEllipse': {'semiMajorConfidence': semi, 'semiMinorConfidence': semi,
                                              'semiMajorOrientation': 3601},
                'altitude': {'altitudeValue': alt, 'altitudeConfidence': 'unavailable'},
            },
        },
        'highFrequencyContainer': ('basicVehicleContainerHighFrequency', hf),
    }
    if f.vehicle_role is not None:
        params['lowFrequencyContainer'] = ('basicVehicleContainerLowFrequency', {
            'vehicleRole': f.vehicle_role, 'exteriorLights': (0, 8), 'pathHistory': []})
    value = {'header': {'protocolVersion': PROTOCOL_VERSION, 'messageID': MESSAGE_ID_CAM,
                        'stationID': int(f.station_id)},
             'cam': {'generationDeltaTime': delta, 'camParameters': params}}
    return uper_encode(_CAM, value, 'CAM')


def _write_common(raw: tuple[int, ...]) -> bytes:
    """The bytes of a CAM of the common shape from the raw value of each field of _FIXED
    (the value less its lower bound, an enumeration's index), padded to whole octets."""
    n = 0
    for width, value in zip(_FIXED, raw):
        n = (n << width) | value
    pad = -_FIXED_BITS % 8
    return (n << pad).to_bytes((_FIXED_BITS + pad) // 8, 'big')


_PARAMS = _CAM._cont['cam']._cont['camParameters']._cont
# the root enumerations' names by index, as the ASN.1 module has them
_DRIVE_DIRECTIONS = _PARAMS['highFrequencyContainer']._cont['basicVehicleContainerHighFrequency'] \
    ._cont['driveDirection']._cont_rev
_VEHICLE_ROLES = _PARAMS['lowFrequencyContainer']._cont['basicVehicleContainerLowFrequency'] \
    ._cont['vehicleRole']._cont_rev


def _si(station_id: int, station_type: int, delta: int, lat: int, lon: int, alt: int, semi: int,
        heading: int, heading_conf: int, speed: int, speed_conf: int, drive: str, length: int,
        width: int, accel: int, role: str | None, version: int) -> CamFields:
    """CamFields of a CAM's ETSI integers (one home for both readers)."""
    return CamFields(
        station_id=station_id, station_type=station_type, generation_delta_time=delta,
        latitude_deg=from_etsi(lat, 1e7, 900000001),
        longitude_deg=from_etsi(lon, 1e7, 1800000001),
        altitude_m=from_etsi(alt, 100, 800001),
        position_confidence_m=math.nan if semi >= 4094 else semi / 100,
        heading_deg=from_etsi(heading, 10, 3601),
        heading_confidence_deg=math.nan if heading_conf >= 126 else heading_conf / 10,
        speed_mps=from_etsi(speed, 100, 16383),
        speed_confidence_mps=math.nan if speed_conf >= 126 else speed_conf / 100,
        drive_direction=drive,
        vehicle_length_m=from_etsi(length, 10, 1023),
        vehicle_width_m=from_etsi(width, 10, 62),
        longitudinal_acceleration_mps2=from_etsi(accel, 10, 161),
        vehicle_role=role, protocol_version=version)


# Bit widths of the CAM's fixed part in UPER (ITS_CAM_2, CDD 1.3.1): every field up to the
# yaw rate is a constrained whole number or root enumeration of a fixed width.
_FIXED = (8, 8, 32, 16,            # protocolVersion, messageID, stationID, generationDeltaTime
          1, 1, 1,                 # camParameters: extension bit, lowFrequency, specialVehicle present
          1, 8,                    # basicContainer: extension bit, stationType
          31, 32, 12, 12, 12,      # latitude, longitude, semiMajor, semiMinor, semiMajorOrientation
          20, 4,                   # altitudeValue, altitudeConfidence
          1, 1,                    # highFrequencyContainer: extension bit, alternative
          7,                       # basicVehicleContainerHighFrequency: which optional fields follow
          12, 7, 14, 7, 2,         # headingValue, headingConfidence, speedValue, speedConfidence, driveDirection
          10, 3, 6,                # vehicleLengthValue, vehicleLengthConfidenceIndication, vehicleWidth
          9, 7, 11, 3,             # longitudinalAcceleration value, confidence; curvature value, confidence
          1, 2, 16, 4)             # curvatureCalculationMode extension bit, value; yawRate value, confidence
_FIXED_BITS = sum(_FIXED)
_HF = _PARAMS['highFrequencyContainer']._cont['basicVehicleContainerHighFrequency']._cont
_ALTITUDE_UNAVAILABLE = _PARAMS['basicContainer']._cont['referencePosition']._cont['altitude'] \
    ._cont['altitudeConfidence']._cont['unavailable']
_DRIVE_INDEX = {name: _HF['driveDirection']._cont[name] for name in ('forward', 'backward', 'unavailable')}
_NO_TRAILER = _HF['vehicleLength']._cont['vehicleLengthConfidenceIndication']._cont['noTrailerPresent']
_CURVATURE_UNAVAILABLE = _HF['curvature']._cont['curvatureConfidence']._cont['unavailable']
_MODE_UNAVAILABLE = _HF['curvatureCalculationMode']._cont['unavailable']
_YAW_RATE_UNAVAILABLE = _HF['yawRate']._cont['yawRateConfidence']._cont['unavailable']
# The largest valid raw value of each field (its range less one), where the width allows more.
_FIXED_MAX = {9: 1800000001, 10: 3600000001, 13: 3601, 14: 900001, 19: 3601, 20: 126, 22: 126,
              23: 2, 24: 1022, 25: 4, 26: 61, 27: 321, 28: 102, 29: 2046, 32: 2, 33: 65533, 34: 8}

# The optional fields of the high-frequency container, in order: (width, largest valid raw
# value or None) of each part. cenDsrcTollingZone: extension bit, its ID present, latitude,
# longitude (then the ID's 27 bits when present).
_HF_OPTIONAL = (((7, None),), ((4, None),), ((10, None), (7, 126)), ((9, 321), (7, 102)),
                ((9, 321), (7, 102)), ((3, None),), ((1, 0), (1, None), (31, 1800000001), (32, 3600000001)))


def _skip(n: int, pos: int, parts: tuple[tuple[int, int | None], ...]) -> int:
    """The bit position after fields of the given widths (-1: truncated or out of range)."""
    for width, top in parts:
        if pos < width:
            return -1
        pos -= width
        if top is not None and (n >> pos) & ((1 << width) - 1) > top:
            return -1
    return pos


def _read_common(data: bytes) -> CamFields | None:
    """The CAM read straight from its bits when it has the common shape: no extensions, no
    special-vehicle container, a basic low-frequency container if any. Anything else (or any value outside its range) gives None: pycrate
    reads it (or rejects it). The bytes after the last field are not read, as pycrate
    does not.
    """
    total = 8 * len(data)
    if total < _FIXED_BITS:
        return None
    n = int.from_bytes(data, 'big')
    pos, raw = total, []
    for width in _FIXED:
        pos -= width
        raw.append((n >> pos) & ((1 << width) - 1))
    for k, top in _FIXED_MAX.items():
        if raw[k] > top:
            return None
    # extensions, an RSU high-frequency container, special vehicles
    if raw[4] or raw[6] or raw[7] or raw[16] or raw[17] or raw[31]:
        return None
    for k, parts in enumerate(_HF_OPTIONAL):
        if raw[18] & (0x40 >> k):
            pos = _skip(n, pos, parts)
            if pos < 0:
                return None
            if k == 6 and (n >> (pos + 63)) & 1:      # the tolling zone's ID
                pos = _skip(n, pos, ((27, None),))
                if pos < 0:
                    return None
    role = None
    if raw[5]:                            # lowFrequencyContainer: extension bit, vehicleRole,
        if pos < 1 + 4 + 8 + 6:           # exteriorLights, pathHistory's length
            return None
        pos -= 1
        if (n >> pos) & 1:
            return None
        pos -= 4
        role = _VEHICLE_ROLES[(n >> pos) & 0xF]
        pos -= 8 + 6
        points = (n >> pos) & 0x3F
        if points > 40:
            return None
        for _ in range(points):           # PathPoint: pathDeltaTime present, 18 + 18 + 15 bits
            if pos < 52:
                return None
            pos -= 1
            timed = (n >> pos) & 1
            pos -= 51
            if (n >> pos) & 0x7FFF > 25500:
                return None
            if timed:                     # PathDeltaTime (1..65535, ...): extension bit first
                pos = _skip(n, pos, ((1, 0), (16, 65534)))
                if pos < 0:
                    return None
    return _si(raw[2], raw[8], raw[3], raw[9] - 900000000, raw[10] - 1800000000, raw[14] - 100000,
               raw[11], raw[19], raw[20] + 1, raw[21], raw[22] + 1, _DRIVE_DIRECTIONS[raw[23]],
               raw[24] + 1, raw[26] + 1, raw[27] - 160, role, raw[0])


@functools.lru_cache(maxsize=4096)
def decode_cam(data: bytes) -> CamFields:
    """SI fields of a UPER CAM (ItsPduHeader first).

    A CAM of the common shape is read straight from its bits (about 20 us); any other
    goes through pycrate (about 150 us, 0.4 ms in a busy graph), which also rejects what
    is malformed. Remembered by its bytes (the fields are frozen): every tram's bridge in
    one process hears the same CAM. A malformed CAM raises each time.
    """
    if len(data) >= 6 and data[0] == PROTOCOL_VERSION and data[1] == MESSAGE_ID_CAM:
        fields = _read_common(data)
        if fields is not None:
            return fields
    return _decode_any(data)


def _decode_any(data: bytes) -> CamFields:
    """SI fields of any UPER CAM, by pycrate."""
    v = uper_decode(_CAM, data, 'CAM', MESSAGE_ID_CAM)
    params = v['cam']['camParameters']
    ref = params['basicContainer']['referencePosition']
    kind, hf = params['highFrequencyContainer']
    if kind != 'basicVehicleContainerHighFrequency':
        raise CodecError('high-frequency container is not a vehicle one', kind)
    lf = params.get('lowFrequencyContainer')
    role = lf[1].get('vehicleRole') if lf and lf[0] == 'basicVehicleContainerLowFrequency' else None
    return _si(v['header']['stationID'], params['basicContainer']['stationType'],
               v['cam']['generationDeltaTime'], ref['latitude'], ref['longitude'],
               ref['altitude']['altitudeValue'], ref['positionConfidenceEllipse']['semiMajorConfidence'],
               hf['heading']['headingValue'], hf['heading']['headingConfidence'],
               hf['speed']['speedValue'], hf['speed']['speedConfidence'], hf['driveDirection'],
               hf['vehicleLength']['vehicleLengthValue'], hf['vehicleWidth'],
               hf['longitudinalAcceleration']['longitudinalAccelerationValue'], role,
               v['header']['protocolVersion'])
