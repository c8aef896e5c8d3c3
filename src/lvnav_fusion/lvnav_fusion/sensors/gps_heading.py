"""GPS-based heading (Abbott 1997, Section 3.5.4, Eq. 5.29, 5.54): a two-antenna GPS yaw.

Record ``gps_heading``: ``[theta]`` rad (:mod:`.heading`: ``theta + gps_heading_bias``).
Reference: a constant bias ``theta_o`` (Eq. 5.54, random constant) and white noise
``gps_heading.noise_rms_rad``; headings every ``1 / gps_heading.rate_hz``, also during
the position outages when ``gps_heading.available_during_outage`` (it needs one
satellite).
"""

from __future__ import annotations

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

NAME = 'gps_heading'


@dataclass(frozen=True)
class GpsHeadingReference:
    """The reference GPS heading, typed (schema ``gps_heading.*``)."""

    noise_rms_rad: float
    rate_hz: float
    available_during_outage: bool

    @classmethod
    def from_config(cls, cfg: Mapping[str, Any]) -> GpsHeadingReference:
        return cls(noise_rms_rad=cfg['gps_heading.noise_rms_rad'],
                   rate_hz=cfg['gps_heading.rate_hz'],
                   available_during_outage=bool(cfg['gps_heading.available_during_outage']))


class GpsHeading(HeadingSensor):
    """GPS-based heading (module docstring)."""

    name = NAME
    kinds = (heading_kind(NAME),)
    inputs = (heading_input(NAME), odometry_heading_input(NAME))
    ranks = Ranks(state=2, reference=4, row=4)
    rows = (NAME,)

    def reference_blocks(self, ctx: Any) -> list[ReferenceBlock]:
        model = ctx.sim_model('GpsHeadingModel', None)
        return [ReferenceBlock(['gps_heading_const'], model.constant, 'GPS heading bias',
                               'GPS heading constant bias theta_o')]

    def reference_noise(self, ctx: Any) -> list[ReferenceNoise]:
        var = ctx.typed(GpsHeadingReference).noise_rms_rad ** 2
        return [ReferenceNoise(NAME, var, 'GPS heading noise', 'GPS heading measurement noise')]

    def reference_step(self, ctx: Any, k: int, H_r: np.ndarray, H_f: np.ndarray,
                       measured: np.ndarray, dz: np.ndarray) -> None:
        ri, j = ctx.ri, ctx.row(NAME)
        H_r[j, ri['theta']] = 1.0
        H_r[j, ri['gps_heading_const']] = 1.0
        H_f[j] = ctx.lin.H_f[NAME][k][0]
        measured[j] = _measured(ctx, k)

    def step_key(self, ctx: Any, k: int) -> tuple:
        """The filter's row and the schedule (rate, outages) at ``k``."""
        return ctx.lin.H_f[NAME][k].tobytes(), _measured(ctx, k)

    def step_codes(self, ctx: Any) -> np.ndarray:
        """:meth:`step_key` of every sample, as numbers."""
        return ctx.joint_codes(ctx.row_codes(NAME), _measured_all(ctx))

    def outputs(self, ctx: Any, k: int) -> list[OutputRow]:
        return [self.bias_output({'gps_heading_const': 1.0})]


def _measured(ctx: Any, k: int) -> bool:
    """Whether sample ``k`` has a GPS heading (the drive's, else the rate's, outside
    outages unless ``gps_heading.available_during_outage``)."""
    if NAME in ctx.given:
        return bool(ctx.given[NAME][k])
    ref = ctx.typed(GpsHeadingReference)
    return k % ctx.every(ref.rate_hz) == 0 and (ref.available_during_outage
                                                or not ctx.outage(k))



def _measured_all(ctx: Any) -> np.ndarray:
    """:func:`_measured` of every sample."""
    if NAME in ctx.given:
        return np.asarray(ctx.given[NAME]).astype(bool)
    ref = ctx.typed(GpsHeadingReference)
    scheduled = ctx.scheduled(ref.rate_hz)
    return scheduled if ref.available_during_outage else scheduled & ~ctx.outage_flags()


SENSOR = GpsHeading()
