"""100 seeded simulator runs of the three baselines `sa-on`, `sa-off`, `dgps` through
the budget's linearized filter and the EKF, sample RMS against the budget's predicted
RMS at steady state (1299.5 s, the last step before the 1300 s outage) and at the end of
the outage (1500 s), in every cell (issue 4; issue 16: the simulator and the budget model
the same odometer).

Tolerance: per cell the two-sided chi-square interval of ``montecarlo.chi2_interval``
(100 runs: ``s / sigma`` in [0.774, 1.238]) at false-alarm probability 1e-3; the runs are
seeded, so the outcome is fixed, and over the 24 cells of a preset the chance that a
correct model fails any by chance is below 2.4 % (Bonferroni). The presets run at their
full length: the outage starts at 1300 s, and the slow states (odometer scale factor, tau
1800 s; the DGPS slow bias, 10800 s) have not settled by then, which the budget models.

The odometer: the thesis presets' budget models quantization as Table A.6's white
``S_o/3`` per interval; the simulator counts pulses from a shaft, whose error at exactly
10 m/s is a slow sawtooth. By default (``odometer='model'``) both filters read the
shaft's continuous phase plus the budget's own quantization model drawn per seed, so
simulator and budget are the same model and every cell is expected to pass. The
diagnostics stay: with the simulator's counted pulses (``'counted'``) the speed error at
the end of the outage is below the prediction (the sawtooth averages better than white
noise) and the DGPS scale-factor bias fails low (counted pulses telescope), and with
quantization removed from both (``'unquantized'``) every cell agrees again.
The phase-model filter (``filter.odometer_quantization_model: phase``) is checked
against its budget with lvnav's exact quantization and the counted pulses (the EKF's
phase model needs whole pulses): every cell but speed at the end of the outage.

Run time: the EKF (about 1.7 s a run against 0.07 s for the simulator and the linearized
filter) is 95 % of it, so `make test` runs the EKF on one preset of each check (sa-off
for the thesis models, dgps for the phase model) and the linearized filter, the budget's
own filter, on every preset: about 4 min wall with 2 processes on this 2-core machine
(all presets with both filters took 13.7 min under load). The EKF on the others:
`lvnav montecarlo --preset P --runs 100` (72 of 72 cells pass, docs/validation.md).
"""

import pytest

from lvnav_fusion.montecarlo import budget_check as mc

pytestmark = pytest.mark.slow

RUNS = 100
TIMES = [1299.5, 1500.0]
STATES = ('cross_track', 'along_track', 'heading', 'gyro_bias', 'odometer_scale_factor_bias')
ALL = (*STATES, 'speed')


def _filters(preset, ekf_preset):
    return mc.FILTERS if preset == ekf_preset else ('linearized',)


@pytest.fixture(scope='module', params=['sa-on', 'sa-off', 'dgps'])
def result(request):
    return mc.compare(request.param, RUNS, at=TIMES, processes=2,
                      filters=_filters(request.param, 'sa-off'))


def _cells(res, filt, states):
    return [c for c in res['cells'] if c['filter'] == filt and c['state'] in states]


def _failures(cells):
    return [(c['state'], c['time_s'], round(c['ratio'], 3)) for c in cells if not c['pass']]


def test_every_cell_matches_the_budget(result):
    for filt in _filters(result['preset'], 'sa-off'):
        cells = _cells(result, filt, ALL)
        assert len(cells) == 12 and all(c['n'] == RUNS for c in cells), filt
        assert not _failures(cells), filt


def test_along_track_is_unbiased_in_both_filters(result):
    for filt in _filters(result['preset'], 'sa-off'):
        for c in _cells(result, filt, ('along_track',)):
            # mean error within 3 standard errors of a mean of RUNS runs
            assert abs(c['sample_mean']) < 3 * c['sample_rms'] / RUNS**0.5, (filt, c)


@pytest.fixture(scope='module', params=['sa-off', 'dgps'])
def counted(request):
    return mc.compare(request.param, RUNS, at=TIMES, processes=2, filters=('linearized',),
                      odometer='counted')


def test_counted_pulses_are_not_the_thesis_quantization_model(counted):
    # The simulator's sawtooth at exactly 25 pulses per interval is averaged better by
    # the filter than Table A.6's white noise: speed at the end of the outage is lower
    # than predicted (ratios 0.79-0.80 here, inside the interval's edge), and with DGPS
    # the scale-factor bias at steady state fails low: a third of the white model's
    # prediction there is quantization that counted pulses (telescoping) do not have.
    (end,) = [c for c in _cells(counted, 'linearized', ('speed',)) if c['time_s'] == 1500.0]
    assert end['ratio'] < 0.85, end
    assert not _failures(_cells(counted, 'linearized', ('cross_track', 'heading', 'gyro_bias')))
    if counted['preset'] == 'dgps':
        (sf,) = [c for c in _cells(counted, 'linearized', ('odometer_scale_factor_bias',))
                 if c['time_s'] == 1299.5]
        assert sf['sample_rms'] < sf['interval'][0], sf


@pytest.fixture(scope='module', params=['sa-off', 'dgps'])
def unquantized(request):
    return mc.compare(request.param, RUNS, at=TIMES, processes=2, filters=('linearized',),
                      odometer='unquantized')


def test_speed_matches_the_budget_once_quantization_is_removed_from_both(unquantized):
    assert not _failures(_cells(unquantized, 'linearized', ALL))


@pytest.fixture(scope='module', params=['sa-off', 'dgps'])
def phase_filter(request):
    return mc.compare(request.param, RUNS, at=TIMES, processes=2, odometer='counted',
                      filters=_filters(request.param, 'dgps'),
                      overrides={'filter.odometer_quantization_model': 'phase',
                                 'analysis.odometer_quantization': 'exact',
                                 'filter.odometer_interval_state': 'end'})   # lvnav's row


def test_phase_filter_matches_its_budget_but_speed_at_the_outage_end(phase_filter):
    # The budget, the linearized filter and the EKF all carry the pulse phase
    # (sensitivity.Step.substitute): everything agrees, speed at steady state too; speed
    # at 1500 s keeps the sawtooth deviation of the counted pulses.
    for filt in _filters(phase_filter['preset'], 'dgps'):
        cells = [c for c in _cells(phase_filter, filt, ALL)
                 if not (c['state'] == 'speed' and c['time_s'] == 1500.0)]
        assert len(cells) == 11 and not _failures(cells), filt
        (end,) = [c for c in _cells(phase_filter, filt, ('speed',)) if c['time_s'] == 1500.0]
        assert end['sample_rms'] < end['interval'][0], end
