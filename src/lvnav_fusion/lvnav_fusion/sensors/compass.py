"""The fluxgate compass (Abbott 1997, Sections 3.2.5-3.2.6, Eq. 5.29, 5.48-5.53).

Record ``compass``: ``[theta]`` rad (:mod:`.heading`: ``theta + compass_bias``, Eq. 5.29).
Reference (Section 5.4): the constant bias ``theta_o`` (random constant), the
heading-dependent bias ``phi_r = A sin Theta + B cos Theta + C sin 2 Theta + D cos 2
Theta`` of the nominal heading with A-D random constants ~ U(0, a) (Eq. 5.52; their
second moments ``a^2/3`` on the diagonal and ``a^2/4`` off it are the initial matrix:
they enter linearly, so the mean-square error is exact; this also avoids Eq. 5.53's
swapped sine and cosine), the second-order Gauss-Markov magnetic disturbance (Eq.
5.50-5.51) and white noise ``compass.noise_rms_rad``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from lvnav_fusion.sensors.base import OutputRow, Ranks, ReferenceBlock, ReferenceNoise
from lvnav_fusion.sensors.heading import (
    HeadingSensor,
    heading_input,
    heading_kind,
    odometry_heading_input,
)

__all__ = ['SENSOR']

NAME = 'compass'


@dataclass(frozen=True)
class CompassReference:
    """The reference compass, typed (schema ``compass.*``)."""

    noise_rms_rad: float
    rate_hz: float

    @classmethod
    def from_config(cls, cfg: Mapping[str, Any]) -> CompassReference:
        return cls(noise_rms_rad=cfg['compass.noise_rms_rad'], rate_hz=cfg['compass.rate_hz'])


def _harmonics(th: float) -> tuple[float, float, float, float]:
    """The output row of A-D at heading ``th`` (Eq. 5.52)."""
    return math.sin(th), math.cos(th), math.sin(2 * th), math.cos(2 * th)


def _measured(ctx: Any, k: int) -> bool:
    """Whether sample ``k`` has a compass reading (the drive's, else the rate's)."""
    if NAME in ctx.given:
        return bool(ctx.given[NAME][k])
    return k % ctx.every(ctx.typed(CompassReference).rate_hz) == 0


def _measured_all(ctx: Any) -> np.ndarray:
    """:func:`_measured` of every sample."""
    if NAME in ctx.given:
        return np.asarray(ctx.given[NAME]).astype(bool)
    return ctx.scheduled(ctx.typed(CompassReference).rate_hz)


class Compass(HeadingSensor):
    """The fluxgate compass (module docstring)."""

    name = NAME
    kinds = (heading_kind(NAME),)
    inputs = (heading_input(NAME), odometry_heading_input(NAME))
    ranks = Ranks(state=1, reference=3, row=3)
    rows = (NAME,)

    def reference_blocks(self, ctx: Any) -> list[ReferenceBlock]:
        compass = ctx.sim_model('CompassModel')
        a = compass.harmonic_max
        second = np.full((4, 4), a * a / 4.0) + np.eye(4) * (a * a / 3.0 - a * a / 4.0)
        return [
            ReferenceBlock(['compass_const'], compass.constant, 'compass bias',
                           'compass constant bias theta_o'),
            ReferenceBlock(['compass_A', 'compass_B', 'compass_C', 'compass_D'], None,
                           'compass bias', 'compass heading-dependent bias A-D',
                           Phi=np.eye(4), Qd=np.zeros((4, 4)), P0=second),
            ReferenceBlock(['compass_dist', 'compass_dist_rate'], compass.disturbance,
                           'compass magnetic disturbance', 'compass disturbance vartheta'),
        ]

    def reference_noise(self, ctx: Any) -> list[ReferenceNoise]:
        return [ReferenceNoise(NAME, ctx.typed(CompassReference).noise_rms_rad ** 2,
                               'compass noise', 'compass measurement noise')]

    def reference_step(self, ctx: Any, k: int, H_r: np.ndarray, H_f: np.ndarray,
                       measured: np.ndarray, dz: np.ndarray) -> None:
        ri, j = ctx.ri, ctx.row(NAME)
        H_r[j, ri['theta']] = 1.0
        H_r[j, ri['compass_const']] = 1.0
        for nm, val in zip('ABCD', _harmonics(float(ctx.heading[k])), strict=True):
            H_r[j, ri[f'compass_{nm}']] = val              # Eq. 5.52
        H_r[j, ri['compass_dist']] = 1.0
        H_f[j] = ctx.lin.H_f[NAME][k][0]
        measured[j] = _measured(ctx, k)

    def step_key(self, ctx: Any, k: int) -> tuple:
        """The nominal heading (Eq. 5.52), the filter's row and the schedule at ``k``."""
        return ctx.heading[k].tobytes(), ctx.lin.H_f[NAME][k].tobytes(), _measured(ctx, k)

    def step_codes(self, ctx: Any) -> np.ndarray:
        """:meth:`step_key` of every sample, as numbers."""
        return ctx.joint_codes(ctx.value_codes(ctx.heading), ctx.row_codes(NAME),
                               _measured_all(ctx))

    def outputs(self, ctx: Any, k: int) -> list[OutputRow]:
        sn, cs, s2, c2 = _harmonics(float(ctx.heading[k]))
        return [self.bias_output({'compass_const': 1.0, 'compass_dist': 1.0,
                                  'compass_A': sn, 'compass_B': cs,
                                  'compass_C': s2, 'compass_D': c2})]


SENSOR = Compass()
