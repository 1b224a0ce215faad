"""Tachograph driver node: the speed from a CAN bus -> tacho/twist (geometry_msgs/TwistStamped).

The frame and signal come from a DBC file (`dbc_file`, default the bundled J1939 TCO1)
and `signal_name`; the bus from python-can (`can_interface` socketcan on `can_channel`
can0, or virtual for tests). Each reading is stamped with the frame's receive time and
published with the speed magnitude in twist.linear.x (the estimator's convention).
/diagnostics at 1 Hz: frames, readings, rejections by reason; an ERROR when no speed
has come for `silence_timeout_s` (the tachograph sends TCO1 every 50 ms).
"""

from __future__ import annotations

import queue
import time
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import TwistStamped

from rcas_common import ros
from rcas_common.paths import share_file
from rcas_drivers.can_tacho import TachoDecoder, TachoError


def default_dbc() -> Path:
    return share_file('rcas_drivers', 'config/tco1.dbc')


class TachoDriverNode(ros.GuardedNode):
    def __init__(self, **kwargs) -> None:
        super().__init__('tacho_driver', **kwargs)
        p = ros.declare_parameters(self, {
            'can_interface': ('socketcan', ros.plain_param('python-can interface: socketcan, virtual, ...')),
            'can_channel': ('can0', ros.plain_param('CAN channel (socketcan: the network interface)')),
            'dbc_file': ('', ros.plain_param('DBC of the speed frame ("" the bundled J1939 TCO1)')),
            'signal_name': ('TachographVehicleSpeed', ros.plain_param('The speed signal in the DBC')),
            'frame_id': ('base_link', ros.plain_param('frame_id of the readings')),
            'silence_timeout_s': (1.0, ros.float_param('No speed for longer: ERROR', 0.1, 60.0)),
        })
        try:
            self.decoder = TachoDecoder(Path(p['dbc_file'] or default_dbc()), p['signal_name'])
        except TachoError as exc:
            raise ros.ConfigError(str(exc)) from exc
        import can

        try:
            self.bus = can.Bus(interface=p['can_interface'], channel=p['can_channel'],
                               can_filters=[{'can_id': self.decoder.frame_id, 'can_mask': 0x1FFFFFFF,
                                             'extended': self.decoder.message.is_extended_frame}])
        except (can.CanError, OSError, ValueError, ImportError) as exc:
            raise ros.ConfigError(f"CAN {p['can_interface']}:{p['can_channel']}: {exc}") from exc
        self.frame_id = p['frame_id']
        self.silence_timeout_s = p['silence_timeout_s']
        self.frames: queue.Queue = queue.Queue(maxsize=10_000)
        self.readings = 0
        self.last_reading_s = time.time()
        self.last_speed_mps = float('nan')
        self.pub = self.create_publisher(TwistStamped, 'tacho/twist', ros.SENSOR_QOS)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.notifier = can.Notifier(self.bus, [self.on_frame], timeout=0.2)
        self.create_timer(0.02, self.drain)
        self.create_timer(1.0, self.on_diagnostics)
        self.get_logger().info(f"speed from {self.decoder.signal_name} in frame 0x{self.decoder.frame_id:X} "
                               f"on {p['can_interface']}:{p['can_channel']}")

    def on_frame(self, msg) -> None:
        """python-can's notifier thread: queue the frame for the executor."""
        try:
            self.frames.put_nowait((msg.arbitration_id, bytes(msg.data), msg.timestamp))
        except queue.Full:
            pass

    def drain(self) -> None:
        while True:
            try:
                arbitration_id, data, t = self.frames.get_nowait()
            except queue.Empty:
                return
            r = self.decoder.decode(arbitration_id, data, t)
            if r is None:
                continue
            self.readings += 1
            self.last_reading_s, self.last_speed_mps = time.time(), r.speed_mps
            tw = TwistStamped()
            tw.header.stamp, tw.header.frame_id = ros.to_stamp(r.t_s), self.frame_id
            tw.twist.linear.x = r.speed_mps
            self.pub.publish(tw)

    def on_diagnostics(self) -> None:
        d = self.decoder
        quiet = time.time() - self.last_reading_s
        if quiet > self.silence_timeout_s:
            level, text = DiagnosticStatus.ERROR, f'no speed from the tachograph for {quiet:.1f} s'
        else:
            level, text = DiagnosticStatus.OK, f'{self.last_speed_mps * 3.6:.1f} km/h'
        values = {'frames': d.frames, 'readings': self.readings}
        values.update({f'rejected: {k}': v for k, v in sorted(d.rejected.items())})
        self.publish_status(self.diag_pub, 'tachograph', level, text, values)

    def destroy_node(self) -> None:
        self.notifier.stop()
        self.bus.shutdown()
        super().destroy_node()


def main(args: list[str] | None = None) -> None:
    ros.run_node(TachoDriverNode, args)


if __name__ == '__main__':
    main()
