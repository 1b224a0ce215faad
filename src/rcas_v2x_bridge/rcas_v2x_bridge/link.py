"""Link layer around GN packets and pcap files of them.

* Ethernet II with EtherType 0x8947 (how OBUs hand GN packets to a host, and
  what we write to pcaps, so tshark dissects them natively);
* radiotap + IEEE 802.11 (OCB) data frame + LLC/SNAP 0x8947, as captured over the air;
* classic pcap files (libpcap format, microsecond stamps), read and written.
"""

from __future__ import annotations

import struct
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO, Iterator

from rcas_v2x_bridge.cam_codec import CodecError
from rcas_v2x_bridge.geonet import ETHERTYPE_GN

LINKTYPE_ETHERNET = 1
LINKTYPE_IEEE802_11 = 105
LINKTYPE_RADIOTAP = 127
BROADCAST_MAC = b'\xff' * 6
_LLC_SNAP_GN = bytes((0xAA, 0xAA, 0x03, 0, 0, 0)) + struct.pack('>H', ETHERTYPE_GN)
_PCAP_HEADER = struct.Struct('<IHHiIII')
_PCAP_RECORD = struct.Struct('<IIII')
_PCAP_MAGIC_US, _PCAP_MAGIC_NS = 0xA1B2C3D4, 0xA1B23C4D


def mac_bytes(mid: int) -> bytes:
    return (mid & 0xFFFFFFFFFFFF).to_bytes(6, 'big')


def ethernet_frame(gn: bytes, source_mid: int, destination: bytes = BROADCAST_MAC) -> bytes:
    return destination + mac_bytes(source_mid) + struct.pack('>H', ETHERTYPE_GN) + gn


def gn_from_ethernet(frame: bytes) -> bytes:
    if len(frame) < 14:
        raise CodecError('too short for an Ethernet header', f'{len(frame)} bytes')
    (ethertype,) = struct.unpack_from('>H', frame, 12)
    offset = 14
    if ethertype == 0x8100 and len(frame) >= 18:   # one VLAN tag
        (ethertype,) = struct.unpack_from('>H', frame, 16)
        offset = 18
    if ethertype != ETHERTYPE_GN:
        raise CodecError('EtherType is not GeoNetworking (0x8947)', f'0x{ethertype:04x}')
    return frame[offset:]


def gn_from_80211(frame: bytes) -> bytes:
    """The GN packet inside an 802.11 data frame with LLC/SNAP (no radiotap)."""
    if len(frame) < 24:
        raise CodecError('too short for an 802.11 header')
    fc0, fc1 = frame[0], frame[1]
    if (fc0 >> 2) & 0x3 != 2:
        raise CodecError('802.11 frame is not a data frame')
    header = 24
    if fc1 & 0x03 == 0x03:        # to-DS and from-DS: a fourth address
        header += 6
    if fc0 & 0x80:                # QoS data
        header += 2
    llc = frame[header:header + 8]
    if llc != _LLC_SNAP_GN:
        raise CodecError('802.11 payload is not LLC/SNAP GeoNetworking')
    return frame[header + 8:]


def gn_from_radiotap(frame: bytes) -> bytes:
    if len(frame) < 8:
        raise CodecError('too short for a radiotap header')
    (length,) = struct.unpack_from('<H', frame, 2)
    (present,) = struct.unpack_from('<I', frame, 4)
    body = frame[length:]
    # The Flags field (bit 1) comes right after TSFT (bit 0, 8 bytes, 8-aligned).
    flags_offset = None
    if present & 0x2:
        flags_offset = 8
        extended = present
        while extended & 0x80000000:           # more present words
            flags_offset += 4
            extended = struct.unpack_from('<I', frame, flags_offset - 4)[0]
        if present & 0x1:
            flags_offset = (flags_offset + 7) // 8 * 8 + 8
    if flags_offset is not None and flags_offset < length and frame[flags_offset] & 0x10:
        body = body[:-4]                       # the frame ends in an FCS
    return gn_from_80211(body)


def gn_from_link(frame: bytes, linktype: int) -> bytes:
    """The GN packet inside one captured frame of a pcap link type."""
    if linktype == LINKTYPE_ETHERNET:
        return gn_from_ethernet(frame)
    if linktype == LINKTYPE_RADIOTAP:
        return gn_from_radiotap(frame)
    if linktype == LINKTYPE_IEEE802_11:
        return gn_from_80211(frame)
    raise CodecError(f'pcap link type {linktype} is not supported')


@dataclass(frozen=True)
class PcapRecord:
    time_s: float
    frame: bytes


def read_pcap(path: str | Path) -> tuple[int, list[PcapRecord]]:
    """(link type, records) of a classic pcap file."""
    data = Path(path).read_bytes()
    if len(data) < _PCAP_HEADER.size:
        raise CodecError(f'{path} is too short for a pcap file')
    magic = struct.unpack_from('<I', data)[0]
    order = '<'
    if magic not in (_PCAP_MAGIC_US, _PCAP_MAGIC_NS):
        order = '>'
        magic = struct.unpack_from('>I', data)[0]
        if magic not in (_PCAP_MAGIC_US, _PCAP_MAGIC_NS):
            raise CodecError(f'{path} is not a pcap file (pcapng is not read here)')
    scale = 1e-9 if magic == _PCAP_MAGIC_NS else 1e-6
    linktype = struct.unpack_from(order + 'I', data, 20)[0] & 0x0FFFFFFF
    records, offset = [], _PCAP_HEADER.size
    while offset + _PCAP_RECORD.size <= len(data):
        sec, frac, incl, _orig = struct.unpack_from(order + 'IIII', data, offset)
        offset += _PCAP_RECORD.size
        records.append(PcapRecord(sec + frac * scale, data[offset:offset + incl]))
        offset += incl
    return linktype, records


class PcapWriter:
    """Appends Ethernet frames to a classic pcap file (flushed per frame, so a crash
    leaves a readable capture). Safe to call from a medium's reader thread and the
    executor at once."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file: BinaryIO = self.path.open('wb')
        self._file.write(_PCAP_HEADER.pack(_PCAP_MAGIC_US, 2, 4, 0, 0, 65535, LINKTYPE_ETHERNET))
        self._file.flush()
        self._lock = threading.Lock()

    def write(self, time_s: float, frame: bytes) -> None:
        sec = int(time_s)
        usec = min(int(round((time_s - sec) * 1e6)), 999_999)
        with self._lock:
            self._file.write(_PCAP_RECORD.pack(sec, usec, len(frame), len(frame)) + frame)
            self._file.flush()

    def write_gn(self, time_s: float, gn: bytes, source_mid: int) -> None:
        """One GN packet as the Ethernet/0x8947 broadcast frame tshark dissects."""
        self.write(time_s, ethernet_frame(gn, source_mid))

    def close(self) -> None:
        self._file.close()


def gn_packets(path: str | Path) -> Iterator[tuple[float, bytes | CodecError]]:
    """(time, GN packet or the reason the frame holds none) for each frame of a pcap."""
    linktype, records = read_pcap(path)
    for r in records:
        try:
            yield r.time_s, gn_from_link(r.frame, linktype)
        except CodecError as exc:
            yield r.time_s, exc
