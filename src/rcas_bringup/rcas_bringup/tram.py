"""Entry script: start the RCAS nodes of one tram (four, the driver alert, the recorder).

    rcas_tram [--namespace /tram_1] [--params config/tram.yaml] [--processes]
              [--use-sim-time] [--no-recorder] [-p node.param:=value ...]

The incident recorder (rcas_bringup.recorder) writes to ``recordings/`` (its
``output_dir``) and keeps +-60 s around every WARNING and fall into degraded.

By default all nodes run in this process on one executor (rclpy's EventsExecutor;
the SingleThreadedExecutor with ``--use-sim-time`` or ``RCAS_EXECUTOR=single``).
With ``--processes`` each node runs in its own process, started from its
installed executable (``install/<pkg>/lib/<pkg>/<exe>``, the ``ros2 run``
layout) and supervised: a node that crashes is restarted (back-off from 0.2 s,
given up after 5 crashes in 60 s or a refused configuration), its restarts on
/diagnostics; meanwhile the collision node and the driver alert say "system
fault". Ctrl-C stops the children, escalating SIGINT -> SIGTERM -> SIGKILL.
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from rcas_bringup import systemd
from rcas_bringup.supervise import GiveUp, RestartPolicy, Supervision, describe_exit
from rcas_common.paths import share_file

# (package, executable, node name, node class import path)
NODES = (
    ('rcas_estimator', 'estimator_node', 'estimator', 'rcas_estimator.node:EstimatorNode'),
    ('rcas_braking', 'braking_node', 'braking', 'rcas_braking.node:BrakingNode'),
    ('rcas_v2x_bridge', 'v2x_bridge_node', 'v2x_bridge', 'rcas_v2x_bridge.node:V2xBridgeNode'),
    ('rcas_collision', 'collision_node', 'collision', 'rcas_collision.node:CollisionNode'),
    ('rcas_collision', 'driver_alert_node', 'driver_alert', 'rcas_collision.alert_node:DriverAlertNode'),
)


# Every tram on the line records (rcas_tram); replays and closed loops do not.
RECORDER = ('rcas_bringup', 'recorder_node', 'recorder', 'rcas_bringup.recorder:RecorderNode')


def default_params_file() -> Path:
    return share_file('rcas_bringup', 'config/tram.yaml')


def override_file(node_name: str, overrides: Sequence[str]) -> Path:
    """A parameter file of 'param:=value' overrides for one node.

    rcl lets a file's ``/**/<node>`` entry win over a ``-p`` given after it, so an
    override that must win is passed as a second ``--params-file`` (a later file does
    win). Values are YAML, as with ``-p``. The caller removes the file once the node has
    read it (rcl reads parameter files when the node is created).
    """
    lines = [f'/**/{node_name}:', '  ros__parameters:']
    for item in overrides:
        key, sep, value = item.partition(':=')
        if not sep or not key:
            raise ValueError(f'override {item!r} is not param:=value')
        value = value.strip() or "''"   # an empty value: the empty string
        lines.append(f'    {key.strip()}: {value}')
    fd, name = tempfile.mkstemp(prefix=f'rcas_{node_name}_', suffix='.yaml')
    with os.fdopen(fd, 'w') as f:
        f.write('\n'.join(lines) + '\n')
    return Path(name)


def merge_overrides(*overrides: Mapping[str, Sequence[str]] | None) -> dict[str, list[str]]:
    """Per-node overrides of several sources, in order (for one parameter the last wins)."""
    out: dict[str, list[str]] = {}
    for o in overrides:
        for node, items in (o or {}).items():
            out.setdefault(node, []).extend(items)
    return out


def ros_args(namespace: str, params_file: Path | None, use_sim_time: bool,
             overrides_file: Path | None = None) -> list[str]:
    """The --ros-args of one node: namespace, parameter file, use_sim_time, overrides."""
    args = ['--ros-args', '-r', f'__ns:={namespace}']
    if params_file is not None:
        args += ['--params-file', str(params_file)]
    if use_sim_time:
        args += ['-p', 'use_sim_time:=true']
    if overrides_file is not None:
        args += ['--params-file', str(overrides_file)]
    return args


def create_nodes(context: Any, namespace: str = '/tram_1', params_file: Path | None = None,
                 use_sim_time: bool = False, overrides: dict[str, Sequence[str]] | None = None,
                 recorder: bool = False) -> list[Any]:
    """Create the nodes of one tram in a context (for one executor).

    Args:
        context: The rclpy context the nodes belong to.
        namespace: The tram's namespace.
        params_file: Parameter YAML (default: the bundled config/tram.yaml).
        use_sim_time: Drive the nodes' clocks from /clock (bag replay).
        overrides: Per node name, 'param:=value' strings applied after the file.
        recorder: Also the incident recorder (a tram on the line; not replays).
    """
    import importlib

    params_file = params_file or default_params_file()
    nodes = []
    for _pkg, _exe, name, target in graph_nodes(recorder):
        module, cls = target.split(':')
        node_class = getattr(importlib.import_module(module), cls)
        items = (overrides or {}).get(name, ())
        extra = override_file(name, items) if items else None
        try:
            nodes.append(node_class(context=context, cli_args=ros_args(namespace, params_file, use_sim_time, extra)))
        finally:
            if extra is not None:
                extra.unlink(missing_ok=True)
    return nodes


def graph_nodes(recorder: bool) -> tuple[tuple[str, str, str, str], ...]:
    return NODES + ((RECORDER,) if recorder else ())


@contextmanager
def nodes_context(domain_id: int | None = None, use_sim_time: bool = False) -> Iterator[tuple[Any, Any, list[Any]]]:
    """A context of its own and its executor (the EventsExecutor on the wall clock, the
    SingleThreadedExecutor with sim time: ``ros.make_executor``) for the nodes the caller
    puts in the list: (context, executor, nodes); on leaving the executor is shut down,
    the nodes destroyed and the context shut down.

    Args:
        domain_id: DDS domain (None: ROS_DOMAIN_ID, the live graph's).
    """
    import rclpy

    from rcas_common import ros

    context = rclpy.Context()
    rclpy.init(args=[], context=context, domain_id=domain_id)
    nodes: list[Any] = []
    executor = None
    try:
        executor = ros.make_executor(context, use_sim_time)
        yield context, executor, nodes
    finally:
        if executor is not None:
            executor.shutdown()
        for n in nodes:
            n.destroy_node()
        rclpy.try_shutdown(context=context)


@contextmanager
def graph_in_process(namespace: str = '/tram_1', params_file: Path | None = None, use_sim_time: bool = False,
                     overrides: Mapping[str, Sequence[str]] | None = None,
                     domain_id: int | None = None, recorder: bool = False) -> Iterator[tuple[Any, Any, list[Any]]]:
    """One tram's nodes in a context of their own on one executor (:func:`nodes_context`):
    (context, executor, nodes); destroyed and shut down on leaving."""
    with nodes_context(domain_id, use_sim_time) as (context, executor, nodes):
        nodes += create_nodes(context, namespace, params_file, use_sim_time, dict(overrides or {}), recorder)
        for n in nodes:
            executor.add_node(n)
        yield context, executor, nodes


def executable(pkg: str, exe: str) -> list[str]:
    """Command of an installed node executable (install/<pkg>/lib/<pkg>/<exe>)."""
    prefix = os.environ.get('COLCON_PREFIX_PATH', '').split(os.pathsep)[0]
    candidates = [Path(prefix) / pkg / 'lib' / pkg / exe] if prefix else []
    for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        candidates.append(Path(p) / 'lib' / pkg / exe)
    for c in candidates:
        if c.exists():
            return [sys.executable, str(c)]
    found = shutil.which(exe)
    if found:
        return [found]
    raise FileNotFoundError(f'{pkg}/{exe} is not installed: run the setup (colcon build) first')


def stop_children(children: list[subprocess.Popen], grace_s: float = 3.0) -> None:
    """SIGINT, then SIGTERM, then SIGKILL for children still alive after each grace time."""
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
        alive = [c for c in children if c.poll() is None]
        if not alive:
            return
        for c in alive:
            c.send_signal(sig)
        deadline = time.monotonic() + grace_s
        while time.monotonic() < deadline and any(c.poll() is None for c in alive):
            time.sleep(0.05)


class SupervisorDiagnostics:
    """The supervisor's own ROS node: one /diagnostics status per node process, at 1 Hz."""

    def __init__(self, namespace: str) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.node import Node

        self.context = rclpy.Context()
        rclpy.init(args=[], context=self.context)
        self.node = Node('supervisor', namespace=namespace, context=self.context)
        self.pub = self.node.create_publisher(DiagnosticArray, '/diagnostics', 10)

    def publish(self, supervision: Any, children: Mapping[str, subprocess.Popen],
                pending: Mapping[str, float], now: float) -> None:
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

        from rcas_common import ros

        msg = DiagnosticArray()
        msg.header.stamp = self.node.get_clock().now().to_msg()
        for name, rec in supervision.nodes.items():
            child = children.get(name)
            running = child is not None and child.poll() is None and name not in pending
            if running:
                level, text = DiagnosticStatus.OK, f'running (pid {child.pid})'
            elif name in pending:
                level, text = DiagnosticStatus.ERROR, f'down: restart in {max(pending[name] - now, 0.0):.1f} s'
            else:
                level, text = DiagnosticStatus.ERROR, 'down'
            values = {'restarts': rec.restarts, 'crashes in window': len(rec.crashes),
                      'last exit': '' if rec.last_exit is None else describe_exit(rec.last_exit),
                      'up for s': f'{now - rec.started_s:.1f}' if running else '0'}
            msg.status.append(ros.status(f'{self.node.get_namespace().rstrip("/")}/supervisor: {name}',
                                         self.node.get_namespace(), level, text, values))
        self.pub.publish(msg)

    def close(self) -> None:
        import rclpy

        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def file_parameter(params_file: Path, overrides: Mapping[str, Sequence[str]], node: str, name: str,
                   default: Any) -> Any:
    """A node's parameter as its process will read it: the last override, else the file's
    ``/**/<node>`` or ``/**`` entry, else the default."""
    import yaml

    for item in reversed(list(overrides.get(node, ()))):
        key, _, value = item.partition(':=')
        if key.strip() == name:
            return yaml.safe_load(value) if value.strip() else ''
    try:
        data = yaml.safe_load(params_file.read_text()) or {}
    except (OSError, yaml.YAMLError):
        return default
    for section in (f'/**/{node}', node, '/**'):
        values = (data.get(section) or {}).get('ros__parameters') or {}
        if name in values:
            return values[name]
    return default


def driver_alert_down(alerts_dir: Path, reason: str) -> None:
    """The driver alert itself is down: the supervisor tells the driver in its place."""
    from rcas_collision.alert import DEGRADED_TONE, has_audio_output, sound

    print(f'rcas_tram: SYSTEM FAULT: {reason}: no collision warnings can be given until it is back',
          file=sys.stderr, flush=True)
    sound(DEGRADED_TONE, alerts_dir / f'fault_driver_alert_{time.time():.3f}.wav', has_audio_output())


def run_processes(namespace: str, params_file: Path, use_sim_time: bool,
                  overrides: dict[str, list[str]], recorder: bool = True, policy: RestartPolicy | None = None) -> int:
    """Supervise one process per node: restart a node that ends, with back-off; give up
    on a crash loop or a refused configuration (then stop every node and return its code).

    Restarts are counted on /diagnostics (the supervisor's node) and told to systemd's
    watchdog when it runs under a ``Type=notify`` unit (:mod:`rcas_bringup.systemd`).
    """
    stop = []

    def request_stop(signum: int, _frame: Any) -> None:
        stop.append(signum)

    # Explicit handlers: a shell starts background jobs with SIGINT ignored, and a
    # service manager stops with SIGTERM; both must still bring the children down.
    previous = {s: signal.signal(s, request_stop) for s in (signal.SIGINT, signal.SIGTERM)}
    nodes = graph_nodes(recorder)
    supervision = Supervision([n[2] for n in nodes], policy)
    children: dict[str, subprocess.Popen] = {}
    pending: dict[str, float] = {}           # node -> restart time (monotonic)
    # Override files live as long as the supervisor: a restarted node reads them again.
    files = {name: override_file(name, overrides[name]) for *_, name, _ in nodes if overrides.get(name)}
    commands = {name: executable(pkg, exe) + ros_args(namespace, params_file, use_sim_time, files.get(name))
                for pkg, exe, name, _ in nodes}
    diagnostics = None
    alerts_dir = Path(file_parameter(params_file, overrides, 'driver_alert', 'output_dir', 'out/alerts'))

    def start(name: str) -> None:
        children[name] = subprocess.Popen(commands[name])
        supervision.started(name, time.monotonic())

    try:
        for name in commands:
            start(name)
        diagnostics = SupervisorDiagnostics(namespace)
        systemd.notify(f'READY=1\nSTATUS=tram {namespace}: {len(children)} nodes started')
        next_report = 0.0
        while not stop:
            now = time.monotonic()
            for name, child in children.items():
                code = child.poll()
                if code is None or name in pending:
                    continue
                action = supervision.ended(name, now, code)
                if isinstance(action, GiveUp):
                    print(f'rcas_tram: {action.reason}; stopping every node', file=sys.stderr, flush=True)
                    systemd.notify(f'STATUS={action.reason}')
                    return action.exit_code
                print(f'rcas_tram: {action.reason}', file=sys.stderr, flush=True)
                pending[name] = action.at_s
                if name == 'driver_alert':
                    driver_alert_down(alerts_dir, action.reason)
            for name, at in list(pending.items()):
                if now >= at:
                    del pending[name]
                    start(name)
            if now >= next_report:
                next_report = now + 1.0
                diagnostics.publish(supervision, children, pending, now)
                down = sorted(pending)
                systemd.notify('WATCHDOG=1\nSTATUS=' + (f'restarting {", ".join(down)}' if down
                                                         else f'{len(children)} nodes running'))
            time.sleep(0.02)
        return 0
    finally:
        stop_children(list(children.values()))
        if diagnostics is not None:
            diagnostics.close()
        for f in files.values():
            f.unlink(missing_ok=True)
        for s, handler in previous.items():
            signal.signal(s, handler)


def run_in_process(namespace: str, params_file: Path, use_sim_time: bool,
                   overrides: dict[str, list[str]], recorder: bool = True) -> int:
    from rclpy.exceptions import InvalidParameterValueException
    from rclpy.executors import ExternalShutdownException

    from rcas_common import ros
    from rcas_common.track_map import TrackMapError

    try:
        with graph_in_process(namespace, params_file, use_sim_time, overrides,
                              recorder=recorder) as (context, executor, _nodes):
            ros.spin(executor, context)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ros.ConfigError, InvalidParameterValueException, TrackMapError) as exc:
        print(f'rcas_tram: configuration refused: {exc}', file=sys.stderr)
        return ros.CONFIG_EXIT
    return 0


# Nodes that read the track map: one map_file for all of them, never one per node.
MAP_NODES = ('estimator', 'braking', 'collision', 'v2x_bridge')


def parse_overrides(items: Sequence[str]) -> dict[str, list[str]]:
    """'node.param:=value' -> {'node': ['param:=value']}; 'map_file:=FILE' -> every map node."""
    out: dict[str, list[str]] = {}
    names = {n[2] for n in graph_nodes(True)}
    for item in items:
        if item.startswith('map_file:='):
            for node in MAP_NODES:
                out.setdefault(node, []).append(item)
            continue
        node, _, rest = item.partition('.')
        if rest.startswith('map_file:='):
            raise SystemExit(f'bad override {item!r}: the track map is one parameter of the whole tram '
                             f'(estimator, braking, collision and the bridge share it): give -p map_file:=FILE')
        if node not in names or ':=' not in rest:
            raise SystemExit(f'bad override {item!r}: expected node.param:=value with node in {sorted(names)}')
        out.setdefault(node, []).append(rest)
    return out


def main(args: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description='Start the RCAS nodes of one tram.')
    parser.add_argument('--namespace', default='/tram_1', help='tram namespace (default /tram_1)')
    parser.add_argument('--params', type=Path, default=None, help='parameter YAML (default: bundled)')
    parser.add_argument('--processes', action='store_true', help='one process per node')
    parser.add_argument('--use-sim-time', action='store_true', help='clock from /clock (bag replay)')
    parser.add_argument('--no-recorder', action='store_true', help='without the incident recorder')
    parser.add_argument('-p', '--param', action='append', default=[], metavar='NODE.PARAM:=VALUE',
                        help='a node parameter; map_file:=FILE (no node) sets the map of every node')
    ns = parser.parse_args(args)
    params = ns.params or default_params_file()
    overrides = parse_overrides(ns.param)
    run = run_processes if ns.processes else run_in_process
    return run(ns.namespace, params, ns.use_sim_time, overrides, not ns.no_recorder)


if __name__ == '__main__':
    sys.exit(main())
