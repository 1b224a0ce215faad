"""GNSS driver node: NMEA 0183 from a receiver -> gnss/fix (sensor_msgs/NavSatFix).

    port: /dev/ttyUSB0 (serial, at `baud`), tcp://HOST:PORT (a receiver or an NTRIP-style
          caster of NMEA), udp://:PORT (datagrams of sentences)

A reader thread reads lines; the executor assembles epochs (rcas_drivers.nmea) every
20 ms and publishes one NavSatFix per epoch, with the status from the GGA quality and the
covariance from GST (else HDOP). /diagnostics at 1 Hz: sentences, fixes, rejections by
reason, the receiver's clock against the system's (CAM times are TAI-based: above
`max_clock_offset_s` it is a WARN), and an ERROR when the receiver has gone quiet.
"""

from __future__ import annotations

import queue
import socket
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from sensor_msgs.msg import NavSatFix, NavSatStatus

from rcas_common import ros
from rcas_drivers.nmea import ClockMonitor, EpochAssembler, GnssFix, UereTable, split_sentences

MAX_LINE_BYTES = 4096     # NMEA sentences are at most 82 characters: longer is another protocol's bytes
SERVICE = NavSatStatus.SERVICE_GPS | NavSatStatus.SERVICE_GLONASS | NavSatStatus.SERVICE_GALILEO \
    | NavSatStatus.SERVICE_COMPASS


class LineReader:
    """Lines from a serial port, TCP or UDP, into a queue, reconnecting after errors."""

    def __init__(self, port: str, baud: int, out: queue.Queue, reconnect_s: float, log) -> None:
        self.port, self.baud, self.out, self.reconnect_s, self.log = port, baud, out, reconnect_s, log
        self.stop = threading.Event()
        self.open = threading.Event()          # the port is open (set again after each reconnect)
        self.errors = 0
        self.thread = threading.Thread(target=self.run, name='rcas-nmea', daemon=True)

    def start(self) -> None:
        self.thread.start()

    def run(self) -> None:
        while not self.stop.is_set():
            try:
                if self.port.startswith('udp://'):
                    self.read_udp()
                else:
                    self.read_stream()
            except Exception as exc:  # noqa: BLE001 -- a lost port is retried, never fatal
                self.errors += 1
                self.log(f'receiver port {self.port}: {type(exc).__name__}: {exc}; retrying in '
                         f'{self.reconnect_s:.1f} s')
                self.stop.wait(self.reconnect_s)

    def read_stream(self) -> None:
        import serial

        url = 'socket://' + self.port[len('tcp://'):] if self.port.startswith('tcp://') else self.port
        with serial.serial_for_url(url, baudrate=self.baud, timeout=0.2) as port:
            self.open.set()
            partial = b''
            while not self.stop.is_set():
                line = port.readline()
                if not line:
                    continue
                if not line.endswith(b'\n') and len(partial) + len(line) < MAX_LINE_BYTES:
                    # readline's timeout ran out mid-line (a busy machine, a slow link): keep
                    # it for the rest, never hand on two halves that each look malformed
                    partial += line
                    continue
                line, partial = partial + line, b''
                self.out.put((time.time(), line.decode('ascii', errors='replace')))

    def read_udp(self) -> None:
        host, _, number = self.port[len('udp://'):].rpartition(':')
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.bind((host or '0.0.0.0', int(number)))
            s.settimeout(0.2)
            self.open.set()
            while not self.stop.is_set():
                try:
                    data = s.recv(4096)
                except socket.timeout:
                    continue
                for line in data.decode('ascii', errors='replace').splitlines():
                    self.out.put((time.time(), line))

    def close(self) -> None:
        self.stop.set()
        self.thread.join(timeout=2.0)


class GnssDriverNode(ros.GuardedNode):
    def __init__(self, **kwargs) -> None:
        super().__init__('gnss_driver', **kwargs)
        p = ros.declare_parameters(self, {
            'port': ('/dev/ttyUSB0', ros.plain_param('Serial device, tcp://HOST:PORT or udp://:PORT')),
            'baud': (115200, ros.int_param('Serial baud rate', 1200, 4000000)),
            'frame_id': ('gnss', ros.plain_param('frame_id of the fixes (the antenna)')),
            'stamp': ('receipt', ros.plain_param(
                'Header stamp: receipt (system time the GGA arrived, like the other sensors) or gnss '
                "(the epoch's UTC time from the receiver)")),
            'gst_wait_s': (0.15, ros.float_param('Wait after a GGA for its GST', 0.0, 1.0)),
            'uere_gps_m': (4.0, ros.float_param('1-sigma range error, standalone fix (HDOP covariance)', 0.1, 50.0)),
            'uere_dgps_m': (1.0, ros.float_param('... with SBAS/DGPS', 0.05, 50.0)),
            'uere_rtk_float_m': (0.5, ros.float_param('... RTK float', 0.01, 10.0)),
            'uere_rtk_fixed_m': (0.05, ros.float_param('... RTK fixed', 0.005, 10.0)),
            'max_clock_offset_s': (0.05, ros.float_param('Report the system clock this far off the receiver',
                                                         0.001, 10.0)),
            'silence_timeout_s': (2.0, ros.float_param('No sentence for longer: ERROR', 0.2, 60.0)),
            'reconnect_s': (1.0, ros.float_param('Retry a lost port after', 0.1, 60.0)),
        })
        if p['stamp'] not in ('receipt', 'gnss'):
            raise ros.ConfigError(f"parameter stamp={p['stamp']!r} is not receipt or gnss")
        self.stamp_gnss = p['stamp'] == 'gnss'
        self.frame_id = p['frame_id']
        self.silence_timeout_s = p['silence_timeout_s']
        self.assembler = EpochAssembler(UereTable(p['uere_gps_m'], p['uere_dgps_m'], p['uere_rtk_float_m'],
                                                  p['uere_rtk_fixed_m']), gst_wait_s=p['gst_wait_s'])
        self.clock = ClockMonitor(max_offset_s=p['max_clock_offset_s'])
        self.fixes = 0
        self.last: GnssFix | None = None
        self.last_line_s = time.time()
        self.pub = self.create_publisher(NavSatFix, 'gnss/fix', ros.SENSOR_QOS)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.lines: queue.Queue = queue.Queue(maxsize=10_000)
        self.reader = LineReader(p['port'], p['baud'], self.lines, p['reconnect_s'],
                                 lambda text: self.get_logger().error(text, throttle_duration_sec=5.0))
        self.reader.start()
        self.create_timer(0.02, self.drain)
        self.create_timer(1.0, self.on_diagnostics)
        self.get_logger().info(f"NMEA from {p['port']}" + (f" at {p['baud']} baud" if p['port'].startswith('/') else ''))

    def drain(self) -> None:
        while True:
            try:
                wall, text = self.lines.get_nowait()
            except queue.Empty:
                break
            self.last_line_s = wall
            sentences = split_sentences(text)
            if not sentences and text.strip():
                self.assembler.reject('not an NMEA sentence')     # another protocol's bytes, noise
            for sentence in sentences:
                for fix in self.assembler.feed(sentence, wall):
                    self.publish(fix)
        for fix in self.assembler.flush(time.time()):
            self.publish(fix)

    def publish(self, f: GnssFix) -> None:
        self.fixes += 1
        self.last = f
        self.clock.add(f)
        msg = NavSatFix()
        msg.header.stamp = ros.to_stamp(f.t_unix if self.stamp_gnss else f.received_s)
        msg.header.frame_id = self.frame_id
        msg.status.status, msg.status.service = f.status, SERVICE
        msg.latitude, msg.longitude, msg.altitude = f.latitude_deg, f.longitude_deg, f.altitude_m
        msg.position_covariance = list(f.covariance)
        msg.position_covariance_type = f.covariance_type
        self.pub.publish(msg)

    def on_diagnostics(self) -> None:
        a = self.assembler
        quiet = time.time() - self.last_line_s
        clock = self.clock.problem()
        if quiet > self.silence_timeout_s:
            level, text = DiagnosticStatus.ERROR, f'no data from the receiver for {quiet:.1f} s'
        elif clock:
            level, text = DiagnosticStatus.WARN, clock
        elif self.last is None:
            level, text = DiagnosticStatus.WARN, 'no fix yet'
        else:
            level = DiagnosticStatus.OK if self.last.status >= 0 else DiagnosticStatus.WARN
            text = f'{self.last.quality_name}, {self.last.satellites} satellites, HDOP {self.last.hdop:.1f}'
        values = {'sentences': a.sentences, 'fixes': self.fixes, 'port errors': self.reader.errors,
                  'clock offset ms (bound)': f'{self.clock.offset_s * 1e3:.0f}'}
        values.update({f'rejected: {k}': v for k, v in sorted(a.rejected.items())})
        self.publish_status(self.diag_pub, 'receiver', level, text, values)

    def destroy_node(self) -> None:
        self.reader.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> None:
    ros.run_node(GnssDriverNode, args)


if __name__ == '__main__':
    main()
