"""Estimator node: GNSS + tachograph + IMU -> TramState on the track map.

Subscribes (relative names, so a tram namespace works):
    gnss/fix      sensor_msgs/NavSatFix
    tacho/twist   geometry_msgs/TwistStamped (speed in twist.linear.x)
    imu/data      sensor_msgs/Imu (longitudinal acceleration in linear_acceleration.x)
Publishes:
    state         rcas_msgs/TramState at rate_hz
    /diagnostics  diagnostic_msgs/DiagnosticArray at 1 Hz
"""

from __future__ import annotations

import math

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import TwistStamped
from rclpy.node import Node
from sensor_msgs.msg import Imu, NavSatFix, NavSatStatus

from rcas_common import ros
from rcas_common.track_map import default_map_path, load_map
from rcas_estimator.estimator import Estimate, EstimatorConfig
from rcas_estimator.network import BRANCH_RULES, make_estimator
from rcas_estimator.kalman import FilterConfig
from rcas_msgs.msg import TramState


class EstimatorNode(Node):
    def __init__(self, **kwargs) -> None:
        super().__init__('estimator', **kwargs)
        p = self._declare()
        track_map = load_map(p['map_file'] or default_map_path())
        self.get_logger().info(f'map {p["map_file"] or default_map_path()}: {track_map.report}')
        config = EstimatorConfig(
            filter=FilterConfig(q=p['q'], var_s=p['var_s'], var_v=p['var_v'], var_a=p['var_a']),
            track_id=p['track_id'], direction=p['driving_direction'],
            antenna_offset_m=p['antenna_offset_m'], max_offtrack_m=p['max_offtrack_m'],
            max_position_std_m=p['max_position_std_m'], gnss_timeout_s=p['gnss_timeout_s'],
            max_speed_mps=p['max_speed_mps'])
        self.core = make_estimator(track_map, config, p['branch_rule'])
        self.station_id = p['station_id']
        self.frame_id = track_map.report.crs
        self.published = 0
        self.pub = self.create_publisher(TramState, 'state', ros.STATE_QOS)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.create_subscription(NavSatFix, 'gnss/fix', self.on_fix, ros.SENSOR_QOS)
        self.create_subscription(TwistStamped, 'tacho/twist', self.on_speed, ros.SENSOR_QOS)
        self.create_subscription(Imu, 'imu/data', self.on_imu, ros.SENSOR_QOS)
        self.create_timer(1.0 / p['rate_hz'], self.on_tick)
        self.create_timer(1.0, self.on_diagnostics)

    def _declare(self) -> dict:
        d = {
            'map_file': ('', ros.plain_param('Track map GeoJSON (empty: the bundled depot track)')),
            'track_id': ('', ros.plain_param('Track to estimate on (empty: nearest to the first fix)')),
            'station_id': (1, ros.int_param('ETSI station id of this tram', 0, 4294967295)),
            'rate_hz': (10.0, ros.float_param('Estimate publication rate', 1.0, 100.0)),
            'q': (1.0, ros.float_param('Model covariance q (Table I)', 1e-6, 1e3)),
            'var_s': (25.0, ros.float_param('sigma_1: GNSS track position variance, m^2', 1e-4, 1e4)),
            'var_v': (0.25, ros.float_param('sigma_2: tachograph speed variance, (m/s)^2', 1e-6, 1e2)),
            'var_a': (0.1, ros.float_param('sigma_3: IMU acceleration variance, (m/s^2)^2', 1e-6, 1e2)),
            'driving_direction': (1, ros.int_param(
                'With track_id: +1 towards increasing s, -1 decreasing (without: found from the motion)', -1, 1)),
            'branch_rule': ('multi_hypothesis', ros.plain_param(
                f'Track and branch choice: one of {("single_track",) + BRANCH_RULES}')),
            'antenna_offset_m': (0.0, ros.float_param('GNSS antenna distance behind the front, m', 0.0, 60.0)),
            'max_offtrack_m': (25.0, ros.float_param('Reject fixes farther from the track, m', 1.0, 500.0)),
            'max_position_std_m': (10.0, ros.float_param('Estimate invalid above this s std, m', 0.1, 1000.0)),
            'gnss_timeout_s': (2.0, ros.float_param('No-GNSS time before dead reckoning is reported', 0.1, 60.0)),
            'max_speed_mps': (30.0, ros.float_param('Tachograph readings above are out of range', 1.0, 100.0)),
        }
        out = ros.declare_parameters(self, d)
        if out['driving_direction'] == 0:
            raise ValueError('driving_direction must be +1 or -1')
        if out['branch_rule'] not in ('single_track',) + BRANCH_RULES:
            raise ValueError(f"branch_rule must be one of {('single_track',) + BRANCH_RULES}, "
                             f"got {out['branch_rule']!r}")
        return out

    # -- inputs ------------------------------------------------------------------

    def on_fix(self, msg: NavSatFix) -> None:
        has_fix = msg.status.status >= NavSatStatus.STATUS_FIX
        self._log(self.core.add_gnss(ros.to_sec(msg.header.stamp), msg.latitude, msg.longitude,
                                     has_fix), 'GNSS fix')

    def on_speed(self, msg: TwistStamped) -> None:
        self._log(self.core.add_speed(ros.to_sec(msg.header.stamp), msg.twist.linear.x),
                  'tachograph speed')

    def on_imu(self, msg: Imu) -> None:
        self._log(self.core.add_accel(ros.to_sec(msg.header.stamp), msg.linear_acceleration.x),
                  'IMU acceleration')

    def _log(self, reason: str | None, what: str) -> None:
        if reason is not None:
            self.get_logger().warning(f'rejected {what}: {reason}', throttle_duration_sec=1.0)

    # -- outputs -----------------------------------------------------------------

    def on_tick(self) -> None:
        now = self.get_clock().now().nanoseconds * 1e-9
        self.core.process(now)
        est = self.core.estimate(now)
        msg = self.to_msg(est, now)
        self.pub.publish(msg)
        self.published += 1

    def to_msg(self, est: Estimate | None, now: float) -> TramState:
        msg = TramState()
        msg.header.frame_id = self.frame_id
        msg.station_id = self.station_id
        if est is None:
            # Fail loud: an explicit invalid state instead of silence.
            msg.header.stamp = ros.to_stamp(now)
            msg.s_m = msg.speed_mps = msg.acceleration_mps2 = math.nan
            msg.latitude_deg = msg.longitude_deg = msg.heading_deg = math.nan
            msg.covariance = [math.nan] * 9
            msg.direction = self.core.config.direction
            msg.branch_probability = 0.0
            msg.valid = False
            msg.status = 'no GNSS fix yet'
            return msg
        msg.header.stamp = ros.to_stamp(est.t)
        msg.track_id = est.track_id
        msg.s_m, msg.speed_mps, msg.acceleration_mps2 = est.s_m, est.speed_mps, est.acceleration_mps2
        msg.covariance = list(est.covariance)
        msg.latitude_deg, msg.longitude_deg, msg.heading_deg = (
            est.latitude_deg, est.longitude_deg, est.heading_deg)
        msg.direction = est.direction
        msg.branch_probability = est.branch_probability
        msg.hypotheses = est.hypotheses
        msg.valid = est.valid
        msg.status = est.status
        return msg

    def on_diagnostics(self) -> None:
        now = self.get_clock().now()
        est = self.core.estimate(now.nanoseconds * 1e-9)
        if est is None:
            level, text = DiagnosticStatus.WARN, 'no GNSS fix yet'
        elif not est.valid:
            level, text = DiagnosticStatus.ERROR, est.status
        else:
            level = DiagnosticStatus.WARN if est.status else DiagnosticStatus.OK
            text = est.status or f'tracking on {est.track_id}'
        values = {f'accepted {k}': v for k, v in sorted(self.core.accepted.items())}
        values.update({f'rejected {k}': v for k, v in sorted(self.core.rejected.items())})
        values['rejected total'] = sum(self.core.rejected.values())
        values.update(getattr(self.core, 'counters', {}))
        if est is not None:
            values['branch probability'] = f'{est.branch_probability:.3f}'
            values['hypotheses'] = est.hypotheses
        values['states published'] = self.published
        self.diag_pub.publish(ros.diagnostics(now.to_msg(), f'{self.get_fully_qualified_name()}: estimate',
                                              self.get_namespace(), level, text, values))


def main(args: list[str] | None = None) -> None:
    ros.run_node(EstimatorNode, args)


if __name__ == '__main__':
    main()
