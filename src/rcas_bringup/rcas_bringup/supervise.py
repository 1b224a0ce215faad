"""When to restart a crashed node: back-off, crash-loop limit, configuration errors. No ROS.

The supervisor of ``rcas_tram --processes`` asks :class:`Supervision` what to do each time
a node process ends; the answer is a value (restart at a time, or give up and why), so
the rules are tested without starting anything.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

from rcas_common.ros import CONFIG_EXIT


@dataclass(frozen=True)
class RestartPolicy:
    """Restarts of one node.

    Attributes:
        first_delay_s: Wait before the first restart after a crash (a node starts in
            ~1.5 s, so the graph is back well within 5 s).
        backoff: Each further crash within ``healthy_after_s`` multiplies the wait.
        max_delay_s: The wait never grows beyond this.
        healthy_after_s: A node that ran this long restarts at ``first_delay_s`` again.
        crash_loop_count: This many crashes within ``crash_loop_window_s`` is a crash
            loop: the supervisor gives up (the tram's service manager takes over).
    """

    first_delay_s: float = 0.2
    backoff: float = 2.0
    max_delay_s: float = 10.0
    healthy_after_s: float = 30.0
    crash_loop_count: int = 5
    crash_loop_window_s: float = 60.0


@dataclass(frozen=True)
class Restart:
    at_s: float
    reason: str


@dataclass(frozen=True)
class GiveUp:
    reason: str
    exit_code: int


@dataclass
class NodeRecord:
    """What the supervisor knows of one node process."""

    name: str
    started_s: float = 0.0
    restarts: int = 0
    last_exit: int | None = None
    delay_s: float = 0.0
    crashes: deque[float] = field(default_factory=deque)


def describe_exit(code: int) -> str:
    """'exit 1', 'killed by SIGKILL' (Popen gives -signal for a signal)."""
    import signal

    if code < 0:
        try:
            return f'killed by {signal.Signals(-code).name}'
        except ValueError:
            return f'killed by signal {-code}'
    return f'exit {code}'


class Supervision:
    """Restart decisions for the nodes of one tram."""

    def __init__(self, names: list[str], policy: RestartPolicy | None = None) -> None:
        self.policy = policy or RestartPolicy()
        self.nodes = {n: NodeRecord(n) for n in names}

    def started(self, name: str, t: float) -> None:
        self.nodes[name].started_s = t

    def ended(self, name: str, t: float, code: int) -> Restart | GiveUp:
        """A node process ended with ``code`` at ``t``: restart it when, or give up."""
        p, rec = self.policy, self.nodes[name]
        rec.last_exit = code
        how = describe_exit(code)
        if code == CONFIG_EXIT:
            # its configuration was refused: it would fail the same way again
            return GiveUp(f'{name}: configuration refused ({how}); not restarted', CONFIG_EXIT)
        rec.crashes.append(t)
        while rec.crashes and t - rec.crashes[0] > p.crash_loop_window_s:
            rec.crashes.popleft()
        if len(rec.crashes) >= p.crash_loop_count:
            return GiveUp(f'{name}: {len(rec.crashes)} crashes within {p.crash_loop_window_s:.0f} s '
                          f'(last: {how}): a crash loop, given up', 1)
        ran = t - rec.started_s
        rec.delay_s = (p.first_delay_s if ran >= p.healthy_after_s or rec.delay_s == 0.0
                       else min(rec.delay_s * p.backoff, p.max_delay_s))
        rec.restarts += 1
        return Restart(t + rec.delay_s, f'{name} ended ({how}) after {ran:.1f} s; '
                                        f'restart {rec.restarts} in {rec.delay_s:.1f} s')
