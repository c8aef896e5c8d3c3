"""The EKF mechanics: Joseph-form update, gating, heading wrap, lazy covariance."""

import copy
import pickle

import numpy as np
import pytest
from filterpy.kalman import ExtendedKalmanFilter

from lvnav_fusion.estimator.ekf import NavigationEKF, residual
from lvnav_fusion.estimator.filter_model import FilterModel
from lvnav_fusion.estimator.innovation import chi2_threshold, gate, nis
from lvnav_sim.config import load_config
from lvnav_sim.frames import wrap_angle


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


def test_a_copied_filter_steps_the_covariance_as_the_original():
    """A copy of the filter (``copy.deepcopy``: a Monte Carlo twin; a pickle: a worker
    process) holds the kept transition bases as three separate arrays, no longer views of
    one flat array, which the covariance step reads (``TransitionBasis.flat``)."""
    ekf = _ekf()
    ekf.predict(0.01, 0.1)
    ekf.update('gps', ekf.x[:2] + 0.5)                  # the step's bases kept
    twins = [copy.deepcopy(ekf), pickle.loads(pickle.dumps(ekf))]
    for e in (ekf, *twins):
        e.predict(0.02, 0.1)                            # the kept step again
        e.update('gps', e.x[:2] - 0.5)
    for twin in twins:
        assert np.array_equal(twin.x, ekf.x) and np.array_equal(twin.P, ekf.P)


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


@pytest.mark.parametrize('dof', [1, 2, 3, 6])
def test_the_gate_threshold_is_scipys_chi_square_quantile_to_the_bit(dof):
    from scipy.stats import chi2

    for p in (0.5, 0.9, 0.95, 0.99, 0.997, 0.9973, 0.9999, 1 - 1e-9):
        assert chi2_threshold(p, dof) == float(chi2.ppf(p, dof))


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


def _assert_covariance_close(P, expected, rtol=1e-12):
    """Each entry within ``rtol`` of the reference's ``sqrt(P_ii P_jj)`` (its scale)."""
    sd = np.sqrt(np.diag(expected))
    err = np.abs(P - expected) / np.outer(sd, sd)
    worst = np.unravel_index(err.argmax(), P.shape)
    assert np.all(err <= rtol), f'worst {err.max():.2e} at {worst}'


def _textbook_update(x, P, H, R, y):
    """Eq. 2.6-2.8 with numpy's inverse, the covariance in Joseph form, symmetrized."""
    S = H @ P @ H.T + R
    K = P @ H.T @ np.linalg.inv(S)
    A = np.eye(len(x)) - K @ H
    P = A @ P @ A.T + K @ R @ K.T
    x = x + K @ y
    x[4] = wrap_angle(x[4])
    return x, 0.5 * (P + P.T), S, float(y @ np.linalg.solve(S, y))


@pytest.mark.parametrize('preset', ['sa-on', 'dgps', 'compass-8deg'])
def test_covariance_step_and_update_equal_the_textbook_products(preset):
    """The compiled hot path (issue 15, ``ekf_kernels``) computes the products of
    ``FilterModel.transition`` and the textbook Joseph form to 1e-12 of each entry's
    scale (loops, not numpy's BLAS: not bit for bit; seen: ~5e-15): predictions with and
    without extra gyro noise, 2-D GPS and 1-D compass updates fused, a GPS jump and a
    compass disturbance rejected (state untouched, the record's S and NIS still right),
    compass fixes on both sides of +-pi (the residual and the heading wrapped)."""
    ekf = _ekf(preset, **{'compass.enabled': True})
    model = ekf.model
    rng = np.random.default_rng(11)
    ekf.x[4], ekf.x[5] = np.pi - 0.01, 1e-3
    fused = {True: 0, False: 0}
    signs = set()
    for k in range(40):
        x, P = ekf.x.copy(), ekf.P.copy()
        omega = rng.normal(0.0, 0.05)
        psd = 2e-6 if k % 3 == 0 else None
        ekf.predict(omega, 0.1, rate_psd=psd)
        Phi, Q, B = model.transition(x, omega, 0.1)
        if psd is not None:
            Q = Q + (psd - model.gyro_sample_variance(0.1) * 0.1) / 0.1 * (B @ B.T)
        expected = Phi @ P @ Phi.T + Q
        _assert_covariance_close(ekf.P, 0.5 * (expected + expected.T))
        assert np.array_equal(ekf.P, ekf.P.T)
        for sensor, sigma in (('gps', 1.0), ('compass', 0.02)):
            x, P = ekf.x.copy(), ekf.P.copy()
            h, H = model.measure(sensor, x)
            R = model.default_R(sensor)
            z = h + rng.normal(0.0, sigma, h.size)
            if k % 7 == 3:                          # a jump / disturbance: gated
                z = z + 40.0 * sigma
            if sensor == 'compass':
                z = wrap_angle(z)
                signs.add(bool(z[0] > 0.0))
            rec = ekf.update(sensor, z)
            y = z - h
            if sensor == 'compass':
                y = wrap_angle(y)
            x_new, P_new, S, value = _textbook_update(x, P, H, R, y)
            np.testing.assert_allclose(rec.innovation, y, rtol=1e-12, atol=1e-15)
            np.testing.assert_allclose(rec.S, S, rtol=1e-12)
            assert rec.nis == pytest.approx(value, rel=1e-12)
            assert rec.accepted == (value <= rec.threshold)
            assert rec.reason == ('' if rec.accepted else 'gate')
            fused[rec.accepted] += 1
            if not rec.accepted:
                assert np.array_equal(ekf.x, x) and np.array_equal(ekf.P, P)
                continue
            sd = np.sqrt(np.diag(P_new))
            assert np.all(np.abs(ekf.x - x_new) <= 1e-12 * np.maximum(np.abs(x_new), sd))
            _assert_covariance_close(ekf.P, P_new)
            assert np.array_equal(ekf.P, ekf.P.T) and -np.pi <= ekf.x[4] < np.pi
    assert fused[True] > 40 and fused[False] >= 10 and signs == {True, False}


@pytest.mark.parametrize(('z', 'R', 'match'), [
    ([1.0, 2.0, 3.0], None,
     r'gps: a 3-vector z needs H 3x11 and R 3x3, got H \(2, 11\), R \(2, 2\)'),
    ([1.0, 2.0], np.eye(3),
     r'gps: a 2-vector z needs H 2x11 and R 2x2, got H \(2, 11\), R \(3, 3\)'),
])
def test_a_measurement_of_the_wrong_size_is_refused_and_changes_nothing(z, R, match):
    """The compiled update reads the arrays without bounds checks: sizes are checked first."""
    ekf = _ekf()
    ekf.update('gps', [0.5, 0.5])                  # H cached for the kind
    x, P = ekf.x.copy(), ekf.P.copy()
    with pytest.raises(ValueError, match=match):
        ekf.update('gps', z, R)
    assert np.array_equal(ekf.x, x) and np.array_equal(ekf.P, P)


def test_consider_states_outside_the_state_are_refused():
    ekf = _ekf()
    match = r'consider states must be state indices 0..10, got \(11,\)'
    with pytest.raises(ValueError, match=match):
        ekf.update('gps', [0.5, 0.5], consider=(11,))
