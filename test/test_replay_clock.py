"""System test: a replay advances /clock between sparse messages, as ros2 bag play --clock.

A field recording with a 1 Hz GNSS receiver, the 2 Hz tachograph and no 10 Hz
topic: the graph's 10 Hz timers must run as they would live (issue 15, item 6).
"""

from __future__ import annotations

import pytest

from rcas_bringup.bags import read_bag, read_decoded, write_bag
from rcas_bringup.fieldtests import PAPER_TABLE_I
from rcas_bringup.replay import clock_grid, replay_bag
from rcas_bringup.scenario import FIELD_RUNS

NS = '/tram_1'


def test_clock_grid_is_strictly_between_and_on_multiples():
    assert list(clock_grid(1_000_000_000, 1_100_000_000, 40.0)) == [
        1_025_000_000, 1_050_000_000, 1_075_000_000]
    assert list(clock_grid(1_010_000_000, 1_060_000_000, 40.0)) == [1_025_000_000, 1_050_000_000]
    assert list(clock_grid(0, 10**9, 0.0)) == []


@pytest.fixture(scope='module')
def sparse_bag(bags_dir, tmp_path_factory):
    """The 38.9 km/h field run thinned to 1 Hz fixes and the tachograph, no IMU (and no
    10 Hz ground truth, which a field recording does not have)."""
    run = FIELD_RUNS[1]
    out = tmp_path_factory.mktemp('sparse') / 'sparse'
    kept = []
    for m in read_bag(bags_dir / run.bag_name):
        if m.topic.endswith(('imu/data', 'truth/state')):
            continue
        if m.topic.endswith('gnss/fix') and (m.t_ns // 100_000_000) % 10:
            continue
        kept.append((m.topic, m.t_ns, m))
    assert {t for t, _, _ in kept} >= {f'{NS}/gnss/fix', f'{NS}/tacho/twist'}
    write_bag(out, kept)
    return run, out


@pytest.mark.parametrize('clock_hz', [0.0, 40.0])
def test_timers_run_between_sparse_messages(sparse_bag, tmp_path, clock_hz):
    run, bag = sparse_bag
    stats, _ = replay_bag(bag, tmp_path / 'out', NS, overrides=PAPER_TABLE_I, clock_hz=clock_hz)
    o = read_decoded(tmp_path / 'out')
    states = o[f'{NS}/state']
    expected = 10.0 * stats.bag_duration_s
    warnings = o[f'{NS}/collision/warning']
    judged = [w for w in warnings if w.judged]
    first = next((w for w in warnings if w.level == 2), None)
    print(f'clock {clock_hz:g} Hz: {len(states)} states, {len(warnings)} decisions '
          f'({len(warnings) - len(judged)} not judged) in {stats.bag_duration_s:.1f} s, '
          f'{stats.clock_ticks} clock steps, first WARNING at a gap of '
          f'{first.gap_m if first else float("nan"):.1f} m')
    if clock_hz == 0.0:
        # only at message times: 2 Hz tachograph + 1 Hz fixes + CAMs, far from 10 Hz
        assert len(states) < 0.6 * expected
        return
    assert stats.clock_ticks > 15 * stats.bag_duration_s   # the 10 and 20 Hz timers come due between messages
    assert len(states) == pytest.approx(expected, abs=3)
    assert len(warnings) == pytest.approx(expected, abs=3)
    # after the start (the first fixes), every decision is judged: no silence between messages
    settled = [w for w in warnings if w.header.stamp.sec + 1e-9 * w.header.stamp.nanosec
               > stats.first_s + 5.0]
    assert settled and all(w.judged for w in settled), {w.status for w in settled if not w.judged}
    # 1 Hz fixes without the IMU: a coarser estimate, never a later warning than the
    # full recording's (40.4 m in Table II)
    assert first is not None and run.paper_d_w_m - 2.5 <= first.gap_m <= run.paper_d_w_m + 8.0
