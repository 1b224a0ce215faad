"""Braking node: TramState -> BrakingPrediction for every estimate.

Subscribes:  state               rcas_msgs/TramState
Publishes:   braking/prediction  rcas_msgs/BrakingPrediction (one per state)
             /diagnostics        diagnostic_msgs/DiagnosticArray at 1 Hz

The grade ahead comes from the track map's heights where it has them (the
GeoJSON's third coordinate), else from the `grade` parameter.
"""

from __future__ import annotations

import math
from collections import Counter
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

from rcas_braking.model import (
    Adhesion,
    BoundSpec,
    BrakingError,
    GradeProfile,
    TramType,
    braking_start_speed,
    predict_braking,
    torque_from_motion,
    upper_stopping_distance,
)
from rcas_common import ros
from rcas_common.paths import share_file
from rcas_common.track_map import default_map_path, load_map
from rcas_msgs.msg import BrakingPrediction, TramState, TrajectoryPoint

INITIAL_TORQUE_MODES = ('zero', 'from_acceleration')


def default_tram_type_file() -> Path:
    return share_file('rcas_braking', 'config/varioLF.yaml')


class BrakingNode(ros.GuardedNode):
    def __init__(self, **kwargs) -> None:
        super().__init__('braking', **kwargs)
        p = ros.declare_parameters(self, {
            'tram_type_file': ('', ros.plain_param('Tram type YAML (empty: bundled VarioLF)')),
            'map_file': ('', ros.plain_param('Track map GeoJSON for the grade (empty: bundled depot track)')),
            'adhesion_a': (0.54, ros.float_param('Adhesion curve a', 0.01, 10.0)),
            'adhesion_b': (1.2, ros.float_param('Adhesion curve b (> a)', 0.02, 20.0)),
            'adhesion_c': (1.0, ros.float_param('Adhesion curve c (dry 1.0, wet 0.2)', 0.01, 5.0)),
            'adhesion_d': (1.0, ros.float_param('Adhesion curve d (dry 1.0, wet 0.2)', 0.01, 5.0)),
            'grade': (0.0, ros.float_param('Grade where the map has no heights (+ uphill)', -0.15, 0.15)),
            'grade_lookahead_m': (300.0, ros.float_param('Length of the grade profile taken from the map',
                                                         10.0, 5000.0)),
            'initial_torque': ('zero', ros.plain_param(
                "Motor torque when braking starts: 'zero' (the paper) or 'from_acceleration' "
                '(the torque that explains the estimated acceleration)')),
            'output_step_s': (0.1, ros.float_param('Time step of the published trajectory', 0.01, 1.0)),
            'bound_speed_sigmas': (2.0, ros.float_param('Upper bound: speed + k sigma', 0.0, 5.0)),
            'bound_mass_tolerance': (0.05, ros.float_param('Upper bound: mass + this fraction', 0.0, 0.5)),
            'bound_adhesion_c': (0.0, ros.float_param('Upper bound: adhesion c (0: nominal)', 0.0, 5.0)),
            'bound_adhesion_d': (0.0, ros.float_param('Upper bound: adhesion d (0: nominal)', 0.0, 5.0)),
        })
        if p['initial_torque'] not in INITIAL_TORQUE_MODES:
            raise BrakingError(f"initial_torque must be one of {INITIAL_TORQUE_MODES}, got {p['initial_torque']!r}")
        path = p['tram_type_file'] or default_tram_type_file()
        self.tram = TramType.from_yaml(path)  # a bad file stops the node with the field named
        self.adhesion = Adhesion(p['adhesion_a'], p['adhesion_b'], p['adhesion_c'], p['adhesion_d'])
        low = None
        if p['bound_adhesion_c'] > 0.0 and p['bound_adhesion_d'] > 0.0:
            low = Adhesion(p['adhesion_a'], p['adhesion_b'], p['bound_adhesion_c'], p['bound_adhesion_d'])
        self.bound = BoundSpec(p['bound_speed_sigmas'], p['bound_mass_tolerance'], low)
        self.map = load_map(p['map_file'] or default_map_path())
        self.grade = p['grade']
        self.lookahead_m = p['grade_lookahead_m']
        self.torque_mode = p['initial_torque']
        self.output_step = p['output_step_s']
        self.get_logger().info(
            f'tram type {self.tram.name} from {path}; adhesion peak {self.adhesion.peak:.3f}; '
            f'grade from the map where it has heights, else {self.grade:+.3f}; '
            f'initial torque {self.torque_mode}')
        self.counts: Counter[str] = Counter()
        self.last_error = ''
        self.pub = self.create_publisher(BrakingPrediction, 'braking/prediction', ros.STATE_QOS)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.create_subscription(TramState, 'state', self.on_state, ros.STATE_QOS)
        self.create_timer(1.0, self.on_diagnostics)

    def grade_profile(self, state: TramState) -> GradeProfile:
        if state.track_id in self.map.tracks and math.isfinite(state.s_m):
            ahead = self.map.grade_ahead(state.track_id, state.s_m, state.direction or 1, self.lookahead_m)
            if ahead is not None:
                return GradeProfile(*ahead)
        return GradeProfile.constant(self.grade)

    def invalid(self, state: TramState, status: str) -> BrakingPrediction:
        out = BrakingPrediction()
        out.header = state.header
        out.tram_type = self.tram.name
        out.initial_speed_mps = state.speed_mps
        out.stopping_distance_m = out.stopping_time_s = out.stopping_distance_upper_m = math.nan
        out.initial_torque_nm = out.grade_ahead = math.nan
        out.valid = False
        out.status = status
        return out

    def on_fault(self, text: str) -> None:
        # the state being predicted gets an answer: no prediction, and why
        if self._current is not None:
            self.pub.publish(self.invalid(self._current, f'internal error: {text}'))
            self._current = None

    _current: TramState | None = None

    def on_state(self, state: TramState) -> None:
        self._current = state
        out = self.invalid(state, '')
        if not state.valid:
            out.status = f'state not valid: {state.status}'
            self.counts['invalid state'] += 1
            self.pub.publish(out)
            return
        problem = self.map.mismatch(state.map_digest, state.track_id)
        if problem is not None:
            # the grade ahead would be read off another map than the estimate's
            out.status = problem
            self.counts['state on another map'] += 1
            self.get_logger().error(out.status, throttle_duration_sec=5.0)
            self.pub.publish(out)
            return
        try:
            speed_std = math.sqrt(max(state.covariance[4], 0.0)) if math.isfinite(state.covariance[4]) else 0.0
            v0 = braking_start_speed(state.speed_mps, speed_std)
            profile = self.grade_profile(state)
            torque0 = 0.0
            if self.torque_mode == 'from_acceleration' and math.isfinite(state.acceleration_mps2):
                torque0 = torque_from_motion(max(v0, 0.0), state.acceleration_mps2, self.tram,
                                             profile.grades[0])
            traj = predict_braking(v0, self.tram, self.adhesion, profile, torque0,
                                   sample_dt=self.output_step)
            upper = upper_stopping_distance(v0, speed_std, self.tram, self.adhesion, profile, torque0,
                                            self.bound)
        except BrakingError as exc:
            out.valid = False
            out.status = str(exc)
            self.counts['rejected input'] += 1
            self.last_error = str(exc)
            self.get_logger().warning(f'no prediction: {exc}', throttle_duration_sec=1.0)
            self.pub.publish(out)
            self._current = None
            return
        out.trajectory = [TrajectoryPoint(t_s=float(t), s_m=float(s), speed_mps=float(v))
                          for t, s, v in zip(traj.t, traj.s, traj.v, strict=True)]
        out.stopping_distance_m = traj.stopping_distance_m
        out.stopping_time_s = traj.stopping_time_s
        out.stopping_distance_upper_m = upper
        out.initial_torque_nm = torque0
        out.grade_ahead = profile.grades[0]
        out.valid = True
        self.counts['predictions'] += 1
        self.pub.publish(out)
        self._current = None

    def on_diagnostics(self) -> None:
        level = DiagnosticStatus.WARN if self.counts['rejected input'] else DiagnosticStatus.OK
        if self.counts['state on another map'] or self.fault(self.get_clock().now().nanoseconds * 1e-9):
            level = DiagnosticStatus.ERROR
        values = dict(sorted(self.counts.items()))
        values['last error'] = self.last_error
        values.update(self.fault_values())
        self.diag_pub.publish(ros.diagnostics(
            self.get_clock().now().to_msg(), f'{self.get_fully_qualified_name()}: prediction',
            self.get_namespace(), level, f'{self.tram.name}, {self.counts["predictions"]} predictions',
            values))


def main(args: list[str] | None = None) -> None:
    ros.run_node(BrakingNode, args)


if __name__ == '__main__':
    main()
