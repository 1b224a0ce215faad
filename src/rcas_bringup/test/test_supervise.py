"""Restart decisions as values: back-off, healthy runs, crash loops, refused configurations."""

from __future__ import annotations

import pytest

from rcas_bringup.supervise import GiveUp, Restart, RestartPolicy, Supervision, describe_exit
from rcas_common.ros import CONFIG_EXIT


def test_crashes_back_off_and_a_healthy_run_resets_the_wait():
    sup = Supervision(['estimator'], RestartPolicy(first_delay_s=0.2, backoff=2.0, max_delay_s=1.0,
                                                   healthy_after_s=30.0, crash_loop_count=10))
    t, waits = 0.0, []
    for _ in range(5):
        sup.started('estimator', t)
        t += 1.0                                         # crashes one second after each start
        action = sup.ended('estimator', t, -9)
        assert isinstance(action, Restart)
        assert action.reason.startswith('estimator ended (killed by SIGKILL) after 1.0 s; restart ')
        waits.append(round(action.at_s - t, 3))
        t = action.at_s
    assert waits == [0.2, 0.4, 0.8, 1.0, 1.0]            # doubled, capped
    sup.started('estimator', t)
    action = sup.ended('estimator', t + 40.0, 1)         # after a healthy run: at once again
    assert action.at_s - (t + 40.0) == pytest.approx(0.2)
    assert sup.nodes['estimator'].restarts == 6


def test_a_crash_loop_is_given_up():
    sup = Supervision(['v2x_bridge'], RestartPolicy(crash_loop_count=5, crash_loop_window_s=60.0))
    actions = []
    for k in range(5):
        sup.started('v2x_bridge', 10.0 * k)
        actions.append(sup.ended('v2x_bridge', 10.0 * k + 1.0, 1))
    assert all(isinstance(a, Restart) for a in actions[:4])
    assert isinstance(actions[4], GiveUp) and actions[4].exit_code == 1
    assert actions[4].reason == 'v2x_bridge: 5 crashes within 60 s (last: exit 1): a crash loop, given up'
    # the same five crashes spread over more than the window are no loop
    sup = Supervision(['v2x_bridge'], RestartPolicy(crash_loop_count=5, crash_loop_window_s=60.0))
    for k in range(5):
        sup.started('v2x_bridge', 20.0 * k)
        assert isinstance(sup.ended('v2x_bridge', 20.0 * k + 1.0, 1), Restart)


def test_a_refused_configuration_is_not_restarted():
    sup = Supervision(['collision'])
    action = sup.ended('collision', 1.0, CONFIG_EXIT)
    assert isinstance(action, GiveUp) and action.exit_code == CONFIG_EXIT
    assert 'configuration refused' in action.reason


def test_exit_descriptions():
    assert describe_exit(-9) == 'killed by SIGKILL'
    assert describe_exit(-15) == 'killed by SIGTERM'
    assert describe_exit(1) == 'exit 1'
