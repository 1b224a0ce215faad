"""The paper's filter against hand-computed steps and against filterpy on the same data."""

from __future__ import annotations

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter

from rcas_estimator import kalman
from rcas_estimator.kalman import FilterConfig, Measurement

CFG = FilterConfig()  # Table I: q = 1, sigma = [25, 0.25, 0.1], P0 = I


def test_constant_acceleration_matrices_for_paper_step():
    F = kalman.transition(0.1)
    assert np.allclose(F, [[1.0, 0.1, 0.005], [0.0, 1.0, 0.1], [0.0, 0.0, 1.0]], rtol=0, atol=1e-15)
    Q = kalman.process_noise(0.1, 1.0)
    assert Q[0, 0] == pytest.approx(1e-5 / 20)
    assert Q[0, 1] == pytest.approx(1e-4 / 8)
    assert Q[0, 2] == pytest.approx(1e-3 / 6)
    assert Q[1, 1] == pytest.approx(1e-3 / 3)
    assert Q[1, 2] == pytest.approx(1e-2 / 2)
    assert Q[2, 2] == pytest.approx(0.1)
    assert np.allclose(Q, Q.T)


def test_one_step_by_hand_with_only_the_tachograph():
    # x0 = [0, 10, 0], P0 = I; after 0.1 s the tachograph reads 11 m/s (GNSS, IMU absent).
    st = kalman.initial_state(0.0, 0.0, 10.0, 0.0, CFG)
    st = kalman.step(st, 0.1, Measurement(v=11.0), CFG)
    # P_pred = F P0 F^T + Q, by hand:
    p_sv = 0.1 + 0.1 * 0.0 + 0.005 * 0.1 + 1e-4 / 8      # 0.1005125
    p_vv = 1.0 + 0.01 + 1e-3 / 3                         # 1.0103333
    p_av = 0.1 + 1e-2 / 2                                # 0.105
    S = p_vv + 0.25
    innov = 11.0 - 10.0
    assert st.s == pytest.approx(1.0 + p_sv / S * innov, rel=1e-12)
    assert st.v == pytest.approx(10.0 + p_vv / S * innov, rel=1e-12)
    assert st.a == pytest.approx(0.0 + p_av / S * innov, rel=1e-12)
    assert st.P[1, 1] == pytest.approx(p_vv - p_vv * p_vv / S, rel=1e-12)


def test_reduced_H_and_R():
    H, R = kalman.measurement_model(Measurement(v=1.0, a=0.1), CFG)
    assert H.tolist() == [[0, 1, 0], [0, 0, 1]]
    assert np.diag(R).tolist() == [0.25, 0.1]
    H, R = kalman.measurement_model(Measurement(s=5.0), CFG)
    assert H.tolist() == [[1, 0, 0]] and R.tolist() == [[25.0]]


def test_matches_filterpy_with_missing_measurements():
    rng = np.random.default_rng(1)
    kf = KalmanFilter(dim_x=3, dim_z=3)
    kf.x = np.array([0.0, 0.0, 0.0])
    kf.P = np.eye(3)
    kf.F = kalman.transition(0.1)
    kf.Q = kalman.process_noise(0.1, CFG.q)
    st = kalman.initial_state(0.0, 0.0, 0.0, 0.0, CFG)
    for k in range(1, 301):
        t = k * 0.1
        s_true, v_true = 0.5 * 0.8 * t * t, 0.8 * t
        z = Measurement(
            s=None if 100 <= k < 150 else s_true + rng.normal(0, 5),  # a 5 s GNSS outage
            v=v_true + rng.normal(0, 0.5) if k % 5 == 0 else None,    # tachograph at 2 Hz
            a=0.8 + rng.normal(0, 0.3))
        st = kalman.step(st, t, z, CFG)
        kf.predict()
        H, R = kalman.measurement_model(z, CFG)
        kf.update(z.vector(), R=R, H=H)
        assert np.allclose(st.x, kf.x, atol=1e-9), k
        assert np.allclose(st.P, kf.P, atol=1e-9), k


def test_config_rejects_nonsense():
    with pytest.raises(ValueError, match='var_s'):
        FilterConfig(var_s=-1.0)
    with pytest.raises(ValueError, match='predict backwards'):
        kalman.predict(kalman.initial_state(1.0, 0, 0, 0, CFG), 0.5, CFG)


def test_a_bias_model_that_changes_moves_p_as_it_should():
    from rcas_estimator.kalman import B, S, FilterState, rebiased, with_bias

    st = with_bias(FilterState(0.0, np.array([10.0, 5.0, 0.0]), np.diag([0.5, 0.1, 0.2])), 0.09)
    st = FilterState(0.0, np.append(st.x[:3], 0.4), st.P)
    # a rise of 3.5 m^2: s and b each that much less known, s + b (what a fix measures) as before
    up = rebiased(st, 0.09, 3.59)
    ones = np.array([1.0, 0.0, 0.0, 1.0])
    assert up.P[S, S] == pytest.approx(0.5 + 3.5) and up.P[B, B] == pytest.approx(0.09 + 3.5)
    assert ones @ up.P @ ones == pytest.approx(ones @ st.P @ ones)
    assert np.all(np.linalg.eigvalsh(up.P) >= -1e-12) and np.array_equal(up.x, st.x)
    # a fall below P[b, b]: b scaled into the new variance and held within 3 sigma of it
    down = rebiased(up, 3.59, 0.01)
    assert down.P[B, B] == pytest.approx(0.01) and down.x[B] == pytest.approx(0.3)
    assert np.all(np.linalg.eigvalsh(down.P) >= -1e-12)
    assert down.P[S, S] == up.P[S, S]
    # a fall that P[b, b] is already within: nothing to do
    assert rebiased(st, 0.2, 0.1) is st
