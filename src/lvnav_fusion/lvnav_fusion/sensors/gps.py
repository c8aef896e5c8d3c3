"""GPS position fixes (Abbott 1997, Sections 3.5, Eq. 5.13-5.16, 5.26-5.27, 5.31-5.32, 5.55-5.58).

- Record ``gps``: ``[east, north]`` m, ENU at the datum. ``h = [px + lambda_x (+ xi_x for
  DGPS), py + ...]``; R = ``filter.gps_noise_rms_m^2 I`` or the fix's own covariance
  (``fusion.gps.covariance``). The first fixes start the filter (with a heading); the
  start covariance of the position is the exact conditional given that fix: position
  error ``-(H_bias b + v)``, correlated with the bias states.
- ROS input: ``gps`` (``sensor_msgs/NavSatFix``; NO_FIX rejected, ENU at the datum).
- Filter states ``gps_lambda_x, gps_xi_x, gps_lambda_y, gps_xi_y``: SA on/off a
  second-order Gauss-Markov per axis (Eq. 5.13-5.14, xi in m/s); DGPS two first-order
  Gauss-Markov per axis (Eq. 5.15-5.16). Reference: the simulator's bias processes
  (Eq. 5.55-5.58), white noise ``gps.noise_rms_m`` per axis, fixes every ``1 /
  gps.rate_hz`` outside ``gps.outages``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from lvnav_fusion.estimator.records import Measurement, PushResult
from lvnav_fusion.estimator.state import State
from lvnav_fusion.sensors.base import Input, Kind, Ranks, ReferenceBlock, ReferenceNoise, Sensor
from lvnav_sim.processes import (
    ErrorProcess,
    FirstOrderGaussMarkov,
    SecondOrderGaussMarkov,
    StackedProcess,
)

__all__ = ['SENSOR', 'GpsParams', 'fix_R']

NAME = 'gps'


@dataclass(frozen=True)
class GpsParams:
    """The filter's GPS model, typed (schema ``gps.enabled``, ``gps.mode``,
    ``filter.gps_noise_rms_m``, ``filter.gps.<mode>.*``)."""

    mode: str | None             # None: no GPS in the filter
    noise_m: float
    beta_1_s: float = 0.0        # SA on / off
    psd: float = 0.0
    lambda_tau_s: float = 0.0    # DGPS
    lambda_psd: float = 0.0
    xi_tau_s: float = 0.0
    xi_psd: float = 0.0

    @classmethod
    def from_config(cls, cfg: Mapping[str, Any]) -> GpsParams:
        mode = cfg['gps.mode'] if cfg['gps.enabled'] else None
        noise = cfg['filter.gps_noise_rms_m']
        if mode == 'dgps':
            return cls(mode, noise, lambda_tau_s=cfg['filter.gps.dgps.lambda_tau_s'],
                       lambda_psd=cfg['filter.gps.dgps.lambda_psd'],
                       xi_tau_s=cfg['filter.gps.dgps.xi_tau_s'],
                       xi_psd=cfg['filter.gps.dgps.xi_psd'])
        if mode is not None:
            return cls(mode, noise, beta_1_s=cfg[f'filter.gps.{mode}.beta_1_s'],
                       psd=cfg[f'filter.gps.{mode}.psd'])
        return cls(None, noise)

    def axis_process(self) -> ErrorProcess:
        """The filter's bias model of one axis."""
        if self.mode == 'dgps':
            lam = FirstOrderGaussMarkov(tau_s=self.lambda_tau_s, psd=self.lambda_psd)
            xi = FirstOrderGaussMarkov(tau_s=self.xi_tau_s, psd=self.xi_psd)
            return StackedProcess(parts=(lam, xi))
        return SecondOrderGaussMarkov(beta_1_s=self.beta_1_s, psd=self.psd)


@dataclass(frozen=True)
class GpsReference:
    """The reference GPS (schema ``gps.*``)."""

    mode: str
    noise_rms_m: float
    rate_hz: float
    outages: tuple

    @classmethod
    def from_config(cls, cfg: Mapping[str, Any]) -> GpsReference:
        return cls(mode=cfg['gps.mode'], noise_rms_m=cfg['gps.noise_rms_m'],
                   rate_hz=cfg['gps.rate_hz'], outages=tuple(cfg['gps.outages']))


def _measure(model: Any, x: np.ndarray, **_: Any) -> tuple[np.ndarray, np.ndarray]:
    H = np.zeros((2, model.n))
    H[0, State.PX] = H[1, State.PY] = 1.0
    mode = model.params[NAME].mode
    if mode is not None:
        idx = model.index
        H[0, idx['gps_lambda_x']] = H[1, idx['gps_lambda_y']] = 1.0
        if mode == 'dgps':                     # Eq. 5.31-5.32
            H[0, idx['gps_xi_x']] = H[1, idx['gps_xi_y']] = 1.0
    return H @ x, H


def fix_R(model: Any) -> np.ndarray:
    """The filter's own covariance of a fix (Table A.3)."""
    return np.eye(2) * model.params[NAME].noise_m ** 2


def _start_covariance(model: Any, P: np.ndarray, R: np.ndarray) -> None:
    """The position block of the start covariance given the first fix: ``Cov(-(H_b b +
    v))``, correlated with the bias states (in place)."""
    if model.params[NAME].mode is None:
        P[:2, :] = 0.0
        P[:, :2] = 0.0
        P[:2, :2] = R
        return
    _, H = _measure(model, np.zeros(model.n))
    Hb = H.copy()
    Hb[:, :2] = 0.0                     # the bias part of the fix
    Pb = P @ Hb.T                       # (n, 2)
    P[:2, :] = 0.0
    P[:, :2] = 0.0
    P[:2, :2] = Hb @ P @ Hb.T + R       # Cov(-(H_b b + v))
    P[2:, :2] = -Pb[2:, :]
    P[:2, 2:] = -Pb[2:, :].T


def _on_fix(core: Any, meas: Measurement) -> PushResult:
    if not core.initialized:
        return core.try_start(meas)
    if core.model.params[NAME].mode is None:
        return PushResult(False, 'unused')
    return core.fuse(meas)


class Gps(Sensor):
    """GPS position fixes (module docstring)."""

    name = NAME
    kinds = (Kind(NAME, 2, measure=_measure, default_cov=fix_R, fixed_jacobian=True, rate_of=NAME,
                  on_record=_on_fix, start_cov=fix_R, start_covariance=_start_covariance,
                  linearized=lambda m: m.params[NAME].mode is not None),)
    inputs = (Input(NAME, NAME, 'sensor_msgs/msg/NavSatFix', 'navsat_fix', 'fusion.gps.topic',
                    lambda cfg: True, covariance_key='fusion.gps.covariance'),)
    ranks = Ranks(state=4, reference=5, row=1)
    rows = ('gps_x', 'gps_y')

    def params(self, cfg: Mapping[str, Any]) -> GpsParams:
        return GpsParams.from_config(cfg)

    def filter_states(self, cfg: Mapping[str, Any]) -> list[tuple[list[str], Any]]:
        p = GpsParams.from_config(cfg)
        if p.mode is None:
            return []
        axis = p.axis_process()
        return [(['gps_lambda_x', 'gps_xi_x'], axis), (['gps_lambda_y', 'gps_xi_y'], axis)]

    def sim_records(self, chunk: Any, cfg: Mapping[str, Any]) -> list[Measurement]:
        g = chunk.gps
        if g is None:
            return []
        return [Measurement.of(NAME, t, [e, nn])
                for t, ok, e, nn in zip(g.t, g.available, g.east, g.north, strict=True) if ok]

    # -- the reference system ----------------------------------------------------------------
    def reference_blocks(self, ctx: Any) -> list[ReferenceBlock]:
        from lvnav_sim.sensors import GpsModel

        ref = ctx.typed(GpsReference)
        axis = GpsModel.bias_process_for(ctx.cfg)
        parts = getattr(axis, 'parts', ())
        blocks = []
        for ax in ('x', 'y'):
            if parts:  # DGPS: lambda + xi, two first-order Gauss-Markov (Eq. 3.40-3.44)
                for part, nm in zip(parts, ('lambda', 'xi'), strict=True):
                    blocks.append(ReferenceBlock([f'gps_{nm}_{ax}'], part, 'GPS bias drift',
                                                 f'DGPS bias {nm}_{ax}'))
            else:
                blocks.append(ReferenceBlock([f'gps_lambda_{ax}', f'gps_xi_{ax}'], axis,
                                             'GPS bias drift', f'GPS {ref.mode} bias {ax}'))
        return blocks

    def reference_noise(self, ctx: Any) -> list[ReferenceNoise]:
        var = ctx.typed(GpsReference).noise_rms_m ** 2
        return [ReferenceNoise('gps_x', var, 'GPS noise x', 'GPS measurement noise'),
                ReferenceNoise('gps_y', var, 'GPS noise y', 'GPS measurement noise')]

    def filter_R(self, ctx: Any) -> np.ndarray:
        return ctx.lin.R_f[NAME] if NAME in ctx.lin.R_f else np.eye(2)

    def reference_step(self, ctx: Any, k: int, H_r: np.ndarray, H_f: np.ndarray,
                       measured: np.ndarray, dz: np.ndarray) -> None:
        ref = ctx.typed(GpsReference)
        ri = ctx.ri
        j = ctx.row('gps_x')
        H_r[j, ri['px']] = H_r[j + 1, ri['py']] = 1.0
        for axis, row in (('x', j), ('y', j + 1)):
            H_r[row, ri[f'gps_lambda_{axis}']] = 1.0
            if ref.mode == 'dgps':
                H_r[row, ri[f'gps_xi_{axis}']] = 1.0
        H_f[j:j + 2] = ctx.lin.H_f[NAME][k]
        measured[j:j + 2] = _measured(ctx, k)

    def step_key(self, ctx: Any, k: int) -> tuple:
        """The filter's rows and the schedule (rate, outages) at ``k``."""
        return ctx.lin.H_f[NAME][k].tobytes(), _measured(ctx, k)

    def step_codes(self, ctx: Any) -> np.ndarray:
        """:meth:`step_key` of every sample, as numbers."""
        return ctx.joint_codes(ctx.row_codes(NAME), _measured_all(ctx))

    def notes(self, ctx: Any) -> list[str]:
        outages = ctx.typed(GpsReference).outages
        if ctx.drive is not None or not outages:
            return []
        return ['GPS position fixes denied in ' + ', '.join(
            f'[{a:g}, {b:g}) s' for a, b in outages) + '.']


def _measured(ctx: Any, k: int) -> bool:
    """Whether sample ``k`` has a fix (the drive's, else the rate's outside outages)."""
    if NAME in ctx.given:
        return bool(ctx.given[NAME][k])
    return k % ctx.every(ctx.typed(GpsReference).rate_hz) == 0 and not ctx.outage(k)



def _measured_all(ctx: Any) -> np.ndarray:
    """:func:`_measured` of every sample."""
    if NAME in ctx.given:
        return np.asarray(ctx.given[NAME]).astype(bool)
    return ctx.scheduled(ctx.typed(GpsReference).rate_hz) & ~ctx.outage_flags()


SENSOR = Gps()
