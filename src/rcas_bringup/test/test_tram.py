"""The entry script: four nodes, each in its own process, stopped cleanly by Ctrl-C."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from rcas_bringup.tram import NODES, create_nodes, parse_overrides
from rcas_common import ros
from rcas_common.testing import domain_for_this_process, ros_context, spin_until
from rcas_msgs.msg import TramState


def test_overrides_parse():
    assert parse_overrides(['collision.safety_margin_m:=5.0']) == {'collision': ['safety_margin_m:=5.0']}


def test_overrides_win_over_the_parameter_file():
    # tram.yaml sets /**/collision safety_margin_m and /**/estimator track_id; an override
    # must win (rcl lets the file's node entry beat a plain -p, hence an override file)
    with ros_context() as ctx:
        nodes = create_nodes(ctx, '/t_ov', None, False, {
            'collision': ['safety_margin_m:=1.5'], 'estimator': ['track_id:=', 'antenna_offset_m:=3.0'],
            'v2x_bridge': ['radio:=udp', 'radio:=dds']})
        got = {(n.get_name(), p): n.get_parameter(p).value for n in nodes
               for p in ('safety_margin_m', 'track_id', 'antenna_offset_m', 'radio', 'station_id')
               if n.has_parameter(p)}
        for n in nodes:
            n.destroy_node()
    assert got[('collision', 'safety_margin_m')] == 1.5
    assert got[('estimator', 'track_id')] == '' and got[('estimator', 'antenna_offset_m')] == 3.0
    assert got[('v2x_bridge', 'radio')] == 'dds'           # the last one given
    assert got[('estimator', 'station_id')] == 1001         # the file where nothing overrides


def test_processes_mode_runs_four_nodes_and_stops_on_sigint(tmp_path):
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_for_this_process()),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    proc = subprocess.Popen([sys.executable, '-m', 'rcas_bringup.tram', '--processes',
                             '--namespace', '/t_proc', '-p', 'estimator.station_id:=42',
                             '-p', f'driver_alert.output_dir:={tmp_path}',    # its degraded tone
                             '-p', f'recorder.output_dir:={tmp_path}/rec'],
                            env=env, start_new_session=True)
    try:
        with ros_context() as ctx:
            probe = Node('probe', context=ctx)
            states = []
            probe.create_subscription(TramState, '/t_proc/state', states.append, ros.STATE_QOS)
            ex = SingleThreadedExecutor(context=ctx)
            ex.add_node(probe)

            def all_up():
                names = {(n, ns) for n, ns in probe.get_node_names_and_namespaces()}
                return all((name, '/t_proc') in names for _, _, name, _ in NODES)

            assert spin_until(ex, all_up, timeout_s=30.0)
            # No sensors: the estimator says so at 10 Hz instead of going quiet.
            assert spin_until(ex, lambda: len(states) >= 5, timeout_s=10.0)
            assert not states[-1].valid and states[-1].status == 'no GNSS fix yet'
            assert states[-1].station_id == 42
            probe.destroy_node()
        os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C reaches the whole process group
        assert proc.wait(timeout=20) == 0
        deadline = time.monotonic() + 2.0                 # the recorder's writer is a grandchild
        while (ps := subprocess.run(['pgrep', '-g', str(proc.pid)], capture_output=True, text=True)).stdout.strip() \
                and time.monotonic() < deadline:
            time.sleep(0.1)
        assert ps.stdout.strip() == '', f'children left: {ps.stdout}'
        assert list((tmp_path / 'rec' / 'segments').iterdir())    # the recorder wrote its last segment
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)


def test_a_misspelt_parameter_is_refused_naming_it_and_the_known_ones(tmp_path):
    with ros_context() as ctx:
        try:
            create_nodes(ctx, '/t_typo', None, False, {'collision': ['reaction_tim_s:=2.0']})
        except ros.ConfigError as exc:
            text = str(exc)
        else:
            raise AssertionError('a misspelt override was accepted')
    assert 'node /t_typo/collision: unknown parameter(s) reaction_tim_s' in text
    assert 'reaction_time_s' in text.split('it knows:')[1]        # what the user meant is listed
    # a typo in the file's tram-wide section, through the entry script as a user runs it
    bad = tmp_path / 'typo.yaml'
    bad.write_text('/**:\n  ros__parameters:\n    station_id: 7\n    map_fle: ""\n')
    r = subprocess.run([sys.executable, '-m', 'rcas_bringup.tram', '--namespace', '/t_typo', '--params', str(bad)],
                       capture_output=True, text=True, timeout=60,
                       env=dict(os.environ, ROS_DOMAIN_ID=str(domain_for_this_process())))
    assert r.returncode == ros.CONFIG_EXIT, r.stderr[-2000:]
    assert 'configuration refused: node /t_typo/estimator: unknown parameter(s) map_fle' in r.stderr
