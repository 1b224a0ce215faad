"""The closed loop with the node graph in it: does a driver who brakes t_r after the *graph's*
warning stop short of the other tram?

Every 100 ms the true motion (:class:`rcas_bringup.conflicts.World`) gives the
follower's noisy sensors and, when due, the other tram's CAM bytes; they go into
the tram's real nodes (one process, one executor, use_sim_time, the DDS radio,
delivered like a bag replay). The driver brakes t_r after the first WARNING the
graph publishes; a tram coming towards me brakes t_r after it receives my DENM
(the bytes my bridge put on the air). Everything that went in and came out,
with the ground truth, can be written to a rosbag2 recording.

    ./rcas closed-loop [--scenario head_on_40kmh] [--bags out/closed_loop]
    ./rcas closed-loop --suite daily      # daily operation: stops, queues, meetings (rcas_bringup.daily)
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, replace
from itertools import groupby
from pathlib import Path
from typing import Any

import numpy as np
from rclpy.node import Node

from rcas_braking.model import TramType
from rcas_bringup.bags import write_bag
from rcas_bringup.conflicts import (LEVEL_WARNING, Conflict, Outcome, SensorModel, World, last_moment_s,
                                    tick_messages)
from rcas_bringup.replay import DDS_RADIO, RECORD_QOS, GraphReplay, Player, ReplayStats, output_topics
from rcas_bringup.tram import MAP_NODES, graph_in_process, merge_overrides
from rcas_common import ros
from rcas_common.paths import ostrava_map_path
from rcas_common.track_map import Leg, TrackMap, default_map_path, load_map
from rcas_msgs.msg import CollisionWarning, RadioFrame
from rcas_v2x_bridge.cam_codec import CodecError
from rcas_v2x_bridge.station import receive

T0 = 1_591_000_000.0
INPUT_TOPICS = {
    'gnss/fix': 'sensor_msgs/msg/NavSatFix',
    'imu/data': 'sensor_msgs/msg/Imu',
    'tacho/twist': 'geometry_msgs/msg/TwistStamped',
    'truth/state': 'rcas_msgs/msg/GroundTruth',
}

# What the scenarios deploy, as the bundled tram.yaml does (the paper's d_s = 0 judges the
# predictor, not a driver): 1 m, widened by two sigma of the estimate and the CAM
# confidences. Explicit here so that the scenarios do not change with the file.
DEPLOYED = {'collision': ['safety_margin_m:=1.0', 'uncertainty_sigmas:=2.0', 'on_sight_speed_mps:=3.0',
                          'on_sight_max_speed_mps:=4.2',
                          'normal_braking_mps2:=1.3', 'cam_timeout_s:=5.0']}


@dataclass
class LoopResult:
    outcome: Outcome
    stats: ReplayStats
    first_denm_s: float = math.nan
    recorded: int = 0


class _Watcher(Node):
    """The driver's eyes and the other tram's radio: the graph's warnings and my DENMs."""

    def __init__(self, context: Any, namespace: str, station_id: int) -> None:
        super().__init__('closed_loop_watcher', context=context)
        self.station_id = station_id
        self.warnings: list[CollisionWarning] = []
        self.denm_t: list[float] = []
        self.create_subscription(CollisionWarning, f'{namespace}/collision/warning', self.warnings.append,
                                 RECORD_QOS)
        self.create_subscription(RadioFrame, ros.RADIO_FRAME_TOPIC, self.on_frame, RECORD_QOS)

    def on_frame(self, frame: RadioFrame) -> None:
        try:
            got = receive(bytes(frame.data))
        except CodecError:
            return
        if got.denm is not None and got.denm.station_id == self.station_id and got.denm.termination is None:
            self.denm_t.append(ros.to_sec(frame.header.stamp))


@dataclass
class Loop:
    """One tram's graph in the loop: the player feeding it, the watcher of its outputs."""

    player: Player
    watcher: _Watcher
    graph: GraphReplay
    stats: ReplayStats

    def deliver(self, msgs: list[tuple[str, int, Any]]) -> None:
        """Put one tick's messages (topic, stamp ns, message) in, in stamp order, and run the
        graph until it has computed every consequence."""
        for t_ns, group in groupby(sorted(msgs, key=lambda m: m[1]), key=lambda m: m[1]):
            self.graph.deliver(self.player, t_ns, [(topic, msg) for topic, _, msg in group], self.stats)

    @property
    def latest(self) -> CollisionWarning | None:
        return self.watcher.warnings[-1] if self.watcher.warnings else None


@contextmanager
def graph_loop(namespace: str, params_file: Path | None, overrides: dict[str, Sequence[str]] | None,
               record: bool, station_id: int) -> Iterator[Loop]:
    """The tram's nodes in one process on one executor (use_sim_time, the DDS radio, a DDS
    domain of their own), fed like a bag replay."""
    with graph_in_process(namespace, params_file, True, merge_overrides(DDS_RADIO, overrides),
                          ros.private_domain_id()) as (context, executor, nodes):   # apart from any live graph
        topics = {f'{namespace}/{t}': m for t, m in INPUT_TOPICS.items()}
        topics[ros.RADIO_FRAME_TOPIC] = 'rcas_msgs/msg/RadioFrame'
        player = Player(context, topics, output_topics(namespace) if record else {})
        watcher = _Watcher(context, namespace, station_id)
        executor.add_node(player)
        executor.add_node(watcher)
        graph = GraphReplay(context, executor, nodes)
        graph.match(player)
        try:
            yield Loop(player, watcher, graph, ReplayStats())
        finally:
            executor.remove_node(player)
            executor.remove_node(watcher)
            player.destroy_node()
            watcher.destroy_node()


def run_in_the_loop(track_map: TrackMap, c: Conflict, tram: TramType, *,
                    overrides: dict[str, Sequence[str]] | None = None, params_file: Path | None = None,
                    namespace: str = '/tram_1', seed: int = 0, start_unix_s: float = T0,
                    model: SensorModel = SensorModel(), reaction_time_s: float = 1.0,
                    bag: Path | None = None, station_id: int = 1001) -> LoopResult:
    """Run one conflict with the tram's node graph judging; return what happened.

    Args:
        overrides: Per node, 'param:=value' on top of the parameter file (the decision's
            d_s and k, the map of a network scenario).
        bag: Write inputs, outputs and ground truth here.
    """
    with graph_loop(namespace, params_file, overrides, bag is not None, station_id) as loop:
        out = Outcome()
        rng = np.random.default_rng(seed)
        w = World(track_map, c, tram, model.length_m)
        inputs: list[tuple[str, int, Any]] = []
        warned = False
        k = 0
        while w.running:
            row = w.row(w.cam() is not None)
            gap = w.gap()
            msgs = tick_messages(track_map, k, row, gap, warned, rng, start_unix_s, namespace, model)
            inputs += msgs
            loop.deliver(msgs)
            # The driver sees the graph's decision for this tick.
            latest = loop.latest
            if out.record(row, latest.level if latest else 0, latest.judged if latest else None, gap):
                warned = True
                out.first_warning_s = ros.to_sec(latest.header.stamp) - start_unix_s
                w.driver_brakes(out.first_warning_s + reaction_time_s)
            if c.other_reacts_to_denm and loop.watcher.denm_t:
                w.other_brakes(loop.watcher.denm_t[0] - start_unix_s + reaction_time_s)
            w.advance()
            k += 1
        denm_t = loop.watcher.denm_t
        result = LoopResult(out, loop.stats, denm_t[0] - start_unix_s if denm_t else math.nan)
        if bag is not None:
            result.recorded = write_bag(bag, sorted(inputs + list(loop.player.recorded), key=lambda m: m[1]))
        return result


@dataclass(frozen=True)
class Scenario:
    """A named conflict on a map, with the node overrides that map needs."""

    name: str
    map_file: str            # '' : the bundled depot track
    conflict: Conflict
    start_track: str = 'depot_1'
    start_direction: int = 1
    model: SensorModel = SensorModel()
    approach: bool = False     # rear-end approach: the lead on the last moment to stop is scored
    lead_within_s: float = 2.0  # ... and must be 0 to this (a late braker's own brake moves the moment)

    def overrides(self, base: dict[str, Sequence[str]] | None = None) -> dict[str, list[str]]:
        extra: dict[str, list[str]] = {'estimator': [f'track_id:={self.start_track}',
                                                     f'driving_direction:={self.start_direction}']}
        if self.map_file:
            for node in MAP_NODES:
                extra.setdefault(node, []).append(f'map_file:={self.map_file}')
        return merge_overrides(base, extra)


def _depot(s_from: float, s_to: float) -> tuple[Leg, ...]:
    return (Leg('depot_1', 1 if s_to > s_from else -1, s_from, s_to),)


def scenarios() -> list[Scenario]:
    """The conflict scenarios of the closed loop, each at several speeds."""
    net = str(default_map_path('test_network.geojson'))
    out = []
    standing = Conflict('standing leader', _depot(50.0, 1000.0), 50 / 3.6, _depot(600.0, 1000.0), 0.0,
                        duration_s=90.0)
    for kmh in (30, 50, 65):
        out.append(Scenario(f'standing_leader_{kmh}kmh', '', replace(standing, my_speed_mps=kmh / 3.6),
                            approach=True))
    for kmh in (30, 50):
        out.append(Scenario(f'slower_leader_{kmh}kmh', '', Conflict(
            'slower leader', _depot(50.0, 1000.0), kmh / 3.6, _depot(300.0, 1000.0), 4.0, duration_s=90.0),
            approach=True))
    for kmh in (30, 45):
        out.append(Scenario(f'braking_leader_{kmh}kmh', '', Conflict(
            'leader braking ahead', _depot(50.0, 1000.0), kmh / 3.6, _depot(140.0, 1000.0), kmh / 3.6,
            other_brakes_at_s=8.0, other_decel_mps2=1.2, duration_s=90.0), approach=True))
    # the estimate under stress while it matters: GNSS gone for the last 12 s before the
    # warning (dead reckoning), a wheel slip of +3 m/s on the tachograph just before it
    out.append(Scenario('standing_leader_outage_50kmh', '', replace(standing, name='standing leader, GNSS outage'),
                        model=SensorModel(gnss_outage_s=(22.0, 34.0)), approach=True))
    out.append(Scenario('standing_leader_slip_50kmh', '', replace(standing, name='standing leader, wheel slip'),
                        model=SensorModel(slip=(29.0, 32.0, 3.0)), approach=True))
    # a late braker at a queue: a normal 1.0 m/s2 brake begun where it cannot stop short
    for kmh, at_gap in ((30, 28.0), (40, 45.0)):
        out.append(Scenario(f'late_braker_queue_{kmh}kmh', '', replace(
            standing, name='drawing up behind a queue, braking normally but late', my_speed_mps=kmh / 3.6,
            my_normal_brake_at_gap_m=at_gap, my_normal_decel_mps2=1.0), approach=True, lead_within_s=math.inf))
    for kmh in (20, 40):
        out.append(Scenario(f'head_on_{kmh}kmh', '', Conflict(
            'head-on, single track', _depot(50.0, 1000.0), kmh / 3.6, _depot(950.0, 0.0), 8.0,
            other_reacts_to_denm=True, duration_s=90.0)))
    mine = (Leg('straight', -1, 250.0, 0.0), Leg('approach', -1, 300.0, 0.0))
    for kmh, d_other in ((25, 250.0), (40, 250.0), (40, 200.0)):
        theirs = (Leg('diverging', -1, d_other, 0.0), Leg('approach', -1, 300.0, 0.0))
        out.append(Scenario(f'flank_merge_{kmh}kmh_{d_other:.0f}m', net, Conflict(
            'flank at a merging switch', mine, kmh / 3.6, theirs, kmh / 3.6, duration_s=90.0,
            merge_at_m=(250.0, d_other)), 'straight', -1))
    for kmh in (20, 40):
        out.append(Scenario(f'parallel_track_{kmh}kmh', net, Conflict(
            'passing on a parallel track', (Leg('approach', 1, 20.0, 300.0), Leg('straight', 1, 0.0, 300.0)),
            # 36 s: at 40 km/h the run ends 120 m past the toe, not 6 m past the clearance
            # point, where the branch is still being resolved and the last tick is degraded
            kmh / 3.6, (Leg('parallel', -1, 500.0, 0.0),), kmh / 3.6, duration_s=36.0, expect_conflict=False),
            'approach', 1))
    out.append(Scenario('crossing_track_30kmh', net, Conflict(
        'a tram over the diamond crossing ahead', (Leg('approach', 1, 20.0, 300.0), Leg('straight', 1, 0.0, 300.0),
                                                  Leg('beyond#1', 1, 0.0, 160.0)),
        30 / 3.6, (Leg('cross_south', 1, 0.0, 200.0), Leg('cross_north', 1, 0.0, 200.0)), 40 / 3.6,
        duration_s=40.0, expect_conflict=False), 'approach', 1))
    grade = str(default_map_path('depot_downgrade_4pct.geojson'))
    for kmh in (40, 50):
        # the accelerometer senses gravity: 0.39 m/s^2 of apparent braking on 4 %
        out.append(Scenario(f'standing_leader_downgrade_4pct_{kmh}kmh', grade, Conflict(
            'standing leader on a 4 % down-grade', _depot(50.0, 1000.0), kmh / 3.6, _depot(600.0, 1000.0), 0.0,
            duration_s=90.0), approach=True))
    out.append(Scenario('stale_cams_standing_50kmh', '', Conflict(
        'standing leader, a CAM only every 2 s (stale)', _depot(50.0, 1000.0), 50 / 3.6, _depot(600.0, 1000.0),
        0.0, cam_period_s=2.0, duration_s=90.0)))
    out.append(Scenario('cams_stop_30kmh', '', Conflict(
        'leader whose CAMs stop', _depot(50.0, 1000.0), 30 / 3.6, _depot(300.0, 1000.0), 0.0,
        cams_stop_at_s=5.0, duration_s=25.0)))
    return out


# Two merging switches of the Ostrava network (OpenStreetMap, ODbL: read from
# ../shared/data, never copied): (merged track, direction, my incoming track, its incoming track).
OSTRAVA_MERGES = (('way/59432697', 1, 'way/26344918', 'way/43698652'),
                  ('way/322295210', 1, 'way/322295209', 'way/322125555'))


def ostrava_scenarios(track_map: TrackMap, map_file: str) -> list[Scenario]:
    """Flank conflicts at real merging switches: both trams 200 m out, at 30 and 40 km/h."""
    def into(tid: str, d: int, length: float) -> Leg:       # the last `length` m before the end
        full = track_map.tracks[tid].length_m
        return Leg(tid, d, full - length, full) if d > 0 else Leg(tid, d, length, 0.0)

    def out_of(tid: str, d: int, length: float) -> Leg:     # the first `length` m
        full = track_map.tracks[tid].length_m
        return Leg(tid, d, 0.0, length) if d > 0 else Leg(tid, d, full, full - length)

    out = []
    for merged, d, mine, theirs in OSTRAVA_MERGES:
        after = out_of(merged, d, min(track_map.tracks[merged].length_m, 150.0))
        for kmh in (30, 40):
            out.append(Scenario(f'flank_ostrava_{merged.split("/")[1]}_{kmh}kmh', map_file, Conflict(
                'flank at an Ostrava merge', (into(mine, d, 200.0), after), kmh / 3.6,
                (into(theirs, d, 200.0), after), kmh / 3.6, duration_s=90.0, merge_at_m=(200.0, 200.0)),
                mine, d))
    return out


def main(args: list[str] | None = None) -> int:
    from rcas_braking.node import default_tram_type_file

    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--scenario', action='append', help='only these (default: all); --list names them')
    parser.add_argument('--list', action='store_true')
    parser.add_argument('--bags', type=Path, default=None, help='write each run as a bag into this directory')
    parser.add_argument('--seed', type=int, default=7)
    parser.add_argument('--suite', choices=('conflicts', 'daily'), default='conflicts',
                        help='conflicts: must warn in time; daily: daily operation, must stay quiet')
    ns = parser.parse_args(args)
    if ns.suite == 'daily':
        from rcas_bringup import daily
        return daily.main(ns.scenario, ns.list, ns.bags, ns.seed)
    every = scenarios()
    if ostrava_map_path().exists():
        every += ostrava_scenarios(load_map(ostrava_map_path()), str(ostrava_map_path()))
    chosen = [s for s in every if not ns.scenario or s.name in ns.scenario]
    if ns.list:
        print('\n'.join(s.name for s in chosen))
        return 0
    tram = TramType.from_yaml(default_tram_type_file())
    print('| scenario | graph warns [s] | lead [s] | least true gap [m] | outcome |')
    print('|---|---|---|---|---|')
    collisions = 0
    for s in chosen:
        track_map = load_map(s.map_file or default_map_path())
        r = run_in_the_loop(track_map, s.conflict, tram, overrides=s.overrides(DEPLOYED), seed=ns.seed,
                            bag=ns.bags / s.name if ns.bags else None, model=s.model)
        o = r.outcome
        lead = last_moment_s(track_map, s.conflict, tram) - o.first_warning_s if s.approach else math.nan
        verdict = ('collision' if o.min_gap_m < 0.0 else 'stopped short' if s.conflict.expect_conflict
                   else ('no warning' if o.warnings == 0 else 'FALSE WARNING'))
        if s.conflict.cams_stop_at_s < math.inf:
            verdict = 'degraded' if not o.last_judged else ('warning' if o.levels[-1] == LEVEL_WARNING else 'SILENT')
        collisions += o.min_gap_m < 0.0
        print(f'| {s.name} | {o.first_warning_s:.1f} | {"" if math.isnan(lead) else f"{lead:+.1f}"} | '
              f'{o.min_gap_m:.2f} | {verdict} |')
    print(f'{collisions} collisions in {len(chosen)} runs')
    return 1 if collisions else 0


if __name__ == '__main__':
    sys.exit(main())
