"""The recorder's retention rules as values: rotation by size and age, protected windows."""

from __future__ import annotations

from pathlib import Path

from rcas_bringup.incidents import Retention, RetentionConfig, Segment

S = 1_000_000_000


def seg(k: int, size: int = 100) -> Segment:
    return Segment(Path(f'/seg/{k}'), k * 5 * S, (k + 1) * 5 * S - 1, size)


def test_oldest_segments_go_beyond_the_size_bound():
    r = Retention(RetentionConfig(segment_s=5.0, max_total_bytes=1000, max_age_s=1e6, window_s=60.0))
    for k in range(15):
        r.add_segment(seg(k))
    gone = r.expired(75 * S)
    assert [s.path.name for s in gone] == ['0', '1', '2', '3', '4']
    assert sum(s.size_bytes for s in r.segments) == 1000


def test_segments_go_beyond_the_age_bound():
    r = Retention(RetentionConfig(segment_s=5.0, max_total_bytes=10**9, max_age_s=30.0, window_s=60.0))
    for k in range(20):
        r.add_segment(seg(k))
    gone = r.expired(100 * S)
    assert [s.path.name for s in gone] == [str(k) for k in range(14)]   # ended more than 30 s before 100 s


def test_an_incident_protects_its_window_and_is_due_after_it():
    r = Retention(RetentionConfig(segment_s=5.0, max_total_bytes=500, max_age_s=1e6, window_s=10.0))
    r.incident(22 * S, 'warning_1002')
    r.incident(25 * S, 'degraded')                 # inside the open window: the same episode
    for k in range(8):
        r.add_segment(seg(k))
    gone = r.expired(40 * S)                       # 800 bytes > 500: the oldest, unless protected
    assert [s.path.name for s in gone] == ['0', '1']            # 10..15 s is protected (12..32 s)
    assert r.due(31 * S) == []
    (incident, segments), = r.due(32 * S)
    assert incident.reason == 'warning_1002'
    assert [s.path.name for s in segments] == ['2', '3', '4', '5', '6']
    assert r.open_incidents == []
    assert [s.path.name for s in r.expired(40 * S)] == ['2']       # no longer protected: 500 left
