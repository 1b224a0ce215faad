"""What a GNSS receiver's fixes say of their own error: its slow share and correlation time.

Fixes 0.1-1 s apart differ by the white part of their error only (the slow part hardly
moves in that time), so the mean of q = d^2 / (V1 + V2) over successive fixes (d the change
of their cross-track offset, V each fix's stated variance across the track) is the white
share w of the stated variance: 1 for white fixes, about 0 for a slow error. No mean is
taken, so an error slower than the window is still seen as slow, and a constant offset (a
wrong parallel track) is not counted as one. The same at a lag of TAU_LAG_S gives the
correlation time: gamma(L) = w + (1 - w)(1 - exp(-L / tau)). Each q is capped at 9: a
multipath jump is one pair, not a change of receiver.

Values in, values out: :meth:`ReceiverModel.add` takes an offset and its variance, and the
two figures are recomputed there, so reading them (every hypothesis, every fix) costs nothing.
"""

from __future__ import annotations

import math
from collections import deque

TAU_LAG_S = 5.0              # the lag of the variogram the correlation time is learned from ...
TAU_RANGE_S = (5.0, 120.0)   # ... within these bounds
Q_CAP = 9.0                  # a pair's normalised squared change is counted up to this
PAIR_WINDOW_S = 60.0         # the exponential window of the successive pairs ...
LAG_WINDOW_S = 120.0         # ... and of the pairs TAU_LAG_S apart
PAIR_MAX_GAP_S = 1.5         # fixes farther apart than this are no successive pair
PRIOR_PAIRS = 10.0           # the configured share weighs as this many pairs
TAU_MIN_PAIRS = 300.0        # lagged pairs (30 s at 10 Hz) before the correlation time is used
TAU_MAX_WHITE = 0.7          # ... and not where the slow part is too small to tell


class ReceiverModel:
    """The slow share and correlation time of one receiver's fixes, learned as they come.

    Args:
        prior_share: The share of a fix's variance taken as slow until pairs are in.
        learn_share: Learn the share (False: the prior only, and no correlation time).
        learn_tau: Learn the correlation time too (False: :attr:`tau_s` stays None).
    """

    __slots__ = ('prior_share', 'learn_share', 'learn_tau', 'share', 'tau_s',
                 '_pairs', '_prev', '_lag', '_lag_t', '_lagged')

    def __init__(self, prior_share: float, learn_share: bool = True, learn_tau: bool = True) -> None:
        self.prior_share, self.learn_share, self.learn_tau = prior_share, learn_share, learn_tau
        self.share = prior_share          # the slow share of a fix's variance, now
        self.tau_s: float | None = None   # its correlation time, None until it can be told
        self._pairs = (0.0, 0.0, 0.0)     # successive pairs: weight, sum of q, sum of q^2
        self._prev: tuple[float, float, float] | None = None   # (t, offset, var) of the last fix
        self._lag = (0.0, 0.0)            # pairs TAU_LAG_S apart: weight, sum of q
        self._lag_t = -math.inf
        self._lagged: deque[tuple[float, float, float]] = deque()   # (t, offset, var) of the last TAU_LAG_S

    def add(self, t: float, offset: float, var: float) -> None:
        """A taken fix's cross-track offset from the best hypothesis' track and its variance."""
        prev, self._prev = self._prev, (t, offset, var)
        self._add_lagged(t, offset, var)
        if prev is not None and t - prev[0] <= PAIR_MAX_GAP_S:
            q = min((offset - prev[1]) ** 2 / (var + prev[2]), Q_CAP)
            keep = math.exp(-(t - prev[0]) / PAIR_WINDOW_S)
            n, sq, sqq = self._pairs
            self._pairs = (keep * n + 1.0, keep * sq + q, keep * sqq + q * q)
        self.share = self._learned_share()
        self.tau_s = self._learned_tau()

    def _add_lagged(self, t: float, offset: float, var: float) -> None:
        lagged = self._lagged
        lagged.append((t, offset, var))
        while len(lagged) > 1 and lagged[1][0] <= t - TAU_LAG_S:
            lagged.popleft()
        t0, off0, var0 = lagged[0]
        if not TAU_LAG_S <= t - t0 <= TAU_LAG_S + 1.0:
            return
        q = min((offset - off0) ** 2 / (var + var0), Q_CAP)
        keep = math.exp(-max(t - self._lag_t, 0.0) / LAG_WINDOW_S)
        n, sq = self._lag
        self._lag, self._lag_t = (keep * n + 1.0, keep * sq + q), t

    def _learned_share(self) -> float:
        """1 - w less three standard errors (white fixes give 0), at most 0.95, blended with
        the prior until enough pairs are in."""
        n, sq, sqq = self._pairs
        prior = self.prior_share
        if n < 2.0 or not self.learn_share:
            return prior
        white = sq / n
        se = math.sqrt(max(sqq / n - white * white, 0.0) / n)
        share = min(max(1.0 - white - 3.0 * se, 0.0), 0.95)
        return (PRIOR_PAIRS * prior + n * share) / (PRIOR_PAIRS + n)

    def _learned_tau(self) -> float | None:
        n1, sq1, _ = self._pairs
        n, sq = self._lag
        if not (self.learn_share and self.learn_tau) or n1 < 2.0 or n < TAU_MIN_PAIRS:
            return None
        white = min(sq1 / n1, 1.0)
        if white > TAU_MAX_WHITE:
            return None
        rho = 1.0 - (sq / n - white) / (1.0 - white)
        rho = min(max(rho, math.exp(-TAU_LAG_S / TAU_RANGE_S[0])), math.exp(-TAU_LAG_S / TAU_RANGE_S[1]))
        return -TAU_LAG_S / math.log(rho)
