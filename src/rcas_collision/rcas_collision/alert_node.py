"""Driver alert node: sounds the warning tone, and a low tone when the system cannot judge.

Subscribes:  collision/warning  rcas_msgs/CollisionWarning
             v2x/denm_received  rcas_msgs/Denm (shown once per event and when it ends)
When the collision node is down, the driver hears the degraded tone and reads "SYSTEM
FAULT": live within the liveliness lease of its warnings (0.4 s), in any case once the
decisions have stopped for input_timeout_s.
Plays the tone with `aplay` when the machine has a sound card; otherwise writes
it as a WAV file into `output_dir` and names the file in its log.
"""

from __future__ import annotations

import math
from pathlib import Path

from rclpy.event_handler import SubscriptionEventCallbacks

from rcas_collision import alert
from rcas_collision.alert import DEGRADED_TONE, WARNING_TONE, Tone, denm_text
from rcas_common import ros
from rcas_msgs.msg import CollisionWarning, Denm


class DriverAlertNode(ros.GuardedNode):
    def __init__(self, **kwargs) -> None:
        super().__init__('driver_alert', **kwargs)
        p = ros.declare_parameters(self, {
            'output_dir': ('out/alerts', ros.plain_param('Where tones are written without a sound card')),
            'play': (True, ros.plain_param('Play on the sound card when there is one')),
            'input_timeout_s': (1.0, ros.float_param(
                'No collision decision for longer (10 Hz; degraded ones too while an input of the '
                'collision node is missing, from its input_timeout_s on): system fault', 0.1, 10.0)),
            'startup_timeout_s': (10.0, ros.float_param(
                'No first collision decision this long after start: system fault (the graph starting)',
                0.5, 120.0)),
        })
        self.input_timeout_s = p['input_timeout_s']
        self.startup_timeout_s = p['startup_timeout_s']
        self.check_period_s = min(0.1, self.input_timeout_s / 5.0)
        self.last_warning_t = -math.inf
        self.started_t: float | None = None
        self.silent = False         # the decisions stopped: the driver has been told
        self.output_dir = Path(p['output_dir'])
        self.audio = bool(p['play']) and alert.has_audio_output()
        self.level = CollisionWarning.LEVEL_NONE
        self.degraded = False
        self.alerts: list[Path] = []
        self.denm_events: dict[tuple[int, int], bool] = {}   # actionID -> ended
        self.display: list[str] = []
        # Live, the collision node's liveliness lease says at once that it died or hung;
        # in a replay (sim time, one process) only the decisions' silence counts.
        events = (None if self.get_parameter('use_sim_time').value
                  else SubscriptionEventCallbacks(liveliness=self.on_collision_liveliness))
        self.create_subscription(CollisionWarning, 'collision/warning', self.on_warning, ros.WARNING_QOS,
                                 event_callbacks=events)
        self.create_subscription(Denm, 'v2x/denm_received', self.on_denm, ros.STATE_QOS)
        self.get_logger().info('alerts play on the sound card' if self.audio
                               else f'no sound card: alerts are written to {self.output_dir}')
        self.create_timer(self.check_period_s, self.on_watchdog)

    def now_s(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def on_collision_liveliness(self, info) -> None:
        if info.alive_count == 0 and not self.silent:
            self.system_fault(f'collision node down (its liveliness lapsed after '
                              f'{ros.LIVELINESS_LEASE_S} s)')

    def system_fault(self, what: str) -> None:
        self.silent = self.degraded = True
        self.level = CollisionWarning.LEVEL_NONE
        self.show(f'SYSTEM FAULT: {what}: no warnings can be given')
        self.sound(DEGRADED_TONE, f'fault_{self.stamp_text(self.now_s())}.wav')

    def on_watchdog(self) -> None:
        """The collision node's silence is a fault the driver must hear about."""
        now = self.now_s()
        if self.started_t is None:
            self.started_t = now        # from start-up, the decisions are due too
        since = max(self.started_t, self.last_warning_t)
        timeout = self.input_timeout_s if self.last_warning_t > -math.inf else self.startup_timeout_s
        if self.silent or now - since < timeout - self.check_period_s:
            return
        self.system_fault(f'no collision decision for {now - since:.1f} s (collision node down?)')

    @staticmethod
    def stamp_text(t: float) -> str:
        return f'{int(t)}.{int((t % 1.0) * 1000):03d}'

    def show(self, line: str) -> None:
        """A line on the driver's display (the log stands for it)."""
        self.display.append(line)
        self.get_logger().error(line)

    def on_warning(self, w: CollisionWarning) -> None:
        self.last_warning_t = self.now_s()
        if self.silent:
            self.silent = False
            self.get_logger().warning('collision decisions are back')
        stamp = f'{w.header.stamp.sec}.{w.header.stamp.nanosec // 1_000_000:03d}'
        if not w.judged and not self.degraded:
            self.get_logger().error(f'DEGRADED: the collision warning cannot judge: {w.status}')
            self.sound(DEGRADED_TONE, f'degraded_{stamp}.wav')
        if w.level == CollisionWarning.LEVEL_WARNING and self.level != CollisionWarning.LEVEL_WARNING:
            self.get_logger().warning(
                f'WARNING: brake now: gap {w.gap_m:.1f} m to tram {w.other_station_id}, '
                f'braking {w.braking_distance_m:.1f} m + reaction {w.reaction_distance_m:.1f} m')
            self.sound(WARNING_TONE, f'warning_{stamp}.wav')
        for note in w.status.split('; '):
            # a station the bridge could not trust or caught misbehaving: say so, once
            if (' unverified' in note or ' flagged: ' in note) and note not in self.display:
                self.display.append(note)
                self.get_logger().warning(f'display: {note}')
        self.degraded = not w.judged
        self.level = w.level

    def on_denm(self, d: Denm) -> None:
        """Other stations' DENMs: a line when an event starts and when it ends, not per repetition."""
        action = (d.originating_station_id, d.sequence_number)
        ended = d.termination != Denm.TERMINATION_NONE
        if self.denm_events.get(action) == ended:
            return
        self.denm_events[action] = ended
        line = denm_text(d.originating_station_id, d.cause_code, d.sub_cause_code, ended)
        self.display.append(line)
        self.get_logger().warning(line)

    def sound(self, tone: Tone, name: str) -> None:
        path = alert.sound(tone, self.output_dir / name, self.audio)
        self.alerts.append(path)
        if not self.audio:
            self.get_logger().info(f'alert tone written to {path}')


def main(args: list[str] | None = None) -> None:
    ros.run_node(DriverAlertNode, args)


if __name__ == '__main__':
    main()
