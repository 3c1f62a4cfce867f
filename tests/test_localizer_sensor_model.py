"""The sensor model on the map: the range table agrees with the exact cast, readings respect the
sensor limits, walls added at run time are seen, and the table's memory is what its shape says.

    +----------+     a 1 x 1 m box room; rays from its centre
    |    .     |
    +----------+
"""
import math

import numpy as np
import pytest

from localizer.sensor_model import RangeTable, SensorLayout, SensorModel, cast_segments

BOX = np.array([[0, 0, 1, 0], [1, 0, 1, 1], [1, 1, 0, 1], [0, 1, 0, 0]], dtype=np.float64)
BOUNDS = (0.0, 0.0, 1.0, 1.0)


def test_exact_cast_hits_the_walls():
    ox = np.full(4, 0.5)
    oy = np.full(4, 0.25)
    angles = np.array([0.0, math.pi / 2, math.pi, -math.pi / 2])
    assert cast_segments(ox, oy, angles, BOX, 2.0) == pytest.approx([0.5, 0.75, 0.5, 0.25])
    assert cast_segments(np.array([0.5]), np.array([0.5]), np.array([0.0]), BOX, 0.3)[0] == 0.3   # capped


def test_table_agrees_with_exact_cast_and_reports_memory():
    table = RangeTable(BOX, BOUNDS, max_m=2.0, cell_m=0.02, n_theta=360)
    assert table.memory_bytes == 50 * 50 * 360 * 2
    # cell centres and table angles: exact up to the millimetre rounding
    xs = 0.01 + 0.02 * np.arange(5, 45, 7)
    gx, gy = np.meshgrid(xs, xs, indexing="ij")
    k = np.arange(0, 360, 13)
    ox, oy = np.repeat(gx.ravel(), k.size), np.repeat(gy.ravel(), k.size)
    angle = np.tile(k * 2 * math.pi / 360, gx.size)
    assert np.abs(table.lookup(ox, oy, angle) - cast_segments(ox, oy, angle, BOX, 2.0)).max() <= 0.0005 + 1e-12
    assert table.lookup(np.array([-0.5]), np.array([0.5]), np.array([0.0]))[0] == 0.0   # off the table


def test_readings_are_min_over_rays_within_limits():
    layout = SensorLayout.ring(4, 0.0, aperture_rad=math.radians(30), n_rays=5, min_m=0.1, max_m=0.6)
    for method in ("table", "exact"):
        model = SensorModel(BOX, BOUNDS, layout, method, cell_m=0.01)
        r = model.simulate(np.array([[0.5, 0.5, 0.0], [0.95, 0.5, 0.0]]))
        assert r.shape == (2, 4)
        # from the centre every wall is 0.5 m ahead; the cone's outer rays are longer, the min is the centre one
        assert r[0] == pytest.approx([0.5, 0.5, 0.5, 0.5], abs=0.006)
        assert r[1, 0] == pytest.approx(0.1)             # 5 cm from the wall: clipped to min range
        assert r[1, 2] == pytest.approx(0.6)             # 95 cm behind: max range


def test_added_walls_are_seen_by_the_table_model():
    layout = SensorLayout.ring(1, 0.0, n_rays=1, max_m=2.0)
    added = np.array([[0.7, 0.0, 0.7, 1.0]])
    model = SensorModel(BOX, BOUNDS, layout, "table", cell_m=0.01, extra_segments_m=added)
    assert model.simulate(np.array([[0.505, 0.505, 0.0]]))[0, 0] == pytest.approx(0.195, abs=0.006)
