"""Incident recorder node: the tram's inputs, outputs and radio frames in rotating MCAP
segments; a protected window around every WARNING and every fall into degraded.

    output_dir/segments/<start>/      rosbag2 MCAP bags of segment_s each, rotated away by
                                      size (max_total_mb) and age (max_age_s)
    output_dir/incidents/<time>_<why>/  window_s before and after an incident, kept;
                                      ./rcas replay plays it (the graph's outputs in it
                                      are compared, not played)

The subscriptions take the serialized messages (no decoding, except the decision's to
see an incident); every 0.1 s they go as one batch through a bounded queue to a writer
in a process of its own (spawned): writing MCAP is Python work, and in a thread it would hold the GIL the
graph's executor needs. A callback costs a queue put, never a disk write, and when the
writer cannot keep up messages are dropped and counted rather than the executor held. /diagnostics at 1 Hz: messages,
dropped, the callbacks' cost (max and p99, µs), segments and incidents kept.
"""

from __future__ import annotations

import multiprocessing
import queue
import shutil
import threading
import time
from collections import deque
from pathlib import Path
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import TwistStamped
from rclpy.clock import Clock, ClockType
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import Imu, NavSatFix

from rcas_bringup.bags import BagMessage, read_bag, type_name, write_bag
from rcas_bringup.incidents import Incident, Retention, RetentionConfig, Segment
from rcas_common import ros
from rcas_msgs.msg import (
    BrakingPrediction,
    BridgeHealth,
    Cam,
    CollisionWarning,
    Denm,
    DenmRequest,
    RadioFrame,
    TramState,
)

# (relative topic, type, QoS); the radio frames are stored under the DDS medium's topic,
# so that a replay feeds them to the bridge like any recorded radio
TOPICS = (
    ('gnss/fix', NavSatFix, ros.SENSOR_QOS),
    ('imu/data', Imu, ros.SENSOR_QOS),
    ('tacho/twist', TwistStamped, ros.SENSOR_QOS),
    ('state', TramState, ros.STATE_QOS),
    ('braking/prediction', BrakingPrediction, ros.STATE_QOS),
    ('collision/warning', CollisionWarning, ros.STATE_QOS),
    ('denm/request', DenmRequest, ros.STATE_QOS),
    ('v2x/cam_received', Cam, ros.CAM_QOS),
    ('v2x/denm_received', Denm, ros.STATE_QOS),
    ('v2x/health', BridgeHealth, ros.STATE_QOS),
    ('v2x/frames_heard', RadioFrame, ros.RADIO_QOS),
    (ros.RADIO_FRAME_TOPIC, RadioFrame, ros.RADIO_QOS),
)


class RecorderNode(ros.GuardedNode):
    def __init__(self, **kwargs) -> None:
        super().__init__('recorder', **kwargs)
        p = ros.declare_parameters(self, {
            'output_dir': ('recordings', ros.plain_param('Where segments and incident bags are written')),
            'segment_s': (5.0, ros.float_param('Length of one segment (a crash loses at most this)', 0.5, 600.0)),
            'max_total_mb': (500.0, ros.float_param('The segments stay below this size', 1.0, 1e6)),
            'max_age_s': (3600.0, ros.float_param('Segments older than this go', 10.0, 1e7)),
            'window_s': (60.0, ros.float_param('An incident keeps this much before and after it', 1.0, 3600.0)),
            'queue_size': (1000, ros.int_param('Batches (0.1 s of messages each) waiting for the writer; '
                                               'more are dropped', 10, 1_000_000)),
            'writer_process': (True, ros.plain_param(
                'Write in a process of its own; false: a thread of this one, which holds the GIL while it '
                'writes (bench/recorder_blocking.py measures both)')),
        })
        self.dir = Path(p['output_dir'])
        self.config = RetentionConfig(p['segment_s'], int(p['max_total_mb'] * 1024 * 1024), p['max_age_s'],
                                      p['window_s'])
        if p['writer_process']:
            spawn = multiprocessing.get_context('spawn')       # DDS threads here: never fork
            self.queue, self.status = spawn.Queue(maxsize=p['queue_size']), spawn.Queue()
        else:
            self.queue, self.status = queue.Queue(maxsize=p['queue_size']), queue.Queue()
        self.dropped = 0
        self.messages = 0
        self.costs_us: deque[float] = deque(maxlen=10_000)
        self.judging = False          # the decision has been judged: a fall into degraded is an incident
        self.level = CollisionWarning.LEVEL_NONE
        self.kept: list[str] = []
        self.segments = 0
        self.write_errors = 0
        args = (str(self.dir), self.config, self.queue, self.status)
        self.writer = (spawn.Process(target=writer_main, args=args, name='rcas-recorder-writer', daemon=True)
                       if p['writer_process'] else
                       threading.Thread(target=writer_main, args=args, name='rcas-recorder-writer', daemon=True))
        for topic, msg_type, qos in TOPICS:
            name = self.resolve_topic_name(topic)
            stored = ros.RADIO_FRAME_TOPIC if topic == 'v2x/frames_heard' else name
            self.create_subscription(msg_type, topic, self._recorder(stored, type_name(msg_type),
                                                                     watch=topic == 'collision/warning'),
                                     qos, raw=True)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.batch: list[tuple] = []
        self.create_timer(0.1, self.send, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.create_timer(1.0, self.on_diagnostics)
        self._start_writer()
        self.get_logger().info(f'recording to {self.dir}: segments of {self.config.segment_s:.0f} s, '
                               f'incident windows of +-{self.config.window_s:.0f} s')

    def now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    def _recorder(self, topic: str, msgtype: str, watch: bool = False):
        def record(raw: bytes) -> None:
            start = time.perf_counter()
            t_ns = self.now_ns()
            if watch:
                self.watch(deserialize_message(raw, CollisionWarning), t_ns)
            self.batch.append(('msg', topic, t_ns, msgtype, bytes(raw)))
            self.costs_us.append((time.perf_counter() - start) * 1e6)
        return record

    def watch(self, w: CollisionWarning, t_ns: int) -> None:
        """A WARNING starting, or the decision falling into degraded after judging: an incident."""
        reason = None
        if w.level == CollisionWarning.LEVEL_WARNING and self.level != CollisionWarning.LEVEL_WARNING:
            reason = f'warning_{w.other_station_id}'
        elif not w.judged and self.judging:
            reason = 'degraded'
        self.level, self.judging = w.level, w.judged
        if reason is not None:
            self.get_logger().warning(f'incident: {reason}: keeping +-{self.config.window_s:.0f} s')
            self.batch.append(('incident', t_ns, reason))

    def send(self) -> None:
        """10 Hz: the messages since the last send go to the writer as one item (one pickle,
        one pipe write: per message that would cost the executor's GIL time)."""
        if not self.batch:
            return
        batch, self.batch = self.batch, []
        try:
            self.queue.put_nowait(('batch', batch))
            self.messages += len(batch)
        except queue.Full:
            self.dropped += len(batch)

    def poll_status(self) -> None:
        """What the writer process did: segments written, incidents kept, errors."""
        while True:
            try:
                kind, value = self.status.get_nowait()
            except queue.Empty:
                return
            if kind == 'kept':
                self.kept.append(value)
                self.get_logger().warning(f'incident kept: {value}')
            elif kind == 'segments':
                self.segments = value
            elif kind == 'resumed':
                self.get_logger().info(f'recording resumed: {value}')
            else:
                self.write_errors += 1
                self.get_logger().error(f'recorder: {value}', throttle_duration_sec=5.0)

    def on_diagnostics(self) -> None:
        try:
            self.queue.put_nowait(('tick', self.now_ns()))
        except queue.Full:
            pass
        self.poll_status()
        if not self.writer.is_alive():
            self.write_errors += 1
        costs = sorted(self.costs_us)
        p99 = costs[min(int(0.99 * len(costs)), len(costs) - 1)] if costs else 0.0
        alive = self.writer.is_alive()
        level = (DiagnosticStatus.ERROR if not alive else
                 DiagnosticStatus.WARN if self.dropped or self.write_errors else DiagnosticStatus.OK)
        values = {'messages': self.messages, 'dropped (writer behind)': self.dropped,
                  'callback us p99': f'{p99:.0f}', 'callback us max': f'{costs[-1] if costs else 0.0:.0f}',
                  'segments': self.segments, 'incidents kept': len(self.kept), 'write errors': self.write_errors}
        text = ('the writer process has died: nothing is recorded' if not alive else
                f'{len(self.kept)} incidents kept' + (f'; {self.dropped} messages dropped' if self.dropped else ''))
        self.publish_status(self.diag_pub, 'recorder', level, text, values)

    def _start_writer(self) -> None:
        """Start the writer with Ctrl-C ignored from its first instruction: a spawned
        Python inherits an ignored SIGINT (and then installs no handler of its own), so a
        Ctrl-C to the process group while it still imports cannot kill it before its
        writer_main ignores it too."""
        import signal

        if not isinstance(self.writer, threading.Thread) and threading.current_thread() is threading.main_thread():
            before = signal.signal(signal.SIGINT, signal.SIG_IGN)
            try:
                self.writer.start()
            finally:
                signal.signal(signal.SIGINT, before if before is not None else signal.SIG_DFL)
        else:
            self.writer.start()

    def close(self, timeout_s: float = 30.0) -> None:
        """Let the writer finish (the last segment, incidents with the data there is)."""
        self.send()
        import signal

        if threading.current_thread() is threading.main_thread():
            # a second Ctrl-C (a supervisor stopping its children) must not cut the last write short
            signal.signal(signal.SIGINT, signal.SIG_IGN)
        if self.writer.is_alive():
            self.queue.put(None)
            self.writer.join(timeout=timeout_s)
            if self.writer.is_alive() and hasattr(self.writer, 'terminate'):
                self.writer.terminate()
        self.poll_status()

    def destroy_node(self) -> None:
        self.close()
        super().destroy_node()


def writer_main(root: str, config: RetentionConfig, inbox: Any, status: Any) -> None:
    """The writer process: messages until None, then the last segment and open incidents.

    Ctrl-C reaches the whole process group: the writer ignores it and ends when the
    recorder says so, after writing what it has; if the recorder dies, so does it."""
    import os
    import signal

    if multiprocessing.parent_process() is not None:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    parent = os.getppid()
    writer = SegmentWriter(Path(root), config, status)
    orphaned = False
    while True:
        try:
            item = inbox.get(timeout=0.2)
        except queue.Empty:
            if multiprocessing.parent_process() is not None and os.getppid() != parent:
                orphaned = True                               # the recorder died: it will be restarted
                break
            continue
        if item is None:
            break
        try:
            writer.handle(item)
        except Exception as exc:  # noqa: BLE001 -- a full disk must not end the recorder
            status.put(('error', f'{type(exc).__name__}: {exc}'))
    try:
        # a clean stop closes the open incidents with the data there is; after a crash they
        # stay pending for the restarted recorder, which records the rest of their windows
        writer.flush() if orphaned else writer.finish()
    except Exception as exc:  # noqa: BLE001
        status.put(('error', f'closing: {type(exc).__name__}: {exc}'))


class SegmentWriter:
    """Segments to disk, rotation and incident bags (in the writer process).

    Its state lives on disk, so a restarted recorder carries on: the segments are named
    ``<start_ns>_<end_ns>``, and an incident whose window is still open has a marker file
    in ``pending/`` until its bag is written.
    """

    def __init__(self, root: Path, config: RetentionConfig, status: Any) -> None:
        self.root, self.config, self.status = root, config, status
        self.retention = Retention(config)
        self.current: list[BagMessage] = []
        self.adopt()
        for marker in sorted((root / 'pending').glob('*')):
            t_ns, _, reason = marker.name.partition('_')
            if t_ns.isdigit():
                self.retention.open_incidents.append(Incident(int(t_ns), reason))
        if self.retention.segments or self.retention.open_incidents:
            status.put(('resumed', f'{len(self.retention.segments)} segments, '
                                   f'{len(self.retention.open_incidents)} open incidents'))

    def adopt(self) -> None:
        """Segments on disk this writer does not know (a previous recorder's, its last one
        flushed after this one started), in time order."""
        known = {s.path.name for s in self.retention.segments}
        found = []
        for path in (self.root / 'segments').glob('*_*'):
            if path.name in known:
                continue
            try:
                start, end = (int(x) for x in path.name.split('_'))
                size = sum(f.stat().st_size for f in path.iterdir())
            except (ValueError, OSError):
                continue                                      # not ours, or half written
            found.append(Segment(path, start, end, size))
        if found:
            self.retention.segments = sorted(self.retention.segments + found, key=lambda s: s.start_ns)

    def handle(self, item: tuple) -> None:
        kind = item[0]
        if kind == 'batch':
            for one in item[1]:
                self.handle(one)
            return
        if kind == 'msg':
            _, topic, t_ns, msgtype, raw = item
            self.current.append(BagMessage(topic, t_ns, msgtype, raw))
            now_ns = t_ns
        elif kind == 'incident':
            before = len(self.retention.open_incidents)
            self.retention.incident(item[1], item[2])
            if len(self.retention.open_incidents) > before:
                marker = self.root / 'pending' / f'{item[1]}_{item[2]}'
                marker.parent.mkdir(parents=True, exist_ok=True)
                marker.touch()
            now_ns = item[1]
        else:
            now_ns = item[1]
        if self.current and now_ns - self.current[0].t_ns >= self.config.segment_s * 1e9:
            self.flush()
        for incident, segments in self.retention.due(now_ns):
            self.keep(incident, segments)
        for s in self.retention.expired(now_ns):
            shutil.rmtree(s.path, ignore_errors=True)

    def flush(self) -> None:
        if not self.current:
            return
        messages, self.current = self.current, []
        path = self.root / 'segments' / f'{messages[0].t_ns}_{messages[-1].t_ns}'
        write_bag(path, ((m.topic, m.t_ns, m) for m in messages))
        size = sum(f.stat().st_size for f in path.iterdir())
        self.retention.add_segment(Segment(path, messages[0].t_ns, messages[-1].t_ns, size))
        self.adopt()
        self.status.put(('segments', len(self.retention.segments)))

    def keep(self, incident: Incident, segments: list[Segment]) -> None:
        lo, hi = incident.window(self.config.window_s)
        stamp = time.strftime('%Y%m%dT%H%M%S', time.gmtime(incident.t_ns * 1e-9))
        path = self.root / 'incidents' / f'{stamp}_{incident.reason}'
        messages = []
        for s in segments:
            try:
                messages += [m for m in read_bag(s.path) if lo <= m.t_ns <= hi]
            except Exception as exc:  # noqa: BLE001 -- one broken segment (a crash mid-write) is not the window
                self.status.put(('error', f'segment {s.path.name} unreadable ({type(exc).__name__}); '
                                          f'incident {incident.reason} kept without it'))
        messages.sort(key=lambda m: m.t_ns)
        if messages:
            write_bag(path, ((m.topic, m.t_ns, m) for m in messages))
            self.status.put(('kept', str(path)))
        else:
            self.status.put(('error', f'incident {incident.reason}: no recorded data in its window'))
        (self.root / 'pending' / f'{incident.t_ns}_{incident.reason}').unlink(missing_ok=True)

    def finish(self) -> None:
        self.flush()
        for incident, segments in self.retention.due(2**63 - 1):
            self.keep(incident, segments)


def main(args: list[str] | None = None) -> None:
    ros.run_node(RecorderNode, args)


if __name__ == '__main__':
    main()
