"""One innovation record for every sensor, and one gating function (Section 3.3.2).

Every measurement update yields an :class:`Innovation`: what was observed, its
covariance, the innovation and its covariance, the normalized innovation squared (NIS)
and the test ratio ``NIS / threshold``, whether it was fused. The gate is the same for
all sensors: reject when the NIS exceeds the chi-square quantile of
``filter.gate_probability`` for the measurement's dimension (1.0 disables the gate).
The EKF applies it inside its compiled update (``ekf_kernels.gated_update``), with the
same NIS (:func:`nis` is the kernel's) and the same threshold (:func:`chi2_threshold`).
Large compass disturbances and GPS jumps are rejected this way, not by inflating noise.

The NIS per dimension of a sensor's updates, the consistency statistic, is
:func:`nis_per_dim` (``lvnav fuse``'s report and the Monte Carlo both take it from there):
``y^T S^-1 y / m`` of each update whose NIS is finite, over the accepted (fused) updates
or over all of them, gated ones included.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from functools import lru_cache
from typing import NamedTuple

import numpy as np

from lvnav_fusion.estimator.ekf_kernels import nis_and_inverse

__all__ = ['Innovation', 'chi2_threshold', 'gate', 'nis', 'nis_per_dim']

_F8 = np.dtype(np.float64)


class Innovation(NamedTuple):
    """The outcome of one measurement update (PX4's EstimatorAidSource in spirit).

    ``reason`` is ``''`` when fused, ``'gate'`` when the innovation test rejected it,
    ``'numerical'`` when the update would have made the state or covariance non-finite
    or the innovation covariance singular, ``'reset'`` when the gate rejected it and the
    position was then reset to it (``fusion.gps.reset_after_s``; not ``accepted``: no
    update through the gain). (A NamedTuple: immutable and cheap to make,
    one per update.)
    """

    sensor: str
    stamp: float
    z: np.ndarray
    R: np.ndarray
    innovation: np.ndarray
    S: np.ndarray
    nis: float
    threshold: float
    accepted: bool
    reason: str = ''

    @property
    def test_ratio(self) -> float:
        """``NIS / threshold``: above 1 means rejected by the gate."""
        if not np.isfinite(self.threshold):
            return 0.0
        return float(self.nis / self.threshold)

    @property
    def dim(self) -> int:
        """Measurement dimension."""
        return int(np.size(self.innovation))


@lru_cache(maxsize=64)
def chi2_threshold(probability: float, dof: int) -> float:
    """The chi-square quantile of ``probability`` with ``dof`` degrees of freedom
    (``inf`` for probability 1: the gate is off)."""
    if not 0.0 < probability <= 1.0:
        raise ValueError(f'gate probability must be in (0, 1], got {probability}')
    if dof < 1:
        raise ValueError(f'degrees of freedom must be >= 1, got {dof}')
    if probability >= 1.0:
        return float('inf')
    # scipy.stats.chi2.ppf's own formula (its _ppf, loc 0, scale 1: the same bits, a
    # test compares): importing scipy.stats cost every process that builds a filter ~1 s
    from scipy.special import gammaincinv

    return float(2.0 * gammaincinv(0.5 * dof, probability))


def _as_vector(innovation: np.ndarray) -> np.ndarray:
    """``innovation`` as a 1-D float array (itself when it is one already)."""
    if type(innovation) is np.ndarray and innovation.ndim == 1 and innovation.dtype == _F8:
        return innovation
    return np.atleast_1d(np.asarray(innovation, dtype=float))


def nis(innovation: np.ndarray, S: np.ndarray) -> float:
    """Normalized innovation squared ``y^T S^-1 y`` (``inf`` if ``S`` is not positive
    definite): :func:`lvnav_fusion.estimator.ekf_kernels.nis_and_inverse`, the filter's
    own (1- and 2-D in closed form, larger by Cholesky)."""
    y = np.ascontiguousarray(_as_vector(innovation))
    S = np.ascontiguousarray(np.atleast_2d(np.asarray(S, dtype=float)))
    if S.shape != (y.size, y.size):
        raise ValueError(f'innovation covariance must be {y.size}x{y.size}, got shape '
                         f'{S.shape}')
    return float(nis_and_inverse(y, S)[0])


def gate(innovation: np.ndarray, S: np.ndarray, probability: float) -> tuple[float, float, bool]:
    """``(nis, threshold, accepted)``: the one innovation test for every sensor (the
    threshold cached per probability and dimension)."""
    y = _as_vector(innovation)
    value = nis(y, S)
    threshold = chi2_threshold(float(probability), y.size)
    return value, threshold, value <= threshold and math.isfinite(value)


def nis_per_dim(records: Iterable[Innovation], accepted_only: bool
                ) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """The NIS per dimension ``y^T S^-1 y / m`` of every update per sensor, ``sensor ->
    (stamps s, values)`` in record order: the one definition of the consistency statistic.

    ``accepted_only``: the fused updates only, the Monte Carlo's (its chi-square bounds
    assume it: a consistent filter's fused NIS is white chi-square(m) but for the 0.01 %
    tail the default gate cuts); otherwise every update, gated ones included (it sees a
    lock-out, where a run of fixes is rejected). Updates with an infinite NIS (``S`` not
    positive definite, rejected as ``numerical``) are left out of both."""
    out: dict[str, tuple[list[float], list[float]]] = {}
    for rec in records:
        if (rec.accepted or not accepted_only) and math.isfinite(rec.nis):
            stamps, values = out.setdefault(rec.sensor, ([], []))
            stamps.append(rec.stamp)
            values.append(rec.nis / rec.dim)
    return {sensor: (np.array(s, dtype=float), np.array(v, dtype=float))
            for sensor, (s, v) in out.items()}
