"""./rcas trams: several trams' graphs live in one process, each hearing the others."""

from __future__ import annotations

from rcas_bringup.fleet import main, run


def test_three_trams_in_one_process_run_at_10_hz_and_stay_quiet():
    r = run(3, neighbours=2, seconds=5.0, settle_s=4.0)
    assert r.neighbours == 2
    assert r.state_hz_min >= 9.5 and r.judged_hz_min >= 9.5      # every tram judges at 10 Hz
    assert r.latency_p99_s < 0.1 and r.live
    assert r.warnings == 0                                        # standing in a queue: no warning
    assert 0.0 < r.cpu_share < 2.0


def test_the_command_prints_one_row_per_run(capfd):   # (the EventsExecutor wants a real stderr)
    assert main(['2', '--neighbours', '1', '--seconds', '3']) == 0
    rows = [line for line in capfd.readouterr().out.splitlines() if line.startswith('| 2 |')]
    assert len(rows) == 1 and rows[0].endswith('| yes |')
