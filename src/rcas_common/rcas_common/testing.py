"""Test helpers for node tests over real DDS: a private context, polling with a deadline."""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any


def domain_for_this_process() -> int:
    """A DDS domain for this test process, apart from other runs on the machine."""
    from rcas_common.ros import private_domain_id

    return private_domain_id()


@contextmanager
def ros_context() -> Iterator[Any]:
    """A private rclpy context (own domain) that is shut down afterwards."""
    import rclpy

    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    context = rclpy.Context()
    rclpy.init(args=[], context=context, domain_id=domain_for_this_process())
    try:
        yield context
    finally:
        rclpy.try_shutdown(context=context)


def spin_until(executor: Any, predicate: Callable[[], bool], timeout_s: float = 5.0) -> bool:
    """Spin until predicate() is true or the deadline passes; returns predicate()."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        executor.spin_once(timeout_sec=0.02)
    return predicate()
