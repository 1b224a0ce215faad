"""rcas_msgs/Cam and Denm <-> the codec's SI dataclasses (no rclpy needed).

The message stamp of a CAM is its generation time: on send the bridge's clock,
on receive reconstructed from generationDeltaTime and the arrival time.
"""

from __future__ import annotations

import math

from rcas_common import ros
from rcas_msgs.msg import Cam, Denm
from rcas_v2x_bridge.cam_codec import CamFields
from rcas_v2x_bridge.denm_codec import DenmFields
from rcas_v2x_bridge.its import (
    generation_delta_time,
    generation_time_from_delta,
    timestamp_its_ms,
    unix_s_from_timestamp_its,
)

VEHICLE_ROLES = {Cam.VEHICLE_ROLE_PUBLIC_TRANSPORT: 'publicTransport', 0: 'default'}
ROLE_CODES = {name: code for code, name in VEHICLE_ROLES.items()}
TERMINATION = {Denm.TERMINATION_IS_CANCELLATION: 'isCancellation',
               Denm.TERMINATION_IS_NEGATION: 'isNegation'}
TERMINATION_CODES = {name: code for code, name in TERMINATION.items()}


def cam_fields(cam: Cam) -> CamFields:
    role = VEHICLE_ROLES.get(cam.vehicle_role)
    return CamFields(
        station_id=cam.station_id, station_type=cam.station_type,
        generation_delta_time=generation_delta_time(ros.to_sec(cam.header.stamp)),
        latitude_deg=cam.latitude_deg, longitude_deg=cam.longitude_deg, altitude_m=cam.altitude_m,
        position_confidence_m=cam.position_confidence_m, heading_deg=cam.heading_deg,
        speed_mps=cam.speed_mps, speed_confidence_mps=cam.speed_confidence_mps,
        vehicle_length_m=cam.vehicle_length_m, vehicle_width_m=cam.vehicle_width_m,
        longitudinal_acceleration_mps2=cam.longitudinal_acceleration_mps2, vehicle_role=role)


def cam_message(f: CamFields, received_unix_s: float) -> Cam:
    cam = Cam()
    cam.header.stamp = ros.to_stamp(generation_time_from_delta(f.generation_delta_time, received_unix_s))
    cam.header.frame_id = 'wgs84'
    cam.station_id, cam.station_type = f.station_id, f.station_type
    cam.generation_delta_time = f.generation_delta_time
    cam.latitude_deg, cam.longitude_deg, cam.altitude_m = f.latitude_deg, f.longitude_deg, f.altitude_m
    cam.position_confidence_m = f.position_confidence_m
    cam.heading_deg, cam.speed_mps, cam.speed_confidence_mps = f.heading_deg, f.speed_mps, f.speed_confidence_mps
    cam.longitudinal_acceleration_mps2 = f.longitudinal_acceleration_mps2
    cam.vehicle_length_m, cam.vehicle_width_m = f.vehicle_length_m, f.vehicle_width_m
    cam.vehicle_role = ROLE_CODES.get(f.vehicle_role, 0)
    return cam


def denm_fields(d: Denm) -> DenmFields:
    return DenmFields(
        station_id=d.station_id, originating_station_id=d.originating_station_id,
        sequence_number=d.sequence_number,
        detection_time_its_ms=timestamp_its_ms(ros.to_sec(d.detection_time)),
        reference_time_its_ms=timestamp_its_ms(ros.to_sec(d.reference_time)),
        event_latitude_deg=d.event_latitude_deg, event_longitude_deg=d.event_longitude_deg,
        station_type=d.station_type, validity_duration_s=d.validity_duration_s,
        transmission_interval_s=d.transmission_interval_s,
        termination=TERMINATION.get(d.termination),
        cause_code=d.cause_code, sub_cause_code=d.sub_cause_code)


def denm_message(f: DenmFields, received_unix_s: float) -> Denm:
    d = Denm()
    d.header.stamp = ros.to_stamp(received_unix_s)
    d.station_id, d.originating_station_id = f.station_id, f.originating_station_id
    d.sequence_number = f.sequence_number
    d.detection_time = ros.to_stamp(unix_s_from_timestamp_its(f.detection_time_its_ms))
    d.reference_time = ros.to_stamp(unix_s_from_timestamp_its(f.reference_time_its_ms))
    d.termination = TERMINATION_CODES.get(f.termination, Denm.TERMINATION_NONE)
    d.station_type = f.station_type
    d.event_latitude_deg, d.event_longitude_deg = f.event_latitude_deg, f.event_longitude_deg
    d.cause_code = f.cause_code if f.cause_code is not None else 0
    d.sub_cause_code = f.sub_cause_code
    d.validity_duration_s = f.validity_duration_s
    d.transmission_interval_s = f.transmission_interval_s if math.isfinite(f.transmission_interval_s) else 0.0
    return d
