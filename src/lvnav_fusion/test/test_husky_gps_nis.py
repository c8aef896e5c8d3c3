"""Why the GPS NIS on the real Husky is 1.5-2x its white chi-square mean (issue 12's
acceptance line "NIS per input inside its 95 % bounds"; docs/validation.md "Why the GPS
NIS is outside its bounds").

``lvnav fuse``'s report gives the mean NIS per dimension over every fix update, gated
ones included (``mean_nis_per_dim_all_updates``, 1.53 here), and over the accepted ones
(``mean_nis_per_dim_accepted``, 1.13: the Monte Carlo's, 0.998 for a consistent filter on
simulated drives); both are compared with the bounds of a mean of ``2 N`` independent
chi-square(1) terms. The figures below are read from its ``--innovations`` output. On the
bag:

- 28-64 s after the first fix the fixes run at 1.6 m/s and then stall at ~0.2 m/s while
  the wheels say 1.0 m/s throughout, and the fix altitude falls ~27 m; the receiver's
  covariance does not flag it (its smallest value over 44-52 s). That one event holds
  every gated fix of the configured run and ~40 % of its NIS sum;
- the rest of the drive (64-395 s) is consistent with the bias model measured from the
  fix residuals (white 0.11 m + second-order Gauss-Markov, beta 0.185 1/s, psd 0.072
  m^2/s^3): NIS inside its bounds, innovations nearly white, when the innovation test is
  off; the configured DGPS model with the receiver's covariance is not (correlated 0.98
  at lag 1), with or without the test;
- the same holds for a filter-free predictor: the fitted process alone, run as a Kalman
  predictor over the fix residuals (fix minus the wheel speed integrated along the fused
  heading), gives NIS ~2.8 in the event and ~1.08 elsewhere;
- a whole-drive mean inside its bounds is no proof: a first-order bias fitted to the same
  residuals gets one (1.03) from an event far above and a rest far below its bounds.
"""

import numpy as np
import pytest
from scipy.stats import chi2
from test_fuse_startup import HUSKY, HUSKY_CONFIG
from test_husky_noise import _first_order, _fit, _fix_error, _half_structure, _series

from lvnav_fusion.cli import fuse
from lvnav_fusion.cli.fuse_report import read_innovations
from lvnav_fusion.sensors.gps import GpsParams
from lvnav_sim.config import load_config
from lvnav_sim.frames import enu_from_geodetic
from lvnav_sim.processes import RandomConstant, StackedProcess

pytestmark = pytest.mark.slow        # four passes of the filter over the 395 s bag

EVENT_S = (28.0, 64.0)               # after the first fix
MEASURED_GPS = {                     # validation.md: the structure-function fit, E and N averaged
    'gps.mode': 'sa_off', 'fusion.gps.covariance': 'model', 'filter.gps_noise_rms_m': 0.11,
    'filter.gps.sa_off.beta_1_s': 0.185, 'filter.gps.sa_off.psd': 0.072}
GATE_OFF = {'filter.gate_probability': 1.0}


def _bounds(n, dim=2):
    """95 % two-sided bounds of the mean per dimension of ``n`` white chi-square(dim)."""
    return tuple(chi2.ppf([0.025, 0.975], dim * n) / (dim * n))


def _lag1(z):
    return float(np.corrcoef(z[1:], z[:-1])[0, 1])


def _gps_run(out, overrides, t_first):
    """Fuse the bag; from its ``--innovations`` output, the GPS updates' times after the
    first fix, NIS per dimension, gate outcome and innovations normalised per axis."""
    rows_path = out.with_name(f'{out.name}_innovations.jsonl')
    report = fuse.fuse_bag(HUSKY, out, load_config(None, file=HUSKY_CONFIG,
                                                   overrides=overrides),
                           innovations_out=rows_path)
    rows = [r for r in read_innovations(rows_path) if r['sensor'] == 'gps']
    S = np.array([r['S_diagonal'] for r in rows])
    return {'report': report, 't': np.array([r['stamp_s'] for r in rows]) - t_first,
            'nis': np.array([r['nis'] / r['dim'] for r in rows]),
            'accepted': np.array([r['accepted'] for r in rows]),
            'z': np.array([r['innovation'] for r in rows]) / np.sqrt(S)}


@pytest.fixture(scope='module')
def runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp('husky_gps_nis')
    speed = _series(HUSKY, '/husky_velocity_controller/odom', lambda o: (o.twist.twist.linear.x,))
    fix = _series(HUSKY, '/fix', lambda f: (f.latitude, f.longitude, f.altitude,
                                            f.position_covariance[0]))
    t_first = fix[0, 0]
    out = {'configured': _gps_run(tmp / 'configured', {}, t_first),
           'configured, gate off': _gps_run(tmp / 'gate_off', GATE_OFF, t_first),
           'measured, gate off': _gps_run(tmp / 'measured', {**MEASURED_GPS, **GATE_OFF},
                                          t_first)}
    fused = _series(tmp / 'configured', '/lvnav/fusion/odometry', lambda o: (
        o.header.frame_id == 'map',
        2 * np.arctan2(o.pose.pose.orientation.z, o.pose.pose.orientation.w)))
    out['bag'] = (speed, fix, fused[fused[:, 1] > 0][:, [0, 2]])
    out['tmp'] = tmp
    return out


def _window(run, lo_s, hi_s=np.inf):
    return (run['t'] >= lo_s) & (run['t'] < hi_s)


def test_the_fixes_run_ahead_of_the_wheels_then_stall_28_to_64_s_after_the_first(runs):
    """Filter-free: the fixes' chord speed against the wheels' mean speed, the altitude,
    and the receiver's covariance (0.64 m^2, its smallest, over 44-52 s)."""
    speed, fix, _ = runs['bag']
    enu = np.asarray(enu_from_geodetic(fix[:, 1], fix[:, 2], fix[:, 3], *fix[0, 1:4]))
    t, ts = fix[:, 0] - fix[0, 0], speed[:, 0] - fix[0, 0]

    def chord_and_wheels(lo, hi):
        i, j = np.searchsorted(t, [lo, hi]) - [0, 1]
        chord = np.hypot(*(enu[j, :2] - enu[i, :2])) / (t[j] - t[i])
        return chord, speed[(ts >= t[i]) & (ts < t[j]), 1].mean()

    ahead, wheels_ahead = chord_and_wheels(28.0, 36.0)
    stall, wheels_stall = chord_and_wheels(52.0, 56.0)
    assert ahead > 1.5 and stall < 0.3, (ahead, stall)
    assert wheels_ahead == pytest.approx(1.0, abs=0.02)
    assert wheels_stall == pytest.approx(1.0, abs=0.03)
    i, j = np.searchsorted(t, EVENT_S)
    assert enu[i, 2] - enu[j, 2] > 20.0                     # ~27 m down in 36 s
    assert np.all(fix[(t >= 44.0) & (t < 52.0), 4] == fix[:, 4].min())


def test_the_configured_gps_nis_is_the_event_and_correlated_innovations(runs):
    """The configured run (the thesis's DGPS bias states, the receiver's covariance as R):
    whole-drive NIS 1.53 (accepted fixes 1.13), all 20 gated fixes inside the event, which
    holds ~40 % of the NIS sum; outside it the mean is still above its bounds and the
    innovations are correlated 0.97-0.98 at lag 1 (not white, as a consistent filter's
    are), the innovation test off too."""
    run = runs['configured']
    nis, acc = run['nis'], run['accepted']
    stats = run['report']['innovations']['gps']
    assert stats['mean_nis_per_dim_all_updates'] == pytest.approx(nis.mean(), rel=1e-12)
    assert stats['mean_nis_per_dim_accepted'] == pytest.approx(nis[acc].mean(), rel=1e-12)
    assert nis.mean() > _bounds(len(nis))[1]
    assert nis[acc].mean() > _bounds(acc.sum())[1]              # 1.13: gated ones out
    event = _window(run, *EVENT_S)
    assert (~acc).sum() >= 15 and not np.any(~acc & ~event)
    assert nis[event].sum() > 0.3 * nis.sum()
    for name in ('configured', 'configured, gate off'):
        r = runs[name]
        quiet = _window(r, EVENT_S[1])
        assert r['nis'][quiet].mean() > _bounds(quiet.sum())[1], name     # 1.08, 1.18
        assert min(_lag1(r['z'][:, 0]), _lag1(r['z'][:, 1])) > 0.9, name


def test_the_measured_bias_model_is_consistent_outside_the_event(runs):
    """With the bias model measured from the fix residuals and the innovation test off
    (diagnostic: a gated fix leaves the fast bias estimate to decay, which makes the lock-out
    itself part of the NIS), 64-395 s is inside its bounds (1.01), the innovations nearly
    white (lag 1 ~0.3); the event alone is ~2.8 and keeps the whole drive outside (1.18)."""
    run = runs['measured, gate off']
    quiet = _window(run, EVENT_S[1])
    lo, hi = _bounds(quiet.sum())
    assert lo < run['nis'][quiet].mean() < hi
    assert max(_lag1(run['z'][:, 0]), _lag1(run['z'][:, 1])) < 0.4
    assert run['nis'][_window(run, *EVENT_S)].mean() > 2.0
    assert run['nis'].mean() > _bounds(len(run['nis']))[1]


def _predictor_nis(tf, e, process, R):
    """Mean NIS of a Kalman predictor of ``e`` (one axis) with ``process`` plus an unknown
    constant (the reference track's offset, diffuse), white ``R`` per sample; no gate; the
    steps rounded to 1 ms (the fixes are 0.39-0.41 s apart) so that their discretizations
    are shared. Returns the NIS and the normalised innovations of every sample."""
    model = StackedProcess(parts=(process, RandomConstant(variance=100.0)))
    H = model.output_row[0]
    x, P = np.zeros(model.n_states), np.array(model.initial_covariance)
    nis, z = np.zeros(len(tf)), np.zeros(len(tf))
    for k in range(len(tf)):
        if k:
            Phi, Q = model.discretize(round(tf[k] - tf[k - 1], 3))
            x, P = Phi @ x, Phi @ P @ Phi.T + Q
        r, S = e[k] - H @ x, H @ P @ H + R[k]
        nis[k], z[k] = r * r / S, r / np.sqrt(S)
        K = P @ H / S
        x, P = x + K * r, P - np.outer(K, H @ P)
    return nis, z


def test_a_filter_free_predictor_with_the_fitted_process_gives_the_same_picture(runs):
    """The fitted process alone, no dead-reckoning states: over the fix residuals its NIS
    is ~2.8 in the event and 1.08 elsewhere (the residuals carry the dead reckoning's own
    drift, which the filter estimates), innovations lag 1 ~0.3; the configured DGPS model
    with the receiver's covariance 2.6 overall (2.1 outside the event), correlated 0.98."""
    speed, fix, fused = runs['bag']
    tf, errors = _fix_error((speed, fix, fused))
    t = tf - fix[0, 0]
    R_fix = np.interp(tf, fix[:, 0], fix[:, 4])
    event, quiet = (t >= EVENT_S[0]) & (t < EVENT_S[1]), t >= EVENT_S[1]
    cfg = load_config(None, file=HUSKY_CONFIG)
    fitted = GpsParams.from_config(cfg.replace(**MEASURED_GPS))
    configured = GpsParams.from_config(cfg)
    measured = [_predictor_nis(tf, e, fitted.axis_process(), np.full(len(tf), 0.11 ** 2))
                for e in errors]
    nis = np.mean([n for n, _ in measured], axis=0)
    assert nis[event].mean() > 2.5
    assert 1.0 < nis[quiet].mean() < 1.15
    assert max(_lag1(z) for _, z in measured) < 0.4
    dgps = [_predictor_nis(tf, e, configured.axis_process(), R_fix) for e in errors]
    assert np.mean([n for n, _ in dgps]) > 2.0
    assert min(_lag1(z) for _, z in dgps) > 0.9


@pytest.fixture(scope='module')
def first_order(runs):
    """The filter with a first-order Gauss-Markov bias fitted to the same structure
    functions (white part and sigma at the fit's bounds: in effect a random walk, psd
    2 sigma^2 / tau 0.12-0.16 m^2/s, tau 1200-1600 s), the second-order fit's white 0.11 m
    as R, the innovation test on."""
    tf, errors = _fix_error(runs['bag'])
    fits = [_fit(*_half_structure(tf, e), _first_order)[0] for e in errors]
    tau_s = float(np.mean([1 / p[2] for p in fits]))
    psd = float(np.mean([2 * p[1] ** 2 * p[2] for p in fits]))
    overrides = {'gps.mode': 'dgps', 'fusion.gps.covariance': 'model',
                 'filter.gps_noise_rms_m': 0.11, 'filter.gps.dgps.lambda_tau_s': tau_s,
                 'filter.gps.dgps.lambda_psd': psd, 'filter.gps.dgps.xi_psd': 0.0}
    return _gps_run(runs['tmp'] / 'first_order', overrides, runs['bag'][1][0, 0]), tau_s, psd


def test_a_whole_drive_mean_inside_its_bounds_is_no_consistency(first_order):
    """The first-order fit (36-39 % misfit against the second-order's 7 %) lands the
    whole-drive mean inside its bounds (1.03) for the wrong reason: the event far above
    (5.6, 19 gated) offsets a rest far below (0.57: S twice the innovations' power), 31
    fixes gated where a white chi-square gates 0.1, innovations correlated 0.5-0.8. The
    mean NIS alone does not decide the acceptance line; the windows and the lag-1
    correlation do."""
    run, tau_s, psd = first_order
    assert tau_s > 1000.0 and 0.1 < psd < 0.2
    nis = run['nis']
    lo, hi = _bounds(len(nis))
    assert lo < nis.mean() < hi
    quiet = _window(run, EVENT_S[1])
    assert nis[quiet].mean() < 0.8 * _bounds(quiet.sum())[0]
    assert nis[_window(run, *EVENT_S)].mean() > 4.0
    assert (~run['accepted']).sum() > 20
    assert _lag1(run['z'][:, 1]) > 0.5
