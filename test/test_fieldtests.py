"""System tests: the paper's rear-end field runs replayed through one tram's full graph."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from rcas_bringup.bags import read_bag, read_decoded, write_bag
from rcas_bringup.fieldtests import PAPER_TABLE_I, RunResult, run_all, table
from rcas_bringup.replay import replay_bag
from rcas_bringup.scenario import FIELD_RUNS
from rcas_common.ros import to_sec
from rcas_msgs.msg import Cam
from rcas_v2x_bridge.station import receive

NS = '/tram_1'


@pytest.fixture(scope='module')
def replayed(bags_dir, tmp_path_factory) -> tuple[Path, dict[str, RunResult]]:
    out = tmp_path_factory.mktemp('fieldtests')
    results = run_all(bags_dir, out, NS)
    print('\n' + table(results))
    return out, {r.run.name: r for r in results}


@pytest.mark.parametrize('name', ['rear_end_38.9kmh', 'rear_end_49.8kmh'])
def test_warning_distance_matches_the_paper(replayed, name):
    r = replayed[1][name]
    assert r.warned
    assert r.d_w_m == pytest.approx(r.run.paper_d_w_m, abs=2.5)


def test_slow_run_warns_at_the_model_distance(replayed):
    # 28.8 km/h: the model's d_br + v t_r is 24.7 m, plus 0.8 m of one-tick lookahead;
    # the paper's 20.8 m is ~4 m shorter (README: its warning came late).
    r = replayed[1]['rear_end_28.8kmh']
    assert r.warned
    assert r.d_w_m == pytest.approx(24.7 + 0.8, abs=1.5)
    assert r.d_w_m > r.run.paper_d_w_m + 2.0


def test_warning_is_timely_and_driver_outcome_follows_table_2(replayed):
    for r in replayed[1].values():
        # the estimate fires within two ticks of the warning condition on the true state
        assert abs(r.warning_lag_s) <= 0.25, r.run.name
        # the recorded driver stops short when reacting faster than t_r = 1 s, overshoots when slower
        if r.run.driver_reaction_s < 1.0:
            assert r.final_gap_m > 0.0
        else:
            assert r.final_gap_m < 0.0


def test_nothing_warns_while_the_true_gap_exceeds_twice_the_trigger(replayed):
    out, results = replayed
    for name in results:
        outputs = read_decoded(out / f'{name}_out', [f'{NS}/collision/warning'])
        truth = read_decoded(_bag(name), [f'{NS}/truth/state'])
        gap_at = {round(to_sec(g.header.stamp), 1): g.gap_m for g in truth[f'{NS}/truth/state']}
        # warnings raised (a latched warning held on after its trigger is not a new one)
        warned = [w for w in outputs[f'{NS}/collision/warning'] if w.level == 2 and 'held' not in w.status]
        assert warned
        for w in warned:
            trigger = (w.braking_distance_m + w.safety_margin_m + w.reaction_distance_m
                       + w.lookahead_distance_m)
            true_gap = gap_at[round(to_sec(w.header.stamp), 1)]
            assert true_gap <= 2.0 * trigger or trigger == 0.0, (name, true_gap, trigger)


def _bag(name: str) -> Path:
    return Path(__file__).resolve().parent.parent / 'bags' / name


def test_outputs_of_every_node_are_recorded(replayed):
    out, results = replayed
    for name, r in results.items():
        o = read_decoded(out / f'{name}_out')
        states = o[f'{NS}/state']
        # 10 Hz estimates over the whole run, valid after the first fix
        assert len(states) == pytest.approx(10 * r.stats.bag_duration_s, abs=3)
        assert sum(s.valid for s in states) >= len(states) - 2
        assert len(o[f'{NS}/braking/prediction']) == len(states)
        assert len(o[f'{NS}/collision/warning']) == len(states)
        # what went on the air, decoded from its GN/BTP/UPER bytes
        air = [receive(bytes(f.data)) for f in o['/its_g5/frames']]
        cams_out = [r.cam for r in air if r.cam is not None and r.cam.station_id == 1001]
        assert cams_out and all(c.station_type == 11 and c.vehicle_length_m == 15.1 for c in cams_out)
        assert {c.station_id for c in o[f'{NS}/v2x/cam_received']} == {1002}
        # every frame on the air is signed (TS 103 097), and the leader's all verified
        assert all(r.packet.secured and r.packet.security.psid in (36, 37) for r in air)
        assert {c.security for c in o[f'{NS}/v2x/cam_received']} == {Cam.SECURITY_VERIFIED}
        assert len(o[f'{NS}/v2x/cam_received']) >= 0.95 * sum(1 for r in air if r.cam and r.cam.station_id == 1002)
        denms = [r.denm for r in air if r.denm is not None]
        assert denms and denms[0].cause_code == 97 and denms[0].sub_cause_code == 1
        assert {d.sequence_number for d in denms} == {denms[0].sequence_number} or len(denms) > 1
        png = out / f'{name}.png'
        assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n' and png.stat().st_size > 20_000


def test_bad_input_in_a_bag_is_rejected_counted_and_the_warning_still_comes(bags_dir, tmp_path):
    """NaN and out-of-range fixes, negative and NaN speeds, stale stamps injected into a field run."""

    run = FIELD_RUNS[1]
    msgs = []
    injected = 0
    for m in read_bag(bags_dir / run.bag_name):
        msgs.append((m.topic, m.t_ns, m))
        k = m.t_ns // 100_000_000
        if m.topic.endswith('gnss/fix') and k % 37 == 0:
            bad = m.decode()
            bad.latitude = math.nan if k % 2 else 123.0
            msgs.append((m.topic, m.t_ns + 10_000_000, bad))
            stale = m.decode()
            stale.header.stamp.sec -= 3
            msgs.append((m.topic, m.t_ns + 20_000_000, stale))
            injected += 2
        if m.topic.endswith('tacho/twist') and k % 41 == 0:
            t = m.decode()
            t.twist.linear.x = -3.0 if k % 2 else math.nan
            t.header.stamp.nanosec = (t.header.stamp.nanosec + 30_000_000) % 1_000_000_000
            msgs.append((m.topic, m.t_ns + 30_000_000, t))
            injected += 1
    msgs.sort(key=lambda x: x[1])
    write_bag(tmp_path / 'dirty', msgs)
    stats, recorded = replay_bag(tmp_path / 'dirty', tmp_path / 'dirty_out', NS, overrides=PAPER_TABLE_I)
    o = read_decoded(tmp_path / 'dirty_out')
    diag = [s for d in o['/diagnostics'] for s in d.status if s.name == f'{NS}/estimator: estimate']
    last = {kv.key: kv.value for kv in diag[-1].values}
    checks = sum(int(v) for k, v in last.items()
                 if k.startswith('rejected ') and 'chi-square' not in k and k != 'rejected total')
    assert checks == injected  # every injected bad message, by its reason
    assert int(last['rejected gnss: NaN position']) > 0
    assert int(last['rejected speed: negative speed']) > 0
    warned = [w for w in o[f'{NS}/collision/warning'] if w.level == 2]
    assert warned and warned[0].gap_m == pytest.approx(run.paper_d_w_m, abs=2.5)
    assert len(o[f'{NS}/state']) == pytest.approx(10 * stats.bag_duration_s, abs=3)
