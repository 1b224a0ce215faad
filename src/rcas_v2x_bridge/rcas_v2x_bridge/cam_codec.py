"""CAM (EN 302 637-2 v1.4.1, protocolVersion 2) in UPER, to and from SI values.

The ASN.1 is pycrate's precompiled ETSI module ITS_CAM_2. Conversions follow the
CDD: latitude/longitude in 1e-7 degree, altitude 0.01 m, speed 0.01 m/s,
heading 0.1 degree, vehicle length and width 0.1 m, acceleration 0.1 m/s^2;
values are clamped to their valid range, NaN becomes the standard
"unavailable" value. Confidences are 95 % bounds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from pycrate_asn1dir import ITS_CAM_2

PROTOCOL_VERSION = 2
MESSAGE_ID_CAM = 2
_CAM = ITS_CAM_2.CAM_PDU_Descriptions.CAM


class CodecError(ValueError):
    """Bytes that are not a CAM this codec can read, or values it cannot write."""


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


def _to_int(value: float, scale: float, low: int, high: int, unavailable: int) -> int:
    """SI value -> ETSI integer, clamped to [low, high]; NaN -> unavailable."""
    if value is None or not math.isfinite(value):
        return unavailable
    return int(min(max(round(value * scale), low), high))


def _from_int(value: int, scale: float, unavailable: int | None) -> float:
    return math.nan if unavailable is not None and value == unavailable else value / scale


def encode_cam(f: CamFields) -> bytes:
    """UPER bytes of a CAM with the basic and high-frequency containers (and low-frequency
    container when vehicle_role is set)."""
    if not 0 <= f.station_id <= 4294967295:
        raise CodecError(f'stationID {f.station_id} is outside 0..4294967295')
    if not (math.isfinite(f.latitude_deg) and math.isfinite(f.longitude_deg)):
        raise CodecError('a CAM needs a position (latitude and longitude)')
    semi = _to_int(f.position_confidence_m, 100, 0, 4094, 4095)
    heading = _to_int(f.heading_deg % 360.0 if math.isfinite(f.heading_deg) else f.heading_deg,
                      10, 0, 3599, 3601)
    hf = {
        'heading': {'headingValue': heading,
                    'headingConfidence': _to_int(f.heading_confidence_deg, 10, 1, 126, 127)},
        'speed': {'speedValue': _to_int(max(f.speed_mps, 0.0) if math.isfinite(f.speed_mps) else f.speed_mps,
                                        100, 0, 16382, 16383),
                  'speedConfidence': _to_int(f.speed_confidence_mps, 100, 1, 126, 127)},
        'driveDirection': f.drive_direction if f.drive_direction in ('forward', 'backward') else 'unavailable',
        'vehicleLength': {'vehicleLengthValue': _to_int(f.vehicle_length_m, 10, 1, 1022, 1023),
                          'vehicleLengthConfidenceIndication': 'noTrailerPresent'},
        'vehicleWidth': _to_int(f.vehicle_width_m, 10, 1, 61, 62),
        'longitudinalAcceleration': {
            'longitudinalAccelerationValue': _to_int(f.longitudinal_acceleration_mps2, 10, -160, 160, 161),
            'longitudinalAccelerationConfidence': 102},
        'curvature': {'curvatureValue': 1023, 'curvatureConfidence': 'unavailable'},
        'curvatureCalculationMode': 'unavailable',
        'yawRate': {'yawRateValue': 32767, 'yawRateConfidence': 'unavailable'},
    }
    params: dict[str, Any] = {
        'basicContainer': {
            'stationType': int(f.station_type),
            'referencePosition': {
                'latitude': _to_int(f.latitude_deg, 1e7, -900000000, 900000000, 900000001),
                'longitude': _to_int(f.longitude_deg, 1e7, -1800000000, 1800000000, 1800000001),
                'positionConfidenceEllipse': {'semiMajorConfidence': semi, 'semiMinorConfidence': semi,
                                              'semiMajorOrientation': 3601},
                'altitude': {'altitudeValue': _to_int(f.altitude_m, 100, -100000, 800000, 800001),
                             'altitudeConfidence': 'unavailable'},
            },
        },
        'highFrequencyContainer': ('basicVehicleContainerHighFrequency', hf),
    }
    if f.vehicle_role is not None:
        params['lowFrequencyContainer'] = ('basicVehicleContainerLowFrequency', {
            'vehicleRole': f.vehicle_role, 'exteriorLights': (0, 8), 'pathHistory': []})
    value = {'header': {'protocolVersion': PROTOCOL_VERSION, 'messageID': MESSAGE_ID_CAM,
                        'stationID': int(f.station_id)},
             'cam': {'generationDeltaTime': int(f.generation_delta_time) % 65536, 'camParameters': params}}
    try:
        _CAM.set_val(value)
        return _CAM.to_uper()
    except Exception as exc:  # pycrate raises its own error types
        raise CodecError(f'cannot encode CAM: {exc}') from exc


def decode_cam(data: bytes) -> CamFields:
    """SI fields of a UPER CAM (ItsPduHeader first)."""
    if len(data) < 6:
        raise CodecError(f'{len(data)} bytes are too short for a CAM')
    # ItsPduHeader: protocolVersion and messageID are the first two octets.
    if data[1] != MESSAGE_ID_CAM:
        raise CodecError(f'messageID {data[1]} is not a CAM (2)')
    if data[0] != PROTOCOL_VERSION:
        # Version 1 bytes decode without error but to wrong values under version 2.
        raise CodecError(f'protocolVersion {data[0]} is not supported (only 2): rejected, not misread')
    try:
        _CAM.from_uper(data)
        v = _CAM.get_val()
    except Exception as exc:
        raise CodecError(f'malformed CAM: {exc}') from exc
    params = v['cam']['camParameters']
    ref = params['basicContainer']['referencePosition']
    kind, hf = params['highFrequencyContainer']
    if kind != 'basicVehicleContainerHighFrequency':
        raise CodecError(f'high-frequency container {kind} is not a vehicle one')
    lf = params.get('lowFrequencyContainer')
    role = lf[1].get('vehicleRole') if lf and lf[0] == 'basicVehicleContainerLowFrequency' else None
    semi = ref['positionConfidenceEllipse']['semiMajorConfidence']
    return CamFields(
        station_id=v['header']['stationID'],
        station_type=params['basicContainer']['stationType'],
        generation_delta_time=v['cam']['generationDeltaTime'],
        latitude_deg=_from_int(ref['latitude'], 1e7, 900000001),
        longitude_deg=_from_int(ref['longitude'], 1e7, 1800000001),
        altitude_m=_from_int(ref['altitude']['altitudeValue'], 100, 800001),
        position_confidence_m=math.nan if semi >= 4094 else semi / 100,
        heading_deg=_from_int(hf['heading']['headingValue'], 10, 3601),
        heading_confidence_deg=math.nan if hf['heading']['headingConfidence'] >= 126
        else hf['heading']['headingConfidence'] / 10,
        speed_mps=_from_int(hf['speed']['speedValue'], 100, 16383),
        speed_confidence_mps=math.nan if hf['speed']['speedConfidence'] >= 126
        else hf['speed']['speedConfidence'] / 100,
        drive_direction=hf['driveDirection'],
        vehicle_length_m=_from_int(hf['vehicleLength']['vehicleLengthValue'], 10, 1023),
        vehicle_width_m=_from_int(hf['vehicleWidth'], 10, 62),
        longitudinal_acceleration_mps2=_from_int(
            hf['longitudinalAcceleration']['longitudinalAccelerationValue'], 10, 161),
        vehicle_role=role,
        protocol_version=v['header']['protocolVersion'],
    )
