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
    container when vehicle_role is set)."""
    if not 0 <= f.station_id <= 4294967295:
        raise CodecError(f'stationID {f.station_id} is outside 0..4294967295')
    if not (math.isfinite(f.latitude_deg) and math.isfinite(f.longitude_deg)):
        raise CodecError('a CAM needs a position (latitude and longitude)')
    semi = to_etsi(f.position_confidence_m, 100, 0, 4094, 4095)
    heading = to_etsi(f.heading_deg % 360.0 if math.isfinite(f.heading_deg) else f.heading_deg,
                      10, 0, 3599, 3601)
    hf = {
        'heading': {'headingValue': heading,
                    'headingConfidence': to_etsi(f.heading_confidence_deg, 10, 1, 126, 127)},
        'speed': {'speedValue': to_etsi(max(f.speed_mps, 0.0) if math.isfinite(f.speed_mps) else f.speed_mps,
                                        100, 0, 16382, 16383),
                  'speedConfidence': to_etsi(f.speed_confidence_mps, 100, 1, 126, 127)},
        'driveDirection': f.drive_direction if f.drive_direction in ('forward', 'backward') else 'unavailable',
        'vehicleLength': {'vehicleLengthValue': to_etsi(f.vehicle_length_m, 10, 1, 1022, 1023),
                          'vehicleLengthConfidenceIndication': 'noTrailerPresent'},
        'vehicleWidth': to_etsi(f.vehicle_width_m, 10, 1, 61, 62),
        'longitudinalAcceleration': {
            'longitudinalAccelerationValue': to_etsi(f.longitudinal_acceleration_mps2, 10, -160, 160, 161),
            'longitudinalAccelerationConfidence': 102},
        'curvature': {'curvatureValue': 1023, 'curvatureConfidence': 'unavailable'},
        'curvatureCalculationMode': 'unavailable',
        'yawRate': {'yawRateValue': 32767, 'yawRateConfidence': 'unavailable'},
    }
    params: dict[str, Any] = {
        'basicContainer': {
            'stationType': int(f.station_type),
            'referencePosition': {
                'latitude': to_etsi(f.latitude_deg, 1e7, -900000000, 900000000, 900000001),
                'longitude': to_etsi(f.longitude_deg, 1e7, -1800000000, 1800000000, 1800000001),
                'positionConfidenceEllipse': {'semiMajorConfidence': semi, 'semiMinorConfidence': semi,
                                              'semiMajorOrientation': 3601},
                'altitude': {'altitudeValue': to_etsi(f.altitude_m, 100, -100000, 800000, 800001),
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
    return uper_encode(_CAM, value, 'CAM')


@functools.lru_cache(maxsize=4096)
def decode_cam(data: bytes) -> CamFields:
    """SI fields of a UPER CAM (ItsPduHeader first).

    Remembered by its bytes (the fields are frozen): every tram's bridge in one process
    hears the same CAM, and a UPER decode costs about 0.5 ms. A malformed CAM raises each
    time.
    """
    v = uper_decode(_CAM, data, 'CAM', MESSAGE_ID_CAM)
    params = v['cam']['camParameters']
    ref = params['basicContainer']['referencePosition']
    kind, hf = params['highFrequencyContainer']
    if kind != 'basicVehicleContainerHighFrequency':
        raise CodecError('high-frequency container is not a vehicle one', kind)
    lf = params.get('lowFrequencyContainer')
    role = lf[1].get('vehicleRole') if lf and lf[0] == 'basicVehicleContainerLowFrequency' else None
    semi = ref['positionConfidenceEllipse']['semiMajorConfidence']
    return CamFields(
        station_id=v['header']['stationID'],
        station_type=params['basicContainer']['stationType'],
        generation_delta_time=v['cam']['generationDeltaTime'],
        latitude_deg=from_etsi(ref['latitude'], 1e7, 900000001),
        longitude_deg=from_etsi(ref['longitude'], 1e7, 1800000001),
        altitude_m=from_etsi(ref['altitude']['altitudeValue'], 100, 800001),
        position_confidence_m=math.nan if semi >= 4094 else semi / 100,
        heading_deg=from_etsi(hf['heading']['headingValue'], 10, 3601),
        heading_confidence_deg=math.nan if hf['heading']['headingConfidence'] >= 126
        else hf['heading']['headingConfidence'] / 10,
        speed_mps=from_etsi(hf['speed']['speedValue'], 100, 16383),
        speed_confidence_mps=math.nan if hf['speed']['speedConfidence'] >= 126
        else hf['speed']['speedConfidence'] / 100,
        drive_direction=hf['driveDirection'],
        vehicle_length_m=from_etsi(hf['vehicleLength']['vehicleLengthValue'], 10, 1023),
        vehicle_width_m=from_etsi(hf['vehicleWidth'], 10, 62),
        longitudinal_acceleration_mps2=from_etsi(
            hf['longitudinalAcceleration']['longitudinalAccelerationValue'], 10, 161),
        vehicle_role=role,
        protocol_version=v['header']['protocolVersion'],
    )
