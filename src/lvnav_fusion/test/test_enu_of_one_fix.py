"""The conversions of one value through ``math`` in ``lvnav_sim.frames`` (ENU of one fix,
heading/yaw/quaternion of one angle: what ekf_node runs per message, issue 15 latency)
are numpy's formulas: bit for bit, but the ENU of one fix, whose rotation is summed in
floats where numpy's ``@`` runs OpenBLAS's kernel (within 2 ulps of the largest
component over these points; 8 allowed)."""

import numpy as np
import pytest

from lvnav_sim import frames


@pytest.mark.parametrize('datum', [(37.4275, -122.1697, 30.0), (-33.9, 151.2, 5.0),
                                   (0.0, 0.0, 0.0), (89.9, 179.9, -20.0)])
def test_one_fix_in_floats_converts_as_the_array_formula_to_its_last_bits(datum):
    rng = np.random.default_rng(15)
    for _ in range(5000):
        near = rng.random() < 0.7
        lat = datum[0] + float(rng.normal(0, 0.05)) if near else float(rng.uniform(-90, 90))
        lon = datum[1] + float(rng.normal(0, 0.05)) if near else float(rng.uniform(-180, 180))
        h = float(rng.normal(30.0, 100.0))
        fast = frames.enu_from_geodetic(lat, lon, h, *datum)
        numpy_path = frames.enu_from_geodetic(np.float64(lat), np.float64(lon),
                                              np.float64(h), *datum)
        assert fast.shape == numpy_path.shape == (3,)
        ulp = np.spacing(np.abs(numpy_path).max())
        assert np.abs(fast - numpy_path).max() <= 8 * ulp, (lat, lon, h)


def test_heading_yaw_and_quaternion_of_one_float_are_the_array_formulas_bit_for_bit():
    """The float paths of ``heading_to_yaw``, ``yaw_to_heading``, ``quaternion_from_yaw``
    and ``yaw_from_quaternion`` (the compass reader, the odometry and /tf of every
    estimate) give what the same formulas give through numpy."""
    rng = np.random.default_rng(16)
    angles = np.concatenate([rng.uniform(-10.0, 10.0, 20000), np.pi * np.arange(-4, 5) / 2,
                             [np.nextafter(np.pi, 0), -np.pi, 0.0, -0.0]])
    for a in angles.tolist():
        arr = np.array([a])
        assert frames.heading_to_yaw(a) == frames.heading_to_yaw(arr)[0]
        assert frames.yaw_to_heading(a) == frames.yaw_to_heading(arr)[0]
        half = 0.5 * a
        assert frames.quaternion_from_yaw(a) == (0.0, 0.0, float(np.sin(np.array([half]))[0]),
                                                 float(np.cos(np.array([half]))[0]))
    for q in rng.normal(size=(20000, 4)).tolist():
        x, y, z, w = q
        want = np.arctan2(np.array([2.0 * (w * z + x * y)]),
                          np.array([1.0 - 2.0 * (y * y + z * z)]))
        assert frames.yaw_from_quaternion(x, y, z, w) == want[0]
