"""The RCAS test PKI: root CA -> authorization authority -> authorization tickets, as files.

``python -m rcas_v2x_bridge.pki DIR --stations 1001 1002`` (``./rcas pki``) writes::

    DIR/trust/root.cert          self-signed root CA (COER)        the trust store: a
    DIR/trust/aa.cert            authorization authority (COER)    deployment puts its EU
                                                                   CCMS root and AA here
    DIR/ca/root.pem, aa.pem      the CAs' private keys (PKCS#8), to issue more tickets
    DIR/tickets/<id>.cert, .pem  one authorization ticket and key per station id
    DIR/test/<kind>_<id>.cert, .pem  the test set: expired, wrong_region, no_denm (no
                                 PSID 37), no_public_transport (CAM SSP without the
                                 publicTransport bit), brainpool (a brainpoolP256r1 AT), and
                                 rogue_root / rogue_aa / rogue_<id> (a chain nobody trusts)

Keys are derived from a seed and the certificate's name, so the same command writes the
same files: the bags and the tests agree with any fresh checkout. That also means anyone
can sign with them: the test PKI is for tests and replays, never for service. A bridge
with ``pki_dir: ''`` uses this PKI in memory and says so in its log.

Validity: root and AA 2020-01-01 + 20 years, tickets 2020-01-01 + 20 years (real ATs live
a week); the region of every ticket is the box 49-51 N, 17.5-23 E (the Ostrava network and
the project's synthetic test network); wrong_region's is a 20 km circle around Prague.
"""

from __future__ import annotations

import argparse
import functools
import hashlib
from dataclasses import dataclass
from pathlib import Path

from cryptography.hazmat.primitives import serialization
from cryptography.hazmat.primitives.asymmetric import ec

from rcas_v2x_bridge.security import (
    PSID_CA,
    PSID_DEN,
    Boxes,
    TRAM_CAM_SSP,
    TRAM_DENM_SSP,
    Circle,
    Identity,
    SecurityError,
    TrustStore,
    issue_certificate,
    parse_certificate,
)

TEST_SEED = b'rcas test pki v1'
START_UNIX_S = 1_577_836_800.0          # 2020-01-01T00:00:00Z
LONG_HOURS = 20 * 8766                  # 20 years
# Ostrava (18.25 E) and the synthetic test network (22.4 E) lie inside it, Prague does not
TEST_REGION = Boxes(((51.0, 17.5, 49.0, 23.0),))
PRAGUE = Circle(50.08, 14.43, 20_000.0)
TEST_KINDS = ('expired', 'wrong_region', 'no_denm', 'no_public_transport', 'brainpool', 'rogue')


def derived_key(name: str, seed: bytes = TEST_SEED, curve: ec.EllipticCurve | None = None
                ) -> ec.EllipticCurvePrivateKey:
    """A private key that depends only on the seed and the name (test PKI only)."""
    curve = curve or ec.SECP256R1()
    order = (0xFFFFFFFF00000000FFFFFFFFFFFFFFFFBCE6FAADA7179E84F3B9CAC2FC632551
             if isinstance(curve, ec.SECP256R1)
             else 0xA9FB57DBA1EEA9BC3E660A909D838D718C397AA3B561A6F7901E0E82974856A7)
    value = int.from_bytes(hashlib.sha256(seed + b'/' + name.encode()).digest(), 'big') % (order - 1) + 1
    return ec.derive_private_key(value, curve)


@dataclass(frozen=True, eq=False)
class Pki:
    """A trust store and a way to get the authorization ticket of a station."""

    store: TrustStore
    root: Identity
    authority: Identity
    seed: bytes = TEST_SEED

    @functools.lru_cache(maxsize=256)  # noqa: B019 (the PKI lives as long as the process)
    def ticket(self, station_id: int | str, kind: str = '') -> Identity:
        """The test PKI's AT of a station (kind: '' or one of TEST_KINDS)."""
        name = f'{kind}_{station_id}' if kind else f'at_{station_id}'
        curve = ec.BrainpoolP256R1() if kind == 'brainpool' else ec.SECP256R1()
        key = derived_key(name, self.seed, curve)
        permissions = {PSID_CA: TRAM_CAM_SSP, PSID_DEN: TRAM_DENM_SSP}
        start, hours, region, issuer = START_UNIX_S, LONG_HOURS, TEST_REGION, self.authority
        if kind == 'expired':
            hours = 1
        elif kind == 'wrong_region':
            region = PRAGUE
        elif kind == 'no_denm':
            permissions = {PSID_CA: TRAM_CAM_SSP}
        elif kind == 'no_public_transport':
            permissions = {PSID_CA: bytes((1, 0, 0)), PSID_DEN: TRAM_DENM_SSP}
        elif kind == 'rogue':
            issuer = rogue(self.seed)[1]
        elif kind not in ('', 'brainpool'):
            raise ValueError(f'unknown test ticket kind {kind!r} (one of {TEST_KINDS})')
        cert = issue_certificate(key.public_key(), name, start, hours, issuer, issuer.key,
                                 region=region, app_permissions=permissions)
        return Identity(cert, key)


def _cas(seed: bytes, prefix: str = '') -> tuple[Identity, Identity]:
    root_key = derived_key(prefix + 'root', seed)
    root = issue_certificate(root_key.public_key(), f'rcas {prefix}test root', START_UNIX_S, LONG_HOURS,
                             None, root_key, issue_psids=None, min_chain_length=2)
    root_id = Identity(root, root_key)
    aa_key = derived_key(prefix + 'aa', seed)
    aa = issue_certificate(aa_key.public_key(), f'rcas {prefix}test aa', START_UNIX_S, LONG_HOURS,
                           root_id, root_key, issue_psids=frozenset({PSID_CA, PSID_DEN}))
    return root_id, Identity(aa, aa_key)


def rogue(seed: bytes = TEST_SEED) -> tuple[Identity, Identity]:
    """A well-formed root and AA that no trust store holds (an attacker's own PKI)."""
    return _cas(seed, 'rogue ')


@functools.lru_cache(maxsize=4)
def test_pki(seed: bytes = TEST_SEED) -> Pki:
    """The test PKI in memory (the same one ``write`` puts in files; made once per seed)."""
    root, aa = _cas(seed)
    store = TrustStore()
    store.add(root.certificate)
    store.add(aa.certificate)
    return Pki(store, root, aa, seed)


def _pem(key: ec.EllipticCurvePrivateKey) -> bytes:
    return key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                             serialization.NoEncryption())


def _write(path: Path, identity: Identity, certificate: bool = True) -> None:
    if certificate:
        path.with_suffix('.cert').write_bytes(identity.certificate.raw)
    pem = path.with_suffix('.pem')
    pem.write_bytes(_pem(identity.key))
    pem.chmod(0o600)


def write(directory: str | Path, stations: list[int], seed: bytes = TEST_SEED) -> Path:
    """Write the test PKI for these stations (idempotent: same seed, same bytes)."""
    d = Path(directory)
    for sub in ('trust', 'ca', 'tickets', 'test'):
        (d / sub).mkdir(parents=True, exist_ok=True)
    pki = test_pki(seed)
    (d / 'trust/root.cert').write_bytes(pki.root.certificate.raw)
    (d / 'trust/aa.cert').write_bytes(pki.authority.certificate.raw)
    _write(d / 'ca/root', pki.root, certificate=False)      # (their certificates are in trust/)
    _write(d / 'ca/aa', pki.authority, certificate=False)
    for sid in stations:
        _write(d / f'tickets/{sid}', pki.ticket(sid))
        for kind in TEST_KINDS:
            _write(d / f'test/{kind}_{sid}', pki.ticket(sid, kind))
    root, aa = rogue(seed)
    (d / 'test/rogue_root.cert').write_bytes(root.certificate.raw)
    (d / 'test/rogue_aa.cert').write_bytes(aa.certificate.raw)
    return d


def load_store(directory: str | Path) -> TrustStore:
    """The trust store of ``DIR/trust/*.cert``: self-signed roots first, then the authorities
    (each checked against its root). Raises SecurityError naming a file that does not fit."""
    files = sorted(Path(directory, 'trust').glob('*.cert'))
    if not files:
        raise SecurityError('no trust store', f'no *.cert in {Path(directory, "trust")}')
    certs = []
    for f in files:
        try:
            certs.append((f, parse_certificate(f.read_bytes())))
        except SecurityError as exc:
            raise SecurityError(exc.reason, f'{f}: {exc.detail}') from exc
    store = TrustStore()
    for f, c in sorted(certs, key=lambda fc: fc[1].issuer is not None):
        try:
            store.add(c)
        except SecurityError as exc:
            raise SecurityError(exc.reason, f'{f}') from exc
    return store


def load_identity(cert_path: str | Path) -> Identity:
    """An AT (``X.cert``) and its key (``X.pem`` beside it)."""
    cert_path = Path(cert_path)
    cert = parse_certificate(cert_path.read_bytes())
    key = serialization.load_pem_private_key(cert_path.with_suffix('.pem').read_bytes(), password=None)
    if not isinstance(key, ec.EllipticCurvePrivateKey):
        raise SecurityError('ticket key is not an EC key', str(cert_path.with_suffix('.pem')))
    if key.public_key().public_numbers() != cert.public_key.public_numbers():
        raise SecurityError('ticket key does not match its certificate', str(cert_path))
    return Identity(cert, key)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='rcas pki', description=__doc__.split('\n\n')[0])
    parser.add_argument('directory', help='where to write the PKI (e.g. out/pki)')
    parser.add_argument('--stations', type=int, nargs='+', default=[1001, 1002],
                        help='station ids to issue authorization tickets for')
    a = parser.parse_args(argv)
    d = write(a.directory, a.stations)
    store = load_store(d)
    print(f'test PKI in {d}: {len(store.roots)} root, {len(store.authorities)} authority, '
          f'{len(a.stations)} tickets (+ {len(TEST_KINDS)} test certificates each); '
          'for tests and replays only: replace trust/ and tickets/ with real certificates')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
