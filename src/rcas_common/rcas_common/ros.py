"""Small ROS helpers shared by the RCAS nodes: QoS per topic kind, stamps, diagnostics.

Imports message and QoS types only; node logic stays in each package.
"""

from __future__ import annotations

import functools
import math
import os
import signal
import sys
import threading
import time
import traceback
from collections import Counter
from collections.abc import Callable, Mapping
from typing import Any

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.impl import rcutils_logger
from rclpy.logging import LoggingSeverity
from rclpy.node import Node
from rclpy.duration import Duration
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)
from std_msgs.msg import Header

# Sensors: best effort, a short queue. A best-effort subscriber matches both
# best-effort and reliable drivers, and a late fix is worth less than a new one.
SENSOR_QOS = qos_profile_sensor_data
# Node-to-node outputs: reliable, so no estimate or warning is lost on the way.
STATE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)
# Other stations' CAMs from the bridge: reliable, and deep enough for a burst of a few
# hundred; under a full channel (3 000/s) the oldest go first, so a subscriber that falls
# behind reads fresh CAMs (every tram's latest counts), not a second-old backlog.
CAM_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=200,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)
# The simulated radio: lossy like the air; a deeper queue for bursts of CAMs.
RADIO_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                       reliability=ReliabilityPolicy.BEST_EFFORT,
                       durability=DurabilityPolicy.VOLATILE)

# Liveliness of a node that others must not lose silently (the V2X bridge's 1 Hz health,
# the collision node's warnings): every message asserts it (MANUAL_BY_TOPIC), and a 0.1 s
# timer of the node's executor too, and DDS tells the subscribers when it lapses: the node
# died or hung (0.3-0.45 s after a kill -9 or SIGSTOP), without waiting for a late message.
LIVELINESS_LEASE_S = 0.4


def with_liveliness(qos: QoSProfile) -> QoSProfile:
    """The same profile with the manual liveliness lease of LIVELINESS_LEASE_S."""
    return QoSProfile(history=qos.history, depth=qos.depth, reliability=qos.reliability,
                      durability=qos.durability, liveliness=LivelinessPolicy.MANUAL_BY_TOPIC,
                      liveliness_lease_duration=Duration(nanoseconds=int(LIVELINESS_LEASE_S * 1e9)))


# The topics whose publishers carry that liveliness: the bridge's health and the warnings.
HEALTH_QOS = with_liveliness(QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                                        reliability=ReliabilityPolicy.RELIABLE,
                                        durability=DurabilityPolicy.VOLATILE))
WARNING_QOS = with_liveliness(STATE_QOS)


# The shared (absolute) topic of the DDS radio medium (replays, several trams in
# one process): GN packets as rcas_msgs/RadioFrame, the same bytes the UDP and
# Ethernet media carry. Every tram's bridge sends and listens there.
RADIO_FRAME_TOPIC = '/its_g5/frames'


def private_domain_id() -> int:
    """A DDS domain of this process alone (100..199), for graphs that run in one process
    (replays, closed loops, tests): a replay must never feed its recorded sensors into a
    live tram graph on the same machine, which runs in ROS_DOMAIN_ID (default 0)."""
    return 100 + os.getpid() % 100


def to_sec(stamp: Time) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def to_stamp(t: float) -> Time:
    sec = math.floor(t)
    nanosec = int(round((t - sec) * 1e9))
    if nanosec >= 1_000_000_000:
        sec, nanosec = sec + 1, nanosec - 1_000_000_000
    return Time(sec=int(sec), nanosec=nanosec)


def float_param(description: str, low: float, high: float) -> ParameterDescriptor:
    return ParameterDescriptor(description=description, floating_point_range=[
        FloatingPointRange(from_value=float(low), to_value=float(high), step=0.0)])


def int_param(description: str, low: int, high: int) -> ParameterDescriptor:
    return ParameterDescriptor(description=description, integer_range=[
        IntegerRange(from_value=int(low), to_value=int(high), step=1)])


def plain_param(description: str) -> ParameterDescriptor:
    """A described parameter without a numeric range (text, bool)."""
    return ParameterDescriptor(description=description)


def status(name: str, hardware_id: str, level: bytes | int, message: str,
           values: Mapping[str, Any]) -> DiagnosticStatus:
    """One DiagnosticStatus; level is DiagnosticStatus.OK/WARN/ERROR, values become strings."""
    return DiagnosticStatus(
        level=level if isinstance(level, bytes) else bytes([level]), name=name, message=message, hardware_id=hardware_id,
        values=[KeyValue(key=str(k), value=str(v)) for k, v in values.items()])


def diagnostics(stamp: Time, name: str, hardware_id: str, level: bytes | int, message: str,
                values: Mapping[str, Any]) -> DiagnosticArray:
    """A DiagnosticArray with one status."""
    return DiagnosticArray(header=Header(stamp=stamp), status=[status(name, hardware_id, level, message, values)])


# The tram-wide ``/**`` section of a parameter file reaches every node; these keys are
# read by some nodes only, and the others take them without complaint.
TRAM_WIDE_PARAMETERS = frozenset({'station_id', 'map_file'})


class ConfigError(ValueError):
    """A node's configuration is wrong (unknown parameter, bad value): it does not start.

    Node executables exit with :data:`CONFIG_EXIT` on it, and a supervisor does not
    restart a node that would only fail the same way again.
    """


CONFIG_EXIT = 2


def declare_parameters(node: Any, table: Mapping[str, tuple[Any, ParameterDescriptor]]) -> dict[str, Any]:
    """Declare every (default, descriptor) of the table on the node; return the values.

    Out-of-range values (from YAML or overrides) are refused by rclpy at
    declare time with a message naming the parameter and its range. A parameter
    given to the node (file or override) that it does not declare is refused too
    (:class:`ConfigError`): a misspelt name would otherwise leave the default running.
    """
    values = {name: node.declare_parameter(name, default, descriptor).value
              for name, (default, descriptor) in table.items()}
    refuse_unknown(node)
    return values


def refuse_unknown(node: Any) -> None:
    """Raise ConfigError naming every parameter given to the node that it does not know."""
    known = set(node._parameters)                        # declared, with use_sim_time & co.
    given = set(node._parameter_overrides)               # this node's share of files and -p
    unknown = sorted(given - known - TRAM_WIDE_PARAMETERS)
    if unknown:
        raise ConfigError(
            f'node {node.get_fully_qualified_name()}: unknown parameter(s) {", ".join(unknown)}; '
            f'it knows: {", ".join(sorted(known))}')


EXECUTORS = ('events', 'single')


def make_executor(context: Any = None, use_sim_time: bool = False) -> Any:
    """The executor of a graph on the wall clock: rclpy's EventsExecutor, else the
    SingleThreadedExecutor.

    The EventsExecutor (rclpy >= 7.1, ``rclpy.experimental``) keeps its ready queue and
    timers in C++ and wakes once per event. The SingleThreadedExecutor rebuilds a wait set
    of every entity at each wake-up: with one tram's 35 parameter services and its timers
    that cost 41 % of a core for an idle graph (12 % with the EventsExecutor, measured by
    ``bench/latency.py``). Its timers do not follow a simulated clock (a 10 Hz timer fired
    irregularly, 1.7 times per simulated second, under a 20 Hz /clock), so sim-time graphs
    (replays) keep the SingleThreadedExecutor. ``RCAS_EXECUTOR=single`` chooses it for
    wall-clock graphs too (for comparison).
    """
    from rclpy.executors import SingleThreadedExecutor

    kind = os.environ.get('RCAS_EXECUTOR', 'events')
    if kind not in EXECUTORS:
        raise ConfigError(f'RCAS_EXECUTOR={kind!r}: expected one of {", ".join(EXECUTORS)}')
    if use_sim_time or kind == 'single':
        return SingleThreadedExecutor(context=context)
    from rclpy.experimental import EventsExecutor
    return EventsExecutor(context=context)


def spin(executor: Any, context: Any = None) -> None:
    """``executor.spin()`` until the context shuts down, for both kinds of executor.

    The EventsExecutor's own ``spin()`` (and ``spin_once()`` without a timeout) never
    wakes in rclpy 7.1.5: no timer fired in 6 s, at 100 % CPU. Waits with a finite
    timeout work, so this loops over them. Raises ExternalShutdownException (or returns)
    when the context is shut down, as ``spin()`` does.
    """
    import rclpy

    ctx = context if context is not None else rclpy.get_default_context()
    while ctx.ok():
        executor.spin_once(timeout_sec=1.0)


def run_node(factory: Callable[[], Any], args: list[str] | None = None) -> None:
    """The `main()` of a node executable: init, spin, clean shutdown on Ctrl-C."""
    import sys

    import rclpy
    from rclpy.exceptions import InvalidParameterValueException
    from rclpy.executors import ExternalShutdownException

    from rcas_common.track_map import TrackMapError

    rclpy.init(args=args)
    node = executor = None
    try:
        try:
            node = factory()
        except (ConfigError, InvalidParameterValueException, TrackMapError) as exc:
            print(f'configuration refused: {exc}', file=sys.stderr)
            raise SystemExit(CONFIG_EXIT) from None
        executor = make_executor(None, bool(node.get_parameter('use_sim_time').value))
        executor.add_node(node)
        spin(executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        # Ctrl-C reaches a node twice under ./rcas tram (the terminal's process group, then
        # the supervisor passing it on): the second must not cut short the clean-up (the
        # recorder writes its last segment in destroy_node). SIGTERM and SIGKILL still stop
        # a clean-up that hangs.
        if threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGINT, signal.SIG_IGN)
        if executor is not None:
            executor.shutdown()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


class QuickLogger:
    """A node's logger whose throttle, once and skip_first filters cost a dictionary look-up.

    rclpy's logger finds its caller with ``inspect.getframeinfo``, which reads the source
    file: about 1.2 ms a call, paid before its own throttle drops the message (in a radio
    flood 1 090 throttled calls took 1.3 s of 8). Here the filters run first, keyed by the
    calling instruction as rclpy keys them, on the steady clock as rclpy's default; what
    passes goes to the rclpy logger without them (so the log line is the same, and its
    caller is the caller of this class: this file is one of rclpy's internal callers).
    Anything else is the rclpy logger's.
    """

    def __init__(self, logger: Any) -> None:
        self._logger = logger
        self._last: dict[tuple[Any, int], float] = {}
        self._calls: Counter[tuple[Any, int]] = Counter()

    def __getattr__(self, name: str) -> Any:
        return getattr(self._logger, name)

    def _log(self, severity: LoggingSeverity, message: str, throttle_duration_sec: float | None = None,
             once: bool = False, skip_first: bool = False) -> bool:
        if not self._logger.is_enabled_for(severity):
            return False
        if throttle_duration_sec is not None or once or skip_first:
            caller = sys._getframe(2)
            key = (caller.f_code, caller.f_lasti)
            self._calls[key] += 1
            if once and self._calls[key] > 1 or skip_first and self._calls[key] == 1:
                return False
            if throttle_duration_sec is not None:
                now = time.monotonic()
                last = self._last.get(key)
                if last is not None and now - last < throttle_duration_sec:
                    return False
                self._last[key] = now
        return self._logger.log(message, severity)

    def debug(self, message: str, **kwargs: Any) -> bool:
        return self._log(LoggingSeverity.DEBUG, message, **kwargs)

    def info(self, message: str, **kwargs: Any) -> bool:
        return self._log(LoggingSeverity.INFO, message, **kwargs)

    def warning(self, message: str, **kwargs: Any) -> bool:
        return self._log(LoggingSeverity.WARN, message, **kwargs)

    warn = warning

    def error(self, message: str, **kwargs: Any) -> bool:
        return self._log(LoggingSeverity.ERROR, message, **kwargs)

    def fatal(self, message: str, **kwargs: Any) -> bool:
        return self._log(LoggingSeverity.FATAL, message, **kwargs)


# rclpy attributes a log line to the first frame outside its internal callers (it extends
# this list, keeping what others put there): the QuickLogger's callers, not QuickLogger.
rcutils_logger._internal_callers.append(os.path.realpath(__file__))


class GuardedNode(Node):
    """A Node whose subscription and timer callbacks never stop the executor.

    An exception raised in a callback is logged with its traceback (throttled),
    counted per callback (``callback_errors``, for the node's diagnostics) and
    handed to :meth:`on_fault`, where a node puts its outputs in a degraded
    state; :meth:`fault` says whether one happened within ``fault_hold_s``.
    Without this, one bad message or one bug ends ``spin`` for every node of the
    one-process graph.
    """

    fault_hold_s = 2.0

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.callback_errors: Counter[str] = Counter()
        self._last_fault: tuple[float, str] | None = None
        super().__init__(*args, **kwargs)

    # rclpy gives every publisher and subscription two event handlers that only log an
    # incompatible QoS or type. Each is a waitable that every executor wait walks: 74 in
    # one tram's graph, a third of a replay's time (10.4 -> 6.7 s for the 60 s field run).
    # Our topics' QoS come from this module on both ends, and a foreign peer (a driver, a
    # tool) logs the mismatch with its own default handler, so ours are left out; a
    # caller that asks for events (liveliness) still gets the defaults beside them.
    def create_publisher(self, *args: Any, **kwargs: Any) -> Any:
        kwargs.setdefault('event_callbacks', PublisherEventCallbacks(use_default_callbacks=False))
        return super().create_publisher(*args, **kwargs)

    def create_subscription(self, msg_type: Any, topic: str, callback: Callable[..., Any], *args: Any,
                            **kwargs: Any) -> Any:
        kwargs.setdefault('event_callbacks', SubscriptionEventCallbacks(use_default_callbacks=False))
        return super().create_subscription(msg_type, topic, self._guarded(callback, f'{topic} callback'),
                                           *args, **kwargs)

    def create_timer(self, timer_period_sec: float, callback: Callable[..., Any], *args: Any,
                     **kwargs: Any) -> Any:
        name = f'timer {getattr(callback, "__name__", "callback")}'
        return super().create_timer(timer_period_sec, self._guarded(callback, name), *args, **kwargs)

    def _guarded(self, callback: Callable[..., Any], name: str) -> Callable[..., Any]:
        @functools.wraps(callback)   # rclpy inspects the signature (message, message info)
        def guarded(*args: Any) -> Any:
            try:
                return callback(*args)
            except Exception as exc:  # noqa: BLE001 -- the point: nothing stops the executor
                self.callback_errors[name] += 1
                text = f'{name} raised {type(exc).__name__}: {exc}'
                self._last_fault = (self.get_clock().now().nanoseconds * 1e-9, text)
                self.get_logger().error(f'{text} (counted; the node keeps running, its outputs degraded)\n'
                                        f'{traceback.format_exc()}', throttle_duration_sec=1.0)
                try:
                    self.on_fault(text)
                except Exception as again:  # noqa: BLE001
                    self.callback_errors['on_fault'] += 1
                    self.get_logger().error(f'on_fault raised {type(again).__name__}: {again}',
                                            throttle_duration_sec=1.0)
                return None
        return guarded

    def get_logger(self) -> Any:
        """The node's logger, with cheap throttles (:class:`QuickLogger`)."""
        quick = self.__dict__.get('_quick_logger')
        if quick is None:
            quick = self.__dict__['_quick_logger'] = QuickLogger(super().get_logger())
        return quick

    def on_fault(self, text: str) -> None:
        """Called after a callback raised: publish the degraded output (default: nothing more)."""

    def fault(self, now: float) -> str | None:
        """The last callback fault if it happened within fault_hold_s of now (node clock)."""
        if self._last_fault is None or now - self._last_fault[0] > self.fault_hold_s:
            return None
        return self._last_fault[1]

    def publish_status(self, pub: Any, what: str, level: bytes | int, text: str, values: Mapping[str, Any]) -> None:
        """One /diagnostics status of this node ('<node>: <what>'), with its callback faults."""
        pub.publish(diagnostics(self.get_clock().now().to_msg(), f'{self.get_fully_qualified_name()}: {what}',
                                self.get_namespace(), level, text, {**values, **self.fault_values()}))

    def fault_values(self) -> dict[str, int]:
        """Diagnostics values: exceptions caught per callback."""
        out = {f'callback exceptions: {k}': v for k, v in sorted(self.callback_errors.items())}
        out['callback exceptions'] = sum(self.callback_errors.values())
        return out
