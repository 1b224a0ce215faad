"""Does the incident recorder hold up the graph? A 10 ms timer's lateness on the graph's
executor, with the recorder off, with it on (writer process), and with the same writer
run as a thread of this process for comparison.

    . scripts/env.sh && python bench/recorder_blocking.py [--seconds 20] [--rate 300]

A probe publishes `rate` messages per second (GNSS fixes, CAMs, decisions) into the
topics the recorder takes, in the recorder's process and executor, as in the one-process
tram. Prints the timer's lateness p50/p99/max and the recorder's callback cost, all
measured in this one run.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import NavSatFix

from rcas_bringup import recorder as rec
from rcas_bringup.sensors import gnss_fix
from rcas_common import ros
from rcas_msgs.msg import Cam, CollisionWarning


def run(mode: str, seconds: float, rate: float) -> dict[str, float]:
    ctx = rclpy.Context()
    rclpy.init(args=[], context=ctx, domain_id=ros.private_domain_id())
    out = tempfile.mkdtemp(prefix='rcas_rec_bench_')
    ex = SingleThreadedExecutor(context=ctx)
    node = None
    if mode != 'off':
        node = rec.RecorderNode(context=ctx, namespace='/bench', parameter_overrides=[
            Parameter('output_dir', value=out), Parameter('segment_s', value=1.0),
            Parameter('writer_process', value=mode == 'process')])
        ex.add_node(node)
    probe = Node('probe', context=ctx, namespace='/bench')
    fixes = probe.create_publisher(NavSatFix, 'gnss/fix', ros.SENSOR_QOS)
    cams = probe.create_publisher(Cam, 'v2x/cam_received', ros.CAM_QOS)
    warnings = probe.create_publisher(CollisionWarning, 'collision/warning', ros.STATE_QOS)
    late: list[float] = []
    due = [time.monotonic() + 0.01]

    def tick() -> None:
        now = time.monotonic()
        late.append(now - due[0])
        due[0] = now + 0.01
        k = int(rate * 0.01)
        for i in range(k):
            if i % 3 == 0:
                fixes.publish(gnss_fix(time.time(), 49.82, 18.26, 1.0))
            elif i % 3 == 1:
                c = Cam()
                c.station_id = i
                cams.publish(c)
            else:
                warnings.publish(CollisionWarning(judged=True))
    probe.create_timer(0.01, tick)
    ex.add_node(probe)
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        ex.spin_once(timeout_sec=0.005)
    costs = sorted(node.costs_us) if node is not None else [0.0]
    if node is not None:
        node.destroy_node()
    probe.destroy_node()
    rclpy.try_shutdown(context=ctx)
    late.sort()
    pick = lambda v, q: v[min(int(q * len(v)), len(v) - 1)]  # noqa: E731
    return {'late p50 ms': pick(late, 0.5) * 1e3, 'late p99 ms': pick(late, 0.99) * 1e3,
            'late max ms': late[-1] * 1e3, 'callback p50 us': pick(costs, 0.5), 'callback p99 us': pick(costs, 0.99),
            'written MB': sum(f.stat().st_size for f in Path(out).rglob('*') if f.is_file()) / 1e6}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--seconds', type=float, default=20.0)
    parser.add_argument('--rate', type=float, default=300.0)
    ns = parser.parse_args()
    results = {mode: run(mode, ns.seconds, ns.rate) for mode in ('off', 'process', 'thread')}
    keys = list(results['off'])
    print(f'{ns.rate:.0f} messages/s for {ns.seconds:.0f} s into the recorder\'s executor')
    print('| recorder | ' + ' | '.join(keys) + ' |')
    print('|---|' + '---|' * len(keys))
    for mode, r in results.items():
        print(f'| {mode} | ' + ' | '.join(f'{r[k]:.2f}' for k in keys) + ' |')
    off, on = results['off']['late p99 ms'], results['process']['late p99 ms']
    print(f'timer lateness p99 with the recorder / without: {on / off:.2f}; '
          f'with a writer thread / without: {results["thread"]["late p99 ms"] / off:.2f}')


if __name__ == '__main__':
    main()
