"""RadioGuard: what the bridge lets in (security mode, freshness, duplicates, plausibility)."""

from __future__ import annotations

import dataclasses

import pytest

from rcas_v2x_bridge import pki
from rcas_v2x_bridge.cam_codec import CamFields
from rcas_v2x_bridge.denm_codec import DenmFields
from rcas_v2x_bridge.geonet import gn_mid
from rcas_v2x_bridge.guard import FairInbox, GuardConfig, RadioGuard, Screen, gn_time_s, reach_m, source_key
from rcas_v2x_bridge.its import generation_delta_time, timestamp_its_ms
from rcas_v2x_bridge.security import Signer, Verifier
from rcas_v2x_bridge.station import cam_packet, denm_packet, source_vector

T = 1_700_000_000.0
ME = 1001


def cam(station: int, t: float, lat: float = 49.82, speed: float = 10.0, accel: float = 0.0,
        role: str | None = 'publicTransport') -> CamFields:
    return CamFields(station, 11, generation_delta_time(t), lat, 18.25, position_confidence_m=1.0,
                     heading_deg=0.0, speed_mps=speed, vehicle_length_m=31.4, vehicle_width_m=2.4,
                     longitudinal_acceleration_mps2=accel, vehicle_role=role)


@pytest.fixture()
def world():
    test = pki.test_pki()
    signers = {}

    def signer(station: int, kind: str = '') -> Signer:
        key = (station, kind)
        if key not in signers:
            signers[key] = Signer(test.ticket(station, kind))
        return signers[key]

    def guard(mode: str = 'strict', **kw) -> RadioGuard:
        return RadioGuard(GuardConfig(mode=mode, **kw), ME, Verifier(test.store) if mode != 'off' else None,
                          Signer(test.ticket(ME)))
    return guard, signer


def reasons(guard: RadioGuard) -> dict[str, int]:
    return {k: v for k, v in guard.counts.items() if 'rejected' in k}


def test_strict_takes_signed_cams_and_drops_unsigned_and_forged(world):
    guard, signer = world
    g = guard()
    ok, bad = g.receive(cam_packet(cam(7, T), T, signer(7)), T + 0.05)
    assert len(ok) == 1 and ok[0].verified and not bad
    assert ok[0].generation_time_s == pytest.approx(T, abs=1e-3)
    # unsigned, a rogue chain, a garbage signature
    g.receive(cam_packet(cam(8, T), T), T)
    g.receive(cam_packet(cam(9, T), T, signer(9, 'rogue')), T)
    forged = bytearray(cam_packet(cam(7, T + 0.1), T + 0.1, signer(7)))
    forged[-10] ^= 0xFF
    out, bad = g.receive(bytes(forged), T + 0.1)
    assert not out
    assert reasons(g) == {'packet rejected: unsigned': 1,
                          'packet rejected: certificate issuer not in the trust store': 1,
                          'packet rejected: signature invalid': 1}


@pytest.mark.parametrize('kind, reason', [
    ('expired', 'packet rejected: certificate outside its validity period'),
    ('wrong_region', "CAM rejected: position outside the certificate's region"),
    ('no_public_transport', 'CAM rejected: certificate does not permit vehicleRole publicTransport'),
])
def test_tickets_that_do_not_cover_the_message(world, kind, reason):
    guard, signer = world
    g = guard()
    out, _ = g.receive(cam_packet(cam(7, T), T, signer(7, kind)), T)
    assert not out and reasons(g) == {reason: 1}


def test_a_denm_needs_the_collision_risk_permission(world):
    guard, signer = world
    g = guard()
    denm = DenmFields(7, 7, 3, timestamp_its_ms(T), timestamp_its_ms(T), 49.82, 18.25, 11,
                      validity_duration_s=2.0, transmission_interval_s=0.5, cause_code=97, sub_cause_code=1)
    src = source_vector(7, 11, T, 49.82, 18.25, 10.0, 0.0)
    out, _ = g.receive(denm_packet(denm, src, 1, 500, signer(7), T), T)
    assert len(out) == 1 and out[0].received.denm.cause_code == 97
    out, _ = g.receive(denm_packet(denm, src, 2, 500, signer(7, 'no_denm'), T), T)
    assert not out and reasons(g) == {'packet rejected: certificate does not permit this PSID': 1}


def test_digest_signed_packets_wait_for_the_certificate(world):
    guard, signer = world
    g = guard()
    s = signer(7)
    s.sign(b'x', 36, T - 0.5)                  # its certificate went out before we listened
    first = cam_packet(cam(7, T), T, s)
    assert g.receive(first, T) == ([], [])
    assert g.pending_count == 1
    assert g.signer.wanted == (s.identity.certificate.digest[-3:],)   # we ask for it
    out, _ = g.receive(cam_packet(cam(7, T + 0.6), T + 0.6, s), T + 0.6)   # carries the certificate
    assert [round(d.generation_time_s - T, 1) for d in out] == [0.0, 0.6]   # in order
    assert g.pending_count == 0 and g.counts['held packets released: certificate arrived'] == 1
    # one that never gets its certificate is dropped after pending_hold_s, counted
    other = signer(8)
    other.sign(b'x', 36, T)
    g.receive(cam_packet(cam(8, T + 0.5), T + 0.5, other), T + 1.0)
    g.receive(cam_packet(cam(7, T + 1.0), T + 1.0, s), T + 2.5)
    assert g.counts['packet rejected: signer certificate never arrived'] == 1


def test_permissive_delivers_unverified_and_off_checks_nothing(world):
    guard, signer = world
    g = guard('permissive')
    out, _ = g.receive(cam_packet(cam(8, T), T), T)
    assert len(out) == 1 and not out[0].verified
    out, _ = g.receive(cam_packet(cam(9, T), T, signer(9, 'rogue')), T)
    assert len(out) == 1 and not out[0].verified
    assert g.counts['unverified accepted: certificate issuer not in the trust store'] == 1
    off = guard('off')
    out, _ = off.receive(cam_packet(cam(9, T), T, signer(9, 'rogue')), T)
    assert len(out) == 1 and not out[0].verified


@pytest.mark.parametrize('late_s', [9 * 65.536, 600.0, 2.5])
def test_replayed_frames_are_too_old_whatever_generationDeltaTime_says(world, late_s):
    guard, signer = world
    for mode, sign in (('strict', True), ('off', False)):
        g = guard(mode)
        data = cam_packet(cam(7, T), T, signer(7) if sign else None)
        assert len(g.receive(data, T)[0]) == 1
        out, bad = g.receive(data, T + late_s)
        assert not out and bad[0].reason == 'too old: a delayed or replayed packet', (mode, late_s)


def test_the_gn_timestamp_resolves_generation_delta_time():
    # 2^32 ms wrap: the nearest time to now with that timestamp
    now = T
    ts = timestamp_its_ms(now - 3.0) % (1 << 32)
    assert gn_time_s(ts, now) == pytest.approx(now - 3.0, abs=1e-3)


def test_duplicates_and_rate_and_own_id(world):
    guard, signer = world
    g = guard()
    s = signer(7)
    data = cam_packet(cam(7, T), T, s)
    g.receive(data, T)
    g.receive(data, T + 0.01)                                              # the same packet again
    g.receive(cam_packet(cam(7, T + 0.02), T + 0.02, s), T + 0.03)         # 50 Hz
    g.receive(cam_packet(cam(ME, T), T, signer(ME)), T)                    # my id, someone else's address?
    r = reasons(g)
    assert r['CAM rejected: duplicate packet'] == 1
    assert r['CAM rejected: CAM rate above 10 Hz'] == 1
    # (my own GN address is our own packet heard back, not misbehaviour)
    assert g.counts['own packets heard'] == 1


def test_my_station_id_from_another_address_is_misbehaviour(world):
    guard, signer = world
    g = guard()
    fake = cam(ME, T)
    data = bytearray(cam_packet(fake, T))
    # the same CAM from another GN address, signed by a valid ticket of another station
    s = signer(4242)
    from rcas_v2x_bridge.station import secure
    gn = bytearray(data)
    gn[12 + 2:12 + 8] = (gn_mid(4242)).to_bytes(6, 'big')
    out, bad = g.receive(secure(bytes(gn), s, 36, T), T)
    assert not out and bad[0].misbehaviour
    assert reasons(g) == {'CAM rejected: misbehaviour: my own station id from another GN address': 1}


@pytest.mark.parametrize('change, reason', [
    (dict(speed=45.0), "speed beyond a tram's"),
    (dict(accel=-9.0), "acceleration beyond a tram's"),
    (dict(lat=49.82 + 0.002), 'position jump beyond what it could travel'),   # 222 m in 1 s
])
def test_implausible_cams_are_dropped_and_flag_the_station(world, change, reason):
    guard, signer = world
    g = guard()
    s = signer(7)
    assert len(g.receive(cam_packet(cam(7, T), T, s), T)[0]) == 1
    out, bad = g.receive(cam_packet(cam(7, T + 1.0, **change), T + 1.0, s), T + 1.0)
    assert not out and bad[0].reason == 'misbehaviour: ' + reason
    out, _ = g.receive(cam_packet(cam(7, T + 2.0), T + 2.0, s), T + 2.0)
    assert len(out) == 1 and out[0].flags == (reason,)          # still judged, but flagged
    out, _ = g.receive(cam_packet(cam(7, T + 13.0, lat=49.82 + 0.00001), T + 13.0, s), T + 13.0)
    assert out[0].flags == ()                                   # the flag ends after flag_hold_s


def test_a_late_cam_of_a_moving_tram_is_not_a_jump(world):
    guard, signer = world
    g = guard()
    s = signer(7)
    g.receive(cam_packet(cam(7, T, speed=20.0), T, s), T)
    # 3 s without CAMs at 20 m/s: 60 m further
    out, bad = g.receive(cam_packet(cam(7, T + 1.9, lat=49.82 + 38 / 111_195, speed=20.0), T + 1.9, s), T + 1.9)
    assert len(out) == 1 and not bad


def test_one_station_id_from_two_addresses(world):
    guard, signer = world
    g = guard('off')
    g.receive(cam_packet(cam(7, T), T), T)
    gn = bytearray(cam_packet(cam(7, T + 0.5), T + 0.5))
    gn[12 + 2:12 + 8] = gn_mid(99).to_bytes(6, 'big')
    out, bad = g.receive(bytes(gn), T + 0.5)
    assert not out and bad[0].reason == 'misbehaviour: one station id from two GN addresses'
    assert g.flagged[7][1] == 'one station id from two GN addresses'


def test_fair_inbox_keeps_every_station_coming_under_a_flood(world):
    _, signer = world
    box = FairInbox(per_source=4, rate_hz=20.0, burst=5.0)
    flood = cam_packet(cam(66, T), T, signer(66))
    real = [cam_packet(cam(7, T + 0.1 * k), T + 0.1 * k, signer(7)) for k in range(10)]
    assert source_key(flood) == gn_mid(66).to_bytes(6, 'big')
    assert source_key(cam_packet(cam(7, T), T)) == gn_mid(7).to_bytes(6, 'big')
    taken = []
    for k in range(10):                       # 1000 flood packets per real CAM: 10 000/s
        for j in range(1000):
            box.put(flood, T + 0.1 * k + 1e-4 * j)
        box.put(real[k], T + 0.1 * k + 0.0999)
        while (item := box.take()) is not None:
            taken.append(item[1])
    assert [d for d in taken if d in real] == real       # every real CAM came through, in order
    # the flood: the burst, then 20 per second pass the bucket, the rest is dropped before
    # any decoding; of what passes, each turn takes the newest
    flood_taken = sum(1 for d in taken if d == flood)
    assert flood_taken == 10
    assert box.rate_dropped + box.dropped + box.superseded == 10_000 - flood_taken
    assert 10_000 - box.rate_dropped == pytest.approx(5 + 20 * 1.0, abs=4)
    assert box.rate_dropped > 9900
    # a burst beyond the queue drops its oldest; a turn takes the newest and drops the rest
    box = FairInbox(per_source=4, burst=10.0)
    for j in range(8):
        box.put(real[j], T)
    assert box.dropped == 4 and box.take()[1] == real[7] and box.superseded == 3 and box.take() is None
    # a station's DENM is not superseded by its CAM
    denm = DenmFields(7, 7, 3, timestamp_its_ms(T), timestamp_its_ms(T), 49.82, 18.25, 11,
                      validity_duration_s=2.0, transmission_interval_s=0.5, cause_code=97, sub_cause_code=1)
    box.put(denm_packet(denm, source_vector(7, 11, T, 49.82, 18.25, 10.0, 0.0), 1, 500, signer(7), T), T + 1)
    box.put(real[9], T + 1)
    assert {len(box.take()[1]) > 0 for _ in range(2)} == {True} and box.superseded == 3


def test_a_certificate_is_not_superseded_by_a_digest(world):
    _, signer = world
    s = signer(7)
    box = FairInbox(per_source=4, burst=10.0)
    packets = [cam_packet(cam(7, T + 0.1 * k), T + 0.1 * k, s) for k in range(3)]   # certificate, digests
    assert len(packets[0]) > len(packets[1]) + 100
    for p in packets:
        box.put(p, T)
    assert box.take()[1] == packets[0] and box.take()[1] == packets[2] and box.take() is None
    assert box.superseded == 1


def test_under_a_full_channel_the_nearest_stations_go_first(world):
    _, signer = world
    box = FairInbox(per_source=4, own_position=(49.82, 18.25))
    far = [cam_packet(cam(100 + i, T, lat=49.82 + 0.009), T, signer(100 + i)) for i in range(20)]   # 1 km
    near = cam_packet(cam(7, T, lat=49.8203), T, signer(7))                                         # 33 m
    for p in far:
        box.put(p, T)
    box.put(near, T + 0.9)
    assert box.take(T + 1.0)[1] == near            # however long the far ones waited
    # a station a little farther that waited gets its turn before a fresh nearer one
    box = FairInbox(per_source=4, own_position=(49.82, 18.25))
    farther = cam_packet(cam(8, T, lat=49.82072), T, signer(8))                                    # 80 m
    box.put(farther, T)
    box.put(near, T + 0.99)
    assert box.take(T + 1.0)[1] == farther        # 80 m less 1 s x 50 m/s < 33 m less 0.5 m


def test_config_refuses_unknown_modes():
    with pytest.raises(ValueError):
        GuardConfig(mode='lenient')
    with pytest.raises(ValueError):
        RadioGuard(GuardConfig(mode='strict'), ME, None)
    assert dataclasses.replace(GuardConfig(), mode='off').mode == 'off'


def test_the_screen_sets_aside_cams_from_off_the_track_or_far_away_unread(world):
    from rcas_common.track_map import default_map_path, load_map

    _, signer = world
    track = load_map(default_map_path())
    on = track.point_at('depot_1', 500.0)
    me = track.point_at('depot_1', 300.0)
    screen = Screen(beyond_m=1500.0, corridor=track.corridor(100.0))
    box = FairInbox(screen=screen, own_position=(me.latitude_deg, me.longitude_deg))

    def at(station: int, lat: float, lon: float) -> bytes:
        return cam_packet(dataclasses.replace(cam(station, T), latitude_deg=lat, longitude_deg=lon), T, signer(station))
    north = 1.0 / 111_195.0                         # a metre north (the depot track runs east-west)
    box.put(at(1, on.latitude_deg, on.longitude_deg), T)
    box.put(at(2, on.latitude_deg + 60 * north, on.longitude_deg), T)      # beside it: still read
    box.put(at(3, on.latitude_deg + 180 * north, on.longitude_deg), T)     # a street away
    box.put(at(4, on.latitude_deg + 5000 * north, on.longitude_deg), T)    # another town
    assert box.size == 2 and box.screen.ignored == {'farther than 100 m from every track': 2}
    # on the line of the track 3 km on, the map has no track: nothing there can matter
    far = track.point_at('depot_1', 1000.0)
    box.put(at(5, far.latitude_deg, far.longitude_deg + 2000 / 71_700.0), T)
    assert box.screen.ignored['farther than 100 m from every track'] == 3
    # without the map: only the range
    box = FairInbox(screen=Screen(beyond_m=1500.0), own_position=(me.latitude_deg, me.longitude_deg))
    box.put(at(4, on.latitude_deg + 5000 * north, on.longitude_deg), T)
    box.put(at(3, on.latitude_deg + 180 * north, on.longitude_deg), T)
    assert box.size == 1 and box.screen.ignored == {'farther than 1500 m from me': 1}
    # a DENM from afar always takes the full path; so does a packet whose headers are odd
    src = source_vector(9, 11, T, on.latitude_deg + 5000 * north, on.longitude_deg, 0.0, 0.0)
    denm = DenmFields(9, 9, 3, timestamp_its_ms(T), timestamp_its_ms(T), on.latitude_deg, on.longitude_deg, 11,
                      validity_duration_s=2.0, transmission_interval_s=0.5, cause_code=97, sub_cause_code=1)
    box.put(denm_packet(denm, src, 1, 500, signer(9), T), T)
    box.put(b'\x11\x00', T)
    assert box.size == 3 and sum(box.screen.ignored.values()) == 1
    # a CAM from another town in GN version 0: the screen does not read it; it goes on to the
    # full path, which rejects other versions (test_wire)
    v0 = at(5, on.latitude_deg + 5000 * north, on.longitude_deg)
    v0 = bytes((v0[0] & 0x0F,)) + v0[1:]
    box.put(v0, T)
    assert box.size == 4 and sum(box.screen.ignored.values()) == 1


def test_stations_beyond_reach_are_thinned_to_one_cam_a_second(world):
    _, signer = world
    # standing: a tram at 80 km/h closing in for 4 s, then both stopping at 1 m/s^2
    assert reach_m(0.0, 80 / 3.6, 4.0, 1.0) == pytest.approx(88.9 + 246.9, abs=0.1)
    assert reach_m(-10.0, 80 / 3.6, 4.0, 1.0) == reach_m(10.0, 80 / 3.6, 4.0, 1.0) == pytest.approx(
        (10 + 80 / 3.6) * 4 + (100 + (80 / 3.6) ** 2) / 2)
    me = (49.82, 18.2)
    north = 1.0 / 111_195.0
    box = FairInbox(screen=Screen(thin_interval_s=1.0, reach_m=335.0), own_position=me)

    def at(station: int, metres_north: float, t: float) -> bytes:
        return cam_packet(dataclasses.replace(cam(station, t), latitude_deg=me[0] + metres_north * north,
                                              longitude_deg=me[1]), t, signer(station))
    for k in range(25):                        # 2.5 s of CAMs at 10 Hz from each
        t = T + 0.1 * k
        box.put(at(1, 200.0, t), t)            # within reach: every CAM
        box.put(at(2, 600.0, t), t)            # beyond: t = 0, 1.0, 2.0 s
    taken = []
    while (got := box.take()) is not None:
        taken.append(got)
    ignored = box.screen.ignored['beyond reach, thinned to one CAM per 1 s']
    assert ignored == 22 and box.superseded + len(taken) + box.dropped == 25 + 3
    # once my speed is unknown (reach infinite) nothing is thinned; a DENM never is
    box.screen.reach_m = float('inf')
    box.put(at(2, 600.0, T + 2.55), T + 2.55)
    assert box.screen.ignored['beyond reach, thinned to one CAM per 1 s'] == 22 and box.size == 1
    box.screen.reach_m = 335.0
    src = source_vector(2, 11, T, me[0] + 600 * north, me[1], 0.0, 0.0)
    denm = DenmFields(2, 2, 3, timestamp_its_ms(T), timestamp_its_ms(T), me[0], me[1], 11,
                      validity_duration_s=2.0, transmission_interval_s=0.5, cause_code=97, sub_cause_code=1)
    for k in range(3):
        box.put(denm_packet(denm, src, 1 + k, 500, signer(2), T + 2.6 + 0.01 * k), T + 2.6 + 0.01 * k)
    assert box.screen.ignored['beyond reach, thinned to one CAM per 1 s'] == 22


def test_stations_surely_off_every_track_are_thinned_too(world):
    from rcas_common.track_map import default_map_path, load_map

    _, signer = world
    track = load_map(default_map_path())
    on = track.point_at('depot_1', 500.0)
    north = 1.0 / 111_195.0
    near = track.corridor(50.0, 10.0)
    assert near.outer_m < 95.0
    screen = Screen(corridor=track.corridor(100.0), thin_interval_s=1.0, near_track=near)
    box = FairInbox(screen=screen, own_position=(on.latitude_deg, on.longitude_deg))

    def at(station: int, metres_north: float, t: float) -> bytes:
        return cam_packet(dataclasses.replace(cam(station, t), latitude_deg=on.latitude_deg + metres_north * north,
                                              longitude_deg=on.longitude_deg), t, signer(station))
    for k in range(20):                         # 2 s at 10 Hz
        t = T + 0.1 * k + 0.01
        box.put(at(1, 30.0, t), t)              # beside the track: every CAM
        box.put(at(2, 95.0, t), t)              # surely off every track, inside the 100 m corridor
        box.put(at(3, 400.0, t), t)             # beyond the 100 m corridor (and its cells): none
    why = 'farther than 50 m from every track, thinned to one CAM per 1 s'
    assert box.screen.ignored == {why: 18, 'farther than 100 m from every track': 20}
    # without thinning the station 95 m off is read every time (the collision node flags it)
    box = FairInbox(screen=Screen(corridor=track.corridor(100.0), near_track=near),
                    own_position=(on.latitude_deg, on.longitude_deg))
    for k in range(5):
        box.put(at(2, 95.0, T + 0.1 * k), T + 0.1 * k)
    assert box.size == 4 and not box.screen.ignored          # (4 queued per source: the oldest dropped)
