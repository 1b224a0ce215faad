"""IEEE 1609.2 / ETSI TS 103 097 v2.1.1 security of GN packets: sign, verify, certificates.

The ASN.1 (COER) is pycrate's ``ITS_IEEE1609_2`` module; the ECDSA is ``cryptography``.
What a signature covers (IEEE 1609.2 sec. 5.3.1, SHA-256): ECDSA over
``SHA-256(COER(tbs)) || SHA-256(COER(signer certificate))``; for a self-signed root the
second half is SHA-256 of the empty string. A certificate's ``HashedId8`` is the last
8 bytes of SHA-256 of its COER bytes.

Certificate chain (TS 103 097 sec. 7.2): root CA (self-signed, ``certIssuePermissions``)
-> authorization authority (AA, issued by the root) -> authorization ticket (AT, issued by
the AA, ``appPermissions`` with PSID 36 CA / 37 DEN and their service-specific
permissions, SSP). A station signs with its AT; the signer is the AT's digest, or the
whole AT at least once a second and when a neighbour names a digest it lacks
(:class:`Signer`, the one-second rule plus an immediate certificate after a request).

SSP bits (octet 0 is the version, 1): the bits of each later octet are numbered from the
least significant (bit 7 = 0x80). CAM (EN 302 637-2 Table 6, octet 1): bit 6
publicTransport (a CAM with vehicleRole publicTransport needs it). DENM (EN 302 637-3 /
TS 103 831 Table 7): octet 3 bit 2 collisionRisk (cause code 97).

Everything here is values in, values out: no rclpy.
"""

from __future__ import annotations

import hashlib
import math
from collections import OrderedDict
from dataclasses import dataclass, field

from cryptography.exceptions import InvalidSignature
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.hazmat.primitives.asymmetric.utils import decode_dss_signature, encode_dss_signature
from pycrate_asn1dir import ITS_IEEE1609_2

from rcas_v2x_bridge.cam_codec import CodecError
from rcas_v2x_bridge.its import east_north_m, timestamp_its_ms, unix_s_from_timestamp_its

PSID_CA = 36
PSID_DEN = 37
CAM_SSP_PUBLIC_TRANSPORT = (1, 0x40)      # (octet, mask)
DENM_SSP_COLLISION_RISK = (3, 0x04)
DENM_SSP_BY_CAUSE = {97: DENM_SSP_COLLISION_RISK}
TRAM_CAM_SSP = bytes((1, 0x40, 0x00))
TRAM_DENM_SSP = bytes((1, 0x00, 0x00, 0x04))

_M = ITS_IEEE1609_2.Ieee1609Dot2
_DATA = _M.Ieee1609Dot2Data
_TBS = _M.ToBeSignedData
_CERT = _M.Certificate
_TBS_CERT = _M.ToBeSignedCertificate
_EMPTY_SHA256 = hashlib.sha256(b'').digest()
_CURVES = {'ecdsaNistP256': ec.SECP256R1, 'ecdsaBrainpoolP256r1': ec.BrainpoolP256R1}
_SIGNATURES = {'ecdsaNistP256': 'ecdsaNistP256Signature',
               'ecdsaBrainpoolP256r1': 'ecdsaBrainpoolP256r1Signature'}
_KEY_OF_SIGNATURE = {v: k for k, v in _SIGNATURES.items()}
_DURATION_S = {'microseconds': 1e-6, 'milliseconds': 1e-3, 'seconds': 1.0, 'minutes': 60.0,
               'hours': 3600.0, 'sixtyHours': 216000.0, 'years': 31556952.0}


class SecurityError(CodecError):
    """A secured packet or certificate that cannot be trusted; ``reason`` says why (a short,
    countable phrase) and ``detail`` gives the particulars. A CodecError, so whatever
    rejects unreadable packets rejects untrusted ones the same way."""


def time32(unix_s: float) -> int:
    """IEEE 1609.2 Time32: seconds since 2004-01-01 TAI (leap seconds counted, as ETSI time)."""
    return timestamp_its_ms(unix_s) // 1000


def time64(unix_s: float) -> int:
    """IEEE 1609.2 Time64: microseconds since 2004-01-01 TAI."""
    return timestamp_its_ms(unix_s) * 1000


def unix_s_from_time64(us: int) -> float:
    return unix_s_from_timestamp_its(us // 1000) + (us % 1000) * 1e-6


def unix_s_from_time32(s: int) -> float:
    return unix_s_from_timestamp_its(s * 1000)


def hashed_id8(coer: bytes) -> bytes:
    return hashlib.sha256(coer).digest()[-8:]


def _point(key: ec.EllipticCurvePublicKey) -> tuple[str, bytes]:
    raw = key.public_bytes(serialization.Encoding.X962, serialization.PublicFormat.CompressedPoint)
    return ('compressed-y-0' if raw[0] == 2 else 'compressed-y-1'), raw[1:]


def _public_key(curve_name: str, point: tuple[str, bytes]) -> ec.EllipticCurvePublicKey:
    kind, value = point
    curve = _CURVES[curve_name]()
    if kind == 'compressed-y-0':
        return ec.EllipticCurvePublicKey.from_encoded_point(curve, b'\x02' + value)
    if kind == 'compressed-y-1':
        return ec.EllipticCurvePublicKey.from_encoded_point(curve, b'\x03' + value)
    if kind == 'uncompressedP256':
        return ec.EllipticCurvePublicKey.from_encoded_point(curve, b'\x04' + value['x'] + value['y'])
    raise SecurityError('public key point form not supported', kind)


def _sign(key: ec.EllipticCurvePrivateKey, message: bytes) -> tuple[str, dict]:
    # RFC 6979 deterministic k: no dependence on a random source at signing time, and the
    # test PKI's certificates come out byte-identical on every machine.
    r, s = decode_dss_signature(key.sign(message, ec.ECDSA(hashes.SHA256(), deterministic_signing=True)))
    curve = 'ecdsaBrainpoolP256r1' if isinstance(key.curve, ec.BrainpoolP256R1) else 'ecdsaNistP256'
    return _SIGNATURES[curve], {'rSig': ('x-only', r.to_bytes(32, 'big')), 'sSig': s.to_bytes(32, 'big')}


def _check_signature(key: ec.EllipticCurvePublicKey, signature: tuple[str, dict], message: bytes) -> None:
    kind, value = signature
    expected = _SIGNATURES['ecdsaBrainpoolP256r1' if isinstance(key.curve, ec.BrainpoolP256R1)
                           else 'ecdsaNistP256']
    if kind != expected:
        raise SecurityError('signature algorithm does not match the signer key', kind)
    r_kind, r = value['rSig']
    if r_kind not in ('x-only', 'compressed-y-0', 'compressed-y-1'):
        r = r['x'] if isinstance(r, dict) else r
    der = encode_dss_signature(int.from_bytes(r, 'big'), int.from_bytes(value['sSig'], 'big'))
    # Several trams' bridges in one process check each CAM they all hear once. Only valid
    # signatures are remembered; validity, PSID and region are still checked per call.
    seen = (key.public_bytes(serialization.Encoding.X962, serialization.PublicFormat.CompressedPoint),
            der, message)
    if seen in _VALID_SIGNATURES:
        return
    try:
        key.verify(der, message, ec.ECDSA(hashes.SHA256()))
    except InvalidSignature:
        raise SecurityError('signature invalid') from None
    _VALID_SIGNATURES[seen] = None
    if len(_VALID_SIGNATURES) > 8192:
        _VALID_SIGNATURES.pop(next(iter(_VALID_SIGNATURES)))


_VALID_SIGNATURES: dict[tuple[bytes, bytes, bytes], None] = {}   # insertion-ordered: the oldest go first


# -- regions -----------------------------------------------------------------------

@dataclass(frozen=True)
class Circle:
    """A circular validity region (radius at most 65 535 m)."""

    latitude_deg: float
    longitude_deg: float
    radius_m: float

    def contains(self, latitude_deg: float, longitude_deg: float) -> bool:
        east, north = east_north_m(self.latitude_deg, self.longitude_deg, latitude_deg, longitude_deg)
        return math.hypot(east, north) <= self.radius_m


@dataclass(frozen=True)
class Boxes:
    """A rectangular validity region: (north, west, south, east) degree boxes, any of which."""

    boxes: tuple[tuple[float, float, float, float], ...]

    def contains(self, latitude_deg: float, longitude_deg: float) -> bool:
        return any(s <= latitude_deg <= n and w <= longitude_deg <= e for n, w, s, e in self.boxes)


Region = Circle | Boxes


def _region(value: tuple[str, object] | None) -> Region | str | None:
    """A certificate's region: a Circle, Boxes, or the kind's name when it cannot be checked
    against a position here (identified and polygonal regions)."""
    if value is None:
        return None
    kind, v = value
    if kind == 'circularRegion':
        return Circle(v['center']['latitude'] / 1e7, v['center']['longitude'] / 1e7, float(v['radius']))
    if kind == 'rectangularRegion':
        return Boxes(tuple((b['northWest']['latitude'] / 1e7, b['northWest']['longitude'] / 1e7,
                            b['southEast']['latitude'] / 1e7, b['southEast']['longitude'] / 1e7) for b in v))
    return kind


def _region_value(region: Region) -> tuple[str, object]:
    if isinstance(region, Circle):
        return ('circularRegion', {'center': {'latitude': round(region.latitude_deg * 1e7),
                                              'longitude': round(region.longitude_deg * 1e7)},
                                   'radius': int(region.radius_m)})
    return ('rectangularRegion', [{'northWest': {'latitude': round(n * 1e7), 'longitude': round(w * 1e7)},
                                   'southEast': {'latitude': round(s * 1e7), 'longitude': round(e * 1e7)}}
                                  for n, w, s, e in region.boxes])


# -- certificates ------------------------------------------------------------------

@dataclass(frozen=True)
class Certificate:
    """One explicit TS 103 097 certificate, decoded."""

    raw: bytes                         # COER, as it travels
    digest: bytes                      # HashedId8
    name: str
    issuer: bytes | None               # HashedId8 of the issuer; None: self-signed
    start_s: float                     # validity, Unix time
    end_s: float
    region: Region | str | None
    app_permissions: dict[int, bytes]  # PSID -> bitmap SSP (b'' none given)
    issue_psids: frozenset[int] | None  # CA: PSIDs it may issue for (None: all); AT: empty
    public_key: ec.EllipticCurvePublicKey
    tbs_hash: bytes                    # SHA-256 of COER(toBeSigned)
    signature: tuple[str, dict]
    raw_hash: bytes = b''              # SHA-256 of ``raw``: the second half of every message hash

    @property
    def is_ca(self) -> bool:
        return self.issue_psids is None or bool(self.issue_psids)


def parse_certificate(raw: bytes) -> Certificate:
    """Decode a COER certificate. Raises SecurityError when it is not one we can use."""
    try:
        _CERT.from_oer(raw)
        v = _CERT.get_val()
    except Exception as exc:
        raise SecurityError('malformed certificate', str(exc)) from exc
    return _certificate(v, raw)


def _certificate(v: dict, raw: bytes | None = None) -> Certificate:
    if v.get('type') != 'explicit':
        raise SecurityError('only explicit certificates are supported', str(v.get('type')))
    if raw is None:
        _CERT.set_val(v)
        raw = _CERT.to_oer()
    tbs = v['toBeSigned']
    _TBS_CERT.set_val(tbs)
    tbs_hash = hashlib.sha256(_TBS_CERT.to_oer()).digest()
    id_kind, id_value = tbs['id']
    name = id_value if id_kind == 'name' else f'AT {hashed_id8(raw).hex()}'
    issuer_kind, issuer_value = v['issuer']
    issuer = None if issuer_kind == 'self' else issuer_value
    if issuer_kind not in ('self', 'sha256AndDigest'):
        raise SecurityError('issuer hash algorithm not supported', issuer_kind)
    period = tbs['validityPeriod']
    unit, count = period['duration']
    start = unix_s_from_time32(period['start'])
    key_kind, key_value = tbs['verifyKeyIndicator']
    if key_kind != 'verificationKey' or key_value[0] not in _CURVES:
        raise SecurityError('verification key not supported', str(key_value[0] if key_kind == 'verificationKey'
                                                                   else key_kind))
    permissions = {}
    for p in tbs.get('appPermissions', []):
        ssp = p.get('ssp')
        permissions[p['psid']] = ssp[1] if ssp is not None and ssp[0] == 'bitmapSsp' else b''
    issue: frozenset[int] | None = frozenset()
    groups = tbs.get('certIssuePermissions')
    if groups:
        psids: set[int] = set()
        for g in groups:
            kind, subject = g['subjectPermissions']
            if kind == 'all':
                psids = None  # type: ignore[assignment]
                break
            psids.update(r['psid'] for r in subject)
        issue = None if psids is None else frozenset(psids)
    raw_hash = hashlib.sha256(raw).digest()
    return Certificate(raw=raw, digest=raw_hash[-8:], raw_hash=raw_hash, name=str(name), issuer=issuer, start_s=start,
                       end_s=start + count * _DURATION_S[unit], region=_region(tbs.get('region')),
                       app_permissions=permissions, issue_psids=issue,
                       public_key=_public_key(key_value[0], key_value[1]), tbs_hash=tbs_hash,
                       signature=v['signature'])


def issue_certificate(public_key: ec.EllipticCurvePublicKey, name: str, start_unix_s: float,
                      duration_hours: int, issuer: Identity | None, issuer_key: ec.EllipticCurvePrivateKey,
                      *, region: Region | None = None, app_permissions: dict[int, bytes] | None = None,
                      issue_psids: frozenset[int] | None = frozenset(), min_chain_length: int = 1
                      ) -> Certificate:
    """Make and sign one explicit certificate.

    Args:
        issuer: the issuing CA's identity; None for a self-signed root (then ``issuer_key``
            is the root's own key).
        issue_psids: for a CA, the PSIDs it may issue for (None: all); empty for an AT.
        app_permissions: for an AT, PSID -> bitmap SSP.
    """
    curve_name = 'ecdsaBrainpoolP256r1' if isinstance(public_key.curve, ec.BrainpoolP256R1) else 'ecdsaNistP256'
    hours = int(duration_hours)
    tbs: dict = {
        # An AT names no one (privacy, TS 103 097 sec. 7.2.1); CAs carry a name.
        'id': ('name', name) if app_permissions is None else ('none', 0),
        'cracaId': b'\x00\x00\x00', 'crlSeries': 0,
        'validityPeriod': {'start': time32(start_unix_s),
                           'duration': ('hours', hours) if hours < 65536 else ('years', hours // 8766)},
        'verifyKeyIndicator': ('verificationKey', (curve_name, _point(public_key))),
    }
    if region is not None:
        tbs['region'] = _region_value(region)
    if app_permissions is not None:
        tbs['appPermissions'] = [{'psid': psid, 'ssp': ('bitmapSsp', ssp)} if ssp else {'psid': psid}
                                 for psid, ssp in sorted(app_permissions.items())]
    else:
        subject = ('all', 0) if issue_psids is None else ('explicit', [{'psid': p} for p in sorted(issue_psids)])
        group: dict = {'subjectPermissions': subject}   # chainLengthRange 0, eeType app: defaults
        if min_chain_length != 1:                         # COER leaves DEFAULT values out
            group['minChainLength'] = min_chain_length
        tbs['certIssuePermissions'] = [group]
    _TBS_CERT.set_val(tbs)
    tbs_hash = hashlib.sha256(_TBS_CERT.to_oer()).digest()
    signer_hash = _EMPTY_SHA256 if issuer is None else issuer.certificate.raw_hash
    value = {'version': 3, 'type': 'explicit',
             'issuer': ('self', 'sha256') if issuer is None else ('sha256AndDigest', issuer.certificate.digest),
             'toBeSigned': tbs, 'signature': _sign(issuer_key, tbs_hash + signer_hash)}
    return _certificate(value)


@dataclass(frozen=True)
class Identity:
    """A certificate and its private key: what signs."""

    certificate: Certificate
    key: ec.EllipticCurvePrivateKey


# -- trust store and chain ---------------------------------------------------------

class TrustStore:
    """Root CAs and authorization authorities a receiver trusts, checked when added.

    Raises SecurityError from :meth:`add` when a CA certificate does not chain to a root
    already in the store (add the roots first).
    """

    def __init__(self) -> None:
        self.roots: dict[bytes, Certificate] = {}
        self.authorities: dict[bytes, Certificate] = {}

    def add(self, cert: Certificate) -> None:
        if cert.issuer is None:
            _check_signature(cert.public_key, cert.signature, cert.tbs_hash + _EMPTY_SHA256)
            if not cert.is_ca:
                raise SecurityError('a self-signed certificate must be a CA', cert.name)
            self.roots[cert.digest] = cert
            return
        root = self.roots.get(cert.issuer)
        if root is None:
            raise SecurityError('authority not issued by a trusted root', cert.name)
        _check_signature(root.public_key, cert.signature, cert.tbs_hash + root.raw_hash)
        self.authorities[cert.digest] = cert

    def issuer_of(self, cert: Certificate) -> Certificate | None:
        return self.authorities.get(cert.issuer) or self.roots.get(cert.issuer)


def check_ticket(cert: Certificate, store: TrustStore, now_s: float) -> None:
    """Check an authorization ticket against the trust store at time ``now_s``.

    Raises:
        SecurityError: unknown issuer, bad signature, outside validity, or permissions
            its issuer may not grant.
    """
    issuer = store.issuer_of(cert)
    if issuer is None:
        raise SecurityError('certificate issuer not in the trust store', cert.issuer.hex() if cert.issuer else 'self')
    _check_signature(issuer.public_key, cert.signature, cert.tbs_hash + issuer.raw_hash)
    for c in (cert, issuer, store.roots.get(issuer.issuer) if issuer.issuer else None):
        if c is not None and not c.start_s <= now_s <= c.end_s:
            raise SecurityError('certificate outside its validity period',
                                f'{c.name}: {c.start_s:.0f}..{c.end_s:.0f}, now {now_s:.0f}')
    if issuer.issue_psids is not None:
        extra = set(cert.app_permissions) - issuer.issue_psids
        if extra:
            raise SecurityError('permissions beyond what the issuer may grant', str(sorted(extra)))


def ssp_allows(ssp: bytes, bit: tuple[int, int]) -> bool:
    octet, mask = bit
    return len(ssp) > octet and ssp[0] == 1 and bool(ssp[octet] & mask)


# -- signing and verifying packets -------------------------------------------------

@dataclass(frozen=True)
class Secured:
    """A verified (or only parsed) secured packet."""

    payload: bytes              # the unsecured data: GN common header and what follows
    psid: int
    generation_time_s: float    # headerInfo.generationTime, Unix time (NaN: none)
    signer: Certificate | None  # the authorization ticket that signed it (None: not verified)
    signer_digest: bytes
    requested: tuple[bytes, ...] = ()   # inlineP2pcdRequest: HashedId3 the sender lacks


def sign(payload: bytes, psid: int, t_unix_s: float, identity: Identity, with_certificate: bool,
         inline_requests: tuple[bytes, ...] = ()) -> bytes:
    """An ``Ieee1609Dot2Data`` (COER) signing ``payload`` (the GN packet after the basic header).

    Args:
        with_certificate: the signer is the whole AT (else its digest).
        inline_requests: HashedId3 of certificates we lack (``inlineP2pcdRequest``): the
            stations that own them send their certificate in their next message.
    """
    header: dict = {'psid': psid, 'generationTime': time64(t_unix_s)}
    if inline_requests:
        header['inlineP2pcdRequest'] = list(inline_requests[:8])
    tbs = {'payload': {'data': {'protocolVersion': 3, 'content': ('unsecuredData', payload)}},
           'headerInfo': header}
    _TBS.set_val(tbs)
    tbs_hash = hashlib.sha256(_TBS.to_oer()).digest()
    cert = identity.certificate
    signature = _sign(identity.key, tbs_hash + cert.raw_hash)
    if with_certificate:
        _CERT.from_oer(cert.raw)
        signer = ('certificate', [_CERT.get_val()])
    else:
        signer = ('digest', cert.digest)
    _DATA.set_val({'protocolVersion': 3, 'content': ('signedData', {
        'hashId': 'sha256', 'tbsData': tbs, 'signer': signer, 'signature': signature})})
    return _DATA.to_oer()


@dataclass
class Signer:
    """Own packets signed with one AT: the certificate at least once a second (TS 103 097
    sec. 7.1.1, CAMs) and in the next CAM after a neighbour asked for it (the HashedId3 of
    our AT in its inlineP2pcdRequest); DENMs always carry it (their receivers may not have
    heard our CAMs). Our own requests for neighbours' ATs ride in the next message."""

    identity: Identity
    certificate_interval_s: float = 1.0
    last_certificate_s: float = -math.inf
    requested: bool = False
    wanted: tuple[bytes, ...] = ()     # HashedId3 of neighbours' ATs we could not verify

    def sign(self, payload: bytes, psid: int, t_unix_s: float) -> bytes:
        since = t_unix_s - self.last_certificate_s
        full = (psid != PSID_CA or self.requested or since < 0.0      # a clock set back: a new run
                or since >= self.certificate_interval_s - 1e-3)   # (1 ms: float stamps)
        if full and psid == PSID_CA:
            self.last_certificate_s = t_unix_s
            self.requested = False
        wanted, self.wanted = self.wanted, ()
        return sign(payload, psid, t_unix_s, self.identity, full, wanted)

    def want(self, digest: bytes) -> None:
        """Ask for the certificate behind an unknown digest in our next message."""
        if digest[-3:] not in self.wanted:
            self.wanted = (self.wanted + (digest[-3:],))[-8:]

    def on_request(self, hashed_id3s: tuple[bytes, ...]) -> None:
        if self.identity.certificate.digest[-3:] in hashed_id3s:
            self.requested = True


@dataclass
class Verifier:
    """Verifies received secured packets against a trust store.

    Authorization tickets learned from full-certificate messages are cached by digest
    (bounded, least recently used dropped). A digest-signed message whose AT is not yet
    known raises ``SecurityError('signer certificate unknown')`` with the digest in
    ``detail``; the caller may hold it until the certificate arrives
    (:class:`PendingQueue`).
    """

    store: TrustStore
    max_tickets: int = 2000
    tickets: OrderedDict = field(default_factory=OrderedDict)
    by_raw: dict = field(default_factory=dict)          # a ticket's COER bytes -> the ticket
    ticket_sizes: set = field(default_factory=set)

    def _check(self, cert: Certificate, digest: bytes, psid: int, signature: tuple[str, dict],
               tbs_bytes: bytes, now_s: float) -> None:
        """The per-message checks of a ticket whose chain was checked when it was learned:
        its validity now, the PSID, the signature over the bytes as sent; then remember it."""
        if not cert.start_s <= now_s <= cert.end_s:
            raise SecurityError('certificate outside its validity period',
                                f'{cert.name}: {cert.start_s:.0f}..{cert.end_s:.0f}, now {now_s:.0f}')
        if psid not in cert.app_permissions:
            raise SecurityError('certificate does not permit this PSID', f'psid {psid}')
        _check_signature(cert.public_key, signature, hashlib.sha256(tbs_bytes).digest() + cert.raw_hash)
        if digest not in self.tickets:
            self.by_raw[cert.raw] = cert
            self.ticket_sizes.add(len(cert.raw))
        self.tickets[digest] = cert
        self.tickets.move_to_end(digest)
        while len(self.tickets) > self.max_tickets:
            _, old = self.tickets.popitem(last=False)
            self.by_raw.pop(old.raw, None)

    def _verify_common_shape(self, data: bytes, now_s: float, cert: Certificate | None,
                             signer_len: int) -> Secured | None:
        """A packet of the common shape (:func:`_digest_signed`) read from its bytes: by its
        digest (``cert`` None: looked up), or carrying ``cert`` we already hold."""
        fast = _digest_signed(data, signer_len)
        if fast is None:
            return None
        payload, psid, gen_us, digest, _ = fast
        if cert is None:
            cert = self.tickets.get(digest)
            if cert is None:
                raise SecurityError('signer certificate unknown', digest.hex())
        sig = data[-66:]
        kind = 'ecdsaNistP256Signature' if sig[0] == 0x80 else 'ecdsaBrainpoolP256r1Signature'
        self._check(cert, cert.digest, psid, (kind, {'rSig': ('x-only', sig[2:34]), 'sSig': sig[34:66]}),
                    data[3:len(data) - 66 - signer_len], now_s)
        return Secured(payload, psid, unix_s_from_time64(gen_us), cert, cert.digest)

    def verify(self, data: bytes, now_s: float) -> Secured:
        """Check a secured packet (the bytes after the GN basic header).

        Raises:
            SecurityError: unsigned, malformed, unknown or untrusted signer, invalid
                signature, certificate outside validity or without the PSID.
        """
        got = self._verify_common_shape(data, now_s, None, 9)
        if got is not None:
            return got
        # a certificate we already hold, at the end before the signature: no decoding either
        for size in self.ticket_sizes:
            cert = self.by_raw.get(bytes(data[len(data) - 66 - size:len(data) - 66]))
            if cert is not None:
                got = self._verify_common_shape(data, now_s, cert, 3 + size)
                if got is not None:
                    return got
        parts = _parts(data)
        if isinstance(parts, bytes):
            raise SecurityError('unsigned')
        content, inner, header = parts
        tbs = content['tbsData']
        psid = header.get('psid')
        requested = tuple(header.get('inlineP2pcdRequest', ()))
        signer_kind, signer_value = content['signer']
        if signer_kind == 'certificate':
            if len(signer_value) != 1:
                raise SecurityError('signer is not one certificate', f'{len(signer_value)} certificates')
            _CERT.set_val(signer_value[0])
            raw = _CERT.to_oer()
            digest = hashed_id8(raw)
            cert = self.tickets.get(digest)
            if cert is None:
                cert = _certificate(signer_value[0], raw)
                check_ticket(cert, self.store, now_s)
            signer_len = 3 + len(raw)           # choice tag, SEQUENCE OF quantity (1, 1), the AT
        elif signer_kind == 'digest':
            digest = signer_value
            cert = self.tickets.get(digest)
            if cert is None:
                raise SecurityError('signer certificate unknown', digest.hex())
            signer_len = 9
        else:
            raise SecurityError('signer kind not allowed for CAM/DENM', signer_kind)
        signature = content['signature']
        if data[:3] == b'\x03\x81\x00' and signature[1]['rSig'][0] != 'uncompressedP256':
            # COER: version, signedData tag, hashId sha256, then tbsData up to the signer and
            # a 66-byte signature (two tags, r, s): hash the bytes as sent, no re-encoding.
            tbs_bytes = data[3:len(data) - 66 - signer_len]
        else:
            _TBS.set_val(tbs)
            tbs_bytes = _TBS.to_oer()
        self._check(cert, digest, psid, signature, tbs_bytes, now_s)
        gen = header.get('generationTime')
        return Secured(inner, psid, unix_s_from_time64(gen) if gen is not None else math.nan,
                       cert, digest, requested)


def _digest_signed(data: bytes, signer_len: int = 9) -> tuple[bytes, int, int, bytes, int] | None:
    """The common shape of a signed CAM/DENM, read straight from its COER bytes:
    (payload, psid, generationTime in us, digest or b'', payload end), or None for any other
    shape (then pycrate decodes it). Layout: 03 81 00 (version, signedData, sha256), 40
    (payload: data only), 03 80 L payload (unsecuredData), 40 (headerInfo: generationTime
    only) 01 psid, 8 bytes generationTime, the signer (80 + an 8-byte digest, or with
    ``signer_len`` another length: 81 01 01 + a certificate the caller recognises), then a
    66-byte P-256 or brainpool signature (r as its x coordinate: x-only or compressed)."""
    if data[:3] != b'\x03\x81\x00' or data[3:6] != b'\x40\x03\x80' or len(data) < 100:
        return None
    n = data[6]
    if n < 0x80:
        start, length = 7, n
    elif n == 0x81:
        start, length = 8, data[7]
    elif n == 0x82:
        start, length = 9, int.from_bytes(data[7:9], 'big')
    else:
        return None
    end = start + length
    tail = data[end:]
    if len(tail) != 1 + 2 + 8 + signer_len + 66 or tail[0] != 0x40 or tail[1] != 1:
        return None
    sig = 11 + signer_len
    if tail[sig] not in (0x80, 0x81) or tail[sig + 1] not in (0x80, 0x82, 0x83):   # r: x-only or compressed
        return None
    if signer_len == 9:
        if tail[11] != 0x80:
            return None
        digest = bytes(tail[12:20])
    elif tail[11:14] != b'\x81\x01\x01':
        return None
    else:
        digest = b''
    return (bytes(data[start:end]), tail[2], int.from_bytes(tail[3:11], 'big'), digest, end)


def _parts(data: bytes) -> bytes | tuple[dict, bytes, dict]:
    """An Ieee1609Dot2Data decoded by pycrate: the payload when unsecured, else (the
    signedData content, its payload, its headerInfo). Raises SecurityError when it is
    neither or cannot be parsed."""
    try:
        _DATA.from_oer(data)
        v = _DATA.get_val()
    except Exception as exc:  # pycrate raises its own error types
        raise SecurityError('malformed IEEE 1609.2 wrapper', str(exc)) from exc
    kind, content = v['content']
    if kind == 'unsecuredData':
        return content
    if kind != 'signedData':
        raise SecurityError('IEEE 1609.2 content is neither signed nor unsecured', kind)
    inner_kind, inner = content['tbsData']['payload'].get('data', {}).get('content', ('none', b''))
    if inner_kind != 'unsecuredData':
        raise SecurityError('IEEE 1609.2 signed payload carries no GN packet', inner_kind)
    return content, inner, content['tbsData']['headerInfo']


def unverified(data: bytes) -> Secured:
    """The payload and header of a secured packet without any check (security off, and the
    permissive mode's fallback). Raises SecurityError only when it cannot be parsed."""
    parts = _parts(data)
    if isinstance(parts, bytes):
        return Secured(parts, -1, math.nan, None, b'')
    content, inner, header = parts
    gen = header.get('generationTime')
    signer_kind, signer_value = content['signer']
    digest = signer_value if signer_kind == 'digest' else b''
    return Secured(inner, header.get('psid', -1), unix_s_from_time64(gen) if gen is not None else math.nan,
                   None, digest, tuple(header.get('inlineP2pcdRequest', ())))


