"""tshark, an independent dissector, reads what the bridge put on the air in a field-test replay
as CAM and DENM with the values we sent."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

from rcas_bringup.bags import read_decoded
from rcas_bringup.replay import replay_bag
from rcas_bringup.scenario import FIELD_RUNS
from rcas_common.ros import to_sec
from rcas_v2x_bridge.its import generation_delta_time

NS = '/tram_1'
BAGS = Path(__file__).resolve().parent.parent / 'bags'
FIELDS = ('frame.time_epoch', 'its.messageID', 'its.stationID', 'cam.stationType', 'denm.stationType',
          'its.vehicleLengthValue', 'its.speedValue', 'its.latitude', 'its.longitude',
          'cam.generationDeltaTime', 'its.causeCode', 'its.subCauseCode', 'its.originatingStationID',
          'denm.termination', 'btpb.dstport', 'geonw.bh.version', 'cam.vehicleWidth', 'cam.vehicleRole',
          'geonw.bh.nh', 'ieee1609dot2.psid', 'ieee1609dot2.generationTime', 'ieee1609dot2.signer',
          'ieee1609dot2.digest')

pytestmark = pytest.mark.skipif(shutil.which('tshark') is None,
                                reason='tshark is not installed (./rcas setup installs it as root)')


def dissect(pcap: Path) -> list[dict[str, str]]:
    cmd = ['tshark', '-r', str(pcap), '-T', 'fields', '-E', 'separator=;', '-E', 'occurrence=f']
    for f in FIELDS:
        cmd += ['-e', f]
    out = subprocess.run(cmd, capture_output=True, text=True, check=True).stdout
    return [dict(zip(FIELDS, line.split(';'), strict=True)) for line in out.splitlines()]


def test_tshark_dissects_our_cams_and_denms_with_the_values_we_sent(tmp_path):
    run = FIELD_RUNS[1]
    pcap = tmp_path / 'air.pcap'
    replay_bag(BAGS / run.bag_name, tmp_path / 'out', NS,
               overrides={'v2x_bridge': [f'pcap_path:={pcap}']})
    rows = dissect(pcap)
    assert rows and all(r['geonw.bh.version'] == '1' for r in rows)
    # every frame is an IEEE 1609.2 secured packet (GN next header 2), the PSID by its service
    assert all(r['geonw.bh.nh'] == '2' for r in rows)
    assert {(r['its.messageID'], r['ieee1609dot2.psid']) for r in rows} == {('2', '36'), ('1', '37')}
    ours = [r for r in rows if r['its.stationID'] == '1001']
    cams = [r for r in ours if r['its.messageID'] == '2']
    denms = [r for r in ours if r['its.messageID'] == '1']
    leader = [r for r in rows if r['its.stationID'] == '1002']
    assert len(cams) > 40 and denms and leader
    assert all(r['btpb.dstport'] == '2001' and r['cam.stationType'] == '11' for r in cams)
    assert {r['its.vehicleLengthValue'] for r in cams} == {'151'}           # 15.1 m in 0.1 m
    assert {r['its.vehicleLengthValue'] for r in leader} == {'151'}
    assert {r['cam.vehicleWidth'] for r in cams} == {'25'}                   # 2.48 m -> 2.5 m
    # low-frequency container (vehicleRole publicTransport = 1) at most every 500 ms
    lf = [float(r['frame.time_epoch']) for r in cams if r['cam.vehicleRole'] == '1']
    assert len(lf) >= 10 and min(b - a for a, b in zip(lf, lf[1:])) >= 0.5 - 1e-3
    assert any(r['cam.vehicleRole'] == '' for r in cams)
    # signer: the ticket's digest, the whole certificate at least once a second
    # (TS 103 097 sec. 7.1.1: every CAM a second or more after the last one with it)
    last_full = -1e18
    for r in cams:
        t = float(r['frame.time_epoch'])
        assert (r['ieee1609dot2.signer'] == '1') == (t - last_full >= 1.0 - 1e-3), t
        if r['ieee1609dot2.signer'] == '1':
            last_full = t
    assert any(r['ieee1609dot2.signer'] == '0' and len(r['ieee1609dot2.digest'].replace(':', '')) == 16
               for r in cams)
    # the 1609.2 generation time is ours: microseconds since 2004 (TAI), as the CAM's gdt
    for r in cams[:20]:
        assert int(r['ieee1609dot2.generationTime']) // 1000 % 65536 == int(r['cam.generationDeltaTime'])

    # Each CAM carries the estimate the bridge had when it sent it, within the ETSI resolution.
    states = read_decoded(tmp_path / 'out')[f'{NS}/state']
    by_gdt: dict[int, list] = {}
    for s in states:
        by_gdt.setdefault(generation_delta_time(to_sec(s.header.stamp)), []).append(s)
    matched = 0
    for r in cams:
        gdt = int(r['cam.generationDeltaTime'])
        candidates = [s for k in (gdt, (gdt - 100) % 65536) for s in by_gdt.get(k, [])]
        assert candidates, f'no estimate near generationDeltaTime {gdt}'
        # the estimate of this 100 ms or the one before whose position the CAM carries, within
        # the ETSI resolution (standing, both ticks can: 3 mm apart, the speed tells them apart)
        lat, lon = int(r['its.latitude']), int(r['its.longitude'])
        fits = [s for s in candidates if abs(s.latitude_deg * 1e7 - lat) <= 0.5 and abs(s.longitude_deg * 1e7 - lon) <= 0.5]
        assert fits, (lat, lon, [(s.latitude_deg, s.longitude_deg) for s in candidates])
        # a CAM's speed is a magnitude: a noisy estimate just below zero at standstill goes out as 0
        assert any(int(r['its.speedValue']) == pytest.approx(max(s.speed_mps, 0.0) * 100, abs=0.5) for s in fits), \
            (r['its.speedValue'], [s.speed_mps for s in fits])
        matched += 1
    assert matched == len(cams)

    first = denms[0]
    assert first['btpb.dstport'] == '2002' and first['denm.stationType'] == '11'
    assert (first['its.causeCode'], first['its.subCauseCode']) == ('97', '1')   # collision risk, longitudinal
    assert first['its.originatingStationID'] == '1001' and first['denm.termination'] == ''
