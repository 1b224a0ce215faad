"""A supervised tram, live: every node is killed in turn (kill -9) while real-time sensor
input flows. The driver is told within 0.5 s (a "system fault" decision, or the driver
alert's or the supervisor's SYSTEM FAULT with its tone), the graph judges again within
5 s by itself, and the restart is counted on /diagnostics.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistStamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import Imu, NavSatFix

from rcas_bringup.sensors import gnss_fix, imu_accel, tacho_speed
from rcas_common import ros
from rcas_common.testing import domain_for_this_process, ros_context, spin_until
from rcas_common.track_map import default_map_path, load_map
from rcas_msgs.msg import CollisionWarning

NS = '/t_sup'
TOLERANCE_S = 0.05        # the probe's own delivery and polling


class Output:
    """The supervisor's merged stdout/stderr, each line with its arrival time."""

    def __init__(self, proc: subprocess.Popen) -> None:
        self.lines: list[tuple[float, str]] = []
        self.thread = threading.Thread(target=self._read, args=(proc,), daemon=True)
        self.thread.start()

    def _read(self, proc: subprocess.Popen) -> None:
        for line in proc.stdout:
            self.lines.append((time.monotonic(), line.rstrip()))

    def first(self, text: str, after: float) -> float | None:
        return next((t for t, line in list(self.lines) if t >= after and text in line), None)


def _pid(supervisor: int, exe: str) -> int:
    r = subprocess.run(['pgrep', '-P', str(supervisor), '-f', exe], capture_output=True, text=True)
    pids = [int(p) for p in r.stdout.split()]
    assert len(pids) == 1, f'{exe}: {pids}'
    return pids[0]


def test_every_node_killed_in_turn_is_told_restarted_and_counted(tmp_path):
    notify = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)   # as systemd's NOTIFY_SOCKET
    notify.bind(str(tmp_path / 'notify'))
    notify.setblocking(False)
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_for_this_process()), PYTHONUNBUFFERED='1',
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', NOTIFY_SOCKET=str(tmp_path / 'notify'))
    proc = subprocess.Popen([sys.executable, '-m', 'rcas_bringup.tram', '--processes', '--namespace', NS,
                             '-p', f'driver_alert.output_dir:={tmp_path}', '-p', f'recorder.output_dir:={tmp_path}/rec'],
                            env=env, start_new_session=True, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    out = Output(proc)
    track = load_map(default_map_path())
    here = track.point_at('depot_1', 60.0)
    results = {}
    try:
        with ros_context() as ctx:
            probe = Node('probe', context=ctx)
            fix_pub = probe.create_publisher(NavSatFix, f'{NS}/gnss/fix', ros.SENSOR_QOS)
            imu_pub = probe.create_publisher(Imu, f'{NS}/imu/data', ros.SENSOR_QOS)
            tacho_pub = probe.create_publisher(TwistStamped, f'{NS}/tacho/twist', ros.SENSOR_QOS)
            warnings: list[tuple[float, CollisionWarning]] = []
            restarts: dict[str, int] = {}
            probe.create_subscription(CollisionWarning, f'{NS}/collision/warning',
                                      lambda w: warnings.append((time.monotonic(), w)), ros.STATE_QOS)

            def on_diag(msg: DiagnosticArray) -> None:
                for st in msg.status:
                    if st.name.startswith(f'{NS}/supervisor: '):
                        restarts[st.name.split(': ')[1]] = int(
                            next(v.value for v in st.values if v.key == 'restarts'))
            probe.create_subscription(DiagnosticArray, '/diagnostics', on_diag, 10)
            k = [0]

            def sensors() -> None:       # a tram standing in the depot: 10 Hz GNSS and IMU, 2 Hz tacho
                t = time.time()
                fix_pub.publish(gnss_fix(t, here.latitude_deg, here.longitude_deg, 0.5))
                imu_pub.publish(imu_accel(t, 0.0, 0.05))
                if k[0] % 5 == 0:
                    tacho_pub.publish(tacho_speed(t, 0.0))
                k[0] += 1
            probe.create_timer(0.1, sensors)
            told_systemd: list[str] = []

            def read_notify() -> None:
                while True:
                    try:
                        told_systemd.append(notify.recv(4096).decode())
                    except BlockingIOError:
                        return
            probe.create_timer(0.1, read_notify)
            ex = SingleThreadedExecutor(context=ctx)
            ex.add_node(probe)

            def judging(after: float) -> bool:
                return any(t > after and w.judged for t, w in warnings[-5:])

            assert spin_until(ex, lambda: judging(0.0), timeout_s=40.0), out.lines[-30:]
            # The collision node judges from its start while its inputs' grace runs
            # (radio_timeout_s, 2.5 s); a V2X bridge slower to start than that (a loaded
            # machine: 1 run in 4 beside a city sweep) is missed only then. Steady means
            # judging after the grace.
            first = next(t for t, w in warnings if w.judged)
            assert spin_until(ex, lambda: judging(first + 5.0), timeout_s=40.0), out.lines[-30:]
            for exe, node in (('estimator_node', 'estimator'), ('braking_node', 'braking'),
                              ('v2x_bridge_node', 'v2x_bridge'), ('collision_node', 'collision'),
                              ('driver_alert_node', 'driver_alert')):
                spin_until(ex, lambda: False, timeout_s=3.0)         # steady for a while
                assert judging(time.monotonic() - 0.5), f'not judging before killing {node}'
                os.kill(_pid(proc.pid, exe), signal.SIGKILL)
                killed = time.monotonic()

                def told() -> float | None:
                    if node == 'collision':
                        return out.first('driver_alert]: SYSTEM FAULT: collision node down', killed)
                    if node == 'driver_alert':
                        return out.first('SYSTEM FAULT: driver_alert ended', killed)
                    return next((t for t, w in warnings if t > killed and not w.judged
                                 and w.status.startswith('system fault: ')), None)
                assert spin_until(ex, lambda: told() is not None, timeout_s=3.0), (node, out.lines[-20:])
                back_after = killed + 1.0 if node in ('collision', 'driver_alert') else told()
                assert spin_until(ex, lambda: judging(back_after) and restarts.get(node) == 1, timeout_s=8.0), \
                    (node, restarts, out.lines[-20:])
                back = next(t for t, w in warnings if t > back_after and w.judged)
                if node == 'driver_alert':       # back when its process logs its first line
                    back = out.first('alerts are written to', killed) or back
                results[node] = (told() - killed, back - killed)
            probe.destroy_node()
        os.killpg(proc.pid, signal.SIGINT)
        assert proc.wait(timeout=30) == 0
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    notify.close()
    assert told_systemd[0].startswith('READY=1')
    watchdog = [m for m in told_systemd if m.startswith('WATCHDOG=1')]
    assert len(watchdog) >= 20                              # once a second while it ran
    assert all(m.endswith(('STATUS=6 nodes running', 'STATUS=restarting ' + m.rsplit(' ', 1)[-1])) for m in watchdog)
    print('\n'.join(f'{n}: told after {a:.2f} s, judging again after {b:.2f} s' for n, (a, b) in results.items()))
    for node, (told_s, back_s) in results.items():
        assert told_s <= 0.5 + TOLERANCE_S, (node, told_s)
        assert back_s <= 5.0, (node, back_s)
    faults = sorted(p.name for p in Path(tmp_path).glob('fault*.wav'))
    assert len(faults) == 2, (faults, [line for _, line in out.lines if 'FAULT' in line])
