"""Floods against the live one-process graph on the UDP radio (issue 12.6): the estimate and
the decision keep their 10 Hz, a real tram's CAMs still come through promptly, and the
bridge says that it is flooded (:mod:`rcas_bringup.radio_flood`)."""

from __future__ import annotations

import pytest

from rcas_bringup.radio_flood import FLOOD_STATION, REAL_STATION, run


def test_ten_thousand_cams_per_second_from_one_station():
    r = run('one', seconds=12.0, rate=10_000)
    print(f'flood: {r.sent} sent ({r.sent / r.seconds:.0f}/s), real tram {r.real_sent}; read {r.packets_read}, '
          f'dropped by rate {r.rate_dropped}, by queue {r.queue_dropped}, superseded {r.superseded}; '
          f'states {r.state_hz:.1f} Hz, decisions {r.decision_hz:.1f} Hz, CPU {100 * r.cpu_share:.0f} %')
    assert r.sent / r.seconds > 8_000                      # the flood was a flood
    assert r.state_hz >= 9.5 and r.decision_hz >= 9.5
    assert r.states_valid and r.judged, r.not_judged
    assert FLOOD_STATION not in r.warned_about              # the flood never warns
    # every CAM of the real tram came through (its sender, starved of CPU beside the flood on
    # a 2-core machine, sends fewer than 10 per second), promptly
    assert r.real_received >= 0.95 * r.real_sent and r.real_sent >= 60, r.counts
    assert r.real_delay_p99_s < 0.1
    assert r.stations_published <= {REAL_STATION, FLOOD_STATION}
    # most of the flood reached the bridge (what it cannot read in time, the kernel drops from
    # the socket: 78-90 % were read on this 2-core machine, depending on its load), and of
    # what it read, all but ~20/s of the flood (and the real tram, and our own CAMs heard
    # back) is dropped on arrival, before any decoding
    assert r.packets_read > 0.5 * r.sent and r.packets_read - r.rate_dropped < 40 * (r.seconds + 3)
    assert r.flood_reported and r.diagnostic_level >= 1    # WARN, saying why


def test_the_driver_is_warned_of_the_real_tram_as_without_the_flood():
    """My tram runs at 10 m/s towards the real tram standing 200 m ahead, once without and
    once beside a 10 000 CAMs/s flood: the first warning comes at the same gap."""
    runs = {mode: run(mode, seconds=16.0, approach_mps=10.0) for mode in ('none', 'one')}
    for mode, r in runs.items():
        w = r.first_warning
        assert w is not None, mode
        trigger = w.braking_distance_m + w.safety_margin_m + w.reaction_distance_m + w.lookahead_distance_m
        print(f'{mode}: warned at a gap of {w.gap_m:.1f} m (trigger {trigger:.1f} m, margin {w.margin_m:.1f} m); '
              f'states {r.state_hz:.1f} Hz')
        assert -2.0 <= w.margin_m <= 0.0 and w.gap_m > w.braking_distance_m + w.reaction_distance_m
        assert r.state_hz >= 9.5 and FLOOD_STATION not in r.warned_about
    assert runs['one'].first_warning.gap_m == pytest.approx(runs['none'].first_warning.gap_m, abs=2.0)
