"""Estimator node: GNSS + tachograph + IMU -> TramState on the track map.

Subscribes (relative names, so a tram namespace works):
    gnss/fix      sensor_msgs/NavSatFix
    tacho/twist   geometry_msgs/TwistStamped (speed in twist.linear.x)
    imu/data      sensor_msgs/Imu (longitudinal acceleration in linear_acceleration.x; the
                  yaw rate in angular_velocity.z where its covariance is given)
Publishes:
    state         rcas_msgs/TramState at rate_hz
    /diagnostics  diagnostic_msgs/DiagnosticArray at 1 Hz
"""

from __future__ import annotations

import math

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import TwistStamped
from sensor_msgs.msg import Imu, NavSatFix, NavSatStatus

from rcas_common import ros
from rcas_common.track_map import RUNNING_SIDES, default_map_path, load_map
from rcas_estimator.estimator import Estimate, config_from_params, running_side_message
from rcas_estimator.network import BRANCH_RULES, make_estimator
from rcas_msgs.msg import TrackPlace, TramState

MAX_ALTERNATIVES = 8   # places published beside the best (the rest carry a negligible share)


class EstimatorNode(ros.GuardedNode):
    def __init__(self, **kwargs) -> None:
        super().__init__('estimator', **kwargs)
        p = self._declare()
        track_map = load_map(p['map_file'] or default_map_path())
        self.get_logger().info(f'map {p["map_file"] or default_map_path()}: {track_map.report}')
        config = config_from_params(p)
        self.core = make_estimator(track_map, config, p['branch_rule'])   # refuses an unknown track_id
        self.map_digest = track_map.digest
        self.station_id = p['station_id']
        self.frame_id = track_map.report.crs
        self.published = 0
        self.pub = self.create_publisher(TramState, 'state', ros.STATE_QOS)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        # The fix last: an executor takes ready subscriptions in this order, so a fix that
        # publishes (publish_on_fix) sees the speed and acceleration of the same instant.
        self.create_subscription(Imu, 'imu/data', self.on_imu, ros.SENSOR_QOS)
        self.create_subscription(TwistStamped, 'tacho/twist', self.on_speed, ros.SENSOR_QOS)
        self.create_subscription(NavSatFix, 'gnss/fix', self.on_fix, ros.SENSOR_QOS)
        self.period_s = 1.0 / p['rate_hz']
        self.publish_on_fix = p['publish_on_fix']
        self.last_published_t = -math.inf
        self.create_timer(self.period_s, self.on_tick)
        self.create_timer(1.0, self.on_diagnostics)

    def _declare(self) -> dict:
        d = {
            'map_file': ('', ros.plain_param('Track map GeoJSON (empty: the bundled depot track)')),
            'track_id': ('', ros.plain_param('Track to estimate on (empty: nearest to the first fix)')),
            'station_id': (1, ros.int_param('ETSI station id of this tram', 0, 4294967295)),
            'rate_hz': (10.0, ros.float_param('Estimate publication rate', 1.0, 100.0)),
            'publish_on_fix': (True, ros.plain_param(
                'Publish the estimate at each position fix (the timer then only when no fix has come '
                'for a period: dead reckoning); false: at the timer only, as the paper')),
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
            'max_speed_std_mps': (3.0, ros.float_param('Estimate invalid above this v std, m/s', 0.1, 100.0)),
            'gnss_timeout_s': (2.0, ros.float_param('No-GNSS time before dead reckoning is reported', 0.1, 60.0)),
            'max_speed_mps': (30.0, ros.float_param(
                'Tachograph readings above are out of range; the estimated speed is held below it + 2 m/s',
                1.0, 100.0)),
            'max_tram_accel_mps2': (4.0, ros.float_param('Bound of the estimated |acceleration|, m/s^2', 0.5, 10.0)),
            'max_dead_reckoning_s': (120.0, ros.float_param(
                'Without a position fix for longer the estimate is dropped and starts again from GNSS, s',
                1.0, 3600.0)),
            'min_fix_std_m': (0.02, ros.float_param(
                "Floor of a fix's reported standard deviation (NavSatFix position_covariance), m", 0.001, 10.0)),
            'imu_gravity_compensated': (False, ros.plain_param(
                'True when the IMU driver removed gravity from linear_acceleration (REP 145: it is included; '
                'then it is removed with the IMU orientation where given, else with the map grade)')),
            'standstill_speed_std_mps': (0.0, ros.float_param(
                'Two tachograph readings of 0 in a row (no wheel pulses: standing) are weighed with this '
                'standard deviation instead of var_v, m/s (0: as any reading, the paper)', 0.0, 1.0)),
            'running_side': ('', ros.plain_param(
                "'right' or 'left': the side trams run on in double-track streets, so each of the two "
                "tracks is driven one way and a hypothesis driving one against it loses weight; '': unknown")),
        }
        out = ros.declare_parameters(self, d)
        if out['driving_direction'] == 0:
            raise ros.ConfigError('driving_direction must be +1 or -1')
        if out['running_side'] and out['running_side'] not in RUNNING_SIDES:
            raise ros.ConfigError(running_side_message(out['running_side']))
        if out['branch_rule'] not in ('single_track',) + BRANCH_RULES:
            raise ros.ConfigError(f"branch_rule must be one of {('single_track',) + BRANCH_RULES}, "
                             f"got {out['branch_rule']!r}")
        return out

    # -- inputs ------------------------------------------------------------------

    def on_fix(self, msg: NavSatFix) -> None:
        # NO_FIX (-1) carries no position; FIX, SBAS and GBAS (RTK) do, weighted by their
        # own covariance (ENU, m^2) where the driver reports one, var_s where it does not.
        has_fix = msg.status.status >= NavSatStatus.STATUS_FIX
        cov = None
        if msg.position_covariance_type != NavSatFix.COVARIANCE_TYPE_UNKNOWN:
            c = msg.position_covariance
            cov = (float(c[0]), float(c[1]), float(c[4]))
        t = ros.to_sec(msg.header.stamp)
        reason = self.core.add_gnss(t, msg.latitude, msg.longitude, has_fix, cov)
        self._log(reason, 'GNSS fix')
        if self.publish_on_fix and reason is None and has_fix and t > self.last_published_t:
            # Event-driven: predict to the fix's stamp, update, publish now. Braking,
            # decision and warning follow this fix at once instead of waiting for the
            # next tick (up to a period: 1.4 m at 50 km/h).
            self.publish(t)

    def on_speed(self, msg: TwistStamped) -> None:
        self._log(self.core.add_speed(ros.to_sec(msg.header.stamp), msg.twist.linear.x),
                  'tachograph speed')

    def on_imu(self, msg: Imu) -> None:
        # orientation_covariance[0] = -1: no orientation (REP 145); else its pitch tells
        # how much of linear_acceleration.x is gravity
        pitch_sin = None
        q = msg.orientation
        norm = q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w
        if msg.orientation_covariance[0] != -1.0 and abs(norm - 1.0) < 0.01:
            pitch_sin = 2.0 * (q.x * q.z - q.w * q.y)  # world z of the body x axis: its rise, nose up > 0
        t = ros.to_sec(msg.header.stamp)
        self._log(self.core.add_accel(t, msg.linear_acceleration.x, pitch_sin), 'IMU acceleration')
        # angular_velocity_covariance[0] = -1: no rates; else its yaw rate (z, REP 103)
        # tells the legs of a switch apart by how the tram turns
        if msg.angular_velocity_covariance[0] != -1.0:
            var = msg.angular_velocity_covariance[8]
            self._log(self.core.add_yaw_rate(t, msg.angular_velocity.z, var if var > 0.0 else None),
                      'IMU yaw rate')

    def _log(self, reason: str | None, what: str) -> None:
        if reason is not None:
            self.get_logger().warning(f'rejected {what}: {reason}', throttle_duration_sec=1.0)

    # -- outputs -----------------------------------------------------------------

    def on_tick(self) -> None:
        now = self.get_clock().now().nanoseconds * 1e-9
        if self.publish_on_fix and now - self.last_published_t < self.period_s - 1e-6:
            return   # a fix was published within the last period
        self.publish(now)

    def publish(self, t: float) -> None:
        self.core.process(t)
        self.pub.publish(self.to_msg(self.core.estimate(t), t))
        self.last_published_t = t
        self.published += 1

    def on_fault(self, text: str) -> None:
        # a callback raised: say so at once, then in every state for fault_hold_s
        now = self.get_clock().now().nanoseconds * 1e-9
        self.pub.publish(self.to_msg(None, now))

    def to_msg(self, est: Estimate | None, now: float) -> TramState:
        msg = TramState()
        msg.header.frame_id = self.frame_id
        msg.station_id = self.station_id
        msg.map_digest = self.map_digest
        fault = self.fault(now)
        if fault is not None:
            est = None
        if est is None:
            # Fail loud: an explicit invalid state instead of silence.
            msg.header.stamp = ros.to_stamp(now)
            msg.s_m = msg.speed_mps = msg.acceleration_mps2 = math.nan
            msg.latitude_deg = msg.longitude_deg = msg.heading_deg = math.nan
            msg.covariance = [math.nan] * 9
            msg.direction = self.core.config.direction
            msg.branch_probability = 0.0
            msg.valid = False
            msg.status = f'internal error: {fault}' if fault else self.core.no_estimate_reason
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
        msg.alternatives = [TrackPlace(track_id=a.track_id, s_m=a.s_m, direction=a.direction,
                                       probability=a.probability) for a in est.alternatives[:MAX_ALTERNATIVES]]
        msg.valid = est.valid
        msg.status = est.status
        return msg

    def on_diagnostics(self) -> None:
        now = self.get_clock().now()
        est = self.core.estimate(now.nanoseconds * 1e-9)
        if est is None:
            level, text = DiagnosticStatus.WARN, self.core.no_estimate_reason
        elif not est.valid:
            level, text = DiagnosticStatus.ERROR, est.status
        else:
            level = DiagnosticStatus.WARN if est.status else DiagnosticStatus.OK
            text = est.status or f'tracking on {est.track_id}'
        values = {f'accepted {k}': v for k, v in sorted(self.core.accepted.items())}
        values.update({f'rejected {k}': v for k, v in sorted(self.core.rejected.items())})
        values['rejected total'] = sum(self.core.rejected.values())
        values.update(self.core.counters)
        values['IMU gravity removed by'] = self.core.gravity_from
        if est is not None:
            values['branch probability'] = f'{est.branch_probability:.3f}'
            values['hypotheses'] = est.hypotheses
        values['states published'] = self.published
        values.update(self.fault_values())
        fault = self.fault(now.nanoseconds * 1e-9)
        if fault is not None:
            level, text = DiagnosticStatus.ERROR, f'internal error: {fault}'

        self.diag_pub.publish(ros.diagnostics(now.to_msg(), f'{self.get_fully_qualified_name()}: estimate',
                                              self.get_namespace(), level, text, values))


def main(args: list[str] | None = None) -> None:
    ros.run_node(EstimatorNode, args)


if __name__ == '__main__':
    main()
