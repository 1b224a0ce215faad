"""IEEE 1609.2 / TS 103 097 signing and verification, the test PKI, and real signed captures."""

from __future__ import annotations

import hashlib
import math

import pytest
import pycrate_asn1dir.ITS_IEEE1609_2 as m
from cryptography.hazmat.primitives.asymmetric import ec

from rcas_common.paths import shared_data_dir
from rcas_v2x_bridge import pki
from rcas_v2x_bridge.cam_codec import CamFields
from rcas_v2x_bridge.its import generation_delta_time
from rcas_v2x_bridge.link import gn_packets
from rcas_v2x_bridge.security import (
    PSID_CA,
    SecurityError,
    Signer,
    TrustStore,
    Verifier,
    check_ticket,
    hashed_id8,
    parse_certificate,
    sign,
    unverified,
)
from rcas_v2x_bridge.station import cam_packet, receive

CAPTURES = shared_data_dir() / 'v2x-captures'
T = 1_700_000_000.0
PAYLOAD = bytes.fromhex('2050028000300100') + bytes(40)


def tram_cam(station_id: int, t: float) -> CamFields:
    return CamFields(station_id, 11, generation_delta_time(t), 49.82, 18.25, position_confidence_m=1.0,
                     heading_deg=72.0, speed_mps=10.0, vehicle_length_m=31.4, vehicle_width_m=2.4,
                     longitudinal_acceleration_mps2=-0.5, vehicle_role='publicTransport')


@pytest.fixture(scope='module')
def test_pki() -> pki.Pki:
    return pki.test_pki()


def test_signed_cam_verifies_and_carries_generation_time_psid_and_certificate(test_pki):
    me = test_pki.ticket(1001)
    data = sign(PAYLOAD, PSID_CA, T, me, with_certificate=True)
    got = Verifier(test_pki.store).verify(data, T + 0.05)
    assert got.payload == PAYLOAD and got.psid == 36
    assert got.generation_time_s == pytest.approx(T, abs=1e-6)
    assert got.signer.digest == me.certificate.digest == hashed_id8(me.certificate.raw)
    # the certificate's digest is the last 8 bytes of SHA-256 of its COER bytes
    assert me.certificate.digest == hashlib.sha256(me.certificate.raw).digest()[-8:]


def test_a_digest_needs_the_certificate_first(test_pki):
    me = test_pki.ticket(1001)
    v = Verifier(test_pki.store)
    short = sign(PAYLOAD, PSID_CA, T, me, with_certificate=False)
    with pytest.raises(SecurityError) as e:
        v.verify(short, T)
    assert e.value.reason == 'signer certificate unknown' and e.value.detail == me.certificate.digest.hex()
    v.verify(sign(PAYLOAD, PSID_CA, T, me, with_certificate=True), T)
    assert v.verify(short, T).signer.digest == me.certificate.digest
    # a digest costs 8 bytes on the air, the certificate about 160
    assert len(sign(PAYLOAD, PSID_CA, T, me, True)) - len(short) == len(me.certificate.raw) + 3 - 9


@pytest.mark.parametrize('where', ['signature', 'payload', 'generation time'])
def test_any_changed_byte_breaks_the_signature(test_pki, where):
    me = test_pki.ticket(1001)
    v = Verifier(test_pki.store)
    v.verify(sign(PAYLOAD, PSID_CA, T, me, True), T)
    data = bytearray(sign(PAYLOAD, PSID_CA, T, me, False))
    index = {'signature': len(data) - 5, 'payload': 20, 'generation time': len(data) - 66 - 9 - 2}[where]
    data[index] ^= 0x01
    with pytest.raises(SecurityError) as e:
        v.verify(bytes(data), T)
    assert e.value.reason == 'signature invalid'


@pytest.mark.parametrize('kind, reason', [
    ('expired', 'certificate outside its validity period'),
    ('rogue', 'certificate issuer not in the trust store'),
])
def test_untrusted_tickets_are_refused(test_pki, kind, reason):
    bad = test_pki.ticket(1001, kind)
    with pytest.raises(SecurityError) as e:
        Verifier(test_pki.store).verify(sign(PAYLOAD, PSID_CA, T, bad, True), T)
    assert e.value.reason == reason


def test_a_ticket_without_the_psid_may_not_sign_a_denm(test_pki):
    bad = test_pki.ticket(1001, 'no_denm')
    with pytest.raises(SecurityError) as e:
        Verifier(test_pki.store).verify(sign(PAYLOAD, 37, T, bad, True), T)
    assert e.value.reason == 'certificate does not permit this PSID'


def test_brainpool_tickets_verify(test_pki):
    bp = test_pki.ticket(1001, 'brainpool')
    assert isinstance(bp.certificate.public_key.curve, ec.BrainpoolP256R1)
    got = Verifier(test_pki.store).verify(sign(PAYLOAD, PSID_CA, T, bp, True), T)
    assert got.signer.digest == bp.certificate.digest


def test_the_fast_digest_path_reads_what_pycrate_reads(test_pki):
    """Digest-signed packets of the common shape are read from their bytes; any other shape,
    and any changed byte, goes the slow way or fails the same."""
    from rcas_v2x_bridge.security import _digest_signed
    for kind in ('', 'brainpool'):
        me = test_pki.ticket(1001, kind)
        v = Verifier(test_pki.store)
        v.verify(sign(PAYLOAD, PSID_CA, T, me, True), T)
        for payload in (PAYLOAD, bytes(200), bytes(300)):          # 1-, 2- and 3-byte lengths
            data = sign(payload, PSID_CA, T + 0.123456, me, False)
            fast = _digest_signed(data)
            assert fast is not None and fast[0] == payload and fast[1] == 36
            slow = unverified(data)
            got = v.verify(data, T)
            assert (got.payload, got.psid, got.signer_digest) == (slow.payload, slow.psid, me.certificate.digest)
            assert got.generation_time_s == pytest.approx(slow.generation_time_s, abs=1e-9)
        # a known ticket in full: read from the bytes too, and a changed byte still fails
        full = sign(PAYLOAD, PSID_CA, T + 0.2, me, True)
        assert _digest_signed(full, 3 + len(me.certificate.raw)) is not None
        got = v.verify(full, T)
        assert got.payload == PAYLOAD and got.signer.digest == me.certificate.digest
        bad = bytearray(full)
        bad[-40] ^= 1
        with pytest.raises(SecurityError, match='signature invalid'):
            v.verify(bytes(bad), T)
    # a request rides in the header: not the common shape, the slow path reads it
    assert _digest_signed(sign(PAYLOAD, PSID_CA, T, me, False, (b'abc',))) is None
    assert _digest_signed(sign(PAYLOAD, PSID_CA, T, me, True)) is None


@pytest.mark.skipif(not CAPTURES.exists(), reason='../shared/data/v2x-captures is absent')
def test_the_fast_path_reads_the_real_digest_signed_captures():
    from rcas_v2x_bridge.security import _digest_signed
    packets = [gn for _, gn in gn_packets(CAPTURES / 'scapy_CAM_Recording.pcap') if isinstance(gn, bytes)]
    digests = [gn for gn in packets if unverified(gn[4:]).signer_digest]
    assert len(digests) == 7
    for gn in digests:
        fast, slow = _digest_signed(gn[4:]), unverified(gn[4:])
        assert fast is not None and (fast[0], fast[1], fast[3]) == (slow.payload, slow.psid, slow.signer_digest)


def test_signer_sends_the_certificate_once_a_second_and_on_request(test_pki):
    s = Signer(test_pki.ticket(1001))
    full = [len(s.sign(PAYLOAD, PSID_CA, T + 0.1 * k)) > 200 for k in range(25)]
    assert [k for k, f in enumerate(full) if f] == [0, 10, 20]
    s.on_request((s.identity.certificate.digest[-3:],))
    assert len(s.sign(PAYLOAD, PSID_CA, T + 2.6)) > 200          # asked for it: in the next CAM
    assert len(s.sign(PAYLOAD, 37, T + 2.7)) > 200               # DENMs always carry it
    s.want(bytes.fromhex('0102030405060708'))
    got = unverified(s.sign(PAYLOAD, PSID_CA, T + 2.8))
    assert got.requested == (bytes.fromhex('060708'),)           # our own request rides along


def test_the_test_pki_is_the_same_in_files_and_memory(tmp_path, test_pki):
    pki.write(tmp_path / 'a', [1001, 1002])
    pki.write(tmp_path / 'b', [1001, 1002])
    files = sorted(p.relative_to(tmp_path / 'a') for p in (tmp_path / 'a').rglob('*') if p.is_file())
    assert len(files) == 2 + 2 + 2 * 2 + 2 * 2 * len(pki.TEST_KINDS) + 2
    for f in files:
        assert (tmp_path / 'a' / f).read_bytes() == (tmp_path / 'b' / f).read_bytes(), f
    store = pki.load_store(tmp_path / 'a')
    assert set(store.roots) == set(test_pki.store.roots) and set(store.authorities) == set(test_pki.store.authorities)
    me = pki.load_identity(tmp_path / 'a/tickets/1002.cert')
    assert me.certificate.raw == test_pki.ticket(1002).certificate.raw
    check_ticket(me.certificate, store, T)
    assert (tmp_path / 'a/tickets/1002.pem').stat().st_mode & 0o077 == 0


def test_an_authority_from_another_root_does_not_enter_the_store(tmp_path):
    pki.write(tmp_path, [1])
    store = TrustStore()
    store.add(parse_certificate((tmp_path / 'trust/root.cert').read_bytes()))
    with pytest.raises(SecurityError) as e:
        store.add(parse_certificate((tmp_path / 'test/rogue_aa.cert').read_bytes()))
    assert e.value.reason == 'authority not issued by a trusted root'


def test_signed_cam_packet_is_a_gn_secured_packet(test_pki):
    s = Signer(test_pki.ticket(1001))
    data = cam_packet(tram_cam(1001, T), T, s)
    assert data[0] == 0x12                                       # GN version 1, next header secured
    got = receive(data, unwrap=lambda d: Verifier(test_pki.store).verify(d, T))
    assert got.cam.station_id == 1001 and got.packet.psid == 36 and got.packet.security.signer is not None


@pytest.mark.skipif(not CAPTURES.exists(), reason='../shared/data/v2x-captures is absent')
@pytest.mark.parametrize('name, frames, with_cert', [
    ('scapy_CAM_Recording.pcap', 9, (0, 5)),
    ('vanetza_router_indicate_secured_cams.pcap', 2, (1,)),
])
def test_real_signed_captures_verify_with_their_own_certificates(name, frames, with_cert):
    """The real stations' messages verify against the ATs they carry (the signature and the
    COER we hash are right); their chains end at AAs we do not hold, so a trust store of
    ours refuses them, and a digest before any certificate cannot be verified."""
    packets = [gn for _, gn in gn_packets(CAPTURES / name) if isinstance(gn, bytes)]
    assert len(packets) == frames
    wrapped = [unverified(gn[4:]) for gn in packets]
    # each AT's own key verifies every message it signed
    v = Verifier(TrustStore())
    certs = {}
    for k in with_cert:
        data = m.Ieee1609Dot2.Ieee1609Dot2Data
        data.from_oer(packets[k][4:])
        cert_value = data.get_val()['content'][1]['signer'][1][0]
        m.Ieee1609Dot2.Certificate.set_val(cert_value)
        cert = parse_certificate(m.Ieee1609Dot2.Certificate.to_oer())
        certs[cert.digest] = cert
    assert len(certs) == 1
    cert = next(iter(certs.values()))
    v.tickets[cert.digest] = cert      # trusted by hand: what a receiver holding its AA would do
    for gn, w in zip(packets, wrapped):
        got = v.verify(gn[4:], cert.start_s + 3600.0)
        assert got.psid == 36 and got.signer.digest == cert.digest and math.isfinite(got.generation_time_s)
        assert receive(gn).cam is not None
    # with our trust store: the full-certificate frames fail on the chain, digests are unknown
    ours = Verifier(pki.test_pki().store)
    reasons = set()
    for gn in packets:
        with pytest.raises(SecurityError) as e:
            ours.verify(gn[4:], cert.start_s + 3600.0)
        reasons.add(e.value.reason)
    assert reasons <= {'certificate issuer not in the trust store', 'signer certificate unknown'}
    assert 'certificate issuer not in the trust store' in reasons
