"""The braking model against the paper's figures and the full stiff model."""

from __future__ import annotations

import math

import numpy as np

import pytest

from rcas_braking.model import (
    DRY,
    WET,
    Adhesion,
    BrakingError,
    TramType,
    predict_braking,
    resample,
    simulate_reference,
)
from rcas_braking.node import default_tram_type_file


@pytest.fixture(scope='module')
def vario() -> TramType:
    return TramType.from_yaml(default_tram_type_file())


def test_varioLF_values(vario):
    assert vario.mass_kg == 21200 and vario.traction_constant == 2352 and vario.brake_notch == -7
    assert vario.brake_torque_nm == pytest.approx(-16464.0)
    # ~2.2 m/s^2 of pure motor braking on 21 200 kg (the paper's reference deceleration)
    assert -vario.brake_torque_nm / vario.wheel_radius_m / vario.mass_kg == pytest.approx(2.22, abs=0.01)


@pytest.mark.parametrize('kmh, expected', [(38.9, 40.1), (49.8, 60.3)])
def test_braking_plus_reaction_distance_matches_field_figures(vario, kmh, expected):
    v = kmh / 3.6
    d = predict_braking(v, vario).stopping_distance_m + v * 1.0
    assert d == pytest.approx(expected, abs=0.5)


@pytest.mark.parametrize('kmh', [10.0, 28.8, 38.9, 49.8, 65.0])
def test_quasi_static_agrees_with_the_full_stiff_model(vario, kmh):
    v = kmh / 3.6
    fast = predict_braking(v, vario)
    ref = simulate_reference(v, vario)
    assert fast.stopping_distance_m == pytest.approx(ref.stopping_distance_m, abs=0.1)
    # Below ~0.5 m/s the full model's wheel locks (clamped at 0) and creeps to a stop on
    # the small adhesion of a small slip: centimetres of distance, but up to a second.
    assert fast.stopping_time_s == pytest.approx(ref.stopping_time_s, abs=1.0)


def test_adhesion_peaks():
    assert DRY.peak == pytest.approx(0.286, abs=0.001)
    assert WET.peak == pytest.approx(0.0572, abs=0.0005)
    assert DRY.mu(-1.2) == pytest.approx(-DRY.mu(1.2))  # sign-symmetric in the slip


def test_wet_rail_caps_deceleration(vario):
    v = 50 / 3.6
    traj = predict_braking(v, vario, WET)
    # mu_max g = 0.56 m/s^2 plus the running resistance
    mean_decel = v / traj.stopping_time_s
    assert 0.5 < mean_decel < 0.65
    assert traj.stopping_distance_m > 3 * predict_braking(v, vario, DRY).stopping_distance_m


def test_trajectory_is_monotone_and_ends_at_standstill(vario):
    traj = predict_braking(13.0, vario)
    assert traj.v[0] == 13.0 and traj.v[-1] == 0.0
    assert all(b <= a for a, b in zip(traj.v, traj.v[1:], strict=False))
    assert all(b >= a for a, b in zip(traj.s, traj.s[1:], strict=False))
    coarse = resample(traj, 0.1)
    assert coarse.t[1] == pytest.approx(0.1) and coarse.s[-1] == traj.s[-1]


def test_initial_traction_torque_lengthens_the_distance(vario):
    v = 40 / 3.6
    assert (predict_braking(v, vario, torque0_nm=8000.0).stopping_distance_m
            > predict_braking(v, vario).stopping_distance_m + 1.0)


def test_standstill_and_bad_speeds(vario):
    assert predict_braking(0.0, vario).stopping_distance_m == 0.0
    for bad in (math.nan, -1.0, math.inf, 40.0):
        with pytest.raises(BrakingError, match='initial speed'):
            predict_braking(bad, vario)


def test_malformed_tram_type_files_name_the_field(tmp_path, vario):
    good = default_tram_type_file().read_text()
    cases = {
        'range': (good.replace('mass_kg: 21200.0', 'mass_kg: -5'), r'mass_kg = -5 is outside the allowed range'),
        'missing': ('\n'.join(l for l in good.splitlines() if not l.startswith('wheel_radius_m')),
                    r"missing field\(s\) \['wheel_radius_m'\]"),
        'unknown': (good + 'wheel_count: 8\n', r"unknown field\(s\) \['wheel_count'\]"),
        'text': (good.replace('brake_notch: -7', 'brake_notch: seven'), 'brake_notch'),
        'yaml': ('name: [unclosed', 'not valid YAML'),
        'list': ('- 1\n- 2\n', 'must be a mapping'),
    }
    for name, (text, message) in cases.items():
        path = tmp_path / f'{name}.yaml'
        path.write_text(text)
        with pytest.raises(BrakingError, match=message):
            TramType.from_yaml(path)
    with pytest.raises(BrakingError, match='cannot read'):
        TramType.from_yaml(tmp_path / 'absent.yaml')


def test_adhesion_validation():
    with pytest.raises(BrakingError, match='0 < a < b'):
        Adhesion(a=2.0, b=1.0)


# -- issue: grade, adhesion, torque state, tram types, bounds ---------------------------

from dataclasses import replace  # noqa: E402

from rcas_braking.model import (  # noqa: E402
    BoundSpec,
    GradeProfile,
    full_traction_torque,
    torque_from_motion,
    upper_stopping_distance,
)
from rcas_common.paths import share_file  # noqa: E402

GRID_SPEEDS_KMH = (10.0, 40.0, 70.0)
GRID_GRADES = (-0.06, 0.0, 0.06)


@pytest.mark.parametrize('adhesion', [DRY, WET], ids=['dry', 'wet'])
@pytest.mark.parametrize('grade', GRID_GRADES)
@pytest.mark.parametrize('traction', [False, True], ids=['coasting', 'full-traction'])
def test_fast_predictor_within_tolerance_of_reference(vario, adhesion, grade, traction):
    for kmh in GRID_SPEEDS_KMH:
        v = kmh / 3.6
        torque0 = full_traction_torque(v, vario) if traction else 0.0
        if adhesion is WET and grade <= -adhesion.peak:
            # wet rail on a 6 % down-grade: mu_max = 0.057 < sin(theta): no standstill
            with pytest.raises(BrakingError, match='no standstill'):
                predict_braking(v, vario, adhesion, grade, torque0)
            continue
        fast = predict_braking(v, vario, adhesion, grade, torque0).stopping_distance_m
        ref = simulate_reference(v, vario, adhesion, grade, torque0).stopping_distance_m
        assert fast == pytest.approx(ref, abs=max(0.1, 0.005 * ref)), (kmh, grade, traction)


def test_down_grade_matches_the_closed_form(vario):
    # Without speed-dependent resistance and torque lag the deceleration is constant:
    # d = v^2 / 2a with a = (|T|/r + c0 + F_g) / (M + m_w/2), F_g = M g sin(theta).
    plain = replace(vario, resistance_n_per_mps=0.0, torque_rate_per_s=100.0)
    v = 50 / 3.6
    m = plain.mass_kg + plain.wheel_mass_kg / 2

    def closed_form(grade):
        f_g = plain.mass_kg * 9.81 * grade / math.sqrt(1 + grade * grade)
        a = (-plain.brake_torque_nm / plain.wheel_radius_m + 0.0147 * plain.mass_kg + f_g) / m
        return v * v / (2 * a)

    def fast(grade):
        # torque0 at the notch: no lag at all
        return predict_braking(v, plain, DRY, grade, torque0_nm=plain.brake_torque_nm).stopping_distance_m

    assert fast(0.0) == pytest.approx(closed_form(0.0), rel=1e-9)
    assert fast(-0.04) == pytest.approx(closed_form(-0.04), rel=1e-9)
    assert fast(-0.04) - fast(0.0) == pytest.approx(closed_form(-0.04) - closed_form(0.0), rel=1e-9)
    # and on the real VarioLF the 4 % down-grade costs about as many metres (8-9 m from 50 km/h)
    extra = predict_braking(v, vario, DRY, -0.04).stopping_distance_m - predict_braking(v, vario).stopping_distance_m
    assert extra == pytest.approx(closed_form(-0.04) - closed_form(0.0), rel=0.1)


def test_grade_profile_pieces(vario):
    v = 50 / 3.6
    flat = predict_braking(v, vario).stopping_distance_m
    # a down-grade that starts beyond the stop changes nothing; one that starts earlier lengthens
    assert predict_braking(v, vario, DRY, GradeProfile((0.0, 80.0), (0.0, -0.06))).stopping_distance_m \
        == pytest.approx(flat, abs=1e-9)
    mid = predict_braking(v, vario, DRY, GradeProfile((0.0, 20.0), (0.0, -0.04))).stopping_distance_m
    full = predict_braking(v, vario, DRY, -0.04).stopping_distance_m
    assert flat < mid < full
    with pytest.raises(BrakingError, match='starts must increase'):
        GradeProfile((0.0, 10.0, 5.0), (0.0, 0.01, 0.02))


def test_full_traction_needs_metres_more(vario):
    v = 40 / 3.6
    t0 = full_traction_torque(v, vario)
    assert t0 == pytest.approx(min(2352 * 7, 360_000 * 0.35 / v))
    assert predict_braking(v, vario, torque0_nm=t0).stopping_distance_m \
        > predict_braking(v, vario).stopping_distance_m + 2.0  # 2.5 m more from 40 km/h


def test_torque_from_motion(vario):
    assert torque_from_motion(10.0, 0.0, vario) == pytest.approx(
        0.35 * (0.0147 * 21200 + 125.83 * 10.0), rel=1e-9)  # holding speed against resistance
    assert torque_from_motion(10.0, 5.0, vario) == full_traction_torque(10.0, vario)  # clamped
    assert torque_from_motion(10.0, -9.0, vario) == vario.brake_torque_nm


def test_upper_bound_is_above_nominal_and_grows_with_each_term(vario):
    v = 40 / 3.6
    nominal = predict_braking(v, vario).stopping_distance_m
    mass_only = upper_stopping_distance(v, 0.0, vario, DRY, 0.0, 0.0, BoundSpec(0.0, 0.05))
    with_speed = upper_stopping_distance(v, 0.3, vario, DRY, 0.0, 0.0, BoundSpec(2.0, 0.05))
    with_wet = upper_stopping_distance(v, 0.3, vario, DRY, 0.0, 0.0, BoundSpec(2.0, 0.05, WET))
    assert nominal < mass_only < with_speed < with_wet
    assert mass_only == pytest.approx(nominal * 1.05, rel=0.01)  # torque-limited: d ~ M


def test_second_tram_type_loads_and_is_calibrated():
    t = TramType.from_yaml(share_file('rcas_braking', 'config/skoda15T.yaml'))
    assert t.name == 'Skoda15T' and t.length_m == 31.4 and t.max_power_w == 745_600
    decel = -t.brake_torque_nm / t.wheel_radius_m / (t.mass_kg + t.wheel_mass_kg / 2)
    assert decel == pytest.approx(2.0, abs=0.01)  # the stated service deceleration
    assert predict_braking(50 / 3.6, t).stopping_distance_m > 40.0


def test_sampled_trajectory(vario):
    traj = predict_braking(12.0, vario, sample_dt=0.1)
    assert np.allclose(np.diff(traj.t[:-1]), 0.1)
    assert traj.t[-1] - traj.t[-2] <= 0.1 and traj.v[-1] == 0.0
    assert predict_braking(12.0, vario, sample_dt=math.inf).stopping_distance_m == traj.stopping_distance_m
