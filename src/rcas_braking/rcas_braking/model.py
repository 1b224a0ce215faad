"""Longitudinal dynamics of a tram (the paper's eq. 4) and its braking trajectory.

Two integrations of the same model:

* :func:`predict_braking` -- the quasi-static reduction used on every tick: the
  wheel inertia goes to zero and m_w/2 joins the moving mass, so the wheel
  equation becomes algebraic (adhesion force = T_mot / r, capped at
  mu_max * M * g by ideal wheel-slide protection). Fixed-step RK4 with the
  torque lag in closed form.
* :func:`simulate_reference` -- the full stiff model (torque lag, wheel,
  adhesion curve, resistance, grade) with an implicit Radau solver at tight
  tolerance: the yardstick in tests.

Why the adhesion is not the paper's c_a = d_a = 0.2: taken literally that
curve peaks at mu = 0.057, the wheel locks and the tram needs over 200 m to
stop from 30 km/h, contradicting the paper's field figures and its 2.2 m/s^2
reference. Braking limited by the motor torque K_t * p (notch -7: 16 464 N m
at r = 0.35 m, about 2.2 m/s^2 on 21 200 kg) with the 1/3 s torque lag
reproduces them; so the nominal curve is c = d = 1.0 (peak 0.29, not binding)
and the wet curve c = d = 0.2 caps the force instead of locking the wheel.
"""

from __future__ import annotations

import math
from dataclasses import MISSING, dataclass, fields
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

G = 9.81  # m/s^2


class BrakingError(ValueError):
    """An invalid tram type, adhesion or prediction input, with the field named."""


@dataclass(frozen=True)
class TramType:
    """Parameters of one tram type (Table I and the identified values)."""

    name: str
    mass_kg: float                     # M
    wheel_mass_kg: float               # m_w
    wheel_radius_m: float              # r
    traction_constant: float           # K_t, N m of motor torque per notch
    max_power_w: float                 # P_max, limits traction only
    brake_notch: int                   # p for maximal service braking
    max_speed_mps: float
    length_m: float
    width_m: float
    torque_rate_per_s: float = 3.0     # the torque lag: dT/dt = k (T~ - T)
    resistance_n_per_kg: float = 0.0147
    resistance_n_per_mps: float = 125.83

    # Allowed ranges, checked at load: (low, high) inclusive.
    RANGES = {
        'mass_kg': (1_000.0, 200_000.0),
        'wheel_mass_kg': (1.0, 5_000.0),
        'wheel_radius_m': (0.1, 1.0),
        'traction_constant': (1.0, 100_000.0),
        'max_power_w': (1_000.0, 10_000_000.0),
        'brake_notch': (-20, -1),
        'max_speed_mps': (1.0, 50.0),
        'length_m': (2.0, 100.0),
        'width_m': (1.0, 5.0),
        'torque_rate_per_s': (0.1, 100.0),
        'resistance_n_per_kg': (0.0, 1.0),
        'resistance_n_per_mps': (0.0, 10_000.0),
    }

    def __post_init__(self) -> None:
        for name, (low, high) in self.RANGES.items():
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or isinstance(value, bool) \
                    or not math.isfinite(value) or not low <= value <= high:
                raise BrakingError(f'tram type {self.name!r}: {name} = {value!r} is outside '
                                   f'the allowed range [{low}, {high}]')

    @property
    def brake_torque_nm(self) -> float:
        return self.traction_constant * self.brake_notch

    @classmethod
    def from_dict(cls, data: Any, source: str = '<dict>') -> TramType:
        if not isinstance(data, dict):
            raise BrakingError(f'{source}: a tram type must be a mapping of fields')
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise BrakingError(f'{source}: unknown field(s) {unknown}; known: {sorted(known)}')
        missing = sorted(f.name for f in fields(cls) if f.name not in data and f.default is MISSING)
        if missing:
            raise BrakingError(f'{source}: missing field(s) {missing}')
        try:
            return cls(**data)
        except BrakingError as exc:
            raise BrakingError(f'{source}: {exc}') from None

    @classmethod
    def from_yaml(cls, path: str | Path) -> TramType:
        import yaml

        path = Path(path)
        try:
            data = yaml.safe_load(path.read_text(encoding='utf-8'))
        except OSError as exc:
            raise BrakingError(f'cannot read tram type file {path}: {exc}') from exc
        except yaml.YAMLError as exc:
            raise BrakingError(f'tram type file {path} is not valid YAML: {exc}') from exc
        return cls.from_dict(data, source=str(path))


@dataclass(frozen=True)
class Adhesion:
    """Adhesion curve mu(v_s) = sgn(v_s) (c e^(-a|v_s|) - d e^(-b|v_s|))."""

    a: float = 0.54
    b: float = 1.2
    c: float = 1.0
    d: float = 1.0

    def __post_init__(self) -> None:
        if not (0.0 < self.a < self.b):
            raise BrakingError(f'adhesion needs 0 < a < b, got a = {self.a}, b = {self.b}')
        if not (0.0 < self.c <= 5.0 and 0.0 < self.d <= 5.0):
            raise BrakingError(f'adhesion c, d must be in (0, 5], got c = {self.c}, d = {self.d}')

    def mu(self, slip_mps: float) -> float:
        x = abs(slip_mps)
        return math.copysign(self.c * math.exp(-self.a * x) - self.d * math.exp(-self.b * x), slip_mps)

    @property
    def peak(self) -> float:
        """mu_max, at the slip where d mu / d v_s = 0."""
        return _peak(self)


@lru_cache(maxsize=64)
def _peak(adh: Adhesion) -> float:
    x = math.log((adh.b * adh.d) / (adh.a * adh.c)) / (adh.b - adh.a)
    return adh.c * math.exp(-adh.a * x) - adh.d * math.exp(-adh.b * x)


DRY = Adhesion(c=1.0, d=1.0)
WET = Adhesion(c=0.2, d=0.2)


@dataclass(frozen=True)
class Trajectory:
    """A braking trajectory from its start until standstill."""

    t: np.ndarray   # s since the start
    s: np.ndarray   # m travelled
    v: np.ndarray   # m/s

    @property
    def stopping_distance_m(self) -> float:
        return float(self.s[-1])

    @property
    def stopping_time_s(self) -> float:
        return float(self.t[-1])


def _resistance(v: float, tram: TramType) -> float:
    return tram.resistance_n_per_kg * tram.mass_kg + tram.resistance_n_per_mps * v


def _check_speed(v0: float, tram: TramType) -> None:
    if not math.isfinite(v0) or v0 < 0.0:
        raise BrakingError(f'initial speed must be a finite speed >= 0 m/s, got {v0}')
    if v0 > 1.5 * tram.max_speed_mps:
        raise BrakingError(f'initial speed {v0:.2f} m/s is above 1.5 x the {tram.name} '
                           f'maximum speed ({tram.max_speed_mps:.2f} m/s)')


def quasi_static_accel(v: float, torque_nm: float, tram: TramType, adhesion: Adhesion = DRY,
                       grade: float = 0.0) -> float:
    """Acceleration of the quasi-static model at speed v and motor torque T.

    (M + m_w/2) dv/dt = T/r - F_r(v) - M g sin(theta), with the force the
    rail must transmit capped at mu_max M g (ideal wheel-slide protection).
    """
    m_eff = tram.mass_kg + 0.5 * tram.wheel_mass_kg
    resist = _resistance(v, tram) + tram.mass_kg * G * grade / math.sqrt(1.0 + grade * grade)
    a = (torque_nm / tram.wheel_radius_m - resist) / m_eff
    f_rail = tram.mass_kg * a + resist
    f_max = adhesion.peak * tram.mass_kg * G
    if abs(f_rail) > f_max:
        a = (math.copysign(f_max, f_rail) - resist) / tram.mass_kg
    return a


def torque_after(t: float, torque0_nm: float, target_nm: float, tram: TramType) -> float:
    """Motor torque t seconds after the notch changed (the first-order lag of eq. 4)."""
    return target_nm + (torque0_nm - target_nm) * math.exp(-tram.torque_rate_per_s * t)


def predict_braking(v0: float, tram: TramType, adhesion: Adhesion = DRY, grade: float = 0.0,
                    torque0_nm: float = 0.0, dt: float = 0.05, max_time_s: float = 120.0) -> Trajectory:
    """Quasi-static braking trajectory at the service-braking notch.

    Args:
        v0: Initial speed, m/s (>= 0).
        tram: Tram parameters.
        adhesion: Adhesion curve; its peak caps the braking force.
        grade: Track grade (rise over run, + uphill) along the whole trajectory.
        torque0_nm: Motor torque when braking starts (0: coasting).
        dt: Integration step, s.
        max_time_s: Safety bound on the simulated time.
    """
    _check_speed(v0, tram)
    target = tram.brake_torque_nm

    def accel(t: float, v: float) -> float:
        return quasi_static_accel(v, torque_after(t, torque0_nm, target, tram), tram, adhesion, grade)

    ts, ss, vs = [0.0], [0.0], [v0]
    t, s, v = 0.0, 0.0, v0
    while v > 0.0:
        if t > max_time_s:
            raise BrakingError(f'no standstill within {max_time_s} s from {v0:.2f} m/s '
                               f'(grade {grade:+.3f}): braking cannot hold the tram')
        k1 = accel(t, v)
        k2 = accel(t + dt / 2, v + dt / 2 * k1)
        k3 = accel(t + dt / 2, v + dt / 2 * k2)
        k4 = accel(t + dt, v + dt * k3)
        v_new = v + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        s_new = s + dt / 6 * (v + 2 * (v + dt / 2 * k1) + 2 * (v + dt / 2 * k2) + v + dt * k3)
        if v_new <= 0.0:
            # Standstill inside this step: cut it where v reaches 0 (v is nearly linear here).
            frac = v / (v - v_new)
            t_stop = t + frac * dt
            s_stop = s + 0.5 * v * frac * dt
            ts.append(t_stop)
            ss.append(s_stop)
            vs.append(0.0)
            break
        t, s, v = t + dt, s_new, v_new
        ts.append(t)
        ss.append(s)
        vs.append(v)
    return Trajectory(np.array(ts), np.array(ss), np.array(vs))


def simulate_reference(v0: float, tram: TramType, adhesion: Adhesion = DRY, grade: float = 0.0,
                       torque0_nm: float = 0.0, rtol: float = 1e-9, atol: float = 1e-9,
                       max_time_s: float = 300.0) -> Trajectory:
    """The full model of eq. 4 (stiff), integrated with Radau until standstill."""
    from scipy.integrate import solve_ivp

    _check_speed(v0, tram)
    M, mw, r = tram.mass_kg, tram.wheel_mass_kg, tram.wheel_radius_m
    f_grade = M * G * grade / math.sqrt(1.0 + grade * grade)
    k = tram.torque_rate_per_s

    def target(torque: float, omega: float) -> float:
        # Power limit in traction only.
        if torque * omega >= tram.max_power_w and omega > 0.0:
            return tram.max_power_w / omega
        return tram.brake_torque_nm

    def rhs(_t: float, y: np.ndarray) -> list[float]:
        torque, omega, v, _s = y
        omega = max(omega, 0.0)
        mu = adhesion.mu(r * omega - v)
        d_torque = k * (target(torque, omega) - torque)
        d_omega = 2.0 / (mw * r * r) * (torque - r * mu * M * G)
        if omega <= 0.0 and d_omega < 0.0:
            d_omega = 0.0  # a locked wheel does not turn backwards
        d_v = (mu * M * G - _resistance(v, tram) - f_grade) / M
        return [d_torque, d_omega, d_v, v]

    def stopped(_t: float, y: np.ndarray) -> float:
        return y[2]

    stopped.terminal = True  # type: ignore[attr-defined]
    stopped.direction = -1  # type: ignore[attr-defined]
    if v0 == 0.0:
        return Trajectory(np.zeros(1), np.zeros(1), np.zeros(1))
    sol = solve_ivp(rhs, (0.0, max_time_s), [torque0_nm, v0 / r, v0, 0.0], method='Radau',
                    rtol=rtol, atol=atol, events=stopped, dense_output=False)
    if not sol.t_events[0].size:
        raise BrakingError(f'reference: no standstill within {max_time_s} s from {v0:.2f} m/s')
    t = np.append(sol.t[sol.t < sol.t_events[0][0]], sol.t_events[0][0])
    s = np.append(sol.y[3][: len(t) - 1], sol.y_events[0][0][3])
    v = np.append(sol.y[2][: len(t) - 1], 0.0)
    return Trajectory(t, s, v)


def resample(traj: Trajectory, step_s: float) -> Trajectory:
    """The trajectory at a fixed time step (the end point kept)."""
    t = np.arange(0.0, traj.stopping_time_s, step_s)
    t = np.append(t, traj.stopping_time_s)
    return Trajectory(t, np.interp(t, traj.t, traj.s), np.interp(t, traj.t, traj.v))
