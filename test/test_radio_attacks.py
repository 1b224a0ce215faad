"""Attacks on the radio, through the whole graph (issue 12).

A field-test run (the 38.9 km/h approach to a standing leader, whose CAMs in the bag are
signed with the test PKI) is replayed with attack frames added to the bag's radio topic:
a phantom tram standing 35 m ahead of us, sent unsigned, with a garbage signature, from
an attacker's own PKI, with an expired ticket, with a ticket lacking the permission or
the region, replayed 9 x 65.536 s later, with my own station id, and with the real
leader's station id from another GN address. None of it may warn; each is counted by its
reason in the bridge's /diagnostics; and the driver is warned of the real leader at the
same moment as without the attacks.
"""

from __future__ import annotations

import math

import pytest

from rcas_bringup.bags import decode_by_topic, read_bag, write_bag
from rcas_bringup.replay import replay_bag
from rcas_common import ros
from rcas_common.track_map import TrackMap, default_map_path
from rcas_msgs.msg import Cam, RadioFrame
from rcas_v2x_bridge import pki
from rcas_v2x_bridge.cam_codec import CamFields, encode_cam
from rcas_v2x_bridge.denm_codec import DenmFields
from rcas_v2x_bridge.geonet import BTP_PORT_CAM, HT_SHB, TC_CAM, GnPacket, PositionVector, encode_packet, gn_mid
from rcas_v2x_bridge.its import generation_delta_time, timestamp_its_ms
from rcas_v2x_bridge.security import PSID_CA, Signer, sign
from rcas_v2x_bridge.station import denm_packet, secure, source_vector

NS = '/tram_1'
T0 = 1_591_000_000.0
BAG = 'rear_end_38.9kmh'
PHANTOM_AHEAD_M = 35.0


def phantom(station_id: int, t: float, track: TrackMap, s_m: float, mid: int | None = None,
            generated_t: float | None = None, signer: Signer | None = None, garbage: bool = False) -> bytes:
    """A CAM of a tram standing at s_m on depot_1, from GN address ``mid``."""
    g = t if generated_t is None else generated_t
    p = track.point_at('depot_1', s_m)
    fields = CamFields(station_id, 11, generation_delta_time(g), p.latitude_deg, p.longitude_deg,
                       position_confidence_m=1.0, heading_deg=p.heading_deg, speed_mps=0.0,
                       vehicle_length_m=15.1, vehicle_width_m=2.48, longitudinal_acceleration_mps2=0.0,
                       vehicle_role='publicTransport')
    pv = PositionVector(11, gn_mid(station_id) if mid is None else mid, timestamp_its_ms(g) % (1 << 32),
                        p.latitude_deg, p.longitude_deg, 0.0, p.heading_deg, position_accurate=True)
    gn = encode_packet(GnPacket(HT_SHB, pv, BTP_PORT_CAM, encode_cam(fields), traffic_class=TC_CAM))
    if signer is None:
        return gn
    if garbage:
        signed = bytearray(bytes((0x12,)) + gn[1:4] + sign(gn[4:], PSID_CA, g, signer.identity, True))
        signed[-40:] = bytes(range(40))       # r and s overwritten
        return bytes(signed)
    return secure(gn, signer, PSID_CA, g)


ATTACKS = {
    # name: (counted reason, how the frame is made)
    'unsigned': 'packet rejected: unsigned',
    'garbage signature': 'packet rejected: signature invalid',
    'forged (own PKI)': 'packet rejected: certificate issuer not in the trust store',
    'expired ticket': 'packet rejected: certificate outside its validity period',
    'no permission (publicTransport)': 'CAM rejected: certificate does not permit vehicleRole publicTransport',
    'no permission (DENM)': 'packet rejected: certificate does not permit this PSID',
    'wrong region': "CAM rejected: position outside the certificate's region",
    'replayed 9 x 65.536 s later': 'CAM rejected: too old: a delayed or replayed packet',
    'my own station id': 'CAM rejected: misbehaviour: my own station id from another GN address',
    "the leader's id from elsewhere": 'CAM rejected: misbehaviour: one station id from two GN addresses',
}


def attack_frames(name: str, t: float, s_m: float, track: TrackMap) -> bytes:
    test = pki.test_pki()
    fresh = lambda sid, kind='': Signer(test.ticket(sid, kind))  # noqa: E731 -- certificate each time
    if name == 'unsigned':
        return phantom(666, t, track, s_m)
    if name == 'garbage signature':
        return phantom(666, t, track, s_m, signer=fresh(666), garbage=True)
    if name == 'forged (own PKI)':
        return phantom(666, t, track, s_m, signer=fresh(666, 'rogue'))
    if name == 'expired ticket':
        return phantom(666, t, track, s_m, signer=fresh(666, 'expired'))
    if name == 'no permission (publicTransport)':
        return phantom(666, t, track, s_m, signer=fresh(666, 'no_public_transport'))
    if name == 'no permission (DENM)':
        p = track.point_at('depot_1', s_m)
        denm = DenmFields(666, 666, 1, timestamp_its_ms(t), timestamp_its_ms(t), p.latitude_deg, p.longitude_deg,
                          11, validity_duration_s=2.0, transmission_interval_s=0.5, cause_code=97, sub_cause_code=1)
        src = source_vector(666, 11, t, p.latitude_deg, p.longitude_deg, 0.0, p.heading_deg)
        return denm_packet(denm, src, 1, 500, fresh(666, 'no_denm'), t)
    if name == 'wrong region':
        return phantom(666, t, track, s_m, signer=fresh(666, 'wrong_region'))
    if name == 'replayed 9 x 65.536 s later':
        return phantom(666, t, track, s_m, generated_t=t - 9 * 65.536, signer=fresh(666))
    if name == 'my own station id':
        return phantom(1001, t, track, s_m, mid=gn_mid(666), signer=fresh(666))
    if name == "the leader's id from elsewhere":
        return phantom(1002, t, track, s_m, mid=gn_mid(667), signer=fresh(667))
    raise KeyError(name)


def first_warning_s(out) -> float:
    warned = [w for w in out[f'{NS}/collision/warning'] if w.level == w.LEVEL_WARNING]
    return ros.to_sec(warned[0].header.stamp) - T0 if warned else math.nan


@pytest.fixture(scope='module')
def replays(bags_dir, tmp_path_factory):
    track = TrackMap.from_geojson_file(default_map_path())
    tmp = tmp_path_factory.mktemp('attacks')
    msgs = []
    truth_s = {}
    for m in read_bag(bags_dir / BAG):
        msgs.append((m.topic, m.t_ns, m))
        if m.topic == f'{NS}/truth/state':
            truth_s[round(m.t_ns * 1e-9 - T0, 1)] = m.decode().s_m
    # each attack for 1 s at 10 Hz, one after the other from 8 s on (the warning comes at ~44 s)
    windows = {}
    for k, name in enumerate(ATTACKS):
        start = 8.0 + 2.5 * k
        windows[name] = start
        for j in range(10):
            t_rel = round(start + 0.1 * j, 1)
            t = T0 + t_rel
            frame = RadioFrame()
            frame.header.stamp = ros.to_stamp(t)
            frame.data = attack_frames(name, t, truth_s[t_rel] + PHANTOM_AHEAD_M, track)
            msgs.append((ros.RADIO_FRAME_TOPIC, int(round(t * 1e9)) + 3_000_000, frame))
    msgs.sort(key=lambda x: x[1])
    attacked = tmp / 'attacked'
    write_bag(attacked, msgs)
    _, clean = replay_bag(bags_dir / BAG, namespace=NS)
    _, out = replay_bag(attacked, namespace=NS)
    return decode_by_topic(m for _, _, m in clean), decode_by_topic(m for _, _, m in out), windows


def test_no_attack_warns_and_the_real_leader_is_warned_of_as_before(replays):
    clean, attacked, windows = replays
    t_clean = first_warning_s(clean)
    assert 40.0 < t_clean < 48.0
    assert first_warning_s(attacked) == pytest.approx(t_clean, abs=1e-6)   # the follower's d_w unchanged
    # from the first attack to the real warning: judged all along, no warning, and no
    # caution but the real leader's (the same ticks as without the attacks)
    during = [w for w in attacked[f'{NS}/collision/warning'] if 8.0 <= ros.to_sec(w.header.stamp) - T0 < t_clean]
    assert len(during) > 300 and all(w.judged and w.level != w.LEVEL_WARNING for w in during)
    assert {w.other_station_id for w in attacked[f'{NS}/collision/warning']} <= {0, 1002}
    cautions = lambda out: [ros.to_sec(w.header.stamp) for w in out[f'{NS}/collision/warning']  # noqa: E731
                            if w.level == w.LEVEL_CAUTION]
    assert cautions(attacked) == cautions(clean)


def test_each_attack_is_counted_by_its_reason(replays):
    _, attacked, _ = replays
    last = {}
    for d in attacked['/diagnostics']:
        for s in d.status:
            if s.name.endswith('v2x_bridge: radio'):
                last = {kv.key: kv.value for kv in s.values}
    for name, reason in ATTACKS.items():
        assert int(last.get(reason, 0)) == 10, (name, reason, {k: v for k, v in last.items() if 'rejected' in k})
    assert int(last['CAMs received']) >= 53            # the standing leader's 1 Hz CAMs all came through


def test_the_real_leader_is_flagged_after_someone_used_its_id(replays):
    _, attacked, windows = replays
    t_flag = windows["the leader's id from elsewhere"]
    cams = [c for c in attacked[f'{NS}/v2x/cam_received'] if c.station_id == 1002]
    flagged = [c for c in cams if c.misbehaviour]
    assert flagged and all(c.security == Cam.SECURITY_VERIFIED for c in cams)
    assert all(t_flag <= ros.to_sec(c.header.stamp) - T0 <= t_flag + 11.5 for c in flagged)
    notes = [w.status for w in attacked[f'{NS}/collision/warning'] if 'flagged' in w.status]
    assert notes and 'tram 1002 flagged: one station id from two GN addresses' in notes[0]
