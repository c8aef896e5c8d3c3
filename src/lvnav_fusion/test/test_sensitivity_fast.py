"""The structured propagation (``sensitivity.run``) against the literal one-source-at-a-time
recursion (``sensitivity.run_naive``, Eq. 2.27-2.30 in full, the benchmark's baseline).

Budgets are compared relative to the state's mean square at the same instant: a source's
contribution is right to 1e-9 of the budget it belongs to (a contribution that is itself
1e-12 of its state's error is rounding of the larger terms, in either computation).
"""

import numpy as np
import pytest
from test_sensitivity import _problem, _pulse_phase_problem, _random_spd

from lvnav_fusion.analysis.budget import build_system
from lvnav_fusion.analysis.sensitivity import (
    ErrorSource,
    SensitivityProblem,
    Step,
    _filter_gain,
    _inv_small,
    _signed_factors,
    run,
    run_naive,
)

#: Short versions of the presets (the same models, minutes instead of 25).
SHORT = {'run.duration_s': 120.0, 'gps.outages': [[80.0, 120.0]]}
PRESETS = {
    'sa-on': SHORT,
    'sa-off': SHORT,
    'dgps': SHORT,
    'gps-heading': {**SHORT, 'gps_heading.available_during_outage': True},
    'compass-8deg': SHORT,
    'sa-off phase model': {**SHORT, 'filter.odometer_quantization_model': 'phase',
                           'analysis.odometer_quantization': 'exact'},
    'map-lane-change': {'run.duration_s': 200.0},
}


def assert_budget_close(got: np.ndarray, want: np.ndarray, total: np.ndarray,
                        rtol: float = 1e-9) -> None:
    """``got`` and ``want`` (K x S x s contributions) agree to ``rtol`` of ``total`` (K x s)."""
    excess = np.abs(got - want) - rtol * np.abs(total)[:, None, :]
    k, i, o = np.unravel_index(np.argmax(excess), excess.shape)
    assert excess.max() <= 0.0, (
        f'step {k}, source {i}, output {o}: {got[k, i, o]!r} vs {want[k, i, o]!r} '
        f'(total {total[k, o]!r})')


@pytest.mark.parametrize('preset', PRESETS)
def test_structured_run_equals_the_literal_recursion_for_a_preset(preset):
    name = preset.split()[0]
    problem = build_system(name, PRESETS[preset]).problem
    res = run(problem)
    assert_budget_close(res.contributions, run_naive(problem), res.total)
    assert_budget_close(res.contributions.sum(axis=1, keepdims=True), res.total[:, None, :],
                        res.total)


@pytest.mark.parametrize('seed', [1, 3, 5])
@pytest.mark.parametrize('deterministic', [False, True])
def test_structured_run_equals_the_literal_recursion_for_random_systems(seed, deterministic):
    # outages, a half-rate measurement, split (not positive) Q terms, an input
    problem = _problem(seed=seed, deterministic=deterministic)
    res = run(problem)
    assert_budget_close(res.contributions, run_naive(problem), res.total)


def test_structured_run_equals_the_literal_recursion_with_a_substituted_state():
    problem = _pulse_phase_problem()
    res = run(problem)
    assert_budget_close(res.contributions, run_naive(problem), res.total)


def test_steps_with_equal_matrices_are_one_distinct_step():
    # the builder makes a new Step for every step whose dz or xi_u is set; equal matrices
    # must give the same numbers as one shared Step (no mean terms here: both zero)
    shared = _problem(seed=2)
    fresh = SensitivityProblem(
        sources=shared.sources, P_r0=shared.P_r0, P_f0=shared.P_f0,
        steps=[Step(**{k: (np.array(v) if isinstance(v, np.ndarray) else v)
                       for k, v in st.__dict__.items()}) for st in shared.steps],
        times=shared.times, output_names=shared.output_names)
    a, b = run(shared), run(fresh)
    np.testing.assert_array_equal(a.contributions, b.contributions)
    np.testing.assert_array_equal(a.total, b.total)


def test_signed_factors_rebuild_each_matrix_even_when_it_is_not_a_covariance():
    mats = np.zeros((3, 4, 4))
    mats[0, 1, 1] = 2.0
    mats[1, 0, 2] = mats[1, 2, 0] = 0.5          # an off-diagonal split term
    mats[2, 2:, 2:] = [[1.0, 0.3], [0.3, 0.5]]
    L, to_src = _signed_factors(mats)
    rebuilt = np.einsum('dj,ej,ji->ide', L, L, to_src)
    np.testing.assert_allclose(rebuilt, mats, atol=1e-15)
    assert sorted(np.sign(to_src[to_src != 0])) == [-1.0, 1.0, 1.0, 1.0, 1.0]


@pytest.mark.parametrize('p', [1, 2, 3, 4])
def test_small_inverse_is_the_inverse(p):
    rng = np.random.default_rng(p)
    a = rng.normal(size=(p, p))
    S = a @ a.T + 0.5 * np.eye(p)
    np.testing.assert_allclose(_inv_small(S) @ S, np.eye(p), atol=1e-13)


@pytest.mark.parametrize('p', [1, 2, 3, 4, 6])
def test_compiled_small_inverse_is_the_inverse(p):
    # closed forms up to 3 x 3, Gauss-Jordan with pivoting beyond (a zero leading pivot)
    from lvnav_fusion.analysis.sensitivity import kernels

    rng = np.random.default_rng(p)
    a = rng.normal(size=(p, p))
    S = a @ a.T + 0.5 * np.eye(p)
    if p > 3:
        S[0, 0] = 0.0
    out = np.empty((p, p))
    kernels._inv_small(S, p, out)
    np.testing.assert_allclose(out @ S, np.eye(p), atol=1e-12)


def _five_rows(seed: int = 2, steps: int = 40) -> SensitivityProblem:
    """Five measurement rows at once (the compiled filter pass's Gauss-Jordan inverse),
    four at odd steps; one source per kind and per measurement row."""
    rng = np.random.default_rng(seed)
    n, m, p, j, s = 5, 4, 5, 1, 3
    Phi_r = np.eye(n) + 0.05 * rng.normal(size=(n, n))
    H_r = rng.normal(size=(p, n))
    r = rng.uniform(0.1, 0.5, p)
    base = dict(Phi_r=Phi_r, Q_r=_random_spd(rng, n, 0.05)[None], H_r=H_r,
                R_r=np.array([np.diag(np.eye(p)[i] * r[i]) for i in range(p)]),
                C_r=np.eye(n)[:s], Phi_f=Phi_r[:m, :m] + 0.02 * rng.normal(size=(m, m)),
                Q_f=_random_spd(rng, m, 0.05), H_f=H_r[:, :m] + 0.1 * rng.normal(size=(p, m)),
                R_f=np.diag(r * 1.5), C_f=np.eye(m)[:s], B=rng.normal(size=(m, j)),
                Gamma=0.1 * rng.normal(size=(j, n)), Psi=np.array([[[0.01]]]))
    all_rows, four = Step(**base), Step(**base, measured=np.array([1, 1, 0, 1, 1], bool))
    sources = ([ErrorSource('P0', 'P0', 'P0'), ErrorSource('Q', 'Q', 'Q')]
               + [ErrorSource(f'R{i}', 'R', 'R') for i in range(p)]
               + [ErrorSource('psi', 'Psi', 'Psi')])
    return SensitivityProblem(
        sources=sources, P_r0=_random_spd(rng, n, 1.0)[None], P_f0=np.eye(m),
        steps=[all_rows if k % 2 == 0 else four for k in range(steps)],
        times=np.arange(steps, dtype=float), output_names=['a', 'b', 'c'])


def test_structured_run_equals_the_literal_recursion_with_five_measured_rows():
    problem = _five_rows()
    res = run(problem)
    assert_budget_close(res.contributions, run_naive(problem), res.total)
    Pf, own = problem.P_f0, []
    for st in problem.steps:            # the filter's own covariance, Joseph form
        mask = np.ones(5, bool) if st.measured is None else st.measured
        _, Pf = _filter_gain(Pf, st.H_f[mask], st.R_f[np.ix_(mask, mask)])
        own.append(np.diag(st.C_f @ Pf @ st.C_f.T))
        Pf = st.Phi_f @ Pf @ st.Phi_f.T + st.Q_f
    np.testing.assert_allclose(res.filter_mean_square, own, rtol=1e-10)
