"""The bridge's wire logic without ROS: own CAM/DENM -> GN packet bytes, GN packet -> CAM/DENM.

Receive dispatches on the BTP-B destination port, then on ItsPduHeader
protocolVersion and messageID (a port that does not match its messageID is
rejected). Our own packets heard back are recognised by the GN source address.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

from rcas_v2x_bridge.cam_codec import MESSAGE_ID_CAM, CamFields, CodecError, decode_cam, encode_cam
from rcas_v2x_bridge.denm_codec import MESSAGE_ID_DENM, DenmFields, decode_denm, encode_denm
from rcas_v2x_bridge.geonet import (
    BTP_PORT_CAM,
    BTP_PORT_DENM,
    HT_GEOBROADCAST,
    HT_SHB,
    NH_SECURED,
    TC_CAM,
    TC_DENM,
    GeoArea,
    GnPacket,
    PositionVector,
    decode_packet,
    encode_packet,
    gn_mid,
)
from rcas_v2x_bridge.its import east_north_m, timestamp_its_ms
from rcas_v2x_bridge.security import PSID_CA, PSID_DEN, SecurityError, Secured, Signer, unverified



@dataclass(frozen=True)
class Received:
    """A packet from another station, decoded: exactly one of cam / denm is set."""

    packet: GnPacket
    cam: CamFields | None = None
    denm: DenmFields | None = None


class OwnPacket(Exception):
    """Our own transmission heard back (multicast loop, shared medium): not an error."""


def source_vector(station_id: int, station_type: int, t_unix_s: float, latitude_deg: float,
                  longitude_deg: float, speed_mps: float, heading_deg: float) -> PositionVector:
    return PositionVector(station_type, gn_mid(station_id), timestamp_its_ms(t_unix_s) % (1 << 32),
                          latitude_deg, longitude_deg, speed_mps, heading_deg, position_accurate=True)


def secure(gn: bytes, signer: Signer, psid: int, t_unix_s: float) -> bytes:
    """An unsecured GN packet made a secured one: basic header next header 2, and the
    common header and everything after it signed (TS 103 097 SignedData)."""
    return bytes((gn[0] & 0xF0 | NH_SECURED,)) + gn[1:4] + signer.sign(gn[4:], psid, t_unix_s)


def cam_packet(cam: CamFields, t_unix_s: float, signer: Signer | None = None,
               uper: bytes | None = None) -> bytes:
    """GN single-hop broadcast + BTP-B 2001 + the CAM (signed when a signer is given).

    ``uper``: the CAM's bytes when they are encoded already (``cam`` their decoded fields,
    for the GN header): sent as they are, where encoding the fields again would turn an
    outOfRange confidence into unavailable."""
    source = source_vector(cam.station_id, cam.station_type, t_unix_s, cam.latitude_deg,
                           cam.longitude_deg, cam.speed_mps, cam.heading_deg)
    gn = encode_packet(GnPacket(HT_SHB, source, BTP_PORT_CAM, encode_cam(cam) if uper is None else uper,
                                traffic_class=TC_CAM, lifetime_s=1.0, hop_limit=1))
    return gn if signer is None else secure(gn, signer, PSID_CA, t_unix_s)


def denm_packet(denm: DenmFields, source: PositionVector, sequence_number: int,
                radius_m: int, signer: Signer | None = None, t_unix_s: float = math.nan) -> bytes:
    """GN geo-broadcast circle around the event + BTP-B 2002 + the DENM (signed at
    ``t_unix_s`` when a signer is given)."""
    area = GeoArea(denm.event_latitude_deg, denm.event_longitude_deg, radius_m)
    gn = encode_packet(GnPacket(HT_GEOBROADCAST[0], source, BTP_PORT_DENM, encode_denm(denm),
                                traffic_class=TC_DENM, lifetime_s=1.0, hop_limit=10,
                                sequence_number=sequence_number, area=area))
    return gn if signer is None else secure(gn, signer, PSID_DEN, t_unix_s)


def inside_area(packet: GnPacket, latitude_deg: float, longitude_deg: float) -> bool:
    """Whether a position is inside a geo-broadcast packet's destination area (EN 302 931:
    circle, rectangle, ellipse; the GN router delivers a GBC packet only inside it). True
    for packets without an area."""
    a = packet.area
    if a is None or packet.header_type not in HT_GEOBROADCAST:
        return True
    # local east/north metres from the centre (an equirectangular view: areas are km wide)
    east, north = east_north_m(a.latitude_deg, a.longitude_deg, latitude_deg, longitude_deg)
    # the area's axis a points at `angle` clockwise from north
    th = math.radians(a.angle_deg)
    x = east * math.sin(th) + north * math.cos(th)
    y = east * math.cos(th) - north * math.sin(th)
    da, db = float(a.distance_a_m), float(a.distance_b_m or a.distance_a_m)
    if packet.header_type == HT_GEOBROADCAST[0]:
        return math.hypot(east, north) <= da
    if packet.header_type == HT_GEOBROADCAST[1]:
        return abs(x) <= da and abs(y) <= db
    return (x / da) ** 2 + (y / db) ** 2 <= 1.0


def receive(data: bytes, own_station_id: int | None = None,
            unwrap: Callable[[bytes], Secured] = unverified) -> Received:
    """Decode one GN packet from the medium.

    Args:
        unwrap: what to do with an IEEE 1609.2 wrapper (default: take it unchecked; a
            Verifier's ``verify`` checks it).

    Raises:
        OwnPacket: the packet is our own.
        CodecError: anything that is not a CAM or DENM we can read; ``reason`` says why.
        SecurityError: from ``unwrap``, or a verified PSID that does not match the port.
    """
    packet = decode_packet(data, unwrap)
    if own_station_id is not None and packet.source.mid == gn_mid(own_station_id):
        raise OwnPacket()
    pdu = packet.payload
    if len(pdu) < 2:
        raise CodecError('facilities PDU too short for an ItsPduHeader', f'{len(pdu)} bytes')
    sec = packet.security
    if sec is not None and sec.signer is not None:
        expected = {BTP_PORT_CAM: PSID_CA, BTP_PORT_DENM: PSID_DEN}.get(packet.btp_port)
        if sec.psid != expected:
            raise SecurityError('PSID does not match the message', f'psid {sec.psid} on port {packet.btp_port}')
    if packet.btp_port == BTP_PORT_CAM:
        if pdu[1] != MESSAGE_ID_CAM:
            raise CodecError('BTP port 2001 carries a messageID that is not a CAM', f'messageID {pdu[1]}')
        return Received(packet, cam=decode_cam(pdu))
    if packet.btp_port == BTP_PORT_DENM:
        if pdu[1] != MESSAGE_ID_DENM:
            raise CodecError('BTP port 2002 carries a messageID that is not a DENM', f'messageID {pdu[1]}')
        return Received(packet, denm=decode_denm(pdu))
    raise CodecError('BTP port is neither CAM (2001) nor DENM (2002)', f'port {packet.btp_port}')
