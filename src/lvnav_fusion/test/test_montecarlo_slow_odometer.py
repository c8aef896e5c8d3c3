"""The odometer diagnostics of the 100-run Monte Carlo cross-check (issues 4, 16; the
cross-check itself, with the budget's own quantization model on the simulated shaft, is
test_montecarlo_slow.py; docs/validation.md, "Monte Carlo cross-check").

With the simulator's counted pulses (``odometer='counted'``) the speed error at the end
of the outage is below the prediction (the sawtooth of a shaft at exactly 10 m/s
averages better than Table A.6's white noise) and the DGPS scale-factor bias fails low
(counted pulses telescope); with quantization removed from both (``'unquantized'``)
every cell agrees again. The phase-model filter (``filter.odometer_quantization_model:
phase``) is checked against its budget with lvnav's exact quantization and the counted
pulses (the EKF's phase model needs whole pulses) and lvnav's odometer row
(``filter.odometer_interval_state: end``): every cell but speed at the end of the outage,
for both filters (the EKF ran on dgps only here before it was vectorized over the runs).

Tolerance: per cell the two-sided chi-square interval of ``montecarlo.chi2_interval``
(100 runs: ``s / sigma`` in [0.774, 1.238]) at false-alarm probability 1e-3; the runs are
seeded, so the outcome is fixed. Seeds 1-100, 1500 s runs (the outage is 1300-1500 s).
"""

import pytest

from lvnav_fusion.montecarlo import budget_check as mc

pytestmark = pytest.mark.slow

RUNS = 100
TIMES = [1299.5, 1500.0]
ALL = ('cross_track', 'along_track', 'heading', 'gyro_bias', 'odometer_scale_factor_bias',
       'speed')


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
    (end,) = [c for c in mc.select(counted, 'linearized', ('speed',)) if c['time_s'] == 1500.0]
    assert end['ratio'] < 0.85, end
    assert not mc.failures(mc.select(counted, 'linearized',
                                     ('cross_track', 'heading', 'gyro_bias')))
    if counted['preset'] == 'dgps':
        (sf,) = [c for c in mc.select(counted, 'linearized', ('odometer_scale_factor_bias',))
                 if c['time_s'] == 1299.5]
        assert sf['sample_rms'] < sf['interval'][0], sf


@pytest.fixture(scope='module', params=['sa-off', 'dgps'])
def unquantized(request):
    return mc.compare(request.param, RUNS, at=TIMES, processes=2, filters=('linearized',),
                      odometer='unquantized')


def test_speed_matches_the_budget_once_quantization_is_removed_from_both(unquantized):
    assert not mc.failures(mc.select(unquantized, 'linearized', ALL))


@pytest.fixture(scope='module', params=['sa-off', 'dgps'])
def phase_filter(request):
    return mc.compare(request.param, RUNS, at=TIMES, processes=2, odometer='counted',
                      filters=mc.FILTERS,
                      overrides={'filter.odometer_quantization_model': 'phase',
                                 'analysis.odometer_quantization': 'exact',
                                 'filter.odometer_interval_state': 'end'})   # lvnav's row


def test_phase_filter_matches_its_budget_but_speed_at_the_outage_end(phase_filter):
    # The budget, the linearized filter and the EKF all carry the pulse phase
    # (sensitivity.Step.substitute): everything agrees, speed at steady state too; speed
    # at 1500 s keeps the sawtooth deviation of the counted pulses.
    for filt in mc.FILTERS:
        cells = [c for c in mc.select(phase_filter, filt, ALL)
                 if not (c['state'] == 'speed' and c['time_s'] == 1500.0)]
        assert len(cells) == 11 and not mc.failures(cells), filt
        (end,) = [c for c in mc.select(phase_filter, filt, ('speed',)) if c['time_s'] == 1500.0]
        assert end['sample_rms'] < end['interval'][0], end
