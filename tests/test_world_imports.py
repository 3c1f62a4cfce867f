"""Floor plans and meshes become the expected walls: DXF (LINE + closed LWPOLYLINE), ROS map_server
PGM + YAML, and mesh files (STL, OBJ).

    +------2 m------+     every import below is probed from the centre with four laser rays:
    |       .       |     the distance to each wall's inner face is known in closed form
    +---------------+
"""
from __future__ import annotations

import math

import ezdxf
import numpy as np
import pytest
import trimesh
from PIL import Image

from world.environment import Environment
from world.floorplans import write_plan_dxf
from world.importers import mesh_solid, plan_solids, ros_map_solid, plan_walls

DIRECTIONS = np.array([[1.0, 0, 0], [0, 1.0, 0], [-1.0, 0, 0], [0, -1.0, 0]])


def probe(env: Environment, x: float = 0.0, y: float = 0.0, z: float = 0.1) -> np.ndarray:
    origins = np.tile([x, y, z], (4, 1))
    return env.cast(origins, DIRECTIONS)[0]


def test_dxf_plan_walls_and_furniture(tmp_path):
    square = (((-1.0, -1.0), (1.0, -1.0)), ((1.0, -1.0), (1.0, 1.0)), ((1.0, 1.0), (-1.0, 1.0)), ((-1.0, 1.0), (-1.0, -1.0)))
    path = tmp_path / "plan.dxf"
    write_plan_dxf(square, path)
    doc = ezdxf.readfile(path)
    doc.modelspace().add_lwpolyline([(0.3, -0.1), (0.5, -0.1), (0.5, 0.1), (0.3, 0.1)], close=True,
                                    dxfattribs={"layer": "FURNITURE"})
    doc.modelspace().add_lwpolyline([(-0.5, -0.5), (-0.45, -0.5), (-0.45, 0.5), (-0.5, 0.5)], close=True,
                                    dxfattribs={"layer": "WALLS"})
    doc.saveas(path)
    segments, furniture = plan_walls(path, "world.plan")
    assert len(segments) == 4 + 4 and len(furniture) == 1
    env = Environment()
    for name, solid in plan_solids(path, "world.plan", 0.02, 0.3, 0.2):
        env.add(name, solid)
    assert env.names == tuple(f"wall_{i}" for i in range(8)) + ("furniture_0",)
    d = probe(env)
    assert d.tolist() == pytest.approx([0.3, 0.99, 0.44, 0.99], abs=1e-9)
    assert probe(env, z=0.25)[0] == pytest.approx(0.99, abs=1e-9)        # above the 0.2 m furniture
    assert math.isinf(probe(env, z=0.35)[1])                             # above the 0.3 m walls


def test_ros_map_pgm_and_yaml(tmp_path):
    img = np.full((40, 40), 254, dtype=np.uint8)
    img[0, :] = img[-1, :] = img[:, 0] = img[:, -1] = 0
    img[10:12, 25:27] = 0                                                # a 10 cm post, NE of the centre
    Image.fromarray(img).save(tmp_path / "map.pgm")
    (tmp_path / "map.yaml").write_text("image: map.pgm\nresolution: 0.05\norigin: [-1.0, -1.0, 0.0]\n"
                                       "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n")
    env = Environment()
    env.add("map", ros_map_solid(tmp_path / "map.yaml", "world.map_yaml", 0.5))
    assert probe(env).tolist() == pytest.approx([0.95, 0.95, 0.95, 0.95], abs=1e-9)
    # rows 10-11 from the top are y in [0.40, 0.50]; columns 25-26 are x in [0.25, 0.35]
    assert probe(env, x=0.3, y=0.0)[1] == pytest.approx(0.40, abs=1e-9)
    assert probe(env, x=0.0, y=0.45)[0] == pytest.approx(0.25, abs=1e-9)


@pytest.mark.parametrize("suffix", [".stl", ".obj", ".ply", ".off", ".glb"])
def test_mesh_files(tmp_path, suffix):
    box = trimesh.creation.box(extents=(0.4, 0.4, 0.5))
    box.apply_translation((0.7, 0.0, 0.25))
    path = tmp_path / f"box{suffix}"
    box.export(path)
    solid = mesh_solid(path, "world.mesh", 0.1)
    env = Environment()
    env.add("mesh", solid)
    assert probe(env)[0] == pytest.approx(0.5, abs=1e-6)
    assert solid.outline.area == pytest.approx(0.16, abs=1e-6)           # the cross-section at 10 cm
