"""DENM (EN 302 637-3 v1.3.1, protocolVersion 2) in UPER, to and from SI values.

The ASN.1 is pycrate's precompiled ETSI module ITS_DENM_3. Times stay in
TimestampIts (ms since 2004, leap seconds counted; :mod:`rcas_v2x_bridge.its`
converts); positions in degrees, durations in seconds. A cancellation or
negation carries only the management container, as the standard asks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from pycrate_asn1dir import ITS_DENM_3

from rcas_v2x_bridge.cam_codec import PROTOCOL_VERSION, CodecError, from_etsi, to_etsi, uper_decode, uper_encode

MESSAGE_ID_DENM = 1
TERMINATIONS = ('isCancellation', 'isNegation')
_DENM = ITS_DENM_3.DENM_PDU_Descriptions.DENM


@dataclass(frozen=True)
class DenmFields:
    """A DENM in SI units (NaN: unavailable; None: container or field absent)."""

    station_id: int
    originating_station_id: int
    sequence_number: int
    detection_time_its_ms: int
    reference_time_its_ms: int
    event_latitude_deg: float
    event_longitude_deg: float
    station_type: int
    validity_duration_s: float = 600.0          # the standard's default
    transmission_interval_s: float = math.nan   # NaN: not sent
    termination: str | None = None              # 'isCancellation' / 'isNegation'
    cause_code: int | None = None               # None: no situation container
    sub_cause_code: int = 0
    information_quality: int = 0
    protocol_version: int = PROTOCOL_VERSION


def encode_denm(f: DenmFields) -> bytes:
    """UPER bytes of a DENM: management container, and the situation container unless it
    ends the event."""
    if not (math.isfinite(f.event_latitude_deg) and math.isfinite(f.event_longitude_deg)):
        raise CodecError('a DENM needs an event position (latitude and longitude)')
    if f.termination is not None and f.termination not in TERMINATIONS:
        raise CodecError(f'termination {f.termination!r} is not one of {TERMINATIONS}')
    management: dict[str, Any] = {
        'actionID': {'originatingStationID': int(f.originating_station_id),
                     'sequenceNumber': int(f.sequence_number) % 65536},
        'detectionTime': int(f.detection_time_its_ms),
        'referenceTime': int(f.reference_time_its_ms),
        'eventPosition': {
            'latitude': to_etsi(f.event_latitude_deg, 1e7, -900000000, 900000000, 900000001),
            'longitude': to_etsi(f.event_longitude_deg, 1e7, -1800000000, 1800000000, 1800000001),
            'positionConfidenceEllipse': {'semiMajorConfidence': 4095, 'semiMinorConfidence': 4095,
                                          'semiMajorOrientation': 3601},
            'altitude': {'altitudeValue': 800001, 'altitudeConfidence': 'unavailable'},
        },
        'validityDuration': to_etsi(f.validity_duration_s, 1, 0, 86400, 600),
        'stationType': int(f.station_type),
    }
    if f.termination is not None:
        management['termination'] = f.termination
    if math.isfinite(f.transmission_interval_s):
        management['transmissionInterval'] = to_etsi(f.transmission_interval_s, 1000, 1, 10000, 1)
    denm: dict[str, Any] = {'management': management}
    if f.termination is None and f.cause_code is not None:
        denm['situation'] = {'informationQuality': min(max(int(f.information_quality), 0), 7),
                             'eventType': {'causeCode': int(f.cause_code),
                                           'subCauseCode': int(f.sub_cause_code)}}
    value = {'header': {'protocolVersion': PROTOCOL_VERSION, 'messageID': MESSAGE_ID_DENM,
                        'stationID': int(f.station_id)},
             'denm': denm}
    return uper_encode(_DENM, value, 'DENM')


def decode_denm(data: bytes) -> DenmFields:
    """SI fields of a UPER DENM (ItsPduHeader first)."""
    v = uper_decode(_DENM, data, 'DENM', MESSAGE_ID_DENM)
    m = v['denm']['management']
    situation = v['denm'].get('situation')
    interval = m.get('transmissionInterval')
    return DenmFields(
        station_id=v['header']['stationID'],
        originating_station_id=m['actionID']['originatingStationID'],
        sequence_number=m['actionID']['sequenceNumber'],
        detection_time_its_ms=m['detectionTime'],
        reference_time_its_ms=m['referenceTime'],
        event_latitude_deg=from_etsi(m['eventPosition']['latitude'], 1e7, 900000001),
        event_longitude_deg=from_etsi(m['eventPosition']['longitude'], 1e7, 1800000001),
        station_type=m['stationType'],
        validity_duration_s=float(m.get('validityDuration', 600)),
        transmission_interval_s=math.nan if interval is None else interval / 1000.0,
        termination=m.get('termination'),
        cause_code=situation['eventType']['causeCode'] if situation else None,
        sub_cause_code=situation['eventType']['subCauseCode'] if situation else 0,
        information_quality=situation['informationQuality'] if situation else 0,
        protocol_version=v['header']['protocolVersion'],
    )
