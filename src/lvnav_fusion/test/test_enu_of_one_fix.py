"""The ENU conversion of one fix through ``math`` (``lvnav_sim.frames._ecef_of_floats``,
what ekf_node's GPS reader takes, issue 15 latency) is numpy's formula bit for bit."""

import numpy as np
import pytest

from lvnav_sim import frames


@pytest.mark.parametrize('datum', [(37.4275, -122.1697, 30.0), (-33.9, 151.2, 5.0),
                                   (0.0, 0.0, 0.0), (89.9, 179.9, -20.0)])
def test_one_fix_in_floats_converts_as_the_array_formula_bit_for_bit(datum):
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
        assert np.array_equal(fast, numpy_path), (lat, lon, h)
