"""The wire format: real third-party frames decode to their listed values; our packets have
the GN/BTP layout the standard (and tshark) expects; what is not a CAM/DENM is rejected."""

from __future__ import annotations

import dataclasses
import math
import struct
from collections import Counter

import pytest

from rcas_common.paths import shared_data_dir
from rcas_v2x_bridge.cam_codec import CamFields, CodecError
from rcas_v2x_bridge.denm_codec import DenmFields, decode_denm, encode_denm
from rcas_v2x_bridge.geonet import HT_TSB, decode_packet, gn_mid
from rcas_v2x_bridge.its import (
    generation_delta_time,
    generation_time_from_delta,
    timestamp_its_ms,
    unix_s_from_timestamp_its,
)
from rcas_v2x_bridge.link import PcapWriter, ethernet_frame, gn_packets, read_pcap
from rcas_v2x_bridge.station import OwnPacket, cam_packet, denm_packet, receive, source_vector

CAPTURES = shared_data_dir() / 'v2x-captures'
needs_captures = pytest.mark.skipif(not CAPTURES.exists(), reason=f'the V2X captures are not at {CAPTURES}')
T = 1_765_000_000.25    # a Unix time (2025-12)


def decoded(name: str) -> tuple[list, Counter[str]]:
    got, rejected = [], Counter()
    for t, gn in gn_packets(CAPTURES / name):
        try:
            if isinstance(gn, CodecError):
                raise gn
            got.append((t, receive(gn)))
        except CodecError as exc:
            rejected[exc.reason] += 1
    return got, rejected


@needs_captures
def test_signed_production_car_cams_decode_to_their_listed_values():
    got, rejected = decoded('scapy_CAM_Recording.pcap')
    assert not rejected and len(got) == 9
    for _, r in got:
        assert r.packet.secured and r.packet.psid == 36 and r.packet.header_type == 0x50
        assert r.packet.btp_port == 2001
        assert r.cam.station_id == 469130859
        assert r.cam.latitude_deg == pytest.approx(48.841, abs=0.001)
        assert r.cam.longitude_deg == pytest.approx(9.164, abs=0.001)
        assert r.cam.speed_mps == pytest.approx(20.0, abs=0.7)
    gaps = [b[0] - a[0] for a, b in zip(got, got[1:])]
    assert min(gaps) > 0.15 and sorted(gaps)[len(gaps) // 2] == pytest.approx(0.2, abs=0.01)
    with_lf = [k + 1 for k, (_, r) in enumerate(got) if r.cam.vehicle_role is not None]
    assert with_lf == [1, 4, 7, 9]


@needs_captures
def test_vanetza_signed_and_radiotap_over_the_air_cams_decode():
    got, rejected = decoded('vanetza_router_indicate_secured_cams.pcap')
    assert not rejected and len(got) == 2
    assert {r.cam.station_id for _, r in got} == {1289795728}
    assert all(r.packet.psid == 36 for _, r in got)
    assert got[0][1].cam.latitude_deg == pytest.approx(52.46, abs=0.01)
    assert got[0][1].cam.longitude_deg == pytest.approx(10.72, abs=0.01)
    (_, air), = decoded('consider_it_radiotap_80211p_cam.pcap')[0]
    assert not air.packet.secured
    assert (air.cam.station_id, air.cam.generation_delta_time) == (2624309139, 9983)
    assert air.cam.latitude_deg == pytest.approx(53.55, abs=0.01)
    assert air.cam.longitude_deg == pytest.approx(9.94, abs=0.01)


@needs_captures
def test_geonetworking_version_0_and_other_frames_are_all_rejected_cleanly():
    got, rejected = decoded('tcpdump_geonet_v0_and_calm_fast.pcap')
    assert got == []
    assert sum(rejected.values()) == len(read_pcap(CAPTURES / 'tcpdump_geonet_v0_and_calm_fast.pcap')[1]) == 100
    assert rejected['GeoNetworking version not supported (only 1)'] == 95
    assert rejected['EtherType is not GeoNetworking (0x8947)'] == 5


@needs_captures
def test_third_party_ts_103_831_denm_decodes():
    line = next(x for x in (CAPTURES / 'uper_hex_vectors.txt').read_text().splitlines()
                if x.startswith('consider_it_lib_test_denm_ts221'))
    d = decode_denm(bytes.fromhex(line.split('\t')[2]))
    assert (d.cause_code, d.sub_cause_code) == (3, 0)     # roadworks
    assert (d.originating_station_id, d.sequence_number) == (2360693113, 13)
    assert d.event_latitude_deg == pytest.approx(53.5507, abs=1e-4)
    assert d.validity_duration_s == 20.0 and d.termination is None


def tram_cam(**kw) -> CamFields:
    base = dict(station_id=1001, station_type=11, generation_delta_time=generation_delta_time(T),
                latitude_deg=49.8193888, longitude_deg=18.2516073, position_confidence_m=1.6,
                heading_deg=72.0, speed_mps=10.83, speed_confidence_mps=0.4, vehicle_length_m=31.4,
                vehicle_width_m=2.4, longitudinal_acceleration_mps2=-2.2, vehicle_role='publicTransport')
    base.update(kw)
    return CamFields(**base)


def test_cam_packet_has_the_single_hop_broadcast_layout():
    cam = tram_cam()
    data = cam_packet(cam, T)
    # basic header: version 1 / next header common; lifetime 1 s (0x05); one hop
    assert data[:4] == bytes((0x11, 0, 0x05, 1))
    nh, ht, tc, flags, plen, mhl = struct.unpack_from('>BBBBHB', data, 4)
    assert (nh >> 4, ht, tc, flags, mhl) == (2, 0x50, 2, 0x80, 1)
    assert len(data) == 4 + 8 + 28 + plen                    # payload length = BTP + CAM
    assert struct.unpack_from('>HH', data, 40) == (2001, 0)
    p = decode_packet(data)
    assert p.source.mid == gn_mid(1001) and p.source.station_type == 11
    assert p.source.latitude_deg == pytest.approx(cam.latitude_deg, abs=1e-7)
    assert p.source.speed_mps == pytest.approx(10.83) and p.source.heading_deg == pytest.approx(72.0)
    r = receive(data)
    assert r.cam == dataclasses.replace(r.cam, station_id=1001, station_type=11,
                                        generation_delta_time=cam.generation_delta_time)
    assert r.cam.vehicle_length_m == pytest.approx(31.4) and r.cam.speed_mps == pytest.approx(10.83)
    with pytest.raises(OwnPacket):
        receive(data, own_station_id=1001)
    assert receive(data, own_station_id=1002).cam is not None


def test_denm_packet_is_a_geo_broadcast_circle_and_round_trips():
    denm = DenmFields(1001, 1001, 7, timestamp_its_ms(T), timestamp_its_ms(T + 0.5), 49.82, 18.25, 11,
                      validity_duration_s=2.0, transmission_interval_s=0.5, cause_code=97, sub_cause_code=1)
    src = source_vector(1001, 11, T, 49.8193888, 18.2516073, 10.0, 72.0)
    data = denm_packet(denm, src, sequence_number=3, radius_m=500)
    p = decode_packet(data)
    assert (p.header_type, p.traffic_class, p.btp_port, p.sequence_number) == (0x40, 1, 2002, 3)
    assert p.area.distance_a_m == 500 and p.area.latitude_deg == pytest.approx(49.82)
    assert len(data) == 4 + 8 + 44 + struct.unpack_from('>H', data, 8)[0]
    got = receive(data).denm
    assert got == denm
    cancel = decode_denm(encode_denm(dataclasses.replace(denm, termination='isCancellation')))
    assert cancel.termination == 'isCancellation' and cancel.cause_code is None


def test_mismatched_port_version_and_truncation_are_rejected_with_a_reason():
    data = bytearray(cam_packet(tram_cam(), T))
    pdu = 44                                       # 4 + 8 + 28 + 4: the CAM's first byte
    v1 = bytes(data[:pdu]) + bytes([1]) + bytes(data[pdu + 1:])
    with pytest.raises(CodecError, match='protocolVersion 1') as exc:
        receive(v1)
    assert exc.value.reason.startswith('protocolVersion not supported')
    wrong_port = bytes(data[:40]) + struct.pack('>H', 2002) + bytes(data[42:])
    with pytest.raises(CodecError, match='not a DENM'):
        receive(wrong_port)
    for cut in (0, 3, 11, 30, 43, len(data) - 1):
        with pytest.raises(CodecError):
            receive(bytes(data[:cut]))


def test_its_time_round_trips_across_leap_seconds_and_generation_time_unwraps():
    for u in (1_136_073_599.5, 1_136_073_600.0, 1_483_228_800.25, T):
        assert unix_s_from_timestamp_its(timestamp_its_ms(u)) == pytest.approx(u, abs=1e-3)
    assert timestamp_its_ms(1_483_228_800.0) - timestamp_its_ms(1_072_915_200.0) == \
        (1_483_228_800 - 1_072_915_200 + 5) * 1000
    for age in (0.0, 0.3, 20.0, -0.5):                   # also across the 65.536 s wrap
        for now in (T, T + 37.1, T + 65.5):
            got = generation_time_from_delta(generation_delta_time(now - age), now)
            assert got == pytest.approx(now - age, abs=1e-3)


def test_pcap_writer_output_reads_back_as_ethernet_gn(tmp_path):
    data = cam_packet(tram_cam(), T)
    w = PcapWriter(tmp_path / 'out.pcap')
    w.write(T, ethernet_frame(data, gn_mid(1001)))
    w.close()
    (t, gn), = list(gn_packets(tmp_path / 'out.pcap'))
    assert t == pytest.approx(T, abs=1e-6) and gn == data
    assert math.isclose(receive(gn).cam.speed_mps, 10.83)


def test_topologically_scoped_broadcast_is_received():
    """A multi-hop TSB packet (sequence number + source vector, no area) carries a CAM as well."""
    shb = cam_packet(tram_cam(), T)
    basic, common, pv, rest = shb[:4], bytearray(shb[4:12]), shb[12:36], shb[40:]
    common[1] = HT_TSB
    tsb = basic + bytes(common) + struct.pack('>HH', 77, 0) + pv + rest
    r = receive(tsb)
    assert r.packet.header_type == HT_TSB and r.packet.sequence_number == 77
    assert r.cam.station_id == 1001 and r.packet.source.mid == gn_mid(1001)


def test_geo_broadcast_is_delivered_inside_its_destination_area_only():
    from rcas_v2x_bridge.geonet import GeoArea
    from rcas_v2x_bridge.station import inside_area
    denm = DenmFields(1001, 1001, 7, timestamp_its_ms(T), timestamp_its_ms(T), 49.82, 18.25, 11,
                      cause_code=97, sub_cause_code=1)
    src = source_vector(1001, 11, T, 49.82, 18.25, 10.0, 72.0)
    p = decode_packet(denm_packet(denm, src, 1, 500))
    north_450m, north_550m = 49.82 + 450 / 111_195, 49.82 + 550 / 111_195
    assert inside_area(p, north_450m, 18.25) and not inside_area(p, north_550m, 18.25)
    east_450m = 18.25 + 450 / (111_195 * math.cos(math.radians(49.82)))
    assert inside_area(p, 49.82, east_450m)
    # a rectangle 600 m (a, along 90 deg: east) x 100 m (b): 450 m east inside, 450 m north not
    rect = dataclasses.replace(p, header_type=0x41, area=GeoArea(49.82, 18.25, 600, 100, 90))
    assert inside_area(rect, 49.82, east_450m) and not inside_area(rect, north_450m, 18.25)
    assert inside_area(decode_packet(cam_packet(tram_cam(), T)), 0.0, 0.0)   # SHB: no area
