"""The messages a tram's sensors and the other trams' OBUs put into scenario bags.

One home for how a scenario writes a GNSS fix, an IMU sample, a tachograph
reading, a CAM and the ground truth, so every generator (depot field tests,
network runs, closed-loop conflicts) produces the same message shapes.
"""

from __future__ import annotations

import math

from geometry_msgs.msg import TwistStamped
from sensor_msgs.msg import Imu, NavSatFix, NavSatStatus

from rcas_common import ros
from rcas_msgs.msg import Cam, GroundTruth, RadioFrame
from rcas_v2x_bridge import convert, pki, station
from rcas_v2x_bridge.its import generation_delta_time
from rcas_v2x_bridge.security import Signer


def gnss_fix(t_unix: float, lat: float, lon: float, std_m: float, altitude_m: float = math.nan) -> NavSatFix:
    """A GPS fix with a diagonal covariance of std_m per horizontal axis (2 std_m vertical)."""
    fix = NavSatFix()
    fix.header.stamp, fix.header.frame_id = ros.to_stamp(t_unix), 'gnss'
    fix.status.status, fix.status.service = NavSatStatus.STATUS_FIX, NavSatStatus.SERVICE_GPS
    fix.latitude, fix.longitude, fix.altitude = lat, lon, altitude_m
    var = std_m ** 2
    fix.position_covariance = [var, 0.0, 0.0, 0.0, var, 0.0, 0.0, 0.0, 4 * var]
    fix.position_covariance_type = NavSatFix.COVARIANCE_TYPE_DIAGONAL_KNOWN
    return fix


def imu_accel(t_unix: float, accel_mps2: float, std_mps2: float,
              yaw_rate_rps: float | None = None, yaw_std_rps: float = 0.0) -> Imu:
    """An IMU sample carrying the longitudinal acceleration and, where given, the yaw rate
    (no orientation; no rates at all without ``yaw_rate_rps``)."""
    imu = Imu()
    imu.header.stamp, imu.header.frame_id = ros.to_stamp(t_unix), 'imu'
    imu.orientation_covariance[0] = -1.0
    if yaw_rate_rps is None:
        imu.angular_velocity_covariance[0] = -1.0
    else:
        imu.angular_velocity.z = float(yaw_rate_rps)
        w = yaw_std_rps ** 2
        imu.angular_velocity_covariance = [w, 0.0, 0.0, 0.0, w, 0.0, 0.0, 0.0, w]
    imu.linear_acceleration.x = float(accel_mps2)
    var = std_mps2 ** 2
    imu.linear_acceleration_covariance = [var, 0.0, 0.0, 0.0, var, 0.0, 0.0, 0.0, var]
    return imu


def tacho_speed(t_unix: float, speed_mps: float) -> TwistStamped:
    """A tachograph reading (speed magnitude in twist.linear.x)."""
    tw = TwistStamped()
    tw.header.stamp, tw.header.frame_id = ros.to_stamp(t_unix), 'base_link'
    tw.twist.linear.x = float(speed_mps)
    return tw


def tram_cam(t_unix: float, station_id: int, lat: float, lon: float, heading_deg: float,
             speed_mps: float, length_m: float, width_m: float = 2.48, accel_mps2: float = 0.0,
             position_confidence_m: float = math.nan, speed_confidence_mps: float = math.nan,
             altitude_m: float = math.nan) -> Cam:
    """Another tram's CAM as the bridge delivers it (SI units)."""
    cam = Cam()
    cam.header.stamp, cam.header.frame_id = ros.to_stamp(t_unix), 'wgs84'
    cam.station_id, cam.station_type = station_id, Cam.STATION_TYPE_TRAM
    cam.generation_delta_time = generation_delta_time(t_unix)
    cam.latitude_deg, cam.longitude_deg, cam.altitude_m = lat, lon, altitude_m
    cam.position_confidence_m = position_confidence_m
    cam.heading_deg, cam.speed_mps, cam.speed_confidence_mps = heading_deg, float(speed_mps), speed_confidence_mps
    cam.longitudinal_acceleration_mps2 = float(accel_mps2)
    cam.vehicle_length_m, cam.vehicle_width_m = length_m, width_m
    cam.vehicle_role = Cam.VEHICLE_ROLE_PUBLIC_TRANSPORT
    return cam


_SIGNERS: dict[int, Signer] = {}


def signer(station_id: int) -> Signer:
    """The station's signer with its ticket from the test PKI (one per station, so the
    one-second certificate rule runs over each station's own CAMs)."""
    if station_id not in _SIGNERS:
        _SIGNERS[station_id] = Signer(pki.test_pki().ticket(station_id))
    return _SIGNERS[station_id]


def cam_frame(cam: Cam, signed: bool = True) -> RadioFrame:
    """The CAM as the other tram's bridge puts it on the air: GN + BTP-B + UPER bytes,
    signed with the station's test-PKI ticket (the certificate at least once a second)."""
    t = ros.to_sec(cam.header.stamp)
    frame = RadioFrame()
    frame.header.stamp = cam.header.stamp
    frame.data = station.cam_packet(convert.cam_fields(cam), t, signer(cam.station_id) if signed else None)
    return frame


def ground_truth(t_unix: float, track_id: str, s_m: float, speed_mps: float, accel_mps2: float,
                 gap_m: float = math.nan, warning_condition: bool = False,
                 braking: bool = False) -> GroundTruth:
    gt = GroundTruth()
    gt.header.stamp, gt.header.frame_id = ros.to_stamp(t_unix), 'truth'
    gt.track_id = track_id
    gt.s_m, gt.speed_mps, gt.acceleration_mps2 = float(s_m), float(speed_mps), float(accel_mps2)
    gt.gap_m = float(gap_m)
    gt.warning_condition, gt.braking = bool(warning_condition), bool(braking)
    return gt
