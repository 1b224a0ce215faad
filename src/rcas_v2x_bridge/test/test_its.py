"""ETSI time, CAM generation rules (EN 302 637-2) and the DENM lifecycle (EN 302 637-3)."""

from __future__ import annotations

import math

import pytest

from rcas_v2x_bridge.its import (
    CamGenState,
    DenmService,
    Kinematics,
    cam_due,
    generation_delta_time,
    timestamp_its_ms,
)


def test_timestamp_its_counts_leap_seconds():
    assert timestamp_its_ms(1_072_915_200.0) == 0  # 2004-01-01T00:00:00Z
    # 2020-01-01T00:00:00Z: 16 years of seconds plus the 5 leap seconds since 2004
    assert timestamp_its_ms(1_577_836_800.0) == (1_577_836_800 - 1_072_915_200 + 5) * 1000
    # just before and after the 2016-12-31 leap second
    assert timestamp_its_ms(1_483_228_799.0) == (1_483_228_799 - 1_072_915_200 + 4) * 1000
    assert timestamp_its_ms(1_483_228_800.0) == (1_483_228_800 - 1_072_915_200 + 5) * 1000
    assert generation_delta_time(1_577_836_800.0) == ((1_577_836_800 - 1_072_915_200 + 5) * 1000) % 65536


def run_rules(speed_mps, heading_rate_dps=0.0, seconds=5.0):
    state, sent = CamGenState(), []
    for k in range(int(seconds * 10) + 1):
        t = round(k * 0.1, 9)
        now = Kinematics(speed_mps * t, 0.0, (heading_rate_dps * t) % 360.0, speed_mps)
        send, state = cam_due(state, t, now)
        if send:
            sent.append(t)
    return sent


def test_stationary_tram_sends_at_t_gen_cam_max():
    assert run_rules(0.0) == [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]


def test_moving_tram_sends_on_position_change():
    # 10 m/s: more than 4 m after 0.5 s
    sent = run_rules(10.0)
    assert sent[:4] == [0.0, 0.5, 1.0, 1.5]
    assert all(b - a == pytest.approx(0.5) for a, b in zip(sent, sent[1:], strict=False))


def test_heading_change_triggers():
    # 1 m/s (no position trigger before 4 s) turning at 10 deg/s: > 4 deg after 0.5 s
    sent = run_rules(1.0, heading_rate_dps=10.0)
    assert sent[:3] == [0.0, 0.5, 1.0]


def test_after_dynamics_stop_interval_returns_to_max():
    state = CamGenState()
    sent = []
    for k in range(60):
        t = round(k * 0.1, 9)
        x = 10.0 * min(t, 1.05)  # moves for ~1 s, then stands
        send, state = cam_due(state, t, Kinematics(x, 0.0, 0.0, 10.0 if t < 1.05 else 0.0))
        if send:
            sent.append(t)
    # T_GenCam = 0.5 s is kept for N_GenCam = 3 CAMs after the last dynamic one, then 1 s.
    gaps = [round(b - a, 3) for a, b in zip(sent, sent[1:], strict=False)]
    assert gaps[-1] == 1.0
    assert 0.5 in gaps


def test_denm_lifecycle():
    svc = DenmService(station_id=1001, transmission_interval_s=0.5)
    first = svc.request(10.0, True, 97, 1, 49.8, 18.2, 2.0)
    assert (first.originating_station_id, first.sequence_number) == (1001, 1)
    assert first.detection_time == first.reference_time == 10.0
    assert svc.request(10.1, True, 97, 1, 49.8, 18.2, 2.0) is None  # inside the interval
    assert svc.repeat(10.3) is None
    rep = svc.repeat(10.5)
    assert rep.sequence_number == 1 and rep.reference_time == pytest.approx(10.1)
    upd = svc.request(11.0, True, 97, 1, 49.8, 18.2, 2.0)
    assert upd.sequence_number == 1 and upd.reference_time == 11.0 and upd.detection_time == 10.0
    end = svc.request(11.2, False, 97, 1, 49.8, 18.2, 2.0)
    assert end.terminated and end.sequence_number == 1
    assert svc.request(11.3, False, 97, 1, 49.8, 18.2, 2.0) is None  # already cancelled
    assert svc.repeat(12.0) is None
    second = svc.request(20.0, True, 97, 1, 49.8, 18.2, 2.0)
    assert second.sequence_number == 2  # a new event, a new actionID


def test_denm_expires_after_validity():
    svc = DenmService(station_id=5, transmission_interval_s=0.5)
    svc.request(0.0, True, 97, 1, 0.0, 0.0, 1.0)
    assert svc.repeat(0.5) is not None
    assert svc.repeat(1.0) is not None
    assert svc.repeat(1.5) is None and svc.event is None
    assert math.isfinite(svc.request(2.0, True, 97, 1, 0.0, 0.0, 1.0).reference_time)


def test_low_frequency_container_at_most_every_500_ms():
    from rcas_v2x_bridge.its import low_frequency_due
    last, with_lf = -math.inf, []
    for k in range(20):                       # a CAM every 200 ms
        t = 0.2 * k
        if low_frequency_due(last, t):
            last = t
            with_lf.append(round(t, 1))
    assert with_lf == [0.0, 0.6, 1.2, 1.8, 2.4, 3.0, 3.6]
