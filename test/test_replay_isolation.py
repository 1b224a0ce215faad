"""A replay on an OBU must not feed its recorded sensors into the live graph beside it: the
in-process graph runs in a DDS domain of its own."""

from __future__ import annotations

import threading
from pathlib import Path

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data

from rcas_bringup.replay import replay_bag
from rcas_bringup.scenario import FIELD_RUNS
from rcas_common.ros import private_domain_id
from rcas_msgs.msg import TramState
from sensor_msgs.msg import NavSatFix

BAGS = Path(__file__).resolve().parent.parent / 'bags'
LIVE_DOMAIN = 7   # stands for the live tram's ROS_DOMAIN_ID


def _listen_while(replay_domain: int | None) -> tuple[int, int]:
    """(fixes, states) a listener in the live domain heard during a replay (None: the
    replay's default domain)."""
    ctx = rclpy.Context()
    rclpy.init(args=[], context=ctx, domain_id=LIVE_DOMAIN)
    heard = {'fix': 0, 'state': 0}
    node = Node('live_graph', context=ctx)
    node.create_subscription(NavSatFix, '/tram_1/gnss/fix', lambda _: heard.__setitem__('fix', heard['fix'] + 1),
                             qos_profile_sensor_data)
    node.create_subscription(TramState, '/tram_1/state', lambda _: heard.__setitem__('state', heard['state'] + 1),
                             10)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    stop = threading.Event()

    def spin() -> None:
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.05)

    spinner = threading.Thread(target=spin)
    spinner.start()
    try:
        replay_bag(BAGS / FIELD_RUNS[0].bag_name, None, '/tram_1', domain_id=replay_domain)
    finally:
        stop.set()
        spinner.join()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    return heard['fix'], heard['state']


def test_replay_stays_in_its_own_domain():
    assert private_domain_id() != LIVE_DOMAIN
    assert _listen_while(None) == (0, 0)
    # the control: replayed into the live domain, the same listener hears it
    fixes, states = _listen_while(LIVE_DOMAIN)
    assert fixes > 100 and states > 100
