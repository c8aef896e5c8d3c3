"""Issue 4 acceptance: 100 seeded simulator runs of the baselines `sa-off` and `dgps`
through the budget's linearized filter and the EKF, sample RMS against the budget's
predicted RMS at steady state (1299.5 s, the last step before the 1300 s outage) and at
the end of the outage (1500 s).

Tolerance: per cell the two-sided chi-square interval of ``montecarlo.chi2_interval``
(100 runs: ``s / sigma`` in [0.774, 1.238]) at false-alarm probability 1e-3; the runs are
seeded, so the outcome is fixed, and over the 20 cells one test checks, the chance that a
correct model fails any by chance is below 2 % (Bonferroni). The presets run at their full
length: the outage starts at 1300 s, and the slow states (odometer scale factor, tau
1800 s; the DGPS slow bias, 10800 s) have not settled by then, which the budget models
(its filter starts from ``filter.initial.*``, the reference stationary), so the
comparison holds at any time but the issue's times need the 1500 s run.

Known deviations, each with its own test and the reason (docs/validation.md, section
"Monte Carlo cross-check"):
- speed: the simulator's pulse counting at exactly 10 m/s is a slow sawtooth, not the
  budget's independent-phase quantization, and the speed error is mostly quantization;
  with the quantization removed from both (the shaft's continuous phase in, the
  quantization group out of the prediction) speed agrees;
- (fixed) EKF along-track with SA off was biased (mean -3.1 m at 1299.5 s, -5.5 m at
  1500 s, ratio 1.37) while the EKF evaluated the bias terms of Eq. 5.28 with the counted
  pulses N, whose quantization error is the innovation's own noise; with the smoothed
  pulse rate of earlier intervals as N (``fusion.PULSE_RATE_WEIGHT``) the mean is within
  a standard error and the cell passes: a test below keeps it so.
- with the phase-model filter (`filter.odometer_quantization_model: phase`) the budget,
  the linearized filter and the EKF carry the pulse phase; every cell passes but speed
  at the end of the outage (the same sawtooth deviation).
Run time: 5.7 CPU-minutes, 10 min wall with 2 processes on the shared, loaded 2-core
machine (the EKF, about 1.7 s a run, dominates; the simulator and the linearized filter
take 0.02 and 0.05 s).
"""

import pytest

from lvnav_fusion import montecarlo as mc

pytestmark = pytest.mark.slow

RUNS = 100
TIMES = [1299.5, 1500.0]
STATES = ('cross_track', 'along_track', 'heading', 'gyro_bias', 'odometer_scale_factor_bias')


@pytest.fixture(scope='module', params=['sa-off', 'dgps'])
def result(request):
    return mc.compare(request.param, RUNS, at=TIMES, processes=2)


@pytest.fixture(scope='module', params=['sa-off', 'dgps'])
def unquantized(request):
    return mc.compare(request.param, RUNS, at=TIMES, processes=2, filters=('linearized',),
                      odometer='unquantized')


def _cells(res, filt, states):
    return [c for c in res['cells'] if c['filter'] == filt and c['state'] in states]


def _failures(cells):
    return [(c['state'], c['time_s'], round(c['ratio'], 3)) for c in cells if not c['pass']]


def test_linearized_filter_matches_the_budget_in_position_heading_and_biases(result):
    cells = _cells(result, 'linearized', STATES)
    assert len(cells) == 10 and all(c['n'] == RUNS for c in cells)
    assert not _failures(cells)


def test_ekf_matches_the_budget_in_position_heading_and_biases(result):
    assert not _failures(_cells(result, 'ekf', STATES))


def test_ekf_along_track_is_unbiased_like_the_linearized_filter(result):
    for filt in mc.FILTERS:
        for c in _cells(result, filt, ('along_track',)):
            # mean error within 3 standard errors of a mean of RUNS runs
            assert abs(c['sample_mean']) < 3 * c['sample_rms'] / RUNS**0.5, (filt, c)


def test_speed_at_constant_10_m_s_is_better_than_the_budgets_quantization_model(result):
    # The budget's speed error is ~98 % quantization with independent pulse phases; the
    # simulator at exactly 25 pulses per interval gives a slow sawtooth that the filter
    # averages better. At the end of the outage the sample RMS is below the interval.
    for filt in mc.FILTERS:
        (end,) = [c for c in _cells(result, filt, ('speed',)) if c['time_s'] == 1500.0]
        assert end['sample_rms'] < end['interval'][0], end


def test_speed_matches_the_budget_once_quantization_is_removed_from_both(unquantized):
    assert not _failures(_cells(unquantized, 'linearized', (*STATES, 'speed')))


@pytest.fixture(scope='module', params=['sa-off', 'dgps'])
def phase_filter(request):
    return mc.compare(request.param, RUNS, at=TIMES, processes=2,
                      overrides={'filter.odometer_quantization_model': 'phase'})


def test_phase_filter_matches_its_budget_but_speed_at_the_outage_end(phase_filter):
    # The budget, the linearized filter and the EKF all carry the pulse phase
    # (sensitivity.Step.substitute): everything agrees, speed at steady state too; speed
    # at 1500 s keeps the sawtooth deviation of the test above.
    for filt in mc.FILTERS:
        cells = [c for c in _cells(phase_filter, filt, (*STATES, 'speed'))
                 if not (c['state'] == 'speed' and c['time_s'] == 1500.0)]
        assert len(cells) == 11 and not _failures(cells), filt
        (end,) = [c for c in _cells(phase_filter, filt, ('speed',)) if c['time_s'] == 1500.0]
        assert end['sample_rms'] < end['interval'][0], end
