"""Which recorded segments to keep, merge or delete: the incident recorder's rules. No ROS.

The recorder writes the tram's topics in short segments (one rosbag2 MCAP bag each). Old
segments go when the recording exceeds its size or age bound, oldest first. An incident
(a WARNING, or the decision going degraded after it had been judging) protects the
segments within ``window_s`` before and after it; once the window has passed, they are
merged into one incident bag that is never rotated away, and ``./rcas replay`` plays it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path


@dataclass(frozen=True)
class RetentionConfig:
    """Bounds of the rotating recording.

    Attributes:
        segment_s: Length of one segment (what a crash of the recorder can lose).
        max_total_bytes: The segments (not the incident bags) stay below this.
        max_age_s: Segments older than this go.
        window_s: An incident keeps this much before and after it.
    """

    segment_s: float = 5.0
    max_total_bytes: int = 500 * 1024 * 1024
    max_age_s: float = 3600.0
    window_s: float = 60.0


@dataclass(frozen=True)
class Segment:
    path: Path
    start_ns: int
    end_ns: int
    size_bytes: int


@dataclass(frozen=True)
class Incident:
    t_ns: int
    reason: str

    def window(self, window_s: float) -> tuple[int, int]:
        w = int(window_s * 1e9)
        return self.t_ns - w, self.t_ns + w


@dataclass
class Retention:
    """The segments on disk and the incidents whose windows are still open."""

    config: RetentionConfig
    segments: list[Segment] = field(default_factory=list)
    open_incidents: list[Incident] = field(default_factory=list)

    def add_segment(self, segment: Segment) -> None:
        self.segments.append(segment)

    def incident(self, t_ns: int, reason: str) -> None:
        """A new incident; one inside a window still open joins it (one bag per episode)."""
        for i in self.open_incidents:
            lo, hi = i.window(self.config.window_s)
            if lo <= t_ns <= hi:
                return
        self.open_incidents.append(Incident(t_ns, reason))

    def due(self, now_ns: int) -> list[tuple[Incident, list[Segment]]]:
        """Incidents whose window has passed, with the segments it overlaps (then closed)."""
        out = []
        for i in list(self.open_incidents):
            lo, hi = i.window(self.config.window_s)
            if now_ns >= hi:
                out.append((i, [s for s in self.segments if s.end_ns >= lo and s.start_ns <= hi]))
                self.open_incidents.remove(i)
        return out

    def protected(self, s: Segment) -> bool:
        return any(s.end_ns >= lo and s.start_ns <= hi
                   for lo, hi in (i.window(self.config.window_s) for i in self.open_incidents))

    def expired(self, now_ns: int) -> list[Segment]:
        """Segments to delete now, oldest first, up to the first one an open incident needs:
        the bounds may be exceeded by an incident's window until it is merged, never paid
        for with the newest data."""
        c = self.config
        total = sum(s.size_bytes for s in self.segments)
        gone = []
        for s in list(self.segments):
            too_old = now_ns - s.end_ns > c.max_age_s * 1e9
            if not (too_old or total > c.max_total_bytes) or self.protected(s):
                break
            gone.append(s)
            total -= s.size_bytes
            self.segments.remove(s)
        return gone
