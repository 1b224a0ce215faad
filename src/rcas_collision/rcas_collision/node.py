"""Collision node: own state + braking prediction + other trams' CAMs -> CollisionWarning.

Subscribes:  state               rcas_msgs/TramState
             braking/prediction  rcas_msgs/BrakingPrediction
             v2x/cam_received    rcas_msgs/Cam
             v2x/health          rcas_msgs/BridgeHealth (1 Hz, and the bridge's liveliness)
Publishes:   collision/warning   rcas_msgs/CollisionWarning, one per prediction
             denm/request        rcas_msgs/DenmRequest while warning, and once when it clears
             /diagnostics        degraded status when it cannot judge

While an input is missing (estimator, braking node or bridge down) the warning topic
carries a degraded "system fault" message at 10 Hz, the first one within the input's
timeout of its last sign of life.
"""

from __future__ import annotations

import math
from collections import Counter, OrderedDict, deque

import numpy as np

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.event_handler import SubscriptionEventCallbacks

from rcas_collision.decision import (
    BRAKING_DENM_CAUSES,
    LEVEL_NONE,
    LEVEL_WARNING,
    Decision,
    Other,
    Own,
    RecentAcceleration,
    announced_braking,
    cam_sigmas,
    config_from_params,
    decide,
    latch_from_params,
)
from rcas_collision.liveness import Liveness, LivenessConfig
from rcas_common import ros
from rcas_common.track_map import MAX_TRAM_SPEED_MPS, OFF_TRACK_M, default_map_path, load_map
from rcas_msgs.msg import BrakingPrediction, BridgeHealth, Cam, CollisionWarning, Denm, DenmRequest, TramState


LATE_CAM_S = 0.5


class CollisionNode(ros.GuardedNode):
    def __init__(self, **kwargs) -> None:
        super().__init__('collision', **kwargs)
        p = ros.declare_parameters(self, {
            'map_file': ('', ros.plain_param('Track map GeoJSON (empty: the bundled depot track)')),
            'reaction_time_s': (1.0, ros.float_param('t_r, driver reaction time', 0.1, 5.0)),
            'safety_margin_m': (0.0, ros.float_param('d_s, safety margin', 0.0, 100.0)),
            'caution_time_s': (2.0, ros.float_param('CAUTION below this margin in s of travel', 0.1, 30.0)),
            'max_lateral_m': (1.5, ros.float_param('CAMs farther from my track are on another', 0.1, 10.0)),
            'cam_timeout_s': (5.0, ros.float_param('A tram without CAM for longer is lost (degraded while it matters)',
                                                   0.5, 60.0)),
            'stale_after_s': (1.5, ros.float_param(
                'Older CAMs are widened by what the tram can have done since (brakes, traction)', 0.1, 30.0)),
            'max_tram_speed_mps': (MAX_TRAM_SPEED_MPS, ros.float_param('For widening stale CAMs', 1.0, 50.0)),
            'other_braking_mps2': (1.0, ros.float_param('Head-on: the other brakes this hard after t_r',
                                                        0.1, 5.0)),
            'min_branch_probability': (0.9, ros.float_param(
                'Below: branch unresolved: judged on every candidate path; degraded when the paths judged '
                'cover less', 0.0, 1.0)),
            'negligible_branch_probability': (0.05, ros.float_param(
                'Branch unresolved: candidate places below this probability are not judged', 0.0, 0.5)),
            'on_sight_speed_mps': (0.0, ros.float_param(
                'Closing in slower than this while driving slower than on_sight_max_speed_mps (and '
                'standing), a tram ahead that stands or drives away is not warned of (0: the paper)', 0.0, 5.0)),
            'on_sight_max_speed_mps': (0.0, ros.float_param(
                'On sight (a yard, a queue) only below this speed of mine (0: the paper)', 0.0, 10.0)),
            'normal_braking_mps2': (0.0, ros.float_param(
                'A WARNING of a tram ahead or of a merge also needs that a normal stop at this rate, begun '
                'now, would not stop short; until then eq. 3 gives a CAUTION (0: eq. 3 alone, the paper)',
                0.0, 3.0)),
            'braking_under_way_mps2': (0.2, ros.float_param(
                'My estimate decelerates harder than this (less k sigma): the trajectory keeps that '
                'braking for t_r', 0.05, 3.0)),
            'braking_uncertainty_sigmas': (0.0, ros.float_param(
                'While I brake, a tram ahead my braking will not stop short of, but would end within '
                'uncertainty_sigmas past (aimed at it), is judged widened by this many sigma of the '
                'separation instead of uncertainty_sigmas (0: the best estimate)', 0.0, 5.0)),
            'vehicle_length_m': (15.1, ros.float_param('My tram length (flank: my rear clears the merge)',
                                                       2.0, 102.3)),
            'warning_hold_s': (2.0, ros.float_param('A warning stays at least this long', 0.0, 30.0)),
            'release_margin_m': (3.0, ros.float_param('... and until the margin is above this', 0.0, 100.0)),
            'input_timeout_s': (0.5, ros.float_param('No estimate or prediction for longer: degraded',
                                                     0.1, 10.0)),
            'radio_timeout_s': (2.5, ros.float_param(
                'No V2X bridge health (1 Hz) for longer: degraded. Live, its liveliness lease '
                f'({ros.LIVELINESS_LEASE_S} s) notices a dead bridge first', 1.1, 30.0)),
            'lookahead_s': (0.1, ros.float_param('Decision period looked ahead (0: eq. 3 exactly)', 0.0, 2.0)),
            'use_upper_bound': (False, ros.plain_param(
                "Judge with the braking prediction's conservative distance (stopping_distance_upper_m)")),
            'denm_validity_s': (2.0, ros.float_param('validityDuration of the requested DENM', 0.5, 600.0)),
            'uncertainty_sigmas': (0.0, ros.float_param(
                'k: widen d_s by k sigma of the separation (own covariance, the CAM confidences); '
                '0: the paper', 0.0, 5.0)),
        })
        self.map = load_map(p['map_file'] or default_map_path())
        # a CAM's position inside this raster is within 47 m (outer_m) of a track, so not
        # off every track: 0.2 us against 0.25 ms for the projection; 250 kB for Ostrava
        self.on_track = self.map.corridor(15.0, 10.0)
        self.off_track_seen: dict[int, tuple[tuple[float, float], float]] = {}
        self.config = config_from_params(p)
        self.length_m = p['vehicle_length_m']
        self.latch = latch_from_params(p)
        self.input_timeout_s = p['input_timeout_s']
        # one 20 Hz timer checks the inputs and asserts the warnings' liveliness: a timeout is
        # declared up to one period early (never late); live, the bridge's lease tells sooner
        check_period_s = min(0.05, self.input_timeout_s / 10.0)
        self.liveness = Liveness(LivenessConfig(p['input_timeout_s'], p['radio_timeout_s'], check_period_s))
        self.last_published_t = -math.inf
        self.denm_validity_s = p['denm_validity_s']
        self.use_upper_bound = bool(p['use_upper_bound'])
        self.states: OrderedDict[tuple[int, int], TramState] = OrderedDict()
        self.pending: OrderedDict[tuple[int, int], BrakingPrediction] = OrderedDict()
        self.others: dict[int, Other] = {}
        self.late_cams: deque[float] = deque(maxlen=10_000)
        self.accel = RecentAcceleration()   # a braking under way: my acceleration over the last second
        self.counts: Counter[str] = Counter()
        self.last: Decision | None = None
        self.warning_active = False
        # Its liveliness tells the driver alert at once when this node dies or hangs.
        self.pub = self.create_publisher(CollisionWarning, 'collision/warning', ros.WARNING_QOS)
        self.denm_pub = self.create_publisher(DenmRequest, 'denm/request', ros.STATE_QOS)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        # Live, a dead or hung V2X bridge is noticed by the liveliness lease of its 1 Hz health
        # (wall clock); the 10 Hz estimate and prediction by their silence (input_timeout_s). A
        # lease per 10 Hz input would cost the busy one-process graph ~7 % of a core under a
        # radio flood (rclpy event handlers): measured, not worth 0.1 s. Replays (sim time) run
        # every node in one process and judge silence on the recording's clock alone, so that
        # a replay stays deterministic.
        bridge_events = None if self.get_parameter('use_sim_time').value else SubscriptionEventCallbacks(
            liveliness=lambda info: self.on_liveliness('V2X bridge', info.alive_count > 0))
        self.create_subscription(TramState, 'state', self.on_state, ros.STATE_QOS)
        self.create_subscription(BrakingPrediction, 'braking/prediction', self.on_prediction, ros.STATE_QOS)
        self.create_subscription(Cam, 'v2x/cam_received', self.on_cam, ros.CAM_QOS)
        # stations whose DENM says they brake -> until when (reference time + validity)
        self.braking_until: dict[int, float] = {}
        self.create_subscription(Denm, 'v2x/denm_received', self.on_denm, ros.STATE_QOS)
        self.create_subscription(BridgeHealth, 'v2x/health', self.on_health, ros.HEALTH_QOS,
                                 event_callbacks=bridge_events)
        self.create_timer(1.0, self.on_diagnostics)
        self.create_timer(check_period_s, self.on_watchdog)

    def now_s(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def on_health(self, h: BridgeHealth) -> None:
        self.liveness.health(self.now_s(), h.radio_ok, h.status)

    def on_liveliness(self, node: str, alive: bool) -> None:
        self.liveness.liveliness(node, alive)
        if not alive:
            self.counts[f'{node} liveliness lost'] += 1
            self.publish_degraded(self.now_s(), self.liveness.problem(self.now_s()))

    def on_state(self, state: TramState) -> None:
        self.liveness.state(self.now_s())
        key = (state.header.stamp.sec, state.header.stamp.nanosec)
        self.states[key] = state
        while len(self.states) > 50:
            self.states.popitem(last=False)
        pred = self.pending.pop(key, None)
        if pred is not None:
            self.judge(state, pred)

    def on_cam(self, cam: Cam) -> None:
        pos_std, speed_std = cam_sigmas(cam.position_confidence_m, cam.speed_confidence_mps)
        age = self.get_clock().now().nanoseconds * 1e-9 - ros.to_sec(cam.header.stamp)
        if age > LATE_CAM_S:
            # generation to here: radio, bridge and this node's queue (a full channel)
            self.counts['CAMs older than 0.5 s on arrival'] += 1
            self.late_cams.append(self.get_clock().now().nanoseconds * 1e-9)
        flag = cam.misbehaviour
        if cam.station_type == Cam.STATION_TYPE_TRAM:
            # a tram is on a track: one well inside my map yet far from every track is not
            # what it says it is (ETSI TR 103 460 style plausibility; the bridge only sets aside
            # CAMs from beyond 100 m). Inside the on_track raster it is surely on a track.
            if (cam.latitude_deg, cam.longitude_deg) not in self.on_track:
                off = self.off_track_m(cam)
                if off > OFF_TRACK_M:
                    self.counts['misbehaviour: tram off every track'] += 1
                    self.get_logger().error(f'tram {cam.station_id} reports a position {off:.0f} m from every '
                                            'track (misbehaviour)', throttle_duration_sec=1.0)
                    flag = '; '.join(f for f in (flag, f'tram off every track ({off:.0f} m)') if f)
        self.others[cam.station_id] = Other(
            cam.station_id, ros.to_sec(cam.header.stamp), cam.latitude_deg, cam.longitude_deg,
            cam.heading_deg, cam.speed_mps, cam.vehicle_length_m, cam.longitudinal_acceleration_mps2,
            pos_std, speed_std, verified=cam.security != Cam.SECURITY_UNVERIFIED, flag=flag)

    def off_track_m(self, cam: Cam) -> float:
        """How far the CAM's position is from every track (0 outside my map). A station that
        has not moved since its last CAM (a tram at a stop, in a queue) is not projected again."""
        key = (round(cam.latitude_deg, 5), round(cam.longitude_deg, 5))    # about a metre
        seen = self.off_track_seen.get(cam.station_id)
        if seen is not None and seen[0] == key:
            return seen[1]
        x, y = self.map.to_xy(cam.latitude_deg, cam.longitude_deg)
        off = self.map.distance_to_nearest(x, y) if self.map.covers(x, y) else 0.0
        if len(self.off_track_seen) >= 4096:
            self.off_track_seen.clear()
        self.off_track_seen[cam.station_id] = (key, off)
        return off

    def on_denm(self, d: Denm) -> None:
        if (d.cause_code, d.sub_cause_code) not in BRAKING_DENM_CAUSES:
            return
        if d.termination != Denm.TERMINATION_NONE:
            self.braking_until.pop(d.originating_station_id, None)
        else:
            self.braking_until[d.originating_station_id] = ros.to_sec(d.reference_time) + d.validity_duration_s
            self.counts['braking announced by DENM'] += 1

    def others_now(self, t: float) -> list[Other]:
        """The others from their last CAMs, braking where their DENM says so."""
        return [announced_braking(o, self.config.emergency_braking_mps2)
                if self.braking_until.get(o.station_id, -math.inf) >= t else o for o in self.others.values()]

    def on_prediction(self, pred: BrakingPrediction) -> None:
        self.liveness.prediction(self.now_s())
        key = (pred.header.stamp.sec, pred.header.stamp.nanosec)
        state = self.states.get(key)
        if state is None:
            # The prediction overtook its state (two topics, no order between them): wait for it.
            self.pending[key] = pred
            while len(self.pending) > 10:
                self.pending.popitem(last=False)
                self.counts['prediction without its state'] += 1
                self.get_logger().warning('braking prediction for a state never received',
                                          throttle_duration_sec=1.0)
            return
        self.judge(state, pred)

    def on_fault(self, text: str) -> None:
        # a callback raised: the driver is told at once that the system cannot judge
        now = self.get_clock().now().nanoseconds * 1e-9
        self.publish_degraded(now, f'internal error: {text}')

    def publish_degraded(self, now: float, status: str) -> None:
        msg = CollisionWarning()
        msg.header.stamp = ros.to_stamp(now)
        msg.judged = False
        msg.status = status
        msg.gap_m = msg.braking_distance_m = msg.reaction_distance_m = msg.margin_m = math.nan
        msg.time_to_collision_s = math.inf
        self.last = Decision(LEVEL_NONE, 0, False, msg.status)
        self.get_logger().warning(f'degraded: {msg.status}', throttle_duration_sec=1.0)
        self.pub.publish(msg)
        self.last_published_t = self.now_s()

    def judge(self, state: TramState, pred: BrakingPrediction) -> None:
        now = self.now_s()
        fault = self.fault(now)
        radio = None if fault else self.liveness.radio_problem(now)
        problem = (f'internal error: {fault}' if fault else radio if radio
                   else self.map.mismatch(state.map_digest, state.track_id if state.valid else None))
        if problem is not None:
            self.counts['internal error' if fault else 'radio fault' if radio else 'state on another map'] += 1
            self.counts['decisions'] += 1
            self.counts['not judged'] += 1
            self.publish_degraded(ros.to_sec(state.header.stamp), problem)
            return
        own = Own(ros.to_sec(state.header.stamp), state.track_id, state.s_m, state.speed_mps,
                  state.direction or 1, state.valid, state.status,
                  state.branch_probability if state.hypotheses else 1.0, self.length_m,
                  math.sqrt(max(state.covariance[0], 0.0)), math.sqrt(max(state.covariance[4], 0.0)),
                  *self.accel.add(ros.to_sec(state.header.stamp), state.acceleration_mps2),
                  tuple((a.track_id, a.s_m, a.direction, a.probability) for a in state.alternatives))
        d_br = pred.stopping_distance_upper_m if self.use_upper_bound else pred.stopping_distance_m
        t_br = np.array([p.t_s for p in pred.trajectory])
        s_br = np.array([p.s_m for p in pred.trajectory])
        if self.use_upper_bound and pred.valid and len(s_br) and s_br[-1] > 0:
            s_br = s_br * (d_br / s_br[-1])  # the bound's distance, the predicted shape
        d = decide(own, d_br, pred.valid, self.others_now(own.t), self.map, self.config, t_br, s_br)
        d = self.latch.apply(own.t, d)
        self.last = d
        self.counts['decisions'] += 1
        if not d.judged:
            self.counts['not judged'] += 1
            self.get_logger().warning(f'degraded: {d.status}', throttle_duration_sec=1.0)
        if d.level == LEVEL_WARNING:
            self.counts['warning ticks'] += 1
        self.pub.publish(self.to_msg(d, pred))
        self.last_published_t = self.now_s()
        self.request_denm(d, state)

    def to_msg(self, d: Decision, pred: BrakingPrediction) -> CollisionWarning:
        msg = CollisionWarning()
        msg.header = pred.header
        msg.level, msg.collision_type, msg.judged, msg.status = d.level, d.collision_type, d.judged, d.status
        msg.other_station_id = d.other_station_id
        msg.gap_m, msg.braking_distance_m = d.gap_m, d.braking_distance_m
        msg.reaction_distance_m, msg.safety_margin_m = d.reaction_distance_m, d.safety_margin_m
        msg.speed_mps, msg.reaction_time_s = d.speed_mps, d.reaction_time_s
        msg.lookahead_distance_m = d.lookahead_distance_m
        msg.margin_m, msg.time_to_collision_s = d.margin_m, d.time_to_collision_s
        return msg

    def request_denm(self, d: Decision, state: TramState) -> None:
        warning = d.sends_denm
        if not warning and not self.warning_active:
            return
        req = DenmRequest()
        req.header = state.header
        req.active = warning
        req.cause_code = Denm.CAUSE_CODE_COLLISION_RISK
        req.sub_cause_code = Denm.SUB_CAUSE_CODE_LONGITUDINAL_COLLISION_RISK
        req.other_station_id = d.other_station_id
        req.event_latitude_deg, req.event_longitude_deg = state.latitude_deg, state.longitude_deg
        req.validity_duration_s = self.denm_validity_s
        self.denm_pub.publish(req)
        self.warning_active = warning

    def on_watchdog(self) -> None:
        """Fail loud: without a live input the decision says it cannot judge, at 10 Hz. Live,
        this timer also keeps the warnings' liveliness: alive even between decisions."""
        self.pub.assert_liveliness()
        now = self.now_s()
        if now - self.last_published_t < 0.1 - 1e-6:
            return
        for kind, problem in (('input timeouts', self.liveness.inputs_problem(now)),
                              ('radio fault', self.liveness.radio_problem(now))):
            if problem is not None:
                self.counts[kind] += 1
                self.publish_degraded(now, problem)
                return

    def on_diagnostics(self) -> None:
        d = self.last
        if d is None:
            level, text = DiagnosticStatus.WARN, 'no braking prediction received yet'
        elif not d.judged:
            level, text = DiagnosticStatus.ERROR, f'degraded: {d.status}'
        else:
            level = DiagnosticStatus.WARN if d.level == LEVEL_WARNING else DiagnosticStatus.OK
            text = d.status or f'level {d.level}, gap {d.gap_m:.1f} m to station {d.other_station_id}'
        now = self.get_clock().now().nanoseconds * 1e-9
        late = sum(1 for t in self.late_cams if now - t <= 1.0)
        if late and level == DiagnosticStatus.OK:
            level = DiagnosticStatus.WARN
        if late:
            text = f'{late} CAMs older than {LATE_CAM_S} s on arrival in the last second; ' + text
        fault = self.fault(now)
        if fault is not None:
            level, text = DiagnosticStatus.ERROR, f'degraded: internal error: {fault}'
        values = dict(sorted(self.counts.items()))
        values['trams heard'] = len(self.others)
        values.update(self.fault_values())
        self.diag_pub.publish(ros.diagnostics(
            self.get_clock().now().to_msg(), f'{self.get_fully_qualified_name()}: decision',
            self.get_namespace(), level, text, values))


def main(args: list[str] | None = None) -> None:
    ros.run_node(CollisionNode, args)


if __name__ == '__main__':
    main()
