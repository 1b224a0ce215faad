"""V2X bridge node: own CAM out, other trams' CAMs and DENMs in, DENM on request.

Everything crosses the radio as ETSI ITS-G5 bytes (GeoNetworking + BTP-B + UPER
CAM/DENM, :mod:`rcas_v2x_bridge.station`) on a pluggable medium:

* ``radio: udp`` (default) -- UDP multicast 239.118.122.97:8947 on loopback;
* ``radio: ethernet`` -- raw EtherType 0x8947 frames on ``radio_interface``;
* ``radio: dds`` -- rcas_msgs/RadioFrame on /its_g5/frames (replays, several
  trams in one process).

The bridge applies the EN 302 637-2 CAM generation rules and the EN 302 637-3
DENM lifecycle. Own CAMs and DENMs are signed (IEEE 1609.2 / TS 103 097) with the
station's authorization ticket from ``pki_dir`` (:mod:`rcas_v2x_bridge.pki`); none
goes out while the own estimate is invalid or older than ``own_state_timeout_s``.
CAMs from senders far from every track of the map or from me are set aside unread
(:class:`~rcas_v2x_bridge.guard.Screen`); what comes in passes :class:`~rcas_v2x_bridge.guard.RadioGuard` (security mode,
freshness, duplicates, rate, plausibility). Every packet that is not a CAM/DENM it
can read or trust is rejected with a reason, logged (throttled) and counted in
/diagnostics; nothing is published from it.

On a live medium the reader thread queues packets per GN source
(:class:`~rcas_v2x_bridge.guard.FairInbox`) and the executor takes them in turn for at
most ``receive_budget_ms`` per 20 ms, so a flood from one station or a full channel
cannot starve the estimator and the decision on the same executor, nor the other
stations; what is dropped, and how late CAMs are delivered, is in /diagnostics.

Subscribes:  state                rcas_msgs/TramState (own estimate)
             denm/request         rcas_msgs/DenmRequest (from rcas_collision)
Publishes:   v2x/cam_received     rcas_msgs/Cam (other trams only)
             v2x/denm_received    rcas_msgs/Denm (other stations only)
             /diagnostics
"""

from __future__ import annotations

import math
import time
from collections import Counter, deque
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock, ClockType

from rcas_common import ros
from rcas_common.track_map import MAX_TRAM_SPEED_MPS, OFF_TRACK_M, default_map_path, load_map
from rcas_msgs.msg import BridgeHealth, Cam, Denm, DenmRequest, RadioFrame, TramState
from rcas_v2x_bridge import convert
from rcas_v2x_bridge import pki
from rcas_v2x_bridge.cam_codec import CamFields
from rcas_v2x_bridge.geonet import gn_mid
from rcas_v2x_bridge.guard import (
    MODES,
    Delivery,
    FairInbox,
    GuardConfig,
    RadioGuard,
    Rejection,
    Screen,
    peek,
    source_key,
)
from rcas_v2x_bridge.link import PcapWriter
from rcas_v2x_bridge.its import (
    EARTH_RADIUS_M,
    CamGenState,
    DenmEvent,
    DenmService,
    Kinematics,
    cam_due,
    generation_delta_time,
    low_frequency_due,
)
from rcas_v2x_bridge.radio import DEFAULT_GROUP, DEFAULT_PORT, Medium, open_medium
from rcas_v2x_bridge.security import Identity, SecurityError, Signer, Verifier
from rcas_v2x_bridge.station import cam_packet, denm_packet, inside_area, source_vector

MEDIA = ('udp', 'ethernet', 'dds')
LATE_S = 0.5          # a CAM delivered later than this after its generation is counted late


def kinematics(state: TramState) -> Kinematics:
    """The CAM rules' view of the estimate: a local metric position, heading, speed."""
    lat = math.radians(state.latitude_deg)
    return Kinematics(EARTH_RADIUS_M * math.radians(state.longitude_deg) * math.cos(lat),
                      EARTH_RADIUS_M * lat, state.heading_deg, state.speed_mps)


def cam_problem(cam: Cam) -> str | None:
    """Why a decoded CAM cannot be used, or None."""
    if not (math.isfinite(cam.latitude_deg) and math.isfinite(cam.longitude_deg)):
        return 'position unavailable'
    if not math.isfinite(cam.speed_mps):
        return 'speed unavailable'
    if not math.isfinite(cam.vehicle_length_m):
        return 'vehicle length unavailable'
    return None


class V2xBridgeNode(ros.GuardedNode):
    def __init__(self, **kwargs) -> None:
        super().__init__('v2x_bridge', **kwargs)
        p = ros.declare_parameters(self, {
            'station_id': (1, ros.int_param('ETSI station id of this tram', 1, 4294967295)),
            'vehicle_length_m': (15.1, ros.float_param('Tram length for the CAM', 2.0, 102.3)),
            'vehicle_width_m': (2.48, ros.float_param('Tram width for the CAM', 1.0, 6.2)),
            'denm_transmission_interval_s': (0.5, ros.float_param('DENM repetition interval', 0.1, 10.0)),
            'denm_relevance_radius_m': (500, ros.int_param('Radius of the DENM geo-broadcast area', 10, 65535)),
            'max_future_s': (1.0, ros.float_param('Reject messages stamped further ahead', 0.0, 60.0)),
            'radio': ('udp', ros.plain_param('Radio medium: udp (multicast on loopback), ethernet, dds')),
            'radio_interface': ('', ros.plain_param(
                'udp: local IPv4 address to join on (default 127.0.0.1); ethernet: interface name')),
            'multicast_group': (DEFAULT_GROUP, ros.plain_param('udp: multicast group of the GN packets')),
            'radio_port': (DEFAULT_PORT, ros.int_param('udp: port of the GN packets', 1, 65535)),
            'pcap_path': ('', ros.plain_param('Write every frame sent and received to this pcap ("" none)')),
            # dynamic typing: YAML and `-p security:=off` read a bare off as the bool false
            'security': ('strict', ParameterDescriptor(dynamic_typing=True, description=(
                'Received packets: strict (unsigned or invalid dropped), permissive (delivered marked '
                'unverified, never warn alone), off (unchecked: replays of unsigned recordings)'))),
            'pki_dir': ('', ros.plain_param(
                'Trust store (trust/*.cert) and own ticket (tickets/<station_id>.cert/.pem); '
                '"" the built-in test PKI, for tests and replays only')),
            'max_age_s': (2.0, ros.float_param('Reject packets generated longer ago (replays, delays)', 0.1, 60.0)),
            'own_state_timeout_s': (0.15, ros.float_param(
                'No CAM/DENM from an own estimate older than this (one period + jitter)', 0.05, 5.0)),
            'receive_budget_ms': (12.0, ros.float_param('Receive work per 20 ms on a live medium', 1.0, 20.0)),
            'inbox_per_source': (4, ros.int_param('Packets queued per GN source (oldest dropped)', 1, 100)),
            'inbox_rate_hz': (20.0, ros.float_param(
                'Packets per second taken from one GN source (CAMs come at <= 10 Hz); more are dropped '
                'before decoding', 1.0, 1000.0)),
            'map_file': ('', ros.plain_param('Track map GeoJSON (empty: the bundled depot track)')),
            'ignore_off_track_m': (100.0, ros.float_param(
                'CAMs sent from farther than this from every track of the map are set aside unread '
                '(before decoding and signature check; 0: none). Above the collision node\'s 50 m, '
                'where a tram off the track is flagged as misbehaving', 0.0, 10000.0)),
            'ignore_beyond_m': (1500.0, ros.float_param(
                'CAMs sent from farther than this from my own position are set aside unread '
                '(0: none)', 0.0, 100000.0)),
            'thin_interval_s': (1.0, ros.float_param(
                'CAMs of a station beyond reach or off every track: one per this interval goes on, the '
                'others are set aside unread (0: every CAM)', 0.0, 10.0)),
            'thin_off_track_m': (OFF_TRACK_M, ros.float_param(
                "Off every track: farther than this (the collision node's misbehaviour distance; 0: not "
                'thinned for it)', 0.0, 10000.0)),
            'reach_horizon_s': (4.0, ros.float_param(
                'Reach: how long both trams may close in at full speed (reaction time, caution margin, '
                'the gap to the next CAM) ...', 0.5, 60.0)),
            'reach_braking_mps2': (1.0, ros.float_param('... before both stop at this deceleration', 0.1, 5.0)),
            'max_tram_speed_mps': (MAX_TRAM_SPEED_MPS, ros.float_param("Reach: the other tram's top speed",
                                                                       1.0, 50.0)),
        })
        if p['radio'] not in MEDIA:
            raise ros.ConfigError(f"parameter radio={p['radio']!r} is not one of {MEDIA}")
        if p['security'] is False:
            p['security'] = 'off'
        if p['security'] not in MODES:
            raise ros.ConfigError(f"parameter security={p['security']!r} is not one of {MODES}")
        self.station_id = p['station_id']
        self.length_m = p['vehicle_length_m']
        self.width_m = p['vehicle_width_m']
        self.max_future_s = p['max_future_s']
        self.radius_m = p['denm_relevance_radius_m']
        self.denm = DenmService(self.station_id, p['denm_transmission_interval_s'])
        self.cam_state = CamGenState()
        self.last_lf_t = -math.inf
        self.latest: TramState | None = None
        self.last_cam_t: dict[int, float] = {}
        self.gn_sequence = 0
        self.counts: Counter[str] = Counter()
        self.own_state_timeout_s = p['own_state_timeout_s']
        self.own_mid = gn_mid(self.station_id).to_bytes(6, 'big')
        self.withheld = ''            # why own CAMs are not going out ('' : they are)
        self.withheld_reason = ''     # its stable part (counted; a change is logged once)
        identity, verifier, pki_name = self.security_setup(p['pki_dir'], p['security'])
        self.signer = Signer(identity)
        self.guard = RadioGuard(GuardConfig(mode=p['security'], max_age_s=p['max_age_s'],
                                            max_future_s=p['max_future_s']),
                                self.station_id, verifier, self.signer, self.counts)
        self.security_name = f"security {p['security']}, {pki_name}"
        self.budget_s = p['receive_budget_ms'] * 1e-3
        corridor = near_track = None
        if p['ignore_off_track_m'] > 0 or p['thin_off_track_m'] > 0:
            track_map = load_map(p['map_file'] or default_map_path())
            corridor = track_map.corridor(p['ignore_off_track_m']) if p['ignore_off_track_m'] > 0 else None
            # 10 m cells: a sender inside is at most ~85 m off a track, outside surely beyond 50 m
            near_track = track_map.corridor(p['thin_off_track_m'], 10.0) if p['thin_off_track_m'] > 0 else None
        self.screen = Screen(p['ignore_beyond_m'] or math.inf, corridor, p['thin_interval_s'], near_track,
                             p['max_tram_speed_mps'], p['reach_horizon_s'], p['reach_braking_mps2'])
        self.own_position: tuple[float, float] | None = None
        self.delays: deque[tuple[float, float]] = deque(maxlen=4096)   # (wall time, delay s)
        self.inbox_dropped_before = 0

        self.cam_in = self.create_publisher(Cam, 'v2x/cam_received', ros.CAM_QOS)
        self.denm_in = self.create_publisher(Denm, 'v2x/denm_received', ros.STATE_QOS)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        # its liveliness is asserted by the 10 Hz CAM check (on_cam_check): this executor runs
        self.health_pub = self.create_publisher(BridgeHealth, 'v2x/health', ros.HEALTH_QOS)
        # every frame taken off a live medium (after flood control), for the incident recorder
        self.heard_pub = self.create_publisher(RadioFrame, 'v2x/frames_heard', ros.RADIO_QOS)
        self.dds_frames_received = 0
        self.send_errors_before = 0
        self.create_subscription(TramState, 'state', self.on_state, ros.STATE_QOS)
        self.create_subscription(DenmRequest, 'denm/request', self.on_denm_request, ros.STATE_QOS)

        self.medium: Medium | None = None
        self.frames_out = None
        self.dds_pcap: PcapWriter | None = None
        if p['radio'] == 'dds':
            self.frames_out = self.create_publisher(RadioFrame, ros.RADIO_FRAME_TOPIC, ros.RADIO_QOS)
            self.create_subscription(RadioFrame, ros.RADIO_FRAME_TOPIC, self.on_dds_frame, ros.RADIO_QOS)
            # Stamped with the node's clock: in a replay, the recording's time.
            self.dds_pcap = PcapWriter(p['pcap_path']) if p['pcap_path'] else None
        else:
            # The medium's reader thread queues packets; the executor drains them every
            # 20 ms of wall time, so decoding and publishing stay on the executor's thread
            # and one executor wake-up serves a burst (a wake-up per packet cost more than
            # the decoding at 1000 CAMs/s: bench/bridge_throughput.py). 20 ms of latency at
            # most, against 100 ms between CAMs and between decisions.
            self.inbox = FairInbox(per_source=p['inbox_per_source'], rate_hz=p['inbox_rate_hz'],
                                   screen=self.screen)
            self.create_timer(0.02, self.drain_inbox, clock=Clock(clock_type=ClockType.STEADY_TIME))
            self.medium = open_medium(p['radio'], gn_mid(self.station_id), p['radio_interface'],
                                      p['multicast_group'], p['radio_port'], p['pcap_path'] or None)
            self.medium.start(self.on_medium_packet)
        self.medium_name = p['radio'] + (f" on {p['radio_interface']}" if p['radio_interface'] else '')
        self.get_logger().info(f'station {self.station_id}: radio {self.medium_name}, {self.security_name}')
        self.create_timer(0.1, self.on_cam_check)  # T_CheckCamGen
        self.create_timer(0.1, self.on_denm_repeat)
        self.create_timer(1.0, self.on_diagnostics)
        self.create_timer(1.0, self.on_health)

    def security_setup(self, pki_dir: str, mode: str) -> tuple[Identity, Verifier | None, str]:
        """Own ticket and the verifier, from pki_dir or the built-in test PKI."""
        if not pki_dir:
            test = pki.test_pki()
            self.get_logger().warning(
                'signing with the built-in RCAS test PKI (anyone can): set pki_dir for service')
            return test.ticket(self.station_id), Verifier(test.store) if mode != 'off' else None, 'test PKI'
        ticket = Path(pki_dir, 'tickets', f'{self.station_id}.cert')
        try:
            identity = pki.load_identity(ticket)
            verifier = Verifier(pki.load_store(pki_dir)) if mode != 'off' else None
        except (OSError, SecurityError) as exc:
            raise ros.ConfigError(f'parameter pki_dir={pki_dir!r}: {exc} '
                             f'(./rcas pki DIR --stations {self.station_id} writes a test PKI)') from exc
        return identity, verifier, f'ticket {ticket}'

    def now_s(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def transmit(self, data: bytes) -> None:
        if self.frames_out is not None:
            frame = RadioFrame()
            frame.header.stamp = ros.to_stamp(self.now_s())
            frame.data = data
            self.frames_out.publish(frame)
            self.tap(data, gn_mid(self.station_id))
        elif not self.medium.send(data):
            self.counts['send failed'] += 1
            self.get_logger().error(f'the {self.medium_name} medium refused a packet',
                                    throttle_duration_sec=1.0)
            return
        self.counts['frames sent'] += 1

    # -- own CAM -----------------------------------------------------------------

    def on_state(self, state: TramState) -> None:
        self.latest = state
        # stations beyond what my speed and theirs can close before their next CAM are thinned
        self.screen.set_speed(state.speed_mps if state.valid else None)
        if state.valid:
            self.own_position = (state.latitude_deg, state.longitude_deg)
            if self.medium is not None:
                # nearer stations go first when the channel is full
                self.inbox.own_position = self.own_position

    def own_state_problem(self, t: float) -> tuple[str, str]:
        """Why our own state may not go on the air now: (reason, what to say), both '' when
        it may. The reason is stable (counted, compared); the text carries the age."""
        state = self.latest
        if state is None:
            return 'no own estimate yet', 'no own estimate yet'
        if not state.valid:
            return 'own estimate not valid', 'own estimate not valid'
        age = t - ros.to_sec(state.header.stamp)
        if age > self.own_state_timeout_s:
            return 'own estimate stale', f'own estimate {age:.1f} s old (estimator silent?)'
        return '', ''

    def on_cam_check(self) -> None:
        self.health_pub.assert_liveliness()
        t = self.now_s()
        reason, problem = self.own_state_problem(t)
        if reason != self.withheld_reason:
            if reason and self.latest is None:
                self.get_logger().info(f'no CAMs yet: {problem}')
            elif reason:
                self.get_logger().error(f'CAMs and DENMs withheld: {problem}')
            elif self.withheld_reason:
                self.get_logger().info('own estimate back: CAMs resume')
            self.withheld_reason = reason
        self.withheld = problem
        if reason:
            if self.latest is not None:
                self.counts[f'CAM withheld: {reason}'] += 1
            return
        state = self.latest
        send, self.cam_state = cam_due(self.cam_state, t, kinematics(state))
        if send:
            with_lf = low_frequency_due(self.last_lf_t, t)
            if with_lf:
                self.last_lf_t = t
            self.transmit(cam_packet(self.own_cam(state, t, with_lf), t, self.signer))
            self.counts['CAMs sent'] += 1

    def own_cam(self, state: TramState, t: float, with_low_frequency: bool) -> CamFields:
        """The CAM of our estimate at t (the low-frequency container only when it is due)."""
        return CamFields(
            station_id=self.station_id, station_type=Cam.STATION_TYPE_TRAM,
            generation_delta_time=generation_delta_time(t),
            latitude_deg=state.latitude_deg, longitude_deg=state.longitude_deg,
            # 95 % bounds from the estimate's 1-sigma (1-D: 2 sigma)
            position_confidence_m=2.0 * math.sqrt(max(state.covariance[0], 0.0)),
            heading_deg=state.heading_deg, speed_mps=state.speed_mps,
            speed_confidence_mps=2.0 * math.sqrt(max(state.covariance[4], 0.0)),
            vehicle_length_m=self.length_m, vehicle_width_m=self.width_m,
            longitudinal_acceleration_mps2=state.acceleration_mps2,
            vehicle_role='publicTransport' if with_low_frequency else None)

    # -- received packets --------------------------------------------------------

    def tap(self, data: bytes, mid: int) -> None:
        if self.dds_pcap is not None:
            self.dds_pcap.write_gn(self.now_s(), data, mid)

    def on_dds_frame(self, frame: RadioFrame) -> None:
        self.dds_frames_received += 1
        data = bytes(frame.data)
        if self.screen.admits(peek(data), self.own_position, self.now_s()) is not None:
            self.on_packet(data)

    def on_medium_packet(self, data: bytes, wall_s: float) -> None:
        """Reader thread: queue the packet under its source for the executor."""
        self.inbox.put(data, wall_s)

    def drain_inbox(self) -> None:
        """Take queued packets in turn, for at most the receive budget of wall time."""
        start = time.perf_counter()
        # frames for the recorder only when one listens (a full channel is 3 000 a second)
        tell = self.heard_pub.get_subscription_count() > 0
        while time.perf_counter() - start < self.budget_s:
            item = self.inbox.take(time.time())
            if item is None:
                return
            if tell:
                heard = RadioFrame()
                heard.header.stamp = ros.to_stamp(self.now_s())
                heard.data = item[1]
                self.heard_pub.publish(heard)
            self.on_packet(item[1], item[0])

    def log_rejection(self, r: Rejection) -> None:
        text = f'rejected {r.what}: {r.reason}' + (f' ({r.detail})' if r.detail else '')
        # (a throttled rclpy log call site keeps one severity: one call site each)
        if r.misbehaviour:
            self.get_logger().error(text, throttle_duration_sec=1.0)
        else:
            self.get_logger().warning(text, throttle_duration_sec=1.0)

    def on_packet(self, data: bytes, wall_s: float | None = None) -> None:
        now = self.now_s()
        source = source_key(data)
        if source != self.own_mid:            # our own frames went into the pcap when sent
            self.tap(data, int.from_bytes(source, 'big'))
        deliveries, rejections = self.guard.receive(data, now)
        for r in rejections:
            self.log_rejection(r)
        for d in deliveries:
            if d.received.cam is not None:
                self.on_cam(d, now, wall_s)
            else:
                self.on_denm_delivery(d)

    def on_cam(self, d: Delivery, now: float, wall_s: float | None) -> None:
        cam = convert.cam_message(d.received.cam, d.generation_time_s)
        cam.security = (Cam.SECURITY_VERIFIED if d.verified else
                        Cam.SECURITY_OFF if self.guard.config.mode == 'off' else Cam.SECURITY_UNVERIFIED)
        cam.misbehaviour = '; '.join(d.flags)
        problem = cam_problem(cam)
        if problem is not None:
            self.reject('CAM', problem, f'station {cam.station_id}')
            return
        self.last_cam_t[cam.station_id] = ros.to_sec(cam.header.stamp)
        self.counts['CAMs received'] += 1
        if not d.verified and self.guard.config.mode == 'permissive':
            self.counts['CAMs delivered unverified'] += 1
        if d.flags:
            self.counts['CAMs delivered from a flagged station'] += 1
        self.cam_in.publish(cam)
        # delivery delay: generation to publish, on the node's clock (queueing included)
        delay = now - ros.to_sec(cam.header.stamp)
        if wall_s is not None:
            delay = max(delay, time.time() - wall_s)
        self.delays.append((time.monotonic(), delay))
        if delay > LATE_S:
            self.counts['CAMs delivered late (> 0.5 s)'] += 1

    def on_denm_delivery(self, d: Delivery) -> None:
        me = self.latest
        if me is not None and me.valid and not inside_area(d.received.packet, me.latitude_deg, me.longitude_deg):
            self.counts['DENMs outside their destination area (not delivered)'] += 1
            return
        self.on_denm(convert.denm_message(d.received.denm, self.now_s()))

    def reject(self, what: str, reason: str, detail: str = '') -> None:
        self.counts[f'{what} rejected: {reason}'] += 1
        self.log_rejection(Rejection(what, reason, detail))

    def on_denm(self, denm: Denm) -> None:
        if not (math.isfinite(denm.event_latitude_deg) and math.isfinite(denm.event_longitude_deg)):
            self.reject('DENM', 'event position unavailable', f'station {denm.station_id}')
            return
        self.counts['DENMs received'] += 1
        self.denm_in.publish(denm)

    # -- DENM --------------------------------------------------------------------

    def on_denm_request(self, req: DenmRequest) -> None:
        ev = self.denm.request(self.now_s(), req.active, req.cause_code, req.sub_cause_code,
                               req.event_latitude_deg, req.event_longitude_deg, req.validity_duration_s)
        if ev is not None:
            self.send_denm(ev)

    def on_denm_repeat(self) -> None:
        ev = self.denm.repeat(self.now_s())
        if ev is not None:
            self.send_denm(ev)

    def send_denm(self, ev: DenmEvent) -> None:
        t = self.now_s()
        reason, _ = self.own_state_problem(t)
        if reason and not ev.terminated:
            # a warning about where we were, not where we are, would mislead
            self.counts['DENM withheld: own estimate stale or invalid'] += 1
            return
        msg = Denm()
        msg.header.stamp = ros.to_stamp(t)
        msg.station_id = self.station_id
        msg.originating_station_id = ev.originating_station_id
        msg.sequence_number = ev.sequence_number
        msg.detection_time = ros.to_stamp(ev.detection_time)
        msg.reference_time = ros.to_stamp(ev.reference_time)
        msg.termination = Denm.TERMINATION_IS_CANCELLATION if ev.terminated else Denm.TERMINATION_NONE
        msg.station_type = Cam.STATION_TYPE_TRAM
        msg.event_latitude_deg, msg.event_longitude_deg = ev.latitude_deg, ev.longitude_deg
        msg.cause_code, msg.sub_cause_code = ev.cause_code, ev.sub_cause_code
        msg.validity_duration_s = ev.validity_duration_s
        msg.transmission_interval_s = ev.transmission_interval_s
        s = self.latest
        lat, lon, v, heading = ((s.latitude_deg, s.longitude_deg, s.speed_mps, s.heading_deg) if s is not None
                                else (ev.latitude_deg, ev.longitude_deg, 0.0, math.nan))
        self.gn_sequence = (self.gn_sequence + 1) % 65536
        source = source_vector(self.station_id, Cam.STATION_TYPE_TRAM, t, lat, lon, v, heading)
        self.transmit(denm_packet(convert.denm_fields(msg), source, self.gn_sequence, self.radius_m,
                                  self.signer, t))
        self.counts['DENMs sent'] += 1

    def delay_values(self) -> dict[str, float]:
        """CAM delivery delay over the last second (generation to publish)."""
        cutoff = time.monotonic() - 1.0
        recent = sorted(d for t, d in self.delays if t >= cutoff)
        if not recent:
            return {}
        pick = lambda q: recent[min(int(q * len(recent)), len(recent) - 1)] * 1e3  # noqa: E731
        return {'CAM delay p50 ms (last s)': round(pick(0.5), 1), 'CAM delay p99 ms (last s)': round(pick(0.99), 1),
                'CAM delay max ms (last s)': round(recent[-1] * 1e3, 1)}

    def on_diagnostics(self) -> None:
        counts = self.counts
        rejected = self.rejected()
        misbehaviour = sum(v for k, v in counts.items() if 'misbehaviour' in k)
        failed = counts['send failed']
        fault = self.fault(self.get_clock().now().nanoseconds * 1e-9)
        delays = self.delay_values()
        late = delays.get('CAM delay p99 ms (last s)', 0.0) > LATE_S * 1e3
        flood = 0
        if self.medium is not None:
            total = self.inbox.rate_dropped + self.inbox.dropped + self.inbox.superseded
            flood, self.inbox_dropped_before = total - self.inbox_dropped_before, total
        silent = self.withheld and self.latest is not None     # (before the first estimate: WARN)
        level = (DiagnosticStatus.ERROR if failed or fault or silent
                 else DiagnosticStatus.WARN if rejected or late or flood or self.withheld else DiagnosticStatus.OK)
        values = dict(sorted(counts.items()))
        values['stations heard'] = len(self.last_cam_t)
        values['stations flagged'] = len(self.guard.flagged)
        values['held for a certificate'] = self.guard.pending_count
        if self.medium is not None:
            values['inbox dropped: source above its rate'] = self.inbox.rate_dropped
            values['inbox dropped: source queue full'] = self.inbox.dropped
            values['inbox dropped: superseded by a newer packet'] = self.inbox.superseded
            values['inbox queued'] = self.inbox.size
        for why, n in sorted(self.screen.ignored.items()):
            values[f'CAMs ignored unread: {why}'] = n
        values.update(delays)
        values.update(self.fault_values())
        message = (f'station {self.station_id} on {self.medium_name}, {self.security_name}: '
                   f'{rejected} rejected, {misbehaviour} misbehaviour')
        if self.withheld:
            message = f'CAMs withheld: {self.withheld}; ' + message
        if flood:
            message = f'radio flood: {flood} packets dropped in the last second; ' + message
        if late:
            message = f"CAMs delivered late (p99 {delays['CAM delay p99 ms (last s)']:.0f} ms); " + message
        self.diag_pub.publish(ros.diagnostics(
            self.get_clock().now().to_msg(), f'{self.get_fully_qualified_name()}: radio',
            self.get_namespace(), level, message, values))

    def rejected(self) -> int:
        """Packets refused so far, over every reason counted."""
        return sum(v for k, v in self.counts.items() if 'rejected' in k)

    def on_health(self) -> None:
        """1 Hz health for the collision node: counts, and whether the radio works."""
        counts = self.counts
        failed = counts['send failed'] - self.send_errors_before
        self.send_errors_before = counts['send failed']
        fault = self.fault(self.now_s())
        problems = [f'{failed} frames refused by the {self.medium_name} medium in the last second'] if failed else []
        if fault:
            problems.append(f'internal error: {fault}')
        msg = BridgeHealth()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.station_id = self.station_id
        msg.medium, msg.security = self.medium_name, self.security_name
        msg.radio_ok = not problems
        msg.status = '; '.join(problems)
        msg.frames_sent = counts['frames sent']
        if self.medium is not None:
            msg.frames_received = self.medium.received
            msg.frames_dropped = self.inbox.rate_dropped + self.inbox.dropped + self.inbox.superseded
        else:
            msg.frames_received = self.dds_frames_received
        msg.frames_rejected = self.rejected()
        msg.send_errors = counts['send failed']
        msg.callback_errors = sum(self.callback_errors.values())
        msg.stations_heard = len(self.last_cam_t)
        self.health_pub.publish(msg)

    def destroy_node(self) -> None:
        if self.medium is not None:
            self.medium.close()
            self.medium = None
        if self.dds_pcap is not None:
            self.dds_pcap.close()
            self.dds_pcap = None
        super().destroy_node()


def main(args: list[str] | None = None) -> None:
    ros.run_node(V2xBridgeNode, args)


if __name__ == '__main__':
    main()
