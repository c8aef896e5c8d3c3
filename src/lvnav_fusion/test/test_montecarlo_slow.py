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
diagnostics of the other odometer inputs and of the phase-model filter are in
test_montecarlo_slow_odometer.py (a file of its own: the test workers take one file
each, so the two halves run side by side).

Run time: both filters are vectorized over the runs (``montecarlo.batch_fusion``, the
linearized filter's ``linearized_runs``), so a fixture is mostly the budget, the plan and
the 100 simulations: 5-15 s with 2 processes on this 2-core machine when it is quiet,
about a minute when it is loaded, the EKF included (sa-off took 3-4 min when the EKF
looped over the runs, so it ran the EKF on sa-off only; now every preset runs both
filters, 72 of 72 cells, as docs/validation.md).
"""

import pytest

from lvnav_fusion.montecarlo import budget_check as mc

pytestmark = pytest.mark.slow

RUNS = 100
TIMES = [1299.5, 1500.0]
STATES = ('cross_track', 'along_track', 'heading', 'gyro_bias', 'odometer_scale_factor_bias')
ALL = (*STATES, 'speed')


@pytest.fixture(scope='module', params=['sa-on', 'sa-off', 'dgps'])
def result(request):
    return mc.compare(request.param, RUNS, at=TIMES, processes=2, filters=mc.FILTERS)


def test_every_cell_matches_the_budget(result):
    for filt in mc.FILTERS:
        cells = mc.select(result, filt, ALL)
        assert len(cells) == 12 and all(c['n'] == RUNS for c in cells), filt
        assert not mc.failures(cells), filt


def test_along_track_is_unbiased_in_both_filters(result):
    for filt in mc.FILTERS:
        for c in mc.select(result, filt, ('along_track',)):
            # mean error within 3 standard errors of a mean of RUNS runs
            assert abs(c['sample_mean']) < 3 * c['sample_rms'] / RUNS**0.5, (filt, c)
