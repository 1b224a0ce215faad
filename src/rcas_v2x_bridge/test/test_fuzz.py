"""Fuzzing the bridge through DDS: malformed frames are rejected, counted in /diagnostics, and
nothing is published from them.

Malformed means random bytes, every truncation of valid frames (unsigned and, when the
captures are here, signed), and bit flips in the fields where a CAM/DENM frame admits one
value (GN version and next headers, header type, payload length, BTP port, ItsPduHeader).
A flip inside a *value* (a speed, a latitude) yields another well-formed CAM; no decoder
can tell it from a real one -- the 802.11 FCS and the 1609.2 signature are what catch
those -- so random-position flips are fed separately and only required not to crash and
to be either published or counted, one or the other, for every frame.
"""

from __future__ import annotations

import random

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter

from rcas_common import ros
from rcas_common.paths import shared_data_dir
from rcas_common.testing import ros_context, spin_until
from rcas_msgs.msg import Cam, Denm, RadioFrame
from rcas_v2x_bridge.cam_codec import CamFields
from rcas_v2x_bridge.denm_codec import DenmFields
from rcas_v2x_bridge.its import generation_delta_time, timestamp_its_ms
from rcas_v2x_bridge.link import gn_packets
from rcas_v2x_bridge.node import V2xBridgeNode
from rcas_v2x_bridge.station import cam_packet, denm_packet, source_vector

CAPTURES = shared_data_dir() / 'v2x-captures'


def valid_frames(t: float, speed_mps: float = 10.0) -> tuple[bytes, bytes, list[bytes]]:
    cam = CamFields(7, 11, generation_delta_time(t), 49.8193888, 18.2516073, position_confidence_m=1.0,
                    heading_deg=72.0, speed_mps=speed_mps, vehicle_length_m=31.4, vehicle_width_m=2.4,
                    longitudinal_acceleration_mps2=-1.0, vehicle_role='publicTransport')
    denm = DenmFields(7, 7, 3, timestamp_its_ms(t), timestamp_its_ms(t), 49.82, 18.25, 11,
                      validity_duration_s=2.0, transmission_interval_s=0.5, cause_code=97, sub_cause_code=1)
    signed = []
    if CAPTURES.exists():
        signed = [gn for _, gn in gn_packets(CAPTURES / 'scapy_CAM_Recording.pcap') if isinstance(gn, bytes)]
    return (cam_packet(cam, t), denm_packet(denm, source_vector(7, 11, t, 49.82, 18.25, 10.0, 72.0), 1, 500),
            signed)


def flip(data: bytes, bit: int) -> bytes:
    b = bytearray(data)
    b[bit // 8] ^= 0x80 >> (bit % 8)
    return bytes(b)


def structural_flips(data: bytes, header_type: int) -> list[bytes]:
    """Single-bit flips in fields that admit one value in this frame."""
    out = [flip(data, bit) for bit in range(8)]                        # GN version | next header
    out += [flip(data, 32 + bit) for bit in range(4)]                  # common header next header
    # Header type: a flip to another supported type of the same layout (SHB <-> TSB,
    # GBC circle <-> rectangle/ellipse) is a well-formed packet, so those bits are left out.
    same_layout = {0x50: (7,), 0x40: (6, 7)}[header_type]
    out += [flip(data, 40 + bit) for bit in range(8) if bit not in same_layout]
    plen = int.from_bytes(data[8:10], 'big')
    out += [flip(data, 64 + bit) for bit in range(16) if not plen & (0x8000 >> bit)]   # length grows
    btp = len(data) - plen
    out += [flip(data, 8 * btp + bit) for bit in range(16)]           # BTP destination port
    out += [flip(data, 8 * (btp + 4) + bit) for bit in range(16)]     # protocolVersion, messageID
    return out


def malformed(rng: random.Random, t: float) -> list[bytes]:
    cam, denm, signed = valid_frames(t)
    frames = [bytes(rng.getrandbits(8) for _ in range(rng.randrange(0, 400))) for _ in range(4000)]
    frames += [bytes([0x11]) + bytes(rng.getrandbits(8) for _ in range(rng.randrange(0, 200)))
               for _ in range(1500)]                                   # a plausible first byte
    for valid in (cam, denm, *signed):
        frames += [valid[:n] for n in range(len(valid))]               # every truncation
    for k in range(40):                                                # other times and speeds
        c, d, _ = valid_frames(t + 0.37 * k, rng.uniform(0.0, 20.0))
        frames += structural_flips(c, 0x50) + structural_flips(d, 0x40)
    return frames


def feed(ex, air, bridge, frames, counted) -> None:
    for k in range(0, len(frames), 50):
        chunk = frames[k:k + 50]
        before = counted()
        for data in chunk:
            air.publish(RadioFrame(data=data))
        assert spin_until(ex, lambda: counted() >= before + len(chunk), timeout_s=10.0), (k, counted())


def test_ten_thousand_malformed_frames_are_rejected_counted_and_never_published():
    rng = random.Random(20261213)
    with ros_context() as ctx:
        bridge = V2xBridgeNode(context=ctx, namespace='/tram_b', parameter_overrides=[
            Parameter('station_id', value=2), Parameter('radio', value='dds'),
            # every frame to the decoder: none set aside unread for its GN position
            Parameter('ignore_off_track_m', value=0.0), Parameter('ignore_beyond_m', value=0.0),
            Parameter('thin_interval_s', value=0.0)])
        probe = Node('probe', context=ctx)
        published: list = []
        probe.create_subscription(Cam, '/tram_b/v2x/cam_received', published.append, ros.STATE_QOS)
        probe.create_subscription(Denm, '/tram_b/v2x/denm_received', published.append, ros.STATE_QOS)
        diags: list[DiagnosticArray] = []
        probe.create_subscription(DiagnosticArray, '/diagnostics', diags.append, 10)
        air = probe.create_publisher(RadioFrame, ros.RADIO_FRAME_TOPIC, ros.RADIO_QOS)
        ex = SingleThreadedExecutor(context=ctx)
        for n in (bridge, probe):
            ex.add_node(n)
        assert spin_until(ex, lambda: air.get_subscription_count() >= 1)
        t = bridge.now_s()
        frames = malformed(rng, t)
        assert len(frames) >= 10_000

        def rejected() -> int:
            return sum(v for k, v in bridge.counts.items() if k.startswith('packet rejected'))

        feed(ex, air, bridge, frames, rejected)
        ex.spin_once(timeout_sec=0.1)
        assert published == []
        assert rejected() == len(frames)

        # /diagnostics says the same: a WARN status whose rejected counts add up to every frame
        def counted_in_diagnostics() -> int:
            for d in reversed(diags):
                for s in d.status:
                    if s.name.endswith('v2x_bridge: radio'):
                        return sum(int(kv.value) for kv in s.values if kv.key.startswith('packet rejected'))
            return -1
        assert spin_until(ex, lambda: counted_in_diagnostics() == len(frames), timeout_s=5.0)
        reasons = {k for k in bridge.counts if k.startswith('packet rejected')}
        assert len(reasons) < 40          # stable reasons, not one per frame

        # random flips anywhere: every frame is either published or counted, and nothing crashes
        cam, denm, _ = valid_frames(t + 1.0)
        mutants = [flip(rng.choice((cam, denm)), rng.randrange(8 * 60)) for _ in range(2000)]
        base_rejected = rejected() + sum(v for k, v in bridge.counts.items()
                                         if k.startswith(('CAM rejected', 'DENM rejected', 'own')))

        def accounted() -> int:
            return (rejected() + sum(v for k, v in bridge.counts.items()
                                     if k.startswith(('CAM rejected', 'DENM rejected', 'own')))
                    - base_rejected + len(published))
        feed(ex, air, bridge, mutants, accounted)
        assert accounted() == len(mutants)
        print(f'random flips: {len(published)} of {len(mutants)} decoded to a well-formed CAM/DENM')
        for n in (bridge, probe):
            n.destroy_node()
