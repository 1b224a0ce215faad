"""The decision's watchdogs as values: each fires within its stated timeout and names the input."""

from __future__ import annotations

import pytest

from rcas_collision.liveness import Liveness, LivenessConfig


def _first_problem(live: Liveness, start: float, step: float = 0.05) -> tuple[float, str]:
    t = start
    while (p := live.problem(t)) is None:
        t += step
    return t, p


def test_nothing_is_judged_before_the_graph_is_up():
    live = Liveness(LivenessConfig())
    assert live.problem(1000.0) is None


@pytest.mark.parametrize('silent', ['state', 'prediction'])
def test_a_stopped_input_is_a_fault_within_input_timeout(silent):
    live = Liveness(LivenessConfig(input_timeout_s=0.5, radio_timeout_s=2.5, check_period_s=0.05))
    for k in range(20):                      # 2 s of inputs at 10 Hz, health at 1 Hz
        t = 10.0 + 0.1 * k
        live.state(t)
        live.prediction(t)
        if k % 10 == 0:
            live.health(t, True, '')
    last = 11.9
    live.state(12.0) if silent == 'prediction' else live.prediction(12.0)
    t, problem = _first_problem(live, last + 0.05)
    assert 0.45 - 1e-9 <= t - last <= 0.5 + 1e-9
    node = 'estimator' if silent == 'state' else 'braking node'
    assert problem.startswith('system fault: no ') and f'({node} down?)' in problem


def test_a_silent_bridge_a_lapsed_lease_and_a_radio_fault():
    live = Liveness(LivenessConfig(input_timeout_s=0.5, radio_timeout_s=2.5, check_period_s=0.05))
    live.health(0.0, True, '')
    for k in range(100):
        live.state(0.1 * k)
        live.prediction(0.1 * k)
        assert live.problem(0.1 * k) is None or 0.1 * k >= 2.45
    assert live.problem(2.40) is None
    assert live.problem(2.45) == 'system fault: no V2X bridge health for 2.5 s (bridge down?)'
    live.health(2.5, False, '3 frames refused by the udp medium in the last second')
    assert live.problem(2.6) == 'radio fault: 3 frames refused by the udp medium in the last second'
    live.health(3.5, True, '')
    assert live.problem(3.6) is None
    live.liveliness('V2X bridge', False)    # DDS: the bridge's lease ran out
    assert live.problem(3.6) == 'system fault: V2X bridge down (its liveliness lapsed)'
    live.liveliness('V2X bridge', True)
    assert live.problem(3.7) is None
    live.liveliness('estimator', False)     # before its 0.5 s of silence
    assert live.problem(3.7) == 'system fault: estimator down (its liveliness lapsed)'


def test_a_bridge_never_heard_is_a_fault_after_the_radio_timeout():
    live = Liveness(LivenessConfig(radio_timeout_s=2.5))
    for k in range(40):
        live.state(0.1 * k)
        live.prediction(0.1 * k)
    assert live.problem(2.3) is None
    assert live.problem(2.5) == 'system fault: no V2X bridge health yet for 2.5 s (bridge down?)'
