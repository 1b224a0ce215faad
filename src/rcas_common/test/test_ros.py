"""The shared node helpers: the executor choice, its spin loop, the cheap log throttle."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor

from rcas_common import ros


@pytest.fixture
def context():
    ctx = rclpy.Context()
    rclpy.init(args=[], context=ctx, domain_id=ros.private_domain_id())
    yield ctx
    rclpy.try_shutdown(context=ctx)


def test_wall_clock_graphs_get_the_events_executor_and_sim_time_the_single_threaded(monkeypatch, context):
    monkeypatch.delenv('RCAS_EXECUTOR', raising=False)
    assert type(ros.make_executor(context, False)).__name__ == 'EventsExecutor'
    assert isinstance(ros.make_executor(context, True), SingleThreadedExecutor)
    monkeypatch.setenv('RCAS_EXECUTOR', 'single')
    assert isinstance(ros.make_executor(context, False), SingleThreadedExecutor)
    monkeypatch.setenv('RCAS_EXECUTOR', 'fast')
    with pytest.raises(ros.ConfigError, match="RCAS_EXECUTOR='fast'"):
        ros.make_executor(context, False)


@pytest.mark.parametrize('kind', ros.EXECUTORS)
def test_spin_runs_timers_and_returns_when_the_context_shuts_down(kind):
    # in a child process: the EventsExecutor's own spin() never wakes and holds the
    # interpreter, so a regression must time out there, not hang the suite
    script = textwrap.dedent('''
        import threading, time, rclpy
        from rclpy.executors import ExternalShutdownException
        from rcas_common import ros
        ctx = rclpy.Context()
        rclpy.init(args=[], context=ctx, domain_id=ros.private_domain_id())
        node = rclpy.create_node('ticker', context=ctx)
        ticks = []
        node.create_timer(0.1, lambda: ticks.append(time.monotonic()))
        ex = ros.make_executor(ctx, False)
        ex.add_node(node)
        threading.Timer(1.0, lambda: rclpy.try_shutdown(context=ctx)).start()
        t0 = time.monotonic()
        try:
            ros.spin(ex, ctx)
        except ExternalShutdownException:
            pass
        print(len(ticks), round(time.monotonic() - t0, 2))
    ''')
    out = subprocess.run([sys.executable, '-c', script], capture_output=True, text=True, timeout=30,
                         env={**os.environ, 'RCAS_EXECUTOR': kind})
    assert out.returncode == 0, out.stderr[-2000:]
    ticks, took = out.stdout.split()
    assert 8 <= int(ticks) <= 11          # 10 Hz for 1 s
    assert float(took) < 2.5              # back within a wait (1 s) of the shutdown


def test_a_throttled_line_reaches_rclpy_once_per_period(context):
    node = ros.GuardedNode('quiet', context=context)
    try:
        log = node.get_logger()
        assert log is node.get_logger()
        printed = [log.error('flooded', throttle_duration_sec=60.0) for _ in range(1000)]
        assert printed.count(True) == 1 and printed[0] is True
        # each call site has its own throttle, as in rclpy
        assert log.error('another line', throttle_duration_sec=60.0) is True
        once = [log.warning('once', once=True) for _ in range(5)]
        assert once == [True, False, False, False, False]
        skip = [log.info('skip first', skip_first=True) for _ in range(3)]
        assert skip == [False, True, True]
        assert log.debug('below the level') is False
        assert log.get_effective_level() == rclpy.logging.LoggingSeverity.INFO
        # rclpy saw the lines as coming from here, not from the QuickLogger
        files = {caller.file_path for caller in log._logger.contexts}
        assert files == {__file__}
    finally:
        node.destroy_node()
