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
from dataclasses import MISSING, dataclass, fields, replace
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
    """A braking trajectory from its start until standstill (last point exact)."""

    t: np.ndarray   # s since the start
    s: np.ndarray   # m travelled
    v: np.ndarray   # m/s

    @property
    def stopping_distance_m(self) -> float:
        return float(self.s[-1])

    @property
    def stopping_time_s(self) -> float:
        return float(self.t[-1])


@dataclass(frozen=True)
class GradeProfile:
    """Track grade ahead, piecewise constant: grades[i] from starts[i] (m travelled) on.

    Grade is rise over run, positive uphill in the driving direction; the last
    grade holds beyond the last start.
    """

    starts: tuple[float, ...] = (0.0,)
    grades: tuple[float, ...] = (0.0,)

    def __post_init__(self) -> None:
        if len(self.starts) != len(self.grades) or not self.starts or self.starts[0] != 0.0:
            raise BrakingError('grade profile: starts and grades must pair up, from s = 0')
        if any(b <= a for a, b in zip(self.starts, self.starts[1:])):
            raise BrakingError('grade profile: starts must increase')
        if not all(math.isfinite(g) and abs(g) <= 0.15 for g in self.grades):
            raise BrakingError(f'grade profile: grades must be finite within +-15 %, got {self.grades}')

    @classmethod
    def constant(cls, grade: float) -> GradeProfile:
        return cls((0.0,), (float(grade),))

    def at(self, s: float) -> float:
        i = 0
        while i + 1 < len(self.starts) and s >= self.starts[i + 1]:
            i += 1
        return self.grades[i]


def _resistance(v: float, tram: TramType) -> float:
    return tram.resistance_n_per_kg * tram.mass_kg + tram.resistance_n_per_mps * v


def _grade_force(tram: TramType, grade: float) -> float:
    return tram.mass_kg * G * grade / math.sqrt(1.0 + grade * grade)


STANDING_SIGMAS = 3.0   # a speed this many sigma of the estimate below zero is standing


def braking_start_speed(speed_mps: float, speed_std_mps: float) -> float:
    """The speed a prediction starts from: an estimate dipping below 0 at standstill, within
    its noise (STANDING_SIGMAS sigma, at least 0.5 m/s), is a standing tram, not a question
    the model cannot answer; anything else is the estimate as it is."""
    return 0.0 if -max(0.5, STANDING_SIGMAS * speed_std_mps) < speed_mps < 0.0 else speed_mps


def _check_speed(v0: float, tram: TramType) -> None:
    if not math.isfinite(v0) or v0 < 0.0:
        raise BrakingError(f'initial speed must be a finite speed >= 0 m/s, got {v0}')
    if v0 > 1.5 * tram.max_speed_mps:
        raise BrakingError(f'initial speed {v0:.2f} m/s is above 1.5 x the {tram.name} '
                           f'maximum speed ({tram.max_speed_mps:.2f} m/s)')


def torque_cap(tram: TramType, adhesion: Adhesion) -> float:
    """|T| the rail can take: r mu_max M g (ideal wheel-slide and slip protection)."""
    return tram.wheel_radius_m * adhesion.peak * tram.mass_kg * G


def full_traction_torque(v: float, tram: TramType) -> float:
    """Motor torque at the full traction notch, power-limited: min(K_t p, P_max r / v)."""
    torque = tram.traction_constant * abs(tram.brake_notch)
    if v > 0.0:
        torque = min(torque, tram.max_power_w * tram.wheel_radius_m / v)
    return torque


def quasi_static_accel(v: float, torque_nm: float, tram: TramType, adhesion: Adhesion = DRY,
                       grade: float = 0.0) -> float:
    """Acceleration of the quasi-static model at speed v and motor torque T.

    (M + m_w/2) dv/dt = T/r - F_r(v) - M g sin(theta), the torque limited to
    what adhesion can transmit (torque_cap).
    """
    cap = torque_cap(tram, adhesion)
    torque = min(max(torque_nm, -cap), cap)
    m_eff = tram.mass_kg + 0.5 * tram.wheel_mass_kg
    return (torque / tram.wheel_radius_m - _resistance(v, tram) - _grade_force(tram, grade)) / m_eff


def torque_after(t: float, torque0_nm: float, target_nm: float, tram: TramType) -> float:
    """Motor torque t seconds after the notch changed (the first-order lag of eq. 4)."""
    return target_nm + (torque0_nm - target_nm) * math.exp(-tram.torque_rate_per_s * t)


@dataclass(frozen=True)
class _Piece:
    """dv/dt = -lam v + alpha + beta e^(-k t) on [ta, tb] from (sa, va): closed form."""

    ta: float
    tb: float
    sa: float
    va: float
    alpha: float
    beta: float
    lam: float
    k: float

    def _consts(self) -> tuple[float, float]:
        gamma = self.beta / (self.lam - self.k)
        return gamma, self.va - self.alpha / self.lam - gamma * math.exp(-self.k * self.ta)

    def v(self, t: float) -> float:
        tau = t - self.ta
        if self.lam == 0.0:
            return self.va + self.alpha * tau + self.beta / self.k * (
                math.exp(-self.k * self.ta) - math.exp(-self.k * t))
        gamma, c = self._consts()
        return self.alpha / self.lam + gamma * math.exp(-self.k * t) + c * math.exp(-self.lam * tau)

    def s(self, t: float) -> float:
        tau = t - self.ta
        e_ka = math.exp(-self.k * self.ta)
        if self.lam == 0.0:
            b = self.beta / self.k
            return (self.sa + self.va * tau + 0.5 * self.alpha * tau * tau
                    + b * (e_ka * tau - (e_ka - math.exp(-self.k * t)) / self.k))
        gamma, c = self._consts()
        return (self.sa + self.alpha / self.lam * tau + gamma / self.k * (e_ka - math.exp(-self.k * t))
                - c / self.lam * math.expm1(-self.lam * tau))

    def a(self, t: float) -> float:
        return -self.lam * self.v(t) + self.alpha + self.beta * math.exp(-self.k * t)

    def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(s, v) at the times t (vectorised)."""
        tau = t - self.ta
        e_kt = np.exp(-self.k * t)
        e_ka = math.exp(-self.k * self.ta)
        if self.lam == 0.0:
            b = self.beta / self.k
            v = self.va + self.alpha * tau + b * (e_ka - e_kt)
            s = self.sa + self.va * tau + 0.5 * self.alpha * tau * tau + b * (e_ka * tau - (e_ka - e_kt) / self.k)
            return s, v
        gamma, c = self._consts()
        e_lt = np.exp(-self.lam * tau)
        v = self.alpha / self.lam + gamma * e_kt + c * e_lt
        s = self.sa + self.alpha / self.lam * tau + gamma / self.k * (e_ka - e_kt) + c / self.lam * (1.0 - e_lt)
        return s, v


def _first_root(f, df, lo: float, hi: float) -> float:
    """The root of f in [lo, hi] with f(lo) > 0 >= f(hi): Newton, kept inside the bracket."""
    t = hi if df(hi) == 0.0 else lo
    for _ in range(60):
        ft = f(t)
        if ft > 0.0:
            lo = t
        else:
            hi = t
        if hi - lo < 1e-9:
            break
        d = df(t)
        step = t - ft / d if d != 0.0 else 0.5 * (lo + hi)
        t = step if lo < step < hi else 0.5 * (lo + hi)
    return hi


def predict_braking(v0: float, tram: TramType, adhesion: Adhesion = DRY,
                    grade: float | GradeProfile = 0.0, torque0_nm: float = 0.0,
                    sample_dt: float = 0.1, max_time_s: float = 300.0) -> Trajectory:
    """Quasi-static braking trajectory at the service-braking notch, in closed form.

    The motor torque lags from torque0_nm towards K_t p (eq. 4), limited to
    +-torque_cap; over a piece of constant grade and constant torque law the
    linear ODE (M + m_w/2) dv/dt = T(t)/r - c0 - c1 v - F_g has a closed form.
    Pieces end where the torque reaches the adhesion limit (closed form),
    where the grade changes (s(t) = start: Newton) and at standstill (v = 0).

    Args:
        v0: Initial speed, m/s (>= 0).
        tram: Tram parameters.
        adhesion: Adhesion curve; its peak limits the torque.
        grade: Constant grade (rise over run, + uphill) or the profile ahead.
        torque0_nm: Motor torque when braking starts (0: coasting; traction > 0).
        sample_dt: Time step of the returned points (the last point is the exact stop).
        max_time_s: Bound on the braking time; beyond it the tram cannot be stopped.
    """
    _check_speed(v0, tram)
    if not math.isfinite(torque0_nm):
        raise BrakingError(f'initial torque must be finite, got {torque0_nm}')
    profile = grade if isinstance(grade, GradeProfile) else GradeProfile.constant(grade)
    if v0 == 0.0:
        return Trajectory(np.zeros(1), np.zeros(1), np.zeros(1))
    r, k = tram.wheel_radius_m, tram.torque_rate_per_s
    m = tram.mass_kg + 0.5 * tram.wheel_mass_kg
    lam = tram.resistance_n_per_mps / m
    c0 = tram.resistance_n_per_kg * tram.mass_kg
    target = tram.brake_torque_nm
    cap = torque_cap(tram, adhesion)
    # Torque law in time: +cap until T(t) falls to cap, the lag, then -cap once below.
    t_upper = math.log((torque0_nm - target) / (cap - target)) / k if torque0_nm > cap else 0.0
    t_lower = (math.log((max(torque0_nm, -cap) - target) / (-cap - target)) / k
               if target < -cap else math.inf)
    t_lower = max(t_lower, t_upper)
    pieces: list[_Piece] = []
    t, s, v = 0.0, 0.0, v0
    gi = 0
    while True:
        if t >= max_time_s:
            raise BrakingError(f'no standstill within {max_time_s:.0f} s from {v0:.2f} m/s: '
                               f'braking cannot hold the tram on this grade and adhesion')
        while gi + 1 < len(profile.starts) and s >= profile.starts[gi + 1] - 1e-12:
            gi += 1
        f_g = _grade_force(tram, profile.grades[gi])
        if t < t_upper:
            te, alpha, beta = t_upper, (cap / r - c0 - f_g) / m, 0.0
        elif t < t_lower:
            te = t_lower
            alpha, beta = (target / r - c0 - f_g) / m, (torque0_nm - target) / (r * m)
        else:
            te, alpha, beta = math.inf, (-cap / r - c0 - f_g) / m, 0.0
        piece = _Piece(t, te, s, v, alpha, beta, lam, k)
        s_next = profile.starts[gi + 1] if gi + 1 < len(profile.starts) else math.inf
        # Where does this piece end? Bound it first (the last torque law has no end).
        hi = te if math.isfinite(te) else min(t + 1.0, max_time_s)
        while not math.isfinite(te) and piece.v(hi) > 0.0 and piece.s(hi) < s_next and hi < max_time_s:
            hi = min(t + 2.0 * (hi - t), max_time_s)
        v_hi, s_hi = piece.v(hi), piece.s(hi)
        if s_hi >= s_next and (v_hi > 0.0 or piece.s(_first_root(piece.v, piece.a, t, hi)) >= s_next):
            tb = _first_root(lambda x: s_next - piece.s(x), lambda x: -piece.v(x), t, hi)
            pieces.append(replace(piece, tb=tb))
            t, s, v = tb, s_next, piece.v(tb)
            continue
        if v_hi <= 0.0:
            tb = _first_root(piece.v, piece.a, t, hi)
            pieces.append(replace(piece, tb=tb))
            t, s, v = tb, piece.s(tb), 0.0
            break
        pieces.append(replace(piece, tb=hi))
        t, s, v = hi, s_hi, v_hi
    # Sample every sample_dt, then the exact stop.
    ts = np.arange(0.0, t, sample_dt)
    ss = np.empty_like(ts)
    vs = np.empty_like(ts)
    lo = 0
    for p in pieces:
        hi_i = int(np.searchsorted(ts, p.tb, side='right'))
        if hi_i > lo:
            ss[lo:hi_i], vs[lo:hi_i] = p.sample(ts[lo:hi_i])
        lo = hi_i
    return Trajectory(np.append(ts, t), np.append(ss, s), np.append(np.maximum(vs, 0.0), 0.0))


@dataclass(frozen=True)
class BoundSpec:
    """How the conservative distance is made: each input moved to its unsafe side.

    Attributes:
        speed_sigmas: Speed raised by this many standard deviations of the estimate.
        mass_tolerance: Mass raised by this fraction (Table I: +-5 %); with
            torque-limited braking a heavier tram stops later.
        adhesion: The low-adhesion case to assume (None: the nominal curve).
    """

    speed_sigmas: float = 2.0
    mass_tolerance: float = 0.05
    adhesion: Adhesion | None = None


def upper_stopping_distance(v0: float, speed_std_mps: float, tram: TramType, adhesion: Adhesion,
                            grade: float | GradeProfile, torque0_nm: float,
                            spec: BoundSpec = BoundSpec()) -> float:
    """Stopping distance with speed, mass and adhesion at their unsafe bounds."""
    v = v0 + spec.speed_sigmas * max(speed_std_mps, 0.0)
    heavy = replace(tram, mass_kg=tram.mass_kg * (1.0 + spec.mass_tolerance),
                    max_speed_mps=max(tram.max_speed_mps, v))
    return predict_braking(v, heavy, spec.adhesion or adhesion, grade, torque0_nm,
                           sample_dt=math.inf).stopping_distance_m


def torque_from_motion(v: float, accel: float, tram: TramType, grade: float = 0.0) -> float:
    """The motor torque that explains an observed acceleration (quasi-static model),
    limited to [braking notch torque, full traction torque]."""
    m_eff = tram.mass_kg + 0.5 * tram.wheel_mass_kg
    torque = tram.wheel_radius_m * (m_eff * accel + _resistance(v, tram) + _grade_force(tram, grade))
    return min(max(torque, tram.brake_torque_nm), full_traction_torque(v, tram))


def simulate_reference(v0: float, tram: TramType, adhesion: Adhesion = DRY,
                       grade: float | GradeProfile = 0.0, torque0_nm: float = 0.0,
                       rtol: float = 1e-9, atol: float = 1e-9, max_time_s: float = 600.0,
                       stop_speed_mps: float = 1e-3) -> Trajectory:
    """The full model of eq. 4 (stiff), integrated with Radau until standstill.

    States: motor torque T (lag towards K_t p), wheel speed omega, tram speed v,
    distance s. Ideal wheel-slide protection limits the torque reaching the
    wheel to what the adhesion peak can take (r mu_max M g), so the wheel rides
    at the peak instead of locking; should it slide past the peak, a locked
    wheel is held by Coulomb friction at the peak (below). The power limit belongs
    to the traction notches; at the braking notch the target is K_t p. The
    wheel does not turn backwards. Standstill: v below stop_speed_mps.
    """
    from scipy.integrate import solve_ivp

    _check_speed(v0, tram)
    profile = grade if isinstance(grade, GradeProfile) else GradeProfile.constant(grade)
    if v0 == 0.0:
        return Trajectory(np.zeros(1), np.zeros(1), np.zeros(1))
    M, mw, r = tram.mass_kg, tram.wheel_mass_kg, tram.wheel_radius_m
    k = tram.torque_rate_per_s
    limit = torque_cap(tram, adhesion)
    peak_force = adhesion.peak * M * G
    target = tram.brake_torque_nm

    def rhs(_t: float, y: np.ndarray) -> list[float]:
        torque, omega, v, s = y
        omega = max(omega, 0.0)
        applied = min(max(torque, -limit), limit)
        d_torque = k * (target - torque)
        force = adhesion.mu(r * omega - v) * M * G
        d_omega = 2.0 / (mw * r * r) * (applied - r * force)
        if omega <= 0.0 and d_omega < 0.0:
            # Locked wheel (only below ~1 m/s, where the braking force needs more slip
            # than there is speed): it does not turn backwards, and the rail holds it
            # with Coulomb friction up to the peak. The creep curve's mu(0) = 0 would
            # let a locked wheel slide forever on a down-grade: an artefact, not physics.
            d_omega = 0.0
            force = max(applied / r, -peak_force)
        d_v = (force - _resistance(v, tram) - _grade_force(tram, profile.at(s))) / M
        return [d_torque, d_omega, d_v, v]

    def stopped(_t: float, y: np.ndarray) -> float:
        return y[2] - stop_speed_mps

    stopped.terminal = True  # type: ignore[attr-defined]
    stopped.direction = -1  # type: ignore[attr-defined]
    sol = solve_ivp(rhs, (0.0, max_time_s), [torque0_nm, v0 / r, v0, 0.0], method='Radau',
                    rtol=rtol, atol=atol, events=stopped)
    if not sol.t_events[0].size:
        raise BrakingError(f'reference: no standstill within {max_time_s} s from {v0:.2f} m/s')
    t_end = sol.t_events[0][0]
    keep = sol.t < t_end
    t = np.append(sol.t[keep], t_end)
    s = np.append(sol.y[3][keep], sol.y_events[0][0][3])
    v = np.append(sol.y[2][keep], 0.0)
    return Trajectory(t, s, v)


def resample(traj: Trajectory, step_s: float) -> Trajectory:
    """The trajectory at a fixed time step (the end point kept)."""
    t = np.arange(0.0, traj.stopping_time_s, step_s)
    t = np.append(t, traj.stopping_time_s)
    return Trajectory(t, np.interp(t, traj.t, traj.s), np.interp(t, traj.t, traj.v))
