"""The paper's linear Kalman filter on the track state x = [s, v, a] (eq. 1, 2).

Constant-acceleration model: F and Q for a step Δt and white-jerk intensity q
(eq. 2); H and R are reduced at every step to the measurements present (eq. 3
of the paper's Sec. III-A): GNSS track position, tachograph speed, IMU
acceleration. With all sensors sampled at Δt = 0.1 s this is exactly the
filter of the paper; a step of another length uses F(Δt), Q(Δt).

Values in, values out: :class:`FilterState` is immutable and every function
returns a new one.
"""

from __future__ import annotations

import math

from dataclasses import dataclass, field

import numpy as np

from rcas_common.checks import require

S, V, A = 0, 1, 2


@dataclass(frozen=True)
class FilterConfig:
    """Filter parameters (Table I of the paper).

    Attributes:
        q: Model covariance (jerk intensity), m^2/s^5.
        var_s: σ1, GNSS track-position measurement variance, m^2.
        var_v: σ2, tachograph speed measurement variance, (m/s)^2.
        var_a: σ3, IMU acceleration measurement variance, (m/s^2)^2.
        p0: Diagonal of the initial error covariance P0.
    """

    q: float = 1.0
    var_s: float = 25.0
    var_v: float = 0.25
    var_a: float = 0.1
    p0: tuple[float, float, float] = (1.0, 1.0, 1.0)

    def __post_init__(self) -> None:
        require(self, ('q', 'var_s', 'var_v', 'var_a'), ValueError)


@dataclass(frozen=True)
class FilterState:
    """Estimate at time t: mean x = [s, v, a] and covariance P (3x3)."""

    t: float
    x: np.ndarray = field(repr=False)
    P: np.ndarray = field(repr=False)

    @property
    def s(self) -> float:
        return float(self.x[S])

    @property
    def v(self) -> float:
        return float(self.x[V])

    @property
    def a(self) -> float:
        return float(self.x[A])


@dataclass(frozen=True)
class Measurement:
    """Measurements taken at one instant; None where a sensor gave nothing."""

    s: float | None = None
    v: float | None = None
    a: float | None = None

    def present(self) -> list[int]:
        return [i for i, z in enumerate((self.s, self.v, self.a)) if z is not None]

    def vector(self) -> np.ndarray:
        return np.array([z for z in (self.s, self.v, self.a) if z is not None], dtype=float)


def transition(dt: float) -> np.ndarray:
    """F of the constant-acceleration model."""
    return np.array([[1.0, dt, 0.5 * dt * dt],
                     [0.0, 1.0, dt],
                     [0.0, 0.0, 1.0]])


def process_noise(dt: float, q: float) -> np.ndarray:
    """Q of the constant-acceleration model (eq. 2)."""
    return q * np.array([[dt**5 / 20.0, dt**4 / 8.0, dt**3 / 6.0],
                         [dt**4 / 8.0, dt**3 / 3.0, dt**2 / 2.0],
                         [dt**3 / 6.0, dt**2 / 2.0, dt]])


def initial_state(t: float, s: float, v: float, a: float, config: FilterConfig) -> FilterState:
    return FilterState(t, np.array([s, v, a], dtype=float), np.diag(np.array(config.p0, dtype=float)))


def predict(state: FilterState, t: float, config: FilterConfig) -> FilterState:
    """Propagate to time t (t >= state.t)."""
    dt = t - state.t
    if dt < 0.0:
        raise ValueError(f'cannot predict backwards: {state.t} -> {t}')
    if dt == 0.0:
        return state
    F = transition(dt)
    return FilterState(t, F @ state.x, F @ state.P @ F.T + process_noise(dt, config.q))


def measurement_model(z: Measurement, config: FilterConfig) -> tuple[np.ndarray, np.ndarray]:
    """H and R reduced to the measurements present."""
    rows = z.present()
    H = np.eye(3)[rows]
    R = np.diag(np.array([config.var_s, config.var_v, config.var_a])[rows])
    return H, R


def innovation(state: FilterState, z: Measurement,
               config: FilterConfig) -> tuple[np.ndarray, np.ndarray]:
    """Innovation y - H x and its covariance S = H P H^T + R."""
    H, R = measurement_model(z, config)
    return z.vector() - H @ state.x, H @ state.P @ H.T + R


def update(state: FilterState, z: Measurement, config: FilterConfig) -> FilterState:
    """Measurement update with the measurements present (none: unchanged)."""
    if not z.present():
        return state
    H, _ = measurement_model(z, config)
    y, S_ = innovation(state, z, config)
    K = state.P @ H.T @ np.linalg.inv(S_)
    P = state.P - K @ H @ state.P
    return FilterState(state.t, state.x + K @ y, 0.5 * (P + P.T))


def update_scalar(state: FilterState, index: int, z: float, var: float) -> FilterState:
    """The update with one measurement of state component `index` (H a unit row).

    The same arithmetic as :func:`update` with one row of H, without the
    general matrix machinery: the hot path of the network estimator.
    """
    P = state.P
    col = P[:, index]
    K = col / (col[index] + var)
    return FilterState(state.t, state.x + K * (z - state.x[index]), P - K[:, None] * col)   # np.outer's values


def step(state: FilterState, t: float, z: Measurement, config: FilterConfig) -> FilterState:
    """One filter step: predict to t, then update with what was measured at t."""
    return update(predict(state, t, config), z, config)


# -- the filter with a GNSS bias state (network estimator) -------------------------------
#
# x = [s, v, a, b]: b is the slowly varying error of the GNSS fixes along the track
# (first-order Gauss-Markov, correlation time tau_b, stationary variance var_b). A fix
# measures s + b, the tachograph v, the IMU a. With var_b = 0 this is the filter above;
# with a receiver whose error stays for tens of seconds (or an inertial position
# drifting in a tunnel) the slow part of the fixes goes into b and s follows the wheels.

B = 3


def with_bias(state: FilterState, var_b: float) -> FilterState:
    """The state extended by b = 0 of variance var_b (uncorrelated with s, v, a)."""
    x = np.append(state.x[:3], 0.0)
    P = np.zeros((4, 4))
    P[:3, :3] = state.P[:3, :3]
    P[B, B] = var_b
    return FilterState(state.t, x, P)


def rebiased(state: FilterState, var_before: float, var_b: float) -> FilterState:
    """The state of [s, v, a, b] when the bias model's stationary variance goes from
    var_before to var_b. A rise is added at once: a bias just learned to exist is not known
    to within what was assumed before (the Gauss-Markov noise alone would take a correlation
    time to say so), and the fixes so far were averaged into s as if that part were white,
    so s carries the bias it missed (its error is b's, of the opposite sign) while s + b,
    what the fixes measure, stays as well known as it was. A fall below P[b, b] scales b
    into what the model now allows (its row and column of P, b held within 3 sigma)."""
    P = state.P
    if var_b > var_before:
        rise = var_b - var_before
        P = P.copy()
        P[S, S] += rise
        P[B, B] += rise
        P[S, B] -= rise
        P[B, S] -= rise
        return FilterState(state.t, state.x, P)
    if P[B, B] > var_b:
        k = math.sqrt(var_b / P[B, B])
        P, x = P.copy(), state.x.copy()
        P[B, :] *= k
        P[:, B] *= k
        lim = 3.0 * math.sqrt(var_b)
        x[B] = min(max(x[B], -lim), lim)
        return FilterState(state.t, x, P)
    return state


def predict_biased(state: FilterState, t: float, config: FilterConfig, tau_b: float, var_b: float) -> FilterState:
    """Propagate [s, v, a, b] to t: the constant-acceleration model and b decaying to 0."""
    dt = t - state.t
    if dt < 0.0:
        raise ValueError(f'cannot predict backwards: {state.t} -> {t}')
    if dt == 0.0:
        return state
    phi = float(np.exp(-dt / tau_b))
    q = config.q
    # F and Q of transition() and process_noise() with the bias row, written out: built
    # from nested arrays they took most of the time of this, the network estimator's
    # most frequent call (every hypothesis, every step)
    F = np.array([[1.0, dt, 0.5 * dt * dt, 0.0],
                  [0.0, 1.0, dt, 0.0],
                  [0.0, 0.0, 1.0, 0.0],
                  [0.0, 0.0, 0.0, phi]])
    Q = np.array([[q * (dt**5 / 20.0), q * (dt**4 / 8.0), q * (dt**3 / 6.0), 0.0],
                  [q * (dt**4 / 8.0), q * (dt**3 / 3.0), q * (dt**2 / 2.0), 0.0],
                  [q * (dt**3 / 6.0), q * (dt**2 / 2.0), q * dt, 0.0],
                  [0.0, 0.0, 0.0, var_b * (1.0 - phi * phi)]])
    return FilterState(t, F @ state.x, F @ state.P @ F.T + Q)


def fix_innovation(state: FilterState, z: float, var_white: float) -> tuple[float, float]:
    """A fix of s + b: innovation and its variance."""
    P = state.P
    return z - (state.x[S] + state.x[B]), P[S, S] + 2.0 * P[S, B] + P[B, B] + var_white


def update_fix(state: FilterState, z: float, var_white: float) -> FilterState:
    """The update with a fix of s + b whose independent (white) part has var_white."""
    P = state.P
    ph = P[:, S] + P[:, B]
    y, S_ = fix_innovation(state, z, var_white)
    K = ph / S_
    P = P - K[:, None] * ph   # np.outer's values
    return FilterState(state.t, state.x + K * y, 0.5 * (P + P.T))
