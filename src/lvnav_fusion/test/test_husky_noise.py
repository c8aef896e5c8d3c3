"""The Husky bag's own noise figures behind docs/validation.md "The NIS, investigated"
(issue 12, item 4), measured from the bag without the filter's innovations, so that the
documented numbers are reproduced and can be checked:

- the twist speed's white noise (Allan deviation at tau_0 = 0.1 s) is about half the
  sigma its message covariance says (0.0154 against 0.032 m/s);
- the fixes' error (fix minus the wheel speed integrated along the fused heading) is
  almost all time-correlated: its half structure function at 0.4 s is ~0.02 m^2 (white
  part ~0.11 m, not the receiver's 0.8 m), and white noise plus a second-order
  Gauss-Markov fits it (lags to 30 s) far better than white plus a first-order one."""

import math

import numpy as np
import pytest
from scipy.optimize import least_squares
from scipy.signal import welch
from test_fuse_startup import HUSKY, HUSKY_CONFIG

from lvnav_fusion.cli.fuse import fuse_bag
from lvnav_fusion.ros.mounting import Mount
from lvnav_sim import bagio
from lvnav_sim.config import load_config
from lvnav_sim.frames import enu_from_geodetic
from lvnav_sim.testing import stamp_s

G_M_S2 = 9.81

pytestmark = pytest.mark.slow        # one pass over the 395 s bag

LAGS_S = (0.4, 0.8, 1.2, 2.0, 3.0, 5.0, 10.0, 20.0, 30.0)


def _series(bag_path, topic, read):
    with bagio.BagReader(bag_path) as bag:
        return np.array([(stamp_s(msg), *read(msg)) for m in bag.messages(topics=[topic])
                         if (msg := bag.deserialize(m.data, m.msgtype)) is not None])


@pytest.fixture(scope='module')
def husky(tmp_path_factory):
    speed = _series(HUSKY, '/husky_velocity_controller/odom',
                    lambda o: (o.twist.twist.linear.x, o.twist.covariance[0]))
    fix = _series(HUSKY, '/fix', lambda f: (f.latitude, f.longitude, f.altitude))
    out = tmp_path_factory.mktemp('husky_noise') / 'fused'
    fuse_bag(HUSKY, out, load_config(None, file=HUSKY_CONFIG))
    fused = _series(out, '/lvnav/fusion/odometry', lambda o: (
        o.header.frame_id == 'map',
        2 * math.atan2(o.pose.pose.orientation.z, o.pose.pose.orientation.w)))
    return speed, fix, fused[fused[:, 1] > 0][:, [0, 2]]


def _allan_deviation(x, m):
    c = np.concatenate([[0.0], np.cumsum(x)])
    mean = (c[m:] - c[:-m]) / m
    return math.sqrt(0.5 * np.mean((mean[m:] - mean[:-m]) ** 2))


def test_the_twist_speeds_white_noise_is_half_what_its_covariance_says(husky):
    speed, _, _ = husky
    assert np.all(speed[:, 2] == 0.001)                       # one constant of the driver
    white = _allan_deviation(speed[:, 1], 1)                  # tau_0 = 0.1 s
    assert white == pytest.approx(0.0154, abs=0.001)
    assert white < 0.55 * math.sqrt(0.001)
    assert _allan_deviation(speed[:, 1], 5) > 1.5 * white     # 0.5 s: the robot's motion


def _fix_error(husky):
    """Per axis, fix minus the wheel speed integrated along the fused heading."""
    speed, fix, fused = husky
    enu = np.asarray(enu_from_geodetic(fix[:, 1], fix[:, 2], fix[:, 3], *fix[0, 1:4]))
    t, yaw = fused[:, 0], np.unwrap(fused[:, 1])
    v = np.interp(t, speed[:, 0], speed[:, 1])
    step = lambda f: 0.5 * (v[1:] * f(yaw[1:]) + v[:-1] * f(yaw[:-1])) * np.diff(t)  # noqa: E731
    x = np.concatenate([[0.0], np.cumsum(step(np.cos))])
    y = np.concatenate([[0.0], np.cumsum(step(np.sin))])
    keep = (fix[:, 0] > t[0]) & (fix[:, 0] < t[-1])
    tf = fix[keep, 0]
    return tf, (enu[keep, 0] - np.interp(tf, t, x), enu[keep, 1] - np.interp(tf, t, y))


def _half_structure(tf, e):
    dt = np.median(np.diff(tf))
    lags, values = [], []
    for lag in LAGS_S:
        k = max(1, round(lag / dt))
        lags.append(k * dt)
        values.append(0.5 * np.mean((e[k:] - e[:-k]) ** 2))
    return np.array(lags), np.array(values)


def _fit(lags, values, model):
    res = least_squares(lambda p: (model(p, lags) - values) / values, [0.1, 1.5, 0.05],
                        bounds=([0.0, 0.0, 1e-4], [2.0, 10.0, 10.0]))
    return res.x, float(np.sqrt(np.mean(res.fun ** 2)))


def _first_order(p, lag):
    return p[0] ** 2 + p[1] ** 2 * (1 - np.exp(-p[2] * lag))


def _second_order(p, lag):
    return p[0] ** 2 + p[1] ** 2 * (1 - np.exp(-p[2] * lag) * (1 + p[2] * lag))


def test_the_fix_error_is_time_correlated_a_second_order_gauss_markov(husky):
    tf, errors = _fix_error(husky)
    betas, psds = [], []
    for e in errors:                                    # east, north
        lags, values = _half_structure(tf, e)
        assert values[0] < 0.025                        # at 0.4 s: white part ~0.1 m
        assert values[-1] > 100 * values[0]             # at 30 s: correlated
        _, misfit_1 = _fit(lags, values, _first_order)
        (sigma_w, sigma, beta), misfit_2 = _fit(lags, values, _second_order)
        assert misfit_2 < 0.1 < 0.3 < misfit_1, (misfit_1, misfit_2)
        assert 0.08 < sigma_w < 0.14
        betas.append(beta)
        psds.append(4 * beta ** 3 * sigma ** 2)
    assert np.mean(betas) == pytest.approx(0.185, abs=0.01)     # validation.md's values
    assert np.mean(psds) == pytest.approx(0.072, abs=0.008)



def _spectrum(x, fs_hz):
    """One-sided Welch spectrum, 128-s segments, mean and linear trend removed per segment
    (the accelerometer's bias and a slow tilt)."""
    return welch(x, fs=fs_hz, nperseg=int(128 * fs_hz), detrend='linear')


def _level(f, p, lo_hz, hi_hz):
    return float(p[(f >= lo_hz) & (f < hi_hz)].mean())


def _gauss_markov_fit(f, p, band_hz=(0.03, 0.5)):
    """psd q and tau of a first-order Gauss-Markov acceleration, one-sided spectrum
    2 q / (1/tau^2 + (2 pi f)^2), fitted in log to ``p`` in the band."""
    k = (f >= band_hz[0]) & (f <= band_hz[1])
    res = least_squares(lambda q: np.log(2 * q[0] / (q[1] ** -2 + (2 * np.pi * f[k]) ** 2))
                        - np.log(p[k]), [0.05, 1.0], bounds=([1e-6, 0.05], [10.0, 100.0]))
    return tuple(res.x)


def _up_in_sensor(o):
    """World up in the IMU's frame from its orientation quaternion (third row of R)."""
    x, y, z, w = o.x, o.y, o.z, o.w
    return 2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)


def test_the_along_track_acceleration_spectrum_from_the_imu_and_the_wheels(husky):
    """The filter-free acceleration model (docs/validation.md "Acceleration from the
    IMU"): ``/imu/data``'s linear_acceleration minus g along the IMU's own up vector
    (its orientation), rotated into base_link by the configured mount, x component,
    against the wheel speed's derivative: the same level at 0.03-0.3 Hz (two independent
    sensors), tilt leakage below 0.3 Hz without the gravity removal, vibration above 1 Hz;
    Table A.1's car model (the configuration's q, tau) has far more power."""
    cfg = load_config(None, file=HUSKY_CONFIG)
    mount = Mount.from_config(cfg, 'gyro').matrix()
    imu = _series(HUSKY, '/imu/data', lambda m: (
        m.linear_acceleration.x, m.linear_acceleration.y, m.linear_acceleration.z,
        *_up_in_sensor(m.orientation)))
    acc, up = imu[:, 1:4], imu[:, 4:7]
    assert np.mean(np.sum(acc * up, axis=1)) == pytest.approx(9.80, abs=0.05)
    assert np.mean(acc @ mount.T, axis=0)[2] == pytest.approx(9.79, abs=0.05)  # base z up
    fs_hz = 1 / np.median(np.diff(imu[:, 0]))
    f, raw = _spectrum((acc @ mount.T)[:, 0], fs_hz)
    _, lin = _spectrum(((acc - G_M_S2 * up) @ mount.T)[:, 0], fs_hz)
    speed, _, _ = husky
    fw, wheel = _spectrum(np.gradient(speed[:, 1], speed[:, 0]), 10.0)
    level = _level(f, lin, 0.03, 0.3)
    assert level == pytest.approx(0.014, rel=0.15)                # (m/s^2)^2/Hz
    assert level == pytest.approx(_level(fw, wheel, 0.03, 0.3), rel=0.3)
    assert _level(f, raw, 0.03, 0.1) > 2 * _level(f, lin, 0.03, 0.1)       # tilt
    assert _level(f, lin, 1, 4) > 10 * _level(fw, wheel, 1, 4)             # vibration
    q, tau_s = _gauss_markov_fit(fw, wheel)                       # the wheels' corner
    assert tau_s == pytest.approx(0.48, abs=0.08)
    assert 2 * q * tau_s ** 2 == pytest.approx(level, rel=0.2)
    tau_c = cfg['filter.acceleration_tau_s']
    configured = 2 * cfg['filter.acceleration_psd'] / (tau_c ** -2 + (2 * np.pi * 0.05) ** 2)
    assert configured > 20 * _level(f, lin, 0.03, 0.1)


MEASURED_GPS_AND_SPEED = {          # validation.md's --set lines: the fit and the Allan figure
    'gps.mode': 'sa_off', 'fusion.gps.covariance': 'model', 'filter.gps_noise_rms_m': 0.11,
    'filter.gps.sa_off.beta_1_s': 0.185, 'filter.gps.sa_off.psd': 0.072,
    'fusion.speed.covariance': 'model', 'filter.speed_noise_rms_m_s': 0.0154}


def _smoothed_path_m(fix, t0, t1):
    enu = np.asarray(enu_from_geodetic(fix[:, 1], fix[:, 2], fix[:, 3], *fix[0, 1:4]))[:, :2]
    keep = (fix[:, 0] >= t0) & (fix[:, 0] <= t1)
    mean = np.column_stack([np.convolve(enu[keep, i], np.ones(5) / 5, 'valid') for i in (0, 1)])
    return float(np.sum(np.hypot(*np.diff(mean, axis=0).T)))


def _wheel_path_m(speed, t0, t1):
    keep = (speed[:, 0] >= t0) & (speed[:, 0] <= t1)
    return float(np.trapezoid(speed[keep, 1], speed[keep, 0]))


def test_measured_gps_and_speed_models_let_the_scale_factor_take_a_gps_wander(
        husky, tmp_path):
    """validation.md "Why the measured speed and GPS models together degrade the track":
    from 10 to 40 s after the alignment the fixes travel ~13 % farther than the wheels
    (over the drive, as far); with both measured models the odometer scale-factor state
    takes that up (> 10 %, twice its 5 % prior sigma) and the north GPS bias state goes
    beyond twice its 1.7 m sigma to make up the distance."""
    speed, fix, fused = husky
    t0 = fused[0, 0]
    assert _smoothed_path_m(fix, t0 + 10, t0 + 40) > 1.1 * _wheel_path_m(
        speed, t0 + 10, t0 + 40)
    whole = _smoothed_path_m(fix, t0, fused[-1, 0]) / _wheel_path_m(speed, t0, fused[-1, 0])
    assert whole == pytest.approx(1.0, abs=0.02)
    cfg = load_config(None, file=HUSKY_CONFIG).replace(**MEASURED_GPS_AND_SPEED)
    report = fuse_bag(HUSKY, tmp_path / 'fused', cfg)
    assert report['rms_distance_to_fixes_m'] > 3.0
    errors = _series(tmp_path / 'fused', '/lvnav/fusion/sensor_errors', lambda m: [
        float({kv.key: kv.value for kv in m.status[0].values}[k]) for k in (
            'odometer_scale_factor_bias_m_per_pulse', 'gps_bias_north_m')])
    nominal = cfg['odometer.nominal_scale_factor_m_per_pulse']
    at_40 = errors[np.searchsorted(errors[:, 0], t0 + 40), 1] / nominal
    assert at_40 > 2 * cfg['filter.initial.odometer_scale_factor_bias_rms_fraction']
    assert errors[:, 2].min() < -2 * 1.7
