"""maps: DXF plans and regions, free space, sampling, updates, topology and bad files.

    +-------------+   a 2 x 1 m room split by an inner wall from (1, 0) to (1, 0.6);
    |      :      |   a 0.2 m box on the FURNITURE layer at (1.5, 0.5)
    |      |   [] |
    +------+------+
"""
import math
from types import MappingProxyType, SimpleNamespace

import ezdxf
import numpy as np
import pytest

from bus.errors import ScenarioError
from bus.r250 import R250
from maps.dxf import load_regions, load_walls
from maps.image import load_ros_map
from maps.polygon_map import PolygonMap
from maps.scenario import load_maps, thicken
from maps.topology import load_topology


def write_plan(path, units=6, open_poly=False):
    doc = ezdxf.new("R2010")
    doc.header["$INSUNITS"] = units
    msp = doc.modelspace()
    s = 1000.0 if units == 4 else 1.0
    msp.add_lwpolyline([(0, 0), (2 * s, 0), (2 * s, 1 * s), (0, 1 * s)], close=not open_poly, dxfattribs={"layer": "WALLS"})
    msp.add_line((1 * s, 0), (1 * s, 0.6 * s), dxfattribs={"layer": "WALLS"})
    msp.add_lwpolyline([(1.4 * s, 0.4 * s), (1.6 * s, 0.4 * s), (1.6 * s, 0.6 * s), (1.4 * s, 0.6 * s)], close=True,
                       dxfattribs={"layer": "FURNITURE"})
    doc.saveas(path)


def write_regions(path, closed=True):
    doc = ezdxf.new("R2010")
    doc.header["$INSUNITS"] = 6
    msp = doc.modelspace()
    msp.add_lwpolyline([(0, 0), (1, 0), (1, 1), (0, 1)], close=True, dxfattribs={"layer": "REGION_1"})
    msp.add_lwpolyline([(1, 0), (2, 0), (2, 1), (1, 1)], close=closed, dxfattribs={"layer": "REGION_2"})
    doc.saveas(path)


def scenario(tmp_path, maps):
    return SimpleNamespace(path=tmp_path / "scenario.toml", section=lambda name: MappingProxyType(maps),
                           resolve=lambda rel: (tmp_path / rel).resolve())


def test_walls_ids_and_solids(tmp_path):
    write_plan(tmp_path / "plan.dxf")
    walls = load_walls(tmp_path / "plan.dxf")
    assert [w.id for w in walls] == ["wall_0", "wall_1", "furniture_0"]
    assert walls[0].closed and not walls[0].solid and walls[2].solid
    plan = PolygonMap(walls)
    assert plan.segments_m.shape == (4 + 1 + 4, 4)
    assert plan.bounds_m == (0.0, 0.0, 2.0, 1.0)


def test_free_space_excludes_solids_and_clearance(tmp_path):
    write_plan(tmp_path / "plan.dxf")
    plan = PolygonMap(load_walls(tmp_path / "plan.dxf"), clearance_m=0.05)
    free = plan.is_free(np.array([[0.5, 0.5], [1.5, 0.5], [1.02, 0.3], [1.2, 0.3], [3.0, 0.5], [0.5, 0.97]]))
    assert free.tolist() == [True, False, False, True, False, False]
    assert 1.52 < plan.free_grid.free_area_m2 < 1.60   # 1.9 x 0.9 - inner wall band - box band


def test_uniform_sampling_lands_in_free_space_evenly(tmp_path):
    write_plan(tmp_path / "plan.dxf")
    plan = PolygonMap(load_walls(tmp_path / "plan.dxf"), clearance_m=0.02)
    xy = plan.sample_free(R250(7), 4000)
    assert plan.is_free(xy).all()
    left = np.count_nonzero(xy[:, 0] < 1.0) / xy.shape[0]
    assert 0.45 < left < 0.56           # the right half lost only the box
    again = plan.sample_free(R250(7), 4000)
    assert np.array_equal(xy, again)


def test_units_are_converted_and_unknown_units_refused(tmp_path):
    write_plan(tmp_path / "mm.dxf", units=4)
    assert PolygonMap(load_walls(tmp_path / "mm.dxf")).bounds_m == (0.0, 0.0, 2.0, 1.0)
    write_plan(tmp_path / "none.dxf", units=1)
    with pytest.raises(ScenarioError, match="INSUNITS"):
        load_walls(tmp_path / "none.dxf")


def test_bad_files_are_scenario_errors(tmp_path):
    with pytest.raises(ScenarioError, match="not found"):
        load_walls(tmp_path / "missing.dxf")
    write_plan(tmp_path / "open.dxf", open_poly=True)
    with pytest.raises(ScenarioError, match="non-closed"):
        load_walls(tmp_path / "open.dxf")
    write_regions(tmp_path / "regions.dxf", closed=False)
    with pytest.raises(ScenarioError, match="not closed"):
        load_regions(tmp_path / "regions.dxf")


def test_scenario_maps_bounds_and_regions(tmp_path):
    write_plan(tmp_path / "plan.dxf")
    write_regions(tmp_path / "regions.dxf")
    maps = load_maps(scenario(tmp_path, {"plan": "plan.dxf", "regions": "regions.dxf", "bounds_m": [0, 0, 2, 1]}))
    assert maps.regions.region_of(np.array([[0.5, 0.5], [1.5, 0.2], [5, 5]])).tolist() == [1, 2, -1]
    with pytest.raises(ScenarioError, match="bounds_m"):
        load_maps(scenario(tmp_path, {"plan": "plan.dxf", "bounds_m": [0, 0, 2000, 1000]}))
    with pytest.raises(ScenarioError, match="maps.plan"):
        load_maps(scenario(tmp_path, {"regions": "regions.dxf"}))


def test_map_updates_add_and_remove(tmp_path):
    write_plan(tmp_path / "plan.dxf")
    plan = PolygonMap(load_walls(tmp_path / "plan.dxf"))
    box = np.array([[0.3, 0.3], [0.5, 0.3], [0.5, 0.5], [0.3, 0.5]])
    updated = plan.with_updates([{"op": "add", "id": "u1", "points_m": box, "closed": True},
                                 {"op": "remove", "id": "furniture_0"}])
    assert updated.is_free(np.array([[0.4, 0.4], [1.5, 0.5]])).tolist() == [False, True]
    assert plan.is_free(np.array([[0.4, 0.4]])).tolist() == [True]      # the original is untouched
    with pytest.raises(ValueError, match="no wall"):
        plan.with_updates([{"op": "remove", "id": "nope"}])


def test_thickened_walls_are_boxes():
    plan = PolygonMap(thicken(list(PolygonMap([]).walls) + [
        __import__("maps").Wall("w", np.array([[0.0, 0.0], [1.0, 0.0]]))], 0.1))
    assert plan.bounds_m == pytest.approx((-0.05, -0.05, 1.05, 0.05))


def test_ros_map_image(tmp_path):
    from PIL import Image
    img = np.full((20, 40), 254, dtype=np.uint8)       # free
    img[0, :] = img[-1, :] = img[:, 0] = img[:, -1] = 0  # occupied border
    Image.fromarray(img).save(tmp_path / "map.pgm")
    (tmp_path / "map.yaml").write_text("image: map.pgm\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\n"
                                       "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n")
    plan = load_ros_map(tmp_path / "map.yaml")
    assert plan.bounds_m == pytest.approx((0.0, 0.0, 2.0, 1.0))
    assert plan.is_free(np.array([[1.0, 0.5], [0.02, 0.5]])).tolist() == [True, False]


def test_shipped_trinity_maps_and_topology():
    from pathlib import Path
    d = Path(__file__).resolve().parents[1] / "scenarios" / "trinity"
    maps = load_maps(scenario(d, {"plan": "plan.dxf", "regions": "regions.dxf", "topology": "topology.txt"}))
    assert maps.plan.bounds_m == (0.0, 0.0, 2.48, 2.48)
    assert maps.topology.neighbours(6) == (5, 7, 8)
    assert maps.regions.region_of(np.array([[0.2, 2.0]])).tolist() == [1]
    topo = load_topology(d / "topology.txt")
    assert len(topo.nodes) == 11 and math.isclose(len(topo.edges), 10)
