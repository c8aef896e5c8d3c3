"""Recovery from a fix lock-out (issue 12, item 6): fixes rejected for longer than
``fusion.gps.reset_after_s`` reset the position (and its covariance) to the fix,
PX4-style, counted as ``reset`` on ``/diagnostics``.

The lock-out, reproduced: a gyro with a 3 % scale-factor error (the thesis filter has no
scale-factor state), a slow 180-degree turn over 60 s, DGPS fixes with sigma = 1 m (a
receiver's 1 m x HDOP): before, after the turn every later fix was gated (521 of 801)
and the filter ended 96 m off."""

import numpy as np
import pytest

from lvnav_fusion.estimator.fusion import FusionCore, Measurement, records_from_simulation
from lvnav_fusion.ros.adapters import diagnostics_message
from lvnav_sim.config import load_config


def _turn_drive(**overrides):
    from lvnav_sim.simulation import simulate

    over = {'run.duration_s': 400.0, 'gps.outages': [], 'trajectory.kind': 'turn90',
            'trajectory.turn_start_s': 100.0, 'trajectory.turn_duration_s': 60.0,
            'trajectory.turn_angle_rad': 3.14159, 'gyro.scale_factor_error_fraction': 0.03,
            'run.seed': 3}
    over.update(overrides)
    cfg = load_config('dgps', overrides=over)
    chunk = simulate(cfg)
    records = [Measurement.of('gps', m.stamp, m.value, np.eye(2)) if m.kind == 'gps' else m
               for m in records_from_simulation(chunk, cfg)]
    return cfg, chunk.truth, records


def _fuse(cfg, truth, records):
    core = FusionCore(cfg)
    errors = []
    for m in records:
        core.push(m)
        est = core.estimate()
        if est is not None and m.kind == 'gps':
            k = int(np.searchsorted(truth.t, m.stamp - 1e-9))
            errors.append((m.stamp, np.hypot(est.get('px') - truth.x[k],
                                             est.get('py') - truth.y[k])))
    core.flush()
    return core, np.array(errors)


@pytest.fixture(scope='module')
def turn():
    return _turn_drive()


def test_a_lock_out_after_a_slow_turn_is_recovered_by_a_position_reset(turn):
    cfg, truth, records = turn
    core, errors = _fuse(cfg, truth, records)
    gps = core.counts['gps']
    assert gps['reset'] >= 1
    assert gps['rejected_gate'] < 60                     # before: 521 of 801 fixes
    late = errors[errors[:, 0] > 250.0, 1]
    assert np.sqrt(np.mean(late**2)) < 3.0               # before: 96 m off at the end
    diag = diagnostics_message(core.summary(), 0, True, core.estimate())
    gps_status = next(s for s in diag.status if s.name == 'ekf_node: input gps')
    assert {kv.key: kv.value for kv in gps_status.values}['reset'] == str(gps['reset'])


def test_no_reset_when_disabled_reproduces_the_lock_out(turn):
    cfg, truth, records = turn
    core, errors = _fuse(cfg.replace(**{'fusion.gps.reset_after_s': 0.0}), truth, records)
    assert core.counts['gps']['rejected_gate'] > 400
    assert 'reset' not in core.counts['gps']
    assert errors[-1, 1] > 20.0


def test_a_single_jump_does_not_reset():
    cfg, truth, records = _turn_drive(**{'gyro.scale_factor_error_fraction': 0.0,
                                         'run.duration_s': 60.0})
    core, _ = _fuse(cfg, truth, records)
    est = core.estimate()
    res = core.push(Measurement.of('gps', est.stamp + 0.5,
                                   [est.get('px') + 300.0, est.get('py')], np.eye(2)))
    assert res.reason == 'gate' and 'reset' not in core.counts['gps']


def test_a_reset_is_recorded_as_a_reset_in_the_innovations_as_in_the_counts(turn):
    """The fix the position was reset to: its innovation record (``lvnav fuse
    --innovations``, the report's per-sensor statistics) says ``reset``, as the counts do,
    not ``gate`` (the update through the gain did not happen: not accepted)."""
    from lvnav_fusion.cli.fuse_report import innovation_stats

    cfg, truth, records = turn
    core, _ = _fuse(cfg, truth, records)
    resets = [r for r in core.innovations if r.reason == 'reset']
    assert len(resets) == core.counts['gps']['reset'] >= 1
    assert all(r.sensor == 'gps' and not r.accepted for r in resets)
    gated = sum(r.reason == 'gate' for r in core.innovations if r.sensor == 'gps')
    assert gated == core.counts['gps']['rejected_gate']
    stats = innovation_stats(core.innovations)['gps']
    assert stats['reset_to_fix'] == len(resets)
    assert stats['rejected_by_gate'] == gated
