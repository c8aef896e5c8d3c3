"""The records the fusion core takes and gives (no ROS): one input, one outcome, one
estimate. :mod:`lvnav_fusion.estimator.fusion` applies them; the sensor modules
(:mod:`lvnav_fusion.sensors`) and the adapters (:mod:`lvnav_fusion.ros.adapters`) make
them."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from lvnav_fusion.estimator.innovation import Innovation

__all__ = ['ACCEPTED', 'Estimate', 'Measurement', 'PushResult']


@dataclass(frozen=True)
class Measurement:
    """One input record: ``kind`` (a record kind of :mod:`lvnav_fusion.sensors`),
    ``stamp`` (s), ``value``, ``cov``."""

    kind: str
    stamp: float
    value: np.ndarray
    cov: np.ndarray | None = None

    @classmethod
    def of(cls, kind: str, stamp: float, value: Any, cov: Any = None) -> Measurement:
        """Build a record from plain numbers (``value`` at least 1-d, ``cov`` at least 2-d:
        np.atleast_1d's and np.atleast_2d's rules, in one numpy call each; an array of
        floats is used as it is, as np.asarray does)."""
        v = np.array(value, dtype=float, copy=None, ndmin=1)
        c = None if cov is None else np.array(cov, dtype=float, copy=None, ndmin=2)
        return cls(kind, float(stamp), v, c)


@dataclass(frozen=True)
class Estimate:
    """The filter's output at ``stamp``: state ``x`` (names ``names``), covariance ``P``,
    the measured heading rate in use (rad/s, clockwise +), and the ``frame`` of the
    position: ``'map'`` (ENU at the datum) or ``'odom'`` (dead reckoning from where the
    filter started, before any fix aligned it: :mod:`lvnav_fusion.estimator.startup`)."""

    stamp: float
    x: np.ndarray
    P: np.ndarray
    names: tuple[str, ...]
    omega: float
    gps_mode: str | None = None
    frame: str = 'map'

    def get(self, name: str) -> float:
        """One state by name."""
        return self.x.item(self.names.index(name))

    def std(self, name: str) -> float:
        """Standard deviation of one state (``math.sqrt``: correctly rounded, as numpy's)."""
        i = self.names.index(name)
        return math.sqrt(max(self.P.item(i, i), 0.0))


class PushResult(NamedTuple):
    """What happened to one pushed record: ``accepted`` or the ``reason`` it was not. (A
    NamedTuple: immutable and cheap to make, one or two per record.)"""

    accepted: bool
    reason: str = ''
    innovation: Innovation | None = None


#: A record accepted without an innovation (immutable: one for every such record).
ACCEPTED = PushResult(True)
