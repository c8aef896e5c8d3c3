"""The land-vehicle reference system against the Chapter 5 filter (Sections 5.4, 6.2-6.8)."""

import math

import numpy as np
import pytest

from lvnav_fusion.analysis.budget import DETERMINISTIC_GROUP, BudgetError, compute, snapshot
from lvnav_fusion.analysis.sensitivity import extended_second_moment, run_naive
from lvnav_sim.config import load_config

THESIS_GROUPS = {'GPS bias drift', 'GPS measurement noise', 'rate gyro bias drift',
                 'rate gyro measurement noise', 'odometer bias drift',
                 'odometer quantization noise'}


@pytest.fixture(scope='module')
def baseline():
    return {p: compute(p) for p in ('sa-on', 'sa-off', 'dgps')}


def test_baseline_states_and_groups_are_named_as_the_issue_lists(baseline):
    snap = snapshot(baseline['sa-on'])
    assert list(snap['states']) == ['cross_track', 'along_track', 'speed', 'heading',
                                    'gyro_bias', 'odometer_scale_factor_bias']
    assert set(snap['states']['heading']['contributions']) == THESIS_GROUPS
    assert snap['states']['heading']['unit'] == 'deg'
    assert snap['states']['gyro_bias']['unit'] == 'deg/s'
    assert snap['states']['odometer_scale_factor_bias']['unit'] == 'm/pulse'


@pytest.mark.parametrize('preset', ['sa-on', 'sa-off', 'dgps'])
def test_total_equals_sum_of_contributions(baseline, preset):
    res = baseline[preset].result
    np.testing.assert_allclose(res.contributions.sum(axis=1), res.total, rtol=1e-9,
                               atol=1e-300)


@pytest.mark.parametrize(('preset', 'thesis_m'), [('sa-on', 19.3), ('sa-off', 7.7),
                                                  ('dgps', 1.1)])
def test_table_6_1_steady_state_cross_track_rms(baseline, preset, thesis_m):
    """Table 6.1, just before the outage at 1300 s; agreement to the printed figures."""
    rms = snapshot(baseline[preset], at=1299.5)['states']['cross_track']['rms']
    assert round(rms, 1) == thesis_m


def test_dead_reckoning_errors_are_orthogonal_to_position_components(baseline):
    """Section 6.2: gyro errors do not reach along-track, odometer errors not cross-track."""
    states = snapshot(baseline['sa-on'], at=1299.5)['states']
    along = states['along_track']['contributions']
    cross = states['cross_track']['contributions']
    assert along['rate gyro bias drift']['fraction'] < 1e-6
    assert along['rate gyro measurement noise']['fraction'] < 1e-6
    assert cross['odometer bias drift']['fraction'] < 1e-6
    assert cross['odometer quantization noise']['fraction'] < 1e-6


def test_cross_track_error_grows_during_the_outage(baseline):
    res = baseline['sa-on']
    before = snapshot(res, at=1299.5)['states']['cross_track']['rms']
    after = snapshot(res, at=1500.0)['states']['cross_track']['rms']
    assert after > before + 10.0


def test_thesis_white_quantization_is_the_thesis_presets_default_and_exact_an_option():
    # the thesis presets run Table A.6's white S_o/3; lvnav's pulse counting (two more
    # reference states) stays reachable with --set analysis.odometer_quantization=exact
    short = {'run.duration_s': 600.0, 'gps.outages': [[400.0, 600.0]]}
    exact = compute('dgps', {**short, 'analysis.odometer_quantization': 'exact'})
    white = compute('dgps', short)
    assert any('Table A.6' in n for n in white.system.notes)
    assert any('pulse counting' in n for n in exact.system.notes)
    n_exact = exact.system.problem.P_r0.shape[1]
    n_white = white.system.problem.P_r0.shape[1]
    assert n_exact == n_white + 2
    # white noise accumulates along track in the outage; exact quantization telescopes
    a_exact = snapshot(exact)['states']['along_track']['contributions']
    a_white = snapshot(white)['states']['along_track']['contributions']
    assert (a_white['odometer quantization noise']['mean_square']
            > 3 * a_exact['odometer quantization noise']['mean_square'])


def test_phase_filter_budget_sums_and_beats_the_white_filter_on_speed():
    # the reference counts pulses (exact quantization); the filter that carries the phase
    # is the better match, so its speed error is smaller; cross-track does not change
    short = {'run.duration_s': 600.0, 'gps.outages': [[400.0, 600.0]],
             'analysis.odometer_quantization': 'exact',      # lvnav's models: its EKF row
             'filter.odometer_interval_state': 'end'}
    white = compute('sa-off', short)
    phase = compute('sa-off', {**short, 'filter.odometer_quantization_model': 'phase'})
    res = phase.result
    np.testing.assert_allclose(res.contributions.sum(axis=1), res.total, rtol=1e-9,
                               atol=1e-300)
    s_white = snapshot(white, 399.5)['states']
    s_phase = snapshot(phase, 399.5)['states']
    assert s_phase['speed']['rms'] < 0.9 * s_white['speed']['rms']
    assert s_phase['cross_track']['rms'] == pytest.approx(s_white['cross_track']['rms'],
                                                          rel=1e-3)
    assert any('pulse phase carried as a state' in n for n in phase.system.notes)


def test_batched_equals_naive_for_a_land_vehicle_system():
    b = compute('dgps', {'run.duration_s': 60.0, 'gps.outages': [[40.0, 60.0]]})
    np.testing.assert_allclose(b.result.contributions, run_naive(b.system.problem),
                               rtol=1e-8, atol=1e-18)


def test_turn_with_scale_factor_error_breaks_superposition_and_adds_a_mean_error():
    b = compute('turn90-sf5', {'run.duration_s': 1100.0})
    snap = snapshot(b, at=1010.0)
    assert snap['superposition'] is False
    heading = snap['states']['heading']
    assert heading['contributions'][DETERMINISTIC_GROUP]['mean_square'] > 0.5  # deg^2
    assert any('Superposition does not hold' in n for n in snap['notes'])
    np.testing.assert_allclose(b.result.mean_square, extended_second_moment(b.system.problem),
                               rtol=1e-7, atol=1e-14)


def test_no_scale_factor_error_keeps_superposition_in_the_turn():
    snap = snapshot(compute('turn90-sf1', {'gyro.scale_factor_error_fraction': 0.0,
                                           'run.duration_s': 1100.0}))
    assert snap['superposition'] is True


def test_scale_factor_error_of_five_percent_in_a_90_degree_turn_gives_about_4_5_deg():
    """Section 3.2.3: the heading change is in error by the scale-factor fraction (mean)."""
    b = compute('turn90-sf5', {'run.duration_s': 1008.0})
    k = b.result.step_at(1007.5)
    mean_deg = math.sqrt(b.result.deterministic[k, 3] * b.system.display_factors[3])
    assert 3.0 < mean_deg < 4.6  # 5 % of 90 deg, less what GPS already corrected


def test_lane_change_map_bias_is_deterministic():
    snap = snapshot(compute('map-lane-change', {'run.duration_s': 200.0}), at=160.0)
    assert snap['superposition'] is False
    assert snap['states']['cross_track']['contributions'][DETERMINISTIC_GROUP]['fraction'] > 0.5


def test_compass_adds_its_bias_state_and_groups():
    snap = snapshot(compute('compass-8deg', {'run.duration_s': 100.0, 'gps.outages': []}))
    assert 'compass_bias' in snap['states']
    groups = set(snap['states']['heading']['contributions'])
    assert {'compass bias', 'compass magnetic disturbance',
            'compass measurement noise'} <= groups


def test_unknown_analysis_key_is_rejected_by_the_schema():
    # analysis.* keys are schema keys like every other (one configuration path)
    with pytest.raises(BudgetError, match=r"unknown configuration key 'analysis.foo'"):
        compute('sa-on', {'analysis.foo': 1})


def test_bad_quantization_choice_is_rejected_by_the_schema():
    with pytest.raises(BudgetError, match=r"analysis.odometer_quantization: 'fine' is not one "
                       r'of exact, thesis'):
        compute('sa-on', {'analysis.odometer_quantization': 'fine'})


def test_a_recorded_drive_takes_analysis_keys_through_the_schema_too():
    from lvnav_fusion.analysis.reference_system import ReferenceSystemError, land_vehicle_problem

    with pytest.raises(ReferenceSystemError, match=r"analysis.odometer_quantization: 'fine'"):
        land_vehicle_problem(load_config(preset='sa-on'), quantization='fine')


def test_route_trajectory_is_rejected_with_the_reason():
    with pytest.raises(BudgetError, match=r"trajectory.kind 'route' needs a recorded drive"):
        compute('default')
