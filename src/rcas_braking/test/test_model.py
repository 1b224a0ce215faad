"""The braking model against the paper's figures and the full stiff model."""

from __future__ import annotations

import math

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
