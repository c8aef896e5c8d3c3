"""Closed-form discretization and the gathered rotation (issue 15: a new step cost ~450 us).

The closed forms (``estimator/discretize.py``) against the exact reference, the Van Loan
discretization computed in 50-digit decimal arithmetic (double-precision Van Loan itself
is only good to ~1e-9 relative on the short-step entries, scipy's low-order Pade); the
rotation (``estimator/transition_basis.py``) against its definition by matrix products.
"""

from decimal import Decimal, localcontext

import numpy as np
import pytest

from lvnav_fusion.estimator.discretize import discretize_block, kinematic_discrete, leaf_discrete
from lvnav_fusion.estimator.filter_model import FilterModel
from lvnav_fusion.estimator.transition_basis import CACHE_SIZE
from lvnav_sim.config import load_config
from lvnav_sim.processes import (
    FirstOrderGaussMarkov,
    RandomConstant,
    RandomWalk,
    SecondOrderGaussMarkov,
    StackedProcess,
)

_DTS = np.geomspace(1e-4, 2.0, 12)
_RTOL = 1e-12


def _expm(A):
    """``exp(A)`` of a square list-of-lists of Decimals: Taylor series after scaling by
    ``2^-s`` (norm below 1/2, 60 terms), then ``s`` squarings."""
    n = len(A)
    norm = max(sum(abs(v) for v in row) for row in A)
    s = 0
    while norm > Decimal('0.5'):
        norm /= 2
        s += 1
    A = [[v / 2**s for v in row] for row in A]

    def mul(X, Y):
        return [[sum((X[i][k] * Y[k][j] for k in range(n) if X[i][k]), Decimal(0))
                 for j in range(n)] for i in range(n)]

    E = [[Decimal(int(i == j)) for j in range(n)] for i in range(n)]
    term = [row[:] for row in E]
    for k in range(1, 60):
        term = [[v / k for v in row] for row in mul(term, A)]
        E = [[e + t for e, t in zip(er, tr, strict=True)] for er, tr in zip(E, term, strict=True)]
    for _ in range(s):
        E = mul(E, E)
    return E


def _van_loan(F, W, dt, input_col=None):
    """Exact ``(Phi, Q[, B])`` of ``x' = F x + w`` (``E[w w^T] = W``) over ``dt`` by Van
    Loan's matrix exponential, in 50 digits: ``exp([[F, W], [0, -F^T]] dt) = [[Phi, Q
    Phi^-T], [0, Phi^-T]]``; ``B = int_0^dt exp(F u) du input_col`` from ``exp([[F, b],
    [0, 0]] dt)``."""
    n = F.shape[0]
    with localcontext() as ctx:
        ctx.prec = 50
        d = Decimal(repr(float(dt)))
        A = np.zeros((2 * n, 2 * n))
        A[:n, :n], A[:n, n:], A[n:, n:] = F, W, -F.T
        E = _expm([[Decimal(repr(float(v))) * d for v in row] for row in A])
        Phi = [row[:n] for row in E[:n]]
        Q = [[sum((E[i][n + k] * Phi[j][k] for k in range(n)), Decimal(0))
              for j in range(n)] for i in range(n)]
        out = [np.array(Phi, dtype=float), np.array(Q, dtype=float)]
        if input_col is not None:
            A = np.zeros((n + 1, n + 1))
            A[:n, :n], A[:n, n] = F, input_col
            E = _expm([[Decimal(repr(float(v))) * d for v in row] for row in A])
            out.append(np.array([row[n] for row in E[:n]], dtype=float))
    return out


def _assert_relative(got, ref, what):
    """Every entry within ``_RTOL`` of the reference's, zeros exactly zero."""
    got, ref = np.asarray(got, dtype=float), np.asarray(ref, dtype=float)
    nz = ref != 0.0
    assert np.array_equal(got[~nz], np.zeros((~nz).sum())), f'{what}: non-zero where 0'
    rel = np.abs(got[nz] - ref[nz]) / np.abs(ref[nz])
    assert rel.max(initial=0.0) <= _RTOL, f'{what}: relative error {rel.max():.2e}'


@pytest.mark.parametrize('tau_a', [3.0, 0.5, 0.05])   # the presets' (Table A.2); x >= 1 too
def test_kinematic_block_equals_the_exact_van_loan(tau_a):
    qa, qb, V = 1.0, 2.0821e-11, 7.0                    # Table A.1's psds, a speed
    F = np.zeros((6, 6))                                # local frame (s, c, V, a, theta, b)
    F[0, 2], F[1, 4], F[2, 3], F[3, 3], F[4, 5] = 1.0, V, 1.0, -1.0 / tau_a, -1.0
    W = np.diag([0.0, 0.0, 0.0, qa, 0.0, qb])
    for dt in _DTS:
        kd = kinematic_discrete(float(dt), tau_a, np.sqrt(qa), np.sqrt(qb))
        Phi, Q, B = _van_loan(F, W, dt, input_col=np.eye(6)[4])
        what = f'tau_a {tau_a}, dt {dt:.3g}'
        _assert_relative(kd.P0 + V * kd.P1, Phi, f'Phi, {what}')
        _assert_relative(kd.Q0 + V * kd.Q1 + V * V * kd.Q2, Q, f'Q, {what}')
        _assert_relative(kd.b0 + V * kd.b1, B, f'B, {what}')


def test_the_gyro_input_noise_is_g_b_b_transposed():
    g, dt, V = 3.7e-6, 0.093, 11.0
    bare = kinematic_discrete(dt, 3.0, 1.0, 1e-5)
    noisy = kinematic_discrete(dt, 3.0, 1.0, 1e-5, gyro_variance=g)
    B = bare.b0 + V * bare.b1
    extra = (noisy.Q0 + V * noisy.Q1 + V * V * noisy.Q2) - (bare.Q0 + V * bare.Q1
                                                             + V * V * bare.Q2)
    np.testing.assert_allclose(extra, g * np.outer(B, B), rtol=1e-12, atol=1e-30)


_LEAVES = [RandomWalk(psd=3.046e-6), RandomConstant(variance=0.01),
           *(FirstOrderGaussMarkov(tau_s=t, psd=8.4e-4) for t in (1800.0, 321.0, 10800.0,
                                                                 60.0, 600.0, 0.2)),
           *(SecondOrderGaussMarkov(beta_1_s=b, psd=7.63e-3) for b in (0.0165, 0.715))]


@pytest.mark.parametrize('proc', _LEAVES, ids=lambda p: f'{type(p).__name__}')
def test_error_blocks_equal_the_exact_van_loan(proc):
    """The presets' time constants (Table A.2, A.5) and a short one, so that both the
    series and the written form are reached."""
    m = proc.n_states
    for dt in _DTS:
        phi, q = leaf_discrete(proc, float(dt))
        Phi, Q = _van_loan(proc.F, proc.G @ proc.G.T, dt)
        _assert_relative(np.reshape(phi, (m, m)), Phi, f'Phi {proc}, dt {dt:.3g}')
        _assert_relative(np.reshape(q, (m, m)), Q, f'Q {proc}, dt {dt:.3g}')


def test_a_stacked_block_is_its_parts_side_by_side():
    lam, xi = FirstOrderGaussMarkov(tau_s=60.0, psd=3.33e-6), FirstOrderGaussMarkov(
        tau_s=600.0, psd=8.33e-8)
    Phi, Q = discretize_block(StackedProcess(parts=(lam, xi)), 0.37)
    for i, part in enumerate((lam, xi)):
        phi, q = leaf_discrete(part, 0.37)
        assert Phi[i, i] == phi[0] and Q[i, i] == q[0]
    assert Phi[0, 1] == Phi[1, 0] == Q[0, 1] == Q[1, 0] == 0.0


def _matmul_basis(P0, P1, Q0, Q1, Q2, b0, b1):
    """The rotation bases by their definition, ``T~ M T~`` expanded in matrix products
    (``transition_basis`` module docstring)."""
    n = P0.shape[0]
    D, E1, E2 = np.eye(n), np.zeros((n, n)), np.zeros((n, n))
    D[0, 0] = D[1, 1] = 0.0
    E1[0, 0], E1[1, 1] = 1.0, -1.0
    E2[0, 1] = E2[1, 0] = 1.0

    def terms(M):
        return [D @ M @ D, E1 @ M @ D + D @ M @ E1, E2 @ M @ D + D @ M @ E2,
                E1 @ M @ E1, E1 @ M @ E2 + E2 @ M @ E1, E2 @ M @ E2]

    return (np.array([t.reshape(-1) for M in (P0, P1) for t in terms(M)]),
            np.array([t.reshape(-1) for M in (Q0, Q1, Q2) for t in terms(M)]),
            np.array([D @ b0, E1 @ b0, E2 @ b0, D @ b1, E1 @ b1, E2 @ b1]))


@pytest.mark.parametrize('preset,overrides', [
    ('sa-on', {}), ('dgps', {'compass.enabled': True}),
    ('dgps-odometer-1cm', {'filter.odometer_quantization_model': 'phase'}),
    ('gps-heading', {})])
def test_rotation_equals_the_matrix_products_bit_for_bit(preset, overrides):
    model = FilterModel.from_config(load_config(preset, overrides=overrides))
    basis = model._basis
    rng = np.random.default_rng(7)
    dense = rng.normal(size=(5, model.n, model.n)), rng.normal(size=(2, model.n))
    for got, ref in zip(basis.rotate(*dense), _matmul_basis(*dense[0], *dense[1]),
                        strict=True):
        assert np.array_equal(got, ref)                   # any matrices, not only ours
    for dt in (1e-4, 0.0993, 0.1, 2.0):
        ref = _matmul_basis(*model._error_discrete(dt))
        for got, want in zip(model._rotation_basis(dt), ref, strict=True):
            assert np.array_equal(got, want), f'{preset}, dt {dt}'


def test_jittered_steps_equal_the_same_steps_one_at_a_time_and_keep_a_bounded_cache():
    """Every jittered step is a new float: each is computed (not a neighbour's), and
    only the last CACHE_SIZE are kept (the per-dt cache held up to 4096 entries, ~70 MB)."""
    model = FilterModel.from_config(load_config('sa-on'))
    x = np.zeros(model.n)
    x[2], x[4] = 12.0, 0.6
    dts = 0.1 * (1.0 + 0.01 * np.random.default_rng(3).uniform(-1.0, 1.0, 3 * CACHE_SIZE))
    got = [model.transition(x, 2e-3, float(dt)) for dt in dts]
    assert len(model._basis._cache) <= CACHE_SIZE
    for dt, (Phi, Q, B) in zip(dts[::37], got[::37], strict=True):
        fresh = FilterModel.from_config(load_config('sa-on'))
        for a, b in zip((Phi, Q, B), fresh.transition(x, 2e-3, float(dt)), strict=True):
            assert np.array_equal(a, b)
