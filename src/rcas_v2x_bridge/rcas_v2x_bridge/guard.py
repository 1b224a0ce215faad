"""What the bridge lets in from the radio: security, freshness, duplicates, plausibility.

A received GN packet goes through, in this order (each rejection has a reason that is
counted; misbehaviour reasons are prefixed ``misbehaviour:``):

1. **Security** (``mode``): ``strict`` drops unsigned and invalid packets; a packet signed
   with a digest whose certificate we have not seen is held (at most ``pending_max``,
   ``pending_hold_s``) until a message carrying that certificate arrives, then verified
   or dropped. ``permissive`` delivers what fails, marked unverified. ``off`` takes every
   wrapper unchecked (replays of unsigned recordings).
2. **Permissions and region** of the signer's authorization ticket: the SSP bit for
   vehicleRole publicTransport (CAM) and collisionRisk (DENM), and the message's
   position inside the ticket's circular region.
3. **Freshness**: the generation time (the 1609.2 header's, else the GN timestamp,
   TimestampIts mod 2^32, taken nearest our clock) no older than ``max_age_s`` and no
   further ahead than ``max_future_s``; the CAM's generationDeltaTime is then resolved
   against that time, not against our clock, so a frame replayed n x 65.536 s later
   cannot pass for fresh.
4. **Duplicates** (EN 302 636-4-1 Annex A): per GN source address, a packet whose
   (timestamp, sequence number) was seen, or (single-hop, no sequence number) whose
   timestamp is not newer than the last one, is dropped.
5. **Rate**: a station's CAMs closer than ``min_cam_interval_s`` (CAMs come at most
   at 10 Hz) are dropped.
6. **Plausibility** (ETSI TR 103 460 style): speed or acceleration beyond a tram's, a
   position further from the station's last CAM than it could have travelled, my own
   station id from another GN address, one station id from two GN addresses. The CAM is
   dropped and the station is *flagged* for ``flag_hold_s``: its later, plausible CAMs are
   delivered with the reason, so the decision keeps judging the real tram and the driver
   display says that the station misbehaved.
"""

from __future__ import annotations

import math
import struct
import threading
from collections import Counter, OrderedDict, deque
from dataclasses import dataclass, field
from typing import NamedTuple

from rcas_common.track_map import MAX_TRAM_SPEED_MPS, Corridor
from rcas_v2x_bridge.cam_codec import CodecError
from rcas_v2x_bridge.geonet import GN_VERSION
from rcas_v2x_bridge.its import east_north_m, timestamp_its_ms, unix_s_from_timestamp_its
from rcas_v2x_bridge.security import (
    CAM_SSP_PUBLIC_TRANSPORT,
    Boxes,
    DENM_SSP_BY_CAUSE,
    Circle,
    SecurityError,
    Secured,
    Signer,
    Verifier,
    ssp_allows,
    unverified,
)
from rcas_v2x_bridge.station import OwnPacket, Received, receive

MODES = ('strict', 'permissive', 'off')
MISBEHAVIOUR = 'misbehaviour: '


@dataclass(frozen=True)
class GuardConfig:
    mode: str = 'strict'
    max_age_s: float = 2.0            # generation time at most this old on arrival
    max_future_s: float = 1.0
    min_cam_interval_s: float = 0.05  # T_GenCamMin is 100 ms: half of it is surely too fast
    max_speed_mps: float = 30.0       # no tram runs faster (line speeds <= 22 m/s)
    max_accel_mps2: float = 5.0       # emergency braking with track brakes is ~3 m/s^2
    max_traction_mps2: float = 1.5    # what a tram can gain per second from its last CAM
    jump_tolerance_m: float = 15.0    # GNSS error of two fixes, on top of the physics
    pending_max: int = 64
    pending_hold_s: float = 1.1       # a certificate comes at least once a second
    flag_hold_s: float = 10.0
    identity_hold_s: float = 30.0     # a station id keeps its GN address this long

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f'security mode {self.mode!r} is not one of {MODES}')


@dataclass(frozen=True)
class Delivery:
    """A packet the guard lets through."""

    received: Received
    generation_time_s: float          # the reference time its CAM fields are resolved against
    verified: bool                    # signature and chain checked (False: permissive/off)
    flags: tuple[str, ...] = ()       # why this station is flagged (misbehaviour), if it is


@dataclass(frozen=True)
class Rejection:
    what: str                         # 'packet', 'CAM', 'DENM'
    reason: str
    detail: str = ''
    station_id: int = 0

    @property
    def misbehaviour(self) -> bool:
        return self.reason.startswith(MISBEHAVIOUR)


@dataclass
class _Station:
    mid: int
    t: float
    latitude_deg: float
    longitude_deg: float
    speed_mps: float
    confidence_m: float
    seen_s: float


def distance_m(lat1: float, lon1: float, lat2: float, lon2: float) -> float:
    return math.hypot(*east_north_m(lat1, lon1, lat2, lon2))


def gn_time_s(timestamp_ms: int, now_unix_s: float) -> float:
    """The time of a GN timestamp (TimestampIts mod 2^32) nearest ``now``."""
    now_ms = timestamp_its_ms(now_unix_s)
    offset = (timestamp_ms - now_ms) % (1 << 32)
    if offset >= 1 << 31:
        offset -= 1 << 32
    return unix_s_from_timestamp_its(now_ms + offset)


class RadioGuard:
    """The receive policy of one station (values in, values out; no rclpy)."""

    def __init__(self, config: GuardConfig, own_station_id: int, verifier: Verifier | None = None,
                 signer: Signer | None = None, counts: Counter[str] | None = None) -> None:
        if config.mode != 'off' and verifier is None:
            raise ValueError(f'security mode {config.mode!r} needs a verifier (a trust store)')
        self.config = config
        self.own_station_id = own_station_id
        self.verifier = verifier
        self.signer = signer
        self.counts: Counter[str] = Counter() if counts is None else counts
        self.pending: OrderedDict[bytes, list[tuple[float, bytes]]] = OrderedDict()
        self.pending_count = 0
        self.seen: dict[int, deque] = {}             # GN source -> recent (timestamp, sequence)
        self.last_shb_ts: dict[int, int] = {}
        self.stations: dict[int, _Station] = {}
        self.flagged: dict[int, tuple[float, str]] = {}

    # -- security ------------------------------------------------------------------

    def _unwrap(self, now_s: float):
        def strict(data: bytes) -> Secured:
            return self.verifier.verify(data, now_s)

        def permissive(data: bytes) -> Secured:
            try:
                return self.verifier.verify(data, now_s)
            except SecurityError as exc:
                self.counts[f'unverified accepted: {exc.reason}'] += 1
                return unverified(data)
        return {'strict': strict, 'permissive': permissive, 'off': unverified}[self.config.mode]

    def _hold(self, digest: bytes, data: bytes, now_s: float) -> None:
        self._expire_pending(now_s)
        if self.pending_count >= self.config.pending_max:
            old_digest, queue = next(iter(self.pending.items()))
            queue.pop(0)
            self.pending_count -= 1
            if not queue:
                del self.pending[old_digest]
            self.counts['held packets dropped: too many waiting for a certificate'] += 1
        self.pending.setdefault(digest, []).append((now_s, data))
        self.pending_count += 1
        self.counts['held: signer certificate not yet known'] += 1
        if self.signer is not None:
            self.signer.want(digest)

    def _expire_pending(self, now_s: float) -> None:
        for digest in list(self.pending):
            queue = self.pending[digest]
            keep = [(t, d) for t, d in queue if now_s - t <= self.config.pending_hold_s]
            dropped = len(queue) - len(keep)
            if dropped:
                self.counts['packet rejected: signer certificate never arrived'] += dropped
                self.pending_count -= dropped
            if keep:
                self.pending[digest] = keep
            else:
                del self.pending[digest]

    # -- the pipeline --------------------------------------------------------------

    def receive(self, data: bytes, now_s: float) -> tuple[list[Delivery], list[Rejection]]:
        """Judge one packet (and any held packets its certificate releases)."""
        out: list[Delivery] = []
        rejected: list[Rejection] = []
        self._one(data, now_s, out, rejected, hold=True)
        if self.pending:
            self._release(now_s, out, rejected)
        for r in rejected:
            self.counts[f'{r.what} rejected: {r.reason}'] += 1
        return out, rejected

    def _release(self, now_s: float, out: list[Delivery], rejected: list[Rejection]) -> None:
        self._expire_pending(now_s)
        for digest in [d for d in self.pending if d in self.verifier.tickets]:
            self._release_digest(digest, now_s, out, rejected)

    def _release_digest(self, digest: bytes, now_s: float, out: list[Delivery],
                        rejected: list[Rejection]) -> None:
        queue = self.pending.pop(digest)
        self.pending_count -= len(queue)
        for _t, data in queue:
            self.counts['held packets released: certificate arrived'] += 1
            self._one(data, now_s, out, rejected, hold=False)

    def _one(self, data: bytes, now_s: float, out: list[Delivery], rejected: list[Rejection],
             hold: bool) -> None:
        c = self.config
        try:
            got = receive(data, self.own_station_id, self._unwrap(now_s))
        except OwnPacket:
            self.counts['own packets heard'] += 1
            return
        except SecurityError as exc:
            if exc.reason == 'signer certificate unknown' and hold and c.mode == 'strict':
                self._hold(bytes.fromhex(exc.detail), data, now_s)
                return
            rejected.append(Rejection('packet', exc.reason, exc.detail))
            return
        except CodecError as exc:
            rejected.append(Rejection('packet', exc.reason, exc.detail))
            return
        sec = got.packet.security
        verified = sec is not None and sec.signer is not None
        if verified and sec.signer_digest in self.pending:
            # the certificate the held packets waited for: they are older, so they go first
            self._release_digest(sec.signer_digest, now_s, out, rejected)
        if c.mode == 'strict' and not verified:
            rejected.append(Rejection('packet', 'unsigned'))
            return
        if sec is not None and sec.requested and self.signer is not None:
            self.signer.on_request(sec.requested)
        what = 'CAM' if got.cam is not None else 'DENM'
        station = got.cam.station_id if got.cam is not None else got.denm.station_id
        if verified:
            problem = self._permitted(got, sec)
            if problem:
                rejected.append(Rejection(what, problem, f'station {station}', station))
                return
        # freshness: the signed generation time, else the GN timestamp
        src = got.packet.source
        ref = sec.generation_time_s if verified and math.isfinite(sec.generation_time_s) else \
            gn_time_s(src.timestamp_ms, now_s)
        if now_s - ref > c.max_age_s:
            rejected.append(Rejection(what, 'too old: a delayed or replayed packet',
                                      f'station {station}, {now_s - ref:.1f} s old', station))
            return
        if ref - now_s > c.max_future_s:
            rejected.append(Rejection(what, 'generation time in the future',
                                      f'station {station}, {ref - now_s:.1f} s ahead', station))
            return
        if self._duplicate(got):
            rejected.append(Rejection(what, 'duplicate packet', f'station {station}', station))
            return
        if station == self.own_station_id:
            rejected.append(Rejection(what, MISBEHAVIOUR + 'my own station id from another GN address',
                                      f'GN address {src.mid:012x}', station))
            return
        if got.cam is not None:
            problem = self._plausible(got, ref, now_s)
            if problem:
                if problem.startswith(MISBEHAVIOUR):
                    self.flagged[station] = (now_s + c.flag_hold_s, problem[len(MISBEHAVIOUR):])
                rejected.append(Rejection('CAM', problem, f'station {station}', station))
                return
        flag = self.flagged.get(station)
        if flag is not None and flag[0] < now_s:
            del self.flagged[station]
            flag = None
        out.append(Delivery(got, ref, verified, (flag[1],) if flag else ()))

    def _permitted(self, got: Received, sec: Secured) -> str:
        cert = sec.signer
        ssp = cert.app_permissions.get(sec.psid, b'')
        if got.cam is not None:
            lat, lon = got.cam.latitude_deg, got.cam.longitude_deg
            if got.cam.vehicle_role == 'publicTransport' and not ssp_allows(ssp, CAM_SSP_PUBLIC_TRANSPORT):
                return 'certificate does not permit vehicleRole publicTransport'
        else:
            lat, lon = got.denm.event_latitude_deg, got.denm.event_longitude_deg
            bit = DENM_SSP_BY_CAUSE.get(got.denm.cause_code)
            if bit is not None and not ssp_allows(ssp, bit):
                return f'certificate does not permit DENM cause code {got.denm.cause_code}'
        if isinstance(cert.region, (Circle, Boxes)):
            if not (math.isfinite(lat) and math.isfinite(lon) and cert.region.contains(lat, lon)):
                return "position outside the certificate's region"
        elif cert.region is not None:
            self.counts[f'region not checked: {cert.region}'] += 1
        return ''

    def _duplicate(self, got: Received) -> bool:
        p = got.packet
        mid, ts = p.source.mid, p.source.timestamp_ms
        if p.header_type == 0x50:      # single-hop broadcast: no sequence number
            last = self.last_shb_ts.get(mid)
            newer = last is None or 0 < (ts - last) % (1 << 32) < (1 << 31)
            if newer:
                self.last_shb_ts[mid] = ts
            return not newer
        recent = self.seen.setdefault(mid, deque(maxlen=64))
        key = (ts, p.sequence_number)
        if key in recent:
            return True
        recent.append(key)
        return False

    def _plausible(self, got: Received, ref: float, now_s: float) -> str:
        c, cam = self.config, got.cam
        mid = got.packet.source.mid
        if abs(cam.speed_mps) > c.max_speed_mps:
            return MISBEHAVIOUR + "speed beyond a tram's"
        a = cam.longitudinal_acceleration_mps2
        if math.isfinite(a) and abs(a) > c.max_accel_mps2:
            return MISBEHAVIOUR + "acceleration beyond a tram's"
        conf = cam.position_confidence_m if math.isfinite(cam.position_confidence_m) else 10.0
        last = self.stations.get(cam.station_id)
        if last is not None and now_s - last.seen_s <= c.identity_hold_s:
            if mid != last.mid:
                return MISBEHAVIOUR + 'one station id from two GN addresses'
            dt = ref - last.t
            if 0 < dt < c.min_cam_interval_s:
                return 'CAM rate above 10 Hz'
            if dt <= 0:
                return 'generation time not newer than the last CAM of that station'
            v0 = min(max(abs(last.speed_mps), abs(cam.speed_mps)), c.max_speed_mps)
            reach = v0 * dt + 0.5 * c.max_traction_mps2 * dt * dt + c.jump_tolerance_m + last.confidence_m + conf
            moved = distance_m(last.latitude_deg, last.longitude_deg, cam.latitude_deg, cam.longitude_deg)
            if moved > reach:
                return MISBEHAVIOUR + 'position jump beyond what it could travel'
        self.stations[cam.station_id] = _Station(mid, ref, cam.latitude_deg, cam.longitude_deg,
                                                 cam.speed_mps, conf, now_s)
        return ''


# -- the inbox between the radio's reader thread and the executor --------------------

def _common_header_offset(data: bytes) -> int | None:
    """Where the GN common header starts, without decoding (None: not found)."""
    nh = data[0] & 0x0F
    if nh != 2:
        return 4
    # 03 81 00 (version, signedData, sha256), payload preamble, 03 80 (unsecuredData), length
    if data[4:7] != b'\x03\x81\x00' or data[8:10] != b'\x03\x80':
        return None
    n = data[10]
    return 11 if n < 0x80 else 11 + (n & 0x7F)


class Peek(NamedTuple):
    """What the GN headers say about a packet, read without decoding it."""

    mid: bytes                                 # 48-bit source MID (b'': not found)
    header_type: int                           # -1: not found
    position: tuple[float, float] | None       # source (latitude, longitude)


_NOWHERE = Peek(b'', -1, None)


def peek(data: bytes) -> Peek:
    """The source address, header type and source position of a GN packet in one look
    (the reader thread's work per packet). Unsecured: the long position vector after the
    common header. Secured (COER SignedData with an unsecuredData payload): the same, after
    the wrapper's fixed prefix and the payload's length. A packet of another GN version is
    not read (its headers may differ): the full path rejects it, counted as such."""
    try:
        if data[0] >> 4 != GN_VERSION:
            return _NOWHERE
        off = _common_header_offset(data)
        if off is None:
            return _NOWHERE
        ht = data[off + 1]
        lpv = off + 8 + (0 if ht == 0x50 else 4)
        lat, lon = struct.unpack_from('>ii', data, lpv + 12)
        return Peek(bytes(data[lpv + 2:lpv + 8]), ht, (lat * 1e-7, lon * 1e-7))
    except (IndexError, struct.error):
        return _NOWHERE


def reach_m(own_speed_mps: float, max_speed_mps: float, horizon_s: float, braking_mps2: float) -> float:
    """How far away a station can be and still come within warning distance of me in the
    next ``horizon_s``: both close in at most at my speed and a tram's top speed for that
    long (the reaction time, the caution margin and the gap to its next CAM), then both stop
    at ``braking_mps2``. Beyond it, its CAMs cannot change a decision before the next one."""
    v, top = abs(own_speed_mps), max_speed_mps
    return (v + top) * horizon_s + (v * v + top * top) / (2.0 * braking_mps2)


@dataclass
class Screen:
    """Which CAMs can matter, judged from the GN header alone, before any decoding or
    signature check (about 1 ms a CAM in a busy graph: ECDSA, the DDS hop, the decision).

    A CAM (single-hop broadcast) whose sender is farther than ``corridor.width_m`` from
    every track of the map, or farther than ``beyond_m`` from my position, is set aside
    unread and counted in ``ignored`` per reason. A sender farther than ``reach_m`` (set
    from my speed: :func:`reach_m`) is *thinned*: one CAM per ``thin_interval_s`` goes on,
    the others are set aside, so a far tram costs what a tram sending CAMs at 1 Hz costs
    (which ETSI allows, and which the decision must handle anyway); once within reach every
    CAM goes on. So is a sender surely farther than ``near_track.width_m`` from every track
    (a tram is on one): its CAMs can only show it misbehaving, and one a second shows that. The GN source position is the sender's own (the CAM's reference position
    comes from the same receiver); it is not verified, but a forged one can only make a
    packet be dropped or thinned, which a forger could have done by not sending; a station
    within reach is never thinned, whatever a forger claims from afar in its name. DENMs
    and packets whose headers cannot be read always take the full path.
    """

    beyond_m: float = math.inf
    corridor: Corridor | None = None
    thin_interval_s: float = 0.0          # 0: no thinning
    near_track: Corridor | None = None    # full rate inside; outside, surely off every track: thinned
    max_speed_mps: float = MAX_TRAM_SPEED_MPS   # the reach (:func:`reach_m`): a tram's top speed, ...
    reach_horizon_s: float = 4.0
    reach_braking_mps2: float = 1.0
    reach_m: float = math.inf             # full rate within; inf while my speed is unknown (set_speed)
    ignored: Counter = field(default_factory=Counter)
    last_admitted: dict = field(default_factory=dict)   # GN source -> time of its last CAM let on (thinned)

    def set_speed(self, speed_mps: float | None) -> None:
        """My speed from a valid estimate (None or NaN: unknown, nothing is thinned for reach)."""
        known = speed_mps is not None and math.isfinite(speed_mps)
        self.reach_m = (reach_m(speed_mps, self.max_speed_mps, self.reach_horizon_s, self.reach_braking_mps2)
                        if known else math.inf)

    def admits(self, seen: Peek, own_position: tuple[float, float] | None,
               now_s: float | None = None) -> float | None:
        """Whether the packet goes on: None if it is set aside (its reason counted), else the
        sender's distance from me in metres (NaN where either position is unknown).
        ``now_s``: the arrival time, for thinning."""
        if seen.header_type != 0x50 or seen.position is None:
            return math.nan
        if self.corridor is not None and seen.position not in self.corridor:
            self.ignored[f'farther than {self.corridor.width_m:.0f} m from every track'] += 1
            return None
        d = distance_m(*own_position, *seen.position) if own_position is not None else math.nan
        if d > self.beyond_m:
            self.ignored[f'farther than {self.beyond_m:.0f} m from me'] += 1
            return None
        if self.thin_interval_s <= 0.0 or now_s is None:
            return d
        if d > self.reach_m:
            why = f'beyond reach, thinned to one CAM per {self.thin_interval_s:g} s'
        elif self.near_track is not None and seen.position not in self.near_track:
            why = (f'farther than {self.near_track.width_m:.0f} m from every track, thinned to one CAM per '
                   f'{self.thin_interval_s:g} s')
        else:
            return d
        last = self.last_admitted.get(seen.mid)
        if last is not None and 0.0 <= now_s - last < self.thin_interval_s:
            self.ignored[why] += 1
            return None
        if len(self.last_admitted) >= 4096:
            self.last_admitted.clear()      # a flood of spoofed addresses: start again
        self.last_admitted[seen.mid] = now_s
        return d


def source_key(data: bytes) -> bytes:
    """The GN source address (48-bit MID) of a packet, without decoding it (b'': not found)."""
    return peek(data).mid


def _digest_signer(data: bytes) -> bool:
    """Whether a secured packet of the common shape is signed with a digest (the signer
    field, 80 + 8 bytes, right before the 66-byte signature)."""
    return len(data) > 80 and data[0] & 0x0F == 2 and data[-75] == 0x80


@dataclass
class FairInbox:
    """Packets from the reader thread, queued per GN source and taken round-robin.

    First the ``screen`` sets aside the CAMs that cannot matter (counted in its ``ignored``).
    Each source has a token bucket (``rate_hz``, ``burst``): a station sends CAMs at most at
    10 Hz and DENM repetitions beside them, so packets beyond twice that are dropped on
    arrival, before any decoding or signature check (counted in ``rate_dropped``). What is
    left waits in the source's own queue (per source and header type: CAMs and DENMs
    apart; ``per_source`` packets, the oldest dropped, counted in ``dropped``), so a station
    that floods cannot push out any other station's packets; ``max_sources`` bounds the
    memory of a flood of spoofed addresses. When the executor cannot keep up (a full
    channel), a source's turn takes its newest packet and drops the older ones it
    supersedes (``superseded``): a late CAM is worth less than the next one.
    """

    per_source: int = 4
    max_sources: int = 1024
    rate_hz: float = 20.0
    burst: float = 5.0
    queues: OrderedDict = field(default_factory=OrderedDict)
    buckets: dict = field(default_factory=dict)         # source -> (tokens, last wall time)
    dropped: int = 0
    rate_dropped: int = 0
    superseded: int = 0
    size: int = 0
    own_position: tuple[float, float] | None = None    # set by the bridge from its estimate
    age_priority_m_per_s: float = 50.0
    max_age_priority_s: float = 2.0
    unknown_distance_m: float = 5000.0
    screen: Screen = field(default_factory=Screen)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def put(self, data: bytes, wall_s: float) -> None:
        seen = peek(data)
        d = self.screen.admits(seen, self.own_position, wall_s)
        if d is None:
            return
        if math.isnan(d):
            d = self.unknown_distance_m
        source = seen.mid
        # CAMs (single-hop) and DENMs (geo-broadcast) queue apart: a CAM never supersedes a DENM
        key = source + bytes((seen.header_type & 0xFF,))
        with self.lock:
            tokens, last = self.buckets.get(source, (self.burst, wall_s))
            tokens = min(self.burst, tokens + (wall_s - last) * self.rate_hz)
            if tokens < 1.0:
                self.buckets[source] = (tokens, wall_s)
                self.rate_dropped += 1
                return
            self.buckets[source] = (tokens - 1.0, wall_s)
            if len(self.buckets) > 4 * self.max_sources:
                self.buckets.clear()          # a spoofed-address flood: forget, start again
            q = self.queues.get(key)
            if q is None:
                if len(self.queues) >= self.max_sources:
                    _, old = self.queues.popitem(last=False)
                    self.dropped += len(old)
                    self.size -= len(old)
                q = self.queues[key] = deque()
            if len(q) >= self.per_source:
                q.popleft()
                self.dropped += 1
                self.size -= 1
            # how far the source is, from my position when it came (a packet waits some ms)
            q.append((wall_s, data, d))
            self.size += 1

    def take(self, now_wall_s: float | None = None) -> tuple[float, bytes] | None:
        """The newest packet of the source whose turn it is (older ones of it are superseded).

        Without ``own_position`` sources take turns round-robin. With it, the nearest
        source goes first, less ``age_priority_m_per_s`` per second its packet has waited
        (for at most ``max_age_priority_s``): under a full channel the trams near me keep
        their CAM rate, a station a little farther that waited gets its turn, and far ones
        take what is left (they cannot matter before they come near).
        """
        with self.lock:
            if not self.queues:
                return None
            if self.own_position is None or now_wall_s is None:
                key = next(iter(self.queues))
            else:
                best = math.inf
                key = None
                for k, q in self.queues.items():
                    wall, _data, d = q[0]
                    score = d - self.age_priority_m_per_s * min(now_wall_s - wall, self.max_age_priority_s)
                    if score < best:
                        best, key = score, k
            q = self.queues.pop(key)
            wall, data, d = q.pop()
            if q and _digest_signer(data):
                # an older packet that carries its signer's certificate is not superseded by a
                # digest-signed one, which could not be verified without it: it goes first
                for k in range(len(q) - 1, -1, -1):
                    if not _digest_signer(q[k][1]) and q[k][1][0] & 0x0F == 2:
                        older = q[k]
                        self.superseded += len(q) - 1
                        self.size -= len(q) - 1
                        self.queues[key] = deque([(wall, data, d)])
                        return older[0], older[1]
            self.superseded += len(q)
            self.size -= 1 + len(q)
            return wall, data
