"""Is every input of the decision alive? The watchdogs of the collision node, without ROS.

The decision needs the own estimate (estimator, 10 Hz), its braking prediction (braking
node, one per estimate) and a working radio (the V2X bridge: 1 Hz health, and a DDS
liveliness lease that runs out when the bridge dies or hangs). When one of them is
missing the decision cannot be made, and the driver must be told so within the stated
timeout, never left with silence: the problem names the input and the node behind it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class LivenessConfig:
    """Timeouts of the decision's inputs.

    Attributes:
        input_timeout_s: No estimate, or no braking prediction, for this long: a fault.
        radio_timeout_s: No bridge health (sent at 1 Hz) for this long: a fault. The
            liveliness lease notices a dead bridge sooner where it is used.
        check_period_s: How often the node checks; a timeout is declared up to one period
            early, so that it fires within its stated time and never after it.
    """

    input_timeout_s: float = 0.5
    radio_timeout_s: float = 2.5
    check_period_s: float = 0.05


class Liveness:
    """The last sign of life of each input, on one clock (the node's)."""

    def __init__(self, config: LivenessConfig) -> None:
        self.config = config
        self.started_s: float | None = None      # first input of any kind: the graph is up
        self.state_s = -math.inf
        self.prediction_s = -math.inf
        self.health_s = -math.inf
        self.radio_ok = True
        self.radio_status = ''
        self.down: set[str] = set()              # nodes whose liveliness lapsed (live only)

    def _start(self, t: float) -> None:
        if self.started_s is None:
            self.started_s = t

    def state(self, t: float) -> None:
        self._start(t)
        self.state_s = t

    def prediction(self, t: float) -> None:
        self._start(t)
        self.prediction_s = t

    def health(self, t: float, radio_ok: bool, status: str) -> None:
        self._start(t)
        self.health_s = t
        self.radio_ok, self.radio_status = radio_ok, status

    def liveliness(self, node: str, alive: bool) -> None:
        """DDS says the publisher of an input (estimator, braking node, V2X bridge) lapsed or is back."""
        if alive:
            self.down.discard(node)
        else:
            self.down.add(node)

    def _late(self, now: float, last: float, timeout: float) -> bool:
        return now - last >= timeout - self.config.check_period_s

    def inputs_problem(self, now: float) -> str | None:
        """The estimate or the prediction has stopped (None before the first input)."""
        for node in ('estimator', 'braking node'):
            if node in self.down:
                return f'system fault: {node} down (its liveliness lapsed)'
        if self.started_s is None:
            return None
        c = self.config
        since = max(self.started_s, self.state_s)
        if self._late(now, since, c.input_timeout_s):
            return f'system fault: no estimate for {now - since:.1f} s (estimator down?)'
        since = max(self.started_s, self.prediction_s)
        if self._late(now, since, c.input_timeout_s):
            return f'system fault: no braking prediction for {now - since:.1f} s (braking node down?)'
        return None

    def radio_problem(self, now: float) -> str | None:
        """The bridge is down, silent or says its radio does not work."""
        if 'V2X bridge' in self.down:
            return 'system fault: V2X bridge down (its liveliness lapsed)'
        if self.started_s is None:
            return None
        since = max(self.started_s, self.health_s)
        if self._late(now, since, self.config.radio_timeout_s):
            what = 'no V2X bridge health' if self.health_s > -math.inf else 'no V2X bridge health yet'
            return f'system fault: {what} for {now - since:.1f} s (bridge down?)'
        if not self.radio_ok:
            return f'radio fault: {self.radio_status}'
        return None

    def problem(self, now: float) -> str | None:
        """The first input problem, or None when every input is alive."""
        return self.inputs_problem(now) or self.radio_problem(now)
