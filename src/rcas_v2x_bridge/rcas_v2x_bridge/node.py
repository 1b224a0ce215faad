"""V2X bridge node: own CAM out, other trams' CAMs and DENMs in, DENM on request.

The radio here is the simulated ITS-G5 channel: absolute DDS topics shared by
every tram's bridge (rcas_common.ros.RADIO_*_TOPIC), carrying rcas_msgs/Cam and
rcas_msgs/Denm in SI units. The bridge applies the EN 302 637-2 CAM generation
rules and the EN 302 637-3 DENM lifecycle.

Subscribes:  state                rcas_msgs/TramState (own estimate)
             denm/request         rcas_msgs/DenmRequest (from rcas_collision)
             /its_g5/cam, /its_g5/denm  (the channel)
Publishes:   v2x/cam_received     rcas_msgs/Cam (other trams only)
             v2x/denm_received    rcas_msgs/Denm (other stations only)
             /its_g5/cam, /its_g5/denm  (own messages onto the channel)
             /diagnostics
"""

from __future__ import annotations

import math
from collections import Counter

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.node import Node

from rcas_common import ros
from rcas_msgs.msg import Cam, Denm, DenmRequest, TramState
from rcas_v2x_bridge.its import (
    CamGenState,
    DenmEvent,
    DenmService,
    Kinematics,
    cam_due,
    generation_delta_time,
)

EARTH_RADIUS_M = 6_371_000.0


def kinematics(state: TramState) -> Kinematics:
    lat = math.radians(state.latitude_deg)
    return Kinematics(EARTH_RADIUS_M * math.radians(state.longitude_deg) * math.cos(lat),
                      EARTH_RADIUS_M * lat, state.heading_deg, state.speed_mps)


def cam_problem(cam: Cam) -> str | None:
    """Why a received CAM cannot be used, or None."""
    if not (math.isfinite(cam.latitude_deg) and math.isfinite(cam.longitude_deg)):
        return 'NaN position'
    if abs(cam.latitude_deg) > 90.0 or abs(cam.longitude_deg) > 180.0:
        return 'position out of range'
    if not math.isfinite(cam.speed_mps) or not -1.0 <= cam.speed_mps <= 163.82:
        return 'speed out of range'
    if not math.isfinite(cam.vehicle_length_m) or not 0.0 < cam.vehicle_length_m <= 102.3:
        return 'vehicle length out of range'
    return None


class V2xBridgeNode(Node):
    def __init__(self, **kwargs) -> None:
        super().__init__('v2x_bridge', **kwargs)
        p = ros.declare_parameters(self, {
            'station_id': (1, ros.int_param('ETSI station id of this tram', 1, 4294967295)),
            'vehicle_length_m': (15.1, ros.float_param('Tram length for the CAM', 2.0, 102.3)),
            'vehicle_width_m': (2.48, ros.float_param('Tram width for the CAM', 1.0, 6.2)),
            'denm_transmission_interval_s': (0.5, ros.float_param('DENM repetition interval', 0.1, 10.0)),
            'max_future_s': (1.0, ros.float_param('Reject messages stamped further ahead', 0.0, 60.0)),
        })
        self.station_id = p['station_id']
        self.length_m = p['vehicle_length_m']
        self.width_m = p['vehicle_width_m']
        self.max_future_s = p['max_future_s']
        self.denm = DenmService(self.station_id, p['denm_transmission_interval_s'])
        self.cam_state = CamGenState()
        self.latest: TramState | None = None
        self.last_cam_t: dict[int, float] = {}
        self.counts: Counter[str] = Counter()

        self.cam_out = self.create_publisher(Cam, ros.RADIO_CAM_TOPIC, ros.RADIO_QOS)
        self.denm_out = self.create_publisher(Denm, ros.RADIO_DENM_TOPIC, ros.RADIO_QOS)
        self.cam_in = self.create_publisher(Cam, 'v2x/cam_received', ros.STATE_QOS)
        self.denm_in = self.create_publisher(Denm, 'v2x/denm_received', ros.STATE_QOS)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.create_subscription(TramState, 'state', self.on_state, ros.STATE_QOS)
        self.create_subscription(DenmRequest, 'denm/request', self.on_denm_request, ros.STATE_QOS)
        self.create_subscription(Cam, ros.RADIO_CAM_TOPIC, self.on_radio_cam, ros.RADIO_QOS)
        self.create_subscription(Denm, ros.RADIO_DENM_TOPIC, self.on_radio_denm, ros.RADIO_QOS)
        self.create_timer(0.1, self.on_cam_check)  # T_CheckCamGen
        self.create_timer(0.1, self.on_denm_repeat)
        self.create_timer(1.0, self.on_diagnostics)

    def now_s(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    # -- own CAM -----------------------------------------------------------------

    def on_state(self, state: TramState) -> None:
        self.latest = state

    def on_cam_check(self) -> None:
        state = self.latest
        if state is None:
            return
        if not state.valid:
            self.counts['CAM withheld: own state not valid'] += 1
            return
        t = self.now_s()
        send, self.cam_state = cam_due(self.cam_state, t, kinematics(state))
        if send:
            self.cam_out.publish(self.make_cam(state, t))
            self.counts['CAMs sent'] += 1

    def make_cam(self, state: TramState, t: float) -> Cam:
        cam = Cam()
        cam.header.stamp = ros.to_stamp(t)
        cam.header.frame_id = 'wgs84'
        cam.station_id = self.station_id
        cam.station_type = Cam.STATION_TYPE_TRAM
        cam.generation_delta_time = generation_delta_time(t)
        cam.latitude_deg, cam.longitude_deg = state.latitude_deg, state.longitude_deg
        cam.altitude_m = math.nan
        # 95 % bounds from the estimate's 1-sigma (1-D: 2 sigma).
        cam.position_confidence_m = 2.0 * math.sqrt(max(state.covariance[0], 0.0))
        cam.heading_deg = state.heading_deg
        cam.speed_mps = state.speed_mps
        cam.speed_confidence_mps = 2.0 * math.sqrt(max(state.covariance[4], 0.0))
        cam.longitudinal_acceleration_mps2 = state.acceleration_mps2
        cam.vehicle_length_m = self.length_m
        cam.vehicle_width_m = self.width_m
        cam.vehicle_role = Cam.VEHICLE_ROLE_PUBLIC_TRANSPORT
        return cam

    # -- received CAM ------------------------------------------------------------

    def on_radio_cam(self, cam: Cam) -> None:
        if cam.station_id == self.station_id:
            return  # our own transmission heard back
        problem = cam_problem(cam)
        t = ros.to_sec(cam.header.stamp)
        if problem is None:
            if t <= self.last_cam_t.get(cam.station_id, -math.inf):
                problem = 'generation time not newer than the last CAM of that station'
            elif t > self.now_s() + self.max_future_s:
                problem = 'generation time in the future'
        if problem is not None:
            self.counts[f'CAM rejected: {problem}'] += 1
            self.get_logger().warning(f'rejected CAM from station {cam.station_id}: {problem}',
                                      throttle_duration_sec=1.0)
            return
        self.last_cam_t[cam.station_id] = t
        self.counts['CAMs received'] += 1
        self.cam_in.publish(cam)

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
        msg = Denm()
        msg.header.stamp = ros.to_stamp(self.now_s())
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
        self.denm_out.publish(msg)
        self.counts['DENMs sent'] += 1

    def on_radio_denm(self, denm: Denm) -> None:
        if denm.station_id == self.station_id:
            return
        if not (math.isfinite(denm.event_latitude_deg) and math.isfinite(denm.event_longitude_deg)):
            self.counts['DENM rejected: NaN event position'] += 1
            self.get_logger().warning(f'rejected DENM from {denm.station_id}: NaN event position',
                                      throttle_duration_sec=1.0)
            return
        self.counts['DENMs received'] += 1
        self.denm_in.publish(denm)

    def on_diagnostics(self) -> None:
        rejected = sum(v for k, v in self.counts.items() if 'rejected' in k)
        level = DiagnosticStatus.WARN if rejected else DiagnosticStatus.OK
        values = dict(sorted(self.counts.items()))
        values['stations heard'] = len(self.last_cam_t)
        self.diag_pub.publish(ros.diagnostics(
            self.get_clock().now().to_msg(), f'{self.get_fully_qualified_name()}: radio',
            self.get_namespace(), level, f'station {self.station_id}, {rejected} rejected', values))


def main(args: list[str] | None = None) -> None:
    ros.run_node(V2xBridgeNode, args)


if __name__ == '__main__':
    main()
