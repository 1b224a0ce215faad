"""The recorder's writer on disk: segments, an incident bag, and a restart that carries on."""

from __future__ import annotations

import queue

from rcas_bringup.bags import read_bag
from rcas_bringup.incidents import RetentionConfig
from rcas_bringup.recorder import SegmentWriter
from rcas_msgs.msg import CollisionWarning
from rclpy.serialization import serialize_message

S = 1_000_000_000
RAW = bytes(serialize_message(CollisionWarning(judged=True)))


def feed(writer: SegmentWriter, t0: float, t1: float) -> None:
    t = t0
    while t < t1:
        writer.handle(('msg', '/t/collision/warning', int(t * S), 'rcas_msgs/msg/CollisionWarning', RAW))
        t += 0.1


def test_an_incident_survives_a_recorder_restart(tmp_path):
    config = RetentionConfig(segment_s=1.0, max_total_bytes=10**9, max_age_s=1e6, window_s=3.0)
    status: queue.Queue = queue.Queue()
    first = SegmentWriter(tmp_path, config, status)
    feed(first, 100.0, 110.0)
    first.handle(('incident', int(109.5 * S), 'warning_1002'))
    feed(first, 110.0, 111.0)
    first.flush()                                   # the recorder is killed: the writer flushes, no more
    assert (tmp_path / 'pending').exists() and not (tmp_path / 'incidents').exists()

    second = SegmentWriter(tmp_path, config, status)   # the restarted recorder
    assert len(second.retention.open_incidents) == 1
    assert len(second.retention.segments) == len(first.retention.segments)
    feed(second, 111.5, 114.0)                      # its window closes at 112.5 s
    kept = sorted((tmp_path / 'incidents').iterdir())
    assert len(kept) == 1 and kept[0].name.endswith('_warning_1002')
    stamps = [m.t_ns / S for m in read_bag(kept[0])]
    assert stamps[0] >= 106.5 and stamps[0] < 106.7 and stamps[-1] > 112.3 and stamps[-1] <= 112.5
    gap = max(b - a for a, b in zip(stamps, stamps[1:]))
    assert gap < 0.65                               # only the restart's half second is missing
    assert not list((tmp_path / 'pending').iterdir())
