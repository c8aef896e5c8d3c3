"""The EKF's compiled kernels (issue 15): against Python floats and the textbook products,
the cases the filter's own sensors do not reach (3-D, singular, overflow), and the disk
cache under two processes compiling at once."""

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from lvnav_fusion.estimator import ekf_kernels
from lvnav_fusion.estimator.ekf_kernels import FUSED, GATED, NUMERICAL
from lvnav_fusion.estimator.filter_model import FilterModel
from lvnav_fusion.estimator.innovation import nis
from lvnav_sim.config import load_config
from lvnav_sim.frames import wrap_angle

_LINEAR = np.zeros(0)
_NONE = np.zeros(0, np.int64)


def gated_update(x, P, H, R, z, h, angular, threshold, consider):
    """The kernel with its output arrays made here: ``(code, nis, y, S, K, x, P)``, the
    inputs for ``x``/``P`` unless fused."""
    n, m = len(x), len(z)
    ysk, xp = np.full((1 + m + n, m), np.nan), np.empty((n + 1, n))
    ysk[m + 1:] = 0.0
    code, value = ekf_kernels.gated_update(x, P, H, R, z, h, angular, threshold, consider,
                                           ysk, xp)
    out = ysk[0], ysk[1:m + 1], ysk[m + 1:], xp[0], xp[1:]
    return (code, value, *out[:3], *(out[3:] if code == FUSED else (x, P)))


def _python_propagate(model, x, omega_meas, dt):
    """``FilterModel.propagate`` as it was before the kernel (Python floats; Eq. 5.3-5.16)."""
    out = np.asarray(x, dtype=float).tolist()
    V, a, th = out[2], out[3], out[4]
    tau = model.tau_a
    em1 = math.expm1(-dt / tau)
    out[3] = a * (1.0 + em1)
    out[2] = V - a * tau * em1
    dist = V * dt + a * tau * (dt + tau * em1)
    half = 0.5 * (omega_meas - out[5]) * dt
    chord = dist * (math.sin(half) / half if abs(half) > 1e-9 else 1.0 - half * half / 6.0)
    out[0] += chord * math.sin(th + half)
    out[1] += chord * math.cos(th + half)
    out[4] = wrap_angle(th + 2.0 * half)
    for op, i, par in model._mean_ops:
        if op == 1:
            out[i] *= math.exp(-dt / par)
        elif op == 2:
            lam, xi = out[i], out[i + 1]
            e = math.exp(-par * dt)
            out[i] = e * ((1.0 + par * dt) * lam + dt * xi)
            out[i + 1] = e * (-par * par * dt * lam + (1.0 - par * dt) * xi)
    return np.array(out)


@pytest.mark.parametrize('preset', ['sa-on', 'sa-off', 'dgps'])
def test_propagate_equals_the_python_float_arithmetic_bit_for_bit(preset):
    model = FilterModel.from_config(load_config(preset, overrides={'compass.enabled': True}))
    assert {op for op, _, _ in model._mean_ops} <= {1, 2}      # no Python fallback here
    rng = np.random.default_rng(3)
    for k in range(300):
        x = rng.normal(0.0, 1.0, model.n) * rng.choice([1e-3, 1.0, 30.0], model.n)
        x[4] = rng.uniform(-np.pi, np.pi)
        omega = x[5] + (0.0 if k % 10 == 0 else rng.normal(0.0, 0.3))   # straight: half 0
        dt = float(rng.choice([1e-4, 0.02, 0.1, 1.0, 30.0]))
        assert np.array_equal(model.propagate(x, omega, dt), _python_propagate(model, x, omega, dt))


def test_a_state_of_the_wrong_size_is_refused_by_propagate():
    model = FilterModel.from_config(load_config('sa-on'))
    with pytest.raises(ValueError, match=r'state must have 11 entries, got shape \(4,\)'):
        model.propagate(np.zeros(4), 0.0, 0.1)


def test_transition_weights_equal_the_python_float_arithmetic_bit_for_bit():
    rng = np.random.default_rng(4)
    for V, th in zip(rng.normal(0.0, 20.0, 200), rng.uniform(-7.0, 7.0, 200), strict=True):
        s, c = math.sin(th), math.cos(th)
        ss, sc, cc, V2 = s * s, s * c, c * c, V * V
        expected = np.array((1.0, s, c, ss, sc, cc, V, V * s, V * c, V * ss, V * sc, V * cc,
                             V2, V2 * s, V2 * c, V2 * ss, V2 * sc, V2 * cc))
        assert np.array_equal(FilterModel.transition_weights(V, th), expected)


def _textbook(x, P, H, R, y, consider=()):
    S = H @ P @ H.T + R
    K = P @ H.T @ np.linalg.inv(S)
    K[list(consider), :] = 0.0
    A = np.eye(len(x)) - K @ H
    P_new = A @ P @ A.T + K @ R @ K.T
    x_new = x + K @ y
    x_new[4] = wrap_angle(x_new[4])
    return x_new, 0.5 * (P_new + P_new.T), S, float(y @ np.linalg.solve(S, y))


def _random_covariance(rng, n):
    L = rng.normal(0.0, 1.0, (n, n)) * rng.uniform(0.1, 3.0, n)
    return L @ L.T + 0.1 * np.eye(n)


def test_a_3d_update_with_consider_states_equals_the_textbook_products():
    """The Cholesky path (no sensor of lvnav is 3-D yet) and the consider rows."""
    rng = np.random.default_rng(7)
    n = 11
    for _ in range(20):
        x, P = rng.normal(0.0, 1.0, n), _random_covariance(rng, n)
        H = rng.normal(0.0, 1.0, (3, n)) * (rng.uniform(size=(3, n)) < 0.4)
        R = _random_covariance(rng, 3)
        z = H @ x + rng.normal(0.0, 1.0, 3)
        code, value, _, S, K, x_new, P_new = gated_update(
            x, P, H, R, z, _LINEAR, False, np.inf, np.array([5, 8]))
        ref_x, ref_P, ref_S, ref_value = _textbook(x, P, H, R, z - H @ x, consider=(5, 8))
        assert code == FUSED and value == pytest.approx(ref_value, rel=1e-12)
        np.testing.assert_allclose(S, ref_S, rtol=1e-12)
        np.testing.assert_allclose(x_new, ref_x, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(P_new, ref_P, rtol=1e-11, atol=1e-12 * np.abs(ref_P).max())
        assert np.all(K[[5, 8]] == 0.0) and x_new[5] == x[5] and x_new[8] == x[8]


@pytest.mark.parametrize('m', [1, 2, 3, 5])
def test_the_gates_nis_equals_numpys(m):
    rng = np.random.default_rng(m)
    for _ in range(20):
        S, y = _random_covariance(rng, m), rng.normal(0.0, 2.0, m)
        assert nis(y, S) == pytest.approx(float(y @ np.linalg.solve(S, y)), rel=1e-12)


def test_a_nis_of_mismatched_sizes_is_refused():
    with pytest.raises(ValueError, match='innovation covariance must be 2x2, got shape'):
        nis(np.ones(2), np.eye(3))


@pytest.mark.parametrize('m', [1, 2, 3])
def test_an_innovation_covariance_not_positive_definite_is_gated_with_infinite_nis(m):
    n = 8
    x, P = np.ones(n), np.eye(n)
    H = np.zeros((m, n))
    R = -2.0 * np.eye(m)                       # S = I - 2 I
    code, value, *_, x_new, P_new = gated_update(x, P, H + np.eye(m, n), R, np.zeros(m),
                                                 _LINEAR, False, np.inf, _NONE)
    assert code == GATED and value == np.inf and x_new is x and P_new is P


def test_an_update_that_would_overflow_is_rolled_back():
    """A finite NIS with a gain that makes K R K^T overflow: reason 'numerical'."""
    n = 6
    P = np.eye(n)
    P[0, 1] = P[1, 0] = 1e200                  # not a covariance: K[1] = 5e199
    H = np.zeros((1, n))
    H[0, 0] = 1.0
    code, value, *_, x_new, P_new = gated_update(np.zeros(n), P, H, np.eye(1), np.ones(1),
                                                 _LINEAR, False, np.inf, _NONE)
    assert code == NUMERICAL and math.isfinite(value)
    assert np.array_equal(x_new, np.zeros(n)) and P_new is P


def test_an_angular_residual_and_the_heading_are_wrapped():
    n = 6
    x = np.zeros(n)
    x[4] = np.pi - 0.01
    H = np.zeros((1, n))
    H[0, 4] = 1.0
    P = np.eye(n) * 0.01
    z = np.array([-np.pi + 0.03])              # 0.04 rad ahead, across +-pi
    code, _, y, _, _, x_new, _ = gated_update(x, P, H, np.eye(1) * 1e-4, z, _LINEAR, True,
                                              np.inf, _NONE)
    assert code == FUSED and y[0] == pytest.approx(0.04, abs=1e-12)
    assert -np.pi <= x_new[4] < -np.pi + 0.03  # moved the short way, wrapped
    _, _, y, *_ = gated_update(x, P, H, np.eye(1), z, _LINEAR, False, np.inf, _NONE)
    assert y[0] == pytest.approx(-2 * np.pi + 0.04, abs=1e-12)   # not angular: no wrap


_CHILD = """
import json, sys
import numpy as np
from lvnav_fusion.estimator import ekf_kernels
from lvnav_fusion.estimator.ekf import NavigationEKF
from lvnav_fusion.estimator.filter_model import FilterModel
from lvnav_fusion.estimator.innovation import nis
from lvnav_sim.config import load_config

model = FilterModel.from_config(load_config('sa-on', overrides={'compass.enabled': True}))
x0 = np.zeros(model.n)
x0[2] = 10.0
ekf = NavigationEKF(model, x0)
for k in range(50):
    ekf.predict(1e-3, 0.1)
    ekf.update('gps', ekf.x[:2] + 0.5)
    ekf.update('compass', [ekf.x[4] + 0.01])
kernels = ('propagate_mean', 'covariance_step', 'gated_update')
hits = {k: sum(getattr(ekf_kernels, k).stats.cache_hits.values()) for k in kernels}
misses = {k: sum(getattr(ekf_kernels, k).stats.cache_misses.values()) for k in kernels}
json.dump({'x': ekf.x.tolist(), 'P': ekf.P.tolist(), 'hits': hits, 'misses': misses},
          sys.stdout)
"""


@pytest.mark.slow
def test_two_processes_compiling_into_one_empty_cache_agree_and_a_third_loads_it(tmp_path):
    """pytest-xdist's two workers (and two nodes) start at once on a fresh clone: both
    compile and write the same cache files; neither may break, and the next process
    loads what they wrote instead of compiling."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / 'numba'))

    def start():
        return subprocess.Popen([sys.executable, '-c', _CHILD], env=env,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)

    def result(proc):
        out, err = proc.communicate(timeout=600)
        assert proc.returncode == 0, err
        return json.loads(out)

    first = [result(p) for p in (start(), start())]
    third = result(start())
    assert first[0]['x'] == first[1]['x'] == third['x']
    assert first[0]['P'] == first[1]['P'] == third['P']
    assert all(first[0]['misses'].values()) and all(first[1]['misses'].values())
    assert all(third['hits'].values()) and not any(third['misses'].values())
    assert any((tmp_path / 'numba').rglob('*.nbi'))
