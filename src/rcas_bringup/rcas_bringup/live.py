"""Live inputs for graphs running on the wall clock (tests, benches): another tram's signed
CAMs on the UDP radio, and my tram's GNSS fixes along a track."""

from __future__ import annotations

import socket

from sensor_msgs.msg import NavSatFix

from rcas_bringup.sensors import gnss_fix
from rcas_common.track_map import TrackMap
from rcas_v2x_bridge.cam_codec import CamFields
from rcas_v2x_bridge.its import generation_delta_time
from rcas_v2x_bridge.pki import test_pki
from rcas_v2x_bridge.radio import DEFAULT_GROUP
from rcas_v2x_bridge.security import Signer
from rcas_v2x_bridge.station import cam_packet


class StandingTram:
    """A tram standing at a track point, sending signed CAMs (test PKI) to the UDP radio."""

    def __init__(self, station_id: int, track: TrackMap, track_id: str, s_m: float, port: int,
                 period_s: float = 1.0) -> None:
        self.station_id, self.port, self.period_s = station_id, port, period_s
        self.point = track.point_at(track_id, s_m)
        self.signer = Signer(test_pki().ticket(station_id))
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, socket.inet_aton('127.0.0.1'))
        self.sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 1)
        self.next_s = 0.0
        self.sent = 0

    def tick(self, now: float) -> None:
        """Send a CAM when one is due (1 Hz: ETSI's rate for a standing vehicle)."""
        if now < self.next_s:
            return
        p = self.point
        cam = CamFields(self.station_id, 11, generation_delta_time(now), p.latitude_deg, p.longitude_deg,
                        position_confidence_m=1.0, heading_deg=p.heading_deg, speed_mps=0.0,
                        vehicle_length_m=15.1, vehicle_width_m=2.48, longitudinal_acceleration_mps2=0.0,
                        vehicle_role='publicTransport')
        self.sock.sendto(cam_packet(cam, now, self.signer), (DEFAULT_GROUP, self.port))
        self.sent += 1
        self.next_s = max(self.next_s + self.period_s, now)

    def close(self) -> None:
        self.sock.close()


def fix_on_track(track: TrackMap, track_id: str, s_m: float, t_unix: float, std_m: float = 0.5) -> NavSatFix:
    p = track.point_at(track_id, s_m)
    return gnss_fix(t_unix, p.latitude_deg, p.longitude_deg, std_m)
