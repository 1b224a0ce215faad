"""Braking node: TramState -> BrakingPrediction for every estimate.

Subscribes:  state               rcas_msgs/TramState
Publishes:   braking/prediction  rcas_msgs/BrakingPrediction (one per state)
             /diagnostics        diagnostic_msgs/DiagnosticArray at 1 Hz
"""

from __future__ import annotations

import math
from collections import Counter
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.node import Node

from rcas_braking.model import Adhesion, BrakingError, TramType, predict_braking, resample
from rcas_common import ros
from rcas_common.paths import share_file
from rcas_msgs.msg import BrakingPrediction, TramState, TrajectoryPoint


def default_tram_type_file() -> Path:
    return share_file('rcas_braking', 'config/varioLF.yaml')


class BrakingNode(Node):
    def __init__(self, **kwargs) -> None:
        super().__init__('braking', **kwargs)
        p = ros.declare_parameters(self, {
            'tram_type_file': ('', ros.text_param('Tram type YAML (empty: bundled VarioLF)')),
            'adhesion_a': (0.54, ros.float_param('Adhesion curve a', 0.01, 10.0)),
            'adhesion_b': (1.2, ros.float_param('Adhesion curve b (> a)', 0.02, 20.0)),
            'adhesion_c': (1.0, ros.float_param('Adhesion curve c (dry 1.0, wet 0.2)', 0.01, 5.0)),
            'adhesion_d': (1.0, ros.float_param('Adhesion curve d (dry 1.0, wet 0.2)', 0.01, 5.0)),
            'grade': (0.0, ros.float_param('Track grade, rise over run (+ uphill)', -0.1, 0.1)),
            'integration_step_s': (0.05, ros.float_param('Predictor RK4 step (0.05 s: < 1 mm error)', 0.001, 0.2)),
            'output_step_s': (0.1, ros.float_param('Time step of the published trajectory', 0.01, 1.0)),
        })
        path = p['tram_type_file'] or default_tram_type_file()
        self.tram = TramType.from_yaml(path)  # a bad file stops the node with the field named
        self.adhesion = Adhesion(p['adhesion_a'], p['adhesion_b'], p['adhesion_c'], p['adhesion_d'])
        self.grade = p['grade']
        self.step = p['integration_step_s']
        self.output_step = p['output_step_s']
        self.get_logger().info(f'tram type {self.tram.name} from {path}; adhesion peak '
                               f'{self.adhesion.peak:.3f}; grade {self.grade:+.3f}')
        self.counts: Counter[str] = Counter()
        self.last_error = ''
        self.pub = self.create_publisher(BrakingPrediction, 'braking/prediction', ros.STATE_QOS)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.create_subscription(TramState, 'state', self.on_state, ros.STATE_QOS)
        self.create_timer(1.0, self.on_diagnostics)

    def on_state(self, state: TramState) -> None:
        out = BrakingPrediction()
        out.header = state.header
        out.tram_type = self.tram.name
        out.initial_speed_mps = state.speed_mps
        out.stopping_distance_m = out.stopping_time_s = math.nan
        if not state.valid:
            out.valid = False
            out.status = f'state not valid: {state.status}'
            self.counts['invalid state'] += 1
            self.pub.publish(out)
            return
        try:
            # The estimate can dip slightly below 0 at standstill: that is a stopped tram.
            v0 = max(state.speed_mps, 0.0) if state.speed_mps > -0.5 else state.speed_mps
            traj = predict_braking(v0, self.tram, self.adhesion, self.grade, dt=self.step)
        except BrakingError as exc:
            out.valid = False
            out.status = str(exc)
            self.counts['rejected input'] += 1
            self.last_error = str(exc)
            self.get_logger().warning(f'no prediction: {exc}', throttle_duration_sec=1.0)
            self.pub.publish(out)
            return
        coarse = resample(traj, self.output_step)
        out.trajectory = [TrajectoryPoint(t_s=float(t), s_m=float(s), speed_mps=float(v))
                          for t, s, v in zip(coarse.t, coarse.s, coarse.v, strict=False)]
        out.stopping_distance_m = traj.stopping_distance_m
        out.stopping_time_s = traj.stopping_time_s
        out.valid = True
        self.counts['predictions'] += 1
        self.pub.publish(out)

    def on_diagnostics(self) -> None:
        level = DiagnosticStatus.WARN if self.counts['rejected input'] else DiagnosticStatus.OK
        values = dict(sorted(self.counts.items()))
        values['last error'] = self.last_error
        self.diag_pub.publish(ros.diagnostics(
            self.get_clock().now().to_msg(), f'{self.get_fully_qualified_name()}: prediction',
            self.get_namespace(), level, f'{self.tram.name}, {self.counts["predictions"]} predictions',
            values))


def main(args: list[str] | None = None) -> None:
    ros.run_node(BrakingNode, args)


if __name__ == '__main__':
    main()
