"""Driver alert node: sounds the warning tone, and a low tone when the system cannot judge.

Subscribes:  collision/warning  rcas_msgs/CollisionWarning
             v2x/denm_received  rcas_msgs/Denm (shown once per event and when it ends)
Plays the tone with `aplay` when the machine has a sound card; otherwise writes
it as a WAV file into `output_dir` and names the file in its log.
"""

from __future__ import annotations

import glob
import shutil
import subprocess
from pathlib import Path


from rcas_collision.alert import DEGRADED_TONE, WARNING_TONE, Tone, denm_text, write_wav
from rcas_common import ros
from rcas_msgs.msg import CollisionWarning, Denm


def has_audio_output() -> bool:
    return shutil.which('aplay') is not None and bool(glob.glob('/dev/snd/pcmC*D*p'))


class DriverAlertNode(ros.GuardedNode):
    def __init__(self, **kwargs) -> None:
        super().__init__('driver_alert', **kwargs)
        p = ros.declare_parameters(self, {
            'output_dir': ('out/alerts', ros.plain_param('Where tones are written without a sound card')),
            'play': (True, ros.plain_param('Play on the sound card when there is one')),
        })
        self.output_dir = Path(p['output_dir'])
        self.audio = bool(p['play']) and has_audio_output()
        self.level = CollisionWarning.LEVEL_NONE
        self.degraded = False
        self.alerts: list[Path] = []
        self.denm_events: dict[tuple[int, int], bool] = {}   # actionID -> ended
        self.display: list[str] = []
        self.create_subscription(CollisionWarning, 'collision/warning', self.on_warning, ros.STATE_QOS)
        self.create_subscription(Denm, 'v2x/denm_received', self.on_denm, ros.STATE_QOS)
        self.get_logger().info('alerts play on the sound card' if self.audio
                               else f'no sound card: alerts are written to {self.output_dir}')

    def on_warning(self, w: CollisionWarning) -> None:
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
        path = write_wav(tone, self.output_dir / name)
        self.alerts.append(path)
        if self.audio:
            subprocess.Popen(['aplay', '-q', str(path)])
        else:
            self.get_logger().info(f'alert tone written to {path}')


def main(args: list[str] | None = None) -> None:
    ros.run_node(DriverAlertNode, args)


if __name__ == '__main__':
    main()
