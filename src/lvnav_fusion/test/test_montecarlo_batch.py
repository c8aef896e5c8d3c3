"""The EKF vectorized over Monte Carlo runs (lvnav_fusion.montecarlo.batch_ekf,
batch_fusion) is the single filter: the same runs both ways, every estimate compared.

Each test runs K seeded simulated runs through the looped single filter
(``run.ekf_states``, ``ekf_consistency.run_once``, one ``FusionCore`` per run) and through
the batched one (``run.ekf_states_batch``, ``ekf_consistency.run_batch``) on the very same
draws, and compares every estimate to 1e-9 (relative to the state's scale: the only
difference is the order of floating-point sums in the batched products). The cases cover
what differs between runs inside the batch: gates, the consider state during an outage,
the lock-out reset, the pulse phase, and runs the batch must leave to the single filter.
"""

from dataclasses import replace

import numpy as np
import pytest

from lvnav_fusion.estimator.fusion import records_from_simulation
from lvnav_fusion.montecarlo import budget_check as mc
from lvnav_fusion.montecarlo import ekf_consistency as ec
from lvnav_fusion.montecarlo.run import ekf_states, ekf_states_batch, simulate_seed
from lvnav_fusion.montecarlo.streams import sim_streams
from lvnav_sim.config import load_config

TIMES = np.array([5.0, 60.0, 119.5, 150.0, 180.0, 239.5, 240.0])


def _close(batched, looped, rtol=1e-9):
    """Every estimate equal to ``rtol`` of its state's largest magnitude (at least 1)."""
    assert batched.shape == looped.shape
    scale = np.maximum(np.nanmax(np.abs(looped), axis=tuple(range(looped.ndim - 1))), 1.0)
    worst = float(np.max(np.abs(batched - looped) / scale))
    assert worst <= rtol, f'largest difference {worst:.3g} of the state scale'


def _chunks(cfg, seeds=(1, 2, 3, 4)):
    return [simulate_seed(cfg, s) for s in seeds]


def _both(cfg, chunks, times=TIMES, start=None):
    looped = np.array([ekf_states(cfg, c, times, start) for c in chunks])
    return ekf_states_batch(cfg, chunks, times, start), looped


def test_batched_states_are_the_looped_filters_with_an_outage():
    # sa-off, the filter's own start-up at the first fixes (runs start at different
    # times), a 60 s outage: unaided for 50 s, the scale-factor bias a consider state
    # in some runs' updates and not in others'.
    cfg = load_config('sa-off', overrides={'run.duration_s': 240.0,
                                           'gps.outages': [[120.0, 180.0]]})
    _close(*_both(cfg, _chunks(cfg)))


def test_batched_states_are_the_looped_filters_with_the_pulse_phase_from_the_nominal():
    # dgps, the filter carrying the odometer pulse phase (substituted after each count),
    # started at the nominal state as the budget assumes.
    over = {'run.duration_s': 240.0, 'gps.outages': [[120.0, 180.0]],
            'filter.odometer_quantization_model': 'phase',
            'analysis.odometer_quantization': 'exact'}
    plan = mc.build_plan('dgps', over, [119.5, 240.0])
    start = (plan.times[0], plan.xbar[0].copy())
    _close(*_both(plan.cfg, _chunks(plan.cfg), start=start))


def test_a_fix_jump_in_one_run_is_gated_and_reset_as_the_single_filter_does():
    # Run 2's fixes jump 300 m East for 20 s: gated, the lock-out resets the position
    # after fusion.gps.reset_after_s (7 s), and again when the jump ends; the other runs
    # fuse every fix. Both ways the same estimates, the same counts.
    cfg = load_config('sa-off', overrides={'run.duration_s': 240.0, 'gps.outages': []})
    chunks = _chunks(cfg)
    g = chunks[1].gps
    east = np.where((g.t >= 100.0) & (g.t < 120.0), g.east + 300.0, g.east)
    chunks[1] = replace(chunks[1], gps=replace(g, east=east))
    batched, looped = _both(cfg, chunks, np.arange(10.0, 240.0, 0.5))
    _close(batched, looped)
    assert np.abs(looped[1] - looped[0]).max() > 100.0      # the jump moved run 2


def test_runs_the_batch_cannot_follow_go_through_the_single_filter():
    # A count going backwards (run 1) leaves the batch mid-run; a run with another
    # schedule (run 3: a fix missing) never enters it. Their estimates are the single
    # filter's all the same.
    cfg = load_config('sa-off', overrides={'run.duration_s': 240.0, 'gps.outages': []})
    chunks = _chunks(cfg)
    o = chunks[0].odometer
    count = np.where(o.t >= 90.0, np.maximum(o.count - 40, 0), o.count)
    chunks[0] = replace(chunks[0], odometer=replace(o, count=count))
    g = chunks[2].gps
    chunks[2] = replace(chunks[2], gps=replace(g, available=g.available & (g.t != 50.0)))
    streams = sim_streams(cfg, chunks)
    assert streams.regular.tolist() == [True, True, False, True]
    _close(*_both(cfg, chunks))


def test_streams_are_the_records_the_fusion_core_gets():
    cfg = load_config('dgps', overrides={'run.duration_s': 30.0})
    chunks = _chunks(cfg, (5, 6))
    streams = sim_streams(cfg, chunks)
    for i, chunk in enumerate(chunks):
        records = records_from_simulation(chunk, cfg)
        assert len(records) == len(streams.kinds)
        for r, rec in enumerate(records):
            got = streams.measurement(r, i)
            assert (got.kind, got.stamp, got.cov) == (rec.kind, rec.stamp, rec.cov)
            assert np.array_equal(got.value, rec.value)


def test_a_heading_sensor_is_not_batched_but_gives_the_same_states():
    cfg = load_config('compass-8deg', overrides={'run.duration_s': 60.0})
    chunks = _chunks(cfg, (1, 2))
    assert sim_streams(cfg, chunks) is None
    _close(*_both(cfg, chunks, np.array([30.0, 60.0])))


@pytest.mark.parametrize('model', ['phase', 'white'])
def test_batched_consistency_runs_are_the_looped_ones(model):
    # The EKF check's runs (start at the first fix with drawn heading and speed errors,
    # evaluated every second): NEES, its components, track errors, sigma, NIS of every
    # update, counts.
    cfgs = []
    for seed in (1, 2, 3):
        over = dict(ec.matched_overrides())
        over.update({'run.seed': seed, 'run.duration_s': 60.0, 'gps.outages': [],
                     'filter.odometer_quantization_model': model})
        cfgs.append(load_config('sa-on', overrides=over))
    for a, b in zip([ec.run_once(c) for c in cfgs], ec.run_batch(cfgs), strict=True):
        assert np.array_equal(a.t, b.t) and a.components == b.components
        for field in ('nees', 'nees_no_odometer', 'cross_track_error', 'along_track_error',
                      'cross_track_sigma', 'z2'):
            np.testing.assert_allclose(getattr(b, field), getattr(a, field), rtol=1e-9,
                                       atol=1e-9, err_msg=field)
        assert a.nis.keys() == b.nis.keys()
        for sensor, (stamps, values) in a.nis.items():
            assert np.array_equal(b.nis[sensor][0], stamps)
            np.testing.assert_allclose(b.nis[sensor][1], values, rtol=1e-9, atol=1e-12)
        ratios = {k: v.pop('test_ratio', None) for k, v in b.counts.items()
                  if isinstance(v, dict)}
        for k, v in a.counts.items():
            if isinstance(v, dict) and 'test_ratio' in v:
                assert ratios[k] == pytest.approx(v.pop('test_ratio'), rel=1e-9, abs=1e-12)
        assert a.counts == b.counts


def test_consistency_of_configurations_that_differ_beyond_the_seed_is_looped():
    base = {'run.duration_s': 20.0, 'gps.outages': []}
    cfgs = [load_config('sa-off', overrides={**base, 'run.seed': 1}),
            load_config('sa-off', overrides={**base, 'run.seed': 2,
                                             'filter.gps_noise_rms_m': 20.0})]
    for a, b in zip([ec.run_once(c) for c in cfgs], ec.run_batch(cfgs), strict=True):
        np.testing.assert_array_equal(a.nees, b.nees)


def test_the_linearized_filter_of_many_runs_is_each_runs_own():
    # The budget's linearized filter vectorized over runs: every run's estimates are
    # those of the run alone (the gains are the budget's, shared; nothing mixes runs).
    plan = mc.build_plan('sa-off', {'run.duration_s': 240.0, 'gps.outages': [[120.0, 180.0]]},
                         [119.5, 240.0])
    chunks = _chunks(plan.cfg, (1, 2, 3))
    alone = np.array([mc.linearized_run(plan, c) for c in chunks])
    _close(mc.linearized_runs(plan, chunks), alone, rtol=1e-12)
