"""The filter model (Section 5.3): state composition, process model, Jacobians, Q, h/H."""

import numpy as np
import pytest
from filterpy.common import van_loan_discretization

from lvnav_fusion.estimator.filter_model import (
    KINEMATIC_STATES,
    POSITION,
    FilterModel,
    NominalTrajectory,
    State,
    cross_track_covariance,
    gyro_rate_from_volts,
    linearize,
)
from lvnav_sim.config import load_config


def _model(preset='sa-on', **overrides):
    return FilterModel.from_config(load_config(preset, overrides=overrides))


def _state(model, rng):
    x = np.zeros(model.n)
    x[:6] = [10.0, -4.0, 12.0, 0.4, 0.7, 1e-3]
    x[6:] = rng.normal(size=model.n - 6) * 0.1
    return x


def test_baseline_state_is_eq_5_2_without_compass_bias():
    assert _model().names == ('px', 'py', 'V', 'a', 'theta', 'gyro_bias', 'odo_sf_bias',
                              'gps_lambda_x', 'gps_xi_x', 'gps_lambda_y', 'gps_xi_y')


def test_compass_adds_its_bias_state_and_no_gps_removes_the_gps_states():
    model = _model(**{'compass.enabled': True, 'gps.enabled': False})
    assert model.names == ('px', 'py', 'V', 'a', 'theta', 'gyro_bias', 'compass_bias',
                           'odo_sf_bias')


def test_dgps_bias_is_two_first_order_processes_per_axis():
    model = _model('dgps')
    _, proc = model.blocks[-1]
    assert proc.F[0, 0] == pytest.approx(-1 / 321.0)
    assert proc.F[1, 1] == pytest.approx(-1 / 10800.0)
    assert proc.F[0, 1] == proc.F[1, 0] == 0.0


def test_gyro_volts_convert_with_nominal_scale_factor_and_null_voltage():
    cfg = load_config(overrides={'gyro.scale_factor_error_fraction': 0.01})
    assert gyro_rate_from_volts(2.6, cfg) == pytest.approx(0.7854 * 1.01 * 0.1)


def test_propagation_follows_a_constant_turn_arc_exactly():
    model = _model(**{'filter.acceleration_psd': 0.0})
    x = np.zeros(model.n)
    x[2], x[4] = 10.0, 0.0                      # 10 m/s due North
    omega = np.pi / 20                          # a half circle in 20 s
    for _ in range(40):
        x = model.propagate(x, omega, 0.5)
    radius = 10.0 / omega
    assert x[0] == pytest.approx(2 * radius, abs=1e-9)
    assert x[1] == pytest.approx(0.0, abs=1e-9)
    assert x[4] == pytest.approx(-np.pi, abs=1e-12)   # wrapped into [-pi, pi)


@pytest.mark.parametrize('preset', ['sa-on', 'dgps'])
def test_transition_matrix_is_the_jacobian_of_the_propagation(preset):
    model = _model(preset, **{'compass.enabled': True})
    x = _state(model, np.random.default_rng(3))
    x[3] = 0.0            # along-track acceleration makes the arc nonlinear in theta
    Phi, _, B = model.transition(x, 0.0, 0.1)
    J = np.zeros_like(Phi)
    for i in range(model.n):
        e = np.zeros(model.n)
        e[i] = 1e-6
        J[:, i] = (model.propagate(x + e, 0.0, 0.1) - model.propagate(x - e, 0.0, 0.1)) / 2e-6
    np.testing.assert_allclose(Phi, J, atol=1e-6)
    Bn = (model.propagate(x, 1e-6, 0.1) - model.propagate(x, -1e-6, 0.1)) / 2e-6
    np.testing.assert_allclose(B[:, 0], Bn, atol=1e-6)


def test_process_noise_equals_van_loan_of_the_full_linearized_model():
    model = _model('sa-off', **{'compass.enabled': True})
    x = _state(model, np.random.default_rng(4))
    x[3] = 0.0
    dt = 0.5
    Phi, Q, B = model.transition(x, 0.0, dt)
    n = model.n
    th, V = x[4] - 0.5 * x[5] * dt, x[2]
    F = np.zeros((n, n))
    F[0, 2], F[0, 4] = np.sin(th), V * np.cos(th)     # Eq. 5.3
    F[1, 2], F[1, 4] = np.cos(th), -V * np.sin(th)    # Eq. 5.4
    F[2, 3], F[3, 3], F[4, 5] = 1.0, -1.0 / 3.0, -1.0  # Eq. 5.5-5.7
    cols = [np.eye(n)[:, 3] * 1.0, np.eye(n)[:, 5] * np.sqrt(model.gyro_bias.psd)]
    for sl, proc in model.blocks:
        F[sl, sl] = proc.F
        for j in range(proc.G.shape[1]):
            g = np.zeros(n)
            g[sl] = proc.G[:, j]
            cols.append(g)
    Phi_ref, Q_ref = van_loan_discretization(F, np.array(cols).T, dt)
    Q_ref += model.gyro_noise_rms_per_period**2 * 0.5 / dt * (B @ B.T)
    np.testing.assert_allclose(Phi, Phi_ref, atol=1e-12)
    np.testing.assert_allclose(Q, Q_ref, rtol=1e-9, atol=1e-15)
    assert np.allclose(Q, Q.T) and np.linalg.eigvalsh(Q).min() > -1e-15


@pytest.mark.parametrize('dt', [1e-4, 0.0333, 0.5, 7.3, 200.0])
def test_closed_form_discretization_equals_the_processes_van_loan(dt):
    from lvnav_fusion.estimator.discretize import discretize_block as _discretize_block

    for preset in ('sa-on', 'dgps'):
        model = _model(preset, **{'compass.enabled': True})
        for _, proc in model.blocks:
            Phi, Q = _discretize_block(proc, dt)
            Phi_ref, Q_ref = proc.discretize(dt)
            np.testing.assert_allclose(Phi, Phi_ref, rtol=1e-10, atol=1e-14)
            np.testing.assert_allclose(Q, Q_ref, rtol=1e-8, atol=1e-18)


@pytest.mark.parametrize('dt', [1e-3, 0.0417, 2.0, 6.0])
def test_kinematic_block_equals_van_loan_at_any_step(dt):
    model = _model('sa-off')
    x = np.zeros(model.n)
    x[2], x[4] = 7.0, 1.1
    Phi, Q, _ = model.transition(x, 0.0, dt)
    th = 1.1
    F = np.zeros((6, 6))
    F[0, 2], F[0, 4] = np.sin(th), 7.0 * np.cos(th)
    F[1, 2], F[1, 4] = np.cos(th), -7.0 * np.sin(th)
    F[2, 3], F[3, 3], F[4, 5] = 1.0, -1.0 / 3.0, -1.0
    G = np.zeros((6, 2))
    G[3, 0], G[5, 1] = 1.0, np.sqrt(model.gyro_bias.psd)
    Phi_ref, Q_ref = van_loan_discretization(F, G, dt)
    _, _, B = model.transition(x, 0.0, dt)
    Q_ref = Q_ref + model.gyro_noise_rms_per_period**2 * 0.5 / dt * (B[:6] @ B[:6].T)
    np.testing.assert_allclose(Phi[:6, :6], Phi_ref, rtol=1e-12, atol=1e-13)
    # Van Loan itself carries rounding of about eps * |Q| (|Q| ~ 1e2 here)
    np.testing.assert_allclose(Q[:6, :6], Q_ref, rtol=1e-8, atol=1e-13)


def test_gyro_noise_has_the_same_spectral_density_at_any_sample_rate():
    model = _model()
    x = np.zeros(model.n)
    x[2] = 10.0
    _, Q_slow, _ = model.transition(x, 0.0, 0.5)
    Q_fast = np.zeros_like(Q_slow)
    Phi_all = np.eye(model.n)
    for _ in range(50):
        Phi, Q, _ = model.transition(x, 0.0, 0.01)
        Q_fast = Phi @ Q_fast @ Phi.T + Q
        Phi_all = Phi @ Phi_all
    assert Q_fast[4, 4] == pytest.approx(Q_slow[4, 4], rel=1e-6)
    np.testing.assert_allclose(Phi_all, model.transition(x, 0.0, 0.5)[0], atol=1e-12)


def test_gps_measurement_adds_lambda_for_stand_alone_and_lambda_plus_xi_for_dgps():
    for preset, expected in (('sa-on', 1.0 + 0.5), ('dgps', 1.0 + 0.5 + 0.25)):
        model = _model(preset)
        x = np.zeros(model.n)
        x[0] = 1.0
        x[model.index['gps_lambda_x']] = 0.5
        x[model.index['gps_xi_x']] = 0.25
        h, H = model.measure('gps', x)
        assert h[0] == pytest.approx(expected)
        np.testing.assert_allclose(H @ x, h)


def test_odometer_distance_follows_eq_5_28_sign_of_scale_factor_bias():
    # the state at the end of the counted interval (lvnav's EKF row), or at its start as
    # Eq. 3.23 / 5.28 print it (the thesis presets): only the sign of a T^2/2 differs
    for where, sign in (('end', -1.0), ('start', 1.0)):
        model = _model(**{'filter.odometer_interval_state': where})
        x = np.zeros(model.n)
        x[2], x[3] = 10.0, 0.2
        x[model.index['odo_sf_bias']] = 0.001
        N = 25.0
        h, H = model.measure('odometer', x, pulses=N, interval_s=0.5)
        expected = 10.0 * 0.5 + sign * 0.5 * 0.2 * 0.25 - 0.001 * N - 9.0e-5 * 10.0 * N
        assert h[0] == pytest.approx(expected), where
        np.testing.assert_allclose(H @ x, h)


def test_odometer_bias_terms_use_the_count_the_state_predicts_when_none_is_given():
    model = _model(**{'filter.odometer_interval_state': 'end'})
    x = np.zeros(model.n)
    x[2], x[3] = 10.0, 0.2
    x[model.index['odo_sf_bias']] = 0.001
    h, _ = model.measure('odometer', x, pulses=None, interval_s=0.5)
    predicted = (10.0 * 0.5 - 0.5 * 0.2 * 0.25) / 0.20      # (V T - a T^2/2) / S_o
    h_counted, _ = model.measure('odometer', x, pulses=predicted, interval_s=0.5)
    assert h[0] == pytest.approx(h_counted[0], rel=1e-12)
    h_other, _ = model.measure('odometer', x, pulses=predicted + 1.0, interval_s=0.5)
    assert h_other[0] != pytest.approx(h[0], rel=1e-9)


def test_speed_measurement_jacobian_matches_its_function():
    model = _model()
    x = np.zeros(model.n)
    x[2] = 8.0
    x[model.index['odo_sf_bias']] = 0.002
    _, H = model.measure('speed', x)
    for i in (2, model.index['odo_sf_bias']):
        e = np.zeros(model.n)
        e[i] = 1e-6
        num = (model.measure('speed', x + e)[0] - model.measure('speed', x - e)[0]) / 2e-6
        assert H[0, i] == pytest.approx(num[0], rel=1e-6)


def test_heading_measurement_adds_the_compass_bias():
    model = _model(**{'compass.enabled': True})
    x = np.zeros(model.n)
    x[4], x[model.index['compass_bias']] = 0.3, 0.05
    assert model.measure('compass', x)[0][0] == pytest.approx(0.35)


def test_cross_track_covariance_is_tight_across_and_loose_along_the_road():
    R = cross_track_covariance(np.pi / 2, 1.0, 100.0)   # a road due East
    np.testing.assert_allclose(R, [[100.0**2, 0.0], [0.0, 1.0]], atol=1e-9)


def test_state_indices_name_the_kinematic_states_in_order():
    assert [s.name.lower() for s in State] == [n.lower() for n in KINEMATIC_STATES]
    assert _model().names[:len(State)] == KINEMATIC_STATES
    assert list(range(8))[POSITION] == [State.PX, State.PY]


def test_linearize_gives_per_step_matrices_about_a_straight_nominal():
    cfg = load_config('sa-on', overrides={'compass.enabled': True})
    lin = linearize(NominalTrajectory.straight(10.0, 0.5, 10.0), cfg)
    n = len(lin.names)
    assert lin.Phi_f.shape == (20, n, n) and lin.H_f['gps'].shape == (21, 2, n)
    np.testing.assert_allclose(lin.xbar_f[:, 1], np.arange(21) * 5.0)
    # Eq. 5.3: a heading perturbation moves x by V T per step on a road due North
    assert lin.Phi_f[0][0, lin.index['theta']] == pytest.approx(5.0)
    # Eq. 5.30 on a road due North measures x
    np.testing.assert_allclose(lin.H_f['map_cross_track'][0][0, :2], [1.0, 0.0], atol=1e-15)
    # Eq. 5.28 with N = V T / S_o = 25 pulses
    assert lin.H_f['odometer'][0][0, lin.index['odo_sf_bias']] == pytest.approx(-25.0)
    assert lin.R_f['odometer'][0, 0] == pytest.approx((0.2 / 3) ** 2)
    # Table A.3's 4.71e-4 rad/s read as a spectral density: (4.71e-4)^2 / T per sample
    assert lin.Psi_f == pytest.approx(4.71e-4**2 / 0.5, rel=1e-5)


def test_linearize_rejects_a_nominal_that_goes_back_in_time():
    cfg = load_config()
    nom = NominalTrajectory(np.array([0.0, 1.0, 0.5]), np.ones(3), np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match='strictly increasing'):
        linearize(nom, cfg)


def test_phase_quantization_model_adds_the_pulse_phase_with_the_variance_of_one_phase():
    model = _model(**{'filter.odometer_quantization_model': 'phase'})
    i = model.index['odo_phase']
    S_o = 0.20
    assert model.initial_covariance()[i, i] == pytest.approx(S_o**2 / 12.0)
    assert model.default_R('odometer')[0, 0] == pytest.approx(S_o**2 / 12.0)
    Phi, Q, _ = model.transition(np.zeros(model.n), 0.0, 0.5)
    assert Phi[i, i] == 1.0 and Q[i, i] == 0.0            # constant between counts
    assert 'odo_phase' not in _model().names              # white (Eq. 5.28) by default


def test_phase_model_distance_adds_the_previous_phase_to_eq_5_28():
    white = _model()
    phase = _model(**{'filter.odometer_quantization_model': 'phase'})
    x = np.zeros(phase.n)
    x[2] = 10.0
    x[phase.index['odo_phase']] = 0.03
    h, H = phase.measure('odometer', x, pulses=25.0, interval_s=0.5)
    h_white, _ = white.measure('odometer', x[:white.n], pulses=25.0, interval_s=0.5)
    assert h[0] == pytest.approx(h_white[0] + 0.03)
    np.testing.assert_allclose(H @ x, h)


def test_phase_after_count_is_the_phase_the_count_implies():
    model = _model(**{'filter.odometer_quantization_model': 'phase'})
    x = np.zeros(model.n)
    x[2] = 10.0
    x[model.index['odo_phase']] = 0.03                    # d_k-1
    z = 4.95                                              # counted S_o N
    i, row, offset = model.phase_after_count(x, z, pulses=25.0, interval_s=0.5)
    h, _ = model.measure('odometer', x, pulses=25.0, interval_s=0.5)
    assert i == model.index['odo_phase']
    assert row @ x + offset == pytest.approx(h[0] - z)    # z = h - d_k  =>  d_k = h - z


def test_linearize_carries_the_pulse_phase_of_the_phase_model():
    cfg = load_config('sa-on', overrides={'filter.odometer_quantization_model': 'phase'})
    lin = linearize(NominalTrajectory.straight(10.0, 0.5, 10.0), cfg)
    i = lin.index['odo_phase']
    assert lin.H_f['odometer'][3][0, i] == 1.0             # + d_k-1
    assert lin.R_f['odometer'][0, 0] == pytest.approx(0.2**2 / 12.0)
    assert lin.Phi_f[0][i, i] == 1.0 and lin.Q_f[0][i, i] == 0.0
