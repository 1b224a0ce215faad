"""Two trams, two network namespaces, one veth "air": each tram's full graph runs in its own
namespace (its own DDS, nothing shared but the link) and talks to the other only through raw
Ethernet GN frames. The follower of a field test approaches the standing leader, warns, and
sends the collision-risk DENM, which the leader receives.

Needs CAP_NET_ADMIN (root) to create the namespaces; skips and says so otherwise.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from rcas_bringup.bags import read_decoded
from rcas_bringup.scenario import FIELD_RUNS, generate_leader
from rcas_msgs.msg import Cam
from rcas_v2x_bridge.link import gn_packets
from rcas_v2x_bridge.station import receive

BAGS = Path(__file__).resolve().parent.parent / 'bags'
# Both graphs replay in step at the recorded speed, as trams run. Faster, a loaded 2-core
# machine could not keep the pace (4x fell 0.4-4 s behind it, unevenly), and the other
# tram's CAMs then look seconds old or from the future and are rightly rejected.
RATE = 1.0


def _ip(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(['ip', *args], capture_output=True, text=True)


def _namespaces_possible() -> str | None:
    if shutil.which('ip') is None:
        return 'iproute2 (ip) is not installed'
    if os.geteuid() != 0:
        return 'creating network namespaces needs root (CAP_NET_ADMIN)'
    probe = f'rcas_probe_{os.getpid()}'
    r = _ip('netns', 'add', probe)
    if r.returncode != 0:
        return f'this machine forbids network namespaces: {r.stderr.strip()}'
    _ip('netns', 'del', probe)
    return None


REASON = _namespaces_possible()
pytestmark = pytest.mark.skipif(REASON is not None, reason=REASON or '')


@pytest.fixture
def air():
    """Two namespaces joined by a veth pair; removed afterwards."""
    tag = os.getpid() % 100000
    a, b = f'rcas_a_{tag}', f'rcas_b_{tag}'
    va, vb = f'rva{tag}', f'rvb{tag}'
    try:
        for cmd in (['netns', 'add', a], ['netns', 'add', b],
                    ['link', 'add', va, 'type', 'veth', 'peer', 'name', vb],
                    ['link', 'set', va, 'netns', a], ['link', 'set', vb, 'netns', b],
                    ['-n', a, 'link', 'set', 'lo', 'up'], ['-n', b, 'link', 'set', 'lo', 'up'],
                    ['-n', a, 'link', 'set', va, 'up'], ['-n', b, 'link', 'set', vb, 'up']):
            r = _ip(*cmd)
            assert r.returncode == 0, f'ip {" ".join(cmd)}: {r.stderr}'
        yield (a, va), (b, vb)
    finally:
        _ip('netns', 'del', a)   # takes its end of the veth pair with it
        _ip('netns', 'del', b)


def _tram(netns: str, iface: str, bag: Path, namespace: str, station: int, out: Path, pcap: Path,
          start_at: float) -> subprocess.Popen:
    cmd = ['ip', 'netns', 'exec', netns, sys.executable, '-m', 'rcas_bringup.replay', str(bag),
           '--namespace', namespace, '--out', str(out), '--rate', str(RATE), '--start-at', str(start_at),
           '--exclude', '/its_g5/frames',
           '-p', 'v2x_bridge.radio:=ethernet', '-p', f'v2x_bridge.radio_interface:={iface}',
           '-p', f'v2x_bridge.station_id:={station}', '-p', f'v2x_bridge.pcap_path:={pcap}']
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _levels(warnings) -> str:
    """The warning stream as its changes of level and status, for a failure message."""
    changes, last = [], None
    for w in warnings:
        if (w.level, w.status) != last:
            last = (w.level, w.status)
            changes.append(f'{w.header.stamp.sec % 1000}: {w.level} {w.gap_m:.1f} m {w.status!r}')
    return ', '.join(changes[:30])


def test_follower_warns_and_the_leader_hears_its_denm_across_namespaces(air, tmp_path):
    (ns_a, va), (ns_b, vb) = air
    run = FIELD_RUNS[1]                                   # 38.9 km/h
    leader_bag = generate_leader(run, tmp_path)
    start_at = time.time() + 12.0                         # both graphs started and matched by then
    follower = _tram(ns_a, va, BAGS / run.bag_name, '/tram_1', 1001, tmp_path / 'f_out',
                     tmp_path / 'follower.pcap', start_at)
    leader = _tram(ns_b, vb, leader_bag, '/tram_2', 1002, tmp_path / 'l_out', tmp_path / 'leader.pcap',
                   start_at)
    logs = {}
    for name, p in (('follower', follower), ('leader', leader)):
        logs[name], _ = p.communicate(timeout=240)
        assert p.returncode == 0, f'{name} graph failed:\n{logs[name][-3000:]}'

    pace = {name: line for name, log in logs.items() for line in log.splitlines() if 'behind the pace' in line}
    f_out = read_decoded(tmp_path / 'f_out')
    l_out = read_decoded(tmp_path / 'l_out')
    # the follower heard the leader only over the veth link, and warned about it
    assert {c.station_id for c in f_out['/tram_1/v2x/cam_received']} == {1002}
    warned = [w for w in f_out['/tram_1/collision/warning'] if w.level == 2]
    assert warned and warned[0].other_station_id == 1002, (
        f'no WARNING; {_levels(f_out["/tram_1/collision/warning"])}; pace: {pace}')
    # the leader's position comes from its own estimate (5 m GNSS noise), not the recorded CAMs;
    # the deployed decision (tram.yaml: d_s = 1 m + 2 sigma) warns a few metres before eq. 3's 39.6 m
    w = warned[0]
    trigger = w.braking_distance_m + w.safety_margin_m + w.reaction_distance_m + w.lookahead_distance_m
    assert w.gap_m <= trigger + 1.5 and 39.6 <= w.gap_m <= 50.0, (w.gap_m, trigger)
    assert w.safety_margin_m > 1.0                      # widened by the uncertainties
    # ... and the leader received the follower's collision-risk DENM
    denms = l_out['/tram_2/v2x/denm_received']
    assert denms and denms[0].originating_station_id == 1001
    assert (denms[0].cause_code, denms[0].sub_cause_code) == (97, 1)
    assert {c.station_id for c in l_out['/tram_2/v2x/cam_received']} == {1001}
    assert 'DENM from station 1001: longitudinal collision risk' in logs['leader']   # the driver display
    # what crossed the link, as each side captured it
    heard = [receive(gn) for _, gn in gn_packets(tmp_path / 'leader.pcap') if isinstance(gn, bytes)]
    assert any(r.denm is not None and r.denm.station_id == 1001 for r in heard)
    # every frame on the link signed (TS 103 097), every CAM either side took verified
    assert heard and all(r.packet.secured and r.packet.security.psid in (36, 37) for r in heard)
    assert {c.security for c in f_out['/tram_1/v2x/cam_received']} == {Cam.SECURITY_VERIFIED}
    assert {c.security for c in l_out['/tram_2/v2x/cam_received']} == {Cam.SECURITY_VERIFIED}
    print(f'follower warned at a gap of {warned[0].gap_m:.1f} m; leader got {len(denms)} DENMs')
