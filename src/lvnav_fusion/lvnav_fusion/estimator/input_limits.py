"""The physical range of every input, and the one list of rejection reasons (no ROS).

A record that no sensor or vehicle could produce is not a measurement: it is rejected
before the filter sees it, counted per input and reason, and the filter goes on with
the inputs it has (the gyro's last good rate stays held). This matters most for the
gyro: it is the filter's exogenous input (Eq. 5.7), so no innovation test sees it, and
one sample of 1e6 rad/s would turn the heading by thousands of radians.

Limits (configuration ``limits.*``, SI):

- ``gyro_full_scale_rad_s``: the rate gyro's full-scale range (Section 3.2: the Gyrostar
  and the Gyrochip are specified to 90 deg/s). A sample beyond it (volts converted with
  the nominal scale factor and null voltage, Eq. 3.3, or an ``Imu`` rate) is
  ``out_of_range``;
- ``max_yaw_rate_rad_s``: the vehicle's largest yaw rate; a gyro sample within full scale
  but beyond it is ``implausible``;
- ``max_speed_m_s``: the vehicle's largest speed; an odometer distance over its interval
  or a twist speed beyond it is ``implausible``.

:data:`REASONS` names every reason a record can be rejected for (the counter keys
``rejected_<reason>`` on ``/diagnostics``), in the manner of PX4 EKF2's
``estimator_status`` flags: one stable name per condition. docs/input_limits.md is the
user's table of them.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from lvnav_fusion import sensors
from lvnav_fusion.estimator.records import Measurement

__all__ = ['REASONS', 'InputLimits', 'check_record']

REASONS: dict[str, str] = {
    # the message itself (ros_adapters)
    'undecodable': 'the bytes do not decode as the topic type',
    'invalid': 'a value is NaN or inf, a field is missing or marked absent (-1), '
               'a quaternion is not of unit norm, a lat/lon is impossible, an odometer '
               'count is not an integer in [0, 2**32)',
    'bad_covariance': 'a covariance has NaN/inf entries, is not symmetric, has a negative '
                      'variance, or (fixes, map poses) is not positive definite',
    'no_fix': 'a NavSatFix with status < 0 (NO_FIX, UNKNOWN)',
    'wrong_frame': "a map-matched pose whose header.frame_id is not 'map'",
    # /tf_static (ekf_node: an input's mount; ros/mounting.static_transform_problem)
    'non_finite': 'a /tf_static transform with a NaN or inf rotation or translation',
    'denormalized_quaternion': 'a /tf_static rotation whose squared norm is more than '
                               '0.01 from 1 (the test tf2 uses)',
    'bad_frame': 'a /tf_static transform with an empty frame name or a frame that is its '
                 'own parent',
    # physical limits (this module)
    'out_of_range': 'outside the sensor\'s physical output range (gyro beyond '
                    'limits.gyro_full_scale_rad_s)',
    'implausible': 'a motion the vehicle cannot make: yaw rate over '
                   'limits.max_yaw_rate_rad_s, speed (odometer or twist) over '
                   'limits.max_speed_m_s, an odometer interval of zero length',
    # time (fusion.FusionCore)
    'future': 'stamped more than fusion.max_future_s ahead of the receiver clock, or '
              'more than fusion.reset_jump_s ahead of the newest applied stamp',
    'stale': 'stamped more than filter.reorder_window_s behind the newest applied stamp '
             '(fusion.<input>.max_lag_s for a lagging input such as the map pose); '
             'never resets the filter by itself',
    'duplicate': 'the same input and stamp a second time',
    'too_fast': 'a fix, heading or twist speed when its input already has '
                'fusion.max_records_per_period records within one sensor period '
                '(1 / rate_hz) of it: a burst',
    'backwards': 'an odometer count going backwards (a 2**32 wrap is a normal increment)',
    # the filter (ekf.NavigationEKF)
    'gate': 'the innovation test (normalized innovation squared over the chi-square '
            'quantile of filter.gate_probability)',
    'numerical': 'the update would have made the state or covariance non-finite',
    'unused': 'a fix while the filter model has no GPS states',
    'waiting_for_heading': 'a fix before the filter could start (no heading yet)',
}


@dataclass(frozen=True)
class InputLimits:
    """The physical limits of the inputs (module docstring), SI units."""

    gyro_full_scale_rad_s: float
    max_yaw_rate_rad_s: float
    max_speed_m_s: float

    @classmethod
    def from_config(cls, cfg: Mapping[str, Any]) -> InputLimits:
        """The ``limits.*`` keys of a configuration."""
        return cls(float(cfg['limits.gyro_full_scale_rad_s']),
                   float(cfg['limits.max_yaw_rate_rad_s']),
                   float(cfg['limits.max_speed_m_s']))

    def check(self, kind: str, value: float) -> str:
        """``''`` when a finite record value of ``kind`` is physically possible, else the
        reason (``out_of_range``, ``implausible``). ``gyro``: the heading rate, rad/s;
        ``speed``: m/s; other kinds have no value limit here (the odometer's distance
        rate is checked with its interval, :meth:`check_distance`)."""
        if kind == 'gyro':
            rate = abs(value)
            if rate > self.gyro_full_scale_rad_s:
                return 'out_of_range'
            if rate > self.max_yaw_rate_rad_s:
                return 'implausible'
        elif kind == 'speed' and abs(value) > self.max_speed_m_s:
            return 'implausible'
        return ''

    def check_distance(self, distance_m: float, interval_s: float) -> str:
        """``''`` when ``distance_m`` in ``interval_s`` is within the speed limit, else
        ``implausible`` (also for an interval that is not positive)."""
        if interval_s <= 0.0 or distance_m > self.max_speed_m_s * interval_s:
            return 'implausible'
        return ''


def check_record(meas: Measurement) -> str:
    """'' when the record is usable, else the rejection reason (its kind's own check
    last)."""
    spec = sensors.kind(meas.kind)
    value = meas.value
    if value.shape != (spec.dim,) or not all(map(math.isfinite, value.tolist())):
        return 'invalid'
    cov = meas.cov
    if cov is not None:
        m = spec.dim
        if cov.shape != (m, m):
            return 'invalid'
        flat = cov.ravel().tolist()         # plain floats: the same arithmetic, no numpy
        if not all(map(math.isfinite, flat)):
            return 'invalid'
        if m == 1:
            if not flat[0] > 0.0:
                return 'invalid'
        else:
            a, b, c, d = flat[0], flat[1], flat[m], flat[m + 1]
            if abs(b - c) > 1e-9 * max(abs(a), abs(d), 1e-300):
                return 'invalid'
            if not (a > 0.0 and a * d - b * c > 0.0):
                return 'invalid'
    check = spec.check
    return check(value) if check is not None else ''
