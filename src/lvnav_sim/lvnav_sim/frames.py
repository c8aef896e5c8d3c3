"""Frame and angle conventions, written once (docs/contracts.md, "Conventions").

- Geodetic <-> local ENU at a datum: an exact WGS-84 transformation through ECEF
  (geodetic -> ECEF -> rotate into the local tangent plane at the datum), not a flat-earth
  approximation. ``x`` = East, ``y`` = North, ``z`` = Up, metres.
  The inverse (ENU -> ECEF -> geodetic) uses Bowring's iteration, converged to below
  1e-12 rad (well under a millimetre) in a few steps.
- Thesis heading ``Theta`` (clockwise from North, rad) <-> ROS yaw (counter-clockwise from
  East, REP-103): ``yaw = pi/2 - Theta``.
- Quaternions are ``(x, y, z, w)`` as in ``geometry_msgs/Quaternion``; a pure yaw rotation
  about ``z``.

numpy only; arguments may be scalars or arrays (broadcast).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from functools import lru_cache
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

__all__ = [
    'WGS84_A',
    'WGS84_F',
    'ecef_from_geodetic',
    'enu_from_geodetic',
    'geodetic_from_ecef',
    'geodetic_from_enu',
    'heading_from_quaternion',
    'heading_to_yaw',
    'quaternion_from_heading',
    'quaternion_from_yaw',
    'wrap_angle',
    'yaw_from_quaternion',
    'yaw_of',
    'yaw_to_heading',
]

WGS84_A = 6378137.0  # semi-major axis, m
WGS84_F = 1.0 / 298.257223563  # flattening
_E2 = WGS84_F * (2.0 - WGS84_F)  # first eccentricity squared
_B = WGS84_A * (1.0 - WGS84_F)  # semi-minor axis, m
_EP2 = _E2 / (1.0 - _E2)  # second eccentricity squared
_TWO_PI = 2.0 * math.pi


def wrap_angle(angle: ArrayLike) -> np.ndarray | float:
    """An angle (rad) wrapped into [-pi, pi): ``(a + pi) mod 2 pi - pi``, the one place.

    ``pi`` maps to ``-pi``; ``-pi`` stays. Rounding of ``a + pi`` moves the ends for angles
    within an ulp or so of them: just below ``pi`` gives ``-pi``, just below ``-pi`` gives
    ``+pi`` (the one value outside the half-open interval). A float (Python or numpy)
    gives a float of the same type (no array is made: the filter wraps scalars per step);
    anything else is taken as an array of floats and gives an array.
    """
    if isinstance(angle, float):
        return (angle + math.pi) % _TWO_PI - math.pi
    return (np.asarray(angle, dtype=float) + np.pi) % _TWO_PI - np.pi


def heading_to_yaw(heading_rad: ArrayLike) -> np.ndarray:
    """Thesis heading (clockwise from North) -> ROS yaw (CCW from East), rad, wrapped."""
    if type(heading_rad) is float:      # one value: the same operations without numpy
        return wrap_angle(math.pi / 2.0 - heading_rad)
    return wrap_angle(np.pi / 2.0 - np.asarray(heading_rad, dtype=float))


def yaw_to_heading(yaw_rad: ArrayLike) -> np.ndarray:
    """ROS yaw (CCW from East) -> thesis heading (clockwise from North), rad, wrapped."""
    if type(yaw_rad) is float:          # one value: the same operations without numpy
        return wrap_angle(math.pi / 2.0 - yaw_rad)
    return wrap_angle(np.pi / 2.0 - np.asarray(yaw_rad, dtype=float))


def quaternion_from_yaw(yaw_rad: float) -> tuple[float, float, float, float]:
    """A rotation by ``yaw`` about ``z`` as ``(x, y, z, w)``."""
    half = 0.5 * float(yaw_rad)
    return (0.0, 0.0, math.sin(half), math.cos(half))     # numpy's scalar sin, cos: libm's


def yaw_from_quaternion(x: float, y: float, z: float, w: float) -> float:
    """The yaw (rad, CCW about ``z``) of a quaternion ``(x, y, z, w)`` (ZYX convention)."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def yaw_of(q: Any) -> float:
    """:func:`yaw_from_quaternion` of anything with ``x, y, z, w`` (a
    ``geometry_msgs/Quaternion`` of rclpy or rosbags)."""
    return yaw_from_quaternion(q.x, q.y, q.z, q.w)


def quaternion_from_heading(heading_rad: float) -> tuple[float, float, float, float]:
    """Thesis heading -> ENU orientation quaternion ``(x, y, z, w)``."""
    return quaternion_from_yaw(float(heading_to_yaw(heading_rad)))


def heading_from_quaternion(x: float, y: float, z: float, w: float) -> float:
    """ENU orientation quaternion -> thesis heading (rad, clockwise from North)."""
    return float(yaw_to_heading(yaw_from_quaternion(x, y, z, w)))


class _Ops(NamedTuple):
    """The functions the geodetic conversions call: numpy's ufuncs, or ``math``'s for one
    point in floats (libm's, as numpy's are: the same results bit for bit, tested)."""

    radians: Callable[[Any], Any]
    atan2: Callable[[Any, Any], Any]
    hypot: Callable[[Any, Any], Any]
    sin: Callable[[Any], Any]
    cos: Callable[[Any], Any]
    sqrt: Callable[[Any], Any]
    degrees: Callable[[Any], Any]
    converged: Callable[[Any], bool]


_NUMPY = _Ops(np.radians, np.arctan2, np.hypot, np.sin, np.cos, np.sqrt, np.degrees,
              lambda step: bool(np.all(np.abs(step) < 1e-13)))
#: ``hypot`` numpy's even for floats: ``math.hypot`` rounds its own way (the test fails).
_MATH = _Ops(math.radians, math.atan2, lambda x, y: float(np.hypot(x, y)), math.sin,
             math.cos, math.sqrt, math.degrees, lambda step: abs(step) < 1e-13)


def ecef_from_geodetic(lat_deg: ArrayLike, lon_deg: ArrayLike,
                       h_m: ArrayLike = 0.0) -> np.ndarray:
    """WGS-84 geodetic (deg, deg, m) -> ECEF (..., 3) in metres."""
    x, y, z = _ecef(np.asarray(lat_deg, dtype=float), np.asarray(lon_deg, dtype=float),
                    np.asarray(h_m, dtype=float), _NUMPY)
    return np.stack(np.broadcast_arrays(x, y, z), axis=-1)


def _ecef(lat_deg: Any, lon_deg: Any, h_m: Any, m: _Ops) -> tuple[Any, Any, Any]:
    """Geodetic (deg, deg, m) -> ECEF x, y, z (m) with the functions ``m``."""
    lat, lon = m.radians(lat_deg), m.radians(lon_deg)
    sl, cl = m.sin(lat), m.cos(lat)
    n = WGS84_A / m.sqrt(1.0 - _E2 * sl * sl)
    return ((n + h_m) * cl * m.cos(lon), (n + h_m) * cl * m.sin(lon),
            (n * (1.0 - _E2) + h_m) * sl)



def geodetic_from_ecef(ecef: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """ECEF (..., 3) m -> WGS-84 (lat deg, lon deg, h m), Bowring's iteration."""
    p_ecef = np.asarray(ecef, dtype=float)
    return _bowring(p_ecef[..., 0], p_ecef[..., 1], p_ecef[..., 2], _NUMPY)


def _bowring(x: Any, y: Any, z: Any, m: _Ops) -> tuple[Any, Any, Any]:
    """ECEF -> (lat deg, lon deg, h m) by Bowring's iteration with the functions ``m``."""
    lon = m.atan2(y, x)
    p = m.hypot(x, y)
    beta = m.atan2(z, (1.0 - WGS84_F) * p)  # reduced latitude, first guess
    lat = beta
    for _ in range(10):
        lat_new = m.atan2(z + _EP2 * _B * m.sin(beta) ** 3,
                          p - _E2 * WGS84_A * m.cos(beta) ** 3)
        beta = m.atan2((1.0 - WGS84_F) * m.sin(lat_new), m.cos(lat_new))
        done = m.converged(lat_new - lat)
        lat = lat_new
        if done:
            break
    sl = m.sin(lat)
    n = WGS84_A / m.sqrt(1.0 - _E2 * sl * sl)
    h = p * m.cos(lat) + (z + _E2 * n * sl) * sl - n
    return m.degrees(lat), m.degrees(lon), h


def _enu_rotation(lat0_deg: float, lon0_deg: float) -> np.ndarray:
    """Rows: the East, North and Up unit vectors at the datum, in ECEF."""
    lat, lon = np.radians(lat0_deg), np.radians(lon0_deg)
    sl, cl, so, co = np.sin(lat), np.cos(lat), np.sin(lon), np.cos(lon)
    return np.array([[-so, co, 0.0],
                     [-sl * co, -sl * so, cl],
                     [cl * co, cl * so, sl]])


def enu_from_geodetic(lat_deg: ArrayLike, lon_deg: ArrayLike, h_m: ArrayLike,
                      lat0_deg: float, lon0_deg: float, h0_m: float = 0.0) -> np.ndarray:
    """Geodetic -> local ENU (..., 3) in metres at the datum ``(lat0, lon0, h0)``.

    Exact: ``R (ecef(p) - ecef(datum))`` with ``R`` the ECEF->ENU rotation at the datum.
    One point in Python floats at a float datum (a node's fix) is computed in floats
    (:func:`_enu_of_floats`): the same to the last bits or two, not bit for bit, as
    numpy's ``@`` runs OpenBLAS's kernel, which rounds unlike any plain sum.
    """
    if (type(lat_deg) is type(lon_deg) is type(h_m) is float
            and type(lat0_deg) is type(lon0_deg) is type(h0_m) is float):
        return np.array(_enu_of_floats(lat_deg, lon_deg, h_m, lat0_deg, lon0_deg, h0_m))
    ecef0, rot = _datum(lat0_deg, lon0_deg, h0_m)
    return (ecef_from_geodetic(lat_deg, lon_deg, h_m) - ecef0) @ rot.T


def _enu_of_floats(lat_deg: float, lon_deg: float, h_m: float, lat0_deg: float,
                   lon0_deg: float, h0_m: float) -> tuple[float, float, float]:
    """:func:`enu_from_geodetic` of one point in floats: the ECEF difference (numpy's bit
    for bit), then each ENU axis as the sum of its three products in order (~40 us less
    than numpy's matrix-vector call in a cold callback)."""
    (x0, y0, z0), rows = _datum_floats(lat0_deg, lon0_deg, h0_m)
    x, y, z = _ecef(lat_deg, lon_deg, h_m, _MATH)
    dx, dy, dz = x - x0, y - y0, z - z0
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = rows
    return (r00 * dx + r01 * dy + r02 * dz, r10 * dx + r11 * dy + r12 * dz,
            r20 * dx + r21 * dy + r22 * dz)


def geodetic_from_enu(east_m: ArrayLike, north_m: ArrayLike, up_m: ArrayLike,
                      lat0_deg: float, lon0_deg: float,
                      h0_m: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Local ENU at the datum -> geodetic (lat deg, lon deg, h m); inverse of the above."""
    ecef0, rot = _datum(lat0_deg, lon0_deg, h0_m)
    if type(east_m) is type(north_m) is type(up_m) is float:     # one point (ekf_node's
        x, y, z = (np.array((east_m, north_m, up_m)) @ rot + ecef0).tolist()   # fused fix)
        return _bowring(x, y, z, _MATH)
    enu = np.stack(np.broadcast_arrays(np.asarray(east_m, dtype=float),
                                       np.asarray(north_m, dtype=float),
                                       np.asarray(up_m, dtype=float)), axis=-1)
    return geodetic_from_ecef(enu @ rot + ecef0)


def _datum(lat0_deg: float, lon0_deg: float, h0_m: float) -> tuple[np.ndarray, np.ndarray]:
    """The datum's ECEF position and ENU rotation (cached for scalar datums: a node
    converts every fix at one datum; the same arrays, so the same results bit for bit)."""
    if type(lat0_deg) is type(lon0_deg) is type(h0_m) is float:   # a node's datum (np.ndim
        return _datum_cached(lat0_deg, lon0_deg, h0_m)   # of a float raises, catches, converts)
    if np.ndim(lat0_deg) == np.ndim(lon0_deg) == np.ndim(h0_m) == 0:
        return _datum_cached(float(lat0_deg), float(lon0_deg), float(h0_m))
    return ecef_from_geodetic(lat0_deg, lon0_deg, h0_m), _enu_rotation(lat0_deg, lon0_deg)


@lru_cache(maxsize=16)
def _datum_floats(lat0_deg: float, lon0_deg: float, h0_m: float
                  ) -> tuple[tuple[float, ...], tuple[tuple[float, ...], ...]]:
    """:func:`_datum_cached` as floats: the ECEF position and the rotation's rows."""
    ecef0, rot = _datum_cached(lat0_deg, lon0_deg, h0_m)
    return tuple(ecef0.tolist()), tuple(tuple(row) for row in rot.tolist())


@lru_cache(maxsize=16)
def _datum_cached(lat0_deg: float, lon0_deg: float, h0_m: float) -> tuple[np.ndarray, np.ndarray]:
    ecef0, rot = ecef_from_geodetic(lat0_deg, lon0_deg, h0_m), _enu_rotation(lat0_deg, lon0_deg)
    ecef0.setflags(write=False)
    rot.setflags(write=False)
    return ecef0, rot
