"""The reference system's kinematic transition (Abbott 1997, Eq. 5.37-5.42): ``exp(F T)``
of the kinematic perturbations ``px py V a theta omega`` about the nominal speed and
heading, with the kinematic rows registered sensors add (e.g. the map bias, Eq. 5.59).
One of :mod:`lvnav_fusion.analysis.reference_system`'s step pieces."""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import expm

from lvnav_fusion.analysis.reference_context import ReferenceContext

__all__ = ['KINEMATIC', 'kinematic_Phi']

#: The kinematic perturbations of the reference (Eq. 5.37-5.42); sensors may add some.
KINEMATIC = ('px', 'py', 'V', 'a', 'theta', 'omega')


#: ``kinematic_Phi`` of recent ``(states, V, th, T)`` (the points of a sweep share it)
_KINEMATIC_PHI: dict[tuple, np.ndarray] = {}
_KINEMATIC_PHI_MAX = 64


def kinematic_Phi(ctx: ReferenceContext, kin: list[str], V: float, th: float) -> np.ndarray:
    """``exp(F T)`` of Eq. 5.37-5.42 (and the sensors' kinematic rows, e.g. 5.59), kept
    for the process by the states' names and the numbers' bytes (``F`` is a function of
    them: the kinematic rows' sensors are the registry's)."""
    key = (tuple(kin), np.array([V, th, ctx.T], float).tobytes())
    hit = _KINEMATIC_PHI.get(key)
    if hit is None:
        hit = _exp_kinematic(ctx, kin, V, th)
        hit.setflags(write=False)
        if len(_KINEMATIC_PHI) >= _KINEMATIC_PHI_MAX:
            _KINEMATIC_PHI.pop(next(iter(_KINEMATIC_PHI)), None)
        _KINEMATIC_PHI[key] = hit
    return hit


def _exp_kinematic(ctx: ReferenceContext, kin: list[str], V: float, th: float) -> np.ndarray:
    F = np.zeros((len(kin), len(kin)))
    s, c = math.sin(th), math.cos(th)
    F[0, 2], F[0, 4] = s, V * c
    F[1, 2], F[1, 4] = c, -V * s
    F[2, 3] = 1.0
    F[4, 5] = 1.0
    i = len(KINEMATIC)
    for sensor in ctx.sensors():
        if sensor.kinematic:
            sensor.kinematic_F(F, V, th, i)
            i += len(sensor.kinematic)
    return expm(F * ctx.T)
