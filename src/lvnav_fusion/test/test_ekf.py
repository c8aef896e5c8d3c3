"""The EKF mechanics: Joseph-form update, gating, heading wrap, lazy covariance."""

import numpy as np
import pytest
from filterpy.kalman import ExtendedKalmanFilter

from lvnav_fusion.estimator.ekf import NavigationEKF, residual
from lvnav_fusion.estimator.filter_model import FilterModel
from lvnav_fusion.estimator.innovation import chi2_threshold, gate, nis
from lvnav_sim.config import load_config


def _ekf(preset='sa-on', gate_probability=0.9999, **overrides):
    model = FilterModel.from_config(load_config(preset, overrides=overrides))
    x0 = np.zeros(model.n)
    x0[2] = 10.0
    return NavigationEKF(model, x0, gate_probability=gate_probability)


def test_update_equals_filterpys_joseph_form_update():
    ekf = _ekf()
    ekf.predict(0.01, 0.5)
    P, x = ekf.P.copy(), ekf.x.copy()
    z = x[:2] + np.array([3.0, -2.0])
    ekf.update('gps', z)
    ref = ExtendedKalmanFilter(dim_x=ekf.model.n, dim_z=2)
    ref.x, ref.P = x.reshape(-1, 1), P
    h, H = ekf.model.measure('gps', x)
    ref.update(z.reshape(-1, 1), lambda _x: H, lambda _x: h.reshape(-1, 1),
               R=ekf.model.default_R('gps'))
    np.testing.assert_allclose(ekf.x, ref.x[:, 0], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(ekf.P, ref.P, rtol=1e-10, atol=1e-14)


def test_covariance_stays_symmetric_positive_definite_over_many_updates():
    ekf = _ekf(**{'compass.enabled': True})
    rng = np.random.default_rng(5)
    for _ in range(2000):
        ekf.predict(rng.normal(0, 0.01), 0.1)
        ekf.update('odometer', [ekf.x[2] * 0.1 + rng.normal(0, 0.05)], pulses=5,
                   interval_s=0.1)
        ekf.update('compass', [ekf.x[4] + rng.normal(0, 0.03)])
    assert np.array_equal(ekf.P, ekf.P.T)
    assert np.linalg.eigvalsh(ekf.P).min() > 0.0


def test_gate_rejects_a_gps_jump_and_leaves_the_state_untouched():
    ekf = _ekf()
    ekf.predict(0.0, 0.5)
    x, P = ekf.x.copy(), ekf.P.copy()
    rec = ekf.update('gps', x[:2] + np.array([500.0, 0.0]))
    assert not rec.accepted and rec.reason == 'gate' and rec.test_ratio > 1.0
    np.testing.assert_array_equal(ekf.x, x)
    np.testing.assert_array_equal(ekf.P, P)


def test_gate_probability_one_disables_the_test():
    ekf = _ekf(gate_probability=1.0)
    rec = ekf.update('gps', ekf.x[:2] + np.array([500.0, 0.0]))
    assert rec.accepted and rec.test_ratio == 0.0


def test_heading_residual_wraps_across_plus_minus_pi():
    y = residual('compass', np.array([np.pi - 0.01]), np.array([-np.pi + 0.01]))
    assert y[0] == pytest.approx(-0.02)
    assert residual('gps', np.array([np.pi - 0.01]), np.array([-np.pi + 0.01]))[0] == \
        pytest.approx(2 * np.pi - 0.02)


def test_heading_update_across_the_wrap_moves_the_short_way():
    ekf = _ekf(**{'compass.enabled': True})
    x = ekf.x
    x[4] = np.pi - 0.02
    ekf.reset(x)
    ekf.update('compass', [-np.pi + 0.02])
    assert abs(ekf.x[4]) > np.pi - 0.02     # moved towards +-pi, not through zero


def test_lazy_covariance_over_gyro_samples_equals_one_step_on_a_straight_road():
    a, b = _ekf(), _ekf()
    for _ in range(5):
        a.predict(0.0, 0.1)
    b.predict(0.0, 0.5)
    np.testing.assert_allclose(a.P, b.P, rtol=1e-9, atol=1e-14)
    np.testing.assert_allclose(a.x, b.x, rtol=1e-12, atol=1e-12)


def test_non_finite_gyro_rate_is_refused():
    ekf = _ekf()
    with pytest.raises(ValueError, match='gyro rate must be finite'):
        ekf.predict(float('nan'), 0.1)


def test_gate_uses_the_chi_square_quantile_of_the_measurement_dimension():
    assert chi2_threshold(0.95, 2) == pytest.approx(5.991, abs=1e-3)
    value, threshold, ok = gate(np.array([2.0, 0.0]), np.eye(2), 0.95)
    assert threshold == pytest.approx(5.991, abs=1e-3)
    assert value == pytest.approx(4.0) and ok
    assert not gate(np.array([2.5, 0.0]), np.eye(2), 0.95)[2]


def test_nis_of_a_singular_innovation_covariance_is_infinite():
    assert nis(np.array([1.0, 1.0]), np.zeros((2, 2))) == float('inf')


def test_gate_probability_out_of_range_is_refused():
    with pytest.raises(ValueError, match='gate probability must be in'):
        _ekf(gate_probability=0.0)


def test_phase_substitution_equals_fusing_the_count_with_the_next_phase_as_a_state():
    # Section 3.4: z = h(x) + d_k-1 - d_k. Update with R = var(d_k), then substitute
    # d_k = h(x) + d_k-1 - z, must equal: augment d_k ~ N(0, var) as a state, fuse z
    # exactly (no noise), drop d_k-1.
    ekf = _ekf(**{'filter.odometer_quantization_model': 'phase'})
    model = ekf.model
    i = model.index['odo_phase']
    for _ in range(3):
        ekf.predict(0.0, 0.5)
        ekf.update('gps', ekf.x[:2] + np.array([0.5, 2.0]))
    x, P = ekf.x.copy(), ekf.P.copy()
    z, var = 4.93, model.default_R('odometer')[0, 0]
    _, H = model.measure('odometer', x, pulses=25.0, interval_s=0.5)
    n = model.n
    xa = np.append(x, 0.0)
    Pa = np.zeros((n + 1, n + 1))
    Pa[:n, :n], Pa[n, n] = P, var
    Ha = np.append(H[0], -1.0)
    Sa = Ha @ Pa @ Ha
    Ka = Pa @ Ha / Sa
    xa = xa + Ka * (z - Ha @ xa)
    Pa = Pa - np.outer(Ka, Ha @ Pa)
    keep = [j for j in range(n + 1) if j != i]            # d_k takes d_k-1's place
    order = [*keep[:i], n, *keep[i:n - 1]]
    expected_x, expected_P = xa[order], Pa[np.ix_(order, order)]
    rec = ekf.update('odometer', [z], pulses=25.0, interval_s=0.5)
    assert rec.accepted
    ekf.substitute(*model.phase_after_count(ekf.x, z, pulses=25.0, interval_s=0.5))
    np.testing.assert_allclose(ekf.x, expected_x, atol=1e-12)
    np.testing.assert_allclose(ekf.P, expected_P, atol=1e-12)


def test_restart_state_makes_an_independent_fresh_draw():
    ekf = _ekf(**{'filter.odometer_quantization_model': 'phase'})
    i = ekf.model.index['odo_phase']
    ekf.predict(0.0, 0.5)
    ekf.update('odometer', [5.1], pulses=25.0, interval_s=0.5)
    assert np.count_nonzero(ekf.P[i]) > 1                 # correlated after a count
    ekf.restart_state(i, 0.01)
    assert ekf.x[i] == 0.0 and ekf.P[i, i] == 0.01
    assert np.count_nonzero(ekf.P[i]) == 1 and np.count_nonzero(ekf.P[:, i]) == 1


@pytest.mark.parametrize('preset', ['sa-on', 'dgps', 'compass-8deg'])
def test_covariance_step_and_update_equal_the_textbook_products_bit_for_bit(preset):
    """The hot path (issue 15: Phi, Q without B, S^-1 on floats, cached H) computes the
    same products as ``FilterModel.transition`` and the textbook Joseph form, exactly."""
    ekf = _ekf(preset)
    rng = np.random.default_rng(11)
    ekf.x[4], ekf.x[5] = 1.2, 1e-3
    for _ in range(20):
        x, P = ekf.x.copy(), ekf.P.copy()
        omega = rng.normal(0.0, 0.05)
        ekf.predict(omega, 0.1)
        Phi, Q, _ = ekf.model.transition(x, omega, 0.1)
        P = Phi @ P @ Phi.T + Q
        assert np.array_equal(ekf.P, 0.5 * (P + P.T))
        x, P = ekf.x.copy(), ekf.P.copy()
        h, H = ekf.model.measure('gps', x)
        R = ekf.model.default_R('gps')
        z = h + rng.normal(0.0, 1.0, 2)
        rec = ekf.update('gps', z)
        PHT = P @ H.T
        S = H @ PHT + R
        K = PHT @ (np.array([[S[1, 1], -S[0, 1]], [-S[1, 0], S[0, 0]]])
                       / (S[0, 0] * S[1, 1] - S[0, 1] * S[1, 0]))
        A = np.eye(len(x)) - K @ H
        P = A @ P @ A.T + K @ R @ K.T
        x = x + K @ (z - h)
        x[4] = (x[4] + np.pi) % (2 * np.pi) - np.pi
        assert rec.accepted and np.array_equal(rec.S, S)
        assert np.array_equal(ekf.x, x) and np.array_equal(ekf.P, 0.5 * (P + P.T))
