"""The rate gyro (Abbott 1997, Sections 3.2, 5.3.1, 5.4): the filter's exogenous input.

- Record ``gyro``: ``[omega]`` rad/s, clockwise positive, the mean rate over the
  interval ending at its stamp (an integrating ADC, as the simulator's), held until the
  next one (Eq. 5.7); it is not a measurement update.
- ROS inputs: ``gyro_volts`` (``geometry_msgs/Vector3Stamped`` ``vector.z`` V, converted
  with the nominal scale factor and null voltage, Eq. 3.3) or ``gyro_imu``
  (``sensor_msgs/Imu`` angular velocity about ``fusion.gyro.imu_axis``, CCW+ REP-103,
  negated to clockwise +) or ``gyro_odometry`` (a ``nav_msgs/Odometry``'s
  ``twist.twist.angular.z``, a wheel odometry's yaw rate, CCW+, negated: robots without an
  IMU, as robot_localization users feed it); ``fusion.gyro.source`` chooses. Its noise
  (``fusion.gyro.covariance``): the filter's ``filter.gyro_noise_rms_rad_s`` (``model``)
  or the message's variance (``message``: the Imu's of the axis, the twist covariance
  ``[5][5]``), which the prediction takes as the spectral density ``variance x (interval
  since the previous sample)``, the model's own rule ``sigma_T^2 T``.
- Filter states: the kinematic ``gyro_bias`` (a random walk, Eq. 5.8, in
  ``filter_model``); reference: the constant bias ``phi_b`` (Eq. 5.45) and the
  second-order Gauss-Markov drift (Eq. 5.46-5.47), group ``rate gyro bias drift``; its
  white noise enters as the input noise ``Psi`` with ``(1 + eps)`` (Eq. 5.22).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from lvnav_fusion.estimator.records import ACCEPTED, Measurement, PushResult
from lvnav_fusion.sensors.base import Input, Kind, OutputRow, Ranks, ReferenceBlock, Sensor
from lvnav_sim.config import derived

__all__ = ['SENSOR', 'GyroParams', 'gyro_rate_from_volts', 'nominal_gyro_scale_factor']


@dataclass(frozen=True)
class GyroParams:
    """The gyro's configuration keys, typed (schema ``gyro.*``)."""

    true_scale_factor_rad_s_per_v: float
    scale_factor_error_fraction: float
    nominal_voltage_v: float
    noise_rms_rad_s: float

    @classmethod
    def from_config(cls, cfg: Mapping[str, Any]) -> GyroParams:
        return cls(true_scale_factor_rad_s_per_v=cfg['gyro.true_scale_factor_rad_s_per_v'],
                   scale_factor_error_fraction=cfg['gyro.scale_factor_error_fraction'],
                   nominal_voltage_v=cfg['gyro.nominal_voltage_v'],
                   noise_rms_rad_s=cfg['gyro.noise_rms_rad_s'])

    @property
    def nominal_scale_factor(self) -> float:
        """``K_nominal = K_T (1 + dK/K_T)`` (rad/s/V, Eq. 3.3): what the vehicle believes."""
        return float(self.true_scale_factor_rad_s_per_v * (1.0 + self.scale_factor_error_fraction))

    def rate_from_volts(self, volts: float) -> float:
        """Measured heading rate (rad/s, clockwise +) from gyro volts (Eq. 3.3)."""
        return self.nominal_scale_factor * (float(volts) - self.nominal_voltage_v)


def nominal_gyro_scale_factor(cfg: Mapping[str, Any]) -> float:
    """``K_nominal = K_T (1 + dK/K_T)`` (rad/s/V, Eq. 3.3): what the vehicle believes."""
    return GyroParams.from_config(cfg).nominal_scale_factor


def gyro_rate_from_volts(volts: float, cfg: Mapping[str, Any]) -> float:
    """Measured heading rate (rad/s, clockwise +) from gyro volts (Eq. 3.3); the
    parameters read once per configuration (every gyro message converts with them)."""
    return derived(cfg, 'gyro.params', GyroParams.from_config).rate_from_volts(volts)


def _accept(core: Any, meas: Measurement) -> PushResult:
    return ACCEPTED               # the held rate was set before the prediction


def _clockwise(rate_ccw: float, cfg: Mapping[str, Any]) -> float:
    """A REP-103 yaw rate (CCW +) as the thesis's heading rate (clockwise +)."""
    return -rate_ccw


def _source(name: str):
    return lambda cfg: cfg['fusion.gyro.source'] == name


class Gyro(Sensor):
    """The rate gyro (module docstring)."""

    name = 'gyro'
    kinds = (Kind('gyro', 1, on_record=_accept, exogenous=True),)
    inputs = (
        Input('gyro_volts', 'gyro', 'geometry_msgs/msg/Vector3Stamped', 'vector3_z',
              'fusion.gyro.topic', _source('volts'),
              convert=gyro_rate_from_volts),
        Input('gyro_imu', 'gyro', 'sensor_msgs/msg/Imu', 'imu_angular_velocity',
              'fusion.gyro.topic', _source('imu'), covariance_key='fusion.gyro.covariance',
              field_key='fusion.gyro.imu_axis', convert=_clockwise),
        Input('gyro_odometry', 'gyro', 'nav_msgs/msg/Odometry', 'odometry_twist_yaw_rate',
              'fusion.gyro.topic', _source('odometry'),
              covariance_key='fusion.gyro.covariance', convert=_clockwise),
    )
    ranks = Ranks(reference=2)

    def params(self, cfg: Mapping[str, Any]) -> GyroParams:
        return GyroParams.from_config(cfg)

    def sim_records(self, chunk: Any, cfg: Mapping[str, Any]) -> list[Measurement]:
        stream = chunk.gyro
        if stream is None:
            return []
        p = GyroParams.from_config(cfg)
        return [Measurement.of('gyro', t, p.rate_from_volts(v))
                for t, v in zip(stream.t, stream.volts, strict=True)]

    def reference_blocks(self, ctx: Any) -> list[ReferenceBlock]:
        gyro = ctx.sim_model('GyroModel')
        return [ReferenceBlock(['gyro_const'], gyro.constant, 'rate gyro bias drift',
                               'rate gyro constant bias phi_b'),
                ReferenceBlock(['gyro_drift', 'gyro_drift_rate'], gyro.drift,
                               'rate gyro bias drift', 'rate gyro bias drift varpi_b')]

    def input_model(self, ctx: Any) -> tuple[np.ndarray, float, float]:
        """``(Gamma, Psi variance, eps)`` of the exogenous input (Eq. 5.19-5.22): ``u = eps
        omega_bar + (1 + eps)(d omega + omega_b) + (1 + eps) v``."""
        p = ctx.typed(GyroParams)
        eps = float(p.scale_factor_error_fraction)
        Gamma = np.zeros((1, ctx.n))
        for nm in ('omega', 'gyro_const', 'gyro_drift'):
            Gamma[0, ctx.ri[nm]] = 1.0 + eps
        return Gamma, (1.0 + eps) ** 2 * float(p.noise_rms_rad_s) ** 2, eps

    def notes(self, ctx: Any) -> list[str]:
        model = ctx.model
        return [
            f'Gyro: filter bias psd {model.gyro_bias.psd:.6g} (rad/s)^2/s, filter noise '
            f'{model.gyro_noise_rms_per_period:.6g} rad/s per step, reference noise '
            f'{ctx.typed(GyroParams).noise_rms_rad_s:.6g} rad/s per step (the '
            'schema reads Tables A.1-A.3: docs/validation.md); the filter P(0) is lvnav\'s '
            'choice (filter.initial.*); the reference processes start stationary.']

    def outputs(self, ctx: Any, k: int) -> list[OutputRow]:
        return [OutputRow('gyro_bias', 'deg/s', ctx.DEG2,
                          {'gyro_const': 1.0, 'gyro_drift': 1.0}, {'gyro_bias': 1.0})]


SENSOR = Gyro()
