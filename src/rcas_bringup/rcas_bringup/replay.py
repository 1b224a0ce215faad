"""Bag replay: play a rosbag2 recording into the RCAS graph, record its outputs.

Deterministic mode (default): the tram's nodes run in this process on one
SingleThreadedExecutor with use_sim_time. For every message in log-time order
the replayer publishes /clock (when time advances), then the message's raw CDR,
then runs callbacks until the graph is idle -- in one process Fast DDS delivers
synchronously, so "idle" means every consequence of that message has been
computed. Between messages /clock also advances on a fixed grid (``--clock-hz``,
40 Hz as ``ros2 bag play --clock``), so the graph's timers run on a recording
whose sensors are sparse (1 Hz GNSS) just as they would live. As fast as the
CPU allows, or paced at the recorded speed (``--rate 1``). Output topics are
recorded into an output bag.

    rcas_replay BAG [--out OUT_BAG] [--namespace /tram_1] [--rate R] [--clock-hz HZ]
    rcas_replay BAG --external --rate 1   # play only, into nodes running elsewhere
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import rclpy
from rclpy.executors import SingleThreadedExecutor, TimeoutException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.subscription import Subscription
from rosgraph_msgs.msg import Clock

from rcas_common import ros
from rcas_bringup.bags import BagMessage, message_class, read_bag, write_bag
from rcas_bringup.tram import graph_in_process, merge_overrides, parse_overrides

# Outputs of one tram's graph, relative to its namespace (absolute names kept).
OUTPUT_TOPICS = (
    ('state', 'rcas_msgs/msg/TramState'),
    ('braking/prediction', 'rcas_msgs/msg/BrakingPrediction'),
    ('collision/warning', 'rcas_msgs/msg/CollisionWarning'),
    ('denm/request', 'rcas_msgs/msg/DenmRequest'),
    ('v2x/cam_received', 'rcas_msgs/msg/Cam'),
    ('v2x/denm_received', 'rcas_msgs/msg/Denm'),
    ('v2x/health', 'rcas_msgs/msg/BridgeHealth'),
    (ros.RADIO_FRAME_TOPIC, 'rcas_msgs/msg/RadioFrame'),
    ('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray'),
)

# In a replay the bridge's radio is the bag's /its_g5/frames (an override can still pick a live medium).
DDS_RADIO = {'v2x_bridge': ['radio:=dds']}

# Publishers offer reliable delivery so they match any subscriber's QoS.
PLAY_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                      reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
# /clock between messages, as ros2 bag play --clock: a grid of absolute sim time, so
# the nodes' timers (10 and 20 Hz, phased on multiples of their period) fire on time.
CLOCK_HZ = 40.0

# The recorder subscribes best effort, which matches every publisher (in one
# process delivery is synchronous, so nothing is lost).
RECORD_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                        reliability=ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.VOLATILE)


class ReplayError(RuntimeError):
    """A replay that could not be carried out."""


@dataclass
class ReplayStats:
    messages_in: int = 0
    messages_out: int = 0
    bag_duration_s: float = 0.0
    wall_s: float = 0.0
    callbacks: int = 0
    max_lag_s: float = 0.0      # paced replay: furthest behind its wall-clock schedule
    clock_ticks: int = 0        # /clock steps between messages (on the fixed-rate grid, where a timer is due)
    first_s: float = 0.0        # log time of the first message played
    undelivered: Counter[str] = field(default_factory=Counter)

    @property
    def speed_factor(self) -> float:
        """Recorded duration over replay wall time (10 = ten times faster than real time)."""
        return self.bag_duration_s / self.wall_s if self.wall_s > 0 else float('inf')


class Player(Node):
    """Publishes /clock and the bag's topics; optionally records output topics."""

    def __init__(self, context: Any, topics: dict[str, str], record: dict[str, str]) -> None:
        super().__init__('rcas_replay', context=context)
        self.clock_pub = self.create_publisher(Clock, '/clock', PLAY_QOS)
        self.pubs = {t: self.create_publisher(message_class(m), t, PLAY_QOS) for t, m in topics.items()}
        self.recorded: list[tuple[str, int, BagMessage]] = []
        self._now_ns = 0
        for topic, msgtype in record.items():
            self.create_subscription(message_class(msgtype), topic,
                                     self._recorder(topic, msgtype), RECORD_QOS, raw=True)

    def _recorder(self, topic: str, msgtype: str):
        def store(raw: bytes) -> None:
            self.recorded.append((topic, self._now_ns, BagMessage(topic, self._now_ns, msgtype, raw)))
        return store

    def publish_clock(self, t_ns: int) -> None:
        self._now_ns = t_ns
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = divmod(t_ns, 1_000_000_000)
        self.clock_pub.publish(msg)


def resolve(namespace: str, topic: str) -> str:
    return topic if topic.startswith('/') else f'{namespace.rstrip("/")}/{topic}'


class GraphReplay:
    """Replays bags into nodes that share this process's executor."""

    def __init__(self, context: Any, executor: SingleThreadedExecutor, nodes: list[Any],
                 delivery_timeout_s: float = 1.0) -> None:
        self.context = context
        self.executor = executor
        self.nodes = nodes
        self.delivery_timeout_s = delivery_timeout_s

    def _subscribers(self, topic: str) -> int:
        return sum(1 for n in self.executor.get_nodes() for s in n.subscriptions if s.topic_name == topic)

    def settle(self, expect: Counter[str], stats: ReplayStats) -> None:
        """Run callbacks until the expected deliveries happened and nothing is ready."""
        deadline = time.monotonic() + self.delivery_timeout_s
        ran_since_wait = True
        while True:
            try:
                # Always timeout 0: the executor then reuses one wait set for every
                # callback it found ready, instead of rebuilding it per callback.
                handler, entity, _node = self.executor.wait_for_ready_callbacks(timeout_sec=0.0)
            except TimeoutException:
                # With timeout 0 rclpy raises this at the end of every batch, even one
                # that did work: idle only when a fresh wait set finds nothing ready.
                if ran_since_wait:
                    ran_since_wait = False
                    continue
                waiting = +expect
                if not waiting:
                    return
                if time.monotonic() > deadline:
                    stats.undelivered.update(waiting)
                    return
                time.sleep(0.0005)
                continue
            ran_since_wait = True
            handler()
            if handler.exception() is not None:
                raise handler.exception()
            stats.callbacks += 1
            if isinstance(entity, Subscription) and expect[entity.topic_name] > 0:
                expect[entity.topic_name] -= 1

    def play(self, bag: str | Path, record: dict[str, str] | None = None, rate: float = 0.0,
             start_offset_s: float = 0.0, exclude: frozenset[str] = frozenset(),
             start_at_wall_s: float | None = None, clock_hz: float = CLOCK_HZ
             ) -> tuple[ReplayStats, list[tuple[str, int, BagMessage]]]:
        """Play a bag; return statistics and the recorded output messages.

        Args:
            bag: rosbag2 directory.
            record: Absolute output topic -> message type to record.
            rate: 0 = as fast as possible; 1 = recorded speed; 2 = twice as fast.
            start_offset_s: Skip this many seconds at the start of the bag.
            exclude: Topics of the bag not to play (e.g. the recorded radio, when a live
                medium brings the other trams' packets instead).
            start_at_wall_s: With rate > 0, start playing at this wall-clock (Unix) time,
                so that graphs in several processes replay in step.
            clock_hz: Between messages /clock advances at this rate, on multiples of
                its period (0: only at message times).
        """
        # A bag recorded on a tram (the incident recorder) holds the graph's outputs too:
        # they are what the replay is compared with, never fed back into the graph.
        outputs = set(record or {}) - {ros.RADIO_FRAME_TOPIC}      # the radio is an input too
        messages = [m for m in read_bag(bag) if m.topic not in exclude and m.topic not in outputs]
        if not messages:
            raise ReplayError(f'bag {bag} has no messages')
        topics = {m.topic: m.msgtype for m in messages}
        player = Player(self.context, topics, record or {})
        self.executor.add_node(player)
        try:
            return self._play(player, messages, rate, start_offset_s, start_at_wall_s, clock_hz)
        finally:
            self.executor.remove_node(player)
            player.destroy_node()

    def match(self, player: Player) -> None:
        """Let the graph match the player's publishers before the first message."""
        self._subscriber_counts = {t: self._subscribers(t) for t in [*player.pubs, '/clock']}
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline and not all(
                p.get_subscription_count() >= self._subscriber_counts[t] for t, p in player.pubs.items()):
            self.executor.spin_once(timeout_sec=0.01)

    def deliver(self, player: Player, t_ns: int, batch: list[tuple[str, Any]], stats: ReplayStats) -> None:
        """Advance /clock to t_ns, publish the batch (topic, raw CDR or message), and run the
        graph until every consequence has been computed."""
        player.publish_clock(t_ns)
        expect: Counter[str] = Counter({'/clock': self._subscriber_counts['/clock']})
        for topic, msg in batch:
            player.pubs[topic].publish(msg)
            expect[topic] += self._subscriber_counts[topic]
        stats.messages_in += len(batch)
        self.settle(expect, stats)

    def _spin_until(self, wall_deadline: float) -> None:
        """Paced replay: keep the graph running (live media, timers) until the deadline."""
        while (left := wall_deadline - time.monotonic()) > 0:
            self.executor.spin_once(timeout_sec=min(left, 0.005))

    def _next_tick(self, now_ns: int, before_ns: int, hz: float) -> int | None:
        """The next /clock step of the fixed-rate grid before the next message at which
        something happens: the first grid time at or after a timer's due time. In one
        process only timers see the clock move, so skipping the grid times at which no
        timer is due gives the graph exactly what the full grid gives, for less work."""
        grid = clock_grid(now_ns, before_ns, hz)
        if not grid:
            return None
        waits = [w for n in self.executor.get_nodes() for tm in n.timers
                 if not tm.is_canceled() and (w := tm.time_until_next_call()) is not None]
        if not waits:
            return None
        due = now_ns + max(min(waits), 0)
        if due <= grid.start:
            return grid.start
        tick = grid.start + -(-(due - grid.start) // grid.step) * grid.step
        return tick if tick < before_ns else None

    def _pace(self, rate: float, wall0: float, first_ns: int, t_ns: int, stats: ReplayStats) -> None:
        if rate > 0.0:
            due = due_wall(wall0, first_ns, t_ns, rate)
            self._spin_until(due)
            stats.max_lag_s = max(stats.max_lag_s, time.monotonic() - due)

    def _play(self, player: Player, messages: list[BagMessage], rate: float,
              start_offset_s: float, start_at_wall_s: float | None = None, clock_hz: float = CLOCK_HZ
              ) -> tuple[ReplayStats, list[tuple[str, int, BagMessage]]]:
        stats = ReplayStats()
        self.match(player)
        first_ns = messages[0].t_ns + int(start_offset_s * 1e9)
        stats.first_s = first_ns * 1e-9
        wall0 = time.monotonic()
        if rate > 0.0 and start_at_wall_s is not None:
            # Anchored to the agreed wall time even when this process got here late: the
            # backlog then goes out at once and the replay catches up, so graphs in several
            # processes stay in step (a second late at 4x is 4 s of bag time between them,
            # and the other tram's CAMs would look 4 s old).
            late_s = time.time() - start_at_wall_s
            wall0 -= late_s
            if late_s > 0.0:
                player.get_logger().warning(
                    f'replay started {late_s:.2f} s after --start-at; catching up '
                    f'{late_s * rate:.1f} s of the bag')
        batch: list[BagMessage] = []
        now_ns: int | None = None
        # Messages sharing a log time go out as one batch together with the clock
        # advancing to that time, then the graph settles once. The executor runs the
        # /clock and message callbacks of that first wait before any timer can see
        # the new time, so a timer firing at t has the messages stamped t: the
        # paper's step k with the measurements of step k.
        for i, m in enumerate(messages):
            if m.t_ns < first_ns:
                continue
            batch.append(m)
            if i + 1 < len(messages) and messages[i + 1].t_ns == m.t_ns:
                continue
            while now_ns is not None and (tick := self._next_tick(now_ns, m.t_ns, clock_hz)) is not None:
                self._pace(rate, wall0, first_ns, tick, stats)
                self.deliver(player, tick, [], stats)
                stats.clock_ticks += 1
                now_ns = tick
            self._pace(rate, wall0, first_ns, m.t_ns, stats)
            self.deliver(player, m.t_ns, [(b.topic, b.raw) for b in batch], stats)
            now_ns = m.t_ns
            batch = []
        stats.wall_s = time.monotonic() - wall0
        stats.bag_duration_s = (messages[-1].t_ns - first_ns) * 1e-9
        stats.messages_out = len(player.recorded)
        return stats, list(player.recorded)


def due_wall(wall0: float, first_ns: int, t_ns: int, rate: float) -> float:
    """Paced replay: the monotonic wall time at which log time t_ns is due."""
    return wall0 + (t_ns - first_ns) * 1e-9 / rate


def clock_grid(after_ns: int, before_ns: int, hz: float) -> range:
    """The /clock steps strictly between two message times: multiples of 1/hz."""
    if hz <= 0.0:
        return range(0)
    period = max(int(round(1e9 / hz)), 1)
    return range((after_ns // period + 1) * period, before_ns, period)


def output_topics(namespace: str) -> dict[str, str]:
    return {resolve(namespace, t): m for t, m in OUTPUT_TOPICS}


def replay_bag(bag: str | Path, out_bag: str | Path | None = None, namespace: str = '/tram_1',
               params_file: Path | None = None, overrides: dict[str, list[str]] | None = None,
               rate: float = 0.0, domain_id: int | None = None, exclude: frozenset[str] = frozenset(),
               start_at_wall_s: float | None = None, clock_hz: float = CLOCK_HZ
               ) -> tuple[ReplayStats, list[tuple[str, int, BagMessage]]]:
    """Run one tram's graph in-process on a bag; optionally write the outputs to a bag.

    The bridge's radio is the DDS medium (the bag's /its_g5/frames) unless an override
    sets ``v2x_bridge: radio:=udp|ethernet``. The graph runs in a DDS domain of this
    process (``domain_id``, default :func:`rcas_common.ros.private_domain_id`), so a
    replay on an OBU never reaches the live graph beside it.
    """
    with graph_in_process(namespace, params_file, True, merge_overrides(DDS_RADIO, overrides),
                          ros.private_domain_id() if domain_id is None else domain_id) as (context, executor, nodes):
        stats, recorded = GraphReplay(context, executor, nodes).play(
            bag, output_topics(namespace), rate=rate, exclude=exclude, start_at_wall_s=start_at_wall_s,
            clock_hz=clock_hz)
    if out_bag is not None:
        write_bag(out_bag, recorded)
    return stats, recorded


def play_external(bag: str | Path, rate: float, clock_hz: float = CLOCK_HZ) -> ReplayStats:
    """Publish a bag (and /clock) for nodes in other processes, at the given rate."""
    context = rclpy.Context()
    rclpy.init(args=[], context=context)
    try:
        messages = list(read_bag(bag))
        player = Player(context, {m.topic: m.msgtype for m in messages}, {})
        time.sleep(1.0)  # discovery of the subscribers in the other processes
        stats = ReplayStats()
        wall0, first = time.monotonic(), messages[0].t_ns
        now_ns = -1

        def wait(t_ns: int) -> None:
            delay = due_wall(wall0, first, t_ns, rate) - time.monotonic()
            if delay > 0:
                time.sleep(delay)

        for m in messages:
            if m.t_ns > now_ns:
                for tick in clock_grid(now_ns, m.t_ns, clock_hz) if now_ns >= 0 else ():
                    wait(tick)
                    player.publish_clock(tick)
                    stats.clock_ticks += 1
                wait(m.t_ns)
                now_ns = m.t_ns
                player.publish_clock(now_ns)
            player.pubs[m.topic].publish(m.raw)
            stats.messages_in += 1
        stats.wall_s = time.monotonic() - wall0
        stats.bag_duration_s = (messages[-1].t_ns - first) * 1e-9
        player.destroy_node()
        return stats
    finally:
        rclpy.try_shutdown(context=context)


def main(args: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description='Replay a rosbag2 recording into the RCAS graph.')
    parser.add_argument('bag', type=Path)
    parser.add_argument('--out', type=Path, default=None, help='output bag of the graph topics')
    parser.add_argument('--namespace', default='/tram_1')
    parser.add_argument('--params', type=Path, default=None, help='parameter YAML (default: bundled)')
    parser.add_argument('--rate', type=float, default=0.0,
                        help='0: as fast as possible (default); 1: recorded speed')
    parser.add_argument('--external', action='store_true',
                        help='only play (with /clock) into nodes running in other processes')
    parser.add_argument('-p', '--param', action='append', default=[], metavar='NODE.PARAM:=VALUE',
                        help='parameter override, e.g. v2x_bridge.radio:=udp')
    parser.add_argument('--exclude', action='append', default=[], metavar='TOPIC',
                        help='a bag topic not to play (e.g. /its_g5/frames with a live radio)')
    parser.add_argument('--start-at', type=float, default=None, metavar='UNIX_TIME',
                        help='with --rate: start playing at this wall-clock time (graphs in step)')
    parser.add_argument('--clock-hz', type=float, default=CLOCK_HZ, metavar='HZ',
                        help=f'/clock rate between messages (default {CLOCK_HZ:g}; 0: only at message times)')
    ns = parser.parse_args(args)
    if ns.external:
        stats = play_external(ns.bag, ns.rate or 1.0, ns.clock_hz)
    else:
        stats, _ = replay_bag(ns.bag, ns.out, ns.namespace, ns.params, parse_overrides(ns.param),
                              rate=ns.rate, exclude=frozenset(ns.exclude), start_at_wall_s=ns.start_at,
                              clock_hz=ns.clock_hz)
    print(f'{ns.bag}: {stats.messages_in} messages in, {stats.messages_out} out, '
          f'{stats.bag_duration_s:.1f} s recorded in {stats.wall_s:.2f} s '
          f'({stats.speed_factor:.1f}x real time, {stats.clock_ticks} clock steps between messages)'
          + (f'; at most {stats.max_lag_s:.2f} s behind the pace' if ns.rate > 0 else '')
          + (f'; undelivered: {dict(stats.undelivered)}' if stats.undelivered else ''))
    return 0


if __name__ == '__main__':
    sys.exit(main())
