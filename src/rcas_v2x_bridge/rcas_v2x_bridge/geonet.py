"""GeoNetworking (EN 302 636-4-1) and BTP-B (EN 302 636-5-1) headers, built and parsed.

A GN packet as this module sees it starts with the 4-byte basic header (no link
layer; :mod:`rcas_v2x_bridge.link` adds and strips Ethernet / 802.11):

    basic header -> [IEEE 1609.2 secured wrapper] -> common header
    -> extended header -> BTP-B -> facilities PDU (CAM / DENM, UPER)

We build single-hop broadcast (CAM) and geo-broadcast circle (DENM) packets
(:mod:`rcas_v2x_bridge.station` signs them). We receive unsecured and signed packets
with single-hop, topologically-scoped or geo-broadcast extended headers; the 1609.2
``Ieee1609Dot2Data`` wrapper goes to the ``unwrap`` function the caller chooses
(:mod:`rcas_v2x_bridge.security`). Everything else is
rejected with a :class:`~rcas_v2x_bridge.cam_codec.CodecError` that says why.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

from typing import Callable

from rcas_v2x_bridge.cam_codec import CodecError
from rcas_v2x_bridge.security import Secured, unverified

GN_VERSION = 1
ETHERTYPE_GN = 0x8947
BTP_PORT_CAM = 2001
BTP_PORT_DENM = 2002

NH_COMMON, NH_SECURED = 1, 2          # basic header next header
NH_BTP_A, NH_BTP_B = 1, 2             # common header next header
HT_BEACON = 0x10
HT_GEOUNICAST = 0x20
HT_GEOANYCAST = (0x30, 0x31, 0x32)
HT_GEOBROADCAST = (0x40, 0x41, 0x42)   # circle, rectangle, ellipse
HT_SHB, HT_TSB = 0x50, 0x51           # single-hop / topologically-scoped broadcast
TC_CAM, TC_DENM = 2, 1                 # traffic classes real stations use

_LPV = struct.Struct('>QIiiHH')        # long position vector, 24 bytes
_COMMON = struct.Struct('>BBBBHBB')    # 8 bytes
_GBC_AREA = struct.Struct('>iiHHHH')   # centre lat/lon, distance a/b, angle, reserved
_BTP_B = struct.Struct('>HH')
_LIFETIME_BASES_S = (0.05, 1.0, 10.0, 100.0)


@dataclass(frozen=True)
class PositionVector:
    """GN long position vector: who sent the packet, where and how fast."""

    station_type: int          # ITS-S type in the GN address (tram: 11)
    mid: int                   # 48-bit link-layer address in the GN address
    timestamp_ms: int          # TimestampIts mod 2^32
    latitude_deg: float
    longitude_deg: float
    speed_mps: float
    heading_deg: float
    position_accurate: bool = False
    manual: bool = False


@dataclass(frozen=True)
class GeoArea:
    """Geo-broadcast destination area (circle: distance_b_m = 0, angle 0)."""

    latitude_deg: float
    longitude_deg: float
    distance_a_m: int
    distance_b_m: int = 0
    angle_deg: int = 0


@dataclass(frozen=True)
class GnPacket:
    """One GN/BTP-B packet with the facilities PDU it carries."""

    header_type: int            # HT << 4 | HST (0x50 single-hop broadcast, 0x40 GBC circle...)
    source: PositionVector
    btp_port: int
    payload: bytes              # the facilities PDU (UPER)
    traffic_class: int = TC_CAM
    lifetime_s: float = 1.0
    hop_limit: int = 1
    sequence_number: int = 0    # multi-hop packets only
    area: GeoArea | None = None
    btp_port_info: int = 0
    security: Secured | None = None   # the IEEE 1609.2 wrapper it came in (None: unsecured)

    @property
    def secured(self) -> bool:
        return self.security is not None

    @property
    def psid(self) -> int | None:
        return self.security.psid if self.security is not None else None


def gn_mid(station_id: int) -> int:
    """A locally administered 48-bit MID for a station id (02:00 + the 32-bit id)."""
    return (0x0200 << 32) | (station_id & 0xFFFFFFFF)


def _lifetime_byte(lifetime_s: float) -> int:
    for base, unit in reversed(list(enumerate(_LIFETIME_BASES_S))):
        mult = round(lifetime_s / unit)
        if 1 <= mult <= 63 and abs(mult * unit - lifetime_s) < 1e-9:
            return mult << 2 | base
    for base, unit in enumerate(_LIFETIME_BASES_S):
        mult = math.ceil(lifetime_s / unit)
        if mult <= 63:
            return max(mult, 1) << 2 | base
    return 63 << 2 | 3


def _lifetime_s(byte: int) -> float:
    return (byte >> 2) * _LIFETIME_BASES_S[byte & 3]


def _pack_pv(pv: PositionVector) -> bytes:
    address = (int(pv.manual) << 63) | ((pv.station_type & 0x1F) << 58) | (pv.mid & 0xFFFFFFFFFFFF)
    speed = min(max(round(pv.speed_mps * 100), -16384), 16383) if math.isfinite(pv.speed_mps) else 0
    heading = round((pv.heading_deg % 360.0) * 10) % 3600 if math.isfinite(pv.heading_deg) else 0
    return _LPV.pack(address, pv.timestamp_ms & 0xFFFFFFFF,
                     round(pv.latitude_deg * 1e7), round(pv.longitude_deg * 1e7),
                     (int(pv.position_accurate) << 15) | (speed & 0x7FFF), heading)


def _unpack_pv(data: bytes, offset: int) -> PositionVector:
    address, ts, lat, lon, pai_speed, heading = _LPV.unpack_from(data, offset)
    speed = pai_speed & 0x7FFF
    if speed & 0x4000:      # 15-bit two's complement
        speed -= 0x8000
    return PositionVector(station_type=(address >> 58) & 0x1F, mid=address & 0xFFFFFFFFFFFF,
                          timestamp_ms=ts, latitude_deg=lat / 1e7, longitude_deg=lon / 1e7,
                          speed_mps=speed / 100.0, heading_deg=heading / 10.0,
                          position_accurate=bool(pai_speed >> 15), manual=bool(address >> 63))


def encode_packet(p: GnPacket) -> bytes:
    """Bytes of an unsecured GN packet: single-hop broadcast or geo-broadcast."""
    if p.header_type == HT_SHB:
        extended = _pack_pv(p.source) + bytes(4)           # + media-dependent (DCC) field
    elif p.header_type in HT_GEOBROADCAST:
        if p.area is None:
            raise CodecError('a geo-broadcast packet needs a destination area')
        a = p.area
        extended = (struct.pack('>HH', p.sequence_number & 0xFFFF, 0) + _pack_pv(p.source)
                    + _GBC_AREA.pack(round(a.latitude_deg * 1e7), round(a.longitude_deg * 1e7),
                                     a.distance_a_m, a.distance_b_m, a.angle_deg, 0))
    else:
        raise CodecError(f'sending header type 0x{p.header_type:02x} is not supported')
    btp = _BTP_B.pack(p.btp_port, p.btp_port_info)
    basic = bytes((GN_VERSION << 4 | NH_COMMON, 0, _lifetime_byte(p.lifetime_s), p.hop_limit))
    common = _COMMON.pack(NH_BTP_B << 4, p.header_type, p.traffic_class, 0x80,  # flags: mobile
                          len(btp) + len(p.payload), p.hop_limit, 0)
    return basic + common + extended + btp + p.payload


def decode_packet(data: bytes, unwrap: Callable[[bytes], Secured] = unverified) -> GnPacket:
    """Parse a GN packet (basic header first) down to its BTP-B payload.

    Args:
        unwrap: what to do with an IEEE 1609.2 wrapper (next header 2): by default the
            payload is taken unchecked; a :class:`~rcas_v2x_bridge.security.Verifier`'s
            ``verify`` checks it (and raises SecurityError).
    """
    if len(data) < 4:
        raise CodecError('too short for a GN basic header', f'{len(data)} bytes')
    version, next_header = data[0] >> 4, data[0] & 0x0F
    if version != GN_VERSION:
        raise CodecError(f'GeoNetworking version not supported (only {GN_VERSION})', f'version {version}')
    lifetime_s, hop_limit = _lifetime_s(data[2]), data[3]
    rest, security = data[4:], None
    if next_header == NH_SECURED:
        security = unwrap(rest)
        rest = security.payload
    elif next_header != NH_COMMON:
        raise CodecError('GN basic header next header is neither common (1) nor secured (2)', str(next_header))
    if len(rest) < _COMMON.size:
        raise CodecError('too short for a GN common header', f'{len(rest)} bytes')
    nh, header_type, tc, _flags, payload_len, _mhl, _ = _COMMON.unpack_from(rest)
    offset, seq, area = _COMMON.size, 0, None
    if header_type == HT_SHB:
        need = _LPV.size + 4
    elif header_type == HT_TSB:
        need = 4 + _LPV.size
    elif header_type in HT_GEOBROADCAST:
        need = 4 + _LPV.size + _GBC_AREA.size
    elif header_type == HT_BEACON:
        raise CodecError('a GN beacon carries no BTP payload')
    else:
        raise CodecError('GN header type not supported', f'0x{header_type:02x}')
    if len(rest) < offset + need:
        raise CodecError('packet ends inside the GN extended header', f'0x{header_type:02x}')
    if header_type == HT_SHB:
        source = _unpack_pv(rest, offset)
    else:
        seq = struct.unpack_from('>H', rest, offset)[0]
        source = _unpack_pv(rest, offset + 4)
        if header_type in HT_GEOBROADCAST:
            lat, lon, da, db, angle, _ = _GBC_AREA.unpack_from(rest, offset + 4 + _LPV.size)
            area = GeoArea(lat / 1e7, lon / 1e7, da, db, angle)
    offset += need
    if nh >> 4 != NH_BTP_B:
        raise CodecError('GN common header next header is not BTP-B (2)', str(nh >> 4))
    body = rest[offset:offset + payload_len]
    if len(body) < payload_len or payload_len < _BTP_B.size:
        raise CodecError('GN payload length does not fit the packet', f'{payload_len} > {len(rest) - offset} bytes')
    port, port_info = _BTP_B.unpack_from(body)
    return GnPacket(header_type=header_type, source=source, btp_port=port,
                    payload=bytes(body[_BTP_B.size:]), traffic_class=tc, lifetime_s=lifetime_s,
                    hop_limit=hop_limit, sequence_number=seq, area=area, btp_port_info=port_info,
                    security=security)
