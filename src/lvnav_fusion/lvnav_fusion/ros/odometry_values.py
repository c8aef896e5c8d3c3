"""The numbers ``ekf_node`` publishes after every input, compiled (numba; issue 15).

``nav_msgs/Odometry``'s 85 float64 (position, orientation, pose covariance, linear and
angular velocity, twist covariance) of an estimate in one call, and the check that a
state and covariance are finite in another. In Python they were ~20 calls into numpy
(one ``item`` per value read, two reductions) and ~100 us a sample in ``ekf_node``,
whose code and data have left the CPU's caches in the 20 ms between samples
(``bench/bench_node_work.py``); here each is one call. The same operations in the same
order as the Python floats they replace (``lvnav_sim.frames.quaternion_from_heading``'s
wrap, sine and cosine: libm's, as math's), so the bytes are equal (the tests compare
them with rosbags' serializer).
"""

from __future__ import annotations

import math

import numpy as np

from lvnav_fusion.estimator.ekf_kernels import compiled, wrap

__all__ = ['FIELDS', 'NOT_ESTIMATED', 'all_finite', 'odometry_fields', 'warm']

FIELDS = 85                     # float64 after Odometry's header and frame strings
NOT_ESTIMATED = 1.0e6           # the variance of what the planar filter does not estimate


@compiled
def odometry_fields(x: np.ndarray, P: np.ndarray, omega: float, ix: int, iy: int,
                    iv: int, ith: int, ib: int, out: np.ndarray) -> bool:
    """``out`` (85,) = the Odometry fields of state ``x``, covariance ``P`` and the
    measured heading rate ``omega`` (rad/s, clockwise +), the states at ``ix, iy, iv,
    ith, ib`` (``px, py, V, theta, gyro_bias``): position ``(px, py, 0)``; orientation
    yaw ``pi/2 - theta`` (REP-103); pose covariance of ``x, y`` and yaw (``d yaw = -d
    theta``), z, roll and pitch :data:`NOT_ESTIMATED`; twist ``linear.x = V``,
    ``angular.z = -(omega - gyro_bias)``, covariance of ``V`` and the bias, the rest not
    estimated. False (``out`` left as it was) when one of these values is not finite.
    (``out`` is the caller's, as in ``ekf_kernels``: a returned array was not cheaper.)"""
    px, py, v, theta = x[ix], x[iy], x[iv], x[ith]
    pxx, pxy, pyx, pyy = P[ix, ix], P[ix, iy], P[iy, ix], P[iy, iy]
    pxt, pyt, ptt = -P[ix, ith], -P[iy, ith], P[ith, ith]
    pvv, pbb = P[iv, iv], P[ib, ib]
    rate = omega - x[ib]
    if not math.isfinite(px + py + v + theta + rate + pxx + pxy + pyx + pyy + pxt + pyt
                         + ptt + pvv + pbb):     # (inf - inf is NaN: caught too)
        return False
    out[:] = 0.0
    half = 0.5 * wrap(math.pi / 2.0 - theta)
    out[0], out[1] = px, py
    out[5], out[6] = math.sin(half), math.cos(half)
    pose = 7                                   # the pose covariance, row by row
    out[pose + 0], out[pose + 1], out[pose + 5] = pxx, pxy, pxt
    out[pose + 6], out[pose + 7], out[pose + 11] = pyx, pyy, pyt
    out[pose + 14] = out[pose + 21] = out[pose + 28] = NOT_ESTIMATED
    out[pose + 30], out[pose + 31], out[pose + 35] = pxt, pyt, ptt
    out[43], out[48] = v, -rate
    twist = 49
    out[twist + 0] = pvv
    out[twist + 7] = out[twist + 14] = out[twist + 21] = out[twist + 28] = NOT_ESTIMATED
    out[twist + 35] = pbb
    return True


@compiled
def all_finite(x: np.ndarray, P: np.ndarray) -> bool:
    """Whether every entry of ``x`` (n,) and ``P`` (n, n) is finite."""
    for v in x:
        if not math.isfinite(v):
            return False
    for i in range(P.shape[0]):
        for j in range(P.shape[1]):
            if not math.isfinite(P[i, j]):
                return False
    return True


def warm() -> None:
    """Compile (or load from the disk cache) both kernels for the filter's arrays."""
    x, P = np.zeros(6), np.eye(6)
    odometry_fields(x, P, 0.0, 0, 1, 2, 4, 5, np.empty(FIELDS))
    all_finite(x, P)
